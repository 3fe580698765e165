#pragma once
// Sphere-box geometry. Every wall of the flume (base, side walls, gate plate, baffles, barrier)
// is an axis-aligned box; the closest point of the box to the grain centre gives the contact,
// so a face, an edge and a corner need no special cases: the normal simply turns.
#include <cmath>

#include "sim/types.hpp"

namespace flume {

inline Vec3 box_closest_point(const Vec3& x, const Vec3& lo, const Vec3& hi) { return x.cwiseMax(lo).cwiseMin(hi); }

inline double box_distance_squared(const Vec3& x, const Vec3& lo, const Vec3& hi) {
  return (x - box_closest_point(x, lo, hi)).squaredNorm();
}

// Contact of a sphere (centre x, radius r) with a box. On contact, n is the unit normal from
// the box towards the centre and overlap > 0. A centre inside the box (a grain that has
// tunnelled) is pushed out through the nearest face.
inline bool sphere_box_contact(const Vec3& x, double r, const Vec3& lo, const Vec3& hi, Vec3& n, double& overlap) {
  const Vec3 c = box_closest_point(x, lo, hi);
  const Vec3 d = x - c;
  const double d2 = d.squaredNorm();
  if (d2 > 0) {
    if (d2 >= r * r) return false;
    const double dist = std::sqrt(d2);
    n = d / dist;
    overlap = r - dist;
    return true;
  }
  int axis = 0;
  double depth = 1e300, sign = -1;
  for (int a = 0; a < 3; ++a) {
    const double to_lo = x[a] - lo[a], to_hi = hi[a] - x[a];
    if (to_lo < depth) depth = to_lo, axis = a, sign = -1;
    if (to_hi < depth) depth = to_hi, axis = a, sign = +1;
  }
  n = Vec3::Zero();
  n[axis] = sign;
  overlap = r + depth;
  return true;
}

}  // namespace flume
