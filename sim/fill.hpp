#pragma once
// Initial conditions: grains placed at random, without overlap and at rest, in the model's
// fill region (the container, or the block upstream of the baffles). Settling under gravity
// and the release are then ordinary steps (step() applies the release at t = 0).
#include "sim/model.hpp"
#include "sim/state.hpp"

namespace flume {

// Deterministic for a given model (its seed): the same bits on every machine.
State make_initial_state(const Model& model);

// A small, portable generator (xoshiro256**, seeded by splitmix64): the standard library's
// distributions differ between implementations, which would break cross-machine determinism.
class Rng {
 public:
  explicit Rng(std::uint64_t seed);
  std::uint64_t next();
  double uniform();  // [0, 1)
 private:
  std::uint64_t s_[4];
};

}  // namespace flume
