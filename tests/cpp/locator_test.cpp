// Tests of the triangulated hand model and the two-pass projection (locator.hpp, paper §4).
#include "handsculpt/locator.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <glm/geometric.hpp>
#include <limits>
#include <random>
#include <set>
#include <stdexcept>
#include <string>

#include "handsculpt/grid.hpp"
#include "handsculpt/projection.hpp"
#include "handsculpt/surface.hpp"

namespace handsculpt {
namespace {

// Ray parameters and hit points, as a fraction of the scene size (~100): round-off is ~1e-15
// relative, random triangles' conditioning costs a few more digits.
constexpr double kHitTolerance = 1e-9;
// Barycentric coordinates are ratios of O(1) quantities.
constexpr double kBaryTolerance = 1e-12;
// Random rays per configuration in the brute-force comparisons.
constexpr int kRays = 4000;

const double kInf = std::numeric_limits<double>::infinity();
constexpr double kPi = 3.14159265358979323846;

glm::dvec3 RandomUnit(std::mt19937_64& rng) {
  std::normal_distribution<double> g(0.0, 1.0);
  for (;;) {
    const glm::dvec3 d(g(rng), g(rng), g(rng));
    if (glm::length(d) > 1e-3) return glm::normalize(d);
  }
}

// Reference for FirstHit: IntersectTriangle on all 72 triangles, keeping the smallest t.
bool BruteFirstHit(const Grid7& grid, const Ray& ray, double* t_best, int* tri_best) {
  bool found = false;
  for (int tri = 0; tri < kTriangleCount; ++tri) {
    const auto c = TriangleCorners(tri);
    double t, b1, b2;
    if (!IntersectTriangle(ray, grid[c[0]], grid[c[1]], grid[c[2]], &t, &b1, &b2)) continue;
    if (!found || t < *t_best) {
      *t_best = t;
      *tri_best = tri;
      found = true;
    }
  }
  return found;
}

// A flat grid in z = 0 with non-uniform spacing (rows along x, columns along y).
Grid7 FlatGrid() {
  const double x[kGridSize] = {-70, -50, -25, 0, 22, 48, 65};
  const double y[kGridSize] = {-15, 0, 30, 55, 75, 95, 110};
  Grid7 g{};
  for (int i = 0; i < kGridSize; ++i)
    for (int j = 0; j < kGridSize; ++j) g[i * kGridSize + j] = glm::dvec3(x[i], y[j], 0.0);
  return g;
}

// The flat grid bent around the y axis onto a cylinder of radius 80 (120 degrees of arc).
Grid7 CylinderGrid() {
  Grid7 g{};
  constexpr double kRadius = 80.0;
  for (int i = 0; i < kGridSize; ++i) {
    const double theta = (i - 3) * (kPi / 9.0);
    for (int j = 0; j < kGridSize; ++j) {
      g[i * kGridSize + j] =
          glm::dvec3(kRadius * std::sin(theta), -15.0 + 20.0 * j, kRadius * (1 - std::cos(theta)));
    }
  }
  return g;
}

// The flat grid with random perturbations of a few units in every coordinate.
Grid7 PerturbedGrid(std::mt19937_64& rng) {
  std::uniform_real_distribution<double> jitter(-4.0, 4.0), height(-12.0, 12.0);
  Grid7 g = FlatGrid();
  for (glm::dvec3& p : g) p += glm::dvec3(jitter(rng), jitter(rng), height(rng));
  return g;
}

struct Box {
  glm::dvec3 lo, hi;
};

// The grid's bounding box enlarged by `margin` of its size on each side.
Box Bounds(const Grid7& g, double margin) {
  Box b{g[0], g[0]};
  for (const glm::dvec3& p : g) {
    b.lo = glm::min(b.lo, p);
    b.hi = glm::max(b.hi, p);
  }
  const glm::dvec3 pad = margin * (b.hi - b.lo) + glm::dvec3(1.0);
  return {b.lo - pad, b.hi + pad};
}

glm::dvec3 RandomIn(const Box& b, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  return b.lo + glm::dvec3(unit(rng), unit(rng), unit(rng)) * (b.hi - b.lo);
}

// Checks that FirstHit agrees with the brute-force scan for kRays random rays of `proj` through
// points of the grid's (enlarged) box, and that its hit is self-consistent. Returns how many rays
// hit.
int ExpectAgreesWithBruteForce(const Grid7& grid, const Parameters& u, const Parameters& v,
                               const Projection& proj, const glm::dvec3& palm_center,
                               const glm::dvec3& palm_normal, std::uint64_t seed,
                               bool expect_all_projected = true) {
  const HandLocator locator(grid, u, v, proj, palm_center, palm_normal);
  if (expect_all_projected) {
    // Every grid point lies well inside the projection's reach, so no triangle needs testing
    // for every ray.
    EXPECT_TRUE(locator.always_tested().empty()) << locator.always_tested().size();
  }
  std::mt19937_64 rng(seed);
  const Box box = Bounds(grid, 0.15);
  const double scale = glm::length(box.hi - box.lo);
  int hits = 0, mismatches = 0;
  for (int r = 0; r < kRays; ++r) {
    Ray ray;
    double t_vertex;
    if (!RayThrough(proj, RandomIn(box, rng), &ray, &t_vertex)) continue;
    double t_ref = 0.0;
    int tri_ref = -1;
    const bool ref = BruteFirstHit(grid, ray, &t_ref, &tri_ref);
    TriangleHit hit;
    const bool got = locator.FirstHit(ray, &hit);
    if (ref != got) {
      if (++mismatches <= 5) {
        ADD_FAILURE() << "ray " << r << ": brute force " << (ref ? "hits" : "misses")
                      << " (t=" << t_ref << ", triangle " << tri_ref << ") but FirstHit "
                      << (got ? "hits" : "misses") << " (t=" << hit.t << ", triangle "
                      << hit.triangle << ")";
      }
      continue;
    }
    if (!got) continue;
    ++hits;
    EXPECT_NEAR(hit.t, t_ref, kHitTolerance * scale) << "ray " << r;
    // The reported triangle, barycentrics and parameters describe the same point.
    if (hit.triangle < 0 || hit.triangle >= kTriangleCount) {
      ADD_FAILURE() << "ray " << r << ": triangle index " << hit.triangle;
      continue;
    }
    const auto c = TriangleCorners(hit.triangle);
    EXPECT_GE(hit.b1, 0.0);
    EXPECT_GE(hit.b2, 0.0);
    EXPECT_LE(hit.b1 + hit.b2, 1.0 + kBaryTolerance);
    const double b0 = 1.0 - hit.b1 - hit.b2;
    const glm::dvec3 on_triangle = b0 * grid[c[0]] + hit.b1 * grid[c[1]] + hit.b2 * grid[c[2]];
    EXPECT_LT(glm::length(on_triangle - (ray.origin + hit.t * ray.direction)),
              kHitTolerance * scale)
        << "ray " << r;
    const double eu =
        b0 * u[c[0] / kGridSize] + hit.b1 * u[c[1] / kGridSize] + hit.b2 * u[c[2] / kGridSize];
    const double ev =
        b0 * v[c[0] % kGridSize] + hit.b1 * v[c[1] % kGridSize] + hit.b2 * v[c[2] % kGridSize];
    EXPECT_NEAR(hit.u, eu, kBaryTolerance) << "ray " << r;
    EXPECT_NEAR(hit.v, ev, kBaryTolerance) << "ray " << r;
  }
  EXPECT_EQ(mismatches, 0);
  return hits;
}

// ---------------------------------------------------------------------------------------------
// IntersectTriangle

TEST(IntersectTriangleTest, HitInsideMatchesClosedForm) {
  // Given random triangles, points inside them and rays reaching those points at known t.
  std::mt19937_64 rng(101);
  std::uniform_real_distribution<double> coord(-50.0, 50.0), bary(0.02, 0.96), dist(1.0, 200.0);
  int tested = 0;
  for (int trial = 0; trial < 500; ++trial) {
    const glm::dvec3 a(coord(rng), coord(rng), coord(rng));
    const glm::dvec3 b(coord(rng), coord(rng), coord(rng));
    const glm::dvec3 c(coord(rng), coord(rng), coord(rng));
    if (glm::length(glm::cross(b - a, c - a)) < 100.0) continue;  // skip slivers
    const glm::dvec3 n = glm::normalize(glm::cross(b - a, c - a));
    double b1 = bary(rng), b2 = bary(rng);
    if (b1 + b2 > 0.98) continue;  // keep the point clearly inside
    const glm::dvec3 d = RandomUnit(rng);
    if (std::abs(glm::dot(d, n)) < 0.1) continue;  // keep the ray clearly non-parallel
    const double t0 = dist(rng);
    const glm::dvec3 point = a + b1 * (b - a) + b2 * (c - a);
    const Ray ray{point - t0 * d, d, 0.0};

    // When intersecting.
    double t, g1, g2;
    ASSERT_TRUE(IntersectTriangle(ray, a, b, c, &t, &g1, &g2)) << trial;

    // Then t and the barycentric weights are the constructed ones.
    EXPECT_NEAR(t, t0, kHitTolerance * 100);
    EXPECT_NEAR(g1, b1, 1e-9);  // conditioning of random triangles costs a few digits
    EXPECT_NEAR(g2, b2, 1e-9);
    ++tested;
  }
  EXPECT_GT(tested, 100);
}

TEST(IntersectTriangleTest, MissesOutsidePoints) {
  // Given a triangle and rays towards points just outside each edge.
  const glm::dvec3 a(0, 0, 0), b(10, 0, 0), c(0, 10, 0);
  const glm::dvec3 d = glm::normalize(glm::dvec3(0.3, -0.2, 1.0));
  const glm::dvec3 outside[] = {
      {5.0, -0.01, 0.0},  // beyond edge ab (b2 < 0)
      {-0.01, 5.0, 0.0},  // beyond edge ac (b1 < 0)
      {5.01, 5.0, 0.0},   // beyond edge bc (b1 + b2 > 1)
      {20.0, 20.0, 0.0},  // far away
  };
  for (const glm::dvec3& p : outside) {
    // When intersecting, then there is no hit.
    const Ray ray{p - 30.0 * d, d, 0.0};
    double t, b1, b2;
    EXPECT_FALSE(IntersectTriangle(ray, a, b, c, &t, &b1, &b2)) << p.x << " " << p.y;
  }
  // And the same rays moved just inside hit.
  const glm::dvec3 inside[] = {{5.0, 0.01, 0.0}, {0.01, 5.0, 0.0}, {4.99, 5.0, 0.0}};
  for (const glm::dvec3& p : inside) {
    const Ray ray{p - 30.0 * d, d, 0.0};
    double t, b1, b2;
    EXPECT_TRUE(IntersectTriangle(ray, a, b, c, &t, &b1, &b2)) << p.x << " " << p.y;
  }
}

TEST(IntersectTriangleTest, ParallelRayAndDegenerateTriangleMiss) {
  // Given a triangle in z = 0 and a ray in the plane z = 1 crossing over its interior.
  const glm::dvec3 a(0, 0, 0), b(10, 0, 0), c(0, 10, 0);
  double t, b1, b2;
  EXPECT_FALSE(IntersectTriangle({{-5, 2, 1}, {1, 0, 0}, -kInf}, a, b, c, &t, &b1, &b2));
  // And a ray inside the plane itself.
  EXPECT_FALSE(IntersectTriangle({{-5, 2, 0}, {1, 0, 0}, -kInf}, a, b, c, &t, &b1, &b2));
  // When the triangle is degenerate (collinear or repeated corners), then it is never hit.
  const Ray down{{1, 1, 5}, {0, 0, -1}, 0.0};
  EXPECT_FALSE(IntersectTriangle(down, a, b, glm::dvec3(20, 0, 0), &t, &b1, &b2));
  EXPECT_FALSE(IntersectTriangle(down, a, a, c, &t, &b1, &b2));
  EXPECT_FALSE(IntersectTriangle(down, a, a, a, &t, &b1, &b2));
  // While the non-degenerate triangle is hit by the same ray at t = 5.
  ASSERT_TRUE(IntersectTriangle(down, a, b, c, &t, &b1, &b2));
  EXPECT_NEAR(t, 5.0, kHitTolerance);
  EXPECT_NEAR(b1, 0.1, kBaryTolerance);
  EXPECT_NEAR(b2, 0.1, kBaryTolerance);
}

TEST(IntersectTriangleTest, RespectsTMin) {
  // Given a triangle 5 units along a ray.
  const glm::dvec3 a(0, 0, 0), b(10, 0, 0), c(0, 10, 0);
  const glm::dvec3 origin(2, 3, 5), dir(0, 0, -1);
  double t, b1, b2;
  // When t_min is before, at, or after the hit, then it is found only when t >= t_min.
  EXPECT_TRUE(IntersectTriangle({origin, dir, 0.0}, a, b, c, &t, &b1, &b2));
  EXPECT_TRUE(IntersectTriangle({origin, dir, 4.999}, a, b, c, &t, &b1, &b2));
  EXPECT_FALSE(IntersectTriangle({origin, dir, 5.001}, a, b, c, &t, &b1, &b2));
  // And a triangle behind the origin is found only with a negative t_min (parallel rays).
  EXPECT_FALSE(IntersectTriangle({origin, -dir, 0.0}, a, b, c, &t, &b1, &b2));
  ASSERT_TRUE(IntersectTriangle({origin, -dir, -kInf}, a, b, c, &t, &b1, &b2));
  EXPECT_NEAR(t, -5.0, kHitTolerance);
}

TEST(IntersectTriangleTest, RayThroughSharedEdgeHitsAtLeastOneTriangle) {
  // Given non-planar quads split along the diagonal J(i,j)-J(i+1,j+1), as in the hand model.
  std::mt19937_64 rng(103);
  std::uniform_real_distribution<double> unit(0.0, 1.0), lift(-3.0, 3.0);
  int tested = 0;
  for (int trial = 0; trial < 2000; ++trial) {
    const glm::dvec3 p00(0, 0, lift(rng)), p01(0, 10, lift(rng));
    const glm::dvec3 p11(10 + lift(rng), 10, lift(rng)), p10(10, 0, lift(rng));
    // A point on the shared edge (irrational-ish fraction) and a random ray through it.
    const glm::dvec3 on_edge = p00 + unit(rng) * (p11 - p00);
    glm::dvec3 d = RandomUnit(rng);
    if (d.z > 0) d = -d;
    if (d.z > -0.2) continue;  // stay clearly non-parallel to both triangles
    const Ray ray{on_edge - 50.0 * d, d, 0.0};

    // When intersecting both triangles of the quad.
    double t, b1, b2;
    const bool first = IntersectTriangle(ray, p00, p01, p11, &t, &b1, &b2);
    const bool second = IntersectTriangle(ray, p00, p11, p10, &t, &b1, &b2);

    // Then the ray does not slip through the crack.
    EXPECT_TRUE(first || second) << "trial " << trial;
    ++tested;
  }
  EXPECT_GT(tested, 1000);
}

// ---------------------------------------------------------------------------------------------
// Barycentric2D and TriangleCorners

TEST(Barycentric2DTest, RecoversConstructedWeights) {
  // Given random triangles and points a + b1 (b - a) + b2 (c - a), inside or outside.
  std::mt19937_64 rng(107);
  std::uniform_real_distribution<double> coord(-20.0, 20.0), weight(-1.0, 2.0);
  for (int trial = 0; trial < 200; ++trial) {
    const glm::dvec2 a(coord(rng), coord(rng)), b(coord(rng), coord(rng)),
        c(coord(rng), coord(rng));
    const double area2 = std::abs((b - a).x * (c - a).y - (b - a).y * (c - a).x);
    if (area2 < 10.0) continue;  // skip slivers, whose weights are ill-conditioned
    const double w1 = weight(rng), w2 = weight(rng);
    const glm::dvec2 q = a + w1 * (b - a) + w2 * (c - a);

    // When computing the barycentric coordinates, then they are w1 and w2.
    double b1, b2;
    ASSERT_TRUE(Barycentric2D(q, a, b, c, &b1, &b2));
    EXPECT_NEAR(b1, w1, 1e-10);
    EXPECT_NEAR(b2, w2, 1e-10);
  }
  // And a degenerate triangle is refused.
  double b1, b2;
  EXPECT_FALSE(Barycentric2D({1, 1}, {0, 0}, {1, 1}, {2, 2}, &b1, &b2));
  EXPECT_FALSE(Barycentric2D({1, 1}, {0, 0}, {0, 0}, {2, 3}, &b1, &b2));
}

TEST(TriangleCornersTest, MatchesThePaperTriangulation) {
  // Given the paper's tri_{i,j,0} = J(i,j) J(i,j+1) J(i+1,j+1), tri_{i,j,1} = J(i,j) J(i+1,j+1)
  // J(i+1,j), with triangle index (i * 6 + j) * 2 + #.
  auto g = [](int i, int j) { return i * kGridSize + j; };
  std::set<std::array<int, 3>> seen;
  for (int i = 0; i < kSpanCount; ++i) {
    for (int j = 0; j < kSpanCount; ++j) {
      // When asking for both triangles of quad (i, j), then the corners are the paper's.
      const std::array<int, 3> t0 = TriangleCorners((i * kSpanCount + j) * 2 + 0);
      const std::array<int, 3> t1 = TriangleCorners((i * kSpanCount + j) * 2 + 1);
      EXPECT_EQ(t0, (std::array<int, 3>{g(i, j), g(i, j + 1), g(i + 1, j + 1)})) << i << j;
      EXPECT_EQ(t1, (std::array<int, 3>{g(i, j), g(i + 1, j + 1), g(i + 1, j)})) << i << j;
      seen.insert(t0);
      seen.insert(t1);
    }
  }
  EXPECT_EQ(seen.size(), std::size_t(kTriangleCount));
}

// ---------------------------------------------------------------------------------------------
// HandLocator

struct PalmFrame {
  glm::dvec3 center, normal;
};

PalmFrame Palm(const Grid7& grid, const Parameters& u, const Parameters& v) {
  const HandSurface surface(grid, u, v);
  return {surface.PalmCenter(), surface.PalmNormal()};
}

// Runs the brute-force comparison for central projection from both sides and for parallel
// projection along the normal and along a tilted direction.
void ExpectAllModesAgree(const Grid7& grid, const Parameters& u, const Parameters& v,
                         std::uint64_t seed) {
  const PalmFrame palm = Palm(grid, u, v);
  ASSERT_NEAR(glm::length(palm.normal), 1.0, 1e-12);
  const glm::dvec3 side = glm::normalize(glm::cross(palm.normal, glm::dvec3(0.3, 1.0, 0.1)));
  const Projection modes[] = {
      Projection::Central(palm.center + 150.0 * palm.normal),
      Projection::Central(palm.center - 150.0 * palm.normal),
      Projection::Central(palm.center + 120.0 * palm.normal + 40.0 * side),
      Projection::Parallel(-palm.normal),
      Projection::Parallel(-palm.normal + 0.5 * side),
  };
  int k = 0;
  for (const Projection& proj : modes) {
    SCOPED_TRACE("projection " + std::to_string(k));
    const int hits =
        ExpectAgreesWithBruteForce(grid, u, v, proj, palm.center, palm.normal, seed + k++);
    // The sample box straddles the hand, so a good share of the rays must hit it.
    EXPECT_GT(hits, kRays / 10);
  }
}

TEST(HandLocatorTest, FlatGridAgreesWithBruteForce) {
  // Given a flat grid with non-uniform parameters; when locating thousands of rays per mode,
  // then FirstHit equals the brute-force scan.
  const Grid7 grid = FlatGrid();
  ExpectAllModesAgree(grid, ChordParameters(grid, Direction::kU),
                      ChordParameters(grid, Direction::kV), 1000);
}

TEST(HandLocatorTest, CylindricalGridAgreesWithBruteForce) {
  // Given a grid bent onto a cylinder with uniform parameters.
  ExpectAllModesAgree(CylinderGrid(), UniformParameters(), UniformParameters(), 2000);
}

TEST(HandLocatorTest, PerturbedGridsAgreeWithBruteForce) {
  // Given randomly perturbed grids.
  std::mt19937_64 rng(109);
  for (int trial = 0; trial < 3; ++trial) {
    SCOPED_TRACE("trial " + std::to_string(trial));
    const Grid7 grid = PerturbedGrid(rng);
    ExpectAllModesAgree(grid, ChordParameters(grid, Direction::kU),
                        ChordParameters(grid, Direction::kV), 3000 + 10 * trial);
  }
}

TEST(HandLocatorTest, TrianglesBeyondTheCentreAreStillFound) {
  // Given the cylinder (edges 40 above the palm) and P_c only 20 above the palm: the edge rows
  // lie beyond P_c's plane, cannot be projected onto pi and are tested for every ray.
  const Grid7 grid = CylinderGrid();
  const Parameters u = UniformParameters(), v = UniformParameters();
  const PalmFrame palm = Palm(grid, u, v);
  const Projection proj = Projection::Central(palm.center + 20.0 * palm.normal);
  const HandLocator locator(grid, u, v, proj, palm.center, palm.normal);
  EXPECT_FALSE(locator.always_tested().empty());

  // When casting random rays, then FirstHit still equals the brute-force scan.
  const int hits = ExpectAgreesWithBruteForce(grid, u, v, proj, palm.center, palm.normal, 4000,
                                              /*expect_all_projected=*/false);
  EXPECT_GT(hits, kRays / 10);
}

TEST(HandLocatorTest, GridVerticesAreFoundWithTheirParameters) {
  // Given the cylinder grid and central projection from the palm side.
  const Grid7 grid = CylinderGrid();
  const Parameters u = UniformParameters(), v = UniformParameters();
  const PalmFrame palm = Palm(grid, u, v);
  const Projection proj = Projection::Central(palm.center + 150.0 * palm.normal);
  const HandLocator locator(grid, u, v, proj, palm.center, palm.normal);
  for (int i = 0; i < kGridSize; ++i) {
    for (int j = 0; j < kGridSize; ++j) {
      // When casting the ray through grid point J(i,j).
      Ray ray;
      double t_vertex;
      ASSERT_TRUE(RayThrough(proj, grid[i * kGridSize + j], &ray, &t_vertex));
      TriangleHit hit;
      ASSERT_TRUE(locator.FirstHit(ray, &hit)) << i << " " << j;
      // Then it is hit at the point itself, with parameters (u_i, v_j).
      EXPECT_NEAR(hit.t, t_vertex, kHitTolerance * 100) << i << " " << j;
      EXPECT_NEAR(hit.u, u[i], 1e-9) << i << " " << j;
      EXPECT_NEAR(hit.v, v[j], 1e-9) << i << " " << j;
    }
  }
}

// A grid folded over itself: a half cylinder around the y axis, opening towards -x, so that
// rays along z cross the lower layer (rows 0..2, z < 0) and the upper layer (rows 4..6, z > 0).
Grid7 FoldedGrid() {
  Grid7 g{};
  for (int i = 0; i < kGridSize; ++i) {
    const double theta = kPi * i / 6.0;
    for (int j = 0; j < kGridSize; ++j) {
      g[i * kGridSize + j] = glm::dvec3(40.0 * std::sin(theta), 15.0 * j, -40.0 * std::cos(theta));
    }
  }
  return g;
}

TEST(HandLocatorTest, FoldedGridReturnsTheNearerLayer) {
  // Given the folded grid, with pi the plane z = 0 (both layers project onto the same region).
  const Grid7 grid = FoldedGrid();
  const Parameters u = UniformParameters(), v = UniformParameters();
  const glm::dvec3 palm_center(20.0, 45.0, 0.0), palm_normal(0.0, 0.0, 1.0);
  struct Case {
    Projection proj;
    bool lower_first;  // whether the layer at z < 0 comes first along the rays
  };
  const Case cases[] = {
      {Projection::Central({20.0, 45.0, -200.0}), true},
      {Projection::Central({20.0, 45.0, 200.0}), false},
      {Projection::Parallel({0.0, 0.0, 1.0}), true},
      {Projection::Parallel({0.1, -0.1, -1.0}), false},
  };
  std::mt19937_64 rng(113);
  std::uniform_real_distribution<double> x(4.0, 36.0), y(10.0, 80.0), z(-30.0, 30.0);
  int k = 0;
  for (const Case& c : cases) {
    SCOPED_TRACE("case " + std::to_string(k++));
    const HandLocator locator(grid, u, v, c.proj, palm_center, palm_normal);
    int both_layers = 0;
    for (int r = 0; r < 1000; ++r) {
      // When casting a ray through a point between the layers.
      Ray ray;
      double t_vertex;
      ASSERT_TRUE(RayThrough(c.proj, {x(rng), y(rng), z(rng)}, &ray, &t_vertex));
      TriangleHit hit;
      double t_ref;
      int tri_ref;
      const bool ref = BruteFirstHit(grid, ray, &t_ref, &tri_ref);
      const bool got = locator.FirstHit(ray, &hit);
      ASSERT_EQ(got, ref) << "ray " << r;
      if (!got) continue;
      // Then the hit equals the brute-force first hit.
      EXPECT_NEAR(hit.t, t_ref, kHitTolerance * 100) << "ray " << r;
      // And where the ray crosses both layers (a tilted ray may pass beside one), the hit lies
      // on the nearer one.
      bool crosses[2] = {false, false};  // lower (quad rows 0..2), upper (quad rows 3..5)
      for (int tri = 0; tri < kTriangleCount; ++tri) {
        const auto corners = TriangleCorners(tri);
        double t, b1, b2;
        if (IntersectTriangle(ray, grid[corners[0]], grid[corners[1]], grid[corners[2]], &t, &b1,
                              &b2)) {
          crosses[tri / 2 / kSpanCount >= 3] = true;
        }
      }
      if (!(crosses[0] && crosses[1])) continue;
      ++both_layers;
      const glm::dvec3 point = ray.origin + hit.t * ray.direction;
      const int row = hit.triangle / 2 / kSpanCount;
      if (c.lower_first) {
        EXPECT_LT(point.z, 0.0) << "ray " << r;
        EXPECT_LT(row, 3) << "ray " << r;
      } else {
        EXPECT_GT(point.z, 0.0) << "ray " << r;
        EXPECT_GE(row, 3) << "ray " << r;
      }
    }
    // Most rays cross both layers, so the nearer-layer check ran.
    EXPECT_GT(both_layers, 500);
  }
}

TEST(HandLocatorTest, ThrowsWhenProjectionCannotMapOntoThePalmPlane) {
  // Given the flat grid, its palm centre and normal (+-z).
  const Grid7 grid = FlatGrid();
  const Parameters u = UniformParameters(), v = UniformParameters();
  const PalmFrame palm = Palm(grid, u, v);
  const glm::dvec3 in_plane = glm::normalize(glm::cross(palm.normal, glm::dvec3(1, 1, 0)));

  // When P_c lies in pi, or a parallel direction lies in pi, then construction throws.
  EXPECT_THROW(HandLocator(grid, u, v, Projection::Central(palm.center + 100.0 * in_plane),
                           palm.center, palm.normal),
               std::invalid_argument);
  EXPECT_THROW(HandLocator(grid, u, v, Projection::Central(palm.center), palm.center, palm.normal),
               std::invalid_argument);
  EXPECT_THROW(HandLocator(grid, u, v, Projection::Parallel(in_plane), palm.center, palm.normal),
               std::invalid_argument);
  // While points and directions off the plane are accepted.
  EXPECT_NO_THROW(HandLocator(grid, u, v, Projection::Central(palm.center + 100.0 * palm.normal),
                              palm.center, palm.normal));
  EXPECT_NO_THROW(HandLocator(grid, u, v, Projection::Parallel(in_plane + 0.1 * palm.normal),
                              palm.center, palm.normal));
}

}  // namespace
}  // namespace handsculpt
