#include "data/lab_import.hpp"

#include <png.h>
#include <sys/mman.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <limits>
#include <map>

namespace flume {
namespace {

namespace fs = std::filesystem;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
// A time stamp may stray this far (in samples) from the sampling grid: the log prints the clock
// to fixed decimals (0.1 ms at 10 kHz, 0.15 samples at 3 kHz); further off, it is not this rate.
constexpr double kGridTolerance = 0.25;

// A vector with room for n, its memory backed by transparent huge pages where the kernel has them.
// A long log fills several GB of fresh memory, and on the project's VMs the page fault on each
// first touch of a 4 KiB page (about 11 us) costs more than the parsing; huge pages take 512 times
// fewer faults.
std::vector<double> huge_vector(std::size_t n) {
  std::vector<double> v;
  v.reserve(n);
  constexpr std::uintptr_t kHuge = std::uintptr_t(2) << 20;
  const auto begin = reinterpret_cast<std::uintptr_t>(v.data()), end = begin + n * sizeof(double);
  const std::uintptr_t from = (begin + kHuge - 1) & ~(kHuge - 1), to = end & ~(kHuge - 1);
  if (to > from) ::madvise(reinterpret_cast<void*>(from), to - from, MADV_HUGEPAGE);
  return v;
}

std::string num(double v) {
  char s[32];
  std::snprintf(s, sizeof s, "%.10g", v);
  return s;
}

// Every file of the export, verbatim, by its path in the folder (sorted, as /raw lists them).
std::vector<RawFile> read_folder(const fs::path& dir) {
  std::vector<RawFile> out;
  for (const auto& e : fs::recursive_directory_iterator(dir))
    if (e.is_regular_file()) {
      try {
        out.push_back({fs::relative(e.path(), dir).generic_string(), FileBytes::map(e.path().string())});
      } catch (const std::runtime_error& error) {
        throw ImportError(error.what());
      }
    }
  std::sort(out.begin(), out.end(), [](const RawFile& a, const RawFile& b) { return a.path < b.path; });
  return out;
}

// One declared channel of the log, as it is read.
struct Channel {
  std::string id, kind, unit, column, declaration;
  double x_m = 0, y_m = 0;
  double mount_distance_mm = 0;      // lasers: depth = mount distance - reading
  std::size_t index = 0;             // its column in the log, 0-based (0 is the clock)
  bool volts = false;                // photo cells: checked against the ADC
  std::vector<double> values;
  std::vector<std::size_t> holes;    // rows to fill
  std::int64_t last_hole = -2;
  std::size_t limit_run = 0, limit_from_line = 0, limit_to_line = 0;  // the current run at an ADC limit
  double limit_v = 0;
};

enum class Cell { ok, empty, nan, bad };

Cell parse_cell(const char* b, const char* e, double& v) {
  while (b < e && (*b == ' ' || *b == '\t')) ++b;
  while (e > b && (e[-1] == ' ' || e[-1] == '\t')) --e;
  if (b == e) return Cell::empty;
  if (*b == '+') ++b;  // from_chars takes no plus sign; a logger may print one
  const auto [end, ec] = std::from_chars(b, e, v);
  if (ec != std::errc() || end != e) return Cell::bad;
  if (std::isnan(v)) return Cell::nan;
  return std::isinf(v) ? Cell::bad : Cell::ok;
}

std::string trimmed(const char* b, const char* e) {
  while (b < e && (*b == ' ' || *b == '\t')) ++b;
  while (e > b && (e[-1] == ' ' || e[-1] == '\t')) --e;
  return std::string(b, e);
}

class LogReader {
 public:
  LogReader(const std::string& file, const LabTest& test, std::vector<std::string>& warnings)
      : file_(file), logger_(test.instruments.logger), warnings_(warnings) {
    for (const PhotoDecl& d : test.instruments.photo) add(d, "photo", "V").volts = true;
    for (const LaserDecl& d : test.instruments.lasers) add(d, "laser", "mm").mount_distance_mm = d.mount_distance_mm;
    for (const LoadDecl& d : test.instruments.loads) add(d, "load", "N");
    lsb_v_ = logger_.adc_range_v / double(1ull << logger_.adc_bits);
    stuck_samples_ = std::max<std::size_t>(1, std::size_t(std::llround(kStuckAtLimit_s * logger_.rate_hz)));
  }

