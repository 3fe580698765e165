#pragma once
// The mutable simulation state: grains (struct of arrays), contact lists with their history,
// and the clock. Everything step() changes lives here; the Model stays untouched.
#include <bit>
#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

#include "sim/model.hpp"
#include "sim/types.hpp"

namespace flume {

// Grain pairs within the skin, each listed once (i < j in the current order) with its
// tangential spring as i sees it: what the neighbour search finds and a checkpoint stores.
struct PairRecords {
  std::vector<Index> i, j;  // the grains, i < j
  std::vector<std::int8_t> image_x, image_y;  // periodic image of j seen from i (-1, 0, 1)
  std::vector<Vec3> shear;                    // tangential spring of i relative to j [m]
  std::size_t size() const { return i.size(); }
};

// The same pairs as the pass uses them. Each pair is kept once, in pair order (grouped by i,
// ascending): i visits its pairs as they lie. A pair whose two grains fall in different threads'
// ranges is also evaluated by its j (see step.cpp). Either grain can evaluate a pair, with
// mirrored arithmetic (the periodic shift is always applied to the pair's j), so what j
// computes is the exact negative of what i computes, and Newton's third law holds to the bit,
// whoever evaluates.
struct ContactList {
  // flags: bits 0-1 the pair's image_x + 1, bits 2-3 image_y + 1, then this:
  static constexpr std::uint8_t kSecond = 0x10;    // the side evaluating is the pair's j
  static constexpr std::uint8_t kShiftBits = 0x1f;  // what the separation depends on

  // Per pair, in pair order:
  std::vector<std::int32_t> first;   // (n + 1): grain p's pairs, as their i, are [first[p], first[p + 1])
  std::vector<Index> j;
  std::vector<std::uint8_t> image;   // the image flags of j seen from i (no kSecond)
  // How far apart a pair's grains can be in the order (the pass looks only there for pairs across
  // two threads' ranges, and keeps only those grains' sums at hand): j - i <= local_reach [grains]
  // for every pair that does not cross the periodic x boundary, and no pair that does has
  // i >= wrapped_until (0 when none does) or j < wrapped_from.
  std::int64_t local_reach = 0, wrapped_until = 0, wrapped_from = 0;

  // The near pairs, which the pass tests as i (sim/neighbors.hpp), by grain (CSR), in pair order.
  // Every touching pair is near, so only the near pairs carry a contact: the pass reads and writes
  // the records of one list, in the order it tests them, not records scattered among twice as many
  // pairs (BENCHMARKS.md, session 22).
  std::vector<std::int32_t> near_first;  // (n + 1): grain p's are [near_first[p], near_first[p + 1]); empty until chosen
  struct Near {  // a near pair: the pair, with its grains and image flags copied so that the tests
    std::int32_t pair;  // read one stream, not three pair arrays through the pair
    Index i, j;
    std::uint8_t image;
  };
  std::vector<Near> near;
  // What a near pair carries, apart from near: the pass writes these, and another thread's scan
  // reads near's lines, which so stay unwritten.
  struct Contact {
    // The number of the last pass that found the pair touching: a pair found apart needs no
    // write (a flag would have to be cleared at each release, and tested at every overlap test
    // to find the releases). passes counts the passes since the lists were indexed, from 1; an
    // index marks the pairs touching then as of pass 1.
    std::uint32_t touched_in;
    // The tangential spring of i relative to j: a touching pair's as the last pass left it; what
    // it holds for any other pair is left from an earlier contact and is never read.
    Vec3 shear_m;
    bool found_touching_in(std::uint32_t pass) const { return touched_in == pass; }  // by pass number `pass`
  };
  std::vector<Contact> contact;              // per near pair
  std::vector<std::int32_t> near_of;         // per pair: its place in near, or -1 (not near, so apart)
  // Room for each thread's part of a choice of near pairs, before they join near (sim/neighbors.cpp).
  struct Chosen {
    std::vector<Near> near;
    std::vector<Contact> contact;
  };
  std::vector<Chosen> chosen;
  std::uint32_t passes = 1;
  double near_gap_m = 0;  // near: the pairs whose gap was under this when chosen, and the touching ones
  std::int64_t choices = 0;  // of near pairs, since the state was made

