#pragma once
// The threads that share the engine's passes: the pass over the grains, the near-pair index and
// the neighbour search each run as one job on a team.
//
// Why not an OpenMP parallel region per pass: on the project's VM a region costs about 3.1 us to
// start and end, and a barrier in it 1.4 us, against 0.6 us and 0.5 us for threads that wait on a
// flag; at 10,000 grains a pass on 2 threads takes about 110 us (BENCHMARKS.md, session 22). A
// team's threads are started once, and wait between jobs: spinning for a while (the next pass
// comes within microseconds), then asleep, so an idle team takes no core from the rest of the
// program.
//
// How many threads: as OpenMP's settings say (OMP_NUM_THREADS, omp_set_num_threads, so `-t`),
// as for the rest of the program; one within an OpenMP parallel region (OpenMP's default nests
// none) or within a team's job. Each calling thread has its own team, so runs made side by side
// on several threads do not share one. Each worker is started by the OpenMP thread of its number,
// so it runs where OMP_PROC_BIND and OMP_PLACES would have put that thread.
#include <atomic>
#include <cstdint>
#include <thread>
#include <type_traits>
#include <vector>

namespace flume {

class Team {
 public:
  // The calling thread's team, of the size OpenMP's settings now give (see above): made at the
  // first call, and made again when that size has changed.
  static Team& current();

  explicit Team(int threads);
  ~Team();
  Team(const Team&) = delete;
  Team& operator=(const Team&) = delete;

  int size() const { return threads_; }

  // Runs job(thread) on each thread of the team, 0 (the caller) to size() - 1, and returns when
  // every one has returned. What each thread wrote is then visible to the caller. A job that
  // throws ends the program, on any thread, as it would leaving an OpenMP region: the others may
  // wait at a barrier for it, or read what its frame held.
  template <class Job>
  void run(Job&& job) {
    using J = std::remove_reference_t<Job>;
    dispatch([](void* j, int thread) noexcept { (*static_cast<J*>(j))(thread); }, &job);
  }

  // Within run: each thread waits here until every thread has come; what each wrote before is
  // then visible to all.
  void barrier();

  // Within run: `thread` says it has come to a point of the job that another thread may wait
  // for (wait_for, which then sees what it wrote before). Each thread marks once a job, and a
  // mark counts for its job only. No deadlock as long as a thread waits only for threads that
  // do not, in turn, wait for it before marking.
  void mark(int thread);
  void wait_for(int thread);

 private:
  void dispatch(void (*job)(void*, int) noexcept, void* context);
  void work(int thread);

  const int threads_;
  const int spin_rounds_;  // how long a thread spins before it sleeps (none with more threads than processors)
  void (*job_)(void*, int) noexcept = nullptr;
  void* context_ = nullptr;
  bool quit_ = false;
  // Each on its own cache line: the threads spin on them.
  alignas(64) std::atomic<std::uint32_t> jobs_{0};  // started so far; a change starts the workers
  alignas(64) std::atomic<int> running_{0};         // workers not yet done with the job
  alignas(64) std::atomic<int> arrived_{0};         // threads at the barrier
  alignas(64) std::atomic<std::uint32_t> barriers_{0};  // passed so far
  struct alignas(64) Mark {
    std::atomic<std::uint32_t> job{0};  // the last job in which the thread marked
  };
  std::vector<Mark> marks_;  // per thread
  std::vector<std::thread> workers_;
};

}  // namespace flume
