#pragma once
// One explicit step, in named stages: integrate (first half kick and drift) -> neighbours ->
// grain contacts -> wall contacts -> gather and second half kick -> wall loads. This is
// velocity Verlet as LIGGGHTS' nve/sphere does it, so the state after step() is synchronous
// (positions and velocities at the same time).
#include "sim/model.hpp"
#include "sim/state.hpp"

namespace flume {

struct StageTimes {
  double integrate_s = 0, neighbors_s = 0, pair_forces_s = 0, wall_forces_s = 0, gather_s = 0, loads_s = 0;
  std::int64_t steps = 0;
  double total_s() const { return integrate_s + neighbors_s + pair_forces_s + wall_forces_s + gather_s + loads_s; }
};

// Builds the lists and evaluates the forces of the initial state, so the first step can kick.
void initialize(const Model& model, State& state);

// Advances the state by model.dt_s. Applies the model's release (block velocity) when the step
// reaches t = 0. Pass times to accumulate per-stage wall-clock time.
void step(const Model& model, State& state, StageTimes* times = nullptr);

}  // namespace flume
