// Blend weights of two hands and the combining pass (blend.hpp).
#include "handsculpt/blend.hpp"

#include <algorithm>
#include <stdexcept>
#include <string>

#include "handsculpt/parallel.hpp"

namespace handsculpt {
namespace {

// Vertices per task: fixed, so that results never depend on the thread count.
constexpr std::size_t kBlendBlock = 16384;

// The border weight a hand gives a vertex for blending: 0 where it does not map it.
float MappedWeight(const Binding& b, std::size_t i) {
  return b.mapped[i] ? std::max(b.weight[i], 0.0f) : 0.0f;
}

}  // namespace

void BlendWeights(const Binding& a, const Binding& b, BlendRule rule, float* gamma_a,
                  float* gamma_b) {
  const std::size_t n = a.size();
  if (b.size() != n) {
    throw std::invalid_argument("bindings: the first has " + std::to_string(n) +
                                " vertices, the second " + std::to_string(b.size()) +
                                " (bind both hands to the same mesh)");
  }
  ParallelFor((n + kBlendBlock - 1) / kBlendBlock, [&](std::size_t task) {
    const std::size_t end = std::min(n, (task + 1) * kBlendBlock);
    for (std::size_t i = task * kBlendBlock; i < end; ++i) {
      const float wa = MappedWeight(a, i), wb = MappedWeight(b, i);
      if (rule == BlendRule::kSum) {
        gamma_a[i] = a.mapped[i] ? 1.0f : 0.0f;
        gamma_b[i] = b.mapped[i] ? 1.0f : 0.0f;
        continue;
      }
      if (wa <= 0.0f || wb <= 0.0f) {  // one hand (or none) moves the vertex: it takes it whole
        gamma_a[i] = wa > 0.0f ? 1.0f : 0.0f;
        gamma_b[i] = wb > 0.0f ? 1.0f : 0.0f;
        continue;
      }
      double na = wa, nb = wb;
      if (rule == BlendRule::kDistance) {
        // w_a / d_a^2 : w_b / d_b^2, multiplied through by d_a^2 d_b^2 so that a vertex on one
        // hand's surface (d = 0) takes that hand whole instead of dividing by zero.
        const double da2 = double(a.distance[i]) * a.distance[i];
        const double db2 = double(b.distance[i]) * b.distance[i];
        if (da2 + db2 > 0.0) {
          na = wa * db2;
          nb = wb * da2;
        }
      }
      const double sum = na + nb;  // > 0: both weights are positive
      gamma_a[i] = float(na / sum);
      gamma_b[i] = float(nb / sum);
    }
  });
}

void CombineOffsets(std::size_t n, std::size_t hands, const float* const* offsets,
                    const float* const* weights, const float* rest, float* out) {
  ParallelFor((n + kBlendBlock - 1) / kBlendBlock, [&](std::size_t task) {
    const std::size_t begin = task * kBlendBlock, end = std::min(n, begin + kBlendBlock);
    for (std::size_t i = begin; i < end; ++i) {
      float x = 0.0f, y = 0.0f, z = 0.0f;
      for (std::size_t h = 0; h < hands; ++h) {
        const float g = weights[h][i];
        const float* o = offsets[h] + 3 * i;
        x += g * o[0];
        y += g * o[1];
        z += g * o[2];
      }
      if (rest != nullptr) {
        x += rest[3 * i];
        y += rest[3 * i + 1];
        z += rest[3 * i + 2];
      }
      out[3 * i] = x;
      out[3 * i + 1] = y;
      out[3 * i + 2] = z;
    }
  });
}

}  // namespace handsculpt
