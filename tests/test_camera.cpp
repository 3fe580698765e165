// The synthetic high-speed camera (sensors/camera): its projection against cv::projectPoints,
// through the rendered image of single grains; the z-buffer; dense optical flow on frames of a
// real simulated chute flow against the truth the camera reports and the simulation's own grain
// velocities; bit-identical re-renders and the noise it adds; refused declarations.
#include <catch2/catch.hpp>
#include <omp.h>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>

#include <filesystem>
#include <numbers>
#include <thread>

#include "sensors/camera.hpp"
#include "sim/fill.hpp"
#include "support.hpp"

using namespace flume;
using namespace flume::test;

namespace {

// A camera looking along +z of the world, slightly turned and shifted so that the pose matters,
// with a strong barrel distortion and some decentring.
CameraDecl distorted_camera() {
  CameraDecl d;
  d.id = "test";
  d.fx_px = 600, d.fy_px = 590;
  d.cx_px = 322.4, d.cy_px = 236.1;
  d.distortion = {-0.2, 0.05, 0.001, -0.0015, 0.0};
  d.rvec = {0.05, -0.08, 0.02};
  d.tvec_m = {0.01, -0.02, 0.1};
  d.exposure_s = 0;
  d.noise_levels = 0;
  return d;
}

// A point seen at pixel (u, v), at camera depth z: undistorted ray, back into the world frame.
Vec3 point_at_pixel(const CameraDecl& d, double u, double v, double z) {
  std::vector<cv::Point2d> px{{u, v}}, ray;
  const cv::Matx33d K(d.fx_px, 0, d.cx_px, 0, d.fy_px, d.cy_px, 0, 0, 1);
  cv::undistortPoints(px, ray, K, cv::Mat(d.distortion), cv::noArray(), cv::noArray(),
                      cv::TermCriteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 100, 1e-14));
  cv::Matx33d R;
  cv::Rodrigues(cv::Vec3d(d.rvec[0], d.rvec[1], d.rvec[2]), R);
  const cv::Vec3d cam(ray[0].x * z, ray[0].y * z, z), world = R.t() * (cam - cv::Vec3d(d.tvec_m[0], d.tvec_m[1], d.tvec_m[2]));
  return Vec3(world[0], world[1], world[2]);
}

cv::Point2d project_points(const CameraDecl& d, const Vec3& x) {
  std::vector<cv::Point3d> obj{{x.x(), x.y(), x.z()}};
  std::vector<cv::Point2d> img;
  const cv::Matx33d K(d.fx_px, 0, d.cx_px, 0, d.fy_px, d.cy_px, 0, 0, 1);
  cv::projectPoints(obj, cv::Vec3d(d.rvec[0], d.rvec[1], d.rvec[2]), cv::Vec3d(d.tvec_m[0], d.tvec_m[1], d.tvec_m[2]), K,
                    cv::Mat(d.distortion), img);
  return img[0];
}

// Pixels of `image` that differ from `empty`, and their centroid.
struct Blob {
  int pixels = 0;
  cv::Point2d centroid;
};
Blob blob(const cv::Mat& image, const cv::Mat& empty) {
  Blob b;
  double su = 0, sv = 0;
  for (int y = 0; y < image.rows; ++y)
    for (int x = 0; x < image.cols; ++x)
      if (image.at<cv::Vec3b>(y, x) != empty.at<cv::Vec3b>(y, x)) ++b.pixels, su += x, sv += y;
  b.centroid = {su / b.pixels, sv / b.pixels};
  return b;
}

}  // namespace

TEST_CASE("project() is cv::projectPoints", "[camera][projection]") {
  const CameraDecl d = distorted_camera();
  const Model m = bare_model(1e5, 0.5, 0.5, 0.005, 0.005, 20);
  const CameraRenderer camera(d, m);
  Rng rng(3);
  double worst = 0;
  for (int k = 0; k < 2000; ++k) {
    const Vec3 x = point_at_pixel(d, -50 + 740 * rng.uniform(), -50 + 580 * rng.uniform(), 0.2 + 3 * rng.uniform());
    const cv::Point2d ours = camera.project(x), theirs = project_points(d, x);
    worst = std::max(worst, std::hypot(ours.x - theirs.x, ours.y - theirs.y));
  }
  INFO("largest difference " << worst << " px");
  CHECK(worst < 1e-9);
}

