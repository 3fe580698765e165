// Scenes: the strict TOML parser and compile_model's checks. Every invalid scene must be
// refused with a SceneError that names the key at fault and says why; the shipped scenes must
// parse and compile to the quantities they describe (Tb, baffle intervals, counts, dt).
#include <catch2/catch.hpp>

#include <cmath>
#include <fstream>
#include <numbers>
#include <sstream>
#include <string>
#include <vector>

#include "sim/contact_law.hpp"
#include "sim/fill.hpp"
#include "sim/model.hpp"
#include "sim/scene.hpp"

using namespace flume;
using Catch::Matchers::Contains;

namespace {

const std::string kRow = R"([[baffle_row]]
x_m = 0.5
length_m = 0.03
height_m = 0.06
baffles_y_m = [[0.05, 0.08], [0.12, 0.15]]
)";

// A small valid scene: 100 grains of 10 mm released from a container past one baffle row onto
// a barrier. Each test below mutates one thing in it.
const std::string kValid = std::string(R"([flume]
length_m = 1.0
width_m = 0.2
inclination_deg = 26.0

[container]
back_wall_x_m = -0.2

[gate]
height_m = 0.3
lift_speed_m_s = 2.0

)") + kRow + R"(
[barrier]
x_m = 0.9
height_m = 0.2

[material]
diameters_m = [0.01]
count = 100
density_kg_m3 = 2650

[contact]
kn_n_per_m = 1.0e5
restitution = 0.5
friction_particle = 0.5
friction_wall = 0.4

[initial]
kind = "container"
settle_s = 0.1

[run]
duration_s = 0.5
)";

// `text` with the one occurrence of `from` replaced by `to` (a test error if not exactly one).
std::string with(std::string text, const std::string& from, const std::string& to) {
  const auto at = text.find(from);
  REQUIRE(at != std::string::npos);
  REQUIRE(text.find(from, at + 1) == std::string::npos);
  return text.replace(at, from.size(), to);
}
std::string without(const std::string& text, const std::string& line) { return with(text, line + "\n", ""); }
// Appends lines right after the header line `table` (e.g. "[flume]").
std::string adding(const std::string& text, const std::string& table, const std::string& lines) {
  return with(text, table + "\n", table + "\n" + lines + "\n");
}

Model compile(const std::string& text) { return compile_model(parse_scene(text, "test.toml")); }

struct Outcome {
  bool refused = false;
  std::string key, what;
};
// Parses and compiles (and fills, if asked); reports the SceneError, if any.
Outcome outcome_of(const std::string& text, bool fill = false) {
  try {
    const Model m = compile(text);
    if (fill) make_initial_state(m);
  } catch (const SceneError& e) {
    return {true, e.key(), e.what()};
  }
  return {};
}

// A number as TOML, to the last bit.
std::string num(double v) {
  std::ostringstream os;
  os.precision(17);
  os << v;
  return os.str();
}

std::string scene_path(const std::string& name) { return std::string(FLUME_SOURCE_DIR) + "/data/scenes/" + name; }

double sphere_mass(double d, double rho) { return rho * std::numbers::pi / 6.0 * d * d * d; }

}  // namespace

// The scene must be refused; the error names `key` (also in what()) and states `reason`.
#define CHECK_REFUSED(text, key_, reason)                                  \
  do {                                                                     \
    const Outcome o_ = outcome_of(text);                                   \
    INFO("what(): " << o_.what);                                           \
    REQUIRE(o_.refused);                                                   \
    CHECK(o_.key == (key_));                                               \
    if (!std::string(key_).empty())                                        \
      CHECK_THAT(o_.what, Contains(std::string("'").append(key_) + "'"));  \
    CHECK_THAT(o_.what, Contains(reason));                                 \
  } while (0)

TEST_CASE("the minimal scene is valid: it compiles with the documented defaults and fills", "[scene]") {
  const Scene s = parse_scene(kValid, "test.toml");
  CHECK(s.source == "test.toml");
  CHECK(s.text == kValid);
  CHECK(s.flume.sides == Sides::Walls);
  CHECK(s.flume.wall_height_m == 0.5);
  REQUIRE(s.gate);
  CHECK(s.gate->lift_duration_s == Approx(0.3 / 2.0));
  CHECK(s.contact.kt_over_kn == Approx(2.0 / 7.0));
  CHECK(s.contact.damping == DampingMode::Restitution);
  CHECK_FALSE(s.time.dt_s);
  CHECK(s.time.steps_per_contact == 20);
  CHECK(s.initial.fill_height_m == Approx(0.3 - 0.005));
  CHECK(s.run.seed == 1);
  CHECK(s.run.snapshot_hz == 20);
  CHECK(s.run.energy_hz == 200);
  CHECK(s.run.checkpoint_every_s == 0.05);
  CHECK_FALSE(s.run.outlet_x_m);

  const Model m = compile_model(s);
  CHECK(m.grain_count() == 100);
  CHECK(m.outlet_x_m == 1.0);
  CHECK(m.gravity_m_s2.x() == Approx(9.81 * std::sin(26.0 * std::numbers::pi / 180)));
  CHECK(m.gravity_m_s2.z() == Approx(-9.81 * std::cos(26.0 * std::numbers::pi / 180)));
  REQUIRE(m.transverse_blockage.size() == 1);
  CHECK(m.transverse_blockage[0] == Approx(0.3));
  CHECK(m.barrier_wall() >= 0);

  const State st = make_initial_state(m);
  REQUIRE(st.size() == 100);
  for (std::size_t p = 0; p < st.size(); ++p) {
    CHECK(st.x_m[p].x() < 0.0);
    CHECK(st.x_m[p].x() > -0.2);
    CHECK(st.x_m[p].z() <= s.initial.fill_height_m);
  }
}

