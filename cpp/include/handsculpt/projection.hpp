// Projection modes (paper §5.2) and rays.
#pragma once

#include <glm/vec3.hpp>

namespace handsculpt {

enum class ProjectionMode { kCentral, kParallel };

// Central projection from a point P_c: in front of the hand (on its palm side, beyond the
// object) it gives the reduced region, behind the hand the enlarged one. Parallel projection is
// P_c at infinity: rays travel along `direction` and the hand's change applies directly
// (Delta V = Delta S).
struct Projection {
  ProjectionMode mode = ProjectionMode::kCentral;
  glm::dvec3 center{0.0};     // P_c (central mode)
  glm::dvec3 direction{0.0};  // unit direction of travel of the rays (parallel mode)

  // Throw std::invalid_argument on a non-finite centre or a zero or non-finite direction.
  static Projection Central(const glm::dvec3& center);
  static Projection Parallel(const glm::dvec3& direction);
};

// A ray origin + t * direction (unit), t >= t_min.
struct Ray {
  glm::dvec3 origin{0.0};
  glm::dvec3 direction{0.0};
  double t_min = 0.0;
};

// The ray of projection `proj` through `vertex`, and the vertex's own parameter t_vertex on it.
// Central: from P_c through the vertex (t >= 0). Parallel: the whole line through the vertex
// (P_c is at infinity, so every point of the line comes after it). Returns false when the ray is
// undefined (the vertex is P_c).
bool RayThrough(const Projection& proj, const glm::dvec3& vertex, Ray* ray, double* t_vertex);

}  // namespace handsculpt
