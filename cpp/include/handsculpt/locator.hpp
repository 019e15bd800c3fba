// The triangulated hand model and the two-pass projection (paper §4).
//
// Pass 1 ray-projects the 7x7 grid onto the plane pi through the palm centre (normal: the surface
// normal there), giving the 2D base mesh; a vertex's projection is located in that mesh through a
// bin grid. Pass 2 intersects the ray with the 3D triangles so found (equation 6) and converts the
// barycentric coordinates of the hit to surface parameters (u, v).
#pragma once

#include <array>
#include <cstdint>
#include <glm/vec2.hpp>
#include <glm/vec3.hpp>
#include <vector>

#include "handsculpt/grid.hpp"
#include "handsculpt/projection.hpp"

namespace handsculpt {

// 6 x 6 quads of two triangles each.
inline constexpr int kTriangleCount = kSpanCount * kSpanCount * 2;

// A rows x cols grid of points with a surface parameter per row (u) and per column (v),
// triangulated as the paper triangulates the 7x7 hand grid: the hand model itself, or a finer
// tessellation of the spline surface.
struct GridMesh {
  int rows = 0, cols = 0;
  std::vector<glm::dvec3> points;  // rows * cols, row-major
  std::vector<double> u, v;        // rows, cols
  int triangle_count() const { return 2 * (rows - 1) * (cols - 1); }
};

// The 7x7 hand grid with its parameters as a GridMesh.
GridMesh HandMesh(const Grid7& grid, const Parameters& u, const Parameters& v);

// The corners of triangle k = (i * 6 + j) * 2 + h as grid indices i * 7 + j:
// h = 0: J(i,j), J(i,j+1), J(i+1,j+1); h = 1: J(i,j), J(i+1,j+1), J(i+1,j) (the paper's
// tri_{i,j,#}).
std::array<int, 3> TriangleCorners(int triangle);
// The same for a grid of `cols` columns.
std::array<int, 3> TriangleCorners(int triangle, int cols);

// Where a ray meets a triangle of the hand model.
struct TriangleHit {
  int triangle = -1;
  double t = 0.0;           // ray parameter
  double b1 = 0.0;          // barycentric weight of the second corner
  double b2 = 0.0;          // barycentric weight of the third corner
  double u = 0.0, v = 0.0;  // surface parameters interpolated from the corners
};

// Equation (6) and the barycentric test: intersects the ray with triangle (a, b, c). Returns false
// if the ray is parallel to the triangle's plane, the triangle is degenerate, the hit lies before
// t_min, or outside the triangle by more than a tolerance.
bool IntersectTriangle(const Ray& ray, const glm::dvec3& a, const glm::dvec3& b,
                       const glm::dvec3& c, double* t, double* b1, double* b2);

// Barycentric coordinates of q in the 2D triangle (a, b, c); false if it is degenerate.
bool Barycentric2D(const glm::dvec2& q, const glm::dvec2& a, const glm::dvec2& b,
                   const glm::dvec2& c, double* b1, double* b2);

class HandLocator {
 public:
  // Builds the base mesh of `grid` (parameters u, v) for `proj`, with plane pi through
  // `palm_center` with normal `palm_normal` (unit). Throws std::invalid_argument when the
  // projection cannot map onto pi (a parallel direction lying in pi, P_c in pi).
  HandLocator(const Grid7& grid, const Parameters& u, const Parameters& v, const Projection& proj,
              const glm::dvec3& palm_center, const glm::dvec3& palm_normal);
  // The same for any triangulated grid (a tessellation of the spline, say).
  HandLocator(GridMesh mesh, const Projection& proj, const glm::dvec3& palm_center,
              const glm::dvec3& palm_normal);

  // The first hit of the ray on the triangulated hand (smallest t >= ray.t_min).
  bool FirstHit(const Ray& ray, TriangleHit* hit) const;

  // The base-mesh point of direction d from P_c (central) or of point x (parallel); false where a
  // central ray does not reach pi's side of P_c.
  bool ProjectRay(const Ray& ray, glm::dvec2* q) const;

  // The triangulated grid it locates on.
  const GridMesh& mesh() const { return mesh_; }

  // Triangles that do not project onto pi and are tested for every ray.
  const std::vector<int>& always_tested() const { return always_; }

 private:
  bool ProjectPoint(const glm::dvec3& x, glm::dvec2* q) const;
  // The hit of `triangle` (pass 1 first when q is given); false if none.
  bool Hit(int triangle, const Ray& ray, const glm::dvec2* q, TriangleHit* hit) const;
  void Test(int triangle, const Ray& ray, const glm::dvec2* q, TriangleHit* best) const;
  // Calls visit(triangle, q or nullptr) for every candidate triangle of the ray.
  template <typename Visit>
  void Candidates(const Ray& ray, Visit visit) const;

  ProjectionMode mode_;
  glm::dvec3 origin_{0.0};  // P_c (central)
  glm::dvec3 normal_{0.0};  // pi's normal, oriented along the rays
  glm::dvec3 e1_{0.0}, e2_{0.0};
  glm::dvec3 direction_{0.0};  // parallel rays
  GridMesh mesh_;
  int bins_ = 16;                  // bins per side of the acceleration grid over the base mesh
  std::vector<glm::dvec2> base_;   // the 2D base mesh
  std::vector<char> projected_;    // per point: whether it projects onto pi
  glm::dvec2 lo_{0.0}, hi_{0.0}, inv_cell_{0.0};
  std::vector<int> bin_start_, bin_items_;  // CSR lists of triangles per bin
  std::vector<int> always_;                 // triangles that do not project (tested for all rays)
};

}  // namespace handsculpt
