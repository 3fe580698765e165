#include "sim/step.hpp"

#include <emmintrin.h>  // _mm_sfence
#include <omp.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstddef>  // offsetof
#include <cstdint>
#include <fstream>
#include <limits>
#include <string>
#include <type_traits>

#include "sim/contact_law.hpp"
#include "sim/neighbors.hpp"
#include "sim/team.hpp"
#include "sim/walls.hpp"

namespace flume {
namespace {

// The step's one pass over the grains. Each grain starts from its sum (what earlier grains have
// added), adds its pairs as i and its wall contacts in list order, then finishes velocity Verlet,
// with gravity's acceleration: the second half kick to t (first_kick_s: half a step, or 0 when
// initialising), the first half kick of the next step and its drift. It reads the positions and
// half-step velocities of every grain and writes its own next ones, and the records of its pairs;
// the velocities at t are left to State::velocity_m_s.
// The grains are taken a block at a time, in sweeps (see Block), to the same bits.
//
// Who evaluates a pair: each thread takes a contiguous range of grains, in order (State::split
// says where the ranges meet; rebalance moves it). A pair whose two grains are in the same range
// is evaluated once, by its i (the lower index, visited first), which adds j's share to j's sum;
// a pair across two ranges is evaluated by both grains, each for itself, from the record as the
// last step left it: j does so before its thread visits any grain, and i's new record waits in
// the thread's list of cross writes until every thread is past its range. Both ways give the same
// bits (mirrored arithmetic, see ContactList), and each sum takes its terms in the same order, the
// pairs as j by ascending i and then the pairs as i, so the result depends neither on the thread
// count nor on where the ranges meet. Both test only the near pairs (sim/neighbors.hpp): a pair
// left out is apart, as its test, from either side (the exact mirror), would have found.
//
// Except, where the ranges allow it (takes_wrapped_shares, sim/step.hpp), for the pairs across
// the periodic x boundary: their i, at the start of the first range, reaches them early in its
// pass, and their j, at the end of the last, late in its. So i evaluates such a pair for both, as
// a pair within its range, and passes j's share to j's thread (State::SumRoom::wrapped_shares),
// which adds it, before any other term, when its pass comes near j. Their j's thread then does
// not read i's lines at all: on 2 threads at 10,000 grains, the pass ran 1-3 % faster
// (BENCHMARKS.md, session 30).
//
// Each thread keeps the force and torque sums of only the grains it is at, in a window it reuses
// (see Sums), not one of every grain: past the cache, sums kept for every grain were read from
// memory and written back at every pass, 96 bytes a grain.
//
// Everything is held as plain pointers and values, copied into each thread, so that the loops
// keep them in registers: the stores to the records may alias anything the compiler would
// otherwise have to reload through State at every pair.
struct Pass {
  struct WallNow {  // a wall where it is at this step (the gate moves)
    Vec3 lo, hi, v;
    bool active;
  };
  // The square of the fastest drift's speed in the near pairs' frame (State::frame_m_s), of the
  // grains integrated so far: it bounds how they move against each other, and, with the frame's
  // own speed, how far they are from where the lists were built (evaluate_and_integrate).
  struct Fastest {
    double in_frame2 = 0;
    void take(const Fastest& o) { in_frame2 = std::max(in_frame2, o.in_frame2); }
    void take(const Vec3& v_m_s, const Vec3& frame_m_s) { take({(v_m_s - frame_m_s).squaredNorm()}); }
  };
  struct CrossWrite {  // a touching pair across two ranges, with its spring as its i left it
    std::int32_t near;  // the pair's place in the near pairs
    Vec3 shear_m;
  };
  template <class V>
  struct ShareOf {  // one grain's side of a touching pair (V = Vec3x2 or Vec3x4: of a pair per lane)
    V force_n, torque_nm;  // on this grain
    V lever_torque_nm;     // (R_partner - overlap/2) n x F_t: the partner's torque is minus it
  };
  using Share = ShareOf<Vec3>;
  template <class V>
  struct GrainOf {  // what a contact law reads of a grain (V = Vec3x2 or Vec3x4: of a grain per lane)
    V vh, wh;
    typename V::Scalar r, inv_m;
  };
  // A block of grains is taken in sweeps, each one flat loop: the overlap tests of its pairs,
  // the contact laws of the touching ones with their shares added to the sums, the wall contacts,
  // then the integration. No sweep has an inner loop whose length changes from grain to grain
  // (a mispredicted exit each), and the contact laws of different pairs, independent of each
  // other, can overlap their chains of divisions and roots. Each sum still takes its terms in
  // the order a grain-by-grain loop would.
  struct Block {
    std::vector<std::int32_t> touches;  // the touching pairs' places in near, in pair order (room for all the block's, plus one)
    std::int32_t count = 0;             // touching pairs
    struct WallTouch {                  // a touching grain-wall pair, with its geometry
      std::int32_t k;                   // the pair, an index into the wall lists
      double overlap_m;
      Vec3 normal;
    };
    std::vector<WallTouch> wall_touches;  // in list order
  };
  // Grains. Long enough that each sweep streams (and the laws' lanes fill), short enough that
  // the block's grains stay in L2 between its sweeps: 512 ran fastest of 64 to 2,048, in and
  // past the cache (BENCHMARKS.md, session 16).
  static constexpr std::int64_t kBlock = 512;
  // A pass that streams from memory (see streams below) prefetches the grains that later blocks'
  // pairs will first reach as partners (prefetch_partner), counting local_reach as at most this
  // [grains]: farther ahead, the lines leave L2 before they are read. 2,048 (about 0.9 MB of
  // state) ran faster than 8,192 at 300,000 grains, and as fast at 100,000 (BENCHMARKS.md, session 19).
  static constexpr std::int64_t kMostAhead = 2048;

  double dt, first_kick_s, release_m_s;
  bool release;
  bool ordinary;  // an ordinary step: the kick to t is half a step (first_kick_s == dt / 2), no release
  Vec3 gravity;
  Vec3 frame_m_s;  // the drifts are measured against this velocity (State::frame_m_s)
  ContactLaw gg, gw;
  ImageShifts shifts;
  const std::int32_t* near_first;
  const ContactList::Near* near;
  ContactList::Contact* contact;  // of each near pair
  std::int64_t local_reach, wrapped_until, wrapped_from;  // see ContactList
  std::uint32_t last_pass;  // this pass is last_pass + 1
  const std::int32_t* wall_start;
  const Index* wall_p;
  const std::int16_t* wall_of;
  std::uint8_t* wall_touching;
  Vec3 *wall_shear, *wall_force;
  const WallNow* walls;
  const Vec3 *x, *vh, *wh;
  const double *r, *inv_m, *inv_i;
  Vec3 *vh_out, *wh_out, *x_out;
  std::int64_t grains;          // in the state
  std::int64_t prefetch_ahead;  // see prefetch_partner [grains]
  int barrier_wall;             // Model::barrier_wall
  double kick_share;            // where the velocities at t lie between the half steps (State::kick_share)

  // A thread's force and torque sums. A grain's sum opens, empty, when the pass comes within reach
  // of it, a block's grains and local_reach ahead, and it is done when the grain is integrated,
  // which empties its slot again (clear_sums), so the window is empty between passes. A
  // grain's sum takes its pairs in ascending i, and only a pair that crosses the periodic x
  // boundary (i < wrapped_until, j >= wrapped_from) can reach it earlier: such a grain's sum
  // starts in the far part and moves to the window when it opens, so each sum takes its terms as
  // one kept for every grain would. The window is a power of two long, so that a grain's place in
  // it is a mask; its start is a multiple of 4 grains, so that whole rows of them lie together
  // (integrate_block).
  struct Sums {
    Vec3 *force_n = nullptr, *torque_nm = nullptr;  // the window's slots, then the far part's
    std::int64_t base = 0, mask = 0;  // grain g's slot, while open: (g - base) & mask
    std::int64_t far_at = 0;          // grain g's place in the far part: far_at + g
    std::int64_t far_from = 0;        // the first grain the far part holds (the range's end: none)
    std::int64_t open_until = 0;      // the sums of grains [the block's first, open_until) are open
  };
  Sums sums;

