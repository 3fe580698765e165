#pragma once
// Stage 1 of a step: the neighbour search. A cell grid finds every grain pair and grain-wall
// pair closer than the skin; the lists are reused until some grain has moved half a skin.
// Grains are re-sorted by cell at each rebuild for memory locality; tangential history is
// carried over by stable grain id, so sorting and rebuilding never change the physics.
#include "sim/model.hpp"
#include "sim/state.hpp"

namespace flume {

// True when the lists built last time may miss a contact, given the largest squared
// displacement of a grain since then (the integrator measures it as it moves the grains).
bool needs_rebuild(const Model& model, const State& state, double max_displacement2_m2);

// Wraps periodic positions, drops grains past the outlet, re-sorts and rebuilds both lists.
void rebuild_neighbors(const Model& model, State& state);

// Derives the per-particle indexes of both lists from their pair entries (after a rebuild, or
// after a checkpoint restored the entries) and sizes the per-step outputs.
void index_contact_lists(State& state);

// The box of wall w at time t (moving walls translated).
inline void wall_box_at(const Wall& w, double t_s, Vec3& lo, Vec3& hi) {
  const Vec3 off = w.offset_m(t_s);
  lo = w.lo + off;
  hi = w.hi + off;
}

}  // namespace flume
