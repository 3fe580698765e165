// Importing a lab export (data/lab_import) into a test file (data/test_file), and inspecting it:
// - EX imports with no warning, and a test written and read back is the same, field by field;
// - every corrupt input (copies of EX's export, spoiled one way each) is caught, with the file,
//   the line and the column named; the recoverable ones as warnings, the others as one error
//   with nothing written;
// - the front arrivals found in EX's imported photo signals against the LIGGGHTS ground truth
//   behind them (reference-probes.csv);
// - inspect's summary of EX.
#include <catch2/catch.hpp>
#include <png.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <cstring>
#include <fstream>

#include "data/h5.hpp"
#include "data/lab_import.hpp"
#include "sensors/arrival.hpp"
#include "sensors/photo_cell.hpp"
#include "support.hpp"
#include "tools/inspect.hpp"

using namespace flume;
using flume::test::same_bits;
using Catch::Matchers::Contains;
namespace fs = std::filesystem;

namespace {

const fs::path kExamples = fs::path(FLUME_SOURCE_DIR) / ".." / "shared" / "lab-examples";

// This process's folder of spoiled copies, removed when the tests end.
const fs::path& scratch() { return test::scratch_dir(); }

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

void spit(const fs::path& p, const std::string& s) { std::ofstream(p, std::ios::binary) << s; }

// A copy of an example's test.toml and logger.csv under a fresh name.
fs::path copy_of(const std::string& name, const std::string& example = "EX") {
  const fs::path dir = scratch() / name;
  fs::remove_all(dir);
  fs::create_directories(dir);
  for (const char* f : {"test.toml", "logger.csv"}) fs::copy_file(kExamples / example / f, dir / f);
  return dir;
}

// The file's lines, without their ends (the last one kept even when empty).
std::vector<std::string> lines_of(const fs::path& p) {
  std::vector<std::string> out;
  std::istringstream in(slurp(p));
  for (std::string l; std::getline(in, l);) out.push_back(l);
  return out;
}

void write_lines(const fs::path& p, const std::vector<std::string>& lines, bool final_newline = true) {
  std::string s;
  for (std::size_t i = 0; i < lines.size(); ++i) s += lines[i] + (i + 1 < lines.size() || final_newline ? "\n" : "");
  spit(p, s);
}

std::vector<std::string> cells_of(const std::string& line) {
  std::vector<std::string> out;
  std::stringstream ss(line);
  for (std::string c; std::getline(ss, c, ',');) out.push_back(c);
  if (!line.empty() && line.back() == ',') out.emplace_back();
  return out;
}

std::string joined(const std::vector<std::string>& cells) {
  std::string s;
  for (std::size_t i = 0; i < cells.size(); ++i) s += (i ? "," : "") + cells[i];
  return s;
}

// Edits the logger.csv of `dir`: line numbers are 1-based, as in the messages.
template <class Edit>
void edit_log(const fs::path& dir, Edit edit, bool final_newline = true) {
  std::vector<std::string> lines = lines_of(dir / "logger.csv");
  edit(lines);
  write_lines(dir / "logger.csv", lines, final_newline);
}

void set_cell(std::vector<std::string>& lines, std::size_t line, std::size_t column, const std::string& value) {
  std::vector<std::string> c = cells_of(lines[line - 1]);
  c[column - 1] = value;
  lines[line - 1] = joined(c);
}

void edit_toml(const fs::path& dir, const std::string& from, const std::string& to) {
  std::string s = slurp(dir / "test.toml");
  const std::size_t at = s.find(from);
  REQUIRE(at != std::string::npos);
  spit(dir / "test.toml", s.replace(at, from.size(), to));
}

// The line (1-based) of test.toml on which `text` first stands.
std::size_t toml_line(const fs::path& dir, const std::string& text) {
  const std::string s = slurp(dir / "test.toml");
  const std::size_t at = s.find(text);
  REQUIRE(at != std::string::npos);
  return std::size_t(std::count(s.begin(), s.begin() + std::ptrdiff_t(at), '\n')) + 1;
}

// Imports as `flume import` does; the warnings on success.
std::vector<std::string> import_warnings(const fs::path& dir) {
  const TestFile t = import_lab_export(dir.string());
  write_test_file((dir.string() + ".h5"), t);
  return t.warnings;
}

// An import that must fail: its one message, after checking that nothing was written.
std::string import_error(const fs::path& dir) {
  const std::string out = dir.string() + ".h5";
  std::string message;
  try {
    write_test_file(out, import_lab_export(dir.string()));
  } catch (const ImportError& e) {
    message = e.what();
  }
  CHECK_FALSE(fs::exists(out));
  CHECK_FALSE(fs::exists(out + ".partial"));
  INFO(message);
  CHECK_FALSE(message.empty());
  return message;
}

std::string log_at(const fs::path& dir, std::size_t line) { return (dir / "logger.csv").string() + ":" + std::to_string(line); }

const InstrumentRecord& find(const TestFile& t, const std::string& id) {
  for (const InstrumentRecord& r : t.instruments)
    if (r.id == id) return r;
  FAIL("no instrument " << id);
  return t.instruments.front();
}

// A small PNG of the given size: grey levels or RGB from a pattern.
std::string png_of(int w, int h, bool rgb, int seed) {
  png_image img{};
  img.version = PNG_IMAGE_VERSION;
  img.width = png_uint_32(w), img.height = png_uint_32(h);
  img.format = rgb ? PNG_FORMAT_RGB : PNG_FORMAT_GRAY;
  std::vector<std::uint8_t> px(PNG_IMAGE_SIZE(img));
  for (std::size_t i = 0; i < px.size(); ++i) px[i] = std::uint8_t((i * 7 + std::size_t(seed) * 31) & 0xff);
  png_alloc_size_t size = 0;
  REQUIRE(png_image_write_to_memory(&img, nullptr, &size, 0, px.data(), 0, nullptr));
  std::string out(size, '\0');
  REQUIRE(png_image_write_to_memory(&img, out.data(), &size, 0, px.data(), 0, nullptr));
  return out;
}

const char* const kCamera = R"(
[[camera]]
id = "side"
fps = 200
width_px = 32
height_px = 16
exposure_s = 0.001
fx_px = 800
fy_px = 800
cx_px = 16
cy_px = 8
rvec = [1.5708, 0, 0]
tvec_m = [-0.5, 0.1, 1.0]
)";

}  // namespace

