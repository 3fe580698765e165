#pragma once
// flume render RUN.h5 --camera NAME -o DIR: renders a saved run's snapshots as a declared camera
// saw them (the run's scene or lab-test declarations), to DIR/<camera>/NNNNNN.jpg (or .png) and
// DIR/<camera>.avi at the snapshot rate.
#include <string>

#include "data/frames.hpp"

namespace flume {

// Returns the number of frames written. Throws SceneError when the camera is not declared.
int render_run(const std::string& run_path, const std::string& camera_id, const std::string& out_dir,
               FrameFormat format = FrameFormat::jpeg);

}  // namespace flume
