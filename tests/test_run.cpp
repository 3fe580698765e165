// Whole runs: determinism (same scene, seed and threads -> the same bits; here also across
// thread counts), interruption and resume (bit-identical to an uninterrupted run), the run
// file's contents, and divergence handling.
#include <catch2/catch.hpp>
#include <omp.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <regex>

#include "data/h5.hpp"
#include "data/instrument_io.hpp"
#include "sim/fill.hpp"
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>

#include "tools/render.hpp"
#include "tools/runner.hpp"
#include "support.hpp"

using namespace flume;
namespace fs = std::filesystem;

namespace {

// A small container release: 300 grains, reduced stiffness, a baffle and a barrier.
std::string small_scene(int seed, double dt_s = 0) {
  std::string s = R"(
[flume]
length_m = 0.6
width_m = 0.1
inclination_deg = 30.0
[container]
back_wall_x_m = -0.1
[gate]
height_m = 0.15
lift_speed_m_s = 2.0
[[baffle_row]]
x_m = 0.25
length_m = 0.02
height_m = 0.03
baffles_y_m = [[0.04, 0.06]]
[barrier]
x_m = 0.45
height_m = 0.1
[material]
diameters_m = [0.008, 0.01]
count = 300
density_kg_m3 = 2650
[contact]
kn_n_per_m = 5.0e4
restitution = 0.5
friction_particle = 0.5
friction_wall = 0.3
[initial]
kind = "container"
settle_s = 0.1
[run]
duration_s = 0.4
snapshot_hz = 50
energy_hz = 100
checkpoint_every_s = 0.05
)";
  s += "seed = " + std::to_string(seed) + "\n";
  if (dt_s > 0) s += "[time]\ndt_s = " + std::to_string(dt_s) + "\n";
  s += R"(
[logger]
rate_hz = 2000
[[sensor]]
id = "P1"
kind = "photo"
x_m = 0.2
y_m = 0.05
[[sensor]]
id = "L1"
kind = "laser"
x_m = 0.35
y_m = 0.05
[[sensor]]
id = "F1"
kind = "load"
x_m = 0.45
y_m = 0.05
)";
  return s;
}

struct Final {
  std::vector<Vec3> x, v;
  std::vector<std::uint32_t> id;
  std::vector<double> barrier;
  std::string status;
  std::vector<std::vector<double>> instruments;  // values, then truth, of each
};

Final read_final(const std::string& path) {
  h5::File f = h5::File::open(path, false);
  h5::Group snaps = f.root().open_group("snapshots");
  auto names = snaps.children();
  h5::Group last = snaps.open_group(names.back());
  Final out{last.read_vec3("position_m"), last.read_vec3("velocity_m_s"), last.read_uint32("id"),
            f.root().open_group("series").open_group("barrier").read_doubles("force_normal_n"),
            f.root().attr_text("status"), {}};
  if (f.root().has("instruments"))
    for (const InstrumentRecord& r : read_instruments(f.root().open_group("instruments"))) {
      out.instruments.push_back(r.values);
      for (const auto& [name, v] : r.truth) out.instruments.push_back(v);
    }
  return out;
}

bool same_bits(const std::vector<std::vector<double>>& a, const std::vector<std::vector<double>>& b) {
  if (a.size() != b.size()) return false;
  for (std::size_t k = 0; k < a.size(); ++k)
    if (!test::same_bits(a[k], b[k])) return false;
  return true;
}

std::string temp_path(const std::string& name) {
  return (test::scratch_dir() / name).string();
}

int run_text(const std::string& text, const std::string& out, int threads, std::int64_t stop = -1, bool resume = false,
             FrameFormat frames = FrameFormat::jpeg) {
  RunOptions o;
  o.frames = frames;
  o.output = out;
  o.threads = threads;
  o.progress = false;
  o.stop_after_steps = stop;
  o.resume = resume;
  return run_scene(parse_scene(text, "small"), o);
}

}  // namespace

