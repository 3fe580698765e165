// Single normal impacts against the analytic solution of the clamped linear spring-dashpot:
// the measured restitution must match e within 1 %, the contact duration the analytic value
// within 2 %, for grain-grain and grain-wall impacts.
#include <catch2/catch.hpp>
#include <omp.h>

#include <limits>

#include "sim/diagnostics.hpp"
#include "sim/fill.hpp"
#include "sim/neighbors.hpp"
#include "sim/team.hpp"

#include "support.hpp"

using namespace flume;
using namespace flume::test;

namespace {

struct Impact {
  double restitution, duration_s;
};

// Runs until the contact has ended; returns the measured rebound ratio and the contact time.
Impact run_impact(const Model& m, State& s, Index a, int b_or_wall, double v_in) {
  initialize(m, s);
  int touching_steps = 0;
  bool touched = false;
  for (int it = 0; it < 200000; ++it) {
    step(m, s);
    // In contact while a force acts on grain 0: the force at t is what kicks its half-step
    // velocity before t on to the one after (there is no gravity here). The clamped law's force
    // ends before the overlap does, so the overlap would not tell.
    const Index g = find_grain(s, 0);
    const bool touching = s.v_half_m_s[g] != s.v_half_prev_m_s[g];
    if (touching) touched = true, ++touching_steps;
    if (touched && !touching) break;
  }
  (void)a, (void)b_or_wall;
  const Index g0 = find_grain(s, 0);
  double v_out;
  if (s.size() == 2) v_out = (s.velocity_m_s(find_grain(s, 1)) - s.velocity_m_s(g0)).x();  // relative, separating
  else v_out = s.velocity_m_s(g0).z();
  return {v_out / v_in, touching_steps * m.dt_s};
}

// The law of the LIGGGHTS reference runs (tools/liggghts/README.md): 5 mm grains, rho 2650, kn 1e8
// N/m, kt = 2/7 kn, gamma from the textbook e = 0.5 formula, dt 1e-7 s, no gravity; friction mu.
Model liggghts_reference_model(double mu) {
  const double r = 0.0025, kn = 1e8;
  const double zeta = -std::log(0.5) / std::sqrt(std::numbers::pi * std::numbers::pi + std::log(0.5) * std::log(0.5));
  ContactSpec c;
  c.kn_n_per_m = kn;
  c.kt_over_kn = 2.0 / 7.0;
  c.damping = DampingMode::FixedGamma;
  c.gamma_n_particle_per_s = 2 * zeta * std::sqrt(kn / (0.5 * sphere_mass(r)));
  c.gamma_n_wall_per_s = 2 * zeta * std::sqrt(kn / sphere_mass(r));
  c.friction_particle = c.friction_wall = mu;
  Model m = bare_model(kn, 0.5, mu, r, r, 20);
  m.grain_grain = make_law(c, false);
  m.grain_wall = make_law(c, true);
  m.dt_s = 1e-7;
  return m;
}

}  // namespace

TEST_CASE("grain-grain normal impact: restitution and contact duration", "[contact]") {
  const double e = GENERATE(0.3, 0.5, 0.9);
  const double r = 0.005, kn = 1e5, v0 = 0.5;
  Model m = bare_model(kn, e, 0.5, r, r, 200);
  State s = state_of(m, {Vec3(0, 0, 0), Vec3(2 * r + 1e-4, 0, 0)}, {r, r}, {Vec3(v0, 0, 0), Vec3(-v0, 0, 0)});
  Impact got = run_impact(m, s, 0, 1, 2 * v0);
  const double m_eff = 0.5 * sphere_mass(r);
  const double t_c = clamped_contact_duration_s(kn, m_eff, zeta_for_restitution(e));
  INFO("e = " << e << ", measured " << got.restitution << "; t_c analytic " << t_c << " s, measured "
              << got.duration_s << " s");
  CHECK(std::abs(got.restitution - e) / e < 0.01);
  CHECK(std::abs(got.duration_s - t_c) / t_c < 0.02);
}

TEST_CASE("grain-wall normal impact: restitution and contact duration", "[contact]") {
  const double e = GENERATE(0.3, 0.5, 0.9);
  const double r = 0.005, kn = 1e5, v0 = 0.8;
  Model m = bare_model(kn, e, 0.5, r, r, 200);
  m.walls.push_back(box_wall("base", WallRole::Base, Vec3(-1, -1, -1), Vec3(1, 1, 0)));
  State s = state_of(m, {Vec3(0, 0, r + 1e-4)}, {r}, {Vec3(0, 0, -v0)});
  Impact got = run_impact(m, s, 0, -1, v0);
  const double t_c = clamped_contact_duration_s(kn, sphere_mass(r), zeta_for_restitution(e));
  INFO("e = " << e << ", measured " << got.restitution << "; t_c analytic " << t_c << " s, measured "
              << got.duration_s << " s");
  CHECK(std::abs(got.restitution - e) / e < 0.01);
  CHECK(std::abs(got.duration_s - t_c) / t_c < 0.02);
}

