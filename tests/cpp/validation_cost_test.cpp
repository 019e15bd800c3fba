// The checks on the per-frame paths (fit, deform, blend) cost nothing but the comparisons on
// valid input: their error messages are built only when a check fails. Issue 20: building the
// message of every grid point on every fit made the fit 3x slower. This binary counts the heap
// allocations made inside a scope (operator new is replaced below), which is exact and free of
// timing; the messages themselves are checked word for word.
#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <new>
#include <stdexcept>
#include <string>
#include <vector>

#include "handsculpt/binding.hpp"
#include "handsculpt/blend.hpp"
#include "handsculpt/grid.hpp"
#include "handsculpt/parallel.hpp"
#include "handsculpt/surface.hpp"

namespace {

std::atomic<bool> g_counting{false};
std::atomic<long> g_allocations{0};

}  // namespace

void* operator new(std::size_t size) {
  if (g_counting.load(std::memory_order_relaxed)) {
    g_allocations.fetch_add(1, std::memory_order_relaxed);
  }
  if (void* p = std::malloc(size ? size : 1)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }

namespace handsculpt {
namespace {

// Heap allocations (on any thread) made while f runs.
template <typename F>
long AllocationsOf(F&& f) {
  g_allocations = 0;
  g_counting = true;
  f();
  g_counting = false;
  return g_allocations.load();
}

// A cupped 5x5 hand of about 80 x 100 units opening towards +z.
Grid5 Hand() {
  Grid5 g{};
  for (int i = 0; i < kHandSize; ++i) {
    for (int j = 0; j < kHandSize; ++j) {
      const double x = 20.0 * (i - 2), y = 25.0 * j;
      g[i * kHandSize + j] = {x, y, 0.006 * x * x + 0.004 * (y - 50) * (y - 50)};
    }
  }
  return g;
}

// n vertices on a 60 x 80 patch, 30 to 31 units above the hand, flattened as xyz floats.
std::vector<float> Cloud(std::size_t n) {
  std::vector<float> v(3 * n);
  for (std::size_t k = 0; k < n; ++k) {
    v[3 * k] = float(-30.0 + 60.0 * double(k % 97) / 96.0);
    v[3 * k + 1] = float(10.0 + 80.0 * double((k / 97) % 89) / 88.0);
    v[3 * k + 2] = float(30.0 + 0.001 * double(k % 1000));
  }
  return v;
}

std::string MessageOf(void (*f)()) {
  try {
    f();
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "(nothing thrown)";
}

// Given a valid grid, when it is fitted, checked or extended, then nothing is allocated.
TEST(ValidationCost, FitAndGridChecksAllocateNothing) {
  const Grid7 grid = ExtendGrid(Hand(), 15.0);
  HandSurface surface(grid, ChordParameters(grid, Direction::kU),
                      ChordParameters(grid, Direction::kV));
  Grid7 moved = grid;
  for (glm::dvec3& p : moved) p.z += 0.01 * p.y;
  EXPECT_EQ(AllocationsOf([&] { surface.Refit(moved); }), 0);
  EXPECT_EQ(AllocationsOf([&] { ValidateFinite(moved, "grid7"); }), 0);
  const Grid5 hand = Hand();
  EXPECT_EQ(AllocationsOf([&] { ValidateFinite(hand, "grid5"); }), 0);
  EXPECT_EQ(AllocationsOf([&] { (void)ExtendGrid(hand, 15.0); }), 0);
  EXPECT_EQ(AllocationsOf([&] { (void)ChordParameters(moved, Direction::kU); }), 0);
}

// Given valid vertices, when they are deformed, blended and combined, then the allocations
// (the task of the thread pool) do not grow with their number: no check builds a message per
// vertex or per block.
TEST(ValidationCost, DeformAndBlendAllocationsDoNotGrowWithVertices) {
  const Grid7 grid = ExtendGrid(Hand(), 15.0);
  HandSurface surface(grid, UniformParameters(), UniformParameters());
  const Projection proj = Projection::Central(surface.PalmCenter() + 150.0 * surface.PalmNormal());
  Grid7 moved = grid;
  for (glm::dvec3& p : moved) p.z += 0.01 * p.y;
  auto per_call = [&](std::size_t n) {
    const std::vector<float> rest = Cloud(n);
    const Binding b = Bind(rest.data(), n, surface, proj);
    EXPECT_GT(b.mapped_count(), n / 2);  // the kernels' paths run, not only the unmapped one
    HandSurface now = surface;
    now.Refit(moved);
    std::vector<float> out(3 * n), other(3 * n), ga(n), gb(n);
    Deform(b, rest.data(), n, now, proj, out.data());  // warm: the pool's threads start
    std::vector<long> counts;
    counts.push_back(AllocationsOf([&] { Deform(b, rest.data(), n, now, proj, out.data()); }));
    counts.push_back(AllocationsOf(
        [&] { Deform(b, rest.data(), n, now, proj, other.data(), DeformOutput::kOffsets); }));
    counts.push_back(AllocationsOf([&] { BlendWeights(b, b, BlendRule::kDistance, ga.data(),
                                                      gb.data()); }));
    const float* offsets[2] = {out.data(), other.data()};
    const float* weights[2] = {ga.data(), gb.data()};
    counts.push_back(AllocationsOf([&] {
      EXPECT_EQ(CombineOffsets(n, 2, offsets, weights, rest.data(), out.data()), n);
    }));
    return counts;
  };
  const std::vector<long> few = per_call(500), many = per_call(100000);
  EXPECT_EQ(few, many);
  for (long count : many) EXPECT_LE(count, 2);
}

// The messages of the grid checks, word for word: the first bad point in row-major order, its
// [row, column] in the grid's own size, and what is wrong with it.
TEST(ValidationCost, GridMessagesNameThePointAndTheProblem) {
  EXPECT_EQ(MessageOf([] {
              Grid5 g = Hand();
              g[2 * kHandSize + 3].y = std::numeric_limits<double>::quiet_NaN();
              ValidateFinite(g, "grid5");
            }),
            "grid5: point [2, 3] is not finite");
  EXPECT_EQ(MessageOf([] {
              Grid7 g = ExtendGrid(Hand(), 15.0);
              g[6 * kGridSize + 1].z = -std::numeric_limits<double>::infinity();
              ValidateFinite(g, "grid7");
            }),
            "grid7: point [6, 1] is not finite");
  EXPECT_EQ(MessageOf([] {
              Grid7 g = ExtendGrid(Hand(), 15.0);
              g[3 * kGridSize + 5].x = -2.5e31;
              g[4 * kGridSize + 0].x = std::numeric_limits<double>::quiet_NaN();
              HandSurface s(g, UniformParameters(), UniformParameters());
            }),
            "grid7: point [3, 5] has a coordinate of magnitude 2.5e+31, beyond the 1e+30 "
            "accepted (the kernels work in float32)");
  EXPECT_EQ(MessageOf([] {
              Grid5 g = Hand();
              g[4].x = 1e30;  // the limit itself is accepted
              g[1 * kHandSize + 0].z = std::numeric_limits<double>::quiet_NaN();
              (void)ExtendGrid(g, 15.0);
            }),
            "grid5: point [1, 0] is not finite");
}

}  // namespace
}  // namespace handsculpt
