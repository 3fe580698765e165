#include "sensors/photo_cell.hpp"

#include <algorithm>
#include <cmath>

namespace flume {

double PhotoCircuit::steady_conductance_s(double e_lux) const {
  return 1.0 / (cell_ohm_at_10_lux * std::pow(e_lux / 10.0, -cell_gamma));
}

double PhotoCircuit::voltage_v(double g) const {
  return supply_v * fixed_resistor_ohm / (fixed_resistor_ohm + 1.0 / g);
}

PhotoCell::PhotoCell(const PhotoCircuit& c, double e_lux) : circuit_(c), conductance_s_(c.steady_conductance_s(e_lux)) {}

double PhotoCell::advance(double e_lux, double dt_s) {
  const double target = circuit_.steady_conductance_s(e_lux);
  // Exact solution of the first-order lag over dt; brightening (rising conductance) is faster.
  const double tau = target > conductance_s_ ? circuit_.tau_to_light_s : circuit_.tau_to_dark_s;
  conductance_s_ += (target - conductance_s_) * (1.0 - std::exp(-dt_s / tau));
  return voltage_v();
}

double digitise_v(const PhotoCircuit& c, double volts, double gauss) {
  const double lsb = c.adc_range_v / double(1ull << c.adc_bits);
  const double v = std::clamp(volts + c.noise_v * gauss, 0.0, c.adc_range_v - lsb);
  return std::round(v / lsb) * lsb;
}

}  // namespace flume
