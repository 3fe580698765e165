// The virtual instruments (sensors/): declarations, and each instrument against a known truth.
// - Photo cell: a row of grains crosses the cell at a known speed; the true front follows from
//   the kinematics, and the emulated signal's threshold crossing must fall within one logger
//   sample of the truth plus the cell's modelled response delay.
// - Laser: over a settled bed, the emulated depth must lie within 0.2 mm of the true surface,
//   found here independently by casting rays over the spot.
// - Load cell: frictionless grains resting on an incline against the barrier push it with
//   exactly the downslope weight, N m g sin(theta).
#include <catch2/catch.hpp>

#include <cmath>

#include "sensors/arrival.hpp"
#include "sensors/declarations.hpp"
#include "sensors/recorder.hpp"
#include "sim/fill.hpp"
#include "support.hpp"

using namespace flume;
using namespace flume::test;
using Catch::Matchers::Contains;

namespace {

const std::string kDecl = R"(
[logger]
rate_hz = 10000
adc_bits = 16
adc_range_v = 10.0
[photo]
tau_to_dark_s = 0.015
[laser]
noise_mm = 0.0
[[sensor]]
id = "P01"
kind = "photo"
x_m = 0.3
y_m = 0.1
[[sensor]]
id = "L1"
kind = "laser"
x_m = 0.6
y_m = 0.1
column = "L1_mm"
[[camera]]
id = "side"
fps = 200
width_px = 640
height_px = 480
exposure_s = 0.001
fx_px = 800
fy_px = 800
cx_px = 320
cy_px = 240
rvec = [1.5708, 0, 0]
tvec_m = [-0.5, 0.1, 1.0]
)";

std::string error_of(const std::string& text, bool strict = true) {
  try {
    parse_instruments(text, "scene.toml", strict);
  } catch (const SceneError& e) {
    return e.what();
  }
  return "";
}

// Steps a hand-made state along in time (no dynamics) and records what the instruments see.
template <class Move>
SampledChannels record(const InstrumentSet& set, const Model& m, State& s, double duration_s, double dt_s, Move move) {
  const InstrumentSampler sampler(set, m);
  SampledChannels truth = sampler.make_channels();
  for (std::int64_t k = 0; double(k) * dt_s <= duration_s; ++k) {
    s.t_s = double(k) * dt_s;
    move(s);
    sampler.observe(s, dt_s, truth);
  }
  return truth;
}

const InstrumentRecord& find(const std::vector<InstrumentRecord>& rs, const std::string& id) {
  for (const auto& r : rs)
    if (r.id == id) return r;
  FAIL("no record " << id);
  return rs.front();
}

}  // namespace

TEST_CASE("instrument declarations: defaults, overrides and the declaration kept", "[sensors][declarations]") {
  const InstrumentSet set = parse_instruments(kDecl, "scene.toml", true);
  REQUIRE(set.photo.size() == 1);
  REQUIRE(set.lasers.size() == 1);
  REQUIRE(set.cameras.size() == 1);
  const PhotoDecl& p = set.photo[0];
  CHECK(p.circuit.tau_to_dark_s == 0.015);   // declared
  CHECK(p.circuit.tau_to_light_s == 0.0028); // NORP12 default
  CHECK(p.column == "P01");                  // defaults to the id
  CHECK(set.lasers[0].column == "L1_mm");
  CHECK(set.lasers[0].noise_mm == 0.0);
  CHECK(set.lasers[0].resolution_mm == 0.2);
  CHECK(set.cameras[0].distortion == std::array<double, 5>{});
  CHECK_THAT(p.declaration, Contains("tau_to_dark_s") && Contains("P01") && !Contains("L1"));
}

