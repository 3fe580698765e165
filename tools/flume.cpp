// The `flume` command: parses the command line and composes the libraries. Exit codes are
// listed in tools/runner.hpp (0 ok, 1 usage, 2 bad input, 3 diverged, 4 I/O, 130 interrupted).
#include <CLI/CLI.hpp>

#include <algorithm>
#include <charconv>
#include <optional>
#include <cstdio>
#include <iostream>
#include <stdexcept>

#include "data/h5.hpp"
#include "data/lab_import.hpp"
#include "data/lab_test.hpp"
#include "sensors/declarations.hpp"
#include "sensors/recorder.hpp"
#include "sim/diagnostics.hpp"
#include "sim/model.hpp"
#include "tools/bench_dem.hpp"
#include "tools/bench_render.hpp"
#include "tools/render.hpp"
#include "tools/replay.hpp"
#include "tools/bench_import.hpp"
#include "tools/inspect.hpp"
#include "tools/runner.hpp"

using namespace flume;

namespace {

Scene scene_from(const std::string& path) {
  return path.empty() ? parse_scene(default_scene_text(), "<default scene: data/scenes/demo.toml>") : load_scene(path);
}

int check(const std::string& path) {
  const Scene scene = scene_from(path);
  const Model m = compile_model(scene);
  const InstrumentSet inst = parse_instruments(scene.text, scene.source, true);
  const InstrumentSampler sampler(inst, m);  // checks that they fit the flume
  // Only now, with the instruments checked too: a scene that fails prints no "valid" first.
  std::printf("%s: valid\n", scene.source.c_str());
  std::printf("  grains            %zu (diameters %.4g..%.4g m)\n", m.grain_count(), 2 * m.r_min_m, 2 * m.r_max_m);
  std::printf("  time step         %.4g s (%.1f steps per shortest contact of %.4g s; stability limit %.4g s)\n",
              m.dt_s, m.contact_duration_min_s / m.dt_s, m.contact_duration_min_s, m.dt_stability_limit_s);
  std::printf("  steps             %lld settling + %lld after release\n", (long long)m.settle_steps,
              (long long)m.run_steps);
  for (std::size_t r = 0; r < m.transverse_blockage.size(); ++r)
    std::printf("  baffle row %zu      Tb = %.1f %%\n", r, 100 * m.transverse_blockage[r]);
  std::printf("  restitution       grain-grain %.4f, grain-wall %.4f at this step (%.4f and %.4f as dt -> 0;\n"
              "                    the smallest grains, head-on)\n",
              restitution_at_step(m, false), restitution_at_step(m, true), restitution_as_dt_to_zero(m, false),
              restitution_as_dt_to_zero(m, true));
  std::printf("  walls            ");
  for (const auto& w : m.walls) std::printf(" %s", w.name.c_str());
  std::printf("\n");
  std::printf("  instruments       %zu photo cells, %zu lasers, %zu load cells, %zu cameras\n", inst.photo.size(),
              inst.lasers.size(), inst.loads.size(), inst.cameras.size());
  return kOk;
}

// A packing seed from the command line: a whole number in [0, 2^64), all of it read (a negative
// or overlong seed must not be taken modulo, clamped, or dropped for the scene's own); nothing
// when the text is not one.
std::optional<std::uint64_t> seed_from(const std::string& text) {
  std::uint64_t seed = 0;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), seed);
  if (text.empty() || ec != std::errc() || end != text.data() + text.size()) return std::nullopt;
  return seed;
}

// The word where a subcommand was due that names none (CLI11 says only "A subcommand is
// required"), or "" when there is none.
std::string unknown_subcommand(const CLI::App& app, int argc, char** argv) {
  const CLI::App* at = &app;
  for (int k = 1; k < argc && at->get_require_subcommand_min() > 0; ++k) {
    const std::string word = argv[k];
    if (word.empty() || word[0] == '-') return "";  // an option: CLI11 reports its own mistakes
    const std::vector<const CLI::App*> named =
        at->get_subcommands([&word](const CLI::App* sub) { return sub->check_name(word); });
    if (named.empty()) return word;
    at = named.front();
  }
  return "";
}

