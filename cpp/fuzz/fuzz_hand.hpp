// Hands, projections and meshes made from fuzz input: a sane cupped hand that the input perturbs,
// so that the fuzzers spend their time inside Bind and Deform rather than at the first check.
#pragma once

#include <cmath>
#include <cstddef>
#include <glm/geometric.hpp>
#include <stdexcept>
#include <vector>

#include "fuzz_input.hpp"
#include "handsculpt/binding.hpp"
#include "handsculpt/grid.hpp"
#include "handsculpt/surface.hpp"

namespace handsculpt::fuzz {

// Most vertices a fuzz input makes: enough for several patches and runs, few enough to stay fast.
inline constexpr std::size_t kMaxFuzzVertices = 48;

// A cupped 5x5 hand of about 80 x 100 units opening towards +z (rows along x, columns along y).
inline Grid5 SaneGrid5() {
  const double x[kHandSize] = {-40, -18, 0, 20, 38};
  const double y[kHandSize] = {0, 30, 55, 78, 100};
  Grid5 g{};
  for (int i = 0; i < kHandSize; ++i) {
    for (int j = 0; j < kHandSize; ++j) {
      g[i * kHandSize + j] = {x[i], y[j], 0.006 * x[i] * x[i] + 0.004 * (y[j] - 40) * (y[j] - 40)};
    }
  }
  return g;
}

// The sane hand with each coordinate perturbed (or replaced) by the input.
inline Grid5 FuzzGrid5(FuzzInput& in) {
  Grid5 g = SaneGrid5();
  for (glm::dvec3& p : g) {
    for (int a = 0; a < 3; ++a) p[a] = in.Near(p[a], 10.0);
  }
  return g;
}

// Posed: every point of `grid` moved by the input (fingers curling, the hand flying off).
inline Grid7 FuzzPose(FuzzInput& in, const Grid7& grid) {
  Grid7 out = grid;
  const glm::dvec3 shift{in.Near(0.0, 50.0), in.Near(0.0, 50.0), in.Near(0.0, 50.0)};
  for (glm::dvec3& p : out) {
    for (int a = 0; a < 3; ++a) p[a] = in.Near(p[a] + shift[a], 20.0);
  }
  return out;
}

// Uniform, chord-length or perturbed parameters, as the input says. Throws like ChordParameters.
inline Parameters FuzzParameters(FuzzInput& in, const Grid7& grid, Direction direction) {
  switch (in.Below(3)) {
    case 0:
      return UniformParameters();
    case 1:
      return ChordParameters(grid, direction);
    default: {
      Parameters p = UniformParameters();
      for (double& x : p) x = in.Near(x, 0.05);
      return p;
    }
  }
}

// Central in front of the palm or behind it, or parallel, at distances and angles the input sets.
// Throws like Projection::Central / Parallel.
inline Projection FuzzProjection(FuzzInput& in, const HandSurface& s) {
  const glm::dvec3 c = s.PalmCenter(), n = s.PalmNormal();
  const glm::dvec3 side{in.Near(0.0, 40.0), in.Near(0.0, 40.0), in.Near(0.0, 40.0)};
  switch (in.Below(3)) {
    case 0:
      return Projection::Central(c + in.Near(150.0, 100.0) * n + side);
    case 1:
      return Projection::Central(c - in.Near(150.0, 100.0) * n + side);
    default:
      return Projection::Parallel(-n + side / 40.0);
  }
}

// Up to kMaxFuzzVertices vertices: points over the surface moved along its normal, or coordinates
// straight from the input. Float32, xyz flat.
inline std::vector<float> FuzzVertices(FuzzInput& in, const HandSurface& s) {
  const std::size_t n = in.Below(kMaxFuzzVertices + 1);
  std::vector<float> v(3 * n);
  for (std::size_t k = 0; k < n; ++k) {
    glm::dvec3 p;
    if (in.Byte() < 200) {
      const double u = std::fmin(std::fmax(in.Near((k % 7) / 6.0, 0.5), 0.0), 1.0);
      const double w = std::fmin(std::fmax(in.Near((k / 7 % 7) / 6.0, 0.5), 0.0), 1.0);
      p = s.Evaluate(std::isfinite(u) ? u : 0.5, std::isfinite(w) ? w : 0.5) +
          in.Near(10.0, 20.0) * s.Normal(std::isfinite(u) ? u : 0.5, std::isfinite(w) ? w : 0.5);
    } else {
      p = {in.Near(0.0, 100.0), in.Near(50.0, 100.0), in.Near(20.0, 100.0)};
    }
    for (int a = 0; a < 3; ++a) v[3 * k + a] = static_cast<float>(p[a]);
  }
  return v;
}

inline double MaxAbs(const Grid7& g) {
  double m = 0.0;
  for (const glm::dvec3& p : g) {
    m = std::fmax(m, std::fmax(std::fabs(p.x), std::fmax(std::fabs(p.y), std::fabs(p.z))));
  }
  return m;
}

inline void TraceProjection(const char* what, const Projection& p) {
  if (p.mode == ProjectionMode::kCentral) {
    Trace("%s: central at (%g, %g, %g)", what, p.center.x, p.center.y, p.center.z);
  } else {
    Trace("%s: parallel along (%g, %g, %g)", what, p.direction.x, p.direction.y, p.direction.z);
  }
}

inline bool AllFinite(const std::vector<float>& v) {
  for (float x : v) {
    if (!std::isfinite(x)) return false;
  }
  return true;
}

inline double Extent(const Grid7& g) {
  glm::dvec3 lo = g[0], hi = g[0];
  for (const glm::dvec3& p : g) {
    lo = glm::min(lo, p);
    hi = glm::max(hi, p);
  }
  return glm::length(hi - lo);
}

// What every binding must hold, whether Bind made it or Validate accepted it.
inline void CheckBinding(const Binding& b, std::size_t n) {
  HS_FUZZ_CHECK(b.size() == n && b.uv.size() == 2 * n && b.weight.size() == n &&
                b.mapped.size() == n);
  for (std::size_t k = 0; k < n; ++k) {
    HS_FUZZ_CHECK(b.mapped[k] <= 1);
    HS_FUZZ_CHECK(b.uv[2 * k] >= 0.0f && b.uv[2 * k] <= 1.0f);
    HS_FUZZ_CHECK(b.uv[2 * k + 1] >= 0.0f && b.uv[2 * k + 1] <= 1.0f);
    HS_FUZZ_CHECK(b.weight[k] >= 0.0f && b.weight[k] <= 1.0f);
    HS_FUZZ_CHECK(std::isfinite(b.distance[k]));
  }
}

}  // namespace handsculpt::fuzz
