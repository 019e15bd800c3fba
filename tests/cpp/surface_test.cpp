// Tests of the hand grid (grid.hpp, paper §3.1) and the hand surface (surface.hpp, §3.2).
#include "handsculpt/surface.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <glm/geometric.hpp>
#include <glm/mat3x3.hpp>
#include <limits>
#include <random>
#include <stdexcept>
#include <vector>

#include "handsculpt/grid.hpp"

namespace handsculpt {
namespace {

// Double-precision round-off on coordinates of order 100, relative to the hand's extent.
constexpr double kRelTolerance = 1e-12;
// Affine maps amplify round-off by their condition number (a few units here).
constexpr double kAffineTolerance = 1e-10;
// Central-difference step for surface derivatives in parameter units.
constexpr double kDiffStep = 1e-5;
// Samples stay this far from knots so that differences never straddle a span boundary (where the
// third derivative jumps and the difference of S' loses its exactness).
constexpr double kKnotClearance = 1e-4;
// Relative error between an analytic derivative and its central difference: truncation
// h^2 |S'''| / 6 ~ 1e-10 * 3e4 (units of the extent ~150) and round-off eps |S| / h ~ 1e-9.
constexpr double kDiffTolerance = 1e-7;
// Single-precision patch coefficients: ~1e-7 relative, times the coefficient sums (~10).
constexpr double kFloatTolerance = 1e-5;

const double kNaN = std::numeric_limits<double>::quiet_NaN();
const double kInf = std::numeric_limits<double>::infinity();

int At7(int i, int j) { return i * kGridSize + j; }
int At5(int i, int j) { return i * kHandSize + j; }

double Extent(const Grid7& g) {
  glm::dvec3 lo = g[0], hi = g[0];
  for (const glm::dvec3& p : g) {
    lo = glm::min(lo, p);
    hi = glm::max(hi, p);
  }
  return glm::length(hi - lo);
}

// Strictly increasing parameters from 0 to 1 with random, clearly separated steps.
Parameters RandomParameters(std::mt19937_64& rng) {
  std::uniform_real_distribution<double> step(0.4, 1.6);
  double cum[kGridSize] = {0.0};
  for (int i = 1; i < kGridSize; ++i) cum[i] = cum[i - 1] + step(rng);
  Parameters p{};
  for (int i = 1; i < kGridSize - 1; ++i) p[i] = cum[i] / cum[kGridSize - 1];
  p[kGridSize - 1] = 1.0;
  return p;
}

// A cupped, irregular 5x5 hand of about 100 x 120 units: rows along x, columns along y.
Grid5 HandGrid5(std::mt19937_64& rng) {
  std::uniform_real_distribution<double> jitter(-2.0, 2.0);
  const double x[kHandSize] = {-40, -18, 0, 20, 38};
  const double y[kHandSize] = {0, 30, 55, 78, 100};
  Grid5 g{};
  for (int i = 0; i < kHandSize; ++i) {
    for (int j = 0; j < kHandSize; ++j) {
      const double xi = x[i] + jitter(rng), yj = y[j] + jitter(rng);
      g[At5(i, j)] = {xi, yj, 0.006 * xi * xi + 0.004 * (yj - 40) * (yj - 40) + jitter(rng)};
    }
  }
  return g;
}

// A curved, irregular 7x7 grid (the 5x5 hand extended by a border of 15).
Grid7 HandGrid7(std::mt19937_64& rng) { return ExtendGrid(HandGrid5(rng), 15.0); }

// ---------------------------------------------------------------------------------------------
// ExtendGrid

TEST(ExtendGridTest, CopiesInnerPointsAndProlongsEdges) {
  // Given an irregular 5x5 hand and a border of 12.5.
  std::mt19937_64 rng(201);
  const Grid5 g = HandGrid5(rng);
  constexpr double kBorder = 12.5;

  // When extending it.
  const Grid7 out = ExtendGrid(g, kBorder);

  // Then the inner 5x5 is the hand itself.
  for (int i = 0; i < kHandSize; ++i)
    for (int j = 0; j < kHandSize; ++j) EXPECT_EQ(out[At7(i + 1, j + 1)], g[At5(i, j)]);

  // And each edge point lies at distance `border` beyond its edge point, along the last segment.
  auto expect_prolonged = [&](glm::dvec3 ring, glm::dvec3 edge, glm::dvec3 inner) {
    const glm::dvec3 step = ring - edge;
    EXPECT_NEAR(glm::length(step), kBorder, kRelTolerance * 100);
    EXPECT_NEAR(glm::dot(glm::normalize(step), glm::normalize(edge - inner)), 1.0, 1e-12);
  };
  for (int k = 0; k < kHandSize; ++k) {
    expect_prolonged(out[At7(0, k + 1)], g[At5(0, k)], g[At5(1, k)]);
    expect_prolonged(out[At7(6, k + 1)], g[At5(4, k)], g[At5(3, k)]);
    expect_prolonged(out[At7(k + 1, 0)], g[At5(k, 0)], g[At5(k, 1)]);
    expect_prolonged(out[At7(k + 1, 6)], g[At5(k, 4)], g[At5(k, 3)]);
  }

  // And corners are offset along both outward edge directions of their corner hand point.
  auto unit = [](glm::dvec3 d) { return d / glm::length(d); };
  struct Corner {
    int oi, oj, ci, cj, ni, nj;  // ring corner, hand corner, hand neighbours' indices
  };
  const Corner corners[] = {
      {0, 0, 0, 0, 1, 1}, {0, 6, 0, 4, 1, 3}, {6, 0, 4, 0, 3, 1}, {6, 6, 4, 4, 3, 3}};
  for (const Corner& c : corners) {
    const glm::dvec3 h = g[At5(c.ci, c.cj)];
    const glm::dvec3 expected =
        h + kBorder * (unit(h - g[At5(c.ni, c.cj)]) + unit(h - g[At5(c.ci, c.nj)]));
    const glm::dvec3 got = out[At7(c.oi, c.oj)];
    EXPECT_NEAR(glm::length(got - expected), 0.0, kRelTolerance * 100) << c.oi << " " << c.oj;
  }
}

TEST(ExtendGridTest, ZeroBorderRepeatsEdgePoints) {
  // Given a hand, when extending with border 0, then the ring repeats the edge points.
  std::mt19937_64 rng(203);
  const Grid5 g = HandGrid5(rng);
  const Grid7 out = ExtendGrid(g, 0.0);
  for (int k = 0; k < kHandSize; ++k) {
    EXPECT_EQ(out[At7(0, k + 1)], g[At5(0, k)]);
    EXPECT_EQ(out[At7(6, k + 1)], g[At5(4, k)]);
    EXPECT_EQ(out[At7(k + 1, 0)], g[At5(k, 0)]);
    EXPECT_EQ(out[At7(k + 1, 6)], g[At5(k, 4)]);
  }
  EXPECT_EQ(out[At7(0, 0)], g[At5(0, 0)]);
  EXPECT_EQ(out[At7(6, 6)], g[At5(4, 4)]);
}

TEST(ExtendGridTest, RejectsBadBorderAndDegenerateGrids) {
  // Given a valid hand.
  std::mt19937_64 rng(205);
  const Grid5 g = HandGrid5(rng);
  // When the border is negative or not finite, then it throws.
  EXPECT_THROW(ExtendGrid(g, -1.0), std::invalid_argument);
  EXPECT_THROW(ExtendGrid(g, kNaN), std::invalid_argument);
  EXPECT_THROW(ExtendGrid(g, kInf), std::invalid_argument);
  // When an edge point coincides with its inner neighbour, then the direction is undefined.
  Grid5 coincident_row = g;
  coincident_row[At5(0, 2)] = coincident_row[At5(1, 2)];
  EXPECT_THROW(ExtendGrid(coincident_row, 5.0), std::invalid_argument);
  Grid5 coincident_column = g;
  coincident_column[At5(3, 4)] = coincident_column[At5(3, 3)];
  EXPECT_THROW(ExtendGrid(coincident_column, 5.0), std::invalid_argument);
  // When a point is not finite, then it throws.
  Grid5 bad = g;
  bad[At5(2, 2)].y = kNaN;
  EXPECT_THROW(ExtendGrid(bad, 5.0), std::invalid_argument);
}

// ---------------------------------------------------------------------------------------------
// UniformParameters, ChordParameters

TEST(ParametersTest, UniformIsISixths) {
  const Parameters p = UniformParameters();
  for (int i = 0; i < kGridSize; ++i) EXPECT_NEAR(p[i], i / 6.0, 1e-15) << i;
  EXPECT_EQ(p[0], 0.0);
  EXPECT_EQ(p[6], 1.0);
  EXPECT_NO_THROW(ValidateParameters(p, "uniform"));
}

TEST(ParametersTest, ChordParametersOfKnownSpacing) {
  // Given a planar grid at rows x_i and columns y_j, every line spaced alike.
  const double x[kGridSize] = {0, 2, 5, 9, 10, 13, 15};
  const double y[kGridSize] = {0, 1, 3, 6, 10, 11, 12};
  Grid7 g{};
  // Tilted out of the xy plane to make the chords genuinely 3D (lengths scale by sqrt(2)).
  for (int i = 0; i < kGridSize; ++i)
    for (int j = 0; j < kGridSize; ++j) g[At7(i, j)] = {x[i], y[j], x[i]};

  // When computing chord-length parameters.
  const Parameters u = ChordParameters(g, Direction::kU);
  const Parameters v = ChordParameters(g, Direction::kV);

  // Then they are the cumulative spacings over the totals.
  for (int k = 0; k < kGridSize; ++k) {
    EXPECT_NEAR(u[k], x[k] / 15.0, 1e-15) << k;
    EXPECT_NEAR(v[k], y[k] / 12.0, 1e-15) << k;
  }
  EXPECT_EQ(u[6], 1.0);
  EXPECT_EQ(v[6], 1.0);
}

TEST(ParametersTest, ChordParametersAverageNormalisedLines) {
  // Given rows whose spacing differs from column to column: x_ij = X_i + j * s_i.
  const double big_x[kGridSize] = {0, 10, 25, 30, 50, 60, 64};
  const double s[kGridSize] = {0, 1, 0, 4, 2, 7, 9};
  Grid7 g{};
  for (int i = 0; i < kGridSize; ++i)
    for (int j = 0; j < kGridSize; ++j) g[At7(i, j)] = {big_x[i] + j * s[i], 5.0 * j, 0.0};

  // When computing u parameters.
  const Parameters u = ChordParameters(g, Direction::kU);

  // Then each is the mean over the 7 columns of the normalised cumulative chord.
  for (int k = 0; k < kGridSize; ++k) {
    double mean = 0.0;
    for (int j = 0; j < kGridSize; ++j) {
      const double total = (big_x[6] + j * s[6]) - (big_x[0] + j * s[0]);
      mean += ((big_x[k] + j * s[k]) - (big_x[0] + j * s[0])) / total / kGridSize;
    }
    EXPECT_NEAR(u[k], mean, 1e-14) << k;
  }
}

TEST(ParametersTest, ChordParametersSkipCollapsedLines) {
  // Given the known-spacing grid with column 0 collapsed to a single point: that line has no
  // length to normalise, so the average runs over the 6 others.
  const double x[kGridSize] = {0, 2, 5, 9, 10, 13, 15};
  Grid7 g{};
  for (int i = 0; i < kGridSize; ++i) {
    for (int j = 0; j < kGridSize; ++j) {
      g[At7(i, j)] = j == 0 ? glm::dvec3(0.0, -5.0, 0.0) : glm::dvec3(x[i], 2.0 * j, 0.0);
    }
  }

  // When computing u parameters, then they are those of the intact columns.
  const Parameters u = ChordParameters(g, Direction::kU);
  for (int k = 0; k < kGridSize; ++k) EXPECT_NEAR(u[k], x[k] / 15.0, 1e-15) << k;
}

TEST(ParametersTest, ChordParametersRejectCoincidentRows) {
  // Given a grid whose rows 2 and 3 coincide.
  std::mt19937_64 rng(207);
  Grid7 g = HandGrid7(rng);
  for (int j = 0; j < kGridSize; ++j) g[At7(3, j)] = g[At7(2, j)];
  // When computing u parameters, then it throws; v parameters are still defined.
  EXPECT_THROW(ChordParameters(g, Direction::kU), std::invalid_argument);
  EXPECT_NO_THROW(ChordParameters(g, Direction::kV));
  // And a zero border collapses the outer rows and columns in both directions.
  const Grid7 zero = ExtendGrid(HandGrid5(rng), 0.0);
  EXPECT_THROW(ChordParameters(zero, Direction::kU), std::invalid_argument);
  EXPECT_THROW(ChordParameters(zero, Direction::kV), std::invalid_argument);
  // And a non-finite grid is rejected.
  Grid7 bad = HandGrid7(rng);
  bad[At7(4, 4)].z = kInf;
  EXPECT_THROW(ChordParameters(bad, Direction::kU), std::invalid_argument);
}

// ---------------------------------------------------------------------------------------------
// HandSurface

struct Fixture {
  Grid7 grid;
  Parameters u, v;
};

Fixture CurvedHand(std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  Fixture f;
  f.grid = HandGrid7(rng);
  f.u = ChordParameters(f.grid, Direction::kU);
  f.v = ChordParameters(f.grid, Direction::kV);
  return f;
}

TEST(HandSurfaceTest, InterpolatesTheGrid) {
  for (std::uint64_t seed : {301, 302, 303}) {
    // Given a curved hand with chord-length parameters.
    const Fixture f = CurvedHand(seed);
    const HandSurface surface(f.grid, f.u, f.v);
    const double tol = kRelTolerance * Extent(f.grid);
    // When evaluating at (u_i, v_j), then the grid point comes back.
    for (int i = 0; i < kGridSize; ++i) {
      for (int j = 0; j < kGridSize; ++j) {
        const glm::dvec3 s = surface.Evaluate(f.u[i], f.v[j]);
        EXPECT_NEAR(glm::length(s - f.grid[At7(i, j)]), 0.0, tol) << i << " " << j;
      }
    }
    EXPECT_EQ(surface.params_u(), f.u);
    EXPECT_EQ(surface.params_v(), f.v);
    EXPECT_EQ(surface.knots_u(), MakeKnots(f.u));
    EXPECT_EQ(surface.knots_v(), MakeKnots(f.v));
  }
}

TEST(HandSurfaceTest, ReproducesBilinearGridExactly) {
  // Given a grid sampled from S(u, v) = A + B u + C v + D u v at random parameters: bilinear
  // data is linear along every row and column, so each 1D interpolation reproduces it.
  std::mt19937_64 rng(305);
  std::uniform_real_distribution<double> coef(-100.0, 100.0), unit(0.0, 1.0);
  auto random_vec = [&] { return glm::dvec3(coef(rng), coef(rng), coef(rng)); };
  for (int trial = 0; trial < 5; ++trial) {
    const glm::dvec3 a = random_vec(), b = random_vec(), c = random_vec(), d = random_vec();
    const Parameters u = RandomParameters(rng), v = RandomParameters(rng);
    Grid7 g{};
    for (int i = 0; i < kGridSize; ++i)
      for (int j = 0; j < kGridSize; ++j) g[At7(i, j)] = a + b * u[i] + c * v[j] + d * u[i] * v[j];

    // When fitting.
    const HandSurface surface(g, u, v);
    const double tol = kRelTolerance * 10 * Extent(g);

    // Then S and its derivatives are the bilinear ones everywhere.
    for (int k = 0; k < 200; ++k) {
      const double x = unit(rng), y = unit(rng);
      EXPECT_NEAR(glm::length(surface.Evaluate(x, y) - (a + b * x + c * y + d * x * y)), 0.0, tol);
      EXPECT_NEAR(glm::length(surface.Evaluate(x, y, 1, 0) - (b + d * y)), 0.0, tol * 100);
      EXPECT_NEAR(glm::length(surface.Evaluate(x, y, 0, 1) - (c + d * x)), 0.0, tol * 100);
      EXPECT_NEAR(glm::length(surface.Evaluate(x, y, 1, 1) - d), 0.0, tol * 1e3);
      EXPECT_NEAR(glm::length(surface.Evaluate(x, y, 2, 0)), 0.0, tol * 1e4);
      EXPECT_NEAR(glm::length(surface.Evaluate(x, y, 0, 2)), 0.0, tol * 1e4);
    }
    // Including the corners of the domain.
    EXPECT_NEAR(glm::length(surface.Evaluate(1.0, 1.0) - (a + b + c + d)), 0.0, tol);
    EXPECT_NEAR(glm::length(surface.Evaluate(0.0, 1.0) - (a + c)), 0.0, tol);
  }
}

TEST(HandSurfaceTest, IsAffineInvariant) {
  // Given a curved hand and an affine map x -> M x + t.
  const Fixture f = CurvedHand(307);
  const glm::dmat3 m(glm::dvec3(1.2, 0.3, -0.4), glm::dvec3(-0.2, 0.9, 0.5),
                     glm::dvec3(0.6, -0.1, 1.1));
  const glm::dvec3 t(15.0, -40.0, 7.5);
  Grid7 moved{};
  for (int k = 0; k < kGridSize * kGridSize; ++k) moved[k] = m * f.grid[k] + t;

  // When fitting both grids with the same parameters.
  const HandSurface surface(f.grid, f.u, f.v);
  const HandSurface moved_surface(moved, f.u, f.v);

  // Then the fit of the moved grid has the moved control points (the basis sums to 1).
  const double tol = kAffineTolerance * Extent(moved);
  for (int k = 0; k < kControlSize * kControlSize; ++k) {
    const glm::dvec3 expected = m * surface.control_points()[k] + t;
    EXPECT_NEAR(glm::length(moved_surface.control_points()[k] - expected), 0.0, tol) << k;
  }
}

TEST(HandSurfaceTest, DerivativesMatchFiniteDifferences) {
  // Given a curved hand.
  const Fixture f = CurvedHand(309);
  const HandSurface s(f.grid, f.u, f.v);
  const double tol = kDiffTolerance * Extent(f.grid);
  std::mt19937_64 rng(311);
  std::uniform_real_distribution<double> inner(0.001, 0.999);
  auto clear_of_knots = [](double x, const Parameters& p) {
    for (double knot : p) {
      if (std::abs(x - knot) < kKnotClearance) return false;
    }
    return true;
  };
  const double h = kDiffStep;
  for (int k = 0; k < 100; ++k) {
    const double u = inner(rng), v = inner(rng);
    if (!clear_of_knots(u, f.u) || !clear_of_knots(v, f.v)) continue;
    // When differencing positions and first derivatives.
    const glm::dvec3 su = (s.Evaluate(u + h, v) - s.Evaluate(u - h, v)) / (2 * h);
    const glm::dvec3 sv = (s.Evaluate(u, v + h) - s.Evaluate(u, v - h)) / (2 * h);
    const glm::dvec3 suu = (s.Evaluate(u + h, v, 1, 0) - s.Evaluate(u - h, v, 1, 0)) / (2 * h);
    const glm::dvec3 svv = (s.Evaluate(u, v + h, 0, 1) - s.Evaluate(u, v - h, 0, 1)) / (2 * h);
    const glm::dvec3 suv = (s.Evaluate(u, v + h, 1, 0) - s.Evaluate(u, v - h, 1, 0)) / (2 * h);
    // Then the analytic derivatives agree (S' is quadratic along its own direction inside a
    // span, so those differences are exact up to round-off).
    EXPECT_NEAR(glm::length(s.Evaluate(u, v, 1, 0) - su), 0.0, tol) << u << " " << v;
    EXPECT_NEAR(glm::length(s.Evaluate(u, v, 0, 1) - sv), 0.0, tol) << u << " " << v;
    EXPECT_NEAR(glm::length(s.Evaluate(u, v, 2, 0) - suu), 0.0, tol * 10) << u << " " << v;
    EXPECT_NEAR(glm::length(s.Evaluate(u, v, 0, 2) - svv), 0.0, tol * 10) << u << " " << v;
    EXPECT_NEAR(glm::length(s.Evaluate(u, v, 1, 1) - suv), 0.0, tol * 10) << u << " " << v;
    // And the mixed derivative is symmetric.
    const glm::dvec3 svu = (s.Evaluate(u + h, v, 0, 1) - s.Evaluate(u - h, v, 0, 1)) / (2 * h);
    EXPECT_NEAR(glm::length(s.Evaluate(u, v, 1, 1) - svu), 0.0, tol * 10) << u << " " << v;
  }
}

TEST(HandSurfaceTest, FrameAndNormalAreConsistent) {
  // Given a curved hand.
  const Fixture f = CurvedHand(313);
  const HandSurface s(f.grid, f.u, f.v);
  const double tol = kRelTolerance * 10 * Extent(f.grid);
  std::mt19937_64 rng(315);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  for (int k = 0; k < 200; ++k) {
    const double u = k == 0 ? 0.0 : k == 1 ? 1.0 : unit(rng);
    const double v = k == 0 ? 1.0 : k == 1 ? 0.0 : unit(rng);
    // When evaluating the frame and the normal.
    glm::dvec3 p, pu, pv;
    s.EvaluateFrame(u, v, &p, &pu, &pv);
    const glm::dvec3 n = s.Normal(u, v);
    // Then the frame equals Evaluate's derivatives.
    EXPECT_NEAR(glm::length(p - s.Evaluate(u, v)), 0.0, tol);
    EXPECT_NEAR(glm::length(pu - s.Evaluate(u, v, 1, 0)), 0.0, tol);
    EXPECT_NEAR(glm::length(pv - s.Evaluate(u, v, 0, 1)), 0.0, tol);
    // And the normal is a unit vector perpendicular to S_u and S_v, oriented as S_u x S_v.
    EXPECT_NEAR(glm::length(n), 1.0, 1e-12);
    EXPECT_NEAR(glm::dot(n, glm::normalize(pu)), 0.0, 1e-12);
    EXPECT_NEAR(glm::dot(n, glm::normalize(pv)), 0.0, 1e-12);
    EXPECT_GT(glm::dot(n, glm::cross(pu, pv)), 0.0);
    // And EvaluateNet on the surface's own net is Evaluate.
    EXPECT_NEAR(glm::length(s.EvaluateNet(s.control_points(), u, v) - p), 0.0, tol);
  }
}

TEST(HandSurfaceTest, PalmIsAtTheDocumentedParameters) {
  // Given a curved hand, then the palm centre is at (u_3, (v_1 + v_2) / 2).
  const Fixture f = CurvedHand(317);
  const HandSurface s(f.grid, f.u, f.v);
  const SurfacePoint palm = s.PalmParameters();
  EXPECT_EQ(palm.u, f.u[3]);
  EXPECT_DOUBLE_EQ(palm.v, 0.5 * (f.v[1] + f.v[2]));
  EXPECT_EQ(s.PalmCenter(), s.Evaluate(palm.u, palm.v));
  EXPECT_EQ(s.PalmNormal(), s.Normal(palm.u, palm.v));
  // The cupped test hand opens towards +z.
  EXPECT_GT(s.PalmNormal().z, 0.9);
}

TEST(HandSurfaceTest, PatchTableEvaluatesLikeEvaluate) {
  // Given a curved hand and its patch table.
  const Fixture f = CurvedHand(319);
  const HandSurface s(f.grid, f.u, f.v);
  PatchTable table;
  s.Patches(s.control_points(), &table);
  const double tol = kFloatTolerance * Extent(f.grid);
  std::mt19937_64 rng(321);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  for (int a = 0; a < kSpanCount; ++a) {
    for (int b = 0; b < kSpanCount; ++b) {
      const float* c = table.data() + (a * kSpanCount + b) * kPatchFloats;
      for (int k = 0; k < 20; ++k) {
        const double ls = k == 0 ? 0.0 : k == 1 ? 1.0 : unit(rng);
        const double lt = k == 0 ? 0.0 : k == 1 ? 1.0 : unit(rng);
        // When summing s^p t^q c[((p * 4 + q) * 3) + axis].
        glm::dvec3 sum(0.0);
        for (int p = 0; p < 4; ++p)
          for (int q = 0; q < 4; ++q)
            for (int axis = 0; axis < 3; ++axis)
              sum[axis] += std::pow(ls, p) * std::pow(lt, q) * c[(p * 4 + q) * 3 + axis];
        // Then it is S at the matching global parameters.
        const double u = f.u[a] + ls * (f.u[a + 1] - f.u[a]);
        const double v = f.v[b] + lt * (f.v[b + 1] - f.v[b]);
        EXPECT_NEAR(glm::length(sum - s.Evaluate(std::min(u, 1.0), std::min(v, 1.0))), 0.0, tol)
            << "patch " << a << "," << b << " at " << ls << "," << lt;
      }
    }
  }
}

TEST(HandSurfaceTest, PatchTableOfANetDifferenceIsTheSurfaceDifference) {
  // Given two hands fitted with the same parameters.
  const Fixture f = CurvedHand(323);
  std::mt19937_64 rng(325);
  std::uniform_real_distribution<double> bend(-10.0, 10.0), unit(0.0, 1.0);
  Grid7 bent = f.grid;
  for (glm::dvec3& p : bent) p += glm::dvec3(0.0, 0.0, bend(rng));
  const HandSurface s0(f.grid, f.u, f.v), s1(bent, f.u, f.v);
  ControlNet delta;
  for (int k = 0; k < kControlSize * kControlSize; ++k) {
    delta[k] = s1.control_points()[k] - s0.control_points()[k];
  }

  // When tabulating the difference net.
  PatchTable table;
  s0.Patches(delta, &table);

  // Then each patch evaluates to S1 - S0 (the spline is linear in its net).
  const double tol = kFloatTolerance * Extent(f.grid);
  for (int k = 0; k < 500; ++k) {
    const double u = unit(rng), v = unit(rng);
    const int a = FindSpan(f.u, u), b = FindSpan(f.v, v);
    const double ls = (u - f.u[a]) / (f.u[a + 1] - f.u[a]);
    const double lt = (v - f.v[b]) / (f.v[b + 1] - f.v[b]);
    const float* c = table.data() + (a * kSpanCount + b) * kPatchFloats;
    glm::dvec3 sum(0.0);
    for (int p = 0; p < 4; ++p)
      for (int q = 0; q < 4; ++q)
        for (int axis = 0; axis < 3; ++axis)
          sum[axis] += std::pow(ls, p) * std::pow(lt, q) * c[(p * 4 + q) * 3 + axis];
    EXPECT_NEAR(glm::length(sum - (s1.Evaluate(u, v) - s0.Evaluate(u, v))), 0.0, tol);
  }
}

TEST(HandSurfaceTest, RefitEqualsConstructingAnew) {
  // Given a surface fitted to one hand.
  const Fixture f = CurvedHand(327);
  std::mt19937_64 rng(329);
  Grid7 other = HandGrid7(rng);
  HandSurface refitted(f.grid, f.u, f.v);

  // When refitting it to another grid with the same parameters.
  refitted.Refit(other);
  const HandSurface fresh(other, f.u, f.v);

  // Then control points and grid are those of a fresh fit.
  for (int k = 0; k < kControlSize * kControlSize; ++k) {
    EXPECT_EQ(refitted.control_points()[k], fresh.control_points()[k]) << k;
  }
  EXPECT_EQ(refitted.grid(), other);
  // And a non-finite grid is rejected.
  other[At7(3, 3)].x = kNaN;
  EXPECT_THROW(refitted.Refit(other), std::invalid_argument);
}

TEST(HandSurfaceTest, RejectsInvalidInput) {
  // Given a valid hand.
  const Fixture f = CurvedHand(331);
  // When parameters or the grid are invalid, then construction throws.
  Parameters bad_u = f.u;
  bad_u[2] = bad_u[3];
  EXPECT_THROW(HandSurface(f.grid, bad_u, f.v), std::invalid_argument);
  Parameters bad_v = f.v;
  bad_v[6] = 0.9;
  EXPECT_THROW(HandSurface(f.grid, f.u, bad_v), std::invalid_argument);
  Grid7 bad_grid = f.grid;
  bad_grid[At7(0, 6)].z = kInf;
  EXPECT_THROW(HandSurface(bad_grid, f.u, f.v), std::invalid_argument);
  // When evaluating outside the domain or beyond second derivatives, then it throws.
  const HandSurface s(f.grid, f.u, f.v);
  EXPECT_THROW(s.Evaluate(-0.01, 0.5), std::invalid_argument);
  EXPECT_THROW(s.Evaluate(0.5, 1.01), std::invalid_argument);
  EXPECT_THROW(s.Evaluate(kNaN, 0.5), std::invalid_argument);
  EXPECT_THROW(s.Evaluate(0.5, 0.5, 3, 0), std::invalid_argument);
  EXPECT_THROW(s.Evaluate(0.5, 0.5, 0, -1), std::invalid_argument);
  EXPECT_THROW(s.Normal(1.5, 0.5), std::invalid_argument);
}

TEST(HandSurfaceTest, EvaluateManyMatchesEvaluate) {
  // Given a curved hand and 10000 random parameter pairs (several tasks).
  const Fixture f = CurvedHand(333);
  const HandSurface s(f.grid, f.u, f.v);
  std::mt19937_64 rng(335);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  constexpr std::size_t kCount = 10000;
  std::vector<double> uv(2 * kCount);
  for (double& x : uv) x = unit(rng);

  // When evaluating them in bulk.
  std::vector<double> points(3 * kCount), du(3 * kCount), normals(3 * kCount);
  EvaluateMany(s, uv.data(), kCount, 0, 0, points.data());
  EvaluateMany(s, uv.data(), kCount, 1, 0, du.data());
  NormalsMany(s, uv.data(), kCount, normals.data());

  // Then each row is the single-point result.
  for (std::size_t k = 0; k < kCount; ++k) {
    const glm::dvec3 p = s.Evaluate(uv[2 * k], uv[2 * k + 1]);
    const glm::dvec3 d = s.Evaluate(uv[2 * k], uv[2 * k + 1], 1, 0);
    const glm::dvec3 n = s.Normal(uv[2 * k], uv[2 * k + 1]);
    for (int a = 0; a < 3; ++a) {
      EXPECT_EQ(points[3 * k + a], p[a]);
      EXPECT_EQ(du[3 * k + a], d[a]);
      EXPECT_EQ(normals[3 * k + a], n[a]);
    }
  }
  // And an out-of-range or non-finite parameter is rejected.
  uv[2 * 500 + 1] = 1.5;
  EXPECT_THROW(EvaluateMany(s, uv.data(), kCount, 0, 0, points.data()), std::invalid_argument);
  uv[2 * 500 + 1] = kNaN;
  EXPECT_THROW(NormalsMany(s, uv.data(), kCount, normals.data()), std::invalid_argument);
}

}  // namespace
}  // namespace handsculpt
