#pragma once
// Two contacts at once, one in each lane of an SSE2 register (in every x86-64).
//
// Why: the contact law of one pair is about 220 instructions, most of them one dependent chain
// (a root, then divisions), and more than the core's reorder window holds, so touching pairs taken
// one by one barely overlap. In two lanes two chains run side by side, for about the instructions
// of one.
//
// Each operation here is the IEEE operation the scalar expression makes, and the laws are
// written once, as templates over the number type (double and Vec3, or Lanes2 and Vec3x2), so
// each lane holds the bits the scalar code gives. A condition becomes a mask and a select.
#include <emmintrin.h>  // SSE2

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

// The same verbs for one contact, so that a template reads alike for both.
inline double select(bool c, double if_set, double otherwise) { return c ? if_set : otherwise; }
inline bool any(bool c) { return c; }

}  // namespace flume

// Eigen's vectors of Lanes2, so that a Vec3x2 expression reads, and rounds, as the Vec3 one does;
// except for sums over the components (below).
namespace Eigen {
template <>
struct NumTraits<flume::Lanes2> : GenericNumTraits<double> {
  using Real = flume::Lanes2;
  using NonInteger = flume::Lanes2;
  using Nested = flume::Lanes2;
  using Literal = flume::Lanes2;
  enum { IsComplex = 0, IsInteger = 0, IsSigned = 1, RequireInitialization = 0 };
  enum { ReadCost = 1, AddCost = 1, MulCost = 1 };
};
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
inline Lanes2 dot(const Vec3x2& a, const Vec3x2& b) { return (a.x() * b.x() + a.y() * b.y()) + a.z() * b.z(); }
inline Lanes2 squared_norm(const Vec3x2& a) { return dot(a, a); }

}  // namespace flume
