// Bindings: hand grid, parameters, hand surface.
#include <pybind11/stl.h>

#include <cmath>

#include "convert.hpp"

namespace handsculpt::bindings {
namespace {

py::array_t<double> GridArray(const Grid7& g) {
  py::array_t<double> a({kGridSize, kGridSize, 3});
  double* p = a.mutable_data();
  for (std::size_t k = 0; k < g.size(); ++k) {
    p[3 * k] = g[k].x;
    p[3 * k + 1] = g[k].y;
    p[3 * k + 2] = g[k].z;
  }
  return a;
}

// Runs a (n, 2) -> (n, 3) evaluator with the GIL released.
template <typename F>
py::array_t<double> MapParameters(py::handle uv_obj, F&& f) {
  auto uv = AsArray<double>(uv_obj, "uv", {-1, 2});
  const std::size_t n = std::size_t(uv.shape(0));
  py::array_t<double> out({py::ssize_t(n), py::ssize_t(3)});
  double* dst = out.mutable_data();
  const double* src = uv.data();
  {
    py::gil_scoped_release release;
    f(src, n, dst);
  }
  return out;
}

}  // namespace

void BindSurface(py::module_& m) {
  m.def(
      "extend_grid",
      [](py::handle grid5, double border) {
        return GridArray(
            ExtendGrid(AsPoints<kHandSize * kHandSize>(grid5, "grid5", kHandSize), border));
      },
      py::arg("grid5"), py::arg("border"),
      "Extends a (5, 5, 3) hand grid to (7, 7, 3) by prolonging the last segment at each edge by "
      "`border` (a length; corners move along both edges).");
  m.def(
      "uniform_parameters",
      []() { return py::make_tuple(ToArray(UniformParameters()), ToArray(UniformParameters())); },
      "The uniform parameters (u, v), each i / 6 for i = 0..6.");
  m.def(
      "chord_parameters",
      [](py::handle grid7) {
        const Grid7 g = AsPoints<kGridSize * kGridSize>(grid7, "grid7", kGridSize);
        const Parameters u = ChordParameters(g, Direction::kU);
        const Parameters v = ChordParameters(g, Direction::kV);
        return py::make_tuple(ToArray(u), ToArray(v));
      },
      py::arg("grid7"),
      "Averaged chord-length parameters (u, v) of a (7, 7, 3) grid: u between rows, v between "
      "columns.");

  py::class_<HandSurface>(m, "HandSurface",
                          "The bicubic B-spline (9x9 control points) interpolating a 7x7 hand "
                          "grid at fixed parameters.")
      .def(py::init([](py::handle grid7, py::handle u, py::handle v) {
             const Parameters pu = u.is_none() ? UniformParameters() : AsParameters(u, "u");
             const Parameters pv = v.is_none() ? UniformParameters() : AsParameters(v, "v");
             return HandSurface(AsPoints<kGridSize * kGridSize>(grid7, "grid7", kGridSize), pu, pv);
           }),
           py::arg("grid7"), py::arg("u") = py::none(), py::arg("v") = py::none())
      .def(
          "refit",
          [](HandSurface& s, py::handle grid7) {
            s.Refit(AsPoints<kGridSize * kGridSize>(grid7, "grid7", kGridSize));
          },
          py::arg("grid7"), "Refits to a new (7, 7, 3) grid with the same parameters.")
      .def(
          "refit_hand",
          [](HandSurface& s, py::handle grid5, double border, py::handle matrix) {
            static_assert(sizeof(glm::dvec3) == 3 * sizeof(double), "points as flat doubles");
            const Grid5 g = AsPoints<kHandSize * kHandSize>(grid5, "grid5", kHandSize);
            CheckFinite(&g[0].x, 3 * g.size(), "grid5");
            auto m = AsArray<double>(matrix, "matrix", {4, 4});
            CheckFinite(m.data(), 16, "matrix");
            if (!std::isfinite(border) || border < 0) {
              throw std::invalid_argument("border: expected a finite length >= 0");
            }
            Grid7 grid7 = ExtendGrid(g, border);
            const double* r = m.data();  // row-major: p' = M[:3, :3] p + M[:3, 3]
            for (glm::dvec3& p : grid7) {
              const glm::dvec3 q = p;
              for (int i = 0; i < 3; ++i) {
                p[i] = r[4 * i] * q.x + r[4 * i + 1] * q.y + r[4 * i + 2] * q.z + r[4 * i + 3];
              }
            }
            CheckFinite(&grid7[0].x, 3 * grid7.size(), "grid7 (placed)");
            s.Refit(grid7);
          },
          py::arg("grid5"), py::arg("border"), py::arg("matrix"),
          "Refits to a (5, 5, 3) hand grid extended by `border` (extend_grid) and placed by the "
          "(4, 4) affine `matrix` (rows: p' = M[:3, :3] p + M[:3, 3]): the live path's "
          "extend, transform and refit in one call.")
      .def_property_readonly(
          "control_points",
          [](py::object self) {
            const HandSurface& s = self.cast<const HandSurface&>();
            return ReadOnlyView(&s.control_points()[0].x, {kControlSize, kControlSize, 3}, self);
          },
          "(9, 9, 3) control points, [m, n] multiplying N_m(u) N_n(v); a read-only view that "
          "follows refit.")
      .def_property_readonly("knots_u",
                             [](py::object self) {
                               return ReadOnlyView(self.cast<const HandSurface&>().knots_u().data(),
                                                   {kKnotCount}, self);
                             })
      .def_property_readonly("knots_v",
                             [](py::object self) {
                               return ReadOnlyView(self.cast<const HandSurface&>().knots_v().data(),
                                                   {kKnotCount}, self);
                             })
      .def_property_readonly("params_u", [](const HandSurface& s) { return ToArray(s.params_u()); })
      .def_property_readonly("params_v", [](const HandSurface& s) { return ToArray(s.params_v()); })
      .def_property_readonly(
          "grid", [](const HandSurface& s) { return GridArray(s.grid()); },
          "The (7, 7, 3) grid the surface interpolates.")
      .def_property_readonly(
          "palm_uv",
          [](const HandSurface& s) {
            const SurfacePoint p = s.PalmParameters();
            return py::make_tuple(p.u, p.v);
          },
          "Parameters of the palm centre: (u_3, (v_1 + v_2) / 2).")
      .def_property_readonly("palm_center",
                             [](const HandSurface& s) { return ToArray(s.PalmCenter()); })
      .def_property_readonly("palm_normal",
                             [](const HandSurface& s) { return ToArray(s.PalmNormal()); })
      .def(
          "evaluate",
          [](const HandSurface& s, py::handle uv, int du, int dv) {
            return MapParameters(uv, [&](const double* src, std::size_t n, double* dst) {
              EvaluateMany(s, src, n, du, dv, dst);
            });
          },
          py::arg("uv"), py::arg("du") = 0, py::arg("dv") = 0,
          "Points (or partial derivatives of order du, dv in 0..2) at (n, 2) parameters -> "
          "(n, 3).")
      .def(
          "normals",
          [](const HandSurface& s, py::handle uv) {
            return MapParameters(uv, [&](const double* src, std::size_t n, double* dst) {
              NormalsMany(s, src, n, dst);
            });
          },
          py::arg("uv"), "Unit normals S_u x S_v at (n, 2) parameters -> (n, 3).")
      .def("__repr__", [](const HandSurface& s) {
        const glm::dvec3 c = s.PalmCenter();
        return "<HandSurface palm_center=(" + std::to_string(c.x) + ", " + std::to_string(c.y) +
               ", " + std::to_string(c.z) + ")>";
      });
}

}  // namespace handsculpt::bindings
