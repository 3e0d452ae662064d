#pragma once
// The Kalman update of every marker model here: sequential scalar rows on
// the position and attitude blocks (ScalarBatch, the hot path), the dense
// Joseph form it is checked against, and the covariance checks run after
// each step.
#include <Eigen/Cholesky>
#include <Eigen/Core>

#include "oitrack/filter/covariance_kernels.hpp"
#include "oitrack/filter/state.hpp"

namespace oitrack {
namespace kalman {

/// One scalar update for a measurement row h = [h_p, 0, h_q, 0, 0] (support on
/// the position and attitude blocks only, as for every marker model here):
///   ν = e − h·c,  φ = P hᵀ,  s = h φ + r,  k = φ/s,
///   c ← c + k ν,  P ← P − φ φᵀ/s
/// where e is this row of E = y_m − ŷ at the prior and c the correction
/// accumulated so far. Processing the rows of a batch with a diagonal R_d in
/// sequence this way is algebraically the batch update K = P Hᵀ S⁻¹, and
/// Σ ν²/s is its NIS Eᵀ S⁻¹ E (the innovation decomposition); P − φφᵀ/s =
/// (P⁻¹ + hᵀh/r)⁻¹ is PD for r > 0. The rows run on a padded copy of P by the
/// SIMD kernel (covariance_kernels.hpp); finish() writes P back exactly
/// symmetric. update() returns false (leaving the batch in an unspecified
/// state) when s is not a finite positive number.
class ScalarBatch {
 public:
  explicit ScalarBatch(const Mat15& P) {
    P_.load(P);
    for (double& v : c_) v = 0.0;
  }
  bool update(const Eigen::Matrix<double, 1, 3>& hp, const Eigen::Matrix<double, 1, 3>& hq, double e, double r,
              double* nis) {
    const double a[3] = {hp[0], hp[1], hp[2]}, b[3] = {hq[0], hq[1], hq[2]};
    return rank1_update(P_, c_, a, b, e, r, nis);
  }
  /// The accumulated correction c = K E.
  Vec15 correction() const { return Eigen::Map<const Vec15>(c_); }
  /// P after the rows, exactly symmetric (upper triangle mirrored); returns
  /// whether it is finite.
  bool finish(Mat15* P) const { return P_.store_upper_symmetric(P); }

 private:
  PaddedMat15 P_;
  alignas(64) double c_[16];
};

/// Reference batch update in Joseph form (dense; for tests and off-line use):
/// K = P Hᵀ S⁻¹, P ← (I − KH) P (I − KH)ᵀ + K R Kᵀ, returns c = K E and the NIS.
/// False when S is not positive definite.
template <int Rows>
bool joseph_update(Mat15& P, const Eigen::Matrix<double, Rows, kErrDim>& H, const Eigen::Matrix<double, Rows, 1>& E,
                   const Eigen::Matrix<double, Rows, Rows>& R, Vec15* c, double* nis) {
  using MatS = Eigen::Matrix<double, Rows, Rows>;
  const Eigen::Matrix<double, kErrDim, Rows> PHt = P * H.transpose();
  const MatS S = H * PHt + R;
  const Eigen::LLT<MatS> llt(S);
  if (llt.info() != Eigen::Success) return false;
  const Eigen::Matrix<double, kErrDim, Rows> K = llt.solve(PHt.transpose()).transpose();
  const Mat15 IKH = Mat15::Identity() - K * H;
  P = (IKH * P * IKH.transpose() + K * R * K.transpose()).eval();
  P = (0.5 * (P + P.transpose())).eval();
  *c = K * E;
  if (nis) *nis = E.dot(llt.solve(E));
  return true;
}

/// Finite, symmetric (to rounding) and with a positive diagonal — the cheap
/// test run after every update.
inline bool plausible_covariance(const Mat15& P) {
  if (!all_finite(P)) return false;
  for (int i = 0; i < kErrDim; ++i)
    if (!(P(i, i) > 0.0)) return false;
  return true;
}

/// Full check (initialize): finite, symmetric within 1e-9 relative, PD.
bool valid_covariance(const Mat15& P);

}  // namespace kalman
}  // namespace oitrack
