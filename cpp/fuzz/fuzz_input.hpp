// Reading fuzz input bytes as the values of the core's entry points, and checking what they give.
//
// Each value is chosen by a tag byte, so that small mutations reach special values (NaN, the
// infinities, values beyond float32's range, subnormals) as well as small changes of a sane value;
// bytes past the end read as 0, which keeps the sane value, so a short input is a sane hand.
#pragma once

#include <cmath>
#include <cstdarg>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <limits>

namespace handsculpt::fuzz {

class FuzzInput {
 public:
  FuzzInput(const std::uint8_t* data, std::size_t size) : data_(data), size_(size) {}

  // The next byte, 0 past the end.
  std::uint8_t Byte() { return pos_ < size_ ? data_[pos_++] : 0; }
  bool Bool() { return Byte() & 1; }
  // A number in [0, n), n >= 1.
  std::size_t Below(std::size_t n) { return Byte() % n; }

  // `base` itself (tags 0..127, so zeros keep it), base plus a perturbation of `scale` times a
  // power of two from 2^-8 to 2^7 (128..223), a special value (224..239) or 8 raw bytes (240..255).
  double Near(double base, double scale) {
    const std::uint8_t tag = Byte();
    if (tag < 128) return base;
    if (tag < 224) {
      const double step = static_cast<std::int8_t>(Byte()) / 128.0;
      return base + scale * step * std::ldexp(1.0, int(tag % 16) - 8);
    }
    if (tag < 240) return Special(tag - 224, base);
    double raw = 0.0;
    std::uint8_t bytes[sizeof raw];
    for (std::uint8_t& b : bytes) b = Byte();
    std::memcpy(&raw, bytes, sizeof raw);
    return raw;
  }
  float NearF(double base, double scale) { return static_cast<float>(Near(base, scale)); }

 private:
  static double Special(int k, double base) {
    constexpr double kInf = std::numeric_limits<double>::infinity();
    const double values[16] = {0.0,
                               -0.0,
                               std::numeric_limits<double>::quiet_NaN(),
                               kInf,
                               -kInf,
                               double(std::numeric_limits<float>::max()),
                               -double(std::numeric_limits<float>::max()),
                               1e39,  // finite in double, beyond float32
                               -1e39,
                               1e308,
                               std::numeric_limits<double>::denorm_min(),
                               1e-40,  // a float32 subnormal
                               base * 1e6,
                               -base,
                               base + 1e-9,
                               std::numeric_limits<double>::max()};
    return values[k];
  }

  const std::uint8_t* data_;
  std::size_t size_;
  std::size_t pos_ = 0;
};

// With HANDSCULPT_FUZZ_TRACE set, the targets say what they decoded and how far each stage got
// (on stderr), to tell what a crashing input does.
inline bool Tracing() {
  static const bool on = std::getenv("HANDSCULPT_FUZZ_TRACE") != nullptr;
  return on;
}

inline void Trace(const char* format, ...) {
  if (!Tracing()) return;
  va_list args;
  va_start(args, format);
  std::vfprintf(stderr, format, args);
  va_end(args);
  std::fputc('\n', stderr);
}

// A broken contract: says what, then aborts (the fuzz engine keeps the input that did it).
[[noreturn]] inline void Fail(const char* file, int line, const char* what) {
  std::fprintf(stderr, "fuzz check failed at %s:%d: %s\n", file, line, what);
  std::abort();
}

}  // namespace handsculpt::fuzz

#define HS_FUZZ_CHECK(condition)                                          \
  do {                                                                    \
    if (!(condition)) ::handsculpt::fuzz::Fail(__FILE__, __LINE__, #condition); \
  } while (0)
