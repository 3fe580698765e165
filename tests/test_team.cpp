// The threads that share the engine's passes (sim/team.hpp): a job runs once on each thread and
// is done when run returns, a barrier lets no thread past before all have come, a wait for a
// thread's mark sees what it wrote before, and the team follows OpenMP's thread count; and the
// benchmark's placement of threads on processors.
#include <catch2/catch.hpp>
#include <omp.h>
#include <sched.h>

#include <atomic>
#include <chrono>
#include <thread>
#include <vector>

#include "sim/team.hpp"
#include "tools/bench_util.hpp"

using namespace flume;

TEST_CASE("a team's job runs once on each thread and is done when run returns", "[team]") {
  for (int threads : {1, 2, 3}) {
    Team team(threads);
    REQUIRE(team.size() == threads);
    std::vector<int> runs(threads, 0);
    std::vector<std::thread::id> ids(threads);
    int late = 0;  // workers whose job had not ended when run returned
    for (int round = 0; round < 3; ++round) {
      std::vector<std::atomic<bool>> done(threads);
      team.run([&](int thread) {
        ++runs[thread];
        ids[thread] = std::this_thread::get_id();
        if (thread != 0) std::this_thread::sleep_for(std::chrono::milliseconds(2));  // the caller finishes first
        done[thread] = true;
      });
      for (int t = 0; t < threads; ++t) late += !done[t];
      // Longer than the workers spin (about 80 us): the next job must wake them from sleep.
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    INFO(threads << " threads");
    CHECK(late == 0);
    for (int t = 0; t < threads; ++t) CHECK(runs[t] == 3);
    CHECK(ids[0] == std::this_thread::get_id());
    for (int t = 1; t < threads; ++t) CHECK(ids[t] != ids[0]);
  }
}

TEST_CASE("a team's barrier lets no thread past before every thread has come", "[team]") {
  for (int threads : {2, 3, 4}) {  // 3 and 4 are more than this machine's cores: the threads then sleep, not spin
    Team team(threads);
    constexpr int kRounds = 5000;
    std::vector<std::atomic<int>> arrived(threads);
    std::atomic<int> early{0};  // a thread past the barrier saw another that had not arrived
    team.run([&](int thread) {
      for (int round = 1; round <= kRounds; ++round) {
        arrived[thread].store(round, std::memory_order_relaxed);
        team.barrier();
        for (int t = 0; t < threads; ++t) early += arrived[t].load(std::memory_order_relaxed) < round;
        team.barrier();  // no thread arrives at the next round before all have looked
      }
    });
    INFO(threads << " threads, " << kRounds << " rounds");
    CHECK(early == 0);
    for (int t = 0; t < threads; ++t) CHECK(arrived[t] == kRounds);
  }
}

// A thread waits for another's mark (as the pass's last range waits for the shares the first
// passes on): it must see what the other wrote before marking, and a mark of an earlier job must
// not count.
TEST_CASE("a thread that waits for another's mark sees what it wrote before", "[team]") {
  for (int threads : {2, 3}) {  // 3: more threads than this machine's cores, which then sleep
    Team team(threads);
    std::vector<int> written(threads, 0);  // plain ints: only the mark orders them
    std::atomic<int> stale{0};             // a waiter that saw a value of an earlier job
    for (int job = 1; job <= 2000; ++job) {
      team.run([&](int thread) {
        // The later threads wait for every earlier one, which marks late in odd jobs.
        if (thread == 0 && job % 2) std::this_thread::sleep_for(std::chrono::microseconds(50));
        written[thread] = job;
        team.mark(thread);
        for (int earlier = 0; earlier < thread; ++earlier) {
          team.wait_for(earlier);
          stale += written[earlier] != job;
        }
      });
    }
    INFO(threads << " threads");
    CHECK(stale == 0);
  }
}

TEST_CASE("the team of the calling thread has as many threads as OpenMP is set to", "[team]") {
  const int before = omp_get_max_threads();
  for (int threads : {1, 3, 2}) {
    omp_set_num_threads(threads);
    CHECK(Team::current().size() == threads);
  }
  // Within an OpenMP parallel region, as a nested region: one thread each.
  std::atomic<int> nested_larger{0};
#pragma omp parallel num_threads(2)
  nested_larger += Team::current().size() != 1;
  CHECK(nested_larger == 0);
  omp_set_num_threads(before);
}

TEST_CASE("within a team's job, a team has one thread", "[team]") {
  Team team(2);
  std::vector<int> inner(2, 0), inner_runs(2, 0);
  team.run([&](int thread) {
    Team& nested = Team::current();
    inner[thread] = nested.size();
    nested.run([&](int) { ++inner_runs[thread]; });
  });
  for (int t = 0; t < 2; ++t) CHECK(inner[t] == 1);
  for (int t = 0; t < 2; ++t) CHECK(inner_runs[t] == 1);
}

// Run also with OMP_PROC_BIND=true and OMP_PLACES=threads (tests/CMakeLists.txt), where OpenMP
// binds its thread t to CPU t: a worker started by the caller would take the caller's CPU instead.
TEST_CASE("each worker runs where OpenMP puts the thread of its number", "[team]") {
  constexpr int kThreads = 2;
  std::vector<cpu_set_t> openmp(kThreads), team(kThreads);
  int got = 0;
#pragma omp parallel num_threads(kThreads)
  {
    sched_getaffinity(0, sizeof(cpu_set_t), &openmp[omp_get_thread_num()]);
#pragma omp single
    got = omp_get_num_threads();
  }
  REQUIRE(got == kThreads);
  Team(kThreads).run([&](int thread) { sched_getaffinity(0, sizeof(cpu_set_t), &team[thread]); });
  for (int t = 0; t < kThreads; ++t) {
    INFO("thread " << t << ": OpenMP's on " << CPU_COUNT(&openmp[t]) << " CPUs, the team's on " << CPU_COUNT(&team[t]));
    CHECK(CPU_EQUAL(&openmp[t], &team[t]));
  }
}

// The benchmark's placement (tools/bench_util.hpp): what a thread keeps, threads it starts later
// keep too, so that on one thread the engine and LIGGGHTS' rank get the same processor.
TEST_CASE("a thread kept to its first processors passes them on to the threads it starts", "[team][bench]") {
  std::thread([] {
    cpu_set_t before;
    REQUIRE(sched_getaffinity(0, sizeof before, &before) == 0);
    const int allowed = CPU_COUNT(&before);
    int lowest = 0;
    while (!CPU_ISSET(lowest, &before)) ++lowest;
    CHECK(keep_first_cpus(allowed + 1) == allowed);  // no fewer than asked for: nothing changes
    cpu_set_t now;
    sched_getaffinity(0, sizeof now, &now);
    CHECK(CPU_EQUAL(&now, &before));
    REQUIRE(keep_first_cpus(1) == 1);
    cpu_set_t child;
    std::thread([&] { sched_getaffinity(0, sizeof child, &child); }).join();
    CHECK(CPU_COUNT(&child) == 1);
    CHECK(CPU_ISSET(lowest, &child));
  }).join();
}
