// handsculpt._core: the Python module of the core.
#include <pybind11/stl.h>

#include <cmath>
#include <sstream>

#include "convert.hpp"

namespace handsculpt::bindings {

std::string ShapeText(std::initializer_list<py::ssize_t> shape) {
  std::ostringstream s;
  s << "(";
  int k = 0;
  for (py::ssize_t d : shape) {
    if (k++) s << ", ";
    if (d < 0) {
      s << "n";
    } else {
      s << d;
    }
  }
  if (shape.size() == 1) s << ",";
  s << ")";
  return s.str();
}

std::string ShapeText(const py::array& a) {
  std::ostringstream s;
  s << "(";
  for (py::ssize_t k = 0; k < a.ndim(); ++k) {
    if (k) s << ", ";
    s << a.shape(k);
  }
  if (a.ndim() == 1) s << ",";
  s << ")";
  return s.str();
}

void CheckFinite(const double* data, std::size_t n, const char* name) {
  for (std::size_t k = 0; k < n; ++k) {
    if (!std::isfinite(data[k])) {
      throw std::invalid_argument(std::string(name) + ": value " + std::to_string(k) +
                                  " is not finite");
    }
  }
}

Parameters AsParameters(py::handle obj, const char* name) {
  auto a = AsArray<double>(obj, name, {kGridSize});
  Parameters p;
  for (int k = 0; k < kGridSize; ++k) p[k] = a.data()[k];
  ValidateParameters(p, name);
  return p;
}

glm::dvec3 AsVec3(py::handle obj, const char* name) {
  auto a = AsArray<double>(obj, name, {3});
  CheckFinite(a.data(), 3, name);
  return glm::dvec3(a.data()[0], a.data()[1], a.data()[2]);
}

py::array_t<double> ToArray(const glm::dvec3& v) {
  py::array_t<double> a(3);
  a.mutable_data()[0] = v.x;
  a.mutable_data()[1] = v.y;
  a.mutable_data()[2] = v.z;
  return a;
}

py::array_t<double> ToArray(const Parameters& p) {
  py::array_t<double> a(kGridSize);
  for (int k = 0; k < kGridSize; ++k) a.mutable_data()[k] = p[k];
  return a;
}

}  // namespace handsculpt::bindings

PYBIND11_MODULE(_core, m) {
  namespace py = pybind11;
  using namespace handsculpt;
  using namespace handsculpt::bindings;
  m.doc() = "HandSculpt's C++ core: hand surface, two-pass ray projection and deformation";

  m.def("get_num_threads", &NumThreads, "Threads the kernels use (the calling thread included).");
  m.def(
      "set_num_threads", [](int n) { SetNumThreads(n); }, py::arg("n"),
      "Sets the threads the kernels use; n <= 0 restores the default (all cores, or "
      "HANDSCULPT_NUM_THREADS).");

  BindSurface(m);
  BindBinding(m);
}
