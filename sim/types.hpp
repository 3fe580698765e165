#pragma once
// Basic numeric types shared across the engine.
#include <Eigen/Core>
#include <Eigen/Geometry>  // cross products
#include <cstdint>

namespace flume {
using Vec3 = Eigen::Vector3d;
using Index = std::int32_t;   // particle index in the current (reordered) arrays
using GrainId = std::uint32_t; // stable grain id, survives reordering and removal
}  // namespace flume
