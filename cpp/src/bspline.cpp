#include "handsculpt/bspline.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

#include "handsculpt/limits.hpp"

namespace handsculpt {

void ValidateParameters(const Parameters& p, const char* name) {
  for (int i = 0; i < kGridSize; ++i) {
    if (!std::isfinite(p[i])) {
      throw std::invalid_argument(std::string(name) + ": parameter " + std::to_string(i) +
                                  " is not finite");
    }
  }
  if (p[0] != 0.0 || p[kGridSize - 1] != 1.0) {
    throw std::invalid_argument(std::string(name) + ": expected 7 parameters from 0 to 1, got " +
                                std::to_string(p[0]) + " .. " + std::to_string(p[kGridSize - 1]));
  }
  for (int i = 1; i < kGridSize; ++i) {
    if (!(p[i] > p[i - 1])) {
      throw std::invalid_argument(std::string(name) + ": parameters must strictly increase, but [" +
                                  std::to_string(i - 1) + "] = " + std::to_string(p[i - 1]) +
                                  " >= [" + std::to_string(i) + "] = " + std::to_string(p[i]));
    }
    if (p[i] - p[i - 1] < kMinParameterStep) {
      throw std::invalid_argument(
          std::string(name) + ": parameters [" + std::to_string(i - 1) + "] and [" +
          std::to_string(i) + "] are " + ShortNumber(p[i] - p[i - 1]) +
          " apart, less than the 0.0001 accepted (a binding stores u and v in float32, which "
          "cannot tell the points of so narrow a span apart)");
    }
  }
}

Knots MakeKnots(const Parameters& p) {
  Knots k{};
  for (int i = 0; i < 4; ++i) {
    k[i] = 0.0;
    k[kKnotCount - 1 - i] = 1.0;
  }
  for (int i = 1; i < kGridSize - 1; ++i) k[i + 3] = p[i];
  return k;
}

int FindSpan(const Parameters& p, double x) {
  int s = 0;
  while (s < kSpanCount - 1 && x >= p[s + 1]) ++s;
  return s;
}

void BasisDerivatives(const Knots& U, int span, double x, int order, double ders[][4]) {
  constexpr int p = 3;
  const int K = span + p;  // knot span index: U[K] <= x < U[K+1]
  double ndu[p + 1][p + 1];
  double left[p + 1], right[p + 1];
  ndu[0][0] = 1.0;
  for (int j = 1; j <= p; ++j) {
    left[j] = x - U[K + 1 - j];
    right[j] = U[K + j] - x;
    double saved = 0.0;
    for (int r = 0; r < j; ++r) {
      ndu[j][r] = right[r + 1] + left[j - r];  // knot differences, lower triangle
      const double temp = ndu[r][j - 1] / ndu[j][r];
      ndu[r][j] = saved + right[r + 1] * temp;  // basis values, upper triangle
      saved = left[j - r] * temp;
    }
    ndu[j][j] = saved;
  }
  for (int j = 0; j <= p; ++j) ders[0][j] = ndu[j][p];

  double a[2][p + 1];
  for (int r = 0; r <= p; ++r) {
    int s1 = 0, s2 = 1;
    a[0][0] = 1.0;
    for (int k = 1; k <= order; ++k) {
      double d = 0.0;
      const int rk = r - k, pk = p - k;
      if (r >= k) {
        a[s2][0] = a[s1][0] / ndu[pk + 1][rk];
        d = a[s2][0] * ndu[rk][pk];
      }
      const int j1 = rk >= -1 ? 1 : -rk;
      const int j2 = (r - 1 <= pk) ? k - 1 : p - r;
      for (int j = j1; j <= j2; ++j) {
        a[s2][j] = (a[s1][j] - a[s1][j - 1]) / ndu[pk + 1][rk + j];
        d += a[s2][j] * ndu[rk + j][pk];
      }
      if (r <= pk) {
        a[s2][k] = -a[s1][k - 1] / ndu[pk + 1][r];
        d += a[s2][k] * ndu[r][pk];
      }
      ders[k][r] = d;
      std::swap(s1, s2);
    }
  }
  double factor = p;
  for (int k = 1; k <= order; ++k) {
    for (int j = 0; j <= p; ++j) ders[k][j] *= factor;
    factor *= (p - k);
  }
}

SpanPolynomials SpanPowerBasis(const Knots& knots, int span) {
  // Taylor expansion at the left end of the span; the basis is cubic there, so it is exact.
  const double x0 = knots[span + 3];
  const double h = knots[span + 4] - x0;
  double ders[4][4];
  BasisDerivatives(knots, span, x0, 3, ders);
  SpanPolynomials c{};
  const double scale[4] = {1.0, h, h * h / 2.0, h * h * h / 6.0};
  for (int j = 0; j < 4; ++j)
    for (int k = 0; k < 4; ++k) c[j][k] = ders[k][j] * scale[k];
  return c;
}

template <int N>
bool Tridiagonal<N>::Solve(double* rhs, int stride, int dim) const {
  std::array<double, N> c{};  // modified super-diagonal
  double denom = diag[0];
  if (denom == 0.0) return false;
  c[0] = super[0] / denom;
  for (int d = 0; d < dim; ++d) rhs[d] /= denom;
  for (int i = 1; i < N; ++i) {
    denom = diag[i] - sub[i] * c[i - 1];
    if (denom == 0.0) return false;
    c[i] = (i + 1 < N) ? super[i] / denom : 0.0;
    for (int d = 0; d < dim; ++d) {
      rhs[i * stride + d] = (rhs[i * stride + d] - sub[i] * rhs[(i - 1) * stride + d]) / denom;
    }
  }
  for (int i = N - 2; i >= 0; --i) {
    for (int d = 0; d < dim; ++d) rhs[i * stride + d] -= c[i] * rhs[(i + 1) * stride + d];
  }
  return true;
}
template struct Tridiagonal<5>;

CurveInterpolator::CurveInterpolator(const Parameters& p) : params_(p), knots_(MakeKnots(p)) {
  ValidateParameters(p, "parameters");
  for (int i = 1; i <= 5; ++i) {
    // At the interior knot p[i] only N_i, N_{i+1}, N_{i+2} are non-zero.
    double ders[1][4];
    BasisDerivatives(knots_, i, p[i], 0, ders);
    alpha_[i - 1] = ders[0][0];
    beta_[i - 1] = ders[0][1];
    gamma_[i - 1] = ders[0][2];
    system_.sub[i - 1] = alpha_[i - 1];
    system_.diag[i - 1] = beta_[i - 1];
    system_.super[i - 1] = gamma_[i - 1];
  }
}

void CurveInterpolator::Interpolate(const double* J, int js, double* E, int es, int dim) const {
  if (dim < 1 || dim > kMaxDim) {
    throw std::invalid_argument("dim: expected 1.." + std::to_string(kMaxDim) +
                                " values per point, got " + std::to_string(dim));
  }
  for (int d = 0; d < dim; ++d) {
    const double j0 = J[0 * js + d], j1 = J[1 * js + d];
    const double j5 = J[5 * js + d], j6 = J[6 * js + d];
    E[0 * es + d] = j0;
    E[1 * es + d] = j0 + (j1 - j0) / 3.0;
    E[8 * es + d] = j6;
    E[7 * es + d] = j6 - (j6 - j5) / 3.0;
  }
  // Unknowns E_2..E_6; rows i = 1..5 of the collocation system.
  double rhs[5 * kMaxDim];
  for (int i = 1; i <= 5; ++i)
    for (int d = 0; d < dim; ++d) rhs[(i - 1) * dim + d] = J[i * js + d];
  for (int d = 0; d < dim; ++d) {
    rhs[0 * dim + d] -= alpha_[0] * E[1 * es + d];
    rhs[4 * dim + d] -= gamma_[4] * E[7 * es + d];
  }
  // The collocation matrix of strictly increasing parameters is non-singular.
  system_.Solve(rhs, dim, dim);
  for (int i = 0; i < 5; ++i)
    for (int d = 0; d < dim; ++d) E[(i + 2) * es + d] = rhs[i * dim + d];
}

}  // namespace handsculpt
