#include "data/frames.hpp"

#include <opencv2/imgcodecs.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <optional>
#include <stdexcept>
#include <vector>

#include "data/h5.hpp"

namespace flume {
namespace fs = std::filesystem;

namespace {

constexpr int kJpegQuality = 95;

const char* extension(FrameFormat format) { return format == FrameFormat::png ? ".png" : ".jpg"; }

fs::path frame_path(const std::string& dir, const std::string& camera, std::int64_t index, FrameFormat format) {
  char name[32];
  std::snprintf(name, sizeof name, "%06lld%s", static_cast<long long>(index), extension(format));
  return fs::path(dir) / camera / name;
}

std::vector<std::uint8_t> encode(const cv::Mat& image, FrameFormat format, const std::string& what) {
  std::vector<std::uint8_t> bytes;
  // PNG at level 1 with run-length matching: faster than the default and, for these frames,
  // smaller (demo: 120 MB against 144 MB for 301 side frames).
  const std::vector<int> params = format == FrameFormat::png
                                      ? std::vector<int>{cv::IMWRITE_PNG_COMPRESSION, 1, cv::IMWRITE_PNG_STRATEGY,
                                                         cv::IMWRITE_PNG_STRATEGY_RLE}
                                      : std::vector<int>{cv::IMWRITE_JPEG_QUALITY, kJpegQuality};
  if (!cv::imencode(extension(format), image, bytes, params)) throw h5::H5Error(what + ": cannot encode the frame");
  return bytes;
}

std::vector<std::uint8_t> slurp(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::vector<std::uint8_t> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (!in.good() && !in.eof()) throw h5::H5Error(path.string() + ": cannot read the frame back");
  return bytes;
}

// An AVI 1.0 file of one MJPG video stream (RIFF 'AVI ': hdrl with avih, strh and strf; movi with
// one '00dc' chunk per JPEG; idx1). The sizes the header needs are patched in by finish().
class MjpegAviWriter {
 public:
  MjpegAviWriter(const std::string& path, int width, int height, double fps) : path_(path) {
    f_ = std::fopen(path.c_str(), "wb");
    if (!f_) throw h5::H5Error(path + ": cannot open for writing");
    // An integral rate is stored exactly; others to a thousandth of a frame per second.
    const bool integral = fps == std::round(fps);
    const auto scale = std::uint32_t(integral ? 1 : 1000), rate = std::uint32_t(std::llround(fps * scale));
    tag("RIFF"), u32(0), tag("AVI ");
    tag("LIST"), u32(192), tag("hdrl");
    tag("avih"), u32(56);
    u32(std::uint32_t(std::llround(1e6 / fps))), u32(0), u32(0), u32(0x10 /* AVIF_HASINDEX */);
    u32(0 /* frames, patched */), u32(0), u32(1 /* streams */), u32(0 /* largest chunk, patched */);
    u32(std::uint32_t(width)), u32(std::uint32_t(height)), u32(0), u32(0), u32(0), u32(0);
    tag("LIST"), u32(116), tag("strl");
    tag("strh"), u32(56), tag("vids"), tag("MJPG"), u32(0), u32(0), u32(0), u32(scale), u32(rate), u32(0);
    u32(0 /* frames, patched */), u32(0 /* largest chunk, patched */), u32(0xFFFFFFFFu), u32(0);
    u16(0), u16(0), u16(std::uint16_t(width)), u16(std::uint16_t(height));
    tag("strf"), u32(40), u32(40), u32(std::uint32_t(width)), u32(std::uint32_t(height)), u16(1), u16(24);
    tag("MJPG"), u32(std::uint32_t(width * height * 3)), u32(0), u32(0), u32(0), u32(0);
    tag("LIST"), u32(0 /* patched */), tag("movi");
  }
  ~MjpegAviWriter() {
    if (f_) std::fclose(f_);
  }

  void add(const std::vector<std::uint8_t>& jpeg) {
    const long at = std::ftell(f_);
    // This chunk with its header and pad, and the index with this entry: sizes are read as signed
    // 32-bit numbers by some players.
    const double end = double(at) + 8 + double(jpeg.size() + 1) + 8 + 16.0 * double(index_.size() + 1);
    if (end > double(std::numeric_limits<std::int32_t>::max()))
      throw h5::H5Error(path_ + ": the video would exceed the 2 GB an AVI 1.0 file may hold (the frames are kept)");
    index_.push_back({std::uint32_t(at - kMoviTag), std::uint32_t(jpeg.size())});
    largest_ = std::max(largest_, std::uint32_t(jpeg.size()));
    tag("00dc"), u32(std::uint32_t(jpeg.size()));
    write(jpeg.data(), jpeg.size());
    const std::uint8_t pad = 0;
    if (jpeg.size() % 2) write(&pad, 1);  // chunks are padded to an even size
  }

