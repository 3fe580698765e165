#include "tools/bench_render.hpp"

#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <stdexcept>

#include <unistd.h>

#include "data/h5.hpp"
#include "sensors/camera.hpp"
#include "sim/fill.hpp"
#include "tools/bench_util.hpp"
#include "tools/json.hpp"
#include "tools/runner.hpp"

namespace flume {
namespace {

constexpr double kDiameter = 0.005;

// The lab's flume as the paper describes it: 5 m long, 0.2 m wide, acrylic side walls, a gate at
// x = 0, two staggered baffle rows and a terminal barrier. Only its geometry is used: the grains
// come from bench_layer (the material block is there because a scene needs one).
const char* kFlumeScene = R"(
[flume]
length_m = 5.0
width_m = 0.2
inclination_deg = 26.0
sides = "walls"
wall_height_m = 0.5
[container]
back_wall_x_m = -0.3
[gate]
height_m = 0.35
lift_speed_m_s = 2.0
lift_duration_s = 0.2
[[baffle_row]]
x_m = 2.5
length_m = 0.03
height_m = 0.12
baffles_y_m = [[0.046667, 0.076667], [0.123333, 0.153333]]
[[baffle_row]]
x_m = 2.67
length_m = 0.03
height_m = 0.12
baffles_y_m = [[0.035, 0.055], [0.09, 0.11], [0.145, 0.165]]
[barrier]
x_m = 4.5
height_m = 0.3
[material]
diameters_m = [0.005]
count = 1000
density_kg_m3 = 2650
[contact]
kn_n_per_m = 1.0e8
restitution = 0.5
friction_particle = 0.7
friction_wall = 0.7
[initial]
kind = "container"
settle_s = 0.2
fill_height_m = 0.3
[run]
duration_s = 2.0
)";

// A surge of 5 mm grains on a jittered lattice (no overlaps, no DEM run): 12 layers (60 mm) deep
// behind, thinning to 2 at the front, which has reached the first baffle row; 0.9 m long for
// 65,000 grains. Velocities: 3 m/s at the surface down the slope, a shear profile to 1 m/s at the
// base, plus random agitation of 0.15 m/s.
State bench_layer(const Model& model, int particles) {
  const double spacing = 1.04 * kDiameter, r = 0.5 * kDiameter;
  const int across = int(std::floor(model.width_m / spacing));
  const double front_x_m = 2.49, max_layers = 12;
  std::vector<Vec3> x, v;
  Rng rng(7);
  for (int slice = 0; int(x.size()) < particles; ++slice) {
    const double xs = front_x_m - r - slice * spacing;
    if (xs < r) throw std::invalid_argument("bench render: " + std::to_string(particles) + " grains do not fit upstream of the baffles");
    const int layers = int(std::min(max_layers, 2 + std::sqrt(double(slice)) * 1.1));
    for (int k = 0; k < layers && int(x.size()) < particles; ++k)
      for (int j = 0; j < across && int(x.size()) < particles; ++j) {
        auto jitter = [&] { return 0.015 * kDiameter * (rng.uniform() - 0.5); };
        const Vec3 p(xs + jitter(), (j + 0.5) * spacing + jitter(), r + k * spacing + jitter());
        const double height = (k + 0.5) / layers, speed = 1.0 + 2.0 * (1 - (1 - height) * (1 - height));
        x.push_back(p);
        v.push_back(Vec3(speed, 0, 0) + 0.15 * Vec3(rng.uniform() - 0.5, rng.uniform() - 0.5, rng.uniform() - 0.5) * 2.0);
      }
  }
  State s = make_state(model, x, std::vector<double>(x.size(), r));
  for (std::size_t p = 0; p < v.size(); ++p) s.set_velocity(Index(p), v[p]);
  s.t_s = 0.6;  // the gate has lifted out of the flow
  return s;
}

// A camera level with the lab floor (the flume appears inclined at 26 degrees), 4 m from the near
// side wall, seeing the flume from the container to the end: 640 x 480, 200 frames/s, a mildly
// barrel-distorted wide lens.
CameraDecl side_camera(const Model& model, double exposure_s) {
  const double th = std::atan2(model.gravity_m_s2.x(), -model.gravity_m_s2.z()), distance_m = 4.0;
  // Camera axes in the flume frame: right = lab horizontal downstream, down = gravity, forward = +y.
  const cv::Matx33d R(std::cos(th), 0, std::sin(th), std::sin(th), 0, -std::cos(th), 0, 1, 0);
  cv::Vec3d rvec;
  cv::Rodrigues(R, rvec);
  const cv::Vec3d centre(2.3, -distance_m, 0.25), tvec = -(R * centre);
  CameraDecl d;
  d.id = "side";
  d.exposure_s = exposure_s;
  d.fx_px = d.fy_px = 500;
  d.cx_px = 319.5, d.cy_px = 239.5;
  d.distortion = {-0.05, 0.01, 0, 0, 0};
  d.rvec = {rvec[0], rvec[1], rvec[2]};
  d.tvec_m = {tvec[0], tvec[1], tvec[2]};
  return d;
}

}  // namespace


