// Tests of binding mesh vertices to the hand (binding.hpp, paper §4), deforming them with it
// (equation 7 with the border weights, §5) and the thread pool (parallel.hpp).
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>
#include <glm/geometric.hpp>
#include <limits>
#include <random>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "handsculpt/binding.hpp"
#include "handsculpt/grid.hpp"
#include "handsculpt/parallel.hpp"
#include "handsculpt/surface.hpp"

namespace handsculpt {
namespace {

// Bind-pose round trip, relative to the hand's extent: float32 storage of uv (~6e-8) and
// distance, and float32 evaluation of the patch polynomials.
constexpr double kRoundTripTolerance = 1e-4;
// Deformed positions against a double-precision evaluation of equation (7): the kernel works in
// float32 on coordinates of ~200 (ulp ~1.5e-5), a handful of operations deep.
constexpr double kFloatTolerance = 1e-5;
// Distance of P_c from the palm centre in the tests (the hand is ~170 units across).
constexpr double kCenterDistance = 150.0;
// Vertices in the thread-determinism test: several deform (8192) and bind (2048) blocks.
constexpr std::size_t kManyVertices = 50000;

const float kNaNf = std::numeric_limits<float>::quiet_NaN();

// Restores the default thread count when a test that changes it ends.
struct ThreadCountGuard {
  ~ThreadCountGuard() { SetNumThreads(0); }
};

// A cupped, irregular 5x5 hand of about 100 x 120 units (rows along x, columns along y), opening
// towards +z, extended by a border of 15 and fitted with chord-length parameters.
HandSurface CurvedHand(std::uint64_t seed = 401) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> jitter(-2.0, 2.0);
  const double x[kHandSize] = {-40, -18, 0, 20, 38};
  const double y[kHandSize] = {0, 30, 55, 78, 100};
  Grid5 g{};
  for (int i = 0; i < kHandSize; ++i) {
    for (int j = 0; j < kHandSize; ++j) {
      const double xi = x[i] + jitter(rng), yj = y[j] + jitter(rng);
      g[i * kHandSize + j] = {xi, yj,
                              0.006 * xi * xi + 0.004 * (yj - 40) * (yj - 40) + jitter(rng)};
    }
  }
  const Grid7 grid = ExtendGrid(g, 15.0);
  return HandSurface(grid, ChordParameters(grid, Direction::kU),
                     ChordParameters(grid, Direction::kV));
}

// The hand with its fingers curled (columns beyond the knuckles lifted) and the thumb side moved.
Grid7 Posed(const Grid7& grid) {
  Grid7 out = grid;
  for (glm::dvec3& p : out) {
    const double lift = p.y > 40.0 ? 0.004 * (p.y - 40.0) * (p.y - 40.0) : 0.0;
    p += glm::dvec3(p.x < -20.0 ? -4.0 : 0.0, -0.1 * lift, lift);
  }
  return out;
}

double Extent(const Grid7& g) {
  glm::dvec3 lo = g[0], hi = g[0];
  for (const glm::dvec3& p : g) {
    lo = glm::min(lo, p);
    hi = glm::max(hi, p);
  }
  return glm::length(hi - lo);
}

// A cloud around the hand: surface points (slightly beyond the domain's edges, clamped) moved
// along the normal by up to 40 either way, plus a little jitter, flattened as xyz floats.
std::vector<float> Cloud(const HandSurface& s, std::size_t n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> param(-0.05, 1.05), offset(-40.0, 40.0), jitter(-1.0, 1.0);
  std::vector<float> v(3 * n);
  for (std::size_t k = 0; k < n; ++k) {
    const double u = std::clamp(param(rng), 0.0, 1.0), w = std::clamp(param(rng), 0.0, 1.0);
    const glm::dvec3 p = s.Evaluate(u, w) + offset(rng) * s.Normal(u, w) +
                         glm::dvec3(jitter(rng), jitter(rng), jitter(rng));
    for (int a = 0; a < 3; ++a) v[3 * k + a] = float(p[a]);
  }
  return v;
}

// The cloud reordered so that vertices mapping to the same patch are consecutive, as in a real
// mesh: the deform kernel then takes its vertex-order path (long runs) rather than the
// patch-sorted path it uses for shuffled blocks such as Cloud's.
std::vector<float> ByPatch(const std::vector<float>& cloud, const HandSurface& s,
                           const Projection& proj) {
  const std::size_t n = cloud.size() / 3;
  const Binding b = Bind(cloud.data(), n, s, proj);
  std::vector<std::size_t> order(n);
  for (std::size_t k = 0; k < n; ++k) order[k] = k;
  std::stable_sort(order.begin(), order.end(),
                   [&](std::size_t x, std::size_t y) { return b.patch[x] < b.patch[y]; });
  std::vector<float> sorted(cloud.size());
  for (std::size_t k = 0; k < n; ++k)
    for (int a = 0; a < 3; ++a) sorted[3 * k + a] = cloud[3 * order[k] + a];
  return sorted;
}

// A cloud in both vertex orders, named for the traces.
struct OrderedCloud {
  std::string name;
  std::vector<float> vertices;
};

std::vector<OrderedCloud> BothOrders(const HandSurface& s, std::size_t n, std::uint64_t seed,
                                     const Projection& proj) {
  std::vector<float> shuffled = Cloud(s, n, seed);
  std::vector<float> coherent = ByPatch(shuffled, s, proj);
  return {{"shuffled", std::move(shuffled)}, {"coherent", std::move(coherent)}};
}

glm::dvec3 Vertex(const std::vector<float>& v, std::size_t k) {
  return {v[3 * k], v[3 * k + 1], v[3 * k + 2]};
}

// The paper's linear border ramp in one direction: the parametric distance from the outer edge
// over the border's width, 1 in the interior [p_1, p_5].
double LinearRamp(double x, const Parameters& p) {
  return std::min({1.0, x / p[1], (1.0 - x) / (1.0 - p[5])});
}

// The three bind-time projections of the brief, named for the traces.
struct NamedProjection {
  std::string name;
  Projection proj;
};

std::vector<NamedProjection> Projections(const HandSurface& s) {
  return {
      {"central in front", Projection::Central(s.PalmCenter() + kCenterDistance * s.PalmNormal())},
      {"central behind", Projection::Central(s.PalmCenter() - kCenterDistance * s.PalmNormal())},
      {"parallel", Projection::Parallel(-s.PalmNormal())}};
}

// ---------------------------------------------------------------------------------------------
// Bind + Deform

TEST(DeformTest, BindPoseReturnsEveryVertex) {
  // Given a curved hand and a cloud of points around it.
  const HandSurface hand = CurvedHand();
  ASSERT_GT(hand.PalmNormal().z, 0.9);  // the cloud and P_c placement assume a +z palm
  constexpr std::size_t kCount = 6000;
  const double tol = kRoundTripTolerance * Extent(hand.grid());
  for (const NamedProjection& np : Projections(hand)) {
    for (const OrderedCloud& oc : BothOrders(hand, kCount, 403, np.proj)) {
      SCOPED_TRACE(np.name + ", " + oc.name);
      const std::vector<float>& cloud = oc.vertices;
      // When binding and deforming with the unchanged hand.
      const Binding b = Bind(cloud.data(), kCount, hand, np.proj);
      ASSERT_EQ(b.size(), kCount);
      std::vector<float> out(3 * kCount);
      Deform(b, cloud.data(), kCount, hand, np.proj, out.data());

      // Then most vertices are mapped, and every vertex is back where it was.
      EXPECT_GT(b.mapped_count(), kCount * 7 / 10);
      double worst = 0.0;
      for (std::size_t k = 0; k < kCount; ++k) {
        const double err = glm::length(Vertex(out, k) - Vertex(cloud, k));
        worst = std::max(worst, err);
        if (!b.mapped[k]) {
          EXPECT_EQ(err, 0.0) << "unmapped vertex " << k << " moved";
        }
      }
      EXPECT_LE(worst, tol);
    }
  }
}

TEST(DeformTest, RefinedBindingPutsTheSurfacePointOnTheRay) {
  // Given a central binding of the cloud.
  const HandSurface hand = CurvedHand();
  constexpr std::size_t kCount = 2000;
  const std::vector<float> cloud = Cloud(hand, kCount, 405);
  const Projection proj =
      Projection::Central(hand.PalmCenter() + kCenterDistance * hand.PalmNormal());
  const Binding b = Bind(cloud.data(), kCount, hand, proj);
  const double tol = kRoundTripTolerance * Extent(hand.grid());
  // Only approximate hits carry a rest correction here (the hand is far from P_c).
  EXPECT_EQ(b.correction_index, b.fallback_index);
  EXPECT_LT(b.fallback_count(), b.mapped_count() / 50);
  std::vector<bool> corrected(kCount, false);
  for (std::uint32_t k : b.correction_index) corrected[k] = true;
  for (std::size_t k = 0; k < kCount; ++k) {
    if (!b.mapped[k] || corrected[k]) continue;
    // When evaluating S(u, v) at the stored parameters of an exact hit.
    const glm::dvec3 s = hand.Evaluate(b.uv[2 * k], b.uv[2 * k + 1]);
    const glm::dvec3 v = Vertex(cloud, k);
    // Then V = S + d [P_c - S]_I (equation 7 at the bind pose, with the signed distance).
    const glm::dvec3 rebuilt = s + double(b.distance[k]) * glm::normalize(proj.center - s);
    EXPECT_LT(glm::length(rebuilt - v), tol) << k;
    // And |d| is the distance |V - S| of equation (8).
    EXPECT_NEAR(std::abs(b.distance[k]), glm::length(v - s), tol) << k;
  }
}

TEST(DeformTest, ParallelModeMovesByWeightedSurfaceChange) {
  // Given a parallel binding of the cloud and the hand moved to another pose.
  const HandSurface hand = CurvedHand();
  HandSurface posed = hand;
  posed.Refit(Posed(hand.grid()));
  constexpr std::size_t kCount = 6000;
  const Projection proj = Projection::Parallel(-hand.PalmNormal());
  for (const OrderedCloud& oc : BothOrders(hand, kCount, 407, proj)) {
    SCOPED_TRACE(oc.name);
    const std::vector<float>& cloud = oc.vertices;
    const Binding b = Bind(cloud.data(), kCount, hand, proj);

    // When deforming.
    std::vector<float> out(3 * kCount);
    Deform(b, cloud.data(), kCount, posed, proj, out.data());

    // Then each mapped vertex moves by weight * (S'(u, v) - S(u, v)), unmapped ones stay.
    const double tol = kFloatTolerance * Extent(posed.grid());
    double largest_move = 0.0;
    for (std::size_t k = 0; k < kCount; ++k) {
      const glm::dvec3 v = Vertex(cloud, k);
      if (!b.mapped[k]) {
        EXPECT_EQ(Vertex(out, k), v) << k;
        continue;
      }
      const double u = b.uv[2 * k], w = b.uv[2 * k + 1];
      const glm::dvec3 change = posed.Evaluate(u, w) - hand.Evaluate(u, w);
      const glm::dvec3 expected = v + double(b.weight[k]) * change;
      EXPECT_LT(glm::length(Vertex(out, k) - expected), tol) << k;
      largest_move = std::max(largest_move, glm::length(change));
    }
    // The pose change is substantial, so the comparison is not trivially zero.
    EXPECT_GT(largest_move, 10.0);
  }
}

TEST(DeformTest, CentralModeFollowsEquationSeven) {
  for (double side : {1.0, -1.0}) {
    SCOPED_TRACE(side > 0 ? "in front" : "behind");
    // Given a central binding and the hand moved to another pose.
    const HandSurface hand = CurvedHand();
    HandSurface posed = hand;
    posed.Refit(Posed(hand.grid()));
    constexpr std::size_t kCount = 4000;
    const Projection proj =
        Projection::Central(hand.PalmCenter() + side * kCenterDistance * hand.PalmNormal());
    for (const OrderedCloud& oc : BothOrders(hand, kCount, 409, proj)) {
      SCOPED_TRACE(oc.name);
      const std::vector<float>& cloud = oc.vertices;
      const Binding b = Bind(cloud.data(), kCount, hand, proj);

      // When deforming.
      std::vector<float> out(3 * kCount);
      Deform(b, cloud.data(), kCount, posed, proj, out.data());

      // Then V' = wt (S' + d [P_c - S']_I) + (1 - wt) V + c for mapped vertices, c the
      // vertex's rest correction (zero for most).
      const double tol = kFloatTolerance * Extent(posed.grid());
      std::vector<glm::dvec3> correction(kCount, glm::dvec3(0.0));
      for (std::size_t j = 0; j < b.correction_index.size(); ++j) {
        correction[b.correction_index[j]] = glm::dvec3(
            b.correction[3 * j], b.correction[3 * j + 1], b.correction[3 * j + 2]);
      }
      for (std::size_t k = 0; k < kCount; ++k) {
        const glm::dvec3 v = Vertex(cloud, k);
        if (!b.mapped[k]) {
          EXPECT_EQ(Vertex(out, k), v) << k;
          continue;
        }
        const glm::dvec3 s = posed.Evaluate(b.uv[2 * k], b.uv[2 * k + 1]);
        const glm::dvec3 moved = s + double(b.distance[k]) * glm::normalize(proj.center - s);
        const double wt = b.weight[k];
        const glm::dvec3 expected = wt * moved + (1.0 - wt) * v + correction[k];
        EXPECT_LT(glm::length(Vertex(out, k) - expected), tol) << k;
      }
    }
  }
}

// The float parameter of span `span`'s start, when it rounds to no less than the knot (so that
// the span search puts it in that span and the kernels evaluate the patch at local s = 0).
bool SpanStart(const Parameters& p, int span, float* x) {
  *x = float(p[span]);
  return double(*x) >= p[span];
}

TEST(DeformTest, DegenerateDirectionFallsBackToTheBindTimeDirection) {
  // Given a posed hand and its patches: at a patch corner (s = t = 0) the kernels' Horner
  // evaluation of S'(u, v) is exactly the patch's constant coefficients, so a centre placed there
  // makes P_c - S' the zero vector, for which equation (7) has no direction.
  const HandSurface hand = CurvedHand();
  HandSurface posed = hand;
  posed.Refit(Posed(hand.grid()));
  PatchTable table;
  posed.Patches(posed.control_points(), &table);
  const Parameters& pu = hand.params_u();
  const Parameters& pv = hand.params_v();
  constexpr std::size_t kCount = 2000;
  constexpr float kDistance = 20.0f, kWeight = 0.75f;
  const double tol = kFloatTolerance * Extent(posed.grid());
  // Both of FixDegenerate's branches (a central and a parallel bind), both kernel paths (a
  // coherent block visits runs in vertex order, a shuffled one in patch order).
  const NamedProjection binds[] = {Projections(hand)[0], Projections(hand)[2]};
  for (const NamedProjection& np : binds) {
    for (const OrderedCloud& oc : BothOrders(hand, kCount, 419, np.proj)) {
      SCOPED_TRACE(np.name + ", " + oc.name);
      const std::vector<float>& cloud = oc.vertices;
      Binding b = Bind(cloud.data(), kCount, hand, np.proj);
      // Some vertices moved (in the binding) to patch corners, with a known distance and weight.
      std::vector<std::size_t> corners;
      for (int su = 0; su < kSpanCount; ++su) {
        for (int sv = 0; sv < kSpanCount; ++sv) {
          float u, v;
          if (!SpanStart(pu, su, &u) || !SpanStart(pv, sv, &v)) continue;
          const std::size_t k = 11 + 53 * corners.size();
          b.uv[2 * k] = u;
          b.uv[2 * k + 1] = v;
          b.mapped[k] = 1;
          b.distance[k] = kDistance;
          b.weight[k] = kWeight;
          corners.push_back(k);
        }
      }
      ASSERT_GE(corners.size(), 4u);  // span 0 starts at exactly 0 in both directions
      ASSERT_NO_THROW(b.Validate());
      EXPECT_EQ(b.blocks[0].sorted, oc.name == "shuffled");
      // A central deform adds each vertex's rest correction (zero for most).
      std::vector<glm::dvec3> correction(kCount, glm::dvec3(0.0));
      for (std::size_t j = 0; j < b.correction_index.size(); ++j) {
        correction[b.correction_index[j]] =
            glm::dvec3(b.correction[3 * j], b.correction[3 * j + 1], b.correction[3 * j + 2]);
      }

      for (std::size_t k : corners) {
        const int patch = b.patch[k];
        const float* c = table.data() + patch * kPatchFloats;
        const double u = b.uv[2 * k], v = b.uv[2 * k + 1];
        ASSERT_EQ(float(pu[patch / kSpanCount]), b.uv[2 * k]) << k;
        ASSERT_EQ(float(pv[patch % kSpanCount]), b.uv[2 * k + 1]) << k;
        // When deforming with the centre exactly on S'(u, v) of vertex k.
        const Projection at_vertex = Projection::Central(glm::dvec3(c[0], c[1], c[2]));
        std::vector<float> out(3 * kCount), offsets(3 * kCount);
        Deform(b, cloud.data(), kCount, posed, at_vertex, out.data());
        Deform(b, cloud.data(), kCount, posed, at_vertex, offsets.data(), DeformOutput::kOffsets);

        // Then vertex k takes the bind-time direction at (u, v): towards the bind-time P_c from
        // S(u, v), or against the parallel direction; never NaN, never the zero direction.
        const glm::dvec3 dir = b.projection.mode == ProjectionMode::kParallel
                                   ? -b.projection.direction
                                   : glm::normalize(b.projection.center - hand.Evaluate(u, v));
        const glm::dvec3 rest = Vertex(cloud, k);
        const glm::dvec3 moved = posed.Evaluate(u, v) + double(kDistance) * dir;
        const glm::dvec3 expected =
            double(kWeight) * moved + (1.0 - kWeight) * rest + correction[k];
        EXPECT_LT(glm::length(Vertex(out, k) - expected), tol) << "vertex " << k;
        EXPECT_LT(glm::length(Vertex(offsets, k) - (expected - rest)), tol) << "vertex " << k;
        // (without the fallback it would sit at S' itself, kWeight * kDistance = 15 away)
        // And every other mapped vertex follows equation (7) towards the centre as usual.
        for (std::size_t j = 0; j < kCount; ++j) {
          if (j == k) continue;
          const glm::dvec3 vj = Vertex(cloud, j);
          if (!b.mapped[j]) {
            EXPECT_EQ(Vertex(out, j), vj) << j;
            continue;
          }
          const glm::dvec3 s = posed.Evaluate(b.uv[2 * j], b.uv[2 * j + 1]);
          const glm::dvec3 mj = s + double(b.distance[j]) * glm::normalize(at_vertex.center - s);
          const double wj = b.weight[j];
          ASSERT_LT(glm::length(Vertex(out, j) - (wj * mj + (1.0 - wj) * vj + correction[j])), tol)
              << j;
        }
      }
    }
  }
}

// Offsets against positions minus rest: both are rounded once to float32, from coordinates of
// up to ~256 (ulp 3e-5), so they may differ by a couple of ulps of the coordinates.
constexpr double kOffsetTolerance = 6e-5;

TEST(DeformTest, OffsetsOutputIsPositionsMinusRest) {
  // Given bindings of a cloud in every projection and both vertex orders, and a posed hand.
  const HandSurface hand = CurvedHand();
  HandSurface posed = hand;
  posed.Refit(Posed(hand.grid()));
  constexpr std::size_t kCount = 4000;
  for (const NamedProjection& np : Projections(hand)) {
    for (const OrderedCloud& oc : BothOrders(hand, kCount, 421, np.proj)) {
      SCOPED_TRACE(np.name + ", " + oc.name);
      const std::vector<float>& cloud = oc.vertices;
      const Binding b = Bind(cloud.data(), kCount, hand, np.proj);
      ASSERT_GT(b.mapped_count(), 0u);
      ASSERT_LT(b.mapped_count(), kCount);  // the unmapped branch is exercised too

      // When deforming to positions and to offsets.
      std::vector<float> positions(3 * kCount), offsets(3 * kCount, kNaNf);
      Deform(b, cloud.data(), kCount, posed, np.proj, positions.data());
      Deform(b, cloud.data(), kCount, posed, np.proj, offsets.data(), DeformOutput::kOffsets);

      // Then each offset is the position minus the rest position; exactly 0 where unmapped.
      double largest = 0.0, worst = 0.0;
      for (std::size_t k = 0; k < 3 * kCount; ++k) {
        const double expected = double(positions[k]) - double(cloud[k]);
        if (!b.mapped[k / 3]) {
          EXPECT_EQ(offsets[k], 0.0f) << k / 3;
          continue;
        }
        worst = std::max(worst, std::abs(double(offsets[k]) - expected));
        largest = std::max(largest, std::abs(expected));
      }
      EXPECT_LE(worst, kOffsetTolerance);
      EXPECT_GT(largest, 10.0);  // a real deformation, not zero against zero
    }
  }
}

TEST(DeformTest, BorderWeightsRampFromInteriorToOuterEdge) {
  // Given a parallel binding of a cloud that reaches the outer edges of the domain.
  const HandSurface hand = CurvedHand();
  constexpr std::size_t kCount = 8000;
  const std::vector<float> cloud = Cloud(hand, kCount, 411);
  const Projection proj = Projection::Parallel(-hand.PalmNormal());
  const Parameters& pu = hand.params_u();
  const Parameters& pv = hand.params_v();

  // When binding with the paper's linear ramp.
  const Binding b = Bind(cloud.data(), kCount, hand, proj);

  // Then the weight is 1 wherever (u, v) is in [u_1, u_5] x [v_1, v_5], the product of the two
  // linear ramps elsewhere, and so falls to 0 at the outer edge.
  int interior = 0, near_edge = 0;
  for (std::size_t k = 0; k < kCount; ++k) {
    if (!b.mapped[k]) continue;
    const double u = b.uv[2 * k], v = b.uv[2 * k + 1];
    const double w = b.weight[k];
    EXPECT_GE(w, 0.0);
    EXPECT_LE(w, 1.0);
    if (u >= pu[1] && u <= pu[5] && v >= pv[1] && v <= pv[5]) {
      EXPECT_EQ(w, 1.0) << "interior vertex " << k << " at " << u << ", " << v;
      ++interior;
    }
    EXPECT_NEAR(w, LinearRamp(u, pu) * LinearRamp(v, pv), 1e-6) << k;
    const double edge_distance =
        std::min({u / pu[1], v / pv[1], (1.0 - u) / (1.0 - pu[5]), (1.0 - v) / (1.0 - pv[5])});
    if (edge_distance < 0.05) {
      EXPECT_LE(w, edge_distance + 1e-6) << k;
      ++near_edge;
    }
  }
  // The cloud must exercise both regions for the test to mean anything.
  EXPECT_GT(interior, 1000);
  EXPECT_GT(near_edge, 10);

  // When binding with the other ramps, then kNone is 1 everywhere and kSmooth the smoothstep.
  BindOptions none;
  none.ramp = Ramp::kNone;
  BindOptions smooth;
  smooth.ramp = Ramp::kSmooth;
  const Binding bn = Bind(cloud.data(), kCount, hand, proj, none);
  const Binding bs = Bind(cloud.data(), kCount, hand, proj, smooth);
  auto smoothstep = [](double x) { return x * x * (3.0 - 2.0 * x); };
  for (std::size_t k = 0; k < kCount; ++k) {
    if (!bn.mapped[k]) continue;
    EXPECT_EQ(bn.weight[k], 1.0f) << k;
    const double u = bs.uv[2 * k], v = bs.uv[2 * k + 1];
    EXPECT_NEAR(bs.weight[k], smoothstep(LinearRamp(u, pu)) * smoothstep(LinearRamp(v, pv)), 1e-6)
        << k;
  }
}

TEST(DeformTest, ThrowsOnMismatchedInput) {
  // Given a binding of a small cloud.
  const HandSurface hand = CurvedHand();
  constexpr std::size_t kCount = 500;
  const std::vector<float> cloud = Cloud(hand, kCount, 413);
  const Projection proj =
      Projection::Central(hand.PalmCenter() + kCenterDistance * hand.PalmNormal());
  const Binding b = Bind(cloud.data(), kCount, hand, proj);
  std::vector<float> out(3 * kCount);

  // When the vertex count differs, then Deform throws.
  EXPECT_THROW(Deform(b, cloud.data(), kCount - 1, hand, proj, out.data()), std::invalid_argument);
  // When the surface has other parameters, then Deform throws.
  const HandSurface uniform(hand.grid(), UniformParameters(), UniformParameters());
  EXPECT_THROW(Deform(b, cloud.data(), kCount, uniform, proj, out.data()), std::invalid_argument);
  // When out overlaps the rest positions, then Deform throws.
  std::vector<float> in_place = cloud;
  EXPECT_THROW(Deform(b, in_place.data(), kCount, hand, proj, in_place.data()),
               std::invalid_argument);
  // When binding non-finite vertices, then Bind throws.
  std::vector<float> bad = cloud;
  bad[3 * 17 + 1] = kNaNf;
  EXPECT_THROW(Bind(bad.data(), kCount, hand, proj), std::invalid_argument);
}

TEST(DeformTest, ResultsDoNotDependOnThreadCount) {
  ThreadCountGuard guard;
  // Given a cloud of 50k vertices and a posed hand.
  const HandSurface hand = CurvedHand();
  HandSurface posed = hand;
  posed.Refit(Posed(hand.grid()));
  const Projection central =
      Projection::Central(hand.PalmCenter() + kCenterDistance * hand.PalmNormal());
  // Half coherent, half shuffled, so that blocks take both kernel paths.
  std::vector<float> cloud = ByPatch(Cloud(hand, kManyVertices / 2, 415), hand, central);
  const std::vector<float> shuffled = Cloud(hand, kManyVertices - kManyVertices / 2, 416);
  cloud.insert(cloud.end(), shuffled.begin(), shuffled.end());
  const Projection parallel = Projection::Parallel(-hand.PalmNormal());

  // When binding and deforming with 1 and with 4 threads.
  struct Result {
    Binding binding;
    std::vector<float> central, parallel;
  };
  auto run = [&](int threads) {
    SetNumThreads(threads);
    Result r{Bind(cloud.data(), kManyVertices, hand, central),
             std::vector<float>(3 * kManyVertices), std::vector<float>(3 * kManyVertices)};
    Deform(r.binding, cloud.data(), kManyVertices, posed, central, r.central.data());
    Deform(r.binding, cloud.data(), kManyVertices, posed, parallel, r.parallel.data());
    return r;
  };
  const Result one = run(1);
  const Result four = run(4);

  // Then bindings and deformed vertices are bit-identical.
  auto same = [](const auto& a, const auto& b) {
    return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(a[0])) == 0;
  };
  EXPECT_TRUE(same(one.binding.uv, four.binding.uv));
  EXPECT_TRUE(same(one.binding.distance, four.binding.distance));
  EXPECT_TRUE(same(one.binding.weight, four.binding.weight));
  EXPECT_TRUE(same(one.binding.mapped, four.binding.mapped));
  EXPECT_TRUE(same(one.binding.patch, four.binding.patch));
  EXPECT_EQ(one.binding.fallback_index, four.binding.fallback_index);
  EXPECT_TRUE(same(one.central, four.central));
  EXPECT_TRUE(same(one.parallel, four.parallel));
  // And the deformation is not the identity (so the comparison covers real work).
  EXPECT_FALSE(same(one.central, cloud));
}

