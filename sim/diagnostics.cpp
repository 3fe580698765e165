#include "sim/diagnostics.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <sstream>

#include "sim/neighbors.hpp"
#include "sim/step.hpp"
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

namespace {

// The impact of restitution_at_step: the model's laws, step and smallest grain, nothing else.
Model impact_model(const Model& model, bool wall) {
  Model m = model;
  m.walls.clear();
  m.periodic = Periodicity{};
  m.gravity_m_s2 = Vec3::Zero();
  m.release_velocity_m_s = 0;
  m.r_max_m = m.r_min_m;
  m.outlet_x_m = std::numeric_limits<double>::infinity();
  if (wall) {
    Wall base;
    base.name = "wall";
    base.role = WallRole::Base;
    base.lo = Vec3(-1, -1, -1);
    base.hi = Vec3(1, 1, 0);
    m.walls.push_back(base);
  }
  return m;
}

}  // namespace

double restitution_at_step(const Model& model, bool wall) {
  const Model m = impact_model(model, wall);
  const double r = m.r_min_m, v_in = 0.1;  // slow: the overlap stays a small part of the grain
  constexpr int kPhases = 8;                 // where in a step the contact begins
  double sum = 0;
  for (int k = 0; k < kPhases; ++k) {
    const double gap = (k + 0.5) / kPhases * v_in * m.dt_s;  // closed within the first step
    std::vector<Vec3> x, v;
    if (wall) {
      x = {Vec3(0, 0, r + gap)}, v = {Vec3(0, 0, -v_in)};
    } else {
      x = {Vec3(0, 0, 0), Vec3(2 * r + gap, 0, 0)}, v = {Vec3(0.5 * v_in, 0, 0), Vec3(-0.5 * v_in, 0, 0)};
    }
    State s = make_state(m, x, std::vector<double>(x.size(), r));
    for (std::size_t p = 0; p < v.size(); ++p) s.set_velocity(Index(p), v[p]);
    initialize(m, s);
    auto place_of = [&s](GrainId id) {  // a rebuild may re-sort the grains
      return Index(std::find(s.id.begin(), s.id.end(), id) - s.id.begin());
    };
    // In contact while a force acts (there is no gravity): the half-step velocities differ.
    bool touched = false;
    for (int step_k = 0; step_k < 1000000; ++step_k) {
      step(m, s);
      const Index g = place_of(0);
      const bool touching = s.v_half_m_s[g] != s.v_half_prev_m_s[g];
      if (touched && !touching) break;
      touched = touched || touching;
    }
    Vec3 v_out = s.velocity_m_s(place_of(0));
    if (!wall) v_out -= s.velocity_m_s(place_of(1));
    sum += wall ? v_out.z() / v_in : -v_out.x() / v_in;
  }
  return sum / kPhases;
}

double restitution_as_dt_to_zero(const Model& model, bool wall) {
  const double mass = grain_mass_kg(2 * model.r_min_m, model.density_kg_m3);
  const double m_eff = wall ? mass : 0.5 * mass;
  const ContactLaw& law = wall ? model.grain_wall : model.grain_grain;
  return clamped_restitution(law.gamma_per_s(m_eff) / (2 * std::sqrt(law.kn_n_per_m / m_eff)));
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
