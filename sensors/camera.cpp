#include "sensors/camera.hpp"

#include <opencv2/calib3d.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "sensors/noise.hpp"

namespace flume {

using camera_detail::Block;
using camera_detail::Lens;

namespace {

constexpr double kNearM = 1e-3;           // nearest camera-frame Z drawn
constexpr int kTruthCellPx = 16;
// Motion blur: the exposure is sampled at K sub-frame instants, K chosen per frame so that the
// fastest visible grain moves at most this far between samples (its streak stays continuous).
constexpr double kBlurStepPx = 1.0;
constexpr int kMaxSubframes = 8;
// A grain smaller than this is drawn with this footprint radius at the same depth: the lens and
// the sensor's pixels spread it over about a pixel anyway, and in a dense flow the front grains
// then tile the view as they do in a real frame. At 0.75 px a splat covers at least half of the
// pixel it falls in wherever its centre lies, so every grain takes part in the z-buffer.
constexpr double kMinFootprintPx = 0.75;

// Lighting: one key light (the 100 W lamps, above and to the right of the camera) and ambient
// light from the lab; Lambert reflection. Grey level = 255 x albedo x shade.
const Vec3 kTowardsLampsCamera = Vec3(0.35, -0.6, -1.0).normalized();
constexpr double kAmbient = 0.3;
constexpr double kGreyPerAlbedo = 255.0;

// The flume's parts as the lab has them. The model's walls are padded for the contact search
// (0.1 m thick base and side walls, zero-thickness gate plate); drawn, they get plate thickness.
constexpr double kPlateThicknessM = 0.02;  // base and side-wall panels
constexpr double kGateThicknessM = 0.01;
constexpr std::array<float, 3> kLabBgr{0.07f, 0.07f, 0.08f};      // beyond the flume
constexpr std::array<float, 3> kBaseBgr{0.66f, 0.69f, 0.70f};     // acrylic lined with plastic film
constexpr std::array<float, 3> kFarWallBgr{0.50f, 0.52f, 0.53f};  // the far panel, lit from the front
constexpr std::array<float, 3> kBackWallBgr{0.55f, 0.60f, 0.64f};
constexpr std::array<float, 3> kGateBgr{0.62f, 0.60f, 0.57f};     // steel
constexpr std::array<float, 3> kBaffleBgr{0.62f, 0.42f, 0.25f};   // painted blue
constexpr std::array<float, 3> kBarrierBgr{0.40f, 0.44f, 0.50f};
// The near side wall: acrylic, and the reference grid on it.
constexpr double kAcrylicTransmission = 0.93;
constexpr double kGridSpacingM = 0.05;
constexpr double kGridLineWidthM = 0.001;
constexpr double kGridLineTransmission = 0.3;

std::invalid_argument bad_decl(const CameraDecl& d, const std::string& what) {
  return std::invalid_argument("camera '" + d.id + "': " + what);
}

// cv::projectPoints' distortion of normalised coordinates (x, y) = (X/Z, Y/Z), into pixels, and
// its Jacobian d(u, v)/d(x, y) (the image of small displacements: grain size and velocity). In
// double for project(); in float where the renderer only needs a grain's centre pixel to 1e-4 px.
template <class T>
struct Distorted {
  T u, v, j00, j01, j10, j11;
};

template <class T>
inline Distorted<T> distort(const Lens& L, T x, T y) {
  const T fx = T(L.fx), fy = T(L.fy), k1 = T(L.k1), k2 = T(L.k2), k3 = T(L.k3), p1 = T(L.p1), p2 = T(L.p2);
  const T r2 = x * x + y * y;
  const T radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3));
  const T dradial_dr2 = k1 + r2 * (2 * k2 + 3 * r2 * k3);
  const T xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x);
  const T yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y;
  const T cross = 2 * x * y * dradial_dr2 + 2 * p1 * x + 2 * p2 * y;
  return {fx * xd + T(L.cx),
          fy * yd + T(L.cy),
          fx * (radial + 2 * x * x * dradial_dr2 + 2 * p1 * y + 6 * p2 * x),
          fx * cross,
          fy * cross,
          fy * (radial + 2 * y * y * dradial_dr2 + 6 * p1 * y + 2 * p2 * x)};
}

// Nearest entry of a ray into a box (slab test). On a hit, t is the ray parameter and axis/sign
// name the face entered (its outward normal).
bool ray_box(const Vec3& o, const Vec3& d, const Vec3& lo, const Vec3& hi, double& t, int& axis, double& sign) {
  double t_in = 0, t_out = std::numeric_limits<double>::infinity();
  axis = -1;
  for (int a = 0; a < 3; ++a) {
    if (d[a] == 0) {
      if (o[a] < lo[a] || o[a] > hi[a]) return false;
      continue;
    }
    double t0 = (lo[a] - o[a]) / d[a], t1 = (hi[a] - o[a]) / d[a];
    const double s = t0 < t1 ? -1.0 : 1.0;  // entering through lo (outward normal -a) or hi
    if (t0 > t1) std::swap(t0, t1);
    if (t0 > t_in) t_in = t0, axis = a, sign = s;
    t_out = std::min(t_out, t1);
    if (t_in > t_out) return false;
  }
  if (axis < 0) return false;  // the camera is inside the box
  t = t_in;
  return true;
}