TEST_CASE("a grain's image is centred on cv::projectPoints of its centre, across a distorted view", "[camera][projection]") {
  // The renderer draws a sphere as the disc of radius R = f r / Z around its projected centre,
  // mapped through the lens Jacobian there, so the centroid of the pixels it covers measures the
  // projection and the raster's pixel convention (pixel (i, j) centred at u = j, v = i, as
  // OpenCV's). Why that is a fair picture of a sphere: a sphere's silhouette is the section of its
  // tangent cone, an ellipse whose centre lies outwards of the projected centre by
  // f (tan(phi + a) + tan(phi - a)) / 2 - f tan(phi) ~ R^2 tan(phi) / f (phi the angle off the
  // axis, a the angular radius); the distortion's curvature across the disc adds ~|k1| rho R^2 / f
  // (rho = |(X/Z, Y/Z)|), ten times less here. At f = 600 px and 35 degrees off the axis the
  // first is 0.12 px for R = 10 px but 0.47 px for R = 20 px: beyond about 20 px a grain near the
  // edge of the view is drawn half a pixel off where a real camera would show it. The silhouette,
  // not the intensity, is compared: the lamps light one side, which pulls an intensity-weighted
  // centroid by ~0.1 R towards them.
  const CameraDecl d = distorted_camera();
  const Model m = bare_model(1e5, 0.5, 0.5, 0.001, 0.05, 20);
  const CameraRenderer camera(d, m);
  const cv::Mat empty = camera.render(make_state(m, {}, {}), 0, 0).image;
  const double z = 0.8;
  double worst = 0;
  int placed = 0;
  for (double radius_px : {3.0, 8.0, 20.0})
    for (double u = 30; u <= 610; u += 58)
      for (double v = 30; v <= 450; v += 60) {
        const Vec3 x = point_at_pixel(d, u, v, z);
        State s = make_state(m, {x}, {radius_px * z / d.fx_px});
        const Blob b = blob(camera.render(s, 0, 0).image, empty);
        const cv::Point2d truth = project_points(d, x);
        const double err = std::hypot(b.centroid.x - truth.x, b.centroid.y - truth.y);
        INFO("radius " << radius_px << " px at (" << u << ", " << v << "): centroid (" << b.centroid.x << ", "
                       << b.centroid.y << "), projectPoints (" << truth.x << ", " << truth.y << "), " << b.pixels << " px");
        // Near the corners the barrel distortion shrinks the disc, by up to a third in area.
        REQUIRE(b.pixels > 0.6 * std::numbers::pi * radius_px * radius_px);
        CHECK(err < 0.5);
        worst = std::max(worst, err);
        ++placed;
      }
  WARN("projection: largest centroid error " << worst << " px over " << placed << " grains of 3, 8 and 20 px");
}

