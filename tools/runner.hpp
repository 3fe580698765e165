#pragma once
// The run driver behind `flume run`: compiles the scene, fills and settles, steps to the end,
// records the series, writes snapshots and checkpoints, shows progress, and stops cleanly on a
// divergence or an interrupt (Ctrl-C), from which --resume continues bit for bit.
#include <cstdint>
#include <optional>
#include <string>

#include "data/frames.hpp"
#include "sensors/instruments.hpp"
#include "sim/scene.hpp"

namespace flume {

// Exit codes of the `flume` command.
enum Exit : int {
  kOk = 0,
  kUsage = 1,        // bad command line
  kBadInput = 2,     // a scene or data file is invalid
  kDiverged = 3,     // the run blew up; everything written so far is kept
  kIoError = 4,      // a file could not be read or written
  kInterrupted = 130 // stopped by a signal; resume with --resume
};

struct RunOptions {
  std::string output;               // RUN.h5
  bool resume = false;              // continue from RUN.h5.ckpt
  int threads = 0;                  // 0: OpenMP's default
  bool progress = true;
  std::int64_t stop_after_steps = -1;  // stop as if interrupted at this step (for tests)
  // Instruments taken from a lab test (flume run --instruments TEST.toml); when absent, the
  // scene's own declarations are used.
  std::optional<InstrumentSet> instruments;
  // The cameras' frames: RUN.h5.frames/<camera>/NNNNNN.jpg (or .png) and <camera>.avi.
  FrameFormat frames = FrameFormat::jpeg;
};

// Returns an Exit code; scene and file errors propagate as exceptions (SceneError, H5Error).
int run_scene(const Scene& scene, const RunOptions& options);

std::string checkpoint_path(const std::string& output);

// Refuses (h5::H5Error) an output path that is empty or names something other than a regular file,
// before any work is done: outputs are written beside it and renamed over it when finished.
void require_file_target(const std::string& path);

// A duration as h:mm:ss, for progress lines; "?" when it is not known.
std::string hms(double seconds);

// The scene `flume run` uses when none is given (data/scenes/demo.toml, compiled in).
const std::string& default_scene_text();
// The EX control test's scene (data/scenes/ex.toml, compiled in): a lab-size run with the lab's
// instruments, for `flume bench render`.
const std::string& ex_scene_text();

}  // namespace flume