TEST_CASE("the same scene, seed and threads give bit-identical runs", "[run][determinism]") {
  const int threads = omp_get_max_threads();
  REQUIRE(run_text(small_scene(3), temp_path("a.h5"), threads) == kOk);
  REQUIRE(run_text(small_scene(3), temp_path("b.h5"), threads) == kOk);
  Final a = read_final(temp_path("a.h5")), b = read_final(temp_path("b.h5"));
  CHECK(a.status == "complete");
  REQUIRE(a.x.size() == b.x.size());
  CHECK(a.x == b.x);
  CHECK(a.v == b.v);
  CHECK(a.barrier == b.barrier);
  CHECK(same_bits(a.instruments, b.instruments));
  // The barrier was really hit, so the comparison covers contacts with walls and grains.
  CHECK(*std::max_element(a.barrier.begin(), a.barrier.end()) > 0);

  SECTION("and so does one thread: the lists and sums do not depend on the thread count") {
    REQUIRE(run_text(small_scene(3), temp_path("c.h5"), 1) == kOk);
    Final c = read_final(temp_path("c.h5"));
    CHECK(c.x == a.x);
    omp_set_num_threads(threads);
  }
  SECTION("another seed gives another packing and another run") {
    REQUIRE(run_text(small_scene(4), temp_path("d.h5"), threads) == kOk);
    CHECK(read_final(temp_path("d.h5")).x != a.x);
  }
}

TEST_CASE("an interrupted run resumes to the same bits", "[run][resume]") {
  const std::string full = temp_path("full.h5"), cut = temp_path("cut.h5");
  REQUIRE(run_text(small_scene(5), full, 2) == kOk);
  // Stop between two checkpoints, as a Ctrl-C would; the partial file and checkpoint remain.
  fs::remove(cut);
  REQUIRE(run_text(small_scene(5), cut, 2, 30000) == kInterrupted);
  CHECK(!fs::exists(cut));
  CHECK(fs::exists(cut + ".partial"));
  CHECK(fs::exists(checkpoint_path(cut)));
  // The checkpoint lies after the start and before the end, so a resume has steps to skip.
  const std::int64_t total = compile_model(parse_scene(small_scene(5), "small")).total_steps();
  const std::int64_t from = h5::File::open(checkpoint_path(cut), false).root().attr_int("step");
  CHECK(from > 0);
  CHECK(from <= 30000);
  CHECK(from < total);
  REQUIRE(run_text(small_scene(5), cut, 2, -1, true) == kOk);
  Final a = read_final(full), b = read_final(cut);
  CHECK(a.x == b.x);
  CHECK(a.v == b.v);
  CHECK(a.barrier == b.barrier);
  CHECK(same_bits(a.instruments, b.instruments));  // the recorded truth is checkpointed; the noise is counter-based
  CHECK(!fs::exists(checkpoint_path(cut)));
  // Runs are deterministic, so the same bits alone would not tell a resume from a rerun: the
  // resumed session took only the steps after the checkpoint.
  CHECK(h5::File::open(full, false).root().attr_int("dem_steps") == total);
  CHECK(h5::File::open(cut, false).root().attr_int("dem_steps") == total - from);

  SECTION("a checkpoint of another scene is refused") {
    REQUIRE(run_text(small_scene(5), cut, 2, 30000) == kInterrupted);
    CHECK_THROWS_WITH(run_text(small_scene(6), cut, 2, -1, true), Catch::Contains("another scene"));
  }
  SECTION("a damaged checkpoint, or a file that is none, is refused with what is wrong with it") {
    REQUIRE(run_text(small_scene(5), cut, 2, 30000) == kInterrupted);
    const std::string ckpt = checkpoint_path(cut), pristine = temp_path("pristine.ckpt");
    fs::copy_file(ckpt, pristine, fs::copy_options::overwrite_existing);
    auto refused = [&](const std::string& what) {
      CHECK_THROWS_AS(run_text(small_scene(5), cut, 2, -1, true), h5::H5Error);
      CHECK_THROWS_WITH(run_text(small_scene(5), cut, 2, -1, true), Catch::Contains(ckpt + ": " + what));
    };
    {  // a pair that names no grain is not indexed out of bounds
      h5::File f = h5::File::open(ckpt, true);
      const h5::Group pairs = f.root().open_group("pairs");
      std::vector<std::int64_t> j = pairs.read_int64("j");
      REQUIRE(!j.empty());
      j.back() = 1 << 20;  // no such grain
      pairs.remove("j");
      pairs.write("j", j);
    }
    refused("damaged checkpoint: pair");
    CHECK_THROWS_WITH(run_text(small_scene(5), cut, 2, -1, true), Catch::Contains("names no pair of grains"));
    // Series that disagree in length: a truth shorter than its clock used to be read out of bounds,
    // a barrier load shorter than its time went into a "complete" run file.
    const std::pair<const char*, std::size_t> shortened[] = {
        {"truth_values", 0}, {"truth_values", 5}, {"barrier_normal_n", 10}, {"barrier_dynamic_n", 10}, {"elastic_j", 3}};
    for (const auto& [name, n] : shortened) {
      INFO(name << " cut to " << n);
      fs::copy_file(pristine, ckpt, fs::copy_options::overwrite_existing);
      {
        h5::File f = h5::File::open(ckpt, true);
        const h5::Group series = f.root().open_group("series");
        std::vector<double> v = series.read_doubles(name);
        REQUIRE(v.size() > n);
        v.resize(n);
        series.remove(name);
        series.write(name, v);
      }
      refused("damaged checkpoint: /series/" + std::string(name) + " holds " + std::to_string(n) + " values, not ");
    }
    // Another version's checkpoint, and a file that is none (a run file in its place, or given to
    // `flume bench dem --bed`), are told apart; what to do is left to the caller.
    fs::copy_file(pristine, ckpt, fs::copy_options::overwrite_existing);
    h5::File::open(ckpt, true).root().attr("checkpoint_format", std::int64_t(2));
    refused("a checkpoint of another version of flume-twin (format 2;");
    fs::copy_file(full, ckpt, fs::copy_options::overwrite_existing);
    refused("not a flume-twin checkpoint");
    CHECK_THROWS_WITH(run_text(small_scene(5), cut, 2, -1, true), !Catch::Contains("another version"));
  }
}