  // The pairs across the periodic x boundary (see the top): this thread's number, its team, and
  // every thread's room, for the shares it passes on and those it takes.
  int thread = 0;
  Team* team = nullptr;
  State::SumRoom* rooms = nullptr;
  bool takes_wrapped = false;    // this range takes those shares from earlier ranges (flume::takes_wrapped_shares)
  bool wrapped_pending = false;  // and has yet to (take_wrapped_shares)
  bool passed_on = false;        // this thread has passed on all of its own (Team::mark)
  std::int64_t passed_on_at = 0;  // which it has once its grains before this one are done

  // Sets this thread up for the pairs across the periodic x boundary, at the start of its pass on
  // [begin, end) (takes: whether it takes their shares, flume::takes_wrapped_shares), and takes
  // the shares passed on to it there if its scan reaches their grains.
  void start_wrapped_shares(int thread_number, Team& the_team, State::SumRoom* all_rooms, bool takes,
                            std::int64_t begin, std::int64_t end) {
    thread = thread_number, team = &the_team, rooms = all_rooms;
    rooms[thread].wrapped_shares.clear();
    takes_wrapped = wrapped_pending = takes;
    passed_on = false;
    passed_on_at = std::clamp(wrapped_until, begin, end);
    pass_on_wrapped_shares_after(begin);  // none of its grains can pass one on
    take_wrapped_shares(begin - 1 + local_reach, begin, end);
  }
  // The shares of the block's touching pairs with later ranges that may cross the periodic x
  // boundary, kept for their j's threads: each such pair's law again, one at a time, from the
  // record that evaluate_touches read (a pair across ranges is recorded after the threads meet),
  // so to the same bits. Apart from the laws' loop: with a branch there for these few pairs,
  // every block's laws ran 6-8 % slower, on one thread too (BENCHMARKS.md, session 30).
  [[gnu::noinline]] void keep_wrapped_shares(std::int64_t end, const Block& block) const {
    for (std::int32_t n = 0; n < block.count; ++n) {
      const std::int32_t a = block.touches[std::size_t(n)];
      if (for_both(near[a].j, end) || near[a].i >= wrapped_until) continue;
      Index p[1], q[1];
      Vec3 spring;
      const Share c = lanes_law<1, false>(&a, p, q, spring);
      rooms[thread].wrapped_shares.push_back({q[0], c.force_n, c.lever_torque_nm});
    }
  }
  // The shares for later ranges are all passed on once the grains before `done` are.
  void pass_on_wrapped_shares_after(std::int64_t done) {
    if (!passed_on && done >= passed_on_at) pass_on_wrapped_shares();
  }
  [[gnu::noinline]] void pass_on_wrapped_shares() {
    passed_on = true;
    team->mark(thread);
  }
  // Adds to this range's sums the shares that earlier threads passed on for its grains, when a term
  // may next reach one of them (a grain up to reach_to): they come first in those sums, by
  // ascending i, as the scan of those i would have added them.
  void take_wrapped_shares(std::int64_t reach_to, std::int64_t begin, std::int64_t end) {
    if (wrapped_pending && reach_to >= sums.far_from) take_wrapped_shares_now(begin, end);
  }
  [[gnu::noinline]] void take_wrapped_shares_now(std::int64_t begin, std::int64_t end) {
    wrapped_pending = false;
    for (int earlier = 0; earlier < thread; ++earlier) {
      team->wait_for(earlier);
      for (const State::SumRoom::WrappedShare& share : rooms[earlier].wrapped_shares) {
        if (share.j < begin || share.j >= end) continue;
        add_partner_share(sum_slot(share.j), share.force_n, share.lever_torque_nm);
      }
    }
  }

  // Sets up the sums of the range [begin, end) in room: the far part holds, empty, the grains a
  // pair across the periodic x boundary can reach, and the window opens for what the first block
  // and the pairs from earlier ranges reach.
  void open_sums(std::int64_t begin, std::int64_t end, State::SumRoom& room) {
    // Open at once: a block's grains and local_reach past them (see ContactList), the last one's too.
    const std::int64_t most_open = std::min(end - begin, kBlock + local_reach + 1);
    const std::int64_t slots = std::int64_t(std::bit_ceil(std::uint64_t(std::max<std::int64_t>(most_open, 4))));
    const std::int64_t far_from = wrapped_until > 0 ? std::clamp(wrapped_from, begin, end) : end;
    const std::int64_t far_slots = end - far_from;
    if (room.window_slots != slots || room.far_slots != far_slots) {  // a new layout: all slots start empty
      room.force_n.assign(std::size_t(slots + far_slots), Vec3::Zero());
      room.torque_nm.assign(room.force_n.size(), Vec3::Zero());
      room.window_slots = slots, room.far_slots = far_slots;
    }
    sums = {room.force_n.data(), room.torque_nm.data(), begin & ~std::int64_t(3), slots - 1, slots - far_from, far_from,
            begin};
    start_sums(far_slots, slots);  // the far part: the last pass copied its terms to the window and left them
    open_sums_until(std::min(end, begin + most_open));
  }
  // The sums at slots [at, at + count) start empty: the integration adds gravity as an
  // acceleration, not as a weight in the sum, which took a division per component and grain (4 %
  // of the samples at 10,000 grains on 1 thread; BENCHMARKS.md, session 28).
  void start_sums(std::int64_t count, std::int64_t at) {
    std::fill_n(sums.force_n + at, count, Vec3::Zero());
    std::fill_n(sums.torque_nm + at, count, Vec3::Zero());
  }
  // Opens the sums of the grains up to `to` (exclusive). A window slot is empty already (see
  // State::SumRoom); a grain the far part holds brings its terms from there.
  void open_sums_until(std::int64_t to) {
    std::int64_t g = std::max(sums.open_until, std::min(to, sums.far_from));
    for (; g < to; ++g) {
      sums.force_n[open_slot(g)] = sums.force_n[sums.far_at + g];
      sums.torque_nm[open_slot(g)] = sums.torque_nm[sums.far_at + g];
    }
    sums.open_until = std::max(sums.open_until, to);
  }
  // Where grain g's sums are: g's are open (a grain of the block, or one its pairs reach locally).
  std::int64_t open_slot(std::int64_t g) const { return (g - sums.base) & sums.mask; }
  // The same for any grain of this range that a pair can reach, open or not yet (then far).
  std::int64_t sum_slot(std::int64_t g) const { return g < sums.open_until ? open_slot(g) : sums.far_at + g; }

  // The centre of grain p minus grain q's (flags carry kSecond when p is the pair's j), and
  // whether they overlap.
  bool overlap(std::int64_t p, Index q, std::uint8_t fl, Vec3& d, double& dist2) const {
    d = shifts.separation(x[p], x[q], fl);
    const double reach = r[p] + r[q];
    dist2 = d.squaredNorm();
    return dist2 < reach * reach;
  }

  // Near pair `pair` as the side that evaluates it sees it (kAsJ: its j): that grain p, its partner
  // q, and the image flags to take their separation with (kSecond when p is the pair's j).
  template <bool kAsJ>
  static std::uint8_t seen_from_side(const ContactList::Near& pair, Index& p, Index& q) {
    p = kAsJ ? pair.j : pair.i, q = kAsJ ? pair.i : pair.j;
    return kAsJ ? pair.image | ContactList::kSecond : pair.image;
  }

  // Grains p[0..N) in N lanes.
  template <int N>
  GrainOf<typename LanesOf<N>::V> grain(const Index* p) const {
    using L = LanesOf<N>;
    double radius[N], inv_mass[N];
    for (int l = 0; l < N; ++l) radius[l] = r[p[l]], inv_mass[l] = inv_m[p[l]];
    return {L::gather(vh, p), L::gather(wh, p), L::scalars(radius), L::scalars(inv_mass)};
  }

