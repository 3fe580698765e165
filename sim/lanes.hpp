#pragma once
// Several contacts at once: two in the lanes of an SSE2 register (in every x86-64), four in an
// AVX register where the build targets AVX (CMakeLists.txt chooses).
//
// Why: the contact law of one pair is about 220 instructions, most of them one dependent chain
// (a root, then divisions), and more than the core's reorder window holds, so touching pairs taken
// one by one barely overlap. In lanes the chains run side by side, for about the instructions of
// one.
//
// Each operation here is the IEEE operation the scalar expression makes, and the laws are
// written once, as templates over the number type (double and Vec3, Lanes2 and Vec3x2, or Lanes4
// and Vec3x4), so each lane holds the bits the scalar code gives, whatever the lane count. A
// condition becomes a mask and a select.
#include <emmintrin.h>  // SSE2
#ifdef __AVX__
#include <immintrin.h>
#endif

#include <algorithm>

#include "sim/types.hpp"

namespace flume {

struct Mask2 {
  __m128d bits;
};

struct Lanes2 {
  __m128d v;
  Lanes2() = default;
  Lanes2(double s) : v(_mm_set1_pd(s)) {}  // implicit, as a double literal is in scalar code
  explicit Lanes2(__m128d x) : v(x) {}
  static Lanes2 of(double lane0, double lane1) { return Lanes2(_mm_set_pd(lane1, lane0)); }
  static Lanes2 load(const double* s) { return Lanes2(_mm_loadu_pd(s)); }  // s[0], s[1]
  double lane(int k) const { return k == 0 ? _mm_cvtsd_f64(v) : _mm_cvtsd_f64(_mm_unpackhi_pd(v, v)); }

  Lanes2& operator+=(Lanes2 b) { return *this = Lanes2(_mm_add_pd(v, b.v)); }
  Lanes2& operator-=(Lanes2 b) { return *this = Lanes2(_mm_sub_pd(v, b.v)); }
  Lanes2& operator*=(Lanes2 b) { return *this = Lanes2(_mm_mul_pd(v, b.v)); }
};

inline Lanes2 operator+(Lanes2 a, Lanes2 b) { return Lanes2(_mm_add_pd(a.v, b.v)); }
inline Lanes2 operator-(Lanes2 a, Lanes2 b) { return Lanes2(_mm_sub_pd(a.v, b.v)); }
inline Lanes2 operator*(Lanes2 a, Lanes2 b) { return Lanes2(_mm_mul_pd(a.v, b.v)); }
inline Lanes2 operator/(Lanes2 a, Lanes2 b) { return Lanes2(_mm_div_pd(a.v, b.v)); }
inline Lanes2 operator-(Lanes2 a) { return Lanes2(_mm_xor_pd(a.v, _mm_set1_pd(-0.0))); }  // the sign bit, as -x
inline Lanes2 sqrt(Lanes2 a) { return Lanes2(_mm_sqrt_pd(a.v)); }
inline Mask2 operator<(Lanes2 a, Lanes2 b) { return {_mm_cmplt_pd(a.v, b.v)}; }
inline Mask2 operator>(Lanes2 a, Lanes2 b) { return {_mm_cmpgt_pd(a.v, b.v)}; }
inline Lanes2 select(Mask2 m, Lanes2 if_set, Lanes2 otherwise) {  // bit by bit: exact
  return Lanes2(_mm_or_pd(_mm_and_pd(m.bits, if_set.v), _mm_andnot_pd(m.bits, otherwise.v)));
}
inline bool any(Mask2 m) { return _mm_movemask_pd(m.bits) != 0; }
inline Lanes2 max(Lanes2 a, Lanes2 b) { return Lanes2(_mm_max_pd(a.v, b.v)); }
inline double largest(Lanes2 a) { return std::max(a.lane(0), a.lane(1)); }

#ifdef __AVX__
// Four contacts at once, in an AVX register, where the build targets AVX (CMakeLists.txt): the
// same operations as Lanes2, lane for lane, so each lane again holds the scalar code's bits.
struct Mask4 {
  __m256d bits;
};

struct Lanes4 {
  __m256d v;
  Lanes4() = default;
  Lanes4(double s) : v(_mm256_set1_pd(s)) {}  // implicit, as a double literal is in scalar code
  explicit Lanes4(__m256d x) : v(x) {}
  static Lanes4 of(double l0, double l1, double l2, double l3) { return Lanes4(_mm256_set_pd(l3, l2, l1, l0)); }
  static Lanes4 load(const double* s) { return Lanes4(_mm256_loadu_pd(s)); }  // s[0..4)

