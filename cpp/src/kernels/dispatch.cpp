// Chooses the kernels' instruction set at run time (see kernels.hpp).
#include <cstdlib>
#include <cstring>

#include "kernels.hpp"

// The build defines HANDSCULPT_WIDE_KERNELS where it compiled the v4 and v3 copies (x86-64).
#if (defined(__x86_64__) || defined(_M_X64)) && defined(HANDSCULPT_WIDE_KERNELS)
#define HS_X86_64 1
#if defined(_MSC_VER)
#include <immintrin.h>
#include <intrin.h>
#else
#include <cpuid.h>
#endif
#endif

namespace handsculpt {
namespace kernels {
namespace {

#if HS_X86_64
struct Regs {
  unsigned a, b, c, d;
};

Regs Cpuid(unsigned leaf, unsigned sub) {
  Regs r{0, 0, 0, 0};
#if defined(_MSC_VER)
  int v[4];
  __cpuidex(v, int(leaf), int(sub));
  r = {unsigned(v[0]), unsigned(v[1]), unsigned(v[2]), unsigned(v[3])};
#else
  __cpuid_count(leaf, sub, r.a, r.b, r.c, r.d);
#endif
  return r;
}

unsigned long long Xcr0() {
#if defined(_MSC_VER)
  return _xgetbv(0);
#else
  unsigned lo = 0, hi = 0;
  __asm__ volatile("xgetbv" : "=a"(lo), "=d"(hi) : "c"(0));
  return (static_cast<unsigned long long>(hi) << 32) | lo;
#endif
}

bool Bit(unsigned reg, int bit) { return (reg >> bit) & 1u; }

// 2: x86-64-v4 (AVX-512 F/BW/CD/DQ/VL), 1: x86-64-v3 (AVX2, FMA, BMI1/2, F16C, LZCNT, MOVBE),
// 0: the baseline. The OS must save the vector state too (XCR0), or the wide registers fault.
int CpuLevel() {
  const Regs r0 = Cpuid(0, 0);
  if (r0.a < 7) return 0;
  const Regs r1 = Cpuid(1, 0);
  const Regs r7 = Cpuid(7, 0);
  const Regs e1 = Cpuid(0x80000001u, 0);
  const bool osxsave = Bit(r1.c, 27);
  if (!osxsave) return 0;
  const unsigned long long xcr0 = Xcr0();
  const bool ymm = (xcr0 & 0x6) == 0x6;
  const bool zmm = (xcr0 & 0xe6) == 0xe6;
  const bool v3 = ymm && Bit(r1.c, 28) /*avx*/ && Bit(r1.c, 12) /*fma*/ && Bit(r1.c, 29) /*f16c*/ &&
                  Bit(r1.c, 22) /*movbe*/ && Bit(r7.b, 5) /*avx2*/ && Bit(r7.b, 3) /*bmi1*/ &&
                  Bit(r7.b, 8) /*bmi2*/ && Bit(e1.c, 5) /*lzcnt*/;
  if (!v3) return 0;
  const bool v4 = zmm && Bit(r7.b, 16) /*avx512f*/ && Bit(r7.b, 17) /*dq*/ &&
                  Bit(r7.b, 28) /*cd*/ && Bit(r7.b, 30) /*bw*/ && Bit(r7.b, 31) /*vl*/;
  return v4 ? 2 : 1;
}
#else
int CpuLevel() { return 0; }
#endif

// HANDSCULPT_ISA caps the level: "baseline", "v3" or "v4" (anything else: no cap).
int Cap() {
  const char* env = std::getenv("HANDSCULPT_ISA");
  if (env == nullptr) return 2;
  if (std::strcmp(env, "baseline") == 0) return 0;
  if (std::strcmp(env, "v3") == 0) return 1;
  return 2;
}

const Table& Choose() {
  int level = CpuLevel();
  const int cap = Cap();
  if (level > cap) level = cap;
#if HS_X86_64
  if (level == 2) return v4::Get();
  if (level == 1) return v3::Get();
#endif
  return baseline::Get();
}

}  // namespace

const Table& Best() {
  static const Table& table = Choose();
  return table;
}

}  // namespace kernels
}  // namespace handsculpt