TEST_CASE("EX imports with no warning, on the time since the release", "[import]") {
  const TestFile t = import_lab_export((kExamples / "EX").string());
  CHECK(t.warnings.empty());
  CHECK(t.origin == "measured");
  CHECK(t.test.id == "EX");
  REQUIRE(t.instruments.size() == 12);
  const InstrumentRecord& p3 = find(t, "P03");
  REQUIRE(p3.time_s.size() == 26000);
  CHECK(p3.time_s.front() == Approx(-0.1).margin(1e-12));  // logger clock 0, the release at 0.1 s
  CHECK(p3.time_s[1000] == Approx(0.0).margin(1e-12));
  CHECK(p3.values[2] == 4.7784);                          // logger.csv line 4, column 4
  CHECK(p3.unit == "V");
  CHECK_THAT(p3.declaration, Contains("tau_to_dark_s") && Contains("P03_V"));
  const InstrumentRecord& l2 = find(t, "L2");
  REQUIRE(l2.derived.size() == 1);
  CHECK(l2.derived[0].first == "depth_mm");
  CHECK(l2.values.back() == 281.8);
  CHECK(l2.derived[0].second.back() == Approx(300 - 281.8).epsilon(1e-12));
  // Every file of the folder, verbatim.
  REQUIRE(t.raw.size() == 4);
  for (const RawFile& f : t.raw) CHECK(f.bytes.view() == slurp(kExamples / "EX" / f.path));
}