TEST_CASE("a near grain hides a far one, whatever their order", "[camera][occlusion]") {
  CameraDecl d = distorted_camera();
  d.distortion = {};
  const Model m = bare_model(1e5, 0.5, 0.5, 0.001, 0.05, 20);
  const CameraRenderer camera(d, m);
  const Vec3 near = point_at_pixel(d, 300, 240, 0.6), far = point_at_pixel(d, 300, 240, 1.5);
  const double r_near = 10 * 0.6 / d.fx_px, r_far = 30 * 1.5 / d.fx_px;  // 10 and 30 px
  // A grain's colour follows its stable id: the near one is grain 5, the far one grain 9.
  auto render = [&](std::vector<Vec3> x, std::vector<double> r, std::vector<GrainId> id) {
    State s = make_state(m, x, r);
    s.id = id;
    return camera.render(s, 0, 0).image;
  };
  const cv::Mat only_near = render({near}, {r_near}, {5}), only_far = render({far}, {r_far}, {9});
  const cv::Mat both = render({near, far}, {r_near, r_far}, {5, 9});
  const cv::Mat swapped = render({far, near}, {r_far, r_near}, {9, 5});
  CHECK(cv::norm(both, swapped, cv::NORM_INF) == 0);
  const cv::Point2d c = camera.project(near);
  int inside = 0, ring = 0, inside_wrong = 0, ring_wrong = 0;
  for (int y = 0; y < both.rows; ++y)
    for (int x = 0; x < both.cols; ++x) {
      const double rr = std::hypot(x - c.x, y - c.y);
      if (rr < 8) {  // within the near grain: it, not the far one
        ++inside;
        inside_wrong += both.at<cv::Vec3b>(y, x) != only_near.at<cv::Vec3b>(y, x);
      } else if (rr > 12 && rr < 27) {  // beside it: the far one
        ++ring;
        ring_wrong += both.at<cv::Vec3b>(y, x) != only_far.at<cv::Vec3b>(y, x);
      }
    }
  CHECK(inside > 150);
  CHECK(ring > 1500);
  CHECK(inside_wrong == 0);
  CHECK(ring_wrong == 0);
  // The near grain differs from the far one there (else the check above would prove nothing).
  CHECK(cv::norm(only_near(cv::Rect(int(c.x) - 4, int(c.y) - 4, 8, 8)), only_far(cv::Rect(int(c.x) - 4, int(c.y) - 4, 8, 8)),
                 cv::NORM_INF) > 0);
}

namespace {

// A chute flow: 3000 grains of 9-11 mm in a 0.1 m wide channel at 20 degrees, side walls, made
// periodic along the flow (0.5 m) so that it runs steadily past a fixed camera. Reduced stiffness
// (kn = 1e5 N/m instead of the lab gravel's ~1e8): dense dry flow is governed by friction and
// restitution, overlaps stay below 0.1 % of a diameter under a 5 cm deep flow, and the time step
// grows 30-fold, so the run takes seconds. Settled for 0.15 s, released at 0.8 m/s; the wall
// friction (0.35 ~ tan 20 degrees) keeps it near steady.
const char* kChute = R"(
[flume]
length_m = 0.5
width_m = 0.1
inclination_deg = 20.0
sides = "walls"
wall_height_m = 0.2
[material]
diameters_m = [0.009, 0.010, 0.011]
count = 3000
density_kg_m3 = 2650
[contact]
kn_n_per_m = 1.0e5
restitution = 0.5
friction_particle = 0.5
friction_wall = 0.35
[initial]
kind = "block"
settle_s = 0.15
x_min_m = 0.0
x_max_m = 0.5
height_m = 0.14
velocity_m_s = 0.8
[run]
duration_s = 1.0
outlet_x_m = 10.0
seed = 5
)";

constexpr double kChuteLength = 0.5;

Model chute_model() {
  Model m = compile_model(parse_scene(kChute, "chute"));
  // Scenes have no periodic-x key (the lab flume never is); the base and side walls are made to
  // outlast the period so grains crossing x = L between rebuilds still find them.
  m.periodic.x = true;
  m.periodic.x_lo_m = 0;
  m.periodic.x_len_m = kChuteLength;
  for (Wall& w : m.walls)
    if (w.role == WallRole::Base || w.role == WallRole::SideWall) w.lo.x() = -1, w.hi.x() = kChuteLength + 1;
  return m;
}

// The side camera of the lab, 0.4 m from the near (left) wall, level with the channel, centred
// on the middle of the period: 640 x 480 at 200 frames/s, 1 ms exposure, 3 px per mm at the wall.
CameraDecl chute_camera() {
  CameraDecl d;
  d.id = "side";
  d.fx_px = d.fy_px = 1200;
  d.cx_px = 319.5, d.cy_px = 239.5;
  d.distortion = {-0.1, 0.02, 0, 0, 0};
  // Camera axes in the flume frame: right = +x (downstream), down = -z, forward = +y.
  const cv::Matx33d R(1, 0, 0, 0, 0, -1, 0, 1, 0);
  cv::Vec3d rvec;
  cv::Rodrigues(R, rvec);
  const cv::Vec3d centre(0.5 * kChuteLength, -0.4, 0.03), tvec = -(R * centre);
  d.rvec = {rvec[0], rvec[1], rvec[2]};
  d.tvec_m = {tvec[0], tvec[1], tvec[2]};
  return d;
}

}  // namespace