// ---------------------------------------------------------------------------------------------
// Binding::Validate

class ValidateTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const HandSurface hand = CurvedHand();
    cloud_ = Cloud(hand, kCount, 417);
    binding_ = Bind(cloud_.data(), kCount, hand,
                    Projection::Central(hand.PalmCenter() + kCenterDistance * hand.PalmNormal()));
  }

  // Expects Validate to throw std::invalid_argument with `field` in the message.
  static void ExpectRejected(Binding b, const std::string& field) {
    try {
      b.Validate();
      ADD_FAILURE() << "Validate accepted a binding with a bad " << field;
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
    }
  }

  static constexpr std::size_t kCount = 300;
  std::vector<float> cloud_;
  Binding binding_;
};

TEST_F(ValidateTest, AcceptsABindingAndDerivesItsPatches) {
  // Given a fresh binding with its patch indices removed.
  Binding b = binding_;
  b.patch.clear();
  // When validating, then it passes and recomputes the same patches.
  ASSERT_NO_THROW(b.Validate());
  EXPECT_EQ(b.patch, binding_.patch);
  ASSERT_GT(binding_.mapped_count(), 0u);
}

TEST_F(ValidateTest, DeformRejectsAnUnscheduledBinding) {
  // Given a binding filled field by field without Validate() (its schedule is missing).
  Binding b;
  b.uv = binding_.uv;
  b.distance = binding_.distance;
  b.weight = binding_.weight;
  b.mapped = binding_.mapped;
  b.params_u = binding_.params_u;
  b.params_v = binding_.params_v;
  b.control_points = binding_.control_points;
  b.projection = binding_.projection;
  const HandSurface hand = CurvedHand();
  std::vector<float> out(cloud_.size());
  // When deforming, then it refuses instead of silently writing nothing.
  EXPECT_THROW(Deform(b, cloud_.data(), kCount, hand, b.projection, out.data()),
               std::invalid_argument);
  // And once validated it deforms.
  b.Validate();
  EXPECT_NO_THROW(Deform(b, cloud_.data(), kCount, hand, b.projection, out.data()));
}

