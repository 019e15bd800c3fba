// Two hands on one mesh: how much of each hand's displacement a vertex takes, and the pass that
// adds the hands' offsets up.
//
// Each hand deforms the mesh on its own (Deform with DeformOutput::kOffsets), giving per vertex
// o_h = w_h (V'_h - V), zero where the hand does not map the vertex. The mesh then moves by
//     V' = V + gamma_a o_a + gamma_b o_b,
// with blend weights gamma_h fixed at bind time from the two bindings. The rest pose is exact
// (both o_h are zero there), and a vertex that one hand alone maps gets gamma 1 for it, so it
// follows that hand exactly as a one-hand binding does.
#pragma once

#include <cstddef>

#include "handsculpt/binding.hpp"

namespace handsculpt {

enum class BlendRule {
  // gamma_h = w_h / |d_h| normalised over the hands that map the vertex (d_h the distance along
  // hand h's ray at bind time): a vertex takes more of the displacement of the palm it lies
  // nearer, so a squeeze between two palms presses both sides in (between parallel palms the
  // displacement is interpolated linearly from one palm to the other: an even squeeze), and two
  // hands moving together move it once.
  kDistance,
  // gamma_h = w_h normalised: an average of the hands where both map fully.
  kBorder,
  // gamma_h = 1 wherever hand h maps: the offsets are added (a vertex moves twice when both
  // hands move it).
  kSum,
};

// Fills gamma_a and gamma_b (n floats each) for two bindings of the same n vertices.
// Throws std::invalid_argument when their sizes differ.
void BlendWeights(const Binding& a, const Binding& b, BlendRule rule, float* gamma_a,
                  float* gamma_b);

// out = rest + sum_h weights[h] * offsets[h] (out = the sum alone when rest is null), per vertex
// and axis, for `hands` hands of n vertices: offsets[h] and out are (n, 3) floats, weights[h]
// n floats. Elementwise, so out may be one of the offsets or rest. Threaded, identical for any
// thread count. Returns the first vertex with a weight outside [0, 1] or a result that is not
// finite (out is then unspecified), or n when there is none.
std::size_t CombineOffsets(std::size_t n, std::size_t hands, const float* const* offsets,
                    const float* const* weights, const float* rest, float* out);

}  // namespace handsculpt
