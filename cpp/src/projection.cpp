#include "handsculpt/projection.hpp"

#include <algorithm>
#include <cmath>
#include <glm/geometric.hpp>
#include <limits>
#include <stdexcept>
#include <string>

#include "handsculpt/limits.hpp"

namespace handsculpt {
namespace {

bool Finite(const glm::dvec3& p) {
  return std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z);
}

}  // namespace

Projection Projection::Central(const glm::dvec3& center) {
  if (!Finite(center)) throw std::invalid_argument("center: expected 3 finite coordinates");
  const double largest = std::max({std::abs(center.x), std::abs(center.y), std::abs(center.z)});
  if (largest > kMaxCoordinate) {
    throw std::invalid_argument("center: a coordinate of magnitude " + ShortNumber(largest) +
                                " is beyond the 1e+30 accepted (the kernels work in float32)");
  }
  Projection p;
  p.mode = ProjectionMode::kCentral;
  p.center = center;
  return p;
}

Projection Projection::Parallel(const glm::dvec3& direction) {
  const double len = glm::length(direction);
  if (!Finite(direction) || !(len > 0.0) || !std::isfinite(len)) {
    throw std::invalid_argument("direction: expected a finite, non-zero 3-vector");
  }
  Projection p;
  p.mode = ProjectionMode::kParallel;
  p.direction = direction / len;
  return p;
}

bool RayThrough(const Projection& proj, const glm::dvec3& vertex, Ray* ray, double* t_vertex) {
  if (proj.mode == ProjectionMode::kParallel) {
    ray->origin = vertex;
    ray->direction = proj.direction;
    ray->t_min = -std::numeric_limits<double>::infinity();
    *t_vertex = 0.0;
    return true;
  }
  const glm::dvec3 w = vertex - proj.center;
  const double len = glm::length(w);
  if (!(len > 0.0)) return false;
  ray->origin = proj.center;
  ray->direction = w / len;
  ray->t_min = 0.0;
  *t_vertex = len;
  return true;
}

}  // namespace handsculpt
