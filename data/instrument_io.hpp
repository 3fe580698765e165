#pragma once
// One HDF5 group per instrument, the same for a measured test (flume import) and an emulated one
// (flume run, flume replay): /instruments/<id>/ with the time, the values, the unit, the
// declaration it was built from and, for emulated instruments, the ground truth. The layout is
// documented in data/FORMAT.md.
#include <string>
#include <utility>
#include <vector>

#include "data/h5.hpp"

namespace flume {

using NamedSeries = std::vector<std::pair<std::string, std::vector<double>>>;
using NamedValues = std::vector<std::pair<std::string, double>>;

struct InstrumentRecord {
  std::string id;
  std::string kind;         // "photo" | "laser" | "load" | "camera"
  std::string unit;         // of `values`: "V", "mm", "N"
  std::string column;       // the logger column it is (or would be) logged in
  double x_m = 0, y_m = 0;  // where it stands, flume frame
  std::string declaration;  // the TOML it was built from
  std::vector<double> time_s, values;  // time since release
  NamedSeries derived;      // further series on the same clock, e.g. depth_mm of a laser
  NamedSeries truth;        // ground truth on the same clock (emulated instruments only)
  NamedValues truth_values; // scalar ground truth, e.g. front_arrival_s
};

void write_instrument(const h5::Group& instruments, const InstrumentRecord& r);
InstrumentRecord read_instrument(const h5::Group& instruments, const std::string& id);
std::vector<InstrumentRecord> read_instruments(const h5::Group& instruments);

}  // namespace flume
