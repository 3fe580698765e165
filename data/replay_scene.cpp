#include "data/replay_scene.hpp"

#include <sstream>

#include "sim/toml_reader.hpp"

namespace flume {
namespace {

toml::array numbers(const std::vector<double>& v) {
  toml::array a;
  for (double x : v) a.push_back(x);
  return a;
}

// The grains: the parameter file's [grains] when given, else three sizes spanning the test's
// diameter range at equal mass fractions, to the released mass.
toml::table material(const LabMaterial& lab, const toml::table* grains, const std::string& params_source) {
  toml::table m;
  if (grains) {
    Reader g(*grains, "grains", params_source);
    auto d = g.opt_numbers("diameters_m");
    auto counts = g.opt_numbers("counts");
    if (!d) g.fail("diameters_m", "is required");
    if (!counts) g.fail("counts", "is required (one per diameter)");
    m.insert("diameters_m", numbers(*d));
    toml::array c;
    for (double n : *counts) c.push_back(std::int64_t(std::llround(n)));
    m.insert("counts", c);
    m.insert("density_kg_m3", g.number("density_kg_m3"));
    g.accept("count"), g.accept("mass_kg");  // totals, implied by the counts
    g.finish();
    return m;
  }
  const double d_min = lab.grain_diameter_min_m, d_max = lab.grain_diameter_max_m;
  m.insert("diameters_m", numbers({d_min, 0.5 * (d_min + d_max), d_max}));
  m.insert("mass_fractions", numbers({1.0 / 3, 1.0 / 3, 1.0 / 3}));
  m.insert("mass_kg", lab.released_mass_kg);
  m.insert("density_kg_m3", lab.grain_density_kg_m3);
  return m;
}

toml::table contact(const toml::table* c, const std::string& source, const ReplayDefaults& d) {
  toml::table out;
  if (!c) {
    out.insert("kn_n_per_m", d.kn_n_per_m);
    out.insert("kt_over_kn", d.kt_over_kn);
    out.insert("restitution", d.restitution);
    out.insert("friction_particle", d.friction);
    out.insert("friction_wall", d.friction);
    return out;
  }
  Reader r(*c, "contact", source);
  r.accept("model"), r.accept("damping");  // free text describing the law
  out.insert("kn_n_per_m", r.number("kn_n_per_m"));
  out.insert("kt_over_kn", r.number_or("kt_over_kn", d.kt_over_kn));
  // With LIGGGHTS' fixed gammas given, they are the law the reference ran; its restitution is
  // then only their consequence for one grain size.
  auto gp = r.opt_number("gamma_n_particle_per_s"), gw = r.opt_number("gamma_n_wall_per_s");
  auto e = r.opt_number("restitution");
  if (gp || gw) {
    if (!gp || !gw) r.fail(gp ? "gamma_n_wall_per_s" : "gamma_n_particle_per_s", "give both gammas or neither");
    out.insert("gamma_n_particle_per_s", *gp);
    out.insert("gamma_n_wall_per_s", *gw);
  } else {
    out.insert("restitution", e.value_or(d.restitution));
  }
  out.insert("friction_particle", r.number_or("friction_particle", d.friction));
  out.insert("friction_wall", r.number_or("friction_wall", d.friction));
  if (r.number_or("rolling_friction", 0.0) != 0.0)
    r.fail("rolling_friction", "this engine has no rolling friction; only 0 can be replayed");
  r.finish();
  return out;
}

}  // namespace

std::string replay_scene_text(const LabTest& test, const std::string& params_toml, const std::string& params_source,
                              std::uint64_t seed, double duration_s, const ReplayDefaults& defaults) {
  const toml::table params = params_toml.empty() ? toml::table{} : parse_toml(params_toml, params_source);
  Reader par(params, "", params_source);
  // The test's geometry, as load_lab_test read and checked it.
  toml::table scene;
  toml::table flume{{"length_m", test.flume.length_m},
                    {"width_m", test.flume.width_m},
                    {"inclination_deg", test.flume.inclination_deg},
                    {"sides", "walls"}};
  toml::table gate{{"height_m", test.gate.height_m}, {"lift_speed_m_s", test.gate.lift_speed_m_s}};
  toml::table container{{"back_wall_x_m", test.container.back_wall_x_m}};
  double tallest = test.gate.height_m;
  if (!test.baffle_rows.empty()) {
    toml::array out;
    for (const BaffleRowSpec& row : test.baffle_rows) {
      toml::array ys;
      for (auto [a, b] : row.baffles_y_m) ys.push_back(toml::array{a, b});
      out.push_back(toml::table{
          {"x_m", row.x_m}, {"length_m", row.length_m}, {"height_m", row.height_m}, {"baffles_y_m", ys}});
    }
    scene.insert("baffle_row", out);
  }
  if (test.barrier) {
    tallest = std::max(tallest, test.barrier->height_m);
    scene.insert("barrier", toml::table{{"x_m", test.barrier->x_m}, {"height_m", test.barrier->height_m}});
  }
  flume.insert("wall_height_m", 1.5 * tallest);  // side walls are not declared; tall enough not to matter

  // The procedure: how long the gate lifts, the settling, the run.
  toml::table initial{{"kind", "container"}, {"settle_s", defaults.settle_s}};
  double run_s = duration_s;
  if (const toml::table* p = par.opt_table("procedure")) {
    Reader r(*p, "procedure", params_source);
    r.accept("fill"), r.accept("outlet");  // free text
    if (auto s = r.opt_number("settle_s")) initial.insert_or_assign("settle_s", *s);
    auto gate_s = r.opt_number("gate_lift_s"), after_s = r.opt_number("run_after_gate_s");
    if (gate_s) gate.insert("lift_duration_s", *gate_s);
    if (gate_s && after_s) run_s = std::max(run_s, *gate_s + *after_s);
    r.finish();
  }
  toml::table time;
  if (const toml::table* t = par.opt_table("time")) {
    Reader r(*t, "time", params_source);
    time.insert("dt_s", r.number("dt_s"));
    r.finish();
  }
  par.accept("reference");  // who made it and how: free text
  toml::table mat = material(test.material, par.opt_table("grains"), params_source);
  par.accept("grains");
  toml::table con = contact(par.opt_table("contact"), params_source, defaults);
  par.accept("contact"), par.accept("procedure"), par.accept("time");
  par.finish();

  scene.insert("flume", flume);
  scene.insert("container", container);
  scene.insert("gate", gate);
  scene.insert("material", mat);
  scene.insert("contact", con);
  if (!time.empty()) scene.insert("time", time);
  scene.insert("initial", initial);
  scene.insert("run", toml::table{{"duration_s", run_s},
                                  {"seed", std::int64_t(seed)},
                                  {"snapshot_hz", defaults.snapshot_hz},
                                  {"energy_hz", 50.0}});
  std::ostringstream os;
  os << "# The replay of " << test.path << " with " << (params_source.empty() ? "the default parameters" : params_source)
     << " (flume replay; data/REPLAY.md)\n"
     << scene << "\n";
  return os.str();
}

}  // namespace flume
