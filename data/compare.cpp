#include "data/compare.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "sensors/arrival.hpp"

namespace flume {
namespace {

const InstrumentRecord* find(const std::vector<InstrumentRecord>& rs, const std::string& id) {
  for (const auto& r : rs)
    if (r.id == id) return &r;
  return nullptr;
}

const InstrumentRecord& member_record(const std::vector<InstrumentRecord>& member, const std::string& id) {
  const InstrumentRecord* r = find(member, id);
  if (!r) throw std::runtime_error("the emulated test has no instrument '" + id + "'");
  return *r;
}

const std::vector<double>& series(const InstrumentRecord& r, const std::string& name) {
  if (name == "values") return r.values;
  for (const auto& [n, v] : r.derived)
    if (n == name) return v;
  throw std::runtime_error("instrument '" + r.id + "' has no series '" + name + "'");
}

void mean_sd(const std::vector<double>& v, double& mean, double& sd) {
  mean = 0, sd = 0;
  for (double x : v) mean += x;
  mean /= double(v.size());
  for (double x : v) sd += (x - mean) * (x - mean);
  sd = v.size() > 1 ? std::sqrt(sd / double(v.size() - 1)) : 0.0;
}

// Samples in a window (t evenly spaced, at least two samples), at least one.
std::size_t window_samples(const std::vector<double>& t, double window_s) {
  const double dt = (t.back() - t.front()) / double(t.size() - 1);
  return std::max<std::size_t>(1, std::size_t(std::llround(window_s / dt)));
}

}  // namespace

std::vector<double> moving_average(const std::vector<double>& t, const std::vector<double>& v, double window_s) {
  if (t.size() < 2) return v;
  const std::size_t w = window_samples(t, window_s);
  std::vector<double> out(v.size());
  double sum = 0;
  for (std::size_t i = 0; i < v.size(); ++i) {
    sum += v[i];
    if (i >= w) sum -= v[i - w];
    out[i] = sum / double(std::min(i + 1, w));
  }
  return out;
}

double windowed_peak(const std::vector<double>& t, const std::vector<double>& v, double window_s) {
  if (t.size() < 2) return v.empty() ? 0.0 : v.front();
  const std::size_t w = window_samples(t, window_s);
  const std::vector<double> mean = moving_average(t, v, window_s);
  // Only full windows count: a partial one at the start is not yet an average over the window.
  return mean.size() >= w ? *std::max_element(mean.begin() + std::ptrdiff_t(w - 1), mean.end()) : -INFINITY;
}

Comparison compare(const InstrumentSet& declared, const std::vector<InstrumentRecord>& logged, const Ensemble& ensemble) {
  if (ensemble.empty()) throw std::runtime_error("compare: an empty ensemble");
  Comparison c;
  double sum2 = 0;
  for (const PhotoDecl& p : declared.photo) {
    const InstrumentRecord* lr = find(logged, p.id);
    if (!lr) continue;
    const double logged_s = photo_arrival(p.circuit, lr->time_s, lr->values).crossing_s;
    if (!std::isfinite(logged_s) || logged_s <= 0) {
      c.cells_without_arrival.push_back(p.id);
      continue;
    }
    CellArrival a{p.id, p.x_m, logged_s};
    for (const auto& member : ensemble) {
      const InstrumentRecord& er = member_record(member, p.id);
      a.emulated_s.push_back(photo_arrival(p.circuit, er.time_s, er.values).crossing_s);
    }
    mean_sd(a.emulated_s, a.mean_s, a.spread_s);
    // A member whose flow never reached the cell makes the mean NaN: the error is then reported
    // as NaN (JSON null), not hidden.
    a.error_pct = 100.0 * std::abs(a.mean_s - logged_s) / logged_s;
    a.spread_pct = 100.0 * a.spread_s / logged_s;
    sum2 += a.error_pct * a.error_pct;
    c.arrival_max_pct = std::max(c.arrival_max_pct, a.error_pct);
    if (std::isnan(a.error_pct)) c.arrival_max_pct = NAN;
    c.cells.push_back(a);
  }
  c.arrival_rms_pct = c.cells.empty() ? NAN : std::sqrt(sum2 / double(c.cells.size()));

  for (const LaserDecl& l : declared.lasers) {
    const InstrumentRecord* lr = find(logged, l.id);
    if (!lr) continue;
    const std::vector<double>& depth = series(*lr, "depth_mm");
    // The logged and emulated clocks are both k / rate since the release: match by index.
    std::vector<const std::vector<double>*> members;
    std::vector<const std::vector<double>*> member_t;
    for (const auto& member : ensemble) {
      const InstrumentRecord& er = member_record(member, l.id);
      members.push_back(&series(er, "depth_mm"));
      member_t.push_back(&er.time_s);
    }
    const double rate = double(lr->time_s.size() - 1) / (lr->time_s.back() - lr->time_s.front());
    LaserDepth d{l.id, l.x_m};
    double sum = 0;
    std::size_t n = 0;
    for (std::size_t i = 0; i < depth.size(); ++i) {
      const double t = lr->time_s[i];
      if (t < 0) continue;
      const auto k = std::size_t(std::llround(t * rate));
      double mean = 0;
      bool all = true;
      for (std::size_t m = 0; m < members.size() && all; ++m) {
        if (k >= members[m]->size()) all = false;
        else mean += (*members[m])[k];
      }
      if (!all) continue;
      mean /= double(members.size());
      sum += (mean - depth[i]) * (mean - depth[i]);
      ++n;
      d.logged_max_mm = std::max(d.logged_max_mm, depth[i]);
      d.emulated_max_mm = std::max(d.emulated_max_mm, mean);
    }
    d.rmse_mm = n ? std::sqrt(sum / double(n)) : NAN;
    c.lasers.push_back(d);
  }

  for (const LoadDecl& l : declared.loads) {
    const InstrumentRecord* lr = find(logged, l.id);
    if (!lr) continue;
    LoadPeak p{l.id, windowed_peak(lr->time_s, lr->values, kPeakWindow_s)};
    for (const auto& member : ensemble) {
      const InstrumentRecord& er = member_record(member, l.id);
      p.emulated_n.push_back(windowed_peak(er.time_s, er.values, kPeakWindow_s));
    }
    mean_sd(p.emulated_n, p.mean_n, p.spread_n);
    p.error_pct = 100.0 * std::abs(p.mean_n - p.logged_n) / p.logged_n;
    p.spread_pct = 100.0 * p.spread_n / p.logged_n;
    c.load = p;
    break;  // one barrier, one load cell
  }
  return c;
}

}  // namespace flume
