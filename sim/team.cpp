#include "sim/team.hpp"

#include <emmintrin.h>  // _mm_pause
#include <omp.h>

#include <memory>

namespace flume {
namespace {

// Waits until flag no longer holds old: spinning for `rounds` pauses (20 ns each here), then
// asleep on the flag (a futex), which whoever moves it wakes.
template <class T>
void wait_while(const std::atomic<T>& flag, T old, int rounds) {
  for (int k = 0; k < rounds; ++k) {
    if (flag.load(std::memory_order_acquire) != old) return;
    _mm_pause();
  }
  while (flag.load(std::memory_order_acquire) == old) flag.wait(old, std::memory_order_acquire);
}

// About 80 us of spinning: passes follow each other within microseconds, a run's other work
// (instruments, output) takes longer.
constexpr int kSpinRounds = 4096;

// Whether this thread is running a team's job: a team asked for within one has one thread.
thread_local bool in_job = false;

struct InJob {  // marks the caller's thread for the job's length (a job may run a team of one)
  const bool outer = in_job;
  InJob() { in_job = true; }
  ~InJob() { in_job = outer; }
};

}  // namespace

Team& Team::current() {
  if (in_job || omp_in_parallel()) {
    thread_local Team alone(1);
    return alone;
  }
  const int wanted = omp_get_max_threads();
  thread_local std::unique_ptr<Team> team;
  if (!team || team->size() != wanted) {
    team.reset();  // its workers are joined before others start
    team = std::make_unique<Team>(wanted);
  }
  return *team;
}

Team::Team(int threads)
    : threads_(threads < 1 ? 1 : threads),
      // More threads than processors (as the CPU mask allows): a spinning thread would hold a core
      // that the one it waits for needs.
      spin_rounds_(threads_ > omp_get_num_procs() ? 0 : kSpinRounds),
      marks_(std::size_t(threads_)) {
  if (threads_ == 1) return;
  workers_.resize(threads_ - 1);
  auto start = [this](int thread) { workers_[thread - 1] = std::thread([this, thread] { work(thread); }); };
  // Started by OpenMP's threads, each worker by the thread of its number, whose CPU mask it takes.
#pragma omp parallel num_threads(threads_)
  {
    const int thread = omp_get_thread_num();
    if (thread > 0 && thread < threads_) start(thread);
  }
  for (int thread = 1; thread < threads_; ++thread)  // OpenMP gave fewer threads: the rest from here
    if (!workers_[thread - 1].joinable()) start(thread);
}

Team::~Team() {
  quit_ = true;
  jobs_.fetch_add(1, std::memory_order_release);
  jobs_.notify_all();
  for (std::thread& w : workers_) w.join();
}

void Team::dispatch(void (*job)(void*, int) noexcept, void* context) {
  const InJob inside;
  if (threads_ == 1) return job(context, 0);
  job_ = job, context_ = context;
  running_.store(threads_ - 1, std::memory_order_relaxed);
  jobs_.fetch_add(1, std::memory_order_release);  // publishes the job
  jobs_.notify_all();                             // no system call while none sleeps
  job(context, 0);
  for (int left; (left = running_.load(std::memory_order_acquire)) != 0;) wait_while(running_, left, spin_rounds_);
}

void Team::work(int thread) {
  in_job = true;  // a worker runs nothing but jobs
  for (std::uint32_t seen = 0;;) {
    wait_while(jobs_, seen, spin_rounds_);
    seen = jobs_.load(std::memory_order_acquire);
    if (quit_) return;
    job_(context_, thread);
    if (running_.fetch_sub(1, std::memory_order_acq_rel) == 1) running_.notify_one();
  }
}

void Team::barrier() {
  if (threads_ == 1) return;
  // Read before arriving: the last to arrive moves it on only after every thread has arrived.
  const std::uint32_t round = barriers_.load(std::memory_order_acquire);
  if (arrived_.fetch_add(1, std::memory_order_acq_rel) == threads_ - 1) {
    arrived_.store(0, std::memory_order_relaxed);
    barriers_.fetch_add(1, std::memory_order_release);
    barriers_.notify_all();
  } else {
    wait_while(barriers_, round, spin_rounds_);
  }
}

// A job's number is jobs_ as the job started it; it stays so until the job has ended.
void Team::mark(int thread) {
  if (threads_ == 1) return;
  std::atomic<std::uint32_t>& job = marks_[std::size_t(thread)].job;
  job.store(jobs_.load(std::memory_order_relaxed), std::memory_order_release);
  job.notify_all();
}

void Team::wait_for(int thread) {
  if (threads_ == 1) return;
  const std::uint32_t now = jobs_.load(std::memory_order_relaxed);
  const std::atomic<std::uint32_t>& job = marks_[std::size_t(thread)].job;
  for (std::uint32_t seen; (seen = job.load(std::memory_order_acquire)) != now;) wait_while(job, seen, spin_rounds_);
}

}  // namespace flume
