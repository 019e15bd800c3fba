// Fuzz target: Binding::Validate on hostile arrays (what Binding.from_arrays hands it from a saved
// file): field sizes that disagree, uv, distance and weight values of every kind, mapped bytes
// other than 0 and 1, broken parameters, control nets and projections. A binding Validate accepts
// is then deformed, with the hand at rest and posed, with its own projection or another.
//
// std::invalid_argument from Validate, HandSurface or Deform ends the input quietly. Otherwise:
// - the accepted binding holds its contract (sizes, ranges, finiteness);
// - Deform writes finite positions for finite rest vertices, and leaves unmapped ones in place;
//   a non-finite rest vertex (Deform does not have to refuse it) stays exactly where it is.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <stdexcept>
#include <vector>

#include "fuzz_hand.hpp"
#include "handsculpt/binding.hpp"
#include "handsculpt/parallel.hpp"

namespace handsculpt::fuzz {
namespace {

// A size near n: n itself mostly, else n plus or minus a few.
std::size_t SizeNear(FuzzInput& in, std::size_t n) {
  const std::uint8_t tag = in.Byte();
  if (tag < 240) return n;
  const long long size = static_cast<long long>(n) + (tag - 248);
  return size < 0 ? 0 : static_cast<std::size_t>(size);
}

void Run(FuzzInput& in) {
  const Grid7 grid7 = ExtendGrid(SaneGrid5(), 15.0);
  HandSurface sane(grid7, ChordParameters(grid7, Direction::kU),
                   ChordParameters(grid7, Direction::kV));
  const std::size_t n = in.Below(kMaxFuzzVertices + 1);

  Binding b;
  b.distance.resize(SizeNear(in, n));
  b.uv.resize(SizeNear(in, 2 * n));
  b.weight.resize(SizeNear(in, n));
  b.mapped.resize(SizeNear(in, n));
  for (float& x : b.uv) x = in.NearF(0.5, 0.5);
  for (float& x : b.distance) x = in.NearF(10.0, 30.0);
  for (float& x : b.weight) x = in.NearF(1.0, 0.5);
  for (std::uint8_t& m : b.mapped) {
    const std::uint8_t tag = in.Byte();
    m = tag < 224 ? std::uint8_t(tag < 32 ? 0 : 1) : in.Byte();
  }
  b.params_u = sane.params_u();
  b.params_v = sane.params_v();
  if (in.Byte() >= 224) {
    for (double& p : b.params_u) p = in.Near(p, 0.05);
  }
  if (in.Byte() >= 224) {
    for (double& p : b.params_v) p = in.Near(p, 0.05);
  }
  b.control_points = sane.control_points();
  if (in.Byte() >= 192) {
    for (glm::dvec3& c : b.control_points) {
      for (int a = 0; a < 3; ++a) c[a] = in.Near(c[a], 10.0);
    }
  }
  const glm::dvec3 palm = sane.PalmCenter(), normal = sane.PalmNormal();
  b.projection.mode = in.Bool() ? ProjectionMode::kParallel : ProjectionMode::kCentral;
  for (int a = 0; a < 3; ++a) {
    b.projection.center[a] = in.Near(palm[a] + 150.0 * normal[a], 100.0);
    b.projection.direction[a] = in.Near(-normal[a], 1.0);
  }
  b.refined = in.Bool();
  // A few rest corrections and fallback vertices, at indices that may repeat, fall out of order
  // or out of range.
  const std::size_t corrections = in.Below(4);
  for (std::size_t k = 0; k < corrections; ++k) {
    b.correction_index.push_back(std::uint32_t(in.Below(n + 2)));
    for (int a = 0; a < 3; ++a) b.correction.push_back(in.NearF(0.0, 1.0));
  }
  if (in.Byte() >= 240) b.correction.push_back(0.0f);  // one float too many
  const std::size_t fallbacks = in.Below(4);
  for (std::size_t k = 0; k < fallbacks; ++k) {
    b.fallback_index.push_back(std::uint32_t(in.Below(n + 2)));
  }
  b.center_clearance = in.Near(150.0, 100.0);

  try {
    b.Validate();
  } catch (const std::invalid_argument& e) {
    Trace("Validate rejected: %s", e.what());
    return;
  }
  // The fields' sizes may all have moved away from n together: the binding is what it holds.
  const std::size_t m = b.size();
  Trace("Validate accepted %zu vertices (%zu mapped)", m, b.mapped_count());
  TraceProjection("binding projection", b.projection);
  CheckBinding(b, m);

  std::vector<float> rest = FuzzVertices(in, sane);
  rest.resize(3 * m, 1.0f);
  try {
    HandSurface surface(grid7, b.params_u, b.params_v);
    if (in.Bool()) {
      const Grid7 pose = FuzzPose(in, grid7);
      Trace("refit to a grid of max |coordinate| %g", MaxAbs(pose));
      surface.Refit(pose);
    }
    const Projection proj = in.Bool() ? b.projection : FuzzProjection(in, surface);
    TraceProjection("deform projection", proj);
    std::vector<float> out(3 * m);
    Deform(b, rest.data(), m, surface, proj, out.data());
    for (std::size_t k = 0; k < m; ++k) {
      const bool finite_rest = std::isfinite(rest[3 * k]) && std::isfinite(rest[3 * k + 1]) &&
                               std::isfinite(rest[3 * k + 2]);
      for (int a = 0; a < 3; ++a) {
        const float o = out[3 * k + a], v = rest[3 * k + a];
        if (!finite_rest) {
          // Deform need not check rest vertices, but such a vertex must stay where it is.
          if (!(o == v || (std::isnan(o) && std::isnan(v)))) {
            Trace("vertex %zu: rest %g became %g (mapped %d)", k, v, o, int(b.mapped[k]));
          }
          HS_FUZZ_CHECK(o == v || (std::isnan(o) && std::isnan(v)));
          continue;
        }
        if (!std::isfinite(o)) {
          Trace("vertex %zu: mapped %d, uv (%g, %g), distance %g, weight %g", k, int(b.mapped[k]),
                b.uv[2 * k], b.uv[2 * k + 1], b.distance[k], b.weight[k]);
        }
        HS_FUZZ_CHECK(std::isfinite(o));
        if (!b.mapped[k]) HS_FUZZ_CHECK(o == v);
      }
    }
  } catch (const std::invalid_argument& e) {
    Trace("rejected: %s", e.what());
    return;
  }
}

}  // namespace
}  // namespace handsculpt::fuzz

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  handsculpt::SetNumThreads(1);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  handsculpt::fuzz::FuzzInput in(data, size);
  handsculpt::fuzz::Run(in);
  return 0;
}
