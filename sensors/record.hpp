#pragma once
// One instrument's signal as the lab logs it, with what it was built from and, when emulated,
// the ground truth behind it. data/instrument_io.hpp stores it as one HDF5 group.
#include <string>
#include <utility>
#include <vector>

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

}  // namespace flume
