// The hand surface (paper §3.2): the bicubic B-spline with 9x9 control points that interpolates
// the 7x7 hand grid at fixed parameters (u_i, v_j).
#pragma once

#include <array>
#include <cstddef>
#include <glm/vec3.hpp>

#include "handsculpt/bspline.hpp"
#include "handsculpt/grid.hpp"

namespace handsculpt {

// control[m * 9 + n] multiplies N_m(u) N_n(v); u follows the grid rows (thumb to little finger),
// v the columns (palm to fingertip).
using ControlNet = std::array<glm::dvec3, kControlSize * kControlSize>;

// The bicubic polynomial of one span pair in local coordinates s, t in [0, 1]:
// S(s, t) = sum_{p,q} s^p t^q c[((p * 4 + q) * 3) + axis], in single precision for the kernels.
inline constexpr int kPatchCount = kSpanCount * kSpanCount;
inline constexpr int kPatchFloats = 4 * 4 * 3;
using PatchTable = std::array<float, kPatchCount * kPatchFloats>;

// The point of the parameter domain taken as the palm centre (the paper's J_{4,4} does not fit a
// 0..6 grid): the middle finger's row u_3, halfway between the first joint (column 1, at 2/3 from
// the wrist to the knuckle) and the knuckle (column 2), i.e. v = (v_1 + v_2) / 2.
struct SurfacePoint {
  double u = 0.0, v = 0.0;
};

class HandSurface {
 public:
  // Fits the surface through `grid` at parameters u (rows) and v (columns).
  // Throws std::invalid_argument on invalid parameters or a non-finite grid.
  HandSurface(const Grid7& grid, const Parameters& u, const Parameters& v);

  // Refits to a new grid with the same parameters (one tridiagonal solve per row, then per
  // column; no allocation).
  void Refit(const Grid7& grid);

  const Parameters& params_u() const { return interp_u_.parameters(); }
  const Parameters& params_v() const { return interp_v_.parameters(); }
  const Knots& knots_u() const { return interp_u_.knots(); }
  const Knots& knots_v() const { return interp_v_.knots(); }
  const ControlNet& control_points() const { return control_; }
  const Grid7& grid() const { return grid_; }

  // The partial derivative d^(du+dv) S / du^du dv^dv at (u, v) in [0, 1]^2, du, dv in 0..2.
  glm::dvec3 Evaluate(double u, double v, int du = 0, int dv = 0) const;
  // The point at (u, v) of the spline with another control net on this surface's knots (the
  // bind-pose net, say). u and v must lie in [0, 1].
  glm::dvec3 EvaluateNet(const ControlNet& net, double u, double v) const;
  // Position and first partial derivatives at (u, v).
  void EvaluateFrame(double u, double v, glm::dvec3* s, glm::dvec3* su, glm::dvec3* sv) const;
  // Unit normal S_u x S_v at (u, v); the zero vector where the surface is degenerate.
  glm::dvec3 Normal(double u, double v) const;

  // The palm centre's parameters, position and unit normal (see SurfacePoint).
  SurfacePoint PalmParameters() const;
  glm::dvec3 PalmCenter() const;
  glm::dvec3 PalmNormal() const;

  // The power-basis patches of the spline with control net `control` (this surface's knots), in
  // the layout of PatchTable. The net may be a difference of two nets (the spline is linear in it).
  void Patches(const ControlNet& control, PatchTable* table) const;

 private:
  void Fit();

  CurveInterpolator interp_u_, interp_v_;
  std::array<SpanPolynomials, kSpanCount> span_u_{}, span_v_{};
  Grid7 grid_{};
  ControlNet control_{};
};

// Evaluates `surface` at n parameter pairs uv[2k], uv[2k+1] (threaded). Writes 3 doubles per
// point. Throws std::invalid_argument on a non-finite or out-of-range parameter.
void EvaluateMany(const HandSurface& surface, const double* uv, std::size_t n, int du, int dv,
                  double* out);
// Unit normals at n parameter pairs (zero where degenerate), threaded.
void NormalsMany(const HandSurface& surface, const double* uv, std::size_t n, double* out);

}  // namespace handsculpt
