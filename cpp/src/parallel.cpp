#include "handsculpt/parallel.hpp"

#include <algorithm>
#include <atomic>
#include <condition_variable>
#include <cstdlib>
#include <exception>
#include <mutex>
#include <thread>
#include <vector>

namespace handsculpt {
namespace {

int DefaultThreads() {
  if (const char* env = std::getenv("HANDSCULPT_NUM_THREADS")) {
    const int n = std::atoi(env);
    if (n > 0) return n;
  }
  return std::max(1u, std::thread::hardware_concurrency());
}

// True on a thread while it runs a task of the pool: a ParallelFor from inside a task runs inline.
thread_local bool tls_in_task = false;

class Pool {
 public:
  ~Pool() { Resize(0); }

  int threads() const { return target_; }

  void SetThreads(int n) {
    std::lock_guard<std::mutex> job_lock(job_mutex_);
    target_ = n > 0 ? n : DefaultThreads();
  }

  void Run(std::size_t count, const std::function<void(std::size_t)>& fn) {
    if (tls_in_task) {  // nested: this thread may hold job_mutex_ already
      for (std::size_t t = 0; t < count; ++t) fn(t);
      return;
    }
    std::unique_lock<std::mutex> job_lock(job_mutex_, std::try_to_lock);
    const int helpers = std::min<std::size_t>(target_ - 1, count > 0 ? count - 1 : 0);
    if (!job_lock.owns_lock() || helpers <= 0) {
      tls_in_task = true;
      try {
        for (std::size_t t = 0; t < count; ++t) fn(t);
      } catch (...) {
        tls_in_task = false;
        throw;
      }
      tls_in_task = false;
      return;
    }
    if (int(workers_.size()) != target_ - 1) Resize(target_ - 1);
    {
      std::lock_guard<std::mutex> lock(mutex_);
      fn_ = &fn;
      count_ = count;
      next_.store(0);
      pending_ = int(workers_.size());
      error_ = nullptr;
      ++generation_;
    }
    wake_.notify_all();
    Work();
    std::unique_lock<std::mutex> lock(mutex_);
    done_.wait(lock, [&] { return pending_ == 0; });
    fn_ = nullptr;
    if (error_) std::rethrow_exception(error_);
  }

 private:
  void Work() {
    tls_in_task = true;
    struct Reset {
      ~Reset() { tls_in_task = false; }
    } reset;
    for (;;) {
      const std::size_t t = next_.fetch_add(1);
      if (t >= count_) return;
      try {
        (*fn_)(t);
      } catch (...) {
        std::lock_guard<std::mutex> lock(mutex_);
        if (!error_) error_ = std::current_exception();
        next_.store(count_);
      }
    }
  }

  void Loop(unsigned long long seen) {
    for (;;) {
      {
        std::unique_lock<std::mutex> lock(mutex_);
        wake_.wait(lock, [&] { return stop_ || generation_ != seen; });
        if (stop_) return;
        seen = generation_;
      }
      Work();
      std::lock_guard<std::mutex> lock(mutex_);
      if (--pending_ == 0) done_.notify_one();
    }
  }

  // Called with job_mutex_ held (or from the destructor).
  void Resize(int n) {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      stop_ = true;
    }
    wake_.notify_all();
    for (std::thread& w : workers_) w.join();
    workers_.clear();
    stop_ = false;
    for (int i = 0; i < n; ++i) workers_.emplace_back(&Pool::Loop, this, generation_);
  }

  std::mutex job_mutex_;  // one job at a time
  std::mutex mutex_;      // guards the fields below
  std::condition_variable wake_, done_;
  std::vector<std::thread> workers_;
  const std::function<void(std::size_t)>* fn_ = nullptr;
  std::size_t count_ = 0;
  std::atomic<std::size_t> next_{0};
  int pending_ = 0;
  unsigned long long generation_ = 0;
  bool stop_ = false;
  std::exception_ptr error_;
  int target_ = DefaultThreads();
};

Pool& GlobalPool() {
  static Pool pool;
  return pool;
}

}  // namespace

int NumThreads() { return GlobalPool().threads(); }
void SetNumThreads(int n) { GlobalPool().SetThreads(n); }
void ParallelFor(std::size_t count, const std::function<void(std::size_t)>& fn) {
  GlobalPool().Run(count, fn);
}

}  // namespace handsculpt