  std::vector<InstrumentRecord> read(std::string_view text);

 private:
  template <class Decl>
  Channel& add(const Decl& d, const char* kind, const char* unit) {
    Channel c;
    c.id = d.id, c.kind = kind, c.unit = unit, c.column = d.column, c.declaration = d.declaration;
    c.x_m = d.x_m, c.y_m = d.y_m;
    channels_.push_back(std::move(c));
    return channels_.back();
  }
  std::string at(std::size_t line) const { return file_ + ":" + std::to_string(line); }
  std::string at(std::size_t line, std::size_t column) const {
    return at(line) + ": column " + std::to_string(column + 1) + " (" + header_[column] + ")";
  }
  [[noreturn]] void fail(const std::string& message) const { throw ImportError(message); }
  void warn(const std::string& message) { warnings_.push_back(message); }

  void read_header(const char* b, const char* e);
  void hole(Channel& c, std::size_t line, const std::string& reason);
  void end_limit_run(Channel& c);
  void check_volts(Channel& c, double v, std::size_t line);

  const std::string& file_;
  const LoggerDecl& logger_;
  std::vector<std::string>& warnings_;
  std::vector<Channel> channels_;
  std::vector<std::string> header_;
  std::vector<int> slot_;  // per log column: its channel, or -1 (the clock, or not declared)
  double lsb_v_ = 0;
  std::size_t stuck_samples_ = 1;
};

void LogReader::read_header(const char* b, const char* e) {
  for (const char* c = b;;) {
    const char* comma = std::find(c, e, ',');
    header_.push_back(trimmed(c, comma));
    if (comma == e) break;
    c = comma + 1;
  }
  std::map<std::string, std::size_t> seen;
  for (std::size_t k = 0; k < header_.size(); ++k) {
    if (header_[k].empty()) fail(at(1) + ": column " + std::to_string(k + 1) + " has no name");
    if (auto [it, fresh] = seen.emplace(header_[k], k); !fresh)
      fail(at(1, k) + ": named twice (also column " + std::to_string(it->second + 1) + ")");
  }
  slot_.assign(header_.size(), -1);
  for (std::size_t i = 0; i < channels_.size(); ++i) {
    Channel& c = channels_[i];
    const auto it = seen.find(c.column);
    if (it == seen.end())
      fail(at(1) + ": no column \"" + c.column + "\" in the header, which test.toml declares for sensor " + c.id);
    if (it->second == 0) fail(at(1, 0) + ": the first column is the logger clock, not sensor " + c.id + "'s channel");
    c.index = it->second;
    slot_[c.index] = int(i);
  }
  for (std::size_t k = 1; k < header_.size(); ++k)
    if (slot_[k] < 0) warn(at(1, k) + ": not declared in test.toml; kept in /raw, not imported");
}

void LogReader::end_limit_run(Channel& c) {
  if (c.limit_run >= stuck_samples_)
    warn(at(c.limit_from_line, c.index) + ": stuck at the ADC limit (" + num(c.limit_v) + " V) for " +
         num(double(c.limit_run) / logger_.rate_hz) + " s, to line " + std::to_string(c.limit_to_line));
  c.limit_run = 0;
}

void LogReader::check_volts(Channel& c, double v, std::size_t line) {
  if (v < 0 || v > logger_.adc_range_v)
    fail(at(line, c.index) + ": " + num(v) + " V lies outside the ADC range 0.." + num(logger_.adc_range_v) + " V");
  // At a limit: within a step of 0 V or of the top code (range - 1 lsb), as printed.
  if (v < lsb_v_ || v > logger_.adc_range_v - 2 * lsb_v_) {
    if (c.limit_run == 0) c.limit_from_line = line;
    ++c.limit_run;
    c.limit_to_line = line;
    c.limit_v = v;
  } else if (c.limit_run) {
    end_limit_run(c);
  }
}

// A missing sample of one channel, filled later from its neighbours; two in a row are refused.
void LogReader::hole(Channel& c, std::size_t line, const std::string& reason) {
  const std::int64_t row = std::int64_t(c.values.size());
  if (c.last_hole == row - 1)
    fail(at(line, c.index) + ": " + reason + ", and the sample before it is missing too: only single missing samples are filled");
  c.last_hole = row;
  c.holes.push_back(std::size_t(row));
  c.values.push_back(kNaN);
  if (c.volts && c.limit_run) end_limit_run(c);
}

// Linear interpolation between the neighbours (they are never missing), or the one neighbour at an end.
void fill(std::vector<double>& v, const std::vector<std::size_t>& holes) {
  for (std::size_t r : holes) {
    const double before = r > 0 ? v[r - 1] : kNaN, after = r + 1 < v.size() ? v[r + 1] : kNaN;
    v[r] = std::isnan(before) ? after : std::isnan(after) ? before : 0.5 * (before + after);
  }
}

std::vector<InstrumentRecord> LogReader::read(std::string_view text) {
  const char* p = text.data();
  const char* const end = p + text.size();
  auto line_end = [&](const char* from) {
    const void* nl = std::memchr(from, '\n', std::size_t(end - from));
    return nl ? static_cast<const char*>(nl) : end;
  };
  auto strip_cr = [](const char* b, const char* e) { return e > b && e[-1] == '\r' ? e - 1 : e; };
  if (p == end) fail(file_ + ": empty file (no header row)");
  const char* eol = line_end(p);
  read_header(p, strip_cr(p, eol));
  p = eol == end ? end : eol + 1;

  const std::size_t columns = header_.size();
  const std::size_t rows_expected = std::size_t(std::count(p, end, '\n')) + 1;
  std::vector<double> clock = huge_vector(rows_expected);
  for (Channel& c : channels_) c.values = huge_vector(rows_expected);
  std::vector<std::size_t> clock_holes;
  std::vector<double> row(channels_.size());
  std::vector<Cell> state(channels_.size());
  const double rate = logger_.rate_hz;
  double t0 = 0, t_prev = 0;
  std::int64_t grid_prev = 0;
  std::size_t line = 1, line_prev = 0, missing = 0, first_gap_line = 0;

  for (; p < end; p = eol == end ? end : eol + 1) {
    ++line;
    eol = line_end(p);
    const bool newline = eol != end;
    const char* stop = strip_cr(p, eol);
    if (stop == p) {  // a blank line: only trailing ones are let pass
      if (std::all_of(p, end, [](char ch) { return ch == '\n' || ch == '\r' || ch == ' ' || ch == '\t'; })) break;
      fail(at(line) + ": a blank line inside the log");
    }
    std::size_t cells = 0, bad_column = 0;
    double t = kNaN;
    Cell t_state = Cell::empty;
    for (const char* c = p;; ++cells) {
      const char* comma = static_cast<const char*>(std::memchr(c, ',', std::size_t(stop - c)));
      if (!comma) comma = stop;
      if (cells == 0) {
        t_state = parse_cell(c, comma, t);
        if (t_state == Cell::bad) bad_column = 1;
      } else if (cells < columns && slot_[cells] >= 0) {
        const std::size_t k = std::size_t(slot_[cells]);
        state[k] = parse_cell(c, comma, row[k]);
        if (state[k] == Cell::bad && !bad_column) bad_column = cells + 1;
      }
      if (comma == stop) {
        ++cells;
        break;
      }
      c = comma + 1;
    }
    if (cells != columns) {
      if (!newline && cells < columns) {
        warn(at(line) + ": the last line is cut short (" + std::to_string(cells) + " of " + std::to_string(columns) +
             " cells, no end of line); dropped");
        break;
      }
      fail(at(line) + ": " + std::to_string(cells) + " cells, the header has " + std::to_string(columns) +
           (cells < columns ? " (a column missing)" : " (a column too many)"));
    }
    if (bad_column) {
      const std::size_t k = bad_column - 1;
      const char* c = p;
      for (std::size_t skip = 0; skip < k; ++skip) c = std::find(c, stop, ',') + 1;
      fail(at(line, k) + ": not a number: \"" + trimmed(c, std::find(c, stop, ',')) + "\"");
    }
    if (t_state != Cell::ok) fail(at(line, 0) + (t_state == Cell::empty ? ": empty time stamp" : ": NaN time stamp"));

    // The clock: one step of 1/rate_hz from the line before.
    if (clock.empty()) {
      t0 = t;
    } else {
      const double k = (t - t0) * rate;
      const std::int64_t grid = std::llround(k);
      if (std::abs(k - double(grid)) > kGridTolerance)
        fail(at(line, 0) + ": " + num(t) + " s lies off the logger's sampling grid (" + num(rate) + " Hz from " +
             num(t0) + " s, line 2)");
      const std::int64_t step = grid - grid_prev;
      auto after = [&] { return num(t) + " s follows " + num(t_prev) + " s (line " + std::to_string(line_prev) + ")"; };
      if (step == 0) {
        warn(at(line, 0) + ": " + num(t) + " s repeats the time stamp of line " + std::to_string(line_prev) +
             ": a duplicated sample, dropped");
        continue;
      }
      if (step < 0) fail(at(line, 0) + ": the clock goes back: " + after());
      if (step > 2)
        fail(at(line, 0) + ": " + after() + ": " + std::to_string(step - 1) +
             " samples missing; only a single missing sample is filled");
      if (step == 2) {
        warn(at(line, 0) + ": " + after() + ": one sample missing, filled by linear interpolation");
        if (!missing++) first_gap_line = line;
        clock_holes.push_back(clock.size());
        clock.push_back(kNaN);
        for (Channel& c : channels_) hole(c, line, "a missing sample");
      }
      grid_prev = grid;
    }
    t_prev = t;
    line_prev = line;
    clock.push_back(t);
    for (std::size_t k = 0; k < channels_.size(); ++k) {
      Channel& c = channels_[k];
      if (state[k] == Cell::ok) {
        c.values.push_back(row[k]);
        if (c.volts) check_volts(c, row[k], line);
        continue;
      }
      const std::string reason = state[k] == Cell::empty ? "empty cell" : "NaN cell";
      hole(c, line, reason);
      warn(at(line, c.index) + ": " + reason + ", filled by linear interpolation");
    }
  }
  if (clock.empty()) fail(file_ + ": no samples after the header");
  if (double(missing) > kMaxMissingFraction * double(clock.size()))
    fail(at(first_gap_line, 0) + ": " + std::to_string(missing) + " of " + std::to_string(clock.size()) +
         " samples missing (over " + num(100 * kMaxMissingFraction) + " %): does logger.rate_hz = " + num(rate) +
         " match the log?");

  fill(clock, clock_holes);
  for (double& t : clock) t -= logger_.release_time_s;  // now the time since the release
  std::vector<InstrumentRecord> out;
  for (Channel& c : channels_) {
    if (c.volts) end_limit_run(c);
    fill(c.values, c.holes);
    InstrumentRecord r;
    r.id = c.id, r.kind = c.kind, r.unit = c.unit, r.column = c.column, r.x_m = c.x_m, r.y_m = c.y_m;
    r.declaration = c.declaration;
    r.time_s = huge_vector(clock.size());
    r.time_s.assign(clock.begin(), clock.end());
    r.values = std::move(c.values);
    if (c.kind == "laser") {  // as the emulated lasers (sensors/recorder.cpp): depth over the empty base
      std::vector<double> depth = huge_vector(r.values.size());
      for (double v : r.values) depth.push_back(c.mount_distance_mm - v);
      r.derived = {{"depth_mm", std::move(depth)}};
    }
    out.push_back(std::move(r));
  }
  return out;
}

// One PNG, decoded to 8-bit grey or RGB (`format`: PNG_FORMAT_GRAY or PNG_FORMAT_RGB; 0: as stored).
std::vector<std::uint8_t> decode_png(std::string_view bytes, const std::string& file, png_uint_32& format, int& w,
                                     int& h) {
  png_image img{};
  img.version = PNG_IMAGE_VERSION;
  if (!png_image_begin_read_from_memory(&img, bytes.data(), bytes.size()))
    throw ImportError(file + ": not a readable PNG (" + img.message + ")");
  if (!format) format = (img.format & PNG_FORMAT_FLAG_COLOR) ? PNG_FORMAT_RGB : PNG_FORMAT_GRAY;
  img.format = format;
  std::vector<std::uint8_t> px(PNG_IMAGE_SIZE(img));
  if (!png_image_finish_read(&img, nullptr, px.data(), 0, nullptr))
    throw ImportError(file + ": not a readable PNG (" + img.message + ")");
  w = int(img.width), h = int(img.height);
  return px;
}

// frames/<camera>/NNNNNN.png: frame NNNNNN, taken NNNNNN / fps after the release.
std::vector<CameraFrames> import_frames(const fs::path& dir, const std::vector<RawFile>& raw, const LabTest& test,
                                        std::vector<std::string>& warnings) {
  std::map<std::string, std::vector<std::pair<long, const RawFile*>>> by_camera;
  for (const RawFile& f : raw) {
    const fs::path p(f.path);
    auto part = p.begin();
    if (part == p.end() || *part != "frames") continue;
    const std::string shown = (dir / f.path).string();
    const std::string stem = p.stem().string();
    const bool numbered = !stem.empty() && stem.size() <= 9 &&
                          std::all_of(stem.begin(), stem.end(), [](char c) { return c >= '0' && c <= '9'; });
    if (std::distance(p.begin(), p.end()) != 3 || p.extension() != ".png" || !numbered) {
      warnings.push_back(shown + ": not a frame (frames/<camera>/NNNNNN.png); kept in /raw, not imported");
      continue;
    }
    by_camera[(++part)->string()].emplace_back(std::stol(stem), &f);
  }
  std::vector<CameraFrames> out;
  for (auto& [camera, files] : by_camera) {
    const auto decl = std::find_if(test.instruments.cameras.begin(), test.instruments.cameras.end(),
                                   [&](const CameraDecl& c) { return c.id == camera; });
    const std::string folder = (dir / "frames" / camera).string();
    if (decl == test.instruments.cameras.end()) {
      warnings.push_back(folder + ": no [[camera]] with id \"" + camera +
                         "\" in test.toml (so no frame rate); its frames are kept in /raw, not imported");
      continue;
    }
    std::sort(files.begin(), files.end());
    CameraFrames c;
    c.camera = camera;
    png_uint_32 format = 0;
    for (std::size_t k = 0; k < files.size(); ++k) {
      const auto [index, f] = files[k];
      const std::string shown = (dir / f->path).string();
      if (k > 0 && index == files[k - 1].first) throw ImportError(shown + ": frame " + std::to_string(index) + " given twice");
      if (k > 0 && index > files[k - 1].first + 1)
        warnings.push_back(shown + ": " + std::to_string(index - files[k - 1].first - 1) + " frame(s) missing before it");
      int w = 0, h = 0;
      const std::vector<std::uint8_t> px = decode_png(f->bytes.view(), shown, format, w, h);
      if (w != decl->width_px || h != decl->height_px)
        throw ImportError(shown + ": " + std::to_string(w) + " x " + std::to_string(h) + " pixels; test.toml's camera \"" +
                          camera + "\" is " + std::to_string(decl->width_px) + " x " + std::to_string(decl->height_px));
      c.pixels.insert(c.pixels.end(), px.begin(), px.end());
      c.time_s.push_back(double(index) / decl->fps);
    }
    c.width_px = decl->width_px, c.height_px = decl->height_px;
    c.channels = format == PNG_FORMAT_RGB ? 3 : 1;
    out.push_back(std::move(c));
  }
  return out;
}

}  // namespace

TestFile import_lab_export(const std::string& dir_name) {
  const fs::path dir(dir_name);
  if (!fs::is_directory(dir)) throw ImportError(dir_name + ": no such folder (a lab export holds test.toml and logger.csv)");
  TestFile t;
  t.origin = "measured";
  t.raw = read_folder(dir);
  auto file = [&](const std::string& path) -> const RawFile& {
    const auto it = std::find_if(t.raw.begin(), t.raw.end(), [&](const RawFile& f) { return f.path == path; });
    if (it == t.raw.end()) throw ImportError((dir / path).string() + ": missing (every lab export has it)");
    return *it;
  };
  try {
    t.test = parse_lab_test(std::string(file("test.toml").bytes.view()), (dir / "test.toml").string());
  } catch (const SceneError& e) {
    throw ImportError(e.what());
  }
  t.warnings = t.test.warnings;
  const std::string log_path = (dir / t.test.logger_file).string();
  t.instruments = LogReader(log_path, t.test, t.warnings).read(file(t.test.logger_file).bytes.view());
  t.frames = import_frames(dir, t.raw, t.test, t.warnings);
  return t;
}

}  // namespace flume