TEST_CASE("restitution holds for unequal grains when damping follows from e", "[contact]") {
  // The dashpot scales with sqrt(m_eff), so a 9 mm grain hitting an 11 mm one still gives e.
  const double e = 0.5, kn = 1e6, v0 = 1.0;
  Model m = bare_model(kn, e, 0.5, 0.0045, 0.0055, 200);
  State s = state_of(m, {Vec3(0, 0, 0), Vec3(0.0101, 0, 0)}, {0.0045, 0.0055}, {Vec3(v0, 0, 0), Vec3(0, 0, 0)});
  Impact got = run_impact(m, s, 0, 1, v0);
  CHECK(std::abs(got.restitution - e) / e < 0.01);
}

TEST_CASE("the restitution at the model's step converges to the law's, to first order in the step", "[contact]") {
  // restitution_at_step (sim/diagnostics.hpp), which `flume check` reports: the dashpot sees
  // half-step velocities, so the error shrinks as the step does, tenfold for a tenfold step.
  const double e = GENERATE(0.3, 0.5);
  const bool wall = GENERATE(false, true);
  auto error_at = [&](double steps_per_contact) {
    const Model m = bare_model(1e5, e, 0.5, 0.005, 0.005, steps_per_contact);
    CHECK(restitution_as_dt_to_zero(m, wall) == Approx(e).epsilon(1e-9));
    return restitution_at_step(m, wall) - e;
  };
  const double coarse = error_at(20), fine = error_at(200);
  INFO("e = " << e << (wall ? ", grain-wall" : ", grain-grain") << ": off by " << coarse << " at 20 steps per contact, "
              << fine << " at 200");
  CHECK(std::abs(fine) / e < 0.01);
  CHECK(coarse / fine > 5);  // first order: 10; the same sign
  CHECK(coarse / fine < 20);
}

TEST_CASE("the analytic clamped law: restitution inverts, and damping shortens the contact", "[contact]") {
  for (double e : {0.15, 0.3, 0.5, 0.7, 0.9, 1.0}) CHECK(clamped_restitution(zeta_for_restitution(e)) == Approx(e).epsilon(1e-9));
  CHECK_THROWS(zeta_for_restitution(0.1));
  // Undamped: half a period pi/w0. Damped: the force returns to zero before the overlap does.
  const double kn = 1e6, m = 1e-3;
  CHECK(clamped_contact_duration_s(kn, m, 0.0) == Approx(std::numbers::pi / std::sqrt(kn / m)).epsilon(1e-12));
  CHECK(clamped_contact_duration_s(kn, m, 0.3) < std::numbers::pi / (std::sqrt(kn / m) * std::sqrt(1 - 0.09)));
  // Independent reference: m x'' = -k x - c x' (x the overlap, c = 2 zeta sqrt(k m), as in
  // ContactLaw) integrated by RK4 in units m = k = 1 (so omega0 = 1) from x = 0, x' = 1, until the
  // force k x + c x' returns to zero (the no-pull clamp ends the contact there, not at x = 0); the
  // last step is cut by bisection to land on that zero. RK4's error at h = 1e-4, of order h^4, is
  // far below the 1e-6 asked (the two agree to ~1e-14).
  struct Reference {
    double restitution, omega0_duration;
  };
  auto integrate = [](double zeta) {
    const double c = 2 * zeta, h = 1e-4;
    auto rk4 = [c](double x, double v, double dt, double& x_out, double& v_out) {
      auto acc = [c](double x, double v) { return -x - c * v; };
      const double k1x = v, k1v = acc(x, v);
      const double k2x = v + 0.5 * dt * k1v, k2v = acc(x + 0.5 * dt * k1x, v + 0.5 * dt * k1v);
      const double k3x = v + 0.5 * dt * k2v, k3v = acc(x + 0.5 * dt * k2x, v + 0.5 * dt * k2v);
      const double k4x = v + dt * k3v, k4v = acc(x + dt * k3x, v + dt * k3v);
      x_out = x + dt / 6 * (k1x + 2 * k2x + 2 * k3x + k4x);
      v_out = v + dt / 6 * (k1v + 2 * k2v + 2 * k3v + k4v);
    };
    double x = 0, v = 1, t = 0, x1, v1;
    for (rk4(x, v, h, x1, v1); x1 + c * v1 > 0; rk4(x, v, h, x1, v1)) x = x1, v = v1, t += h;
    double lo = 0, hi = h;  // the force's zero lies within this last step
    for (int it = 0; it < 60; ++it) {
      const double mid = 0.5 * (lo + hi);
      rk4(x, v, mid, x1, v1);
      (x1 + c * v1 > 0 ? lo : hi) = mid;
    }
    rk4(x, v, lo, x1, v1);
    return Reference{-v1, t + lo};
  };
  for (double zeta : {0.05, 0.25528, 0.5}) {
    const Reference ref = integrate(zeta);
    const double omega0_duration = clamped_contact_duration_s(kn, m, zeta) * std::sqrt(kn / m);
    INFO("zeta " << zeta << ": e " << clamped_restitution(zeta) << ", RK4 minus analytic " << ref.restitution - clamped_restitution(zeta)
                 << "; omega0 t_c " << omega0_duration << ", RK4 minus analytic " << ref.omega0_duration - omega0_duration);
    CHECK(std::abs(clamped_restitution(zeta) - ref.restitution) < 1e-6);
    CHECK(std::abs(omega0_duration - ref.omega0_duration) < 1e-6);
  }
  // The reference itself against known values of this law: zeta = 0.25528 gives e ~ 0.5, omega0 t_c ~ 2.715289.
  CHECK(std::abs(integrate(0.25528).restitution - 0.5) < 1e-4);
  CHECK(std::abs(integrate(0.25528).omega0_duration - 2.715289) < 1e-5);
}

