#pragma once
// Ground-truth probes: what the simulation itself says is over an instrument, before any
// instrument model. A photo cell's truth is the number of grain centres in the column over
// its window; a laser's truth is the height of the highest grain centre in its footprint.
// Both read the state and never change it.
#include <string>
#include <vector>

#include "sim/state.hpp"

namespace flume {

enum class ProbeKind { ColumnCount, ColumnTop };

struct ColumnProbe {
  std::string id;
  ProbeKind kind = ProbeKind::ColumnCount;
  double x_m = 0, y_m = 0;     // centre of the window or spot, in the flume frame
  double half_width_m = 0;     // grain centres within this distance along and across count
};

// One sample of every probe: a count, or a top-centre height [m] (NaN when the column is empty).
// One pass over the grains serves all probes.
std::vector<double> sample_probes(const std::vector<ColumnProbe>& probes, const State& state);

// The first time from which `covered` holds for at least hold_s (a front, not a lone bouncing
// grain). Returns NaN if it never does. t must be increasing and evenly sampled.
double sustained_arrival_s(const std::vector<double>& t_s, const std::vector<double>& count, double hold_s);

}  // namespace flume