TEST_F(ValidateTest, RejectsWrongSizeUv) {
  Binding b = binding_;
  b.uv.pop_back();
  ExpectRejected(b, "uv");
  Binding longer = binding_;
  longer.uv.push_back(0.5f);
  longer.uv.push_back(0.5f);
  ExpectRejected(longer, "uv");
}

TEST_F(ValidateTest, RejectsNonFiniteDistance) {
  Binding b = binding_;
  b.distance[kCount / 2] = kNaNf;
  ExpectRejected(b, "distance");
  Binding inf = binding_;
  inf.distance[0] = std::numeric_limits<float>::infinity();
  ExpectRejected(inf, "distance");
}

TEST_F(ValidateTest, RejectsWeightOutsideUnitInterval) {
  Binding above = binding_;
  above.weight[5] = 1.5f;
  ExpectRejected(above, "weight");
  Binding below = binding_;
  below.weight[7] = -0.25f;
  ExpectRejected(below, "weight");
  Binding nan = binding_;
  nan.weight[9] = kNaNf;
  ExpectRejected(nan, "weight");
  Binding short_weight = binding_;
  short_weight.weight.pop_back();
  ExpectRejected(short_weight, "weight");
}

TEST_F(ValidateTest, RejectsOtherBadFields) {
  Binding uv_range = binding_;
  uv_range.uv[3] = 1.25f;
  ExpectRejected(uv_range, "uv");
  Binding mapped = binding_;
  mapped.mapped[2] = 2;
  ExpectRejected(mapped, "mapped");
  Binding params = binding_;
  params.params_u[3] = params.params_u[2];
  ExpectRejected(params, "params_u");
  Binding control = binding_;
  control.control_points[40].y = std::numeric_limits<double>::quiet_NaN();
  ExpectRejected(control, "control_points");
}