TEST_CASE("unknown keys are refused at the top level and in every table", "[scene][strict]") {
  CHECK_REFUSED("colour = \"red\"\n" + kValid, "colour", "unknown key");
  CHECK_REFUSED(kValid + "\n[cameras]\nfps = 30\n", "cameras", "unknown key");
  CHECK_REFUSED(adding(kValid, "[flume]", "lenght_m = 1.0"), "flume.lenght_m", "unknown key");
  CHECK_REFUSED(adding(kValid, "[gate]", "x_m = 0.0"), "gate.x_m", "unknown key");
  CHECK_REFUSED(adding(kValid, "[[baffle_row]]", "widht_m = 0.02"), "baffle_row[0].widht_m", "unknown key");
  CHECK_REFUSED(adding(kValid, "[contact]", "restitution_wall = 0.3"), "contact.restitution_wall", "unknown key");
  CHECK_REFUSED(adding(kValid, "[run]", "sed = 3"), "run.sed", "unknown key");
  // A key of the other initial condition is unknown here.
  CHECK_REFUSED(adding(kValid, "[initial]", "velocity_m_s = 1.0"), "initial.velocity_m_s", "unknown key");
  CHECK_REFUSED(kValid + "[time]\nstep_s = 1e-6\n", "time.step_s", "unknown key");
}

TEST_CASE("values of the wrong type are refused", "[scene][strict]") {
  CHECK_REFUSED(with(kValid, "width_m = 0.2", "width_m = \"0.2\""), "flume.width_m", "must be a number");
  CHECK_REFUSED(with(kValid, "width_m = 0.2", "width_m = true"), "flume.width_m", "must be a number");
  CHECK_REFUSED(adding(kValid, "[flume]", "sides = 1"), "flume.sides", "must be a string");
  CHECK_REFUSED(adding(kValid, "[flume]", "sides = \"open\""), "flume.sides", "\"walls\" or \"periodic\"");
  CHECK_REFUSED(with(kValid, "diameters_m = [0.01]", "diameters_m = 0.01"), "material.diameters_m",
                "must be an array of numbers");
  CHECK_REFUSED(with(kValid, "diameters_m = [0.01]", "diameters_m = [\"1 cm\"]"), "material.diameters_m[0]",
                "must be a number");
  CHECK_REFUSED(with(kValid, "count = 100", "count = 100.0"), "material.count", "must be an integer");
  CHECK_REFUSED(adding(kValid, "[run]", "seed = 1.5"), "run.seed", "must be an integer");
  CHECK_REFUSED(with(kValid, "[[0.05, 0.08], [0.12, 0.15]]", "[0.05, 0.08]"), "baffle_row[0].baffles_y_m[0]",
                "[from, to] pair");
  CHECK_REFUSED(with(kValid, "[[0.05, 0.08], [0.12, 0.15]]", "[[0.05, 0.08, 0.1]]"),
                "baffle_row[0].baffles_y_m[0]", "[from, to] pair");
  CHECK_REFUSED(with(kValid, "[flume]\nlength_m = 1.0\nwidth_m = 0.2\ninclination_deg = 26.0\n", "flume = 3\n"),
                "flume", "must be a table");
  CHECK_REFUSED(with(kValid, "[[baffle_row]]", "[baffle_row]"), "baffle_row", "must be an array of tables");
  CHECK_REFUSED(with(kValid, "width_m = 0.2", "width_m = nan"), "flume.width_m", "must be a finite number");
  CHECK_REFUSED(with(kValid, "kn_n_per_m = 1.0e5", "kn_n_per_m = inf"), "contact.kn_n_per_m", "finite");
}

TEST_CASE("negative and zero sizes are refused", "[scene]") {
  CHECK_REFUSED(with(kValid, "width_m = 0.2", "width_m = -0.2"), "flume.width_m", "must be positive");
  CHECK_REFUSED(with(kValid, "length_m = 1.0", "length_m = 0"), "flume.length_m", "must be positive");
  CHECK_REFUSED(adding(kValid, "[flume]", "wall_height_m = -0.5"), "flume.wall_height_m", "must be positive");
  CHECK_REFUSED(with(kValid, "diameters_m = [0.01]", "diameters_m = [-0.01]"), "material.diameters_m[0]",
                "must be positive");
  CHECK_REFUSED(with(kValid, "density_kg_m3 = 2650", "density_kg_m3 = 0"), "material.density_kg_m3",
                "must be positive");
  CHECK_REFUSED(with(kValid, "height_m = 0.06", "height_m = -0.06"), "baffle_row[0].height_m", "must be positive");
  CHECK_REFUSED(with(kValid, "length_m = 0.03", "length_m = 0"), "baffle_row[0].length_m", "must be positive");
  CHECK_REFUSED(with(kValid, "height_m = 0.3\n", "height_m = -0.3\n"), "gate.height_m", "must be positive");
  CHECK_REFUSED(with(kValid, "back_wall_x_m = -0.2", "back_wall_x_m = 0.2"), "container.back_wall_x_m",
                "must be negative");
  CHECK_REFUSED(with(kValid, "kn_n_per_m = 1.0e5", "kn_n_per_m = -1.0e5"), "contact.kn_n_per_m",
                "must be positive");
  CHECK_REFUSED(with(kValid, "friction_wall = 0.4", "friction_wall = -0.4"), "contact.friction_wall",
                "must not be negative");
  CHECK_REFUSED(with(kValid, "settle_s = 0.1", "settle_s = -0.1"), "initial.settle_s", "must not be negative");
  CHECK_REFUSED(with(kValid, "duration_s = 0.5", "duration_s = 0"), "run.duration_s", "must be positive");
  CHECK_REFUSED(with(kValid, "count = 100", "count = 0"), "material.count", "must be positive");
  CHECK_REFUSED(with(kValid, "count = 100", "counts = [-3]"), "material.counts[0]", "non-negative integer");
  CHECK_REFUSED(with(kValid, "count = 100", "counts = [2.5]"), "material.counts[0]", "non-negative integer");
  CHECK_REFUSED(with(kValid, "count = 100", "counts = [0]"), "material.counts", "no grains");
  CHECK_REFUSED(with(kValid, "count = 100", "mass_kg = 1e-6"), "material.mass_kg", "no grains");
  CHECK_REFUSED(with(kValid, "count = 100", "counts = [1e12]"), "material.counts[0]", "too large");
  CHECK_REFUSED(with(kValid, "count = 100", "count = 5000000000"), "material.count", "too large");
  CHECK_REFUSED(adding(kValid, "[run]", "seed = -1"), "run.seed", "must not be negative");
  CHECK_REFUSED(adding(kValid, "[run]", "snapshot_hz = -1"), "run.snapshot_hz", "must not be negative");
  CHECK_REFUSED(adding(kValid, "[run]", "checkpoint_every_s = 0"), "run.checkpoint_every_s", "must be positive");
  CHECK_REFUSED(adding(kValid, "[run]", "outlet_x_m = 0"), "run.outlet_x_m", "must be positive");
}

