#pragma once
// Run-time choice of the vector kernels (covariance_kernels.hpp): each is
// compiled for the baseline ISA and, on x86, for AVX2 + FMA, and the version
// is chosen once from the CPU, so one binary (a wheel included) is portable.
// OITRACK_SIMD=generic forces the baseline.
#include <cstdlib>
#include <cstring>

#if defined(__GNUC__) && (defined(__x86_64__) || defined(__i386__))
#include <immintrin.h>
#define OITRACK_X86_DISPATCH 1
#define OITRACK_KERNEL_INLINE inline __attribute__((always_inline))
#define OITRACK_LAMBDA_INLINE __attribute__((always_inline))
#define OITRACK_TARGET_AVX2 __attribute__((target("avx2,fma")))
#else
#define OITRACK_X86_DISPATCH 0
#define OITRACK_KERNEL_INLINE inline
#define OITRACK_LAMBDA_INLINE
#endif

namespace oitrack {
namespace kalman {
namespace simd {

enum class Isa { Generic, Avx2Fma };

inline bool cpu_has_avx2_fma() {
#if OITRACK_X86_DISPATCH
  __builtin_cpu_init();
  return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
#else
  return false;
#endif
}
inline Isa detect_isa() {
  const char* force = std::getenv("OITRACK_SIMD");
  if (force != nullptr && std::strcmp(force, "generic") == 0) return Isa::Generic;
  return cpu_has_avx2_fma() ? Isa::Avx2Fma : Isa::Generic;
}
/// The kernel set in use, decided on first call.
inline Isa isa() {
  static const Isa k = detect_isa();
  return k;
}

}  // namespace simd
}  // namespace kalman
}  // namespace oitrack