TEST_CASE("a run's camera frames, and a saved run re-rendered from its snapshots", "[run][camera]") {
  // The small scene with a side camera at 100 fps; with dt = 1e-5 s the snapshots (50 Hz) fall on
  // the very steps of every second frame.
  const std::string text = small_scene(2, 1e-5) + R"(
[[camera]]
id = "side"
fps = 100
width_px = 160
height_px = 120
exposure_s = 0.001
fx_px = 150
fy_px = 150
cx_px = 80
cy_px = 60
rvec = [1.5707963, 0.0, 0.0]
tvec_m = [-0.25, 0.05, 0.6]
)";
  const std::string out = temp_path("cam.h5");
  fs::remove_all(out + ".frames");
  REQUIRE(run_text(text, out, 2, -1, false, FrameFormat::png) == kOk);
  const fs::path frames = out + ".frames";
  CHECK(fs::exists(frames / "side.avi"));
  CHECK(fs::exists(frames / "side" / "000040.png"));  // 0.4 s at 100 fps: frames 0..40
  CHECK(!fs::exists(frames / "side" / "000041.png"));
  h5::File f = h5::File::open(out, false);
  const InstrumentRecord cam = read_instrument(f.root().open_group("instruments"), "side");
  CHECK(cam.kind == "camera");
  CHECK(cam.time_s.size() == 41);
  REQUIRE(cam.truth.size() == 2);
  const auto coverage = std::find_if(cam.truth.begin(), cam.truth.end(), [](auto& t) { return t.first == "coverage"; });
  REQUIRE(coverage != cam.truth.end());
  CHECK(coverage->second.size() == 41 * 8 * 10);  // (frames, 120 / 16 -> 8, 160 / 16 -> 10)

  const fs::path again = test::scratch_dir() / "rendered";
  fs::remove_all(again);
  const int n = render_run(out, "side", again.string(), FrameFormat::png);
  CHECK(n == 26);  // one per snapshot: settling (6) and after the release (20)
  // The snapshot at t = 0.2 s (the 16th) is the run's own frame 20, pixel for pixel.
  const cv::Mat a = cv::imread((frames / "side" / "000020.png").string()), b = cv::imread((again / "side" / "000015.png").string());
  REQUIRE(!a.empty());
  REQUIRE(a.size() == b.size());
  CHECK(cv::norm(a, b, cv::NORM_INF) == 0);
  CHECK_THROWS_WITH(render_run(out, "top", again.string()), Catch::Contains("no camera \"top\""));

  // The default: JPEG frames, and the MJPG video made of them without re-encoding. A fresh run
  // first removes what an earlier run left under its name.
  const std::string jout = temp_path("cam-jpeg.h5");
  const fs::path jframes = jout + ".frames";
  fs::create_directories(jframes / "side");
  for (const char* stale : {"000041.jpg", "000099.png"}) std::ofstream(jframes / "side" / stale) << "stale";
  REQUIRE(run_text(text, jout, 2) == kOk);
  CHECK(!fs::exists(jframes / "side" / "000041.jpg"));
  CHECK(!fs::exists(jframes / "side" / "000099.png"));
  std::vector<cv::Mat> jpegs;
  double worst_psnr_db = 1e9;
  for (int k = 0; k <= 40; ++k) {
    char name[16];
    std::snprintf(name, sizeof name, "%06d", k);
    jpegs.push_back(cv::imread((jframes / "side" / (std::string(name) + ".jpg")).string()));
    const cv::Mat lossless = cv::imread((frames / "side" / (std::string(name) + ".png")).string());
    REQUIRE(!jpegs.back().empty());
    REQUIRE(jpegs.back().size() == lossless.size());
    worst_psnr_db = std::min(worst_psnr_db, cv::PSNR(jpegs.back(), lossless));
  }
  CHECK(worst_psnr_db > 38.0);  // quality 95; the same frames as the lossless run's
  // OpenCV's own MJPG reader decodes the AVI's chunks as imread decodes the JPEG files: bit for
  // bit. FFmpeg, when OpenCV has it, must read the same 41 frames at 100 fps (its JPEG decoder
  // rounds differently, hence PSNR rather than equality).
  cv::VideoCapture own((jframes / "side.avi").string(), cv::CAP_OPENCV_MJPEG);
  REQUIRE(own.isOpened());
  CHECK(own.get(cv::CAP_PROP_FPS) == Approx(100.0));
  CHECK(own.get(cv::CAP_PROP_FRAME_WIDTH) == 160);
  CHECK(own.get(cv::CAP_PROP_FRAME_HEIGHT) == 120);
  cv::Mat image;
  std::size_t read = 0;
  while (own.read(image)) {
    REQUIRE(read < jpegs.size());
    CHECK(cv::norm(image, jpegs[read], cv::NORM_INF) == 0);
    ++read;
  }
  CHECK(read == jpegs.size());
  cv::VideoCapture ffmpeg((jframes / "side.avi").string(), cv::CAP_FFMPEG);
  if (ffmpeg.isOpened()) {
    CHECK(ffmpeg.get(cv::CAP_PROP_FPS) == Approx(100.0));
    for (read = 0; ffmpeg.read(image); ++read) {
      REQUIRE(read < jpegs.size());
      CHECK(cv::PSNR(image, jpegs[read]) > 40.0);
    }
    CHECK(read == jpegs.size());
  }

  // Interrupted at t = 0.225 s, past the checkpoint at 0.2 s, and resumed: the run rewrites frames
  // 21 and 22 and makes the same frames and video as the uninterrupted run. It keeps its format.
  const std::string cut = temp_path("cam-cut.h5");
  REQUIRE(run_text(text, cut, 2, 32500) == kInterrupted);
  REQUIRE(fs::exists(fs::path(cut + ".frames") / "side" / "000022.jpg"));
  CHECK_THROWS_WITH(run_text(text, cut, 2, -1, true, FrameFormat::png), Catch::Contains("resume it with --frames jpeg"));
  REQUIRE(run_text(text, cut, 2, -1, true) == kOk);
  auto bytes = [](const fs::path& p) {
    std::ifstream in(p, std::ios::binary);
    return std::string((std::istreambuf_iterator<char>(in)), {});
  };
  for (int k = 0; k <= 40; ++k) {
    char name[16];
    std::snprintf(name, sizeof name, "%06d.jpg", k);
    const std::string a = bytes(jframes / "side" / name), b = bytes(fs::path(cut + ".frames") / "side" / name);
    INFO(name);
    CHECK((!a.empty() && a == b));
  }
  CHECK(bytes(fs::path(cut + ".frames") / "side.avi") == bytes(jframes / "side.avi"));
  // A run begun without frame files cannot go on with them (its video would lack the first).
  const std::string bare = temp_path("cam-none.h5");
  REQUIRE(run_text(text, bare, 2, 32500, false, FrameFormat::none) == kInterrupted);
  CHECK(!fs::exists(fs::path(bare + ".frames") / "side"));
  CHECK_THROWS_WITH(run_text(text, bare, 2, -1, true), Catch::Contains("resume it with --frames none"));
}

