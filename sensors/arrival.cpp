#include "sensors/arrival.hpp"

#include <cmath>
#include <limits>

namespace flume {

double photo_threshold_v(const PhotoCircuit& c) {
  const double g_open = c.steady_conductance_s(c.illuminance_open_lux);
  const double g_covered = c.steady_conductance_s(c.illuminance_covered_lux);
  return c.voltage_v(0.5 * (g_open + g_covered));
}

double photo_response_delay_s(const PhotoCircuit& c, double threshold_v) {
  // The conductance relaxes from G_open to G_covered with tau_to_dark; invert V(G) at the threshold.
  const double g_open = c.steady_conductance_s(c.illuminance_open_lux);
  const double g_covered = c.steady_conductance_s(c.illuminance_covered_lux);
  const double g_threshold = threshold_v / (c.supply_v - threshold_v) / c.fixed_resistor_ohm;
  return c.tau_to_dark_s * std::log((g_open - g_covered) / (g_threshold - g_covered));
}

double sustained_below_s(const std::vector<double>& t, const std::vector<double>& v, double threshold, double hold_s) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  if (t.size() < 2) return nan;
  const double dt = (t.back() - t.front()) / double(t.size() - 1);
  const std::size_t need = std::max<std::size_t>(1, std::size_t(std::llround(hold_s / dt)));
  std::size_t run = 0;
  for (std::size_t i = 0; i < v.size(); ++i) {
    run = v[i] < threshold ? run + 1 : 0;
    if (run >= need) return t[i + 1 - run];
  }
  return nan;
}

PhotoArrival photo_arrival(const PhotoCircuit& c, const std::vector<double>& t, const std::vector<double>& v,
                           double hold_s) {
  const double threshold = photo_threshold_v(c);
  PhotoArrival a;
  a.crossing_s = sustained_below_s(t, v, threshold, hold_s);
  a.delay_s = photo_response_delay_s(c, threshold);
  a.front_s = a.crossing_s - a.delay_s;
  return a;
}

}  // namespace flume
