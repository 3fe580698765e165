#include "tools/inspect.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <limits>
#include <sstream>

#include "sensors/declarations.hpp"
#include "tools/json.hpp"
#include "tools/runner.hpp"

namespace flume {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// The method, as inspect states it (sensors/arrival.hpp implements it).
const char* const kArrivalMethod =
    "threshold = the voltage at which the cell's conductance is midway between its steady open and covered "
    "values (the declared circuit); crossing = the first "
    "sample from which the signal stays below it for 5 ms; front = crossing - the circuit's modelled response "
    "delay (the time its noise-free signal takes to fall from open to the threshold after a step to covered)";

// The largest value and when it was reached (NaN when there is none).
std::pair<double, double> peak_of(const std::vector<double>& t, const std::vector<double>& v) {
  std::pair<double, double> best{kNaN, kNaN};
  for (std::size_t i = 0; i < v.size(); ++i)
    if (!(v[i] <= best.first)) best = {v[i], t[i]};
  return best;
}

std::string fixed(double v, int decimals) {
  if (std::isnan(v)) return "-";
  char s[32];
  std::snprintf(s, sizeof s, "%.*f", decimals, v);
  return s;
}



}  // namespace

TestSummary summarize(const TestFile& t) {
  TestSummary s;
  s.id = t.test.id, s.origin = t.origin, s.date = t.test.date, s.note = t.test.note;
  s.logger_rate_hz = t.test.instruments.logger.rate_hz;
  s.release_time_s = t.test.instruments.logger.release_time_s;
  s.warnings = t.warnings;
  s.from_s = t.instruments.empty() ? kNaN : std::numeric_limits<double>::infinity();
  s.to_s = -s.from_s;
  for (const InstrumentRecord& r : t.instruments) {
    InstrumentLine l{r.id, r.kind, r.unit, r.column, r.x_m, r.y_m, r.time_s.size(), kNaN, kNaN, kNaN};
    if (!r.time_s.empty()) {
      l.from_s = r.time_s.front(), l.to_s = r.time_s.back();
      if (r.time_s.size() > 1) l.rate_hz = double(r.time_s.size() - 1) / (l.to_s - l.from_s);
      s.from_s = std::min(s.from_s, l.from_s), s.to_s = std::max(s.to_s, l.to_s);
    }
    s.instruments.push_back(l);
    if (r.kind == "photo") {
      // The circuit as declared with this very instrument (its own declaration TOML).
      const PhotoCircuit c = parse_instruments(r.declaration, r.id + " (declaration)", false).photo.at(0).circuit;
      ArrivalLine a{r.id, r.x_m, c.voltage_v(c.steady_conductance_s(c.illuminance_open_lux)),
                    c.voltage_v(c.steady_conductance_s(c.illuminance_covered_lux)), photo_threshold_v(c),
                    photo_arrival(c, r.time_s, r.values)};
      s.arrivals.push_back(a);
    } else if (r.kind == "laser") {
      for (const auto& [name, depth] : r.derived)
        if (name == "depth_mm") {
          const auto [peak, at] = peak_of(r.time_s, depth);
          s.depths.push_back({r.id, r.x_m, peak, at});
        }
    } else if (r.kind == "load") {
      const auto [peak, at] = peak_of(r.time_s, r.values);
      s.loads.push_back({r.id, r.x_m, peak, at});
    }
  }
  std::stable_sort(s.arrivals.begin(), s.arrivals.end(), [](auto& a, auto& b) { return a.x_m < b.x_m; });
  for (std::size_t k = 1; k < s.arrivals.size(); ++k) {
    const ArrivalLine &a = s.arrivals[k - 1], &b = s.arrivals[k];
    const double dx = b.x_m - a.x_m, dt = b.arrival.front_s - a.arrival.front_s;
    if (dx > 0 && std::isfinite(dt)) s.velocities.push_back({a.id, b.id, dx, dt, dx / dt});
  }
  return s;
}

