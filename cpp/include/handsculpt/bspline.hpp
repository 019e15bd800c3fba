// One-dimensional cubic B-spline machinery for the hand surface (paper §3.2).
//
// The hand surface interpolates 7 data points per row and column at parameters p[0..6] with
// p[0] = 0 and p[6] = 1. Its knot vector is clamped and puts the interior data parameters on the
// interior knots: {0,0,0,0,p1,p2,p3,p4,p5,1,1,1,1} (13 knots, 9 control points, 6 spans).
#pragma once

#include <array>
#include <cstddef>

namespace handsculpt {

// Number of data points along each direction of the extended grid (5 hand points + 2 border).
inline constexpr int kGridSize = 7;
// Number of control points along each direction of the spline.
inline constexpr int kControlSize = kGridSize + 2;
// Number of knots of the clamped cubic knot vector.
inline constexpr int kKnotCount = kControlSize + 4;
// Number of polynomial spans (patches) along each direction.
inline constexpr int kSpanCount = kGridSize - 1;

using Parameters = std::array<double, kGridSize>;
using Knots = std::array<double, kKnotCount>;

// Throws std::invalid_argument unless p is finite, starts at 0, ends at 1 and strictly increases.
void ValidateParameters(const Parameters& p, const char* name);

// The clamped cubic knot vector for data parameters p.
Knots MakeKnots(const Parameters& p);

// Index s in [0, kSpanCount) of the span [p[s], p[s+1]] that contains x (x = 1 is in the last).
int FindSpan(const Parameters& p, double x);

// Values and first two derivatives of the 4 basis functions N_{s..s+3} that are non-zero on span
// s at x: ders[k][j] is the k-th derivative of N_{s+j}. (Piegl & Tiller's DersBasisFuns.)
void BasisDerivatives(const Knots& knots, int span, double x, int order, double ders[][4]);

// Power-basis coefficients of the 4 basis functions on span s in the local coordinate
// t = (x - p[s]) / (p[s+1] - p[s]): N_{s+j}(x) = sum_k c[j][k] t^k.
using SpanPolynomials = std::array<std::array<double, 4>, 4>;
SpanPolynomials SpanPowerBasis(const Knots& knots, int span);

// ---------------------------------------------------------------------------------------------
// Tridiagonal systems

// A tridiagonal system, solved by the Thomas algorithm without pivoting: the collocation matrices
// of cubic interpolation at the knots are totally positive, so elimination without pivoting is
// stable for them.
template <int N>
struct Tridiagonal {
  std::array<double, N> sub{};    // sub[i] multiplies x[i-1] in row i (sub[0] unused)
  std::array<double, N> diag{};   // diag[i] multiplies x[i]
  std::array<double, N> super{};  // super[i] multiplies x[i+1] in row i (super[N-1] unused)

  // Solves A x = rhs in place for `dim` interleaved right-hand sides (rhs[i*stride + c]).
  // Returns false if a pivot vanishes.
  bool Solve(double* rhs, int stride, int dim) const;
};

// Interpolation along one direction: the 9 control points of the cubic B-spline through 7 data
// values with the paper's end conditions E1 = E0 + D0/3 and E7 = J6 - D6/3, where D0 = J1 - J0 and
// D6 = J6 - J5 (end derivatives equal to the end chords divided by their parameter steps).
class CurveInterpolator {
 public:
  explicit CurveInterpolator(const Parameters& p);

  // The most values per point Interpolate takes (the hand surface interpolates xyz).
  static constexpr int kMaxDim = 3;

  // data: 7 points of `dim` values (1..kMaxDim) with stride `data_stride` between points;
  // control: 9 points with stride `control_stride`. Writes the control points. Throws
  // std::invalid_argument for a dim outside 1..kMaxDim.
  void Interpolate(const double* data, int data_stride, double* control, int control_stride,
                   int dim) const;

  const Parameters& parameters() const { return params_; }
  const Knots& knots() const { return knots_; }

 private:
  Parameters params_;
  Knots knots_;
  // alpha_i, beta_i, gamma_i of the paper: N_i, N_{i+1}, N_{i+2} at p[i] for i = 1..5.
  std::array<double, 5> alpha_{}, beta_{}, gamma_{};
  Tridiagonal<5> system_;
};

}  // namespace handsculpt