TEST_CASE("bad instrument declarations are refused with the key named", "[sensors][declarations][strict]") {
  CHECK_THAT(error_of(kDecl + "[load]\nnoise = 0.1\n"), Contains("'load.noise'") && Contains("unknown key"));
  CHECK_THAT(error_of(kDecl + "[[sensor]]\nid = \"X\"\nkind = \"sonar\"\nx_m = 1\ny_m = 0.1\n"),
             Contains("'sensor[2].kind'") && Contains("unknown sensor kind \"sonar\""));
  CHECK_THAT(error_of(kDecl + "[[sensor]]\nid = \"P01\"\nkind = \"photo\"\nx_m = 1\ny_m = 0.1\n"),
             Contains("'sensor[2].id'") && Contains("declared twice"));
  CHECK_THAT(error_of(kDecl + "[[sensor]]\nid = \"P02\"\nkind = \"photo\"\nx_m = 1\n"),
             Contains("'sensor[2].y_m'") && Contains("is required"));
  CHECK_THAT(error_of(std::string(kDecl).replace(kDecl.find("rvec = [1.5708, 0, 0]"), 21, "rvec = [1.5708, 0]")),
             Contains("'camera[0].rvec'") && Contains("3 numbers"));
  CHECK_THAT(error_of(std::string(kDecl).replace(kDecl.find("exposure_s = 0.001"), 18, "exposure_s = 0.01")),
             Contains("'camera[0].exposure_s'") && Contains("frame interval"));
  CHECK_THAT(error_of(std::string(kDecl).replace(kDecl.find("tau_to_dark_s = 0.015"), 21, "tau_to_dark_s = -1")),
             Contains("'photo.tau_to_dark_s'") && Contains("positive"));
  CHECK_THAT(error_of(kDecl + "[[sensor]]\nid = \"P02\"\nkind = \"photo\"\nx_m = 1\ny_m = 0.1\ncolumn = \"L1_mm\"\n"),
             Contains("'sensor[2].column'") && Contains("two sensors"));
  // A lab export is the lab's format: an unknown key there is a warning, not an error.
  std::vector<std::string> warnings;
  parse_instruments(kDecl + "[load]\nnoise = 0.1\n", "test.toml", false, &warnings);
  REQUIRE(warnings.size() == 1);
  CHECK_THAT(warnings[0], Contains("'load.noise'"));
}

TEST_CASE("a sensor stands in the channel, a load cell on the barrier", "[sensors][declarations][strict]") {
  // Checked against the declaring file's own flume: a scene's, or a lab test's test.toml's.
  const std::string flume = "[flume]\nlength_m = 1.0\nwidth_m = 0.2\n[barrier]\nx_m = 0.9\nheight_m = 0.2\n";
  auto sensor = [](const std::string& kind, const std::string& x, const std::string& y) {
    return "[[sensor]]\nid = \"S\"\nkind = \"" + kind + "\"\nx_m = " + x + "\ny_m = " + y + "\n";
  };
  CHECK(error_of(kDecl + flume + sensor("photo", "1.0", "0.2")).empty());  // the edges are in
  CHECK(error_of(kDecl + flume + sensor("load", "0.9", "0.1")).empty());   // the barrier's face
  CHECK_THAT(error_of(kDecl + flume + sensor("photo", "5.0", "0.1")),
             Contains("scene.toml: 'sensor[2].x_m': lies outside the channel") && Contains("(got 5.000000)"));
  CHECK_THAT(error_of(kDecl + flume + sensor("photo", "0.5", "-0.1")),
             Contains("scene.toml: 'sensor[2].y_m': lies outside the channel"));
  CHECK_THAT(error_of(kDecl + flume + sensor("laser", "-0.05", "0.1")), Contains("'sensor[2].x_m': lies outside the channel"));
  CHECK_THAT(error_of(kDecl + flume + sensor("load", "0.3", "0.1")),
             Contains("'sensor[2].x_m': lies outside the barrier") && Contains("0.900000 .. 1.000000 m"));
  CHECK_THAT(error_of(kDecl + flume + sensor("photo", "5.0", "0.1"), false), Contains("'sensor[2].x_m'"));  // a lab export
  // A declaration read on its own (a run file's copy of it) has no flume to be checked against.
  CHECK(error_of(kDecl + sensor("photo", "5.0", "0.1")).empty());
}

