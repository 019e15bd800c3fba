// The exact hit's pieces: the damped solve of S(u, v) = ray(t) and the tracer's first hit.
#include <gtest/gtest.h>

#include <cmath>
#include <glm/geometric.hpp>
#include <random>

#include "handsculpt/exact_hit.hpp"
#include "handsculpt/grid.hpp"
#include "handsculpt/surface.hpp"

namespace handsculpt {
namespace {

// A cupped hand of about 100 x 120 units opening towards +z (as deform_test.cpp's).
HandSurface CuppedHand() {
  const double x[kHandSize] = {-40, -18, 0, 20, 38};
  const double y[kHandSize] = {0, 30, 55, 78, 100};
  Grid5 g{};
  for (int i = 0; i < kHandSize; ++i) {
    for (int j = 0; j < kHandSize; ++j) {
      g[i * kHandSize + j] = {x[i], y[j], 0.006 * x[i] * x[i] + 0.004 * (y[j] - 40) * (y[j] - 40)};
    }
  }
  const Grid7 grid = ExtendGrid(g, 15.0);
  return HandSurface(grid, ChordParameters(grid, Direction::kU),
                     ChordParameters(grid, Direction::kV));
}

// Grazing rays: through a surface point S(u*, v*), at `degrees` to the tangent plane there.
struct Grazing {
  Ray ray;
  double u, v, t;  // the root the ray was made through
};

Grazing GrazingRay(const HandSurface& s, double u, double v, double degrees, double azimuth) {
  glm::dvec3 p, su, sv;
  s.EvaluateFrame(u, v, &p, &su, &sv);
  const glm::dvec3 n = glm::normalize(glm::cross(su, sv));
  const glm::dvec3 e1 = glm::normalize(su), e2 = glm::cross(n, e1);
  const double a = degrees * M_PI / 180.0;
  const glm::dvec3 tangent = std::cos(azimuth) * e1 + std::sin(azimuth) * e2;
  const glm::dvec3 d = glm::normalize(std::cos(a) * tangent - std::sin(a) * n);
  Grazing g;
  g.ray.origin = p - 150.0 * d;
  g.ray.direction = d;
  g.ray.t_min = 0.0;
  g.u = u;
  g.v = v;
  g.t = 150.0;
  return g;
}

TEST(SolveOnRayTest, ConvergesOnGrazingRaysFromSeedsOffTheRoot) {
  // Given grazing rays (1 to 5 degrees from the tangent plane) through interior points, and seeds
  // up to 0.15 away from the root in u and v (about ten tessellation cells) and 30 units in t.
  const HandSurface hand = CuppedHand();
  std::mt19937_64 rng(17);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  const double tolerance = 1e-12 * HandScale(hand.grid());
  int converged = 0, on_ray = 0;
  constexpr int kRays = 2000;
  for (int k = 0; k < kRays; ++k) {
    const Grazing g = GrazingRay(hand, 0.25 + 0.5 * unit(rng), 0.25 + 0.5 * unit(rng),
                                 1.0 + 4.0 * unit(rng), 2.0 * M_PI * unit(rng));
    double u = g.u + 0.3 * (unit(rng) - 0.5), v = g.v + 0.3 * (unit(rng) - 0.5);
    double t = g.t + 60.0 * (unit(rng) - 0.5);
    // When solving.
    if (!SolveOnRay(hand, g.ray, tolerance, &u, &v, &t)) continue;
    ++converged;
    // Then what it returns is a root: on the ray, within the tolerance.
    const glm::dvec3 miss = hand.Evaluate(u, v) - (g.ray.origin + t * g.ray.direction);
    on_ray += glm::length(miss) <= tolerance;
  }
  EXPECT_EQ(on_ray, converged);
  // And it reaches a root from nearly every such seed (1,994 of 2,000 measured).
  EXPECT_GE(converged, kRays * 98 / 100) << converged << " of " << kRays;
}

}  // namespace
}  // namespace handsculpt