  std::size_t pairs() const { return j.size(); }
  bool near_touching(std::size_t a) const { return contact[a].found_touching_in(passes); }  // near pair a, at the last pass
  bool touching(std::size_t k) const {  // pair k, at the last pass
    const std::int32_t a = near_of[k];
    return a >= 0 && near_touching(std::size_t(a));
  }
  Vec3 spring_m(std::size_t k) const {  // zero while apart
    const std::int32_t a = near_of[k];
    return a < 0 ? Vec3::Zero() : spring_of(contact[a].shear_m, near_touching(std::size_t(a)));
  }
  // A pair's spring from its record: the record's while touching, else none (+0.0). Masked, not
  // branched on: in a bed whose contacts open and close, the pass finds a touching pair new often
  // enough, and with no pattern, that the branch would be mispredicted (BENCHMARKS.md, session 21).
  [[gnu::always_inline]] static Vec3 spring_of(const Vec3& record_m, bool touching) {
    const std::uint64_t keep = -std::uint64_t(touching);  // all ones, or zero
    Vec3 spring;
    for (int c = 0; c < 3; ++c) spring[c] = std::bit_cast<double>(std::bit_cast<std::uint64_t>(record_m[c]) & keep);
    return spring;
  }

  static std::uint8_t image_flags(int image_x, int image_y) { return std::uint8_t((image_x + 1) | ((image_y + 1) << 2)); }
  static int image_x(std::uint8_t f) { return (f & 3) - 1; }
  static int image_y(std::uint8_t f) { return ((f >> 2) & 3) - 1; }
};

// Grain-wall candidates, grouped by particle (start is a CSR offset per particle).
struct WallPairList {
  std::vector<Index> p;
  std::vector<std::int16_t> wall;
  std::vector<Vec3> shear;       // tangential spring of the grain relative to the wall [m]
  std::vector<Vec3> force;       // on the grain at the last evaluation [N]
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
// A step's wall load from one chunk of grains, on one wall: the pass sums the loads a chunk at a
// time, each thread those of its own grains, and the chunks' sums are then added up in order
// (sim/step.cpp).
struct WallLoadPart {
  std::int16_t wall;
  Vec3 force_n;
  double barrier_normal_n, barrier_dynamic_n;  // 0 unless wall is the barrier
};

// How the pass divides the grains among its threads (step.cpp): where each thread's range
// begins, as a fraction of the grains, (threads + 1) from 0 to 1. It schedules only: what the
// pass computes does not depend on where the ranges split, so it is neither saved nor hashed.
struct ThreadSplit {
  std::vector<double> start_fraction;
  // Where thread `thread` of `threads` begins, of n grains: as the fractions say, or evenly while
  // they are for another thread count (the first pass, or a team of another size).
  std::int64_t begin(std::int64_t n, int thread, int threads) const {
    if (start_fraction.size() != std::size_t(threads) + 1) return n * thread / threads;
    return std::llround(double(n) * start_fraction[thread]);
  }
};

// How far the grains are from where the lists were built (State::x_at_build_m), or a bound on it
// (inf: unknown). The grain pairs need how the grains have moved against each other, the wall pairs
// how far each has moved (sim/neighbors.hpp, needs_rebuild).
struct SinceBuild {
  double farthest_m = 0;              // the distance of the grain farthest from where it was
  Vec3 half_range_m = Vec3::Zero();  // per axis, half the range of the grains' displacements
  static SinceBuild unknown() {
    constexpr double inf = std::numeric_limits<double>::infinity();
    return {inf, Vec3::Constant(inf)};
  }
};

struct State {
  std::int64_t step = 0;  // steps since the start of settling
  double t_s = 0;         // time since release (negative while settling)

