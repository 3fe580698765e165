#pragma once
// The instruments in a run. During the run, InstrumentSampler reads the State on the logger
// clock (k / rate_hz from the release, at the step nearest each tick; not interpolated from
// snapshots nor between steps) and records what each instrument sees: the ground truth. After
// the run, emulate() passes that truth through each instrument's model (the photo cell's lags
// and ADC, the laser's update, resolution and noise, the load cell's noise) into the signals a
// logger would record.
// Keeping the recorded truth as the only in-run state makes resuming exact: the truth is
// checkpointed, and the instrument models are causal and use counter-based noise.
#include <cstdint>
#include <string>
#include <vector>

#include "sensors/instruments.hpp"
#include "sensors/record.hpp"
#include "sim/state.hpp"

namespace flume {

// Named channels on one evenly sampled clock.
struct SampledChannels {
  double rate_hz = 0;
  std::vector<std::string> names;
  std::vector<double> t_s;
  std::vector<std::vector<double>> values;  // [channel][sample]
  const std::vector<double>& channel(const std::string& name) const;  // throws when missing
};

class InstrumentSampler {
 public:
  // Throws SceneError when a declaration does not fit the model (a load cell without a barrier).
  InstrumentSampler(const InstrumentSet& set, const Model& model);
  // The channels, still empty: per photo cell <id>/shade (0..1) and <id>/count; per laser
  // <id>/surface_m (the highest surface it sees; 0 = bare base) and <id>/top_centre_m (NaN: none);
  // per load cell <id>/force_normal_n and <id>/force_dynamic_n.
  SampledChannels make_channels() const;
  // Samples every channel for each logger tick nearest this step (tick <= state.t_s + dt/2): none,
  // one, or several when a step is longer than the logger interval.
  void observe(const State& state, double dt_s, SampledChannels& truth) const;

 private:
  std::vector<double> sample(const State& state) const;
  // Each photo cell's and laser's column over (x, y), sorted along the channel by its lower x, so
  // that one pass over the grains finds those near every column (near_[c], in index order).
  struct Column {
    double x_m, y_m, reach_m, x_lo_m;
    std::size_t sensor;  // photo cells first, then lasers, in declaration order
  };
  void gather_near(const State& state) const;
  const InstrumentSet& set_;
  int barrier_ = -1;
  double r_max_m_ = 0;  // the largest grain: how far from a column a grain can still reach into it
  std::vector<Column> columns_;
  double widest_reach_m_ = 0;
  mutable std::vector<std::vector<std::size_t>> near_;  // reused buffers (a sampler serves one run)
};

// The logged signals: one record per photo cell (V), laser (mm from the head) and load cell (N),
// with the ground truth beside each. `seed` draws the noise (sensors/noise.hpp).
std::vector<InstrumentRecord> emulate(const InstrumentSet& set, const SampledChannels& truth, std::uint64_t seed);

// The covered fraction of a photo cell's square window, from grain discs seen from above.
double window_shade(const PhotoDecl& cell, const State& state);

}  // namespace flume