  // The touching pair of grains p and q seen from p, at separation d; spring is the pair's as
  // p sees it, updated. The spring is read only here, after the overlap test: most listed pairs
  // are apart, and their springs need not travel from memory.
  template <class V, class S = typename V::Scalar>
  [[gnu::always_inline]] ShareOf<V> evaluate(const GrainOf<V>& p, const GrainOf<V>& q, const V& d, S dist2,
                                             V& spring) const {
    using std::sqrt;
    const S dist = sqrt(dist2);
    const V nrm = d / dist;
    const S overlap = p.r + q.r - dist, half = S(0.5) * overlap;
    const V v_rel = p.vh - q.vh - ((p.r - half) * p.wh + (q.r - half) * q.wh).cross(nrm);
    const S m_eff = S(1.0) / (p.inv_m + q.inv_m);
    V ft;
    ShareOf<V> out;
    out.force_n = contact_force(gg, nrm, overlap, v_rel, m_eff, dt, spring, ft);
    const V n_cross_ft = nrm.cross(ft);  // the same from both sides: (-n) x (-F_t)
    out.torque_nm = -(p.r - half) * n_cross_ft;
    out.lever_torque_nm = (q.r - half) * n_cross_ft;
    return out;
  }

  // Items [0, count) in groups of lanes (sim/lanes.hpp): each(lanes, n) takes items [n, n + lanes),
  // lanes a std::integral_constant, four while they last where the build has AVX, then two, then
  // the odd one. each must be inlined, by `__attribute__((always_inline))` after its parameters: g++
  // 12 takes `[[gnu::always_inline]]` there for the lambda's type, and calls it out of line.
  template <class Each>
  [[gnu::always_inline]] static void in_lanes(std::int64_t count, Each&& each) {
    std::int64_t n = 0;
#ifdef __AVX__
    for (; n + 3 < count; n += 4) each(std::integral_constant<int, 4>{}, n);
#endif
    for (; n + 1 < count; n += 2) each(std::integral_constant<int, 2>{}, n);
    if (n < count) each(std::integral_constant<int, 1>{}, n);
  }

  // Whether i evaluates its pair with q for both (q comes later in i's range, which ends at end)
  // rather than for itself, q doing the same from its side.
  static bool for_both(Index q, std::int64_t end) { return q < end; }

  // Adds to the sums of this range's grains [begin, end) their pairs with grains of earlier ranges,
  // as j. Such a pair's i lies within local_reach before begin, or before wrapped_until if the pair
  // crosses the periodic x boundary (see ContactList; none of these where the range takes their
  // shares instead, takes_wrapped), so only the near pairs of those grains are looked at: in one
  // flat loop, as find_touches does, in ascending i, which is the order in which each j's sum
  // takes them. Then the touching ones' laws, in lanes, for j. Out of line: inlined, its own
  // instances of the laws made the sweep 6 % slower, on one thread too, which never scans
  // (BENCHMARKS.md, session 20).
  [[gnu::noinline]] void pairs_from_earlier_ranges(std::int64_t begin, std::int64_t end, Block& block) const {
    if (begin == 0) return;  // the first range (the only one on one thread) has none: no scan
    const std::int64_t local_from = std::max<std::int64_t>(0, begin - local_reach);
    const std::int64_t wrapped_to = std::min(begin, wrapped_until);
    const bool one = wrapped_to >= local_from;  // the two stretches of i meet (then takes_wrapped is false)
    const std::int64_t stretches[2][2] = {{0, one ? begin : takes_wrapped ? 0 : wrapped_to}, {one ? begin : local_from, begin}};
    std::int32_t count = 0;
    for (const auto& [from, to] : stretches) {
      const std::int32_t a0 = near_first[from], a1 = near_first[to];
      if (block.touches.size() < std::size_t(count + a1 - a0) + 1) block.touches.resize(std::size_t(count + a1 - a0) + 1);
      std::int32_t* out = block.touches.data();
      for (std::int32_t a = a0; a < a1; ++a) {
        const ContactList::Near& pair = near[a];
        const Index q = pair.j;
        if (q < begin || q >= end) continue;  // within an earlier range, or in a later one
        Vec3 d;
        double dist2;
        out[count] = a;
        count += overlap(q, pair.i, pair.image | ContactList::kSecond, d, dist2);
      }
    }
    const std::int32_t* touches = block.touches.data();
    in_lanes(count, [&](auto lanes, std::int64_t n) __attribute__((always_inline)) {
      evaluate_lanes_as_j<lanes>(touches + n);
    });
  }

  // The overlap tests of the near pairs of grains [b0, b1) as i (the others are apart): the
  // touching ones go to the block's list. A pair found apart is left as it is: its record says
  // it touched at an earlier pass (ContactList::Contact). Always inlined, into each sweep, as
  // it was while each had its own instance of it: called out of line, the pass ran 5 % slower
  // at 10,000 grains.
  [[gnu::always_inline]] void find_touches(std::int64_t b0, std::int64_t b1, Block& block) const {
    const std::int32_t a0 = near_first[b0], a1 = near_first[b1];
    if (block.touches.size() < std::size_t(a1 - a0) + 1) block.touches.resize(std::size_t(a1 - a0) + 1);
    std::int32_t* out = block.touches.data();
    std::int64_t count = 0;  // an index as wide as a pointer: no widening at each store
    std::int32_t a = a0;
#ifdef __AVX__
    for (; a + 4 <= a1; a += 4) count = touches_of_four(a, out, count);
#endif
    // One loop over the pairs, not one per grain: no exit to mispredict per grain.
    for (; a < a1; ++a) count = touch_of_one(a, out, count);
    block.count = std::int32_t(count);
  }
  // The overlap test of near pair a, written to out at count; returns the new count.
  [[gnu::always_inline]] std::int64_t touch_of_one(std::int32_t a, std::int32_t* out, std::int64_t count) const {
    const ContactList::Near& pair = near[a];
    Vec3 d;
    double dist2;
    // written always, kept when touching: hit holds for about one near pair in four, with no
    // pattern, so a branch on it would often be mispredicted
    out[count] = a;
    return count + overlap(pair.i, pair.j, pair.image, d, dist2);
  }
#ifdef __AVX__
  // The overlap tests of near pairs [a, a + 4), as overlap() makes them, to the same bits: each
  // pair's separation in one register (x y z, and a fourth lane not used), the four turned into
  // lanes of x, y and z. Written to out from count on as find_touches writes them; returns the
  // new count. A grain's position is read as four doubles, the next grain's x the fourth, in one
  // load instead of three: 2 % faster on 1 thread and 3 % on 2 at 10,000 grains than the tests
  // one by one (BENCHMARKS.md, session 28). Nothing past the last grain is read so: a pair's i is
  // before its j, and four pairs of which a j is the last grain are tested one by one. A branch
  // per lane for that ran 12 % slower than the tests one by one, and so did _mm256_maskload_pd.
  [[gnu::always_inline]] std::int64_t touches_of_four(std::int32_t a, std::int32_t* out, std::int64_t count) const {
    const ContactList::Near* pairs = near + a;
    if (__builtin_expect(std::max(std::max(pairs[0].j, pairs[1].j), std::max(pairs[2].j, pairs[3].j)) + 1 >= grains, 0)) {
      for (int l = 0; l < 4; ++l) count = touch_of_one(a + l, out, count);
      return count;
    }
    __m256d d[4];
    double r_i[4], r_j[4];
    for (int l = 0; l < 4; ++l) {
      const ContactList::Near& pair = pairs[l];
      const double* t = shifts.rows(pair.image);
      d[l] = _mm256_sub_pd(_mm256_add_pd(_mm256_loadu_pd(x[pair.i].data()), _mm256_load_pd(t)),
                           _mm256_add_pd(_mm256_loadu_pd(x[pair.j].data()), _mm256_load_pd(t + 4)));
      r_i[l] = r[pair.i], r_j[l] = r[pair.j];
    }
    const __m256d t0 = _mm256_unpacklo_pd(d[0], d[1]), t1 = _mm256_unpackhi_pd(d[0], d[1]);
    const __m256d t2 = _mm256_unpacklo_pd(d[2], d[3]), t3 = _mm256_unpackhi_pd(d[2], d[3]);
    const Lanes4 dx(_mm256_permute2f128_pd(t0, t2, 0x20)), dy(_mm256_permute2f128_pd(t1, t3, 0x20)),
        dz(_mm256_permute2f128_pd(t0, t2, 0x31));
    // (x^2 + y^2) + z^2, as Vec3::squaredNorm takes it; the sign of a zero component (the z lanes
    // add +0 to each side) does not change its square.
    const Lanes4 dist2 = (dx * dx + dy * dy) + dz * dz, reach = Lanes4::load(r_i) + Lanes4::load(r_j);
    const int hit = _mm256_movemask_pd((dist2 < reach * reach).bits);
    // Four places written at once, the touching ones' first and in order, as touch_of_one keeps
    // them one by one (what lies past the count is never read): no chain of four stores, each at
    // the count the one before made. 1.7 % faster on 1 thread and 2.8 % on 2 at 10,000 grains
    // (BENCHMARKS.md, session 33).
    _mm_storeu_si128(reinterpret_cast<__m128i*>(out + count),
                     _mm_add_epi32(_mm_set1_epi32(a), _mm_load_si128(reinterpret_cast<const __m128i*>(kTouchingLanes[hit]))));
    return count + std::popcount(unsigned(hit));
  }
  // For each mask of four lanes, the numbers of the lanes it holds, in order, then zeros.
  alignas(16) static constexpr std::int32_t kTouchingLanes[16][4] = {
      {0, 0, 0, 0}, {0, 0, 0, 0}, {1, 0, 0, 0}, {0, 1, 0, 0}, {2, 0, 0, 0}, {0, 2, 0, 0}, {1, 2, 0, 0}, {0, 1, 2, 0},
      {3, 0, 0, 0}, {0, 3, 0, 0}, {1, 3, 0, 0}, {0, 1, 3, 0}, {2, 3, 0, 0}, {0, 2, 3, 0}, {1, 2, 3, 0}, {0, 1, 2, 3}};
#endif