TEST_CASE("baffles outside the channel are refused across and along", "[scene][baffles]") {
  // across: past the right wall, before the left wall, and an interval given backwards
  CHECK_REFUSED(with(kValid, "[[0.05, 0.08], [0.12, 0.15]]", "[[0.05, 0.08], [0.15, 0.25]]"),
                "baffle_row[0].baffles_y_m[1]", "lies outside the channel");
  CHECK_REFUSED(with(kValid, "[[0.05, 0.08], [0.12, 0.15]]", "[[-0.01, 0.03], [0.12, 0.15]]"),
                "baffle_row[0].baffles_y_m[0]", "lies outside the channel");
  CHECK_REFUSED(with(kValid, "[[0.05, 0.08], [0.12, 0.15]]", "[[0.08, 0.05]]"), "baffle_row[0].baffles_y_m[0]",
                "must have to > from");
  // the index named is the one in the file, even when baffles are not listed left to right
  CHECK_REFUSED(with(kValid, "[[0.05, 0.08], [0.12, 0.15]]", "[[0.15, 0.25], [0.05, 0.08]]"),
                "baffle_row[0].baffles_y_m[0]", "lies outside the channel");
  // along: past the end of the base, upstream of the gate
  CHECK_REFUSED(with(kValid, "x_m = 0.5", "x_m = 0.99"), "baffle_row[0].x_m", "the row lies outside the channel");
  CHECK_REFUSED(with(kValid, "x_m = 0.5", "x_m = -0.1"), "baffle_row[0].x_m", "the row lies outside the channel");
  // a slit row with no room for one baffle
  CHECK_REFUSED(with(kValid, "baffles_y_m = [[0.05, 0.08], [0.12, 0.15]]",
                     "slit_width_m = 0.05\nbaffle_width_m = 0.02\noffset_m = 0.19"),
                "baffle_row[0].baffle_width_m", "no baffle fits");
  CHECK_REFUSED(with(kValid, "baffles_y_m = [[0.05, 0.08], [0.12, 0.15]]", "baffles_y_m = []"),
                "baffle_row[0].baffles_y_m", "at least one baffle");
}

TEST_CASE("overlapping baffles and overlapping rows are refused", "[scene][baffles]") {
  CHECK_REFUSED(with(kValid, "[[0.05, 0.08], [0.12, 0.15]]", "[[0.05, 0.10], [0.08, 0.15]]"),
                "baffle_row[0].baffles_y_m[1]", "overlaps baffles_y_m[0]");
  CHECK_REFUSED(with(kValid, "[[0.05, 0.08], [0.12, 0.15]]", "[[0.08, 0.15], [0.05, 0.10]]"),
                "baffle_row[0].baffles_y_m[0]", "overlaps baffles_y_m[1]");

  const std::string second = with(kRow, "x_m = 0.5", "x_m = 0.52");  // the first row ends at 0.53
  CHECK_REFUSED(with(kValid, kRow, kRow + second), "baffle_row[1].x_m", "overlaps the previous row");
  const std::string upstream = with(kRow, "x_m = 0.5", "x_m = 0.3");
  CHECK_REFUSED(with(kValid, kRow, kRow + upstream), "baffle_row[1].x_m", "upstream");
  const std::string apart = with(kRow, "x_m = 0.5", "x_m = 0.53");  // touching is fine
  CHECK_FALSE(outcome_of(with(kValid, kRow, kRow + apart)).refused);

  CHECK_REFUSED(with(kValid, "x_m = 0.9", "x_m = 0.52"), "barrier.x_m", "upstream of the last baffle row");
  CHECK_REFUSED(with(kValid, "x_m = 0.9", "x_m = 1.2"), "barrier.x_m", "must lie in the channel");
  CHECK_REFUSED(with(kValid, "baffles_y_m = [[0.05, 0.08], [0.12, 0.15]]",
                     "baffles_y_m = [[0.05, 0.08]]\nslit_width_m = 0.05\nbaffle_width_m = 0.02"),
                "baffle_row[0].baffles_y_m", "not both");
  // Half of the slit form names the half that is missing.
  CHECK_REFUSED(with(kValid, "baffles_y_m = [[0.05, 0.08], [0.12, 0.15]]", "slit_width_m = 0.05"),
                "baffle_row[0].baffle_width_m", "is required: the slit form needs both");
  CHECK_REFUSED(with(kValid, "baffles_y_m = [[0.05, 0.08], [0.12, 0.15]]", "baffle_width_m = 0.02"),
                "baffle_row[0].slit_width_m", "is required: the slit form needs both");
  CHECK_REFUSED(with(kValid, "baffles_y_m = [[0.05, 0.08], [0.12, 0.15]]", "offset_m = 0.02"),
                "baffle_row[0].slit_width_m", "is required: the slit form needs both");
  CHECK_REFUSED(without(kValid, "baffles_y_m = [[0.05, 0.08], [0.12, 0.15]]"), "baffle_row[0].baffles_y_m",
                "is required (or 'slit_width_m' and 'baffle_width_m')");
}