TEST_CASE("an instrument's id is one plain name: it names an HDF5 group and a frames folder", "[sensors][declarations][strict]") {
  auto with_id = [](const std::string& old_id, const std::string& id) {
    std::string text = kDecl;
    const std::string from = "id = \"" + old_id + "\"";
    return text.replace(text.find(from), from.size(), "id = \"" + id + "\"");
  };
  for (const std::string& bad :
       std::vector<std::string>{"../../evil", "P/1", ".", "..", ".hidden", "-P1", "P 1", "\xc3\xa9", std::string(65, 'a')}) {
    INFO("id \"" << bad << "\"");
    CHECK_THAT(error_of(with_id("P01", bad)), Contains("scene.toml: 'sensor[0].id'") && Contains("is not a valid id"));
    CHECK_THAT(error_of(with_id("side", bad)), Contains("scene.toml: 'camera[0].id'") && Contains("is not a valid id"));
  }
  for (const std::string& good : std::vector<std::string>{"P02", "cam-2", "L_1", "F1.2", std::string(64, 'a')}) {
    INFO("id \"" << good << "\"");
    CHECK(error_of(with_id("P01", good)).empty());
    CHECK(error_of(with_id("side", good)).empty());
  }
}

TEST_CASE("a logger faster than the steps logs on its own clock, each tick the nearest step", "[sensors][logger]") {
  // A replay's soft contacts or explicit dt can make the steps slower than a lab's 10 kHz logger.
  // Here 3.7 kHz steps (no tick lies halfway between two): a grain rises under the laser at
  // 0.1 m/s, and every tick must be stamped k / rate_hz and hold the step nearest it.
  InstrumentSet set = parse_instruments(kDecl, "scene.toml", true);
  set.photo.clear();
  const LaserDecl& l = set.lasers[0];
  const double r = 0.005, dt = 2.7e-4, duration = 0.05, rate_hz = set.logger.rate_hz;
  REQUIRE(rate_hz * dt > 2);
  Model m = bare_model(1e5, 0.5, 0.5, r, r, 20);
  State s = state_of(m, {Vec3(l.x_m, l.y_m, 0.01)}, {r});
  auto height_m = [](double t) { return 0.01 + 0.1 * t; };
  const SampledChannels truth =
      record(set, m, s, duration, dt, [&](State& st) { st.x_m[0] = Vec3(l.x_m, l.y_m, height_m(st.t_s)); });
  const double last_step_s = std::floor(duration / dt) * dt;
  REQUIRE(truth.t_s.size() == std::size_t(std::floor((last_step_s + 0.5 * dt) * rate_hz)) + 1);
  const std::vector<double>& surface = truth.channel("L1/surface_m");
  for (std::size_t k = 0; k < truth.t_s.size(); ++k) {
    const double tick_s = double(k) / rate_hz, nearest_step_s = std::round(tick_s / dt) * dt;
    INFO("tick " << k);
    CHECK(truth.t_s[k] == tick_s);
    CHECK(surface[k] == Approx(height_m(nearest_step_s) + r).margin(1e-12));
  }
  // The record holds rate_hz x duration samples whatever the step: a rate beyond any logger's is refused.
  CHECK_THAT(error_of(std::string(kDecl).replace(kDecl.find("rate_hz = 10000"), 15, "rate_hz = 1e13")),
             Contains("'logger.rate_hz'") && Contains("at most 1e6 Hz"));
  CHECK(error_of(std::string(kDecl).replace(kDecl.find("rate_hz = 10000"), 15, "rate_hz = 1e6")).empty());
}

