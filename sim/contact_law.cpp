#include "sim/contact_law.hpp"

#include <stdexcept>
#include <string>

namespace flume {

// Overlap during a contact that starts at speed v0: delta(t) = v0/wd * exp(-b t) sin(wd t),
// b = zeta*w0, wd = w0*sqrt(1 - zeta^2). The force kn*delta + c*delta' returns to zero when
// tan(wd t) = -2 zeta sqrt(1 - zeta^2) / (1 - 2 zeta^2), with sin(wd t) > 0.
static double end_phase(double zeta) {
  const double s = std::sqrt(1.0 - zeta * zeta);
  return std::atan2(2.0 * zeta * s, -(1.0 - 2.0 * zeta * zeta));  // wd * t_end, in (0, pi]
}

double clamped_contact_duration_s(double kn, double m_eff, double zeta) {
  if (!(zeta >= 0 && zeta < 1)) throw std::invalid_argument("contact damping ratio must lie in [0, 1)");
  const double w0 = std::sqrt(kn / m_eff);
  return end_phase(zeta) / (w0 * std::sqrt(1.0 - zeta * zeta));
}

double clamped_restitution(double zeta) {
  if (!(zeta >= 0 && zeta < 1)) throw std::invalid_argument("contact damping ratio must lie in [0, 1)");
  const double s = std::sqrt(1.0 - zeta * zeta);
  const double phase = end_phase(zeta);
  // -delta'(t_end) / v0 with w0 = 1 (the ratio is scale free)
  return -std::exp(-zeta / s * phase) * (std::cos(phase) - zeta / s * std::sin(phase));
}

double min_clamped_restitution() { return clamped_restitution(0.999); }

double zeta_for_restitution(double e) {
  if (!(e > 0 && e <= 1)) throw std::invalid_argument("restitution must lie in (0, 1]");
  if (e == 1.0) return 0.0;
  if (e < min_clamped_restitution())
    throw std::invalid_argument("restitution below " + std::to_string(min_clamped_restitution()) +
                                " needs an overdamped contact, which this law cannot represent");
  // clamped_restitution falls monotonically from 1 at zeta = 0; bisect.
  double lo = 0.0, hi = 0.999;
  for (int it = 0; it < 200; ++it) {
    double mid = 0.5 * (lo + hi);
    (clamped_restitution(mid) > e ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

}  // namespace flume