TEST_CASE("dense optical flow on side-view frames of a chute flow recovers its surface velocity", "[camera][flow]") {
  // One thread: 3000 grains are too few for a second to pay, and on a busy machine its barriers
  // cost several times the run (the run is the same bits for any thread count).
  struct OneThread {
    int before = omp_get_max_threads();
    OneThread() { omp_set_num_threads(1); }
    ~OneThread() { omp_set_num_threads(before); }
  } one_thread;
  const Model m = chute_model();
  State s = make_initial_state(m);
  initialize(m, s);
  const std::int64_t flowing = m.settle_steps + std::llround(0.06 / m.dt_s);  // 60 ms after release
  while (s.step < flowing) step(m, s);
  const CameraDecl d = chute_camera();
  const CameraRenderer camera(d, m);
  const CameraFrame a = camera.render(s, 0, 11);
  // The simulation's own answer: the mean velocity of the grains against the near wall in view.
  double wall_vx = 0, wall_vz = 0;
  int wall_grains = 0;
  for (std::size_t p = 0; p < s.size(); ++p)
    if (s.x_m[p].y() < s.r_m[p] + 0.001 && std::abs(s.x_m[p].x() - 0.25) < 0.08 && s.x_m[p].z() > 0.01) {
      wall_vx += s.velocity_m_s(Index(p)).x(), wall_vz += s.velocity_m_s(Index(p)).z(), ++wall_grains;
    }
  wall_vx /= wall_grains, wall_vz /= wall_grains;
  const std::int64_t next = s.step + std::llround(1.0 / (d.fps * m.dt_s));
  while (s.step < next) step(m, s);
  const CameraFrame b = camera.render(s, 1, 11);

  cv::Mat grey_a, grey_b, flow;
  cv::cvtColor(a.image, grey_a, cv::COLOR_BGR2GRAY);
  cv::cvtColor(b.image, grey_b, cv::COLOR_BGR2GRAY);
  cv::calcOpticalFlowFarneback(grey_a, grey_b, flow, 0.5, 4, 21, 5, 7, 1.5, 0);

  // Over the cells wholly covered by grains in both frames, away from the image border: the mean
  // flow [px/frame] x fps against the mean of the two frames' truth [px/s].
  const int cell = a.truth_cell_px;
  double flow_u = 0, flow_v = 0, truth_u = 0, truth_v = 0;
  int cells = 0;
  for (int cy = 1; cy < a.truth_coverage.rows - 1; ++cy)
    for (int cx = 1; cx < a.truth_coverage.cols - 1; ++cx) {
      if (a.truth_coverage.at<float>(cy, cx) < 0.999f || b.truth_coverage.at<float>(cy, cx) < 0.999f) continue;
      const cv::Vec2f ta = a.truth_velocity_px_s.at<cv::Vec2f>(cy, cx), tb = b.truth_velocity_px_s.at<cv::Vec2f>(cy, cx);
      truth_u += 0.5 * (ta[0] + tb[0]), truth_v += 0.5 * (ta[1] + tb[1]);
      const cv::Scalar f = cv::mean(flow(cv::Rect(cx * cell, cy * cell, cell, cell)));
      flow_u += f[0] * d.fps, flow_v += f[1] * d.fps;
      ++cells;
    }
  REQUIRE(cells > 100);
  flow_u /= cells, flow_v /= cells, truth_u /= cells, truth_v /= cells;
  // The wall layer's centres lie a radius (5 mm) behind the wall, 0.405 m from the camera, where
  // 1 m/s is fx / 0.405 px/s; the image's +v is down (-z).
  const double px_per_m = d.fx_px / 0.405;
  INFO(cells << " cells; optical flow (" << flow_u << ", " << flow_v << ") px/s, truth (" << truth_u << ", " << truth_v
             << ") px/s; " << wall_grains << " wall grains at (" << wall_vx << ", " << wall_vz << ") m/s = ("
             << wall_vx * px_per_m << ", " << -wall_vz * px_per_m << ") px/s");
  REQUIRE(truth_u > 200);  // it flows: more than a pixel per frame
  CHECK(std::abs(flow_u - truth_u) < 0.1 * truth_u);
  CHECK(std::abs(flow_v - truth_v) < 0.1 * truth_u);
  CHECK(std::abs(truth_u - wall_vx * px_per_m) < 0.1 * truth_u);
  WARN("optical flow: mean surface velocity " << flow_u << " px/s against the truth's " << truth_u << " px/s ("
                                              << 100 * (flow_u - truth_u) / truth_u << " %)");
}