// ---------------------------------------------------------------------------------------------
// ParallelFor

TEST(ParallelForTest, RunsEveryTaskExactlyOnce) {
  ThreadCountGuard guard;
  for (int threads : {1, 2, 4, 7}) {
    SCOPED_TRACE("threads " + std::to_string(threads));
    // Given a thread count and per-task counters.
    SetNumThreads(threads);
    EXPECT_EQ(NumThreads(), threads);
    for (std::size_t count : {std::size_t(0), std::size_t(1), std::size_t(3), std::size_t(10007)}) {
      std::vector<std::atomic<int>> runs(count);
      for (auto& r : runs) r.store(0);

      // When running the tasks.
      ParallelFor(count, [&](std::size_t t) { runs.at(t).fetch_add(1); });

      // Then each ran exactly once.
      for (std::size_t t = 0; t < count; ++t) ASSERT_EQ(runs[t].load(), 1) << "task " << t;
    }
  }
}

TEST(ParallelForTest, RethrowsATaskException) {
  ThreadCountGuard guard;
  for (int threads : {1, 4}) {
    SCOPED_TRACE("threads " + std::to_string(threads));
    // Given a job whose task 537 throws.
    SetNumThreads(threads);
    auto job = [](std::size_t t) {
      if (t == 537) throw std::runtime_error("task 537 failed");
    };
    // When running it, then the task's exception reaches the caller.
    try {
      ParallelFor(1000, job);
      ADD_FAILURE() << "expected the task's exception";
    } catch (const std::runtime_error& e) {
      EXPECT_STREQ(e.what(), "task 537 failed");
    }
    // And the pool still runs later jobs completely.
    std::atomic<int> total{0};
    ParallelFor(2000, [&](std::size_t) { total.fetch_add(1); });
    EXPECT_EQ(total.load(), 2000);
  }
}