// Thread counts: at least one, and no more than a machine could run (libgomp fails far beyond).
const CLI::Range kThreadRange(1, 1024);

// A finite number in [lo, hi]: CLI::Range lets NaN through (every comparison with it is false).
CLI::Validator finite_in(double lo, double hi) {
  const std::string range = "[" + brief_number(lo) + ", " + brief_number(hi) + "]";
  return CLI::Validator(
      [lo, hi, range](std::string& text) -> std::string {
        double v = 0;
        try {
          std::size_t used = 0;
          v = std::stod(text, &used);
          if (used != text.size()) return "'" + text + "' is not a number";
        } catch (const std::exception&) {
          return "'" + text + "' is not a number";
        }
        if (!(v >= lo && v <= hi)) return "'" + text + "' is outside " + range;
        return "";
      },
      "FLOAT in " + range);
}

const char* const kImportHelp = R"(Every problem is reported with the file, the line and the column.
Recoverable (a warning, counted in the summary and kept in the test file):
  - an unknown key in test.toml (ignored);
  - a log column that test.toml does not declare (kept in /raw, not imported);
  - one missing sample (a time stamp skipped) or one empty or NaN cell: filled by linear
    interpolation between its neighbours;
  - a repeated time stamp: the duplicated sample is dropped;
  - the last line cut short (fewer cells, no end of line): dropped;
  - a photo channel stuck at the ADC limit (0 V or full scale) for 10 ms or more;
  - a frame file not named frames/<camera>/NNNNNN.png, frames of an undeclared camera, a frame
    number skipped (kept in /raw, not imported).
Fatal (exit 2, one message, no output file written):
  - test.toml missing, not TOML, a required key missing, format not "flume-lab-export/1", an
    unknown sensor kind or any invalid value;
  - the log missing, or a declared channel absent from its header, or a column named twice;
  - a row with a column missing or too many (other than a cut-short last line);
  - a cell that is not a number, or an empty time stamp;
  - the clock going back, leaving a gap of two samples or more, or off the 1/rate_hz grid;
  - two missing samples in a row in a channel, or over 1 % of the samples missing;
  - a photo cell's voltage outside the ADC range 0..adc_range_v;
  - a frame that is not a readable PNG, or not the declared camera's size.