  // The contact laws of the block's touching pairs, as their i sees them, several at a time (see
  // sim/lanes.hpp); the springs go back to the records (across ranges, to the cross writes).
  // Their shares are added to the sums as each pair is done (add_share).
  void evaluate_touches(std::int64_t end, Block& block, std::vector<CrossWrite>& cross) const {
    // The groups written out, not through in_lanes: so, with the same instructions, the 2-thread
    // pass ran 7 % slower at 10,000 grains (code layout; BENCHMARKS.md, session 20).
    const std::int32_t count = block.count;
    const std::int32_t* touches = block.touches.data();
    std::int32_t n = 0;
#ifdef __AVX__
    for (; n + 3 < count; n += 4) evaluate_lanes<4>(touches + n, end, cross);
#endif
    for (; n + 1 < count; n += 2) evaluate_lanes<2>(touches + n, end, cross);
    if (n < count) evaluate_lanes<1>(touches + n, end, cross);  // the odd one
  }

  // The touching near pairs ks[0..N), one per lane, seen from their i (kAsJ false) or their j:
  // each lane's grain p, its partner q, and the pair's share for p; spring_lanes receives the
  // springs as p sees them, updated.
  template <int N, bool kAsJ>
  [[gnu::always_inline]] ShareOf<typename LanesOf<N>::V> lanes_law(const std::int32_t* ks, Index (&p)[N], Index (&q)[N],
                                                                   typename LanesOf<N>::V& spring_lanes) const {
    using L = LanesOf<N>;
#ifdef __AVX2__
    if constexpr (N == 4) return lanes_law_of_four<kAsJ>(ks, p, q, spring_lanes);
#endif
    Vec3 d[N], spring[N];
    for (int l = 0; l < N; ++l) {
      const ContactList::Near& pair = near[ks[l]];
      const ContactList::Contact& c = contact[ks[l]];
      const std::uint8_t flags = seen_from_side<kAsJ>(pair, p[l], q[l]);
      // as the test found it: a few operations, not 40 bytes a pair kept
      d[l] = shifts.separation(x[p[l]], x[q[l]], flags);
      const Vec3 record = ContactList::spring_of(c.shear_m, c.found_touching_in(last_pass));  // i holds it
      spring[l] = kAsJ ? Vec3(-record) : record;
    }
    const typename L::V d_lanes = L::vectors(d);
    spring_lanes = L::vectors(spring);
    return evaluate(grain<N>(p), grain<N>(q), d_lanes, squared_norm(d_lanes), spring_lanes);
  }

#ifdef __AVX2__
  // lanes_law for four pairs, to the same bits, with the pairs' values gathered into the lanes
  // by gather_pairs (sim/lanes.hpp): the separation from the positions and the image shifts, as
  // ImageShifts::separation takes it, and the springs with their records' pass numbers, each
  // masked as ContactList::spring_of masks it.
  template <bool kAsJ>
  [[gnu::always_inline]] ShareOf<Vec3x4> lanes_law_of_four(const std::int32_t* ks, Index (&p)[4], Index (&q)[4],
                                                           Vec3x4& spring_lanes) const {
    static_assert(offsetof(ContactList::Contact, shear_m) == 8 && sizeof(ContactList::Contact) == 32);
    const double* t[4];    // each pair's shifts: of p, then (t + 4) of q
    const double* rec[4];  // each pair's record: its pass number and padding (8 bytes), then the spring
    for (int l = 0; l < 4; ++l) {
      t[l] = shifts.rows(seen_from_side<kAsJ>(near[ks[l]], p[l], q[l]));
      rec[l] = reinterpret_cast<const double*>(&contact[ks[l]]);
    }
    Lanes4 tpx, tpy, tqx, tqy;
    gather_pairs(t[0], t[1], t[2], t[3], tpx, tpy);
    gather_pairs(t[0] + 4, t[1] + 4, t[2] + 4, t[3] + 4, tqx, tqy);
    const Vec3x4 xp = gather(x, p), xq = gather(x, q);
    const Vec3x4 d((xp.x() + tpx) - (xq.x() + tqx), (xp.y() + tpy) - (xq.y() + tqy), xp.z() - xq.z());
    Lanes4 pass_bits, sx, sy, sz;
    gather_pairs(rec[0], rec[1], rec[2], rec[3], pass_bits, sx);
    gather_pairs(rec[0] + 2, rec[1] + 2, rec[2] + 2, rec[3] + 2, sy, sz);
    // touched_in, the low half of each lane's first 8 bytes (the rest is padding), against the
    // last pass: a mask of the lane's 64 bits
    const __m256i same = _mm256_cmpeq_epi32(_mm256_castpd_si256(pass_bits.v), _mm256_set1_epi32(int(last_pass)));
    const __m256d keep = _mm256_castsi256_pd(_mm256_shuffle_epi32(same, _MM_SHUFFLE(2, 2, 0, 0)));
    spring_lanes = Vec3x4(Lanes4(_mm256_and_pd(sx.v, keep)), Lanes4(_mm256_and_pd(sy.v, keep)), Lanes4(_mm256_and_pd(sz.v, keep)));
    if constexpr (kAsJ) spring_lanes = -spring_lanes;  // i holds the record
    return evaluate(grain<4>(p), grain<4>(q), d, squared_norm(d), spring_lanes);
  }
  // keep_springs for four pairs: each record written whole, its pass number and spring in one
  // 32-byte store, the four rows transposed from the lanes, not unpacked through the stack and
  // written in three stores each: 3.8 % faster on 1 thread at 10,000 grains (BENCHMARKS.md,
  // session 33). The padding after the pass number is written as zero; nothing reads it.
  void keep_springs_of_four(const std::int32_t* ks, const Index (&q)[4], std::int64_t end, const Vec3x4& spring,
                            std::vector<CrossWrite>& cross) const {
    const __m256d pass = _mm256_castsi256_pd(_mm256_set1_epi64x(std::int64_t(last_pass + 1)));  // touched_in, then zero padding
    const __m256d t0 = _mm256_unpacklo_pd(pass, spring.x().v), t1 = _mm256_unpackhi_pd(pass, spring.x().v);
    const __m256d t2 = _mm256_unpacklo_pd(spring.y().v, spring.z().v), t3 = _mm256_unpackhi_pd(spring.y().v, spring.z().v);
    const __m256d rows[4] = {_mm256_permute2f128_pd(t0, t2, 0x20), _mm256_permute2f128_pd(t1, t3, 0x20),
                             _mm256_permute2f128_pd(t0, t2, 0x31), _mm256_permute2f128_pd(t1, t3, 0x31)};
    for (int l = 0; l < 4; ++l) {
      if (for_both(q[l], end)) {
        _mm256_storeu_pd(reinterpret_cast<double*>(&contact[ks[l]]), rows[l]);
      } else {
        alignas(32) double row[4];
        _mm256_store_pd(row, rows[l]);
        cross.push_back({ks[l], Vec3(row[1], row[2], row[3])});
      }
    }
  }
#endif

