// Bindings: projections, bind, deform.
#include <pybind11/stl.h>

#include <cstring>
#include <limits>
#include <utility>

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

// The length the four per-vertex arrays share; raises naming the one that differs (the one
// outvoted by the others, or the first that disagrees with uv).
py::ssize_t CommonLength(std::initializer_list<std::pair<const char*, py::ssize_t>> fields) {
  py::ssize_t n = fields.begin()->second;
  int best = 0;
  for (const auto& [name, len] : fields) {
    int votes = 0;
    for (const auto& other : fields) votes += other.second == len;
    if (votes > best) {
      best = votes;
      n = len;
    }
  }
  for (const auto& [name, len] : fields) {
    if (len != n) {
      throw std::invalid_argument(std::string(name) + ": has " + std::to_string(len) +
                                  " rows, the other per-vertex arrays " + std::to_string(n));
    }
  }
  return n;
}

// A 1-D mask of booleans, or of integers that are all 0 or 1 (never wrapped or truncated).
py::array_t<std::uint8_t> AsMask(py::handle obj, const char* name) {
  py::object numpy = py::module_::import("numpy");
  py::array a = numpy.attr("asarray")(obj);
  const char kind = a.dtype().kind();
  if (kind == 'i' || kind == 'u') {
    py::object bad = numpy.attr("logical_and")(a.attr("__ne__")(0), a.attr("__ne__")(1));
    if (bad.attr("any")().cast<bool>()) {
      const py::ssize_t row = numpy.attr("argmax")(bad).cast<py::ssize_t>();
      throw std::invalid_argument(std::string(name) + ": row " + std::to_string(row) + " is " +
                                  py::str(a.attr("ravel")()[py::int_(row)]).cast<std::string>() +
                                  ", expected booleans (or the integers 0 and 1)");
    }
  } else if (kind != 'b') {
    throw std::invalid_argument(std::string(name) + ": expected booleans (or the integers 0 and "
                                "1), got dtype " + py::str(a.dtype()).cast<std::string>());
  }
  return AsArray<std::uint8_t>(a, name, {-1});
}

// A 1-D array of vertex indices: integers in [0, 2^32), never wrapped.
py::array_t<std::uint32_t> AsIndices(py::handle obj, const char* name) {
  py::object numpy = py::module_::import("numpy");
  py::array a = numpy.attr("asarray")(obj);
  const char kind = a.dtype().kind();
  if (kind != 'i' && kind != 'u') {
    throw std::invalid_argument(std::string(name) + ": expected integers, got dtype " +
                                py::str(a.dtype()).cast<std::string>());
  }
  if (a.size() > 0 && (numpy.attr("min")(a).cast<double>() < 0.0 ||
                       numpy.attr("max")(a).cast<double>() > 4294967295.0)) {
    throw std::invalid_argument(std::string(name) + ": expected vertex indices in [0, 2^32)");
  }
  return AsArray<std::uint32_t>(a, name, {-1});
}

// A count: an integer >= 0 (a Python int or a numpy integer scalar).
std::size_t AsCount(py::handle obj, const char* name) {
  py::object numpy = py::module_::import("numpy");
  py::array a = numpy.attr("asarray")(obj);
  const char kind = a.dtype().kind();
  if (a.ndim() != 0 || (kind != 'i' && kind != 'u') || a.attr("item")().cast<py::int_>() < py::int_(0)) {
    throw std::invalid_argument(std::string(name) + ": expected a count (an integer >= 0), got " +
                                py::str(obj).cast<std::string>());
  }
  return a.attr("item")().cast<std::size_t>();
}

// Below this distance from the hand surface (relative to the hand's size) P_c is "near" it.
constexpr double kNearCenter = 0.05;

void WarnIfCenterIsNear(const Binding& b, const HandSurface& surface) {
  const double scale = HandScale(surface.grid());
  if (!(b.center_clearance < kNearCenter * scale)) return;
  const std::string text =
      "P_c is " + ShortNumber(b.center_clearance) + " from the hand surface (" +
      ShortNumber(100.0 * b.center_clearance / scale) +
      "% of the hand's size, below 5%): rays from it meet the hand at grazing angles, so "
      "vertices there follow it with a large gain; the bind pose stays exact (" +
      std::to_string(b.correction_index.size()) + " rest corrections)";
  py::object warning = py::module_::import("handsculpt._core").attr("ProjectionWarning");
  if (PyErr_WarnEx(warning.ptr(), text.c_str(), 2) != 0) throw py::error_already_set();
}

}  // namespace

