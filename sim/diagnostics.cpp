#include "sim/diagnostics.hpp"

#include <cmath>
#include <cstring>
#include <sstream>

#include "sim/neighbors.hpp"
#include "sim/walls.hpp"

namespace flume {

Energy energy(const Model& model, const State& s) {
  Energy e;
  for (std::size_t p = 0; p < s.size(); ++p) {
    const double m = s.mass_kg(Index(p));
    e.translational_j += 0.5 * m * s.velocity_m_s(Index(p)).squaredNorm();
    e.rotational_j += 0.5 / s.inv_inertia_kg_m2[p] * s.angular_velocity_rad_s(Index(p)).squaredNorm();
    e.potential_j -= m * model.gravity_m_s2.dot(s.x_m[p]);
  }
  const ContactList& C = s.contacts;
  const ImageShifts shifts(model);
  const std::size_t listed = C.first.empty() ? 0 : C.first.size() - 1;  // none before initialize()
  for (std::size_t p = 0; p < listed; ++p)
    for (std::int32_t k = C.first[p]; k < C.first[p + 1]; ++k) {
      const Index q = C.j[k];
      const double overlap = s.r_m[p] + s.r_m[q] - shifts.separation(s.x_m[p], s.x_m[q], C.image[k]).norm();
      if (overlap > 0) e.elastic_j += 0.5 * model.grain_grain.kn_n_per_m * overlap * overlap;
      e.elastic_j += 0.5 * model.grain_grain.kt_n_per_m * C.spring_m(k).squaredNorm();
    }
  const WallPairList& W = s.wall_pairs;
  for (std::size_t k = 0; k < W.size(); ++k) {
    const Wall& w = model.walls[W.wall[k]];
    Vec3 lo, hi, n;
    double overlap;
    wall_box_at(w, s.t_s, lo, hi);
    if (w.active(s.t_s) && sphere_box_contact(s.x_m[W.p[k]], s.r_m[W.p[k]], lo, hi, n, overlap))
      e.elastic_j += 0.5 * model.grain_wall.kn_n_per_m * overlap * overlap;
    e.elastic_j += 0.5 * model.grain_wall.kt_n_per_m * W.shear[k].squaredNorm();
  }
  return e;
}

namespace {

// Whether a grain centred at x (radius r) has gone into or through wall w, whose box is [lo, hi]
// now: a centre deeper than its radius inside the box, or past the base's top face, or past a side
// wall's face towards the channel (y = width / 2 lies between the side walls), by as much while
// within the wall's length. The walls are thick, but a grain that sinks through a soft contact
// comes out on the far side, where the box alone no longer holds it.
bool went_through(const Wall& w, const Vec3& lo, const Vec3& hi, double width_m, const Vec3& x, double r) {
  const Vec3 inner_lo = lo.array() + r, inner_hi = hi.array() - r;
  if ((inner_lo.array() < inner_hi.array()).all() && (x.array() > inner_lo.array()).all() && (x.array() < inner_hi.array()).all())
    return true;
  const bool along = x.x() >= lo.x() && x.x() <= hi.x();
  switch (w.role) {
    case WallRole::Base: return along && x.y() >= lo.y() && x.y() <= hi.y() && x.z() < hi.z() - r;
    case WallRole::SideWall: return along && (0.5 * (lo.y() + hi.y()) < 0.5 * width_m ? x.y() < hi.y() - r : x.y() > lo.y() + r);
    default: return false;
  }
}

}  // namespace

std::string divergence(const Model& model, const State& s) {
  // No granular flow in a lab flume comes near 100 m/s; a grain this fast is a blown-up step.
  constexpr double runaway_speed_m_s = 100.0;
  // The message is made only for a grain that fails: a stream per grain would cost more than the
  // checks.
  auto grain = [&](std::size_t p) {
    std::ostringstream os;
    os << "grain " << s.id[p] << " at t = " << s.t_s << " s: ";
    return os.str();
  };
  for (std::size_t p = 0; p < s.size(); ++p) {
    const Vec3 v = s.velocity_m_s(Index(p));
    if (!s.x_m[p].allFinite() || !v.allFinite() || !s.angular_velocity_rad_s(Index(p)).allFinite())
      return grain(p) + "position or velocity is not a number";
    const double speed = v.norm();
    if (speed > runaway_speed_m_s) {
      std::ostringstream os;
      os << grain(p) << "runaway speed " << speed << " m/s, above the " << runaway_speed_m_s
         << " m/s no flume flow reaches (a blown-up step, or grains released that fast)";
      return os.str();
    }
    for (const Wall& w : model.walls) {
      if (!w.active(s.t_s) || w.role == WallRole::Gate) continue;
      Vec3 lo, hi;
      wall_box_at(w, s.t_s, lo, hi);
      if (went_through(w, lo, hi, model.width_m, s.x_m[p], s.r_m[p])) return grain(p) + "went through the wall '" + w.name + "'";
    }
  }
  return "";
}

std::uint64_t state_hash(const State& s) {
  std::uint64_t h = 1469598103934665603ull;  // FNV-1a over the raw bits
  auto mix = [&](const void* data, std::size_t bytes) {
    const unsigned char* c = static_cast<const unsigned char*>(data);
    for (std::size_t b = 0; b < bytes; ++b) h = (h ^ c[b]) * 1099511628211ull;
  };
  for (std::size_t p = 0; p < s.size(); ++p) {
    mix(&s.id[p], sizeof(GrainId));
    mix(s.x_m[p].data(), 3 * sizeof(double));
    const Vec3 v = s.velocity_m_s(Index(p)), w = s.angular_velocity_rad_s(Index(p));
    mix(v.data(), 3 * sizeof(double));
    mix(w.data(), 3 * sizeof(double));
  }
  return h;
}

}  // namespace flume
