#pragma once
// The run file: one HDF5 file per run (layout in data/FORMAT.md), with an XDMF sidecar so
// ParaView opens the grains directly. It is written as RUN.h5.partial and renamed to RUN.h5
// only when finished, so a half-written file never carries the final name.
#include <string>
#include <vector>

#include "data/h5.hpp"
#include "sensors/instruments.hpp"
#include "sensors/camera_sampler.hpp"
#include "sensors/recorder.hpp"
#include "sim/model.hpp"
#include "sim/state.hpp"
#include "sim/step.hpp"

namespace flume {

// Time series recorded during a run (kept in memory, saved in checkpoints and at the end).
struct RunSeries {
  // The barrier load, every step from the release.
  std::vector<double> barrier_t_s, barrier_normal_n, barrier_dynamic_n;
  // Energies and the grain count in the domain, at the model's energy rate.
  std::vector<double> energy_t_s, translational_j, rotational_j, potential_j, elastic_j, grains;
  // What the instruments see, on the logger clock from the release (sensors/recorder.hpp).
  SampledChannels truth;
  // What the cameras saw (their frames go to RUN.h5.frames/ as they are made).
  std::vector<CameraSeries> cameras;
};

struct RunInfo {
  std::string status;   // "complete" | "diverged"
  std::string message;  // why, when diverged
  double wall_s = 0;
  int threads = 1;
  double dem_wall_s = 0;           // in step() (this session, when resumed)
  double dem_released_wall_s = 0;  // of which from the release on, while the instruments work
  double instruments_wall_s = 0;   // sampling the instruments, rendering and writing frames and videos
  StageTimes stages;               // where dem_wall_s went
  std::int64_t rebuilds = 0;       // neighbour-list builds since the run began (resumes included)
};

class RunWriter {
 public:
  // Starts a new run file (RUN.h5.partial) holding the scene and model summary.
  static RunWriter create(const std::string& final_path, const Model& model);
  // Reopens the partial file of an interrupted run, dropping snapshots after `step`.
  static RunWriter resume(const std::string& final_path, std::int64_t step);

  void snapshot(const State& state);
  // Writes the series, the emulated instruments (their noise drawn from `seed`) and the status,
  // the XDMF sidecar, and renames the file into place.
  void finish(const RunSeries& series, const InstrumentSet& instruments, std::uint64_t seed, const RunInfo& info);
  static std::string partial_path(const std::string& final_path) { return final_path + ".partial"; }

 private:
  std::string final_path_;
  h5::File file_;
  std::int64_t next_index_ = 0;
};

// Writes RUN.xmf beside RUN.h5, listing its snapshots as a temporal collection.
void write_xdmf(const std::string& h5_path);

// Writes bytes to path atomically (a temporary file renamed into place).
void write_file_atomically(const std::string& path, const std::string& bytes);

}  // namespace flume
