// The deform step's inner loops, compiled once per instruction set and chosen at run time.
//
// kernels.cpp is built three times on x86-64 (x86-64-v4: AVX-512; x86-64-v3: AVX2 + FMA; the
// x86-64 baseline), each copy in its own namespace; Best() picks the widest one the CPU and the
// operating system support (cpuid and xgetbv), once. This works with any compiler (GCC, clang,
// MSVC) and needs neither ifuncs nor the compiler runtime's CPU model. The environment variable
// HANDSCULPT_ISA (v4, v3, baseline) caps the choice, for tests and comparisons.
//
// Everything here is plain data and functions with internal linkage: a function defined in this
// header and compiled into a wider-ISA copy must never be picked by the linker for baseline code.
#pragma once

#include <cstddef>
#include <cstdint>


namespace handsculpt {
namespace kernels {

// Below this squared length (in squared scene units) the direction P_c - S' is undefined and the
// bind-time direction is used instead. Far below any meaningful distance, far above float32
// underflow.
constexpr float kMinDirectionLength2 = 1e-30f;

// Floats of one power-basis patch: 4 x 4 coefficients x 3 axes (surface.hpp's kPatchFloats).
constexpr int kPatchFloats = 4 * 4 * 3;

struct PatchFrame {
  const float* coef;  // 48 coefficients, (p * 4 + q) * 3 + axis
  float u0, inv_du, v0, inv_dv;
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

struct Center {
  float x, y, z;
};

// Vertices per chunk of a listed run: its data is gathered into local arrays of this size.
constexpr int kChunk = 128;

// A listed run's vertex data, gathered into structure-of-arrays form.
struct Gathered {
  alignas(64) float u[kChunk], v[kChunk], distance[kChunk], weight[kChunk];
  alignas(64) float rx[kChunk], ry[kChunk], rz[kChunk];
  alignas(64) float ox[kChunk], oy[kChunk], oz[kChunk];
};

// One instruction set's kernels. The central ones return how many vertices had a degenerate
// direction (the caller replaces their result).
struct Table {
  const char* isa;
  // A run of consecutive vertices [begin, begin + count) of a block.
  int (*central_run)(const PatchFrame& f, Center c, const BlockData& d, int begin, int count);
  void (*parallel_run)(const PatchFrame& f, const BlockData& d, int begin, int count);
  // Gathered data: o = keep r + w (S + d [c - S]/|c - S| - r), or keep r + w Delta S.
  int (*central_chunk)(const PatchFrame& f, Center c, float keep, Gathered* g, int count);
  void (*parallel_chunk)(const PatchFrame& f, float keep, Gathered* g, int count);
  // How many of count floats are inf or NaN (the rest positions' check).
  std::size_t (*count_non_finite)(const float* p, std::size_t count);
};

namespace v4 {
const Table& Get();
}
namespace v3 {
const Table& Get();
}
namespace baseline {
const Table& Get();
}

// The widest table this CPU runs (capped by HANDSCULPT_ISA), chosen on first use.
const Table& Best();

namespace {

// S(s, t) of one axis of a power-basis patch: Horner in t for each power of s, then in s.
#if defined(__GNUC__)
__attribute__((always_inline))
#endif
inline float Horner(const float* c, int axis, float s, float t) {
  float r[4];
  for (int p = 0; p < 4; ++p) {
    const float* row = c + p * 12 + axis;
    r[p] = ((row[9] * t + row[6]) * t + row[3]) * t + row[0];
  }
  return ((r[3] * s + r[2]) * s + r[1]) * s + r[0];
}

}  // namespace
}  // namespace kernels
}  // namespace handsculpt