  Lanes4& operator+=(Lanes4 b) { return *this = Lanes4(_mm256_add_pd(v, b.v)); }
  Lanes4& operator-=(Lanes4 b) { return *this = Lanes4(_mm256_sub_pd(v, b.v)); }
  Lanes4& operator*=(Lanes4 b) { return *this = Lanes4(_mm256_mul_pd(v, b.v)); }
};

inline Lanes4 operator+(Lanes4 a, Lanes4 b) { return Lanes4(_mm256_add_pd(a.v, b.v)); }
inline Lanes4 operator-(Lanes4 a, Lanes4 b) { return Lanes4(_mm256_sub_pd(a.v, b.v)); }
inline Lanes4 operator*(Lanes4 a, Lanes4 b) { return Lanes4(_mm256_mul_pd(a.v, b.v)); }
inline Lanes4 operator/(Lanes4 a, Lanes4 b) { return Lanes4(_mm256_div_pd(a.v, b.v)); }
inline Lanes4 operator-(Lanes4 a) { return Lanes4(_mm256_xor_pd(a.v, _mm256_set1_pd(-0.0))); }  // the sign bit, as -x
inline Lanes4 sqrt(Lanes4 a) { return Lanes4(_mm256_sqrt_pd(a.v)); }
inline Mask4 operator<(Lanes4 a, Lanes4 b) { return {_mm256_cmp_pd(a.v, b.v, _CMP_LT_OQ)}; }  // as _mm_cmplt_pd
inline Mask4 operator>(Lanes4 a, Lanes4 b) { return {_mm256_cmp_pd(a.v, b.v, _CMP_GT_OQ)}; }
inline Lanes4 select(Mask4 m, Lanes4 if_set, Lanes4 otherwise) { return Lanes4(_mm256_blendv_pd(otherwise.v, if_set.v, m.bits)); }
inline bool any(Mask4 m) { return _mm256_movemask_pd(m.bits) != 0; }
inline Lanes4 max(Lanes4 a, Lanes4 b) { return Lanes4(_mm256_max_pd(a.v, b.v)); }
inline double largest(Lanes4 a) {
  return largest(max(Lanes2(_mm256_castpd256_pd128(a.v)), Lanes2(_mm256_extractf128_pd(a.v, 1))));
}
#endif

// The same verbs for one contact, so that a template reads alike for both.
inline double select(bool c, double if_set, double otherwise) { return c ? if_set : otherwise; }
inline bool any(bool c) { return c; }

}  // namespace flume

// Eigen's vectors of lanes (Lanes2, Lanes4), so that a Vec3x2 or Vec3x4 expression reads, and
// rounds, as the Vec3 one does; except for sums over the components (below).
namespace Eigen {
template <class L>
struct LanesNumTraits : GenericNumTraits<double> {
  using Real = L;
  using NonInteger = L;
  using Nested = L;
  using Literal = L;
  enum { IsComplex = 0, IsInteger = 0, IsSigned = 1, RequireInitialization = 0 };
  enum { ReadCost = 1, AddCost = 1, MulCost = 1 };
};
template <>
struct NumTraits<flume::Lanes2> : LanesNumTraits<flume::Lanes2> {};
#ifdef __AVX__
template <>
struct NumTraits<flume::Lanes4> : LanesNumTraits<flume::Lanes4> {};
#endif
}  // namespace Eigen

