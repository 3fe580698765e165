#pragma once
// One explicit step of velocity Verlet, as LIGGGHTS' nve/sphere does it: the positions move
// by the drift the previous step prepared, the neighbour lists are rebuilt if a grain may have
// moved too far, then one pass over the grains evaluates the contacts and integrates (second
// half kick to t, first half kick and drift of the next step), and the wall loads are summed.
// After step() x_m, v_m_s and w_rad_s are synchronous (positions and velocities at t_s).
#include "sim/model.hpp"
#include "sim/state.hpp"

namespace flume {

struct StageTimes {
  double neighbors_s = 0;  // the rebuild check, and the rebuilds
  double contacts_s = 0;   // the pass: grain and wall contacts, and the integration
  double loads_s = 0;      // the wall loads
  std::int64_t steps = 0;
  double total_s() const { return neighbors_s + contacts_s + loads_s; }
};

// Builds the lists and evaluates the forces of the initial state, so the first step can kick.
// Call it again after changing positions, velocities, masses, or the model's laws or gravity
// from outside.
// Lists::keep_while_valid keeps the lists when the grains, their radii and the skin are as they
// were built and no grain has moved out of the lists' margin (changed velocities, say, or
// springs): a rebuild then would find the same pairs, at the cost of a neighbour search.
enum class Lists { rebuild, keep_while_valid };
void initialize(const Model& model, State& state, Lists lists = Lists::rebuild);

// Advances the state by model.dt_s. Applies the model's release (block velocity) when the step
// reaches t = 0. Pass times to accumulate per-stage wall-clock time.
void step(const Model& model, State& state, StageTimes* times = nullptr);

}  // namespace flume
