// The per-frame kernel: equation (7) with the border weights, on flat float32 arrays.
//
// Work follows the binding's schedule: fixed blocks of vertices, each cut into runs of vertices
// that map to the same patch (span pair) of the surface. A run evaluates one bicubic polynomial
// whose 48 coefficients stay in registers, so its loop vectorises without gathering coefficients.
// Blocks whose vertex order keeps neighbours together (most meshes) are visited in vertex order;
// blocks that change patch too often (a shuffled mesh) are visited in patch order through the
// block-local index list, gathering vertex data instead.
#include <algorithm>
#include <cmath>
#include <cstring>
#include <glm/geometric.hpp>
#include <stdexcept>
#include <string>

#include "handsculpt/binding.hpp"
#include "handsculpt/parallel.hpp"

#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__)
// Run-time dispatch: AVX-512, AVX2 + FMA, and the x86-64 baseline.
#define HS_KERNEL_CLONES \
  __attribute__((target_clones("arch=x86-64-v4", "arch=x86-64-v3", "default")))
#define HS_INLINE inline __attribute__((always_inline))
#else
#define HS_KERNEL_CLONES
#define HS_INLINE inline
#endif

namespace handsculpt {
namespace {

// Below this squared length (in squared scene units) the direction P_c - S' is undefined and the
// bind-time direction is used instead. Far below any meaningful distance, far above float32
// underflow.
constexpr float kMinDirectionLength2 = 1e-30f;

struct PatchFrame {
  const float* coef;  // 48 coefficients, (p * 4 + q) * 3 + axis
  float u0, inv_du, v0, inv_dv;
};

// Block-local vertex indices of a run: consecutive, or through the block's patch order.
struct Consecutive {
  int begin;
  HS_INLINE int operator()(int k) const { return begin + k; }
};
struct Listed {
  const std::uint16_t* __restrict order;
  HS_INLINE int operator()(int k) const { return order[k]; }
};

// Per-block views of the binding's arrays and of the mesh.
struct BlockData {
  const float* uv;
  const float* distance;
  const float* weight;
  const float* rest;
  float* out;
  float keep;  // 1: out = positions; 0: out = offsets from the rest positions
};

// S(s, t) of one axis: Horner in t for each power of s, then in s.
HS_INLINE float Horner(const float* c, int axis, float s, float t) {
  float r[4];
  for (int p = 0; p < 4; ++p) {
    const float* row = c + p * 12 + axis;
    r[p] = ((row[9] * t + row[6]) * t + row[3]) * t + row[0];
  }
  return ((r[3] * s + r[2]) * s + r[1]) * s + r[0];
}

// Central mode on a run. Returns how many vertices had a degenerate direction (the caller
// replaces their result).
template <typename Index>
HS_INLINE int CentralBody(const PatchFrame& f, float cx, float cy, float cz,
                          const float* __restrict uv, const float* __restrict dist,
                          const float* __restrict weight, const float* __restrict rest,
                          float* __restrict out, float keep, Index index, int count) {
  float c[kPatchFloats];
  std::memcpy(c, f.coef, sizeof(c));
  int degenerate = 0;
  for (int k = 0; k < count; ++k) {
    const int i = index(k);
    const float s = (uv[2 * i] - f.u0) * f.inv_du;
    const float t = (uv[2 * i + 1] - f.v0) * f.inv_dv;
    const float sx = Horner(c, 0, s, t), sy = Horner(c, 1, s, t), sz = Horner(c, 2, s, t);
    const float dx = cx - sx, dy = cy - sy, dz = cz - sz;
    const float len2 = dx * dx + dy * dy + dz * dz;
    // Branch-free, so that every target vectorises it: a degenerate direction gets scale 0.
    const bool ok = len2 > kMinDirectionLength2;
    const float d = dist[i];
    const float scale = (ok ? d : 0.0f) / std::sqrt(ok ? len2 : 1.0f);
    degenerate += ok ? 0 : 1;
    const float w = weight[i];
    const float rx = rest[3 * i], ry = rest[3 * i + 1], rz = rest[3 * i + 2];
    out[3 * i] = keep * rx + w * (sx + scale * dx - rx);
    out[3 * i + 1] = keep * ry + w * (sy + scale * dy - ry);
    out[3 * i + 2] = keep * rz + w * (sz + scale * dz - rz);
  }
  return degenerate;
}

// Parallel mode on a run: V' = V + w Delta S (the table holds the patches of S' - S).
template <typename Index>
HS_INLINE void ParallelBody(const PatchFrame& f, const float* __restrict uv,
                            const float* __restrict weight, const float* __restrict rest,
                            float* __restrict out, float keep, Index index, int count) {
  float c[kPatchFloats];
  std::memcpy(c, f.coef, sizeof(c));
  for (int k = 0; k < count; ++k) {
    const int i = index(k);
    const float s = (uv[2 * i] - f.u0) * f.inv_du;
    const float t = (uv[2 * i + 1] - f.v0) * f.inv_dv;
    const float w = weight[i];
    out[3 * i] = keep * rest[3 * i] + w * Horner(c, 0, s, t);
    out[3 * i + 1] = keep * rest[3 * i + 1] + w * Horner(c, 1, s, t);
    out[3 * i + 2] = keep * rest[3 * i + 2] + w * Horner(c, 2, s, t);
  }
}

HS_KERNEL_CLONES
int CentralRun(const PatchFrame& f, const glm::vec3& center, const BlockData& d, int begin,
               int count) {
  return CentralBody(f, center.x, center.y, center.z, d.uv, d.distance, d.weight, d.rest, d.out,
                     d.keep, Consecutive{begin}, count);
}

HS_KERNEL_CLONES
void ParallelRun(const PatchFrame& f, const BlockData& d, int begin, int count) {
  ParallelBody(f, d.uv, d.weight, d.rest, d.out, d.keep, Consecutive{begin}, count);
}

// Vertices per chunk of a listed run: its data is gathered into local arrays of this size.
constexpr int kChunk = 128;

// A listed run's vertex data, gathered into structure-of-arrays form.
struct Gathered {
  alignas(64) float u[kChunk], v[kChunk], distance[kChunk], weight[kChunk];
  alignas(64) float rx[kChunk], ry[kChunk], rz[kChunk];
  alignas(64) float ox[kChunk], oy[kChunk], oz[kChunk];
};

// Equation (7) with the border weight on gathered data: o = r + w (S + d [c - S]/|c - S| - r).
HS_KERNEL_CLONES
int CentralChunk(const PatchFrame& f, const glm::vec3& center, float keep, Gathered* __restrict g,
                 int count) {
  float c[kPatchFloats];
  std::memcpy(c, f.coef, sizeof(c));
  const float cx = center.x, cy = center.y, cz = center.z;
  int degenerate = 0;
  for (int k = 0; k < count; ++k) {
    const float s = (g->u[k] - f.u0) * f.inv_du;
    const float t = (g->v[k] - f.v0) * f.inv_dv;
    const float sx = Horner(c, 0, s, t), sy = Horner(c, 1, s, t), sz = Horner(c, 2, s, t);
    const float dx = cx - sx, dy = cy - sy, dz = cz - sz;
    const float len2 = dx * dx + dy * dy + dz * dz;
    const bool ok = len2 > kMinDirectionLength2;
    const float d = g->distance[k];
    const float scale = (ok ? d : 0.0f) / std::sqrt(ok ? len2 : 1.0f);
    degenerate += ok ? 0 : 1;
    const float w = g->weight[k];
    g->ox[k] = keep * g->rx[k] + w * (sx + scale * dx - g->rx[k]);
    g->oy[k] = keep * g->ry[k] + w * (sy + scale * dy - g->ry[k]);
    g->oz[k] = keep * g->rz[k] + w * (sz + scale * dz - g->rz[k]);
  }
  return degenerate;
}

// The parallel mode's w Delta S on gathered data.
HS_KERNEL_CLONES
void ParallelChunk(const PatchFrame& f, float keep, Gathered* __restrict g, int count) {
  float c[kPatchFloats];
  std::memcpy(c, f.coef, sizeof(c));
  for (int k = 0; k < count; ++k) {
    const float s = (g->u[k] - f.u0) * f.inv_du;
    const float t = (g->v[k] - f.v0) * f.inv_dv;
    const float w = g->weight[k];
    g->ox[k] = keep * g->rx[k] + w * Horner(c, 0, s, t);
    g->oy[k] = keep * g->ry[k] + w * Horner(c, 1, s, t);
    g->oz[k] = keep * g->rz[k] + w * Horner(c, 2, s, t);
  }
}

// Pulls a block's data into cache in address order, before the listed runs visit it in patch
// order: the hardware prefetchers follow a sequential sweep, not the random accesses after it.
void PrefetchBlock(const BlockData& d, std::size_t count) {
  constexpr std::size_t kLine = 64;
  auto sweep = [](const void* begin, std::size_t bytes, auto touch) {
    const char* p = static_cast<const char*>(begin);
    for (std::size_t k = 0; k < bytes; k += kLine) touch(p + k);
  };
  auto read = [](const char* p) { __builtin_prefetch(p, 0, 3); };
  auto write = [](const char* p) { __builtin_prefetch(p, 1, 3); };
  sweep(d.uv, 2 * sizeof(float) * count, read);
  sweep(d.distance, sizeof(float) * count, read);
  sweep(d.weight, sizeof(float) * count, read);
  sweep(d.rest, 3 * sizeof(float) * count, read);
  sweep(d.out, 3 * sizeof(float) * count, write);
}

// A run visited through the block's patch order: gather, compute, scatter, chunk by chunk.
// Returns how many vertices had a degenerate direction (central mode).
int ListedRun(const PatchFrame& f, bool central, const glm::vec3& center, const BlockData& d,
              const std::uint16_t* order, int count) {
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
      degenerate += CentralChunk(f, center, d.keep, &g, m);
    } else {
      ParallelChunk(f, d.keep, &g, m);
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
  const Parameters& pu = b.params_u;
  const Parameters& pv = b.params_v;

  ParallelFor(b.blocks.size(), [&](std::size_t blk) {
    const BlockSchedule& schedule = b.blocks[blk];
    const std::size_t base = blk * kDeformBlock;
    const BlockData d{b.uv.data() + 2 * base, b.distance.data() + base,
                      b.weight.data() + base, vertices + 3 * base,
                      out + 3 * base,         output == DeformOutput::kPositions ? 1.0f : 0.0f};
    const std::uint16_t* order = b.order.data() + base;
    if (schedule.sorted) PrefetchBlock(d, std::min(kDeformBlock, n - base));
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
        if (ListedRun(f, central, center, d, listed, count) > 0) {
          FixDegenerate(b, surface, f, center, base, d, Listed{listed}, count);
        }
      } else if (central) {
        if (CentralRun(f, center, d, run.begin, count) > 0) {
          FixDegenerate(b, surface, f, center, base, d, Consecutive{run.begin}, count);
        }
      } else {
        ParallelRun(f, d, run.begin, count);
      }
    }
  });
}

}  // namespace handsculpt