TEST_CASE("a slit narrower than the largest grain is refused", "[scene][baffles]") {
  // between two baffles: 5 mm < 10 mm
  CHECK_REFUSED(with(kValid, "[[0.05, 0.08], [0.12, 0.15]]", "[[0.05, 0.08], [0.085, 0.15]]"),
                "baffle_row[0].baffles_y_m", "narrower than the largest grain");
  // between a baffle and a side wall
  CHECK_REFUSED(with(kValid, "[[0.05, 0.08], [0.12, 0.15]]", "[[0.005, 0.08]]"), "baffle_row[0].baffles_y_m",
                "narrower than the largest grain");
  // the largest grain counts, not the typical one
  CHECK_REFUSED(with(with(kValid, "[[0.05, 0.08], [0.12, 0.15]]", "[[0.05, 0.08], [0.095, 0.15]]"),
                     "diameters_m = [0.01]", "diameters_m = [0.01, 0.02]"),
                "baffle_row[0].baffles_y_m", "narrower than the largest grain");
  // the slit form
  CHECK_REFUSED(with(kValid, "baffles_y_m = [[0.05, 0.08], [0.12, 0.15]]", "slit_width_m = 0.008\nbaffle_width_m = 0.02"),
                "baffle_row[0].baffles_y_m", "narrower than the largest grain");
  // a baffle flush with a wall leaves no slit there, which is fine; nor is an exact-fit slit refused
  CHECK_FALSE(outcome_of(with(kValid, "[[0.05, 0.08], [0.12, 0.15]]", "[[0.0, 0.08], [0.09, 0.15]]")).refused);
  // periodic sides: the two edge gaps form one slit across the boundary
  const std::string periodic = adding(kValid, "[flume]", "sides = \"periodic\"");
  CHECK_REFUSED(with(periodic, "[[0.05, 0.08], [0.12, 0.15]]", "[[0.004, 0.08], [0.12, 0.197]]"),
                "baffle_row[0].baffles_y_m", "a slit of 7.0");
  CHECK_FALSE(outcome_of(with(periodic, "[[0.05, 0.08], [0.12, 0.15]]", "[[0.006, 0.08], [0.12, 0.195]]")).refused);
}

TEST_CASE("the time step is derived from the contact duration and explicit ones are checked", "[scene][time]") {
  const Model m = compile(kValid);
  // dt = shortest contact / steps_per_contact; the shortest is grain-grain of the lightest grains
  const double m_grain = sphere_mass(0.01, 2650);
  const double zeta = zeta_for_restitution(0.5);
  const double t_gg = clamped_contact_duration_s(1e5, 0.5 * m_grain, zeta);
  CHECK(m.contact_duration_min_s == Approx(t_gg).epsilon(1e-12));
  CHECK(m.dt_s == Approx(t_gg / 20).epsilon(1e-12));
  const double w0 = std::sqrt(1e5 / (0.5 * m_grain));
  CHECK(m.dt_stability_limit_s == Approx(2 / w0 * (std::sqrt(1 + zeta * zeta) - zeta)).epsilon(1e-12));
  CHECK(m.settle_steps == std::llround(0.1 / m.dt_s));
  CHECK(m.run_steps == std::llround(0.5 / m.dt_s));

  const Model m50 = compile(kValid + "[time]\nsteps_per_contact = 50\n");
  CHECK(m50.dt_s == Approx(t_gg / 50).epsilon(1e-12));

  const double limit = m.dt_stability_limit_s;
  const Model below = compile(kValid + "[time]\ndt_s = " + num(0.9 * limit) + "\n");
  CHECK(below.dt_s == 0.9 * limit);
  CHECK(compile(kValid + "[time]\ndt_s = " + num(limit) + "\n").dt_s == limit);  // the limit itself is allowed
  CHECK_REFUSED(kValid + "[time]\ndt_s = " + num(1.1 * limit) + "\n", "time.dt_s",
                "above the explicit stability limit");
  CHECK_REFUSED(kValid + "[time]\ndt_s = 1e-6\nsteps_per_contact = 20\n", "time.dt_s", "not both");
  CHECK_REFUSED(kValid + "[time]\ndt_s = -1e-6\n", "time.dt_s", "must be positive");
  CHECK_REFUSED(kValid + "[time]\nsteps_per_contact = 1\n", "time.steps_per_contact", "must lie in [2");
  // Two steps per contact with a stiff tangential spring overshoots the stability limit.
  CHECK_REFUSED(adding(kValid + "[time]\nsteps_per_contact = 2\n", "[contact]", "kt_over_kn = 1.0"),
                "time.steps_per_contact", "above the explicit stability limit");
}

TEST_CASE("every span is at least one step, a run at most 1e9, and dt never degenerate", "[scene][time]") {
  const Model m = compile(kValid);  // dt = 11.3 us
  // A span shorter than one step would round to no steps, and the run would be reported complete.
  CHECK_REFUSED(with(kValid, "duration_s = 0.5", "duration_s = 1e-6"), "run.duration_s",
                "is shorter than one time step (one step is " + brief_number(m.dt_s) + " s)");
  CHECK_REFUSED(with(kValid, "settle_s = 0.1", "settle_s = 1e-7"), "initial.settle_s", "shorter than one time step");
  CHECK(compile(with(kValid, "duration_s = 0.5", "duration_s = " + num(m.dt_s))).run_steps == 1);
  CHECK(compile(with(kValid, "settle_s = 0.1", "settle_s = 0")).settle_steps == 0);  // no settling
  // More steps than an int64 holds (or than a run could finish) must not wrap or saturate.
  CHECK_REFUSED(with(kValid, "duration_s = 0.5", "duration_s = 1e300"), "run.duration_s",
                "more than the 1e+09 a run may take");
  CHECK_REFUSED(with(kValid, "duration_s = 0.5", "duration_s = 1e10"), "run.duration_s", "more than the 1e+09");
  CHECK_REFUSED(with(kValid, "settle_s = 0.1", "settle_s = 1e300"), "initial.settle_s", "more than the 1e+09");
  const double most_s = (kMaxSteps - double(m.settle_steps)) * m.dt_s;
  const Model longest = compile(with(kValid, "duration_s = 0.5", "duration_s = " + num(0.999 * most_s)));
  CHECK(double(longest.total_steps()) <= kMaxSteps);
  CHECK_REFUSED(with(kValid, "duration_s = 0.5", "duration_s = " + num(1.001 * most_s)), "run.duration_s",
                "more than the 1e+09");
  // An explicit step finer than steps_per_contact allows.
  CHECK_REFUSED(kValid + "[time]\ndt_s = 1e-300\n", "time.dt_s", "1e+06 times shorter than the shortest contact");
  const std::string brief = with(with(kValid, "duration_s = 0.5", "duration_s = 0.01"), "settle_s = 0.1", "settle_s = 0");
  CHECK(compile(brief + "[time]\ndt_s = " + num(m.contact_duration_min_s / kMaxStepsPerContact) + "\n").dt_s > 0);
}