namespace flume {

using Vec3x2 = Eigen::Matrix<Lanes2, 3, 1>;

inline Vec3x2 pack(const Vec3& lane0, const Vec3& lane1) {
  return Vec3x2(Lanes2::of(lane0.x(), lane1.x()), Lanes2::of(lane0.y(), lane1.y()), Lanes2::of(lane0.z(), lane1.z()));
}
inline Vec3 lane(const Vec3x2& v, int k) { return Vec3(v.x().lane(k), v.y().lane(k), v.z().lane(k)); }

// Dot products, in the order Eigen takes them for a Vec3 of doubles in this build, x and y in one
// packet, then z: (x + y) + z. For other number types Eigen's unrolled sum takes x + (y + z),
// other bits, so the laws call these (tests/test_contact.cpp checks that the orders agree).
inline double dot(const Vec3& a, const Vec3& b) { return a.dot(b); }
inline double squared_norm(const Vec3& a) { return a.squaredNorm(); }
// L: Lanes2 or Lanes4 (a Vec3 of doubles takes the overloads above).
template <class L>
L dot(const Eigen::Matrix<L, 3, 1>& a, const Eigen::Matrix<L, 3, 1>& b) {
  return (a.x() * b.x() + a.y() * b.y()) + a.z() * b.z();
}
template <class L>
L squared_norm(const Eigen::Matrix<L, 3, 1>& a) {
  return dot(a, a);
}

#ifdef __AVX__
using Vec3x4 = Eigen::Matrix<Lanes4, 3, 1>;

inline Vec3x4 pack(const Vec3& l0, const Vec3& l1, const Vec3& l2, const Vec3& l3) {
  return Vec3x4(Lanes4::of(l0.x(), l1.x(), l2.x(), l3.x()), Lanes4::of(l0.y(), l1.y(), l2.y(), l3.y()),
                Lanes4::of(l0.z(), l1.z(), l2.z(), l3.z()));
}

// Two consecutive doubles from each of four places, s_l[0] to first's lane l and s_l[1] to
// second's: a 16-byte load of each, two to a register, and two shuffles. pack() takes a load per
// double and a shuffle per two; the laws' lanes gathered so took 106 instructions fewer for four
// touching pairs, and the pass ran 1.9 % faster on 1 thread (BENCHMARKS.md, session 33).
[[gnu::always_inline]] inline void gather_pairs(const double* s0, const double* s1, const double* s2, const double* s3,
                                                Lanes4& first, Lanes4& second) {
  const __m256d lanes02 = _mm256_insertf128_pd(_mm256_castpd128_pd256(_mm_loadu_pd(s0)), _mm_loadu_pd(s2), 1);
  const __m256d lanes13 = _mm256_insertf128_pd(_mm256_castpd128_pd256(_mm_loadu_pd(s1)), _mm_loadu_pd(s3), 1);
  first = Lanes4(_mm256_unpacklo_pd(lanes02, lanes13)), second = Lanes4(_mm256_unpackhi_pd(lanes02, lanes13));
}
// The vectors v[p[0..4)] in four lanes, as pack() gives them: x and y, then y and z, by
// gather_pairs. No load reaches past a vector, so an array's last one can be read so too.
[[gnu::always_inline]] inline Vec3x4 gather(const Vec3* v, const std::int32_t* p) {
  const double *v0 = v[p[0]].data(), *v1 = v[p[1]].data(), *v2 = v[p[2]].data(), *v3 = v[p[3]].data();
  Lanes4 x, y, y_again, z;
  gather_pairs(v0, v1, v2, v3, x, y);
  gather_pairs(v0 + 1, v1 + 1, v2 + 1, v3 + 1, y_again, z);
  return Vec3x4(x, y, z);
}
#endif

// N contacts at once, for code written once over the lane count: LanesOf<N>::S is their number
// type and V their vectors (N = 1: double and Vec3); scalars and vectors gather lane l's value
// from element l, gather from v[p[l]], unpack scatters lane l to out[l].
template <int N>
struct LanesOf;
template <>
struct LanesOf<1> {
  using S = double;
  using V = Vec3;
  static S scalars(const double* s) { return s[0]; }
  static V vectors(const Vec3* v) { return v[0]; }
  static V gather(const Vec3* v, const std::int32_t* p) { return v[p[0]]; }
  static void unpack(const V& v, Vec3* out) { out[0] = v; }
};
template <>
struct LanesOf<2> {
  using S = Lanes2;
  using V = Vec3x2;
  static S scalars(const double* s) { return Lanes2::of(s[0], s[1]); }
  static V vectors(const Vec3* v) { return pack(v[0], v[1]); }
  static V gather(const Vec3* v, const std::int32_t* p) { return pack(v[p[0]], v[p[1]]); }
  static void unpack(const V& v, Vec3* out) { out[0] = lane(v, 0), out[1] = lane(v, 1); }
};
#ifdef __AVX__
template <>
struct LanesOf<4> {
  using S = Lanes4;
  using V = Vec3x4;
  static S scalars(const double* s) { return Lanes4::of(s[0], s[1], s[2], s[3]); }
  static V vectors(const Vec3* v) { return pack(v[0], v[1], v[2], v[3]); }
  static V gather(const Vec3* v, const std::int32_t* p) { return flume::gather(v, p); }
  static void unpack(const V& v, Vec3* out) {
    alignas(32) double c[3][4];
    _mm256_store_pd(c[0], v.x().v), _mm256_store_pd(c[1], v.y().v), _mm256_store_pd(c[2], v.z().v);
    for (int k = 0; k < 4; ++k) out[k] = Vec3(c[0][k], c[1][k], c[2][k]);
  }
};
#endif

// Two consecutive grains' vectors as they lie in an array of Vec3, in three registers:
// (x0 y0 | z0 x1 | y1 z1). The integration takes grains two at a time so: it reads and writes
// whole registers, with no shuffles, and each component gets the operation the Vec3 code gives it.
struct Row2 {
  static constexpr int kGrains = 2;
  using Lanes = Lanes2;  // a scalar per grain
  __m128d a, b, c;
  static Row2 load(const Vec3* v) {
    const double* d = v->data();
    return {_mm_loadu_pd(d), _mm_loadu_pd(d + 2), _mm_loadu_pd(d + 4)};
  }
  // Two grains' vectors, each the same: (v0 v1 | v2 v0 | v1 v2).
  static Row2 same(const Vec3& v) { return {_mm_set_pd(v.y(), v.x()), _mm_set_pd(v.x(), v.z()), _mm_set_pd(v.z(), v.y())}; }
  // Two grains' scalars (s0, s1), over their components: (s0 s0 | s0 s1 | s1 s1).
  static Row2 spread(Lanes2 s) { return {_mm_unpacklo_pd(s.v, s.v), s.v, _mm_unpackhi_pd(s.v, s.v)}; }
  void store(Vec3* out) const {
    double* o = out->data();
    _mm_storeu_pd(o, a), _mm_storeu_pd(o + 2, b), _mm_storeu_pd(o + 4, c);
  }
  // Written around the cache (non-temporal stores): out must be 16-byte aligned.
  void stream(Vec3* out) const {
    double* o = out->data();
    _mm_stream_pd(o, a), _mm_stream_pd(o + 2, b), _mm_stream_pd(o + 4, c);
  }
  // The two grains' squared norms, (x0^2 + y0^2) + z0^2 and (y1^2 + z1^2) + x1^2: an order of
  // its own for the second, so they serve for bounds only.
  Lanes2 squared_norms() const {
    const __m128d aa = _mm_mul_pd(a, a), cc = _mm_mul_pd(c, c);
    return Lanes2(_mm_add_pd(_mm_add_pd(_mm_unpacklo_pd(aa, cc), _mm_unpackhi_pd(aa, cc)), _mm_mul_pd(b, b)));
  }
};
inline Row2 operator+(const Row2& p, const Row2& q) { return {_mm_add_pd(p.a, q.a), _mm_add_pd(p.b, q.b), _mm_add_pd(p.c, q.c)}; }
inline Row2 operator-(const Row2& p, const Row2& q) { return {_mm_sub_pd(p.a, q.a), _mm_sub_pd(p.b, q.b), _mm_sub_pd(p.c, q.c)}; }
inline Row2 operator*(const Row2& p, const Row2& q) { return {_mm_mul_pd(p.a, q.a), _mm_mul_pd(p.b, q.b), _mm_mul_pd(p.c, q.c)}; }
inline Row2 operator*(double s, const Row2& q) { return Row2::spread(Lanes2(s)) * q; }

#ifdef __AVX2__
// Four consecutive grains' vectors, as Row2 takes two, in three AVX registers:
// (x0 y0 z0 x1 | y1 z1 x2 y2 | z2 x3 y3 z3). No alignment: the pass streams (and so needs
// aligned stores) only past the cache, where it takes Row2.
struct Row4 {
  static constexpr int kGrains = 4;
  using Lanes = Lanes4;
  __m256d a, b, c;
  static Row4 load(const Vec3* v) {
    const double* d = v->data();
    return {_mm256_loadu_pd(d), _mm256_loadu_pd(d + 4), _mm256_loadu_pd(d + 8)};
  }
  // Four grains' vectors, each the same: (v0 v1 v2 v0 | v1 v2 v0 v1 | v2 v0 v1 v2).
  static Row4 same(const Vec3& v) {
    return {_mm256_set_pd(v.x(), v.z(), v.y(), v.x()), _mm256_set_pd(v.y(), v.x(), v.z(), v.y()),
            _mm256_set_pd(v.z(), v.y(), v.x(), v.z())};
  }
  // Four grains' scalars over their components: (s0 s0 s0 s1 | s1 s1 s2 s2 | s2 s3 s3 s3).
  static Row4 spread(Lanes4 s) {
    return {_mm256_permute4x64_pd(s.v, _MM_SHUFFLE(1, 0, 0, 0)), _mm256_permute4x64_pd(s.v, _MM_SHUFFLE(2, 2, 1, 1)),
            _mm256_permute4x64_pd(s.v, _MM_SHUFFLE(3, 3, 3, 2))};
  }
  void store(Vec3* out) const {
    double* o = out->data();
    _mm256_storeu_pd(o, a), _mm256_storeu_pd(o + 4, b), _mm256_storeu_pd(o + 8, c);
  }
  // The four grains' squared norms, (x^2 + y^2) + z^2, in the lane order (0 3 2 1): for bounds.
  Lanes4 squared_norms() const {
    const __m256d aa = _mm256_mul_pd(a, a), bb = _mm256_mul_pd(b, b), cc = _mm256_mul_pd(c, c);
    // x: (aa0 cc1 bb2 aa3); y, rotated by one: (aa1 cc2 bb3 bb0); z, by two: (aa2 cc3 cc0 bb1).
    const __m256d x2 = _mm256_blend_pd(_mm256_blend_pd(aa, cc, 0b0010), bb, 0b0100);
    const __m256d y2 = _mm256_permute4x64_pd(_mm256_blend_pd(_mm256_blend_pd(bb, aa, 0b0010), cc, 0b0100),
                                             _MM_SHUFFLE(0, 3, 2, 1));
    const __m256d z2 = _mm256_permute4x64_pd(_mm256_blend_pd(_mm256_blend_pd(cc, bb, 0b0010), aa, 0b0100),
                                             _MM_SHUFFLE(1, 0, 3, 2));
    return Lanes4(_mm256_add_pd(_mm256_add_pd(x2, y2), z2));
  }
};
inline Row4 operator+(const Row4& p, const Row4& q) {
  return {_mm256_add_pd(p.a, q.a), _mm256_add_pd(p.b, q.b), _mm256_add_pd(p.c, q.c)};
}
inline Row4 operator-(const Row4& p, const Row4& q) {
  return {_mm256_sub_pd(p.a, q.a), _mm256_sub_pd(p.b, q.b), _mm256_sub_pd(p.c, q.c)};
}
inline Row4 operator*(const Row4& p, const Row4& q) {
  return {_mm256_mul_pd(p.a, q.a), _mm256_mul_pd(p.b, q.b), _mm256_mul_pd(p.c, q.c)};
}
inline Row4 operator*(double s, const Row4& q) {
  const __m256d k = _mm256_set1_pd(s);
  return {_mm256_mul_pd(k, q.a), _mm256_mul_pd(k, q.b), _mm256_mul_pd(k, q.c)};
}
#endif

}  // namespace flume
