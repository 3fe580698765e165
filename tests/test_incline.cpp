// A sphere on an inclined base. Theory (rigid sphere, Coulomb friction): it slides when
// tan(theta) > 3.5 mu, with a = g (sin - mu cos); otherwise it rolls without slip, with
// a = 5/7 g sin. The engine's acceleration, fitted over 0.2 s, must match within 1 %.
#include <catch2/catch.hpp>

#include "support.hpp"

using namespace flume;
using namespace flume::test;

namespace {

double measured_acceleration(double theta_deg, double mu) {
  const double r = 0.005, kn = 1e5, g = 9.81;
  Model m = bare_model(kn, 0.5, mu, r, r, 40);
  const double th = theta_deg * std::numbers::pi / 180.0;
  m.gravity_m_s2 = Vec3(g * std::sin(th), 0, -g * std::cos(th));
  m.walls.push_back(box_wall("base", WallRole::Base, Vec3(-10, -1, -1), Vec3(10, 1, 0)));
  // Start at the static overlap, so no normal bounce disturbs the fit.
  const double overlap = sphere_mass(r) * g * std::cos(th) / kn;
  State s = state_of(m, {Vec3(0, 0, r - overlap)}, {r});
  initialize(m, s);
  // Least-squares slope of v_x(t) after a short start-up.
  double st = 0, sv = 0, stt = 0, stv = 0;
  int n = 0;
  const int steps = int(0.2 / m.dt_s);
  for (int k = 0; k < steps; ++k) {
    step(m, s);
    if (k < steps / 10) continue;
    const double t = s.t_s, v = s.velocity_m_s(0).x();
    st += t, sv += v, stt += t * t, stv += t * v, ++n;
  }
  return (n * stv - st * sv) / (n * stt - st * st);
}

}  // namespace

TEST_CASE("a sphere slides down a steep incline at g(sin - mu cos)", "[incline]") {
  auto [theta, mu] = GENERATE(std::pair{30.0, 0.1}, std::pair{45.0, 0.2}, std::pair{20.0, 0.05});
  REQUIRE(std::tan(theta * std::numbers::pi / 180) > 3.5 * mu);
  const double th = theta * std::numbers::pi / 180;
  const double expected = 9.81 * (std::sin(th) - mu * std::cos(th));
  const double a = measured_acceleration(theta, mu);
  INFO("theta " << theta << " mu " << mu << ": a = " << a << " expected " << expected);
  CHECK(std::abs(a - expected) / expected < 0.01);
}

TEST_CASE("a sphere rolls down a gentle incline at 5/7 g sin", "[incline]") {
  auto [theta, mu] = GENERATE(std::pair{20.0, 0.5}, std::pair{10.0, 0.1}, std::pair{26.0, 0.7});
  REQUIRE(std::tan(theta * std::numbers::pi / 180) < 3.5 * mu);
  const double expected = 5.0 / 7.0 * 9.81 * std::sin(theta * std::numbers::pi / 180);
  const double a = measured_acceleration(theta, mu);
  INFO("theta " << theta << " mu " << mu << ": a = " << a << " expected " << expected);
  CHECK(std::abs(a - expected) / expected < 0.01);
}

TEST_CASE("a sphere just either side of tan(theta) = 3.5 mu: rolls at 0.95, slides at 1.05", "[incline]") {
  // At the boundary the two accelerations meet (5/7 g sin); 5 % either side they differ by 2 %,
  // so a friction cap a few per cent off puts the sphere on the wrong side or slides it at the
  // wrong rate. Rolling at 0.95 takes 95 % of the friction available.
  const double theta = 20.0, th = theta * std::numbers::pi / 180;
  const double tan_theta = std::tan(th), sin_theta = std::sin(th), cos_theta = std::cos(th);
  const double ratio = GENERATE(0.95, 1.05);  // tan(theta) / (3.5 mu)
  const double mu = tan_theta / (3.5 * ratio);
  const double expected = ratio < 1 ? 5.0 / 7.0 * 9.81 * sin_theta : 9.81 * (sin_theta - mu * cos_theta);
  const double a = measured_acceleration(theta, mu);
  INFO("tan(theta) / 3.5 mu = " << ratio << ", mu " << mu << ": a = " << a << " expected " << expected);
  CHECK(std::abs(a - expected) / expected < 0.01);
}
