// The photoconductive cell chain (sensors/photo_cell): an analytic step response, and a replay of
// the independent LIGGGHTS example EX: its own grain counts over each cell (reference-probes.csv)
// through the chain its test.toml declares must give its logged voltages (logger.csv) up to the
// declared noise.
#include <catch2/catch.hpp>

#include <cmath>
#include <fstream>
#include <map>
#include <sstream>

#include "data/lab_test.hpp"
#include "sim/fill.hpp"

using namespace flume;

namespace {

// Columns of a CSV file with one header row (empty cells read as NaN).
std::map<std::string, std::vector<double>> read_csv(const std::string& path) {
  std::ifstream in(path);
  REQUIRE(in);
  std::string line;
  std::getline(in, line);
  std::vector<std::string> names;
  std::stringstream hs(line);
  for (std::string cell; std::getline(hs, cell, ',');) names.push_back(cell);
  std::map<std::string, std::vector<double>> cols;
  while (std::getline(in, line)) {
    std::stringstream ls(line);
    std::size_t c = 0;
    for (std::string cell; std::getline(ls, cell, ',') && c < names.size(); ++c)
      cols[names[c]].push_back(cell.empty() ? std::nan("") : std::stod(cell));
  }
  return cols;
}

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
  // Uncovering again: back to bright much faster (tau_to_light << tau_to_dark).
  double t_up = 0;
  while (cell.advance(c.illuminance_open_lux, dt) < v_half) t_up += dt;
  CHECK(t_up < 0.2 * t);
  // The NORP12 datasheet points the defaults come from.
  CHECK(1.0 / c.steady_conductance_s(1000) == Approx(400).epsilon(0.01));
  CHECK(1.0 / c.steady_conductance_s(10) == Approx(9000).epsilon(1e-12));
}

TEST_CASE("the photo-cell chain reproduces the logged EX voltages from its grain counts", "[sensors][photo][liggghts]") {
  const LabTest test = load_lab_test(ex_dir + "/test.toml");
  auto probes = read_csv(ex_dir + "/reference-probes.csv");
  auto logger = read_csv(ex_dir + "/logger.csv");
  const double dt = 1.0 / test.logger_rate_hz;
  // Probe row j is logged at release + j / rate (the example's convention).
  const std::size_t release_row = std::size_t(std::llround(test.release_time_s * test.logger_rate_hz));
  Rng rng(1);
  for (const LabSensor& s : test.sensors) {
    if (s.kind != SensorKind::Photo) continue;
    const std::vector<double>& count = probes[s.id + "_grains"];
    const std::vector<double>& logged = logger[s.column];
    REQUIRE(count.size() + release_row <= logged.size());
    PhotoCell cell(test.photo, test.photo.illuminance_open_lux);
    double sum = 0, sum2 = 0, quant_sum2 = 0;
    for (std::size_t j = 0; j < count.size(); ++j) {
      const double e = count[j] > 0 ? test.photo.illuminance_covered_lux : test.photo.illuminance_open_lux;
      const double v = cell.advance(e, dt);
      const double r = logged[release_row + j] - v;
      sum += r, sum2 += r * r;
      const double q = digitise_v(test.photo, v, rng) - v;  // our own noise model, for comparison
      quant_sum2 += q * q;
    }
    const double n = double(count.size());
    const double mean = sum / n, sd = std::sqrt(sum2 / n - mean * mean), ours = std::sqrt(quant_sum2 / n);
    INFO(s.id << ": residual mean " << mean * 1e3 << " mV, sd " << sd * 1e3 << " mV (declared noise "
              << test.photo.noise_v * 1e3 << " mV, our emulated noise " << ours * 1e3 << " mV)");
    CHECK(std::abs(mean) < 0.5e-3);
    CHECK(sd == Approx(test.photo.noise_v).epsilon(0.1));
    CHECK(ours == Approx(test.photo.noise_v).epsilon(0.1));
  }
}
