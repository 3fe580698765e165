#pragma once
// flume replay: a lab test, replayed virtually as an ensemble of packings and compared with its
// log. Writes OUT/summary.json, OUT/report.html, the member runs (OUT/runs/seed-N.h5) and the
// emulated tests (OUT/emulated/seed-N.h5, the layout of data/FORMAT.md). Members already run
// with the same scene are reused, and an interrupted member resumes from its checkpoint, so an
// interrupted replay picks up where it stopped.
#include <cstdint>
#include <string>
#include <vector>

#include "data/compare.hpp"
#include "data/test_file.hpp"

namespace flume {

struct ReplayOptions {
  std::string out_dir;
  std::string params_path;   // empty: the documented defaults (data/REPLAY.md)
  int seeds = 3;
  std::uint64_t first_seed = 1;
  int threads = 0;
  bool progress = true;
};

struct ReplayResult {
  int exit_code = 0;
  Comparison comparison;
  double runtime_s = 0;
};

// `test`: a measured or emulated test file's contents (read_test_file); its instruments are the
// logged signals, time since release.
ReplayResult replay(const TestFile& test, const ReplayOptions& options);

// summary.json, as written (keys in data/REPLAY.md).
std::string summary_json(const Comparison& c, const ReplayOptions& o, double runtime_s, const std::string& test_id);

}  // namespace flume
