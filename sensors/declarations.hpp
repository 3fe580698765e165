#pragma once
// Reads instrument declarations ([logger], [photo], [laser], [load], [[sensor]], [[camera]]; the
// tables of ../shared/lab-export/FORMAT.md) from a scene or a lab test's test.toml. Values not
// declared keep the defaults of sensors/instruments.hpp (NORP12, Wenglor YT44MGV80). Errors throw
// SceneError naming the source, the key and the reason.
#include <toml++/toml.h>

#include <string>
#include <vector>

#include "sensors/instruments.hpp"

namespace flume {

// strict: an unknown key in an instrument table is an error (a scene, which we define);
// otherwise it is reported in `warnings` and ignored (a lab export, an external format).
InstrumentSet read_instruments(const toml::table& root, const std::string& source, bool strict,
                               std::vector<std::string>* warnings = nullptr);
InstrumentSet parse_instruments(const std::string& toml_text, const std::string& source, bool strict,
                                std::vector<std::string>* warnings = nullptr);

}  // namespace flume
