#include "tools/replay.hpp"

#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

#include <spdlog/spdlog.h>

#include "data/instrument_io.hpp"
#include "data/replay_scene.hpp"
#include "data/run_file.hpp"
#include "sensors/arrival.hpp"
#include "sim/scene.hpp"
#include "tools/json.hpp"
#include "tools/runner.hpp"
#include "tools/svg_plot.hpp"

namespace flume {
namespace fs = std::filesystem;
namespace {

const char* kPalette[] = {"#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22"};

std::string read_text_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw SceneError(path, "", "cannot open the parameter file (missing or unreadable)");
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}



// A member run is reused when it finished with exactly this scene.
bool finished_with(const std::string& run_path, const std::string& scene_text) {
  if (!fs::exists(run_path)) return false;
  try {
    h5::File f = h5::File::open(run_path, false);
    return f.root().attr_text("status") == "complete" && f.root().open_group("scene").read_text("text") == scene_text;
  } catch (const h5::H5Error&) {
    return false;
  }
}

const InstrumentRecord* find(const std::vector<InstrumentRecord>& rs, const std::string& id) {
  for (const auto& r : rs)
    if (r.id == id) return &r;
  return nullptr;
}

const std::vector<double>& depth_of(const InstrumentRecord& r) {
  for (const auto& [n, v] : r.derived)
    if (n == "depth_mm") return v;
  return r.values;
}

// The ensemble's range of one series, sample by sample, on the logger clock.
PlotBand band_of(const Ensemble& ensemble, const std::string& id, bool depth, const std::string& label) {
  PlotBand b;
  b.label = label;
  for (const auto& member : ensemble) {
    const InstrumentRecord* r = find(member, id);
    if (!r) continue;
    const std::vector<double>& v = depth ? depth_of(*r) : r->values;
    if (b.x.empty()) b.x = r->time_s, b.lo = v, b.hi = v;
    for (std::size_t k = 0; k < std::min(v.size(), b.lo.size()); ++k)
      b.lo[k] = std::min(b.lo[k], v[k]), b.hi[k] = std::max(b.hi[k], v[k]);
  }
  return b;
}

std::string report_html(const TestFile& test, const Ensemble& ensemble, const Comparison& c, const ReplayOptions& o,
                        double runtime_s) {
  const InstrumentSet& decl = test.test.instruments;
  std::ostringstream h;
  h << "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>flume replay: " << html_escape(test.test.id)
    << "</title>\n<style>body{font-family:sans-serif;max-width:1000px;margin:1em auto}table{border-collapse:collapse}"
       "td,th{border:1px solid #ccc;padding:2px 8px;text-align:right}th{background:#f4f4f4}</style></head><body>\n";
  h << "<h1>Replay of " << html_escape(test.test.id) << "</h1>\n<p>" << ensemble.size() << " packing seeds from "
    << o.first_seed << "; parameters: " << html_escape(o.params_path.empty() ? "the defaults (data/REPLAY.md)" : o.params_path)
    << "; " << json_number(runtime_s) << " s. Arrivals are read from the signals alone: the first sample from which a "
       "cell stays below the midpoint of its open and covered voltages for 5 ms (sensors/arrival.hpp); errors are in "
       "per cent of the logged travel time from the release.</p>\n";

  h << "<h2>Front arrival</h2>\n<table><tr><th>cell</th><th>x [m]</th><th>logged [s]</th><th>emulated mean [s]</th>"
       "<th>spread [s]</th><th>error [%]</th><th>spread [%]</th></tr>\n";
  for (const auto& a : c.cells)
    h << "<tr><td>" << a.id << "</td><td>" << a.x_m << "</td><td>" << json_number(a.logged_s) << "</td><td>"
      << json_number(a.mean_s) << "</td><td>" << json_number(a.spread_s) << "</td><td>" << json_number(a.error_pct)
      << "</td><td>" << json_number(a.spread_pct) << "</td></tr>\n";
  h << "</table>\n<p>RMS " << json_number(c.arrival_rms_pct) << " %, max " << json_number(c.arrival_max_pct) << " %.";
  if (!c.cells_without_arrival.empty()) {
    h << " No arrival in the log at:";
    for (const auto& id : c.cells_without_arrival) h << " " << id;
  }
  h << "</p>\n";

  Plot arrival{"Front arrival along the flume", "x along the channel [m]", "arrival since release [s]"};
  PlotLine logged_pts{"logged", {}, {}, "#000000", 1, false, true};
  PlotLine mean_line{"emulated mean", {}, {}, kPalette[1], 1.5};
  PlotBand spread{"emulated mean +- spread", {}, {}, {}, kPalette[1]};
  Plot velocity{"Front velocity between cells", "x along the channel [m]", "front velocity [m/s]"};
  PlotLine v_logged{"logged", {}, {}, "#000000", 1, false, true}, v_emulated{"emulated mean", {}, {}, kPalette[1], 1.5};
  for (std::size_t i = 0; i < c.cells.size(); ++i) {
    const auto& a = c.cells[i];
    logged_pts.x.push_back(a.x_m), logged_pts.y.push_back(a.logged_s);
    mean_line.x.push_back(a.x_m), mean_line.y.push_back(a.mean_s);
    spread.x.push_back(a.x_m), spread.lo.push_back(a.mean_s - a.spread_s), spread.hi.push_back(a.mean_s + a.spread_s);
    if (i == 0) continue;
    const auto& b = c.cells[i - 1];
    const double xm = 0.5 * (a.x_m + b.x_m), dx = a.x_m - b.x_m;
    v_logged.x.push_back(xm), v_logged.y.push_back(dx / (a.logged_s - b.logged_s));
    v_emulated.x.push_back(xm), v_emulated.y.push_back(dx / (a.mean_s - b.mean_s));
  }
  arrival.bands = {spread};
  arrival.lines = {mean_line, logged_pts};
  velocity.lines = {v_emulated, v_logged};
  h << svg(arrival) << svg(velocity);

  Plot residual{"Arrival residual (emulated - logged)", "x along the channel [m]", "residual [% of travel time]"};
  PlotLine res{"per cell", {}, {}, kPalette[0], 1, false, true};
  for (const auto& a : c.cells) res.x.push_back(a.x_m), res.y.push_back(100 * (a.mean_s - a.logged_s) / a.logged_s);
  residual.lines = {res};
  h << svg(residual);

  h << "<h2>Photo cells</h2>\n";
  for (const PhotoDecl& p : decl.photo) {
    const InstrumentRecord* lr = find(test.instruments, p.id);
    if (!lr) continue;
    Plot plot{p.id + " (x = " + json_number(p.x_m) + " m)", "time since release [s]", "voltage [V]"};
    plot.bands = {band_of(ensemble, p.id, false, "emulated range")};
    plot.lines = {{"logged", lr->time_s, lr->values, "#000000", 0.8},
                  {"threshold", {lr->time_s.front(), lr->time_s.back()},
                   {photo_threshold_v(p.circuit), photo_threshold_v(p.circuit)}, "#999999", 0.8, true}};
    plot.height_px = 200;
    h << svg(plot);
  }
  if (!c.lasers.empty()) {
    h << "<h2>Flow depth</h2>\n<table><tr><th>laser</th><th>x [m]</th><th>RMSE [mm]</th><th>logged max [mm]</th>"
         "<th>emulated mean max [mm]</th></tr>\n";
    for (const auto& d : c.lasers)
      h << "<tr><td>" << d.id << "</td><td>" << d.x_m << "</td><td>" << json_number(d.rmse_mm) << "</td><td>"
        << json_number(d.logged_max_mm) << "</td><td>" << json_number(d.emulated_max_mm) << "</td></tr>\n";
    h << "</table>\n";
    for (const auto& d : c.lasers) {
      const InstrumentRecord* lr = find(test.instruments, d.id);
      Plot plot{d.id + " depth (x = " + json_number(d.x_m) + " m)", "time since release [s]", "flow depth [mm]"};
      plot.bands = {band_of(ensemble, d.id, true, "emulated range")};
      plot.lines = {{"logged", lr->time_s, depth_of(*lr), "#000000", 0.8}};
      h << svg(plot);
    }
  }
  if (c.load) {
    const LoadPeak& p = *c.load;
    h << "<h2>Barrier load</h2>\n<p>Peak of the load averaged over " << kPeakWindow_s * 1e3 << " ms: logged "
      << json_number(p.logged_n) << " N, emulated " << json_number(p.mean_n) << " +- " << json_number(p.spread_n)
      << " N; error " << json_number(p.error_pct) << " % (spread " << json_number(p.spread_pct) << " %).</p>\n";
    const InstrumentRecord* lr = find(test.instruments, p.id);
    Plot plot{p.id + ", averaged over 10 ms", "time since release [s]", "load [N]"};
    int k = 0;
    for (const auto& member : ensemble)
      if (const InstrumentRecord* r = find(member, p.id))
        plot.lines.push_back({"seed " + std::to_string(o.first_seed + k), r->time_s, moving_average(r->time_s, r->values, kPeakWindow_s),
                              kPalette[1 + (k++ % 7)], 0.8});
    plot.lines.push_back({"logged", lr->time_s, moving_average(lr->time_s, lr->values, kPeakWindow_s), "#000000", 1.2});
    h << svg(plot);
  }
  h << "</body></html>\n";
  return h.str();
}

}  // namespace

