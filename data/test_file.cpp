#include "data/test_file.hpp"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <filesystem>

#include "data/instrument_io.hpp"

namespace flume {
namespace {

namespace fs = std::filesystem;

// test.toml's fields as attributes named by their keys, for readers without a TOML parser.
void write_metadata(h5::Group& root, const LabTest& t) {
  h5::Group m = root.group("metadata");
  m.attr("source", t.path);
  m.write_text("test.toml", t.text);
  m.attr("format", t.format);
  m.attr("test.id", t.id);
  m.attr("test.date", t.date);
  m.attr("test.note", t.note);
  m.attr("flume.length_m", t.flume.length_m);
  m.attr("flume.width_m", t.flume.width_m);
  m.attr("flume.inclination_deg", t.flume.inclination_deg);
  m.attr("flume.base", t.flume.base);
  m.attr("flume.side_walls", t.flume.side_walls);
  m.attr("container.back_wall_x_m", t.container.back_wall_x_m);
  m.attr("gate.lift_speed_m_s", t.gate.lift_speed_m_s);
  m.attr("gate.height_m", t.gate.height_m);
  m.attr("material.name", t.material.name);
  m.attr("material.grain_diameter_min_m", t.material.grain_diameter_min_m);
  m.attr("material.grain_diameter_max_m", t.material.grain_diameter_max_m);
  m.attr("material.grain_density_kg_m3", t.material.grain_density_kg_m3);
  m.attr("material.released_mass_kg", t.material.released_mass_kg);
  const LoggerDecl& l = t.instruments.logger;
  m.attr("logger.file", t.logger_file);
  m.attr("logger.rate_hz", l.rate_hz);
  m.attr("logger.release_time_s", l.release_time_s);
  m.attr("logger.adc_bits", std::int64_t(l.adc_bits));
  m.attr("logger.adc_range_v", l.adc_range_v);
  if (t.barrier) {
    m.attr("barrier.x_m", t.barrier->x_m);
    m.attr("barrier.height_m", t.barrier->height_m);
  }
  if (t.baffle_rows.empty()) return;
  h5::Group rows = m.group("baffle_row");
  for (std::size_t i = 0; i < t.baffle_rows.size(); ++i) {
    const BaffleRowSpec& b = t.baffle_rows[i];
    char name[24];
    std::snprintf(name, sizeof name, "%03zu", i);
    h5::Group g = rows.group(name);
    g.attr("x_m", b.x_m);
    g.attr("length_m", b.length_m);
    g.attr("height_m", b.height_m);
    std::vector<double> y;
    for (auto [from, to] : b.baffles_y_m) y.insert(y.end(), {from, to});
    g.write_table("baffles_y_m", y, 2);
  }
}

// /raw mirrors the export folder: a group per folder, a uint8 dataset per file.
void write_raw(h5::Group& root, const std::vector<RawFile>& files) {
  const h5::Group raw = root.group("raw");
  for (const RawFile& f : files) {
    const fs::path p(f.path), dir = p.parent_path();
    if (dir.empty()) {
      raw.write_bytes(f.path, f.bytes.view());
      continue;
    }
    auto folder = dir.begin();
    h5::Group g = raw.group(folder->string());
    while (++folder != dir.end()) g = g.group(folder->string());
    g.write_bytes(p.filename().string(), f.bytes.view());
  }
}

void read_raw(const h5::Group& g, const std::string& prefix, std::vector<RawFile>& out) {
  for (const std::string& name : g.children()) {
    if (g.is_group(name)) read_raw(g.open_group(name), prefix + name + "/", out);
    else out.push_back({prefix + name, FileBytes(g.read_bytes(name))});
  }
}

std::vector<std::string> lines_of(const std::string& text) {
  std::vector<std::string> out;
  for (std::size_t from = 0; from < text.size();) {
    const std::size_t end = std::min(text.find('\n', from), text.size());
    out.push_back(text.substr(from, end - from));
    from = end + 1;
  }
  return out;
}

}  // namespace

FileBytes::FileBytes(std::string bytes) {
  auto owned = std::make_shared<const std::string>(std::move(bytes));
  view_ = *owned;
  keep_ = std::move(owned);
}

FileBytes FileBytes::map(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY);
  struct stat st{};
  if (fd < 0 || ::fstat(fd, &st) != 0) {
    if (fd >= 0) ::close(fd);
    throw std::runtime_error(path + ": cannot read the file");
  }
  FileBytes b;
  const std::size_t size = std::size_t(st.st_size);
  void* p = size ? ::mmap(nullptr, size, PROT_READ, MAP_PRIVATE | MAP_POPULATE, fd, 0) : nullptr;
  ::close(fd);  // the mapping stays valid
  if (p == MAP_FAILED) throw std::runtime_error(path + ": cannot map the file");
  if (p) {
    b.keep_ = std::shared_ptr<const void>(p, [size](const void* q) { ::munmap(const_cast<void*>(q), size); });
    b.view_ = std::string_view(static_cast<const char*>(p), size);
  }
  return b;
}

