// Tests of the earlier method (earlier.hpp, paper §2): the Bezier hand surface against closed
// forms, the flat-hand rest pose and translation, the alpha = 1 extrusion, unmapped vertices,
// validation and thread determinism.
#include "handsculpt/earlier.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <glm/geometric.hpp>
#include <limits>
#include <random>
#include <stdexcept>
#include <vector>

#include "handsculpt/parallel.hpp"

namespace handsculpt {
namespace {

// float32 positions of coordinates up to ~300: a few ulps.
constexpr double kFloatTolerance = 2e-3;

struct ThreadCountGuard {
  ~ThreadCountGuard() { SetNumThreads(0); }
};

// A flat, evenly spaced parallelogram grid in a tilted plane (the hand held flat).
const glm::dvec3 kA(22.0, 3.0, 5.0), kB(4.0, 27.0, -6.0), kO(10.0, -40.0, 25.0);
Grid7 FlatGrid() {
  Grid7 g;
  for (int i = 0; i < kGridSize; ++i)
    for (int j = 0; j < kGridSize; ++j) g[i * kGridSize + j] = kO + double(i) * kA + double(j) * kB;
  return g;
}

glm::dvec3 PlaneNormal() { return glm::normalize(glm::cross(kA, kB)); }

// Points over the parallelogram scaled by [lo, hi] in both directions, at heights in [-40, 60].
std::vector<float> Cloud(std::size_t n, double lo, double hi, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> s(lo, hi), h(-40.0, 60.0);
  std::vector<float> v(3 * n);
  for (std::size_t k = 0; k < n; ++k) {
    const glm::dvec3 p = kO + 6.0 * s(rng) * kA + 6.0 * s(rng) * kB + h(rng) * PlaneNormal();
    for (int a = 0; a < 3; ++a) v[3 * k + a] = float(p[a]);
  }
  return v;
}

TEST(Bezier, BernsteinPartitionOfUnityAndDerivatives) {
  for (double t : {0.0, 0.2, 0.5, 0.77, 1.0}) {
    double b[kGridSize], d[kGridSize];
    Bernstein6(t, 0, b);
    Bernstein6(t, 1, d);
    double sum = 0.0, dsum = 0.0;
    for (int i = 0; i < kGridSize; ++i) sum += b[i], dsum += d[i];
    EXPECT_NEAR(sum, 1.0, 1e-14);
    EXPECT_NEAR(dsum, 0.0, 1e-12);
    EXPECT_NEAR(b[2], 15.0 * t * t * std::pow(1 - t, 4), 1e-14);
    EXPECT_NEAR(d[0], -6.0 * std::pow(1 - t, 5), 1e-12);
  }
}

TEST(Bezier, ClosedForm) {
  // J(i, j) = (i, j, i^2): H(u, v) = (6u, 6v, 6u + 30u^2).
  Grid7 g;
  for (int i = 0; i < kGridSize; ++i)
    for (int j = 0; j < kGridSize; ++j) g[i * kGridSize + j] = glm::dvec3(i, j, i * i);
  const BezierHandSurface s(g);
  for (double u : {0.0, 0.3, 0.8, 1.0}) {
    for (double v : {0.0, 0.45, 1.0}) {
      const glm::dvec3 h = s.Evaluate(u, v);
      EXPECT_NEAR(h.x, 6 * u, 1e-12);
      EXPECT_NEAR(h.y, 6 * v, 1e-12);
      EXPECT_NEAR(h.z, 6 * u + 30 * u * u, 1e-12);
      EXPECT_NEAR(s.Evaluate(u, v, 1, 0).z, 6 + 60 * u, 1e-11);
      const glm::dvec3 n = glm::normalize(glm::dvec3(-6 * (6 + 60 * u), 0, 36));
      EXPECT_NEAR(glm::length(s.Normal(u, v) - n), 0.0, 1e-12);
    }
  }
  EXPECT_NEAR(glm::length(s.Evaluate(1, 1) - g[48]), 0.0, 1e-12);
  EXPECT_NEAR(glm::length(s.Evaluate(1, 0) - g[42]), 0.0, 1e-12);
  EXPECT_THROW(s.Evaluate(1.5, 0), std::invalid_argument);
}

TEST(Bezier, FlatGridGivesPlane) {
  const BezierHandSurface s(FlatGrid());
  for (double u : {0.1, 0.5, 0.9}) {
    for (double v : {0.2, 0.6}) {
      EXPECT_NEAR(glm::dot(s.Evaluate(u, v) - kO, PlaneNormal()), 0.0, 1e-10);
      EXPECT_NEAR(glm::length(s.Normal(u, v) - PlaneNormal()), 0.0, 1e-12);
      // Linear precision on an evenly spaced grid.
      EXPECT_NEAR(glm::length(s.Evaluate(u, v) - (kO + 6 * u * kA + 6 * v * kB)), 0.0, 1e-10);
    }
  }
}

TEST(Earlier, BasePlaneOrientedLikePalm) {
  const EarlierBinding b = BindEarlier(nullptr, 0, FlatGrid());
  EXPECT_NEAR(glm::length(b.base_normal - PlaneNormal()), 0.0, 1e-12);
  EXPECT_NEAR(glm::length(b.axis_u - 6.0 * kA), 0.0, 1e-9);
  EXPECT_NEAR(glm::length(b.axis_v - 6.0 * kB), 0.0, 1e-9);
  EXPECT_NEAR(glm::length(b.rect_origin - kO), 0.0, 1e-9);
}

TEST(Earlier, RestPoseReturnsEveryVertex) {
  const Grid7 g = FlatGrid();
  const std::vector<float> v = Cloud(3000, -0.3, 1.3, 1);
  const EarlierBinding b = BindEarlier(v.data(), 3000, g);
  EXPECT_GT(b.mapped_count(), 0u);
  EXPECT_LT(b.mapped_count(), 3000u);
  for (double alpha : {0.0, 0.5, 1.0}) {
    std::vector<float> out(v.size());
    DeformEarlier(b, v.data(), 3000, g, alpha, out.data());
    for (std::size_t k = 0; k < v.size(); ++k) EXPECT_NEAR(out[k], v[k], kFloatTolerance);
  }
}

TEST(Earlier, TranslationAlongNormalMovesByT) {
  Grid7 g = FlatGrid(), moved;
  const std::vector<float> v = Cloud(1000, -0.3, 1.3, 2);
  const EarlierBinding b = BindEarlier(v.data(), 1000, g);
  const double t = 37.5;
  for (std::size_t k = 0; k < g.size(); ++k) moved[k] = g[k] + t * b.base_normal;
  for (double alpha : {0.0, 1.0}) {
    std::vector<float> out(v.size());
    DeformEarlier(b, v.data(), 1000, moved, alpha, out.data());
    for (std::size_t i = 0; i < 1000; ++i) {
      for (int a = 0; a < 3; ++a) {
        const double expected = v[3 * i + a] + (b.mapped[i] ? t * b.base_normal[a] : 0.0);
        if (b.mapped[i]) {
          EXPECT_NEAR(out[3 * i + a], expected, kFloatTolerance);
        } else {
          EXPECT_EQ(out[3 * i + a], v[3 * i + a]);
        }
      }
    }
  }
}

TEST(Earlier, AlphaOneExtrudesAlongN0AlphaZeroAlongNormal) {
  const Grid7 g = FlatGrid();
  const std::vector<float> v = Cloud(500, 0.02, 0.98, 3);
  const EarlierBinding b = BindEarlier(v.data(), 500, g);
  Grid7 now = g;
  for (int i = 0; i < kGridSize; ++i)
    for (int j = 0; j < kGridSize; ++j)
      now[i * kGridSize + j] += 40.0 * (j / 6.0) * (j / 6.0) * b.base_normal;
  const BezierHandSurface h(now);
  std::vector<float> one(v.size()), zero(v.size());
  DeformEarlier(b, v.data(), 500, now, 1.0, one.data());
  DeformEarlier(b, v.data(), 500, now, 0.0, zero.data());
  double largest_difference = 0.0;
  for (std::size_t i = 0; i < 500; ++i) {
    ASSERT_TRUE(b.mapped[i]);
    const double u = b.uv[2 * i], w = b.uv[2 * i + 1], d = b.distance[i];
    const glm::dvec3 p = h.Evaluate(u, w);
    const glm::dvec3 q1(one[3 * i], one[3 * i + 1], one[3 * i + 2]);
    const glm::dvec3 q0(zero[3 * i], zero[3 * i + 1], zero[3 * i + 2]);
    EXPECT_NEAR(glm::length(q1 - (p + d * b.base_normal)), 0.0, kFloatTolerance);
    EXPECT_NEAR(glm::length(q0 - (p + d * h.Normal(u, w))), 0.0, kFloatTolerance);
    largest_difference = std::max(largest_difference, glm::length(q1 - q0));
  }
  EXPECT_GT(largest_difference, 1.0);
}

TEST(Earlier, Validation) {
  const Grid7 g = FlatGrid();
  std::vector<float> v = Cloud(10, 0.1, 0.9, 4);
  const EarlierBinding b = BindEarlier(v.data(), 10, g);
  std::vector<float> out(v.size());
  auto message = [](auto&& f) {
    try {
      f();
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("no exception");
  };
  EXPECT_EQ(message([&] { DeformEarlier(b, v.data(), 10, g, 1.5, out.data()); }).rfind("alpha", 0),
            0u);
  EXPECT_EQ(
      message([&] { DeformEarlier(b, v.data(), 9, g, 0.5, out.data()); }).rfind("vertices", 0), 0u);
  EXPECT_EQ(message([&] { DeformEarlier(b, v.data(), 10, g, 0.5, v.data()); }).rfind("out", 0), 0u);
  Grid7 bad = g;
  bad[5].y = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(
      message([&] { DeformEarlier(b, v.data(), 10, bad, 0.5, out.data()); }).rfind("grid7", 0), 0u);
  EXPECT_EQ(message([&] { BindEarlier(v.data(), 10, bad); }).rfind("grid7", 0), 0u);
  Grid7 line;
  for (int k = 0; k < 49; ++k) line[k] = glm::dvec3(k, 2.0 * k, 0.0);
  EXPECT_EQ(message([&] { BindEarlier(v.data(), 10, line); }).rfind("grid7", 0), 0u);
  v[7] = std::numeric_limits<float>::infinity();
  EXPECT_EQ(message([&] { BindEarlier(v.data(), 10, g); }).rfind("vertices", 0), 0u);
  EarlierBinding broken = b;
  broken.base_normal *= 2.0;
  EXPECT_EQ(message([&] { broken.Validate(); }).rfind("base_normal", 0), 0u);
}

TEST(Earlier, ThreadCountDoesNotChangeResults) {
  ThreadCountGuard guard;
  const Grid7 g = FlatGrid();
  const std::size_t n = 30000;
  const std::vector<float> v = Cloud(n, -0.2, 1.2, 5);
  Grid7 now = g;
  for (int k = 0; k < 49; ++k) now[k] += glm::dvec3(0.0, 0.0, 0.3 * k);
  std::vector<std::vector<float>> results;
  for (int threads : {1, 3, 8}) {
    SetNumThreads(threads);
    const EarlierBinding b = BindEarlier(v.data(), n, g);
    std::vector<float> out(3 * n);
    DeformEarlier(b, v.data(), n, now, 0.3, out.data());
    out.insert(out.end(), b.uv.begin(), b.uv.end());
    results.push_back(out);
  }
  EXPECT_EQ(results[0], results[1]);
  EXPECT_EQ(results[0], results[2]);
}

}  // namespace
}  // namespace handsculpt