TEST_CASE("a test file written and read back is the same, field by field", "[import][roundtrip]") {
  // EXB (baffle rows, a barrier, a load cell) with a camera and three frames, one of them skipped.
  const fs::path dir = copy_of("roundtrip", "EXB");
  spit(dir / "test.toml", slurp(dir / "test.toml") + kCamera);
  fs::create_directories(dir / "frames" / "side");
  for (int k : {0, 1, 3}) spit(dir / "frames" / "side" / ("00000" + std::to_string(k) + ".png"), png_of(32, 16, true, k));
  TestFile t = import_lab_export(dir.string());
  REQUIRE(t.warnings.size() == 1);
  CHECK_THAT(t.warnings[0], Contains("000003.png: 1 frame(s) missing before it"));
  REQUIRE(t.frames.size() == 1);
  CHECK(t.frames[0].channels == 3);
  CHECK(t.frames[0].time_s == std::vector<double>{0.0, 0.005, 0.015});

  for (const char* origin : {"measured", "emulated"}) {
    if (std::string(origin) == "emulated") {  // what a replay adds: ground truth and the scene
      t.origin = origin;
      t.scene_text = "[flume]\nlength_m = 2.0\n";
      t.instruments[0].truth = {{"count", std::vector<double>(t.instruments[0].time_s.size(), 1.5)}};
      t.instruments[0].truth_values = {{"front_arrival_s", 0.25}, {"response_delay_s", 0.04}};
    }
    const std::string path = (scratch() / (std::string("roundtrip-") + origin + ".h5")).string();
    write_test_file(path, t);
    CHECK_FALSE(fs::exists(path + ".partial"));
    const TestFile b = read_test_file(path);
    CHECK(b.origin == t.origin);
    CHECK(b.scene_text == t.scene_text);
    CHECK(b.warnings == t.warnings);
    CHECK(b.raw == t.raw);
    CHECK(b.frames == t.frames);
    const LabTest &x = t.test, &y = b.test;
    CHECK(y.path == x.path);
    CHECK(y.text == x.text);
    CHECK(y.format == x.format);
    CHECK((y.id == x.id && y.date == x.date && y.note == x.note));
    CHECK((y.flume.length_m == x.flume.length_m && y.flume.width_m == x.flume.width_m &&
           y.flume.inclination_deg == x.flume.inclination_deg && y.flume.base == x.flume.base &&
           y.flume.side_walls == x.flume.side_walls));
    CHECK(y.container.back_wall_x_m == x.container.back_wall_x_m);
    CHECK((y.gate.lift_speed_m_s == x.gate.lift_speed_m_s && y.gate.height_m == x.gate.height_m));
    CHECK((y.material.name == x.material.name && y.material.grain_diameter_min_m == x.material.grain_diameter_min_m &&
           y.material.grain_diameter_max_m == x.material.grain_diameter_max_m &&
           y.material.grain_density_kg_m3 == x.material.grain_density_kg_m3 &&
           y.material.released_mass_kg == x.material.released_mass_kg));
    CHECK(y.logger_file == x.logger_file);
    REQUIRE(y.baffle_rows.size() == 2);
    for (std::size_t i = 0; i < 2; ++i)
      CHECK((y.baffle_rows[i].x_m == x.baffle_rows[i].x_m && y.baffle_rows[i].length_m == x.baffle_rows[i].length_m &&
             y.baffle_rows[i].height_m == x.baffle_rows[i].height_m &&
             y.baffle_rows[i].baffles_y_m == x.baffle_rows[i].baffles_y_m));
    REQUIRE(y.barrier);
    CHECK((y.barrier->x_m == x.barrier->x_m && y.barrier->height_m == x.barrier->height_m));
    CHECK(y.instruments.photo.size() == x.instruments.photo.size());
    CHECK(y.instruments.cameras.size() == 1);
    REQUIRE(b.instruments.size() == t.instruments.size());
    for (std::size_t k = 0; k < t.instruments.size(); ++k) {
      const InstrumentRecord &r = t.instruments[k], &s = b.instruments[k];
      INFO(origin << " " << r.id);
      CHECK((s.id == r.id && s.kind == r.kind && s.unit == r.unit && s.column == r.column));
      CHECK((s.x_m == r.x_m && s.y_m == r.y_m && s.declaration == r.declaration));
      CHECK(same_bits(s.time_s, r.time_s));
      CHECK(same_bits(s.values, r.values));
      REQUIRE(s.derived.size() == r.derived.size());
      for (std::size_t d = 0; d < r.derived.size(); ++d)
        CHECK((s.derived[d].first == r.derived[d].first && same_bits(s.derived[d].second, r.derived[d].second)));
      REQUIRE(s.truth.size() == r.truth.size());
      for (std::size_t d = 0; d < r.truth.size(); ++d)
        CHECK((s.truth[d].first == r.truth[d].first && same_bits(s.truth[d].second, r.truth[d].second)));
      CHECK(s.truth_values == r.truth_values);
    }
    // The fields as attributes, for readers without a TOML parser (h5py, MATLAB).
    h5::File f = h5::File::open(path, false);
    const h5::Group m = f.root().open_group("metadata");
    CHECK(m.attr_text("test.id") == "EXB");
    CHECK(m.attr_double("flume.length_m") == 2.0);
    CHECK(m.attr_double("logger.rate_hz") == 10000);
    CHECK(m.attr_int("logger.adc_bits") == 16);
    CHECK(m.attr_double("barrier.x_m") == 2.0);
    CHECK(m.open_group("baffle_row").open_group("001").read_table("baffles_y_m", 2) ==
          std::vector<double>{0.035, 0.055, 0.09, 0.11, 0.145, 0.165});
    CHECK(f.root().open_group("import").attr_int("count") == 1);
    std::vector<hsize_t> dims;
    CHECK(f.root().open_group("frames").open_group("side").read_uint8("images", dims).size() == 3 * 16 * 32 * 3);
    CHECK(dims == std::vector<hsize_t>{3, 16, 32, 3});
  }
}

