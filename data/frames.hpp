#pragma once
// Camera frames on disk: DIR/<camera>/000000.jpg, 000001.jpg, ... (or .png, the lab export's
// lossless format), and when the run is done DIR/<camera>.avi, the MJPG video people play.
//
// JPEG is the default because a run writes frames at the camera's rate on its stepping thread:
// a 640 x 480 frame of the demo encodes in 0.9 ms as JPEG (quality 95, 61 kB, PSNR 41 dB against
// the rendered image) against 16 ms as PNG (400 kB: the sensor noise does not compress). MJPG is
// JPEG frames in an AVI, so the video is put together from the JPEG files without re-encoding them.
//
// Each frame is written atomically, so an interrupted run never leaves a half frame; a resumed run
// rewrites the frames after its checkpoint (rendering is deterministic).
#include <opencv2/core.hpp>

#include <cstdint>
#include <string>

namespace flume {

enum class FrameFormat { jpeg, png, none };

// "jpeg", "png" or "none"; anything else throws std::invalid_argument naming `what`.
FrameFormat parse_frame_format(const std::string& name, const std::string& what);
const char* frame_format_name(FrameFormat format);

// Removes a camera's frames and video under `dir` (a fresh run or render starts from none).
void clear_frames(const std::string& dir, const std::string& camera);

// Whether `dir` holds frame 0 of `camera` in `format` (a resumed run must go on in its format).
bool has_frames(const std::string& dir, const std::string& camera, FrameFormat format);

// Writes frame `index` of `camera` under `dir` (nothing for FrameFormat::none).
void write_frame(const std::string& dir, const std::string& camera, std::int64_t index, const cv::Mat& image,
                 FrameFormat format);

// Puts DIR/<camera>/NNNNNN.<format>, frames 0 .. frames - 1, into DIR/<camera>.avi (MJPG) at
// `fps`: JPEG frames as they are, PNG frames encoded as JPEG. Throws H5Error naming a missing or
// unreadable frame, or a video past AVI 1.0's 2 GB (no partial video is left).
void write_frames_avi(const std::string& dir, const std::string& camera, std::int64_t frames, double fps,
                      FrameFormat format);

}  // namespace flume
