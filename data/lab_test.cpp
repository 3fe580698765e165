#include "data/lab_test.hpp"

#include <fstream>
#include <sstream>

#include "sensors/declarations.hpp"
#include "sim/toml_reader.hpp"

namespace flume {

LabTest load_lab_test(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw SceneError(path, "", "cannot open the file (missing or unreadable)");
  std::stringstream ss;
  ss << in.rdbuf();
  LabTest lt;
  lt.path = path;
  lt.text = ss.str();
  const toml::table root = parse_toml(lt.text, path);
  lt.id = root.at_path("test.id").value_or(std::string());
  if (lt.id.empty()) throw SceneError(path, "test.id", "is required (a non-empty string)");
  lt.instruments = read_instruments(root, path, false, &lt.warnings);
  return lt;
}

}  // namespace flume
