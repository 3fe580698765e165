#include "sim/neighbors.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "sim/team.hpp"
#include "sim/walls.hpp"

namespace flume {
namespace {

// Where thread `thread` of `threads` begins, when n grains are shared evenly in contiguous ranges.
std::size_t first_of_range(std::size_t n, int thread, int threads) { return n * std::size_t(thread) / std::size_t(threads); }

// The bounds of grains' velocities, componentwise: the near pairs' frame is their middle
// (State::frame_m_s), taken where the near pairs are chosen.
struct VelocityBounds {
  Vec3 lo = Vec3::Constant(std::numeric_limits<double>::infinity()), hi = -lo;
  void take(const std::vector<Vec3>& v_m_s, std::size_t p0, std::size_t p1) {
    Vec3 l = lo, h = hi;  // in registers: the velocities' stores may alias the bounds
    for (std::size_t p = p0; p < p1; ++p) l = l.cwiseMin(v_m_s[p]), h = h.cwiseMax(v_m_s[p]);
    lo = l, hi = h;
  }
  void take(const VelocityBounds& o) { lo = lo.cwiseMin(o.lo), hi = hi.cwiseMax(o.hi); }
  // None for no grains or no velocities (bounds still infinite), or for a diverging run (until it stops).
  Vec3 frame_m_s() const {
    const Vec3 middle = 0.5 * (lo + hi);
    return middle.allFinite() ? middle : Vec3::Zero();
  }
};

// A choice of near pairs for the gap gap_m (ContactList::near_gap_m), among grains whose velocities
// lie within v: the near pairs' frame is v's middle, and their grains have not moved since.
void count_choice(State& s, double gap_m, const VelocityBounds& v) {
  s.contacts.near_gap_m = gap_m;
  s.frame_m_s = v.frame_m_s();
  s.moved_since_near_m = 0;
  ++s.contacts.choices;
}

// Whether a pair apart, dist2_m2 the square of its centres' distance, is near for the gap gap_m
// (infinite: every pair).
inline bool within_gap(double dist2_m2, double ri_m, double rj_m, double gap_m) {
  const double reach_m = ri_m + rj_m + gap_m;
  return dist2_m2 < reach_m * reach_m;
}

double max_wall_travel(const Model& model, double t0, double t1) {
  double travel = 0;
  for (const auto& w : model.walls) travel = std::max(travel, (w.offset_m(t1) - w.offset_m(t0)).norm());
  return travel;
}

// Old tangential histories, keyed by stable id so they survive re-sorting.
// Each entry is stored under the smaller id; shear is oriented from that grain's side.
struct HistoryIndex {
  std::vector<std::int32_t> start;          // (max id + 2)
  std::vector<std::uint32_t> partner;       // other grain id, or wall index
  std::vector<Vec3> shear;

