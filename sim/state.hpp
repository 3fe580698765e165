#pragma once
// The mutable simulation state: grains (struct of arrays), contact lists with their history,
// and the clock. Everything step() changes lives here; the Model stays untouched.
#include <vector>

#include "sim/model.hpp"
#include "sim/types.hpp"

namespace flume {

// Grain-grain candidate pairs within the skin, built by the neighbour search (neighbors.cpp).
struct PairList {
  std::vector<Index> i, j;                 // current indices, i < j
  std::vector<std::int8_t> image_x, image_y;  // periodic image of j seen from i (-1, 0, 1)
  std::vector<Vec3> shear;                 // tangential spring of i relative to j [m]
  std::vector<Vec3> force;                 // on i, this step [N] (j gets the opposite)
  std::vector<Vec3> n_cross_ft;            // n x F_t [N]: torque on each = -(r - half_overlap) * this
  std::vector<double> half_overlap;        // [m], 0 when apart
  // 1 while in contact. Most candidates never touch: their outputs stay zero and are skipped.
  std::vector<std::uint8_t> touching;
  // Per particle, the pairs it takes part in: entry = (k << 1) | (1 if the particle is j).
  std::vector<std::int32_t> incident_start;  // (n + 1)
  std::vector<std::uint32_t> incident;
  std::size_t size() const { return i.size(); }
};

// Grain-wall candidates, grouped by particle (start is a CSR offset per particle).
struct WallPairList {
  std::vector<Index> p;
  std::vector<std::int16_t> wall;
  std::vector<Vec3> shear;       // tangential spring of the grain relative to the wall [m]
  std::vector<Vec3> force;       // on the grain, this step [N]
  std::vector<Vec3> torque;      // on the grain, this step [N m]
  std::vector<std::uint8_t> touching;
  std::vector<std::int32_t> start;  // (n + 1)
  std::size_t size() const { return p.size(); }
};

// Wall loads of the current step, summed in a fixed order (deterministic).
struct WallLoads {
  std::vector<Vec3> force_n;     // force the grains exert on each wall [N]
  double barrier_normal_n = 0;   // on the barrier, normal to its face (+x) [N]
  double barrier_dynamic_n = 0;  // the same from grains moving at >= 0.1 m/s (the paper's F)
};

struct State {
  std::int64_t step = 0;  // steps since the start of settling
  double t_s = 0;         // time since release (negative while settling)

  // Grains, (n) each. Positions are wrapped into the periodic box at each neighbour rebuild.
  std::vector<Vec3> x_m, v_m_s, w_rad_s;  // position, velocity, angular velocity
  std::vector<Vec3> f_n, torque_nm;       // total force (gravity included) and torque
  std::vector<double> r_m, inv_mass_kg, inv_inertia_kg_m2;
  std::vector<GrainId> id;

  PairList pairs;
  WallPairList wall_pairs;
  WallLoads loads;

  // Neighbour-list bookkeeping
  std::vector<Vec3> x_at_build_m;
  double t_at_build_s = 0;
  std::int64_t rebuilds = 0;
  std::int64_t removed = 0;  // grains that left through the outlet

  std::size_t size() const { return x_m.size(); }
  double mass_kg(Index p) const { return 1.0 / inv_mass_kg[p]; }
};

// Grains at rest at the given places. Masses and inertias follow from the model's density.
State make_state(const Model& model, const std::vector<Vec3>& x_m, const std::vector<double>& r_m);

}  // namespace flume
