#pragma once
// One explicit step of velocity Verlet, as LIGGGHTS' nve/sphere does it: the positions move
// by the drift the previous step prepared, the neighbour lists are rebuilt if a grain may have
// moved too far, then one pass over the grains evaluates the contacts and integrates (second
// half kick to t, first half kick and drift of the next step) and sums the wall loads a chunk of
// grains at a time, and the chunks' sums are added up.
// After step() x_m and the state's velocities (State::velocity_m_s) are synchronous, at t_s.
#include <vector>

#include "sim/model.hpp"
#include "sim/state.hpp"

namespace flume {

struct StageTimes {
  double neighbors_s = 0;  // the rebuild check, and the rebuilds
  double contacts_s = 0;   // the pass: grain and wall contacts, the integration, the wall loads' chunks
  double loads_s = 0;      // the wall loads added up from their chunks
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

// Moves the split of the grains among the threads towards equal busy times. An even split in
// grains is not even in work: the grains of a range that evaluate pairs from earlier ranges again
// (most of them across the periodic wrap) cost more, and so do the dense parts of a flow. Each
// range's cost per grain is taken as this pass measured it, the boundaries are placed where the
// cumulative cost divides evenly, and the split moves a quarter of the way there, so that one
// noisy pass (time stolen from a virtual CPU) cannot throw it; each boundary stays within 0.4 of
// an even range of its even place. The bits do not depend on the split (see Pass in step.cpp).
// busy_s: each thread's time in the pass just made. step() calls it; it is here for its test.
void rebalance(ThreadSplit& split, std::int64_t n, const std::vector<double>& busy_s);

// Whether the thread of the range [begin, end), not the first, takes the shares of its pairs
// across the periodic x boundary from the threads of their i, rather than evaluating those pairs
// again itself (see Pass in step.cpp): where those i lie before the i of its other pairs with
// earlier ranges (contacts.local_reach before begin), so that their shares come first in each of
// its grains' sums, and where the range holds grains such pairs reach. The pass asks it; it is
// here for its test.
bool takes_wrapped_shares(const ContactList& contacts, std::int64_t begin, std::int64_t end);

}  // namespace flume
