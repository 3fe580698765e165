#pragma once
// `flume inspect TEST.h5`: what a test file holds, from its signals alone: the instruments, their
// rates and the duration; the front's arrival at each photo cell (sensors/arrival.hpp) and its
// velocity between consecutive cells; the deepest flow at each laser; the peak barrier load;
// the import's warnings.
#include <string>
#include <vector>

#include "data/test_file.hpp"
#include "sensors/arrival.hpp"

namespace flume {

struct InstrumentLine {
  std::string id, kind, unit, column;
  double x_m = 0, y_m = 0;
  std::size_t samples = 0;
  double rate_hz = 0, from_s = 0, to_s = 0;  // time since the release
};

struct ArrivalLine {
  std::string id;
  double x_m = 0;
  double open_v = 0, covered_v = 0, threshold_v = 0;  // the declared circuit's steady voltages
  PhotoArrival arrival{};
};

struct VelocityLine {
  std::string from, to;
  double distance_m = 0, time_s = 0, velocity_m_s = 0;
};

struct PeakLine {
  std::string id;
  double x_m = 0;
  double peak = 0, at_s = 0;  // laser: depth_mm; load cell: newtons
};

struct TestSummary {
  std::string id, origin, date, note;
  double logger_rate_hz = 0, release_time_s = 0;
  double from_s = 0, to_s = 0;  // the span of every instrument's record, since the release
  std::vector<InstrumentLine> instruments;
  std::vector<ArrivalLine> arrivals;      // in the order of x
  std::vector<VelocityLine> velocities;   // between consecutive cells along x, both with a front
  std::vector<PeakLine> depths, loads;
  std::vector<std::string> warnings;
};

TestSummary summarize(const TestFile& test);
std::string summary_text(const TestSummary& s, const std::string& path);
std::string summary_json(const TestSummary& s, const std::string& path);

// Reads the test file (all but its raw files and frames) and prints the summary; returns an exit code.
int inspect_test(const std::string& path, bool json);

}  // namespace flume
