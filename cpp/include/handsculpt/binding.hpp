// Binding mesh vertices to the hand surface (paper §4) and deforming them with it (paper §5).
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "handsculpt/projection.hpp"
#include "handsculpt/surface.hpp"

namespace handsculpt {

// How the border weight falls from 1 at the inner edge of the border ring to 0 at its outer edge.
enum class Ramp {
  kLinear,  // the paper's: proportional to the parametric distance from the outer edge
  kSmooth,  // smoothstep of the linear ramp (C1 at both edges of the ring)
  kNone,    // weight 1 everywhere: the border deforms like the rest of the hand
};

struct BindOptions {
  // The exact hit (exact_hit.hpp): (u, v) where the ray first meets the spline surface, so that
  // S(u, v) lies on the ray, plus a stored rest correction wherever the float32 deformation at
  // the bind pose would not give the vertex back to within kRestTolerance; with the hand at its
  // bind pose deformation then returns every vertex where it was. false reproduces the paper
  // (S(u, v) of the barycentric (u, v) of the triangle hit is off the ray).
  bool refine = true;
  Ramp ramp = Ramp::kLinear;
};

// Marks an unmapped vertex in Binding::patch.
inline constexpr std::uint8_t kNoPatch = 0xff;

// Vertices per block of the deform schedule: a fixed size, so that results never depend on the
// thread count, and small enough for 16-bit local indices and for a block's data to stay in L2.
inline constexpr std::size_t kDeformBlock = 8192;
// A block whose vertices change patch more often than this (on average every 32 vertices) is
// visited in patch order instead of vertex order, so that its runs stay long enough to vectorise.
inline constexpr std::size_t kMaxNaturalRuns = kDeformBlock / 32;

// Consecutive vertices of a block (in its visiting order) that map to the same patch.
struct Run {
  std::uint16_t begin = 0;  // position in the block's visiting order
  std::uint16_t count = 0;  // 1..kDeformBlock
  std::uint8_t patch = kNoPatch;
};

// The deform kernel's schedule of one block: its runs, and whether it visits its vertices
// through Binding::order (patch order) or in vertex order.
struct BlockSchedule {
  std::uint32_t first_run = 0;  // index into Binding::runs
  std::uint32_t run_count = 0;
  bool sorted = false;
};

// Per-vertex mapping of a mesh onto a hand surface, plus what deformation needs of bind time.
struct Binding {
  std::vector<float> uv;             // (n, 2) surface parameters
  std::vector<float> distance;       // (n,) signed d: V = S(u, v) + d [P_c - S(u, v)]_I
  std::vector<float> weight;         // (n,) border weight in [0, 1]
  std::vector<std::uint8_t> mapped;  // (n,) 1 where the ray met the hand
  // Derived from uv and mapped by Schedule(), never saved:
  std::vector<std::uint8_t> patch;    // (n,) span_u * 6 + span_v, or kNoPatch
  std::vector<std::uint16_t> order;   // (n,) per block, local indices in patch order
  std::vector<Run> runs;              // every block's runs, block after block
  std::vector<BlockSchedule> blocks;  // one per kDeformBlock vertices

  // Rest corrections (refined central bindings): vertex correction_index[k] (strictly increasing)
  // gets correction[3k..3k+2] added to its deformed position (or offset) in the central mode, so
  // that the bind pose gives it back exactly and the vertex moves by w (V'(hand) - V'(bind
  // hand)): the vertices whose exact hit failed (mapped by the nearest tessellation hit or the
  // paper's triangle hit instead) and those whose float32 deformation at the bind pose is off by
  // more than kRestTolerance.
  std::vector<std::uint32_t> correction_index;
  std::vector<float> correction;
  // Derived by Schedule(): block b's corrections are [block_corrections[b], [b + 1]).
  std::vector<std::uint32_t> block_corrections;

  Parameters params_u{}, params_v{};  // the surface parameters the uv refer to
  ControlNet control_points{};        // the bind-pose control net (parallel mode and fallbacks)
  Projection projection;              // the bind-time projection
  bool refined = true;
  // Mapped vertices whose exact hit failed (refined bindings), strictly increasing: the ray
  // crosses the surface's tessellation where no root of S(u, v) = ray(t) lies close by (it
  // grazes the surface, or meets it only beyond the domain's edge), or it misses the tessellation
  // but meets the paper's triangles. They are mapped by that nearest hit, with a rest correction
  // in the central mode. The other mapped vertices of a refined binding are exact.
  std::vector<std::uint32_t> fallback_index;
  // Distance from P_c to the bind-time hand surface (central bindings; infinity otherwise).
  double center_clearance = 0.0;

  std::size_t size() const { return distance.size(); }
  std::size_t mapped_count() const;
  std::size_t fallback_count() const { return fallback_index.size(); }

  // Checks a binding restored from saved arrays (sizes, finiteness, float32 ranges, the
  // corrections' indices), then Schedule()s it.
  // Throws std::invalid_argument naming the offending field.
  void Validate();

  // Derives patch, order, runs and blocks from uv and mapped, then ScheduleCorrections() (Bind
  // and Validate call it).
  void Schedule();
  // Derives block_corrections from correction_index and blocks.
  void ScheduleCorrections();
};

// The bind-pose error a vertex may keep without a rest correction, relative to the mesh's size
// (the diagonal of its bounding box) or to the float32 resolution of its coordinates if larger.
inline constexpr double kRestTolerance = 1e-6;

// Maps n vertices (xyz, flat) onto the hand. Threaded; results do not depend on the thread count.
// Throws std::invalid_argument on non-finite vertices (or beyond float32's range) or a hand
// without a palm plane.
Binding Bind(const float* vertices, std::size_t n, const HandSurface& surface,
             const Projection& proj, const BindOptions& options = {});

// What Deform writes: the deformed positions, or their offsets from the rest positions (what a
// mesh modifier adds to the undeformed mesh).
enum class DeformOutput { kPositions, kOffsets };

// The instruction set Deform's kernels run on, chosen once at run time: "v4" (AVX-512), "v3"
// (AVX2 + FMA) or "baseline"; the environment variable HANDSCULPT_ISA caps it.
const char* KernelIsa();

// Equation (7) with the border weights: writes n deformed vertices (or offsets) to out (n * 3
// floats, which must not overlap vertices). vertices are the rest positions the binding was made
// from; proj may differ from the bind-time projection. Threaded, allocation-free, identical for any
// thread count. Throws std::invalid_argument if n or the surface's parameters do not match the
// binding, or when a rest vertex is not finite (out is then unspecified).
void Deform(const Binding& binding, const float* vertices, std::size_t n,
            const HandSurface& surface, const Projection& proj, float* out,
            DeformOutput output = DeformOutput::kPositions);

// Bytes Deform reads and writes per vertex, for the memory-bandwidth comparison of the benchmark.
inline constexpr std::size_t kDeformBytesRead = 2 * 4 + 4 + 4 + 1 + 3 * 4;
inline constexpr std::size_t kDeformBytesWritten = 3 * 4;

}  // namespace handsculpt
