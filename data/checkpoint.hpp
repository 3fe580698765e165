#pragma once
// Checkpoints: everything a run needs to go on exactly where it was, bit for bit: the grain
// arrays in their current order, both contact lists with their tangential history, the clock,
// and the series recorded so far. Written atomically (temporary file, then rename).
#include <string>

#include "data/run_file.hpp"
#include "sim/model.hpp"
#include "sim/state.hpp"

namespace flume {

void save_checkpoint(const std::string& path, const Model& model, const State& state, const RunSeries& series);

// Throws when the file is missing or damaged, or was made from another scene.
void load_checkpoint(const std::string& path, const Model& model, State& state, RunSeries& series);

}  // namespace flume
