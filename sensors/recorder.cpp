#include "sensors/recorder.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "sensors/arrival.hpp"
#include "sensors/noise.hpp"
#include "sim/scene.hpp"

namespace flume {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr int kWindowRows = 64;  // rows across the window for its covered fraction

// Whether a grain centre at (x, y) is near a column over (cx, cy): within `reach` along and across.
bool in_column(double x, double y, double cx, double cy, double reach) {
  return std::abs(x - cx) <= reach && std::abs(y - cy) <= reach;
}

// The grains near a column, searching them all.
std::vector<std::size_t> near_column(const State& s, double x, double y, double reach) {
  std::vector<std::size_t> out;
  for (std::size_t p = 0; p < s.size(); ++p)
    if (in_column(s.x_m[p].x(), s.x_m[p].y(), x, y, reach)) out.push_back(p);
  return out;
}

double shade_of(const PhotoDecl& c, const State& s, const std::vector<std::size_t>& near) {
  if (c.shading_half_width_m > 0) {  // the lab's rule: dark while any centre lies within the half width
    for (std::size_t p : near)
      if (std::abs(s.x_m[p].x() - c.x_m) <= c.shading_half_width_m &&
          std::abs(s.x_m[p].y() - c.y_m) <= c.shading_half_width_m)
        return 1.0;
    return 0.0;
  }
  // Row by row across the window: the union of the grains' chords along x is exact; only the
  // rows are sampled (midpoint rule in y).
  double covered_m = 0;
  std::vector<std::pair<double, double>> chords;
  const double x_lo = c.x_m - 0.5 * c.aperture_m, x_hi = c.x_m + 0.5 * c.aperture_m;
  for (int j = 0; j < kWindowRows; ++j) {
    const double y = c.y_m + c.aperture_m * ((j + 0.5) / kWindowRows - 0.5);
    chords.clear();
    for (std::size_t p : near) {
      const double dy = s.x_m[p].y() - y, r = s.r_m[p];
      if (dy * dy >= r * r) continue;
      const double half = std::sqrt(r * r - dy * dy);
      const double a = std::max(x_lo, s.x_m[p].x() - half), b = std::min(x_hi, s.x_m[p].x() + half);
      if (a < b) chords.emplace_back(a, b);
    }
    std::sort(chords.begin(), chords.end());
    double reach = x_lo;
    for (auto [a, b] : chords) {
      covered_m += std::max(0.0, b - std::max(a, reach));
      reach = std::max(reach, b);
    }
  }
  return covered_m / (kWindowRows * c.aperture_m);
}

double photo_reach(const PhotoDecl& c, double r_max) {
  return c.shading_half_width_m > 0 ? c.shading_half_width_m : 0.5 * c.aperture_m + r_max;
}

double count_of(const PhotoDecl& c, const State& s, const std::vector<std::size_t>& near) {
  if (c.shading_half_width_m <= 0) return double(near.size());
  double n = 0;
  for (std::size_t p : near)
    n += std::abs(s.x_m[p].x() - c.x_m) <= c.shading_half_width_m && std::abs(s.x_m[p].y() - c.y_m) <= c.shading_half_width_m;
  return n;
}

// The highest surface a laser sees and the highest grain centre under it.
std::pair<double, double> laser_view(const LaserDecl& l, const State& s, const std::vector<std::size_t>& near) {
  double surface = 0.0, centre = kNaN;  // the bare base is at z = 0
  for (std::size_t p : near) {
    const Vec3& x = s.x_m[p];
    const double r = s.r_m[p];
    double top;
    if (l.footprint_half_width_m > 0) {
      if (std::abs(x.x() - l.x_m) > l.footprint_half_width_m || std::abs(x.y() - l.y_m) > l.footprint_half_width_m)
        continue;
      top = x.z() + r;  // the lab's rule: the top of the highest grain centred in the footprint
    } else {
      // The highest point of the sphere over the spot disc: where the disc comes nearest its axis.
      const double d = std::max(0.0, std::hypot(x.x() - l.x_m, x.y() - l.y_m) - l.spot_radius_m);
      if (d >= r) continue;
      top = x.z() + std::sqrt(r * r - d * d);
    }
    surface = std::max(surface, top);
    if (!(centre >= x.z())) centre = x.z();
  }
  return {surface, centre};
}

double laser_reach(const LaserDecl& l, double r_max) {
  return l.footprint_half_width_m > 0 ? l.footprint_half_width_m : l.spot_radius_m + r_max;
}

}  // namespace

