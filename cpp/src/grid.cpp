#include "handsculpt/grid.hpp"

#include <algorithm>
#include <cmath>
#include <glm/geometric.hpp>
#include <stdexcept>
#include <string>

#include "handsculpt/limits.hpp"

namespace handsculpt {

namespace {

// The error for point k of a square grid of `count` points that ValidateFinite refused. Out of
// line and only on failure: the check runs on every fit, each frame.
[[noreturn]] void ThrowBadPoint(const glm::dvec3& p, std::size_t k, std::size_t count,
                                const char* name) {
  const std::size_t side = static_cast<std::size_t>(std::lround(std::sqrt(double(count))));
  const std::string where = std::string(name) + ": point [" + std::to_string(k / side) + ", " +
                            std::to_string(k % side) + "]";
  if (!(std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z))) {
    throw std::invalid_argument(where + " is not finite");
  }
  const double largest = std::max({std::abs(p.x), std::abs(p.y), std::abs(p.z)});
  throw std::invalid_argument(where + " has a coordinate of magnitude " + ShortNumber(largest) +
                              ", beyond the 1e+30 accepted (the kernels work in float32)");
}

}  // namespace

template <std::size_t N>
void ValidateFinite(const std::array<glm::dvec3, N>& points, const char* name) {
  for (std::size_t k = 0; k < N; ++k) {
    const glm::dvec3& p = points[k];
    // NaN fails every comparison and an infinity exceeds the limit: one test covers both.
    if (!(std::abs(p.x) <= kMaxCoordinate && std::abs(p.y) <= kMaxCoordinate &&
          std::abs(p.z) <= kMaxCoordinate)) {
      ThrowBadPoint(p, k, N, name);
    }
  }
}
template void ValidateFinite(const Grid5&, const char*);
template void ValidateFinite(const Grid7&, const char*);

namespace {

// Unit vector from b to a, which must differ.
glm::dvec3 Outward(const Grid5& g, int ia, int ja, int ib, int jb) {
  const glm::dvec3 d = g[ia * kHandSize + ja] - g[ib * kHandSize + jb];
  const double len = glm::length(d);
  if (!(len > 0.0)) {
    throw std::invalid_argument("grid5: points [" + std::to_string(ia) + ", " + std::to_string(ja) +
                                "] and [" + std::to_string(ib) + ", " + std::to_string(jb) +
                                "] coincide, so the border direction is undefined");
  }
  return d / len;
}

}  // namespace

Grid7 ExtendGrid(const Grid5& g, double border) {
  if (!std::isfinite(border) || border < 0.0) {
    throw std::invalid_argument("border: expected a finite length >= 0, got " +
                                std::to_string(border));
  }
  ValidateFinite(g, "grid5");
  constexpr int n = kHandSize - 1;  // last index of the 5x5 grid
  Grid7 out{};
  auto at = [&](int i, int j) -> glm::dvec3& { return out[i * kGridSize + j]; };
  for (int i = 0; i < kHandSize; ++i)
    for (int j = 0; j < kHandSize; ++j) at(i + 1, j + 1) = g[i * kHandSize + j];

  for (int j = 0; j < kHandSize; ++j) {  // first and last rows
    at(0, j + 1) = g[j] + border * Outward(g, 0, j, 1, j);
    at(kGridSize - 1, j + 1) = g[n * kHandSize + j] + border * Outward(g, n, j, n - 1, j);
  }
  for (int i = 0; i < kHandSize; ++i) {  // first and last columns
    at(i + 1, 0) = g[i * kHandSize] + border * Outward(g, i, 0, i, 1);
    at(i + 1, kGridSize - 1) = g[i * kHandSize + n] + border * Outward(g, i, n, i, n - 1);
  }
  // Corners: the corner hand point moved along both outward edge directions.
  const int corner[2] = {0, n};
  const int inner[2] = {1, n - 1};
  const int out_index[2] = {0, kGridSize - 1};
  for (int a = 0; a < 2; ++a) {
    for (int b = 0; b < 2; ++b) {
      const int i = corner[a], j = corner[b];
      at(out_index[a], out_index[b]) =
          g[i * kHandSize + j] +
          border * (Outward(g, i, j, inner[a], j) + Outward(g, i, j, i, inner[b]));
    }
  }
  return out;
}

Parameters UniformParameters() {
  Parameters p{};
  for (int i = 0; i < kGridSize; ++i) p[i] = double(i) / double(kGridSize - 1);
  p[kGridSize - 1] = 1.0;
  return p;
}

Parameters ChordParameters(const Grid7& grid, Direction direction) {
  const bool along_v = direction == Direction::kV;
  ValidateFinite(grid, "grid7");
  const char* what = along_v ? "columns" : "rows";
  Parameters p{};
  int lines = 0;
  for (int line = 0; line < kGridSize; ++line) {
    auto point = [&](int k) {
      return along_v ? grid[line * kGridSize + k] : grid[k * kGridSize + line];
    };
    double chord[kGridSize] = {0.0};
    double total = 0.0;
    for (int k = 1; k < kGridSize; ++k) {
      total += glm::length(point(k) - point(k - 1));
      chord[k] = total;
    }
    if (!(total > 0.0)) continue;  // a collapsed line carries no length information
    for (int k = 1; k < kGridSize; ++k) p[k] += chord[k] / total;
    ++lines;
  }
  if (lines == 0) {
    throw std::invalid_argument(std::string("grid7: every line of ") + what +
                                " has zero length; chord-length parameters are undefined");
  }
  for (int k = 1; k < kGridSize - 1; ++k) p[k] /= lines;
  p[0] = 0.0;
  p[kGridSize - 1] = 1.0;
  for (int k = 1; k < kGridSize; ++k) {
    if (!(p[k] > p[k - 1])) {
      throw std::invalid_argument(std::string("grid7: consecutive ") + what + " " +
                                  std::to_string(k - 1) + " and " + std::to_string(k) +
                                  " coincide, so chord-length parameters do not strictly "
                                  "increase (use uniform parameters or a border > 0)");
    }
  }
  return p;
}

}  // namespace handsculpt