  // The touching pairs ks[0..N) as their i sees them: both shares where j is in this range (end).
  template <int N>
  [[gnu::always_inline]] void evaluate_lanes(const std::int32_t* ks, std::int64_t end, std::vector<CrossWrite>& cross) const {
    using L = LanesOf<N>;
    Index p[N], q[N];
    typename L::V springs;
    Vec3 force[N], torque[N], lever[N];
    const ShareOf<typename L::V> c = lanes_law<N, false>(ks, p, q, springs);
    L::unpack(c.force_n, force), L::unpack(c.torque_nm, torque), L::unpack(c.lever_torque_nm, lever);
    for (int l = 0; l < N; ++l) add_share(p[l], q[l], end, {force[l], torque[l], lever[l]});
    keep_springs<N>(ks, q, end, springs, cross);
  }
  // The springs of the touching pairs ks[0..N), partners q, as their i left them (keep_spring).
  template <int N>
  [[gnu::always_inline]] void keep_springs(const std::int32_t* ks, const Index (&q)[N], std::int64_t end,
                                           const typename LanesOf<N>::V& springs, std::vector<CrossWrite>& cross) const {
#ifdef __AVX2__
    if constexpr (N == 4) return keep_springs_of_four(ks, q, end, springs, cross);
#endif
    Vec3 spring[N];
    LanesOf<N>::unpack(springs, spring);
    for (int l = 0; l < N; ++l) keep_spring(ks[l], q[l], end, spring[l], cross);
  }

  // The touching pairs ks[0..N) across two ranges, as their j (in this range) sees them: j's share
  // only; i, in the earlier range, writes the record.
  template <int N>
  [[gnu::always_inline]] void evaluate_lanes_as_j(const std::int32_t* ks) const {
    using L = LanesOf<N>;
    Index p[N], q[N];
    typename L::V springs;  // i records them
    Vec3 force[N], torque[N];
    const ShareOf<typename L::V> c = lanes_law<N, true>(ks, p, q, springs);
    L::unpack(c.force_n, force), L::unpack(c.torque_nm, torque);
    for (int l = 0; l < N; ++l) {
      const std::int64_t at = sum_slot(p[l]);
      sums.force_n[at] += force[l], sums.torque_nm[at] += torque[l];
    }
  }

  // Near pair a (i's partner q) touches at this pass, with this spring as i left it: recorded now,
  // or, when q's thread may still read the record, after the threads meet (cross).
  void keep_spring(std::int32_t a, Index q, std::int64_t end, const Vec3& spring, std::vector<CrossWrite>& cross) const {
    if (for_both(q, end)) {
      record(a, spring);
    } else {
      cross.push_back({a, spring});
    }
  }
  void record(std::int32_t a, const Vec3& spring) const { contact[a] = {last_pass + 1, spring}; }

  // The share of the touching pair of grains p and q, as p evaluated it, added to p's sum, and to
  // q's when q is in this range (end). In pair order, so that each sum takes its terms in the
  // order a grain-by-grain loop would: a grain's pairs as j (all from earlier grains) before its own.
  void add_share(Index p, Index q, std::int64_t end, const Share& c) const {
    const std::int64_t at = open_slot(p);
    sums.force_n[at] += c.force_n;
    sums.torque_nm[at] += c.torque_nm;
    if (for_both(q, end)) add_partner_share(sum_slot(q), c.force_n, c.lever_torque_nm);
  }
  // Adds to the sums at slot `at` a pair's share for the grain that did not evaluate it: the
  // negatives of the other grain's force and of its lever's torque (see ShareOf).
  void add_partner_share(std::int64_t at, const Vec3& force_n, const Vec3& lever_torque_nm) const {
    sums.force_n[at] -= force_n;
    sums.torque_nm[at] -= lever_torque_nm;
  }

  // The law of a touching grain-wall contact, seen from the grain: its force, with the spring
  // updated; torque_nm receives the torque on the grain. V: Vec3, Vec3x2 or Vec3x4 (sim/lanes.hpp).
  template <class V, class S = typename V::Scalar>
  [[gnu::always_inline]] V wall_law(const V& nrm, S overlap, const V& vh_p, const V& wh_p, const V& wall_v, S r_p,
                                    S inv_m_p, V& spring, V& torque_nm) const {
    const S lever = r_p - S(0.5) * overlap;
    const V v_rel = vh_p - wall_v - lever * wh_p.cross(nrm);
    V ft;
    const V fc = contact_force(gw, nrm, overlap, v_rel, S(1.0) / inv_m_p, dt, spring, ft);
    torque_nm = -lever * nrm.cross(ft);
    return fc;
  }

  // The wall contacts of grains [b0, b1), added to their sums after their grain pairs: the
  // geometry of each pair first, which releases those found apart, then the laws of the touching
  // ones, in lanes where the build has them. In list order, so each sum takes its terms as a
  // pair-by-pair loop would.
  void wall_contacts(std::int64_t b0, std::int64_t b1, Block& block) const {
    const std::int32_t k_end = wall_start[b1];
    auto& touches = block.wall_touches;
    touches.clear();
    for (std::int32_t k = wall_start[b0]; k < k_end; ++k) {
      const WallNow& w = walls[wall_of[k]];
      Vec3 nrm;
      double overlap;
      if (w.active && sphere_box_contact(x[wall_p[k]], r[wall_p[k]], w.lo, w.hi, nrm, overlap)) {
        wall_touching[k] = 1;
        touches.push_back({k, overlap, nrm});
      } else if (wall_touching[k]) {
        wall_touching[k] = 0;
        wall_shear[k].setZero();
        wall_force[k].setZero();
      }
    }
    const Block::WallTouch* t = touches.data();
    in_lanes(std::int64_t(touches.size()), [&](auto lanes, std::int64_t n) __attribute__((always_inline)) {
      wall_lanes<lanes>(t + n);
    });
  }

  // The touching grain-wall pairs t[0..N), one per lane, added to their grains' sums in order.
  template <int N>
  [[gnu::always_inline]] void wall_lanes(const Block::WallTouch* t) const {
    using L = LanesOf<N>;
    Index p[N];
    Vec3 nrm[N], v[N], w[N], wall_v[N], spring[N], force[N], torque[N];
    double overlap[N], radius[N], inv_mass[N];
    for (int l = 0; l < N; ++l) {
      p[l] = wall_p[t[l].k];
      nrm[l] = t[l].normal, overlap[l] = t[l].overlap_m;
      v[l] = vh[p[l]], w[l] = wh[p[l]], wall_v[l] = walls[wall_of[t[l].k]].v, spring[l] = wall_shear[t[l].k];
      radius[l] = r[p[l]], inv_mass[l] = inv_m[p[l]];
    }
    typename L::V spring_lanes = L::vectors(spring), torque_lanes;
    const typename L::V fc = wall_law(L::vectors(nrm), L::scalars(overlap), L::vectors(v), L::vectors(w), L::vectors(wall_v),
                                      L::scalars(radius), L::scalars(inv_mass), spring_lanes, torque_lanes);
    L::unpack(fc, force), L::unpack(torque_lanes, torque), L::unpack(spring_lanes, spring);
    for (int l = 0; l < N; ++l) {
      wall_shear[t[l].k] = spring[l];
      wall_force[t[l].k] = force[l];
      sums.force_n[open_slot(p[l])] += force[l];
      sums.torque_nm[open_slot(p[l])] += torque[l];
    }
  }

