#include "sim/scene.hpp"

#include "sim/contact_law.hpp"

#include "sim/toml_reader.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <set>
#include <sstream>

namespace flume {
namespace {

// Grains per diameter are stored as int; refuse what would overflow it (far beyond any run).
constexpr double kMaxGrains = 1e9;

// What solids span, from aerogels to beyond osmium (22,590 kg/m3): a density outside it is a
// slip of the unit, and would make the step from the contact duration degenerate.
constexpr double kMinDensity_kg_m3 = 1.0, kMaxDensity_kg_m3 = 1e5;
// kn is bounded by the grains: no contact of the smallest grains is stiffer than a solid diamond
// column as wide and as long as one (Young's modulus times the diameter), and none so soft that
// the largest grain's own weight presses it more than a tenth of its diameter into the base.
constexpr double kStiffestModulus_pa = 1.2e12;  // diamond
constexpr double kMaxWeightOverlap = 0.1;       // of the diameter

void read_flume(Reader r, Scene& s) {
  s.flume.length_m = r.number("length_m");
  require_positive(r, "length_m", s.flume.length_m);
  s.flume.width_m = r.number("width_m");
  require_positive(r, "width_m", s.flume.width_m);
  s.flume.inclination_deg = r.number("inclination_deg");
  require_range(r, "inclination_deg", s.flume.inclination_deg, 0.0, 50.0);
  std::string sides = r.opt_string("sides").value_or("walls");
  if (sides == "walls") s.flume.sides = Sides::Walls;
  else if (sides == "periodic") s.flume.sides = Sides::Periodic;
  else r.fail("sides", "must be \"walls\" or \"periodic\" (got \"" + sides + "\")");
  s.flume.wall_height_m = r.number_or("wall_height_m", 0.5);
  require_positive(r, "wall_height_m", s.flume.wall_height_m);
  r.finish();
}

void read_material(Reader r, Scene& s) {
  auto& m = s.material;
  m.diameters_m = r.opt_numbers("diameters_m").value_or(std::vector<double>{});
  if (m.diameters_m.empty()) r.fail("diameters_m", "is required (one or more grain diameters)");
  for (std::size_t i = 0; i < m.diameters_m.size(); ++i)
    require_positive(r, "diameters_m[" + std::to_string(i) + "]", m.diameters_m[i]);
  m.density_kg_m3 = r.number("density_kg_m3");
  require_positive(r, "density_kg_m3", m.density_kg_m3);
  if (!(m.density_kg_m3 >= kMinDensity_kg_m3 && m.density_kg_m3 <= kMaxDensity_kg_m3))
    r.fail("density_kg_m3", "must lie in [" + brief_number(kMinDensity_kg_m3) + ", " +
                                brief_number(kMaxDensity_kg_m3) + "] kg/m3, the densities of solids (got " +
                                brief_number(m.density_kg_m3) + ")");
  const std::size_t n = m.diameters_m.size();
  auto counts = r.opt_numbers("counts");
  auto mass = r.opt_number("mass_kg");
  auto count = r.opt_integer("count");
  auto fractions = r.opt_numbers("mass_fractions");
  int given = int(counts.has_value()) + int(mass.has_value()) + int(count.has_value());
  if (given != 1) r.fail("mass_kg", "give exactly one of 'counts', 'mass_kg' or 'count'");
  if (counts) {
    if (counts->size() != n) r.fail("counts", "needs one entry per diameter");
    if (fractions) r.fail("mass_fractions", "cannot be combined with 'counts'");
    for (std::size_t i = 0; i < n; ++i) {
      double c = (*counts)[i];
      if (c < 0 || c != std::floor(c))
        r.fail("counts[" + std::to_string(i) + "]", "must be a non-negative integer");
      if (c > kMaxGrains) r.fail("counts[" + std::to_string(i) + "]", "is too large (at most 1e9 grains)");
      m.counts.push_back(int(c));
    }
  } else {
    std::vector<double> f = fractions.value_or(std::vector<double>(n, 1.0 / double(n)));
    if (f.size() != n) r.fail("mass_fractions", "needs one entry per diameter");
    double sum = 0;
    for (std::size_t i = 0; i < n; ++i) {
      if (!(f[i] >= 0)) r.fail("mass_fractions[" + std::to_string(i) + "]", "must be non-negative");
      sum += f[i];
    }
    if (std::abs(sum - 1.0) > 1e-6) r.fail("mass_fractions", "must sum to 1 (got " + std::to_string(sum) + ")");
    if (mass) {
      require_positive(r, "mass_kg", *mass);
      for (std::size_t i = 0; i < n; ++i) {
        double c = f[i] * *mass / grain_mass_kg(m.diameters_m[i], m.density_kg_m3);
        if (c > kMaxGrains) r.fail("mass_kg", "is too large (more than 1e9 grains)");
        m.counts.push_back(int(std::lround(c)));
      }
    } else {
      if (*count <= 0) r.fail("count", "must be positive");
      if (double(*count) > kMaxGrains) r.fail("count", "is too large (at most 1e9 grains)");
      // number fractions follow the mass fractions divided by the grain masses
      double norm = 0;
      for (std::size_t i = 0; i < n; ++i) norm += f[i] / grain_mass_kg(m.diameters_m[i], 1.0);
      int placed = 0;
      for (std::size_t i = 0; i < n; ++i) {
        // (capped by what is left, so the rounding never leaves a negative remainder)
        int c = (i + 1 == n) ? int(*count) - placed
                             : std::min(int(*count) - placed,
                                        int(std::lround(double(*count) * f[i] / grain_mass_kg(m.diameters_m[i], 1.0) / norm)));
        m.counts.push_back(c);
        placed += c;
      }
    }
  }
  long total = 0;
  for (int c : m.counts) total += c;
  if (total <= 0) r.fail(counts ? "counts" : "mass_kg", "the material has no grains");
  r.finish();
}

void read_contact(Reader r, Scene& s) {
  auto& c = s.contact;
  c.kn_n_per_m = r.number("kn_n_per_m");
  require_positive(r, "kn_n_per_m", c.kn_n_per_m);
  const auto& d = s.material.diameters_m;
  const double dmin = *std::min_element(d.begin(), d.end()), dmax = *std::max_element(d.begin(), d.end());
  const double stiffest_n_per_m = kStiffestModulus_pa * dmin;
  if (c.kn_n_per_m > stiffest_n_per_m)
    r.fail("kn_n_per_m", "is stiffer than a contact of the smallest grains (" + brief_number(dmin) +
                             " m) can be: a solid diamond column as wide and as long as one has " +
                             brief_number(stiffest_n_per_m) + " N/m (got " + brief_number(c.kn_n_per_m) + ")");
  const double softest_n_per_m =
      grain_mass_kg(dmax, s.material.density_kg_m3) * kGravity_m_s2 / (kMaxWeightOverlap * dmax);
  if (c.kn_n_per_m < softest_n_per_m)
    r.fail("kn_n_per_m", "is too soft: the largest grain's own weight would press it more than a tenth of its "
                         "diameter into the base; kn must be at least " +
                             brief_number(softest_n_per_m) + " N/m (got " + brief_number(c.kn_n_per_m) + ")");
  c.kt_over_kn = r.number_or("kt_over_kn", 2.0 / 7.0);
  require_range(r, "kt_over_kn", c.kt_over_kn, 0.0, 1.0);
  auto e = r.opt_number("restitution");
  auto gp = r.opt_number("gamma_n_particle_per_s");
  auto gw = r.opt_number("gamma_n_wall_per_s");
  if (e && (gp || gw)) r.fail("restitution", "give either 'restitution' or the two 'gamma_n_*_per_s', not both");
  if (e) {
    c.damping = DampingMode::Restitution;
    c.restitution = *e;
    const std::string range = "must lie in [" + std::to_string(min_clamped_restitution()) + ", 1]: ";
    const std::string got = " (got " + brief_number(*e) + ")";
    if (*e > 1) r.fail("restitution", range + "a passive dashpot cannot return more energy than came in" + got);
    if (!(*e >= min_clamped_restitution()))
      r.fail("restitution", range + "a never-attractive linear contact cannot rebound slower" + got);
  } else if (gp && gw) {
    c.damping = DampingMode::FixedGamma;
    c.gamma_n_particle_per_s = *gp;
    c.gamma_n_wall_per_s = *gw;
    if (*gp < 0) r.fail("gamma_n_particle_per_s", "must not be negative");
    if (*gw < 0) r.fail("gamma_n_wall_per_s", "must not be negative");
  } else {
    r.fail("restitution", "is required (or both 'gamma_n_particle_per_s' and 'gamma_n_wall_per_s')");
  }
  c.friction_particle = r.number("friction_particle");
  if (c.friction_particle < 0) r.fail("friction_particle", "must not be negative");
  c.friction_wall = r.number("friction_wall");
  if (c.friction_wall < 0) r.fail("friction_wall", "must not be negative");
  r.finish();
}

void read_baffle_row(Reader r, Scene& s) {
  BaffleRowSpec row;
  row.x_m = r.number("x_m");
  row.length_m = r.number("length_m");
  require_positive(r, "length_m", row.length_m);
  row.height_m = r.number("height_m");
  require_positive(r, "height_m", row.height_m);
  auto intervals = r.opt_intervals("baffles_y_m");
  auto slit = r.opt_number("slit_width_m");
  auto bw = r.opt_number("baffle_width_m");
  auto offset = r.opt_number("offset_m");
  const double W = s.flume.width_m;
  if (intervals && (slit || bw || offset))
    r.fail("baffles_y_m", "give either 'baffles_y_m' or 'slit_width_m' + 'baffle_width_m' (+ 'offset_m'), not both");
  if (intervals) {
    if (intervals->empty()) r.fail("baffles_y_m", "needs at least one baffle");
    row.baffles_y_m = *intervals;
  } else if (slit && bw) {
    require_positive(r, "slit_width_m", *slit);
    require_positive(r, "baffle_width_m", *bw);
    double y0 = offset.value_or(*slit);  // default: the row starts with a slit at the left wall
    if (y0 < 0) r.fail("offset_m", "must not be negative");
    for (double y = y0; y + *bw <= W + 1e-12; y += *bw + *slit) row.baffles_y_m.emplace_back(y, y + *bw);
    if (row.baffles_y_m.empty()) r.fail("baffle_width_m", "no baffle fits across the channel");
  } else if (slit || bw || offset) {  // the slit form, one of its two widths missing
    r.fail(slit ? "baffle_width_m" : "slit_width_m",
           "is required: the slit form needs both 'slit_width_m' and 'baffle_width_m'");
  } else {
    r.fail("baffles_y_m", "is required (or 'slit_width_m' and 'baffle_width_m')");
  }
  // Each baffle is checked, and named, in the order given; overlaps once sorted across the channel.
  for (std::size_t i = 0; i < row.baffles_y_m.size(); ++i) {
    auto [a, b] = row.baffles_y_m[i];
    std::string k = "baffles_y_m[" + std::to_string(i) + "]";
    if (!(b > a)) r.fail(k, "must have to > from");
    if (a < -1e-12 || b > W + 1e-12) r.fail(k, "lies outside the channel (0 .. " + std::to_string(W) + " m)");
  }
  std::vector<std::size_t> order(row.baffles_y_m.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(),
                   [&](std::size_t i, std::size_t j) { return row.baffles_y_m[i] < row.baffles_y_m[j]; });
  for (std::size_t k = 1; k < order.size(); ++k)
    if (row.baffles_y_m[order[k]].first < row.baffles_y_m[order[k - 1]].second)
      r.fail("baffles_y_m[" + std::to_string(order[k]) + "]",
             "overlaps baffles_y_m[" + std::to_string(order[k - 1]) + "]");
  std::sort(row.baffles_y_m.begin(), row.baffles_y_m.end());
  if (row.x_m < 0 || row.x_m + row.length_m > s.flume.length_m)
    r.fail("x_m", "the row lies outside the channel (0 .. " + std::to_string(s.flume.length_m) + " m)");
  r.finish();
  s.baffle_rows.push_back(std::move(row));
}

void check_slits(const Scene& s, const std::string& source) {
  double dmax = *std::max_element(s.material.diameters_m.begin(), s.material.diameters_m.end());
  const double W = s.flume.width_m;
  for (std::size_t ri = 0; ri < s.baffle_rows.size(); ++ri) {
    const auto& row = s.baffle_rows[ri];
    std::string key = "baffle_row[" + std::to_string(ri) + "].baffles_y_m";
    std::vector<double> gaps;
    for (std::size_t i = 1; i < row.baffles_y_m.size(); ++i)
      gaps.push_back(row.baffles_y_m[i].first - row.baffles_y_m[i - 1].second);
    double left = row.baffles_y_m.front().first, right = W - row.baffles_y_m.back().second;
    if (s.flume.sides == Sides::Periodic) gaps.push_back(left + right);  // the two edge gaps join
    else { gaps.push_back(left); gaps.push_back(right); }
    for (double g : gaps)
      if (g > 1e-9 && g < dmax - 1e-9)  // (a slit exactly one grain wide, up to rounding, is allowed)
        throw SceneError(source, key, "a slit of " + std::to_string(g * 1e3) + " mm is narrower than the largest grain (" +
                                          std::to_string(dmax * 1e3) + " mm)");
    if (ri > 0) {
      const auto& prev = s.baffle_rows[ri - 1];
      if (row.x_m < prev.x_m + prev.length_m)
        throw SceneError(source, "baffle_row[" + std::to_string(ri) + "].x_m",
                         "overlaps the previous row, or lies upstream of it (list rows downstream, apart)");
    }
  }
  if (s.barrier && !s.baffle_rows.empty()) {
    const auto& last = s.baffle_rows.back();
    if (last.x_m + last.length_m > s.barrier->x_m)
      throw SceneError(source, "barrier.x_m", "the barrier stands upstream of the last baffle row");
  }
}

}  // namespace

std::string brief_number(double v) {
  std::ostringstream os;
  os << v;
  return os.str();
}

double transverse_blockage(const BaffleRowSpec& row, double width_m) {
  double blocked = 0;
  for (auto [a, b] : row.baffles_y_m) blocked += b - a;
  return blocked / width_m;
}

Scene parse_scene(const std::string& text, const std::string& source) {
  Scene s;
  s.source = source;
  s.text = text;
  if (text.find_first_not_of(" \t\r\n") == std::string::npos) throw SceneError(source, "", "the file is empty");
  const toml::table root = parse_toml(text, source);
  Reader top(root, "", source);
  // The instrument tables are the lab export's own; sensors/declarations.cpp reads them.
  for (const char* key : kInstrumentTables) top.accept(key);
  auto table = [&](const std::string& key, bool required) -> const toml::table* {
    const toml::table* t = top.opt_table(key);
    if (!t && required) top.fail(key, "the table [" + key + "] is required");
    return t;
  };
  read_flume(Reader(*table("flume", true), "flume", source), s);
  read_material(Reader(*table("material", true), "material", source), s);
  read_contact(Reader(*table("contact", true), "contact", source), s);
  const double dmax = *std::max_element(s.material.diameters_m.begin(), s.material.diameters_m.end());

  if (const toml::table* t = table("container", false)) {
    Reader r(*t, "container", source);
    s.container = ContainerSpec{r.number("back_wall_x_m")};
    if (!(s.container->back_wall_x_m < 0)) r.fail("back_wall_x_m", "must be negative (upstream of the gate at x = 0)");
    r.finish();
  }
  if (const toml::table* t = table("gate", false)) {
    Reader r(*t, "gate", source);
    GateSpec g;
    g.height_m = r.number("height_m");
    require_positive(r, "height_m", g.height_m);
    g.lift_speed_m_s = r.number("lift_speed_m_s");
    require_positive(r, "lift_speed_m_s", g.lift_speed_m_s);
    g.lift_duration_s = r.number_or("lift_duration_s", g.height_m / g.lift_speed_m_s);
    require_positive(r, "lift_duration_s", g.lift_duration_s);
    r.finish();
    if (!s.container) top.fail("gate", "a gate needs a [container]");
    s.gate = g;
  }
  if (const toml::array* rows = top.opt_table_array("baffle_row")) {
    for (std::size_t i = 0; i < rows->size(); ++i)
      read_baffle_row(Reader(*rows->get(i)->as_table(), "baffle_row[" + std::to_string(i) + "]", source), s);
  }
  if (const toml::table* t = table("barrier", false)) {
    Reader r(*t, "barrier", source);
    BarrierSpec b{r.number("x_m"), r.number("height_m")};
    require_positive(r, "height_m", b.height_m);
    if (!(b.x_m > 0 && b.x_m <= s.flume.length_m))
      r.fail("x_m", "must lie in the channel (0 .. " + std::to_string(s.flume.length_m) + " m]");
    r.finish();
    s.barrier = b;
  }
  check_slits(s, source);

  if (const toml::table* t = table("time", false)) {
    Reader r(*t, "time", source);
    s.time.dt_s = r.opt_number("dt_s");
    if (s.time.dt_s) require_positive(r, "dt_s", *s.time.dt_s);
    s.time.steps_per_contact = r.number_or("steps_per_contact", 20.0);
    if (s.time.dt_s && r.has("steps_per_contact")) r.fail("dt_s", "give either 'dt_s' or 'steps_per_contact', not both");
    require_range(r, "steps_per_contact", s.time.steps_per_contact, 2.0, kMaxStepsPerContact);
    r.finish();
  }
  {
    Reader r(*table("initial", true), "initial", source);
    if (!r.has("kind")) r.fail("kind", "is required (\"container\" or \"block\")");
    std::string kind = r.opt_string("kind").value_or("");
    auto& in = s.initial;
    in.settle_s = r.number("settle_s");
    if (in.settle_s < 0) r.fail("settle_s", "must not be negative");
    if (kind == "container") {
      in.kind = InitialKind::Container;
      if (!s.container || !s.gate) r.fail("kind", "\"container\" needs the [container] and [gate] tables");
      in.fill_height_m = r.number_or("fill_height_m", s.gate->height_m - 0.5 * dmax);
      require_positive(r, "fill_height_m", in.fill_height_m);
      if (in.fill_height_m > s.gate->height_m) r.fail("fill_height_m", "lies above the gate");
      if (in.fill_height_m > s.flume.wall_height_m) r.fail("fill_height_m", "lies above the side walls (flume.wall_height_m)");
    } else if (kind == "block") {
      in.kind = InitialKind::Block;
      in.block_x_min_m = r.number("x_min_m");
      in.block_x_max_m = r.number("x_max_m");
      if (!(in.block_x_max_m > in.block_x_min_m)) r.fail("x_max_m", "must exceed x_min_m");
      if (in.block_x_min_m < 0 || in.block_x_max_m > s.flume.length_m) r.fail("x_min_m", "the block lies outside the channel");
      if (!s.baffle_rows.empty() && in.block_x_max_m > s.baffle_rows.front().x_m)
        r.fail("x_max_m", "the block reaches into the first baffle row");
      if (s.barrier && in.block_x_max_m > s.barrier->x_m) r.fail("x_max_m", "the block reaches into the barrier");
      in.fill_height_m = r.number("height_m");
      require_positive(r, "height_m", in.fill_height_m);
      if (in.fill_height_m > s.flume.wall_height_m) r.fail("height_m", "lies above the side walls (flume.wall_height_m)");
      in.block_velocity_m_s = r.number_or("velocity_m_s", 0.0);
      if (in.block_velocity_m_s < 0) r.fail("velocity_m_s", "must not be negative (it points down the channel)");
    } else {
      r.fail("kind", "must be \"container\" or \"block\" (got \"" + kind + "\")");
    }
    r.finish();
  }
  {
    Reader r(*table("run", true), "run", source);
    s.run.duration_s = r.number("duration_s");
    require_positive(r, "duration_s", s.run.duration_s);
    auto seed = r.opt_integer("seed");
    if (seed && *seed < 0) r.fail("seed", "must not be negative");
    s.run.seed = std::uint64_t(seed.value_or(1));
    s.run.snapshot_hz = r.number_or("snapshot_hz", 20.0);
    if (s.run.snapshot_hz < 0) r.fail("snapshot_hz", "must not be negative");
    s.run.energy_hz = r.number_or("energy_hz", 200.0);
    if (s.run.energy_hz < 0) r.fail("energy_hz", "must not be negative");
    s.run.checkpoint_every_s = r.number_or("checkpoint_every_s", 0.05);
    require_positive(r, "checkpoint_every_s", s.run.checkpoint_every_s);
    s.run.outlet_x_m = r.opt_number("outlet_x_m");
    if (s.run.outlet_x_m && *s.run.outlet_x_m <= 0) r.fail("outlet_x_m", "must be positive");
    if (s.run.outlet_x_m && s.initial.kind == InitialKind::Block && *s.run.outlet_x_m <= s.initial.block_x_max_m)
      r.fail("outlet_x_m", "lies inside the block (initial.x_max_m): its grains would leave at once");
    r.finish();
  }
  top.finish();
  return s;
}

Scene load_scene(const std::string& path) {
  std::error_code ec;  // a directory opens as a stream but reads as nothing ("empty")
  if (std::filesystem::is_directory(path, ec)) throw SceneError(path, "", "is a directory, not a scene file");
  std::ifstream in(path, std::ios::binary);
  if (!in) throw SceneError(path, "", "cannot open the file (missing or unreadable)");
  std::stringstream ss;
  ss << in.rdbuf();
  return parse_scene(ss.str(), path);
}

}  // namespace flume
