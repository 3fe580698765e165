#pragma once
// The lab's test declaration (test.toml of ../shared/lab-export/FORMAT.md), read as it is.
// The instrument tables go through the same parser as a scene's (sensors/declarations.hpp);
// unknown keys are warnings, since the format is the lab's, not ours. Which keys are required
// is listed in data/FORMAT.md ("The test file"). Every error and warning names the file, the
// line and the column of the key (or, for a missing key, of the table that lacks it).
#include <optional>
#include <string>
#include <vector>

#include "sensors/instruments.hpp"
#include "sim/scene.hpp"

namespace flume {

inline constexpr const char* kLabExportFormat = "flume-lab-export/1";

struct LabFlume {
  double length_m = 0, width_m = 0, inclination_deg = 0;
  std::string base, side_walls;  // free text
};

struct LabGate {
  double lift_speed_m_s = 0, height_m = 0;
};

struct LabMaterial {
  std::string name;  // free text
  double grain_diameter_min_m = 0, grain_diameter_max_m = 0;
  double grain_density_kg_m3 = 0, released_mass_kg = 0;
};

struct LabTest {
  std::string path;
  std::string text;                   // test.toml, verbatim
  std::string id;                     // [test] id
  std::string format;                 // kLabExportFormat
  std::string date, note;             // [test]
  LabFlume flume;
  ContainerSpec container;
  LabGate gate;
  LabMaterial material;
  std::string logger_file = "logger.csv";  // [logger] file, relative to the test folder
  std::vector<BaffleRowSpec> baffle_rows;  // the scene's own structs: the same keys, the same meaning
  std::optional<BarrierSpec> barrier;
  InstrumentSet instruments;
  std::vector<std::string> warnings;  // recoverable problems found while reading
};

// Throws SceneError naming the file, the line and column, the key and the reason.
LabTest load_lab_test(const std::string& path);
// The same from text already read; `path` names it in messages.
LabTest parse_lab_test(const std::string& text, const std::string& path);

}  // namespace flume
