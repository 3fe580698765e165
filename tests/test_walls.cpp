// Walls and obstacles: a settled bed must rest its whole weight on the base (and side walls), the
// wall loads must sum each grain's contact once, and a baffle struck on a face, an edge or a
// corner must push back along the true normal.
#include <catch2/catch.hpp>
#include <omp.h>

#include "sim/fill.hpp"
#include "sim/team.hpp"
#include "support.hpp"

using namespace flume;
using namespace flume::test;

namespace {

// A bed of 400 grains of 5 mm poured into a box 50 mm long (periodic in x) and settled: 50 mm
// wide with periodic sides, or a channel 12 mm wide between side walls. There the grains wedge
// between the walls (2.4 diameters apart; at exactly 3 they stack in columns and the walls carry
// 3 %), and the walls' friction carries about a fifth of the weight (Janssen), so that a wall
// load left out of the balance shows. Reduced stiffness
// (kn = 1e4 N/m) keeps the test short; the force balance does not depend on kn.
struct Bed {
  double weight_n;
  Vec3 base_n, walls_n;  // time-averaged loads the grains put on the base and on the side walls
  double kinetic_j;
};

Bed settle_bed(bool side_walls) {
  const double r = 0.0025, L = 0.05, W = side_walls ? 0.012 : L;
  Model m = bare_model(1e4, 0.5, 0.5, r, r, 20);
  m.gravity_m_s2 = Vec3(0, 0, -9.81);
  m.walls.push_back(box_wall("base", WallRole::Base, Vec3(-1, -1, -1), Vec3(1, 1, 0)));
  m.periodic.x = true;
  m.periodic.x_len_m = L;
  if (side_walls) {
    m.walls.push_back(box_wall("left", WallRole::SideWall, Vec3(-1, -1, -1), Vec3(1, 0, 1)));
    m.walls.push_back(box_wall("right", WallRole::SideWall, Vec3(-1, W, -1), Vec3(1, W + 1, 1)));
  } else {
    m.periodic.y = true;
    m.periodic.y_len_m = L;
  }
  m.grains = {{2 * r, 400}};
  m.fill_lo_m = Vec3(0, side_walls ? r : 0, r);
  m.fill_hi_m = Vec3(L, side_walls ? W - r : W, side_walls ? 0.2 : 0.06);
  m.seed = 7;
  State s = make_initial_state(m);
  initialize(m, s);
  const int steps = int(0.5 / m.dt_s), average_from = int(0.4 / m.dt_s);
  Bed bed{};
  int samples = 0;
  for (int k = 0; k < steps; ++k) {
    step(m, s);
    if (k < average_from) continue;
    bed.base_n += s.loads.force_n[0];
    for (std::size_t w = 1; w < m.walls.size(); ++w) bed.walls_n += s.loads.force_n[w];
    ++samples;
  }
  bed.base_n /= samples;
  bed.walls_n /= samples;
  for (std::size_t p = 0; p < s.size(); ++p) bed.weight_n += 9.81 * s.mass_kg(Index(p));
  bed.kinetic_j = energy(m, s).translational_j;
  return bed;
}

}  // namespace

TEST_CASE("a settled bed with periodic sides rests its weight on the base", "[walls][bed]") {
  Bed bed = settle_bed(false);
  INFO("weight " << bed.weight_n << " N, base load " << -bed.base_n.z() << " N, kinetic " << bed.kinetic_j << " J");
  CHECK(bed.kinetic_j < 1e-7);
  CHECK(std::abs(-bed.base_n.z() - bed.weight_n) / bed.weight_n < 0.005);
}

TEST_CASE("a settled bed between side walls: base and walls together carry the weight", "[walls][bed]") {
  Bed bed = settle_bed(true);
  const double carried = -(bed.base_n.z() + bed.walls_n.z());
  INFO("weight " << bed.weight_n << " N, base " << -bed.base_n.z() << " N, walls " << -bed.walls_n.z() << " N");
  CHECK(bed.kinetic_j < 1e-7);
  CHECK(std::abs(carried - bed.weight_n) / bed.weight_n < 0.005);
  CHECK(-bed.walls_n.z() > 0.05 * bed.weight_n);  // enough that the balance fails without the walls
}

