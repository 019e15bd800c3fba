// The earlier method (paper §2): Bezier hand surface, base plane, parallel projection, blended
// extrusion. See earlier.hpp for the choices made.
#include "handsculpt/earlier.hpp"

#include <algorithm>
#include <cmath>
#include <glm/geometric.hpp>
#include <stdexcept>
#include <string>
#include <utility>

#include "handsculpt/parallel.hpp"
#include "handsculpt/surface.hpp"

namespace handsculpt {
namespace {

// A normal shorter than this relative to |H_u||H_v| is numerically meaningless (as HandSurface).
constexpr double kDegenerateSine = 1e-12;
// A blended direction (1 - alpha) N' + alpha N0 shorter than this is replaced by N0.
constexpr double kMinBlendLength = 1e-9;
// The parameter parallelogram is degenerate when sin(angle between e_u and e_v) is below this.
constexpr double kMinAxisSine = 1e-9;

void CheckParameter(double t, const char* name) {
  if (!(t >= 0.0 && t <= 1.0)) {
    throw std::invalid_argument(std::string(name) + ": expected a value in [0, 1], got " +
                                std::to_string(t));
  }
}

// Row sums R_i = sum_j B_j(v) J(i, j) of the net, then sum_i B_i(u) R_i.
glm::dvec3 Contract(const Grid7& g, const double* bu, const double* bv) {
  glm::dvec3 acc(0.0);
  for (int i = 0; i < kGridSize; ++i) {
    glm::dvec3 row(0.0);
    for (int j = 0; j < kGridSize; ++j) row += bv[j] * g[i * kGridSize + j];
    acc += bu[i] * row;
  }
  return acc;
}

// H, H_u, H_v at (u, v) from the Bernstein values (no allocation).
void Frame(const Grid7& g, double u, double v, glm::dvec3* h, glm::dvec3* hu, glm::dvec3* hv) {
  double bu0[kGridSize], bu1[kGridSize], bv0[kGridSize], bv1[kGridSize];
  Bernstein6(u, 0, bu0);
  Bernstein6(u, 1, bu1);
  Bernstein6(v, 0, bv0);
  Bernstein6(v, 1, bv1);
  glm::dvec3 p(0.0), pu(0.0), pv(0.0);
  for (int i = 0; i < kGridSize; ++i) {
    glm::dvec3 r0(0.0), r1(0.0);
    for (int j = 0; j < kGridSize; ++j) {
      const glm::dvec3& q = g[i * kGridSize + j];
      r0 += bv0[j] * q;
      r1 += bv1[j] * q;
    }
    p += bu0[i] * r0;
    pu += bu1[i] * r0;
    pv += bu0[i] * r1;
  }
  *h = p;
  *hu = pu;
  *hv = pv;
}

glm::dvec3 UnitNormal(const glm::dvec3& hu, const glm::dvec3& hv) {
  const glm::dvec3 n = glm::cross(hu, hv);
  const double len = glm::length(n);
  if (!(len > kDegenerateSine * glm::length(hu) * glm::length(hv)) || !(len > 0.0)) {
    return glm::dvec3(0.0);
  }
  return n / len;
}

// Eigenvector of the smallest eigenvalue of the symmetric 3x3 matrix a (cyclic Jacobi), and the
// eigenvalues in ascending order.
glm::dvec3 SmallestEigenvector(double a[3][3], double eig[3]) {
  double v[3][3] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  for (int sweep = 0; sweep < 64; ++sweep) {
    const double off = a[0][1] * a[0][1] + a[0][2] * a[0][2] + a[1][2] * a[1][2];
    const double diag = a[0][0] * a[0][0] + a[1][1] * a[1][1] + a[2][2] * a[2][2];
    if (off <= 1e-30 * diag || off == 0.0) break;
    for (int p = 0; p < 2; ++p) {
      for (int q = p + 1; q < 3; ++q) {
        if (a[p][q] == 0.0) continue;
        const double theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
        const double t =
            (theta >= 0 ? 1.0 : -1.0) / (std::abs(theta) + std::sqrt(theta * theta + 1));
        const double c = 1.0 / std::sqrt(t * t + 1), s = t * c;
        for (int k = 0; k < 3; ++k) {  // a = a J
          const double akp = a[k][p], akq = a[k][q];
          a[k][p] = c * akp - s * akq;
          a[k][q] = s * akp + c * akq;
        }
        for (int k = 0; k < 3; ++k) {  // a = J^T a
          const double apk = a[p][k], aqk = a[q][k];
          a[p][k] = c * apk - s * aqk;
          a[q][k] = s * apk + c * aqk;
        }
        for (int k = 0; k < 3; ++k) {  // v = v J
          const double vkp = v[k][p], vkq = v[k][q];
          v[k][p] = c * vkp - s * vkq;
          v[k][q] = s * vkp + c * vkq;
        }
      }
    }
  }
  int order[3] = {0, 1, 2};
  std::sort(order, order + 3, [&](int x, int y) { return a[x][x] < a[y][y]; });
  for (int k = 0; k < 3; ++k) eig[k] = a[order[k]][order[k]];
  const int m = order[0];
  return glm::normalize(glm::dvec3(v[0][m], v[1][m], v[2][m]));
}

bool Finite(const glm::dvec3& p) {
  return std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z);
}

// The (u, v) of a plane point r relative to the rectangle origin: r = u e_u + v e_v.
struct PlaneSolver {
  glm::dvec3 eu, ev;
  double aa, ab, bb, inv_det;
  PlaneSolver(const glm::dvec3& u, const glm::dvec3& v)
      : eu(u), ev(v), aa(glm::dot(u, u)), ab(glm::dot(u, v)), bb(glm::dot(v, v)) {
    inv_det = 1.0 / (aa * bb - ab * ab);
  }
  void Solve(const glm::dvec3& r, double* u, double* v) const {
    const double ra = glm::dot(eu, r), rb = glm::dot(ev, r);
    *u = (bb * ra - ab * rb) * inv_det;
    *v = (aa * rb - ab * ra) * inv_det;
  }
};

}  // namespace

