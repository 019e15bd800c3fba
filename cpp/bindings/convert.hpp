// Conversions between numpy arrays and the core's types, with errors that name the argument.
#pragma once

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <array>
#include <glm/vec3.hpp>
#include <initializer_list>
#include <stdexcept>
#include <string>
#include <type_traits>

#include "handsculpt/handsculpt.hpp"

namespace handsculpt::bindings {

namespace py = pybind11;

// A shape with -1 for "any size", e.g. {-1, 3}.
std::string ShapeText(std::initializer_list<py::ssize_t> shape);
std::string ShapeText(const py::array& a);

// Raises naming `name` and the first offending row if a wider float array holds finite values
// beyond float32's range (they would become inf).
void CheckFloat32Range(py::handle array, const char* name);

// obj as a C-contiguous array of T with the given shape, converting the dtype if it can.
// Throws std::invalid_argument (Python ValueError) naming `name` otherwise.
template <typename T>
py::array_t<T, py::array::c_style> AsArray(py::handle obj, const char* name,
                                           std::initializer_list<py::ssize_t> shape) {
  py::array_t<T, py::array::c_style> a;
  // Only numeric kinds convert: forcecast alone would parse strings as numbers.
  {
    py::object numpy = py::module_::import("numpy");
    try {
      py::object arr = numpy.attr("asarray")(obj);
      const char kind = py::cast<py::array>(arr).dtype().kind();
      if (kind != 'f' && kind != 'i' && kind != 'u' && kind != 'b') {
        throw std::invalid_argument(std::string(name) + ": expected numbers of shape " +
                                    ShapeText(shape) + ", got dtype " +
                                    py::str(py::cast<py::array>(arr).dtype()).cast<std::string>());
      }
      if constexpr (std::is_same_v<T, float>) {
        if (kind == 'f' && py::cast<py::array>(arr).itemsize() > 4) CheckFloat32Range(arr, name);
      }
      a = py::array_t<T, py::array::c_style | py::array::forcecast>::ensure(arr);
    } catch (const py::error_already_set& e) {
      throw std::invalid_argument(std::string(name) + ": expected an array of shape " +
                                  ShapeText(shape) + " (" + e.what() + ")");
    }
  }
  if (!a) throw std::invalid_argument(std::string(name) + ": cannot convert to an array");
  bool ok = a.ndim() == py::ssize_t(shape.size());
  if (ok) {
    int k = 0;
    for (py::ssize_t dim : shape) {
      if (dim >= 0 && a.shape(k) != dim) ok = false;
      ++k;
    }
  }
  if (!ok) {
    throw std::invalid_argument(std::string(name) + ": expected shape " + ShapeText(shape) +
                                ", got " + ShapeText(a));
  }
  return a;
}

// A writable, C-contiguous float32 (n, 3) array given as `out`, never copied; raises naming
// `out` otherwise.
float* OutBuffer(py::handle out, std::size_t n);

// Raises unless every value is finite.
void CheckFinite(const double* data, std::size_t n, const char* name);

template <std::size_t N>
std::array<glm::dvec3, N> AsPoints(py::handle obj, const char* name, py::ssize_t side) {
  auto a = AsArray<double>(obj, name, {side, side, 3});
  std::array<glm::dvec3, N> out;
  const double* p = a.data();
  for (std::size_t k = 0; k < N; ++k) out[k] = glm::dvec3(p[3 * k], p[3 * k + 1], p[3 * k + 2]);
  return out;
}

Parameters AsParameters(py::handle obj, const char* name);
glm::dvec3 AsVec3(py::handle obj, const char* name);

// A read-only numpy view of memory owned by `owner`.
template <typename T>
py::array ReadOnlyView(const T* data, std::initializer_list<py::ssize_t> shape, py::handle owner) {
  py::array a(py::dtype::of<T>(), std::vector<py::ssize_t>(shape), data, owner);
  py::detail::array_proxy(a.ptr())->flags &= ~py::detail::npy_api::NPY_ARRAY_WRITEABLE_;
  return a;
}

// A read-only numpy bool view of n bytes (0 or 1) owned by `owner`.
inline py::array ReadOnlyBoolView(const std::uint8_t* data, std::size_t n, py::handle owner) {
  py::array a(py::dtype("bool"), {py::ssize_t(n)}, data, owner);
  py::detail::array_proxy(a.ptr())->flags &= ~py::detail::npy_api::NPY_ARRAY_WRITEABLE_;
  return a;
}

py::array_t<double> ToArray(const glm::dvec3& v);
py::array_t<double> ToArray(const Parameters& p);

// Module sections, one per topic.
void BindSurface(py::module_& m);
void BindBinding(py::module_& m);
void BindBlend(py::module_& m);
void BindEarlierMethod(py::module_& m);

}  // namespace handsculpt::bindings
