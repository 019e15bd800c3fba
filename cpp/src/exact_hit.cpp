#include "handsculpt/exact_hit.hpp"

#include <algorithm>
#include <cmath>
#include <glm/geometric.hpp>
#include <limits>

namespace handsculpt {
namespace {

// Residual |S(u, v) - ray(t)| accepted as on the ray, relative to the hand's size: a few hundred
// double-precision ulps, far below the float32 resolution of the stored binding.
constexpr double kRelativeTolerance = 1e-12;
// Accepted steps allowed. From a tessellation hit the solve converges quadratically in 2 to 4
// steps; grazing rays take up to ~30 damped ones.
constexpr int kMaxSteps = 60;
// Levenberg-Marquardt damping: its start, floor and the ceiling past which no step reduces the
// residual (the solve has stalled at a minimum of |F| that is not a root).
constexpr double kDampingStart = 1e-6;
constexpr double kDampingFloor = 1e-12;
constexpr double kDampingCeiling = 1e12;
// A solve that ends farther than this many tessellation cells from its seed has left the sheet
// the ray crossed there (a folded hand's later sheet): it is not that crossing.
constexpr double kSeedReach = 2.0;

struct Frame {
  glm::dvec3 f, su, sv;  // residual S - ray(t), and the partial derivatives of S
};

Frame Residual(const HandSurface& surface, const Ray& ray, double u, double v, double t) {
  Frame r;
  glm::dvec3 s;
  surface.EvaluateFrame(u, v, &s, &r.su, &r.sv);
  r.f = s - (ray.origin + t * ray.direction);
  return r;
}

// Solves the symmetric 3x3 system m x = b by Cramer's rule; false when singular.
bool Solve3(const double m[3][3], const double b[3], double x[3]) {
  const glm::dvec3 c0(m[0][0], m[1][0], m[2][0]), c1(m[0][1], m[1][1], m[2][1]),
      c2(m[0][2], m[1][2], m[2][2]), r(b[0], b[1], b[2]);
  const double det = glm::dot(c0, glm::cross(c1, c2));
  if (!(std::abs(det) > 0.0) || !std::isfinite(det)) return false;
  x[0] = glm::dot(r, glm::cross(c1, c2)) / det;
  x[1] = glm::dot(c0, glm::cross(r, c2)) / det;
  x[2] = glm::dot(c0, glm::cross(c1, r)) / det;
  return std::isfinite(x[0]) && std::isfinite(x[1]) && std::isfinite(x[2]);
}

std::vector<double> Refine(const Parameters& p) {
  std::vector<double> out;
  for (int s = 0; s < kSpanCount; ++s) {
    for (int k = 0; k < kTessellation; ++k) {
      out.push_back(p[s] + (p[s + 1] - p[s]) * double(k) / kTessellation);
    }
  }
  out.push_back(p[kSpanCount]);
  return out;
}

GridMesh Tessellate(const HandSurface& surface) {
  GridMesh mesh;
  mesh.u = Refine(surface.params_u());
  mesh.v = Refine(surface.params_v());
  mesh.rows = int(mesh.u.size());
  mesh.cols = int(mesh.v.size());
  mesh.points.reserve(mesh.u.size() * mesh.v.size());
  for (double u : mesh.u) {
    for (double v : mesh.v) mesh.points.push_back(surface.Evaluate(u, v));
  }
  return mesh;
}

// The parameter size of one tessellation cell around x.
double Cell(const Parameters& p, double x) {
  const int s = FindSpan(p, x);
  return (p[s + 1] - p[s]) / kTessellation;
}

}  // namespace

double HandScale(const Grid7& grid) {
  glm::dvec3 lo = grid[0], hi = grid[0];
  for (const glm::dvec3& p : grid) {
    lo = glm::min(lo, p);
    hi = glm::max(hi, p);
  }
  return std::max(glm::length(hi - lo), std::numeric_limits<double>::min());
}

bool SolveOnRay(const HandSurface& surface, const Ray& ray, double tolerance, double* u,
                double* v, double* t) {
  double x[3] = {*u, *v, *t};
  Frame r = Residual(surface, ray, x[0], x[1], x[2]);
  double norm = glm::length(r.f);
  double damping = kDampingStart;
  for (int step = 0;; ++step) {
    if (!std::isfinite(norm)) return false;
    if (norm <= tolerance) {
      if (!(x[2] >= ray.t_min)) return false;
      *u = x[0];
      *v = x[1];
      *t = x[2];
      return true;
    }
    if (step == kMaxSteps) return false;
    // Gauss-Newton normal equations J^T J dx = -J^T f, J = [S_u  S_v  -D], damped on the diagonal.
    const glm::dvec3 col[3] = {r.su, r.sv, -ray.direction};
    double jtj[3][3], g[3];
    for (int a = 0; a < 3; ++a) {
      g[a] = -glm::dot(col[a], r.f);
      for (int b = 0; b < 3; ++b) jtj[a][b] = glm::dot(col[a], col[b]);
    }
    bool reduced = false;
    while (!reduced && damping <= kDampingCeiling) {
      double m[3][3], dx[3];
      for (int a = 0; a < 3; ++a) {
        for (int b = 0; b < 3; ++b) m[a][b] = jtj[a][b];
        m[a][a] += damping * jtj[a][a];
      }
      if (Solve3(m, g, dx)) {
        const double nu = std::clamp(x[0] + dx[0], 0.0, 1.0);
        const double nv = std::clamp(x[1] + dx[1], 0.0, 1.0);
        const double nt = x[2] + dx[2];
        const Frame next = Residual(surface, ray, nu, nv, nt);
        const double next_norm = glm::length(next.f);
        if (next_norm < norm) {
          x[0] = nu;
          x[1] = nv;
          x[2] = nt;
          r = next;
          norm = next_norm;
          damping = std::max(damping * 0.1, kDampingFloor);
          reduced = true;
          continue;
        }
      }
      damping *= 10.0;
    }
    if (!reduced) return false;  // stalled: no step reduces the residual
  }
}

SurfaceTracer::SurfaceTracer(const HandSurface& surface, const Projection& proj,
                             const glm::dvec3& palm_center, const glm::dvec3& palm_normal)
    : surface_(surface),
      locator_(Tessellate(surface), proj, palm_center, palm_normal),
      tolerance_(kRelativeTolerance * HandScale(surface.grid())) {}

SurfaceHit SurfaceTracer::FirstHit(const Ray& ray) const {
  SurfaceHit out;
  TriangleHit seed;
  if (!locator_.FirstHit(ray, &seed)) return out;
  double u = seed.u, v = seed.v, t = seed.t;
  if (SolveOnRay(surface_, ray, tolerance_, &u, &v, &t)) {
    const double reach_u = kSeedReach * Cell(surface_.params_u(), seed.u);
    const double reach_v = kSeedReach * Cell(surface_.params_v(), seed.v);
    const bool local = std::abs(u - seed.u) <= reach_u && std::abs(v - seed.v) <= reach_v;
    // A root before the seed is an earlier crossing that the chords missed: the first one too.
    if (local || t < seed.t) {
      out = {HitKind::kExact, u, v, t};
      return out;
    }
  }
  out = {HitKind::kApproximate, seed.u, seed.v, seed.t};
  return out;
}

double SurfaceTracer::Clearance(const glm::dvec3& p) const {
  double best = std::numeric_limits<double>::infinity();
  for (const glm::dvec3& q : locator_.mesh().points) best = std::min(best, glm::length(q - p));
  return best;
}

}  // namespace handsculpt