// 8-bit grey level of a surface of albedo x shade, seen through the near wall's transmission.
inline std::uint8_t grey_level(double albedo_shade, float transmission) {
  return std::uint8_t(std::min(255.0, kGreyPerAlbedo * albedo_shade) * transmission + 0.5);
}

// Shade of a box face (its outward normal: sign x axis, in the flume frame).
float lambert(const Eigen::Matrix3d& rotation, int axis, double sign) {
  const Vec3 n_camera = rotation.col(axis) * sign;
  return float(kAmbient + (1 - kAmbient) * std::max(0.0, n_camera.dot(kTowardsLampsCamera)));
}

// Gravel: each grain's colour, a pure function of its stable id. Brightness varies by a factor of
// about 2 and the hue from grey to brown, with a few dark stones, as in the lab's gravel; this is
// the texture optical flow follows.
std::array<float, 3> grain_albedo_bgr(GrainId id) {
  const std::uint64_t h = mix64(0x67726176656cull ^ std::uint64_t(id));
  const double u1 = double(h & 0xffff) / 65535.0, u2 = double((h >> 16) & 0xffff) / 65535.0;
  const double u3 = double((h >> 32) & 0xffff) / 65535.0;
  const double brightness = (0.38 + 0.5 * u1) * (u3 < 0.12 ? 0.45 : 1.0);
  return {float(brightness * (1 - 0.32 * u2)), float(brightness * (1 - 0.16 * u2)), float(brightness)};
}

// Per-frame raster data of a grain that is (at least partly) in sight, in the precision the
// raster needs.
struct Splat {
  float u_px, v_px;              // centre at the start of the exposure
  float vel_u_px_s, vel_v_px_s;  // image velocity (the blur, and the ground truth)
  float a00, a01, a10, a11;      // pixel offset -> offset on the unit disc of the sphere's image
  float radius_px;               // mean image radius (for the antialiased rim)
  float q_inner2, q_outer2;      // |q|^2 below which a pixel is wholly covered, above which not at all
  float half_w_px, half_h_px;    // footprint half extents, rim included
  float z_m, r_m;                // camera-frame Z of the centre, radius
  std::array<std::uint8_t, 3> bgr;  // albedo in grey levels
};

// A grain in view, as the depth sort needs it.
struct InView {
  float u_px, v_px;    // centre pixel at the start of the exposure
  float x, y;          // X/Z, Y/Z of the centre
  float z_m, inv_z_m;  // camera-frame Z and 1/Z
  float rho;           // angular radius r/Z
  float reach_px;      // a bound on the footprint's reach from its centre (the rim included)
  float motion_px;     // a bound on the centre's motion over the exposure
  std::int32_t p;      // index in the state
};

// Scratch buffers of one render. Thread-local so that render() stays const and safe to call from
// several threads; every buffer is fully rewritten by each frame, so nothing carries over.
struct Scratch {
  std::vector<InView> in_view, nearest_first;
  std::vector<std::int32_t> bucket_start;
  std::vector<Splat> splats;
  std::vector<std::uint8_t> bgr;   // (sub-frames x pixels x 3)
  std::vector<float> depth_m;      // (sub-frames x pixels)
  std::vector<std::int32_t> owner; // (sub-frames x pixels): splat shown, -1 none
  std::vector<double> cell_sum;    // per truth cell: pixels, sum u, sum v
  std::vector<float> row;          // one image row of sums over the sub-frames
};

Scratch& scratch() {
  thread_local Scratch s;
  return s;
}

// A block at a time: its pixels' rays are cast against it, within the image bounding box of its
// edges (sampled, since distortion bends them), and the nearer hits drawn into one sub-frame.
template <class Project>
void draw_block(const Block& b, const Vec3& offset_m, const Eigen::Matrix3d& rotation, const Vec3& centre_m,
                const std::vector<cv::Point2f>& rays, const float* transmission, int w, int h, const Project& project,
                std::uint8_t* bgr, float* depth_m) {
  const Vec3 lo = b.wall.lo + offset_m, hi = b.wall.hi + offset_m;
  double u0 = 1e300, u1 = -1e300, v0 = 1e300, v1 = -1e300;
  bool whole_image = false;
  for (int e = 0; e < 12 && !whole_image; ++e)
    for (int k = 0; k <= 8; ++k) {
      // Edge e runs along axis e / 4 from the corner chosen by the other two axes' bits.
      const int a = e / 4, bits = e % 4;
      Vec3 p;
      for (int c = 0, bit = 0; c < 3; ++c)
        p[c] = c == a ? lo[c] + (hi[c] - lo[c]) * k / 8.0 : ((bits >> bit++) & 1 ? hi[c] : lo[c]);
      if ((rotation * (p - centre_m)).z() < kNearM) {
        whole_image = true;
        break;
      }
      const cv::Point2d q = project(p);
      u0 = std::min(u0, q.x), u1 = std::max(u1, q.x), v0 = std::min(v0, q.y), v1 = std::max(v1, q.y);
    }
  const int x0 = whole_image ? 0 : std::max(0, int(std::floor(u0)) - 2);
  const int x1 = whole_image ? w - 1 : std::min(w - 1, int(std::ceil(u1)) + 2);
  const int y0 = whole_image ? 0 : std::max(0, int(std::floor(v0)) - 2);
  const int y1 = whole_image ? h - 1 : std::min(h - 1, int(std::ceil(v1)) + 2);
  const Eigen::Matrix3d to_flume = rotation.transpose();
  for (int y = y0; y <= y1; ++y)
    for (int x = x0; x <= x1; ++x) {
      const int i = y * w + x;
      const Vec3 d = to_flume * Vec3(rays[i].x, rays[i].y, 1.0);
      double t, sign;
      int axis;
      if (!ray_box(centre_m, d, lo, hi, t, axis, sign) || t >= depth_m[i]) continue;
      depth_m[i] = float(t);
      const float shade = lambert(rotation, axis, sign);
      for (int c = 0; c < 3; ++c) bgr[3 * i + c] = grey_level(b.albedo_bgr[c] * shade, transmission[i]);
    }
}