TEST_CASE("a photo cell's crossing is the true front plus its modelled response delay", "[sensors][photo]") {
  // A solid front: rows of 10 mm grains across the whole window, advancing at 1.2 m/s. Under the
  // lab's rule (dark while a centre lies within 7.5 mm) the front reaches the cell when the
  // leading centre is 7.5 mm upstream of it.
  const double r = 0.005, speed = 1.2, x_cell = 0.3, hw = 0.0075, x0 = 0.2;
  for (auto [tau_dark, noise_v] : {std::pair{0.015, 0.0}, {0.048, 0.0}, {0.015, 0.003}, {0.048, 0.003}}) {
    InstrumentSet set = parse_instruments(kDecl, "scene.toml", true);
    set.photo[0].shading_half_width_m = hw;
    PhotoCircuit& c = set.photo[0].circuit;
    c.tau_to_dark_s = tau_dark;
    c.noise_v = noise_v;
    set.lasers.clear();
    Model m = bare_model(1e5, 0.5, 0.5, r, r, 20);
    std::vector<Vec3> x;
    std::vector<double> radii;
    for (int i = 0; i < 40; ++i)
      for (int j = 0; j < 3; ++j) x.emplace_back(x0 - 2 * r * i, 0.09 + 2 * r * j, r), radii.push_back(r);
    State s = state_of(m, x, radii);
    const std::vector<Vec3> start = s.x_m;
    const double dt = 1e-6;  // the "DEM" step: the logger ticks every 100 of them
    const SampledChannels truth = record(set, m, s, 0.3, dt, [&](State& st) {
      for (std::size_t p = 0; p < st.size(); ++p) st.x_m[p] = start[p] + Vec3(speed * st.t_s, 0, 0);
    });
    const auto records = emulate(set, truth, 1);
    const InstrumentRecord& rec = find(records, "P01");
    const double front_true_s = (x_cell - hw - x0) / speed;
    const double sample_s = 1.0 / set.logger.rate_hz;
    double front_recorded_s = 0;
    for (const auto& [name, v] : rec.truth_values)
      if (name == "front_arrival_s") front_recorded_s = v;
    const PhotoArrival a = photo_arrival(c, rec.time_s, rec.values);
    // Noise moves the crossing by about noise / slope: allow 4 sigma of it (tests/support.hpp).
    const double jitter_s = crossing_jitter_s(c);
    INFO("tau_dark " << tau_dark << ", noise " << noise_v << " V: true front " << front_true_s << " s, recorded "
                     << front_recorded_s << " s, crossing " << a.crossing_s << " s, delay " << a.delay_s
                     << " s, noise jitter allowed " << jitter_s << " s");
    CHECK(std::abs(front_recorded_s - front_true_s) <= sample_s);
    CHECK(std::abs(a.crossing_s - (front_recorded_s + a.delay_s)) <= sample_s + jitter_s);
    CHECK(std::abs(a.front_s - front_true_s) <= sample_s + jitter_s + 1e-12);
  }
}

TEST_CASE("a lone grain bouncing over a photo cell is not taken for the front", "[sensors][photo]") {
  InstrumentSet set = parse_instruments(kDecl, "scene.toml", true);
  set.photo[0].shading_half_width_m = 0.0075;
  set.lasers.clear();
  const double r = 0.005;
  Model m = bare_model(1e5, 0.5, 0.5, r, r, 20);
  State s = state_of(m, {Vec3(0.25, 0.1, r)}, {r});
  // It crosses the cell at 3 m/s (5 ms over the 15 mm shading zone), hops back, and crosses again.
  const SampledChannels truth = record(set, m, s, 0.2, 1e-5, [&](State& st) {
    const double t = st.t_s, x = t < 0.1 ? 0.25 + 3.0 * t : 0.55 - 3.0 * (t - 0.1);
    st.x_m[0] = Vec3(x, 0.1, r);
  });
  const InstrumentRecord rec = emulate(set, truth, 1).front();
  const PhotoArrival a = photo_arrival(set.photo[0].circuit, rec.time_s, rec.values);
  double dark_samples = 0;
  for (double v : truth.channel("P01/shade")) dark_samples += v;
  INFO("covered for " << dark_samples / set.logger.rate_hz << " s in all");
  CHECK(dark_samples > 90);  // the grain did cover it, twice, for ~5 ms each time
  CHECK(std::isnan(a.crossing_s));
}

