#pragma once
// The synthetic high-speed camera (the lab's Prosilica GE640s: 200 frames/s, 640 x 480): it
// renders a State as the camera declared by a [[camera]] table would have seen it. OpenCV's
// pinhole model with radial and tangential distortion (exactly cv::projectPoints), grains as
// Lambert-shaded spheres behind a z-buffer, the flume's base, far side wall, gate, baffles and
// barrier as shaded boxes, the near side wall as a transparent panel with the lab's 50 x 50 mm
// reference grid, motion blur over the exposure and counter-based sensor noise. Each frame also
// carries its ground truth: the image-plane velocity of the visible grains, per coarse cell, so
// optical flow can be checked against it.
#include <opencv2/core.hpp>

#include <array>
#include <cstdint>
#include <vector>

#include "sensors/instruments.hpp"
#include "sim/model.hpp"
#include "sim/state.hpp"

namespace flume {

namespace camera_detail {
// The lens: cv::projectPoints' model, pixel = K distort(X/Z, Y/Z).
struct Lens {
  double fx, fy, cx, cy, k1, k2, p1, p2, k3;
};
// A wall drawn as an opaque shaded block: its render extents (clipped to the channel) and colour.
struct Block {
  Wall wall;
  std::array<float, 3> albedo_bgr;
};
}  // namespace camera_detail

struct CameraFrame {
  cv::Mat image;                // CV_8UC3, height_px x width_px, BGR
  // CV_32FC2, one cell per truth_cell_px x truth_cell_px pixels (the last row and column of cells
  // may be cut by the image edge): mean image-plane velocity [px/s] of the grains visible in the
  // cell over the exposure, NaN where no grain is visible.
  cv::Mat truth_velocity_px_s;
  cv::Mat truth_coverage;       // CV_32F, same grid: fraction of the cell's pixels showing a grain
  int truth_cell_px = 16;
};

class CameraRenderer {
 public:
  // Precomputes the per-pixel rays, the static part of the flume (depth, shading, the grid) and
  // the noise table. Throws std::invalid_argument naming the camera and the key on a bad decl.
  CameraRenderer(const CameraDecl& decl, const Model& model);

  // Renders the frame whose exposure starts at state.t_s. Pure: the same (state, frame_index,
  // noise_seed) give the same bytes; the noise is counter-based in (seed, camera id, frame_index).
  CameraFrame render(const State& state, std::int64_t frame_index, std::uint64_t noise_seed) const;
  // The same into `out`, reusing its buffers (no allocation once they have the right size).
  void render(const State& state, std::int64_t frame_index, std::uint64_t noise_seed, CameraFrame& out) const;

  // Pixel position of a flume-frame point, with the projection render() uses (cv::projectPoints').
  cv::Point2d project(const Vec3& x_m) const;

  const CameraDecl& decl() const { return decl_; }

 private:
  CameraDecl decl_;
  camera_detail::Lens lens_;
  Eigen::Matrix3d rotation_;     // flume frame -> camera frame
  Vec3 translation_m_;
  Vec3 centre_m_;                // camera centre in the flume frame
  double visible_radius_ = 0;    // largest |(X/Z, Y/Z)| of any pixel's ray (the culling cone)
  double lens_gain_max_px_ = 0;  // largest singular value of d(pixel)/d(X/Z, Y/Z) over the view
  double lens_anisotropy_max_ = 1;  // largest sqrt(s_max / s_min) of it
  std::vector<cv::Point2f> rays_;              // per pixel: (X/Z, Y/Z) of its undistorted ray
  std::vector<std::uint8_t> background_bgr_;   // the still flume, lit, seen through the near wall
  std::vector<float> background_depth_m_;      // camera-frame Z of the static flume (inf: none)
  std::vector<float> wall_transmission_;       // near side wall and its grid over each pixel (1: none)
  std::vector<camera_detail::Block> timed_blocks_;  // moving or vanishing: drawn per sub-frame (the gate)
  std::vector<float> noise_table_;             // N(0, noise_levels^2) grey levels
  std::uint64_t noise_stream_ = 0;
};

}  // namespace flume