const std::vector<double>& SampledChannels::channel(const std::string& name) const {
  const auto it = std::find(names.begin(), names.end(), name);
  if (it == names.end()) throw std::out_of_range("no recorded channel '" + name + "'");
  return values[std::size_t(it - names.begin())];
}

InstrumentSampler::InstrumentSampler(const InstrumentSet& set, const Model& model)
    : set_(set), barrier_(model.barrier_wall()), r_max_m_(model.r_max_m) {
  for (const LoadDecl& l : set.loads)
    if (barrier_ < 0) throw SceneError(model.source, "sensor " + l.id, "a load cell needs a barrier ([barrier])");
  for (const PhotoDecl& p : set.photo) {
    const double reach = photo_reach(p, r_max_m_);
    columns_.push_back({p.x_m, p.y_m, reach, p.x_m - reach, columns_.size()});
  }
  for (const LaserDecl& l : set.lasers) {
    const double reach = laser_reach(l, r_max_m_);
    columns_.push_back({l.x_m, l.y_m, reach, l.x_m - reach, columns_.size()});
  }
  std::sort(columns_.begin(), columns_.end(), [](const Column& a, const Column& b) { return a.x_lo_m < b.x_lo_m; });
  for (const Column& c : columns_) widest_reach_m_ = std::max(widest_reach_m_, c.reach_m);
  near_.resize(columns_.size());
}

void InstrumentSampler::gather_near(const State& s) const {
  for (auto& v : near_) v.clear();
  if (columns_.empty()) return;
  // A grain can only be near the columns whose lower x lies in [x - 2 reach, x]; the test itself
  // is in_column, so the grains found are near_column's (the slack only widens the search).
  constexpr double kSlack_m = 1e-9;
  for (std::size_t p = 0; p < s.size(); ++p) {
    const double x = s.x_m[p].x(), y = s.x_m[p].y();
    auto k = std::upper_bound(columns_.begin(), columns_.end(), x + kSlack_m,
                              [](double v, const Column& c) { return v < c.x_lo_m; });
    while (k != columns_.begin()) {
      const Column& c = *--k;
      if (c.x_lo_m < x - 2 * widest_reach_m_ - kSlack_m) break;
      if (in_column(x, y, c.x_m, c.y_m, c.reach_m)) near_[c.sensor].push_back(p);
    }
  }
}

SampledChannels InstrumentSampler::make_channels() const {
  SampledChannels c;
  c.rate_hz = set_.logger.rate_hz;
  for (const auto& p : set_.photo) c.names.insert(c.names.end(), {p.id + "/shade", p.id + "/count"});
  for (const auto& l : set_.lasers) c.names.insert(c.names.end(), {l.id + "/surface_m", l.id + "/top_centre_m"});
  for (const auto& l : set_.loads) c.names.insert(c.names.end(), {l.id + "/force_normal_n", l.id + "/force_dynamic_n"});
  c.values.assign(c.names.size(), {});
  return c;
}

std::vector<double> InstrumentSampler::sample(const State& s) const {
  gather_near(s);
  std::vector<double> out;
  std::size_t column = 0;
  for (const auto& p : set_.photo) {
    const std::vector<std::size_t>& near = near_[column++];
    out.push_back(shade_of(p, s, near));
    out.push_back(count_of(p, s, near));
  }
  for (const auto& l : set_.lasers) {
    const auto [surface, centre] = laser_view(l, s, near_[column++]);
    out.push_back(surface);
    out.push_back(centre);
  }
  for (std::size_t k = 0; k < set_.loads.size(); ++k) {
    out.push_back(s.loads.barrier_normal_n);
    out.push_back(s.loads.barrier_dynamic_n);
  }
  return out;
}

// Every logger tick within half a step of this step takes its state: the step nearest the tick.
// A step longer than the logger interval (rate_hz above 1/dt) thus serves several ticks. That
// happens in real use: a replay's parameters (a soft kn, an explicit dt_s, data/replay_scene.cpp)
// can make the steps slower than a lab test's 10 kHz logger, so such a rate cannot be refused.
// The clock stays the logger's, k / rate_hz, which emulate() and the comparison with the lab's
// log need, and each stamp is within dt/2 of when its state was taken, as at any rate. The state
// is held, not interpolated between steps: counts and the lab's dark-or-lit shade are whole
// values, and a tick needs no state but the current one (which keeps resuming exact).
void InstrumentSampler::observe(const State& s, double dt_s, SampledChannels& truth) const {
  if (truth.names.empty() || s.t_s < 0) return;
  auto tick_s = [&] { return double(truth.t_s.size()) / truth.rate_hz; };
  if (s.t_s < tick_s() - 0.5 * dt_s) return;
  const std::vector<double> v = sample(s);
  do {
    truth.t_s.push_back(tick_s());
    for (std::size_t k = 0; k < v.size(); ++k) truth.values[k].push_back(v[k]);
  } while (s.t_s >= tick_s() - 0.5 * dt_s);
}

