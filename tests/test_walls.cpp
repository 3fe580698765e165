// Walls and obstacles: a settled bed must rest its whole weight on the base (and side walls),
// and a baffle struck on a face, an edge or a corner must push back along the true normal.
#include <catch2/catch.hpp>

#include "sim/fill.hpp"
#include "support.hpp"

using namespace flume;
using namespace flume::test;

namespace {

// A bed of 5 mm grains poured into a 50 x 50 mm box and settled. Reduced stiffness
// (kn = 1e4 N/m) keeps the test short; the force balance does not depend on kn.
struct Bed {
  double weight_n;
  Vec3 base_n, walls_n;  // time-averaged loads the grains put on the base and on the side walls
  double kinetic_j;
};

Bed settle_bed(bool side_walls) {
  const double r = 0.0025, L = 0.05;
  Model m = bare_model(1e4, 0.5, 0.5, r, r, 20);
  m.gravity_m_s2 = Vec3(0, 0, -9.81);
  m.walls.push_back(box_wall("base", WallRole::Base, Vec3(-1, -1, -1), Vec3(1, 1, 0)));
  m.periodic.x = true;
  m.periodic.x_len_m = L;
  if (side_walls) {
    m.walls.push_back(box_wall("left", WallRole::SideWall, Vec3(-1, -1, -1), Vec3(1, 0, 1)));
    m.walls.push_back(box_wall("right", WallRole::SideWall, Vec3(-1, L, -1), Vec3(1, L + 1, 1)));
  } else {
    m.periodic.y = true;
    m.periodic.y_len_m = L;
  }
  m.grains = {{2 * r, 400}};
  m.fill_lo_m = Vec3(0, side_walls ? r : 0, r);
  m.fill_hi_m = Vec3(L, side_walls ? L - r : L, 0.06);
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
