#include "sim/model.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

namespace flume {

const char* role_name(WallRole r) {
  switch (r) {
    case WallRole::Base: return "base";
    case WallRole::SideWall: return "side_wall";
    case WallRole::BackWall: return "back_wall";
    case WallRole::Gate: return "gate";
    case WallRole::Baffle: return "baffle";
    case WallRole::Barrier: return "barrier";
    case WallRole::Retainer: return "retainer";
  }
  return "?";
}

std::size_t Model::grain_count() const {
  std::size_t n = 0;
  for (const auto& g : grains) n += std::size_t(g.count);
  return n;
}

int Model::barrier_wall() const {
  for (std::size_t w = 0; w < walls.size(); ++w)
    if (walls[w].role == WallRole::Barrier) return int(w);
  return -1;
}

ContactLaw make_law(const ContactSpec& c, bool wall) {
  ContactLaw law;
  law.kn_n_per_m = c.kn_n_per_m;
  law.kt_n_per_m = c.kt_over_kn * c.kn_n_per_m;
  law.friction = wall ? c.friction_wall : c.friction_particle;
  if (c.damping == DampingMode::FixedGamma) {
    law.fixed_gamma = true;
    law.gamma_n_per_s = wall ? c.gamma_n_wall_per_s : c.gamma_n_particle_per_s;
  } else {
    law.two_zeta = 2.0 * zeta_for_restitution(c.restitution);
  }
  return law;
}

namespace {

Wall box(std::string name, WallRole role, Vec3 lo, Vec3 hi) {
  Wall w;
  w.name = std::move(name);
  w.role = role;
  w.lo = lo;
  w.hi = hi;
  return w;
}

// Time scales of one pair kind with effective mass m_eff.
struct PairTimes {
  double duration_s, stability_s;
};
// `key` names the scene key that sets this pair kind's damping.
PairTimes pair_times(const ContactLaw& law, double m_eff, const std::string& source, const std::string& key) {
  const double w0 = std::sqrt(law.kn_n_per_m / m_eff);
  // The scene bounds the density and kn; what is left to overflow or underflow is a grain mass
  // (an extreme diameter), which the contact law's functions must not be given.
  if (!(std::isfinite(w0) && w0 > 0))
    throw SceneError(source, "material.diameters_m",
                     "a contact mass of " + brief_number(m_eff) + " kg (from rho pi d^3 / 6) puts sqrt(kn / m) "
                     "beyond double precision; check the diameters");
  const double zeta = law.gamma_per_s(m_eff) / (2.0 * w0);
  if (zeta >= 1.0)
    throw SceneError(source, key, "the normal damping is overcritical (zeta = " + std::to_string(zeta) +
                                            "): grains would stick, not bounce");
  // Velocity Verlet on a damped oscillator is stable for dt < 2/w0 * (sqrt(1+zeta^2) - zeta).
  // The tangential spring acting on rotation has w^2 = 3.5 kt/m_eff for solid spheres.
  const double wt = std::sqrt(3.5 * law.kt_n_per_m / m_eff);
  const double w = std::max(w0, wt);
  return {clamped_contact_duration_s(law.kn_n_per_m, m_eff, zeta),
          2.0 / w * (std::sqrt(1.0 + zeta * zeta) - zeta)};
}

}  // namespace

Model compile_model(const Scene& s) {
  Model m;
  m.source = s.source;
  m.scene_text = s.text;
  const double W = s.flume.width_m;
  m.width_m = W;
  m.length_m = s.flume.length_m;
  const double theta = s.flume.inclination_deg * std::numbers::pi / 180.0;
  m.gravity_m_s2 = Vec3(kGravity_m_s2 * std::sin(theta), 0.0, -kGravity_m_s2 * std::cos(theta));
  m.density_kg_m3 = s.material.density_kg_m3;
  for (std::size_t i = 0; i < s.material.diameters_m.size(); ++i)
    if (s.material.counts[i] > 0) m.grains.push_back({s.material.diameters_m[i], s.material.counts[i]});
  double dmin = 1e300, dmax = 0;
  for (const auto& g : m.grains) dmin = std::min(dmin, g.diameter_m), dmax = std::max(dmax, g.diameter_m);
  m.r_min_m = 0.5 * dmin;
  m.r_max_m = 0.5 * dmax;
  // A wider skin means fewer rebuilds in a flow and more listed pairs to search and choose from;
  // the pass tests the near pairs whatever the skin. 0.2 made the EX scene's lists half as
  // costly as 0.1, and 0.3 or 0.5 gained no more (BENCHMARKS.md, session 23).
  m.skin_m = 0.2 * dmax;

  // Contact laws and the time step.
  m.grain_grain = make_law(s.contact, false);
  m.grain_wall = make_law(s.contact, true);
  const bool fixed = s.contact.damping == DampingMode::FixedGamma;
  const std::string gg_key = fixed ? "contact.gamma_n_particle_per_s" : "contact.restitution";
  const std::string gw_key = fixed ? "contact.gamma_n_wall_per_s" : "contact.restitution";
  const double m_min = grain_mass_kg(dmin, m.density_kg_m3);
  PairTimes gg = pair_times(m.grain_grain, 0.5 * m_min, s.source, gg_key);
  PairTimes gw = pair_times(m.grain_wall, m_min, s.source, gw_key);
  // With fixed gamma the damping ratio varies with size; check the heaviest grains too.
  const double m_max = grain_mass_kg(dmax, m.density_kg_m3);
  pair_times(m.grain_grain, 0.5 * m_max, s.source, gg_key);
  pair_times(m.grain_wall, m_max, s.source, gw_key);
  m.contact_duration_min_s = std::min(gg.duration_s, gw.duration_s);
  m.dt_stability_limit_s = std::min(gg.stability_s, gw.stability_s);
  if (s.time.dt_s) {
    if (*s.time.dt_s > m.dt_stability_limit_s)
      throw SceneError(s.source, "time.dt_s",
                       "the step " + std::to_string(*s.time.dt_s) + " s is above the explicit stability limit " +
                           std::to_string(m.dt_stability_limit_s) + " s for kn and the lightest grains");
    // A finer step than steps_per_contact allows adds nothing but steps (1e-300 s: 1e296 of them).
    if (*s.time.dt_s < m.contact_duration_min_s / kMaxStepsPerContact)
      throw SceneError(s.source, "time.dt_s",
                       "the step " + brief_number(*s.time.dt_s) + " s is more than " +
                           brief_number(kMaxStepsPerContact) + " times shorter than the shortest contact (" +
                           brief_number(m.contact_duration_min_s) + " s)");
    m.dt_s = *s.time.dt_s;
  } else {
    m.dt_s = m.contact_duration_min_s / s.time.steps_per_contact;
    // Few steps per contact with a stiff tangential spring or strong damping can still exceed it.
    if (m.dt_s > m.dt_stability_limit_s)
      throw SceneError(s.source, "time.steps_per_contact",
                       "the derived step " + std::to_string(m.dt_s) + " s is above the explicit stability limit " +
                           std::to_string(m.dt_stability_limit_s) + " s; use more steps per contact");
  }
  // Whole numbers of steps: a span shorter than one step would round to none (a release that
  // never runs, reported complete), and the count is checked as a double before it is rounded.
  const double settle_steps = s.initial.settle_s / m.dt_s, run_steps = s.run.duration_s / m.dt_s;
  const std::string per_step = " (one step is " + brief_number(m.dt_s) + " s)";
  if (s.initial.settle_s > 0 && settle_steps < 1)
    throw SceneError(s.source, "initial.settle_s",
                     "is shorter than one time step" + per_step + "; give 0 for no settling");
  if (run_steps < 1) throw SceneError(s.source, "run.duration_s", "is shorter than one time step" + per_step);
  if (settle_steps + run_steps > kMaxSteps)
    throw SceneError(s.source, settle_steps > run_steps ? "initial.settle_s" : "run.duration_s",
                     "the run would take " + brief_number(settle_steps + run_steps) + " steps" + per_step +
                         ", more than the " + brief_number(kMaxSteps) + " a run may take (settling included)");
  m.settle_steps = std::llround(settle_steps);
  m.run_steps = std::llround(run_steps);

  // Geometry: everything is a box, kWallThickness_m deep behind its face.
  const double pad = kWallThickness_m;
  const double x0 = s.container ? s.container->back_wall_x_m : std::min(0.0, s.initial.block_x_min_m);
  const double xend = s.flume.length_m;
  const double top = s.flume.wall_height_m;
  m.walls.push_back(box("base", WallRole::Base, {x0 - pad, -pad, -pad}, {xend, W + pad, 0.0}));
  if (s.flume.sides == Sides::Walls) {
    m.walls.push_back(box("left_wall", WallRole::SideWall, {x0 - pad, -pad, -pad}, {xend, 0.0, top}));
    m.walls.push_back(box("right_wall", WallRole::SideWall, {x0 - pad, W, -pad}, {xend, W + pad, top}));
  } else {
    m.periodic.y = true;
    m.periodic.y_lo_m = 0.0;
    m.periodic.y_len_m = W;
    // The neighbour grid needs at least 3 cells across a periodic axis (sim/neighbors.cpp).
    const double cutoff = 2.0 * m.r_max_m + m.skin_m;
    if (W < 3.0 * cutoff)
      throw SceneError(s.source, "flume.width_m",
                       "a periodic channel must be at least 3 neighbour cells (3 x " + std::to_string(cutoff) +
                           " m) wide for the largest grains");
  }
  if (s.container)
    m.walls.push_back(box("back_wall", WallRole::BackWall, {x0 - pad, -pad, -pad}, {x0, W + pad, top}));
  if (s.gate) {
    // A plate at x = 0 (zero thickness), lifted straight up from the release.
    Wall g = box("gate", WallRole::Gate, {0.0, -pad, 0.0}, {0.0, W + pad, s.gate->height_m});
    g.velocity_m_s = Vec3(0, 0, s.gate->lift_speed_m_s);
    g.move_start_s = 0.0;
    g.move_end_s = s.gate->lift_duration_s;
    m.walls.push_back(g);
  }
  const double margin = m.r_max_m + m.skin_m;
  for (std::size_t r = 0; r < s.baffle_rows.size(); ++r) {
    const auto& row = s.baffle_rows[r];
    m.transverse_blockage.push_back(transverse_blockage(row, W));
    for (std::size_t b = 0; b < row.baffles_y_m.size(); ++b) {
      auto [ya, yb] = row.baffles_y_m[b];
      std::string name = "baffle_row" + std::to_string(r) + "_" + std::to_string(b);
      Wall w = box(name, WallRole::Baffle, {row.x_m, ya, -0.01}, {row.x_m + row.length_m, yb, row.height_m});
      m.walls.push_back(w);
      if (m.periodic.y) {  // images across the periodic side boundary
        if (ya < margin) {
          Wall img = w;
          img.name += "_image";
          img.lo.y() += W, img.hi.y() += W;
          m.walls.push_back(img);
        }
        if (yb > W - margin) {
          Wall img = w;
          img.name += "_image";
          img.lo.y() -= W, img.hi.y() -= W;
          m.walls.push_back(img);
        }
      }
    }
  }
  if (s.barrier)
    m.walls.push_back(box("barrier", WallRole::Barrier, {s.barrier->x_m, -pad, -0.01},
                          {s.barrier->x_m + pad, W + pad, s.barrier->height_m}));
  m.outlet_x_m = s.run.outlet_x_m.value_or(xend);

  // The initial fill and the release.
  m.initial = s.initial.kind;
  const double ymargin = m.periodic.y ? 0.0 : m.r_max_m;
  if (s.initial.kind == InitialKind::Container) {
    m.fill_lo_m = Vec3(x0 + m.r_max_m, ymargin, m.r_max_m);
    m.fill_hi_m = Vec3(-m.r_max_m, W - ymargin, s.initial.fill_height_m);
  } else {
    const double a = s.initial.block_x_min_m, b = s.initial.block_x_max_m;
    Wall back = box("block_back", WallRole::Retainer, {a - pad, -pad, -pad}, {a, W + pad, top});
    Wall front = box("block_front", WallRole::Retainer, {b, -pad, -pad}, {b + pad, W + pad, top});
    back.active_until_s = front.active_until_s = 0.0;
    m.walls.push_back(back);
    m.walls.push_back(front);
    m.fill_lo_m = Vec3(a + m.r_max_m, ymargin, m.r_max_m);
    m.fill_hi_m = Vec3(b - m.r_max_m, W - ymargin, s.initial.fill_height_m);
    m.release_velocity_m_s = s.initial.block_velocity_m_s;
  }
  const Vec3 extent = m.fill_hi_m - m.fill_lo_m;
  const bool block = s.initial.kind == InitialKind::Block;
  const char* extent_key[3] = {block ? "initial.x_max_m" : "container.back_wall_x_m", "flume.width_m",
                               block ? "initial.height_m" : "initial.fill_height_m"};
  for (int a = 0; a < 3; ++a)
    if (!(extent[a] > 0))
      throw SceneError(s.source, extent_key[a], "the fill region is empty (smaller than one grain)");
  double solid = 0;
  for (const auto& g : m.grains) solid += g.count * std::numbers::pi / 6.0 * std::pow(g.diameter_m, 3);
  const double fraction = solid / extent.prod();
  // Random sequential placement jams near a solid fraction of 0.38; refuse well before.
  if (fraction > 0.35)
    throw SceneError(s.source, "material",
                     "the grains do not fit: they would fill " + std::to_string(int(fraction * 100)) +
                         "% of the fill region, more than a random loose placement reaches (35%)");
  m.seed = s.run.seed;
  m.snapshot_hz = s.run.snapshot_hz;
  m.energy_hz = s.run.energy_hz;
  m.checkpoint_every_s = s.run.checkpoint_every_s;
  return m;
}

}  // namespace flume
