#pragma once
// Shared by the benchmarks (tools/bench_*.cpp).
#include <algorithm>
#include <vector>

namespace flume {

inline double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

}  // namespace flume
