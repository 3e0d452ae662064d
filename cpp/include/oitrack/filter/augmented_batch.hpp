#pragma once
// The Kalman update with the online calibration on (online_calibration.hpp):
// the batch update of a frame taken one marker observation at a time, as
// ScalarBatch (scalar_batch.hpp) takes it one row at a time, on the joint
// covariance of the state and the calibration, 19 × 19 and dense. Each
// observation, rows H = [h1; h2] with pixel variance r on each,
//   ν = e − H c,  Φ = P Hᵀ,  S = H Φ + r I,  c ← c + Φ S⁻¹ ν,  P ← P − Φ S⁻¹ Φᵀ
// runs in one pass over a padded copy of P (20-row columns, so a column is five AVX2 or ten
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

/// One marker observation (rows h1, h2; see the header comment; S ≥ r I).
/// Algebraically the two rows one after the other, with one pass over P
/// instead of two (the pass is bound by its loads and stores).
template <int L>
OITRACK_KERNEL_INLINE bool joint_rank2_update(PaddedMat19& P, double* c, const double* h1, const double* h2,
                                              double e1, double e2, double r, double* nis) {
  typedef typename Pk<L>::A V;
  constexpr int N = PaddedMat19::kRows / L;
  V f1[N] = {}, f2[N] = {};
  for (int j : kJointCols) {
    const V* col = pk<V>(P.c[j]);
    for (int i = 0; i < N; ++i) {
      f1[i] += col[i] * h1[j];
      f2[i] += col[i] * h2[j];
    }
  }
  alignas(64) double phi1[PaddedMat19::kRows], phi2[PaddedMat19::kRows];
  for (int i = 0; i < N; ++i) {
    pk<V>(phi1)[i] = f1[i];
    pk<V>(phi2)[i] = f2[i];
  }
  double s11 = r, s12 = 0.0, s22 = r, nu1 = e1, nu2 = e2;
  for (int j : kJointCols) {
    s11 += h1[j] * phi1[j];
    s12 += h1[j] * phi2[j];
    s22 += h2[j] * phi2[j];
    nu1 -= h1[j] * c[j];
    nu2 -= h2[j] * c[j];
  }
  const double det = s11 * s22 - s12 * s12;
  if (!(s11 > 0.0) || !(det > 0.0) || !std::isfinite(det)) return false;
  const double i11 = s22 / det, i12 = -s12 / det, i22 = s11 / det;
  const double g1 = i11 * nu1 + i12 * nu2, g2 = i12 * nu1 + i22 * nu2;
  V* cv = pk<V>(c);
  for (int i = 0; i < N; ++i) cv[i] += f1[i] * g1 + f2[i] * g2;
  for (int j = 0; j < kAugDim; ++j) {
    const double a = i11 * phi1[j] + i12 * phi2[j], b = i12 * phi1[j] + i22 * phi2[j];
    V* col = pk<V>(P.c[j]);
    for (int i = 0; i < N; ++i) col[i] -= f1[i] * a + f2[i] * b;
  }
  if (nis) *nis += nu1 * g1 + nu2 * g2;
  return true;
}

}  // namespace body

inline bool joint_rank2_update_generic(PaddedMat19& P, double* c, const double* h1, const double* h2, double e1,
                                       double e2, double r, double* nis) {
  return body::joint_rank2_update<2>(P, c, h1, h2, e1, e2, r, nis);
}
#if OITRACK_X86_DISPATCH
OITRACK_TARGET_AVX2 inline bool joint_rank2_update_avx2(PaddedMat19& P, double* c, const double* h1, const double* h2,
                                                        double e1, double e2, double r, double* nis) {
  return body::joint_rank2_update<4>(P, c, h1, h2, e1, e2, r, nis);
}
#endif

}  // namespace simd

/// One observation's two rows (body::joint_rank2_update); false when S is
/// not finite and positive definite.
inline bool joint_rank2_update(PaddedMat19& P, double* c, const double* h1, const double* h2, double e1, double e2,
                               double r, double* nis) {
#if OITRACK_X86_DISPATCH
  if (simd::isa() == simd::Isa::Avx2Fma) return simd::joint_rank2_update_avx2(P, c, h1, h2, e1, e2, r, nis);
#endif
  return simd::joint_rank2_update_generic(P, c, h1, h2, e1, e2, r, nis);
}

}  // namespace kalman

/// Sequential observations on the joint covariance (see the header comment),
/// the augmented ScalarBatch. update() returns false (leaving the batch in an
/// unspecified state) when S is not finite and positive definite.
class AugmentedBatch {
 public:
  explicit AugmentedBatch(const Mat19& P) {
    for (int j = 0; j < kAugDim; ++j) {
      for (int i = 0; i < kAugDim; ++i) P_.c[j][i] = P(i, j);
      P_.c[j][kAugDim] = 0.0;
    }
    for (double& v : c_) v = 0.0;
  }

  /// Both rows of one observation (H: 2 × 19, ν), each with variance r.
  bool update(const Mat2x19& H, const Vec2& e, double r, double* nis) {
    const Row19 h1 = H.row(0), h2 = H.row(1);
    return kalman::joint_rank2_update(P_, c_, h1.data(), h2.data(), e[0], e[1], r, nis);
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
