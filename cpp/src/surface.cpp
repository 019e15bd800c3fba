#include "handsculpt/surface.hpp"

#include <cmath>
#include <glm/geometric.hpp>
#include <stdexcept>
#include <string>

#include "handsculpt/parallel.hpp"

namespace handsculpt {

HandSurface::HandSurface(const Grid7& grid, const Parameters& u, const Parameters& v)
    : interp_u_((ValidateParameters(u, "u"), u)), interp_v_((ValidateParameters(v, "v"), v)) {
  for (int s = 0; s < kSpanCount; ++s) {
    span_u_[s] = SpanPowerBasis(interp_u_.knots(), s);
    span_v_[s] = SpanPowerBasis(interp_v_.knots(), s);
  }
  Refit(grid);
}

void HandSurface::Refit(const Grid7& grid) {
  ValidateFinite(grid, "grid7");
  grid_ = grid;
  Fit();
}

void HandSurface::Fit() {
  // Equation (3): along v for each of the 7 rows, J[a][0..6] -> E[a][0..8].
  std::array<glm::dvec3, kGridSize * kControlSize> E;
  for (int a = 0; a < kGridSize; ++a) {
    interp_v_.Interpolate(&grid_[a * kGridSize].x, 3, &E[a * kControlSize].x, 3, 3);
  }
  // Equation (2): along u for each of the 9 columns, E[0..6][n] -> P[0..8][n].
  for (int n = 0; n < kControlSize; ++n) {
    interp_u_.Interpolate(&E[n].x, 3 * kControlSize, &control_[n].x, 3 * kControlSize, 3);
  }
}

namespace {

void CheckParameter(double x, const char* name) {
  if (!(x >= 0.0 && x <= 1.0)) {
    throw std::invalid_argument(std::string("uv: ") + name + " = " + std::to_string(x) +
                                " is outside [0, 1]");
  }
}

}  // namespace

glm::dvec3 HandSurface::Evaluate(double u, double v, int du, int dv) const {
  if (du < 0 || du > 2 || dv < 0 || dv > 2) {
    throw std::invalid_argument("du, dv: expected derivative orders in 0..2");
  }
  CheckParameter(u, "u");
  CheckParameter(v, "v");
  const int su = FindSpan(params_u(), u), sv = FindSpan(params_v(), v);
  double nu[3][4], nv[3][4];
  BasisDerivatives(knots_u(), su, u, du, nu);
  BasisDerivatives(knots_v(), sv, v, dv, nv);
  glm::dvec3 s(0.0);
  for (int a = 0; a < 4; ++a) {
    glm::dvec3 row(0.0);
    for (int b = 0; b < 4; ++b) row += nv[dv][b] * control_[(su + a) * kControlSize + sv + b];
    s += nu[du][a] * row;
  }
  return s;
}

glm::dvec3 HandSurface::EvaluateNet(const ControlNet& net, double u, double v) const {
  const int su = FindSpan(params_u(), u), sv = FindSpan(params_v(), v);
  double nu[1][4], nv[1][4];
  BasisDerivatives(knots_u(), su, u, 0, nu);
  BasisDerivatives(knots_v(), sv, v, 0, nv);
  glm::dvec3 s(0.0);
  for (int a = 0; a < 4; ++a) {
    glm::dvec3 row(0.0);
    for (int b = 0; b < 4; ++b) row += nv[0][b] * net[(su + a) * kControlSize + sv + b];
    s += nu[0][a] * row;
  }
  return s;
}

void HandSurface::EvaluateFrame(double u, double v, glm::dvec3* s, glm::dvec3* su_out,
                                glm::dvec3* sv_out) const {
  const int su = FindSpan(params_u(), u), sv = FindSpan(params_v(), v);
  double nu[2][4], nv[2][4];
  BasisDerivatives(knots_u(), su, u, 1, nu);
  BasisDerivatives(knots_v(), sv, v, 1, nv);
  glm::dvec3 p(0.0), pu(0.0), pv(0.0);
  for (int a = 0; a < 4; ++a) {
    glm::dvec3 row(0.0), row_v(0.0);
    for (int b = 0; b < 4; ++b) {
      const glm::dvec3& c = control_[(su + a) * kControlSize + sv + b];
      row += nv[0][b] * c;
      row_v += nv[1][b] * c;
    }
    p += nu[0][a] * row;
    pu += nu[1][a] * row;
    pv += nu[0][a] * row_v;
  }
  *s = p;
  *su_out = pu;
  *sv_out = pv;
}

glm::dvec3 HandSurface::Normal(double u, double v) const {
  CheckParameter(u, "u");
  CheckParameter(v, "v");
  glm::dvec3 s, su, sv;
  EvaluateFrame(u, v, &s, &su, &sv);
  const glm::dvec3 n = glm::cross(su, sv);
  const double len = glm::length(n);
  // A normal shorter than this relative to |S_u||S_v| is numerically meaningless.
  constexpr double kDegenerateSine = 1e-12;
  if (!(len > kDegenerateSine * glm::length(su) * glm::length(sv)) || !(len > 0.0)) {
    return glm::dvec3(0.0);
  }
  return n / len;
}

SurfacePoint HandSurface::PalmParameters() const {
  return {params_u()[3], 0.5 * (params_v()[1] + params_v()[2])};
}

glm::dvec3 HandSurface::PalmCenter() const {
  const SurfacePoint p = PalmParameters();
  return Evaluate(p.u, p.v);
}

glm::dvec3 HandSurface::PalmNormal() const {
  const SurfacePoint p = PalmParameters();
  return Normal(p.u, p.v);
}

void HandSurface::Patches(const ControlNet& control, PatchTable* table) const {
  for (int a = 0; a < kSpanCount; ++a) {
    for (int b = 0; b < kSpanCount; ++b) {
      // T[m][q] = sum_n P[a+m][b+n] cv[n][q], then C[p][q] = sum_m cu[m][p] T[m][q].
      glm::dvec3 T[4][4];
      for (int m = 0; m < 4; ++m) {
        for (int q = 0; q < 4; ++q) {
          glm::dvec3 acc(0.0);
          for (int n = 0; n < 4; ++n)
            acc += span_v_[b][n][q] * control[(a + m) * kControlSize + b + n];
          T[m][q] = acc;
        }
      }
      float* c = table->data() + (a * kSpanCount + b) * kPatchFloats;
      for (int p = 0; p < 4; ++p) {
        for (int q = 0; q < 4; ++q) {
          glm::dvec3 acc(0.0);
          for (int m = 0; m < 4; ++m) acc += span_u_[a][m][p] * T[m][q];
          float* dst = c + (p * 4 + q) * 3;
          dst[0] = float(acc.x);
          dst[1] = float(acc.y);
          dst[2] = float(acc.z);
        }
      }
    }
  }
}

namespace {

// Points per task of the threaded evaluators.
constexpr std::size_t kEvalBlock = 4096;

void CheckParameters(const double* uv, std::size_t n) {
  for (std::size_t k = 0; k < n; ++k) {
    for (int c = 0; c < 2; ++c) {
      const double x = uv[2 * k + c];
      if (!(x >= 0.0 && x <= 1.0)) {
        throw std::invalid_argument("uv: row " + std::to_string(k) + " has " +
                                    (c == 0 ? "u" : "v") + " = " + std::to_string(x) +
                                    ", expected a finite value in [0, 1]");
      }
    }
  }
}

}  // namespace

void EvaluateMany(const HandSurface& surface, const double* uv, std::size_t n, int du, int dv,
                  double* out) {
  if (du < 0 || du > 2 || dv < 0 || dv > 2) {
    throw std::invalid_argument("du, dv: expected derivative orders in 0..2, got " +
                                std::to_string(du) + ", " + std::to_string(dv));
  }
  CheckParameters(uv, n);
  ParallelFor((n + kEvalBlock - 1) / kEvalBlock, [&](std::size_t task) {
    const std::size_t end = std::min(n, (task + 1) * kEvalBlock);
    for (std::size_t k = task * kEvalBlock; k < end; ++k) {
      const glm::dvec3 p = surface.Evaluate(uv[2 * k], uv[2 * k + 1], du, dv);
      out[3 * k] = p.x;
      out[3 * k + 1] = p.y;
      out[3 * k + 2] = p.z;
    }
  });
}

void NormalsMany(const HandSurface& surface, const double* uv, std::size_t n, double* out) {
  CheckParameters(uv, n);
  ParallelFor((n + kEvalBlock - 1) / kEvalBlock, [&](std::size_t task) {
    const std::size_t end = std::min(n, (task + 1) * kEvalBlock);
    for (std::size_t k = task * kEvalBlock; k < end; ++k) {
      const glm::dvec3 p = surface.Normal(uv[2 * k], uv[2 * k + 1]);
      out[3 * k] = p.x;
      out[3 * k + 1] = p.y;
      out[3 * k + 2] = p.z;
    }
  });
}

}  // namespace handsculpt