double window_shade(const PhotoDecl& cell, const State& s) {
  double r_max = 0;
  for (double r : s.r_m) r_max = std::max(r_max, r);
  return shade_of(cell, s, near_column(s, cell.x_m, cell.y_m, photo_reach(cell, r_max)));
}

std::vector<InstrumentRecord> emulate(const InstrumentSet& set, const SampledChannels& truth, std::uint64_t seed) {
  std::vector<InstrumentRecord> out;
  const std::vector<double>& t = truth.t_s;
  const std::size_t n = t.size();
  const double dt = 1.0 / truth.rate_hz;
  auto base = [&](const std::string& id, const char* kind, const char* unit, const std::string& column, double x,
                  double y, const std::string& decl) {
    InstrumentRecord r;
    r.id = id, r.kind = kind, r.unit = unit, r.column = column, r.x_m = x, r.y_m = y, r.declaration = decl;
    r.time_s = t;
    return r;
  };
  for (const PhotoDecl& p : set.photo) {
    InstrumentRecord r = base(p.id, "photo", "V", p.column, p.x_m, p.y_m, p.declaration);
    const std::vector<double>& shade = truth.channel(p.id + "/shade");
    const PhotoCircuit& c = p.circuit;
    PhotoCell cell(c, c.illuminance_open_lux);  // the lamps were on long before the release
    const std::uint64_t stream = noise_stream(p.id.c_str());
    r.values.resize(n);
    for (std::size_t k = 0; k < n; ++k) {
      const double e_lux = c.illuminance_open_lux + (c.illuminance_covered_lux - c.illuminance_open_lux) * shade[k];
      r.values[k] = digitise_v(c, cell.advance(e_lux, dt), normal_noise(seed, stream, k));
    }
    r.truth = {{"shade", shade}, {"count", truth.channel(p.id + "/count")}};
    // The true front: the first moment from which at least half the window stays covered for 5 ms.
    std::vector<double> lit(n);
    for (std::size_t k = 0; k < n; ++k) lit[k] = shade[k] >= 0.5 ? 0.0 : 1.0;
    r.truth_values = {{"front_arrival_s", sustained_below_s(t, lit, 0.5)},
                      {"response_delay_s", photo_response_delay_s(c, photo_threshold_v(c))}};
    out.push_back(std::move(r));
  }
  for (const LaserDecl& l : set.lasers) {
    InstrumentRecord r = base(l.id, "laser", "mm", l.column, l.x_m, l.y_m, l.declaration);
    const std::vector<double>& surface = truth.channel(l.id + "/surface_m");
    const std::uint64_t stream = noise_stream(l.id.c_str());
    r.values.resize(n);
    std::vector<double> depth(n);
    double reading_mm = l.mount_distance_mm;
    std::int64_t update = -1;
    for (std::size_t k = 0; k < n; ++k) {
      // The sensor updates at its own rate; the logger holds the last reading in between.
      const std::int64_t u = std::int64_t(std::floor(t[k] * l.update_hz + 1e-9));
      if (u != update) {
        update = u;
        const double raw = l.mount_distance_mm - 1e3 * surface[k] + l.noise_mm * normal_noise(seed, stream, std::uint64_t(u));
        reading_mm = l.resolution_mm > 0 ? std::round(raw / l.resolution_mm) * l.resolution_mm : raw;
      }
      r.values[k] = reading_mm;
      depth[k] = l.mount_distance_mm - reading_mm;
    }
    r.derived = {{"depth_mm", depth}};
    r.truth = {{"surface_m", surface}, {"top_centre_m", truth.channel(l.id + "/top_centre_m")}};
    out.push_back(std::move(r));
  }
  for (const LoadDecl& l : set.loads) {
    InstrumentRecord r = base(l.id, "load", "N", l.column, l.x_m, l.y_m, l.declaration);
    const std::vector<double>& force = truth.channel(l.id + "/force_normal_n");
    const std::uint64_t stream = noise_stream(l.id.c_str());
    r.values.resize(n);
    for (std::size_t k = 0; k < n; ++k) r.values[k] = force[k] + l.noise_n * normal_noise(seed, stream, k);
    r.truth = {{"force_normal_n", force}, {"force_dynamic_n", truth.channel(l.id + "/force_dynamic_n")}};
    out.push_back(std::move(r));
  }
  return out;
}

}  // namespace flume
