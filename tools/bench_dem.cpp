#include "tools/bench_dem.hpp"

#include <omp.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <numbers>
#include <regex>
#include <sstream>

#include "data/checkpoint.hpp"
#include "data/h5.hpp"
#include "sim/diagnostics.hpp"
#include "sim/fill.hpp"
#include "sim/model.hpp"
#include "sim/step.hpp"
#include "tools/bench_util.hpp"
#include "tools/runner.hpp"

namespace flume {

const std::string& liggghts_bench_template();

namespace {

namespace fs = std::filesystem;

constexpr double kDiameter = 0.005, kDensity = 2650, kKn = 1e8, kFriction = 0.7, kIncline = 26.0;
constexpr double kDt = 1e-7;  // about 1/29 of the grain-grain contact at kn = 1e8
constexpr int kQuenches = 1000;  // of 10 steps each: the stiff bed settles in 1 ms (see make_bed)

// The bench's contact law: kn 1e8, kt = 2/7 kn, e 0.5 through LIGGGHTS' textbook gamma (so both
// codes get identical dashpots), mu 0.7.
ContactSpec bench_contact(double kn) {
  const double m = kDensity * std::numbers::pi / 6 * std::pow(kDiameter, 3);
  const double le = std::log(0.5), zeta = -le / std::sqrt(std::numbers::pi * std::numbers::pi + le * le);
  ContactSpec c;
  c.kn_n_per_m = kn;
  c.kt_over_kn = 2.0 / 7.0;
  c.damping = DampingMode::FixedGamma;
  c.gamma_n_particle_per_s = 2 * zeta * std::sqrt(kn / (0.5 * m));
  c.gamma_n_wall_per_s = 2 * zeta * std::sqrt(kn / m);
  c.friction_particle = c.friction_wall = kFriction;
  return c;
}

// A number as text, to the last bit.
std::string num(double v) {
  std::ostringstream os;
  os.precision(17);
  os << v;
  return os.str();
}

struct Bed {
  Model model;
  State state;
  double box_m;  // periodic length in x and y
};

// A bed of 5 mm grains on a base, periodic in x and y, about 7 grains deep: a loose jittered
// lattice dropped and settled under vertical gravity with reduced stiffness (kn 1e5, fast),
// then quenched under the benchmark law (kn 1e8, 26 degree incline) and handed over at rest.
// With a bed_path, a bed saved there by an earlier run of as many grains is read instead, and
// one settled here is saved there (as a checkpoint): the settling of a large bed takes minutes.
Bed make_bed(int particles, const std::string& bed_path) {
  Bed bed;
  const double spacing = 1.03 * kDiameter;
  const int per_side = std::max(4, int(std::floor(0.2 * std::sqrt(particles / 10000.0) / spacing)));
  bed.box_m = per_side * spacing;
  Model& m = bed.model;
  m.source = "bench bed";
  // What a saved bed is checked against: its size, and what its settling depends on.
  m.scene_text = "bench bed of " + std::to_string(particles) + " grains, kn " + num(kKn) + ", dt " + num(kDt) + ", " +
                 std::to_string(kQuenches) + " quenches";
  m.density_kg_m3 = kDensity;
  m.r_min_m = m.r_max_m = 0.5 * kDiameter;
  m.skin_m = 0.1 * kDiameter;
  m.periodic = {true, true, 0.0, bed.box_m, 0.0, bed.box_m};
  Wall base;
  base.name = "base";
  base.lo = Vec3(-1, -1, -1);
  base.hi = Vec3(bed.box_m + 1, bed.box_m + 1, 0);
  m.walls.push_back(base);
  m.grains = {{kDiameter, particles}};
  // The benchmark law: kn 1e8 and the 26 degree incline.
  auto use_bench_law = [&m] {
    const double th = kIncline * std::numbers::pi / 180;
    m.grain_grain = make_law(bench_contact(kKn), false);
    m.grain_wall = make_law(bench_contact(kKn), true);
    m.dt_s = kDt;
    m.gravity_m_s2 = 9.81 * Vec3(std::sin(th), 0, -std::cos(th));
  };
  if (!bed_path.empty() && fs::exists(bed_path)) {
    use_bench_law();
    RunSeries none;
    try {
      load_checkpoint(bed_path, m, bed.state, none);
    } catch (const h5::H5Error& e) {
      throw h5::H5Error(std::string(e.what()) + " (--bed: a bed of " + std::to_string(particles) +
                        " grains was asked for; remove the file or name another)");
    }
    initialize(m, bed.state);  // as below: the same state to the bit
    return bed;
  }

  std::vector<Vec3> x;
  Rng rng(2024);
  for (int k = 0; int(x.size()) < particles; ++k) {
    const int layer = k / (per_side * per_side), in = k % (per_side * per_side);
    x.emplace_back((in % per_side + 0.5) * spacing + 0.1 * kDiameter * (rng.uniform() - 0.5),
                   (in / per_side + 0.5) * spacing + 0.1 * kDiameter * (rng.uniform() - 0.5),
                   (layer + 0.5) * spacing);
  }
  // Settle softly.
  m.grain_grain = make_law(bench_contact(1e5), false);
  m.grain_wall = make_law(bench_contact(1e5), true);
  m.dt_s = 4e-6;
  m.gravity_m_s2 = Vec3(0, 0, -9.81);
  bed.state = make_state(m, x, std::vector<double>(x.size(), 0.5 * kDiameter));
  // A large bed takes minutes to settle: a line every 10 s says how far it is.
  constexpr int kSoftSteps = 15000, kSettleSteps = kSoftSteps + 10 * kQuenches;
  const double t0 = omp_get_wtime();
  double last_report = t0;
  auto report = [&](int steps_done) {
    const double now = omp_get_wtime();
    if (now - last_report < 10) return;
    last_report = now;
    const double rate = steps_done / (now - t0);
    std::cerr << "bench dem: settling, " << (100 * steps_done / kSettleSteps) << " %, ETA "
              << hms((kSettleSteps - steps_done) / rate) << "\n";
  };
  initialize(m, bed.state);
  for (int k = 0; k < kSoftSteps; ++k) {
    step(m, bed.state);
    report(k + 1);
  }
  // The benchmark law, from rest.
  use_bench_law();
  State& s = bed.state;
  // The soft bed's overlaps are a thousand times too deep for kn 1e8: released as they are, the
  // bed would jump apart and the timed steps would step a sparse gas. Quench it: step under the
  // benchmark law and stop every grain every 10 steps (a third of a stiff contact's duration),
  // so that the overlaps relax to the weight's without the grains gaining speed.
  auto stop_grains = [&] {
    for (std::size_t p = 0; p < s.size(); ++p) {
      s.set_velocity(Index(p), Vec3::Zero());
      s.set_angular_velocity(Index(p), Vec3::Zero());
    }
  };
  for (int q = 0; q < kQuenches; ++q) {
    stop_grains();
    initialize(m, s, Lists::keep_while_valid);  // the grains have barely moved: no search
    for (int k = 0; k < 10; ++k) step(m, s);
    report(kSoftSteps + 10 * (q + 1));
  }
  stop_grains();
  for (auto& c : s.contacts.contact) c.shear_m.setZero();
  for (auto& sh : s.wall_pairs.shear) sh.setZero();
  s.step = 0;
  s.t_s = 0;
  s.t_at_build_s = 0;
  initialize(m, s);
  if (!bed_path.empty()) save_checkpoint(bed_path, m, s, RunSeries{});
  return bed;
}

struct EngineRun {
  double seconds;
  StageTimes stages;
  std::uint64_t hash;  // of the final state: an optimisation that changes no physics keeps it
  // Grain pairs per grain at the end: in the list, tested (the near ones), in contact.
  double candidates_per_grain, near_per_grain, touching_per_grain;
  double bytes_per_grain;  // the state's memory at the end, as it runs
};

EngineRun time_engine(const Bed& bed, int steps) {
  State s = bed.state;
  StageTimes T;
  const double t0 = omp_get_wtime();
  for (int k = 0; k < steps; ++k) step(bed.model, s, &T);
  const double seconds = omp_get_wtime() - t0;
  const ContactList& C = s.contacts;
  std::size_t touching = 0;
  for (std::size_t k = 0; k < C.pairs(); ++k) touching += C.touching(k);
  const double n = double(s.size());
  return {seconds, T, state_hash(s), double(C.pairs()) / n, double(C.near.size()) / n, double(touching) / n,
          double(state_bytes(s)) / n};
}

std::string fill_template(std::string text, const std::vector<std::pair<std::string, std::string>>& values) {
  for (const auto& [key, value] : values) {
    const std::string token = "@" + key + "@";
    for (std::size_t at; (at = text.find(token)) != std::string::npos;) text.replace(at, token.size(), value);
  }
  return text;
}

// Writes the bed as a LIGGGHTS data file and input script; returns the loop time in seconds.
double time_liggghts(const Bed& bed, int steps, int ranks, const fs::path& dir) {
  const State& s = bed.state;
  double top = 0;
  for (const auto& x : s.x_m) top = std::max(top, x.z());
  const double lz = top + 0.05;
  {
    std::ofstream d(dir / "bed.data");
    d.precision(17);
    d << "flume-twin bench bed\n\n" << s.size() << " atoms\n2 atom types\n\n"
      << "0 " << bed.box_m << " xlo xhi\n0 " << bed.box_m << " ylo yhi\n0 " << lz << " zlo zhi\n\nAtoms\n\n";
    for (std::size_t p = 0; p < s.size(); ++p) {
      Vec3 x = s.x_m[p];
      x.x() -= bed.box_m * std::floor(x.x() / bed.box_m);
      x.y() -= bed.box_m * std::floor(x.y() / bed.box_m);
      d << p + 1 << " 1 " << 2 * s.r_m[p] << " " << kDensity << " " << x.x() << " " << x.y() << " " << x.z() << "\n";
    }
  }
  const ContactSpec c = bench_contact(kKn);
  const double th = kIncline * std::numbers::pi / 180;
  const std::string script = fill_template(
      liggghts_bench_template(),
      {{"DATA_FILE", (dir / "bed.data").string()}, {"DT", num(kDt)}, {"STEPS", std::to_string(steps)},
       {"KN", num(c.kn_n_per_m)}, {"KT", num(c.kt_over_kn * c.kn_n_per_m)},
       {"GAMMA_N_PP", num(c.gamma_n_particle_per_s)}, {"GAMMA_N_PW", num(c.gamma_n_wall_per_s)},
       {"FRICTION", num(kFriction)}, {"SKIN", num(0.1 * kDiameter)}, {"LX", num(bed.box_m)},
       {"LY", num(bed.box_m)}, {"LZ", num(lz)}, {"GX", num(std::sin(th))}, {"GZ", num(-std::cos(th))},
       {"PROCS_X", std::to_string(ranks)}});
  std::ofstream(dir / "bench.in") << script;
  const std::string root = geteuid() == 0 ? "--allow-run-as-root " : "";
  const std::string cmd = "cd " + dir.string() + " && mpirun " + root + "-np " + std::to_string(ranks) +
                          " liggghts -in bench.in -log none 2>&1";
  FILE* pipe = popen(cmd.c_str(), "r");
  if (!pipe) throw std::runtime_error("cannot start LIGGGHTS (" + cmd + ")");
  std::string out;
  std::array<char, 4096> buf;
  while (fgets(buf.data(), buf.size(), pipe)) out += buf.data();
  const int rc = pclose(pipe);
  std::smatch m;
  static const std::regex loop(R"(Loop time of ([0-9.eE+-]+) on \d+ procs for (\d+) steps with (\d+) atoms)");
  if (rc != 0 || !std::regex_search(out, m, loop))
    throw std::runtime_error("LIGGGHTS failed (exit " + std::to_string(rc) + "); its output ends:\n" +
                             out.substr(out.size() > 2000 ? out.size() - 2000 : 0));
  if (std::stoll(m[3]) != std::int64_t(s.size()))
    throw std::runtime_error("LIGGGHTS lost grains during the benchmark");
  return std::stod(m[1]);
}

}  // namespace

int bench_dem(const BenchDemOptions& opt) {
  if (opt.threads > 0) omp_set_num_threads(opt.threads);
  const int threads = omp_get_max_threads();
  // On one thread, both codes on the same processor: mpirun binds its one rank to the first core it
  // is given, and the engine's thread would go wherever the kernel put it, on a VM whose two
  // processors did not always run at one speed (one ran 24 % slower for a while, BENCHMARKS.md,
  // session 35). More threads are left as they are: mpirun binds ranks to cores, and two processors
  // may be one core.
  if (threads == 1) keep_first_cpus(1);
  if (!opt.bed_path.empty()) {  // a folder that is not there is found now, not after minutes of settling
    const fs::path folder = fs::absolute(opt.bed_path).parent_path();
    if (!fs::is_directory(folder))
      throw h5::H5Error(opt.bed_path + ": cannot save the bed there: " + folder.string() + " is not a folder");
  }
  if (!opt.json)
    std::cerr << "bench dem: " << (fs::exists(opt.bed_path) ? "reading the bed " + opt.bed_path : "settling a bed")
              << " of " << opt.particles << " grains...\n";
  const Bed bed = make_bed(opt.particles, opt.bed_path);
  const double ps = double(bed.state.size()) * opt.steps;
  fs::path dir = fs::temp_directory_path() / ("flume-bench-" + std::to_string(getpid()));
  fs::create_directories(dir);
  std::vector<double> ours, theirs;
  StageTimes stages;
  EngineRun last{};
  for (int r = 0; r < opt.repeats; ++r) {
    EngineRun e = time_engine(bed, opt.steps);
    last = e;
    ours.push_back(ps / e.seconds);
    if (r == 0 || e.seconds <= stages.total_s()) stages = e.stages;
    if (opt.liggghts) theirs.push_back(ps / time_liggghts(bed, opt.steps, threads, dir));
    if (!opt.json)
      std::cerr << "  run " << r + 1 << ": engine " << ours.back() * 1e-6 << " M particle-steps/s"
                << (opt.liggghts ? ", LIGGGHTS " + std::to_string(theirs.back() * 1e-6) + " M" : "") << "\n";
  }
  fs::remove_all(dir);
  const double engine = median(ours), lig = opt.liggghts ? median(theirs) : 0.0;
  const double bytes = last.bytes_per_grain;
  const double tot = stages.total_s();
  if (opt.json) {
    std::printf(
        "{\"engine_particle_steps_per_s\": %.6g, \"liggghts_particle_steps_per_s\": %.6g, \"ratio\": %.4g, "
        "\"threads\": %d, \"particles\": %zu, \"steps\": %d, \"repeats\": %d, \"bytes_per_particle\": %.0f, "
        "\"stage_fraction\": {\"neighbors\": %.3f, \"contacts\": %.3f, \"loads\": %.3f}, "
        "\"candidate_pairs_per_grain\": %.3f, \"near_pairs_per_grain\": %.3f, \"touching_pairs_per_grain\": %.3f, "
        "\"state_hash\": \"%016llx\"}\n",
        engine, lig, lig > 0 ? engine / lig : 0.0, threads, bed.state.size(), opt.steps, opt.repeats, bytes,
        stages.neighbors_s / tot, stages.contacts_s / tot, stages.loads_s / tot, last.candidates_per_grain,
        last.near_per_grain, last.touching_per_grain, static_cast<unsigned long long>(last.hash));
  } else {
    std::printf("particles %zu, steps %d, threads/ranks %d, repeats %d (medians)\n", bed.state.size(), opt.steps,
                threads, opt.repeats);
    std::printf("  flume-twin  %8.2f M particle-steps/s\n", engine * 1e-6);
    if (opt.liggghts)
      std::printf("  LIGGGHTS    %8.2f M particle-steps/s\n  ratio       %8.2f\n", lig * 1e-6, engine / lig);
    std::printf("  memory      %8.0f bytes per particle (engine state, after the timed steps)\n", bytes);
    std::printf("  pairs       %8.2f candidates, %.2f near (tested) and %.2f in contact per grain (at the end)\n",
                last.candidates_per_grain, last.near_per_grain, last.touching_per_grain);
    std::printf("  final state %016llx (hash: any thread count gives it; a change of physics changes it)\n",
                static_cast<unsigned long long>(last.hash));
    std::printf("  stages: neighbours %.1f %%, contacts and integration %.1f %%, wall loads %.1f %%\n",
                100 * stages.neighbors_s / tot, 100 * stages.contacts_s / tot, 100 * stages.loads_s / tot);
  }
  return 0;
}

}  // namespace flume
