#pragma once
// Shared by the benchmarks (tools/bench_*.cpp).
#include <sched.h>

#include <algorithm>
#include <vector>

namespace flume {

inline double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

// Restricts the calling thread, and the threads and processes it starts from now on, to the first
// `cpus` processors it may run on; returns how many it may then run on (all of them when it had no
// more than `cpus`). So two codes timed one after the other, each started from here, run on the
// same processors: mpirun binds its rank k to the k-th core it is given.
inline int keep_first_cpus(int cpus) {
  cpu_set_t mask;
  CPU_ZERO(&mask);
  if (sched_getaffinity(0, sizeof mask, &mask) != 0) return 0;
  const int allowed = CPU_COUNT(&mask);
  if (allowed <= cpus) return allowed;
  cpu_set_t first;
  CPU_ZERO(&first);
  for (int c = 0, kept = 0; c < CPU_SETSIZE && kept < cpus; ++c)
    if (CPU_ISSET(c, &mask)) CPU_SET(c, &first), ++kept;
  return sched_setaffinity(0, sizeof first, &first) == 0 ? cpus : allowed;
}

}  // namespace flume