TEST_CASE("single impacts match LIGGGHTS 3.8 with its own gamma and time step", "[contact][liggghts]") {
  // Reference values measured with LIGGGHTS 3.8.0 (Debian liggghts; hooke/stiffness, tangential
  // history, limitForce on, tangential_damping off), head-on impacts: see tools/liggghts/README.md.
  // The clamp and the finite step move e away from 0.5; the same law must land on the same values.
  // The dashpot sees half-step velocities, so at ~29 steps per contact e depends on the phase at
  // which the contact starts: the gaps below are LIGGGHTS' own initial ones.
  const double r = 0.0025;
  Model m = liggghts_reference_model(0.7);
  SECTION("grain-grain") {
    State s = state_of(m, {Vec3(0.0474, 0.1, 0.05), Vec3(0.0526, 0.1, 0.05)}, {r, r},
                       {Vec3(0.5, 0, 0), Vec3(-0.5, 0, 0)});
    const double e = run_impact(m, s, 0, 1, 1.0).restitution;
    INFO("flume-twin " << e << ", LIGGGHTS 0.534920");
    CHECK(e == Approx(0.534920).epsilon(1e-5));
  }
  SECTION("grain-wall") {
    m.walls.push_back(box_wall("base", WallRole::Base, Vec3(-1, -1, -1), Vec3(1, 1, 0)));
    State s = state_of(m, {Vec3(0.15, 0.1, 0.0026)}, {r}, {Vec3(0, 0, -0.5)});
    const double e = run_impact(m, s, 0, -1, 0.5).restitution;
    INFO("flume-twin " << e << ", LIGGGHTS 0.539097");
    CHECK(e == Approx(0.539097).epsilon(1e-5));
  }
}

TEST_CASE("oblique impacts with spin match LIGGGHTS 3.8: the tangential spring, its projection and the Coulomb cap", "[contact][liggghts]") {
  // The three grains of tools/liggghts/oblique_impacts.in: two that meet obliquely, spinning, and
  // one that strikes the base obliquely, spinning. The contact normal turns while the spring is
  // loaded, and with mu = 0.1 the spring slips at the Coulomb limit. The references are LIGGGHTS'
  // velocities and angular velocities after 6,000 steps (both contacts over), printed to 17 digits.
  struct Motion {
    Vec3 v_m_s, w_rad_s;
  };
  const Motion liggghts[3] = {
      {{-0.2438203414294742, -0.061802303338198236, -0.041068480268785075}, {7.2169338187562726, -37.400329907674823, 66.642022301644062}},
      {{0.2438203414294742, 0.16180230333819823, 0.091068480268785085}, {17.216933818756271, -37.400329907674823, -3.3579776983559304}},
      {{0.23002815620173239, 0.072011520519782102, 0.26954846923976772}, {-7.9864374941484453, 39.966738779969035, 5}}};
  auto impacts = [](double mu) {
    const double r = 0.0025;
    Model m = liggghts_reference_model(mu);
    m.walls.push_back(box_wall("base", WallRole::Base, Vec3(-1, -1, -1), Vec3(1, 1, 0)));
    State s = state_of(m, {Vec3(0.0474, 0.1, 0.05), Vec3(0.0526, 0.1012, 0.0505), Vec3(0.15, 0.1, 0.0026)}, {r, r, r},
                       {Vec3(0.5, 0.1, 0), Vec3(-0.5, 0, 0.05), Vec3(0.3, 0.1, -0.5)});
    s.set_angular_velocity(0, Vec3(0, 0, 50)), s.set_angular_velocity(1, Vec3(10, 0, -20)), s.set_angular_velocity(2, Vec3(20, -30, 5));
    initialize(m, s);
    for (int k = 0; k < 6000; ++k) step(m, s);
    std::vector<Motion> out;
    for (GrainId id = 0; id < 3; ++id) out.push_back({s.velocity_m_s(find_grain(s, id)), s.angular_velocity_rad_s(find_grain(s, id))});
    return out;
  };
  const std::vector<Motion> got = impacts(0.1);
  for (GrainId id = 0; id < 3; ++id) {
    const double dv = (got[id].v_m_s - liggghts[id].v_m_s).norm() / liggghts[id].v_m_s.norm();
    const double dw = (got[id].w_rad_s - liggghts[id].w_rad_s).norm() / liggghts[id].w_rad_s.norm();
    INFO("grain " << id << ": v " << got[id].v_m_s.transpose() << ", w " << got[id].w_rad_s.transpose()
                  << "; off LIGGGHTS' by " << dv << " and " << dw << " (relative)");
    // The same operations in another order differ in the last bits only (3e-16 when written).
    CHECK(dv < 1e-12);
    CHECK(dw < 1e-12);
  }
  // The cap matters here: with friction too high to slip, each grain leaves spinning otherwise.
  const std::vector<Motion> sticking = impacts(100.0);
  for (GrainId id = 0; id < 3; ++id) CHECK((sticking[id].w_rad_s - liggghts[id].w_rad_s).norm() > 0.01 * liggghts[id].w_rad_s.norm());
}

