#include "sensors/camera_sampler.hpp"

#include <exception>

namespace flume {

CameraSampler::CameraSampler(const std::vector<CameraDecl>& cameras, const Model& model) {
  for (const CameraDecl& c : cameras) renderers_.emplace_back(c, model);
  frames_.resize(renderers_.size());
}

std::vector<CameraSeries> CameraSampler::make_series() const {
  std::vector<CameraSeries> out;
  for (const CameraRenderer& r : renderers_) {
    CameraSeries s;
    s.id = r.decl().id;
    s.cell_px = CameraFrame{}.truth_cell_px;
    s.grid_width = (r.decl().width_px + s.cell_px - 1) / s.cell_px;
    s.grid_height = (r.decl().height_px + s.cell_px - 1) / s.cell_px;
    out.push_back(s);
  }
  return out;
}

void CameraSampler::observe(const State& state, double dt_s, std::uint64_t seed, std::vector<CameraSeries>& series,
                            const FrameSink& sink) {
  if (state.t_s < 0) return;
  std::vector<std::size_t> due;
  for (std::size_t c = 0; c < renderers_.size(); ++c)
    if (state.t_s >= double(series[c].t_s.size()) / renderers_[c].decl().fps - 0.5 * dt_s) due.push_back(c);
  if (due.empty()) return;
  // Cameras whose frames fall on the same step (cameras at one rate, as the lab's) render and
  // write side by side, one per thread: they share nothing but the state they read.
  std::vector<std::exception_ptr> failed(due.size());
#pragma omp parallel for schedule(dynamic) if (due.size() > 1)
  for (std::size_t i = 0; i < due.size(); ++i) {
    const std::size_t c = due[i];
    try {
      const auto k = std::int64_t(series[c].t_s.size());
      renderers_[c].render(state, k, seed, frames_[c]);
      sink(series[c].id, k, frames_[c].image);
    } catch (...) {
      failed[i] = std::current_exception();
    }
  }
  for (const std::exception_ptr& e : failed)
    if (e) std::rethrow_exception(e);
  for (const std::size_t c : due) {
    CameraSeries& s = series[c];
    s.t_s.push_back(double(s.t_s.size()) / renderers_[c].decl().fps);
    const cv::Mat& v = frames_[c].truth_velocity_px_s;
    const cv::Mat& f = frames_[c].truth_coverage;
    for (int i = 0; i < v.rows; ++i)
      for (int j = 0; j < v.cols; ++j) {
        const cv::Vec2f u = v.at<cv::Vec2f>(i, j);
        s.velocity_px_s.push_back(u[0]);
        s.velocity_px_s.push_back(u[1]);
        s.coverage.push_back(f.at<float>(i, j));
      }
  }
}

InstrumentRecord camera_record(const CameraDecl& decl, const CameraSeries& s) {
  InstrumentRecord r;
  r.id = decl.id, r.kind = "camera", r.unit = "frame", r.column = "", r.declaration = decl.declaration;
  r.time_s = s.t_s;
  for (std::size_t k = 0; k < s.t_s.size(); ++k) r.values.push_back(double(k));
  r.truth = {{"velocity_px_s", s.velocity_px_s}, {"coverage", s.coverage}};
  r.truth_values = {{"grid_width", double(s.grid_width)}, {"grid_height", double(s.grid_height)},
                    {"cell_px", double(s.cell_px)}};
  return r;
}

}  // namespace flume