void Bernstein6(double t, int order, double out[kGridSize]) {
  if (order < 0 || order > 2) throw std::invalid_argument("order: expected 0, 1 or 2");
  const int m = kBezierDegree - order;
  for (int i = 0; i < kGridSize; ++i) out[i] = 0.0;
  out[0] = 1.0;
  const double s = 1.0 - t;
  for (int d = 1; d <= m; ++d) {  // degree d from degree d - 1
    for (int i = d; i >= 0; --i) {
      out[i] = (i < d ? s * out[i] : 0.0) + (i > 0 ? t * out[i - 1] : 0.0);
    }
  }
  // d/dt of degree k from degree k - 1: B'_{i,k} = k (B_{i-1,k-1} - B_{i,k-1}).
  for (int k = m + 1; k <= kBezierDegree; ++k) {
    for (int i = k; i >= 0; --i) {
      out[i] = k * ((i > 0 ? out[i - 1] : 0.0) - (i < k ? out[i] : 0.0));
    }
  }
}

BezierHandSurface::BezierHandSurface(const Grid7& grid) { Refit(grid); }

void BezierHandSurface::Refit(const Grid7& grid) {
  ValidateFinite(grid, "grid7");
  grid_ = grid;
}

glm::dvec3 BezierHandSurface::Evaluate(double u, double v, int du, int dv) const {
  CheckParameter(u, "u");
  CheckParameter(v, "v");
  if (du < 0 || du > 2) throw std::invalid_argument("du: expected 0, 1 or 2");
  if (dv < 0 || dv > 2) throw std::invalid_argument("dv: expected 0, 1 or 2");
  double bu[kGridSize], bv[kGridSize];
  Bernstein6(u, du, bu);
  Bernstein6(v, dv, bv);
  return Contract(grid_, bu, bv);
}

void BezierHandSurface::EvaluateFrame(double u, double v, glm::dvec3* h, glm::dvec3* hu,
                                      glm::dvec3* hv) const {
  CheckParameter(u, "u");
  CheckParameter(v, "v");
  Frame(grid_, u, v, h, hu, hv);
}

