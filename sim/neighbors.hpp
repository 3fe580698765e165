#pragma once
// Stage 1 of a step: the neighbour search. A cell grid finds every grain pair and grain-wall
// pair closer than the skin; the lists are reused until the grains may have moved a skin against
// each other, or one may have moved a skin towards a wall (needs_rebuild).
// Grains are re-sorted by cell at each rebuild for memory locality; tangential history is
// carried over by stable grain id, so sorting and rebuilding never change the physics.
#include "sim/model.hpp"
#include "sim/state.hpp"

namespace flume {

// True when the lists built last time may miss a contact, given how far the grains are, or may
// be, from where they were built.
bool needs_rebuild(const Model& model, const State& state, const SinceBuild& since);

// How far the grains are from where the lists were built (unknown: no build). The pass only
// bounds it (step.cpp): this reads every grain's position twice.
SinceBuild since_build(const State& state);

// Wraps periodic positions, drops grains past the outlet, re-sorts and rebuilds both lists, and
// chooses the near pairs as update_near_pairs would. The grain pairs that touch where the grains
// are keep their springs, those apart lose them: a pass at these positions (initialize and step
// make it next) would release them.
void rebuild_neighbors(const Model& model, State& state);

// Lays out the grain pairs for the pass (state.contacts, in pair order, each one near until
// update_near_pairs chooses) and indexes the grain-wall pairs by grain, when a checkpoint restores
// them (a rebuild lays out what its threads found the same way, with the near pairs they chose).
// A spring that is not zero marks a touching contact, which is released when next found apart.
void index_contact_lists(State& state, const PairRecords& pairs);

// The near pairs: a second list within the listed pairs, of those whose gap was under near_gap_m
// where the grains were when it was chosen, and those touching then. A pair with a gap g then
// cannot touch while no grain has moved g/2 since in one frame, so while the grains have moved
// less than half that gap (State::moved_since_near_m, in State::frame_m_s, which moves with the
// grains) the pass tests only the near pairs: a pair left out is apart and holds no spring, as
// its test would have found, so the bits are the same. The gap is what the grains may move in
// some passes at the last pass's fastest drift in that frame. It is measured from where the
// grains are, not from the build: in a flow the grains move together, far from where the lists
// were built and little against each other, so the pass tests the pairs within that gap whatever
// the skin, and a wider skin costs the pass nothing (BENCHMARKS.md, sessions 23 and 24). A quiet
// bed tests half its pairs. Call before each pass; the near pairs are chosen again when the
// grains may have moved too far.
void update_near_pairs(const Model& model, State& state);
// Whether the near pairs as they are hold the pass's contacts.
bool near_pairs_hold(const Model& model, const State& state);

// The grain pairs listed once, in pair order (what index_contact_lists was given, springs as
// they are now): for a checkpoint.
PairRecords grain_pairs(const State& state);

// The periodic shifts that an entry's flags stand for. The shift is added to the pair's j,
// whichever side evaluates, so the separation one grain sees is the exact negative of the
// one its partner sees (a - b == -(b - a) in floating point).
struct ImageShifts {
  explicit ImageShifts(const Model& model);
  // The centre of this grain minus its partner's, in the image the entry names.
  Vec3 separation(const Vec3& x_self, const Vec3& x_partner, std::uint8_t flags) const {
    const double* t = rows(flags);
    return Vec3((x_self.x() + t[0]) - (x_partner.x() + t[4]), (x_self.y() + t[1]) - (x_partner.y() + t[5]),
                x_self.z() - x_partner.z());
  }
  // The entry's shifts as two rows of four, {x, y, 0, 0} added to this grain and the same to the
  // partner, for positions loaded four doubles at a time (step.cpp, find_touches).
  const double* rows(std::uint8_t flags) const { return shift_[flags & ContactList::kShiftBits]; }

 private:
  alignas(32) double shift_[ContactList::kShiftBits + 1][8];  // {x, y, 0, 0} added to this grain, then to the partner
};

// The box of wall w at time t (moving walls translated).
inline void wall_box_at(const Wall& w, double t_s, Vec3& lo, Vec3& hi) {
  const Vec3 off = w.offset_m(t_s);
  lo = w.lo + off;
  hi = w.hi + off;
}

}  // namespace flume
