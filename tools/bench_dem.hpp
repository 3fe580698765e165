#pragma once
// `flume bench dem`: one settled bed stepped by this engine and by LIGGGHTS, side by side, on
// the same machine in one run, from the same grain positions and with the same contact law (on one
// thread, both on the same processor).
#include <string>

namespace flume {

struct BenchDemOptions {
  int particles = 10000;
  int steps = 2000;
  int threads = 0;          // engine threads (0: OpenMP default); LIGGGHTS gets as many MPI ranks
  int repeats = 3;          // alternating runs of each code; medians are reported
  bool liggghts = true;
  bool json = false;
  std::string bed_path;     // a settled bed to read, or to save when it is not there yet
};

int bench_dem(const BenchDemOptions& options);

}  // namespace flume