std::string summary_json(const Comparison& c, const ReplayOptions& o, double runtime_s, const std::string& test_id) {
  std::ostringstream j;
  auto per_cell = [&](const char* key, auto field) {
    j << "  " << json_string(key) << ": {";
    for (std::size_t i = 0; i < c.cells.size(); ++i)
      j << (i ? ", " : "") << json_string(c.cells[i].id) << ": " << json_number(field(c.cells[i]));
    j << "},\n";
  };
  j << "{\n  \"test\": " << json_string(test_id) << ",\n  \"seeds\": " << o.seeds << ",\n  \"first_seed\": " << o.first_seed
    << ",\n  \"params\": " << json_string(o.params_path) << ",\n";
  per_cell("arrival_logged_s", [](const CellArrival& a) { return a.logged_s; });
  per_cell("arrival_emulated_mean_s", [](const CellArrival& a) { return a.mean_s; });
  per_cell("arrival_error_pct", [](const CellArrival& a) { return a.error_pct; });
  per_cell("arrival_spread_pct", [](const CellArrival& a) { return a.spread_pct; });
  j << "  \"arrival_error_rms_pct\": " << json_number(c.arrival_rms_pct) << ",\n";
  j << "  \"arrival_error_max_pct\": " << json_number(c.arrival_max_pct) << ",\n";
  j << "  \"depth_rmse_mm\": {";
  for (std::size_t i = 0; i < c.lasers.size(); ++i)
    j << (i ? ", " : "") << json_string(c.lasers[i].id) << ": " << json_number(c.lasers[i].rmse_mm);
  j << "},\n";
  if (c.load) {
    j << "  \"force_peak_error_pct\": " << json_number(c.load->error_pct) << ",\n";
    j << "  \"force_peak_spread_pct\": " << json_number(c.load->spread_pct) << ",\n";
    j << "  \"force_peak_logged_n\": " << json_number(c.load->logged_n) << ",\n";
    j << "  \"force_peak_emulated_mean_n\": " << json_number(c.load->mean_n) << ",\n";
  }
  j << "  \"runtime_s\": " << json_number(runtime_s) << "\n}\n";
  return j.str();
}

