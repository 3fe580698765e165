#pragma once
// The lab's test declaration (test.toml of ../shared/lab-export/FORMAT.md), read as it is.
// The instrument tables go through the same parser as a scene's (sensors/declarations.hpp);
// unknown keys there are warnings, since the format is the lab's, not ours.
#include <string>
#include <vector>

#include "sensors/instruments.hpp"

namespace flume {

struct LabTest {
  std::string path;
  std::string text;                   // test.toml, verbatim
  std::string id;                     // [test] id
  InstrumentSet instruments;
  std::vector<std::string> warnings;  // recoverable problems found while reading
};

// Throws SceneError naming the file, the key and the reason.
LabTest load_lab_test(const std::string& path);

}  // namespace flume