// The wall loads are summed a chunk of grains at a time, by the thread whose range holds the
// chunk, then added up in chunk order (sim/step.cpp). A row of 300 grains, each on the base and
// against the barrier, one in three running into the barrier at 0.11 m/s and the others at
// 0.09 m/s: the loads must be the sums of the pairs' forces, the barrier's dynamic part must
// count only the grains at or above the paper's 0.1 m/s, and any thread count must give the same
// bits. The 3 steps are 3/200 of a contact and the overlaps 1 um, so the contacts slow the grains
// by about 2 % (to 0.088 and 0.108 m/s) and the vertical speed stays under 1e-3 m/s: each grain
// stays on its side of 0.1 m/s, and a cutoff outside 0.088-0.108 m/s fails.
TEST_CASE("the wall loads sum every pair once; the barrier's dynamic part only the moving grains", "[walls][loads]") {
  const double r = 0.0025, barrier_x = 0.1;
  Model m = bare_model(1e5, 0.5, 0.5, r, r, 200);
  m.walls.push_back(box_wall("base", WallRole::Base, Vec3(-1, -1, -1), Vec3(1, 3, 0)));
  m.walls.push_back(box_wall("barrier", WallRole::Barrier, Vec3(barrier_x, -1, -1), Vec3(1, 3, 1)));
  std::vector<Vec3> x, v;
  const int grains = 300, fast_every = 3;
  for (int k = 0; k < grains; ++k) {
    x.push_back(Vec3(barrier_x - r + 1e-6, 3 * r * k, r - 1e-6));  // 1 um into both walls, 0.5 r apart
    v.push_back(Vec3(k % fast_every ? 0.09 : 0.11, 0, 0));
  }
  const int before = omp_get_max_threads();
  auto loads_on = [&](int threads) {
    omp_set_num_threads(threads);
    REQUIRE(Team::current().size() == threads);
    State s = state_of(m, x, std::vector<double>(x.size(), r), v);
    initialize(m, s);
    for (int k = 0; k < 3; ++k) step(m, s);
    omp_set_num_threads(before);
    // The same sums pair by pair, in list order.
    std::vector<Vec3> wall_n(m.walls.size(), Vec3::Zero());
    double normal_n = 0, dynamic_n = 0, slowest_moving_m_s = 1e300, fastest_static_m_s = 0;
    int moving = 0;
    const WallPairList& W = s.wall_pairs;
    for (std::size_t k = 0; k < W.size(); ++k) {
      if (!W.touching[k]) continue;
      wall_n[std::size_t(W.wall[k])] -= W.force[k];
      if (W.wall[k] != m.barrier_wall()) continue;
      normal_n -= W.force[k].x();
      const double speed_m_s = s.velocity_m_s(W.p[k]).norm();
      if (speed_m_s >= 0.1) dynamic_n -= W.force[k].x(), ++moving, slowest_moving_m_s = std::min(slowest_moving_m_s, speed_m_s);
      else fastest_static_m_s = std::max(fastest_static_m_s, speed_m_s);
    }
    INFO(threads << " threads: barrier " << s.loads.barrier_normal_n << " N (pairs: " << normal_n << "), dynamic "
                 << s.loads.barrier_dynamic_n << " N (pairs: " << dynamic_n << ", " << moving << " grains); speeds "
                 << fastest_static_m_s << " m/s and below, " << slowest_moving_m_s << " m/s and above");
    CHECK(moving == grains / fast_every);
    CHECK(dynamic_n > 0);
    CHECK(dynamic_n < 0.9 * normal_n);
    CHECK(s.loads.barrier_normal_n == Approx(normal_n).epsilon(1e-12));
    CHECK(s.loads.barrier_dynamic_n == Approx(dynamic_n).epsilon(1e-12));
    for (std::size_t w = 0; w < m.walls.size(); ++w) {
      CHECK(wall_n[w].norm() > 0);
      CHECK((s.loads.force_n[w] - wall_n[w]).norm() < 1e-12 * wall_n[w].norm());
    }
    std::vector<double> bits{s.loads.barrier_normal_n, s.loads.barrier_dynamic_n};
    for (const Vec3& f : s.loads.force_n) bits.insert(bits.end(), {f.x(), f.y(), f.z()});
    return bits;
  };
  const std::vector<double> one = loads_on(1);
  CHECK(same_bits(loads_on(2), one));
  CHECK(same_bits(loads_on(3), one));
}

TEST_CASE("a baffle struck on a face, an edge and a corner", "[walls][baffle]") {
  // Baffle box 30 x 30 x 60 mm; no gravity, no base. A head-on strike has no tangential slip,
  // so the force on the grain lies along the contact normal and the rebound is -e times the
  // approach velocity.
  const double r = 0.005, e = 0.5;
  Model m = bare_model(1e5, e, 0.5, r, r, 100);
  const Vec3 lo(0, 0.05, 0), hi(0.03, 0.08, 0.06);
  m.walls.push_back(box_wall("baffle", WallRole::Baffle, lo, hi));
  struct Strike {
    const char* where;
    Vec3 target;  // the point of the box that is hit
    Vec3 dir;     // direction of approach
  };
  auto [where, target, dir] = GENERATE_COPY(
      Strike{"face", Vec3(0, 0.065, 0.03), Vec3(1, 0, 0)},
      Strike{"edge", Vec3(0, 0.05, 0.03), Vec3(1, 1, 0).normalized()},
      Strike{"corner", Vec3(0, 0.05, 0.06), Vec3(1, 1, -1).normalized()});
  const double v0 = 1.0;
  State s = state_of(m, {target - (r + 0.002) * dir}, {r}, {v0 * dir});
  initialize(m, s);
  Vec3 strongest = Vec3::Zero();
  for (int k = 0; k < 20000; ++k) {
    step(m, s);
    const Vec3 f = s.wall_pairs.force.empty() ? Vec3::Zero() : s.wall_pairs.force[0];
    if (f.norm() > strongest.norm()) strongest = f;
  }
  const Vec3 normal = strongest.normalized();
  INFO(where << ": normal error " << (normal + dir).norm() << ", normal " << normal.transpose() << ", rebound " << s.velocity_m_s(0).transpose());
  REQUIRE(strongest.norm() > 0);
  CHECK((normal + dir).norm() < 1e-9);                           // pushes back against the approach
  CHECK((s.velocity_m_s(0) + e * v0 * dir).norm() < 0.01 * e * v0);     // rebound -e v along the normal
}

