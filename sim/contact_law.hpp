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

#include "sim/types.hpp"

namespace flume {

struct ContactLaw {
  double kn_n_per_m = 0;
  double kt_n_per_m = 0;
  double friction = 0;
  bool fixed_gamma = false;
  double gamma_n_per_s = 0;   // used when fixed_gamma
  double two_zeta = 0;        // used otherwise: gamma = two_zeta * sqrt(kn / m_eff)

  double gamma_per_s(double m_eff_kg) const {
    return fixed_gamma ? gamma_n_per_s : two_zeta * std::sqrt(kn_n_per_m / m_eff_kg);
  }
};

// One contact evaluated from the side of body i.
//  n        unit normal pointing from the partner towards i (the direction i is pushed)
//  overlap  > 0 [m]
//  v_rel    velocity of i's surface point minus the partner's, at the contact [m/s]
//  shear    tangential spring displacement of i relative to the partner [m], updated in place
// Returns the force on i [N]; ft_out receives its tangential part.
inline Vec3 contact_force(const ContactLaw& law, const Vec3& n, double overlap, const Vec3& v_rel,
                          double m_eff_kg, double dt_s, Vec3& shear, Vec3& ft_out) {
  const double vn = v_rel.dot(n);  // > 0 while separating
  double fn = law.kn_n_per_m * overlap - law.gamma_per_s(m_eff_kg) * m_eff_kg * vn;
  if (fn < 0) fn = 0;  // limitForce: the contact never pulls
  const Vec3 vt = v_rel - vn * n;
  // Stretch the spring by this step's slip, then keep it in the current tangent plane
  // (a projection, as LIGGGHTS does: the length is not restored).
  shear += vt * dt_s;
  shear -= shear.dot(n) * n;
  Vec3 ft = -law.kt_n_per_m * shear;
  const double ft2 = ft.squaredNorm();
  const double ft_max = law.friction * fn;
  if (ft2 > ft_max * ft_max) {
    // Sliding: the spring is shortened to the Coulomb limit (history remembers the limit).
    const double scale = ft_max / std::sqrt(ft2);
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
