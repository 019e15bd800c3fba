// handsculpt._core: the Python module of the core.
#include <pybind11/stl.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>
#include <sstream>

#include "convert.hpp"
#include "handsculpt/limits.hpp"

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

// A writable, C-contiguous float32 (n, 3) array given as `out`, never copied.
float* OutBuffer(py::handle out, std::size_t n) {
  // Built only on failure: deform calls this every frame.
  auto expected = [n] {
    return "out: expected a writable C-contiguous float32 array of shape (" + std::to_string(n) +
           ", 3)";
  };
  if (!py::isinstance<py::array>(out)) throw std::invalid_argument(expected());
  py::array a = py::reinterpret_borrow<py::array>(out);
  const bool ok = a.dtype().is(py::dtype::of<float>()) && a.ndim() == 2 &&
                  a.shape(0) == py::ssize_t(n) && a.shape(1) == 3 &&
                  (a.flags() & py::array::c_style) && a.writeable();
  if (!ok)
    throw std::invalid_argument(expected() + ", got dtype " +
                                py::str(a.dtype()).cast<std::string>() + " shape " + ShapeText(a));
  return static_cast<float*>(a.mutable_data());
}

void CheckFinite(const double* data, std::size_t n, const char* name) {
  for (std::size_t k = 0; k < n; ++k) {
    if (!std::isfinite(data[k])) {
      throw std::invalid_argument(std::string(name) + ": value " + std::to_string(k) +
                                  " is not finite");
    }
  }
}

void CheckFloat32Range(py::handle array, const char* name) {
  py::object numpy = py::module_::import("numpy");
  py::object a = numpy.attr("asarray")(array);
  py::object big = numpy.attr("logical_and")(numpy.attr("isfinite")(a),
                                             numpy.attr("abs")(a).attr("__gt__")(
                                                 double(std::numeric_limits<float>::max())));
  if (!big.attr("any")().cast<bool>()) return;
  const py::ssize_t flat = big.attr("argmax")().cast<py::ssize_t>();
  const py::ssize_t row = a.attr("ndim").cast<int>() > 1
                              ? flat / (a.attr("size").cast<py::ssize_t>() /
                                        py::cast<py::array>(a).shape(0))
                              : flat;
  const double value = a.attr("ravel")()[py::int_(flat)].cast<double>();
  throw std::invalid_argument(std::string(name) + ": row " + std::to_string(row) + " holds " +
                              ShortNumber(value) + ", beyond float32's range (+-3.4e38)");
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

  m.def("kernel_isa", &KernelIsa,
        "The instruction set the deform kernels run on: on x86-64 'v4' (AVX-512), 'v3' (AVX2 + "
        "FMA) or 'baseline' (SSE2), chosen at run time and capped by the environment variable "
        "HANDSCULPT_ISA; on arm64 'neon', the one copy there is.");

  BindSurface(m);
  BindBinding(m);
  BindBlend(m);
  BindEarlierMethod(m);

  // Benchmark helpers (scripts/bench): timings taken inside C++, free of Python call overhead.
  m.def(
      "_time_refit",
      [](HandSurface& surface, py::handle grid7, int repeats) {
        const Grid7 g = AsPoints<kGridSize * kGridSize>(grid7, "grid7", kGridSize);
        py::gil_scoped_release release;
        const auto start = std::chrono::steady_clock::now();
        for (int r = 0; r < repeats; ++r) surface.Refit(g);
        const std::chrono::duration<double> took = std::chrono::steady_clock::now() - start;
        return took.count() / std::max(repeats, 1);
      },
      py::arg("surface"), py::arg("grid7"), py::arg("repeats"),
      "Seconds per HandSurface refit, timed in C++ over `repeats` calls.");
  m.def(
      "_parallel_copy",
      [](py::array_t<std::uint8_t, py::array::c_style> src,
         py::array_t<std::uint8_t, py::array::c_style> dst) {
        if (src.size() != dst.size()) throw std::invalid_argument("dst: size differs from src");
        const std::uint8_t* from = src.data();
        std::uint8_t* to = dst.mutable_data();
        const std::size_t n = std::size_t(src.size());
        // Blocks as large as the deform kernel's (8192 vertices of 41 bytes).
        constexpr std::size_t kBlock = 8192 * 41;
        py::gil_scoped_release release;
        ParallelFor((n + kBlock - 1) / kBlock, [&](std::size_t t) {
          const std::size_t begin = t * kBlock, end = std::min(n, begin + kBlock);
          std::memcpy(to + begin, from + begin, end - begin);
        });
      },
      py::arg("src"), py::arg("dst"),
      "Copies bytes on all kernel threads: the memory-bandwidth bound of the benchmark.");
  m.attr("DEFORM_BYTES_READ") = kDeformBytesRead;
  m.attr("DEFORM_BYTES_WRITTEN") = kDeformBytesWritten;
}
