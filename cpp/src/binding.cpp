#include "handsculpt/binding.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <glm/geometric.hpp>
#include <stdexcept>
#include <string>

#include "handsculpt/locator.hpp"
#include "handsculpt/parallel.hpp"

namespace handsculpt {
namespace {

// Vertices per task of the bind kernel.
constexpr std::size_t kBindBlock = 2048;
// Newton iterations allowed: from the triangle hit it converges quadratically in 3 to 5 steps;
// more means the ray leaves the surface's domain or grazes it.
constexpr int kMaxNewtonSteps = 16;
// Residual |S(u, v) - ray(t)| accepted as on the ray, relative to the hand's size: a few hundred
// double-precision ulps, far below the float32 resolution of the stored binding.
constexpr double kNewtonTolerance = 1e-12;
// A Newton Jacobian whose determinant is below this (relative to |S_u| |S_v|) is singular: the ray
// grazes the surface.
constexpr double kSingularJacobian = 1e-12;

double HandScale(const Grid7& grid) {
  glm::dvec3 lo = grid[0], hi = grid[0];
  for (const glm::dvec3& p : grid) {
    lo = glm::min(lo, p);
    hi = glm::max(hi, p);
  }
  return std::max(glm::length(hi - lo), 1e-300);
}

// Solves S(u, v) = ray(t) by Newton's method from the triangle hit; false if it does not converge
// inside the parameter domain.
bool RefineHit(const HandSurface& surface, const Ray& ray, double tolerance, double* u, double* v,
               double* t) {
  double uu = *u, vv = *v, tt = *t;
  for (int step = 0; step <= kMaxNewtonSteps; ++step) {
    glm::dvec3 s, su, sv;
    surface.EvaluateFrame(uu, vv, &s, &su, &sv);
    const glm::dvec3 f = s - (ray.origin + tt * ray.direction);
    if (glm::length(f) <= tolerance) {
      if (!(tt >= ray.t_min)) return false;
      *u = uu;
      *v = vv;
      *t = tt;
      return true;
    }
    if (step == kMaxNewtonSteps) break;
    // J [du dv dt]^T = -f with J = [S_u  S_v  -D], by Cramer's rule.
    const glm::dvec3 c3 = -ray.direction;
    const double det = glm::dot(su, glm::cross(sv, c3));
    if (!(std::abs(det) > kSingularJacobian * glm::length(su) * glm::length(sv))) return false;
    const glm::dvec3 r = -f;
    const double du = glm::dot(r, glm::cross(sv, c3)) / det;
    const double dv = glm::dot(su, glm::cross(r, c3)) / det;
    const double dt = glm::dot(su, glm::cross(sv, r)) / det;
    uu = std::clamp(uu + du, 0.0, 1.0);
    vv = std::clamp(vv + dv, 0.0, 1.0);
    tt += dt;
    if (!std::isfinite(tt)) return false;
  }
  return false;
}

// The linear border ramp in one direction: 1 inside, falling to 0 at the outer edge.
double EdgeWeight(double x, const Parameters& p) {
  if (x < p[1]) return x / p[1];
  if (x > p[kGridSize - 2]) return (1.0 - x) / (1.0 - p[kGridSize - 2]);
  return 1.0;
}

double ApplyRamp(double w, Ramp ramp) {
  switch (ramp) {
    case Ramp::kLinear:
      return w;
    case Ramp::kSmooth:
      return w * w * (3.0 - 2.0 * w);
    case Ramp::kNone:
      return 1.0;
  }
  return w;
}

}  // namespace

std::size_t Binding::mapped_count() const {
  return std::size_t(std::count(mapped.begin(), mapped.end(), std::uint8_t(1)));
}

void Binding::Validate() {
  const std::size_t n = distance.size();
  auto fail = [](const std::string& what) { throw std::invalid_argument(what); };
  if (uv.size() != 2 * n) fail("uv: expected shape (" + std::to_string(n) + ", 2)");
  if (weight.size() != n) fail("weight: expected shape (" + std::to_string(n) + ",)");
  if (mapped.size() != n) fail("mapped: expected shape (" + std::to_string(n) + ",)");
  ValidateParameters(params_u, "params_u");
  ValidateParameters(params_v, "params_v");
  for (std::size_t k = 0; k < control_points.size(); ++k) {
    const glm::dvec3& c = control_points[k];
    if (!(std::isfinite(c.x) && std::isfinite(c.y) && std::isfinite(c.z))) {
      fail("control_points: point [" + std::to_string(k / kControlSize) + ", " +
           std::to_string(k % kControlSize) + "] is not finite");
    }
  }
  projection = projection.mode == ProjectionMode::kCentral
                   ? Projection::Central(projection.center)
                   : Projection::Parallel(projection.direction);
  for (std::size_t i = 0; i < n; ++i) {
    if (mapped[i] > 1) fail("mapped: row " + std::to_string(i) + " is not 0 or 1");
    const float u = uv[2 * i], v = uv[2 * i + 1];
    if (!(u >= 0.0f && u <= 1.0f && v >= 0.0f && v <= 1.0f)) {
      fail("uv: row " + std::to_string(i) + " is outside [0, 1]^2");
    }
    if (!std::isfinite(distance[i])) fail("distance: row " + std::to_string(i) + " is not finite");
    if (!(weight[i] >= 0.0f && weight[i] <= 1.0f)) {
      fail("weight: row " + std::to_string(i) + " is outside [0, 1]");
    }
  }
  Schedule();
}

void Binding::Schedule() {
  const std::size_t n = size();
  patch.assign(n, kNoPatch);
  for (std::size_t i = 0; i < n; ++i) {
    if (mapped[i]) {
      patch[i] = std::uint8_t(FindSpan(params_u, uv[2 * i]) * kSpanCount +
                              FindSpan(params_v, uv[2 * i + 1]));
    }
  }
  order.assign(n, 0);
  runs.clear();
  blocks.assign((n + kDeformBlock - 1) / kDeformBlock, BlockSchedule{});
  for (std::size_t blk = 0; blk < blocks.size(); ++blk) {
    const std::size_t base = blk * kDeformBlock;
    const std::size_t len = std::min(kDeformBlock, n - base);
    const std::uint8_t* p = patch.data() + base;
    std::size_t natural_runs = 1;
    for (std::size_t k = 1; k < len; ++k) natural_runs += p[k] != p[k - 1];
    BlockSchedule& schedule = blocks[blk];
    schedule.first_run = std::uint32_t(runs.size());
    schedule.sorted = natural_runs > kMaxNaturalRuns;
    std::uint16_t* ord = order.data() + base;
    if (schedule.sorted) {
      // A counting sort by patch (stable, so that each run keeps vertex order).
      std::array<std::size_t, 257> start{};
      for (std::size_t k = 0; k < len; ++k) ++start[p[k] + 1];
      for (int c = 0; c < 256; ++c) start[c + 1] += start[c];
      std::array<std::size_t, 256> fill{};
      for (int c = 0; c < 256; ++c) fill[c] = start[c];
      for (std::size_t k = 0; k < len; ++k) ord[fill[p[k]]++] = std::uint16_t(k);
    } else {
      for (std::size_t k = 0; k < len; ++k) ord[k] = std::uint16_t(k);
    }
    std::size_t k = 0;
    while (k < len) {
      const std::uint8_t c = p[ord[k]];
      std::size_t end = k + 1;
      while (end < len && p[ord[end]] == c) ++end;
      runs.push_back(Run{std::uint16_t(k), std::uint16_t(end - k), c});
      k = end;
    }
    schedule.run_count = std::uint32_t(runs.size() - schedule.first_run);
  }
}

Binding Bind(const float* vertices, std::size_t n, const HandSurface& surface,
             const Projection& proj, const BindOptions& options) {
  for (std::size_t i = 0; i < 3 * n; ++i) {
    if (!std::isfinite(vertices[i])) {
      throw std::invalid_argument("vertices: row " + std::to_string(i / 3) + " is not finite");
    }
  }
  const glm::dvec3 palm_normal = surface.PalmNormal();
  if (palm_normal == glm::dvec3(0.0)) {
    throw std::invalid_argument(
        "surface: the hand is degenerate (no normal at the palm centre), so the plane of the "
        "two-pass projection is undefined");
  }
  const HandLocator locator(surface.grid(), surface.params_u(), surface.params_v(), proj,
                            surface.PalmCenter(), palm_normal);
  const double tolerance = kNewtonTolerance * HandScale(surface.grid());

  Binding b;
  b.uv.assign(2 * n, 0.0f);
  b.distance.assign(n, 0.0f);
  b.weight.assign(n, 0.0f);
  b.mapped.assign(n, 0);
  b.params_u = surface.params_u();
  b.params_v = surface.params_v();
  b.control_points = surface.control_points();
  b.projection = proj;
  b.refined = options.refine;

  const std::size_t tasks = (n + kBindBlock - 1) / kBindBlock;
  std::vector<std::size_t> failures(tasks, 0);
  ParallelFor(tasks, [&](std::size_t task) {
    const std::size_t end = std::min(n, (task + 1) * kBindBlock);
    for (std::size_t i = task * kBindBlock; i < end; ++i) {
      const glm::dvec3 vertex(vertices[3 * i], vertices[3 * i + 1], vertices[3 * i + 2]);
      Ray ray;
      double t_vertex;
      TriangleHit hit;
      if (!RayThrough(proj, vertex, &ray, &t_vertex) || !locator.FirstHit(ray, &hit)) continue;
      double u = hit.u, v = hit.v, t = hit.t, d;
      if (options.refine) {
        if (!RefineHit(surface, ray, tolerance, &u, &v, &t)) {
          ++failures[task];
          continue;
        }
        d = t - t_vertex;  // S(u, v) is on the ray, so V = S + d [P_c - S]_I exactly
      } else {
        // Equation (8), signed: positive where the vertex lies between P_c and the hand.
        const double len = glm::length(vertex - surface.Evaluate(u, v));
        d = (t >= t_vertex) ? len : -len;
      }
      const float fu = float(u), fv = float(v);
      b.uv[2 * i] = fu;
      b.uv[2 * i + 1] = fv;
      b.distance[i] = float(d);
      b.weight[i] = float(ApplyRamp(EdgeWeight(fu, b.params_u), options.ramp) *
                          ApplyRamp(EdgeWeight(fv, b.params_v), options.ramp));
      b.mapped[i] = 1;
    }
  });
  for (std::size_t f : failures) b.refine_failures += f;
  b.Schedule();
  return b;
}

}  // namespace handsculpt
