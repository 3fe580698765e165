#include "data/lab_test.hpp"

#include <fstream>
#include <sstream>

#include "sensors/declarations.hpp"
#include "sim/toml_reader.hpp"

namespace flume {
namespace {

// "path:line:column" of a key ("sensor[12].kind"), or of the nearest table above it that exists:
// a missing key is reported where it belongs. The root table begins the file.
std::string where(const toml::table& root, const std::string& path, std::string key) {
  while (!key.empty()) {
    if (const toml::node* n = root.at_path(key).node(); n && n->source().begin.line > 0)
      return path + ":" + std::to_string(n->source().begin.line) + ":" + std::to_string(n->source().begin.column);
    const std::size_t cut = key.find_last_of(".[");
    key = cut == std::string::npos ? "" : key.substr(0, cut);
  }
  return path + ":1:1";
}

// A warning "'key': reason" gets the key's place in front.
std::string located(const toml::table& root, const std::string& path, const std::string& warning) {
  const std::size_t end = warning.find('\'', 1);
  if (warning.empty() || warning[0] != '\'' || end == std::string::npos) return path + ": " + warning;
  return where(root, path, warning.substr(1, end - 1)) + ": " + warning;
}

struct FieldReader {
  const toml::table& root;
  const std::string& path;
  std::vector<std::string>& warnings;

