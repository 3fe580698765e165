#include "tools/svg_plot.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>

namespace flume {
namespace {

struct Range {
  double lo = INFINITY, hi = -INFINITY;
  void add(double v) {
    if (std::isfinite(v)) lo = std::min(lo, v), hi = std::max(hi, v);
  }
  void pad() {
    if (!(lo <= hi)) lo = 0, hi = 1;
    if (hi - lo < 1e-12) lo -= 0.5, hi += 0.5;
  }
};

// "Nice" tick spacing: 1, 2 or 5 times a power of ten, about n ticks.
double tick_step(double span, int n) {
  const double raw = span / n, p = std::pow(10.0, std::floor(std::log10(raw))), f = raw / p;
  return p * (f < 1.5 ? 1 : f < 3.5 ? 2 : f < 7.5 ? 5 : 10);
}

std::string fmt(double v) {
  std::ostringstream os;
  os.precision(4);
  os << (std::abs(v) < 1e-12 ? 0.0 : v);
  return os.str();
}

}  // namespace

std::string html_escape(const std::string& s) {
  std::string out;
  for (char c : s) {
    switch (c) {
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '&': out += "&amp;"; break;
      case '"': out += "&quot;"; break;
      default: out += c;
    }
  }
  return out;
}

std::string svg(const Plot& p) {
  const double left = 64, right = 170, top = 24, bottom = 40;
  const double w = p.width_px - left - right, h = p.height_px - top - bottom;
  Range xr, yr;
  for (const auto& b : p.bands) {
    for (double x : b.x) xr.add(x);
    for (double v : b.lo) yr.add(v);
    for (double v : b.hi) yr.add(v);
  }
  for (const auto& l : p.lines) {
    for (double x : l.x) xr.add(x);
    for (double y : l.y) yr.add(y);
  }
  xr.pad(), yr.pad();
  const double ypad = 0.05 * (yr.hi - yr.lo);
  yr.lo -= ypad, yr.hi += ypad;
  auto X = [&](double x) { return left + (x - xr.lo) / (xr.hi - xr.lo) * w; };
  auto Y = [&](double y) { return top + (yr.hi - y) / (yr.hi - yr.lo) * h; };

  std::ostringstream s;
  s.precision(5);
  s << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << p.width_px << "\" height=\"" << p.height_px
    << "\" font-family=\"sans-serif\" font-size=\"11\">\n";
  s << "<text x=\"" << left << "\" y=\"15\" font-size=\"13\">" << html_escape(p.title) << "</text>\n";
  s << "<rect x=\"" << left << "\" y=\"" << top << "\" width=\"" << w << "\" height=\"" << h
    << "\" fill=\"none\" stroke=\"#888\"/>\n";
  for (int axis = 0; axis < 2; ++axis) {
    const Range& r = axis == 0 ? xr : yr;
    const double step = tick_step(r.hi - r.lo, axis == 0 ? 8 : 5);
    for (double v = std::ceil(r.lo / step) * step; v <= r.hi + 1e-9 * step; v += step) {
      if (axis == 0)
        s << "<line x1=\"" << X(v) << "\" y1=\"" << top << "\" x2=\"" << X(v) << "\" y2=\"" << top + h
          << "\" stroke=\"#eee\"/><text x=\"" << X(v) << "\" y=\"" << top + h + 14 << "\" text-anchor=\"middle\">"
          << fmt(v) << "</text>\n";
      else
        s << "<line x1=\"" << left << "\" y1=\"" << Y(v) << "\" x2=\"" << left + w << "\" y2=\"" << Y(v)
          << "\" stroke=\"#eee\"/><text x=\"" << left - 4 << "\" y=\"" << Y(v) + 4 << "\" text-anchor=\"end\">"
          << fmt(v) << "</text>\n";
    }
  }
  s << "<text x=\"" << left + w / 2 << "\" y=\"" << p.height_px - 6 << "\" text-anchor=\"middle\">"
    << html_escape(p.x_label) << "</text>\n";
  s << "<text transform=\"translate(14," << top + h / 2 << ") rotate(-90)\" text-anchor=\"middle\">"
    << html_escape(p.y_label) << "</text>\n";

  // Thinning: per pixel column keep the first, min and max points (in x order).
  auto thin = [&](const std::vector<double>& x, const std::vector<double>& y) {
    std::vector<std::pair<double, double>> out;
    const int columns = int(w);
    if (int(x.size()) <= 4 * columns) {
      for (std::size_t i = 0; i < x.size(); ++i)
        if (std::isfinite(x[i]) && std::isfinite(y[i])) out.emplace_back(x[i], y[i]);
      return out;
    }
    int col = -1;
    std::size_t lo = 0, hi = 0;
    auto flush = [&] {
      if (col < 0) return;
      const auto [a, b] = std::minmax(lo, hi);
      out.emplace_back(x[a], y[a]);
      if (b != a) out.emplace_back(x[b], y[b]);
    };
    for (std::size_t i = 0; i < x.size(); ++i) {
      if (!std::isfinite(x[i]) || !std::isfinite(y[i])) continue;
      const int c = int((X(x[i]) - left));
      if (c != col) {
        flush();
        col = c, lo = hi = i;
      }
      if (y[i] < y[lo]) lo = i;
      if (y[i] > y[hi]) hi = i;
    }
    flush();
    return out;
  };

  int legend = 0;
  auto legend_entry = [&](const std::string& label, const std::string& color, bool box) {
    if (label.empty()) return;
    const double ly = top + 10 + 15 * legend++;
    if (box)
      s << "<rect x=\"" << left + w + 10 << "\" y=\"" << ly - 6 << "\" width=\"16\" height=\"9\" fill=\"" << color
        << "\" opacity=\"0.35\"/>";
    else
      s << "<line x1=\"" << left + w + 10 << "\" y1=\"" << ly - 2 << "\" x2=\"" << left + w + 26 << "\" y2=\"" << ly - 2
        << "\" stroke=\"" << color << "\" stroke-width=\"2\"/>";
    s << "<text x=\"" << left + w + 30 << "\" y=\"" << ly + 2 << "\">" << html_escape(label) << "</text>\n";
  };
  for (const auto& b : p.bands) {
    const auto hi = thin(b.x, b.hi), lo = thin(b.x, b.lo);
    s << "<polygon fill=\"" << b.color << "\" opacity=\"0.35\" stroke=\"none\" points=\"";
    for (const auto& [x, y] : hi) s << X(x) << "," << Y(y) << " ";
    for (auto it = lo.rbegin(); it != lo.rend(); ++it) s << X(it->first) << "," << Y(it->second) << " ";
    s << "\"/>\n";
    legend_entry(b.label, b.color, true);
  }
  for (const auto& l : p.lines) {
    const auto pts = thin(l.x, l.y);
    if (l.markers) {
      for (const auto& [x, y] : pts)
        s << "<circle cx=\"" << X(x) << "\" cy=\"" << Y(y) << "\" r=\"3\" fill=\"" << l.color << "\"/>";
      s << "\n";
    } else {
      s << "<polyline fill=\"none\" stroke=\"" << l.color << "\" stroke-width=\"" << l.width_px << "\""
        << (l.dashed ? " stroke-dasharray=\"5,3\"" : "") << " points=\"";
      for (const auto& [x, y] : pts) s << X(x) << "," << Y(y) << " ";
      s << "\"/>\n";
    }
    legend_entry(l.label, l.color, false);
  }
  s << "</svg>\n";
  return s.str();
}

}  // namespace flume