  void finish() {
    const long movi_end = std::ftell(f_);
    tag("idx1"), u32(std::uint32_t(16 * index_.size()));
    for (const Entry& e : index_) tag("00dc"), u32(0x10 /* AVIIF_KEYFRAME */), u32(e.offset), u32(e.size);
    const long end = std::ftell(f_);
    const auto frames = std::uint32_t(index_.size());
    patch(4, std::uint32_t(end - 8));
    patch(48, frames), patch(60, largest_ + 8);
    patch(140, frames), patch(144, largest_ + 8);
    patch(kMoviTag - 4, std::uint32_t(movi_end - kMoviTag));
    if (std::fflush(f_) != 0 || std::ferror(f_)) throw h5::H5Error(path_ + ": cannot write");
    const int closed = std::fclose(f_);
    f_ = nullptr;
    if (closed != 0) throw h5::H5Error(path_ + ": cannot write");
  }

 private:
  static constexpr long kMoviTag = 220;  // where 'movi' stands: idx1 offsets count from it
  struct Entry {
    std::uint32_t offset, size;
  };
  void write(const void* p, std::size_t n) {
    if (std::fwrite(p, 1, n, f_) != n) throw h5::H5Error(path_ + ": cannot write");
  }
  void tag(const char* fourcc) { write(fourcc, 4); }
  void u32(std::uint32_t v) {
    const std::uint8_t b[4] = {std::uint8_t(v), std::uint8_t(v >> 8), std::uint8_t(v >> 16), std::uint8_t(v >> 24)};
    write(b, 4);
  }
  void u16(std::uint16_t v) {
    const std::uint8_t b[2] = {std::uint8_t(v), std::uint8_t(v >> 8)};
    write(b, 2);
  }
  void patch(long at, std::uint32_t v) {
    const long here = std::ftell(f_);
    std::fseek(f_, at, SEEK_SET);
    u32(v);
    std::fseek(f_, here, SEEK_SET);
  }

  std::string path_;
  std::FILE* f_ = nullptr;
  std::vector<Entry> index_;
  std::uint32_t largest_ = 0;
};

}  // namespace

FrameFormat parse_frame_format(const std::string& name, const std::string& what) {
  if (name == "jpeg") return FrameFormat::jpeg;
  if (name == "png") return FrameFormat::png;
  if (name == "none") return FrameFormat::none;
  throw std::invalid_argument(what + ": \"" + name + "\" is not a frame format (jpeg, png or none)");
}

const char* frame_format_name(FrameFormat format) {
  return format == FrameFormat::jpeg ? "jpeg" : format == FrameFormat::png ? "png" : "none";
}

void clear_frames(const std::string& dir, const std::string& camera) {
  fs::remove_all(fs::path(dir) / camera);
  fs::remove(fs::path(dir) / (camera + ".avi"));
}

bool has_frames(const std::string& dir, const std::string& camera, FrameFormat format) {
  return format != FrameFormat::none && fs::exists(frame_path(dir, camera, 0, format));
}

void write_frame(const std::string& dir, const std::string& camera, std::int64_t index, const cv::Mat& image,
                 FrameFormat format) {
  if (format == FrameFormat::none) return;
  const fs::path path = frame_path(dir, camera, index, format);
  fs::create_directories(path.parent_path());
  const std::vector<std::uint8_t> bytes = encode(image, format, path.string());
  const fs::path tmp = path.string() + ".tmp";
  std::FILE* f = std::fopen(tmp.c_str(), "wb");
  const bool written = f && std::fwrite(bytes.data(), 1, bytes.size(), f) == bytes.size();
  if (!(f && std::fclose(f) == 0 && written)) throw h5::H5Error(tmp.string() + ": cannot write");
  fs::rename(tmp, path);
}

void write_frames_avi(const std::string& dir, const std::string& camera, std::int64_t frames, double fps,
                      FrameFormat format) {
  if (format == FrameFormat::none || frames <= 0) return;
  const std::string avi = (fs::path(dir) / (camera + ".avi")).string(), tmp = avi + ".tmp";
  try {
    std::optional<MjpegAviWriter> video;
    for (std::int64_t k = 0; k < frames; ++k) {
      const fs::path path = frame_path(dir, camera, k, format);
      if (!fs::exists(path)) throw h5::H5Error(path.string() + ": frame missing, the video is not made");
      std::vector<std::uint8_t> jpeg = slurp(path);
      // PNG frames are decoded to be encoded as JPEG; of JPEG frames only the first, for the size.
      const bool decode = format == FrameFormat::png || !video;
      const cv::Mat image = decode ? cv::imdecode(jpeg, cv::IMREAD_COLOR) : cv::Mat();
      if (decode && image.empty()) throw h5::H5Error(path.string() + ": not a readable frame");
      if (format == FrameFormat::png) jpeg = encode(image, FrameFormat::jpeg, path.string());
      if (!video) video.emplace(tmp, image.cols, image.rows, fps);
      video->add(jpeg);
    }
    video->finish();
  } catch (...) {
    std::error_code ignored;
    fs::remove(tmp, ignored);
    throw;
  }
  fs::rename(tmp, avi);
}

}  // namespace flume
