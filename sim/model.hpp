#pragma once
// The Model is the compiled, immutable form of a Scene: geometry as boxes, contact laws per
// pair kind, the time step and the procedure. step(const Model&, State&) never changes it, so
// many (Model, State) pairs can run side by side, and a new Model with other contact
// parameters is cheap to make (compile_model or with_contact).
#include <limits>
#include <string>
#include <vector>

#include "sim/contact_law.hpp"
#include "sim/scene.hpp"
#include "sim/types.hpp"

namespace flume {

enum class WallRole : std::uint8_t { Base, SideWall, BackWall, Gate, Baffle, Barrier, Retainer };
const char* role_name(WallRole r);

// An axis-aligned box: planes, plates (zero thickness), baffles and the barrier alike.
// Contact with a box finds the closest point, so faces, edges and corners are all handled.
struct Wall {
  std::string name;
  WallRole role = WallRole::Base;
  Vec3 lo = Vec3::Zero(), hi = Vec3::Zero();  // at rest [m]
  Vec3 velocity_m_s = Vec3::Zero();           // translation while moving
  double move_start_s = 0, move_end_s = 0;    // moves during [start, end)
  double active_until_s = std::numeric_limits<double>::infinity();  // retainers vanish at release

  double travelled_s(double t_s) const {
    return std::clamp(t_s, move_start_s, move_end_s) - move_start_s;
  }
  Vec3 offset_m(double t_s) const { return velocity_m_s * travelled_s(t_s); }
  Vec3 velocity_at(double t_s) const {
    return (t_s >= move_start_s && t_s < move_end_s) ? velocity_m_s : Vec3::Zero();
  }
  bool active(double t_s) const { return t_s < active_until_s; }
};

struct Periodicity {
  bool x = false, y = false;
  double x_lo_m = 0, x_len_m = 0;
  double y_lo_m = 0, y_len_m = 0;
};

struct GrainClass {
  double diameter_m;
  int count;
};

// The most steps a run may take, settling included: far beyond any flume run (the paper's Table 1
// takes 9.5 million), and the barrier series, kept at every step after the release (24 bytes a
// step), would already take 24 GB of memory.
inline constexpr double kMaxSteps = 1e9;

// How thick the flume's walls are (the base, the side walls, the barrier and the back walls are
// boxes this deep behind their faces): thick, so that fast grains do not tunnel through [m].
inline constexpr double kWallThickness_m = 0.1;

struct Model {
  std::string source;      // scene file name
  std::string scene_text;  // the scene it was compiled from

  // Geometry
  std::vector<Wall> walls;
  Periodicity periodic;
  double outlet_x_m = std::numeric_limits<double>::infinity();  // grains beyond leave the domain
  double width_m = 0, length_m = 0;
  std::vector<double> transverse_blockage;  // per baffle row, 0..1

  // Physics
  Vec3 gravity_m_s2 = Vec3::Zero();
  ContactLaw grain_grain, grain_wall;
  double density_kg_m3 = 0;
  std::vector<GrainClass> grains;
  double r_min_m = 0, r_max_m = 0;

  // Time
  double dt_s = 0;
  double contact_duration_min_s = 0;  // shortest contact among all pair kinds and sizes
  double dt_stability_limit_s = 0;    // 2 / omega_max for the stiffest, lightest pair
  std::int64_t settle_steps = 0;      // steps before release; the run starts at t = -settle_steps*dt
  std::int64_t run_steps = 0;         // steps after release
  double skin_m = 0;                  // neighbour-list margin
  bool near_pairs_only = true;        // the pass tests only the near pairs (sim/neighbors.hpp); off: all
  // How the pass meets memory (sim/step.cpp): by default it streams (prefetches partners, writes
  // around the cache) once the state outgrows the largest cache. It changes no bits; tests force it.
  enum class Streaming { by_cache_size, never, always };
  Streaming streaming = Streaming::by_cache_size;

  // Procedure
  InitialKind initial = InitialKind::Container;
  Vec3 fill_lo_m = Vec3::Zero(), fill_hi_m = Vec3::Zero();  // random fill region (grain centres)
  double release_velocity_m_s = 0;                          // block release, down the channel
  std::uint64_t seed = 1;

  // Output schedule
  double snapshot_hz = 0, energy_hz = 0, checkpoint_every_s = 0;

  double t_start_s() const { return -double(settle_steps) * dt_s; }
  double time_at(std::int64_t step) const { return double(step - settle_steps) * dt_s; }
  std::int64_t total_steps() const { return settle_steps + run_steps; }
  std::size_t grain_count() const;
  int barrier_wall() const;  // index of the barrier wall, or -1
};

Model compile_model(const Scene& scene);

// Builds a contact law from the scene's contact block for one pair kind.
ContactLaw make_law(const ContactSpec& c, bool wall);

}  // namespace flume
