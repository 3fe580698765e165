#include "tools/bench_import.hpp"

#include <omp.h>
#include <unistd.h>

#include <charconv>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>

#include "data/lab_import.hpp"
#include "sensors/noise.hpp"
#include "tools/bench_util.hpp"

namespace flume {
namespace {

namespace fs = std::filesystem;

// Four more cells beside EX's ten, so the log has the ~17 columns of a long lab test.
const char* const kExtraCells = R"(
[[sensor]]
id = "P11"
kind = "photo"
x_m = 0.55
y_m = 0.05
column = "P11_V"

[[sensor]]
id = "P12"
kind = "photo"
x_m = 1.55
y_m = 0.05
column = "P12_V"

[[sensor]]
id = "P13"
kind = "photo"
x_m = 2.55
y_m = 0.05
column = "P13_V"

[[sensor]]
id = "P14"
kind = "photo"
x_m = 3.55
y_m = 0.05
column = "P14_V"
)";

// v >= 0 printed with a fixed number of decimals, as the lab's logger prints.
char* put_fixed(char* p, double v, int decimals) {
  const std::int64_t scale = decimals == 4 ? 10000 : 10;
  const std::int64_t n = std::llround(v * double(scale));
  p = std::to_chars(p, p + 24, n / scale).ptr;
  *p++ = '.';
  for (std::int64_t d = scale / 10, f = n % scale; d > 0; d /= 10) *p++ = char('0' + (f / d) % 10);
  return p;
}

// The log: every 60 s a front passes each cell at 1.5 m/s and covers it for 2 s (its laser reads
// 40 mm of flow meanwhile); the photo cells carry the declared noise, quantised by the ADC.
std::size_t synthesise(const fs::path& dir, double minutes) {
  std::string toml;
  {
    std::ifstream in(std::string(FLUME_SOURCE_DIR) + "/../shared/lab-examples/EX/test.toml");
    toml.assign(std::istreambuf_iterator<char>(in), {});
  }
  if (toml.empty()) throw std::runtime_error("bench import: cannot read EX's test.toml from ../shared/lab-examples");
  toml += kExtraCells;
  std::ofstream(dir / "test.toml") << toml;
  const LabTest test = parse_lab_test(toml, (dir / "test.toml").string());
  const InstrumentSet& set = test.instruments;
  const double rate = set.logger.rate_hz, lsb = set.logger.adc_range_v / double(1ull << set.logger.adc_bits);
  const std::size_t rows = std::size_t(minutes * 60 * rate);
  std::vector<double> normals(1 << 16);
  for (std::size_t i = 0; i < normals.size(); ++i) normals[i] = normal_noise(7, 1, i);

  std::ofstream out(dir / "logger.csv", std::ios::binary);
  std::string buf = "time_s";
  for (const auto& p : set.photo) buf += "," + p.column;
  for (const auto& l : set.lasers) buf += "," + l.column;
  buf += "\n";
  char line[512];
  for (std::size_t k = 0; k < rows; ++k) {
    const double t = double(k) / rate, since = std::fmod(t - set.logger.release_time_s, 60.0);
    char* p = put_fixed(line, t, 4);
    std::size_t noise = mix64(k);
    auto covered = [&](double x) { return since > 0.3 + x / 1.5 && since < 2.3 + x / 1.5; };
    for (const auto& c : set.photo) {
      const PhotoCircuit& pc = c.circuit;
      const double e = covered(c.x_m) ? pc.illuminance_covered_lux : pc.illuminance_open_lux;
      const double v = pc.voltage_v(pc.steady_conductance_s(e)) + pc.noise_v * normals[(noise++) & 0xffff];
      *p++ = ',';
      p = put_fixed(p, std::round(v / lsb) * lsb, 4);
    }
    for (const auto& l : set.lasers) {
      const double depth = covered(l.x_m) ? 40.0 : 0.0;
      const double reading = l.mount_distance_mm - depth + l.noise_mm * normals[(noise++) & 0xffff];
      *p++ = ',';
      p = put_fixed(p, std::round(reading / l.resolution_mm) * l.resolution_mm, 1);
    }
    *p++ = '\n';
    buf.append(line, p);
    if (buf.size() > (1u << 20)) out << buf, buf.clear();
  }
  out << buf;
  if (!out) throw std::runtime_error("bench import: cannot write " + (dir / "logger.csv").string());
  return rows;
}

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace

int bench_import(const BenchImportOptions& opt) {
  const fs::path dir = fs::temp_directory_path() / ("flume-bench-import-" + std::to_string(getpid()));
  fs::create_directories(dir / "export");
  const std::string out = (dir / "test.h5").string();
  std::vector<double> total, parse, write;
  std::size_t rows = 0, columns = 0;
  std::uintmax_t log_bytes = 0, h5_bytes = 0;
  try {
    if (!opt.json) std::cerr << "bench import: synthesising " << opt.minutes << " min of log...\n";
    rows = synthesise(dir / "export", opt.minutes);
    log_bytes = fs::file_size(dir / "export" / "logger.csv");
    for (int r = 0; r < opt.repeats; ++r) {
      const auto t0 = std::chrono::steady_clock::now();
      const TestFile t = import_lab_export((dir / "export").string());
      parse.push_back(seconds_since(t0));
      const auto t1 = std::chrono::steady_clock::now();
      write_test_file(out, t);
      write.push_back(seconds_since(t1));
      total.push_back(seconds_since(t0));
      columns = t.instruments.size() + 1;
      h5_bytes = fs::file_size(out);
      if (!opt.json)
        std::cerr << "  run " << r + 1 << ": " << total.back() << " s (read and check " << parse.back() << " s, write "
                  << write.back() << " s)\n";
    }
  } catch (...) {
    fs::remove_all(dir);
    throw;
  }
  fs::remove_all(dir);
  const double s = median(total);
  if (opt.json) {
    std::printf("{\"rows\": %zu, \"columns\": %zu, \"log_bytes\": %ju, \"test_file_bytes\": %ju, \"threads\": %d, "
                "\"repeats\": %d, \"seconds\": %.4g, \"read_s\": %.4g, \"write_s\": %.4g, \"rows_per_s\": %.4g, "
                "\"runs_s\": [",
                rows, columns, log_bytes, h5_bytes, omp_get_max_threads(), opt.repeats, s, median(parse),
                median(write), double(rows) / s);
    for (std::size_t k = 0; k < total.size(); ++k) std::printf("%s%.4g", k ? ", " : "", total[k]);
    std::printf("]}\n");
  } else {
    std::printf("log %zu rows x %zu columns (%.0f MB) -> test file %.0f MB, %d threads, %d repeats (medians)\n", rows,
                columns, double(log_bytes) * 1e-6, double(h5_bytes) * 1e-6, omp_get_max_threads(), opt.repeats);
    std::printf("  import    %8.2f s   (read and check %.2f s, write %.2f s)\n", s, median(parse), median(write));
    std::printf("  speed     %8.2f M rows/s\n", double(rows) / s * 1e-6);
  }
  return 0;
}

}  // namespace flume