TEST_CASE("a photo cell's covered fraction of its window", "[sensors][photo]") {
  InstrumentSet set = parse_instruments(kDecl, "scene.toml", true);
  PhotoDecl cell = set.photo[0];  // default: the covered fraction of the 10 mm window
  REQUIRE(cell.shading_half_width_m == 0);
  Model m = bare_model(1e5, 0.5, 0.5, 0.0025, 0.008, 20);
  // A 5 mm grain centred over the window covers pi r^2 / a^2 of it; an 8 mm one all of it
  // (its disc contains the window's corners, 7.07 mm away); one beside the window nothing.
  CHECK(window_shade(cell, state_of(m, {Vec3(0.3, 0.1, 0.01)}, {0.0025})) ==
        Approx(std::numbers::pi * 0.0025 * 0.0025 / 1e-4).epsilon(0.005));
  CHECK(window_shade(cell, state_of(m, {Vec3(0.3, 0.1, 0.05)}, {0.008})) == Approx(1.0).epsilon(1e-12));
  CHECK(window_shade(cell, state_of(m, {Vec3(0.3126, 0.1, 0.01)}, {0.0025})) == 0.0);
  // Half the window: a large grain whose disc edge runs (almost straight) along the centre line.
  const double big = 0.5;
  CHECK(window_shade(cell, state_of(m, {Vec3(0.3 - big, 0.1, 0.01)}, {big})) == Approx(0.5).margin(0.01));
}

TEST_CASE("the sampler finds each cell's grains as a search of all grains would", "[sensors][photo]") {
  // The sampler bins the grains to the cells and lasers in one pass (sensors/recorder.cpp); here
  // they crowd together, their reaches (of three sizes) overlapping, some at the very same x, and
  // 4,000 random grains of two sizes lie over them. Each cell's covered fraction must equal
  // window_shade's, which searches every grain, and its count the grains within its reach; and
  // every channel must be what a sampler of that instrument alone records.
  InstrumentSet set = parse_instruments(kDecl, "scene.toml", true);
  const LaserDecl laser = set.lasers[0];
  set.lasers.clear();
  const double laser_x[] = {0.305, 0.33, 0.31}, laser_y[] = {0.1, 0.1, 0.12}, footprint[] = {0.006, 0.0, 0.02};
  for (int k = 0; k < 3; ++k) {
    LaserDecl l = laser;
    l.id = "L";
    l.id += std::to_string(k);
    l.column = l.id;
    l.x_m = laser_x[k], l.y_m = laser_y[k], l.footprint_half_width_m = footprint[k];
    set.lasers.push_back(l);
  }
  const PhotoDecl proto = set.photo[0];
  set.photo.clear();
  const double xs[] = {0.30, 0.305, 0.31, 0.33, 0.33, 0.36, 0.2, 0.45};
  const double ys[] = {0.10, 0.102, 0.09, 0.10, 0.14, 0.05, 0.1, 0.1};
  for (int k = 0; k < 8; ++k) {
    PhotoDecl c = proto;
    c.id = "P";  // (not "P" + ...: GCC 12 warns falsely of an overlapping memcpy)
    c.id += std::to_string(k);
    c.column = c.id;
    c.x_m = xs[k], c.y_m = ys[k];
    set.photo.push_back(c);
  }
  Model m = bare_model(1e5, 0.5, 0.5, 0.002, 0.006, 20);
  std::vector<Vec3> x;
  std::vector<double> radii;
  std::uint64_t h = 12345;
  auto uniform = [&h] { return double((h = h * 6364136223846793005ull + 1442695040888963407ull) >> 11) * 0x1p-53; };
  for (int p = 0; p < 4000; ++p) {
    const double r = uniform() < 0.5 ? 0.002 : 0.006;
    x.emplace_back(0.15 + 0.35 * uniform(), 0.2 * uniform(), 0.02 + 0.03 * uniform()), radii.push_back(r);
  }
  State s = state_of(m, x, radii);
  const SampledChannels truth = record(set, m, s, 0.0, 1e-4, [](State&) {});
  REQUIRE(truth.t_s.size() == 1);
  for (const PhotoDecl& c : set.photo) {
    const double reach = 0.5 * c.aperture_m + m.r_max_m;
    double count = 0;
    for (const Vec3& p : s.x_m) count += std::abs(p.x() - c.x_m) <= reach && std::abs(p.y() - c.y_m) <= reach;
    INFO(c.id);
    CHECK(count > 0);
    CHECK(truth.channel(c.id + "/count")[0] == count);
    CHECK(truth.channel(c.id + "/shade")[0] == window_shade(c, s));
  }
  for (std::size_t k = 0; k < set.photo.size() + set.lasers.size(); ++k) {
    InstrumentSet alone;
    alone.logger = set.logger;
    if (k < set.photo.size()) alone.photo = {set.photo[k]};
    else alone.lasers = {set.lasers[k - set.photo.size()]};
    const SampledChannels own = record(alone, m, s, 0.0, 1e-4, [](State&) {});
    for (std::size_t c = 0; c < own.names.size(); ++c) {
      INFO(own.names[c]);
      CHECK(same_bits(own.values[c], truth.channel(own.names[c])));
    }
  }
}