// A pair is kept under its i, and found by its j's thread in the near pairs of earlier grains.
// Within one thread's range of grains it is
// evaluated once, by its i, which adds j's share to j's sum; across two ranges each grain
// evaluates it for itself (sim/step.cpp). Both must give the same bits, so that the run does not
// depend on the thread count or on where the ranges meet (the pass moves that point towards equal
// busy times; here it is also forced, step by step, to lopsided places).
TEST_CASE("a pair gives the same bits whichever grain evaluates it", "[contact][determinism]") {
  const Heap heap = settling_heap();
  const Model& m = heap.model;
  const int before = omp_get_max_threads();
  auto run = [&](int threads, bool check_lists, bool lopsided = false) {
    omp_set_num_threads(threads);
    // the ranges split where the test counts them only if this many threads run the pass
    REQUIRE(Team::current().size() == threads);
    State s = heap.state();
    initialize(m, s);
    std::int64_t within = 0, across = 0, periodic = 0, mismatches = 0, with_spring = 0, unscanned = 0,
                 one_stretch = 0, taken = 0;
    for (int k = 1; k <= 6000; ++k) {
      if (lopsided) s.split.start_fraction = {0.0, k % 3 ? 0.08 : 0.9, 1.0};
      const std::size_t half = std::size_t(s.split.begin(std::int64_t(s.size()), 1, threads));  // where the ranges meet
      step(m, s);
      const ContactList& C = s.contacts;
      // The shares of pairs across the periodic x boundary that the first range passed on and the
      // second took (takes_wrapped_shares, sim/step.hpp), rather than its scan of their i.
      const std::int64_t begin = std::int64_t(half);
      if (threads == 2 && takes_wrapped_shares(C, begin, std::int64_t(s.size())))
        for (const auto& share : s.sum_rooms[0].wrapped_shares) taken += share.j >= begin;
      if (!check_lists || k % 200 != 0) continue;
      const ImageShifts shifts(m);
      for (std::size_t p = 0; p < s.size(); ++p) {
        for (std::int32_t k = C.first[p]; k < C.first[p + 1]; ++k) {
          // The records say touching for just the pairs that overlap where the pass left the grains
          // (x_m: where it evaluated them), whoever evaluated them and whether or not they were tested.
          const double reach = s.r_m[p] + s.r_m[C.j[k]];
          const bool overlaps = shifts.separation(s.x_m[p], s.x_m[C.j[k]], C.image[k]).squaredNorm() < reach * reach;
          if (C.touching(k) != overlaps) ++mismatches;
          // How far apart a pair's grains are in the order, which bounds the pass's scan for pairs
          // with earlier ranges, and which grains' sums a pass must hold at once.
          if (ContactList::image_x(C.image[k]) == 0
                  ? C.j[k] - std::int64_t(p) > C.local_reach
                  : std::int64_t(p) >= C.wrapped_until || C.j[k] < C.wrapped_from)
            ++mismatches;
          if (!C.touching(k)) continue;
          ((p < half) == (std::size_t(C.j[k]) < half) ? within : across) += 1;
          periodic += C.image[k] != ContactList::image_flags(0, 0);
          with_spring += !C.spring_m(k).isZero(0.0);
        }
      }
      // Grains before a range from 90 % on (the lopsided split puts one there) that its scan passes
      // over, and whether the scan of a range from 8 % on takes the grains before it in one stretch.
      auto begin_at = [&](double fraction) { return std::int64_t(fraction * double(s.size())); };
      auto local_from = [&](double fraction) { return begin_at(fraction) - C.local_reach; };
      auto wrapped_to = [&](double fraction) { return std::min(begin_at(fraction), C.wrapped_until); };
      unscanned += std::max<std::int64_t>(0, local_from(0.9) - wrapped_to(0.9));
      one_stretch += local_from(0.08) <= wrapped_to(0.08);
    }
    omp_set_num_threads(before);
    INFO(threads << " threads: touching pairs seen within a range " << within << ", across " << across
                 << ", through the periodic boundary " << periodic << ", with a spring " << with_spring
                 << ", grains the scan for pairs with earlier ranges passes over " << unscanned
                 << ", checks at which it takes them in one stretch " << one_stretch
                 << ", shares across the periodic boundary passed on to the second range " << taken);
    if (check_lists) {
      CHECK(mismatches == 0);
      CHECK(within > 100);
      CHECK(across > 10);
      CHECK(periodic > 10);
      CHECK(with_spring > 100);
      CHECK(unscanned > 0);
      CHECK(one_stretch > 0);
      if (lopsided) CHECK(taken > 100);  // an even split of this heap takes its scan in one stretch
    }
    return state_hash(s);
  };
  const std::uint64_t two = run(2, true);
  CHECK(run(1, false) == two);
  CHECK(run(3, false) == two);
  CHECK(run(2, true, true) == two);
}

