#pragma once
// `flume bench render`: the synthetic high-speed camera (sensors/camera) rendering a dense
// flowing layer in the lab's 5 m x 0.2 m flume, seen whole from the side, on one thread; then
// the cost of all the instruments of a real run (sampling, emulation, rendering and writing
// frames) against the DEM's own time in the same run.
#include <string>

namespace flume {

struct BenchRenderOptions {
  int particles = 65000;
  int frames = 200;          // rendered per timed run
  int repeats = 5;           // timed runs; the median is reported
  double exposure_s = 0.001; // the lab's; longer exposures blur more and cost more sub-frames
  std::string png;           // if set, one frame is written there
  bool json = false;
  // The instruments' share of a run: a scene with instruments ("": the embedded EX scene, a
  // lab-size release with ten photo cells, two lasers and two cameras; "demo": the demo scene)
  // run for this long after the release.
  std::string instruments_scene;
  double instruments_run_s = 0.5;
  std::string instruments_frames = "jpeg";  // the cameras' frame files (flume run --frames)
  bool instruments = true;
};

int bench_render(const BenchRenderOptions& options);

}  // namespace flume
