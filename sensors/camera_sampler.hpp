#pragma once
// The cameras in a run: each renders a frame at k / fps from the release (at the step nearest
// that time; the exposure's motion blur comes from the grains' velocities, sensors/camera.hpp),
// hands the image to a sink (the run driver writes it to disk; it is called from several threads
// at once, a camera each) and keeps the frame's ground truth,
// the image-plane surface velocity on a coarse grid. The kept truth is all the state a camera
// has, so it is what a checkpoint saves.
#include <functional>
#include <string>
#include <vector>

#include "sensors/camera.hpp"
#include "sensors/record.hpp"

namespace flume {

struct CameraSeries {
  std::string id;
  int grid_width = 0, grid_height = 0, cell_px = 0;
  std::vector<double> t_s;            // frame k's exposure starts at k / fps
  std::vector<double> velocity_px_s;  // (frames, grid_height, grid_width, 2), NaN where no grain shows
  std::vector<double> coverage;       // (frames, grid_height, grid_width): fraction showing grains
};

using FrameSink = std::function<void(const std::string& camera, std::int64_t index, const cv::Mat& image)>;

class CameraSampler {
 public:
  CameraSampler(const std::vector<CameraDecl>& cameras, const Model& model);
  std::vector<CameraSeries> make_series() const;
  // Renders each camera whose next frame falls within this step (state.t_s >= k / fps - dt / 2).
  void observe(const State& state, double dt_s, std::uint64_t seed, std::vector<CameraSeries>& series,
               const FrameSink& sink);
  bool empty() const { return renderers_.empty(); }

 private:
  std::vector<CameraRenderer> renderers_;
  std::vector<CameraFrame> frames_;  // one per camera, reused
};

// A camera's group in the run file: time_s and values (the frame index) on its frame clock; truth
// velocity_px_s and coverage flattened (grid sizes in the truth attributes).
InstrumentRecord camera_record(const CameraDecl& decl, const CameraSeries& series);

}  // namespace flume
