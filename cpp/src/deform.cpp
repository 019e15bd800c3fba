// The per-frame kernel: equation (7) with the border weights, on flat float32 arrays.
//
// Work is cut into fixed blocks of vertices, and each block into runs of consecutive vertices that
// map to the same patch (span pair) of the surface. A run evaluates one bicubic polynomial whose
// 48 coefficients stay in registers, so the loop vectorises without gathers. Meshes keep nearby
// vertices together, so runs are long; a shuffled mesh is still right, only slower.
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
#else
#define HS_KERNEL_CLONES
#endif

namespace handsculpt {
namespace {

// Vertices per task. Fixed, so results never depend on the thread count.
constexpr std::size_t kDeformBlock = 8192;
// Below this squared length (in squared scene units) the direction P_c - S' is undefined and the
// bind-time direction is used instead. Far below any meaningful distance, far above float32 underflow.
constexpr float kMinDirectionLength2 = 1e-30f;

struct PatchFrame {
  const float* coef;  // 48 coefficients, (p * 4 + q) * 3 + axis
  float u0, inv_du, v0, inv_dv;
};

// S(s, t) of one axis: Horner in t for each power of s, then in s.
inline float Horner(const float* c, int axis, float s, float t) {
  float r[4];
  for (int p = 0; p < 4; ++p) {
    const float* row = c + p * 12 + axis;
    r[p] = ((row[9] * t + row[6]) * t + row[3]) * t + row[0];
  }
  return ((r[3] * s + r[2]) * s + r[1]) * s + r[0];
}

// Central mode on a run. Returns how many vertices had a degenerate direction (out then holds
// S' for them, to be replaced by the caller).
HS_KERNEL_CLONES
int CentralRun(PatchFrame f, float cx, float cy, float cz, const float* __restrict uv,
               const float* __restrict dist, const float* __restrict weight,
               const float* __restrict rest, float* __restrict out, int count) {
  float c[kPatchFloats];
  std::memcpy(c, f.coef, sizeof(c));
  int degenerate = 0;
  for (int i = 0; i < count; ++i) {
    const float s = (uv[2 * i] - f.u0) * f.inv_du;
    const float t = (uv[2 * i + 1] - f.v0) * f.inv_dv;
    const float sx = Horner(c, 0, s, t), sy = Horner(c, 1, s, t), sz = Horner(c, 2, s, t);
    const float dx = cx - sx, dy = cy - sy, dz = cz - sz;
    const float len2 = dx * dx + dy * dy + dz * dz;
    const bool ok = len2 > kMinDirectionLength2;
    const float k = ok ? dist[i] / std::sqrt(ok ? len2 : 1.0f) : 0.0f;
    degenerate += ok ? 0 : 1;
    const float w = weight[i];
    const float rx = rest[3 * i], ry = rest[3 * i + 1], rz = rest[3 * i + 2];
    out[3 * i] = rx + w * (sx + k * dx - rx);
    out[3 * i + 1] = ry + w * (sy + k * dy - ry);
    out[3 * i + 2] = rz + w * (sz + k * dz - rz);
  }
  return degenerate;
}

// Parallel mode on a run: V' = V + w Delta S (the table holds the patches of S' - S).
HS_KERNEL_CLONES
void ParallelRun(PatchFrame f, const float* __restrict uv, const float* __restrict weight,
                 const float* __restrict rest, float* __restrict out, int count) {
  float c[kPatchFloats];
  std::memcpy(c, f.coef, sizeof(c));
  for (int i = 0; i < count; ++i) {
    const float s = (uv[2 * i] - f.u0) * f.inv_du;
    const float t = (uv[2 * i + 1] - f.v0) * f.inv_dv;
    const float w = weight[i];
    out[3 * i] = rest[3 * i] + w * Horner(c, 0, s, t);
    out[3 * i + 1] = rest[3 * i + 1] + w * Horner(c, 1, s, t);
    out[3 * i + 2] = rest[3 * i + 2] + w * Horner(c, 2, s, t);
  }
}

// Replaces the degenerate directions of a central run by the bind-time direction at (u, v).
void FixDegenerate(const Binding& b, const HandSurface& surface, const PatchFrame& f,
                   const glm::vec3& center, std::size_t begin, std::size_t end, const float* rest,
                   float* out) {
  for (std::size_t i = begin; i < end; ++i) {
    const float s = (b.uv[2 * i] - f.u0) * f.inv_du;
    const float t = (b.uv[2 * i + 1] - f.v0) * f.inv_dv;
    const glm::vec3 S(Horner(f.coef, 0, s, t), Horner(f.coef, 1, s, t), Horner(f.coef, 2, s, t));
    const glm::vec3 d = center - S;
    if (glm::dot(d, d) > kMinDirectionLength2) continue;
    glm::dvec3 dir(0.0);  // stays zero only if the bind-time direction is undefined too
    if (b.projection.mode == ProjectionMode::kParallel) {
      dir = -b.projection.direction;  // towards P_c at infinity
    } else {
      const glm::dvec3 s0 = surface.EvaluateNet(b.control_points, b.uv[2 * i], b.uv[2 * i + 1]);
      const glm::dvec3 to_center = b.projection.center - s0;
      const double len = glm::length(to_center);
      if (len > 0.0) dir = to_center / len;
    }
    const glm::vec3 moved = S + b.distance[i] * glm::vec3(dir);
    const float w = b.weight[i];
    for (int a = 0; a < 3; ++a) out[3 * i + a] = rest[3 * i + a] + w * (moved[a] - rest[3 * i + a]);
  }
}

}  // namespace

void Deform(const Binding& b, const float* vertices, std::size_t n, const HandSurface& surface,
            const Projection& proj, float* out) {
  if (n != b.size()) {
    throw std::invalid_argument("vertices: the binding has " + std::to_string(b.size()) +
                                " vertices, got " + std::to_string(n));
  }
  if (surface.params_u() != b.params_u || surface.params_v() != b.params_v) {
    throw std::invalid_argument(
        "surface: its parameters differ from the binding's; refit the bind-time surface to the "
        "new grid instead of making a new one");
  }
  if (n > 0 && out < vertices + 3 * n && vertices < out + 3 * n) {
    throw std::invalid_argument("out: must not overlap vertices (the rest positions)");
  }
  PatchTable table;
  if (proj.mode == ProjectionMode::kCentral) {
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

  ParallelFor((n + kDeformBlock - 1) / kDeformBlock, [&](std::size_t task) {
    const std::size_t block_end = std::min(n, (task + 1) * kDeformBlock);
    std::size_t i = task * kDeformBlock;
    while (i < block_end) {
      const std::uint8_t patch = b.patch[i];
      std::size_t j = i + 1;
      while (j < block_end && b.patch[j] == patch) ++j;
      const int count = int(j - i);
      if (patch == kNoPatch) {
        std::memcpy(out + 3 * i, vertices + 3 * i, sizeof(float) * 3 * count);
      } else {
        const int su = patch / kSpanCount, sv = patch % kSpanCount;
        const PatchFrame f{table.data() + patch * kPatchFloats, float(pu[su]),
                           float(1.0 / (pu[su + 1] - pu[su])), float(pv[sv]),
                           float(1.0 / (pv[sv + 1] - pv[sv]))};
        if (proj.mode == ProjectionMode::kCentral) {
          const int bad = CentralRun(f, center.x, center.y, center.z, &b.uv[2 * i],
                                     &b.distance[i], &b.weight[i], vertices + 3 * i, out + 3 * i,
                                     count);
          if (bad > 0) FixDegenerate(b, surface, f, center, i, j, vertices, out);
        } else {
          ParallelRun(f, &b.uv[2 * i], &b.weight[i], vertices + 3 * i, out + 3 * i, count);
        }
      }
      i = j;
    }
  });
}

}  // namespace handsculpt