  // Grains per chunk of the wall loads (sum_wall_loads). Fixed, not the threads' ranges: the
  // loads' bits depend on it. Small enough that a test's few hundred grains make several chunks;
  // at 300,000 grains, adding up the chunks' sums took 0.3 % of the benchmark's time (session 29).
  static constexpr std::int64_t kLoadChunk = 128;
  // A thread's room for a chunk's sum of each wall, and which walls the chunk has touched.
  struct LoadRoom {
    std::vector<Vec3> sum_n;
    std::vector<std::uint8_t> in_chunk;
    std::vector<std::int16_t> touched;
  };

  // The wall loads from the chunks of grains (kLoadChunk each, from grain 0) that begin in [begin,
  // end), in chunk order, into parts: each chunk's sum of each wall it touches, its pairs in list
  // order. Once every thread's pass is done: a chunk may end in the next range. So the sums depend
  // neither on the thread count nor on where the ranges meet, and each thread reads the forces it
  // has just written. Summed by one thread after the pass, the loads were 2 % of a 2-thread step
  // at 10,000 grains, and that thread read the other's wall pairs, which its next pass then had to
  // fetch back; summed so, the step ran 0.8 % faster (BENCHMARKS.md, session 29).
  void sum_wall_loads(std::int64_t begin, std::int64_t end, std::vector<WallLoadPart>& parts, LoadRoom& room) const {
    parts.clear();
    // The paper counts a grain as static below 0.1 m/s and leaves its load out of F.
    constexpr double static_speed2 = 0.1 * 0.1;
    for (std::int64_t c0 = (begin + kLoadChunk - 1) / kLoadChunk * kLoadChunk; c0 < end; c0 += kLoadChunk) {
      // A wall's sum is carried in a local for as long as consecutive pairs are that wall's: a sum
      // kept in memory waits at each term for the store of the one before (this halved the loads'
      // time, BENCHMARKS.md session 17). The terms keep their order. A pair apart holds no force
      // (wall_contacts clears it), so each pair is added without a test of whether it touches:
      // adding +0 leaves a sum's bits as they are.
      int wall = -1;
      Vec3 wall_sum_n = Vec3::Zero();
      double normal_n = 0, dynamic_n = 0;
      for (std::int32_t k = wall_start[c0], k1 = wall_start[std::min(grains, c0 + kLoadChunk)]; k < k1; ++k) {
        if (wall_of[k] != wall) {
          if (wall >= 0) room.sum_n[wall] = wall_sum_n;
          wall = wall_of[k];
          if (!room.in_chunk[wall]) room.in_chunk[wall] = 1, room.touched.push_back(std::int16_t(wall));
          wall_sum_n = room.sum_n[wall];
        }
        wall_sum_n -= wall_force[k];
        if (wall == barrier_wall && wall_touching[k]) {
          const double fx = -wall_force[k].x();
          normal_n += fx;
          if (velocity_at_t(wall_p[k]).squaredNorm() >= static_speed2) dynamic_n += fx;
        }
      }
      if (wall >= 0) room.sum_n[wall] = wall_sum_n;
      for (const std::int16_t w : room.touched) {
        const bool barrier = w == barrier_wall;
        parts.push_back({w, room.sum_n[w], barrier ? normal_n : 0.0, barrier ? dynamic_n : 0.0});
        room.sum_n[w].setZero(), room.in_chunk[w] = 0;
      }
      room.touched.clear();
    }
  }
  // Grain p's velocity at t, as State::velocity_m_s will give it after the pass.
  Vec3 velocity_at_t(Index p) const {
    Vec3 before = vh[p];
    if (release) before.x() += release_m_s;
    return State::at_kick_share(before, vh_out[p], kick_share);
  }

  // Velocity Verlet for grain p from its sums: the kick to t, the block's velocity at the
  // release, the half kick to t + dt/2 and the drift to t + dt; fastest takes the drift's speed.
  // The first pass and the release step take this general expression; an ordinary step takes
  // ordinary_kick_and_drift, two grains at a time, which gives the same bits.
  void integrate(std::int64_t p, Vec3& v_next, Vec3& w_next, Vec3& x_next, Fastest& fastest) const {
    const Vec3 &f = sums.force_n[open_slot(p)], &tq = sums.torque_nm[open_slot(p)];
    const double h = 0.5 * dt, kick_v = h * inv_m[p], kick_w = h * inv_i[p];
    Vec3 v = vh[p] + (first_kick_s * inv_m[p] * f + first_kick_s * gravity);
    if (release) v.x() += release_m_s;
    v_next = v + (kick_v * f + gravity_kick_m_s());
    w_next = (wh[p] + first_kick_s * inv_i[p] * tq) + kick_w * tq;
    x_next = x[p] + dt * v_next;
    fastest.take(v_next, frame_m_s);
  }
  // Grain p's sums are done, at slot `at`: it is left empty for the grain that takes it next
  // (State::SumRoom) while its line is at hand, rather than filled when that grain's sum opens:
  // 2.0 % faster on 1 thread and 1.2 % on 2 at 10,000 grains (BENCHMARKS.md, session 32).
  void clear_sums(std::int64_t at) const { sums.force_n[at].setZero(), sums.torque_nm[at].setZero(); }

  // What gravity adds to a velocity in half a step.
  Vec3 gravity_kick_m_s() const { return 0.5 * dt * gravity; }

  // The same for an ordinary step (see `ordinary`): its two kicks are one sum added twice, and
  // there is no release; gravity_kick is gravity's half kick, dt/2 g. V: Vec3 with S = double for
  // one grain; Row2 or Row4 for several, S too.
  template <class V, class S>
  [[gnu::always_inline]] void ordinary_kick_and_drift(const V& vh_p, const V& wh_p, const V& x_p, const V& f, const V& tq,
                                                      const S& kick_v, const S& kick_w, const V& gravity_kick, V& v_next,
                                                      V& w_next, V& x_next) const {
    const V dv = kick_v * f + gravity_kick, dw = kick_w * tq;
    v_next = (vh_p + dv) + dv;
    w_next = (wh_p + dw) + dw;
    x_next = x_p + dt * v_next;
  }

  // A pass that streams from memory asks for grain g's lines before the pairs of a later block
  // first reach g as a partner. A pair's j is at most local_reach past its i, so while block
  // [b0, b0 + kBlock) is integrated, the next block's pairs can newly reach the grains from
  // b0 + kBlock + local_reach on: g is prefetch_ahead past the grain integrated. A block reaches its
  // partners out of order, which the hardware's prefetchers do not follow, so its tests and laws
  // would otherwise wait for memory (BENCHMARKS.md, session 19). Past the grains it asks for the
  // last one again. Always inlined: g++ 12 finds that a function of prefetches alone has no
  // effect, and drops its calls.
  [[gnu::always_inline]] void prefetch_partner(std::int64_t g) const {
    const std::int64_t any = std::min(g, grains - 1);
    __builtin_prefetch(&x[any]);
    __builtin_prefetch(&r[any]);
    __builtin_prefetch(&vh[any]);
    __builtin_prefetch(&wh[any]);
    __builtin_prefetch(&inv_m[any]);
  }