// One grain into one sub-frame: an ellipse (the sphere's image through the local lens Jacobian)
// with an antialiased rim, Lambert-shaded from its normal, depth-tested per pixel against the
// sphere's own surface so that touching grains intersect where they should. The normal is
// computed per pixel (a square root or two) rather than read from sprites precomputed by radius:
// as cheap as the lookup, and exact for any size, sub-pixel position and lens-stretched shape.
inline void draw_splat(const Splat& s, int index, float time_s, const float* transmission, int w, int h,
                       std::uint8_t* bgr, float* depth_m, std::int32_t* owner) {
  const float cu = s.u_px + s.vel_u_px_s * time_s, cv = s.v_px + s.vel_v_px_s * time_s;
  const int x0 = std::max(0, int(std::ceil(cu - s.half_w_px))), x1 = std::min(w - 1, int(std::floor(cu + s.half_w_px)));
  const int y0 = std::max(0, int(std::ceil(cv - s.half_h_px))), y1 = std::min(h - 1, int(std::floor(cv + s.half_h_px)));
  const float z_front = s.z_m - s.r_m;
  const float lx = float(kTowardsLampsCamera.x()), ly = float(kTowardsLampsCamera.y()), lz = float(kTowardsLampsCamera.z());
  for (int y = y0; y <= y1; ++y) {
    const float py = float(y) - cv;
    for (int x = x0; x <= x1; ++x) {
      const int i = y * w + x;
      if (depth_m[i] <= z_front) continue;  // behind what is there already, whatever the rest
      const float px = float(x) - cu;
      float qx = s.a00 * px + s.a01 * py, qy = s.a10 * px + s.a11 * py;
      const float q2 = qx * qx + qy * qy;
      if (q2 >= s.q_outer2) continue;
      float alpha = 1, nz = 0;
      if (q2 > s.q_inner2) {
        const float q = std::sqrt(q2);
        alpha = std::min(1.0f, s.radius_px * (1 - q) + 0.5f);
        if (q > 1) qx /= q, qy /= q;  // the rim beyond the silhouette takes the limb's shade
      }
      if (q2 < 1) nz = std::sqrt(1 - q2);
      const float z = s.z_m - s.r_m * nz;
      if (z >= depth_m[i]) continue;
      // Normal (qx, qy, -nz) in the camera frame: the visible hemisphere faces the camera (-Z).
      const float shade = float(kAmbient) + float(1 - kAmbient) * std::max(0.0f, qx * lx + qy * ly - nz * lz);
      std::uint8_t* p = bgr + 3 * i;
      const float through_wall = shade * transmission[i];
      for (int c = 0; c < 3; ++c) {
        const float value = float(s.bgr[c]) * through_wall;
        p[c] = std::uint8_t(alpha >= 1 ? value + 0.5f : p[c] + alpha * (value - p[c]) + 0.5f);
      }
      if (alpha >= 0.5f) {  // it shows this grain: it hides what lies behind and counts as truth
        depth_m[i] = z;
        owner[i] = index;
      }
    }
  }
}

}  // namespace

