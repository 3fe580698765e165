#pragma once
// The scene of a lab test's virtual replay: the flume, container, gate, baffles, barrier and
// material from its test.toml (as load_lab_test read it), the contact law (and, when given, the grains, time step and
// procedure) from a parameter file, and documented defaults for the rest (data/REPLAY.md).
// The parameter file may be a lab example's reference-run.toml as it is.
#include <cstdint>
#include <string>

#include "data/lab_test.hpp"

namespace flume {

struct ReplayDefaults {
  // The paper's Table 1 (friction angle 35 deg, e = 0.5), at the reduced stiffness the examples
  // use: the flow of dry grains is governed by friction and restitution while overlaps stay small.
  double kn_n_per_m = 1.0e6;
  double kt_over_kn = 2.0 / 7.0;
  double restitution = 0.5;
  double friction = 0.700;        // tan 35 deg, grain-grain and grain-wall
  double settle_s = 0.3;          // gravity on, gate closed, before the release
  double snapshot_hz = 10;        // replays are about signals; snapshots only for a look
};

// Returns the scene as TOML text (parse_scene validates it). It runs for `duration_s`, or as long
// as the parameter file's [procedure] says the reference ran, whichever is longer. Throws
// SceneError naming the file and the key.
std::string replay_scene_text(const LabTest& test, const std::string& params_toml, const std::string& params_source,
                              std::uint64_t seed, double duration_s, const ReplayDefaults& defaults = {});

}  // namespace flume
