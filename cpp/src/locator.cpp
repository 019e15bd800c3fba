#include "handsculpt/locator.hpp"

#include <algorithm>
#include <cmath>
#include <glm/geometric.hpp>
#include <limits>
#include <stdexcept>

namespace handsculpt {
namespace {

// Barycentric slack accepted on either side of a triangle edge, so that a ray through a shared
// edge is found by at least one of its two triangles despite rounding (errors are ~1e-15).
constexpr double kEdgeTolerance = 1e-9;
// Central rays within acos(0.01) ~ 89.4 degrees of pi's normal are projected onto pi; beyond
// that the gnomonic coordinates explode and such triangles are tested for every ray instead.
constexpr double kMinProjectedCosine = 1e-2;
// |cos| between a parallel direction or the palm-to-P_c vector and pi's normal below which the
// projection onto pi is undefined.
constexpr double kMinPlaneCosine = 1e-6;
// A triangle plane and a ray closer to parallel than this (relative sine) do not intersect.
constexpr double kParallelSine = 1e-14;

glm::dvec3 AnyPerpendicular(const glm::dvec3& n) {
  const glm::dvec3 axis = std::abs(n.x) < 0.9 ? glm::dvec3(1, 0, 0) : glm::dvec3(0, 1, 0);
  return glm::normalize(glm::cross(n, axis));
}

}  // namespace

std::array<int, 3> TriangleCorners(int triangle) { return TriangleCorners(triangle, kGridSize); }

std::array<int, 3> TriangleCorners(int triangle, int cols) {
  const int quad = triangle / 2, h = triangle % 2;
  const int i = quad / (cols - 1), j = quad % (cols - 1);
  auto g = [cols](int a, int b) { return a * cols + b; };
  if (h == 0) return {g(i, j), g(i, j + 1), g(i + 1, j + 1)};
  return {g(i, j), g(i + 1, j + 1), g(i + 1, j)};
}

GridMesh HandMesh(const Grid7& grid, const Parameters& u, const Parameters& v) {
  GridMesh mesh;
  mesh.rows = mesh.cols = kGridSize;
  mesh.points.assign(grid.begin(), grid.end());
  mesh.u.assign(u.begin(), u.end());
  mesh.v.assign(v.begin(), v.end());
  return mesh;
}

bool IntersectTriangle(const Ray& ray, const glm::dvec3& a, const glm::dvec3& b,
                       const glm::dvec3& c, double* t, double* b1, double* b2) {
  const glm::dvec3 e1 = b - a, e2 = c - a;
  const glm::dvec3 n = glm::cross(e1, e2);
  const double nn = glm::dot(n, n);
  const double denom = glm::dot(n, ray.direction);  // N . [V - P_c]_I of equation (6)
  if (!(nn > 0.0) || !(std::abs(denom) > kParallelSine * std::sqrt(nn))) return false;
  // Equation (6) with the plane offset d = -N . a.
  const double k = glm::dot(n, a - ray.origin) / denom;
  if (!(k >= ray.t_min)) return false;
  const glm::dvec3 w = ray.origin + k * ray.direction - a;
  const double beta = glm::dot(glm::cross(w, e2), n) / nn;
  const double gamma = glm::dot(glm::cross(e1, w), n) / nn;
  if (beta < -kEdgeTolerance || gamma < -kEdgeTolerance || beta + gamma > 1.0 + kEdgeTolerance) {
    return false;
  }
  *t = k;
  *b1 = beta;
  *b2 = gamma;
  return true;
}

bool Barycentric2D(const glm::dvec2& q, const glm::dvec2& a, const glm::dvec2& b,
                   const glm::dvec2& c, double* b1, double* b2) {
  const glm::dvec2 e1 = b - a, e2 = c - a, w = q - a;
  const double det = e1.x * e2.y - e1.y * e2.x;
  if (!(std::abs(det) > 0.0)) return false;
  *b1 = (w.x * e2.y - w.y * e2.x) / det;
  *b2 = (e1.x * w.y - e1.y * w.x) / det;
  return true;
}

HandLocator::HandLocator(const Grid7& grid, const Parameters& u, const Parameters& v,
                         const Projection& proj, const glm::dvec3& palm_center,
                         const glm::dvec3& palm_normal)
    : HandLocator(HandMesh(grid, u, v), proj, palm_center, palm_normal) {}

HandLocator::HandLocator(GridMesh mesh, const Projection& proj, const glm::dvec3& palm_center,
                         const glm::dvec3& palm_normal)
    : mode_(proj.mode), mesh_(std::move(mesh)) {
  normal_ = palm_normal;
  if (mode_ == ProjectionMode::kCentral) {
    origin_ = proj.center;
    const glm::dvec3 to_palm = palm_center - origin_;
    const double dist = glm::length(to_palm);
    const double along = glm::dot(to_palm, normal_);
    if (!(std::abs(along) > kMinPlaneCosine * dist)) {
      throw std::invalid_argument(
          "center: P_c lies in the plane of the palm, so rays cannot be projected onto it; "
          "place it in front of or behind the hand");
    }
    if (along < 0.0) normal_ = -normal_;
  } else {
    direction_ = proj.direction;
    const double along = glm::dot(direction_, normal_);
    if (!(std::abs(along) > kMinPlaneCosine)) {
      throw std::invalid_argument(
          "direction: parallel to the plane of the palm, so rays cannot be projected onto it");
    }
    if (along < 0.0) normal_ = -normal_;
    origin_ = palm_center;
  }
  e1_ = AnyPerpendicular(normal_);
  e2_ = glm::cross(normal_, e1_);

  const std::size_t points = mesh_.points.size();
  base_.assign(points, glm::dvec2(0.0));
  projected_.assign(points, 0);
  for (std::size_t k = 0; k < points; ++k) projected_[k] = ProjectPoint(mesh_.points[k], &base_[k]);
  // About one to four triangles a bin: 16 bins a side for the 72 triangles of the hand model,
  // more for a finer tessellation.
  const int triangles = mesh_.triangle_count();
  bins_ = std::clamp(int(std::lround(1.5 * std::sqrt(double(triangles)))), 16, 128);

  // Bounding box of the projectable triangles, then their bins.
  std::vector<int> projectable;
  lo_ = glm::dvec2(std::numeric_limits<double>::infinity());
  hi_ = -lo_;
  for (int tri = 0; tri < triangles; ++tri) {
    const auto c = TriangleCorners(tri, mesh_.cols);
    if (!(projected_[c[0]] && projected_[c[1]] && projected_[c[2]])) {
      always_.push_back(tri);
      continue;
    }
    projectable.push_back(tri);
    for (int k : c) {
      lo_ = glm::min(lo_, base_[k]);
      hi_ = glm::max(hi_, base_[k]);
    }
  }
  bin_start_.assign(bins_ * bins_ + 1, 0);
  if (projectable.empty()) return;
  const glm::dvec2 extent = glm::max(hi_ - lo_, glm::dvec2(1e-300));
  inv_cell_ = double(bins_) / extent;
  auto bin_range = [&](int tri, int* x0, int* x1, int* y0, int* y1) {
    const auto c = TriangleCorners(tri, mesh_.cols);
    glm::dvec2 a = glm::min(glm::min(base_[c[0]], base_[c[1]]), base_[c[2]]);
    glm::dvec2 b = glm::max(glm::max(base_[c[0]], base_[c[1]]), base_[c[2]]);
    auto cell = [&](double x, double lo, double inv) {
      return std::clamp(int(std::floor((x - lo) * inv)), 0, bins_ - 1);
    };
    // Widen by the edge tolerance's reach so that rays grazing a bin border keep their triangle.
    const glm::dvec2 pad = 1e-9 * extent;
    *x0 = cell(a.x - pad.x, lo_.x, inv_cell_.x);
    *x1 = cell(b.x + pad.x, lo_.x, inv_cell_.x);
    *y0 = cell(a.y - pad.y, lo_.y, inv_cell_.y);
    *y1 = cell(b.y + pad.y, lo_.y, inv_cell_.y);
  };
  std::vector<int> counts(bins_ * bins_, 0);
  for (int tri : projectable) {
    int x0, x1, y0, y1;
    bin_range(tri, &x0, &x1, &y0, &y1);
    for (int y = y0; y <= y1; ++y)
      for (int x = x0; x <= x1; ++x) ++counts[y * bins_ + x];
  }
  for (int b = 0; b < bins_ * bins_; ++b) bin_start_[b + 1] = bin_start_[b] + counts[b];
  bin_items_.resize(bin_start_.back());
  std::vector<int> fill(bin_start_.begin(), bin_start_.end() - 1);
  for (int tri : projectable) {
    int x0, x1, y0, y1;
    bin_range(tri, &x0, &x1, &y0, &y1);
    for (int y = y0; y <= y1; ++y)
      for (int x = x0; x <= x1; ++x) bin_items_[fill[y * bins_ + x]++] = tri;
  }
}

bool HandLocator::ProjectPoint(const glm::dvec3& x, glm::dvec2* q) const {
  const glm::dvec3 w = x - origin_;
  if (mode_ == ProjectionMode::kCentral) {
    const double depth = glm::dot(w, normal_);
    if (!(depth > kMinProjectedCosine * glm::length(w))) return false;
    *q = glm::dvec2(glm::dot(w, e1_), glm::dot(w, e2_)) / depth;
    return true;
  }
  // Along the parallel direction onto pi (through the palm centre, origin_).
  const double s = glm::dot(w, normal_) / glm::dot(direction_, normal_);
  const glm::dvec3 p = w - s * direction_;
  *q = glm::dvec2(glm::dot(p, e1_), glm::dot(p, e2_));
  return true;
}

bool HandLocator::ProjectRay(const Ray& ray, glm::dvec2* q) const {
  if (mode_ == ProjectionMode::kCentral) return ProjectPoint(origin_ + ray.direction, q);
  return ProjectPoint(ray.origin, q);
}

bool HandLocator::Hit(int tri, const Ray& ray, const glm::dvec2* q, TriangleHit* hit) const {
  const auto c = TriangleCorners(tri, mesh_.cols);
  if (q != nullptr) {  // pass 1: is the projection inside the base-mesh triangle?
    double b1, b2;
    if (!Barycentric2D(*q, base_[c[0]], base_[c[1]], base_[c[2]], &b1, &b2)) return false;
    if (b1 < -kEdgeTolerance || b2 < -kEdgeTolerance || b1 + b2 > 1.0 + kEdgeTolerance) {
      return false;
    }
  }
  // Pass 2: the real hit on the 3D triangle.
  double t, b1, b2;
  const std::vector<glm::dvec3>& p = mesh_.points;
  if (!IntersectTriangle(ray, p[c[0]], p[c[1]], p[c[2]], &t, &b1, &b2)) return false;
  b1 = std::clamp(b1, 0.0, 1.0);
  b2 = std::clamp(b2, 0.0, 1.0 - b1);
  const double b0 = 1.0 - b1 - b2;
  auto pu = [&](int k) { return mesh_.u[k / mesh_.cols]; };
  auto pv = [&](int k) { return mesh_.v[k % mesh_.cols]; };
  hit->triangle = tri;
  hit->t = t;
  hit->b1 = b1;
  hit->b2 = b2;
  hit->u = std::clamp(b0 * pu(c[0]) + b1 * pu(c[1]) + b2 * pu(c[2]), 0.0, 1.0);
  hit->v = std::clamp(b0 * pv(c[0]) + b1 * pv(c[1]) + b2 * pv(c[2]), 0.0, 1.0);
  return true;
}

void HandLocator::Test(int tri, const Ray& ray, const glm::dvec2* q, TriangleHit* best) const {
  TriangleHit hit;
  if (!Hit(tri, ray, q, &hit)) return;
  if (best->triangle >= 0 && !(hit.t < best->t)) return;
  *best = hit;
}

template <typename Visit>
void HandLocator::Candidates(const Ray& ray, Visit visit) const {
  glm::dvec2 q;
  if (!bin_items_.empty() && ProjectRay(ray, &q)) {
    const glm::dvec2 r = (q - lo_) * inv_cell_;
    // Outside the base mesh's box (with a margin of one bin) no projectable triangle holds q.
    if (r.x >= -1.0 && r.y >= -1.0 && r.x <= bins_ + 1.0 && r.y <= bins_ + 1.0) {
      const int bx = std::clamp(int(std::floor(r.x)), 0, bins_ - 1);
      const int by = std::clamp(int(std::floor(r.y)), 0, bins_ - 1);
      const int b = by * bins_ + bx;
      for (int k = bin_start_[b]; k < bin_start_[b + 1]; ++k) visit(bin_items_[k], &q);
    }
  }
  for (int tri : always_) visit(tri, nullptr);
}

bool HandLocator::FirstHit(const Ray& ray, TriangleHit* hit) const {
  TriangleHit best;
  Candidates(ray, [&](int tri, const glm::dvec2* q) { Test(tri, ray, q, &best); });
  if (best.triangle < 0) return false;
  *hit = best;
  return true;
}

}  // namespace handsculpt
