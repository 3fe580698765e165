#include "data/frames.hpp"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>

#include <cstdio>
#include <filesystem>

#include "data/h5.hpp"

namespace flume {
namespace fs = std::filesystem;

namespace {
fs::path frame_path(const std::string& dir, const std::string& camera, std::int64_t index) {
  char name[32];
  std::snprintf(name, sizeof name, "%06lld.png", static_cast<long long>(index));
  return fs::path(dir) / camera / name;
}
}  // namespace

void write_frame_png(const std::string& dir, const std::string& camera, std::int64_t index, const cv::Mat& image) {
  const fs::path path = frame_path(dir, camera, index);
  fs::create_directories(path.parent_path());
  std::vector<std::uint8_t> png;
  // Level 1 with run-length matching: frames are written at the camera's rate during the run, and
  // this is both faster and, for these frames, smaller than the default (demo: 120 MB against
  // 144 MB for 301 side frames).
  if (!cv::imencode(".png", image, png, {cv::IMWRITE_PNG_COMPRESSION, 1, cv::IMWRITE_PNG_STRATEGY, cv::IMWRITE_PNG_STRATEGY_RLE})) throw h5::H5Error(path.string() + ": cannot encode the frame");
  const fs::path tmp = path.string() + ".tmp";
  std::FILE* f = std::fopen(tmp.c_str(), "wb");
  if (!f || std::fwrite(png.data(), 1, png.size(), f) != png.size() || std::fclose(f) != 0)
    throw h5::H5Error(tmp.string() + ": cannot write");
  fs::rename(tmp, path);
}

int write_frames_avi(const std::string& dir, const std::string& camera, double fps) {
  cv::VideoWriter video;
  int n = 0;
  const std::string avi = (fs::path(dir) / (camera + ".avi")).string(), tmp = avi + ".tmp.avi";
  for (;; ++n) {
    const fs::path path = frame_path(dir, camera, n);
    if (!fs::exists(path)) break;
    const cv::Mat image = cv::imread(path.string(), cv::IMREAD_COLOR);
    if (image.empty()) throw h5::H5Error(path.string() + ": cannot read the frame back");
    if (!video.isOpened() && !video.open(tmp, cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), fps, image.size()))
      throw h5::H5Error(tmp + ": OpenCV cannot open an MJPG AVI for writing");
    video.write(image);
  }
  if (!video.isOpened()) return 0;
  video.release();
  fs::rename(tmp, avi);
  return n;
}

}  // namespace flume