CameraRenderer::CameraRenderer(const CameraDecl& decl, const Model& model) : decl_(decl) {
  const CameraDecl& d = decl;
  auto finite = [](double v) { return std::isfinite(v); };
  if (d.id.empty()) throw std::invalid_argument("camera '': id must not be empty");
  if (!(d.fps > 0) || !finite(d.fps)) throw bad_decl(d, "fps must be > 0");
  if (d.width_px <= 0 || d.width_px > 16384) throw bad_decl(d, "width_px must be in 1..16384");
  if (d.height_px <= 0 || d.height_px > 16384) throw bad_decl(d, "height_px must be in 1..16384");
  if (!(d.exposure_s >= 0) || d.exposure_s > 1.0 / d.fps)
    throw bad_decl(d, "exposure_s must be in 0 .. 1/fps (" + std::to_string(1.0 / d.fps) + " s)");
  if (!(d.fx_px > 0) || !finite(d.fx_px)) throw bad_decl(d, "fx_px must be > 0");
  if (!(d.fy_px > 0) || !finite(d.fy_px)) throw bad_decl(d, "fy_px must be > 0");
  if (!finite(d.cx_px)) throw bad_decl(d, "cx_px must be finite");
  if (!finite(d.cy_px)) throw bad_decl(d, "cy_px must be finite");
  if (!std::all_of(d.distortion.begin(), d.distortion.end(), finite)) throw bad_decl(d, "distortion must be finite");
  if (!std::all_of(d.rvec.begin(), d.rvec.end(), finite)) throw bad_decl(d, "rvec must be finite");
  if (!std::all_of(d.tvec_m.begin(), d.tvec_m.end(), finite)) throw bad_decl(d, "tvec_m must be finite");
  if (!(d.noise_levels >= 0) || !finite(d.noise_levels)) throw bad_decl(d, "noise_levels must be >= 0");

  lens_ = {d.fx_px, d.fy_px, d.cx_px, d.cy_px, d.distortion[0], d.distortion[1],
           d.distortion[2], d.distortion[3], d.distortion[4]};
  cv::Mat rot;
  cv::Rodrigues(cv::Vec3d(d.rvec[0], d.rvec[1], d.rvec[2]), rot);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) rotation_(r, c) = rot.at<double>(r, c);
  translation_m_ = Vec3(d.tvec_m[0], d.tvec_m[1], d.tvec_m[2]);
  centre_m_ = -rotation_.transpose() * translation_m_;

  // Every pixel's ray, undistorted to convergence (OpenCV's default stops after 5 iterations).
  const int w = d.width_px, h = d.height_px, n = w * h;
  std::vector<cv::Point2f> pixels(static_cast<std::size_t>(n));
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) pixels[std::size_t(y * w + x)] = cv::Point2f(float(x), float(y));
  const cv::Matx33d K(d.fx_px, 0, d.cx_px, 0, d.fy_px, d.cy_px, 0, 0, 1);
  cv::undistortPoints(pixels, rays_, K, cv::Mat(d.distortion), cv::noArray(), cv::noArray(),
                      cv::TermCriteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 100, 1e-12));
  for (const cv::Point2f& r : rays_) visible_radius_ = std::max(visible_radius_, double(std::hypot(r.x, r.y)));
  // The lens must map the visible cone one to one: a radial term that turns over would fold
  // points from outside the view back into it (and undistortion would be ambiguous).
  for (int k = 1; k <= 1000; ++k) {
    const double r = 1.05 * visible_radius_ * k / 1000.0, r2 = r * r;
    const double slope = 1 + r2 * (3 * lens_.k1 + r2 * (5 * lens_.k2 + r2 * 7 * lens_.k3));
    if (slope <= 0)
      throw bad_decl(d, "distortion folds the image over inside the field of view (radius " + std::to_string(r) +
                            " in normalised coordinates)");
  }
  // The lens' largest gain (px per unit of X/Z) and anisotropy over the view: they bound a grain's
  // footprint and streak before its own Jacobian is computed.
  for (const cv::Point2f& r : rays_) {
    const Distorted<double> j = distort(lens_, double(r.x), double(r.y));
    const double t = j.j00 * j.j00 + j.j01 * j.j01 + j.j10 * j.j10 + j.j11 * j.j11, det = j.j00 * j.j11 - j.j01 * j.j10;
    const double s_max = std::sqrt(0.5 * (t + std::sqrt(std::max(0.0, t * t - 4 * det * det))));
    lens_gain_max_px_ = std::max(lens_gain_max_px_, s_max);
    lens_anisotropy_max_ = std::max(lens_anisotropy_max_, std::sqrt(s_max * s_max / std::abs(det)));
  }
  for (std::size_t i = 0; i < rays_.size(); ++i) {
    const cv::Point2d back = project(centre_m_ + rotation_.transpose() * Vec3(rays_[i].x, rays_[i].y, 1.0));
    if (std::hypot(back.x - pixels[i].x, back.y - pixels[i].y) > 0.01)
      throw bad_decl(d, "distortion cannot be inverted at pixel (" + std::to_string(i % std::size_t(w)) + ", " +
                            std::to_string(i / std::size_t(w)) + ")");
  }

  // The flume's parts: which are drawn, where, and which move.
  const double W = model.width_m;
  std::vector<Block> still;
  const Wall* near_wall = nullptr;
  double near_face_y = 0;
  for (const Wall& wall : model.walls) {
    if (wall.role == WallRole::Retainer) continue;  // the block's holding walls are not lab hardware
    Block b{wall, {}};
    Vec3& lo = b.wall.lo;
    Vec3& hi = b.wall.hi;
    switch (wall.role) {
      case WallRole::SideWall: {
        const bool left = hi.y() <= 0.5 * W;  // inner face at y = hi (left) or y = lo (right)
        const double face = left ? hi.y() : lo.y();
        if (left ? centre_m_.y() < face : centre_m_.y() > face) {  // between the camera and the grains
          near_wall = &wall;
          near_face_y = face;
          continue;
        }
        (left ? lo.y() : hi.y()) = face + (left ? -kPlateThicknessM : kPlateThicknessM);
        b.albedo_bgr = kFarWallBgr;
        break;
      }
      case WallRole::Base: lo.z() = hi.z() - kPlateThicknessM; b.albedo_bgr = kBaseBgr; break;
      case WallRole::BackWall: b.albedo_bgr = kBackWallBgr; break;
      case WallRole::Gate:
        if (hi.x() - lo.x() < kGateThicknessM) lo.x() -= 0.5 * kGateThicknessM, hi.x() += 0.5 * kGateThicknessM;
        b.albedo_bgr = kGateBgr;
        break;
      case WallRole::Baffle: b.albedo_bgr = kBaffleBgr; break;
      case WallRole::Barrier: b.albedo_bgr = kBarrierBgr; break;
      case WallRole::Retainer: break;
    }
    if (wall.role != WallRole::SideWall && W > 0) {  // the model pads walls beyond the side walls
      lo.y() = std::max(lo.y(), 0.0);
      hi.y() = std::min(hi.y(), W);
      if (lo.y() >= hi.y()) continue;  // a periodic image of a baffle, wholly outside
    }
    const bool moves = !wall.velocity_m_s.isZero() && wall.move_end_s > wall.move_start_s;
    (moves || std::isfinite(wall.active_until_s) ? timed_blocks_ : still).push_back(b);
  }

  // The near side wall: the acrylic panel's transmission, darkened by the grid lines (every 50 mm
  // from the gate and from the base). A line's darkening is the fraction of the pixel's footprint
  // on the wall it covers, so thin or distant lines fade instead of aliasing.
  const Eigen::Matrix3d to_flume = rotation_.transpose();
  auto ray_flume = [&](int i) { return Vec3(to_flume * Vec3(rays_[std::size_t(i)].x, rays_[std::size_t(i)].y, 1.0)); };
  wall_transmission_.assign(std::size_t(n), 1.0f);
  if (near_wall) {
    std::vector<double> along(std::size_t(n), std::nan("")), up(std::size_t(n), std::nan(""));
    for (int i = 0; i < n; ++i) {
      const Vec3 dir = ray_flume(i);
      if (dir.y() == 0) continue;
      const double t = (near_face_y - centre_m_.y()) / dir.y();
      const Vec3 p = centre_m_ + t * dir;
      if (t <= 0 || p.x() < near_wall->lo.x() || p.x() > near_wall->hi.x() || p.z() < near_wall->lo.z() ||
          p.z() > near_wall->hi.z())
        continue;
      along[std::size_t(i)] = p.x(), up[std::size_t(i)] = p.z();
    }
    auto coverage = [](double a, double footprint) {  // of the nearest line, box-filtered
      const double dist = std::abs(a - kGridSpacingM * std::round(a / kGridSpacingM));
      const double lo = std::max(dist - 0.5 * footprint, -0.5 * kGridLineWidthM);
      const double hi = std::min(dist + 0.5 * footprint, 0.5 * kGridLineWidthM);
      return std::min(1.0, std::max(0.0, hi - lo) / footprint);
    };
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        const std::size_t i = std::size_t(y * w + x);
        if (std::isnan(along[i])) continue;
        // Footprint on the wall: the pixel's extent along each wall axis (box filter).
        const std::size_t ix = std::size_t(y * w + (x + 1 < w ? x + 1 : x - 1));
        const std::size_t iy = std::size_t((y + 1 < h ? y + 1 : y - 1) * w + x);
        auto extent = [&](const std::vector<double>& a) {
          const double dx = std::isnan(a[ix]) ? 0 : std::abs(a[ix] - a[i]), dy = std::isnan(a[iy]) ? 0 : std::abs(a[iy] - a[i]);
          return std::max(dx + dy, 1e-6);
        };
        double line = 0;
        if (up[i] >= 0) {
          const double c_along = coverage(along[i], extent(along)), c_up = coverage(up[i], extent(up));
          line = 1 - (1 - c_along) * (1 - c_up);
        }
        wall_transmission_[i] = float(kAcrylicTransmission * (1 - (1 - kGridLineTransmission) * line));
      }
  }

  // The still flume, ray-cast once: colour (through the near wall) and depth per pixel.
  background_bgr_.resize(std::size_t(3 * n));
  background_depth_m_.assign(std::size_t(n), std::numeric_limits<float>::infinity());
  for (int i = 0; i < n; ++i) {
    const Vec3 dir = ray_flume(i);
    double best = std::numeric_limits<double>::infinity();
    std::array<float, 3> colour = kLabBgr;
    float shade = 1;
    for (const Block& b : still) {
      double t, sign;
      int axis;
      if (ray_box(centre_m_, dir, b.wall.lo, b.wall.hi, t, axis, sign) && t < best) {
        best = t;
        colour = b.albedo_bgr;
        shade = lambert(rotation_, axis, sign);
      }
    }
    background_depth_m_[std::size_t(i)] = float(best);
    for (int c = 0; c < 3; ++c)
      background_bgr_[std::size_t(3 * i + c)] = grey_level(colour[c] * shade, wall_transmission_[std::size_t(i)]);
  }

  // Sensor noise: a fixed table of normal deviates; each frame row reads it from an offset drawn
  // from (seed, camera, frame, row), so a frame costs one hash per row instead of one per pixel.
  noise_stream_ = noise_stream(("camera/" + d.id).c_str());
  noise_table_.resize(std::max<std::size_t>(1u << 16, std::size_t(24 * w)));
  for (std::size_t k = 0; k < noise_table_.size(); ++k)
    noise_table_[k] = float(d.noise_levels * normal_noise(0x6e6f697365ull, noise_stream_, k));
}

