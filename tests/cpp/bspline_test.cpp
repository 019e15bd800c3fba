// Tests of the one-dimensional cubic B-spline machinery (bspline.hpp, paper §3.2).
#include "handsculpt/bspline.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <random>
#include <stdexcept>
#include <vector>

namespace handsculpt {
namespace {

// Round-off of a well-conditioned 5x5 solve or of a few basis recurrences in double precision.
constexpr double kSolveTolerance = 1e-12;
// Basis values are sums of products of ratios in [0, 1]; a few ulps of 1.
constexpr double kBasisTolerance = 1e-13;
// Central-difference step for the first derivative: truncation h^2 N''' / 6 stays near 1e-8.
constexpr double kDiffStep = 1e-5;
// Relative error accepted between an analytic derivative and its central difference.
constexpr double kDiffTolerance = 1e-6;
// Interpolation residuals: data of order 1 through a solve with condition number of order 10.
constexpr double kInterpTolerance = 1e-12;

// Strictly increasing parameters from 0 to 1 with random, clearly separated steps.
Parameters RandomParameters(std::mt19937_64& rng) {
  std::uniform_real_distribution<double> step(0.3, 1.7);
  double cum[kGridSize] = {0.0};
  for (int i = 1; i < kGridSize; ++i) cum[i] = cum[i - 1] + step(rng);
  Parameters p{};
  for (int i = 0; i < kGridSize; ++i) p[i] = cum[i] / cum[kGridSize - 1];
  p[0] = 0.0;
  p[kGridSize - 1] = 1.0;
  return p;
}

// The uniform parameters i / 6 written out, independent of UniformParameters().
Parameters Uniform() { return {0.0, 1.0 / 6, 2.0 / 6, 3.0 / 6, 4.0 / 6, 5.0 / 6, 1.0}; }

// Independent reference: the Cox-de Boor recursion N_{i,deg}(x) on half-open spans, x in [0, 1).
double CoxDeBoor(const Knots& k, int i, int deg, double x) {
  if (deg == 0) return (k[i] <= x && x < k[i + 1]) ? 1.0 : 0.0;
  double value = 0.0;
  const double left = k[i + deg] - k[i];
  const double right = k[i + deg + 1] - k[i + 1];
  if (left > 0.0) value += (x - k[i]) / left * CoxDeBoor(k, i, deg - 1, x);
  if (right > 0.0) value += (k[i + deg + 1] - x) / right * CoxDeBoor(k, i + 1, deg - 1, x);
  return value;
}

// Dense Gaussian elimination with partial pivoting: the reference for the Thomas algorithm.
std::vector<double> DenseSolve(std::vector<std::vector<double>> a, std::vector<double> b) {
  const int n = int(b.size());
  for (int col = 0; col < n; ++col) {
    int pivot = col;
    for (int r = col + 1; r < n; ++r) {
      if (std::abs(a[r][col]) > std::abs(a[pivot][col])) pivot = r;
    }
    std::swap(a[col], a[pivot]);
    std::swap(b[col], b[pivot]);
    for (int r = col + 1; r < n; ++r) {
      const double f = a[r][col] / a[col][col];
      for (int c = col; c < n; ++c) a[r][c] -= f * a[col][c];
      b[r] -= f * b[col];
    }
  }
  std::vector<double> x(n);
  for (int r = n - 1; r >= 0; --r) {
    double s = b[r];
    for (int c = r + 1; c < n; ++c) s -= a[r][c] * x[c];
    x[r] = s / a[r][r];
  }
  return x;
}

// The dense matrix of a tridiagonal system.
std::vector<std::vector<double>> Dense(const Tridiagonal<5>& t) {
  std::vector<std::vector<double>> a(5, std::vector<double>(5, 0.0));
  for (int i = 0; i < 5; ++i) {
    a[i][i] = t.diag[i];
    if (i > 0) a[i][i - 1] = t.sub[i];
    if (i < 4) a[i][i + 1] = t.super[i];
  }
  return a;
}

// Evaluates the spline with 9 control values (stride `stride`) at x by Cox-de Boor.
double SplineValue(const Knots& k, const double* control, int stride, double x) {
  double s = 0.0;
  for (int n = 0; n < kControlSize; ++n) s += CoxDeBoor(k, n, 3, x) * control[n * stride];
  return s;
}

// Derivative of order `order` of the spline at x, through BasisDerivatives on x's span.
double SplineDerivative(const Parameters& p, const Knots& k, const double* control, int stride,
                        double x, int order) {
  const int span = FindSpan(p, x);
  double ders[3][4];
  BasisDerivatives(k, span, x, order, ders);
  double s = 0.0;
  for (int j = 0; j < 4; ++j) s += ders[order][j] * control[(span + j) * stride];
  return s;
}

// ---------------------------------------------------------------------------------------------
// Tridiagonal<5>::Solve

TEST(TridiagonalTest, MatchesDenseSolveForInterleavedRightHandSides) {
  // Given a random diagonally dominant system and 3 right-hand sides interleaved with stride 4.
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> off(-1.0, 1.0), rhs_value(-10.0, 10.0);
  Tridiagonal<5> t;
  for (int i = 0; i < 5; ++i) {
    t.sub[i] = i > 0 ? off(rng) : 0.0;
    t.super[i] = i < 4 ? off(rng) : 0.0;
    t.diag[i] = 2.5 + off(rng);
  }
  constexpr int kStride = 4, kDim = 3;
  constexpr double kPadding = -12345.0;  // a sentinel the solve must leave alone
  double rhs[5 * kStride];
  std::vector<std::vector<double>> columns(kDim, std::vector<double>(5));
  for (int i = 0; i < 5; ++i) {
    for (int c = 0; c < kDim; ++c) {
      rhs[i * kStride + c] = columns[c][i] = rhs_value(rng);
    }
    rhs[i * kStride + 3] = kPadding;
  }

  // When solving all of them in one call.
  ASSERT_TRUE(t.Solve(rhs, kStride, kDim));

  // Then each column equals the dense solution and the padding is untouched.
  for (int c = 0; c < kDim; ++c) {
    const std::vector<double> x = DenseSolve(Dense(t), columns[c]);
    for (int i = 0; i < 5; ++i) EXPECT_NEAR(rhs[i * kStride + c], x[i], kSolveTolerance) << i;
  }
  for (int i = 0; i < 5; ++i) EXPECT_EQ(rhs[i * kStride + 3], kPadding);
}

TEST(TridiagonalTest, RecoversKnownSolution) {
  // Given the collocation-like matrix of uniform cubic interpolation and a chosen solution.
  Tridiagonal<5> t;
  for (int i = 0; i < 5; ++i) {
    t.sub[i] = 1.0 / 6;
    t.diag[i] = 2.0 / 3;
    t.super[i] = 1.0 / 6;
  }
  const double x[5] = {1.0, -2.0, 3.5, 0.25, -7.0};
  double rhs[5];
  for (int i = 0; i < 5; ++i) {
    rhs[i] = t.diag[i] * x[i] + (i > 0 ? t.sub[i] * x[i - 1] : 0.0) +
             (i < 4 ? t.super[i] * x[i + 1] : 0.0);
  }

  // When solving for one right-hand side.
  ASSERT_TRUE(t.Solve(rhs, 1, 1));

  // Then the chosen solution comes back.
  for (int i = 0; i < 5; ++i) EXPECT_NEAR(rhs[i], x[i], kSolveTolerance) << i;
}

TEST(TridiagonalTest, ZeroPivotReturnsFalse) {
  // Given a system whose first pivot is zero and one whose second pivot vanishes in elimination.
  Tridiagonal<5> first;
  Tridiagonal<5> second;
  for (int i = 0; i < 5; ++i) {
    first.diag[i] = second.diag[i] = 1.0;
    first.sub[i] = second.sub[i] = 1.0;
    first.super[i] = second.super[i] = 1.0;
  }
  first.diag[0] = 0.0;
  // Row 1's pivot is diag[1] - sub[1] * super[0] / diag[0] = 1 - 1 = 0.
  double rhs_first[5] = {1, 2, 3, 4, 5};
  double rhs_second[5] = {1, 2, 3, 4, 5};

  // When solving, then both report failure.
  EXPECT_FALSE(first.Solve(rhs_first, 1, 1));
  EXPECT_FALSE(second.Solve(rhs_second, 1, 1));
}

// ---------------------------------------------------------------------------------------------
// Knots, FindSpan, ValidateParameters

TEST(KnotsTest, ClampedKnotVectorHoldsInteriorParameters) {
  // Given random parameters.
  std::mt19937_64 rng(3);
  const Parameters p = RandomParameters(rng);

  // When making the knot vector.
  const Knots k = MakeKnots(p);

  // Then it is {0,0,0,0,p1..p5,1,1,1,1}.
  for (int i = 0; i < 4; ++i) {
    EXPECT_EQ(k[i], 0.0);
    EXPECT_EQ(k[kKnotCount - 1 - i], 1.0);
  }
  for (int i = 1; i <= 5; ++i) EXPECT_EQ(k[i + 3], p[i]);
}

TEST(FindSpanTest, KnotsStartTheirSpanAndOneIsInTheLast) {
  // Given random parameters.
  std::mt19937_64 rng(5);
  const Parameters p = RandomParameters(rng);

  // When locating knots, midpoints and points just below knots, then spans are [p_s, p_{s+1}).
  for (int s = 0; s < kSpanCount; ++s) {
    EXPECT_EQ(FindSpan(p, p[s]), s);
    EXPECT_EQ(FindSpan(p, 0.5 * (p[s] + p[s + 1])), s);
    if (s > 0) EXPECT_EQ(FindSpan(p, std::nextafter(p[s], 0.0)), s - 1);
  }
  EXPECT_EQ(FindSpan(p, 1.0), kSpanCount - 1);
}

TEST(ValidateParametersTest, AcceptsValidAndRejectsInvalid) {
  // Given valid uniform and random parameters, they pass.
  std::mt19937_64 rng(7);
  EXPECT_NO_THROW(ValidateParameters(Uniform(), "p"));
  EXPECT_NO_THROW(ValidateParameters(RandomParameters(rng), "p"));

  // When corrupting them one way at a time, then each is rejected.
  auto with = [](int i, double x) {
    Parameters p = Uniform();
    p[i] = x;
    return p;
  };
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  EXPECT_THROW(ValidateParameters(with(3, nan), "p"), std::invalid_argument);
  EXPECT_THROW(ValidateParameters(with(3, inf), "p"), std::invalid_argument);
  EXPECT_THROW(ValidateParameters(with(0, nan), "p"), std::invalid_argument);
  EXPECT_THROW(ValidateParameters(with(6, inf), "p"), std::invalid_argument);
  EXPECT_THROW(ValidateParameters(with(0, 0.01), "p"), std::invalid_argument);  // start != 0
  EXPECT_THROW(ValidateParameters(with(0, -0.1), "p"), std::invalid_argument);
  EXPECT_THROW(ValidateParameters(with(6, 0.99), "p"), std::invalid_argument);  // end != 1
  EXPECT_THROW(ValidateParameters(with(6, 1.01), "p"), std::invalid_argument);
  EXPECT_THROW(ValidateParameters(with(3, 2.0 / 6), "p"), std::invalid_argument);  // repeated
  EXPECT_THROW(ValidateParameters(with(3, 0.2), "p"), std::invalid_argument);      // decreasing
  EXPECT_THROW(ValidateParameters(with(5, 1.0), "p"), std::invalid_argument);  // repeats the end
}

TEST(ValidateParametersTest, MessageNamesTheArgument) {
  // Given non-increasing parameters, when validating under the name "params_v".
  Parameters p = Uniform();
  p[2] = p[1];
  try {
    ValidateParameters(p, "params_v");
    FAIL() << "expected std::invalid_argument";
  } catch (const std::invalid_argument& e) {
    // Then the message names it.
    EXPECT_NE(std::string(e.what()).find("params_v"), std::string::npos) << e.what();
  }
}

// ---------------------------------------------------------------------------------------------
// BasisDerivatives

TEST(BasisTest, PartitionOfUnityAndNonNegative) {
  // Given random parameters and random points (knots included).
  std::mt19937_64 rng(13);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  for (int trial = 0; trial < 20; ++trial) {
    const Parameters p = RandomParameters(rng);
    const Knots k = MakeKnots(p);
    std::vector<double> xs = {0.0, 1.0};
    for (int i = 1; i < kGridSize - 1; ++i) xs.push_back(p[i]);
    for (int i = 0; i < 30; ++i) xs.push_back(unit(rng));
    for (double x : xs) {
      // When evaluating the 4 non-zero basis functions and their derivatives.
      const int span = FindSpan(p, x);
      double ders[3][4];
      BasisDerivatives(k, span, x, 2, ders);

      // Then values are >= 0 and sum to 1, and derivatives of the sum vanish.
      double sum = 0.0, dsum = 0.0, d2sum = 0.0;
      for (int j = 0; j < 4; ++j) {
        EXPECT_GE(ders[0][j], 0.0) << "x=" << x << " j=" << j;
        sum += ders[0][j];
        dsum += ders[1][j];
        d2sum += ders[2][j];
      }
      EXPECT_NEAR(sum, 1.0, kBasisTolerance) << "x=" << x;
      EXPECT_NEAR(dsum, 0.0, 1e-9) << "x=" << x;   // derivatives reach ~1e2, sums cancel to ulps
      EXPECT_NEAR(d2sum, 0.0, 1e-7) << "x=" << x;  // second derivatives reach ~1e4
    }
  }
}

TEST(BasisTest, ValuesMatchCoxDeBoor) {
  // Given random parameters and random x in [0, 1).
  std::mt19937_64 rng(17);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  for (int trial = 0; trial < 20; ++trial) {
    const Parameters p = RandomParameters(rng);
    const Knots k = MakeKnots(p);
    for (int i = 0; i < 30; ++i) {
      const double x = unit(rng);
      // When evaluating the basis on x's span.
      const int span = FindSpan(p, x);
      double ders[1][4];
      BasisDerivatives(k, span, x, 0, ders);
      // Then N_{span+j} agrees with the recursive definition, and the others vanish there.
      for (int n = 0; n < kControlSize; ++n) {
        const double expected = CoxDeBoor(k, n, 3, x);
        if (n >= span && n < span + 4) {
          EXPECT_NEAR(ders[0][n - span], expected, kBasisTolerance) << "x=" << x << " n=" << n;
        } else {
          EXPECT_EQ(expected, 0.0);
        }
      }
    }
  }
}

TEST(BasisTest, DerivativesMatchCentralDifferences) {
  // Given random parameters and points inside spans (away from knots by more than the step).
  std::mt19937_64 rng(19);
  std::uniform_real_distribution<double> local(0.05, 0.95);
  for (int trial = 0; trial < 10; ++trial) {
    const Parameters p = RandomParameters(rng);
    const Knots k = MakeKnots(p);
    for (int s = 0; s < kSpanCount; ++s) {
      const double x = p[s] + local(rng) * (p[s + 1] - p[s]);
      // When differencing values and first derivatives on the same span.
      double at[3][4], plus[3][4], minus[3][4];
      BasisDerivatives(k, s, x, 2, at);
      BasisDerivatives(k, s, x + kDiffStep, 2, plus);
      BasisDerivatives(k, s, x - kDiffStep, 2, minus);
      for (int j = 0; j < 4; ++j) {
        const double d1 = (plus[0][j] - minus[0][j]) / (2 * kDiffStep);
        const double d2 = (plus[1][j] - minus[1][j]) / (2 * kDiffStep);
        // Then they match the analytic derivatives (scale: their typical size 1 / span^k).
        const double h = p[s + 1] - p[s];
        EXPECT_NEAR(at[1][j], d1, kDiffTolerance / h) << "s=" << s << " j=" << j;
        EXPECT_NEAR(at[2][j], d2, kDiffTolerance / (h * h)) << "s=" << s << " j=" << j;
      }
    }
  }
}

// Closed forms of the three non-zero cubic basis functions at a simple interior knot t_k:
// N_{k-3}(t_k) = (t_{k+1}-t_k)^2 / ((t_{k+1}-t_{k-2})(t_{k+1}-t_{k-1})),
// N_{k-1}(t_k) = (t_k-t_{k-1})^2 / ((t_{k+2}-t_{k-1})(t_{k+1}-t_{k-1})), N_{k-2} = 1 - both.
void ExpectKnotValues(const Parameters& p) {
  const Knots t = MakeKnots(p);
  for (int i = 1; i <= 5; ++i) {
    const int kk = i + 3;  // t[kk] = p[i]
    const double first =
        std::pow(t[kk + 1] - t[kk], 2) / ((t[kk + 1] - t[kk - 2]) * (t[kk + 1] - t[kk - 1]));
    const double last =
        std::pow(t[kk] - t[kk - 1], 2) / ((t[kk + 2] - t[kk - 1]) * (t[kk + 1] - t[kk - 1]));
    double ders[1][4];
    BasisDerivatives(t, i, p[i], 0, ders);
    EXPECT_NEAR(ders[0][0], first, kBasisTolerance) << "knot " << i;
    EXPECT_NEAR(ders[0][1], 1.0 - first - last, kBasisTolerance) << "knot " << i;
    EXPECT_NEAR(ders[0][2], last, kBasisTolerance) << "knot " << i;
    EXPECT_NEAR(ders[0][3], 0.0, kBasisTolerance) << "knot " << i;
  }
}

TEST(BasisTest, UniformKnotValuesMatchClosedForms) {
  // Given uniform clamped knots {0,0,0,0,1/6,..,5/6,1,1,1,1}.
  const Parameters p = Uniform();
  const Knots k = MakeKnots(p);
  // The textbook values (h = 1/6): next to the clamped ends 1/4, 7/12, 1/6 (the end knot's
  // multiplicity shortens the supports), elsewhere the uniform 1/6, 2/3, 1/6.
  const double expected[5][3] = {{1.0 / 4, 7.0 / 12, 1.0 / 6},
                                 {1.0 / 6, 2.0 / 3, 1.0 / 6},
                                 {1.0 / 6, 2.0 / 3, 1.0 / 6},
                                 {1.0 / 6, 2.0 / 3, 1.0 / 6},
                                 {1.0 / 6, 7.0 / 12, 1.0 / 4}};

  for (int i = 1; i <= 5; ++i) {
    // When evaluating at the interior knot p_i.
    double ders[1][4];
    BasisDerivatives(k, i, p[i], 0, ders);
    // Then N_i, N_{i+1}, N_{i+2} take the closed-form values.
    for (int j = 0; j < 3; ++j) {
      EXPECT_NEAR(ders[0][j], expected[i - 1][j], kBasisTolerance) << "knot " << i << " j=" << j;
    }
  }
  // And at the ends only the end basis function is 1 (clamping).
  double ders[1][4];
  BasisDerivatives(k, 0, 0.0, 0, ders);
  EXPECT_NEAR(ders[0][0], 1.0, kBasisTolerance);
  BasisDerivatives(k, kSpanCount - 1, 1.0, 0, ders);
  EXPECT_NEAR(ders[0][3], 1.0, kBasisTolerance);
}

TEST(BasisTest, NonUniformKnotValuesMatchClosedForms) {
  // Given random parameters, then the values at every interior knot match the closed forms.
  std::mt19937_64 rng(23);
  for (int trial = 0; trial < 20; ++trial) ExpectKnotValues(RandomParameters(rng));
  ExpectKnotValues(Uniform());
}

// ---------------------------------------------------------------------------------------------
// SpanPowerBasis

TEST(SpanPowerBasisTest, ReproducesBasisValuesInsideEachSpan) {
  // Given random parameters.
  std::mt19937_64 rng(29);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  for (int trial = 0; trial < 10; ++trial) {
    const Parameters p = RandomParameters(rng);
    const Knots k = MakeKnots(p);
    for (int s = 0; s < kSpanCount; ++s) {
      // When converting span s to the power basis in t = (x - p_s) / (p_{s+1} - p_s).
      const SpanPolynomials c = SpanPowerBasis(k, s);
      std::vector<double> ts = {0.0, 1.0};
      for (int i = 0; i < 10; ++i) ts.push_back(unit(rng));
      for (double t : ts) {
        const double x = p[s] + t * (p[s + 1] - p[s]);
        double ders[1][4];
        BasisDerivatives(k, s, x, 0, ders);
        // Then sum_k c[j][k] t^k equals N_{s+j}(x).
        for (int j = 0; j < 4; ++j) {
          const double poly = c[j][0] + t * (c[j][1] + t * (c[j][2] + t * c[j][3]));
          EXPECT_NEAR(poly, ders[0][j], kBasisTolerance * 10) << "s=" << s << " t=" << t;
        }
      }
    }
  }
}

// ---------------------------------------------------------------------------------------------
// CurveInterpolator

TEST(CurveInterpolatorTest, RejectsInvalidParameters) {
  // Given non-increasing parameters, when constructing, then it throws.
  Parameters p = Uniform();
  p[4] = p[3];
  EXPECT_THROW(CurveInterpolator{p}, std::invalid_argument);
}

TEST(CurveInterpolatorTest, InterpolatesDataWithPaperEndConditions) {
  // Given random parameters and 7 random 3D points with strides 4 (data) and 5 (control).
  std::mt19937_64 rng(31);
  std::uniform_real_distribution<double> value(-5.0, 5.0);
  for (int trial = 0; trial < 20; ++trial) {
    const Parameters p = RandomParameters(rng);
    const CurveInterpolator interp(p);
    constexpr int kDataStride = 4, kControlStride = 5, kDim = 3;
    double data[kGridSize * kDataStride];
    for (double& d : data) d = value(rng);
    constexpr double kPadding = 777.0;  // control padding the interpolation must not overwrite
    double control[kControlSize * kControlStride];
    std::fill(std::begin(control), std::end(control), kPadding);

    // When interpolating.
    interp.Interpolate(data, kDataStride, control, kControlStride, kDim);

    for (int c = 0; c < kDim; ++c) {
      const double* e = control + c;
      const double* j = data + c;
      // Then the curve passes through the data at the parameters (Cox-de Boor, x < 1; S(1) = E8).
      for (int i = 0; i < kGridSize - 1; ++i) {
        EXPECT_NEAR(SplineValue(interp.knots(), e, kControlStride, p[i]), j[i * kDataStride],
                    kInterpTolerance)
            << "trial " << trial << " axis " << c << " point " << i;
      }
      EXPECT_NEAR(e[8 * kControlStride], j[6 * kDataStride], kInterpTolerance);
      // And the end derivatives are the end chords over their parameter steps.
      const double d0 = (j[1 * kDataStride] - j[0]) / p[1];
      const double d6 = (j[6 * kDataStride] - j[5 * kDataStride]) / (1.0 - p[5]);
      EXPECT_NEAR(SplineDerivative(p, interp.knots(), e, kControlStride, 0.0, 1), d0,
                  kInterpTolerance * (1 + std::abs(d0)) * 10);
      EXPECT_NEAR(SplineDerivative(p, interp.knots(), e, kControlStride, 1.0, 1), d6,
                  kInterpTolerance * (1 + std::abs(d6)) * 10);
      // And the paper's explicit end control points E0, E1, E7, E8 hold.
      EXPECT_NEAR(e[0], j[0], kInterpTolerance);
      EXPECT_NEAR(e[kControlStride], j[0] + (j[kDataStride] - j[0]) / 3, kInterpTolerance);
      EXPECT_NEAR(e[7 * kControlStride],
                  j[6 * kDataStride] - (j[6 * kDataStride] - j[5 * kDataStride]) / 3,
                  kInterpTolerance);
    }
    for (int n = 0; n < kControlSize; ++n) {
      for (int pad = kDim; pad < kControlStride; ++pad) {
        EXPECT_EQ(control[n * kControlStride + pad], kPadding);
      }
    }
  }
}

TEST(CurveInterpolatorTest, ReproducesStraightLineExactly) {
  // Given linear data J_i = a + b p_i: its end chords are its derivative, so the spline is it.
  std::mt19937_64 rng(37);
  std::uniform_real_distribution<double> unit(0.0, 1.0), coef(-3.0, 3.0);
  for (int trial = 0; trial < 10; ++trial) {
    const Parameters p = RandomParameters(rng);
    const CurveInterpolator interp(p);
    const double a = coef(rng), b = coef(rng);
    double data[kGridSize];
    for (int i = 0; i < kGridSize; ++i) data[i] = a + b * p[i];

    // When interpolating one dimension with unit strides.
    double control[kControlSize];
    interp.Interpolate(data, 1, control, 1, 1);

    // Then the control points sit at the Greville abscissae (t_{n+1}+t_{n+2}+t_{n+3}) / 3.
    const Knots& t = interp.knots();
    for (int n = 0; n < kControlSize; ++n) {
      const double greville = (t[n + 1] + t[n + 2] + t[n + 3]) / 3.0;
      EXPECT_NEAR(control[n], a + b * greville, kInterpTolerance) << n;
    }
    // And the curve is the line everywhere, with slope b.
    for (int i = 0; i < 50; ++i) {
      const double x = unit(rng);
      EXPECT_NEAR(SplineValue(t, control, 1, x), a + b * x, kInterpTolerance);
      EXPECT_NEAR(SplineDerivative(p, t, control, 1, x, 1), b, kInterpTolerance * 100);
      EXPECT_NEAR(SplineDerivative(p, t, control, 1, x, 2), 0.0, kInterpTolerance * 1e4);
    }
  }
}

// Interpolates 7 random points of `dim` values in one call and returns the largest difference
// from interpolating each dimension alone.
double WideInterpolationError(int dim) {
  std::mt19937_64 rng(43);
  std::uniform_real_distribution<double> value(-5.0, 5.0);
  const Parameters p = RandomParameters(rng);
  const CurveInterpolator interp(p);
  double data[kGridSize * CurveInterpolator::kMaxDim];
  double control[kControlSize * CurveInterpolator::kMaxDim];
  for (double& d : data) d = value(rng);
  interp.Interpolate(data, dim, control, dim, dim);
  double worst = 0.0;
  for (int c = 0; c < dim; ++c) {
    double column[kGridSize], alone[kControlSize];
    for (int i = 0; i < kGridSize; ++i) column[i] = data[i * dim + c];
    interp.Interpolate(column, 1, alone, 1, 1);
    for (int n = 0; n < kControlSize; ++n) {
      worst = std::max(worst, std::abs(alone[n] - control[n * dim + c]));
    }
  }
  return worst;
}

TEST(CurveInterpolatorTest, InterpolatesEveryDimensionUpToTheLimit) {
  // Given data points of 1 to kMaxDim values, each dimension comes out as if interpolated alone.
  for (int dim = 1; dim <= CurveInterpolator::kMaxDim; ++dim) {
    EXPECT_LE(WideInterpolationError(dim), kInterpTolerance) << dim;
  }
}

TEST(CurveInterpolatorTest, RejectsDimensionsBeyondTheLimit) {
  // Given 4 or 0 values per point (beyond what the fixed buffers hold), the call throws
  // instead of writing out of bounds.
  const CurveInterpolator interp(Parameters{0.0, 1.0 / 6, 2.0 / 6, 0.5, 4.0 / 6, 5.0 / 6, 1.0});
  double data[kGridSize * 4] = {};
  double control[kControlSize * 4] = {};
  EXPECT_THROW(interp.Interpolate(data, 4, control, 4, 4), std::invalid_argument);
  EXPECT_THROW(interp.Interpolate(data, 1, control, 1, 0), std::invalid_argument);
}

TEST(CurveInterpolatorTest, IsLinearInTheData) {
  // Given two data sets and their sum, with random parameters.
  std::mt19937_64 rng(41);
  std::uniform_real_distribution<double> value(-5.0, 5.0);
  const Parameters p = RandomParameters(rng);
  const CurveInterpolator interp(p);
  double a[kGridSize], b[kGridSize], sum[kGridSize];
  for (int i = 0; i < kGridSize; ++i) {
    a[i] = value(rng);
    b[i] = value(rng);
    sum[i] = a[i] + 2.0 * b[i];
  }

  // When interpolating each.
  double ca[kControlSize], cb[kControlSize], csum[kControlSize];
  interp.Interpolate(a, 1, ca, 1, 1);
  interp.Interpolate(b, 1, cb, 1, 1);
  interp.Interpolate(sum, 1, csum, 1, 1);

  // Then control points combine the same way (the end conditions and solve are linear).
  for (int n = 0; n < kControlSize; ++n) {
    EXPECT_NEAR(csum[n], ca[n] + 2.0 * cb[n], kInterpTolerance * 10) << n;
  }
}

}  // namespace
}  // namespace handsculpt