glm::dvec3 BezierHandSurface::Normal(double u, double v) const {
  glm::dvec3 h, hu, hv;
  EvaluateFrame(u, v, &h, &hu, &hv);
  return UnitNormal(hu, hv);
}

std::size_t EarlierBinding::mapped_count() const {
  return std::size_t(std::count(mapped.begin(), mapped.end(), std::uint8_t(1)));
}

void EarlierBinding::Validate() const {
  const std::size_t n = distance.size();
  if (uv.size() != 2 * n)
    throw std::invalid_argument("uv: expected shape (n, 2) with n = distance's");
  if (mapped.size() != n)
    throw std::invalid_argument("mapped: expected shape (n,) with n = distance's");
  for (std::size_t i = 0; i < n; ++i) {
    if (!std::isfinite(distance[i])) {
      throw std::invalid_argument("distance: value " + std::to_string(i) + " is not finite");
    }
    if (mapped[i] > 1) {
      throw std::invalid_argument("mapped: value " + std::to_string(i) + " is not 0 or 1");
    }
    for (int a = 0; a < 2; ++a) {
      const float t = uv[2 * i + a];
      if (!std::isfinite(t) || (mapped[i] && !(t >= 0.0f && t <= 1.0f))) {
        throw std::invalid_argument("uv: value [" + std::to_string(i) + ", " + std::to_string(a) +
                                    "] is not finite or, mapped, outside [0, 1]");
      }
    }
  }
  if (!Finite(base_origin)) throw std::invalid_argument("base_origin: not finite");
  if (!Finite(rect_origin)) throw std::invalid_argument("rect_origin: not finite");
  if (!Finite(base_normal) || std::abs(glm::length(base_normal) - 1.0) > 1e-9) {
    throw std::invalid_argument("base_normal: expected a finite unit vector");
  }
  for (const auto& [axis, name] : {std::pair{axis_u, "axis_u"}, std::pair{axis_v, "axis_v"}}) {
    if (!Finite(axis) || !(glm::length(axis) > 0.0) ||
        std::abs(glm::dot(axis, base_normal)) > 1e-9 * glm::length(axis)) {
      throw std::invalid_argument(std::string(name) +
                                  ": expected a finite non-zero vector in the base plane");
    }
  }
  if (!(glm::length(glm::cross(axis_u, axis_v)) >
        kMinAxisSine * glm::length(axis_u) * glm::length(axis_v))) {
    throw std::invalid_argument("axis_v: parallel to axis_u");
  }
}

