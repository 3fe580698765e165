#pragma once
// Logged against emulated: the figures flume replay reports (summary.json) and calibration
// minimises. A replay is an ensemble (one emulated test per packing seed), so each figure comes
// with the ensemble's own spread.
#include <optional>
#include <string>
#include <vector>

#include "sensors/instruments.hpp"
#include "sensors/record.hpp"

namespace flume {

using Ensemble = std::vector<std::vector<InstrumentRecord>>;  // [member][instrument]

struct CellArrival {
  std::string id;
  double x_m = 0;
  double logged_s = 0;             // the logged signal's arrival (sensors/arrival.hpp), since release
  std::vector<double> emulated_s;  // each member's
  double mean_s = 0, spread_s = 0; // ensemble mean and standard deviation
  double error_pct = 0;            // |mean - logged| / logged travel time from release
  double spread_pct = 0;           // spread / logged travel time
};

struct LaserDepth {
  std::string id;
  double x_m = 0;
  double rmse_mm = 0;          // logged depth against the ensemble's mean depth, sample by sample
  double logged_max_mm = 0, emulated_max_mm = 0;
};

struct LoadPeak {
  std::string id;
  double logged_n = 0;             // peak of the load averaged over kPeakWindow_s
  std::vector<double> emulated_n;
  double mean_n = 0, spread_n = 0;
  double error_pct = 0, spread_pct = 0;
};

// Impact peaks are read from the load averaged over 10 ms: a single grain's spike (tens of
// microseconds) is noise to a load cell and to this comparison alike.
inline constexpr double kPeakWindow_s = 0.010;

struct Comparison {
  std::vector<CellArrival> cells;  // cells where the logged signal shows an arrival
  std::vector<std::string> cells_without_arrival;
  double arrival_rms_pct = 0, arrival_max_pct = 0;
  std::vector<LaserDepth> lasers;
  std::optional<LoadPeak> load;
};

// `logged` and each member hold records by instrument id; the declarations give each photo
// cell's circuit (for its threshold).
Comparison compare(const InstrumentSet& declared, const std::vector<InstrumentRecord>& logged, const Ensemble& ensemble);

// A signal averaged over the trailing window (samples evenly spaced in t; the first samples over
// what there is), and the peak of that.
std::vector<double> moving_average(const std::vector<double>& t_s, const std::vector<double>& v, double window_s);
double windowed_peak(const std::vector<double>& t_s, const std::vector<double>& v, double window_s);

}  // namespace flume
