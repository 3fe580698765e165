#include "tools/runner.hpp"

#include <omp.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <csignal>
#include <filesystem>
#include <stdexcept>

#include "data/checkpoint.hpp"
#include "data/frames.hpp"
#include "data/run_file.hpp"
#include "sensors/camera_sampler.hpp"
#include "sensors/declarations.hpp"
#include "sensors/recorder.hpp"
#include "sim/diagnostics.hpp"
#include "sim/fill.hpp"
#include "sim/step.hpp"

namespace flume {
namespace {

std::atomic<bool> g_interrupted{false};
extern "C" void on_signal(int) { g_interrupted = true; }

std::shared_ptr<spdlog::logger> log() {
  static auto logger = [] {
    auto l = spdlog::get("flume");
    if (!l) l = spdlog::stderr_color_mt("flume");
    l->set_pattern("[%H:%M:%S] %v");
    return l;
  }();
  return logger;
}

// Steps between events `seconds` apart (snapshots, checkpoints), at least one; 0 for none. One
// longer than the run (total steps) comes never within it: taken as total + 1 before rounding, so
// that a tiny rate or a huge interval cannot overflow the count.
std::int64_t steps_apart(double seconds, double dt, std::int64_t total) {
  if (!(seconds > 0)) return 0;
  const double steps = seconds / dt;
  return steps >= double(total) ? total + 1 : std::max<std::int64_t>(1, std::llround(steps));
}
std::int64_t every_steps(double hz, double dt, std::int64_t total) { return hz > 0 ? steps_apart(1.0 / hz, dt, total) : 0; }

}  // namespace

std::string hms(double s) {
  if (!std::isfinite(s) || s < 0) return "?";
  char buf[32];
  std::snprintf(buf, sizeof buf, "%d:%02d:%02d", int(s / 3600), int(s / 60) % 60, int(s) % 60);
  return buf;
}

std::string checkpoint_path(const std::string& output) { return output + ".ckpt"; }

void require_file_target(const std::string& path) {
  if (path.empty()) throw h5::H5Error("the output file's name is empty");
  std::error_code ec;
  const auto status = std::filesystem::status(path, ec);  // through a link, to what it names
  // The finished file is renamed over the target: that would replace a device (/dev/null) or fail
  // only after the whole run (a folder).
  if (!ec && std::filesystem::exists(status) && !std::filesystem::is_regular_file(status))
    throw h5::H5Error(path + ": exists and is not a regular file (a folder or a device); name a file to write");
}

int run_scene(const Scene& scene, const RunOptions& opt) {
  require_file_target(opt.output);
  if (opt.threads > 0) omp_set_num_threads(opt.threads);
  const Model model = compile_model(scene);
  auto L = log();
  L->info("{}: {} grains, dt = {:.3g} s ({:.1f} steps per shortest contact, stability limit {:.3g} s), {} steps",
          scene.source, model.grain_count(), model.dt_s, model.contact_duration_min_s / model.dt_s,
          model.dt_stability_limit_s, model.total_steps());
  for (std::size_t r = 0; r < model.transverse_blockage.size(); ++r)
    L->info("baffle row {}: transverse blockage Tb = {:.1f} %", r, 100.0 * model.transverse_blockage[r]);
  L->info("restitution at this step: grain-grain {:.4f}, grain-wall {:.4f} ({:.4f} and {:.4f} as dt -> 0)",
          restitution_at_step(model, false), restitution_at_step(model, true), restitution_as_dt_to_zero(model, false),
          restitution_as_dt_to_zero(model, true));

  const InstrumentSet instruments =
      opt.instruments ? *opt.instruments : parse_instruments(scene.text, scene.source, true);
  const InstrumentSampler sampler(instruments, model);
  if (!instruments.empty())
    L->info("instruments: {} photo cells, {} lasers, {} load cells, {} cameras; logger at {:g} Hz",
            instruments.photo.size(), instruments.lasers.size(), instruments.loads.size(),
            instruments.cameras.size(), instruments.logger.rate_hz);

  State state;
  CameraSampler cameras(instruments.cameras, model);
  RunSeries series;
  series.truth = sampler.make_channels();
  series.cameras = cameras.make_series();
  const std::string frames_dir = opt.output + ".frames";
  const FrameSink to_disk = [&](const std::string& camera, std::int64_t k, const cv::Mat& image) {
    write_frame(frames_dir, camera, k, image, opt.frames);
  };
  RunWriter writer;
  const std::string ckpt = checkpoint_path(opt.output);
  if (opt.resume) {
    if (!std::filesystem::exists(ckpt))
      throw h5::H5Error(ckpt + ": no checkpoint to resume from (run without --resume to start afresh)");
    try {
      load_checkpoint(ckpt, model, state, series);
    } catch (const h5::H5Error& e) {  // whatever is wrong with it, the way on is a fresh run
      throw h5::H5Error(std::string(e.what()) + "; start the run afresh (without --resume)");
    }
    // The frames so far must be in the format the run goes on with (the video is made of them all).
    for (std::size_t c = 0; c < instruments.cameras.size(); ++c) {
      const std::string dir = frames_dir + "/" + instruments.cameras[c].id;
      for (const FrameFormat other : {FrameFormat::jpeg, FrameFormat::png})
        if (other != opt.frames && has_frames(frames_dir, instruments.cameras[c].id, other))
          throw std::invalid_argument(dir + ": the run began with " + frame_format_name(other) +
                                      " frames; resume it with --frames " + frame_format_name(other));
      if (opt.frames != FrameFormat::none && !series.cameras[c].t_s.empty() &&
          !has_frames(frames_dir, instruments.cameras[c].id, opt.frames))
        throw std::invalid_argument(dir + ": the run began without frame files; resume it with --frames none");
    }
    writer = RunWriter::resume(opt.output, state.step);
    L->info("resuming at t = {:.4f} s (step {})", state.t_s, state.step);
  } else {
    for (const CameraDecl& c : instruments.cameras) clear_frames(frames_dir, c.id);
    std::filesystem::remove(ckpt);  // an earlier run's, which a later --resume must not take up
    state = make_initial_state(model);
    initialize(model, state);
    writer = RunWriter::create(opt.output, model);
    writer.snapshot(state);
  }

  const std::int64_t snap_every = every_steps(model.snapshot_hz, model.dt_s, model.total_steps());
  const std::int64_t energy_every = every_steps(model.energy_hz, model.dt_s, model.total_steps());
  const std::int64_t ckpt_every = std::max<std::int64_t>(1, steps_apart(model.checkpoint_every_s, model.dt_s, model.total_steps()));
  constexpr std::int64_t health_every = 500;

  g_interrupted = false;
  auto old_int = std::signal(SIGINT, on_signal);
  auto old_term = std::signal(SIGTERM, on_signal);
  const auto t0 = std::chrono::steady_clock::now();
  auto last_report = t0;
  const std::int64_t first_step = state.step, total = model.total_steps();
  RunInfo info{"complete", "", 0.0, omp_get_max_threads()};
  int code = kOk;

  while (state.step < total) {
    const double dem_t0 = omp_get_wtime();
    step(model, state, &info.stages);
    const double dem_t1 = omp_get_wtime();
    info.dem_wall_s += dem_t1 - dem_t0;
    if (state.t_s >= 0) {
      info.dem_released_wall_s += dem_t1 - dem_t0;
      series.barrier_t_s.push_back(state.t_s);
      series.barrier_normal_n.push_back(state.loads.barrier_normal_n);
      series.barrier_dynamic_n.push_back(state.loads.barrier_dynamic_n);
    }
    sampler.observe(state, model.dt_s, series.truth);
    cameras.observe(state, model.dt_s, model.seed, series.cameras, to_disk);
    info.instruments_wall_s += omp_get_wtime() - dem_t1;
    if (energy_every && state.step % energy_every == 0) {
      const Energy e = energy(model, state);
      series.energy_t_s.push_back(state.t_s);
      series.translational_j.push_back(e.translational_j);
      series.rotational_j.push_back(e.rotational_j);
      series.potential_j.push_back(e.potential_j);
      series.elastic_j.push_back(e.elastic_j);
      series.grains.push_back(double(state.size()));
    }
    if ((snap_every && state.step % snap_every == 0) || state.step == total) writer.snapshot(state);
    if (state.step % health_every == 0 || state.step == total) {  // the last step too: a short run has no other
      const std::string why = divergence(model, state);
      if (!why.empty()) {
        L->error("the run diverged: {}", why);
        info.status = "diverged";
        info.message = why;
        writer.snapshot(state);
        code = kDiverged;
        break;
      }
    }
    if (state.step % ckpt_every == 0 && state.step < total) save_checkpoint(ckpt, model, state, series);
    if (g_interrupted || state.step == opt.stop_after_steps) {
      L->warn("interrupted at t = {:.4f} s; `flume run ... --resume` continues from the last checkpoint", state.t_s);
      std::signal(SIGINT, old_int);
      std::signal(SIGTERM, old_term);
      return kInterrupted;
    }
    const auto now = std::chrono::steady_clock::now();
    if (opt.progress && now - last_report > std::chrono::seconds(3)) {
      last_report = now;
      const double wall = std::chrono::duration<double>(now - t0).count();
      const double rate = double(state.step - first_step) / wall;
      L->info("t = {:+.3f} s  {:5.1f} %  {} grains  {:.2f} M particle-steps/s  ETA {}", state.t_s,
              100.0 * double(state.step) / double(total), state.size(), rate * double(state.size()) * 1e-6,
              hms(double(total - state.step) / rate));
    }
  }
  std::signal(SIGINT, old_int);
  std::signal(SIGTERM, old_term);
  info.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  // The videos, before the run file is finished so that their time counts with the instruments'; a
  // video that cannot be made is reported, and the run file is finished all the same.
  for (std::size_t c = 0; c < instruments.cameras.size() && opt.frames != FrameFormat::none; ++c) {
    const std::string& id = instruments.cameras[c].id;
    const auto frames = std::int64_t(series.cameras[c].t_s.size());
    const double avi_t0 = omp_get_wtime();
    try {
      write_frames_avi(frames_dir, id, frames, instruments.cameras[c].fps, opt.frames);
      if (frames > 0) L->info("camera {}: {} frames in {}/{}/ and {}/{}.avi", id, frames, frames_dir, id, frames_dir, id);
    } catch (const std::exception& e) {  // a frame missing or unreadable, the disk full
      L->error("camera {}: {}", id, e.what());
      if (code == kOk) code = kIoError;
    }
    info.instruments_wall_s += omp_get_wtime() - avi_t0;
  }
  info.rebuilds = state.rebuilds;
  writer.finish(series, instruments, model.seed, info);
  std::filesystem::remove(ckpt);
  const StageTimes& st = info.stages;
  L->info("DEM: {:.1f} s; neighbour lists {:.1f} s ({} builds, {} choices of near pairs), pass {:.1f} s, wall loads "
          "{:.1f} s",
          info.dem_wall_s, st.neighbors_s, info.rebuilds, state.contacts.choices, st.contacts_s, st.loads_s);
  if (!instruments.empty() && info.dem_released_wall_s > 0)
    L->info("instruments: {:.2f} s, {:.2f} % of the DEM's {:.1f} s after the release", info.instruments_wall_s,
            100.0 * info.instruments_wall_s / info.dem_released_wall_s, info.dem_released_wall_s);
  L->info("wrote {} ({}; {:.1f} s wall, {} grains left the domain)", opt.output, info.status, info.wall_s,
          state.removed);
  return code;
}

}  // namespace flume