TEST_CASE("kn and the density are refused by name beyond what grains can be", "[scene][contact][material]") {
  // Such values would make the derived step degenerate (1e-153 s, or longer than the run); a
  // density of 1e-300 overflowed the contact law's arithmetic and escaped as an unnamed
  // "contact damping ratio must lie in [0, 1)".
  CHECK_REFUSED(with(kValid, "kn_n_per_m = 1.0e5", "kn_n_per_m = 1e300"), "contact.kn_n_per_m",
                "stiffer than a contact of the smallest grains (0.01 m) can be");
  CHECK_REFUSED(with(kValid, "kn_n_per_m = 1.0e5", "kn_n_per_m = 1e-10"), "contact.kn_n_per_m", "is too soft");
  for (const char* rho : {"1e300", "1e-100", "1e-300", "2.65e6", "0.5"}) {
    INFO("density " << rho);
    CHECK_REFUSED(with(kValid, "density_kg_m3 = 2650", std::string("density_kg_m3 = ") + rho),
                  "material.density_kg_m3", "must lie in [1, 100000] kg/m3");
  }
  // The bounds are far from any real scene: kn of glass-bead size, the paper's 1e8 for 5 mm grains.
  CHECK_FALSE(outcome_of(with(kValid, "kn_n_per_m = 1.0e5", "kn_n_per_m = 1e8")).refused);
  CHECK_FALSE(outcome_of(with(kValid, "kn_n_per_m = 1.0e5", "kn_n_per_m = 100")).refused);
  CHECK_FALSE(outcome_of(with(kValid, "density_kg_m3 = 2650", "density_kg_m3 = 20000")).refused);
  // A mass beyond double precision (grains of 1e-150 m) is named, not passed to the contact law.
  CHECK_REFUSED(with(with(kValid, "diameters_m = [0.01]", "diameters_m = [1e-150]"), "kn_n_per_m = 1.0e5",
                     "kn_n_per_m = 1e-140"),
                "material.diameters_m", "beyond double precision");
}

TEST_CASE("grains that do not fit in the container are refused", "[scene][fill]") {
  CHECK_REFUSED(with(kValid, "count = 100", "count = 100000"), "material", "do not fit");
  CHECK_REFUSED(with(kValid, "count = 100", "mass_kg = 200.0"), "material", "do not fit");
  CHECK_REFUSED(with(kValid, "back_wall_x_m = -0.2", "back_wall_x_m = -0.005"), "container.back_wall_x_m",
                "the fill region is empty");
  CHECK_REFUSED(adding(kValid, "[initial]", "fill_height_m = 0.004"), "initial.fill_height_m",
                "the fill region is empty");
  CHECK_REFUSED(with(with(kValid, kRow, ""), "width_m = 0.2", "width_m = 0.009"), "flume.width_m",
                "the fill region is empty");
  CHECK_REFUSED(adding(kValid, "[initial]", "fill_height_m = 0.31"), "initial.fill_height_m", "above the gate");
  CHECK_REFUSED(adding(kValid, "[flume]", "wall_height_m = 0.2"), "initial.fill_height_m", "above the side walls");
  // what compiles also fills
  CHECK_FALSE(outcome_of(with(kValid, "count = 100", "count = 1500"), true).refused);
}

TEST_CASE("empty and non-TOML and missing files are refused with a clear message", "[scene][files]") {
  CHECK_REFUSED("", "", "the file is empty");
  CHECK_REFUSED(" \n\t\n", "", "the file is empty");
  CHECK_REFUSED("[flume]\nlength_m = 1.0\nwidth_m = = 0.2\n", "", "not valid TOML at line 3");
  CHECK_REFUSED(with(kValid, "[contact]", "[contact"), "", "not valid TOML at line");
  CHECK_REFUSED(kValid + "[flume]\nlength_m = 2.0\n", "", "not valid TOML at line");  // a table defined twice
  CHECK_REFUSED("\x89PNG\r\n\x1a\n", "", "not valid TOML at line 1");

  try {
    load_scene("/nonexistent/dir/scene.toml");
    FAIL("a missing file was accepted");
  } catch (const SceneError& e) {
    CHECK(e.key().empty());
    CHECK_THAT(std::string(e.what()), Contains("/nonexistent/dir/scene.toml") && Contains("cannot open the file"));
  }
  try {
    load_scene(std::string(FLUME_SOURCE_DIR) + "/data/scenes");
    FAIL("a directory was accepted");
  } catch (const SceneError& e) {
    CHECK_THAT(std::string(e.what()), Contains("is a directory"));
  }
  const Scene s = load_scene(scene_path("ex.toml"));
  CHECK(s.source == scene_path("ex.toml"));
}

TEST_CASE("missing required keys and tables are refused", "[scene]") {
  for (const char* table : {"flume", "material", "contact", "initial", "run"}) {
    INFO("table " << table);
    // drop the header: its keys then land in the previous table, so build the scene without it
    std::string text = kValid;
    const auto at = text.find(std::string("[") + table + "]\n");
    REQUIRE(at != std::string::npos);
    auto end = text.find("\n[", at + 1);
    text.erase(at, end == std::string::npos ? std::string::npos : end + 1 - at);
    CHECK_REFUSED(text, table, "is required");
  }
  CHECK_REFUSED(without(kValid, "width_m = 0.2"), "flume.width_m", "is required");
  CHECK_REFUSED(without(kValid, "inclination_deg = 26.0"), "flume.inclination_deg", "is required");
  CHECK_REFUSED(without(kValid, "diameters_m = [0.01]"), "material.diameters_m", "is required");
  CHECK_REFUSED(without(kValid, "density_kg_m3 = 2650"), "material.density_kg_m3", "is required");
  CHECK_REFUSED(without(kValid, "count = 100"), "material.mass_kg", "give exactly one of");
  CHECK_REFUSED(adding(kValid, "[material]", "mass_kg = 1.0"), "material.mass_kg", "give exactly one of");
  CHECK_REFUSED(without(kValid, "kn_n_per_m = 1.0e5"), "contact.kn_n_per_m", "is required");
  CHECK_REFUSED(without(kValid, "restitution = 0.5"), "contact.restitution", "is required");
  CHECK_REFUSED(without(kValid, "friction_particle = 0.5"), "contact.friction_particle", "is required");
  CHECK_REFUSED(without(kValid, "lift_speed_m_s = 2.0"), "gate.lift_speed_m_s", "is required");
  CHECK_REFUSED(without(kValid, "length_m = 0.03"), "baffle_row[0].length_m", "is required");
  CHECK_REFUSED(without(kValid, "kind = \"container\""), "initial.kind", "is required");
  CHECK_REFUSED(without(kValid, "settle_s = 0.1"), "initial.settle_s", "is required");
  CHECK_REFUSED(without(kValid, "duration_s = 0.5"), "run.duration_s", "is required");
  CHECK_REFUSED(with(kValid, "kind = \"container\"", "kind = \"dam-break\""), "initial.kind",
                "\"container\" or \"block\"");
  // the container release needs both its tables; a gate needs a container
  CHECK_REFUSED(with(kValid, "[gate]\nheight_m = 0.3\nlift_speed_m_s = 2.0\n", ""), "initial.kind",
                "needs the [container] and [gate] tables");
  CHECK_REFUSED(with(kValid, "[container]\nback_wall_x_m = -0.2\n", ""), "gate", "a gate needs a [container]");
}

