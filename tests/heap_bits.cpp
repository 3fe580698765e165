// Prints the state hash of a settling heap (support.hpp) of 3,600 grains after 2,000 steps, one
// line per run: on 1, 2 and 3 threads, with the ranges split where the pass puts them and forced
// to odd grains, and with the grains streamed from memory. Every line must give the same hash. The
// forced split's longer range, from an odd grain, holds more grains than the thread's window of
// sums (step.cpp, Pass::Sums; local_reach is about 650 grains here), which so wraps around.
//
// Built for the build's instruction set, and, where that is x86-64-v3, for x86-64-v2 as well
// (heap_bits_v2): the v3 build never takes the pass's paths without AVX (two lanes a law, rows of
// two grains in the integration), whose bits must be the same (tests/CMakeLists.txt compares the
// two programs' lines). Exit 1 if the lines of this program differ.
#include <omp.h>

#include <cinttypes>
#include <cstdio>
#include <set>

#include "sim/team.hpp"
#include "support.hpp"

int main() {
  using namespace flume;
  const test::Heap heap = test::settling_heap(15);
  struct Run {
    int threads;
    bool lopsided, streamed;
  };
  std::set<std::uint64_t> hashes;
  for (const Run run : {Run{1, false, false}, Run{2, false, false}, Run{3, false, false}, Run{2, true, false},
                        Run{2, false, true}}) {
    omp_set_num_threads(run.threads);
    if (Team::current().size() != run.threads) {
      std::fprintf(stderr, "heap_bits: OpenMP gives %d threads, not %d\n", Team::current().size(), run.threads);
      return 2;
    }
    Model m = heap.model;
    m.streaming = run.streamed ? Model::Streaming::always : Model::Streaming::never;
    State s = heap.state();
    initialize(m, s);
    for (int k = 1; k <= 2000; ++k) {
      // the second range from grain 297 in two steps of three, else from grain 3,249: odd grains
      if (run.lopsided) s.split.start_fraction = {0.0, k % 3 ? 297.0 / 3600 : 3249.0 / 3600, 1.0};
      step(m, s);
    }
    const std::uint64_t hash = state_hash(s);
    hashes.insert(hash);
    std::printf("threads %d, split %s, %s: %016" PRIx64 "\n", run.threads, run.lopsided ? "lopsided" : "balanced",
                run.streamed ? "streamed" : "in the cache", hash);
  }
  return hashes.size() == 1 ? 0 : 1;
}
