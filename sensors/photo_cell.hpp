#pragma once
// A photoconductive (CdS) cell in the channel base, as the lab wires it: the grains over the
// window set the illuminance; the cell's steady resistance is R = R10 (E / 10 lux)^-gamma; its
// conductance follows with first-order lags (faster to light than to dark); the cell and a fixed
// resistor divide the supply and the logger reads the voltage across the resistor.
// ADC quantisation and noise are applied separately (digitise), so the chain can be checked
// stage by stage.
#include <cstdint>

namespace flume {

// Defaults: Silonex NORP12 datasheet (400 ohm at 1000 lux, 9 kohm at 10 lux, so gamma = 0.676;
// rise 2.8 ms, decay 48 ms) and the lab's circuit of ../shared/lab-export/FORMAT.md. A test's
// [photo] table overrides them.
struct PhotoCircuit {
  double supply_v = 5.0;
  double fixed_resistor_ohm = 10000;
  double cell_ohm_at_10_lux = 9000;
  double cell_gamma = 0.676;
  double illuminance_open_lux = 800;
  double illuminance_covered_lux = 1.0;
  double tau_to_light_s = 0.0028;
  double tau_to_dark_s = 0.048;
  double noise_v = 0.003;
  int adc_bits = 16;
  double adc_range_v = 10.0;

  double steady_conductance_s(double illuminance_lux) const;  // [siemens]
  double voltage_v(double conductance_s) const;               // across the fixed resistor
};

class PhotoCell {
 public:
  // Starts in equilibrium at the given illuminance.
  PhotoCell(const PhotoCircuit& circuit, double illuminance_lux);
  // Advances the cell by dt at a constant illuminance; returns the (noise-free) output voltage.
  double advance(double illuminance_lux, double dt_s);
  double voltage_v() const { return circuit_.voltage_v(conductance_s_); }

 private:
  PhotoCircuit circuit_;
  double conductance_s_;
};

// The logger's reading of a voltage: Gaussian noise (noise_v times a standard normal number),
// then the ADC's clipping and quantisation.
double digitise_v(const PhotoCircuit& circuit, double volts, double standard_normal);

}  // namespace flume
