// An elastic, frictionless gas (e = 1, mu = 0) in a box, periodic in x and y and closed by
// elastic walls in z: velocity Verlet must keep the total energy (kinetic + spring) within a
// relative drift of 1e-4 over 1e5 steps. The error comes from the kinks of the force at first
// touch and at separation: a jump per collision whose size and sign depend on where in a step
// the contact starts, so the errors add up as a random walk.
//
// The worst error over 1e5 steps, measured: 9.6e-4 at t_c/20, the scenes' default step (not
// held to the spec); 2.2e-4 at t_c/50; 5.0e-5 at t_c/60, the coarsest step tried that meets the
// 1e-4 spec; 1.7e-5 at t_c/100, the step checked here. Over equal simulated times (0.02 to 0.2
// s) it falls from t_c/20 to t_c/400 as dt^1.6 to dt^1.8 by a least-squares fit, but the walk's
// realization changes with the step, so two runs do not give the order: from t_c/50 to t_c/100
// (1e5 steps each) the error fell 13-fold, from t_c/100 to t_c/200 not at all (1.6e-5). No
// ratio of runs is checked.
#include <catch2/catch.hpp>

#include "sim/fill.hpp"
#include "support.hpp"

using namespace flume;
using namespace flume::test;

namespace {

struct GasRun {
  double worst_error;
  std::int64_t contacts;
};

GasRun run_gas(double steps_per_contact) {
  const double r = 0.005, kn = 1e5, L = 0.1;
  Model m = bare_model(kn, 1.0, 0.0, r, r, steps_per_contact);
  m.periodic = {true, true, 0.0, L, 0.0, L};
  m.walls.push_back(box_wall("floor", WallRole::Base, Vec3(-1, -1, -1), Vec3(1, 1, 0)));
  m.walls.push_back(box_wall("lid", WallRole::Base, Vec3(-1, -1, L), Vec3(1, 1, L + 1)));
  // 343 grains on a jittered lattice with random velocities of about 1 m/s.
  Rng rng(42);
  std::vector<Vec3> x, v;
  std::vector<double> rad;
  for (int a = 0; a < 7; ++a)
    for (int b = 0; b < 7; ++b)
      for (int c = 0; c < 7; ++c) {
        x.push_back(Vec3((a + 0.5) * L / 7 + 0.002 * (rng.uniform() - 0.5), (b + 0.5) * L / 7,
                         (c + 0.5) * L / 7 + 0.002 * (rng.uniform() - 0.5)));
        v.push_back(Vec3(rng.uniform() - 0.5, rng.uniform() - 0.5, rng.uniform() - 0.5) * 2.0);
        rad.push_back(r);
      }
  State s = state_of(m, x, rad, v);
  initialize(m, s);
  const double e0 = energy(m, s).total_j();
  double worst = 0;
  std::int64_t contacts = 0;
  for (int k = 1; k <= 100000; ++k) {
    step(m, s);
    if (k % 1000 == 0) {
      worst = std::max(worst, std::abs(energy(m, s).total_j() - e0) / e0);
      for (std::size_t q = 0; q < s.contacts.pairs(); ++q) contacts += s.contacts.touching(q);
    }
  }
  return {worst, contacts};
}

}  // namespace

TEST_CASE("an elastic frictionless gas conserves energy", "[energy]") {
  const GasRun gas = run_gas(100);
  INFO("max relative energy error over 1e5 steps: " << gas.worst_error << " at dt = t_c/100; contacts seen "
       << gas.contacts);
  CHECK(gas.contacts > 100);  // the gas really collides
  CHECK(gas.worst_error < 1e-4);
}

TEST_CASE("the velocities at t are velocity Verlet's: a grain in free flight", "[energy]") {
  // The engine keeps the half-step velocities and reads those at t between them (State). In free
  // flight under gravity velocity Verlet is exact: v(t) = v0 + g t, and the spin stays as set.
  const double r = 0.005;
  Model m = bare_model(1e5, 0.5, 0.5, r, r, 40);
  m.gravity_m_s2 = Vec3(1.5, -0.5, -9.81);
  const Vec3 v0(1.0, 0.5, 2.0), w0(3.0, -2.0, 1.0);
  State s = state_of(m, {Vec3(0, 0, 1)}, {r}, {v0});
  s.set_angular_velocity(0, w0);
  initialize(m, s);
  CHECK(s.velocity_m_s(0) == v0);  // as set, to the bit: initialize() kicks forwards only
  CHECK(s.angular_velocity_rad_s(0) == w0);
  double worst_m_s = 0;
  for (int k = 1; k <= 1000; ++k) {
    step(m, s);
    const Vec3 expected = v0 + m.gravity_m_s2 * (double(k) * m.dt_s);
    worst_m_s = std::max(worst_m_s, (s.velocity_m_s(0) - expected).norm());
    CHECK(s.angular_velocity_rad_s(0) == w0);
  }
  // Half a kick off (the velocity at either half step) would be g dt / 2, about 1e-4 m/s here.
  INFO("worst velocity error " << worst_m_s << " m/s; g dt / 2 = " << 0.5 * m.gravity_m_s2.norm() * m.dt_s);
  CHECK(worst_m_s < 1e-12);
}
