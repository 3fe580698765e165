// The `flume` command: parses the command line and composes the libraries. Exit codes are
// listed in tools/runner.hpp (0 ok, 1 usage, 2 bad input, 3 diverged, 4 I/O, 130 interrupted).
#include <CLI/CLI.hpp>

#include <cstdio>
#include <iostream>

#include "data/h5.hpp"
#include "data/lab_test.hpp"
#include "sensors/declarations.hpp"
#include "sensors/recorder.hpp"
#include "sim/model.hpp"
#include "tools/bench_dem.hpp"
#include "tools/bench_render.hpp"
#include "tools/render.hpp"
#include "tools/runner.hpp"

using namespace flume;

namespace {

Scene scene_from(const std::string& path) {
  return path.empty() ? parse_scene(default_scene_text(), "<default scene: data/scenes/demo.toml>") : load_scene(path);
}

int check(const std::string& path) {
  const Scene scene = scene_from(path);
  const Model m = compile_model(scene);
  std::printf("%s: valid\n", scene.source.c_str());
  std::printf("  grains            %zu (diameters %.4g..%.4g m)\n", m.grain_count(), 2 * m.r_min_m, 2 * m.r_max_m);
  std::printf("  time step         %.4g s (%.1f steps per shortest contact of %.4g s; stability limit %.4g s)\n",
              m.dt_s, m.contact_duration_min_s / m.dt_s, m.contact_duration_min_s, m.dt_stability_limit_s);
  std::printf("  steps             %lld settling + %lld after release\n", (long long)m.settle_steps,
              (long long)m.run_steps);
  for (std::size_t r = 0; r < m.transverse_blockage.size(); ++r)
    std::printf("  baffle row %zu      Tb = %.1f %%\n", r, 100 * m.transverse_blockage[r]);
  std::printf("  walls            ");
  for (const auto& w : m.walls) std::printf(" %s", w.name.c_str());
  std::printf("\n");
  const InstrumentSet inst = parse_instruments(scene.text, scene.source, true);
  const InstrumentSampler sampler(inst, m);  // checks that they fit the flume
  std::printf("  instruments       %zu photo cells, %zu lasers, %zu load cells, %zu cameras\n", inst.photo.size(),
              inst.lasers.size(), inst.loads.size(), inst.cameras.size());
  return kOk;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{
      "flume-twin: a digital twin of a laboratory debris-flow flume.\n"
      "DEM simulation of dry granular releases down an inclined channel, past baffles, onto a barrier."};
  app.require_subcommand(1);
  app.footer("Exit codes: 0 ok, 1 usage, 2 invalid scene or input, 3 run diverged, 4 file error, 130 interrupted.");

  std::string scene_path, out_path = "run.h5";
  RunOptions ropt;
  CLI::App* run = app.add_subcommand("run", "Run a scene and write RUN.h5 (+ RUN.xmf for ParaView).\n"
                                            "Without SCENE it runs the embedded demo scene (data/scenes/demo.toml).");
  run->add_option("scene", scene_path, "scene file (TOML); see data/scenes/ and data/SCENE.md");
  run->add_option("-o,--output", out_path, "run file to write (HDF5)")->capture_default_str();
  run->add_option("-t,--threads", ropt.threads, "OpenMP threads (default: all cores)");
  run->add_flag("--resume", ropt.resume, "continue an interrupted run from RUN.h5.ckpt, bit for bit");
  bool quiet = false;
  run->add_flag("-q,--quiet", quiet, "no progress lines");
  std::int64_t seed = -1;
  run->add_option("--seed", seed, "override the scene's packing seed (for ensembles)");
  std::string instruments_from;
  run->add_option("--instruments", instruments_from,
                  "emulate a lab test's instruments (its test.toml: logger, photo cells, lasers, load\n"
                  "cell, cameras) instead of the scene's own; written to /instruments of the run file")
      ->check(CLI::ExistingFile);

  std::string check_path;
  CLI::App* chk = app.add_subcommand("check", "Validate a scene and print what it compiles to (time step, Tb, ...).");
  chk->add_option("scene", check_path, "scene file (TOML); omitted: the embedded demo scene");

  CLI::App* show = app.add_subcommand("default-scene", "Print the embedded demo scene, to copy and edit.");

  std::string render_run_path, render_camera, render_out;
  CLI::App* rnd = app.add_subcommand("render", "Re-render a saved run's snapshots as one of its declared cameras saw them:\n"
                                               "DIR/<camera>/NNNNNN.png and DIR/<camera>.avi (MJPG), one frame per snapshot.");
  rnd->add_option("run", render_run_path, "run file (RUN.h5)")->required()->check(CLI::ExistingFile);
  rnd->add_option("--camera", render_camera, "camera id, as declared in the run's scene or lab test")->required();
  rnd->add_option("-o,--output", render_out, "output folder")->required();

  CLI::App* bench = app.add_subcommand("bench", "Benchmarks (speed is measured here, never in tests).");
  bench->require_subcommand(1);
  BenchDemOptions bopt;
  CLI::App* bdem = bench->add_subcommand("dem", "Step a settled bed (5 mm grains, kn 1e8, e 0.5, mu 0.7, 26 deg,\n"
                                                "periodic in x and y) in this engine and in LIGGGHTS, side by side.");
  bdem->add_option("-n,--particles", bopt.particles, "grains in the bed")->capture_default_str();
  bdem->add_option("-s,--steps", bopt.steps, "timed steps per run")->capture_default_str();
  bdem->add_option("-t,--threads", bopt.threads, "engine threads = LIGGGHTS MPI ranks (default: all cores)");
  bdem->add_option("-r,--repeats", bopt.repeats, "alternating runs of each code (medians reported)")->capture_default_str();
  bool no_lig = false;
  bdem->add_flag("--no-liggghts", no_lig, "time this engine only");
  bdem->add_flag("--json", bopt.json, "print one JSON object");
  BenchRenderOptions bropt;
  CLI::App* brender = bench->add_subcommand("render", "Render frames of the synthetic side camera (640 x 480, blur and noise) of a\n"
                                                      "dense flowing layer of 5 mm grains in the 5 m flume, on one thread.");
  brender->add_option("-n,--particles", bropt.particles, "grains in the layer")->capture_default_str()->check(CLI::Range(1, 10000000));
  brender->add_option("-f,--frames", bropt.frames, "frames per timed run")->capture_default_str()->check(CLI::Range(1, 1000000));
  brender->add_option("-r,--repeats", bropt.repeats, "timed runs (median reported)")->capture_default_str()->check(CLI::Range(1, 1000));
  brender->add_option("--exposure", bropt.exposure_s, "exposure [s], up to a frame (1/200 s); longer blurs more")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 1.0 / 200));
  brender->add_option("--png", bropt.png, "write one frame to this PNG file");
  brender->add_flag("--json", bropt.json, "print one JSON object");

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int rc = app.exit(e);
    return rc == 0 ? kOk : kUsage;
  }
  try {
    if (*run) {
      ropt.output = out_path;
      ropt.progress = !quiet;
      Scene scene = scene_from(scene_path);
      if (seed >= 0) scene.run.seed = std::uint64_t(seed);
      if (!instruments_from.empty()) ropt.instruments = load_lab_test(instruments_from).instruments;
      return run_scene(scene, ropt);
    }
    if (*chk) return check(check_path);
    if (*rnd) return render_run(render_run_path, render_camera, render_out) > 0 ? kOk : kIoError;
    if (*show) {
      std::cout << default_scene_text();
      return kOk;
    }
    if (*bdem) {
      bopt.liggghts = !no_lig;
      return bench_dem(bopt);
    }
    if (*brender) return bench_render(bropt);
  } catch (const SceneError& e) {
    std::cerr << "flume: invalid scene: " << e.what() << "\n";
    return kBadInput;
  } catch (const h5::H5Error& e) {
    std::cerr << "flume: " << e.what() << "\n";
    return kIoError;
  } catch (const std::exception& e) {
    std::cerr << "flume: " << e.what() << "\n";
    return kIoError;
  }
  return kUsage;
}
