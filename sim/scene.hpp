#pragma once
// A scene is the editable description of one flume run (a TOML file). It is parsed and
// validated once, here, into typed structs; compile_model() (model.hpp) turns it into the
// immutable Model the engine runs. Every validation failure throws SceneError naming the key.
#include <numbers>
#include <optional>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace flume {

class SceneError : public std::runtime_error {
 public:
  SceneError(std::string source, std::string key, std::string reason)
      : std::runtime_error(source + ": " + (key.empty() ? "" : "'" + key + "': ") + reason),
        key_(std::move(key)) {}
  const std::string& key() const { return key_; }

 private:
  std::string key_;
};

enum class Sides { Walls, Periodic };
enum class InitialKind { Container, Block };
enum class DampingMode { Restitution, FixedGamma };

struct FlumeSpec {
  double length_m = 0;           // gate (x = 0) to the end of the base
  double width_m = 0;
  double inclination_deg = 0;    // 0..50
  Sides sides = Sides::Walls;
  double wall_height_m = 0;      // side walls, from the base up
};

struct ContainerSpec {
  double back_wall_x_m = 0;      // container spans back_wall_x_m .. 0
};

struct GateSpec {
  double x_m = 0;
  double height_m = 0;
  double lift_speed_m_s = 0;
  double lift_duration_s = 0;    // the gate lifts from t = 0 for this long, then stays
};

struct BaffleRowSpec {
  double x_m = 0;                // upstream face
  double length_m = 0;           // along the channel
  double height_m = 0;
  std::vector<std::pair<double, double>> baffles_y_m;  // [from, to] across the channel
};

struct BarrierSpec {
  double x_m = 0;                // upstream face
  double height_m = 0;
};

struct MaterialSpec {
  std::vector<double> diameters_m;
  std::vector<int> counts;       // grains of each diameter (resolved from mass fractions if given so)
  double density_kg_m3 = 0;
};

struct ContactSpec {
  double kn_n_per_m = 0;
  double kt_over_kn = 2.0 / 7.0;
  DampingMode damping = DampingMode::Restitution;
  double restitution = 0;              // used when damping == Restitution
  double gamma_n_particle_per_s = 0;   // used when damping == FixedGamma (LIGGGHTS hooke/stiffness)
  double gamma_n_wall_per_s = 0;
  double friction_particle = 0;
  double friction_wall = 0;
};

// Standard gravity, the one the model tilts into the flume frame.
inline constexpr double kGravity_m_s2 = 9.81;

// The finest step a scene may ask for, in steps per shortest contact: `steps_per_contact`'s upper
// bound, and the floor of an explicit `dt_s` (t_c,min / this). Finer steps add no accuracy.
inline constexpr double kMaxStepsPerContact = 1e6;

struct TimeSpec {
  std::optional<double> dt_s;          // explicit step, refused above the stability limit
  double steps_per_contact = 20;       // otherwise dt = shortest contact duration / this
};

struct InitialSpec {
  InitialKind kind = InitialKind::Container;
  double settle_s = 0;                 // gravity on, gate closed / block held, before t = 0
  double fill_height_m = 0;            // top of the random fill region
  // Block only: the debris block spans block_x_min_m .. block_x_max_m, full width.
  double block_x_min_m = 0, block_x_max_m = 0;
  double block_velocity_m_s = 0;       // given to every grain at t = 0, down the channel
};

struct RunSpec {
  double duration_s = 0;               // simulated after release (t = 0)
  std::uint64_t seed = 1;
  double snapshot_hz = 0;              // particle snapshots
  double energy_hz = 0;                // energy time series
  double checkpoint_every_s = 0.05;    // simulated time between resumable checkpoints
  std::optional<double> outlet_x_m;    // grains beyond this leave the domain (default: end of base)
};

struct Scene {
  std::string source;                  // file name, for messages
  std::string text;                    // the TOML text it was parsed from (stored in run files)
  FlumeSpec flume;
  std::optional<ContainerSpec> container;
  std::optional<GateSpec> gate;
  std::vector<BaffleRowSpec> baffle_rows;
  std::optional<BarrierSpec> barrier;
  MaterialSpec material;
  ContactSpec contact;
  TimeSpec time;
  InitialSpec initial;
  RunSpec run;
};

// Parses and validates; throws SceneError (with the key) on any problem.
Scene parse_scene(const std::string& toml_text, const std::string& source_name);
// Reads a file; a missing, empty or non-TOML file is a SceneError too.
Scene load_scene(const std::string& path);

// The mass of a grain of diameter d_m and density rho [kg].
inline double grain_mass_kg(double d_m, double rho_kg_m3) { return rho_kg_m3 * std::numbers::pi / 6.0 * d_m * d_m * d_m; }

// A number for a message, in as few digits as tell it (1e-10, 0.0125, 2.5e+08).
std::string brief_number(double v);

// Transverse blockage of a row: blocked width / channel width (0..1).
double transverse_blockage(const BaffleRowSpec& row, double width_m);

}  // namespace flume