TEST_CASE("a test file is written whole or not at all", "[import][roundtrip]") {
  const TestFile t = import_lab_export((kExamples / "EX").string());
  // The final name is taken by a folder: the rename fails, and the partial file goes.
  const fs::path blocked = scratch() / "blocked.h5";
  fs::create_directories(blocked / "inside");
  CHECK_THROWS_AS(write_test_file(blocked.string(), t), h5::H5Error);
  CHECK_FALSE(fs::exists(blocked.string() + ".partial"));
  CHECK_THROWS_WITH(read_test_file((kExamples / "EX" / "test.toml").string()), Contains("cannot open as an HDF5 file"));
}

TEST_CASE("recoverable faults in the log are warnings naming file, line and column", "[import][corrupt]") {
  SECTION("the last line cut short is dropped") {
    const fs::path dir = copy_of("cut");
    edit_log(dir, [](auto& l) { l.back() = l.back().substr(0, 30); }, false);
    const auto w = import_warnings(dir);
    REQUIRE(w.size() == 1);
    CHECK_THAT(w[0], Contains(log_at(dir, 26001) + ": the last line is cut short (5 of 13 cells, no end of line); dropped"));
    CHECK(find(read_test_file(dir.string() + ".h5"), "P01").values.size() == 25999);
  }
  SECTION("an empty cell and a NaN cell are filled from their neighbours") {
    const fs::path dir = copy_of("empty-cell");
    edit_log(dir, [](auto& l) {
      set_cell(l, 1234, 4, "");
      set_cell(l, 2000, 12, "NaN");
    });
    const auto w = import_warnings(dir);
    REQUIRE(w.size() == 2);
    CHECK(w[0] == log_at(dir, 1234) + ": column 4 (P03_V): empty cell, filled by linear interpolation");
    CHECK(w[1] == log_at(dir, 2000) + ": column 12 (L1_mm): NaN cell, filled by linear interpolation");
    const auto v = find(read_test_file(dir.string() + ".h5"), "P03").values;
    CHECK(v[1232] == 0.5 * (v[1231] + v[1233]));  // line 1234 is row 1232
  }
  SECTION("a duplicated row is dropped") {
    const fs::path dir = copy_of("duplicate");
    edit_log(dir, [](auto& l) { l.insert(l.begin() + 500, l[499]); });
    const auto w = import_warnings(dir);
    REQUIRE(w.size() == 1);
    CHECK(w[0] == log_at(dir, 501) + ": column 1 (time_s): 0.0498 s repeats the time stamp of line 500: a duplicated sample, dropped");
    CHECK(find(read_test_file(dir.string() + ".h5"), "P01").values.size() == 26000);
  }
  SECTION("one missing sample is filled, the clock kept even") {
    const fs::path dir = copy_of("gap");
    edit_log(dir, [](auto& l) { l.erase(l.begin() + 700); });  // line 701, logger time 0.0699 s
    const auto w = import_warnings(dir);
    REQUIRE(w.size() == 1);
    CHECK(w[0] == log_at(dir, 701) + ": column 1 (time_s): 0.07 s follows 0.0698 s (line 700): one sample missing, filled by linear interpolation");
    const TestFile t = read_test_file(dir.string() + ".h5");
    const InstrumentRecord& r = find(t, "P05");
    REQUIRE(r.time_s.size() == 26000);
    CHECK(r.time_s[699] == Approx(0.0699 - 0.1).margin(1e-12));  // the filled sample
  }
  SECTION("an undeclared column is kept raw, not imported") {
    const fs::path dir = copy_of("extra-column");
    edit_log(dir, [](auto& l) {
      l[0] += ",T_C";
      for (std::size_t i = 1; i < l.size(); ++i) l[i] += ",21.5";
    });
    const auto w = import_warnings(dir);
    REQUIRE(w.size() == 1);
    CHECK(w[0] == log_at(dir, 1) + ": column 14 (T_C): not declared in test.toml; kept in /raw, not imported");
    const TestFile t = read_test_file(dir.string() + ".h5");
    CHECK(t.instruments.size() == 12);
    CHECK(t.raw[0].path == "logger.csv");
    CHECK(t.raw[0].bytes.view() == slurp(dir / "logger.csv"));
  }
  SECTION("a photo channel stuck at the ADC limit") {
    const fs::path dir = copy_of("stuck");
    edit_log(dir, [](auto& l) {
      for (std::size_t line = 5000; line < 6000; ++line) set_cell(l, line, 8, "9.9998");
    });
    const auto w = import_warnings(dir);
    REQUIRE(w.size() == 1);
    CHECK(w[0] == log_at(dir, 5000) + ": column 8 (P07_V): stuck at the ADC limit (9.9998 V) for 0.1 s, to line 5999");
  }
  SECTION("an unknown key in test.toml") {
    const fs::path dir = copy_of("unknown-key");
    edit_toml(dir, "noise_mm = 0.1", "noise_mm = 0.1\nnoise_colour = \"pink\"");
    const auto w = import_warnings(dir);
    REQUIRE(w.size() == 1);
    CHECK(w[0] == (dir / "test.toml").string() + ":" + std::to_string(toml_line(dir, "noise_colour")) +
                      ":16: 'laser.noise_colour': unknown key, ignored");  // where its value stands
  }
}