void write_test_file(const std::string& path, const TestFile& t) {
  const std::string partial = path + ".partial";
  try {
    h5::File file = h5::File::create(partial);
    h5::Group& root = file.root();
    root.attr("format", std::string(kTestFileFormat));
    root.attr("origin", t.origin);
    if (!t.test.text.empty()) write_metadata(root, t.test);
    if (!t.raw.empty()) write_raw(root, t.raw);
    write_instruments(root, t.test.instruments.logger, t.instruments);
    if (!t.frames.empty()) {
      h5::Group frames = root.group("frames");
      for (const CameraFrames& c : t.frames) {
        h5::Group g = frames.group(c.camera);
        std::vector<hsize_t> dims{c.time_s.size(), hsize_t(c.height_px), hsize_t(c.width_px)};
        if (c.channels > 1) dims.push_back(hsize_t(c.channels));
        g.write("images", c.pixels, dims);
        g.write("time_s", c.time_s);
      }
    }
    if (!t.scene_text.empty()) root.group("scene").write_text("text", t.scene_text);
    h5::Group import = root.group("import");
    std::string warnings;
    for (const std::string& w : t.warnings) warnings += w + "\n";
    import.write_text("warnings", warnings);
    import.attr("count", std::int64_t(t.warnings.size()));
    file.close();
    std::error_code ec;
    fs::rename(partial, path, ec);
    if (ec) throw h5::H5Error(path + ": cannot move the finished test file into place: " + ec.message());
  } catch (...) {
    std::error_code ec;
    fs::remove(partial, ec);
    throw;
  }
}

TestFile read_test_file(const std::string& path, TestParts parts) {
  h5::File file = h5::File::open(path, false);
  const h5::Group& root = file.root();
  const std::string format = root.has_attr("format") ? root.attr_text("format") : "";
  if (format != kTestFileFormat)
    throw h5::H5Error(path + ": not a test file (format \"" + format + "\", expected \"" + kTestFileFormat + "\")");
  TestFile t;
  t.origin = root.attr_text("origin");
  if (root.has("metadata")) {
    const h5::Group m = root.open_group("metadata");
    t.test = parse_lab_test(m.read_text("test.toml"), m.attr_text("source"));
  }
  if (parts == TestParts::all && root.has("raw")) read_raw(root.open_group("raw"), "", t.raw);
  if (root.has("instruments")) t.instruments = read_instruments(root.open_group("instruments"));
  if (parts == TestParts::all && root.has("frames")) {
    const h5::Group frames = root.open_group("frames");
    for (const std::string& camera : frames.children()) {
      const h5::Group g = frames.open_group(camera);
      CameraFrames c;
      c.camera = camera;
      std::vector<hsize_t> dims;
      c.pixels = g.read_uint8("images", dims);
      if (dims.size() < 3 || dims.size() > 4) throw h5::H5Error(path + ": " + g.path() + "/images is not (n, h, w[, 3])");
      c.height_px = int(dims[1]);
      c.width_px = int(dims[2]);
      c.channels = dims.size() == 4 ? int(dims[3]) : 1;
      c.time_s = g.read_doubles("time_s");
      t.frames.push_back(std::move(c));
    }
  }
  if (root.has("scene")) t.scene_text = root.open_group("scene").read_text("text");
  t.warnings = lines_of(root.open_group("import").read_text("warnings"));
  return t;
}

}  // namespace flume
