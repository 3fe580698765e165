#pragma once
// Front arrival at a photo cell, from its signal alone, by one documented method used alike on
// logged and emulated signals (flume inspect, flume replay, the tests):
//   the threshold is the midpoint of the cell's open and covered steady voltages (50 % of the
//   swing); the crossing is the first sample from which the signal stays below it for hold_s
//   (5 ms by default); the front arrived one modelled response delay earlier.
// A lone grain bouncing over the cell darkens it for a millisecond or two, far too short to
// pull a CdS cell (tau_to_dark ~ 15-50 ms) across the midpoint, and it must then hold for 5 ms.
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