int bench_render(const BenchRenderOptions& opt) {
  const Model model = compile_model(parse_scene(kFlumeScene, "bench render flume"));
  const State state = bench_layer(model, opt.particles);
  const CameraRenderer camera(side_camera(model, opt.exposure_s), model);
  const CameraDecl& d = camera.decl();

  // The blur the frames carry: the longest image streak over the exposure.
  double blur_px = 0;
  for (std::size_t p = 0; p < state.size(); ++p) {
    const cv::Point2d a = camera.project(state.x_m[p]), b = camera.project(state.x_m[p] + state.velocity_m_s(Index(p)) * d.exposure_s);
    if (a.x >= 0 && a.x < d.width_px && a.y >= 0 && a.y < d.height_px) blur_px = std::max(blur_px, std::hypot(b.x - a.x, b.y - a.y));
  }
  CameraFrame frame;
  camera.render(state, 0, 1, frame);  // warm-up: sizes the buffers
  if (!opt.png.empty() && !cv::imwrite(opt.png, frame.image))
    throw std::runtime_error("bench render: cannot write " + opt.png);
  const double covered = cv::mean(frame.truth_coverage)[0];  // the fraction of pixels showing grains

  std::vector<double> runs;
  for (int r = 0; r < opt.repeats; ++r) {
    const auto t0 = std::chrono::steady_clock::now();
    for (int f = 0; f < opt.frames; ++f) camera.render(state, f, 1, frame);
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    runs.push_back(opt.frames / s);
    if (!opt.json) std::cerr << "  run " << r + 1 << ": " << runs.back() << " frames/s\n";
  }
  const double fps = median(runs);

  // The instruments in a run: their wall time against the DEM's from the release on (when they
  // work), as the run file records them.
  double instruments_fraction = NAN, dem_s = NAN, instruments_s = NAN;
  if (opt.instruments) {
    Scene scene = opt.instruments_scene.empty()     ? parse_scene(ex_scene_text(), "<EX scene>")
                  : opt.instruments_scene == "demo" ? parse_scene(default_scene_text(), "<default scene>")
                                                    : load_scene(opt.instruments_scene);
    scene.run.duration_s = opt.instruments_run_s;
    const auto dir = std::filesystem::temp_directory_path() / ("flume-bench-render-" + std::to_string(::getpid()));
    std::filesystem::create_directories(dir);
    RunOptions ro;
    ro.output = (dir / "run.h5").string();
    ro.progress = false;
    ro.frames = parse_frame_format(opt.instruments_frames, "--instruments-frames");
    if (run_scene(scene, ro) != kOk) throw std::runtime_error("bench render: the instruments run failed");
    {
      h5::File f = h5::File::open(ro.output, false);
      dem_s = f.root().attr_double("dem_released_wall_s");
      instruments_s = f.root().attr_double("instruments_wall_s");
    }
    instruments_fraction = dem_s > 0 ? instruments_s / dem_s : NAN;
    std::filesystem::remove_all(dir);
  }
  if (opt.json) {
    std::printf("{\"frames_per_s\": %.6g, \"particles\": %zu, \"width_px\": %d, \"height_px\": %d, \"frames\": %d, "
                "\"repeats\": %d, \"runs_frames_per_s\": [",
                fps, state.size(), d.width_px, d.height_px, opt.frames, opt.repeats);
    for (std::size_t r = 0; r < runs.size(); ++r) std::printf("%s%.6g", r ? ", " : "", runs[r]);
    std::printf("], \"threads\": 1, \"exposure_s\": %.6g, \"max_blur_px\": %.4g, \"grain_pixel_fraction\": %.4g, "
                "\"instruments_fraction_of_dem\": %s, \"instruments_s\": %s, \"dem_after_release_s\": %s}\n",
                d.exposure_s, blur_px, covered, json_number(instruments_fraction).c_str(),
                json_number(instruments_s).c_str(), json_number(dem_s).c_str());
  } else {
    std::printf("camera %dx%d, %zu grains, exposure %.3g ms (longest streak %.2f px), grains on %.1f %% of the frame\n",
                d.width_px, d.height_px, state.size(), 1e3 * d.exposure_s, blur_px, 100 * covered);
    std::printf("  %.1f frames/s on one thread (median of %d runs of %d frames)\n", fps, opt.repeats, opt.frames);
    if (opt.instruments)
      std::printf("instruments of %s, %.2g s after the release: %.2f s against the DEM's %.2f s = %.2f %%\n",
                  opt.instruments_scene.empty() ? "the EX scene" : opt.instruments_scene.c_str(), opt.instruments_run_s,
                  instruments_s, dem_s, 100 * instruments_fraction);
  }
  return 0;
}

}  // namespace flume
