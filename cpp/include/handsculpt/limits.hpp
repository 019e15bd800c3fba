// Limits on what the core accepts, with their reasons.
#pragma once

#include <cstdio>
#include <string>

namespace handsculpt {

// The largest coordinate magnitude accepted for grid points, P_c and vertices given in double
// precision. The kernels work in float32, whose range ends at 3.4e38; the spline's power-basis
// coefficients and the products of the deformation need headroom above the points themselves.
inline constexpr double kMaxCoordinate = 1e30;

// The smallest gap accepted between consecutive surface parameters. A binding stores (u, v) in
// float32, whose resolution near 1 is 6e-8: a span this wide still holds ~1,600 distinct values,
// while a span of 1e-9 holds none, and vertices mapped there land in the wrong span.
inline constexpr double kMinParameterStep = 1e-4;

// x in 4 significant digits (1e+39, 0.0001), for error messages.
inline std::string ShortNumber(double x) {
  char text[32];
  std::snprintf(text, sizeof(text), "%.4g", x);
  return text;
}

}  // namespace handsculpt
