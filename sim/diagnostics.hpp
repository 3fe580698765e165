#pragma once
// Read-only measures of a state: energies and health (divergence) checks.
#include <string>

#include "sim/model.hpp"
#include "sim/state.hpp"

namespace flume {

struct Energy {
  double translational_j = 0, rotational_j = 0;
  double potential_j = 0;  // gravity, relative to the origin of the flume frame
  double elastic_j = 0;    // normal and tangential springs of the current contacts
  double total_j() const { return translational_j + rotational_j + potential_j + elastic_j; }
};
Energy energy(const Model& model, const State& state);

// Why a run must stop, or an empty string when it is healthy: a NaN, runaway speeds, or a
// grain that went through a solid wall.
std::string divergence(const Model& model, const State& state);

// The restitution of a head-on impact at the model's own time step, of two of its smallest grains
// (wall: one of them against a flat wall), averaged over where in a step the contact begins. The
// dashpot sees half-step velocities (as in LIGGGHTS), so at few steps per contact e falls short
// of the law's own, clamped_restitution(zeta), to first order in the step: with 20 steps per
// contact the mean by 2.8 % at e = 0.3 and 1.0 % at e = 0.5 (single impacts, by the phase, from
// +2 % to -8 % and from +2 % to -4 %), with 200 by a tenth of that. `flume check` and the run's
// log report it.
double restitution_at_step(const Model& model, bool wall);
// The law's restitution as the step goes to zero, for the same impact.
double restitution_as_dt_to_zero(const Model& model, bool wall);

// Small deterministic hash of the grain state (positions, velocities, spins, ids), for
// determinism checks.
std::uint64_t state_hash(const State& state);

}  // namespace flume
