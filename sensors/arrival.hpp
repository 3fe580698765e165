#pragma once
// Front arrival at a photo cell, from its signal alone, by one documented method used alike on
// logged and emulated signals (flume inspect, flume replay, the tests):
//   the threshold is the voltage at which the cell's conductance lies midway between its open and
//   covered steady values; the crossing is the first sample from which the signal stays below it
//   for hold_s (5 ms by default); the front arrived one modelled response delay earlier (for a
//   step, tau_to_dark ln 2).
// Why the conductance and not the voltage midpoint: the divider's output saturates near the
// supply while the cell is lit, so the voltage midpoint is reached only after ~95 % of the decay
// (about 3 tau_to_dark of unbroken cover, 45 ms for EX's cells) and misses all but a dense body
// of flow; the conductance midpoint needs tau_to_dark ln 2 (10 ms). A lone grain bouncing over
// the cell darkens it for a millisecond or two: too short to get there, and it must then hold.
#include <vector>

#include "sensors/photo_cell.hpp"

namespace flume {

inline constexpr double kArrivalHold_s = 0.005;

double photo_threshold_v(const PhotoCircuit& c);

// Time from a step open -> covered until the noise-free signal crosses `threshold_v`.
double photo_response_delay_s(const PhotoCircuit& c, double threshold_v);

// The first t[i] from which `below` holds for hold_s (NaN if never). t: increasing, evenly sampled.
double sustained_below_s(const std::vector<double>& t_s, const std::vector<double>& v, double threshold,
                         double hold_s = kArrivalHold_s);

struct PhotoArrival {
  double crossing_s;  // the signal's sustained threshold crossing
  double delay_s;     // the cell's modelled response delay
  double front_s;     // crossing - delay: the front's arrival over the cell
};
PhotoArrival photo_arrival(const PhotoCircuit& c, const std::vector<double>& t_s, const std::vector<double>& v_v,
                           double hold_s = kArrivalHold_s);

}  // namespace flume