// The split follows the threads' busy times: each range's cost per grain as measured, the
// boundary where the cost divides evenly, a quarter of the way there, within 0.4 of an even range.
TEST_CASE("the threads' split moves towards equal busy times", "[determinism]") {
  ThreadSplit split;
  const std::int64_t n = 1600;
  rebalance(split, n, {1.0, 1.0});  // the first pass: an even split, evenly busy
  REQUIRE(split.start_fraction.size() == 3);
  CHECK(split.begin(n, 1, 2) == 800);
  // Twice the cost per grain in the second half: the cost divides evenly at 5/8 of the grains
  // (800 + 800 * (1.5 - 1) / 2 = 1000), and the split moves a quarter of the way there.
  rebalance(split, n, {1.0, 2.0});
  CHECK(split.start_fraction[1] == Approx(0.5 + 0.25 * (0.625 - 0.5)));
  CHECK(split.begin(n, 1, 2) == 850);
  for (int k = 0; k < 200; ++k) {  // the same costs per grain, measured on each new split
    const double first = double(split.begin(n, 1, 2)), second = double(n) - first;
    rebalance(split, n, {1.0 * first, 2.0 * second});
  }
  CHECK(split.start_fraction[1] == Approx(2.0 / 3.0).margin(1e-3));  // equal busy: 2/3 * 1 = 1/3 * 2
  for (int k = 0; k < 200; ++k) {  // the first half a million times dearer: held 0.4 of an even range off
    const double first = double(split.begin(n, 1, 2)), second = double(n) - first;
    rebalance(split, n, {5e5 * first, 1.0 * second});
  }
  CHECK(split.start_fraction[1] == Approx(0.5 - 0.2));
  // Three threads, the middle one idle: it is given more grains, until both boundaries are held.
  ThreadSplit three;
  for (int k = 0; k < 50; ++k) rebalance(three, n, {5.0, 1e-3, 5.0});
  CHECK(three.begin(n, 0, 3) == 0);
  CHECK(three.begin(n, 3, 3) == n);
  CHECK(three.start_fraction[1] == Approx(1.0 / 3 - 0.4 / 3));
  CHECK(three.start_fraction[2] == Approx(2.0 / 3 + 0.4 / 3));
}

// The pass tests only the near pairs (sim/neighbors.hpp): the pairs close enough when they were
// last chosen to have touched since. Twin runs of the settling heap, one with every pair tested at
// every pass, must end with the same bits, while the other has left pairs out and chosen its near
// pairs again between builds as the grains moved.
TEST_CASE("the near pairs leave out only pairs that are apart", "[contact][determinism]") {
  const Heap heap = settling_heap();
  Model every_pair = heap.model;
  every_pair.near_pairs_only = false;
  State near = heap.state(), all = heap.state();
  initialize(heap.model, near);
  initialize(every_pair, all);
  std::int64_t listed = 0, tested = 0, choices_between_builds = 0;
  for (int k = 1; k <= 8000; ++k) {
    const std::int64_t choices_before = near.contacts.choices, builds_before = near.rebuilds;
    step(heap.model, near);
    step(every_pair, all);
    REQUIRE(all.contacts.near.size() == all.contacts.pairs());
    listed += std::int64_t(near.contacts.pairs());
    tested += std::int64_t(near.contacts.near.size());
    choices_between_builds += near.rebuilds == builds_before && near.contacts.choices > choices_before;
  }
  INFO("pairs listed " << listed << ", tested " << tested << ", choices between builds " << choices_between_builds
                       << ", builds " << near.rebuilds);
  CHECK(state_hash(near) == state_hash(all));
  CHECK(tested < 0.9 * double(listed));
  CHECK(choices_between_builds > 10);
}

// Two grains close in no faster than twice the faster one's speed in any frame, so the near pairs
// measure the drifts against the middle of the grains' velocities (State::frame_m_s): a heap that
// moves as a whole tests about as few pairs as one at rest. The settling heap, and the same heap
// moving at 2 m/s along x (ten times its grains' own speeds; it keeps most of it, sliding on the
// floor): the moving one, with the pairs left out, must end with the bits of its twin that tests
// every pair, and test under 1.2 times the pairs the heap at rest does: it tests about as many
// (1.00), and with the drifts measured against a still frame it tested 1.45 times as many. A bound
// 20 times too tight ends with other bits.
TEST_CASE("the near pairs are chosen in the grains' own frame", "[contact][determinism]") {
  const Heap heap = settling_heap();
  Heap moving = heap;
  for (Vec3& v : moving.v) v.x() += 2.0;
  Model every_pair = heap.model;
  every_pair.near_pairs_only = false;
  State resting = heap.state(), near = moving.state(), all = moving.state();
  initialize(heap.model, resting), initialize(heap.model, near), initialize(every_pair, all);
  std::int64_t tested_resting = 0, tested_moving = 0;
  for (int k = 1; k <= 3000; ++k) {
    step(heap.model, resting), step(heap.model, near), step(every_pair, all);
    tested_resting += std::int64_t(resting.contacts.near.size());
    tested_moving += std::int64_t(near.contacts.near.size());
  }
  INFO("pairs tested at rest " << tested_resting << ", moving " << tested_moving << "; frame " << near.frame_m_s.transpose()
                               << " m/s; builds " << resting.rebuilds << " and " << near.rebuilds);
  CHECK(state_hash(near) == state_hash(all));
  CHECK(near.frame_m_s.x() > 1.0);
  CHECK(tested_moving < 1.2 * double(tested_resting));
}

