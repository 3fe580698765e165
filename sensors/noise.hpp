#pragma once
// Counter-based noise for the instruments: sample k of stream s under seed is a pure function of
// (seed, s, k). No generator state has to be carried through checkpoints, instruments can be
// evaluated in any order or in parallel, and a resumed run draws exactly the same noise.
#include <cmath>
#include <cstdint>
#include <numbers>

namespace flume {

inline std::uint64_t mix64(std::uint64_t z) {  // splitmix64's finaliser
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
  return z ^ (z >> 31);
}

// A uniform number in (0, 1].
inline double uniform_noise(std::uint64_t seed, std::uint64_t stream, std::uint64_t index) {
  const std::uint64_t h = mix64(mix64(mix64(seed) ^ stream) + index * 0x9e3779b97f4a7c15ull);
  return (double(h >> 11) + 1.0) * 0x1.0p-53;
}

// A standard normal number (Box-Muller on two independent uniforms).
inline double normal_noise(std::uint64_t seed, std::uint64_t stream, std::uint64_t index) {
  const double u1 = uniform_noise(seed, stream, 2 * index), u2 = uniform_noise(seed, stream, 2 * index + 1);
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * std::numbers::pi * u2);
}

// A stream number for a named instrument, so adding an instrument never changes another's noise.
inline std::uint64_t noise_stream(const char* name) {
  std::uint64_t h = 0xcbf29ce484222325ull;  // FNV-1a
  for (; *name; ++name) h = (h ^ std::uint8_t(*name)) * 0x100000001b3ull;
  return h;
}

}  // namespace flume