std::string summary_text(const TestSummary& s, const std::string& path) {
  std::ostringstream o;
  char line[256];
  o << path << ": " << s.origin << " test \"" << s.id << "\"" << (s.date.empty() ? "" : " of " + s.date) << "\n";
  if (!s.note.empty()) o << "  " << s.note << "\n";
  o << "\nInstruments: " << s.instruments.size() << " (logger " << fixed(s.logger_rate_hz, 0)
    << " Hz; the release at logger time " << fixed(s.release_time_s, 4) << " s)\n";
  std::snprintf(line, sizeof line, "  %-6s %-6s %-8s %-5s %7s %7s %9s %9s %9s %9s\n", "id", "kind", "column", "unit",
                "x_m", "y_m", "samples", "rate_hz", "from_s", "to_s");
  o << line;
  for (const InstrumentLine& l : s.instruments) {
    std::snprintf(line, sizeof line, "  %-6s %-6s %-8s %-5s %7.3f %7.3f %9zu %9s %9s %9s\n", l.id.c_str(), l.kind.c_str(),
                  l.column.c_str(), l.unit.c_str(), l.x_m, l.y_m, l.samples, fixed(l.rate_hz, 1).c_str(),
                  fixed(l.from_s, 4).c_str(), fixed(l.to_s, 4).c_str());
    o << line;
  }
  o << "Duration: " << fixed(s.to_s - s.from_s, 4) << " s, from " << fixed(s.from_s, 4) << " to " << fixed(s.to_s, 4)
    << " s since the release\n";

  o << "\nFront arrival at the photo cells\n  method: " << kArrivalMethod << "\n";
  std::snprintf(line, sizeof line, "  %-6s %7s %8s %10s %12s %11s %9s %9s\n", "id", "x_m", "open_V", "covered_V",
                "threshold_V", "crossing_s", "delay_s", "front_s");
  o << line;
  for (const ArrivalLine& a : s.arrivals) {
    std::snprintf(line, sizeof line, "  %-6s %7.3f %8.3f %10.3f %12.3f %11s %9s %9s\n", a.id.c_str(), a.x_m, a.open_v,
                  a.covered_v, a.threshold_v, fixed(a.arrival.crossing_s, 4).c_str(), fixed(a.arrival.delay_s, 4).c_str(),
                  fixed(a.arrival.front_s, 4).c_str());
    o << line;
  }
  o << "\nFront velocity between consecutive cells\n";
  for (const VelocityLine& v : s.velocities) {
    std::snprintf(line, sizeof line, "  %-6s -> %-6s %7.3f m in %8.4f s  %7.3f m/s\n", v.from.c_str(), v.to.c_str(),
                  v.distance_m, v.time_s, v.velocity_m_s);
    o << line;
  }
  o << "\nMaximum depth at each laser\n";
  for (const PeakLine& d : s.depths) {
    std::snprintf(line, sizeof line, "  %-6s x %.3f m  %8s mm at %s s\n", d.id.c_str(), d.x_m, fixed(d.peak, 1).c_str(),
                  fixed(d.at_s, 4).c_str());
    o << line;
  }
  if (!s.loads.empty()) o << "\nPeak load at each load cell\n";
  for (const PeakLine& d : s.loads) {
    std::snprintf(line, sizeof line, "  %-6s x %.3f m  %8s N at %s s\n", d.id.c_str(), d.x_m, fixed(d.peak, 2).c_str(),
                  fixed(d.at_s, 4).c_str());
    o << line;
  }
  o << "\nImport warnings: " << s.warnings.size() << "\n";
  for (const std::string& w : s.warnings) o << "  " << w << "\n";
  return o.str();
}

std::string summary_json(const TestSummary& s, const std::string& path) {
  std::ostringstream o;
  o << "{\"file\": " << json_string(path) << ", \"id\": " << json_string(s.id) << ", \"origin\": " << json_string(s.origin)
    << ", \"date\": " << json_string(s.date) << ", \"note\": " << json_string(s.note)
    << ", \"logger_rate_hz\": " << json_number(s.logger_rate_hz) << ", \"release_time_s\": " << json_number(s.release_time_s)
    << ", \"from_s\": " << json_number(s.from_s) << ", \"to_s\": " << json_number(s.to_s)
    << ", \"duration_s\": " << json_number(s.to_s - s.from_s) << ",\n \"instruments\": [";
  for (std::size_t k = 0; k < s.instruments.size(); ++k) {
    const InstrumentLine& l = s.instruments[k];
    o << (k ? ", " : "") << "{\"id\": " << json_string(l.id) << ", \"kind\": " << json_string(l.kind)
      << ", \"unit\": " << json_string(l.unit) << ", \"column\": " << json_string(l.column) << ", \"x_m\": " << json_number(l.x_m)
      << ", \"y_m\": " << json_number(l.y_m) << ", \"samples\": " << l.samples << ", \"rate_hz\": " << json_number(l.rate_hz)
      << ", \"from_s\": " << json_number(l.from_s) << ", \"to_s\": " << json_number(l.to_s) << "}";
  }
  o << "],\n \"arrival_method\": " << json_string(kArrivalMethod) << ",\n \"arrivals\": [";
  for (std::size_t k = 0; k < s.arrivals.size(); ++k) {
    const ArrivalLine& a = s.arrivals[k];
    o << (k ? ", " : "") << "{\"id\": " << json_string(a.id) << ", \"x_m\": " << json_number(a.x_m)
      << ", \"open_v\": " << json_number(a.open_v) << ", \"covered_v\": " << json_number(a.covered_v)
      << ", \"threshold_v\": " << json_number(a.threshold_v) << ", \"crossing_s\": " << json_number(a.arrival.crossing_s)
      << ", \"delay_s\": " << json_number(a.arrival.delay_s) << ", \"front_s\": " << json_number(a.arrival.front_s) << "}";
  }
  o << "],\n \"front_velocity\": [";
  for (std::size_t k = 0; k < s.velocities.size(); ++k) {
    const VelocityLine& v = s.velocities[k];
    o << (k ? ", " : "") << "{\"from\": " << json_string(v.from) << ", \"to\": " << json_string(v.to)
      << ", \"distance_m\": " << json_number(v.distance_m) << ", \"time_s\": " << json_number(v.time_s)
      << ", \"velocity_m_s\": " << json_number(v.velocity_m_s) << "}";
  }
  auto peaks = [&](const char* key, const char* value, const std::vector<PeakLine>& lines) {
    o << "],\n \"" << key << "\": [";
    for (std::size_t k = 0; k < lines.size(); ++k)
      o << (k ? ", " : "") << "{\"id\": " << json_string(lines[k].id) << ", \"x_m\": " << json_number(lines[k].x_m)
        << ", \"" << value << "\": " << json_number(lines[k].peak) << ", \"at_s\": " << json_number(lines[k].at_s) << "}";
  };
  peaks("max_depth", "depth_mm", s.depths);
  peaks("peak_load", "force_n", s.loads);
  o << "],\n \"warnings_count\": " << s.warnings.size() << ", \"warnings\": [";
  for (std::size_t k = 0; k < s.warnings.size(); ++k) o << (k ? ", " : "") << json_string(s.warnings[k]);
  o << "]}\n";
  return o.str();
}

int inspect_test(const std::string& path, bool json) {
  const TestSummary s = summarize(read_test_file(path, TestParts::no_raw_or_frames));
  std::cout << (json ? summary_json(s, path) : summary_text(s, path));
  return kOk;
}

}  // namespace flume