TEST_CASE("re-rendering a state gives the same bytes; the noise is counter-based and as declared", "[camera][determinism]") {
  const Model m = chute_model();
  const State s = make_initial_state(m);  // the loose fill, with a velocity so that blur is on
  State moving = s;
  for (std::size_t p = 0; p < moving.size(); ++p) moving.set_velocity(Index(p), Vec3(3.0, 0, -0.5));
  const CameraDecl d = chute_camera();
  const CameraRenderer camera(d, m);
  const CameraFrame a = camera.render(moving, 7, 42), b = camera.render(moving, 7, 42);
  REQUIRE(a.image.isContinuous());
  CHECK(std::equal(a.image.datastart, a.image.dataend, b.image.datastart));
  CHECK(cv::norm(a.truth_coverage, b.truth_coverage, cv::NORM_INF) == 0);
  // A renderer built anew, and another thread (with its own scratch buffers), change nothing.
  const CameraRenderer again(d, m);
  CHECK(cv::norm(again.render(moving, 7, 42).image, a.image, cv::NORM_INF) == 0);
  CameraFrame elsewhere;
  std::thread([&] { elsewhere = camera.render(moving, 7, 42); }).join();
  CHECK(cv::norm(elsewhere.image, a.image, cv::NORM_INF) == 0);
  // Frame index and seed choose the noise.
  CHECK(cv::norm(camera.render(moving, 8, 42).image, a.image, cv::NORM_INF) > 0);
  CHECK(cv::norm(camera.render(moving, 7, 43).image, a.image, cv::NORM_INF) > 0);
  // The noise has the declared spread: against a noise-free render, away from clipping.
  CameraDecl quiet = d;
  quiet.noise_levels = 0;
  const cv::Mat clean = CameraRenderer(quiet, m).render(moving, 7, 42).image;
  cv::Mat diff;
  cv::subtract(a.image, clean, diff, cv::noArray(), CV_32F);
  cv::Mat mask = (clean > 10) & (clean < 245);
  cv::Scalar mean, sd;
  cv::meanStdDev(diff.reshape(1), mean, sd, mask.reshape(1));
  INFO("noise mean " << mean[0] << ", sd " << sd[0] << " grey levels, declared " << d.noise_levels);
  CHECK(std::abs(mean[0]) < 0.05);
  // Both images are rounded to 8 bits: each rounding adds a uniform error of variance 1/12.
  CHECK(sd[0] == Approx(std::sqrt(d.noise_levels * d.noise_levels + 2.0 / 12)).epsilon(0.05));
}

TEST_CASE("a bad camera declaration is refused, naming the camera and the key", "[camera][decl]") {
  const Model m = bare_model(1e5, 0.5, 0.5, 0.005, 0.005, 20);
  CameraDecl d = distorted_camera();
  d.id = "side";
  d.fx_px = 0;
  CHECK_THROWS_WITH(CameraRenderer(d, m), "camera 'side': fx_px must be > 0");
  d = distorted_camera();
  d.exposure_s = 0.01;  // longer than a frame at 200 frames/s
  CHECK_THROWS_WITH(CameraRenderer(d, m), Catch::StartsWith("camera 'test': exposure_s must be in 0 .. 1/fps"));
  d = distorted_camera();
  d.distortion = {-1.5, 0, 0, 0, 0};  // folds the image over before its corners
  CHECK_THROWS_WITH(CameraRenderer(d, m), Catch::Contains("distortion"));
  d = distorted_camera();
  d.width_px = 0;
  CHECK_THROWS_WITH(CameraRenderer(d, m), Catch::StartsWith("camera 'test': width_px"));
}