TEST_CASE("fatal faults in the log are one error naming file, line and column, and write nothing", "[import][corrupt]") {
  SECTION("two empty cells in a row") {
    const fs::path dir = copy_of("two-empty");
    edit_log(dir, [](auto& l) { set_cell(l, 300, 3, ""), set_cell(l, 301, 3, ""); });
    CHECK(import_error(dir) == log_at(dir, 301) + ": column 3 (P02_V): empty cell, and the sample before it is missing too: only single missing samples are filled");
  }
  SECTION("swapped time stamps: the clock goes back") {
    const fs::path dir = copy_of("swapped");
    edit_log(dir, [](auto& l) {
      std::vector<std::string> a = cells_of(l[599]), b = cells_of(l[600]);
      std::swap(a[0], b[0]);
      l[599] = joined(a), l[600] = joined(b);
    });
    CHECK(import_error(dir) == log_at(dir, 601) + ": column 1 (time_s): the clock goes back: 0.0598 s follows 0.0599 s (line 600)");
  }
  SECTION("a gap of several samples") {
    const fs::path dir = copy_of("long-gap");
    edit_log(dir, [](auto& l) { l.erase(l.begin() + 100, l.begin() + 103); });
    CHECK(import_error(dir) == log_at(dir, 101) + ": column 1 (time_s): 0.0102 s follows 0.0098 s (line 100): 3 samples missing; only a single missing sample is filled");
  }
  SECTION("a dropped column") {
    const fs::path dir = copy_of("dropped-column");
    edit_log(dir, [](auto& l) {
      for (auto& line : l) {
        std::vector<std::string> c = cells_of(line);
        c.erase(c.begin() + 5);
        line = joined(c);
      }
    });
    CHECK(import_error(dir) == log_at(dir, 1) + ": no column \"P05_V\" in the header, which test.toml declares for sensor P05");
  }
  SECTION("a renamed column") {
    const fs::path dir = copy_of("renamed-column");
    edit_log(dir, [](auto& l) { set_cell(l, 1, 4, "P3_V"); });
    CHECK(import_error(dir) == log_at(dir, 1) + ": no column \"P03_V\" in the header, which test.toml declares for sensor P03");
  }
  SECTION("a column named twice") {
    const fs::path dir = copy_of("twice");
    edit_log(dir, [](auto& l) { set_cell(l, 1, 5, "P03_V"); });
    CHECK(import_error(dir) == log_at(dir, 1) + ": column 5 (P03_V): named twice (also column 4)");
  }
  SECTION("a row with a cell missing, and one with a cell too many") {
    const fs::path dir = copy_of("short-row");
    edit_log(dir, [](auto& l) {
      std::vector<std::string> c = cells_of(l[1999]);
      c.pop_back();
      l[1999] = joined(c);
    });
    CHECK(import_error(dir) == log_at(dir, 2000) + ": 12 cells, the header has 13 (a column missing)");
    const fs::path dir2 = copy_of("long-row");
    edit_log(dir2, [](auto& l) { l[9] += ",1.0"; });
    CHECK(import_error(dir2) == log_at(dir2, 10) + ": 14 cells, the header has 13 (a column too many)");
  }
  SECTION("a value outside the ADC range") {
    const fs::path dir = copy_of("eleven-volts");
    edit_log(dir, [](auto& l) { set_cell(l, 3000, 2, "11.0000"); });
    CHECK(import_error(dir) == log_at(dir, 3000) + ": column 2 (P01_V): 11 V lies outside the ADC range 0..10 V");
  }
  SECTION("a cell that is not a number") {
    const fs::path dir = copy_of("not-a-number");
    edit_log(dir, [](auto& l) { set_cell(l, 4321, 7, "4.77x"); });
    CHECK(import_error(dir) == log_at(dir, 4321) + ": column 7 (P06_V): not a number: \"4.77x\"");
  }
  SECTION("an empty time stamp") {
    const fs::path dir = copy_of("no-time");
    edit_log(dir, [](auto& l) { set_cell(l, 50, 1, ""); });
    CHECK(import_error(dir) == log_at(dir, 50) + ": column 1 (time_s): empty time stamp");
  }
  SECTION("a log at another rate than declared") {
    const fs::path dir = copy_of("rate-5k");
    edit_toml(dir, "rate_hz = 10000", "rate_hz = 5000");
    CHECK(import_error(dir) == log_at(dir, 3) + ": column 1 (time_s): 0.0001 s lies off the logger's sampling grid (5000 Hz from 0 s, line 2)");
    const fs::path dir2 = copy_of("rate-20k");
    edit_toml(dir2, "rate_hz = 10000", "rate_hz = 20000");
    CHECK(import_error(dir2) == log_at(dir2, 3) + ": column 1 (time_s): 25999 of 51999 samples missing (over 1 %): does logger.rate_hz = 20000 match the log?");
  }
  SECTION("the log missing") {
    const fs::path dir = copy_of("no-log");
    fs::remove(dir / "logger.csv");
    CHECK(import_error(dir) == (dir / "logger.csv").string() + ": missing (every lab export has it)");
  }
}