  template <class KeyFn>
  void build(std::size_t max_id, std::size_t count, KeyFn key) {
    start.assign(max_id + 2, 0);
    for (std::size_t k = 0; k < count; ++k) {
      std::uint32_t owner;
      std::uint32_t other;
      Vec3 s;
      if (key(k, owner, other, s)) ++start[owner + 1];
    }
    for (std::size_t a = 1; a < start.size(); ++a) start[a] += start[a - 1];
    partner.resize(start.back());
    shear.resize(start.back());
    std::vector<std::int32_t> fill(start.begin(), start.end() - 1);
    for (std::size_t k = 0; k < count; ++k) {
      std::uint32_t owner, other;
      Vec3 s;
      if (key(k, owner, other, s)) {
        partner[fill[owner]] = other;
        shear[fill[owner]] = s;
        ++fill[owner];
      }
    }
  }
  bool find(std::uint32_t owner, std::uint32_t other, Vec3& out) const {
    if (owner + 1 >= start.size()) return false;
    for (std::int32_t e = start[owner]; e < start[owner + 1]; ++e)
      if (partner[e] == other) {
        out = shear[e];
        return true;
      }
    return false;
  }
};

template <class T>
void permute(std::vector<T>& v, const std::vector<Index>& order) {
  std::vector<T> out(order.size());
  for (std::size_t k = 0; k < order.size(); ++k) out[k] = v[order[k]];
  v.swap(out);
}

// Reorders (or, with fewer indices, filters) every per-grain array: row k <- row order[k].
// The next drift (x_next_m) is not made yet and is only resized; the earlier half step moves with
// its grains, as the velocities at t are read from it.
void permute_grains(State& s, const std::vector<Index>& order) {
  permute(s.x_m, order), permute(s.v_half_m_s, order), permute(s.w_half_rad_s, order);
  permute(s.v_half_prev_m_s, order), permute(s.w_half_prev_rad_s, order);
  permute(s.r_m, order), permute(s.inv_mass_kg, order), permute(s.inv_inertia_kg_m2, order), permute(s.id, order);
  s.x_next_m.resize(order.size());
}

struct Grid {
  Vec3 lo;
  Vec3 cell;        // cell edge per axis [m]
  int n[3];
  bool wrap[3];
  double len[3];    // periodic lengths
  int cell_of(const Vec3& x, int axis) const {
    int c = int(std::floor((x[axis] - lo[axis]) / cell[axis]));
    return std::clamp(c, 0, n[axis] - 1);
  }
  std::int64_t index(int cx, int cy, int cz) const { return (std::int64_t(cx) * n[1] + cy) * n[2] + cz; }
};

Grid make_grid(const Model& model, const State& s) {
  const std::size_t np = s.size();
  const double cutoff = 2.0 * model.r_max_m + model.skin_m;
  Vec3 lo = Vec3::Constant(1e300), hi = Vec3::Constant(-1e300);
  for (std::size_t p = 0; p < np; ++p) {
    lo = lo.cwiseMin(s.x_m[p]);
    hi = hi.cwiseMax(s.x_m[p]);
  }
  if (np == 0) lo = hi = Vec3::Zero();
  Grid g;
  const bool periodic[3] = {model.periodic.x, model.periodic.y, false};
  const double plo[3] = {model.periodic.x_lo_m, model.periodic.y_lo_m, 0};
  const double plen[3] = {model.periodic.x_len_m, model.periodic.y_len_m, 0};
  for (int a = 0; a < 3; ++a) {
    g.wrap[a] = periodic[a];
    g.len[a] = plen[a];
    if (periodic[a]) {
      g.n[a] = std::max(1, int(std::floor(plen[a] / cutoff)));
      g.lo[a] = plo[a];
      g.cell[a] = plen[a] / g.n[a];
      // Fewer than 3 cells would visit one neighbour cell twice; the model rejects such boxes.
    } else {
      g.lo[a] = lo[a];
      g.n[a] = std::max(1, int(std::floor((hi[a] - lo[a]) / cutoff)) + 1);
      g.cell[a] = cutoff;
    }
  }
  return g;
}

// The grain pairs of a contiguous range of grains, as their i, in pair order, and their wall pairs,
// in grain order: what a thread of the search finds, or what a checkpoint restores (one range of
// every grain). lay_out_lists puts the parts together.
struct ListPart {
  std::size_t p0 = 0, p1 = 0;        // the grains [p0, p1)
  std::vector<std::int32_t> first;   // (p1 - p0 + 1): grain p's pairs are [first[p - p0], first[p - p0 + 1]) of the part's
  std::vector<Index> j;
  std::vector<std::uint8_t> image;   // ContactList::image_flags
  struct Spring {                    // a pair given a spring: touching
    std::int32_t pair;               // its place in the part
    Index i;
    Vec3 shear_m;
  };
  std::vector<Spring> springs;       // in pair order
  // The near pairs, where the search chose them too (near_first is empty otherwise): their places in
  // the part, in pair order, grain p's [near_first[p - p0], near_first[p - p0 + 1]).
  std::vector<std::int32_t> near, near_first;
  VelocityBounds velocities;         // of the part's grains, where the search chose
  std::vector<Index> wall_p;         // the grain-wall pairs, in grain order
  std::vector<std::int16_t> wall;
  std::vector<Vec3> wall_shear_m;
};

// The pass's lists (index_contact_lists) from the parts of consecutive ranges of grains, which
// together hold every grain: each part is laid out at the place the parts before it give, by the
// thread of its number when there are as many parts as threads (a search's), else by the caller (a
// checkpoint's one part). Where the parts hold their near pairs (a search's), those are the near
// pairs, each touching one with its spring; else those given a spring stand for them until
// update_near_pairs chooses.
void lay_out_lists(State& s, const std::vector<ListPart>& parts) {
  const std::size_t n = s.size(), count = parts.size();
  ContactList& C = s.contacts;
  WallPairList& W = s.wall_pairs;
  // Where each part's pairs, springs and wall pairs go.
  const bool chosen = !parts.empty() && !parts[0].near_first.empty();
  std::vector<std::int32_t> pairs_before(count + 1, 0), near_before(count + 1, 0), walls_before(count + 1, 0);
  for (std::size_t k = 0; k < count; ++k) {
    pairs_before[k + 1] = pairs_before[k] + std::int32_t(parts[k].j.size());
    near_before[k + 1] = near_before[k] + std::int32_t(chosen ? parts[k].near.size() : parts[k].springs.size());
    walls_before[k + 1] = walls_before[k] + std::int32_t(parts[k].wall_p.size());
  }
  C.first.resize(n + 1), C.first[n] = pairs_before[count];
  C.j.resize(std::size_t(pairs_before[count])), C.image.resize(C.j.size()), C.near_of.resize(C.j.size());
  C.near.resize(std::size_t(near_before[count])), C.contact.resize(C.near.size());
  C.passes = 1;
  if (chosen) C.near_first.resize(n + 1), C.near_first[n] = near_before[count];
  W.p.resize(std::size_t(walls_before[count])), W.wall.resize(W.p.size()), W.shear.resize(W.p.size());
  W.force.assign(W.p.size(), Vec3::Zero()), W.touching.resize(W.p.size()), W.start.resize(n + 1), W.start[n] = walls_before[count];
  std::vector<std::int64_t> reach(count, 0), wrapped_until(count, 0), wrapped_from(count, std::int64_t(n));
  auto lay_out = [&](std::size_t k) {
    const ListPart& P = parts[k];
    const std::int32_t at = pairs_before[k];
    for (std::size_t p = P.p0; p < P.p1; ++p) {
      C.first[p] = at + P.first[p - P.p0];
      for (std::int32_t a = P.first[p - P.p0]; a < P.first[p - P.p0 + 1]; ++a) {
        if (ContactList::image_x(P.image[a]) == 0) {
          reach[k] = std::max<std::int64_t>(reach[k], P.j[a] - std::int64_t(p));
        } else {
          wrapped_until[k] = std::max<std::int64_t>(wrapped_until[k], std::int64_t(p) + 1);
          wrapped_from[k] = std::min<std::int64_t>(wrapped_from[k], P.j[a]);
        }
      }
    }
    std::copy(P.j.begin(), P.j.end(), C.j.begin() + at);
    std::copy(P.image.begin(), P.image.end(), C.image.begin() + at);
    std::fill_n(C.near_of.begin() + at, P.j.size(), -1);
    // A near pair given a spring touches (as of pass 1, C.passes), the others are apart.
    auto lay_out_near = [&](std::int32_t place, std::int32_t a, Index i, const ListPart::Spring* spring) {
      C.near_of[a] = place;
      C.near[place] = {a, i, C.j[a], C.image[a]};
      C.contact[place] = spring ? ContactList::Contact{C.passes, spring->shear_m} : ContactList::Contact{0, Vec3::Zero()};
    };
    if (chosen) {
      std::size_t u = 0;  // the springs, in pair order too
      for (std::size_t p = P.p0; p < P.p1; ++p) {
        C.near_first[p] = near_before[k] + P.near_first[p - P.p0];
        for (std::int32_t m = P.near_first[p - P.p0]; m < P.near_first[p - P.p0 + 1]; ++m) {
          const bool touching = u < P.springs.size() && P.springs[u].pair == P.near[m];
          lay_out_near(near_before[k] + m, at + P.near[m], Index(p), touching ? &P.springs[u++] : nullptr);
        }
      }
    } else {
      for (std::size_t u = 0; u < P.springs.size(); ++u)
        lay_out_near(near_before[k] + std::int32_t(u), at + P.springs[u].pair, P.springs[u].i, &P.springs[u]);
    }
    const std::int32_t wall_at = walls_before[k];
    std::copy(P.wall_p.begin(), P.wall_p.end(), W.p.begin() + wall_at);
    std::copy(P.wall.begin(), P.wall.end(), W.wall.begin() + wall_at);
    std::copy(P.wall_shear_m.begin(), P.wall_shear_m.end(), W.shear.begin() + wall_at);
    for (std::size_t w = 0; w < P.wall_p.size(); ++w) W.touching[std::size_t(wall_at) + w] = !P.wall_shear_m[w].isZero(0.0);
    for (std::size_t p = P.p0, w = 0; p < P.p1; ++p) {
      while (w < P.wall_p.size() && P.wall_p[w] < Index(p)) ++w;
      W.start[p] = wall_at + std::int32_t(w);
    }
  };
  Team& team = Team::current();
  if (std::size_t(team.size()) == count) {
    team.run([&](int thread) { lay_out(std::size_t(thread)); });
  } else {
    for (std::size_t k = 0; k < count; ++k) lay_out(k);
  }
  C.local_reach = *std::max_element(reach.begin(), reach.end());
  C.wrapped_until = *std::max_element(wrapped_until.begin(), wrapped_until.end());
  C.wrapped_from = *std::min_element(wrapped_from.begin(), wrapped_from.end());
  if (!chosen) {  // not indexed by grain: the next update_near_pairs chooses the near pairs
    C.near_first.clear();
    C.near_gap_m = std::numeric_limits<double>::infinity();
  }
}

// The near pairs: the touching ones, and those whose gap is now under gap_m (every pair when gap_m
// is infinite). Each takes its contact from the near pairs it replaces: a touching pair is near in
// both. Chosen by every thread at once, each for a contiguous range of grains, into lists of its
// own, which then go where the counts of the ranges before it put them, so the list is the same
// whatever the thread count; the pairs are visited once. Joined by one thread, the lists made the
// neighbour stage 1.6x as long at 300,000 grains (BENCHMARKS.md, session 22).
void index_near_pairs(const Model& model, State& s, double gap_m) {
  ContactList& C = s.contacts;
  const std::size_t n = s.size();
  const bool all = std::isinf(gap_m);
  const ImageShifts shifts(model);
  Team& team = Team::current();
  const int threads = team.size();
  auto first_grain = [&](int thread) { return first_of_range(n, thread, threads); };
  std::vector<std::int64_t> before(threads + 1, 0);  // near pairs in the ranges before each
  const bool with_velocities = s.v_half_m_s.size() == n;
  std::vector<VelocityBounds> velocities(threads);  // of each range's grains
  C.near_first.resize(n + 1);
  C.near_first[0] = 0;
  C.chosen.resize(std::size_t(threads));
  team.run([&](int thread) {
    const std::size_t p0 = first_grain(thread), p1 = first_grain(thread + 1);
    auto& [chosen_near, chosen_contact] = C.chosen[std::size_t(thread)];
    // Plain pointers and values, each thread's own: the near pairs' image flags are bytes, whose
    // stores may alias anything, so what the loop read through C or s, or through a reference, it
    // would read again at every pair (BENCHMARKS.md, session 26).
    const std::int32_t* first = C.first.data();
    const Index* j = C.j.data();
    const std::uint8_t* image = C.image.data();
    const ContactList::Contact* contact = C.contact.data();
    const std::uint32_t passes = C.passes;
    const Vec3* x = s.x_m.data();
    const double* r = s.r_m.data();
    const double gap = gap_m;
    const bool every = all;
    const ImageShifts image_shifts = shifts;
    std::int32_t *near_first = C.near_first.data(), *near_of = C.near_of.data();
    ContactList::Near* out = chosen_near.data();
    ContactList::Contact* out_contact = chosen_contact.data();
    std::int32_t count = 0, room = std::int32_t(chosen_near.size());
    for (std::size_t p = p0; p < p1; ++p) {
      // Room for all of p's pairs: an eighth more (reserved, as resize alone would double it).
      if (room - count < first[p + 1] - first[p]) {
        room = count + (first[p + 1] - first[p]) + std::max(64, count / 8);
        chosen_near.reserve(std::size_t(room)), chosen_contact.reserve(std::size_t(room));
        chosen_near.resize(std::size_t(room)), chosen_contact.resize(std::size_t(room));
        out = chosen_near.data(), out_contact = chosen_contact.data();
      }
      for (std::int32_t k = first[p], k1 = first[p + 1]; k < k1; ++k) {
        const std::int32_t was = near_of[k];
        const bool touching = was >= 0 && contact[was].found_touching_in(passes);  // as ContactList::touching
        const Index q = j[k];
        if (!touching && !every && !within_gap(image_shifts.separation(x[p], x[q], image[k]).squaredNorm(), r[p], r[q], gap)) {
          near_of[k] = -1;
          continue;
        }
        out[count] = {k, Index(p), q, image[k]};
        out_contact[count] = touching ? contact[was] : ContactList::Contact{0, Vec3::Zero()};
        near_of[k] = count++;  // within the range, for now
      }
      near_first[p + 1] = count;  // within the range, for now
    }
    before[thread + 1] = count;
    if (with_velocities) velocities[std::size_t(thread)].take(s.v_half_m_s, p0, p1);
  });
  for (int thread = 1; thread < threads; ++thread) velocities[0].take(velocities[std::size_t(thread)]);
  for (int thread = 0; thread < threads; ++thread) before[thread + 1] += before[thread];
  // A list that outgrows its room gets an eighth more, not the twice as much that resize would give.
  const std::size_t count = std::size_t(before[threads]);
  if (C.near.capacity() < count) C.near.reserve(count + count / 8), C.contact.reserve(count + count / 8);
  C.near.resize(count), C.contact.resize(count);
  team.run([&](int thread) {
    const auto& [chosen_near, chosen_contact] = C.chosen[std::size_t(thread)];
    const std::int32_t offset = std::int32_t(before[thread]), chosen = std::int32_t(before[thread + 1]) - offset;
    std::copy_n(chosen_near.data(), chosen, C.near.data() + offset);
    std::copy_n(chosen_contact.data(), chosen, C.contact.data() + offset);
    if (offset == 0) return;
    std::int32_t *near_first = C.near_first.data(), *near_of = C.near_of.data();
    for (std::size_t p = first_grain(thread), p1 = first_grain(thread + 1); p < p1; ++p) near_first[p + 1] += offset;
    for (std::int32_t a = offset; a < offset + chosen; ++a) near_of[C.near[a].pair] = a;
  });
  count_choice(s, gap_m, velocities[0]);
}

// The near pairs' bound holds with room for rounding (positions are known to about 1e-15 m).
constexpr double kNearRounding_m = 1e-9;

// The gap under which a pair is near, for a choice now (ContactList::near_gap_m): infinite, every
// pair, where that would be no narrower than the lists. The gap lets the grains move kAheadPasses
// passes at the last pass's fastest drift before the next choice. A choice tests every listed pair
// once, which in the EX scene costs about three passes: with 16 passes the scene chose too often,
// and with 64 its passes tested wider shells (BENCHMARKS.md, session 23). A bed at rest, with no
// drift, takes the floor, a small part of the skin: the benchmark's bed, whose grains barely drift,
// tested 1.49 pairs a grain with 1/1024 and 1.34 with 1/4096, which ran 2-3 % faster on 2 threads;
// 1/16384 chose too often (session 27).
double choice_gap_m(const Model& model, const State& s) {
  constexpr double kAheadPasses = 32, kFloorOfSkin = 1.0 / 4096;
  const double gap_m = std::max(2.0 * kAheadPasses * s.drift_m, kFloorOfSkin * model.skin_m) + kNearRounding_m;
  // A listed pair is at most two skins apart (needs_rebuild).
  const bool narrower = model.near_pairs_only && gap_m < 2.0 * model.skin_m;
  return narrower ? gap_m : std::numeric_limits<double>::infinity();
}

}  // namespace

bool near_pairs_hold(const Model& model, const State& s) {
  const ContactList& C = s.contacts;
  const bool indexed = C.near_first.size() == s.size() + 1;
  return indexed && (std::isinf(C.near_gap_m) ||
                     (model.near_pairs_only && 2.0 * s.moved_since_near_m + kNearRounding_m < C.near_gap_m));
}

void update_near_pairs(const Model& model, State& s) {
  if (near_pairs_hold(model, s)) return;
  index_near_pairs(model, s, choice_gap_m(model, s));
}

ImageShifts::ImageShifts(const Model& model) {
  for (int f = 0; f <= ContactList::kShiftBits; ++f) {
    const double sx = ContactList::image_x(std::uint8_t(f)) * model.periodic.x_len_m;
    const double sy = ContactList::image_y(std::uint8_t(f)) * model.periodic.y_len_m;
    const bool second = f & ContactList::kSecond;
    double* t = shift_[f];
    t[0] = second ? sx : 0.0, t[1] = second ? sy : 0.0, t[2] = t[3] = 0.0;
    t[4] = second ? 0.0 : sx, t[5] = second ? 0.0 : sy, t[6] = t[7] = 0.0;
  }
}

void index_contact_lists(State& s, const PairRecords& P) {
  // One part of every grain. Pair order groups the pairs by i, keeping the given order within a
  // grain (a checkpoint gives them grouped already, so the order is its).
  const std::size_t n = s.size();
  std::vector<ListPart> parts(1);
  ListPart& part = parts[0];
  part.p0 = 0, part.p1 = n;
  part.first.assign(n + 1, 0);
  for (std::size_t k = 0; k < P.size(); ++k) ++part.first[P.i[k] + 1];
  for (std::size_t p = 0; p < n; ++p) part.first[p + 1] += part.first[p];
  part.j.resize(P.size()), part.image.resize(P.size());
  std::vector<std::int32_t> fill(part.first.begin(), part.first.end() - 1), given(P.size());
  for (std::size_t k = 0; k < P.size(); ++k) {
    const std::int32_t a = fill[P.i[k]]++;
    given[a] = std::int32_t(k);  // pair a is the checkpoint's k
    part.j[a] = P.j[k];
    part.image[a] = ContactList::image_flags(P.image_x[k], P.image_y[k]);
  }
  for (std::int32_t a = 0; a < std::int32_t(P.size()); ++a)  // in pair order
    if (const std::size_t k = std::size_t(given[a]); !P.shear[k].isZero(0.0)) part.springs.push_back({a, P.i[k], P.shear[k]});
  WallPairList& W = s.wall_pairs;
  part.wall_p.swap(W.p), part.wall.swap(W.wall), part.wall_shear_m.swap(W.shear);
  lay_out_lists(s, parts);
}

PairRecords grain_pairs(const State& s) {
  const ContactList& C = s.contacts;
  PairRecords P;
  P.j = C.j;
  P.i.reserve(C.pairs());
  for (std::size_t p = 0; p + 1 < C.first.size(); ++p) P.i.insert(P.i.end(), C.first[p + 1] - C.first[p], Index(p));
  P.image_x.reserve(C.pairs()), P.image_y.reserve(C.pairs());
  for (std::size_t k = 0; k < C.pairs(); ++k) {
    P.image_x.push_back(std::int8_t(ContactList::image_x(C.image[k])));
    P.image_y.push_back(std::int8_t(ContactList::image_y(C.image[k])));
  }
  // The springs of the touching pairs, which are near; the others have none (spring_m).
  P.shear.assign(C.pairs(), Vec3::Zero());
  for (std::size_t a = 0; a < C.near.size(); ++a)
    if (C.near_touching(a)) P.shear[C.near[a].pair] = C.contact[a].shear_m;
  return P;
}

bool needs_rebuild(const Model& model, const State& s, const SinceBuild& since) {
  if (s.contacts.first.size() != s.size() + 1) return true;
  // A grain pair left out of the lists was a skin apart, or more, where they were built. On each
  // axis two grains' displacements since differ by at most the range of all of them, twice the
  // half range, so the pair cannot touch before twice the half ranges' norm reaches the skin. How
  // the grains move against each other decides, not how far they move: a flow that moves much as
  // a whole keeps its lists (BENCHMARKS.md, session 25).
  if (2.0 * since.half_range_m.norm() > model.skin_m) return true;
  // A grain left out of a wall's pairs was a skin from that wall: it cannot touch it before its own
  // distance and the wall's travel add up to the skin. A grain past a periodic boundary is wrapped
  // back at a build, so it never goes past by more than a skin either.
  const bool places_matter = !model.walls.empty() || model.periodic.x || model.periodic.y;
  return places_matter && since.farthest_m + max_wall_travel(model, s.t_at_build_s, s.t_s) > model.skin_m;
}

SinceBuild since_build(const State& s) {
  if (s.x_at_build_m.size() != s.size()) return SinceBuild::unknown();
  if (s.size() == 0) return {};
  double farthest2_m2 = 0;
  Vec3 lo = Vec3::Constant(std::numeric_limits<double>::infinity()), hi = -lo;
  for (std::size_t p = 0; p < s.size(); ++p) {
    const Vec3 moved_m = s.x_m[p] - s.x_at_build_m[p];
    farthest2_m2 = std::max(farthest2_m2, moved_m.squaredNorm());
    lo = lo.cwiseMin(moved_m), hi = hi.cwiseMax(moved_m);
  }
  return {std::sqrt(farthest2_m2), 0.5 * (hi - lo)};
}

// How much farther apart than touching a pair found in a build is still looked up in the history [m]:
// far more than the rounding of a distance between grains within 8 m (about 1e-15 m).
constexpr double kTouchRoom_m = 1e-9;

void rebuild_neighbors(const Model& model, State& s) {
  // 1. Wrap periodic coordinates back into the box.
  for (std::size_t p = 0; p < s.size(); ++p) {
    if (model.periodic.x) {
      double& x = s.x_m[p].x();
      x -= model.periodic.x_len_m * std::floor((x - model.periodic.x_lo_m) / model.periodic.x_len_m);
    }
    if (model.periodic.y) {
      double& y = s.x_m[p].y();
      y -= model.periodic.y_len_m * std::floor((y - model.periodic.y_lo_m) / model.periodic.y_len_m);
    }
  }

  // 2. Remember the touching contacts' history by stable id.
  GrainId max_id = 0;
  for (GrainId id : s.id) max_id = std::max(max_id, id);
  HistoryIndex pair_hist, wall_hist;
  {
    // The touching pairs are near: their springs are read there, not from a copy of every pair.
    const ContactList& C = s.contacts;
    pair_hist.build(max_id, C.near.size(), [&](std::size_t a, std::uint32_t& owner, std::uint32_t& other, Vec3& sh) {
      if (!C.near_touching(a) || C.contact[a].shear_m.isZero(0.0)) return false;
      const GrainId ia = s.id[C.near[a].i], ib = s.id[C.near[a].j];
      owner = std::min(ia, ib);
      other = std::max(ia, ib);
      sh = (ia < ib) ? C.contact[a].shear_m : Vec3(-C.contact[a].shear_m);
      return true;
    });
    const WallPairList& W = s.wall_pairs;
    wall_hist.build(max_id, W.size(), [&](std::size_t k, std::uint32_t& owner, std::uint32_t& other, Vec3& sh) {
      if (W.shear[k].isZero(0.0)) return false;
      owner = s.id[W.p[k]];
      other = std::uint32_t(W.wall[k]);
      sh = W.shear[k];
      return true;
    });
  }

  // 3. Drop grains that left through the outlet.
  {
    std::vector<Index> keep;
    keep.reserve(s.size());
    for (std::size_t p = 0; p < s.size(); ++p)
      if (s.x_m[p].x() <= model.outlet_x_m) keep.push_back(Index(p));
    if (keep.size() != s.size()) {
      s.removed += std::int64_t(s.size() - keep.size());
      permute_grains(s, keep);
    }
  }
  const std::size_t n = s.size();

  // 4. Sort grains by cell (counting sort), so that neighbours sit close in memory.
  Grid g = make_grid(model, s);
  std::vector<std::int64_t> cell_of(n);
  const std::int64_t ncells = std::int64_t(g.n[0]) * g.n[1] * g.n[2];
  std::vector<std::int32_t> cell_start(ncells + 1, 0);
  for (std::size_t p = 0; p < n; ++p) {
    cell_of[p] = g.index(g.cell_of(s.x_m[p], 0), g.cell_of(s.x_m[p], 1), g.cell_of(s.x_m[p], 2));
    ++cell_start[cell_of[p] + 1];
  }
  for (std::int64_t c = 0; c < ncells; ++c) cell_start[c + 1] += cell_start[c];
  {
    std::vector<Index> order(n);
    std::vector<std::int32_t> fill(cell_start.begin(), cell_start.end() - 1);
    for (std::size_t p = 0; p < n; ++p) order[fill[cell_of[p]]++] = Index(p);
    permute_grains(s, order);
  }

  // 5. Grain pairs and grain-wall pairs within the skin: each thread scans a contiguous range of
  //    grains into a part of its own; the parts are laid out in order, each by its thread, so the
  //    lists are the same whatever the thread count. Joined into one list of every pair, which one
  //    thread then laid out again, with the wall pairs found by that thread too, the EX scene's
  //    builds took 2.2 ms each on 2 threads against 1.8 (BENCHMARKS.md, session 34).
  const double skin = model.skin_m;
  std::vector<Vec3> wlo(model.walls.size()), whi(model.walls.size());
  std::vector<std::uint8_t> wall_active(model.walls.size());
  for (std::size_t w = 0; w < model.walls.size(); ++w) {
    wall_box_at(model.walls[w], s.t_s, wlo[w], whi[w]);
    wall_active[w] = model.walls[w].active(s.t_s);
  }
  // The search chooses the near pairs as well, from the distances it has, as index_near_pairs would
  // right after it: the pairs given a spring, and those within the gap. That choice tested every
  // pair again: 292 us of the 1.8 ms of a build in the EX scene on 2 threads (BENCHMARKS.md,
  // session 34); a build of the bench's bed took 1,765-1,822 us with it and 1,622-1,635 without
  // (session 35).
  const double gap_m = choice_gap_m(model, s);
  const bool with_velocities = s.v_half_m_s.size() == n;
  Team& team = Team::current();
  std::vector<ListPart> parts(std::size_t(team.size()));
  team.run([&](int thread) {
    ListPart& part = parts[std::size_t(thread)];
    part.p0 = first_of_range(n, thread, team.size()), part.p1 = first_of_range(n, thread + 1, team.size());
    part.first.resize(part.p1 - part.p0 + 1), part.near_first.resize(part.first.size());
    // Plain pointers and values: the image flags are bytes, whose stores may alias anything read
    // through s or a reference (see index_near_pairs).
    const Vec3* x = s.x_m.data();
    const double* r = s.r_m.data();
    const std::int32_t* cell_first = cell_start.data();
    const double skin_m = skin;
    // The partners of one grain within the skin, with their image flags and distances, in the order
    // found: each candidate is written, and kept when within (no branch on it to mispredict: about
    // half the candidates are), then recorded.
    struct Partner {
      Index j;
      std::uint8_t image;
      double dist2_m2;  // the squared distance of the centres
    };
    thread_local std::vector<Partner> partners;
    for (std::size_t pi = part.p0; pi < part.p1; ++pi) {
      const Index i = Index(pi);
      part.first[pi - part.p0] = std::int32_t(part.j.size()), part.near_first[pi - part.p0] = std::int32_t(part.near.size());
      const Vec3 xi = x[i];
      const double ri = r[i];
      const int c[3] = {g.cell_of(xi, 0), g.cell_of(xi, 1), g.cell_of(xi, 2)};
      std::size_t found = 0;
      // The cells of one x and y are contiguous along z (Grid::index) and z is never periodic,
      // so the three cells at each of the 9 columns are one run of grains.
      const std::int64_t z0 = std::max(c[2] - 1, 0), z1 = std::min(c[2] + 1, g.n[2] - 1);
      for (int dx = -1; dx <= 1; ++dx)
        for (int dy = -1; dy <= 1; ++dy) {
          int cc[2] = {c[0] + dx, c[1] + dy};
          int img[2] = {0, 0};
          bool skip = false;
          for (int a = 0; a < 2; ++a) {
            if (cc[a] < 0 || cc[a] >= g.n[a]) {
              if (!g.wrap[a]) { skip = true; break; }
              img[a] = cc[a] < 0 ? -1 : 1;
              cc[a] -= img[a] * g.n[a];
            }
          }
          if (skip) continue;
          const Vec3 shift(img[0] * g.len[0], img[1] * g.len[1], 0.0);
          const std::int64_t column = g.index(cc[0], cc[1], 0);
          // The grains are sorted by cell: a column's partners after i are its grains from i + 1 on.
          const std::int32_t j0 = std::max(cell_first[column + z0], std::int32_t(i) + 1), j1 = cell_first[column + z1 + 1];
          if (j1 <= j0) continue;
          if (partners.size() < found + std::size_t(j1 - j0)) partners.resize(found + std::size_t(j1 - j0));
          const std::uint8_t image = ContactList::image_flags(img[0], img[1]);
          Partner* out = partners.data();
          for (std::int32_t jj = j0; jj < j1; ++jj) {
            const double reach = ri + r[jj] + skin_m;
            const double dist2 = (xi - (x[jj] + shift)).squaredNorm();
            out[found] = {jj, image, dist2};
            found += dist2 < reach * reach;
          }
        }
      // A pair found in the history keeps its spring (never zero there), as i sees it. Only a pair
      // that touches where the grains are now can use one: the pass after a build tests the pairs
      // there, and releases the spring of a pair it finds apart (ContactList::Contact). So the
      // history is looked up for those pairs only, with room for rounding: one listed pair in nine
      // in the EX scene, whose search then took 1,050-1,085 us a build against 1,200-1,230 on 2
      // threads (BENCHMARKS.md, session 34).
      const std::size_t at = part.j.size();
      part.j.resize(at + found), part.image.resize(at + found);
      for (std::size_t f = 0; f < found; ++f) {
        const auto [jj, image, dist2] = partners[f];
        const std::int32_t a = std::int32_t(at + f);
        part.j[a] = jj, part.image[a] = image;
        const double touch = ri + r[jj] + kTouchRoom_m;
        bool touching = false;
        if (Vec3 sh; dist2 < touch * touch) {
          const GrainId id_i = s.id[i], id_j = s.id[jj];
          touching = pair_hist.find(std::min(id_i, id_j), std::max(id_i, id_j), sh);
          if (touching) part.springs.push_back({a, i, id_i > id_j ? Vec3(-sh) : sh});
        }
        if (touching || within_gap(dist2, ri, r[jj], gap_m)) part.near.push_back(a);
      }
      for (std::size_t w = 0; w < wlo.size(); ++w) {
        if (!wall_active[w] || box_distance_squared(xi, wlo[w], whi[w]) >= (ri + skin_m) * (ri + skin_m)) continue;
        Vec3 sh = Vec3::Zero();
        wall_hist.find(s.id[i], std::uint32_t(w), sh);
        part.wall_p.push_back(i), part.wall.push_back(std::int16_t(w)), part.wall_shear_m.push_back(sh);
      }
    }
    part.first[part.p1 - part.p0] = std::int32_t(part.j.size()), part.near_first[part.p1 - part.p0] = std::int32_t(part.near.size());
    if (with_velocities) part.velocities.take(s.v_half_m_s, part.p0, part.p1);
  });
  lay_out_lists(s, parts);
  for (std::size_t k = 1; k < parts.size(); ++k) parts[0].velocities.take(parts[k].velocities);
  count_choice(s, gap_m, parts[0].velocities);

  s.x_at_build_m = s.x_m;
  s.t_at_build_s = s.t_s;
  ++s.rebuilds;
}

}  // namespace flume
