// Bindings: projections, bind, deform.
#include <pybind11/stl.h>

#include <cstring>

#include "convert.hpp"

namespace handsculpt::bindings {
namespace {

// Python-visible kinds of projection; the core takes any Projection.
struct CentralProjection : Projection {};
struct ParallelProjection : Projection {};

py::object ProjectionObject(const Projection& p) {
  if (p.mode == ProjectionMode::kCentral) {
    CentralProjection c;
    static_cast<Projection&>(c) = p;
    return py::cast(c);
  }
  ParallelProjection c;
  static_cast<Projection&>(c) = p;
  return py::cast(c);
}

Ramp AsRamp(const std::string& ramp) {
  if (ramp == "linear") return Ramp::kLinear;
  if (ramp == "smooth") return Ramp::kSmooth;
  if (ramp == "none") return Ramp::kNone;
  throw std::invalid_argument("ramp: expected 'linear', 'smooth' or 'none', got '" + ramp + "'");
}

template <typename T>
py::array_t<T> Copy(const std::vector<T>& v, std::initializer_list<py::ssize_t> shape) {
  py::array_t<T> a{std::vector<py::ssize_t>(shape)};
  if (!v.empty()) std::memcpy(a.mutable_data(), v.data(), v.size() * sizeof(T));
  return a;
}

py::array_t<double> NetArray(const ControlNet& net) {
  py::array_t<double> a({kControlSize, kControlSize, 3});
  std::memcpy(a.mutable_data(), &net[0].x, sizeof(double) * 3 * net.size());
  return a;
}

// A writable, C-contiguous float32 (n, 3) array given as `out`, never copied.
float* OutBuffer(py::handle out, std::size_t n) {
  const std::string expected =
      "out: expected a writable C-contiguous float32 array of shape (" + std::to_string(n) + ", 3)";
  if (!py::isinstance<py::array>(out)) throw std::invalid_argument(expected);
  py::array a = py::reinterpret_borrow<py::array>(out);
  const bool ok = a.dtype().is(py::dtype::of<float>()) && a.ndim() == 2 &&
                  a.shape(0) == py::ssize_t(n) && a.shape(1) == 3 &&
                  (a.flags() & py::array::c_style) && a.writeable();
  if (!ok)
    throw std::invalid_argument(expected + ", got dtype " + py::str(a.dtype()).cast<std::string>() +
                                " shape " + ShapeText(a));
  return static_cast<float*>(a.mutable_data());
}

}  // namespace

void BindBinding(py::module_& m) {
  py::class_<Projection>(m, "Projection", "A projection mode (paper §5.2).")
      .def_property_readonly("mode",
                             [](const Projection& p) {
                               return p.mode == ProjectionMode::kCentral ? "central" : "parallel";
                             })
      .def_property_readonly("center", [](const Projection& p) { return ToArray(p.center); })
      .def_property_readonly("direction", [](const Projection& p) { return ToArray(p.direction); });

  py::class_<CentralProjection, Projection>(
      m, "CentralProjection",
      "Rays from the centre of projection P_c: in front of the hand (palm side, beyond the "
      "object) a reduced region, behind it an enlarged one.")
      .def(py::init([](py::handle center) {
             CentralProjection p;
             static_cast<Projection&>(p) = Projection::Central(AsVec3(center, "center"));
             return p;
           }),
           py::arg("center"))
      .def_static(
          "from_palm",
          [](const HandSurface& s, double distance, double palm_sign) {
            if (!std::isfinite(distance)) {
              throw std::invalid_argument("distance: expected a finite number");
            }
            if (palm_sign != 1.0 && palm_sign != -1.0) {
              throw std::invalid_argument("palm_sign: expected 1 or -1");
            }
            CentralProjection p;
            static_cast<Projection&>(p) =
                Projection::Central(s.PalmCenter() + distance * palm_sign * s.PalmNormal());
            return p;
          },
          py::arg("surface"), py::arg("distance"), py::arg("palm_sign") = 1.0,
          "P_c on the palm normal at `distance` (d_c) from the palm centre: positive in front "
          "of the palm, negative behind the hand. palm_sign (HandModel.palm_sign) turns the "
          "surface normal S_u x S_v towards the palm: -1 for a right hand's grid.")
      .def("__repr__", [](const Projection& p) {
        return "<CentralProjection center=(" + std::to_string(p.center.x) + ", " +
               std::to_string(p.center.y) + ", " + std::to_string(p.center.z) + ")>";
      });

  py::class_<ParallelProjection, Projection>(
      m, "ParallelProjection",
      "Parallel rays along `direction` (P_c at infinity): the hand's change applies directly.")
      .def(py::init([](py::handle direction) {
             ParallelProjection p;
             static_cast<Projection&>(p) = Projection::Parallel(AsVec3(direction, "direction"));
             return p;
           }),
           py::arg("direction"))
      .def_static(
          "from_palm",
          [](const HandSurface& s, double palm_sign) {
            const glm::dvec3 n = s.PalmNormal();
            if (n == glm::dvec3(0.0)) {
              throw std::invalid_argument("surface: no normal at the palm centre");
            }
            if (palm_sign != 1.0 && palm_sign != -1.0) {
              throw std::invalid_argument("palm_sign: expected 1 or -1");
            }
            ParallelProjection p;
            static_cast<Projection&>(p) = Projection::Parallel(-palm_sign * n);
            return p;
          },
          py::arg("surface"), py::arg("palm_sign") = 1.0,
          "Rays travelling onto the palm, against its normal (palm_sign as in "
          "CentralProjection.from_palm).")
      .def("__repr__", [](const Projection& p) {
        return "<ParallelProjection direction=(" + std::to_string(p.direction.x) + ", " +
               std::to_string(p.direction.y) + ", " + std::to_string(p.direction.z) + ")>";
      });

  py::class_<Binding>(m, "Binding", "Per-vertex mapping of a mesh onto the hand surface.")
      .def("__len__", &Binding::size)
      .def_property_readonly(
          "uv",
          [](py::object self) {
            const Binding& b = self.cast<const Binding&>();
            return ReadOnlyView(b.uv.data(), {py::ssize_t(b.size()), 2}, self);
          },
          "(n, 2) float32 surface parameters (read-only view).")
      .def_property_readonly(
          "distance",
          [](py::object self) {
            const Binding& b = self.cast<const Binding&>();
            return ReadOnlyView(b.distance.data(), {py::ssize_t(b.size())}, self);
          },
          "(n,) float32 signed distance d: V = S(u, v) + d [P_c - S(u, v)]_I.")
      .def_property_readonly(
          "weight",
          [](py::object self) {
            const Binding& b = self.cast<const Binding&>();
            return ReadOnlyView(b.weight.data(), {py::ssize_t(b.size())}, self);
          },
          "(n,) float32 border weight in [0, 1].")
      .def_property_readonly(
          "mapped",
          [](py::object self) {
            const Binding& b = self.cast<const Binding&>();
            return ReadOnlyBoolView(b.mapped.data(), b.size(), self);
          },
          "(n,) bool: the vertex's ray met the hand.")
      .def_property_readonly("mapped_count", &Binding::mapped_count)
      .def_property_readonly("refined", [](const Binding& b) { return b.refined; })
      .def_property_readonly(
          "refine_failures", [](const Binding& b) { return b.refine_failures; },
          "Vertices left unmapped because Newton refinement did not converge.")
      .def_property_readonly("params_u", [](const Binding& b) { return ToArray(b.params_u); })
      .def_property_readonly("params_v", [](const Binding& b) { return ToArray(b.params_v); })
      .def_property_readonly(
          "control_points", [](const Binding& b) { return NetArray(b.control_points); },
          "(9, 9, 3) bind-pose control points.")
      .def_property_readonly("projection",
                             [](const Binding& b) { return ProjectionObject(b.projection); })
      .def(
          "to_arrays",
          [](const Binding& b) {
            const py::ssize_t n = py::ssize_t(b.size());
            py::dict d;
            d["uv"] = Copy(b.uv, {n, 2});
            d["distance"] = Copy(b.distance, {n});
            d["weight"] = Copy(b.weight, {n});
            d["mapped"] = Copy(b.mapped, {n}).attr("astype")("bool");
            d["params_u"] = ToArray(b.params_u);
            d["params_v"] = ToArray(b.params_v);
            d["control_points"] = NetArray(b.control_points);
            d["projection_mode"] = py::module_::import("numpy").attr("array")(
                b.projection.mode == ProjectionMode::kCentral ? "central" : "parallel");
            d["projection_center"] = ToArray(b.projection.center);
            d["projection_direction"] = ToArray(b.projection.direction);
            d["refined"] = py::module_::import("numpy").attr("array")(b.refined);
            d["refine_failures"] = py::module_::import("numpy").attr("array")(b.refine_failures);
            return d;
          },
          "The binding as a dict of numpy arrays (for saving); Binding.from_arrays restores it.")
      .def_static(
          "from_arrays",
          [](py::handle uv, py::handle distance, py::handle weight, py::handle mapped,
             py::handle params_u, py::handle params_v, py::handle control_points,
             py::handle projection_mode, py::handle projection_center,
             py::handle projection_direction, bool refined, std::size_t refine_failures) {
            Binding b;
            auto d = AsArray<float>(distance, "distance", {-1});
            const py::ssize_t n = d.shape(0);
            auto a_uv = AsArray<float>(uv, "uv", {n, 2});
            auto a_w = AsArray<float>(weight, "weight", {n});
            auto a_m = AsArray<std::uint8_t>(mapped, "mapped", {n});
            b.distance.assign(d.data(), d.data() + n);
            b.uv.assign(a_uv.data(), a_uv.data() + 2 * n);
            b.weight.assign(a_w.data(), a_w.data() + n);
            b.mapped.assign(a_m.data(), a_m.data() + n);
            b.params_u = AsParameters(params_u, "params_u");
            b.params_v = AsParameters(params_v, "params_v");
            b.control_points = AsPoints<kControlSize * kControlSize>(
                control_points, "control_points", kControlSize);
            const std::string mode = py::str(projection_mode).cast<std::string>();
            if (mode == "central") {
              b.projection = Projection::Central(AsVec3(projection_center, "projection_center"));
            } else if (mode == "parallel") {
              b.projection =
                  Projection::Parallel(AsVec3(projection_direction, "projection_direction"));
            } else {
              throw std::invalid_argument(
                  "projection_mode: expected 'central' or 'parallel', got '" + mode + "'");
            }
            b.refined = refined;
            b.refine_failures = refine_failures;
            b.Validate();
            return b;
          },
          py::arg("uv"), py::arg("distance"), py::arg("weight"), py::arg("mapped"),
          py::arg("params_u"), py::arg("params_v"), py::arg("control_points"),
          py::arg("projection_mode"), py::arg("projection_center"), py::arg("projection_direction"),
          py::arg("refined") = true, py::arg("refine_failures") = 0,
          "Restores a binding saved with to_arrays(), checking every field.")
      .def("__repr__", [](const Binding& b) {
        return "<Binding vertices=" + std::to_string(b.size()) +
               " mapped=" + std::to_string(b.mapped_count()) + ">";
      });

  m.def(
      "bind",
      [](py::handle vertices, const HandSurface& surface, const Projection& projection, bool refine,
         const std::string& ramp) {
        auto v = AsArray<float>(vertices, "vertices", {-1, 3});
        BindOptions options;
        options.refine = refine;
        options.ramp = AsRamp(ramp);
        const std::size_t n = std::size_t(v.shape(0));
        py::gil_scoped_release release;
        return Bind(v.data(), n, surface, projection, options);
      },
      py::arg("vertices"), py::arg("surface"), py::arg("projection"), py::arg("refine") = true,
      py::arg("ramp") = "linear",
      "Maps (n, 3) vertices onto the hand by two-pass ray projection (paper §4). refine=True "
      "puts S(u, v) exactly on each ray; ramp is the border weight: 'linear', 'smooth' or "
      "'none'.");

  m.def(
      "deform",
      [](const Binding& binding, py::handle vertices, const HandSurface& surface,
         const Projection& projection, py::object out, bool offsets) {
        auto v = AsArray<float>(vertices, "vertices", {-1, 3});
        const std::size_t n = std::size_t(v.shape(0));
        if (out.is_none()) out = py::array_t<float>({py::ssize_t(n), py::ssize_t(3)});
        float* dst = OutBuffer(out, n);
        {
          py::gil_scoped_release release;
          Deform(binding, v.data(), n, surface, projection, dst,
                 offsets ? DeformOutput::kOffsets : DeformOutput::kPositions);
        }
        return out;
      },
      py::arg("binding"), py::arg("vertices"), py::arg("surface"), py::arg("projection"),
      py::arg("out") = py::none(), py::arg("offsets") = false,
      "Deformed (n, 3) float32 positions of the rest vertices for the current surface "
      "(equation 7 with the border weights). out= reuses a float32 (n, 3) buffer; offsets=True "
      "writes the displacements from the rest positions instead (zero for unmapped vertices).");
}

}  // namespace handsculpt::bindings