// A pair's record says which pass last found it touching (ContactList::Contact); the spring
// it holds otherwise is left from an earlier contact and must never be read, and the count of
// passes starts again before it wraps, keeping the touching pairs' springs. Twin runs of the
// settling heap: one as it is, and one with the same pairs touching as of the last pass before
// the count ends, and a spring of 0.1 mm (a force of the grains' weight many times over) left in
// every pair that is apart. Both must end with the same bits: a restart that dropped the touching
// springs, or a pass that read a left spring, would change them.
TEST_CASE("a pair apart holds no spring, and the count of passes starts again", "[contact][determinism]") {
  const Heap heap = settling_heap();
  State plain = heap.state();
  initialize(heap.model, plain);
  for (int k = 0; k < 200; ++k) step(heap.model, plain);  // flying grains, colliding
  State late = plain;
  ContactList& C = late.contacts;
  const std::uint32_t last = std::numeric_limits<std::uint32_t>::max();
  std::int64_t touching = 0, with_spring = 0;
  for (std::size_t k = 0; k < C.pairs(); ++k) {
    touching += C.touching(k);
    with_spring += !C.spring_m(k).isZero(0.0);
  }
  for (std::size_t a = 0; a < C.near.size(); ++a) {  // the near pairs carry the contacts
    ContactList::Contact& c = C.contact[a];
    const bool touches = c.touched_in == C.passes;
    if (!touches) c.shear_m = Vec3(1e-4, -1e-4, 1e-4);
    c.touched_in = touches ? last : last - 1 - std::uint32_t(a % 7);
  }
  C.passes = last;
  const std::int64_t builds = late.rebuilds;
  step(heap.model, plain), step(heap.model, late);
  INFO("touching pairs " << touching << ", with a spring " << with_spring << ", rebuilds at the first step "
                         << late.rebuilds - builds << ", passes counted now " << C.passes);
  REQUIRE(late.rebuilds == builds);  // so the records were as set, and the count started again
  CHECK(C.passes == 2);
  for (int k = 0; k < 100; ++k) step(heap.model, plain), step(heap.model, late);
  CHECK(touching > 20);
  CHECK(with_spring > 20);
  CHECK(state_hash(late) == state_hash(plain));
}

// Past the largest cache the pass prefetches the partners it is about to read and writes the next
// kinematics around the cache, two grains at a time from an even one (sim/step.cpp); in the cache
// it takes them four at a time where the build has AVX2, from any grain, then two, then one. Twin
// runs of the settling heap, one streaming at every pass and one never, on one thread and on two
// whose ranges meet at odd and even grains, must end with the same bits. A grain left alone at
// either end of a range is integrated by itself: where the ranges meet at an odd grain, grains 200
// and 201 are integrated one at a time when streaming, which one thread integrates as a pair. So
// the runs on one thread and on two must end with the same bits too.
TEST_CASE("streaming the grains from memory changes no bits", "[contact][determinism]") {
  const Heap heap = settling_heap();
  Model streamed = heap.model, cached = heap.model;
  streamed.streaming = Model::Streaming::always;
  cached.streaming = Model::Streaming::never;
  const int before = omp_get_max_threads();
  std::vector<std::uint64_t> end_hashes;
  for (const int threads : {1, 2}) {
    omp_set_num_threads(threads);
    State a = heap.state(), b = heap.state();
    initialize(streamed, a);
    initialize(cached, b);
    std::int64_t misaligned = 0, odd_starts = 0;  // the pass streams only into 16-byte aligned arrays
    std::int64_t touching = 0;
    for (int k = 1; k <= 8000; ++k) {
      const double second_start = (k % 2 ? 201.0 : 200.0) / double(a.size());
      a.split.start_fraction = b.split.start_fraction = {0.0, second_start, 1.0};
      odd_starts += threads == 2 && a.split.begin(std::int64_t(a.size()), 1, 2) % 2 != 0;
      step(streamed, a);
      step(cached, b);
      for (const auto* v : {&a.v_half_prev_m_s, &a.w_half_prev_rad_s, &a.x_next_m})
        misaligned += reinterpret_cast<std::uintptr_t>(v->data()) % 16 != 0;
      for (std::size_t q = 0; q < a.contacts.pairs(); ++q) touching += a.contacts.touching(q);
    }
    INFO(threads << " threads: touching pairs summed over the steps " << touching
                 << ", ranges meeting at an odd grain " << odd_starts << " times, rebuilds " << a.rebuilds);
    CHECK(misaligned == 0);
    CHECK(touching > 100000);
    CHECK(odd_starts == (threads == 2 ? 4000 : 0));
    CHECK(state_hash(a) == state_hash(b));
    end_hashes.push_back(state_hash(a));
  }
  CHECK(end_hashes[0] == end_hashes[1]);
  omp_set_num_threads(before);
}

