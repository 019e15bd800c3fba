// A small persistent thread pool for the per-vertex kernels.
//
// Work is cut into tasks whose boundaries depend only on the problem size, never on the number of
// threads, so every kernel gives bit-identical results for any thread count.
#pragma once

#include <cstddef>
#include <functional>

namespace handsculpt {

// Threads the kernels use (the calling thread included). Defaults to the hardware concurrency,
// or to the environment variable HANDSCULPT_NUM_THREADS when it is set.
int NumThreads();
// Sets the thread count; n <= 0 restores the default.
void SetNumThreads(int n);

// Runs fn(task) for every task in [0, count) on the pool and returns when all are done. The first
// exception thrown by a task is rethrown here. Safe to call from several threads at once (a call
// that finds the pool busy runs its tasks on the calling thread).
void ParallelFor(std::size_t count, const std::function<void(std::size_t)>& fn);

}  // namespace handsculpt