  // An ordinary step's grains from p on (a multiple of R::kGrains, so that their sums lie together,
  // see Sums), R::kGrains at a time in whole registers (R: Row2 or Row4, sim/lanes.hpp), while a
  // whole row fits before b1: their kinematics, as integrate_block. Returns the first grain not
  // taken; fastest takes their drifts' speeds.
  template <class R, bool kStream>
  [[gnu::always_inline]] std::int64_t ordinary_rows(std::int64_t p, std::int64_t b1, Fastest& fastest) const {
    using L = typename R::Lanes;
    const L h(0.5 * dt);
    const R frame = R::same(frame_m_s), gravity_kick = R::same(gravity_kick_m_s()), zero = R::same(Vec3::Zero());
    L in_frame2(0.0);
    for (; p + R::kGrains <= b1; p += R::kGrains) {
      if constexpr (kStream) prefetch_partner(p + prefetch_ahead);
      const L inv_m_p = L::load(inv_m + p), inv_i_p = L::load(inv_i + p);
      R v, w, xn;
      const std::int64_t at = open_slot(p);
      ordinary_kick_and_drift(R::load(vh + p), R::load(wh + p), R::load(x + p), R::load(sums.force_n + at),
                              R::load(sums.torque_nm + at), R::spread(h * inv_m_p), R::spread(h * inv_i_p), gravity_kick, v, w,
                              xn);
      zero.store(sums.force_n + at), zero.store(sums.torque_nm + at);  // see clear_sums
      in_frame2 = max(in_frame2, (v - frame).squared_norms());
      if constexpr (kStream) {
        v.stream(vh_out + p), w.stream(wh_out + p), xn.stream(x_out + p);
      } else {
        v.store(vh_out + p), w.store(wh_out + p), xn.store(x_out + p);
      }
    }
    fastest.take({largest(in_frame2)});
    return p;
  }

  // Integrates grains [b0, b1); returns their fastest drifts. Their sums are then done. An
  // ordinary step takes the grains several at a time, in whole registers: four from a multiple of
  // four where the build has AVX2 (and not kStream), then two from an even grain. So a row's sums
  // lie together in the window, never across its end (see Sums). kStream: it then writes the
  // next kinematics around the cache (the arrays are 16-byte aligned, see streams), which saves
  // reading each line from memory before writing it over, and prefetches the partners of later
  // blocks.
  template <bool kOrdinary, bool kStream>
  Fastest integrate_block(std::int64_t b0, std::int64_t b1) const {
    Fastest fastest;
    auto one = [&](std::int64_t p) {
      if constexpr (kOrdinary) {
        const double h = 0.5 * dt;
        const std::int64_t at = open_slot(p);
        ordinary_kick_and_drift(vh[p], wh[p], x[p], sums.force_n[at], sums.torque_nm[at], h * inv_m[p], h * inv_i[p],
                                gravity_kick_m_s(), vh_out[p], wh_out[p], x_out[p]);
        fastest.take(vh_out[p], frame_m_s);
      } else {
        integrate(p, vh_out[p], wh_out[p], x_out[p], fastest);
      }
      clear_sums(open_slot(p));
    };
    std::int64_t p = b0;
    if constexpr (kOrdinary) {
#ifdef __AVX2__
      if constexpr (!kStream) {
        while (p < b1 && p % 4 != 0) one(p++);
        p = ordinary_rows<Row4, false>(p, b1, fastest);
      }
#endif
      if (p < b1 && p % 2 != 0) one(p++);
      p = ordinary_rows<Row2, kStream>(p, b1, fastest);
    }
    for (; p < b1; ++p) one(p);
    return fastest;
  }