// The pass bounds how far the grains have drifted from the lists' build (each grain's distance,
// and per axis half the range of their displacements) from their speeds, step after step, rather
// than reading where each was built; the distances themselves are measured when the bound calls
// for a rebuild. The bounds must never fall short, and the lists must be rebuilt exactly at the
// steps the distances call for: the heap at rest, and moving at 2 m/s along x, where the bound of
// the half ranges runs in the grains' frame (this heap has a floor, and no moving walls).
TEST_CASE("the lists are rebuilt at the step the grains' distances call for, which the pass bounds", "[contact]") {
  for (const double push_m_s : {0.0, 2.0}) {
    Heap heap = settling_heap();
    for (Vec3& v : heap.v) v.x() += push_m_s;
    const Model& m = heap.model;
    State s = heap.state();
    initialize(m, s);
    std::int64_t due = 0, short_bounds = 0, wrong_steps = 0;
    double bound_sum_m = 0, half_range_sum_m = 0;
    for (int k = 1; k <= 4000; ++k) {
      double farthest2_m2 = 0;  // of the positions the next step starts from
      Vec3 lo = Vec3::Constant(std::numeric_limits<double>::infinity()), hi = -lo;
      for (std::size_t p = 0; p < s.size(); ++p) {
        const Vec3 moved_m = s.x_next_m[p] - s.x_at_build_m[p];
        farthest2_m2 = std::max(farthest2_m2, moved_m.squaredNorm());
        lo = lo.cwiseMin(moved_m), hi = hi.cwiseMax(moved_m);
      }
      const double farthest_m = std::sqrt(farthest2_m2);
      const Vec3 half_range_m = 0.5 * (hi - lo);
      const SinceBuild& bound = s.next_since_build_bound;
      short_bounds += bound.farthest_m < farthest_m || (bound.half_range_m.array() < half_range_m.array()).any();
      bound_sum_m += bound.half_range_m.norm(), half_range_sum_m += half_range_m.norm();
      const bool rebuild_due = 2.0 * half_range_m.norm() > m.skin_m || farthest_m > m.skin_m;
      const std::int64_t builds_before = s.rebuilds;
      step(m, s);
      wrong_steps += (s.rebuilds > builds_before) != rebuild_due;
      due += rebuild_due;
    }
    INFO("pushed " << push_m_s << " m/s: rebuilds due " << due << ", bound short " << short_bounds
                   << " times, rebuilt at a wrong step " << wrong_steps
                   << " times; the half ranges' bound / their norm on average " << bound_sum_m / half_range_sum_m);
    CHECK(due > 20);
    CHECK(short_bounds == 0);
    CHECK(wrong_steps == 0);
  }
}

// Every pair's share reaches both grains' sums, whichever way the pass keeps them: a thread holds
// the sums of only the grains within reach, in a window it reuses, and a pair across the periodic
// x boundary reaches a grain before its sum opens, through the far part (sim/step.cpp). A gas of
// 3,072 grains, frictional and damped, in a box periodic in x and y, with no walls and no gravity,
// so that nothing outside the grains acts on them: the pair forces cancel to the bit (mirrored
// arithmetic), and the grains' momentum must stay as it was, to rounding, on 1 and 2 threads. A
// share lost or counted twice would change it by a whole contact's impulse.
TEST_CASE("a periodic gas keeps its momentum", "[contact]") {
  const double L = 0.1;
  Model m = bare_model(1e5, 0.5, 0.5, 0.0025, 0.003, 20);
  m.periodic = {true, true, 0.0, L, 0.0, L};
  m.gravity_m_s2 = Vec3::Zero();
  std::vector<Vec3> x, v;
  std::vector<double> r;
  Rng rng(5);
  for (int k = 0; k < 16 * 16 * 12; ++k) {
    x.push_back(Vec3((k % 16 + 0.5) * L / 16, ((k / 16) % 16 + 0.5) * L / 16, 0.004 + 0.0065 * (k / 256)));
    v.push_back(Vec3(rng.uniform() - 0.5, rng.uniform() - 0.5, rng.uniform() - 0.5));
    r.push_back(k % 3 ? 0.003 : 0.0025);
  }
  const int before = omp_get_max_threads();
  for (const int threads : {1, 2}) {
    omp_set_num_threads(threads);
    State s = state_of(m, x, r, v);
    initialize(m, s);
    auto momentum = [&s] {
      Vec3 p_kg_m_s = Vec3::Zero();
      double scale = 0;  // the sum of the grains' |m v|: what rounding is relative to
      for (std::size_t g = 0; g < s.size(); ++g) {
        const Vec3 mv = s.mass_kg(Index(g)) * s.velocity_m_s(Index(g));
        p_kg_m_s += mv, scale += mv.norm();
      }
      return std::pair{p_kg_m_s, scale};
    };
    const auto [p0, scale] = momentum();
    std::int64_t touching = 0;
    for (int k = 0; k < 2000; ++k) {
      step(m, s);
      for (std::size_t pair = 0; pair < s.contacts.pairs(); ++pair) touching += s.contacts.touching(pair);
    }
    const Vec3 dp = momentum().first - p0;
    // The window is shorter than a thread's range, so it wraps, and pairs cross the x boundary.
    const std::size_t range = s.size() / std::size_t(threads), room = s.sum_rooms.at(0).force_n.size();
    INFO(threads << " threads: contacts over the run " << touching << ", momentum change " << dp.transpose()
                 << " kg m/s of " << scale << "; sums' room " << room << " of a range of " << range);
    CHECK(touching > 100000);
    CHECK(room < range);
    CHECK(s.contacts.wrapped_until > 0);
    CHECK(dp.norm() < 1e-12 * scale);
  }
  omp_set_num_threads(before);
}