void BindBinding(py::module_& m) {
  m.attr("ProjectionWarning") = py::reinterpret_steal<py::object>(PyErr_NewExceptionWithDoc(
      "handsculpt._core.ProjectionWarning",
      "Warned by bind when P_c lies close to the hand surface: rays from it meet the hand at "
      "grazing angles, so the vertices there follow it with a large gain.",
      PyExc_UserWarning, nullptr));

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
          "exact_count",
          [](const Binding& b) { return b.refined ? b.mapped_count() - b.fallback_count() : 0; },
          "Mapped vertices whose (u, v) is the exact first hit of their ray on the spline surface "
          "(refined bindings; 0 for the paper's method).")
      .def_property_readonly(
          "fallback_index",
          [](py::object self) {
            const Binding& b = self.cast<const Binding&>();
            return ReadOnlyView(b.fallback_index.data(), {py::ssize_t(b.fallback_index.size())},
                                self);
          },
          "(k,) uint32 vertices mapped by the fallback (see fallback_count), increasing.")
      .def_property_readonly(
          "fallback_count", &Binding::fallback_count,
          "Mapped vertices of a refined binding whose exact hit failed (the ray grazes the "
          "surface, or meets only the paper's triangles): mapped by the nearest tessellation or "
          "triangle hit, with a rest correction in the central mode.")
      .def_property_readonly(
          "refine_failures", &Binding::fallback_count,
          "The same as fallback_count (the name of HandSculpt 0.1, whose failures stayed "
          "unmapped).")
      .def_property_readonly(
          "unmapped_count", [](const Binding& b) { return b.size() - b.mapped_count(); },
          "Vertices whose ray meets neither the hand's triangles nor its surface: they stay.")
      .def_property_readonly(
          "center_clearance", [](const Binding& b) { return b.center_clearance; },
          "Distance from P_c to the bind-time hand surface (central refined bindings, within "
          "the tessellation's chord error; inf otherwise or when unknown).")
      .def_property_readonly(
          "correction_index",
          [](py::object self) {
            const Binding& b = self.cast<const Binding&>();
            return ReadOnlyView(b.correction_index.data(),
                                {py::ssize_t(b.correction_index.size())}, self);
          },
          "(k,) uint32 vertices with a rest correction, increasing (read-only view).")
      .def_property_readonly(
          "correction",
          [](py::object self) {
            const Binding& b = self.cast<const Binding&>();
            return ReadOnlyView(b.correction.data(), {py::ssize_t(b.correction_index.size()), 3},
                                self);
          },
          "(k, 3) float32 rest corrections, added to those vertices' deformed positions in the "
          "central mode so that the bind pose gives them back exactly: such a vertex moves by "
          "w (V'(hand) - V'(bind hand)) (read-only view).")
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
            d["refine_failures"] = py::module_::import("numpy").attr("array")(b.fallback_count());
            d["fallback_index"] = Copy(b.fallback_index, {py::ssize_t(b.fallback_index.size())});
            d["correction_index"] = Copy(b.correction_index, {py::ssize_t(b.correction_index.size())});
            d["correction"] = Copy(b.correction, {py::ssize_t(b.correction_index.size()), 3});
            return d;
          },
          "The binding as a dict of numpy arrays (for saving); Binding.from_arrays restores it.")
      .def_static(
          "from_arrays",
          [](py::handle uv, py::handle distance, py::handle weight, py::handle mapped,
             py::handle params_u, py::handle params_v, py::handle control_points,
             py::handle projection_mode, py::handle projection_center,
             py::handle projection_direction, bool refined, py::handle refine_failures,
             py::handle correction_index, py::handle correction, py::handle fallback_index) {
            Binding b;
            auto a_uv = AsArray<float>(uv, "uv", {-1, 2});
            auto d = AsArray<float>(distance, "distance", {-1});
            auto a_w = AsArray<float>(weight, "weight", {-1});
            auto a_m = AsMask(mapped, "mapped");
            const py::ssize_t n = CommonLength({{"uv", a_uv.shape(0)},
                                                {"distance", d.shape(0)},
                                                {"weight", a_w.shape(0)},
                                                {"mapped", a_m.shape(0)}});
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
            AsCount(refine_failures, "refine_failures");  // 0.1's count: those stayed unmapped
            if (!fallback_index.is_none()) {
              auto index = AsIndices(fallback_index, "fallback_index");
              b.fallback_index.assign(index.data(), index.data() + index.shape(0));
            }
            b.center_clearance = std::numeric_limits<double>::infinity();
            if (!correction_index.is_none() || !correction.is_none()) {
              auto index = AsIndices(correction_index, "correction_index");
              const py::ssize_t k = index.shape(0);
              auto values = AsArray<float>(correction, "correction", {k, 3});
              b.correction_index.assign(index.data(), index.data() + k);
              b.correction.assign(values.data(), values.data() + 3 * k);
            }
            b.Validate();
            return b;
          },
          py::arg("uv"), py::arg("distance"), py::arg("weight"), py::arg("mapped"),
          py::arg("params_u"), py::arg("params_v"), py::arg("control_points"),
          py::arg("projection_mode"), py::arg("projection_center"), py::arg("projection_direction"),
          py::arg("refined") = true, py::arg("refine_failures") = 0,
          py::arg("correction_index") = py::none(), py::arg("correction") = py::none(),
          py::arg("fallback_index") = py::none(),
          "Restores a binding saved with to_arrays(), checking every field (dtypes, shapes, "
          "ranges). correction_index, correction and fallback_index may be left out for "
          "bindings saved by HandSculpt 0.1, whose refine_failures (a count) stayed unmapped.")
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
        Binding b;
        {
          py::gil_scoped_release release;
          b = Bind(v.data(), n, surface, projection, options);
        }
        WarnIfCenterIsNear(b, surface);
        return b;
      },
      py::arg("vertices"), py::arg("surface"), py::arg("projection"), py::arg("refine") = true,
      py::arg("ramp") = "linear",
      "Maps (n, 3) vertices onto the hand by two-pass ray projection (paper §4). refine=True "
      "maps each vertex to the first point of the spline surface on its ray (S(u, v) exactly on "
      "it), or where no such point lies near the ray's hit on the hand, to that hit with a rest "
      "correction (fallback_count); every vertex the paper's triangles map is mapped, and the "
      "bind pose gives every vertex back. refine=False is the paper's triangle hit. ramp is the "
      "border weight: 'linear', 'smooth' or 'none'. Warns (ProjectionWarning) when P_c lies "
      "within 5% of the hand's size of its surface.");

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