  // One thread's range [begin, end), a block at a time; returns its fastest drifts.
  template <bool kStream>
  Fastest sweep(std::int64_t begin, std::int64_t end, Block& block, std::vector<CrossWrite>& cross) {
    Fastest fastest;
    for (std::int64_t b0 = begin; b0 < end; b0 += kBlock) {
      const std::int64_t b1 = std::min(end, b0 + kBlock);
      open_sums_until(std::min(end, b1 + local_reach + 1));
      take_wrapped_shares(b1 - 1 + local_reach, begin, end);  // the block's pairs reach no farther
      find_touches(b0, b1, block);
      evaluate_touches(end, block, cross);
      if (b0 < wrapped_until && end < grains) keep_wrapped_shares(end, block);  // later ranges may take some
      pass_on_wrapped_shares_after(b1);
      wall_contacts(b0, b1, block);
      fastest.take(ordinary ? integrate_block<true, kStream>(b0, b1) : integrate_block<false, false>(b0, b1));
    }
    if constexpr (kStream) _mm_sfence();  // the streamed stores reach memory before the threads meet
    return fastest;
  }
};

// The size of the largest cache, as the kernel reports it for the first CPU [bytes]; 8 MiB where
// it does not (the size only chooses how the pass meets memory, never what it computes).
std::size_t last_level_cache_bytes() {
  static const std::size_t bytes = [] {
    std::size_t largest = 0;
    for (int index = 0; index < 8; ++index) {
      std::ifstream in("/sys/devices/system/cpu/cpu0/cache/index" + std::to_string(index) + "/size");
      std::size_t kib = 0;
      char unit = 0;
      if (in >> kib >> unit && unit == 'K') largest = std::max(largest, kib * 1024);
    }
    return largest > 0 ? largest : std::size_t(8) << 20;
  }();
  return bytes;
}

// Whether the pass streams the grains from memory: the state outgrows the largest cache, so each
// pass reads it from memory and writes it back. The pass then prefetches the partners it is about
// to read, and writes the next kinematics around the cache; in the cache both cost more than they
// save (BENCHMARKS.md, sessions 13 and 19). The bits are the same either way.
bool streams(const Model& model, const State& s) {
  auto aligned = [](const std::vector<Vec3>& v) { return reinterpret_cast<std::uintptr_t>(v.data()) % 16 == 0; };
  if (!aligned(s.v_half_prev_m_s) || !aligned(s.w_half_prev_rad_s) || !aligned(s.x_next_m)) return false;
  switch (model.streaming) {
    case Model::Streaming::never: return false;
    case Model::Streaming::always: return true;
    case Model::Streaming::by_cache_size: break;
  }
  return state_bytes(s) > last_level_cache_bytes();
}

// since: how far the grains may be from where the lists were built, before the pass's drift.
void evaluate_and_integrate(const Model& model, State& s, double first_kick_s, bool release, const SinceBuild& since) {
  std::vector<Pass::WallNow> walls(model.walls.size());
  for (std::size_t k = 0; k < walls.size(); ++k) {
    const Wall& w = model.walls[k];
    wall_box_at(w, s.t_s, walls[k].lo, walls[k].hi);
    walls[k].v = w.velocity_at(s.t_s);
    walls[k].active = w.active(s.t_s);
  }
  ContactList& C = s.contacts;
  WallPairList& W = s.wall_pairs;
  if (C.passes == std::numeric_limits<std::uint32_t>::max()) {  // the count starts again before it wraps
    for (ContactList::Contact& c : C.contact) c.touched_in = c.touched_in == C.passes ? 1 : 0;
    C.passes = 1;
  }
  // Each thread makes its own Pass, from the model and the state: copied from the caller's, its
  // 2.5 KB (mostly the image shifts) would cross to the other core at every pass.
  const double kick_share = first_kick_s / (first_kick_s + 0.5 * model.dt_s);
  auto make_pass = [&] {
    return Pass{model.dt_s, first_kick_s, release ? model.release_velocity_m_s : 0.0, release,
                !release && first_kick_s == 0.5 * model.dt_s,
                model.gravity_m_s2, s.frame_m_s, model.grain_grain, model.grain_wall, ImageShifts(model),
                C.near_first.data(), C.near.data(), C.contact.data(), C.local_reach, C.wrapped_until, C.wrapped_from,
                C.passes,
                W.start.data(), W.p.data(), W.wall.data(), W.touching.data(), W.shear.data(), W.force.data(),
                walls.data(), s.x_m.data(), s.v_half_m_s.data(), s.w_half_rad_s.data(), s.r_m.data(),
                s.inv_mass_kg.data(), s.inv_inertia_kg_m2.data(),
                s.v_half_prev_m_s.data(), s.w_half_prev_rad_s.data(), s.x_next_m.data(),
                std::int64_t(s.size()), Pass::kBlock + std::min(C.local_reach, Pass::kMostAhead),
                model.barrier_wall(), kick_share};
  };
  const std::int64_t n = std::int64_t(s.size());
  const bool stream = streams(model, s);
  Team& team = Team::current();
  const int threads = team.size();
  std::vector<double> busy_s(threads, 0.0);
  std::vector<Pass::Fastest> fastest_of(threads);
  s.sum_rooms.resize(std::size_t(threads));
  team.run([&](int thread) {
    Pass pass = make_pass();
    const std::int64_t begin = s.split.begin(n, thread, threads), end = s.split.begin(n, thread + 1, threads);
    const double start_s = omp_get_wtime();
    // Kept from step to step: no allocation.
    thread_local std::vector<Pass::CrossWrite> cross;
    thread_local Pass::Block block;
    thread_local Pass::LoadRoom load_room;
    cross.clear();
    pass.open_sums(begin, end, s.sum_rooms[std::size_t(thread)]);
    pass.start_wrapped_shares(thread, team, s.sum_rooms.data(), takes_wrapped_shares(C, begin, end), begin, end);
    pass.pairs_from_earlier_ranges(begin, end, block);
    fastest_of[thread] = stream ? pass.sweep<true>(begin, end, block, cross) : pass.sweep<false>(begin, end, block, cross);
    busy_s[thread] = omp_get_wtime() - start_s;
    team.barrier();
    // Every j has read the records it needed: the pairs across ranges take their new state.
    for (const Pass::CrossWrite& w : cross) pass.record(w.near, w.shear_m);
    load_room.sum_n.resize(walls.size(), Vec3::Zero()), load_room.in_chunk.resize(walls.size(), 0);
    pass.sum_wall_loads(begin, end, s.sum_rooms[std::size_t(thread)].wall_loads, load_room);
  });
  Pass::Fastest fastest;
  for (const Pass::Fastest& f : fastest_of) fastest.take(f);
  ++C.passes;
  s.v_half_m_s.swap(s.v_half_prev_m_s);
  s.w_half_rad_s.swap(s.w_half_prev_rad_s);
  s.kick_share = kick_share;
  // The block's velocity from t = 0 on, at t as in the next half step, which has it already; so
  // the wall loads at t = 0 count the block's grains as moving (velocity_at_t).
  if (release)
    for (auto& v : s.v_half_prev_m_s) v.x() += model.release_velocity_m_s;
  // No grain drifts farther than the fastest, dt * |v - frame| in the near pairs' frame, give or
  // take the rounding of its position (under 1e-15 m for a position within 8 m; this allows for a
  // km): that bounds how the grains move against each other. With the frame's own drift it bounds
  // how far they move, |v| <= |v - frame| + |frame|; so the pass bounds the distance from the build
  // without reading where the lists were built, a stream less per grain, and takes one norm per
  // grain, not two (1.3 % faster on 1 thread at 10,000 grains; BENCHMARKS.md, session 33). A looser
  // bound only has the distances measured sooner (step), never moves a rebuild. The same drift
  // bounds each axis's half range of the displacements, which grows by at most half the range of
  // the velocities on that axis. That is up to sqrt(3) loose, so the distances are measured a
  // little more often (EX scene: 4 times a build, 0.05 s of 26 s), but the integration tracks no
  // speeds axis by axis (BENCHMARKS.md, session 25).
  constexpr double kDriftRounding_m = 1e-12;
  s.drift_m = model.dt_s * std::sqrt(fastest.in_frame2);
  s.next_since_build_bound.farthest_m = since.farthest_m + (s.drift_m + model.dt_s * s.frame_m_s.norm()) + kDriftRounding_m;
  s.next_since_build_bound.half_range_m = since.half_range_m.array() + (s.drift_m + kDriftRounding_m);
  s.moved_since_near_m += s.drift_m + kDriftRounding_m;
  rebalance(s.split, n, busy_s);
}

// The wall loads of the last pass: its chunks' sums (Pass::sum_wall_loads), added up in chunk order.
void add_up_wall_loads(const Model& model, State& s) {
  WallLoads& out = s.loads;
  out.force_n.assign(model.walls.size(), Vec3::Zero());
  out.barrier_normal_n = out.barrier_dynamic_n = 0;
  for (const State::SumRoom& room : s.sum_rooms)  // the threads' chunks, in order
    for (const WallLoadPart& part : room.wall_loads) {
      out.force_n[std::size_t(part.wall)] += part.force_n;
      out.barrier_normal_n += part.barrier_normal_n, out.barrier_dynamic_n += part.barrier_dynamic_n;
    }
}

template <class F>
void timed(double* acc, F&& f) {
  if (!acc) return f();
  const double t0 = omp_get_wtime();
  f();
  *acc += omp_get_wtime() - t0;
}

// Rebuilds the lists if the grains may have moved too far (since), or keeps them and updates
// the near pairs; returns how far the grains now are from the build, or a bound on it.
SinceBuild prepare_lists(const Model& model, State& s, const SinceBuild& since) {
  if (needs_rebuild(model, s, since)) {
    rebuild_neighbors(model, s);
    return {};
  }
  update_near_pairs(model, s);
  return since;
}

}  // namespace

bool takes_wrapped_shares(const ContactList& contacts, std::int64_t begin, std::int64_t end) {
  const std::int64_t until = contacts.wrapped_until;
  return begin > 0 && until > 0 && std::min(begin, until) < begin - contacts.local_reach &&
         std::max(contacts.wrapped_from, begin) < end;
}

void rebalance(ThreadSplit& split, std::int64_t n, const std::vector<double>& busy_s) {
  const int threads = int(busy_s.size());
  std::vector<double> start(threads + 1), cost(threads + 1, 0.0);
  for (int k = 0; k <= threads; ++k) start[k] = double(split.begin(n, k, threads));
  for (int k = 0; k < threads; ++k) cost[k + 1] = cost[k] + busy_s[k];
  if (n == 0 || !(cost[threads] > 0)) return;
  std::vector<double> fraction(threads + 1, 1.0);
  fraction[0] = 0.0;
  for (int b = 1; b < threads; ++b) {
    const double goal = cost[threads] * b / threads;
    int k = 0;  // the range in which the goal falls
    while (k + 1 < threads && cost[k + 1] <= goal) ++k;
    const double at = start[k] + (start[k + 1] - start[k]) * (goal - cost[k]) / busy_s[k];
    const double even = double(b) / threads, now = start[b] / double(n);
    fraction[b] = std::clamp(now + 0.25 * (at / double(n) - now), even - 0.4 / threads, even + 0.4 / threads);
  }
  split.start_fraction = fraction;
}

void initialize(const Model& model, State& s, Lists lists) {
  s.moved_since_near_m = std::numeric_limits<double>::infinity();  // the grains may have been moved from outside
  const SinceBuild since =
      prepare_lists(model, s, lists == Lists::keep_while_valid ? since_build(s) : SinceBuild::unknown());
  s.v_half_m_s = s.velocities_m_s();  // the forces of the initial state see its own velocities
  s.w_half_rad_s = s.angular_velocities_rad_s();
  evaluate_and_integrate(model, s, 0.0, false, since);  // no kick to t: the state is at t already
  add_up_wall_loads(model, s);
}

void step(const Model& model, State& s, StageTimes* T) {
  s.x_m.swap(s.x_next_m);  // the drift the last pass made
  ++s.step;
  s.t_s = model.time_at(s.step);
  SinceBuild since = s.next_since_build_bound;
  timed(T ? &T->neighbors_s : nullptr, [&] {
    // The distances themselves decide whenever the bound would call for a rebuild: a rebuild comes
    // at the step it would if they were measured at every step.
    if (needs_rebuild(model, s, since)) since = since_build(s);
    since = prepare_lists(model, s, since);
  });
  const bool release = s.step == model.settle_steps && model.release_velocity_m_s != 0;
  timed(T ? &T->contacts_s : nullptr, [&] { evaluate_and_integrate(model, s, 0.5 * model.dt_s, release, since); });
  timed(T ? &T->loads_s : nullptr, [&] { add_up_wall_loads(model, s); });
  if (T) ++T->steps;
}

}  // namespace flume