ReplayResult replay(const TestFile& test, const ReplayOptions& o) {
  const auto t0 = std::chrono::steady_clock::now();
  const std::string params = o.params_path.empty() ? "" : read_text_file(o.params_path);
  double logged_s = 0;
  for (const auto& r : test.instruments)
    if (!r.time_s.empty()) logged_s = std::max(logged_s, r.time_s.back());
  // Run 10 % past the end of the log, so that a front arriving late is measured, not lost.
  const double run_s = 1.1 * logged_s;
  fs::create_directories(fs::path(o.out_dir) / "runs");
  ReplayResult result;
  Ensemble ensemble;
  for (int k = 0; k < o.seeds; ++k) {
    const std::uint64_t seed = o.first_seed + std::uint64_t(k);
    const std::string text = replay_scene_text(test.test, params, o.params_path, seed, run_s);
    const std::string run = (fs::path(o.out_dir) / "runs" / ("seed-" + std::to_string(seed) + ".h5")).string();
    if (finished_with(run, text)) {
      spdlog::info("seed {}: reusing {}", seed, run);
    } else {
      RunOptions ro;
      ro.output = run;
      ro.threads = o.threads;
      ro.progress = o.progress;
      ro.instruments = test.test.instruments;
      ro.resume = fs::exists(checkpoint_path(run));
      spdlog::info("seed {} of {}: {}{}", k + 1, o.seeds, run, ro.resume ? " (resuming)" : "");
      const int code = run_scene(parse_scene(text, test.test.id + " replay, seed " + std::to_string(seed)), ro);
      if (code != kOk) {
        result.exit_code = code;
        return result;
      }
    }
    {
      h5::File f = h5::File::open(run, false);
      ensemble.push_back(read_instruments(f.root().open_group("instruments")));
    }
    // The member as an emulated test, in the layout of a measured one (and replayable as one).
    TestFile emulated;
    emulated.origin = "emulated";
    emulated.test = test.test;
    emulated.scene_text = text;
    emulated.instruments = ensemble.back();
    fs::create_directories(fs::path(o.out_dir) / "emulated");
    write_test_file((fs::path(o.out_dir) / "emulated" / ("seed-" + std::to_string(seed) + ".h5")).string(), emulated);
  }
  result.comparison = compare(test.test.instruments, test.instruments, ensemble);
  result.runtime_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  write_file_atomically((fs::path(o.out_dir) / "summary.json").string(),
                        summary_json(result.comparison, o, result.runtime_s, test.test.id));
  write_file_atomically((fs::path(o.out_dir) / "report.html").string(),
                        report_html(test, ensemble, result.comparison, o, result.runtime_s));
  return result;
}

}  // namespace flume
