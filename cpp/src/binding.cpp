#include "handsculpt/binding.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <glm/geometric.hpp>
#include <limits>
#include <optional>
#include <stdexcept>
#include <string>

#include "handsculpt/exact_hit.hpp"
#include "handsculpt/locator.hpp"
#include "handsculpt/parallel.hpp"

namespace handsculpt {
namespace {

// Vertices per task of the bind kernel.
constexpr std::size_t kBindBlock = 2048;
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
  if (correction.size() != 3 * correction_index.size()) {
    fail("correction: expected shape (" + std::to_string(correction_index.size()) +
         ", 3), one row per correction_index");
  }
  for (std::size_t k = 0; k < correction_index.size(); ++k) {
    const std::uint32_t i = correction_index[k];
    if (i >= n || (k > 0 && !(i > correction_index[k - 1]))) {
      fail("correction_index: row " + std::to_string(k) +
           " is not a vertex index above the previous one (expected strictly increasing "
           "indices below " + std::to_string(n) + ")");
    }
    if (!mapped[i]) {
      fail("correction_index: row " + std::to_string(k) + " names unmapped vertex " +
           std::to_string(i));
    }
    for (int a = 0; a < 3; ++a) {
      if (!std::isfinite(correction[3 * k + a])) {
        fail("correction: row " + std::to_string(k) + " is not finite");
      }
    }
  }
  for (std::size_t k = 0; k < fallback_index.size(); ++k) {
    const std::uint32_t i = fallback_index[k];
    if (i >= n || (k > 0 && !(i > fallback_index[k - 1])) || !mapped[i]) {
      fail("fallback_index: row " + std::to_string(k) +
           " is not a mapped vertex above the previous one (expected strictly increasing "
           "indices of mapped vertices below " + std::to_string(n) + ")");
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
  ScheduleCorrections();
}

void Binding::ScheduleCorrections() {
  block_corrections.assign(blocks.size() + 1, 0);
  std::size_t k = 0;
  for (std::size_t blk = 0; blk < blocks.size(); ++blk) {
    block_corrections[blk] = std::uint32_t(k);
    const std::size_t end = (blk + 1) * kDeformBlock;
    while (k < correction_index.size() && correction_index[k] < end) ++k;
  }
  block_corrections[blocks.size()] = std::uint32_t(k);
}

namespace {

// Adds the rest corrections of a refined central binding, already scheduled: deforms at the bind
// pose with the kernels themselves and keeps, for each mapped vertex that is not given back to
// within the tolerance (and for every approximate one), what it lacks.
void AddCorrections(Binding* b, const float* vertices, std::size_t n, const HandSurface& surface,
                    const Projection& proj, const std::vector<std::uint8_t>& approximate) {
  glm::dvec3 lo(std::numeric_limits<double>::infinity()), hi = -lo;
  double largest = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    const glm::dvec3 p(vertices[3 * i], vertices[3 * i + 1], vertices[3 * i + 2]);
    lo = glm::min(lo, p);
    hi = glm::max(hi, p);
    largest = std::max({largest, std::abs(p.x), std::abs(p.y), std::abs(p.z)});
  }
  const double size = n > 0 ? glm::length(hi - lo) : 0.0;
  // The float32 resolution of the coordinates: a correction cannot do better than that.
  const double resolution = 4.0 * double(std::numeric_limits<float>::epsilon()) * largest;
  const double tolerance = std::max(kRestTolerance * size, resolution);
  std::vector<float> rest_pose(3 * n);
  Deform(*b, vertices, n, surface, proj, rest_pose.data(), DeformOutput::kPositions);
  for (std::size_t i = 0; i < n; ++i) {
    if (!b->mapped[i]) continue;
    float c[3];
    double worst = 0.0;
    for (int a = 0; a < 3; ++a) {
      c[a] = vertices[3 * i + a] - rest_pose[3 * i + a];
      worst = std::max(worst, std::abs(double(c[a])));
    }
    if (!(worst > tolerance) && !approximate[i]) continue;
    b->correction_index.push_back(std::uint32_t(i));
    b->correction.insert(b->correction.end(), c, c + 3);
  }
}

}  // namespace

Binding Bind(const float* vertices, std::size_t n, const HandSurface& surface,
             const Projection& proj, const BindOptions& options) {
  if (n > std::size_t(std::numeric_limits<std::uint32_t>::max())) {
    throw std::invalid_argument("vertices: more than 2^32 - 1 rows");
  }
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
  const glm::dvec3 palm_center = surface.PalmCenter();
  const HandLocator locator(surface.grid(), surface.params_u(), surface.params_v(), proj,
                            palm_center, palm_normal);
  const bool central = proj.mode == ProjectionMode::kCentral;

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
  b.center_clearance = std::numeric_limits<double>::infinity();

  std::optional<SurfaceTracer> tracer;
  if (options.refine) {
    tracer.emplace(surface, proj, palm_center, palm_normal);
    if (central) b.center_clearance = tracer->Clearance(proj.center);
  }
  std::vector<std::uint8_t> approximate(options.refine ? n : 0, 0);

  const std::size_t tasks = (n + kBindBlock - 1) / kBindBlock;
  ParallelFor(tasks, [&](std::size_t task) {
    const std::size_t end = std::min(n, (task + 1) * kBindBlock);
    for (std::size_t i = task * kBindBlock; i < end; ++i) {
      const glm::dvec3 vertex(vertices[3 * i], vertices[3 * i + 1], vertices[3 * i + 2]);
      Ray ray;
      double t_vertex;
      if (!RayThrough(proj, vertex, &ray, &t_vertex)) continue;
      double u, v, d;
      if (options.refine) {
        SurfaceHit hit = tracer->FirstHit(ray);
        if (hit.kind == HitKind::kNone) {
          // Off the tessellation (its chords cut inside the paper's near the border, say): the
          // paper's triangle hit, exact if a root lies there, approximate otherwise.
          TriangleHit paper;
          if (!locator.FirstHit(ray, &paper)) continue;
          hit = {HitKind::kApproximate, paper.u, paper.v, paper.t};
          double uu = hit.u, vv = hit.v, tt = hit.t;
          if (SolveOnRay(surface, ray, tracer->tolerance(), &uu, &vv, &tt)) {
            hit = {HitKind::kExact, uu, vv, tt};
          }
        }
        approximate[i] = hit.kind == HitKind::kApproximate;
        u = hit.u;
        v = hit.v;
        d = hit.t - t_vertex;  // exact hits: S(u, v) is on the ray, so V = S + d [P_c - S]_I
      } else {
        TriangleHit hit;
        if (!locator.FirstHit(ray, &hit)) continue;
        u = hit.u;
        v = hit.v;
        // Equation (8), signed: positive where the vertex lies between P_c and the hand.
        const double len = glm::length(vertex - surface.Evaluate(u, v));
        d = (hit.t >= t_vertex) ? len : -len;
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
  b.Schedule();
  if (options.refine) {
    for (std::size_t i = 0; i < n; ++i) {
      if (approximate[i]) b.fallback_index.push_back(std::uint32_t(i));
    }
    // The parallel mode's kernel adds Delta S to the rest position, which is exact at the bind
    // pose by construction; the central mode's rebuilds V from S and d, so it needs them.
    if (central) {
      AddCorrections(&b, vertices, n, surface, proj, approximate);
      b.ScheduleCorrections();
    }
  }
  return b;
}

}  // namespace handsculpt