cv::Point2d CameraRenderer::project(const Vec3& x_m) const {
  const Vec3 c = rotation_ * x_m + translation_m_;
  const double inv_z = c.z() != 0 ? 1.0 / c.z() : 1.0;  // as cv::projectPoints does
  const Distorted<double> p = distort(lens_, c.x() * inv_z, c.y() * inv_z);
  return {p.u, p.v};
}

CameraFrame CameraRenderer::render(const State& state, std::int64_t frame_index, std::uint64_t noise_seed) const {
  CameraFrame out;
  render(state, frame_index, noise_seed, out);
  return out;
}

void CameraRenderer::render(const State& state, std::int64_t frame_index, std::uint64_t noise_seed,
                            CameraFrame& out) const {
  const int w = decl_.width_px, h = decl_.height_px;
  const std::size_t n = std::size_t(w) * std::size_t(h);
  const double exposure_s = decl_.exposure_s;
  Scratch& S = scratch();

  // 1. The grains in view: in front of the camera and inside the cone of the pixels' rays (their
  // streak included), sorted nearest first by a counting sort on depth. Drawn in that order, the
  // grains behind the front ones (nearly all of them, in a flow seen from the side) fail the
  // z-buffer test before anything is computed for them beyond their centre pixel.
  S.in_view.clear();
  // In blocks of grains: their camera-frame coordinates first (double, from the state), then
  // everything else branch-free in float over the block, which the compiler vectorises, then the
  // grains kept are appended.
  const float cone = float(1.02 * visible_radius_), near_m = float(kNearM), exposure = float(exposure_s);
  // A footprint's longest semi-axis is at most max(the lens' largest gain x rho, the smallest
  // footprint stretched by the lens' anisotropy), and its rim half a pixel stretched likewise; the
  // centre moves at most the largest gain x its motion over the exposure.
  const float gain = float(lens_gain_max_px_), footprint_min_px = float(kMinFootprintPx * lens_anisotropy_max_);
  const float rim_px = float(0.5 * lens_anisotropy_max_);
  const float u_max = float(w - 1), v_max = float(h - 1);
  float fastest2 = 0;  // the largest bound on |d(X/Z, Y/Z)/dt|, squared
  float z_lo = std::numeric_limits<float>::infinity(), z_hi = 0;
  constexpr std::size_t kBlock = 256;
  alignas(16) float bx[kBlock], by[kBlock], bz[kBlock], br[kBlock], bs2[kBlock];
  alignas(16) float bu[kBlock], bv[kBlock], bnx[kBlock], bny[kBlock], binvz[kBlock], brho[kBlock], breach[kBlock],
      bmotion[kBlock], bspeed2[kBlock];
  alignas(16) std::int32_t bkeep[kBlock];
  for (std::size_t first = 0; first < state.size(); first += kBlock) {
    const std::size_t count = std::min(kBlock, state.size() - first);
    for (std::size_t j = 0; j < count; ++j) {
      const Vec3 c = rotation_ * state.x_m[first + j] + translation_m_;
      bx[j] = float(c.x()), by[j] = float(c.y()), bz[j] = float(c.z());
      br[j] = float(state.r_m[first + j]);
      bs2[j] = float(state.velocity_m_s(Index(first + j)).squaredNorm());
    }
    for (std::size_t j = 0; j < count; ++j) {
      const float z = bz[j], inv_z = 1.0f / z, x = bx[j] * inv_z, y = by[j] * inv_z, rho = br[j] * inv_z;
      const float r2 = x * x + y * y;
      // d(X/Z, Y/Z)/dt = [[1, 0, -x], [0, 1, -y]] v / Z, whose largest singular value is sqrt(1 + r2).
      const float speed2 = bs2[j] * (1 + r2) * inv_z * inv_z, motion = std::sqrt(speed2) * exposure;
      const float reach = rho + motion;
      const Distorted<float> centre = distort(lens_, x, y);
      const float u = centre.u, v = centre.v;
      const float footprint_px = gain * rho > footprint_min_px ? gain * rho : footprint_min_px;
      const float reach_px = footprint_px + rim_px, motion_px = gain * motion, extent_px = reach_px + motion_px;
      const std::int32_t keep = (z - br[j] >= near_m) & (r2 <= (cone + reach) * (cone + reach)) & (u + extent_px >= 0) &
                                (u - extent_px <= u_max) & (v + extent_px >= 0) & (v - extent_px <= v_max);
      bu[j] = u, bv[j] = v, bnx[j] = x, bny[j] = y, binvz[j] = inv_z, brho[j] = rho, breach[j] = reach_px;
      bmotion[j] = motion_px;
      bspeed2[j] = speed2;
      bkeep[j] = keep;
    }
    for (std::size_t j = 0; j < count; ++j) {
      if (!bkeep[j]) continue;
      S.in_view.push_back(
          {bu[j], bv[j], bnx[j], bny[j], bz[j], binvz[j], brho[j], breach[j], bmotion[j], std::int32_t(first + j)});
      fastest2 = std::max(fastest2, bspeed2[j]);
      z_lo = std::min(z_lo, bz[j]), z_hi = std::max(z_hi, bz[j]);
    }
  }
  constexpr int kDepthBuckets = 1024;
  const float bucket_per_m = float(kDepthBuckets) / std::max(z_hi - z_lo, 1e-6f);
  auto bucket = [&](const InView& g) { return std::min(kDepthBuckets - 1, int((g.z_m - z_lo) * bucket_per_m)); };
  S.bucket_start.assign(kDepthBuckets + 1, 0);
  for (const InView& g : S.in_view) ++S.bucket_start[std::size_t(bucket(g)) + 1];
  for (int b = 0; b < kDepthBuckets; ++b) S.bucket_start[std::size_t(b) + 1] += S.bucket_start[std::size_t(b)];
  S.nearest_first.resize(S.in_view.size());
  for (const InView& g : S.in_view) S.nearest_first[std::size_t(S.bucket_start[std::size_t(bucket(g))]++)] = g;

  // 2. Sub-frames at the midpoints of K equal parts of the exposure, K from the fastest grain's
  // streak (bounded through the lens' largest gain): the still flume, the moving walls where they
  // are at that instant, then the grains, each where it is then (linear over the exposure).
  const double streak_bound_px = std::sqrt(double(fastest2)) * exposure_s * lens_gain_max_px_;
  const int subframes = std::clamp(int(std::ceil(streak_bound_px / kBlurStepPx)), 1, kMaxSubframes);
  S.bgr.resize(std::size_t(subframes) * 3 * n);
  S.depth_m.resize(std::size_t(subframes) * n);
  S.owner.resize(std::size_t(subframes) * n);
  std::array<float, kMaxSubframes> into_exposure_s;
  const auto project_fn = [this](const Vec3& x) { return project(x); };
  for (int k = 0; k < subframes; ++k) {
    std::uint8_t* bgr = S.bgr.data() + std::size_t(k) * 3 * n;
    float* depth = S.depth_m.data() + std::size_t(k) * n;
    std::copy(background_bgr_.begin(), background_bgr_.end(), bgr);
    std::copy(background_depth_m_.begin(), background_depth_m_.end(), depth);
    std::fill(S.owner.begin() + std::ptrdiff_t(std::size_t(k) * n), S.owner.begin() + std::ptrdiff_t(std::size_t(k + 1) * n), -1);
    into_exposure_s[std::size_t(k)] = float((k + 0.5) / subframes * exposure_s);
    const double t_s = state.t_s + into_exposure_s[std::size_t(k)];
    for (const Block& b : timed_blocks_)
      if (b.wall.active(t_s))
        draw_block(b, b.wall.offset_m(t_s), rotation_, centre_m_, rays_, wall_transmission_.data(), w, h, project_fn,
                   bgr, depth);
  }
  S.splats.clear();
  const float latest_sample = float(1 - 0.5 / subframes);  // into the exposure, as a fraction
  for (const InView& g : S.nearest_first) {
    // Hidden? If everything in the box that surely holds its footprint at every sample of the
    // exposure is nearer already, nothing else need be computed for this grain.
    const float reach = g.reach_px + g.motion_px * latest_sample;
    const int x0 = std::max(0, int(std::ceil(g.u_px - reach))), x1 = std::min(w - 1, int(std::floor(g.u_px + reach)));
    const int y0 = std::max(0, int(std::ceil(g.v_px - reach))), y1 = std::min(h - 1, int(std::floor(g.v_px + reach)));
    const float z_front = g.z_m * (1 - g.rho);
    bool seen = false;
    for (int k = 0; k < subframes && !seen; ++k) {
      const float* depth = S.depth_m.data() + std::size_t(k) * n;
      for (int y = y0; y <= y1 && !seen; ++y)
        for (int x = x0; x <= x1; ++x)
          if (depth[y * w + x] > z_front) {
            seen = true;
            break;
          }
    }
    if (!seen) continue;
    const Distorted<double> d = distort(lens_, double(g.x), double(g.y));
    // The sphere's image: the disc of radius rho (= r/Z) around the centre through the lens
    // Jacobian, M = J rho, grown to the smallest footprint if need be.
    const std::size_t p = std::size_t(g.p);
    const Vec3 vc = rotation_ * state.velocity_m_s(Index(p));
    const double dx_dt = (vc.x() - g.x * vc.z()) * g.inv_z_m, dy_dt = (vc.y() - g.y * vc.z()) * g.inv_z_m;
    const double rho = g.rho;
    const double m00 = d.j00 * rho, m01 = d.j01 * rho, m10 = d.j10 * rho, m11 = d.j11 * rho;
    const double det = m00 * m11 - m01 * m10, inv_radius = 1.0 / std::sqrt(std::max(std::abs(det), 1e-18));
    // Grown by g, the inverse is (g M)^-1 = adj(M) / (g det), the radius g sqrt|det|.
    const bool small = inv_radius * kMinFootprintPx > 1;
    const double grow = small ? kMinFootprintPx * inv_radius : 1.0;
    const double inv = (det < 0 ? -1.0 : 1.0) * inv_radius * (small ? 1.0 / kMinFootprintPx : inv_radius);
    const double radius_px = small ? kMinFootprintPx : 1.0 / inv_radius, rim = 0.5 / radius_px;
    const double q_outer = grow * (1 + rim), q_inner = std::max(0.0, 1 - rim);
    const std::array<float, 3> albedo = grain_albedo_bgr(state.id[p]);
    Splat s;
    s.u_px = float(d.u), s.v_px = float(d.v);
    s.vel_u_px_s = float(d.j00 * dx_dt + d.j01 * dy_dt), s.vel_v_px_s = float(d.j10 * dx_dt + d.j11 * dy_dt);
    s.a00 = float(m11 * inv), s.a01 = float(-m01 * inv), s.a10 = float(-m10 * inv), s.a11 = float(m00 * inv);
    s.radius_px = float(radius_px);
    s.q_outer2 = float((1 + rim) * (1 + rim)), s.q_inner2 = float(q_inner * q_inner);
    // Bounding box of the ellipse M q, |q| <= q_outer (|a| + |b| >= the exact sqrt(a^2 + b^2)).
    s.half_w_px = float((std::abs(m00) + std::abs(m01)) * q_outer);
    s.half_h_px = float((std::abs(m10) + std::abs(m11)) * q_outer);
    s.z_m = g.z_m, s.r_m = g.rho * g.z_m;
    for (int k = 0; k < 3; ++k) s.bgr[k] = std::uint8_t(kGreyPerAlbedo * albedo[k] + 0.5);
    const int index = int(S.splats.size());
    S.splats.push_back(s);
    for (int k = 0; k < subframes; ++k)
      draw_splat(s, index, into_exposure_s[std::size_t(k)], wall_transmission_.data(), w, h,
                 S.bgr.data() + std::size_t(k) * 3 * n, S.depth_m.data() + std::size_t(k) * n,
                 S.owner.data() + std::size_t(k) * n);
  }

  // 3. The exposure: the sub-frames' mean (the near wall is already in them), plus sensor noise,
  // rounded to 8 bits.
  out.image.create(h, w, CV_8UC3);
  const std::size_t row_values = std::size_t(3 * w), noise_span = noise_table_.size() - row_values;
  const float inv_k = 1.0f / float(subframes);
  S.row.resize(row_values);
  for (int y = 0; y < h; ++y) {
    const double u = uniform_noise(noise_seed, noise_stream_, std::uint64_t(frame_index) * std::uint64_t(h) + std::uint64_t(y));
    const float* noise = noise_table_.data() + std::min(noise_span, std::size_t(u * double(noise_span + 1)));
    const std::uint8_t* first = S.bgr.data() + std::size_t(y) * row_values;
    float* sum = S.row.data();
    for (std::size_t i = 0; i < row_values; ++i) sum[i] = first[i];
    for (int k = 1; k < subframes; ++k) {
      const std::uint8_t* sub = first + std::size_t(k) * 3 * n;
      for (std::size_t i = 0; i < row_values; ++i) sum[i] += sub[i];
    }
    std::uint8_t* pixels = out.image.ptr<std::uint8_t>(y);
    for (std::size_t i = 0; i < row_values; ++i)
      pixels[i] = std::uint8_t(std::clamp(int(sum[i] * inv_k + noise[i] + 0.5f), 0, 255));  // vectorises
  }

  // 4. Ground truth per cell: the grains shown, over all sub-frames.
  out.truth_cell_px = kTruthCellPx;
  const int cw = (w + kTruthCellPx - 1) / kTruthCellPx, ch = (h + kTruthCellPx - 1) / kTruthCellPx;
  S.cell_sum.assign(std::size_t(3 * cw * ch), 0.0);
  for (int k = 0; k < subframes; ++k) {
    const std::int32_t* owner = S.owner.data() + std::size_t(k) * n;
    for (int y = 0; y < h; ++y) {
      double* cells = S.cell_sum.data() + std::size_t(3 * (y / kTruthCellPx) * cw);
      for (int x = 0; x < w; ++x) {
        const std::int32_t o = owner[std::size_t(y) * std::size_t(w) + std::size_t(x)];
        if (o < 0) continue;
        double* cell = cells + 3 * (x / kTruthCellPx);
        cell[0] += 1;
        cell[1] += S.splats[std::size_t(o)].vel_u_px_s;
        cell[2] += S.splats[std::size_t(o)].vel_v_px_s;
      }
    }
  }
  out.truth_velocity_px_s.create(ch, cw, CV_32FC2);
  out.truth_coverage.create(ch, cw, CV_32F);
  for (int cy = 0; cy < ch; ++cy)
    for (int cx = 0; cx < cw; ++cx) {
      const double* cell = S.cell_sum.data() + std::size_t(3 * (cy * cw + cx));
      const int pixels = (std::min(w, (cx + 1) * kTruthCellPx) - cx * kTruthCellPx) *
                         (std::min(h, (cy + 1) * kTruthCellPx) - cy * kTruthCellPx);
      out.truth_coverage.at<float>(cy, cx) = float(cell[0] / (double(pixels) * subframes));
      const float nan = std::numeric_limits<float>::quiet_NaN();
      out.truth_velocity_px_s.at<cv::Vec2f>(cy, cx) =
          cell[0] > 0 ? cv::Vec2f(float(cell[1] / cell[0]), float(cell[2] / cell[0])) : cv::Vec2f(nan, nan);
    }
}

}  // namespace flume