TEST_CASE("inclination must lie in 0..50 degrees", "[scene]") {
  CHECK_REFUSED(with(kValid, "inclination_deg = 26.0", "inclination_deg = -1"), "flume.inclination_deg",
                "must lie in [0");
  CHECK_REFUSED(with(kValid, "inclination_deg = 26.0", "inclination_deg = 50.5"), "flume.inclination_deg",
                "must lie in [0");
  CHECK_FALSE(outcome_of(with(kValid, "inclination_deg = 26.0", "inclination_deg = 0")).refused);
  CHECK_FALSE(outcome_of(with(kValid, "inclination_deg = 26.0", "inclination_deg = 50")).refused);
}

TEST_CASE("restitution must lie in the range the clamped linear contact can represent", "[scene][contact]") {
  for (const char* e : {"1.1", "0.1", "0", "-0.5"}) {
    INFO("e = " << e);
    CHECK_REFUSED(with(kValid, "restitution = 0.5", std::string("restitution = ") + e), "contact.restitution",
                  "must lie in [0.135");
  }
  // Each bound with its own reason: above 1 the dashpot would have to give energy, below e_min the
  // clamped contact would have to be overdamped.
  for (const char* e : {"1.5", "1.1"}) {
    INFO("e = " << e);
    CHECK_REFUSED(with(kValid, "restitution = 0.5", std::string("restitution = ") + e), "contact.restitution",
                  "a passive dashpot cannot return more energy than came in (got " + std::string(e) + ")");
    CHECK_THAT(outcome_of(with(kValid, "restitution = 0.5", std::string("restitution = ") + e)).what,
               !Contains("rebound slower"));
  }
  CHECK_REFUSED(with(kValid, "restitution = 0.5", "restitution = 0.1"), "contact.restitution",
                "cannot rebound slower (got 0.1)");
  CHECK_FALSE(outcome_of(with(kValid, "restitution = 0.5", "restitution = 1.0")).refused);
  CHECK_FALSE(outcome_of(with(kValid, "restitution = 0.5", "restitution = 0.14")).refused);
  CHECK_REFUSED(with(kValid, "kn_n_per_m = 1.0e5", "kn_n_per_m = 1.0e5\nkt_over_kn = 1.5"), "contact.kt_over_kn",
                "must lie in [0");
}

TEST_CASE("damping is given either as a restitution or as fixed gammas (not both)", "[scene][contact]") {
  const std::string gammas = "gamma_n_particle_per_s = 100\ngamma_n_wall_per_s = 80";
  CHECK_REFUSED(adding(kValid, "[contact]", gammas), "contact.restitution", "not both");
  CHECK_REFUSED(adding(kValid, "[contact]", "gamma_n_wall_per_s = 80"), "contact.restitution", "not both");
  const std::string fixed = with(kValid, "restitution = 0.5", gammas);
  const Scene s = parse_scene(fixed, "test.toml");
  CHECK(s.contact.damping == DampingMode::FixedGamma);
  CHECK(s.contact.gamma_n_particle_per_s == 100);
  CHECK(s.contact.gamma_n_wall_per_s == 80);
  const Model m = compile_model(s);
  CHECK(m.grain_grain.fixed_gamma);
  CHECK(m.grain_grain.gamma_n_per_s == 100);
  CHECK(m.grain_wall.gamma_n_per_s == 80);
  CHECK_REFUSED(with(kValid, "restitution = 0.5", "gamma_n_particle_per_s = 100"), "contact.restitution",
                "is required");
  CHECK_REFUSED(with(kValid, "restitution = 0.5", "gamma_n_particle_per_s = -1\ngamma_n_wall_per_s = 80"),
                "contact.gamma_n_particle_per_s", "must not be negative");
  // A gamma that overdamps a pair kind names that pair kind's key.
  CHECK_REFUSED(with(kValid, "restitution = 0.5", "gamma_n_particle_per_s = 1e5\ngamma_n_wall_per_s = 80"),
                "contact.gamma_n_particle_per_s", "overcritical");
  CHECK_REFUSED(with(kValid, "restitution = 0.5", "gamma_n_particle_per_s = 100\ngamma_n_wall_per_s = 1e5"),
                "contact.gamma_n_wall_per_s", "overcritical");
}

TEST_CASE("a periodic channel must be wide enough for the neighbour grid", "[scene]") {
  const std::string periodic = with(adding(kValid, "[flume]", "sides = \"periodic\""), kRow, "");
  CHECK_FALSE(outcome_of(with(periodic, "width_m = 0.2", "width_m = 0.04")).refused);
  CHECK_REFUSED(with(periodic, "width_m = 0.2", "width_m = 0.03"), "flume.width_m", "at least 3 neighbour cells");
  // The cells are 2 r_max + skin = 1.2 d_max wide: 3.3 d_max (enough for cells of 1.1 d_max) is not.
  const Model m = compile(periodic);
  const double cell_over_d = (2 * m.r_max_m + m.skin_m) / (2 * m.r_max_m);
  CHECK(cell_over_d == Approx(1.2));
  CHECK_FALSE(outcome_of(with(periodic, "width_m = 0.2", "width_m = 0.0361")).refused);
  CHECK_REFUSED(with(periodic, "width_m = 0.2", "width_m = 0.0359"), "flume.width_m", "at least 3 neighbour cells");
  CHECK_REFUSED(with(periodic, "width_m = 0.2", "width_m = 0.033"), "flume.width_m", "at least 3 neighbour cells");
  // ... and data/SCENE.md states the same rule.
  std::ifstream doc(std::string(FLUME_SOURCE_DIR) + "/data/SCENE.md");
  REQUIRE(doc);
  const std::string text((std::istreambuf_iterator<char>(doc)), std::istreambuf_iterator<char>());
  std::ostringstream rule;
  rule << "W ≥ 3 × (2 r_max + skin) = 3 × " << cell_over_d << " × d_max";
  CHECK_THAT(text, Contains(rule.str()));
}