TEST_CASE("the run file holds the scene, snapshots and series", "[run][output]") {
  const std::string out = temp_path("o.h5");
  REQUIRE(run_text(small_scene(1), out, 2) == kOk);
  h5::File f = h5::File::open(out, false);
  CHECK(f.root().open_group("scene").read_text("text") == small_scene(1));
  // 0.1 s settling + 0.4 s at 50 Hz = 25 frames, plus the initial frame
  CHECK(f.root().open_group("snapshots").children().size() == 26);
  h5::Group e = f.root().open_group("series").open_group("energy");
  const Model m = compile_model(parse_scene(small_scene(1), "small"));
  const std::int64_t every = std::llround(1.0 / (100.0 * m.dt_s));
  CHECK(std::int64_t(e.read_doubles("time_s").size()) == m.total_steps() / every);
  h5::Group b = f.root().open_group("series").open_group("barrier");
  CHECK(std::int64_t(b.read_doubles("force_normal_n").size()) == m.run_steps + 1);  // t = 0 included
  // Every dataset the XDMF sidecar points ParaView to exists, with the size it states.
  std::ifstream xmf(fs::path(out).replace_extension(".xmf"));
  REQUIRE(xmf);
  const std::string text((std::istreambuf_iterator<char>(xmf)), std::istreambuf_iterator<char>());
  const std::regex item(R"re(<DataItem Dimensions="(\d+)( 3)?"[^>]*>o\.h5:(/snapshots/(\d+)/(\w+))</DataItem>)re");
  int items = 0;
  for (auto it = std::sregex_iterator(text.begin(), text.end(), item); it != std::sregex_iterator(); ++it, ++items) {
    const auto& m = *it;
    h5::Group g = f.root().open_group("snapshots").open_group(m[4]);
    const std::size_t n = m[2].matched ? g.read_vec3(m[5]).size() : (m[5] == "id" ? g.read_uint32("id").size() : g.read_doubles(m[5]).size());
    CHECK(n == std::stoul(m[1]));
  }
  CHECK(items == 26 * 5);
  // One group per instrument: time on the logger clock, values, unit, declaration and truth.
  const std::vector<InstrumentRecord> inst = read_instruments(f.root().open_group("instruments"));
  REQUIRE(inst.size() == 3);
  for (const InstrumentRecord& r : inst) {
    INFO(r.id);
    CHECK(r.time_s.size() == std::size_t(std::llround(0.4 * 2000)) + 1);
    CHECK(r.values.size() == r.time_s.size());
    CHECK(r.time_s[1] == 1.0 / 2000);
    CHECK(r.unit == (r.kind == "photo" ? "V" : r.kind == "laser" ? "mm" : "N"));
    CHECK_THAT(r.declaration, Catch::Contains("id = '" + r.id + "'"));
    REQUIRE(!r.truth.empty());
    for (const auto& [name, v] : r.truth) CHECK(v.size() == r.time_s.size());
  }
  // The load cell's truth is the barrier load of the series, at the logger's ticks.
  const auto cell = std::find_if(inst.begin(), inst.end(), [](auto& r) { return r.kind == "load"; });
  REQUIRE(cell != inst.end());
  REQUIRE(cell->truth[0].first == "force_normal_n");
  const std::vector<double>& load = cell->truth[0].second;
  const std::vector<double> every_step = b.read_doubles("force_normal_n");
  const std::size_t per_tick = std::size_t(std::llround(1.0 / (2000 * m.dt_s)));
  CHECK(load[100] == every_step[100 * per_tick]);

  // The dynamic load (grains at 0.1 m/s or more) is the engine's own, step for step and bit for
  // bit, and never more than the whole normal load.
  const std::vector<double> dynamic = b.read_doubles("force_dynamic_n");
  State s = make_initial_state(m);
  initialize(m, s);
  std::vector<double> engine;
  while (s.step < m.total_steps()) {
    step(m, s);
    if (s.t_s >= 0) engine.push_back(s.loads.barrier_dynamic_n);
  }
  CHECK(test::same_bits(dynamic, engine));
  REQUIRE(dynamic.size() == every_step.size());
  std::size_t above_normal = 0;
  for (std::size_t k = 0; k < dynamic.size(); ++k) above_normal += dynamic[k] > every_step[k];
  CHECK(above_normal == 0);
  CHECK(*std::max_element(dynamic.begin(), dynamic.end()) > 0);  // the barrier was hit by moving grains
}