TEST_CASE("fatal faults in test.toml name the file, the line and the column of the key", "[import][corrupt]") {
  const std::string toml = "test.toml";
  auto at = [&](const fs::path& dir, const std::string& text, int column) {
    return (dir / toml).string() + ":" + std::to_string(toml_line(dir, text)) + ":" + std::to_string(column) + ": ";
  };
  SECTION("an unknown sensor kind") {
    const fs::path dir = copy_of("sonar");
    edit_toml(dir, "kind = \"laser\"", "kind = \"sonar\"");
    CHECK(import_error(dir) == at(dir, "kind = \"sonar\"", 8) + "'sensor[10].kind': unknown sensor kind \"sonar\" (photo, laser or load)");
  }
  SECTION("a required key missing: where its table begins") {
    const fs::path dir = copy_of("no-rate");
    edit_toml(dir, "rate_hz = 10000\n", "");
    CHECK(import_error(dir) == at(dir, "[logger]", 1) + "'logger.rate_hz': is required");
    const fs::path dir2 = copy_of("no-id");
    edit_toml(dir2, "id = \"EX\"\n", "");
    CHECK(import_error(dir2) == at(dir2, "[test]", 1) + "'test.id': is required (a non-empty string)");
    const fs::path dir3 = copy_of("no-x");
    edit_toml(dir3, "x_m = 1.05\n", "");
    const std::string sensor_table = (dir3 / toml).string() + ":" + std::to_string(toml_line(dir3, "id = \"L1\"") - 1) + ":1: ";
    CHECK(import_error(dir3) == sensor_table + "'sensor[10].x_m': is required");  // at L1's [[sensor]]
  }
  SECTION("a required table missing, and the format") {
    const fs::path dir = copy_of("no-material");
    edit_toml(dir, "[material]", "[materials]");
    CHECK(import_error(dir) == (dir / toml).string() + ":1:1: 'material': the table [material] is required");
    const fs::path dir2 = copy_of("no-format");
    edit_toml(dir2, "format = \"flume-lab-export/1\"\n", "");
    CHECK(import_error(dir2) == (dir2 / toml).string() + ":1:1: 'format': is required (\"flume-lab-export/1\")");
    const fs::path dir3 = copy_of("format-2");
    edit_toml(dir3, "flume-lab-export/1", "flume-lab-export/2");
    CHECK(import_error(dir3) == (dir3 / toml).string() + ":1:10: 'format': must be \"flume-lab-export/1\" (got \"flume-lab-export/2\")");
  }
  SECTION("not TOML") {
    const fs::path dir = copy_of("not-toml");
    edit_toml(dir, "[flume]", "[flume");
    CHECK_THAT(import_error(dir), Contains((dir / toml).string() + ": not valid TOML at line " + std::to_string(toml_line(dir, "[flume"))));
  }
}