TEST_CASE("a laser over a settled bed reads the true surface within 0.2 mm", "[sensors][laser]") {
  // A bed of 5 mm grains settled in a 50 x 50 mm periodic box (kn = 1e4 N/m: the surface of a
  // settled bed does not depend on it beyond the overlaps, ~0.05 mm at this weight).
  const double r = 0.0025, L = 0.05;
  Model m = bare_model(1e4, 0.5, 0.5, r, r, 20);
  m.gravity_m_s2 = Vec3(0, 0, -9.81);
  m.walls.push_back(box_wall("base", WallRole::Base, Vec3(-1, -1, -1), Vec3(1, 1, 0)));
  m.periodic.x = m.periodic.y = true;
  m.periodic.x_len_m = m.periodic.y_len_m = L;
  m.grains = {{2 * r, 300}};
  m.fill_lo_m = Vec3(0, 0, r);
  m.fill_hi_m = Vec3(L, L, 0.05);
  m.seed = 11;
  State s = make_initial_state(m);
  initialize(m, s);
  for (int k = 0; k < int(0.4 / m.dt_s); ++k) step(m, s);
  REQUIRE(energy(m, s).translational_j < 1e-7);  // at rest

  for (bool footprint : {false, true}) {
    InstrumentSet set;
    set.logger.rate_hz = 10000;
    for (int i = 0; i < 5; ++i) {
      LaserDecl l;
      l.id = "L" + std::to_string(i);
      l.column = l.id;
      l.x_m = 0.012 + 0.0061 * i, l.y_m = 0.013 + 0.0057 * i;  // inside the box, away from its seams
      l.footprint_half_width_m = footprint ? 0.006 : 0.0;
      set.lasers.push_back(l);
    }
    for (double noise_mm : {0.0, 0.1}) {
      for (auto& l : set.lasers) l.noise_mm = noise_mm;
      const SampledChannels truth = record(set, m, s, 0.5, 1e-4, [](State&) {});
      for (const InstrumentRecord& rec : emulate(set, truth, 3)) {
        const LaserDecl& l = *std::find_if(set.lasers.begin(), set.lasers.end(), [&](auto& d) { return d.id == rec.id; });
        // The true surface, independently: the highest grain top centred in the footprint, or the
        // highest point where vertical rays through a fine grid over the spot meet a sphere.
        double surface_m = 0;
        for (std::size_t p = 0; p < s.size(); ++p) {
          const Vec3& c = s.x_m[p];
          if (footprint) {
            if (std::abs(c.x() - l.x_m) <= l.footprint_half_width_m && std::abs(c.y() - l.y_m) <= l.footprint_half_width_m)
              surface_m = std::max(surface_m, c.z() + s.r_m[p]);
            continue;
          }
          constexpr int n = 60;
          for (int i = 0; i <= n; ++i)
            for (int j = 0; j <= n; ++j) {
              const double qx = l.x_m + l.spot_radius_m * (2.0 * i / n - 1), qy = l.y_m + l.spot_radius_m * (2.0 * j / n - 1);
              if (std::hypot(qx - l.x_m, qy - l.y_m) > l.spot_radius_m) continue;
              const double d2 = (c.x() - qx) * (c.x() - qx) + (c.y() - qy) * (c.y() - qy);
              if (d2 < s.r_m[p] * s.r_m[p]) surface_m = std::max(surface_m, c.z() + std::sqrt(s.r_m[p] * s.r_m[p] - d2));
            }
        }
        const std::vector<double>& depth = rec.derived.front().second;
        double mean = 0, worst = 0;
        for (double d : depth) mean += d, worst = std::max(worst, std::abs(d - 1e3 * surface_m));
        mean /= double(depth.size());
        INFO((footprint ? "footprint " : "spot ") << rec.id << ", noise " << noise_mm << " mm: true surface "
                                                  << 1e3 * surface_m << " mm, mean depth " << mean << " mm, worst "
                                                  << worst << " mm");
        CHECK(surface_m > 0.004);
        CHECK(std::abs(mean - 1e3 * surface_m) <= 0.2);
        if (noise_mm == 0) CHECK(worst <= 0.5 * l.resolution_mm + 1e-9);  // one reading is off by the rounding only
      }
    }
  }
}

