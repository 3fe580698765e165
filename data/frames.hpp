#pragma once
// Camera frames on disk, as the lab exports them: DIR/<camera>/000000.png, 000001.png, ...
// Each PNG is written atomically, so an interrupted run never leaves a half frame; a resumed run
// simply rewrites the frames after its checkpoint (rendering is deterministic). When the run is
// done the frames are also put together as DIR/<camera>.avi (MJPG), the format people play.
#include <opencv2/core.hpp>

#include <string>

namespace flume {

// Writes frame `index` of `camera` under `dir`.
void write_frame_png(const std::string& dir, const std::string& camera, std::int64_t index, const cv::Mat& image);

// Assembles DIR/<camera>/*.png, in order, into DIR/<camera>.avi at `fps`. Returns the frame count.
int write_frames_avi(const std::string& dir, const std::string& camera, double fps);

}  // namespace flume
