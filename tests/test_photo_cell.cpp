// The photoconductive cell chain (sensors/photo_cell): an analytic step response, and a replay of
// the independent LIGGGHTS example EX: its own grain counts over each cell (reference-probes.csv)
// through the chain its test.toml declares must give its logged voltages (logger.csv) up to the
// declared noise.
#include <catch2/catch.hpp>

#include <cmath>

#include "data/lab_test.hpp"
#include "sensors/arrival.hpp"
#include "sensors/recorder.hpp"
#include "support.hpp"

using namespace flume;
using flume::test::read_csv;

namespace {

const std::string ex_dir = std::string(FLUME_SOURCE_DIR) + "/../shared/lab-examples/EX";

}  // namespace

TEST_CASE("a covered photo cell darkens with its first-order lag", "[sensors][photo]") {
  PhotoCircuit c;  // NORP12 defaults
  PhotoCell cell(c, c.illuminance_open_lux);
  const double g_open = c.steady_conductance_s(c.illuminance_open_lux);
  const double g_dark = c.steady_conductance_s(c.illuminance_covered_lux);
  const double v_open = c.voltage_v(g_open), v_dark = c.voltage_v(g_dark);
  // Threshold halfway in voltage; its conductance, and the analytic crossing time of the lag.
  const double v_half = 0.5 * (v_open + v_dark);
  const double g_half = 1.0 / (c.supply_v * c.fixed_resistor_ohm / v_half - c.fixed_resistor_ohm);
  const double t_expected = -c.tau_to_dark_s * std::log((g_half - g_dark) / (g_open - g_dark));
  const double dt = 1e-4;  // a 10 kHz logger
  double t = 0;
  while (cell.advance(c.illuminance_covered_lux, dt) > v_half) t += dt;
  t += dt;  // the sample at which it is below
  INFO("crossing after " << t << " s, analytic " << t_expected << " s");
  CHECK(std::abs(t - t_expected) <= dt);
  CHECK(photo_response_delay_s(c, v_half) == Approx(t_expected).epsilon(1e-12));
  // The arrival threshold: the conductance midway, reached after tau_to_dark ln 2.
  const double v_mid_g = c.voltage_v(0.5 * (g_open + g_dark));
  CHECK(photo_threshold_v(c) == Approx(v_mid_g).epsilon(1e-12));
  CHECK(photo_response_delay_s(c, v_mid_g) == Approx(c.tau_to_dark_s * std::log(2.0)).epsilon(1e-12));
  // Uncovering again: back to bright much faster (tau_to_light << tau_to_dark).
  double t_up = 0;
  while (cell.advance(c.illuminance_open_lux, dt) < v_half) t_up += dt;
  CHECK(t_up < 0.2 * t);
  // The NORP12 datasheet points the defaults come from.
  CHECK(1.0 / c.steady_conductance_s(1000) == Approx(400).epsilon(0.01));
  CHECK(1.0 / c.steady_conductance_s(10) == Approx(9000).epsilon(1e-12));
}

TEST_CASE("the emulated photo cells reproduce the logged EX voltages from LIGGGHTS' grain counts", "[sensors][photo][liggghts]") {
  // EX's logger was emulated from the independent run's grain counts (reference-probes.csv) with
  // the declared circuit. Feeding the same counts through our chain must give the logged
  // voltages up to the logger's noise: any error in the lags, the divider or the ADC shows.
  const LabTest test = load_lab_test(ex_dir + "/test.toml");
  auto probes = read_csv(ex_dir + "/reference-probes.csv");
  auto logger = read_csv(ex_dir + "/logger.csv");
  const InstrumentSet& set = test.instruments;
  REQUIRE(set.photo.size() == 10);
  SampledChannels truth;
  truth.rate_hz = set.logger.rate_hz;
  truth.t_s = probes["t_s"];
  for (const PhotoDecl& p : set.photo) {
    std::vector<double> shade;
    for (double n : probes[p.id + "_grains"]) shade.push_back(n > 0 ? 1.0 : 0.0);  // the declared shading rule
    truth.names.insert(truth.names.end(), {p.id + "/shade", p.id + "/count"});
    truth.values.push_back(shade);
    truth.values.push_back(probes[p.id + "_grains"]);
  }
  InstrumentSet photo_only = set;
  photo_only.lasers.clear(), photo_only.loads.clear();
  const std::vector<InstrumentRecord> emulated = emulate(photo_only, truth, 1);
  // Probe row j is logged at release + j / rate (the example's convention).
  const std::size_t release_row = std::size_t(std::llround(set.logger.release_time_s * set.logger.rate_hz));
  for (const InstrumentRecord& r : emulated) {
    const PhotoDecl& p = *std::find_if(set.photo.begin(), set.photo.end(), [&](auto& d) { return d.id == r.id; });
    const std::vector<double>& logged = logger[p.column];
    REQUIRE(r.values.size() + release_row <= logged.size());
    // Noise-free chain for the residual; the emulated signal for its own noise.
    PhotoCell cell(p.circuit, p.circuit.illuminance_open_lux);
    double sum = 0, sum2 = 0, ours2 = 0;
    for (std::size_t j = 0; j < r.values.size(); ++j) {
      const double shade = truth.channel(p.id + "/shade")[j];
      const double e = p.circuit.illuminance_open_lux + (p.circuit.illuminance_covered_lux - p.circuit.illuminance_open_lux) * shade;
      const double v = cell.advance(e, 1.0 / set.logger.rate_hz);
      const double res = logged[release_row + j] - v;
      sum += res, sum2 += res * res;
      ours2 += (r.values[j] - v) * (r.values[j] - v);
    }
    const double n = double(r.values.size());
    const double mean = sum / n, sd = std::sqrt(sum2 / n - mean * mean), ours = std::sqrt(ours2 / n);
    INFO(r.id << ": residual mean " << mean * 1e3 << " mV, sd " << sd * 1e3 << " mV (declared noise "
              << p.circuit.noise_v * 1e3 << " mV, our emulated noise " << ours * 1e3 << " mV)");
    CHECK(std::abs(mean) < 0.5e-3);
    CHECK(sd == Approx(p.circuit.noise_v).epsilon(0.1));
    CHECK(ours == Approx(p.circuit.noise_v).epsilon(0.1));
  }
}
