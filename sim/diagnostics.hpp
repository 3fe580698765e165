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

// Small deterministic hash of the grain state (positions, velocities, spins, ids), for
// determinism checks.
std::uint64_t state_hash(const State& state);

}  // namespace flume
