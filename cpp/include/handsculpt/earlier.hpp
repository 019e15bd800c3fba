// The earlier method of the paper's authors (paper §2): a Bezier hand surface whose control points
// are the 7x7 grid points, a base plane fitted to the hand held flat at bind, parallel projection
// of every vertex onto that plane, and the blended extrusion
//   Q = H'(u, v) + d [(1 - alpha) N'(u, v) + alpha N0]_I.
//
// Choices the paper leaves open (the README's "earlier method" section repeats them):
// - Base plane: through the centroid of the 49 bind-time grid points, with the least-squares
//   normal (the eigenvector of the smallest eigenvalue of their covariance, i.e. the last right
//   singular vector of the centred points). N0 is oriented like the new method's palm normal:
//   the normal S_u x S_v of the B-spline hand surface (uniform parameters) at its palm centre,
//   or, where that is undefined or in the plane, like e_u x e_v below.
// - Parameter rectangle ("uniform subdivision of the base plane"): the parallelogram of the bind
//   grid's corners projected onto the plane. With c_ij the plane projection of J(i, j),
//     e_u = ((c_60 - c_00) + (c_66 - c_06)) / 2   (along the rows, J(0,*) to J(6,*)),
//     e_v = ((c_06 - c_00) + (c_66 - c_60)) / 2   (along the columns),
//     origin = (c_00 + c_06 + c_60 + c_66) / 4 - (e_u + e_v) / 2,
//   a projected vertex P = origin + u e_u + v e_v (solved in the plane). For a flat grid of
//   evenly spaced rows and columns (a parallelogram) this is exact: H(u, v) = P at bind.
//   Vertices whose (u, v) falls outside [0, 1]^2 are unmapped and never move.
// - d: the signed distance of the vertex to the base plane along N0 (positive on N0's side).
// - N'(u, v): the unit normal H_u x H_v of the current Bezier surface. Where it is undefined, or
//   the blend (1 - alpha) N' + alpha N0 has (numerically) zero length, N0 is used instead.
// - No border weights (the earlier paper had none): every mapped vertex follows the surface fully.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <glm/vec3.hpp>
#include <vector>

#include "handsculpt/grid.hpp"

namespace handsculpt {

inline constexpr int kBezierDegree = kGridSize - 1;  // 6

// The degree 6x6 Bezier tensor-product surface H(u, v) = sum_ij B_i(u) B_j(v) J(i, j) with the
// 7x7 grid as control net (u follows the rows i, v the columns j, as for HandSurface).
class BezierHandSurface {
 public:
  // Throws std::invalid_argument naming "grid7" on a non-finite point.
  explicit BezierHandSurface(const Grid7& grid);

  // Replaces the control net (no allocation). Throws like the constructor.
  void Refit(const Grid7& grid);

  const Grid7& control_points() const { return grid_; }

  // The partial derivative d^(du+dv) H / du^du dv^dv at (u, v) in [0, 1]^2, du, dv in 0..2.
  glm::dvec3 Evaluate(double u, double v, int du = 0, int dv = 0) const;
  // Position and first partial derivatives at (u, v).
  void EvaluateFrame(double u, double v, glm::dvec3* h, glm::dvec3* hu, glm::dvec3* hv) const;
  // Unit normal H_u x H_v; the zero vector where the surface is degenerate.
  glm::dvec3 Normal(double u, double v) const;

 private:
  Grid7 grid_{};
};

// Bernstein polynomials of degree 6 at t (out[i] = B_i(t)) and their derivatives of order `order`
// (0..2) with respect to t.
void Bernstein6(double t, int order, double out[kGridSize]);

// Per-vertex mapping of a mesh onto the base plane, plus the plane.
struct EarlierBinding {
  std::vector<float> uv;             // (n, 2) parameters in [0, 1]^2 (0 where unmapped)
  std::vector<float> distance;       // (n,) signed distance to the base plane along base_normal
  std::vector<std::uint8_t> mapped;  // (n,) 1 where (u, v) lies in the parameter rectangle
  glm::dvec3 base_origin{0.0};       // centroid of the bind grid (a point of the plane)
  glm::dvec3 base_normal{0.0, 0.0, 1.0};  // N0, unit length
  glm::dvec3 rect_origin{0.0};            // the plane point of (u, v) = (0, 0)
  glm::dvec3 axis_u{1.0, 0.0, 0.0};       // e_u: the plane point of (u, v) is
  glm::dvec3 axis_v{0.0, 1.0, 0.0};       // rect_origin + u e_u + v e_v

  std::size_t size() const { return distance.size(); }
  std::size_t mapped_count() const;

  // Checks a binding restored from saved arrays (sizes, finiteness, ranges, a unit normal, axes in
  // the plane). Throws std::invalid_argument naming the offending field.
  void Validate() const;
};

// Vertices per task of BindEarlier / DeformEarlier: fixed, so results never depend on the thread
// count.
inline constexpr std::size_t kEarlierBlock = 4096;

// Fits the base plane to the bind grid (the hand held flat) and maps n vertices (xyz, flat) onto
// it. Threaded. Throws std::invalid_argument naming "vertices" (a non-finite value) or "grid7"
// (non-finite, or no plane or parameter rectangle: collinear points, degenerate corners).
EarlierBinding BindEarlier(const float* vertices, std::size_t n, const Grid7& grid7);

// Writes the n deformed vertices Q = H'(u, v) + d [(1 - alpha) N'(u, v) + alpha N0]_I to out
// (n * 3 floats, not overlapping vertices); unmapped vertices are copied from `vertices`.
// Threaded, allocation-free, identical for any thread count. Throws std::invalid_argument naming
// "vertices" (count differs from the binding), "grid7" (non-finite), "alpha" (not in [0, 1]) or
// "out" (overlaps vertices).
void DeformEarlier(const EarlierBinding& binding, const float* vertices, std::size_t n,
                   const Grid7& grid7_now, double alpha, float* out);

}  // namespace handsculpt