TEST_CASE("the barrier load cell reads the downslope weight of grains resting against it", "[sensors][load]") {
  // Frictionless grains on a frictionless base tilted 30 degrees, in a row against the barrier:
  // the barrier holds the whole downslope weight, N m g sin(theta).
  const double r = 0.005, theta = 30.0 * std::numbers::pi / 180, g = 9.81;
  Model m = bare_model(1e5, 0.3, 0.0, r, r, 20);
  m.gravity_m_s2 = Vec3(g * std::sin(theta), 0, -g * std::cos(theta));
  m.walls.push_back(box_wall("base", WallRole::Base, Vec3(-1, -1, -1), Vec3(1, 1, 0)));
  m.walls.push_back(box_wall("barrier", WallRole::Barrier, Vec3(0.1, -1, -1), Vec3(0.2, 1, 1)));
  std::vector<Vec3> x;
  std::vector<double> radii;
  for (int i = 0; i < 4; ++i) x.emplace_back(0.1 - r - 2.02 * r * i, 0.0, r), radii.push_back(r);
  State s = state_of(m, x, radii);
  initialize(m, s);
  for (int k = 0; k < int(0.5 / m.dt_s); ++k) step(m, s);
  InstrumentSet set;
  set.logger.rate_hz = 10000;
  LoadDecl load;
  load.id = load.column = "F1";
  load.noise_n = 0.05;
  set.loads.push_back(load);
  const InstrumentSampler sampler(set, m);
  SampledChannels truth = sampler.make_channels();
  const double t0 = s.t_s;
  while (s.t_s - t0 < 0.2) {
    step(m, s);
    const double t = s.t_s;
    s.t_s = t - t0;  // the logger's clock starts here
    sampler.observe(s, m.dt_s, truth);
    s.t_s = t;
  }
  const InstrumentRecord rec = emulate(set, truth, 5).front();
  const std::vector<double>& force = rec.truth.front().second;
  const double n = double(rec.values.size());
  double truth_mean = 0, noise_mean = 0, sd = 0;
  for (std::size_t k = 0; k < rec.values.size(); ++k) truth_mean += force[k], noise_mean += rec.values[k] - force[k];
  truth_mean /= n, noise_mean /= n;
  for (std::size_t k = 0; k < rec.values.size(); ++k) sd += std::pow(rec.values[k] - force[k] - noise_mean, 2);
  sd = std::sqrt(sd / n);
  const double expected = 4 * sphere_mass(r) * g * std::sin(theta);
  INFO("true load " << truth_mean << " N against " << expected << " N; emulated noise mean " << noise_mean
                    << " N, sd " << sd << " N, from " << n << " samples");
  CHECK(rec.unit == "N");
  CHECK(truth_mean == Approx(expected).epsilon(0.005));
  CHECK(std::abs(noise_mean) < 4 * load.noise_n / std::sqrt(n));
  CHECK(sd == Approx(load.noise_n).epsilon(0.1));
}
