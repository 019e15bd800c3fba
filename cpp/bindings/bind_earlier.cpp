// Bindings: the earlier method (paper §2): Bezier hand surface, base-plane binding, deformation.
#include <cstring>

#include "convert.hpp"
#include "handsculpt/earlier.hpp"

namespace handsculpt::bindings {
namespace {

template <typename T>
py::array_t<T> CopyOf(const std::vector<T>& v, std::initializer_list<py::ssize_t> shape) {
  py::array_t<T> a{std::vector<py::ssize_t>(shape)};
  if (!v.empty()) std::memcpy(a.mutable_data(), v.data(), v.size() * sizeof(T));
  return a;
}

Grid7 AsGrid7(py::handle grid7) {
  return AsPoints<kGridSize * kGridSize>(grid7, "grid7", kGridSize);
}

template <typename F>
py::array_t<double> AtParameters(py::handle uv_obj, F&& f) {
  auto uv = AsArray<double>(uv_obj, "uv", {-1, 2});
  const std::size_t n = std::size_t(uv.shape(0));
  CheckFinite(uv.data(), 2 * n, "uv");
  py::array_t<double> out({py::ssize_t(n), py::ssize_t(3)});
  double* dst = out.mutable_data();
  const double* src = uv.data();
  for (std::size_t k = 0; k < n; ++k) {
    const glm::dvec3 p = f(src[2 * k], src[2 * k + 1]);
    dst[3 * k] = p.x;
    dst[3 * k + 1] = p.y;
    dst[3 * k + 2] = p.z;
  }
  return out;
}

}  // namespace

void BindEarlierMethod(py::module_& m) {
  py::class_<BezierHandSurface>(
      m, "BezierHandSurface",
      "The earlier method's hand surface (paper §2): the degree 6x6 Bezier surface whose 7x7 "
      "control points are the grid points (u along the rows, v along the columns).")
      .def(py::init([](py::handle grid7) { return BezierHandSurface(AsGrid7(grid7)); }),
           py::arg("grid7"))
      .def(
          "refit", [](BezierHandSurface& s, py::handle grid7) { s.Refit(AsGrid7(grid7)); },
          py::arg("grid7"), "Replaces the control net by a new (7, 7, 3) grid.")
      .def_property_readonly("control_points",
                             [](const BezierHandSurface& s) {
                               py::array_t<double> a({kGridSize, kGridSize, 3});
                               std::memcpy(a.mutable_data(), &s.control_points()[0].x,
                                           sizeof(double) * 3 * kGridSize * kGridSize);
                               return a;
                             })
      .def(
          "evaluate",
          [](const BezierHandSurface& s, py::handle uv, int du, int dv) {
            return AtParameters(uv, [&](double u, double v) { return s.Evaluate(u, v, du, dv); });
          },
          py::arg("uv"), py::arg("du") = 0, py::arg("dv") = 0,
          "Points (or partial derivatives of order du, dv in 0..2) at (n, 2) parameters -> "
          "(n, 3).")
      .def(
          "normals",
          [](const BezierHandSurface& s, py::handle uv) {
            return AtParameters(uv, [&](double u, double v) { return s.Normal(u, v); });
          },
          py::arg("uv"),
          "Unit normals H_u x H_v at (n, 2) parameters -> (n, 3) (zero where "
          "degenerate).");

  py::class_<EarlierBinding>(m, "EarlierBinding",
                             "Per-vertex mapping of a mesh onto the earlier method's base plane.")
      .def("__len__", &EarlierBinding::size)
      .def_property_readonly(
          "uv",
          [](py::object self) {
            const EarlierBinding& b = self.cast<const EarlierBinding&>();
            return ReadOnlyView(b.uv.data(), {py::ssize_t(b.size()), 2}, self);
          },
          "(n, 2) float32 parameters in [0, 1]^2 (0 where unmapped; read-only view).")
      .def_property_readonly(
          "distance",
          [](py::object self) {
            const EarlierBinding& b = self.cast<const EarlierBinding&>();
            return ReadOnlyView(b.distance.data(), {py::ssize_t(b.size())}, self);
          },
          "(n,) float32 signed distance d to the base plane along base_normal.")
      .def_property_readonly(
          "mapped",
          [](py::object self) {
            const EarlierBinding& b = self.cast<const EarlierBinding&>();
            return ReadOnlyBoolView(b.mapped.data(), b.size(), self);
          },
          "(n,) bool: the vertex projects into the parameter rectangle.")
      .def_property_readonly("mapped_count", &EarlierBinding::mapped_count)
      .def_property_readonly(
          "base_normal", [](const EarlierBinding& b) { return ToArray(b.base_normal); },
          "N0: the unit normal of the base plane (oriented like the palm normal).")
      .def_property_readonly(
          "base_origin", [](const EarlierBinding& b) { return ToArray(b.base_origin); },
          "The centroid of the bind grid, a point of the base plane.")
      .def_property_readonly(
          "rect_origin", [](const EarlierBinding& b) { return ToArray(b.rect_origin); },
          "The base-plane point of (u, v) = (0, 0).")
      .def_property_readonly("axis_u", [](const EarlierBinding& b) { return ToArray(b.axis_u); })
      .def_property_readonly("axis_v", [](const EarlierBinding& b) { return ToArray(b.axis_v); })
      .def(
          "to_arrays",
          [](const EarlierBinding& b) {
            const py::ssize_t n = py::ssize_t(b.size());
            py::dict d;
            d["uv"] = CopyOf(b.uv, {n, 2});
            d["distance"] = CopyOf(b.distance, {n});
            d["mapped"] = CopyOf(b.mapped, {n}).attr("astype")("bool");
            d["base_origin"] = ToArray(b.base_origin);
            d["base_normal"] = ToArray(b.base_normal);
            d["rect_origin"] = ToArray(b.rect_origin);
            d["axis_u"] = ToArray(b.axis_u);
            d["axis_v"] = ToArray(b.axis_v);
            return d;
          },
          "The binding as a dict of numpy arrays; EarlierBinding.from_arrays restores it.")
      .def_static(
          "from_arrays",
          [](py::handle uv, py::handle distance, py::handle mapped, py::handle base_origin,
             py::handle base_normal, py::handle rect_origin, py::handle axis_u, py::handle axis_v) {
            EarlierBinding b;
            auto d = AsArray<float>(distance, "distance", {-1});
            const py::ssize_t n = d.shape(0);
            auto a_uv = AsArray<float>(uv, "uv", {n, 2});
            auto a_m = AsArray<std::uint8_t>(mapped, "mapped", {n});
            b.distance.assign(d.data(), d.data() + n);
            b.uv.assign(a_uv.data(), a_uv.data() + 2 * n);
            b.mapped.assign(a_m.data(), a_m.data() + n);
            b.base_origin = AsVec3(base_origin, "base_origin");
            b.base_normal = AsVec3(base_normal, "base_normal");
            b.rect_origin = AsVec3(rect_origin, "rect_origin");
            b.axis_u = AsVec3(axis_u, "axis_u");
            b.axis_v = AsVec3(axis_v, "axis_v");
            b.Validate();
            return b;
          },
          py::arg("uv"), py::arg("distance"), py::arg("mapped"), py::arg("base_origin"),
          py::arg("base_normal"), py::arg("rect_origin"), py::arg("axis_u"), py::arg("axis_v"),
          "Restores a binding saved with to_arrays(), checking every field.")
      .def("__repr__", [](const EarlierBinding& b) {
        return "<EarlierBinding vertices=" + std::to_string(b.size()) +
               " mapped=" + std::to_string(b.mapped_count()) + ">";
      });

  m.def(
      "bind_earlier",
      [](py::handle vertices, py::handle grid7) {
        auto v = AsArray<float>(vertices, "vertices", {-1, 3});
        const Grid7 g = AsGrid7(grid7);
        const std::size_t n = std::size_t(v.shape(0));
        py::gil_scoped_release release;
        return BindEarlier(v.data(), n, g);
      },
      py::arg("vertices"), py::arg("grid7"),
      "The earlier method's binding (paper §2): fits the base plane to the (7, 7, 3) grid of the "
      "hand held flat and projects the (n, 3) vertices onto it along its normal.");

  m.def(
      "deform_earlier",
      [](const EarlierBinding& binding, py::handle vertices, py::handle grid7, double alpha,
         py::object out) {
        auto v = AsArray<float>(vertices, "vertices", {-1, 3});
        const Grid7 g = AsGrid7(grid7);
        const std::size_t n = std::size_t(v.shape(0));
        if (out.is_none()) out = py::array_t<float>({py::ssize_t(n), py::ssize_t(3)});
        float* dst = OutBuffer(out, n);
        {
          py::gil_scoped_release release;
          DeformEarlier(binding, v.data(), n, g, alpha, dst);
        }
        return out;
      },
      py::arg("binding"), py::arg("vertices"), py::arg("grid7"), py::arg("alpha") = 0.5,
      py::arg("out") = py::none(),
      "Q = H'(u, v) + d [(1 - alpha) N'(u, v) + alpha N0]_I for the current (7, 7, 3) grid: "
      "(n, 3) float32; unmapped vertices stay. out= reuses a float32 (n, 3) buffer.");
}

}  // namespace handsculpt::bindings