  // Grains, (n) each. Positions are wrapped into the periodic box at each neighbour rebuild.
  // Position at t_s, what observers read with the velocities at t_s (velocity_m_s() below).
  std::vector<Vec3> x_m;
  std::vector<double> r_m, inv_mass_kg, inv_inertia_kg_m2;
  std::vector<GrainId> id;
  // The integrator's own state (velocity Verlet): the velocities half kicked to t + dt/2 and the
  // positions drifted to t + dt, with a bound on how far those positions are from where the lists
  // were built. The next step starts from them.
  std::vector<Vec3> v_half_m_s, w_half_rad_s, x_next_m;
  SinceBuild next_since_build_bound;
  // The near pairs' frame: a velocity, the middle of the grains' velocities (componentwise) when the
  // near pairs were chosen. Two grains' distance changes by no more than the sum of their drifts
  // in any one frame, and in a frame that moves with the grains the drifts are smaller, so the
  // near pairs can be chosen narrower: a flow moves much as a whole, and the paper's block starts
  // at 2.7 m/s as one (BENCHMARKS.md, session 24).
  Vec3 frame_m_s = Vec3::Zero();
  // The farthest drift of the last pass, in the frame: how wide the next near pairs are chosen
  // (update_near_pairs); and a bound on how far any grain is, in the frame, from where it was when
  // they were chosen (inf: unknown). Not saved: they choose which pairs the pass tests, never
  // what it computes.
  double drift_m = 0;
  double moved_since_near_m = std::numeric_limits<double>::infinity();
  // The half-step velocities the last pass started from (t - dt/2; t itself after initialize();
  // with the block's velocity added at the release, which the pass gave the next half step).
  // The next pass writes its own over them, once it has read the others (one pair of arrays in,
  // one out).
  std::vector<Vec3> v_half_prev_m_s, w_half_prev_rad_s;
  // Where between those two the velocities at t lie: 1/2 after a step (half a kick on either side
  // of t), 0 after initialize(), which kicks forwards only.
  double kick_share = 0;

  // The velocities at t_s. Not stored: the pass would write two more vectors per grain and step
  // for observers that read them a few times per thousand steps. The midpoint of the half steps
  // is the velocity at t to within rounding (a few units in the last place).
  Vec3 velocity_m_s(Index p) const { return at_kick_share(v_half_prev_m_s[p], v_half_m_s[p], kick_share); }
  Vec3 angular_velocity_rad_s(Index p) const { return at_kick_share(w_half_prev_rad_s[p], w_half_rad_s[p], kick_share); }
  // A velocity at t from those of the half steps before and after it, share of the way on.
  static Vec3 at_kick_share(const Vec3& before, const Vec3& after, double share) { return before + share * (after - before); }
  std::vector<Vec3> velocities_m_s() const;  // of every grain
  std::vector<Vec3> angular_velocities_rad_s() const;
  // Sets a grain's velocity at t_s; call initialize() (sim/step.hpp) before stepping on.
  void set_velocity(Index p, const Vec3& v_m_s) { v_half_prev_m_s[p] = v_half_m_s[p] = v_m_s; }
  void set_angular_velocity(Index p, const Vec3& w_rad_s) { w_half_prev_rad_s[p] = w_half_rad_s[p] = w_rad_s; }
  ThreadSplit split;  // moved after each pass towards equal busy times
  // Room for each thread's force and torque sums in a pass (step.cpp, Pass::Sums), for its
  // chunks' wall loads, and for the shares it passes to later threads' grains, kept from pass to
  // pass: the pass's scratch, neither saved nor hashed.
  struct SumRoom {
    // A pass's force and torque sums (step.cpp): a window of slots, then a far part. Between
    // passes every slot of the window is zero (the integration clears a grain's slots as it
    // reads them), for the layout the pass left: window_slots slots, then far_slots.
    std::vector<Vec3> force_n, torque_nm;
    std::int64_t window_slots = -1, far_slots = -1;  // none yet
    std::vector<WallLoadPart> wall_loads;  // of the last pass, in chunk order
    struct WrappedShare {                  // a touching pair across the periodic x boundary, as its i evaluated it
      Index j;                             // in a later thread's range
      Vec3 force_n, lever_torque_nm;       // j's share is their negatives
    };
    std::vector<WrappedShare> wrapped_shares;  // in pair order
  };
  std::vector<SumRoom> sum_rooms;

  ContactList contacts;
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

// The memory the state holds: its grain arrays and its lists, as allocated [bytes].
std::size_t state_bytes(const State& s);

}  // namespace flume