TEST_CASE("frames: checked against the declared camera", "[import][frames]") {
  const fs::path dir = copy_of("frames");
  spit(dir / "test.toml", slurp(dir / "test.toml") + kCamera);
  fs::create_directories(dir / "frames" / "side");
  fs::create_directories(dir / "frames" / "top");
  spit(dir / "frames" / "side" / "000000.png", png_of(32, 16, false, 0));
  spit(dir / "frames" / "top" / "000000.png", png_of(32, 16, false, 0));
  spit(dir / "frames" / "side" / "notes.txt", "focus checked");
  const auto w = import_warnings(dir);
  REQUIRE(w.size() == 2);
  CHECK(w[0] == (dir / "frames/side/notes.txt").string() + ": not a frame (frames/<camera>/NNNNNN.png); kept in /raw, not imported");
  CHECK(w[1] == (dir / "frames/top").string() + ": no [[camera]] with id \"top\" in test.toml (so no frame rate); its frames are kept in /raw, not imported");
  fs::remove(dir.string() + ".h5");
  spit(dir / "frames" / "side" / "000001.png", png_of(640, 480, false, 0));
  CHECK(import_error(dir) == (dir / "frames/side/000001.png").string() + ": 640 x 480 pixels; test.toml's camera \"side\" is 32 x 16");
  spit(dir / "frames" / "side" / "000001.png", "not a png");
  CHECK_THAT(import_error(dir), Contains((dir / "frames/side/000001.png").string() + ": not a readable PNG"));
}