TEST_CASE("the block release: the paper's block with an initial velocity", "[scene][block]") {
  const std::string block = with(kValid, "kind = \"container\"\nsettle_s = 0.1\n",
                                 "kind = \"block\"\nsettle_s = 0.1\nx_min_m = 0.1\nx_max_m = 0.45\n"
                                 "height_m = 0.08\nvelocity_m_s = 2.7\n");
  const Model m = compile(block);
  CHECK(m.initial == InitialKind::Block);
  CHECK(m.release_velocity_m_s == 2.7);
  CHECK(m.fill_lo_m.x() == Approx(0.1 + 0.005));
  CHECK(m.fill_hi_m.x() == Approx(0.45 - 0.005));
  CHECK(m.fill_hi_m.z() == Approx(0.08));
  CHECK_REFUSED(with(block, "x_max_m = 0.45", "x_max_m = 0.55"), "initial.x_max_m",
                "reaches into the first baffle row");
  CHECK_REFUSED(with(with(block, kRow, ""), "x_max_m = 0.45", "x_max_m = 0.95"), "initial.x_max_m",
                "reaches into the barrier");
  CHECK_REFUSED(with(block, "x_max_m = 0.45", "x_max_m = 0.05"), "initial.x_max_m", "must exceed x_min_m");
  CHECK_REFUSED(with(block, "x_min_m = 0.1", "x_min_m = -0.1"), "initial.x_min_m", "outside the channel");
  CHECK_REFUSED(with(block, "velocity_m_s = 2.7", "velocity_m_s = -2.7"), "initial.velocity_m_s",
                "must not be negative");
  CHECK_REFUSED(with(block, "height_m = 0.08\nvelocity", "height_m = 0.6\nvelocity"), "initial.height_m",
                "above the side walls");
  CHECK_REFUSED(adding(block, "[run]", "outlet_x_m = 0.4"), "run.outlet_x_m", "inside the block");
  CHECK_REFUSED(adding(block, "[initial]", "fill_height_m = 0.1"), "initial.fill_height_m", "unknown key");
  CHECK_REFUSED(without(block, "x_min_m = 0.1"), "initial.x_min_m", "is required");
}

TEST_CASE("counts from mass_kg or count follow the mass fractions", "[scene][material]") {
  const std::string base = with(with(kValid, "diameters_m = [0.01]", "diameters_m = [0.008, 0.010, 0.012]"),
                                "count = 100", "mass_fractions = [0.2, 0.3, 0.5]\nmass_kg = 5.0");
  const Scene s = parse_scene(base, "test.toml");
  REQUIRE(s.material.counts.size() == 3);
  double total = 0;
  for (std::size_t i = 0; i < 3; ++i) {
    const double mi = sphere_mass(s.material.diameters_m[i], 2650);
    const double want = (std::vector<double>{0.2, 0.3, 0.5})[i] * 5.0;
    CHECK(std::abs(s.material.counts[i] * mi - want) <= 0.5 * mi);  // each class within half a grain
    total += s.material.counts[i] * mi;
  }
  CHECK(std::abs(total - 5.0) <= sphere_mass(0.012, 2650));  // the total within one grain

  // equal fractions by default
  const Scene eq = parse_scene(with(base, "mass_fractions = [0.2, 0.3, 0.5]\n", ""), "test.toml");
  for (std::size_t i = 0; i < 3; ++i)
    CHECK(std::abs(eq.material.counts[i] * sphere_mass(eq.material.diameters_m[i], 2650) - 5.0 / 3) <=
          0.5 * sphere_mass(eq.material.diameters_m[i], 2650));

  // count: the number fractions are the mass fractions over the grain masses; the total is exact
  const Scene c = parse_scene(with(base, "mass_kg = 5.0", "count = 2000"), "test.toml");
  CHECK(c.material.counts[0] + c.material.counts[1] + c.material.counts[2] == 2000);
  const double n0 = 0.2 / std::pow(0.008, 3), n1 = 0.3 / std::pow(0.010, 3), n2 = 0.5 / std::pow(0.012, 3);
  CHECK(std::abs(c.material.counts[0] - 2000 * n0 / (n0 + n1 + n2)) <= 1.0);
  CHECK(std::abs(c.material.counts[1] - 2000 * n1 / (n0 + n1 + n2)) <= 1.0);

  // rounding never leaves a class with a negative count
  const Scene r = parse_scene(with(with(kValid, "diameters_m = [0.01]", "diameters_m = [0.01, 0.01, 0.02]"),
                                   "count = 100", "count = 3\nmass_fractions = [0.5, 0.5, 0.0]"),
                              "test.toml");
  CHECK(r.material.counts[0] + r.material.counts[1] + r.material.counts[2] == 3);
  for (int n : r.material.counts) CHECK(n >= 0);

  CHECK_REFUSED(with(base, "[0.2, 0.3, 0.5]", "[0.2, 0.3, 0.6]"), "material.mass_fractions", "must sum to 1");
  CHECK_REFUSED(with(base, "[0.2, 0.3, 0.5]", "[0.5, 0.5]"), "material.mass_fractions", "one entry per diameter");
  CHECK_REFUSED(with(base, "[0.2, 0.3, 0.5]", "[-0.2, 0.7, 0.5]"), "material.mass_fractions[0]", "non-negative");
  CHECK_REFUSED(with(base, "mass_kg = 5.0", "counts = [1, 2, 3]"), "material.mass_fractions",
                "cannot be combined with 'counts'");
  CHECK_REFUSED(with(with(base, "mass_fractions = [0.2, 0.3, 0.5]\n", ""), "mass_kg = 5.0", "counts = [1, 2]"),
                "material.counts", "one entry per diameter");
}

