// Blend weights of two hands and the combining pass (blend.hpp).
#include "handsculpt/blend.hpp"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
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
        // w_a / |d_a| : w_b / |d_b|, multiplied through by |d_a| |d_b| so that a vertex on one
        // hand's surface (d = 0) takes that hand whole instead of dividing by zero.
        const double da = std::abs(double(a.distance[i]));
        const double db = std::abs(double(b.distance[i]));
        if (da + db > 0.0) {
          na = wa * db;
          nb = wb * da;
        }
      }
      const double sum = na + nb;  // > 0: both weights are positive
      gamma_a[i] = float(na / sum);
      gamma_b[i] = float(nb / sum);
    }
  });
}

namespace {

// Two hands, out = [rest +] ga * oa + gb * ob, with no pointer aliasing another (kInPlace: oa is
// out itself, read and written at the same index). Written so that it vectorises: the compiler
// may assume the restrict-qualified arrays do not overlap out.
template <bool kRest, bool kInPlace>
void CombineTwo(std::size_t begin, std::size_t end, const float* __restrict ga,
                const float* __restrict gb, const float* oa, const float* __restrict ob,
                const float* __restrict rest, float* out) {
  const float* __restrict a = kInPlace ? nullptr : oa;
  for (std::size_t i = begin; i < end; ++i) {
    const float g0 = ga[i], g1 = gb[i];
    for (int k = 0; k < 3; ++k) {
      const std::size_t j = 3 * i + k;
      const float first = kInPlace ? out[j] : a[j];
      out[j] = (kRest ? rest[j] : 0.0f) + (g0 * first + g1 * ob[j]);  // as the general loop
    }
  }
}

// One block of CombineOffsets for `hands` hands: the two-hand loops above where their pointers
// allow (no overlap, or out being the first hand's offsets), else the general loop, which is
// elementwise and so right for any overlap.
void CombineBlock(std::size_t begin, std::size_t end, std::size_t n, std::size_t hands,
                  const float* const* offsets, const float* const* weights, const float* rest,
                  float* out) {
  auto overlaps = [n, out](const float* p) {
    return p != nullptr && p < out + 3 * n && out < p + 3 * n;
  };
  if (hands == 2 && !overlaps(offsets[1]) && !overlaps(rest)) {
    const float* oa = offsets[0];
    if (oa == out) {
      if (rest != nullptr) {
        CombineTwo<true, true>(begin, end, weights[0], weights[1], oa, offsets[1], rest, out);
      } else {
        CombineTwo<false, true>(begin, end, weights[0], weights[1], oa, offsets[1], rest, out);
      }
      return;
    }
    if (!overlaps(oa)) {
      if (rest != nullptr) {
        CombineTwo<true, false>(begin, end, weights[0], weights[1], oa, offsets[1], rest, out);
      } else {
        CombineTwo<false, false>(begin, end, weights[0], weights[1], oa, offsets[1], rest, out);
      }
      return;
    }
  }
  for (std::size_t i = begin; i < end; ++i) {
    for (int k = 0; k < 3; ++k) {
      const std::size_t j = 3 * i + k;
      float sum = 0.0f;
      for (std::size_t h = 0; h < hands; ++h) sum += weights[h][i] * offsets[h][j];
      out[j] = (rest != nullptr ? rest[j] : 0.0f) + sum;
    }
  }
}

// The first vertex of [begin, end) with a weight outside [0, 1] or a result that is not finite.
std::size_t FirstBad(std::size_t begin, std::size_t end, std::size_t hands,
                     const float* const* weights, const float* out) {
  for (std::size_t i = begin; i < end; ++i) {
    bool ok = std::isfinite(out[3 * i]) && std::isfinite(out[3 * i + 1]) &&
              std::isfinite(out[3 * i + 2]);
    for (std::size_t h = 0; h < hands; ++h) {
      const float g = weights[h][i];
      ok = ok && g >= 0.0f && g <= 1.0f;
    }
    if (!ok) return i;
  }
  return end;
}

}  // namespace

std::size_t CombineOffsets(std::size_t n, std::size_t hands, const float* const* offsets,
                           const float* const* weights, const float* rest, float* out) {
  std::atomic<std::size_t> first_bad{n};
  ParallelFor((n + kBlendBlock - 1) / kBlendBlock, [&](std::size_t task) {
    const std::size_t begin = task * kBlendBlock, end = std::min(n, begin + kBlendBlock);
    CombineBlock(begin, end, n, hands, offsets, weights, rest, out);
    // The block's output is still in cache: checking it here costs little.
    const std::size_t bad = FirstBad(begin, end, hands, weights, out);
    if (bad < end) {
      std::size_t seen = first_bad.load();
      while (bad < seen && !first_bad.compare_exchange_weak(seen, bad)) {
      }
    }
  });
  return first_bad.load();
}

}  // namespace handsculpt
