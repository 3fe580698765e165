#pragma once
// The grain contact law: a pure function of one contact's geometry, relative motion and
// history. The loops, reductions and threading that apply it live in step.cpp, written once.
//
// Normal: linear spring-dashpot, F_n = kn*delta - c*v_n, never attractive (clamped at 0), as
// LIGGGHTS `hooke/stiffness` with limitForce on. The dashpot c = gamma*m_eff, with gamma either
// fixed per pair kind (LIGGGHTS hooke/stiffness) or 2*zeta*sqrt(kn/m_eff), which gives every
// pair (grain-grain or grain-wall, any sizes) the same restitution.
// Tangential: an elastic spring on the accumulated tangential displacement ("shear history"),
// kept in the tangent plane, capped by Coulomb friction; no tangential damping. This is LIGGGHTS
// `tangential history` with tangential_damping off. The lever arm from a centre to the contact
// point is R - overlap/2, for the relative velocity and the torque alike (LIGGGHTS 3.8).
#include <cmath>

#include "sim/lanes.hpp"
#include "sim/types.hpp"

namespace flume {

struct ContactLaw {
  double kn_n_per_m = 0;
  double kt_n_per_m = 0;
  double friction = 0;
  bool fixed_gamma = false;
  double gamma_n_per_s = 0;   // used when fixed_gamma
  double two_zeta = 0;        // used otherwise: gamma = two_zeta * sqrt(kn / m_eff)

  // S: double, or Lanes2 (sim/lanes.hpp) for two pairs at once.
  template <class S>
  S gamma_per_s(S m_eff_kg) const {
    using std::sqrt;
    return fixed_gamma ? S(gamma_n_per_s) : S(two_zeta) * sqrt(S(kn_n_per_m) / m_eff_kg);
  }
};

// One contact evaluated from the side of body i; V is Vec3 (one contact) or Vec3x2 (two, one per
// lane, each to the bits of one), S its number type.
//  n        unit normal pointing from the partner towards i (the direction i is pushed)
//  overlap  > 0 [m]
//  v_rel    velocity of i's surface point minus the partner's, at the contact [m/s]
//  shear    tangential spring displacement of i relative to the partner [m], updated in place
// Returns the force on i [N]; ft_out receives its tangential part.
// Always inlined: out of line, its arguments and results would go through memory at every pair.
template <class V, class S = typename V::Scalar>
[[gnu::always_inline]] inline V contact_force(const ContactLaw& law, const V& n, S overlap, const V& v_rel,
                                              S m_eff_kg, double dt_s, V& shear, V& ft_out) {
  const S vn = dot(v_rel, n);  // > 0 while separating
  S fn = S(law.kn_n_per_m) * overlap - law.gamma_per_s(m_eff_kg) * m_eff_kg * vn;
  fn = select(fn < S(0), S(0), fn);  // limitForce: the contact never pulls
  const V vt = v_rel - vn * n;
  // Stretch the spring by this step's slip, then keep it in the current tangent plane
  // (a projection, as LIGGGHTS does: the length is not restored).
  shear += vt * S(dt_s);
  shear -= dot(shear, n) * n;
  V ft = S(-law.kt_n_per_m) * shear;
  const S ft2 = squared_norm(ft);
  const S ft_max = S(law.friction) * fn;
  const auto sliding = ft2 > ft_max * ft_max;
  if (any(sliding)) {
    // Sliding: the spring is shortened to the Coulomb limit (history remembers the limit). A
    // lane that sticks is scaled by 1, which leaves its bits as they are.
    using std::sqrt;
    const S scale = select(sliding, ft_max / sqrt(ft2), S(1));
    ft *= scale;
    shear *= scale;
  }
  ft_out = ft;
  return fn * n + ft;
}

// Analytic properties of the normal law (clamped linear spring-dashpot), used to derive the
// damping from a restitution and to check the engine against theory. zeta = c / (2 sqrt(kn m)).
// The contact ends when the force returns to zero, before the overlap does (Schwager & Poeschel,
// Phys. Rev. E 75, 2007), so both differ from the textbook unclamped formulas.
double clamped_contact_duration_s(double kn_n_per_m, double m_eff_kg, double zeta);
double clamped_restitution(double zeta);
double zeta_for_restitution(double e);  // inverse of clamped_restitution
// The clamped law cannot rebound slower than this without overdamping (zeta -> 1): about 0.135.
double min_clamped_restitution();

}  // namespace flume