TEST_CASE("a baffle row given by slit width and baffle width and offset", "[scene][baffles]") {
  auto row_of = [](const std::string& spec) {
    const Scene s =
        parse_scene(with(kValid, "baffles_y_m = [[0.05, 0.08], [0.12, 0.15]]", spec), "test.toml");
    REQUIRE(s.baffle_rows.size() == 1);
    return s.baffle_rows[0];
  };
  using Intervals = std::vector<std::pair<double, double>>;
  auto check_intervals = [](const BaffleRowSpec& row, const Intervals& want) {
    REQUIRE(row.baffles_y_m.size() == want.size());
    for (std::size_t i = 0; i < want.size(); ++i) {
      CHECK(row.baffles_y_m[i].first == Approx(want[i].first).margin(1e-12));
      CHECK(row.baffles_y_m[i].second == Approx(want[i].second).margin(1e-12));
    }
  };
  // the demo's second row: slit 35 mm, baffle 20 mm, starting 35 mm from the left wall
  const auto demo = row_of("slit_width_m = 0.035\nbaffle_width_m = 0.02\noffset_m = 0.035");
  check_intervals(demo, {{0.035, 0.055}, {0.09, 0.11}, {0.145, 0.165}});
  CHECK(transverse_blockage(demo, 0.2) == Approx(0.3));
  // the offset defaults to one slit: the row starts with a slit at the left wall
  check_intervals(row_of("slit_width_m = 0.035\nbaffle_width_m = 0.02"), {{0.035, 0.055}, {0.09, 0.11}, {0.145, 0.165}});
  // offset 0: the first baffle touches the left wall; as many as fit whole
  const auto flush = row_of("slit_width_m = 0.035\nbaffle_width_m = 0.02\noffset_m = 0");
  check_intervals(flush, {{0.0, 0.02}, {0.055, 0.075}, {0.11, 0.13}, {0.165, 0.185}});
  CHECK(transverse_blockage(flush, 0.2) == Approx(0.4));
  CHECK_REFUSED(with(kValid, "baffles_y_m = [[0.05, 0.08], [0.12, 0.15]]",
                     "slit_width_m = 0.035\nbaffle_width_m = 0.02\noffset_m = -0.01"),
                "baffle_row[0].offset_m", "must not be negative");
  CHECK_REFUSED(with(kValid, "baffles_y_m = [[0.05, 0.08], [0.12, 0.15]]", "slit_width_m = 0\nbaffle_width_m = 0.02"),
                "baffle_row[0].slit_width_m", "must be positive");
}

TEST_CASE("the shipped scenes parse and compile to what they describe", "[scene][shipped]") {
  SECTION("demo.toml") {
    const Scene s = load_scene(scene_path("demo.toml"));
    const Model m = compile_model(s);
    CHECK(m.grain_count() == 2000);
    REQUIRE(s.baffle_rows.size() == 2);
    // row 0 explicit, row 1 from slit/baffle widths: both EXB-like, Tb = 30 %
    REQUIRE(m.transverse_blockage.size() == 2);
    CHECK(m.transverse_blockage[0] == Approx(0.30).margin(1e-5));
    CHECK(m.transverse_blockage[1] == Approx(0.30).margin(1e-9));
    REQUIRE(s.baffle_rows[1].baffles_y_m.size() == 3);
    CHECK(s.baffle_rows[1].baffles_y_m[1].first == Approx(0.09));
    CHECK(s.baffle_rows[1].baffles_y_m[1].second == Approx(0.11));
    const double t = clamped_contact_duration_s(1e5, 0.5 * sphere_mass(0.008, 2650), zeta_for_restitution(0.5));
    CHECK(m.contact_duration_min_s == Approx(t).epsilon(1e-12));
    CHECK(m.dt_s == Approx(m.contact_duration_min_s / 20).epsilon(1e-12));
    CHECK(m.dt_s < m.dt_stability_limit_s);
    CHECK(m.barrier_wall() >= 0);
  }
  SECTION("ex.toml") {
    const Scene s = load_scene(scene_path("ex.toml"));
    CHECK(s.contact.damping == DampingMode::FixedGamma);
    const Model m = compile_model(s);
    CHECK(m.grain_count() == 10000);
    CHECK(m.dt_s == 4.0e-6);
    CHECK(m.dt_s < m.dt_stability_limit_s);
    double mass = 0;
    for (const auto& g : m.grains) mass += g.count * sphere_mass(g.diameter_m, 2650);
    CHECK(mass == Approx(13.33).margin(0.01));  // the comment's 13.33 kg, equal mass fractions
    for (const auto& g : m.grains) CHECK(g.count * sphere_mass(g.diameter_m, 2650) == Approx(mass / 3).epsilon(0.01));
    // fixed gamma: the shortest contact is the grain-grain one of the lightest grains
    const double m_eff = 0.5 * sphere_mass(0.009, 2650);
    const double zeta = 16360 / (2 * std::sqrt(1e6 / m_eff));
    CHECK(m.contact_duration_min_s == Approx(clamped_contact_duration_s(1e6, m_eff, zeta)).epsilon(1e-12));
    CHECK(m.transverse_blockage.empty());
    CHECK(m.outlet_x_m == 5.3);
  }
  SECTION("paper-table1.toml (compiled only: 65,000 grains)") {
    const Scene s = load_scene(scene_path("paper-table1.toml"));
    const Model m = compile_model(s);
    CHECK(m.grain_count() == 65000);
    CHECK(m.initial == InitialKind::Block);
    CHECK(m.release_velocity_m_s == 2.7);
    CHECK(m.periodic.y);
    CHECK(m.periodic.y_len_m == 0.2);
    REQUIRE(m.transverse_blockage.size() == 2);
    CHECK(m.transverse_blockage[0] == Approx(0.30).margin(1e-5));
    CHECK(m.transverse_blockage[1] == Approx(0.30).margin(1e-9));
    CHECK(m.dt_s == Approx(m.contact_duration_min_s / 20).epsilon(1e-12));
    CHECK(m.dt_s == Approx(1.264e-7).epsilon(1e-3));
    CHECK(s.baffle_rows[1].baffles_y_m.size() == 3);
  }
}
