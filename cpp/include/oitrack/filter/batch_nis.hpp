#pragma once
// The batch NIS νᵀS⁻¹ν of a frame's stacked innovations ν (2n), with
// S = HPHᵀ + σ²I, without forming the 2n×2n matrix (association.hpp uses it
// for its consistency test).
//
// It is the sum of the sequential innovations' squared normalised values,
//   νᵀS⁻¹ν = Σ_r ν_r²/s_r
// (the innovation decomposition: scalar rows applied one after another to a
// copy of P, kalman::ScalarBatch — 2n cheap rank-1 steps on the SIMD kernel).
// Rows with support beyond the position and attitude blocks use the
// information form instead (information_form.hpp):
//   νᵀS⁻¹ν = (νᵀν − (Gᵀν)ᵀ(σ²I₁₅ + GᵀG)⁻¹(Gᵀν)) / σ².
#include <limits>

#include <Eigen/Cholesky>

#include "oitrack/filter/augmented_batch.hpp"
#include "oitrack/filter/information_form.hpp"
#include "oitrack/filter/online_calibration.hpp"
#include "oitrack/filter/scalar_batch.hpp"
#include "oitrack/filter/state.hpp"

namespace oitrack {

/// Batch NIS νᵀ(HPHᵀ + σ²I)⁻¹ν in the information form (see the header
/// comment), with L a square root of P (covariance_sqrt).
template <class GetRow>
double batch_nis_information(const Mat15& L, double sigma2, int n, GetRow&& row) {
  InformationForm<kErrDim> inf;
  Vec15 Gtv = Vec15::Zero();
  double vtv = 0.0;
  for (int k = 0; k < n; ++k) {
    Mat2x15 H;
    Vec2 nu;
    row(k, &H, &nu);
    const Mat2x15 G = inf.add(H, L);
    Gtv.noalias() += G.transpose().lazyProduct(nu);
    vtv += nu.squaredNorm();
  }
  const Vec15 s = inf.factor(sigma2).solve(Gtv);
  return (vtv - Gtv.dot(s)) / sigma2;
}

/// A lower-triangular square root of a covariance, robust to tiny negative
/// eigenvalues from round-off (falls back to an eigen-decomposition, clamped).
/// Compiled for D = 6, 10 (the pose block, with the calibration), 15, 19.
template <int D>
Eigen::Matrix<double, D, D> covariance_sqrt(const Eigen::Matrix<double, D, D>& P);

/// The columns such rows touch: the position and attitude blocks, and with the
/// online calibration its states.
constexpr int kPoseCols[6] = {kP, kP + 1, kP + 2, kQ, kQ + 1, kQ + 2};
constexpr int kPoseCalCols[6 + kCalDim] = {kP,     kP + 1,  kP + 2,      kQ,          kQ + 1,
                                           kQ + 2, kErrDim, kErrDim + 1, kErrDim + 2, kErrDim + 3};

/// Whether an observation row pair touches only the position and attitude
/// blocks (every marker model here; the fast paths below rely on it).
inline bool pose_rows_only(const Mat2x15& H) {
  return H.middleCols<3>(kV).isZero(0.0) && H.rightCols<kErrDim - kBA>().isZero(0.0);
}

/// H P Hᵀ for one 2×15 observation row pair; for pose-only rows the 6×6
/// position/attitude block of P suffices.
inline Mat2 innovation_covariance(const Mat2x15& H, const Mat15& P) {
  if (!pose_rows_only(H)) return H.lazyProduct(P).lazyProduct(H.transpose());
  Eigen::Matrix<double, 2, 6> Hs;
  Hs << H.middleCols<3>(kP), H.middleCols<3>(kQ);
  Eigen::Matrix<double, 6, 6> Ps;
  Ps << P.block<3, 3>(kP, kP), P.block<3, 3>(kP, kQ), P.block<3, 3>(kQ, kP), P.block<3, 3>(kQ, kQ);
  return Hs.lazyProduct(Ps).lazyProduct(Hs.transpose());
}

/// The same for a 2×19 row pair of the online calibration's augmented state:
/// for pose-only rows the position, attitude and calibration columns (ten)
/// suffice, a quarter of the dense 2×19·19×19 products.
inline Mat2 innovation_covariance(const Mat2x19& H, const Mat19& P) {
  if (!pose_rows_only(H.leftCols<kErrDim>())) return H.lazyProduct(P).lazyProduct(H.transpose());
  constexpr int kS = 6 + kCalDim;
  Eigen::Matrix<double, 2, kS> Hs;
  Eigen::Matrix<double, kS, kS> Ps;
  for (int j = 0; j < kS; ++j) {
    Hs.col(j) = H.col(kPoseCalCols[j]);
    for (int i = 0; i < kS; ++i) Ps(i, j) = P(kPoseCalCols[i], kPoseCalCols[j]);
  }
  return Hs.lazyProduct(Ps).lazyProduct(Hs.transpose());
}

/// Batch NIS νᵀ(HPHᵀ + σ²I)⁻¹ν of n predicted observations, row(k, &H, &ν)
/// giving the k-th (2×15 H, 2-vector ν): the sequential-innovation sum (header
/// comment); +∞ when an innovation variance is not positive.
template <class GetRow>
double batch_nis(const Mat15& P, double sigma2, int n, GetRow&& row) {
  kalman::ScalarBatch seq(P);
  double nis = 0.0;
  for (int k = 0; k < n; ++k) {
    Mat2x15 H;
    Vec2 nu;
    row(k, &H, &nu);
    if (!pose_rows_only(H)) return batch_nis_information(covariance_sqrt(P), sigma2, n, row);
    for (int r = 0; r < 2; ++r)
      if (!seq.update(H.block<1, 3>(r, kP), H.block<1, 3>(r, kQ), nu[r], sigma2, &nis))
        return std::numeric_limits<double>::infinity();
  }
  return nis;
}

/// batch_nis on the augmented covariance (online_calibration.hpp): the
/// calibration states are shared by every observation of the frame.
template <class GetRow>
double batch_nis_augmented(const Mat19& P, double sigma2, int n, GetRow&& row) {
  AugmentedBatch seq(P);
  double nis = 0.0;
  for (int k = 0; k < n; ++k) {
    Mat2x19 H;
    Vec2 nu;
    row(k, &H, &nu);
    if (!seq.update(H, nu, sigma2, &nis)) return std::numeric_limits<double>::infinity();
  }
  return nis;
}

}  // namespace oitrack
