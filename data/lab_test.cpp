#include "data/lab_test.hpp"

#include <toml++/toml.h>

#include <stdexcept>

namespace flume {
namespace {

[[noreturn]] void fail(const std::string& path, const std::string& key, const std::string& why) {
  throw std::runtime_error(path + ": '" + key + "': " + why);
}

double number(const toml::table& t, const std::string& table, const std::string& key, const std::string& path) {
  const toml::node* n = t.at_path(table + "." + key).node();
  if (!n) fail(path, table + "." + key, "is required");
  if (auto v = n->value<double>()) return *v;
  fail(path, table + "." + key, "must be a number");
}

}  // namespace

LabTest load_lab_test(const std::string& path) {
  toml::table t;
  try {
    t = toml::parse_file(path);
  } catch (const toml::parse_error& e) {
    throw std::runtime_error(path + ": not valid TOML at line " + std::to_string(e.source().begin.line) + ": " +
                             std::string(e.description()));
  }
  LabTest lt;
  lt.path = path;
  lt.id = t.at_path("test.id").value_or(std::string());
  if (lt.id.empty()) fail(path, "test.id", "is required");
  lt.logger_rate_hz = number(t, "logger", "rate_hz", path);
  lt.release_time_s = number(t, "logger", "release_time_s", path);
  const toml::array* sensors = t["sensor"].as_array();
  if (!sensors || sensors->empty()) fail(path, "sensor", "at least one [[sensor]] table is required");
  bool photo = false, laser = false;
  for (std::size_t i = 0; i < sensors->size(); ++i) {
    const toml::table* s = sensors->get(i)->as_table();
    const std::string at = "sensor[" + std::to_string(i) + "]";
    if (!s) fail(path, at, "must be a table");
    LabSensor ls;
    ls.id = (*s)["id"].value_or(std::string());
    ls.column = (*s)["column"].value_or(std::string());
    const std::string kind = (*s)["kind"].value_or(std::string());
    if (ls.id.empty()) fail(path, at + ".id", "is required");
    if (ls.column.empty()) fail(path, at + ".column", "is required");
    if (kind == "photo") ls.kind = SensorKind::Photo, photo = true;
    else if (kind == "laser") ls.kind = SensorKind::Laser, laser = true;
    else if (kind == "load") ls.kind = SensorKind::Load;
    else fail(path, at + ".kind", "unknown sensor kind \"" + kind + "\" (photo, laser or load)");
    auto x = (*s)["x_m"].value<double>(), y = (*s)["y_m"].value<double>();
    if (!x) fail(path, at + ".x_m", "is required (a number)");
    if (!y) fail(path, at + ".y_m", "is required (a number)");
    ls.x_m = *x;
    ls.y_m = *y;
    lt.sensors.push_back(ls);
  }
  if (photo) {
    lt.photo_shading_half_width_m = number(t, "photo", "shading_half_width_m", path);
    PhotoCircuit& c = lt.photo;
    auto opt = [&](const char* key, double& field) {
      if (const toml::node* n = t.at_path(std::string("photo.") + key).node()) {
        if (auto v = n->value<double>()) field = *v;
        else fail(path, std::string("photo.") + key, "must be a number");
      }
    };
    opt("supply_v", c.supply_v);
    opt("fixed_resistor_ohm", c.fixed_resistor_ohm);
    opt("cell_ohm_at_10_lux", c.cell_ohm_at_10_lux);
    opt("cell_gamma", c.cell_gamma);
    opt("illuminance_open_lux", c.illuminance_open_lux);
    opt("illuminance_covered_lux", c.illuminance_covered_lux);
    opt("tau_to_light_s", c.tau_to_light_s);
    opt("tau_to_dark_s", c.tau_to_dark_s);
    opt("noise_v", c.noise_v);
    c.adc_bits = int(number(t, "logger", "adc_bits", path));
    c.adc_range_v = number(t, "logger", "adc_range_v", path);
  }
  if (laser) lt.laser_footprint_half_width_m = number(t, "laser", "footprint_half_width_m", path);
  return lt;
}

std::vector<ColumnProbe> truth_probes(const LabTest& test) {
  std::vector<ColumnProbe> out;
  for (const auto& s : test.sensors) {
    if (s.kind == SensorKind::Photo)
      out.push_back({s.id, ProbeKind::ColumnCount, s.x_m, s.y_m, test.photo_shading_half_width_m});
    else if (s.kind == SensorKind::Laser)
      out.push_back({s.id, ProbeKind::ColumnTop, s.x_m, s.y_m, test.laser_footprint_half_width_m});
  }
  return out;
}

}  // namespace flume
