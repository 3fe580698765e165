#include "data/checkpoint.hpp"

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <utility>

#include "sim/neighbors.hpp"

namespace flume {
namespace {

// 2: the one-pass engine's state (half-step velocities, drifted positions), session 4.
// 3: both half steps kept instead of the velocities at t, and a bound on the distance from the
// lists' build instead of the distance, session 11.
constexpr std::int64_t kFormat = 3;

template <class T>
std::vector<std::int64_t> widen(const std::vector<T>& v) {
  return std::vector<std::int64_t>(v.begin(), v.end());
}
template <class T>
std::vector<T> narrow(const std::vector<std::int64_t>& v) {
  return std::vector<T>(v.begin(), v.end());
}

// A damaged checkpoint must not be indexed out of bounds: its arrays must agree. The indices are
// checked as stored (64 bits), before they are narrowed.
struct StoredPairs {
  std::vector<std::int64_t> i, j, image_x, image_y, p, wall;
};

void check_consistent(const std::string& path, const Model& model, const State& s, const StoredPairs& q,
                      std::size_t pair_springs, std::size_t wall_springs) {
  const std::int64_t n = std::int64_t(s.x_m.size());
  auto fail = [&](const std::string& what) { throw h5::H5Error(path + ": damaged checkpoint: " + what); };
  for (std::size_t len : {s.v_half_prev_m_s.size(), s.w_half_prev_rad_s.size(), s.v_half_m_s.size(),
                          s.w_half_rad_s.size(), s.x_next_m.size(), s.r_m.size(), s.inv_mass_kg.size(), s.inv_inertia_kg_m2.size(),
                          s.id.size(), s.x_at_build_m.size()})
    if (std::int64_t(len) != n) fail("the grain arrays differ in length");
  for (GrainId id : s.id)
    if (std::int64_t(id) >= n + s.removed) fail("a grain id beyond the grains there were");
  const std::size_t np = q.i.size();
  if (q.j.size() != np || q.image_x.size() != np || q.image_y.size() != np || pair_springs != np)
    fail("the pair arrays differ in length");
  for (std::size_t k = 0; k < np; ++k)
    if (q.i[k] < 0 || q.i[k] >= q.j[k] || q.j[k] >= n || std::abs(q.image_x[k]) > 1 || std::abs(q.image_y[k]) > 1)
      fail("pair " + std::to_string(k) + " names no pair of grains");
  const std::size_t nw = q.p.size();
  if (q.wall.size() != nw || wall_springs != nw) fail("the wall pair arrays differ in length");
  for (std::size_t k = 0; k < nw; ++k)
    if (q.p[k] < 0 || q.p[k] >= n || q.wall[k] < 0 || q.wall[k] >= std::int64_t(model.walls.size()) ||
        (k > 0 && q.p[k] < q.p[k - 1]))
      fail("wall pair " + std::to_string(k) + " names no grain and wall in order");
}

void write_series(const h5::Group& g, const RunSeries& s) {
  g.write("barrier_t_s", s.barrier_t_s);
  g.write("barrier_normal_n", s.barrier_normal_n);
  g.write("barrier_dynamic_n", s.barrier_dynamic_n);
  g.write("energy_t_s", s.energy_t_s);
  g.write("translational_j", s.translational_j);
  g.write("rotational_j", s.rotational_j);
  g.write("potential_j", s.potential_j);
  g.write("elastic_j", s.elastic_j);
  g.write("grains", s.grains);
  g.write("truth_t_s", s.truth.t_s);
  std::string names;
  for (const auto& name : s.truth.names) names += name + "\n";
  g.write_text("truth_names", names);
  std::vector<double> flat;
  for (const auto& v : s.truth.values) flat.insert(flat.end(), v.begin(), v.end());
  g.write("truth_values", flat);
  for (const CameraSeries& c : s.cameras) {
    h5::Group cg = g.group("camera_" + c.id);
    cg.write("t_s", c.t_s);
    cg.write("velocity_px_s", c.velocity_px_s);
    cg.write("coverage", c.coverage);
  }
}

// A series read back must be as long as its clock says: a resumed run appends to it, and the run
// file's writer and the instruments' emulation index it by its clock's samples.
void check_length(const std::string& path, const h5::Group& g, const std::string& name, std::size_t got,
                  std::size_t want, const std::string& why) {
  if (got != want)
    throw h5::H5Error(path + ": damaged checkpoint: " + g.path() + "/" + name + " holds " + std::to_string(got) +
                      " values, not " + std::to_string(want) + " (" + why + ")");
}

void read_series(const std::string& path, const h5::Group& g, RunSeries& s) {
  s.barrier_t_s = g.read_doubles("barrier_t_s");
  s.barrier_normal_n = g.read_doubles("barrier_normal_n");
  s.barrier_dynamic_n = g.read_doubles("barrier_dynamic_n");
  s.energy_t_s = g.read_doubles("energy_t_s");
  s.translational_j = g.read_doubles("translational_j");
  s.rotational_j = g.read_doubles("rotational_j");
  s.potential_j = g.read_doubles("potential_j");
  s.elastic_j = g.read_doubles("elastic_j");
  s.grains = g.read_doubles("grains");
  const std::string per_barrier_time = "one per time in " + g.path() + "/barrier_t_s";
  check_length(path, g, "barrier_normal_n", s.barrier_normal_n.size(), s.barrier_t_s.size(), per_barrier_time);
  check_length(path, g, "barrier_dynamic_n", s.barrier_dynamic_n.size(), s.barrier_t_s.size(), per_barrier_time);
  const std::pair<const char*, const std::vector<double>*> energies[] = {
      {"translational_j", &s.translational_j}, {"rotational_j", &s.rotational_j}, {"potential_j", &s.potential_j},
      {"elastic_j", &s.elastic_j}, {"grains", &s.grains}};
  for (const auto& [name, series] : energies)
    check_length(path, g, name, series->size(), s.energy_t_s.size(), "one per time in " + g.path() + "/energy_t_s");
  // The run's own instruments (s.truth.names, set by the caller) must be the checkpoint's.
  std::string names;
  for (const auto& name : s.truth.names) names += name + "\n";
  if (g.read_text("truth_names") != names)
    throw h5::H5Error(path + ": the checkpoint's instruments differ from this run's; refusing to resume");
  s.truth.t_s = g.read_doubles("truth_t_s");
  const std::vector<double> flat = g.read_doubles("truth_values");
  const std::size_t n = s.truth.t_s.size();
  check_length(path, g, "truth_values", flat.size(), s.truth.names.size() * n,
               std::to_string(s.truth.names.size()) + " channels x " + std::to_string(n) + " times in " + g.path() +
                   "/truth_t_s");
  for (std::size_t k = 0; k < s.truth.names.size(); ++k)
    s.truth.values[k].assign(flat.begin() + std::ptrdiff_t(k * n), flat.begin() + std::ptrdiff_t((k + 1) * n));
  for (CameraSeries& c : s.cameras) {  // the run's cameras, set by the caller
    if (!g.has("camera_" + c.id))
      throw h5::H5Error(path + ": the checkpoint has no camera '" + c.id + "'; refusing to resume");
    const h5::Group cg = g.open_group("camera_" + c.id);
    c.t_s = cg.read_doubles("t_s");
    c.velocity_px_s = cg.read_doubles("velocity_px_s");
    c.coverage = cg.read_doubles("coverage");
    const std::size_t cells = std::size_t(c.grid_width) * std::size_t(c.grid_height), frames = c.t_s.size();
    const std::string grid = std::to_string(c.grid_height) + " x " + std::to_string(c.grid_width) + " cells x " +
                             std::to_string(frames) + " frames in " + cg.path() + "/t_s";
    check_length(path, cg, "velocity_px_s", c.velocity_px_s.size(), 2 * cells * frames, "2 x " + grid);
    check_length(path, cg, "coverage", c.coverage.size(), cells * frames, grid);
  }
}

}  // namespace

void save_checkpoint(const std::string& path, const Model& model, const State& s, const RunSeries& series) {
  const std::string tmp = path + ".tmp";
  {
    h5::File f = h5::File::create(tmp);
    h5::Group& r = f.root();
    r.write_text("scene_text", model.scene_text);
    r.attr("seed", std::int64_t(model.seed));
    r.attr("checkpoint_format", kFormat);
    r.attr("step", s.step);
    r.attr("t_s", s.t_s);
    r.attr("t_at_build_s", s.t_at_build_s);
    r.attr("rebuilds", s.rebuilds);
    r.attr("removed", s.removed);
    h5::Group g = r.group("grains");
    g.write("x_m", s.x_m);
    g.write("v_half_prev_m_s", s.v_half_prev_m_s);
    g.write("w_half_prev_rad_s", s.w_half_prev_rad_s);
    r.attr("kick_share", s.kick_share);
    g.write("v_half_m_s", s.v_half_m_s);
    g.write("w_half_rad_s", s.w_half_rad_s);
    g.write("x_next_m", s.x_next_m);
    r.attr("next_moved_bound_m", s.next_since_build_bound.farthest_m);
    g.write("r_m", s.r_m);
    g.write("inv_mass_kg", s.inv_mass_kg);
    g.write("inv_inertia_kg_m2", s.inv_inertia_kg_m2);
    g.write("id", s.id);
    g.write("x_at_build_m", s.x_at_build_m);
    h5::Group p = r.group("pairs");
    const PairRecords pairs = grain_pairs(s);
    p.write("i", widen(pairs.i));
    p.write("j", widen(pairs.j));
    p.write("image_x", widen(pairs.image_x));
    p.write("image_y", widen(pairs.image_y));
    p.write("shear_m", pairs.shear);
    h5::Group w = r.group("wall_pairs");
    w.write("p", widen(s.wall_pairs.p));
    w.write("wall", widen(s.wall_pairs.wall));
    w.write("shear_m", s.wall_pairs.shear);
    write_series(r.group("series"), series);
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) throw h5::H5Error(path + ": cannot move the checkpoint into place: " + ec.message());
}

void load_checkpoint(const std::string& path, const Model& model, State& s, RunSeries& series) {
  h5::File f = h5::File::open(path, false);
  h5::Group& r = f.root();
  // What to do about either is the caller's to say (a run resumes afresh, a bench bed is settled again).
  if (!r.has_attr("checkpoint_format"))
    throw h5::H5Error(path + ": not a flume-twin checkpoint (its root has no checkpoint_format attribute)");
  if (const std::int64_t format = r.attr_int("checkpoint_format"); format != kFormat)
    throw h5::H5Error(path + ": a checkpoint of another version of flume-twin (format " + std::to_string(format) +
                      "; this one reads format " + std::to_string(kFormat) + ")");
  if (r.read_text("scene_text") != model.scene_text || r.attr_int("seed") != std::int64_t(model.seed))
    throw h5::H5Error(path + ": the checkpoint was made from another scene or seed; refusing to resume");
  s = State();
  s.step = r.attr_int("step");
  s.t_s = r.attr_double("t_s");
  s.t_at_build_s = r.attr_double("t_at_build_s");
  s.rebuilds = r.attr_int("rebuilds");
  s.removed = r.attr_int("removed");
  h5::Group g = r.open_group("grains");
  s.x_m = g.read_vec3("x_m");
  s.v_half_prev_m_s = g.read_vec3("v_half_prev_m_s");
  s.w_half_prev_rad_s = g.read_vec3("w_half_prev_rad_s");
  s.kick_share = r.attr_double("kick_share");
  s.v_half_m_s = g.read_vec3("v_half_m_s");
  s.w_half_rad_s = g.read_vec3("w_half_rad_s");
  s.x_next_m = g.read_vec3("x_next_m");
  // The half ranges' bound is not saved: the first step measures them, and the measure decides
  // whenever the bound would (step.cpp), so the run goes on as it would have.
  s.next_since_build_bound = {r.attr_double("next_moved_bound_m"), SinceBuild::unknown().half_range_m};
  s.r_m = g.read_doubles("r_m");
  s.inv_mass_kg = g.read_doubles("inv_mass_kg");
  s.inv_inertia_kg_m2 = g.read_doubles("inv_inertia_kg_m2");
  s.id = g.read_uint32("id");
  s.x_at_build_m = g.read_vec3("x_at_build_m");
  h5::Group p = r.open_group("pairs");
  h5::Group w = r.open_group("wall_pairs");
  StoredPairs stored{p.read_int64("i"), p.read_int64("j"), p.read_int64("image_x"), p.read_int64("image_y"),
                     w.read_int64("p"), w.read_int64("wall")};
  PairRecords pairs;
  pairs.shear = p.read_vec3("shear_m");
  s.wall_pairs.shear = w.read_vec3("shear_m");
  check_consistent(path, model, s, stored, pairs.shear.size(), s.wall_pairs.shear.size());
  pairs.i = narrow<Index>(stored.i);
  pairs.j = narrow<Index>(stored.j);
  pairs.image_x = narrow<std::int8_t>(stored.image_x);
  pairs.image_y = narrow<std::int8_t>(stored.image_y);
  s.wall_pairs.p = narrow<Index>(stored.p);
  s.wall_pairs.wall = narrow<std::int16_t>(stored.wall);
  index_contact_lists(s, pairs);
  s.loads.force_n.assign(model.walls.size(), Vec3::Zero());
  read_series(path, r.open_group("series"), series);
}

}  // namespace flume
