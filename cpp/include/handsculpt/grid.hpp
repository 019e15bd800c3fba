// The hand grid (paper §3.1): 5x5 hand points, extended by a border ring to 7x7.
//
// Layout: grid[i][j] with i the row (thumb to little finger, the surface's u direction) and j the
// column (palm to fingertip, the surface's v direction), stored row-major as i * size + j.
#pragma once

#include <array>
#include <glm/vec3.hpp>

#include "handsculpt/bspline.hpp"

namespace handsculpt {

inline constexpr int kHandSize = 5;

using Grid5 = std::array<glm::dvec3, kHandSize * kHandSize>;
using Grid7 = std::array<glm::dvec3, kGridSize * kGridSize>;

// Throws std::invalid_argument naming `name` unless every coordinate is finite.
template <std::size_t N>
void ValidateFinite(const std::array<glm::dvec3, N>& points, const char* name);

// Extends the 5x5 grid to 7x7 by prolonging the last segment at each edge by `border` (a length in
// the grid's units). Corner points are offset along both edge directions. border = 0 repeats the
// edge points. Throws std::invalid_argument on a negative or non-finite border, non-finite points,
// or an edge segment of zero length (its direction is undefined).
Grid7 ExtendGrid(const Grid5& grid, double border);

// u_i = i / 6 in both directions.
Parameters UniformParameters();

// The two parameter directions of the surface.
enum class Direction { kU, kV };

// Averaged chord-length parameters (chord lengths normalised per line, then averaged over the
// lines, as in Piegl & Tiller §9.2.5): kU measures between consecutive rows, kV between
// consecutive columns. Throws std::invalid_argument when the result does not strictly increase
// (coincident consecutive rows or columns, e.g. a zero border).
Parameters ChordParameters(const Grid7& grid, Direction direction);

}  // namespace handsculpt
