// The per-frame kernel: equation (7) with the border weights, on flat float32 arrays.
//
// Work follows the binding's schedule: fixed blocks of vertices, each cut into runs of vertices
// that map to the same patch (span pair) of the surface. A run evaluates one bicubic polynomial
// whose 48 coefficients stay in registers, so its loop vectorises without gathering coefficients.
// Blocks whose vertex order keeps neighbours together (most meshes) are visited in vertex order;
// blocks that change patch too often (a shuffled mesh) are visited in patch order through the
// block-local index list, gathering vertex data instead.
#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>
#include <limits>
#include <glm/geometric.hpp>
#include <stdexcept>
#include <string>

#include "handsculpt/binding.hpp"
#include "handsculpt/parallel.hpp"
#include "kernels/kernels.hpp"

namespace handsculpt {
namespace {

using kernels::BlockData;
using kernels::Gathered;
using kernels::Horner;
using kernels::kChunk;
using kernels::kMinDirectionLength2;
using kernels::PatchFrame;
static_assert(kernels::kPatchFloats == kPatchFloats, "kernels.hpp and surface.hpp disagree");

// Block-local vertex indices of a run: consecutive, or through the block's patch order.
struct Consecutive {
  int begin;
  int operator()(int k) const { return begin + k; }
};
struct Listed {
  const std::uint16_t* __restrict order;
  int operator()(int k) const { return order[k]; }
};

// Pulls a block's data into cache in address order, before the listed runs visit it in patch
// order: the hardware prefetchers follow a sequential sweep, not the random accesses after it.
void PrefetchBlock(const BlockData& d, std::size_t count) {
  constexpr std::size_t kLine = 64;
  auto sweep = [](const void* begin, std::size_t bytes, auto touch) {
    const char* p = static_cast<const char*>(begin);
    for (std::size_t k = 0; k < bytes; k += kLine) touch(p + k);
  };
#if defined(__GNUC__) || defined(__clang__)
  auto read = [](const char* p) { __builtin_prefetch(p, 0, 3); };
  auto write = [](const char* p) { __builtin_prefetch(p, 1, 3); };
#else  // MSVC and others: a plain load brings the line in as well
  auto read = [](const char* p) { static_cast<void>(*static_cast<const volatile char*>(p)); };
  auto write = read;
#endif
  sweep(d.uv, 2 * sizeof(float) * count, read);
  sweep(d.distance, sizeof(float) * count, read);
  sweep(d.weight, sizeof(float) * count, read);
  sweep(d.rest, 3 * sizeof(float) * count, read);
  sweep(d.out, 3 * sizeof(float) * count, write);
}

// A run visited through the block's patch order: gather, compute, scatter, chunk by chunk.
// Returns how many vertices had a degenerate direction (central mode).
int ListedRun(const kernels::Table& kern, const PatchFrame& f, bool central, kernels::Center center,
              const BlockData& d, const std::uint16_t* order, int count) {
  Gathered g;
  int degenerate = 0;
  for (int start = 0; start < count; start += kChunk) {
    const int m = std::min(kChunk, count - start);
    const std::uint16_t* idx = order + start;
    for (int k = 0; k < m; ++k) {
      const int i = idx[k];
      g.u[k] = d.uv[2 * i];
      g.v[k] = d.uv[2 * i + 1];
      g.distance[k] = d.distance[i];
      g.weight[k] = d.weight[i];
      g.rx[k] = d.rest[3 * i];
      g.ry[k] = d.rest[3 * i + 1];
      g.rz[k] = d.rest[3 * i + 2];
    }
    if (central) {
      degenerate += kern.central_chunk(f, center, d.keep, &g, m);
    } else {
      kern.parallel_chunk(f, d.keep, &g, m);
    }
    for (int k = 0; k < m; ++k) {
      const int i = idx[k];
      d.out[3 * i] = g.ox[k];
      d.out[3 * i + 1] = g.oy[k];
      d.out[3 * i + 2] = g.oz[k];
    }
  }
  return degenerate;
}

// Replaces the degenerate directions of a central run by the bind-time direction at (u, v).
template <typename Index>
void FixDegenerate(const Binding& b, const HandSurface& surface, const PatchFrame& f,
                   const glm::vec3& center, std::size_t base, const BlockData& d, Index index,
                   int count) {
  for (int k = 0; k < count; ++k) {
    const int i = index(k);
    const float s = (d.uv[2 * i] - f.u0) * f.inv_du;
    const float t = (d.uv[2 * i + 1] - f.v0) * f.inv_dv;
    const glm::vec3 S(Horner(f.coef, 0, s, t), Horner(f.coef, 1, s, t), Horner(f.coef, 2, s, t));
    const glm::vec3 to_center = center - S;
    if (glm::dot(to_center, to_center) > kMinDirectionLength2) continue;
    glm::dvec3 dir(0.0);  // stays zero only if the bind-time direction is undefined too
    if (b.projection.mode == ProjectionMode::kParallel) {
      dir = -b.projection.direction;  // towards P_c at infinity
    } else {
      const std::size_t v = base + std::size_t(i);
      const glm::dvec3 s0 = surface.EvaluateNet(b.control_points, b.uv[2 * v], b.uv[2 * v + 1]);
      const glm::dvec3 back = b.projection.center - s0;
      const double len = glm::length(back);
      if (len > 0.0) dir = back / len;
    }
    const glm::vec3 moved = S + d.distance[i] * glm::vec3(dir);
    const float w = d.weight[i];
    for (int a = 0; a < 3; ++a) {
      d.out[3 * i + a] = d.keep * d.rest[3 * i + a] + w * (moved[a] - d.rest[3 * i + a]);
    }
  }
}

}  // namespace

const char* KernelIsa() { return kernels::Best().isa; }

void Deform(const Binding& b, const float* vertices, std::size_t n, const HandSurface& surface,
            const Projection& proj, float* out, DeformOutput output) {
  if (n != b.size()) {
    throw std::invalid_argument("vertices: the binding has " + std::to_string(b.size()) +
                                " vertices, got " + std::to_string(n));
  }
  if (surface.params_u() != b.params_u || surface.params_v() != b.params_v) {
    throw std::invalid_argument(
        "surface: its parameters differ from the binding's; refit the bind-time surface to the "
        "new grid instead of making a new one");
  }
  if (b.patch.size() != n || b.order.size() != n ||
      b.blocks.size() != (n + kDeformBlock - 1) / kDeformBlock) {
    throw std::invalid_argument("binding: not scheduled for its vertices (call Validate())");
  }
  if (n > 0 && out < vertices + 3 * n && vertices < out + 3 * n) {
    throw std::invalid_argument("out: must not overlap vertices (the rest positions)");
  }
  PatchTable table;
  const bool central = proj.mode == ProjectionMode::kCentral;
  if (central) {
    surface.Patches(surface.control_points(), &table);
  } else {
    ControlNet delta;
    for (std::size_t k = 0; k < delta.size(); ++k) {
      delta[k] = surface.control_points()[k] - b.control_points[k];
    }
    surface.Patches(delta, &table);
  }
  const glm::vec3 center(proj.center);
  const kernels::Center c{center.x, center.y, center.z};
  const kernels::Table& kern = kernels::Best();
  const Parameters& pu = b.params_u;
  const Parameters& pv = b.params_v;

  // The rest corrections rebuild the bind pose of the central mode's formula; the parallel mode's
  // adds Delta S to the rest position and needs none.
  const bool corrected = central && !b.correction_index.empty();
  std::atomic<std::size_t> first_bad_block{std::numeric_limits<std::size_t>::max()};

  ParallelFor(b.blocks.size(), [&](std::size_t blk) {
    const BlockSchedule& schedule = b.blocks[blk];
    const std::size_t base = blk * kDeformBlock;
    const std::size_t len = std::min(kDeformBlock, n - base);
    const BlockData d{b.uv.data() + 2 * base, b.distance.data() + base,
                      b.weight.data() + base, vertices + 3 * base,
                      out + 3 * base,         output == DeformOutput::kPositions ? 1.0f : 0.0f};
    const std::uint16_t* order = b.order.data() + base;
    if (schedule.sorted) PrefetchBlock(d, len);
    for (std::uint32_t r = 0; r < schedule.run_count; ++r) {
      const Run& run = b.runs[schedule.first_run + r];
      const int count = run.count;
      const std::uint16_t* listed = order + run.begin;
      if (run.patch == kNoPatch) {
        // Unmapped vertices stay: their position is the rest position, their offset zero.
        for (int k = 0; k < count; ++k) {
          const int i = schedule.sorted ? listed[k] : run.begin + k;
          for (int a = 0; a < 3; ++a) d.out[3 * i + a] = d.keep * d.rest[3 * i + a];
        }
        continue;
      }
      const int su = run.patch / kSpanCount, sv = run.patch % kSpanCount;
      const PatchFrame f{table.data() + run.patch * kPatchFloats, float(pu[su]),
                         float(1.0 / (pu[su + 1] - pu[su])), float(pv[sv]),
                         float(1.0 / (pv[sv + 1] - pv[sv]))};
      if (schedule.sorted) {
        if (ListedRun(kern, f, central, c, d, listed, count) > 0) {
          FixDegenerate(b, surface, f, center, base, d, Listed{listed}, count);
        }
      } else if (central) {
        if (kern.central_run(f, c, d, run.begin, count) > 0) {
          FixDegenerate(b, surface, f, center, base, d, Consecutive{run.begin}, count);
        }
      } else {
        kern.parallel_run(f, d, run.begin, count);
      }
    }
    if (corrected) {
      for (std::uint32_t k = b.block_corrections[blk]; k < b.block_corrections[blk + 1]; ++k) {
        const std::size_t i = b.correction_index[k] - base;
        for (int a = 0; a < 3; ++a) d.out[3 * i + a] += b.correction[3 * k + a];
      }
    }
    // The block's rest positions are still in cache: checking them here costs little.
    if (kern.count_non_finite(d.rest, 3 * len) > 0) {
      std::size_t seen = first_bad_block.load();
      while (blk < seen && !first_bad_block.compare_exchange_weak(seen, blk)) {
      }
    }
  });
  const std::size_t bad = first_bad_block.load();
  if (bad != std::numeric_limits<std::size_t>::max()) {
    std::size_t i = bad * kDeformBlock;
    while (std::isfinite(vertices[3 * i]) && std::isfinite(vertices[3 * i + 1]) &&
           std::isfinite(vertices[3 * i + 2])) {
      ++i;
    }
    throw std::invalid_argument("vertices: row " + std::to_string(i) +
                                " is not finite (the rest positions must be)");
  }
}

}  // namespace handsculpt
