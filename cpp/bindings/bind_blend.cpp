// Bindings: two hands on one mesh (blend weights, combining the hands' offsets).
#include <string>
#include <vector>

#include "convert.hpp"
#include "handsculpt/blend.hpp"

namespace handsculpt::bindings {
namespace {

// More hands than anyone has; the bound keeps the pointer tables small and the error clear.
constexpr std::size_t kMaxHands = 8;
// The arrays' names for their errors, made once rather than on every (per-frame) call.
constexpr const char* kOffsetNames[kMaxHands] = {"offsets[0]", "offsets[1]", "offsets[2]",
                                                 "offsets[3]", "offsets[4]", "offsets[5]",
                                                 "offsets[6]", "offsets[7]"};

BlendRule AsRule(const std::string& rule) {
  if (rule == "distance") return BlendRule::kDistance;
  if (rule == "border") return BlendRule::kBorder;
  if (rule == "sum") return BlendRule::kSum;
  throw std::invalid_argument("rule: expected 'distance', 'border' or 'sum', got '" + rule + "'");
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
      "binding's, row 1 the second's. rule 'distance' (the default): w_h / |d_h| normalised, so "
      "a vertex takes more of the displacement of the palm it lies nearer (between parallel palms "
      "a linear interpolation from one to the other); 'border': w_h normalised (an "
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
          const char* name = kOffsetNames[h];
          arrays.push_back(AsArray<float>(offsets[h], name, {-1, 3}));
          if (arrays[h].shape(0) != arrays[0].shape(0)) {
            throw std::invalid_argument(std::string(name) + ": has " +
                                        std::to_string(arrays[h].shape(0)) + " rows, offsets[0] " +
                                        std::to_string(arrays[0].shape(0)));
          }
        }
        const py::ssize_t n = arrays[0].shape(0);
        auto w = AsArray<float>(weights, "weights", {py::ssize_t(hands), n});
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
          bad = CombineOffsets(std::size_t(n), hands, o.data(), g.data(),
                               rest.is_none() ? nullptr : r.data(), dst);
        }
        if (bad < std::size_t(n)) {
          for (std::size_t h = 0; h < hands; ++h) {
            const float value = g[h][bad];
            if (!(value >= 0.0f && value <= 1.0f)) {  // NaN fails too
              throw std::invalid_argument("weights: row " + std::to_string(h) + ", vertex " +
                                          std::to_string(bad) + " is " + std::to_string(value) +
                                          ", expected a weight in [0, 1] (out is unspecified)");
            }
          }
          throw std::invalid_argument("offsets or rest: row " + std::to_string(bad) +
                                      " is not finite (out is unspecified)");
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