TEST_CASE("EX's imported photo signals against the LIGGGHTS ground truth behind them", "[import][arrival]") {
  // The truth of reference-probes.csv: the first sample from which the cell stays covered (a grain
  // centre within the shading half width) for 5 ms. Its front is mostly led by saltating grains
  // that cover a cell for 3-15 ms at a time, which a CdS cell with tau_to_dark = 15 ms (10 ms to
  // the threshold, plus the hold) cannot see: the signal's front is that of the first cover lasting the
  // response delay and the hold. So (1) every cell's front from the imported signal must match the
  // same method applied to the noise-free signal of the probes' own counts, within a sample plus
  // the noise jitter: the import and its clock are right; (2) where the first 5 ms cover lasts
  // that long (a dense front), it must match the truth itself within the same bound; (3) the
  // difference from the truth at every cell is reported.
  const TestFile t = import_lab_export((kExamples / "EX").string());
  auto probes = test::read_csv((kExamples / "EX" / "reference-probes.csv").string());
  const std::vector<double>& probe_t = probes.at("t_s");
  const LoggerDecl& logger = t.test.instruments.logger;
  const double sample_s = 1.0 / logger.rate_hz;
  // Probe row j is logged at the release + j / rate (the example's convention, tests/test_photo_cell.cpp).
  const std::size_t release_row = std::size_t(std::llround(logger.release_time_s * logger.rate_hz));
  double worst_signal_s = 0, worst_truth_s = 0, worst_dense_s = 0;
  std::string worst_truth_id, missed;
  int dense = 0;
  for (const PhotoDecl& p : t.test.instruments.photo) {
    const PhotoCircuit& c = p.circuit;
    const InstrumentRecord& r = find(t, p.id);
    const PhotoArrival a = photo_arrival(c, r.time_s, r.values);
    std::vector<double> lit, chain_t, chain_v;
    PhotoCell cell(c, c.illuminance_open_lux);
    const std::vector<double>& count = probes.at(p.id + "_grains");
    for (std::size_t j = 0; j < count.size() && release_row + j < r.time_s.size(); ++j) {
      lit.push_back(count[j] > 0 ? 0.0 : 1.0);
      chain_t.push_back(r.time_s[release_row + j]);
      chain_v.push_back(cell.advance(count[j] > 0 ? c.illuminance_covered_lux : c.illuminance_open_lux, sample_s));
    }
    const double truth_s = sustained_below_s(probe_t, lit, 0.5);
    const double long_cover_s = sustained_below_s(probe_t, lit, 0.5, a.delay_s + kArrivalHold_s);
    const double chain_s = photo_arrival(c, chain_t, chain_v).front_s;
    const double allowed_s = sample_s + test::crossing_jitter_s(c);
    INFO(p.id << ": front " << a.front_s << " s (crossing " << a.crossing_s << " s - delay " << a.delay_s
              << " s), noise-free signal of the counts " << chain_s << " s, truth " << truth_s
              << " s, first cover lasting delay + hold " << long_cover_s << " s; allowed " << allowed_s << " s");
    CHECK(std::isnan(a.front_s) == std::isnan(chain_s));
    if (!std::isnan(chain_s)) {
      CHECK(std::abs(a.front_s - chain_s) <= allowed_s);
      worst_signal_s = std::max(worst_signal_s, std::abs(a.front_s - chain_s));
    }
    if (truth_s == long_cover_s) {
      ++dense;
      CHECK(std::abs(a.front_s - truth_s) <= allowed_s);
      worst_dense_s = std::max(worst_dense_s, std::abs(a.front_s - truth_s));
    }
    if (std::isnan(a.front_s)) missed += " " + p.id;
    else if (std::abs(a.front_s - truth_s) > worst_truth_s) worst_truth_s = std::abs(a.front_s - truth_s), worst_truth_id = p.id;
    std::printf("  %s: front %.4f s, noise-free signal of the counts %.4f s, truth (5 ms cover) %.4f s, "
                "first cover lasting delay + hold %.4f s\n",
                p.id.c_str(), a.front_s, chain_s, truth_s, long_cover_s);
  }
  std::printf("EX arrivals: worst |front - same method on the counts' signal| = %.3f ms; on the %d dense fronts "
              "worst |front - truth| = %.3f ms; worst |front - truth| over the cells with a front = %.1f ms (%s); "
              "no front within the log:%s\n",
              worst_signal_s * 1e3, dense, worst_dense_s * 1e3, worst_truth_s * 1e3, worst_truth_id.c_str(), missed.c_str());
  CHECK(dense >= 1);
}

TEST_CASE("inspect summarises EX", "[import][inspect]") {
  const std::string path = (scratch() / "inspect-ex.h5").string();
  write_test_file(path, import_lab_export((kExamples / "EX").string()));
  const TestSummary s = summarize(read_test_file(path, TestParts::no_raw_or_frames));
  REQUIRE(s.instruments.size() == 12);
  for (const InstrumentLine& l : s.instruments) CHECK(l.rate_hz == Approx(10000).epsilon(1e-9));
  CHECK(s.from_s == Approx(-0.1).margin(1e-9));
  CHECK(s.to_s == Approx(2.4999).margin(1e-9));
  REQUIRE(s.arrivals.size() == 10);
  CHECK(s.arrivals[0].id == "P01");
  // The threshold lies between the steady levels, nearer the open one (the conductance midpoint).
  CHECK(s.arrivals[0].threshold_v < s.arrivals[0].open_v);
  CHECK(s.arrivals[0].threshold_v > 0.5 * (s.arrivals[0].open_v + s.arrivals[0].covered_v));
  for (std::size_t k = 0; k < s.velocities.size(); ++k) {
    const VelocityLine& v = s.velocities[k];
    CHECK(v.velocity_m_s == Approx(v.distance_m / v.time_s));
    CHECK((v.velocity_m_s > 0.5 && v.velocity_m_s < 5));
  }
  REQUIRE(s.depths.size() == 2);
  CHECK(s.depths[0].peak > 10);
  CHECK(s.warnings.empty());
  const std::string text = summary_text(s, path);
  CHECK_THAT(text, Contains("measured test \"EX\" of 2026-11-20") && Contains("conductance is midway") &&
                       Contains("5 ms") && Contains("response delay") && Contains("P01    -> P02") &&
                       Contains("Maximum depth at each laser") && Contains("Import warnings: 0"));
  const std::string json = summary_json(s, path);
  CHECK_THAT(json, Contains("\"arrivals\": [{\"id\": \"P01\"") && Contains("\"warnings_count\": 0"));
}