namespace {
const char* block_scene = R"(
[flume]
length_m = 0.6
width_m = 0.06
inclination_deg = 26.0
sides = "periodic"
[[baffle_row]]
x_m = 0.35
length_m = 0.02
height_m = 0.03
baffles_y_m = [[0.0, 0.01], [0.05, 0.06]]
[material]
diameters_m = [0.005]
count = 400
density_kg_m3 = 2650
[contact]
kn_n_per_m = 2.0e4
restitution = 0.5
friction_particle = 0.7
friction_wall = 0.7
[initial]
kind = "block"
settle_s = 0.4
x_min_m = 0.05
x_max_m = 0.25
height_m = 0.05
velocity_m_s = 2.7
[run]
duration_s = 0.02
snapshot_hz = 100
)";
}  // namespace

TEST_CASE("the paper's set-up: a block released at a speed, with periodic sides", "[run][block]") {
  const Model m = compile_model(parse_scene(block_scene, "block"));
  // The two edge baffles touch the periodic boundary and get images across it.
  int images = 0;
  for (const auto& w : m.walls) images += w.name.find("_image") != std::string::npos;
  CHECK(images == 2);
  State s = make_initial_state(m);
  initialize(m, s);
  double mean_vx = 0;
  while (s.step < m.total_steps()) {
    step(m, s);
    if (s.step == m.settle_steps) {
      mean_vx = 0;
      for (const auto& v : s.velocities_m_s()) mean_vx += v.x() / double(s.size());
    }
  }
  // Settled (nearly at rest) before the release, then launched at 2.7 m/s down the channel.
  CHECK(mean_vx == Approx(2.7).margin(0.05));
  CHECK(divergence(m, s).empty());
  // Periodic sides: grains cross y = 0 and y = W and are wrapped back, none are lost.
  CHECK(s.size() == 400);
  for (const auto& x : s.x_m) CHECK((x.y() > -m.skin_m && x.y() < m.width_m + m.skin_m));
}

