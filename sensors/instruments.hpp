#pragma once
// Instrument declarations: what a lab test's test.toml (../shared/lab-export/FORMAT.md) or a
// scene declares about its photo cells, laser gauges, barrier load cell and cameras. Both use
// the same tables ([logger], [photo], [laser], [load], [[sensor]], [[camera]]) and the same
// parser (sensors/declarations.cpp). The instruments read a State and never change it.
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "sensors/photo_cell.hpp"

namespace flume {

struct LoggerDecl {
  double rate_hz = 10000;       // every logged channel is sampled at this rate from the release
  double release_time_s = 0;    // logger clock at the release (t = 0 of the simulation)
  int adc_bits = 16;
  double adc_range_v = 10.0;    // 0 .. range
};

// A photoconductive cell in the base. Illuminance = open + (covered - open) * shade, where shade
// is the covered fraction of the square window (default) or, when shading_half_width_m > 0, 1
// while any grain centre lies within that distance along and across, else 0 (the lab's rule).
struct PhotoDecl {
  std::string declaration;      // the TOML it was read from: its own table and the shared ones
  std::string id, column;
  double x_m = 0, y_m = 0;
  PhotoCircuit circuit;          // NORP12 defaults, overridden by [photo] and the logger's ADC
  double aperture_m = 0.010;     // side of the square window
  double shading_half_width_m = 0;
};

// A laser displacement sensor above the base, reading the distance head -> highest surface.
// The surface is the top of the highest grain whose centre lies within footprint_half_width_m
// (along and across) when that is declared, else the highest point of any grain over the spot
// (a disc of spot_radius_m).
struct LaserDecl {
  std::string declaration;      // the TOML it was read from: its own table and the shared ones
  std::string id, column;
  double x_m = 0, y_m = 0;
  double mount_distance_mm = 300;  // head to the empty base, normal to it
  double resolution_mm = 0.2;
  double update_hz = 1000;         // the logger holds the last reading between updates
  double footprint_half_width_m = 0;
  double spot_radius_m = 0.0005;
  double noise_mm = 0.1;
};

// The barrier's load cell: the force of the grains normal to the barrier face [N].
struct LoadDecl {
  std::string declaration;      // the TOML it was read from: its own table and the shared ones
  std::string id, column;
  double x_m = 0, y_m = 0;
  double noise_n = 0.05;
};

// A high-speed camera, OpenCV's pinhole model: a flume-frame point X maps to the camera frame
// as R(rvec) X + tvec, then through the intrinsics and distortion as cv::projectPoints does.
struct CameraDecl {
  std::string declaration;      // the TOML it was read from: its own table and the shared ones
  std::string id;
  double fps = 200;
  int width_px = 640, height_px = 480;
  double exposure_s = 0.001;
  double fx_px = 0, fy_px = 0, cx_px = 0, cy_px = 0;
  std::array<double, 5> distortion{};  // k1, k2, p1, p2, k3
  std::array<double, 3> rvec{};        // Rodrigues vector, flume frame -> camera frame
  std::array<double, 3> tvec_m{};
  double noise_levels = 2.0;           // sensor noise, standard deviation in 8-bit grey levels
};

struct InstrumentSet {
  LoggerDecl logger;
  std::vector<PhotoDecl> photo;
  std::vector<LaserDecl> lasers;
  std::vector<LoadDecl> loads;
  std::vector<CameraDecl> cameras;
  bool empty() const { return photo.empty() && lasers.empty() && loads.empty() && cameras.empty(); }
};

}  // namespace flume
