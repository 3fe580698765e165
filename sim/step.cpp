#include "sim/step.hpp"

#include <omp.h>

#include <limits>

#include "sim/contact_law.hpp"
#include "sim/neighbors.hpp"
#include "sim/walls.hpp"

namespace flume {
namespace {

// Grain-grain contacts over the candidate list: independent per pair, so no races.
void pair_forces(const Model& model, State& s) {
  PairList& L = s.pairs;
  const double dt = model.dt_s;
  const ContactLaw& law = model.grain_grain;
  const Vec3 box(model.periodic.x_len_m, model.periodic.y_len_m, 0.0);
  const std::int64_t np = std::int64_t(L.size());
#pragma omp parallel for schedule(static)
  for (std::int64_t k = 0; k < np; ++k) {
    const Index i = L.i[k], j = L.j[k];
    Vec3 xj = s.x_m[j];
    xj.x() += L.image_x[k] * box.x();
    xj.y() += L.image_y[k] * box.y();
    const Vec3 d = s.x_m[i] - xj;
    const double ri = s.r_m[i], rj = s.r_m[j];
    const double reach = ri + rj;
    const double dist2 = d.squaredNorm();
    if (dist2 >= reach * reach) {  // apart: no force, and the spring is released
      if (L.touching[k]) {
        L.touching[k] = 0;
        L.shear[k].setZero();
        L.force[k].setZero();
        L.n_cross_ft[k].setZero();
        L.half_overlap[k] = 0;
      }
      continue;
    }
    L.touching[k] = 1;
    const double dist = std::sqrt(dist2);
    const Vec3 n = d / dist;
    const double overlap = reach - dist, h = 0.5 * overlap;
    const Vec3 v_rel = s.v_m_s[i] - s.v_m_s[j] - ((ri - h) * s.w_rad_s[i] + (rj - h) * s.w_rad_s[j]).cross(n);
    const double m_eff = 1.0 / (s.inv_mass_kg[i] + s.inv_mass_kg[j]);
    Vec3 ft;
    L.force[k] = contact_force(law, n, overlap, v_rel, m_eff, dt, L.shear[k], ft);
    L.n_cross_ft[k] = n.cross(ft);
    L.half_overlap[k] = h;
  }
}

void wall_forces(const Model& model, State& s) {
  WallPairList& L = s.wall_pairs;
  const double dt = model.dt_s, t = s.t_s;
  const ContactLaw& law = model.grain_wall;
  const std::int64_t np = std::int64_t(L.size());
#pragma omp parallel for schedule(static)
  for (std::int64_t k = 0; k < np; ++k) {
    const Wall& w = model.walls[L.wall[k]];
    const Index p = L.p[k];
    Vec3 lo, hi, n;
    double overlap;
    wall_box_at(w, t, lo, hi);
    if (!w.active(t) || !sphere_box_contact(s.x_m[p], s.r_m[p], lo, hi, n, overlap)) {
      if (L.touching[k]) {
        L.touching[k] = 0;
        L.shear[k].setZero();
        L.force[k].setZero();
        L.torque[k].setZero();
      }
      continue;
    }
    L.touching[k] = 1;
    const double lever = s.r_m[p] - 0.5 * overlap;
    const Vec3 v_rel = s.v_m_s[p] - w.velocity_at(t) - lever * s.w_rad_s[p].cross(n);
    Vec3 ft;
    L.force[k] = contact_force(law, n, overlap, v_rel, s.mass_kg(p), dt, L.shear[k], ft);
    L.torque[k] = -lever * n.cross(ft);
  }
}

// Sums each grain's contacts in a fixed order, adds gravity, and kicks by h (half a step, or 0).
void gather_and_kick(State& s, const Vec3& gravity_m_s2, double h) {
  const PairList& L = s.pairs;
  const WallPairList& W = s.wall_pairs;
  const std::int64_t n = std::int64_t(s.size());
#pragma omp parallel for schedule(static)
  for (std::int64_t p = 0; p < n; ++p) {
    Vec3 f = gravity_m_s2 / s.inv_mass_kg[p];
    Vec3 tq = Vec3::Zero();
    const double r = s.r_m[p];
    for (std::int32_t e = L.incident_start[p]; e < L.incident_start[p + 1]; ++e) {
      const std::uint32_t k = L.incident[e] >> 1;
      if (!L.touching[k]) continue;
      if (L.incident[e] & 1u) f -= L.force[k];
      else f += L.force[k];
      tq -= (r - L.half_overlap[k]) * L.n_cross_ft[k];
    }
    for (std::int32_t k = W.start[p]; k < W.start[p + 1]; ++k) {
      if (!W.touching[k]) continue;
      f += W.force[k];
      tq += W.torque[k];
    }
    s.f_n[p] = f;
    s.torque_nm[p] = tq;
    s.v_m_s[p] += h * s.inv_mass_kg[p] * f;
    s.w_rad_s[p] += h * s.inv_inertia_kg_m2[p] * tq;
  }
}

void wall_loads(const Model& model, State& s) {
  WallLoads& out = s.loads;
  out.force_n.assign(model.walls.size(), Vec3::Zero());
  out.barrier_normal_n = out.barrier_dynamic_n = 0;
  const WallPairList& L = s.wall_pairs;
  const int barrier = model.barrier_wall();
  // The paper counts a grain as static below 0.1 m/s and leaves its load out of F.
  constexpr double static_speed2 = 0.1 * 0.1;
  for (std::size_t k = 0; k < L.size(); ++k) {
    if (!L.touching[k]) continue;
    out.force_n[L.wall[k]] -= L.force[k];
    if (L.wall[k] == barrier) {
      const double fx = -L.force[k].x();
      out.barrier_normal_n += fx;
      if (s.v_m_s[L.p[k]].squaredNorm() >= static_speed2) out.barrier_dynamic_n += fx;
    }
  }
}

template <class F>
void timed(double* acc, F&& f) {
  if (!acc) return f();
  const double t0 = omp_get_wtime();
  f();
  *acc += omp_get_wtime() - t0;
}

void compute_forces(const Model& model, State& s, StageTimes* T) {
  timed(T ? &T->pair_forces_s : nullptr, [&] { pair_forces(model, s); });
  timed(T ? &T->wall_forces_s : nullptr, [&] { wall_forces(model, s); });
}

}  // namespace

void initialize(const Model& model, State& s) {
  rebuild_neighbors(model, s);
  compute_forces(model, s, nullptr);
  gather_and_kick(s, model.gravity_m_s2, 0.0);  // sum the forces, no kick
  wall_loads(model, s);
}

void step(const Model& model, State& s, StageTimes* T) {
  const double dt = model.dt_s, h = 0.5 * dt;
  const std::int64_t n = std::int64_t(s.size());
  double moved2 = 0;  // largest squared displacement since the last neighbour build
  const bool built = s.x_at_build_m.size() == s.size();
  if (!built) moved2 = std::numeric_limits<double>::infinity();
  timed(T ? &T->integrate_s : nullptr, [&] {
#pragma omp parallel for schedule(static) reduction(max : moved2)
    for (std::int64_t p = 0; p < n; ++p) {
      s.v_m_s[p] += h * s.inv_mass_kg[p] * s.f_n[p];
      s.w_rad_s[p] += h * s.inv_inertia_kg_m2[p] * s.torque_nm[p];
      s.x_m[p] += dt * s.v_m_s[p];
      if (built) moved2 = std::max(moved2, (s.x_m[p] - s.x_at_build_m[p]).squaredNorm());
    }
  });
  ++s.step;
  s.t_s = model.time_at(s.step);
  timed(T ? &T->neighbors_s : nullptr, [&] {
    if (needs_rebuild(model, s, moved2)) rebuild_neighbors(model, s);
  });
  compute_forces(model, s, T);
  timed(T ? &T->gather_s : nullptr, [&] { gather_and_kick(s, model.gravity_m_s2, h); });
  timed(T ? &T->loads_s : nullptr, [&] { wall_loads(model, s); });
  if (s.step == model.settle_steps && model.release_velocity_m_s != 0) {
    for (auto& v : s.v_m_s) v.x() += model.release_velocity_m_s;
  }
  if (T) ++T->steps;
}

}  // namespace flume