TEST_CASE("a baffle struck obliquely, frictionless: the force along the geometric normal", "[walls][baffle]") {
  // Baffle box 30 x 40 x 60 mm, mu = 0, e = 0.5. Each strike comes at a slant and away from the
  // box's axes of symmetry, so neither the reverse of the approach nor the direction from the box
  // centre is the normal. The normal is the unit vector from the struck point of the box (a face
  // point, the edge point level with the centre, or the corner) to the centre, at every step of
  // the contact. Without friction the force has no tangential part: the rebound keeps the
  // tangential velocity and turns the normal one into -e v_n. On the face and the edge the
  // sphere slides along the face or the edge, so the normal stays put; at the corner it turns by
  // about v_t t_c / r while the sphere slides past, which the stiff contact (kn = 1e8 N/m, t_c
  // about 10 us) keeps near 6e-4 rad. At 100 steps a contact the phase of the first touch within
  // a step moves e by up to 0.6 %.
  const double r = 0.005, e = 0.5;
  Model m = bare_model(1e8, e, 0.0, r, r, 100);
  const Vec3 lo(0, 0.05, 0), hi(0.03, 0.09, 0.06);
  m.walls.push_back(box_wall("baffle", WallRole::Baffle, lo, hi));
  struct Strike {
    const char* where;
    Vec3 hit;                        // the point of the box struck first
    Vec3 normal;                     // the normal there, from the box towards the centre
    Vec3 v0_m_s;                     // the approach velocity
    Vec3 (*struck)(const Vec3& x);  // the struck point of the box for a centre x
  };
  auto [where, hit, normal, v0_m_s, struck] = GENERATE_COPY(
      Strike{"face", Vec3(0, 0.06, 0.02), Vec3(-1, 0, 0), Vec3(0.8, 0.4, -0.3),
             [](const Vec3& x) { return Vec3(0, x.y(), x.z()); }},
      Strike{"edge", Vec3(0, 0.05, 0.02), Vec3(-0.6, -0.8, 0), Vec3(0.48, 0.64, 0.5),
             [](const Vec3& x) { return Vec3(0, 0.05, x.z()); }},
      Strike{"corner", Vec3(0, 0.05, 0.06), Vec3(-2, -1, 2).normalized(), Vec3(0.9, 0.2, -0.5),
             [](const Vec3&) { return Vec3(0, 0.05, 0.06); }});
  const double vn_m_s = v0_m_s.dot(normal);  // < 0: approaching
  const Vec3 vt_m_s = v0_m_s - vn_m_s * normal;
  REQUIRE(vn_m_s < 0);
  // Start 0.1 mm out along the line that touches at hit, with the given normal.
  const Vec3 x_touch = hit + r * normal;
  State s = state_of(m, {x_touch - (1e-4 / -vn_m_s) * v0_m_s}, {r}, {v0_m_s});
  initialize(m, s);
  double worst_off_normal = 0, worst_turn = 0;  // |difference of unit vectors|: the angle, while small
  int touching_steps = 0;
  for (int k = 0; k < 5000; ++k) {
    step(m, s);
    const Vec3 f = s.wall_pairs.force.empty() ? Vec3::Zero() : s.wall_pairs.force[0];
    if (f == Vec3::Zero()) continue;
    ++touching_steps;
    const Vec3 x = s.x_m[0], n_now = (x - struck(x)).normalized();
    worst_off_normal = std::max(worst_off_normal, (f.normalized() - n_now).norm());
    worst_turn = std::max(worst_turn, (n_now - normal).norm());
  }
  const Vec3 v = s.velocity_m_s(0), v_expected = vt_m_s - e * vn_m_s * normal;
  INFO(where << ": " << touching_steps << " steps in contact, force off the normal by " << worst_off_normal
             << ", normal turned by " << worst_turn << "; rebound " << v.transpose() << ", expected "
             << v_expected.transpose());
  REQUIRE(touching_steps > 50);
  CHECK(worst_off_normal < 1e-9);
  CHECK(worst_turn < 2e-3);
  CHECK((v - v.dot(normal) * normal - vt_m_s).norm() < 0.01 * vt_m_s.norm());  // tangential kept
  CHECK(std::abs(v.dot(normal) + e * vn_m_s) < 0.01 * e * std::abs(vn_m_s));  // normal: -e v_n
}
