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
  // Refine the triangle hit with Newton steps so that S(u, v) lies exactly on the ray; with the
  // hand at its bind pose deformation then returns every vertex where it was. false reproduces
  // the paper (S(u, v) of the barycentric (u, v) is off the ray).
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

  Parameters params_u{}, params_v{};  // the surface parameters the uv refer to
  ControlNet control_points{};        // the bind-pose control net (parallel mode and fallbacks)
  Projection projection;              // the bind-time projection
  bool refined = true;
  std::size_t refine_failures = 0;  // vertices left unmapped because Newton did not converge

  std::size_t size() const { return distance.size(); }
  std::size_t mapped_count() const;

  // Checks a binding restored from saved arrays (sizes, finiteness, ranges), then Schedule()s it.
  // Throws std::invalid_argument naming the offending field.
  void Validate();

  // Derives patch, order, runs and blocks from uv and mapped (Bind and Validate call it).
  void Schedule();
};

// Maps n vertices (xyz, flat) onto the hand. Threaded; results do not depend on the thread count.
// Throws std::invalid_argument on non-finite vertices or a hand without a palm plane.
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
// binding.
void Deform(const Binding& binding, const float* vertices, std::size_t n,
            const HandSurface& surface, const Projection& proj, float* out,
            DeformOutput output = DeformOutput::kPositions);

// Bytes Deform reads and writes per vertex, for the memory-bandwidth comparison of the benchmark.
inline constexpr std::size_t kDeformBytesRead = 2 * 4 + 4 + 4 + 1 + 3 * 4;
inline constexpr std::size_t kDeformBytesWritten = 3 * 4;

}  // namespace handsculpt
