#pragma once
// The test file: one HDF5 layout for a flume test, measured (flume import) or emulated (flume
// replay): the lab's test.toml and its fields, the raw files verbatim, one group per instrument
// (data/instrument_io.hpp, the same as a run file's), optional camera frames, the scene an
// emulated test was made from, and the import's warnings. The layout is in data/FORMAT.md.
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "data/lab_test.hpp"
#include "sensors/record.hpp"

namespace flume {

inline constexpr const char* kTestFileFormat = "flume-twin-test/1";

// A file's bytes, verbatim: a read-only mapping of the file itself (an import parses a log of
// hundreds of MB in place, without copying it into fresh memory) or a string of its own (a test
// file read back). Copies share the bytes.
class FileBytes {
 public:
  FileBytes() = default;
  explicit FileBytes(std::string bytes);
  static FileBytes map(const std::string& path);  // throws std::runtime_error naming the file
  std::string_view view() const { return view_; }
  bool operator==(const FileBytes& o) const { return view_ == o.view_; }

 private:
  std::shared_ptr<const void> keep_;  // the string or the mapping
  std::string_view view_;
};

// One file of the lab's export, byte for byte.
struct RawFile {
  std::string path;   // relative to the export folder: "test.toml", "frames/side/000000.png"
  FileBytes bytes;
  bool operator==(const RawFile&) const = default;
};

// One camera's frames, decoded: (frames x height x width [x 3]) bytes, row-major.
struct CameraFrames {
  std::string camera;                 // the [[camera]] id
  int height_px = 0, width_px = 0;
  int channels = 1;                   // 1: grey; 3: RGB
  std::vector<double> time_s;         // since the release, one per frame
  std::vector<std::uint8_t> pixels;
  bool operator==(const CameraFrames&) const = default;
};

struct TestFile {
  std::string origin;                 // "measured" | "emulated"
  LabTest test;                       // test.toml: its text and its fields, and the instruments declared
  std::vector<RawFile> raw;           // measured: the export's files
  std::vector<InstrumentRecord> instruments;
  std::vector<CameraFrames> frames;
  std::string scene_text;             // emulated: the scene TOML it was made from
  std::vector<std::string> warnings;  // the import's recoverable problems
};

// What read_test_file loads: everything, or all but the bulky verbatim files and frames (for a summary).
enum class TestParts { all, no_raw_or_frames };

// Atomic: writes PATH.partial, then renames it to PATH; on any error the partial file is removed
// and PATH is left as it was. Throws h5::H5Error.
void write_test_file(const std::string& path, const TestFile& test);
TestFile read_test_file(const std::string& path, TestParts parts = TestParts::all);

}  // namespace flume