TEST_CASE("a run that blows up stops with a clear status and keeps its file", "[run][divergence]") {
  // The three ways a run goes wrong, planted in a valid state: divergence() must name each.
  Model m = compile_model(parse_scene(small_scene(1), "small"));
  State s = make_initial_state(m);
  initialize(m, s);
  CHECK(divergence(m, s).empty());
  s.set_velocity(7, Vec3(500, 0, 0));
  CHECK_THAT(divergence(m, s), Catch::Contains("runaway speed"));
  s.set_velocity(7, Vec3(std::nan(""), 0, 0));
  CHECK_THAT(divergence(m, s), Catch::Contains("not a number"));
  s.set_velocity(7, Vec3::Zero());
  s.x_m[7] = Vec3(0.3, 0.05, -0.05);  // deep inside the base
  CHECK_THAT(divergence(m, s), Catch::Contains("went through the wall 'base'"));
  // Out on the far side of a wall, past its box: a grain that sank through a soft contact.
  s.x_m[7] = Vec3(0.3, 0.05, -0.3);  // under the base
  CHECK_THAT(divergence(m, s), Catch::Contains("went through the wall 'base'"));
  s.x_m[7] = Vec3(0.3, 0.25, 0.01);  // beyond the right side wall (the channel is 0.1 m wide)
  CHECK_THAT(divergence(m, s), Catch::Contains("went through the wall 'right_wall'"));
  s.x_m[7] = Vec3(0.3, -0.15, 0.01);  // beyond the left one
  CHECK_THAT(divergence(m, s), Catch::Contains("went through the wall 'left_wall'"));
  s.x_m[7] = Vec3(0.3, 0.0 + 0.9 * s.r_m[7], 0.01);  // in the channel, touching the left wall: healthy
  CHECK(divergence(m, s).empty());
}

TEST_CASE("a diverging run stops, exits 3 and keeps what it wrote, marked diverged", "[run][divergence]") {
  // A release at 150 m/s is beyond any flume flow: the runner must stop at the next health check.
  std::string text = block_scene;
  text.replace(text.find("velocity_m_s = 2.7"), 18, "velocity_m_s = 150");
  const std::string out = temp_path("diverged.h5");
  REQUIRE(run_text(text, out, 2) == kDiverged);
  h5::File f = h5::File::open(out, false);
  CHECK(f.root().attr_text("status") == "diverged");
  CHECK_THAT(f.root().attr_text("message"), Catch::Contains("runaway speed"));
  CHECK(f.root().open_group("snapshots").children().size() > 1);
  CHECK(!fs::exists(out + ".partial"));
}
