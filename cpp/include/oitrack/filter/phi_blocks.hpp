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

/// Y = Φ X for a 15×C column-major X (P_xc of the online calibration) by the
/// block pattern: per column, at most ten 3×3 blocks times 3-vectors (about
/// 100 multiply-adds; GCC left Eigen's 3×C block products out of line in the
/// AVX2 step, a third of its time).
template <int C>
OITRACK_KERNEL_INLINE void phi_apply(const PhiBlocks& F, const double* X, double* Y) {
  auto dot3 = [](const double* m, const double* v) OITRACK_LAMBDA_INLINE {
    return m[0] * v[0] + m[1] * v[1] + m[2] * v[2];
  };
  for (int c = 0; c < C; ++c) {
    const double* x = X + kErrDim * c;
    double* y = Y + kErrDim * c;
    const double *xq = x + kQ, *xa = x + kBA, *xw = x + kBW;
    for (int r = 0; r < 3; ++r) {
      const int o = 3 * r;
      y[kP + r] = x[kP + r] + F.t * x[kV + r] + dot3(F.pq + o, xq) + dot3(F.pa + o, xa) + dot3(F.pw + o, xw);
      y[kV + r] = x[kV + r] + dot3(F.vq + o, xq) + dot3(F.va + o, xa) + dot3(F.vw + o, xw);
      y[kQ + r] = (F.qq_identity ? xq[r] : dot3(F.qq + o, xq)) + dot3(F.qw + o, xw);
      y[kBA + r] = F.bias_identity ? xa[r] : dot3(F.aa + o, xa);
      y[kBW + r] = F.bias_identity ? xw[r] : dot3(F.ww + o, xw);
    }
  }
}

}  // namespace kalman
}  // namespace oitrack
