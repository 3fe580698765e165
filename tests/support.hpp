#pragma once
// Helpers shared by the tests: small hand-built models for single-contact experiments.
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <numbers>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "sensors/arrival.hpp"
#include "sim/diagnostics.hpp"
#include "sim/fill.hpp"
#include "sim/model.hpp"
#include "sim/state.hpp"
#include "sim/step.hpp"

#include <unistd.h>

namespace flume::test {

constexpr double rho = 2650.0;

// This process's scratch folder, removed when it ends. It is named after the process, so that
// suites run side by side (two clones, or ctest -j) never write into each other's files.
inline const std::filesystem::path& scratch_dir() {
  static const struct Scratch {
    std::filesystem::path dir =
        std::filesystem::temp_directory_path() / ("flume-test-" + std::to_string(::getpid()));
    Scratch() { std::filesystem::create_directories(dir); }
    ~Scratch() {
      std::error_code ec;
      std::filesystem::remove_all(dir, ec);
    }
  } s;
  return s.dir;
}

inline double sphere_mass(double r) { return rho * 4.0 / 3.0 * std::numbers::pi * r * r * r; }

// Equal to the bit (NaN, "no grain under the laser", equals itself here).
inline bool same_bits(const std::vector<double>& a, const std::vector<double>& b) {
  return a.size() == b.size() && (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(double)) == 0);
}

// A model with no walls and no gravity; the same law for grain-grain and grain-wall contacts,
// damping from restitution e, and dt = shortest contact / steps_per_contact.
inline Model bare_model(double kn, double e, double mu, double r_min, double r_max, double steps_per_contact) {
  ContactSpec c;
  c.kn_n_per_m = kn;
  c.kt_over_kn = 2.0 / 7.0;
  c.damping = DampingMode::Restitution;
  c.restitution = e;
  c.friction_particle = c.friction_wall = mu;
  Model m;
  m.source = "test";
  m.grain_grain = make_law(c, false);
  m.grain_wall = make_law(c, true);
  m.density_kg_m3 = rho;
  m.r_min_m = r_min;
  m.r_max_m = r_max;
  m.skin_m = 0.2 * r_max;
  const double zeta = 0.5 * m.grain_grain.two_zeta;
  m.contact_duration_min_s = clamped_contact_duration_s(kn, 0.5 * sphere_mass(r_min), zeta);
  m.dt_s = m.contact_duration_min_s / steps_per_contact;
  return m;
}

inline Wall box_wall(const char* name, WallRole role, Vec3 lo, Vec3 hi) {
  Wall w;
  w.name = name;
  w.role = role;
  w.lo = lo;
  w.hi = hi;
  return w;
}

inline State state_of(const Model& m, std::vector<Vec3> x, std::vector<double> r, std::vector<Vec3> v = {}) {
  State s = make_state(m, x, r);
  for (std::size_t p = 0; p < v.size(); ++p) s.set_velocity(Index(p), v[p]);
  return s;
}

// A damped, frictional heap of grains of two sizes, periodic in x and y, settling on a floor under a
// tilted gravity: springs build up, pairs cross the periodic boundary and the thread boundary, and
// the grains go from flying about to almost at rest. 16 layers of per_side^2 grains (400 for 5).
struct Heap {
  Model model;
  std::vector<Vec3> x, v;
  std::vector<double> r;
  State state() const { return state_of(model, x, r, v); }
};

inline Heap settling_heap(int per_side = 5) {
  const double L = 0.012 * per_side;
  Heap h{bare_model(1e5, 0.5, 0.5, 0.004, 0.006, 20), {}, {}, {}};
  h.model.periodic = {true, true, 0.0, L, 0.0, L};
  h.model.gravity_m_s2 = Vec3(2.0, 0.0, -9.81);
  h.model.walls.push_back(box_wall("floor", WallRole::Base, Vec3(-1, -1, -1), Vec3(1, 1, 0)));
  Rng rng(7);
  for (int k = 0; k < 16 * per_side * per_side; ++k) {
    const int a = k % per_side, b = (k / per_side) % per_side, c = k / (per_side * per_side);
    h.x.push_back(Vec3((a + 0.5) * L / per_side, (b + 0.5) * L / per_side, 0.007 + 0.0125 * c) +
                  0.002 * Vec3(rng.uniform() - 0.5, rng.uniform() - 0.5, rng.uniform() - 0.5));
    h.v.push_back(0.3 * Vec3(rng.uniform() - 0.5, rng.uniform() - 0.5, rng.uniform() - 0.5));
    h.r.push_back(k % 2 ? 0.006 : 0.004);
  }
  return h;
}

// Index of the grain with stable id `id` (grains are re-sorted at neighbour rebuilds).
inline Index find_grain(const State& s, GrainId id) {
  for (std::size_t p = 0; p < s.size(); ++p)
    if (s.id[p] == id) return Index(p);
  return -1;
}

// How far a photo cell's noise can move its threshold crossing: 4 sigma of noise over the slope
// of the darkening signal at the threshold, dV/dt = dV/dG dG/dt of the first-order lag.
inline double crossing_jitter_s(const PhotoCircuit& c) {
  const double v_th = photo_threshold_v(c), rg_th = v_th / (c.supply_v - v_th);
  const double g_th = rg_th / c.fixed_resistor_ohm, g_covered = c.steady_conductance_s(c.illuminance_covered_lux);
  const double slope_v_s = c.supply_v * c.fixed_resistor_ohm / std::pow(1 + rg_th, 2) * (g_th - g_covered) / c.tau_to_dark_s;
  return 4 * c.noise_v / slope_v_s;
}

// Columns of a CSV file with one header row (empty cells read as NaN).
inline std::map<std::string, std::vector<double>> read_csv(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + ": cannot read");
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

}  // namespace flume::test
