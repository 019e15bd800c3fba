// The exact hit (bind with refine=true): the first point of the spline surface S(u, v) met along
// a vertex's ray, S(u, v) = origin + t direction, found robustly.
//
// The paper's 7x7 triangulation can be far from the spline (a curled finger's chords cut inside
// it), so a solve seeded only from its first triangle hit may stall, oscillate on grazing rays,
// or converge to a later sheet of a folded hand. Instead the surface is tessellated finely
// (kTessellation x kTessellation quads per span, the points on the spline itself); the ray's
// nearest hit on that tessellation (every candidate triangle tested) seeds a damped Newton solve
// (Levenberg-Marquardt, the domain as bounds), accepted when it converges within two cells of its
// seed (or before it). A ray that crosses the tessellation where no root lies close by (it grazes
// the surface, or meets it only beyond the domain's edge) gets that tessellation hit as an
// approximate one.
#pragma once

#include "handsculpt/locator.hpp"
#include "handsculpt/projection.hpp"
#include "handsculpt/surface.hpp"

namespace handsculpt {

// Quads per span and direction of the tessellation (73 x 73 points, 10,368 triangles): fine
// enough that the first tessellation hit is on the surface's first sheet for 99.9% of rays on
// folded hands (tests/python/test_exact_hit.py).
inline constexpr int kTessellation = 12;

enum class HitKind {
  kNone,         // the ray does not meet the tessellated surface
  kExact,        // S(u, v) lies on the ray (residual within the tolerance)
  kApproximate,  // the nearest tessellation hit: S(u, v) is within its chord error of the ray
};

struct SurfaceHit {
  HitKind kind = HitKind::kNone;
  double u = 0.0, v = 0.0, t = 0.0;
};

// Solves S(u, v) = ray(t) from (u, v, t) with a damped Newton method (Levenberg-Marquardt, the
// parameters kept in [0, 1]^2); true when the residual falls within `tolerance` at t >= t_min.
// Never oscillates: a step is taken only when it reduces the residual.
bool SolveOnRay(const HandSurface& surface, const Ray& ray, double tolerance, double* u,
                double* v, double* t);

class SurfaceTracer {
 public:
  // Tessellates `surface` and builds the locator of its triangles for `proj` (plane pi as in
  // HandLocator). Throws as HandLocator does.
  SurfaceTracer(const HandSurface& surface, const Projection& proj, const glm::dvec3& palm_center,
                const glm::dvec3& palm_normal);

  // The first point of the surface along the ray.
  SurfaceHit FirstHit(const Ray& ray) const;

  // The distance from p to the nearest tessellation point (an upper bound of its distance to the
  // surface, within the chord error).
  double Clearance(const glm::dvec3& p) const;

  // The residual tolerance of the solve: a few hundred double ulps of the hand's size.
  double tolerance() const { return tolerance_; }

 private:
  const HandSurface& surface_;
  HandLocator locator_;  // on the tessellation
  double tolerance_ = 0.0;
};

// The hand grid's diagonal extent (at least the smallest positive double).
double HandScale(const Grid7& grid);

}  // namespace handsculpt
