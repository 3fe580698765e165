#pragma once
// The lab's test declaration (test.toml of ../shared/lab-export/FORMAT.md), read as it is.
// This covers the instrument declarations the engine's ground-truth probes need; the full
// import (flume import) builds on it.
#include <string>
#include <vector>

#include "sensors/ground_truth.hpp"
#include "sensors/photo_cell.hpp"

namespace flume {

enum class SensorKind { Photo, Laser, Load };

struct LabSensor {
  std::string id, column;
  SensorKind kind = SensorKind::Photo;
  double x_m = 0, y_m = 0;
};

struct LabTest {
  std::string path;
  std::string id;
  double logger_rate_hz = 0;
  double release_time_s = 0;
  PhotoCircuit photo;                      // [photo] and the logger's ADC; NORP12 defaults where absent
  double photo_shading_half_width_m = 0;   // [photo] shading_half_width_m
  double laser_footprint_half_width_m = 0; // [laser] footprint_half_width_m
  std::vector<LabSensor> sensors;
};

// Throws std::runtime_error naming the file, the key and the reason.
LabTest load_lab_test(const std::string& path);

// The ground truth behind each photo cell (grain count over the window) and laser (top centre).
std::vector<ColumnProbe> truth_probes(const LabTest& test);

}  // namespace flume