The layout of TEST.h5 is in data/FORMAT.md ("The test file").)";

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{
      "flume-twin: a digital twin of a laboratory debris-flow flume.\n"
      "DEM simulation of dry granular releases down an inclined channel, past baffles, onto a barrier."};
  app.require_subcommand(1);
  app.footer("Exit codes: 0 ok, 1 usage, 2 invalid scene or input, 3 run diverged, 4 file error, 130 interrupted.");

  std::string scene_path, out_path = "run.h5";
  RunOptions ropt;
  CLI::App* run = app.add_subcommand("run", "Run a scene and write RUN.h5 (+ RUN.xmf for ParaView).\n"
                                            "Without SCENE it runs the embedded demo scene (data/scenes/demo.toml).");
  run->add_option("scene", scene_path, "scene file (TOML); see data/scenes/ and data/SCENE.md");
  run->add_option("-o,--output", out_path, "run file to write (HDF5)")->capture_default_str();
  run->add_option("-t,--threads", ropt.threads, "OpenMP threads (default: all cores)")->check(kThreadRange);
  run->add_flag("--resume", ropt.resume, "continue an interrupted run from RUN.h5.ckpt, bit for bit");
  bool quiet = false;
  run->add_flag("-q,--quiet", quiet, "no progress lines");
  std::string seed;
  run->add_option("--seed", seed, "override the scene's packing seed (for ensembles)")
      ->check(CLI::Validator(
          [](std::string& text) { return seed_from(text) ? std::string() : "'" + text + "' is not a whole number in [0, 2^64)"; },
          "UINT64"));
  std::string instruments_from;
  run->add_option("--instruments", instruments_from,
                  "emulate a lab test's instruments (its test.toml: logger, photo cells, lasers, load\n"
                  "cell, cameras) instead of the scene's own; written to /instruments of the run file")
      ->check(CLI::ExistingFile);
  std::string run_frames = "jpeg";
  run->add_option("--frames", run_frames,
                  "the cameras' frame files in RUN.h5.frames/<camera>/, put together as <camera>.avi\n"
                  "(MJPG): jpeg (as the video stores them; cheap), png (lossless, as lab exports; 15x\n"
                  "dearer to write) or none (no files, no video: the cameras' truth only)")
      ->capture_default_str()
      ->check(CLI::IsMember({"jpeg", "png", "none"}));

  std::string import_dir, import_out;
  CLI::App* imp = app.add_subcommand("import", "Import a lab test (a folder in ../shared/lab-export/FORMAT.md's format:\n"
                                               "test.toml, logger.csv, optional frames/) into one HDF5 test file.");
  imp->add_option("dir", import_dir, "the lab export's folder")->required();
  imp->add_option("-o,--output", import_out, "test file to write (HDF5)")->required();
  imp->footer(kImportHelp);

  std::string inspect_path;
  bool inspect_json = false;
  CLI::App* insp = app.add_subcommand("inspect", "Summarise a test file: instruments, rates, duration, front arrival at\n"
                                                 "each photo cell and velocity between them, laser depths, warnings.");
  insp->add_option("test", inspect_path, "test file (flume import, flume replay)")->required()->check(CLI::ExistingFile);
  insp->add_flag("--json", inspect_json, "print one JSON object");

  std::string check_path;
  CLI::App* chk = app.add_subcommand("check", "Validate a scene and print what it compiles to (time step, Tb, ...).");
  chk->add_option("scene", check_path, "scene file (TOML); omitted: the embedded demo scene");

  CLI::App* show = app.add_subcommand("default-scene", "Print the embedded demo scene, to copy and edit.");

  std::string render_run_path, render_camera, render_out;
  CLI::App* rnd = app.add_subcommand("render", "Re-render a saved run's snapshots as one of its declared cameras saw them:\n"
                                               "DIR/<camera>/NNNNNN.jpg (or .png) and DIR/<camera>.avi (MJPG), one frame per\n"
                                               "snapshot.");
  rnd->add_option("run", render_run_path, "run file (RUN.h5)")->required()->check(CLI::ExistingFile);
  rnd->add_option("--camera", render_camera, "camera id, as declared in the run's scene or lab test")->required();
  rnd->add_option("-o,--output", render_out, "output folder")->required();
  std::string render_frames = "jpeg";
  rnd->add_option("--frames", render_frames, "frame files: jpeg or png (lossless)")
      ->capture_default_str()
      ->check(CLI::IsMember({"jpeg", "png"}));

  ReplayOptions rpopt;
  std::string replay_path;
  CLI::App* rep = app.add_subcommand(
      "replay", "Replay a test file (flume import) virtually: build its scene from the metadata, run an ensemble\n"
                "of packings with --params (or the defaults of data/REPLAY.md), emulate every logged instrument\n"
                "and compare. Writes OUT/summary.json, OUT/report.html, OUT/emulated/seed-N.h5 (emulated tests)\n"
                "and OUT/runs/seed-N.h5; rerunning after an interruption reuses or resumes the members.");
  rep->add_option("test", replay_path, "test file (TEST.h5)")->required()->check(CLI::ExistingFile);
  rep->add_option("-o,--output", rpopt.out_dir, "output folder")->required();
  rep->add_option("--params", rpopt.params_path, "contact parameters (TOML; a reference-run.toml is accepted as it is)")
      ->check(CLI::ExistingFile);
  rep->add_option("--seeds", rpopt.seeds, "packings in the ensemble")->capture_default_str()->check(CLI::Range(1, 1000));
  rep->add_option("--first-seed", rpopt.first_seed, "seed of the first packing")->capture_default_str();
  rep->add_option("--threads", rpopt.threads, "OpenMP threads per run (default: all cores)")->check(kThreadRange);
  bool replay_quiet = false;
  rep->add_flag("-q,--quiet", replay_quiet, "no progress lines");

  CLI::App* bench = app.add_subcommand("bench", "Benchmarks (speed is measured here, never in tests).");
  bench->require_subcommand(1);
  BenchDemOptions bopt;
  CLI::App* bdem = bench->add_subcommand("dem", "Step a settled bed (5 mm grains, kn 1e8, e 0.5, mu 0.7, 26 deg,\n"
                                                "periodic in x and y) in this engine and in LIGGGHTS, side by side.");
  bdem->add_option("-n,--particles", bopt.particles, "grains in the bed")->capture_default_str()->check(CLI::Range(1, 10000000));
  bdem->add_option("-s,--steps", bopt.steps, "timed steps per run")->capture_default_str()->check(CLI::Range(1, 100000000));
  bdem->add_option("-t,--threads", bopt.threads, "engine threads = LIGGGHTS MPI ranks (default: all cores; 1: both on the same processor)")
      ->check(kThreadRange);
  bdem->add_option("-r,--repeats", bopt.repeats, "alternating runs of each code (medians reported)")
      ->capture_default_str()
      ->check(CLI::Range(1, 1000));
  bool no_lig = false;
  bdem->add_flag("--no-liggghts", no_lig, "time this engine only");
  bdem->add_flag("--json", bopt.json, "print one JSON object");
  bdem->add_option("--bed", bopt.bed_path,
                   "a settled bed (checkpoint file): read when it exists (it must hold as many\n"
                   "grains), else settled and saved there. A large bed takes minutes to settle");
  BenchRenderOptions bropt;
  CLI::App* brender = bench->add_subcommand("render", "Render frames of the synthetic side camera (640 x 480, blur and noise) of a\n"
                                                      "dense flowing layer of 5 mm grains in the 5 m flume, on one thread.");
  brender->add_option("-n,--particles", bropt.particles, "grains in the layer")->capture_default_str()->check(CLI::Range(1, 10000000));
  brender->add_option("-f,--frames", bropt.frames, "frames per timed run")->capture_default_str()->check(CLI::Range(1, 1000000));
  brender->add_option("-r,--repeats", bropt.repeats, "timed runs (median reported)")->capture_default_str()->check(CLI::Range(1, 1000));
  brender->add_option("--exposure", bropt.exposure_s, "exposure [s], up to a frame (1/200 s); longer blurs more")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 1.0 / 200));
  brender->add_option("--png", bropt.png, "write one frame to this PNG file");
  brender->add_flag("--json", bropt.json, "print one JSON object");
  brender->add_option("--instruments-scene", bropt.instruments_scene,
                      "scene whose instruments' cost is measured against its DEM after the release;\n"
                      "default: the EX scene (data/scenes/ex.toml: 10,000 grains, 10 photo cells, 2 lasers,\n"
                      "2 cameras at 200 fps, about 2 minutes); \"demo\": the demo scene")
      ->check(CLI::ExistingFile | CLI::IsMember({"demo"}));
  brender->add_option("--instruments-frames", bropt.instruments_frames, "frame files of that run (flume run --frames)")
      ->capture_default_str()
      ->check(CLI::IsMember({"jpeg", "png", "none"}));
  brender->add_option("--instruments-run", bropt.instruments_run_s, "simulated seconds after the release for that")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  brender->add_flag("!--no-instruments", bropt.instruments, "skip the instruments' cost");
  BenchImportOptions biopt;
  CLI::App* bimp = bench->add_subcommand("import", "Import a synthesised lab export (EX's test.toml plus four photo cells,\n"
                                                   "16 channels at 10 kHz) and write its test file.");
  bimp->add_option("-m,--minutes", biopt.minutes, "minutes of log (up to a day)")->capture_default_str()->check(finite_in(1e-4, 1440));
  bimp->add_option("-r,--repeats", biopt.repeats, "timed imports (median reported)")->capture_default_str()->check(CLI::Range(1, 1000));
  bimp->add_flag("--json", biopt.json, "print one JSON object");

  if (const std::string word = unknown_subcommand(app, argc, argv); !word.empty()) {
    std::cerr << "flume: '" << word << "' is not a subcommand; `flume --help` lists them\n";
    return kUsage;
  }
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int rc = app.exit(e);
    return rc == 0 ? kOk : kUsage;
  }
  try {
    if (*run) {
      ropt.output = out_path;
      ropt.progress = !quiet;
      ropt.frames = parse_frame_format(run_frames, "--frames");
      Scene scene = scene_from(scene_path);
      if (!seed.empty()) scene.run.seed = *seed_from(seed);
      if (!instruments_from.empty()) ropt.instruments = load_lab_test(instruments_from).instruments;
      return run_scene(scene, ropt);
    }
    if (*imp) {
      require_file_target(import_out);
      const TestFile t = import_lab_export(import_dir);
      write_test_file(import_out, t);
      std::size_t samples = t.instruments.empty() ? 0 : t.instruments.front().time_s.size();
      std::printf("%s: imported test \"%s\" into %s: %zu instruments, %zu samples each, %zu camera(s), %zu raw files\n",
                  import_dir.c_str(), t.test.id.c_str(), import_out.c_str(), t.instruments.size(), samples,
                  t.frames.size(), t.raw.size());
      std::printf("%zu warning(s)\n", t.warnings.size());
      constexpr std::size_t kShown = 20;  // a log with thousands of faults must not flood the terminal
      for (std::size_t k = 0; k < std::min(kShown, t.warnings.size()); ++k)
        std::printf("  warning: %s\n", t.warnings[k].c_str());
      if (t.warnings.size() > kShown)
        std::printf("  ... and %zu more: flume inspect %s lists them all\n", t.warnings.size() - kShown, import_out.c_str());
      return kOk;
    }
    if (*insp) return inspect_test(inspect_path, inspect_json);
    if (*rep) {
      rpopt.progress = !replay_quiet;
      const ReplayResult r = replay(read_test_file(replay_path), rpopt);
      if (r.exit_code != kOk) return r.exit_code;
      std::printf("%s: arrival error RMS %.2f %%, max %.2f %% over %zu cells; %s/summary.json, %s/report.html\n",
                  replay_path.c_str(), r.comparison.arrival_rms_pct, r.comparison.arrival_max_pct,
                  r.comparison.cells.size(), rpopt.out_dir.c_str(), rpopt.out_dir.c_str());
      return kOk;
    }
    if (*chk) return check(check_path);
    if (*rnd)
      return render_run(render_run_path, render_camera, render_out, parse_frame_format(render_frames, "--frames")) > 0
                 ? kOk
                 : kIoError;
    if (*show) {
      std::cout << default_scene_text();
      return kOk;
    }
    if (*bdem) {
      bopt.liggghts = !no_lig;
      return bench_dem(bopt);
    }
    if (*brender) return bench_render(bropt);
    if (*bimp) return bench_import(biopt);
  } catch (const ImportError& e) {
    std::cerr << "flume import: " << e.what() << "\n";
    return kBadInput;
  } catch (const SceneError& e) {
    std::cerr << "flume: invalid scene: " << e.what() << "\n";
    return kBadInput;
  } catch (const h5::H5Error& e) {
    std::cerr << "flume: " << e.what() << "\n";
    return kIoError;
  } catch (const std::invalid_argument& e) {  // a declaration the instruments refuse (a camera's lens)
    std::cerr << "flume: invalid declaration: " << e.what() << "\n";
    return kBadInput;
  } catch (const std::exception& e) {
    std::cerr << "flume: " << e.what() << "\n";
    return kIoError;
  }
  return kUsage;
}
