#pragma once
// The Kalman update with the online calibration on (online_calibration.hpp):
// the sequential scalar rows of ScalarBatch (scalar_batch.hpp) on the joint
// covariance of the state and the calibration, 19 × 19 and dense. Each row
//   ν = e − h·c,  φ = P hᵀ,  s = h φ + r,  c ← c + φ ν/s,  P ← P − φ φᵀ/s
// runs on a padded copy of P (20-row columns, so a column is five AVX2 or ten
// SSE2 packets with no scalar tail), by one body compiled for the baseline ISA
// and for AVX2 + FMA and chosen at run time, as covariance_kernels.hpp does.
// h has its support on the position, attitude and calibration columns.
#include <cmath>

#include <Eigen/Core>

#include "oitrack/filter/covariance_kernels.hpp"
#include "oitrack/filter/online_calibration.hpp"
#include "oitrack/filter/state.hpp"

namespace oitrack {
namespace kalman {

/// A 19 × 19 matrix, column-major with 20-row columns (row 19 is zero).
struct alignas(64) PaddedMat19 {
  static constexpr int kRows = 20;
  double c[kAugDim][kRows];
};

/// The columns a marker row touches: position, attitude, calibration.
constexpr int kJointCols[10] = {kP, kP + 1, kP + 2, kQ, kQ + 1, kQ + 2, kErrDim, kErrDim + 1, kErrDim + 2, kErrDim + 3};

namespace simd {
namespace body {

template <int L>
OITRACK_KERNEL_INLINE bool joint_rank1_update(PaddedMat19& P, double* c, const double* h, double e, double r,
                                              double* nis) {
  typedef typename Pk<L>::A V;
  constexpr int N = PaddedMat19::kRows / L;
  V f[N] = {};
  for (int j : kJointCols) {
    const V* col = pk<V>(P.c[j]);
    for (int i = 0; i < N; ++i) f[i] += col[i] * h[j];
  }
  alignas(64) double phi[PaddedMat19::kRows];
  for (int i = 0; i < N; ++i) pk<V>(phi)[i] = f[i];
  double s = r, hc = 0.0;
  for (int j : kJointCols) {
    s += h[j] * phi[j];
    hc += h[j] * c[j];
  }
  if (!(s > 0.0) || !std::isfinite(s)) return false;
  const double is = 1.0 / s;
  const double g = (e - hc) * is;
  rank1_apply<L, PaddedMat19::kRows, kAugDim>(P.c, c, phi, is, g);
  if (nis) *nis += (e - hc) * g;
  return true;
}

}  // namespace body

inline bool joint_rank1_update_generic(PaddedMat19& P, double* c, const double* h, double e, double r, double* nis) {
  return body::joint_rank1_update<2>(P, c, h, e, r, nis);
}
#if OITRACK_X86_DISPATCH
OITRACK_TARGET_AVX2 inline bool joint_rank1_update_avx2(PaddedMat19& P, double* c, const double* h, double e, double r,
                                                        double* nis) {
  return body::joint_rank1_update<4>(P, c, h, e, r, nis);
}
#endif

}  // namespace simd

/// One row: P, c (20 doubles) updated in place; false when s is not a finite
/// positive number.
inline bool joint_rank1_update(PaddedMat19& P, double* c, const double* h, double e, double r, double* nis) {
#if OITRACK_X86_DISPATCH
  if (simd::isa() == simd::Isa::Avx2Fma) return simd::joint_rank1_update_avx2(P, c, h, e, r, nis);
#endif
  return simd::joint_rank1_update_generic(P, c, h, e, r, nis);
}

}  // namespace kalman

/// Sequential rows on the joint covariance (see the header comment), the
/// augmented ScalarBatch. update() returns false (leaving the batch in an
/// unspecified state) when s is not a finite positive number.
class AugmentedBatch {
 public:
  explicit AugmentedBatch(const Mat19& P) {
    for (int j = 0; j < kAugDim; ++j) {
      for (int i = 0; i < kAugDim; ++i) P_.c[j][i] = P(i, j);
      P_.c[j][kAugDim] = 0.0;
    }
    for (double& v : c_) v = 0.0;
  }

  bool update(const Row19& h, double e, double r, double* nis) {
    return kalman::joint_rank1_update(P_, c_, h.data(), e, r, nis);
  }
  Vec19 correction() const { return Eigen::Map<const Vec19>(c_); }
  /// P after the rows, made exactly symmetric.
  Mat19 covariance() const {
    Mat19 P;
    for (int j = 0; j < kAugDim; ++j)
      for (int i = 0; i < kAugDim; ++i) P(i, j) = 0.5 * (P_.c[j][i] + P_.c[i][j]);
    return P;
  }

 private:
  kalman::PaddedMat19 P_;
  alignas(64) double c_[kalman::PaddedMat19::kRows];
};

}  // namespace oitrack
