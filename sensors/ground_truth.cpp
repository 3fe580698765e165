#include "sensors/ground_truth.hpp"

#include <cmath>
#include <limits>

namespace flume {

std::vector<double> sample_probes(const std::vector<ColumnProbe>& probes, const State& s) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  std::vector<double> out(probes.size());
  for (std::size_t k = 0; k < probes.size(); ++k) out[k] = probes[k].kind == ProbeKind::ColumnCount ? 0.0 : nan;
  for (std::size_t p = 0; p < s.size(); ++p) {
    const Vec3& x = s.x_m[p];
    for (std::size_t k = 0; k < probes.size(); ++k) {
      const ColumnProbe& pr = probes[k];
      if (std::abs(x.x() - pr.x_m) > pr.half_width_m || std::abs(x.y() - pr.y_m) > pr.half_width_m) continue;
      if (pr.kind == ProbeKind::ColumnCount) out[k] += 1.0;
      else if (!(out[k] >= x.z())) out[k] = x.z();  // also replaces NaN
    }
  }
  return out;
}

double sustained_arrival_s(const std::vector<double>& t, const std::vector<double>& count, double hold_s) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  if (t.size() < 2) return nan;
  const double dt = (t.back() - t.front()) / double(t.size() - 1);
  const std::size_t need = std::size_t(std::llround(hold_s / dt));
  std::size_t run = 0;
  for (std::size_t i = 0; i < count.size(); ++i) {
    run = count[i] > 0 ? run + 1 : 0;
    if (run >= need) return t[i + 1 - run];
  }
  return nan;
}

}  // namespace flume