EarlierBinding BindEarlier(const float* vertices, std::size_t n, const Grid7& grid7) {
  ValidateFinite(grid7, "grid7");
  for (std::size_t k = 0; k < 3 * n; ++k) {
    if (!std::isfinite(vertices[k])) {
      throw std::invalid_argument("vertices: value [" + std::to_string(k / 3) + ", " +
                                  std::to_string(k % 3) + "] is not finite");
    }
  }
  // The least-squares plane of the bind grid.
  glm::dvec3 centroid(0.0);
  for (const glm::dvec3& p : grid7) centroid += p;
  centroid /= double(grid7.size());
  double cov[3][3] = {};
  for (const glm::dvec3& p : grid7) {
    const glm::dvec3 r = p - centroid;
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) cov[a][b] += r[a] * r[b];
  }
  double eig[3];
  glm::dvec3 normal = SmallestEigenvector(cov, eig);
  if (!(eig[2] > 0.0) || !(eig[1] > 1e-12 * eig[2])) {
    throw std::invalid_argument("grid7: the points are coincident or collinear: no base plane");
  }
  auto project = [&](const glm::dvec3& p) { return p - glm::dot(p - centroid, normal) * normal; };
  auto corner = [&](int i, int j) { return project(grid7[i * kGridSize + j]); };
  constexpr int e = kGridSize - 1;
  const glm::dvec3 c00 = corner(0, 0), c06 = corner(0, e), c60 = corner(e, 0), c66 = corner(e, e);
  glm::dvec3 eu = 0.5 * ((c60 - c00) + (c66 - c06));
  glm::dvec3 ev = 0.5 * ((c06 - c00) + (c66 - c60));
  // Remove the rounding left out of the plane.
  eu -= glm::dot(eu, normal) * normal;
  ev -= glm::dot(ev, normal) * normal;
  if (!(glm::length(glm::cross(eu, ev)) > kMinAxisSine * glm::length(eu) * glm::length(ev)) ||
      !(glm::length(eu) > 0.0) || !(glm::length(ev) > 0.0)) {
    throw std::invalid_argument("grid7: the corners span no parameter rectangle in the base plane");
  }
  // Orientation: like the new method's palm normal, else like e_u x e_v.
  const HandSurface bspline(grid7, UniformParameters(), UniformParameters());
  const glm::dvec3 palm = bspline.PalmNormal();
  double side = glm::dot(palm, normal);
  if (!(std::abs(side) > 1e-6)) side = glm::dot(glm::cross(eu, ev), normal);
  if (side < 0.0) normal = -normal;

  EarlierBinding b;
  b.base_origin = centroid;
  b.base_normal = normal;
  b.axis_u = eu;
  b.axis_v = ev;
  b.rect_origin = 0.25 * (c00 + c06 + c60 + c66) - 0.5 * (eu + ev);
  b.uv.assign(2 * n, 0.0f);
  b.distance.assign(n, 0.0f);
  b.mapped.assign(n, 0);
  const PlaneSolver solver(eu, ev);
  ParallelFor((n + kEarlierBlock - 1) / kEarlierBlock, [&](std::size_t task) {
    const std::size_t end = std::min(n, (task + 1) * kEarlierBlock);
    for (std::size_t i = task * kEarlierBlock; i < end; ++i) {
      const glm::dvec3 p(vertices[3 * i], vertices[3 * i + 1], vertices[3 * i + 2]);
      const double d = glm::dot(p - centroid, normal);
      double u, v;
      solver.Solve(p - d * normal - b.rect_origin, &u, &v);
      b.distance[i] = float(d);
      if (u >= 0.0 && u <= 1.0 && v >= 0.0 && v <= 1.0) {
        b.uv[2 * i] = float(u);
        b.uv[2 * i + 1] = float(v);
        b.mapped[i] = 1;
      }
    }
  });
  return b;
}

void DeformEarlier(const EarlierBinding& b, const float* vertices, std::size_t n,
                   const Grid7& grid7_now, double alpha, float* out) {
  if (n != b.size() || b.uv.size() != 2 * n || b.mapped.size() != n) {
    throw std::invalid_argument("vertices: the binding has " + std::to_string(b.size()) +
                                " vertices, got " + std::to_string(n));
  }
  ValidateFinite(grid7_now, "grid7");
  if (!(alpha >= 0.0 && alpha <= 1.0)) {
    throw std::invalid_argument("alpha: expected a value in [0, 1], got " + std::to_string(alpha));
  }
  if (n > 0 && out < vertices + 3 * n && vertices < out + 3 * n) {
    throw std::invalid_argument("out: must not overlap vertices (the rest positions)");
  }
  const glm::dvec3 n0 = b.base_normal;
  ParallelFor((n + kEarlierBlock - 1) / kEarlierBlock, [&](std::size_t task) {
    const std::size_t end = std::min(n, (task + 1) * kEarlierBlock);
    for (std::size_t i = task * kEarlierBlock; i < end; ++i) {
      if (!b.mapped[i]) {
        for (int a = 0; a < 3; ++a) out[3 * i + a] = vertices[3 * i + a];
        continue;
      }
      glm::dvec3 h, hu, hv;
      Frame(grid7_now, double(b.uv[2 * i]), double(b.uv[2 * i + 1]), &h, &hu, &hv);
      const glm::dvec3 normal = UnitNormal(hu, hv);
      glm::dvec3 dir = n0;
      if (normal != glm::dvec3(0.0)) {
        const glm::dvec3 blend = (1.0 - alpha) * normal + alpha * n0;
        const double len = glm::length(blend);
        if (len > kMinBlendLength) dir = blend / len;
      }
      const glm::dvec3 q = h + double(b.distance[i]) * dir;
      out[3 * i] = float(q.x);
      out[3 * i + 1] = float(q.y);
      out[3 * i + 2] = float(q.z);
    }
  });
}

}  // namespace handsculpt