  // Unknown keys are the lab's business: reported, ignored.
  void finish(const Reader& r) const {
    for (const std::string& k : r.unread())
      warnings.push_back(where(root, path, r.full(k)) + ": '" + r.full(k) + "': unknown key, ignored");
  }
  static std::string text(Reader& r, const std::string& key, bool required) {
    const std::string v = r.opt_string(key).value_or("");
    if (required && v.empty()) r.fail(key, "is required (a non-empty string)");
    return v;
  }
  static double positive(Reader& r, const std::string& key) {
    const double v = r.number(key);
    require_positive(r, key, v);
    return v;
  }
};

void read_fields(const toml::table& root, LabTest& lt) {
  const FieldReader f{root, lt.path, lt.warnings};
  Reader top(root, "", lt.path);
  for (const char* key : kInstrumentTables) top.accept(key);  // sensors/declarations.cpp reads them
  lt.format = FieldReader::text(top, "format", false);
  if (lt.format.empty()) top.fail("format", std::string("is required (\"") + kLabExportFormat + "\")");
  if (lt.format != kLabExportFormat)
    top.fail("format", std::string("must be \"") + kLabExportFormat + "\" (got \"" + lt.format + "\")");
  auto table = [&](const char* key) {
    const toml::table* t = top.opt_table(key);
    if (!t) top.fail(key, std::string("the table [") + key + "] is required");
    return Reader(*t, key, lt.path);
  };

  Reader test = table("test");
  lt.id = FieldReader::text(test, "id", true);
  test.accept("date");  // a string or a TOML date
  const toml::node* date = root.at_path("test.date").node();
  if (!date) test.fail("date", "is required (\"YYYY-MM-DD\")");
  if (date->is_date()) {
    std::ostringstream os;
    os << *date->as_date();
    lt.date = os.str();
  } else {
    lt.date = FieldReader::text(test, "date", true);
  }
  lt.note = FieldReader::text(test, "note", false);
  f.finish(test);

  Reader flume = table("flume");
  lt.flume.length_m = FieldReader::positive(flume, "length_m");
  lt.flume.width_m = FieldReader::positive(flume, "width_m");
  lt.flume.inclination_deg = flume.number("inclination_deg");
  require_range(flume, "inclination_deg", lt.flume.inclination_deg, 0, 90);
  lt.flume.base = FieldReader::text(flume, "base", false);
  lt.flume.side_walls = FieldReader::text(flume, "side_walls", false);
  f.finish(flume);

  Reader container = table("container");
  lt.container.back_wall_x_m = container.number("back_wall_x_m");
  if (!(lt.container.back_wall_x_m < 0)) container.fail("back_wall_x_m", "must be negative (upstream of the gate at x = 0)");
  f.finish(container);

  Reader gate = table("gate");
  lt.gate.lift_speed_m_s = FieldReader::positive(gate, "lift_speed_m_s");
  lt.gate.height_m = FieldReader::positive(gate, "height_m");
  f.finish(gate);

  Reader material = table("material");
  lt.material.name = FieldReader::text(material, "name", false);
  lt.material.grain_diameter_min_m = FieldReader::positive(material, "grain_diameter_min_m");
  lt.material.grain_diameter_max_m = FieldReader::positive(material, "grain_diameter_max_m");
  if (lt.material.grain_diameter_max_m < lt.material.grain_diameter_min_m)
    material.fail("grain_diameter_max_m", "is below grain_diameter_min_m");
  lt.material.grain_density_kg_m3 = FieldReader::positive(material, "grain_density_kg_m3");
  lt.material.released_mass_kg = FieldReader::positive(material, "released_mass_kg");
  f.finish(material);

  // The logger's values are read (and checked) with the instruments; the import needs them declared,
  // not defaulted: the sampling grid, the release and the ADC range are what the log is checked against.
  Reader logger = table("logger");
  for (const char* key : {"rate_hz", "release_time_s", "adc_bits", "adc_range_v"})
    if (!logger.has(key)) logger.fail(key, "is required");
  if (auto file = logger.opt_string("file"); file && !file->empty()) lt.logger_file = *file;
  if (!top.opt_table_array("sensor")) top.fail("sensor", "at least one [[sensor]] table is required");

  if (const toml::array* rows = top.opt_table_array("baffle_row")) {
    for (std::size_t i = 0; i < rows->size(); ++i) {
      Reader r(*rows->get(i)->as_table(), "baffle_row[" + std::to_string(i) + "]", lt.path);
      BaffleRowSpec row;
      row.x_m = r.number("x_m");
      row.length_m = FieldReader::positive(r, "length_m");
      row.height_m = FieldReader::positive(r, "height_m");
      row.baffles_y_m = r.opt_intervals("baffles_y_m").value_or(std::vector<std::pair<double, double>>{});
      if (row.baffles_y_m.empty()) r.fail("baffles_y_m", "is required (one [from, to] pair per baffle)");
      for (std::size_t b = 0; b < row.baffles_y_m.size(); ++b)
        if (!(row.baffles_y_m[b].second > row.baffles_y_m[b].first))
          r.fail("baffles_y_m[" + std::to_string(b) + "]", "must have to > from");
      f.finish(r);
      lt.baffle_rows.push_back(std::move(row));
    }
  }
  if (const toml::table* t = top.opt_table("barrier")) {
    Reader r(*t, "barrier", lt.path);
    lt.barrier = BarrierSpec{r.number("x_m"), FieldReader::positive(r, "height_m")};
    f.finish(r);
  }
  f.finish(top);
}

}  // namespace

LabTest parse_lab_test(const std::string& text, const std::string& path) {
  LabTest lt;
  lt.path = path;
  lt.text = text;
  const toml::table root = parse_toml(lt.text, path);
  try {
    read_fields(root, lt);
    std::vector<std::string> warnings;
    lt.instruments = read_instruments(root, path, false, &warnings);
    for (const std::string& w : warnings) lt.warnings.push_back(located(root, path, w));
  } catch (const SceneError& e) {
    // The same error, placed: "path:line:column: 'key': reason".
    const std::string what = e.what(), prefix = path + ": '" + e.key() + "': ";
    if (e.key().empty() || what.rfind(prefix, 0) != 0) throw;
    throw SceneError(where(root, path, e.key()), e.key(), what.substr(prefix.size()));
  }
  return lt;
}

LabTest load_lab_test(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw SceneError(path, "", "cannot open the file (missing or unreadable)");
  std::stringstream ss;
  ss << in.rdbuf();
  return parse_lab_test(ss.str(), path);
}

}  // namespace flume
