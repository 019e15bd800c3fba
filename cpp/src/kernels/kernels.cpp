// The deform kernels of one instruction set (see kernels.hpp). The build compiles this file once
// per set, defining HS_KERNEL_NS (the namespace: v4, v3 or baseline) and the matching -march.
// Keep it free of headers with out-of-line inline functions (GLM, the standard containers):
// their copies compiled here could be linked into baseline code.
#include <cmath>
#include <cstring>

#include "kernels.hpp"

#ifndef HS_KERNEL_NS
#error "compile with -DHS_KERNEL_NS=<v4|v3|baseline>"
#endif

#if defined(__GNUC__)
#define HS_INLINE inline __attribute__((always_inline))
#elif defined(_MSC_VER)
#define HS_INLINE __forceinline
#else
#define HS_INLINE inline
#endif

namespace handsculpt {
namespace kernels {
namespace HS_KERNEL_NS {
namespace {

// Block-local vertex indices of a run: consecutive.
struct Consecutive {
  int begin;
  HS_INLINE int operator()(int k) const { return begin + k; }
};

// Central mode: equation (7) with the border weight. Branch-free, so that every target
// vectorises it: a degenerate direction gets scale 0 and is counted.
HS_INLINE int CentralBody(const PatchFrame& f, Center c0, const float* __restrict uv,
                          const float* __restrict dist, const float* __restrict weight,
                          const float* __restrict rest, float* __restrict out, float keep,
                          Consecutive index, int count) {
  float c[kPatchFloats];
  std::memcpy(c, f.coef, sizeof(c));
  const float cx = c0.x, cy = c0.y, cz = c0.z;
  int degenerate = 0;
  for (int k = 0; k < count; ++k) {
    const int i = index(k);
    const float s = (uv[2 * i] - f.u0) * f.inv_du;
    const float t = (uv[2 * i + 1] - f.v0) * f.inv_dv;
    const float sx = Horner(c, 0, s, t), sy = Horner(c, 1, s, t), sz = Horner(c, 2, s, t);
    const float dx = cx - sx, dy = cy - sy, dz = cz - sz;
    const float len2 = dx * dx + dy * dy + dz * dz;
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

// Parallel mode: V' = V + w Delta S (the table holds the patches of S' - S).
HS_INLINE void ParallelBody(const PatchFrame& f, const float* __restrict uv,
                            const float* __restrict weight, const float* __restrict rest,
                            float* __restrict out, float keep, Consecutive index, int count) {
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

int CentralRun(const PatchFrame& f, Center c, const BlockData& d, int begin, int count) {
  return CentralBody(f, c, d.uv, d.distance, d.weight, d.rest, d.out, d.keep, Consecutive{begin},
                     count);
}

void ParallelRun(const PatchFrame& f, const BlockData& d, int begin, int count) {
  ParallelBody(f, d.uv, d.weight, d.rest, d.out, d.keep, Consecutive{begin}, count);
}

int CentralChunk(const PatchFrame& f, Center c0, float keep, Gathered* __restrict g, int count) {
  float c[kPatchFloats];
  std::memcpy(c, f.coef, sizeof(c));
  const float cx = c0.x, cy = c0.y, cz = c0.z;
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

// How many of the count floats are not finite (exponent bits all set: inf or NaN). Integer
// arithmetic, so that the sum vectorises without reordering floating-point adds.
std::size_t CountNonFinite(const float* __restrict p, std::size_t count) {
  std::uint32_t bad = 0;
  for (std::size_t k = 0; k < count; ++k) {
    std::uint32_t bits;
    std::memcpy(&bits, p + k, sizeof(bits));
    bad += (bits & 0x7f800000u) == 0x7f800000u;
  }
  return bad;
}

#define HS_STRINGIFY2(x) #x
#define HS_STRINGIFY(x) HS_STRINGIFY2(x)

// What kernel_isa() says. On arm64 the one copy is built for the architecture's baseline, whose
// Advanced SIMD (NEON) every ARMv8-A core has: the compiler vectorises these loops with it.
#if defined(__aarch64__) || defined(_M_ARM64)
#define HS_KERNEL_NAME "neon"
#else
#define HS_KERNEL_NAME HS_STRINGIFY(HS_KERNEL_NS)
#endif

const Table kTable{HS_KERNEL_NAME, CentralRun, ParallelRun, CentralChunk,
                   ParallelChunk, CountNonFinite};

}  // namespace

const Table& Get() { return kTable; }

}  // namespace HS_KERNEL_NS
}  // namespace kernels
}  // namespace handsculpt
