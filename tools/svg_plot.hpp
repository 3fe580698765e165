#pragma once
// Small line plots as inline SVG, for the HTML reports (flume replay): no plotting library and
// no files beside the report. Long series are thinned to the pixel width, keeping each pixel
// column's minimum and maximum so spikes stay visible.
#include <string>
#include <vector>

namespace flume {

struct PlotLine {
  std::string label;
  std::vector<double> x, y;
  std::string color = "#1f77b4";
  double width_px = 1.0;
  bool dashed = false;
  bool markers = false;  // points instead of a line
};

struct PlotBand {  // a shaded band between lo and hi, e.g. an ensemble's range
  std::string label;
  std::vector<double> x, lo, hi;
  std::string color = "#ff7f0e";
};

struct Plot {
  std::string title, x_label, y_label;
  std::vector<PlotBand> bands;
  std::vector<PlotLine> lines;
  int width_px = 860, height_px = 260;
};

std::string svg(const Plot& plot);

// Escapes text for HTML and SVG.
std::string html_escape(const std::string& s);

}  // namespace flume