TEST(ParallelForTest, ConcurrentCallersEachRunTheirTasksOnce) {
  ThreadCountGuard guard;
  SetNumThreads(4);
  // Given 4 threads that each run 20 jobs at once (callers that find the pool busy run serially).
  constexpr int kCallers = 4, kJobs = 20;
  constexpr std::size_t kTasks = 500;
  std::vector<std::vector<std::atomic<int>>> runs(kCallers);
  for (auto& r : runs) r = std::vector<std::atomic<int>>(kTasks);
  std::vector<std::thread> callers;

  // When they all call ParallelFor.
  for (int c = 0; c < kCallers; ++c) {
    callers.emplace_back([&runs, c] {
      for (int job = 0; job < kJobs; ++job) {
        ParallelFor(kTasks, [&](std::size_t t) { runs[c][t].fetch_add(1); });
      }
    });
  }
  for (std::thread& t : callers) t.join();

  // Then every caller's every task ran once per job.
  for (int c = 0; c < kCallers; ++c) {
    for (std::size_t t = 0; t < kTasks; ++t) {
      ASSERT_EQ(runs[c][t].load(), kJobs) << "caller " << c << " task " << t;
    }
  }
}

TEST(ParallelForTest, NestedCallsRunInline) {
  ThreadCountGuard guard;
  SetNumThreads(3);
  // Given tasks that themselves call ParallelFor (on a pool thread or on the caller's).
  constexpr std::size_t kOuter = 16, kInner = 50;
  std::vector<std::atomic<int>> runs(kOuter * kInner);
  // When the outer call runs, then it neither deadlocks nor loses an inner task.
  ParallelFor(kOuter, [&](std::size_t o) {
    ParallelFor(kInner, [&](std::size_t i) { runs[o * kInner + i].fetch_add(1); });
  });
  for (std::size_t k = 0; k < runs.size(); ++k) ASSERT_EQ(runs[k].load(), 1) << k;
}

TEST(ParallelForTest, NonPositiveCountRestoresDefault) {
  ThreadCountGuard guard;
  SetNumThreads(3);
  EXPECT_EQ(NumThreads(), 3);
  SetNumThreads(0);
  EXPECT_GE(NumThreads(), 1);
  const int default_threads = NumThreads();
  SetNumThreads(-5);
  EXPECT_EQ(NumThreads(), default_threads);
}

}  // namespace
}  // namespace handsculpt
