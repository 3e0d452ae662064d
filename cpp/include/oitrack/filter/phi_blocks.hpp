#pragma once
// The non-identity blocks of Φ by value (the pattern of kalman::StructuredPhi,
// structured_phi.hpp), which the covariance kernels read, and Φ X by that
// pattern for the online calibration's cross-covariance.
#include "oitrack/filter/simd_dispatch.hpp"
#include "oitrack/filter/state.hpp"

namespace oitrack {
namespace kalman {

/// The non-identity blocks of Φ (kalman::StructuredPhi's pattern) by value,
/// row-major, so the kernels read plain scalars.
struct PhiBlocks {
  double t;
  double pq[9], pa[9], pw[9], vq[9], va[9], vw[9], qq[9], qw[9], aa[9], ww[9];
  bool qq_identity, bias_identity;
};

/// Y = Φ X for a 15×C row-major X (P_xc of the online calibration) by the
/// block pattern: each row of Y is its row of X plus at most ten 3×3 blocks
/// times three rows of X. Row-major, the C columns are one vector (C = 4:
/// one AVX2 register), so the ≈ 100 multiply-adds per column run C wide.
/// False if Y is not finite (folded into the stores: Eigen's allFinite on
/// the result stayed out of line, 4 % of the step).
template <int C>
OITRACK_KERNEL_INLINE bool phi_apply(const PhiBlocks& F, const double* X, double* Y) {
  double bad[C] = {};  // Σ (y − y): 0 for finite y, NaN otherwise
  // acc += m (3 coefficients) times rows b, b+1, b+2 of X.
  auto add3 = [X](double* acc, const double* m, int b) OITRACK_LAMBDA_INLINE {
    const double *x0 = X + C * b, *x1 = x0 + C, *x2 = x1 + C;
    for (int c = 0; c < C; ++c) acc[c] += m[0] * x0[c] + m[1] * x1[c] + m[2] * x2[c];
  };
  auto put = [Y, &bad](int row, const double* acc) OITRACK_LAMBDA_INLINE {
    for (int c = 0; c < C; ++c) {
      Y[C * row + c] = acc[c];
      bad[c] += acc[c] - acc[c];
    }
  };
  for (int r = 0; r < 3; ++r) {
    const int o = 3 * r;
    double acc[C];
    const double *xp = X + C * (kP + r), *xv = X + C * (kV + r);
    for (int c = 0; c < C; ++c) acc[c] = xp[c] + F.t * xv[c];
    add3(acc, F.pq + o, kQ);
    add3(acc, F.pa + o, kBA);
    add3(acc, F.pw + o, kBW);
    put(kP + r, acc);
    for (int c = 0; c < C; ++c) acc[c] = xv[c];
    add3(acc, F.vq + o, kQ);
    add3(acc, F.va + o, kBA);
    add3(acc, F.vw + o, kBW);
    put(kV + r, acc);
    if (F.qq_identity) {
      for (int c = 0; c < C; ++c) acc[c] = X[C * (kQ + r) + c];
    } else {
      for (int c = 0; c < C; ++c) acc[c] = 0.0;
      add3(acc, F.qq + o, kQ);
    }
    add3(acc, F.qw + o, kBW);
    put(kQ + r, acc);
    if (F.bias_identity) {
      put(kBA + r, X + C * (kBA + r));
      put(kBW + r, X + C * (kBW + r));
    } else {
      for (int c = 0; c < C; ++c) acc[c] = 0.0;
      add3(acc, F.aa + o, kBA);
      put(kBA + r, acc);
      for (int c = 0; c < C; ++c) acc[c] = 0.0;
      add3(acc, F.ww + o, kBW);
      put(kBW + r, acc);
    }
  }
  double all = 0.0;
  for (int c = 0; c < C; ++c) all += bad[c];
  return all == 0.0;
}

}  // namespace kalman
}  // namespace oitrack
