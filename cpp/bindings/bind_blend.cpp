// Bindings: two hands on one mesh (blend weights, combining the hands' offsets).
#include <cmath>
#include <string>
#include <vector>

#include "convert.hpp"
#include "handsculpt/blend.hpp"

namespace handsculpt::bindings {
namespace {

// More hands than anyone has; the bound keeps the pointer tables small and the error clear.
constexpr std::size_t kMaxHands = 8;

BlendRule AsRule(const std::string& rule) {
  if (rule == "distance") return BlendRule::kDistance;
  if (rule == "border") return BlendRule::kBorder;
  if (rule == "sum") return BlendRule::kSum;
  throw std::invalid_argument("rule: expected 'distance', 'border' or 'sum', got '" + rule + "'");
}

// The first row of an (n, 3) array with a non-finite value, or n.
std::size_t FirstNonFiniteRow(const float* data, std::size_t n) {
  for (std::size_t i = 0; i < n; ++i) {
    if (!std::isfinite(data[3 * i]) || !std::isfinite(data[3 * i + 1]) ||
        !std::isfinite(data[3 * i + 2])) {
      return i;
    }
  }
  return n;
}

}  // namespace

void BindBlend(py::module_& m) {
  m.def(
      "blend_weights",
      [](const Binding& first, const Binding& second, const std::string& rule) {
        const BlendRule r = AsRule(rule);
        const std::size_t n = first.size();
        py::array_t<float> gamma({py::ssize_t(2), py::ssize_t(n)});
        float* g = gamma.mutable_data();
        {
          py::gil_scoped_release release;
          BlendWeights(first, second, r, g, g + n);
        }
        return gamma;
      },
      py::arg("first"), py::arg("second"), py::arg("rule") = "distance",
      "Blend weights (2, n) float32 of two hands bound to the same n vertices: row 0 the first "
      "binding's, row 1 the second's. rule 'distance' (the default): w_h / d_h^2 normalised, so "
      "a vertex takes the displacement of the palm it lies nearer; 'border': w_h normalised (an "
      "average where both map); 'sum': 1 wherever a hand maps (the offsets add up). A vertex "
      "one hand alone maps gets 1 for it under every rule, one neither maps 0.");

  m.def(
      "combine_offsets",
      [](py::sequence offsets, py::handle weights, py::object rest, py::object out) {
        const std::size_t hands = py::len(offsets);
        if (hands == 0 || hands > kMaxHands) {
          throw std::invalid_argument("offsets: expected 1 to " + std::to_string(kMaxHands) +
                                      " arrays of shape (n, 3), got " + std::to_string(hands));
        }
        std::vector<py::array_t<float, py::array::c_style>> arrays;
        for (std::size_t h = 0; h < hands; ++h) {
          const std::string name = "offsets[" + std::to_string(h) + "]";
          arrays.push_back(AsArray<float>(offsets[h], name.c_str(), {-1, 3}));
          if (arrays[h].shape(0) != arrays[0].shape(0)) {
            throw std::invalid_argument(name + ": has " + std::to_string(arrays[h].shape(0)) +
                                        " rows, offsets[0] " + std::to_string(arrays[0].shape(0)));
          }
        }
        const py::ssize_t n = arrays[0].shape(0);
        auto w = AsArray<float>(weights, "weights", {py::ssize_t(hands), n});
        for (py::ssize_t k = 0; k < w.size(); ++k) {
          const float g = w.data()[k];
          if (!(g >= 0.0f && g <= 1.0f)) {  // NaN fails too
            throw std::invalid_argument(
                "weights: row " + std::to_string(k / n) + ", vertex " + std::to_string(k % n) +
                " is " + std::to_string(g) + ", expected a weight in [0, 1]");
          }
        }
        py::array_t<float, py::array::c_style> r;
        if (!rest.is_none()) r = AsArray<float>(rest, "rest", {n, 3});
        if (out.is_none()) out = py::array_t<float>({n, py::ssize_t(3)});
        float* dst = OutBuffer(out, std::size_t(n));
        std::vector<const float*> o(hands), g(hands);
        for (std::size_t h = 0; h < hands; ++h) {
          o[h] = arrays[h].data();
          g[h] = w.data() + h * std::size_t(n);
        }
        std::size_t bad;
        {
          py::gil_scoped_release release;
          CombineOffsets(std::size_t(n), hands, o.data(), g.data(), rest.is_none() ? nullptr : r.data(),
                         dst);
          bad = FirstNonFiniteRow(dst, std::size_t(n));
        }
        if (bad < std::size_t(n)) {
          throw std::invalid_argument("offsets or rest: row " + std::to_string(bad) +
                                      " is not finite (out is left unspecified)");
        }
        return out;
      },
      py::arg("offsets"), py::arg("weights"), py::kw_only(), py::arg("rest") = py::none(),
      py::arg("out") = py::none(),
      "out = rest + sum_k weights[k, :, None] * offsets[k] as (n, 3) float32 (without rest: the "
      "combined offsets). offsets: 1 to 8 arrays (n, 3); weights (k, n) in [0, 1] "
      "(blend_weights). Elementwise, so out may be one of the offsets or rest. Threaded, the "
      "GIL released.");
}

}  // namespace handsculpt::bindings
