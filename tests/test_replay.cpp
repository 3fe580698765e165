// flume replay: the scene built from a lab test, and a twin experiment with a known truth: a
// test emulated with one seed and parameter set, replayed with the very same, agrees to zero.
#include <catch2/catch.hpp>

#include <filesystem>
#include <fstream>

#include "data/compare.hpp"
#include "data/instrument_io.hpp"
#include "data/replay_scene.hpp"
#include "sensors/declarations.hpp"
#include "sim/model.hpp"
#include "tools/replay.hpp"
#include "tools/runner.hpp"
#include "support.hpp"

using namespace flume;
namespace fs = std::filesystem;

namespace {

const std::string kFixture = std::string(FLUME_SOURCE_DIR) + "/tests/fixtures/replay-small";
const std::string kShared = std::string(FLUME_SOURCE_DIR) + "/../shared/lab-examples";

std::string slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  REQUIRE(in);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

fs::path temp_dir(const std::string& name) {
  fs::path d = test::scratch_dir() / name;
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

}  // namespace

TEST_CASE("the replay scene of EX with its reference-run.toml is the scene LIGGGHTS ran", "[replay][scene]") {
  const std::string test = slurp(kShared + "/EX/test.toml"), params = slurp(kShared + "/EX/reference-run.toml");
  const Scene s = parse_scene(replay_scene_text(parse_lab_test(test, "EX/test.toml"), params, "EX/reference-run.toml", 4, 1.0), "ex");
  const Scene ex = load_scene(std::string(FLUME_SOURCE_DIR) + "/data/scenes/ex.toml");  // written by hand from it
  CHECK(s.material.counts == ex.material.counts);
  CHECK(s.material.diameters_m == ex.material.diameters_m);
  CHECK(s.contact.gamma_n_particle_per_s == ex.contact.gamma_n_particle_per_s);
  CHECK(s.contact.gamma_n_wall_per_s == ex.contact.gamma_n_wall_per_s);
  CHECK(s.contact.kn_n_per_m == ex.contact.kn_n_per_m);
  CHECK(s.contact.friction_wall == ex.contact.friction_wall);
  CHECK(s.time.dt_s == ex.time.dt_s);
  CHECK(s.gate->lift_duration_s == ex.gate->lift_duration_s);
  CHECK(s.initial.settle_s == ex.initial.settle_s);
  CHECK(s.run.duration_s == Approx(ex.run.duration_s));  // from [procedure]: longer than the 1.0 s offered
  CHECK(s.run.seed == 4);
  CHECK(s.flume.inclination_deg == ex.flume.inclination_deg);
  // ex.toml declares EX's instruments itself: the same logger, cells and lasers as test.toml.
  const InstrumentSet mine = parse_instruments(ex.text, ex.source, true);
  const InstrumentSet lab = parse_lab_test(test, "EX/test.toml").instruments;
  CHECK(mine.logger.rate_hz == lab.logger.rate_hz);
  CHECK(mine.logger.release_time_s == lab.logger.release_time_s);
  REQUIRE(mine.photo.size() == lab.photo.size());
  for (std::size_t k = 0; k < lab.photo.size(); ++k) {
    const PhotoDecl &a = mine.photo[k], &b = lab.photo[k];
    CHECK((a.id == b.id && a.column == b.column && a.x_m == b.x_m && a.y_m == b.y_m));
    CHECK((a.aperture_m == b.aperture_m && a.shading_half_width_m == b.shading_half_width_m));
    const PhotoCircuit &p = a.circuit, &q = b.circuit;
    CHECK((p.tau_to_light_s == q.tau_to_light_s && p.tau_to_dark_s == q.tau_to_dark_s && p.noise_v == q.noise_v));
    CHECK((p.supply_v == q.supply_v && p.fixed_resistor_ohm == q.fixed_resistor_ohm && p.cell_gamma == q.cell_gamma));
    CHECK((p.illuminance_open_lux == q.illuminance_open_lux && p.illuminance_covered_lux == q.illuminance_covered_lux));
    CHECK((p.cell_ohm_at_10_lux == q.cell_ohm_at_10_lux && p.adc_bits == q.adc_bits && p.adc_range_v == q.adc_range_v));
  }
  REQUIRE(mine.lasers.size() == lab.lasers.size());
  for (std::size_t k = 0; k < lab.lasers.size(); ++k) {
    const LaserDecl &a = mine.lasers[k], &b = lab.lasers[k];
    CHECK((a.id == b.id && a.column == b.column && a.x_m == b.x_m && a.y_m == b.y_m));
    CHECK((a.mount_distance_mm == b.mount_distance_mm && a.resolution_mm == b.resolution_mm));
    CHECK((a.update_hz == b.update_hz && a.footprint_half_width_m == b.footprint_half_width_m && a.noise_mm == b.noise_mm));
  }
  CHECK(mine.cameras.size() == 2);  // the demo's, which the export lacks
  // Without parameters: the test's own material (three sizes over its range, to its mass).
  const Scene d = parse_scene(replay_scene_text(parse_lab_test(test, "EX/test.toml"), "", "", 1, 2.0), "ex-defaults");
  REQUIRE(d.material.diameters_m.size() == 3);
  CHECK(d.material.diameters_m[1] == Approx(0.010));
  CHECK(d.contact.restitution == 0.5);
  CHECK(d.run.duration_s == 2.0);
  // EXB's baffle rows and barrier come across.
  const Scene b = parse_scene(replay_scene_text(parse_lab_test(slurp(kShared + "/EXB/test.toml"), "EXB/test.toml"),
                                                slurp(kShared + "/EXB/reference-run.toml"), "EXB/reference-run.toml", 1, 1.5),
                              "exb");
  REQUIRE(b.baffle_rows.size() == 2);
  CHECK(b.baffle_rows[1].baffles_y_m.size() == 3);
  REQUIRE(b.barrier);
  CHECK(b.barrier->x_m == 2.0);
}

TEST_CASE("parameter files with a law this engine lacks are refused", "[replay][scene]") {
  const std::string test = slurp(kFixture + "/test.toml");
  CHECK_THROWS_WITH(replay_scene_text(parse_lab_test(test, "t"), "[contact]\nkn_n_per_m = 1e5\nrolling_friction = 0.1\n", "p.toml", 1, 1),
                    Catch::Contains("'contact.rolling_friction'") && Catch::Contains("no rolling friction"));
  CHECK_THROWS_WITH(replay_scene_text(parse_lab_test(test, "t"), "[contact]\nkn_n_per_m = 1e5\nfriction = 0.1\n", "p.toml", 1, 1),
                    Catch::Contains("'contact.friction'") && Catch::Contains("unknown key"));
  CHECK_THROWS_WITH(replay_scene_text(parse_lab_test(test, "t"), "[contact]\nkn_n_per_m = 1e5\ngamma_n_wall_per_s = 10\n", "p.toml", 1, 1),
                    Catch::Contains("give both gammas"));
}

TEST_CASE("a test emulated with a seed and parameters, replayed with the same, agrees to zero", "[replay][twin]") {
  // Make the "logged" test: the fixture's set-up run once with seed 7.
  const std::string params = kFixture + "/params.toml";
  TestFile test;
  test.origin = "measured";
  test.test = load_lab_test(kFixture + "/test.toml");
  const fs::path made = temp_dir("made");
  RunOptions ro;
  ro.output = (made / "logged.h5").string();
  ro.progress = false;
  ro.instruments = test.test.instruments;
  const std::string text = replay_scene_text(test.test, slurp(params), params, 7, 1.0);
  REQUIRE(run_scene(parse_scene(text, "made"), ro) == kOk);
  {
    h5::File f = h5::File::open(ro.output, false);
    test.instruments = read_instruments(f.root().open_group("instruments"));
  }
  ReplayOptions o;
  o.out_dir = temp_dir("same").string();
  o.params_path = params;
  o.seeds = 1;
  o.first_seed = 7;
  o.progress = false;
  const ReplayResult same = replay(test, o);
  REQUIRE(same.exit_code == kOk);
  const Comparison& c = same.comparison;
  REQUIRE(c.cells.size() == 2);  // the flow reached both cells
  for (const auto& a : c.cells) CHECK(a.error_pct == 0.0);
  CHECK(c.arrival_rms_pct == 0.0);
  REQUIRE(c.lasers.size() == 1);
  CHECK(c.lasers[0].rmse_mm == 0.0);
  CHECK(c.lasers[0].logged_max_mm > 5.0);  // the laser saw the flow
  REQUIRE(c.load);
  CHECK(c.load->error_pct == 0.0);
  CHECK(c.load->logged_n > 0.1);
  for (const char* f : {"summary.json", "report.html", "emulated/seed-7.h5"}) CHECK(fs::exists(fs::path(o.out_dir) / f));
  // The emulated test is itself a test file: replayed with its own seed and parameters, zero again.
  const TestFile emulated = read_test_file(o.out_dir + "/emulated/seed-7.h5");
  CHECK(emulated.origin == "emulated");
  CHECK(emulated.scene_text.find("seed = 7") != std::string::npos);
  ReplayOptions o2 = o;
  o2.out_dir = temp_dir("of-emulated").string();
  const ReplayResult twice = replay(emulated, o2);
  REQUIRE(twice.exit_code == kOk);
  CHECK(twice.comparison.arrival_rms_pct == 0.0);
  CHECK(twice.comparison.lasers[0].rmse_mm == 0.0);
  const std::string summary = slurp(o.out_dir + "/summary.json");
  for (const char* key : {"arrival_error_pct", "arrival_error_rms_pct", "arrival_error_max_pct", "arrival_spread_pct",
                          "depth_rmse_mm", "force_peak_error_pct", "runtime_s"})
    CHECK_THAT(summary, Catch::Contains(std::string("\"") + key + "\""));

  SECTION("another seed gives another packing: the errors are no longer zero, and a rerun reuses the members") {
    o.out_dir = temp_dir("other").string();
    o.seeds = 2;
    o.first_seed = 8;
    const ReplayResult other = replay(test, o);
    REQUIRE(other.exit_code == kOk);
    CHECK(other.comparison.arrival_rms_pct > 0.0);
    CHECK(other.comparison.cells[0].spread_pct > 0.0);
    const ReplayResult again = replay(test, o);  // both members are found finished and reused
    CHECK(again.comparison.arrival_rms_pct == other.comparison.arrival_rms_pct);
    CHECK(again.runtime_s < 0.5 * other.runtime_s);
  }
}