// A pair's two grains move against each other as they would if all the grains moved by some
// velocity more, so the grain pairs call for a rebuild when the grains' displacements spread, not
// when they move. A cloud of the settling heap's grains, flying apart with no walls, no periodic
// boundaries and no gravity, and the same cloud moving at 2 m/s more along x, must rebuild about
// as often; a rule of how far the grains move (half a skin, as before session 25) would rebuild
// the moving cloud at least every half skin of its travel, many times more.
TEST_CASE("a cloud moving as a whole keeps its lists as long as at rest", "[contact]") {
  Heap cloud = settling_heap();
  cloud.model.walls.clear();
  cloud.model.periodic = {};
  cloud.model.gravity_m_s2 = Vec3::Zero();
  Heap moving = cloud;
  for (Vec3& v : moving.v) v.x() += 2.0;
  State resting = cloud.state(), pushed = moving.state();
  initialize(cloud.model, resting), initialize(cloud.model, pushed);
  constexpr int kSteps = 3000;
  for (int k = 0; k < kSteps; ++k) step(cloud.model, resting), step(cloud.model, pushed);
  const double travel_m = 2.0 * kSteps * cloud.model.dt_s;
  const double half_skins = travel_m / (0.5 * cloud.model.skin_m);
  INFO("rebuilds at rest " << resting.rebuilds << ", moving " << pushed.rebuilds << "; the moving cloud travelled "
                           << travel_m << " m, " << half_skins << " half skins");
  CHECK(resting.rebuilds > 1);
  CHECK(pushed.rebuilds <= resting.rebuilds + 1);
  CHECK(half_skins > 4.0 * double(resting.rebuilds + 1));
}

// The engine evaluates touching pairs several at a time, one in each lane of a register
// (sim/lanes.hpp): two, or four where the build targets AVX. Each lane must give the bits the law
// gives for its pair alone, whatever the other lanes do: sticking or sliding, pressed or pulling
// apart (the clamp), fixed or derived damping. Random contacts, each checked bit for bit against
// the scalar law.
template <int N>
void check_contacts_in_lanes() {
  using L = LanesOf<N>;
  Rng rng(11);
  auto uniform_vec = [&](double scale) -> Vec3 {  // a Vec3, not an expression of a temporary
    return scale * Vec3(rng.uniform() - 0.5, rng.uniform() - 0.5, rng.uniform() - 0.5);
  };
  int sliding = 0, sticking = 0, clamped = 0;
  for (const bool fixed_gamma : {false, true}) {
    ContactLaw law{1e8, 2.0 / 7.0 * 1e8, 0.7, fixed_gamma, 3e4, 2 * zeta_for_restitution(0.5)};
    for (int it = 0; it < 2000; ++it) {
      Vec3 n[N], v_rel[N], shear[N], f[N], ft[N];
      double overlap[N], m_eff[N];
      for (int l = 0; l < N; ++l) {
        n[l] = uniform_vec(2.0).normalized();
        v_rel[l] = uniform_vec(rng.uniform() < 0.3 ? 5.0 : 0.05);  // now and then a fast one: the clamp
        shear[l] = uniform_vec(rng.uniform() < 0.5 ? 1e-4 : 1e-7);  // long springs slide, short ones stick
        overlap[l] = 1e-6 * rng.uniform();
        m_eff[l] = 1e-4 * (0.5 + rng.uniform());
      }
      typename L::V shear_lanes = L::vectors(shear), ft_lanes;
      const typename L::V f_lanes = contact_force(law, L::vectors(n), L::scalars(overlap), L::vectors(v_rel),
                                                  L::scalars(m_eff), 1e-7, shear_lanes, ft_lanes);
      Vec3 f_of_lane[N], ft_of_lane[N], shear_of_lane[N];
      L::unpack(f_lanes, f_of_lane), L::unpack(ft_lanes, ft_of_lane), L::unpack(shear_lanes, shear_of_lane);
      for (int l = 0; l < N; ++l) {
        f[l] = contact_force(law, n[l], overlap[l], v_rel[l], m_eff[l], 1e-7, shear[l], ft[l]);
        const double fn = (f[l] - ft[l]).norm();
        if (fn == 0) ++clamped;
        else (ft[l].norm() > (1 - 1e-9) * law.friction * fn ? sliding : sticking) += 1;
        // Bit for bit: == on doubles, and no NaN could hide a difference (NaN != NaN fails).
        REQUIRE(f_of_lane[l] == f[l]);
        REQUIRE(ft_of_lane[l] == ft[l]);
        REQUIRE(shear_of_lane[l] == shear[l]);
      }
    }
  }
  INFO(N << " lanes: sliding " << sliding << ", sticking " << sticking << ", clamped " << clamped);
  CHECK(sliding > 250 * N);
  CHECK(sticking > 250 * N);
  CHECK(clamped > 50 * N);
}

TEST_CASE("contacts in lanes give the bits of each alone", "[contact][determinism]") {
  check_contacts_in_lanes<2>();
#ifdef __AVX__
  check_contacts_in_lanes<4>();
#endif
}
