// Fuzz target: the whole path from a hand grid to a deformed mesh, on hostile grids, borders,
// parameters, projections and vertices: ExtendGrid, ChordParameters, HandSurface, Bind, Validate
// of the binding Bind made, Deform at the bind pose, Refit to a hostile pose, Deform again.
//
// Documented rejections (std::invalid_argument) end the input quietly. Everything that is
// accepted must keep its contract, else the target aborts:
// - a binding from Bind is well-formed and passes Validate;
// - at the bind pose (refine on), every vertex comes back where it was, unmapped ones exactly;
// - Deform writes finite positions and offsets for finite rest vertices, and positions equal rest
//   plus offsets.
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <glm/geometric.hpp>
#include <stdexcept>
#include <vector>

#include "fuzz_hand.hpp"
#include "handsculpt/binding.hpp"
#include "handsculpt/parallel.hpp"

namespace handsculpt::fuzz {
namespace {

// Rest-pose error allowed, relative to the scale of the scene (the hand's extent, the vertex's and
// the centre's distance from the origin): float32 storage of uv and distance and float32 patch
// evaluation give about 1e-6; a vertex mapped to the wrong place is off by far more.
constexpr double kFuzzRestTolerance = 1e-4;
// Positions against rest + offsets: a few float32 roundings of the largest of the three or of the
// hand's coordinates (both are computed from the surface point, which may be far larger).
constexpr double kSumTolerance = 1e-5;

glm::dvec3 At(const std::vector<float>& v, std::size_t k) {
  return {v[3 * k], v[3 * k + 1], v[3 * k + 2]};
}

void CheckDeform(const Binding& b, const std::vector<float>& rest, const HandSurface& surface,
                 const Projection& proj, double hand_scale) {
  const std::size_t n = b.size();
  std::vector<float> positions(3 * n), offsets(3 * n);
  Deform(b, rest.data(), n, surface, proj, positions.data(), DeformOutput::kPositions);
  Deform(b, rest.data(), n, surface, proj, offsets.data(), DeformOutput::kOffsets);
  for (std::size_t k = 0; k < n; ++k) {
    const glm::dvec3 v = At(rest, k), p = At(positions, k), o = At(offsets, k);
    HS_FUZZ_CHECK(std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z));
    HS_FUZZ_CHECK(std::isfinite(o.x) && std::isfinite(o.y) && std::isfinite(o.z));
    const double scale =
        std::max({glm::length(p), glm::length(v), glm::length(o), hand_scale, 1.0});
    HS_FUZZ_CHECK(glm::length(p - (v + o)) <= kSumTolerance * scale);
    if (!b.mapped[k]) HS_FUZZ_CHECK(p == v);
  }
}

void Run(FuzzInput& in) {
  const Grid5 grid5 = FuzzGrid5(in);
  const double border = in.Near(15.0, 15.0);
  Grid7 grid7;
  Parameters pu, pv;
  try {
    grid7 = ExtendGrid(grid5, border);
    pu = FuzzParameters(in, grid7, Direction::kU);
    pv = FuzzParameters(in, grid7, Direction::kV);
  } catch (const std::invalid_argument& e) {
    Trace("rejected: %s", e.what());
    return;
  }
  Trace("grid7: max |coordinate| %g, border %g", MaxAbs(grid7), border);
  try {
    HandSurface surface(grid7, pu, pv);
    const Projection proj = FuzzProjection(in, surface);
    TraceProjection("bind projection", proj);
    const std::vector<float> rest = FuzzVertices(in, surface);
    const std::size_t n = rest.size() / 3;
    BindOptions options;
    options.refine = in.Byte() < 192;
    options.ramp = static_cast<Ramp>(in.Below(3));
    Trace("%zu vertices, refine %d, ramp %d", n, int(options.refine), int(options.ramp));

    Binding b = Bind(rest.data(), n, surface, proj, options);
    Trace("bound: %zu mapped, %zu by the fallback, %zu rest corrections", b.mapped_count(),
          b.fallback_count(), b.correction_index.size());
    CheckBinding(b, n);
    HS_FUZZ_CHECK(b.fallback_count() <= b.mapped_count());
    Binding restored = b;
    restored.Validate();  // what Bind makes, Validate must take (a saved binding loads again)

    CheckDeform(b, rest, surface, proj, MaxAbs(grid7));
    if (options.refine) {
      std::vector<float> out(3 * n);
      Deform(b, rest.data(), n, surface, proj, out.data());
      const double extent = Extent(grid7);
      const double center = proj.mode == ProjectionMode::kCentral ? glm::length(proj.center) : 0.0;
      for (std::size_t k = 0; k < n; ++k) {
        const double scale = extent + glm::length(At(rest, k)) + center;
        const double error = glm::length(At(out, k) - At(rest, k));
        if (error > kFuzzRestTolerance * scale) {
          Trace("vertex %zu (%g, %g, %g): mapped %d at uv (%g, %g), distance %g, moved %g at rest",
                k, rest[3 * k], rest[3 * k + 1], rest[3 * k + 2], int(b.mapped[k]), b.uv[2 * k],
                b.uv[2 * k + 1], b.distance[k], error);
        }
        HS_FUZZ_CHECK(error <= kFuzzRestTolerance * scale);
      }
    }

    // Another pose and maybe another projection, as every frame of a session.
    const Grid7 pose = FuzzPose(in, grid7);
    Trace("rest pose checked; refit to a grid of max |coordinate| %g", MaxAbs(pose));
    surface.Refit(pose);
    const Projection now = in.Bool() ? FuzzProjection(in, surface) : proj;
    TraceProjection("deform projection", now);
    CheckDeform(b, rest, surface, now, std::max(MaxAbs(grid7), MaxAbs(pose)));
  } catch (const std::invalid_argument& e) {
    Trace("rejected: %s", e.what());
    return;
  }
}

}  // namespace
}  // namespace handsculpt::fuzz

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  handsculpt::SetNumThreads(1);  // one thread: the fuzzers run many small inputs
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  handsculpt::fuzz::FuzzInput in(data, size);
  handsculpt::fuzz::Run(in);
  return 0;
}
