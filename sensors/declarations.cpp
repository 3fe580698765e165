#include "sensors/declarations.hpp"

#include <set>
#include <sstream>

#include "sim/model.hpp"
#include "sim/toml_reader.hpp"

namespace flume {
namespace {

// Ends a table: unknown keys are errors in a scene and warnings in a lab export.
struct Finisher {
  bool strict;
  std::vector<std::string>* warnings;
  void operator()(const Reader& r) const {
    if (strict) return r.finish();
    for (const std::string& k : r.unread()) {
      if (!warnings) continue;
      std::string w = "'";  // (not "'" + ...: GCC 12 warns falsely of an overlapping memcpy)
      w += r.full(k) + "': unknown key, ignored";
      warnings->push_back(w);
    }
  }
};

std::string to_toml(const toml::table& t) {
  std::ostringstream os;
  os << t;
  return os.str();
}

// The declaration of one sensor: the shared tables it draws on, then its own [[sensor]] table.
std::string declaration(const toml::table& root, std::initializer_list<const char*> shared, const toml::table& own,
                        const char* own_key) {
  toml::table out;
  for (const char* key : shared)
    if (const toml::node* n = root.get(key)) out.insert(key, *n);
  toml::array a;
  a.push_back(own);
  out.insert(own_key, a);
  return to_toml(out);
}

std::string text_or(Reader& r, const std::string& key, const std::string& fallback) {
  return r.opt_string(key).value_or(fallback);
}

// An instrument's id names its HDF5 group (/instruments/<id>) and a camera's frames folder
// (<run>.frames/<id>/), so it must be one plain path component: refused here, before the run,
// rather than escaping the folder ("../x") or failing at the end when the group is written ("P/1").
// ASCII by hand, not std::isalnum, so that the rule does not depend on the locale.
constexpr std::size_t kIdMaxChars = 64;
std::string read_id(Reader& r) {
  const std::string id = text_or(r, "id", "");
  if (id.empty()) r.fail("id", "is required (a non-empty string)");
  auto alnum = [](char ch) { return (ch >= 'a' && ch <= 'z') || (ch >= 'A' && ch <= 'Z') || (ch >= '0' && ch <= '9'); };
  bool plain = alnum(id[0]) && id.size() <= kIdMaxChars;
  for (char ch : id) plain = plain && (alnum(ch) || ch == '_' || ch == '-' || ch == '.');
  if (!plain)
    r.fail("id", "\"" + id + "\" is not a valid id: it must start with a letter or digit and hold only letters, digits, " +
                     "'_', '-' and '.' (at most " + std::to_string(kIdMaxChars) + " characters)");
  return id;
}

// Where a sensor may stand, when the file declaring it also declares the flume (a scene, or a
// lab test's test.toml: both use [flume] and [barrier]); a declaration read on its own (a run
// file's copy) has no flume to check against. Photo cells and lasers stand in the channel, from
// the gate to the end of the base and between the side walls; a load cell measures the barrier
// (sensors/recorder.cpp reads the barrier's load wherever it is declared), so it stands on it:
// from its upstream face to its back (the barrier's box, kWallThickness_m deep, sim/model.hpp).
void require_within(const Reader& r, const char* key, double v, double lo_m, double hi_m, const std::string& where) {
  if (!(v >= lo_m && v <= hi_m))
    r.fail(key, "lies outside " + where + ", " + std::to_string(lo_m) + " .. " + std::to_string(hi_m) + " m (got " +
                    std::to_string(v) + ")");
}
void check_position(const Reader& r, const toml::table& root, const std::string& kind, double x_m, double y_m) {
  const std::optional<double> length_m = root["flume"]["length_m"].value<double>();
  const std::optional<double> width_m = root["flume"]["width_m"].value<double>();
  if (!length_m || !width_m) return;
  if (kind == "load") {
    // Without a barrier the sampler refuses the load cell itself (InstrumentSampler).
    if (const std::optional<double> bx_m = root["barrier"]["x_m"].value<double>())
      require_within(r, "x_m", x_m, *bx_m, *bx_m + kWallThickness_m, "the barrier it measures (barrier.x_m to its back)");
  } else {
    require_within(r, "x_m", x_m, 0.0, *length_m, "the channel (the gate to flume.length_m)");
  }
  require_within(r, "y_m", y_m, 0.0, *width_m, "the channel (the left wall to flume.width_m)");
}

constexpr double kMaxLoggerRate_hz = 1e6;

void read_logger(Reader r, LoggerDecl& l, const Finisher& finish) {
  r.accept("file");  // the log's file name: the importer's business
  l.rate_hz = r.number_or("rate_hz", l.rate_hz);
  require_positive(r, "rate_hz", l.rate_hz);
  // The record holds rate_hz x duration samples per channel, however long the DEM step (each tick
  // takes the state of the step nearest it, sensors/recorder.cpp): a rate beyond any lab logger's
  // would exhaust memory instead of logging.
  if (l.rate_hz > kMaxLoggerRate_hz)
    r.fail("rate_hz", "must be at most 1e6 Hz (1 MHz) (got " + std::to_string(l.rate_hz) + ")");
  l.release_time_s = r.number_or("release_time_s", l.release_time_s);
  if (l.release_time_s < 0) r.fail("release_time_s", "must not be negative");
  const double bits = r.number_or("adc_bits", l.adc_bits);
  if (bits != std::floor(bits) || bits < 1 || bits > 31) r.fail("adc_bits", "must be a whole number of bits, 1..31");
  l.adc_bits = int(bits);
  l.adc_range_v = r.number_or("adc_range_v", l.adc_range_v);
  require_positive(r, "adc_range_v", l.adc_range_v);
  finish(r);
}

// [photo] holds the circuit shared by every cell.
void read_photo(Reader r, PhotoDecl& p, const Finisher& finish) {
  r.accept("cell");  // the cell's name, free text
  PhotoCircuit& c = p.circuit;
  auto positive = [&](const char* key, double& field) {
    field = r.number_or(key, field);
    require_positive(r, key, field);
  };
  positive("supply_v", c.supply_v);
  positive("fixed_resistor_ohm", c.fixed_resistor_ohm);
  positive("cell_ohm_at_10_lux", c.cell_ohm_at_10_lux);
  positive("cell_gamma", c.cell_gamma);
  positive("illuminance_open_lux", c.illuminance_open_lux);
  positive("illuminance_covered_lux", c.illuminance_covered_lux);
  if (!(c.illuminance_covered_lux < c.illuminance_open_lux))
    r.fail("illuminance_covered_lux", "must be below illuminance_open_lux");
  positive("tau_to_light_s", c.tau_to_light_s);
  positive("tau_to_dark_s", c.tau_to_dark_s);
  positive("aperture_m", p.aperture_m);
  p.shading_half_width_m = r.number_or("shading_half_width_m", p.shading_half_width_m);
  if (p.shading_half_width_m < 0) r.fail("shading_half_width_m", "must not be negative");
  c.noise_v = r.number_or("noise_v", c.noise_v);
  if (c.noise_v < 0) r.fail("noise_v", "must not be negative");
  finish(r);
}

void read_laser(Reader r, LaserDecl& l, const Finisher& finish) {
  r.accept("model");  // the sensor's name, free text
  l.mount_distance_mm = r.number_or("mount_distance_mm", l.mount_distance_mm);
  require_positive(r, "mount_distance_mm", l.mount_distance_mm);
  l.resolution_mm = r.number_or("resolution_mm", l.resolution_mm);
  if (l.resolution_mm < 0) r.fail("resolution_mm", "must not be negative");
  l.update_hz = r.number_or("update_hz", l.update_hz);
  require_positive(r, "update_hz", l.update_hz);
  l.footprint_half_width_m = r.number_or("footprint_half_width_m", l.footprint_half_width_m);
  if (l.footprint_half_width_m < 0) r.fail("footprint_half_width_m", "must not be negative");
  l.spot_radius_m = r.number_or("spot_radius_m", l.spot_radius_m);
  require_positive(r, "spot_radius_m", l.spot_radius_m);
  l.noise_mm = r.number_or("noise_mm", l.noise_mm);
  if (l.noise_mm < 0) r.fail("noise_mm", "must not be negative");
  finish(r);
}

void read_load(Reader r, LoadDecl& l, const Finisher& finish) {
  l.noise_n = r.number_or("noise_n", l.noise_n);
  if (l.noise_n < 0) r.fail("noise_n", "must not be negative");
  finish(r);
}

template <std::size_t N>
void fixed_array(Reader& r, const std::string& key, std::array<double, N>& out, bool required) {
  auto v = r.opt_numbers(key);
  if (!v) {
    if (required) r.fail(key, "is required (" + std::to_string(N) + " numbers)");
    return;
  }
  if (v->size() != N) r.fail(key, "must hold " + std::to_string(N) + " numbers (got " + std::to_string(v->size()) + ")");
  std::copy(v->begin(), v->end(), out.begin());
}

CameraDecl read_camera(Reader r, const Finisher& finish) {
  CameraDecl c;
  c.id = read_id(r);
  c.fps = r.number("fps");
  require_positive(r, "fps", c.fps);
  auto pixels = [&](const char* key) {
    const double v = r.number(key);
    if (v != std::floor(v) || v < 16 || v > 16384) r.fail(key, "must be a whole number of pixels, 16..16384");
    return int(v);
  };
  c.width_px = pixels("width_px");
  c.height_px = pixels("height_px");
  c.exposure_s = r.number("exposure_s");
  require_positive(r, "exposure_s", c.exposure_s);
  if (c.exposure_s > 1.0 / c.fps) r.fail("exposure_s", "exceeds the frame interval 1/fps");
  c.fx_px = r.number("fx_px");
  require_positive(r, "fx_px", c.fx_px);
  c.fy_px = r.number("fy_px");
  require_positive(r, "fy_px", c.fy_px);
  c.cx_px = r.number("cx_px");
  c.cy_px = r.number("cy_px");
  fixed_array(r, "distortion", c.distortion, false);
  fixed_array(r, "rvec", c.rvec, true);
  fixed_array(r, "tvec_m", c.tvec_m, true);
  c.noise_levels = r.number_or("noise_levels", c.noise_levels);
  if (c.noise_levels < 0) r.fail("noise_levels", "must not be negative");
  finish(r);
  return c;
}

}  // namespace

InstrumentSet read_instruments(const toml::table& root, const std::string& source, bool strict,
                               std::vector<std::string>* warnings) {
  const Finisher finish{strict, warnings};
  Reader top(root, "", source);
  InstrumentSet set;
  PhotoDecl photo;  // the shared circuit; each cell copies it
  LaserDecl laser;
  LoadDecl load;
  if (const toml::table* t = top.opt_table("logger")) read_logger(Reader(*t, "logger", source), set.logger, finish);
  photo.circuit.adc_bits = set.logger.adc_bits;
  photo.circuit.adc_range_v = set.logger.adc_range_v;
  if (const toml::table* t = top.opt_table("photo")) read_photo(Reader(*t, "photo", source), photo, finish);
  if (const toml::table* t = top.opt_table("laser")) read_laser(Reader(*t, "laser", source), laser, finish);
  if (const toml::table* t = top.opt_table("load")) read_load(Reader(*t, "load", source), load, finish);

  std::set<std::string> ids, columns;
  if (const toml::array* sensors = top.opt_table_array("sensor")) {
    for (std::size_t i = 0; i < sensors->size(); ++i) {
      const toml::table& own = *sensors->get(i)->as_table();
      Reader r(own, "sensor[" + std::to_string(i) + "]", source);
      const std::string id = read_id(r);
      if (!ids.insert(id).second) r.fail("id", "\"" + id + "\" is declared twice");
      const std::string kind = text_or(r, "kind", "");
      if (kind != "photo" && kind != "laser" && kind != "load")
        r.fail("kind", "unknown sensor kind \"" + kind + "\" (photo, laser or load)");
      const std::string column = text_or(r, "column", id);
      if (!columns.insert(column).second) r.fail("column", "\"" + column + "\" is used by two sensors");
      const double x = r.number("x_m"), y = r.number("y_m");
      check_position(r, root, kind, x, y);
      if (kind == "photo") {
        PhotoDecl d = photo;
        d.id = id, d.column = column, d.x_m = x, d.y_m = y;
        d.declaration = declaration(root, {"logger", "photo"}, own, "sensor");
        set.photo.push_back(d);
      } else if (kind == "laser") {
        LaserDecl d = laser;
        d.id = id, d.column = column, d.x_m = x, d.y_m = y;
        d.declaration = declaration(root, {"logger", "laser"}, own, "sensor");
        set.lasers.push_back(d);
      } else {
        LoadDecl d = load;
        d.id = id, d.column = column, d.x_m = x, d.y_m = y;
        d.declaration = declaration(root, {"logger", "load"}, own, "sensor");
        set.loads.push_back(d);
      }
      finish(r);
    }
  }
  if (const toml::array* cams = top.opt_table_array("camera")) {
    for (std::size_t i = 0; i < cams->size(); ++i) {
      const toml::table& own = *cams->get(i)->as_table();
      CameraDecl c = read_camera(Reader(own, "camera[" + std::to_string(i) + "]", source), finish);
      if (!ids.insert(c.id).second) throw SceneError(source, "camera[" + std::to_string(i) + "].id", "\"" + c.id + "\" is declared twice");
      c.declaration = declaration(root, {}, own, "camera");
      set.cameras.push_back(c);
    }
  }
  return set;
}

InstrumentSet parse_instruments(const std::string& text, const std::string& source, bool strict,
                                std::vector<std::string>* warnings) {
  return read_instruments(parse_toml(text, source), source, strict, warnings);
}

}  // namespace flume
