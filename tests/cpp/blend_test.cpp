// Tests of two hands on one mesh (blend.hpp): the blend weights of each rule in closed form, and
// the combining pass against a plain double-precision sum.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <stdexcept>
#include <vector>

#include "handsculpt/blend.hpp"
#include "handsculpt/parallel.hpp"

namespace handsculpt {
namespace {

// A binding holding just what blending reads: mapped, weight and distance per vertex.
Binding Mapping(const std::vector<std::uint8_t>& mapped, const std::vector<float>& weight,
                const std::vector<float>& distance) {
  Binding b;
  b.mapped = mapped;
  b.weight = weight;
  b.distance = distance;
  b.uv.assign(2 * mapped.size(), 0.5f);
  return b;
}

struct Gammas {
  std::vector<float> a, b;
};

Gammas Weights(const Binding& a, const Binding& b, BlendRule rule) {
  Gammas g{std::vector<float>(a.size()), std::vector<float>(a.size())};
  BlendWeights(a, b, rule, g.a.data(), g.b.data());
  return g;
}

TEST(BlendWeights, DistanceRuleIsInverseDistance) {
  // Vertex 0: 10 from hand a, 90 from hand b -> 1/10 : 1/90 = 0.9 : 0.1. Vertex 1: halfway.
  // Vertex 2: border weights 0.5 and 1 at equal distances -> 1/3 : 2/3. Vertex 3: signs ignored.
  const Binding a = Mapping({1, 1, 1, 1}, {1, 1, 0.5f, 1}, {10, 20, 7, -10});
  const Binding b = Mapping({1, 1, 1, 1}, {1, 1, 1, 1}, {90, 20, 7, 90});
  const Gammas g = Weights(a, b, BlendRule::kDistance);
  EXPECT_NEAR(g.a[0], 0.9, 1e-7);
  EXPECT_NEAR(g.b[0], 0.1, 1e-7);
  EXPECT_FLOAT_EQ(g.a[1], 0.5f);
  EXPECT_NEAR(g.a[2], 1.0 / 3.0, 1e-7);
  EXPECT_NEAR(g.b[2], 2.0 / 3.0, 1e-7);
  EXPECT_NEAR(g.a[3], 0.9, 1e-7);
}

TEST(BlendWeights, AVertexOnOneHandsSurfaceTakesThatHandWhole) {
  const Binding a = Mapping({1, 1}, {1, 0.25f}, {0, 0});
  const Binding b = Mapping({1, 1}, {1, 0.75f}, {40, 0});
  const Gammas g = Weights(a, b, BlendRule::kDistance);
  EXPECT_EQ(g.a[0], 1.0f);
  EXPECT_EQ(g.b[0], 0.0f);
  // On both surfaces at once (d = 0 for both): the border weights decide.
  EXPECT_FLOAT_EQ(g.a[1], 0.25f);
  EXPECT_FLOAT_EQ(g.b[1], 0.75f);
}

TEST(BlendWeights, AVertexOneHandAloneMapsTakesItWholeUnderEveryRule) {
  // Vertex 0: only a maps; 1: only b; 2: neither; 3: b maps with weight 0 (its border's edge).
  const Binding a = Mapping({1, 0, 0, 1}, {0.3f, 1, 1, 0.6f}, {5, 5, 5, 5});
  const Binding b = Mapping({0, 1, 0, 1}, {1, 0.2f, 1, 0}, {5, 5, 5, 5});
  for (BlendRule rule : {BlendRule::kDistance, BlendRule::kBorder}) {
    const Gammas g = Weights(a, b, rule);
    EXPECT_EQ(g.a, (std::vector<float>{1, 0, 0, 1}));
    EXPECT_EQ(g.b, (std::vector<float>{0, 1, 0, 0}));
  }
  const Gammas s = Weights(a, b, BlendRule::kSum);
  EXPECT_EQ(s.a, (std::vector<float>{1, 0, 0, 1}));
  EXPECT_EQ(s.b, (std::vector<float>{0, 1, 0, 1}));
}

TEST(BlendWeights, BorderRuleAveragesAndSumRuleAdds) {
  const Binding a = Mapping({1, 1}, {1, 0.2f}, {10, 1});
  const Binding b = Mapping({1, 1}, {1, 0.6f}, {90, 2});
  const Gammas border = Weights(a, b, BlendRule::kBorder);
  EXPECT_FLOAT_EQ(border.a[0], 0.5f);
  EXPECT_FLOAT_EQ(border.a[1], 0.25f);
  EXPECT_FLOAT_EQ(border.b[1], 0.75f);
  const Gammas sum = Weights(a, b, BlendRule::kSum);
  EXPECT_EQ(sum.a, (std::vector<float>{1, 1}));
  EXPECT_EQ(sum.b, (std::vector<float>{1, 1}));
}

TEST(BlendWeights, WeightsAreContinuousAsTheOtherHandsBorderWeightFades) {
  // Hand b's border weight falls to 0 while a maps fully: gamma_a rises to 1 without a step.
  double previous = 0.0;
  for (int k = 0; k <= 100; ++k) {
    const float wb = 1.0f - k / 100.0f;
    const Gammas g = Weights(Mapping({1}, {1}, {50}), Mapping({1}, {wb}, {50}), BlendRule::kDistance);
    EXPECT_NEAR(g.a[0] + g.b[0], 1.0, 1e-6);
    if (k > 0) EXPECT_LT(std::abs(g.a[0] - previous), 0.02);
    previous = g.a[0];
  }
  EXPECT_EQ(previous, 1.0);
}

TEST(BlendWeights, RefusesBindingsOfDifferentSizes) {
  const Binding a = Mapping({1, 1}, {1, 1}, {1, 1});
  const Binding b = Mapping({1}, {1}, {1});
  std::vector<float> ga(2), gb(2);
  EXPECT_THROW(BlendWeights(a, b, BlendRule::kDistance, ga.data(), gb.data()),
               std::invalid_argument);
}

TEST(CombineOffsets, MatchesADoubleSumForAnyThreadCountAndInPlace) {
  const std::size_t n = 70000;  // several blocks
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> value(-50, 50), weight(0, 1);
  std::vector<float> rest(3 * n), oa(3 * n), ob(3 * n), ga(n), gb(n);
  for (auto* v : {&rest, &oa, &ob}) {
    for (float& x : *v) x = value(rng);
  }
  for (std::size_t i = 0; i < n; ++i) {
    ga[i] = weight(rng);
    gb[i] = 1.0f - ga[i];
  }
  const float* offsets[] = {oa.data(), ob.data()};
  const float* weights[] = {ga.data(), gb.data()};
  std::vector<float> one(3 * n), many(3 * n);
  SetNumThreads(1);
  EXPECT_EQ(CombineOffsets(n, 2, offsets, weights, rest.data(), one.data()), n);
  SetNumThreads(4);
  EXPECT_EQ(CombineOffsets(n, 2, offsets, weights, rest.data(), many.data()), n);
  SetNumThreads(0);
  EXPECT_EQ(one, many);
  for (std::size_t i = 0; i < 3 * n; ++i) {
    const double expected = double(rest[i]) + double(ga[i / 3]) * oa[i] + double(gb[i / 3]) * ob[i];
    ASSERT_NEAR(one[i], expected, 1e-4) << "value " << i;
  }
  // Without rest, into the first hand's own buffer: the combined offsets alone.
  std::vector<float> in_place = oa;
  const float* aliased[] = {in_place.data(), ob.data()};
  CombineOffsets(n, 2, aliased, weights, nullptr, in_place.data());
  for (std::size_t i = 0; i < 3 * n; ++i) {
    ASSERT_NEAR(in_place[i] + rest[i], one[i], 1e-4) << "value " << i;
  }
}

TEST(CombineOffsets, ZeroOffsetsGiveTheRestPositionsBitForBit) {
  const std::size_t n = 1000;
  std::vector<float> rest(3 * n), zero(3 * n, 0.0f), g(n, 0.5f), out(3 * n);
  for (std::size_t i = 0; i < 3 * n; ++i) rest[i] = 1e3f * std::sin(float(i));
  const float* offsets[] = {zero.data(), zero.data()};
  const float* weights[] = {g.data(), g.data()};
  CombineOffsets(n, 2, offsets, weights, rest.data(), out.data());
  EXPECT_EQ(out, rest);
}

TEST(CombineOffsets, ReportsTheFirstBadWeightOrNonFiniteResultForAnyHandCount) {
  const std::size_t n = 40000;
  std::vector<float> zero(3 * n, 0.0f), g(n, 0.25f), out(3 * n);
  const float* offsets[] = {zero.data(), zero.data(), zero.data()};
  const float* weights[] = {g.data(), g.data(), g.data()};
  EXPECT_EQ(CombineOffsets(n, 3, offsets, weights, nullptr, out.data()), n);
  std::vector<float> bad_weight = g, bad_offset = zero;
  bad_weight[30001] = 1.5f;
  bad_offset[3 * 20000 + 2] = std::numeric_limits<float>::infinity();
  const float* with_bad_weight[] = {g.data(), bad_weight.data()};
  const float* with_bad_offset[] = {zero.data(), bad_offset.data()};
  EXPECT_EQ(CombineOffsets(n, 2, offsets, with_bad_weight, nullptr, out.data()), 30001u);
  EXPECT_EQ(CombineOffsets(n, 2, with_bad_offset, with_bad_weight, nullptr, out.data()), 20000u);
}

}  // namespace
}  // namespace handsculpt
