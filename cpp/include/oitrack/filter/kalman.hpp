#pragma once
// Pieces shared by the estimator cores (riekf.hpp, mekf.hpp, indirect_ekf.hpp):
//
//   SkewExp            exp(W s) of a skew W = [w]× and its iterated integrals
//                      Γ_n(t) = ∫…∫ exp(W s), the Gram integrals ∫Γ_i Γ_jᵀ ds
//                      used in closed-form Φ = exp(AΔt) and Q_d = ∫ Φ Q Φᵀ.
//   StructuredPhi      the block pattern that Φ has for both error definitions,
//   propagate_covariance  P ← Φ P Φᵀ using that pattern (the SIMD kernel of
//                      covariance_kernels.hpp; BM_CovarianceStructured vs Dense).
//   DenseSink, UpperSink  where a model's Q_d is written (a Mat15, or the upper
//                      triangle of the kernel's padded output on the hot path).
//   propagate_nominal  the state ODE (9)–(13) integrated exactly over dt with the
//                      input held (quaternion by the exponential map).
//   ScalarBatch        sequential scalar Kalman rows whose support is the
//                      position and attitude blocks (every marker model here),
//                      on the SIMD kernel.
//   joseph_update      a dense batch update in Joseph form (reference / tests).
//   RigArrays, FilterStats   fixed-size rig copy and diagnostic counters.
//
// Sign convention of every estimator here (see riekf.hpp): δe is "estimate
// relative to truth" (e_p = p̂ − p, …). With E = y_m − ŷ and H = ∂ŷ/∂δe the
// linearised measurement is E ≈ −H δe + η. The correction c applied with the
// estimator's group action (x̂ ← x̂ ⊕ c) is minus the estimated error,
//   c = −δê = K E,   K = P Hᵀ S⁻¹,  S = H P Hᵀ + R_d.
#include <array>
#include <cmath>
#include <limits>

#include <Eigen/Cholesky>
#include <Eigen/Core>

#include "oitrack/error.hpp"
#include "oitrack/filter/covariance_kernels.hpp"
#include "oitrack/filter/estimator.hpp"
#include "oitrack/filter/state.hpp"
#include "oitrack/model/camera.hpp"
#include "oitrack/model/geometry.hpp"
#include "oitrack/model/measurement.hpp"
#include "oitrack/model/rig.hpp"

namespace oitrack {

/// Diagnostic counters of an estimator (non-virtual `stats()` on each core).
struct FilterStats {
  long propagations = 0;           // propagate() calls that advanced the state
  long corrections = 0;            // correct() calls that applied an update
  long rejected_observations = 0;  // behind a camera, bad index, non-finite pixel, …
  long rejected_updates = 0;       // whole batches refused (non-finite / non-PD result)
  long rejected_propagations = 0;  // dt < 0 or non-finite, non-finite input or result
  long iterations = 0;             // extra re-linearisations of iterated corrections
};

namespace kalman {

// ---------------------------------------------------------------------------
// exp(W s) for a skew W and its integrals.
// ---------------------------------------------------------------------------

namespace detail {

constexpr int kGramIdx = 4;     // Gram integrals for i, j ∈ {0, 1, 2, 3}
constexpr int kGramTerms = 30;  // coefficients c_m for m = 0 … 29
constexpr int kFact = 40;

/// c_m(i, j) of  ∫₀ᵗ Γ_i(s) Γ_j(s)ᵀ ds = t^{i+j+1} Σ_m c_m(i,j) Kᵐ  (K = W t):
/// Γ_i(s) = Σ_k s^{i+k} Wᵏ/(i+k)!, Wᵀ = −W, so
///   c_m(i,j) = [Σ_{k=0}^{m} (−1)^{m−k} / ((i+k)! (j+m−k)!)] / (i+j+m+1).
struct GramTable {
  double c[kGramIdx][kGramIdx][kGramTerms];
  double inv_fact[kFact];
  constexpr GramTable() : c{}, inv_fact{} {
    double f = 1.0;
    inv_fact[0] = 1.0;
    for (int k = 1; k < kFact; ++k) {
      f *= static_cast<double>(k);
      inv_fact[k] = 1.0 / f;
    }
    for (int i = 0; i < kGramIdx; ++i)
      for (int j = 0; j < kGramIdx; ++j)
        for (int m = 0; m < kGramTerms; ++m) {
          double s = 0.0;
          for (int k = 0; k <= m; ++k) s += (((m - k) % 2) ? -1.0 : 1.0) * inv_fact[i + k] * inv_fact[j + m - k];
          c[i][j][m] = s / static_cast<double>(i + j + m + 1);
        }
  }
};

inline constexpr GramTable kGramTable{};

}  // namespace detail

/// exp(W s), W = [w]×, on [0, t] and its iterated integrals
///   Γ_0(t) = exp(W t),  Γ_{n+1}(t) = ∫₀ᵗ Γ_n(s) ds,
///   Γ_n(t) = tⁿ (I/n! + f_{n+1}(θ) K + f_{n+2}(θ) K²),  K = W t, θ = |w| |t|,
/// with f_k(θ) = Σ_r (−θ²)ʳ/(2r+k)!  (f_1 = sin θ/θ, f_2 = (1 − cos θ)/θ², …).
/// t may be negative (backward integration in tests).
class SkewExp {
 public:
  /// Largest θ for which gram() is accurate to ≈ 1e-16 relative; callers
  /// subdivide the interval beyond it.
  static constexpr double kMaxGramTheta = 1.0;

  SkewExp(const Vec3& w, double t) : t_(t), k_(w * t) {
    const Vec3& wt = k_;
    K_ = skew(wt);
    th2_ = wt.squaredNorm();
    // K² = k kᵀ − |k|² I  ([u]×[v]× = v uᵀ − (u·v) I; cheaper than a 3×3 product).
    K2_.noalias() = wt * wt.transpose();
    K2_.diagonal().array() -= th2_;
    const double th = std::sqrt(th2_);
    const auto& T = detail::kGramTable;
    if (th < 1.0) {
      // Series, with the first neglected term (θ²)ⁿ/(2n+k)! below 1e-18 relative.
      const int nt = th2_ < 1e-4 ? 4 : th2_ < 1e-2 ? 6 : th2_ < 1e-1 ? 9 : 13;
      for (int k = 1; k <= 6; ++k) {
        double s = 0.0;
        for (int r = nt - 1; r >= 0; --r) s = s * (-th2_) + T.inv_fact[2 * r + k];
        f_[k] = s;
      }
      f_[0] = 1.0 - th2_ * f_[2];  // cos θ (f₂ = (1 − cos θ)/θ²), without a libm call
    } else {
      // Closed form and the recurrence f_{k+2} = (1/k! − f_k)/θ² (stable for θ ≥ 1).
      f_[0] = std::cos(th);
      f_[1] = std::sin(th) / th;
      f_[2] = (1.0 - f_[0]) / th2_;
      for (int k = 1; k <= 4; ++k) f_[k + 2] = (T.inv_fact[k] - f_[k]) / th2_;
    }
  }

  double t() const { return t_; }
  double theta() const { return std::sqrt(th2_); }
  const Mat3& K() const { return K_; }
  /// k = w t, K = [k]×.
  const Vec3& k() const { return k_; }

  /// Γ_n(t), n ∈ {0, …, 4}.
  Mat3 gamma(int n) const {
    const double tn = ipow(t_, n);
    Mat3 G = (tn * f_[n + 1]) * K_ + (tn * f_[n + 2]) * K2_;
    G.diagonal().array() += tn * detail::kGramTable.inv_fact[n];
    return G;
  }

  /// (c₀, c₁, c₂) with Γ_n(t) = c₀ I + c₁ K + c₂ K².
  Vec3 gamma_coeffs(int n) const {
    const double tn = ipow(t_, n);
    return Vec3(tn * detail::kGramTable.inv_fact[n], tn * f_[n + 1], tn * f_[n + 2]);
  }

  /// Γ_n(t)·x without forming the matrix (two cross products).
  Vec3 gamma_apply(int n, const Vec3& x) const {
    const double tn = ipow(t_, n);
    const Vec3 kx = K_ * x;
    return tn * (detail::kGramTable.inv_fact[n] * x + f_[n + 1] * kx + f_[n + 2] * (K_ * kx));
  }

  /// ∫₀ᵗ Γ_i(s) Γ_j(s)ᵀ ds for i, j ∈ {0, …, 3}; needs theta() ≤ kMaxGramTheta.
  /// Kᵐ reduces with K³ = −θ² K to  c₀ I + S_odd K + S_even K².
  Mat3 gram(int i, int j) const {
    const Vec3 g = gram_coeffs(i, j);
    Mat3 G = g[1] * K_ + g[2] * K2_;
    G.diagonal().array() += g[0];
    return G;
  }
  /// (g₀, g₁, g₂) with gram(i, j) = g₀ I + g₁ K + g₂ K².
  // Always inlined: in the prediction's flattened AVX2 step GCC otherwise
  // keeps it out of line once the translation unit is large (4× slower).
  OITRACK_KERNEL_INLINE Vec3 gram_coeffs(int i, int j) const {
    const auto& c = detail::kGramTable.c[i][j];
    const int nt = th2_ < 1e-4 ? 4 : th2_ < 1e-2 ? 6 : th2_ < 1e-1 ? 9 : 13;  // 2·nt+1 < kGramTerms
    double s_odd = 0.0, s_even = 0.0;
    for (int r = nt - 1; r >= 0; --r) {
      s_odd = s_odd * (-th2_) + c[2 * r + 1];
      s_even = s_even * (-th2_) + c[2 * r + 2];
    }
    const double tp = ipow(t_, i + j + 1);
    return Vec3(tp * c[0], tp * s_odd, tp * s_even);
  }
  const Mat3& K2() const { return K2_; }

 private:
  static double ipow(double x, int n) {
    double r = 1.0;
    for (int k = 0; k < n; ++k) r *= x;
    return r;
  }
  double t_;
  Vec3 k_;
  double th2_;
  Mat3 K_, K2_;
  double f_[7];
};

// ---------------------------------------------------------------------------
// The nominal state ODE (9)–(13), noise-free, input held over dt.
// ---------------------------------------------------------------------------

/// Integrates ṗ = v, v̇ = G + R(q)(a_m − a_b), q̇ = ½ q ∗ (ω_m − ω_b), ḃ = 0
/// exactly over dt with u held: with f = a_m − a_b, w = ω_m − ω_b (in B) and
/// R(q(s)) = R(q₀) exp([w]× s),
///   v ← v + G dt + R(q₀) Γ₁(dt) f,   p ← p + v dt + ½ G dt² + R(q₀) Γ₂(dt) f,
///   q ← q ∗ exp(½ w dt)   (quat_exp: a rotation by |w| dt about w).
/// dt may be negative (used by the tests for central differences).
/// exp(½ φ) as a unit quaternion (rotation by |φ| about φ), with a Taylor
/// series for small angles (no sin/cos); equals quat_exp(φ/2) to rounding.
inline Quat rotvec_exp(const Vec3& phi) {
  const double x2 = 0.25 * phi.squaredNorm();  // (|φ|/2)²
  if (x2 < 1e-2) {
    // sin(x)/x and cos(x) to x⁸: truncation < 3e-17 for x < 0.1.
    const double s = 1.0 + x2 * (-1.0 / 6 + x2 * (1.0 / 120 + x2 * (-1.0 / 5040 + x2 * (1.0 / 362880))));
    const double c = 1.0 + x2 * (-0.5 + x2 * (1.0 / 24 + x2 * (-1.0 / 720 + x2 * (1.0 / 40320))));
    const Vec3 v = (0.5 * s) * phi;
    return Quat(c, v.x(), v.y(), v.z());
  }
  return quat_exp(0.5 * phi);
}

inline void propagate_nominal(NavState& x, const ImuSample& u, double dt, const Vec3& g) {
  const Vec3 f = u.accel - x.ba;
  const Vec3 w = u.gyro - x.bw;
  const SkewExp E(w, dt);
  const Mat3 R0 = x.q.toRotationMatrix();
  x.p += x.v * dt + 0.5 * dt * dt * g + R0 * E.gamma_apply(2, f);
  x.v += dt * g + R0 * E.gamma_apply(1, f);
  x.q = (x.q * rotvec_exp(dt * w)).normalized();
}

// ---------------------------------------------------------------------------
// Φ with the block pattern of both error definitions, and P ← Φ P Φᵀ.
// ---------------------------------------------------------------------------

/// Φ (blocks of the error order p, v, q, a, ω) with the pattern
///   [ I  tI  pq  pa  pw ]
///   [ 0  I   vq  va  vw ]
///   [ 0  0   qq  0   qw ]
///   [ 0  0   0   aa  0  ]
///   [ 0  0   0   0   ww ]
/// shared by the RIEKF's and the MEKF's exp(AΔt) (A is strictly block upper
/// triangular in p, v and block diagonal in the biases for both).
struct StructuredPhi {
  double t = 0.0;
  Mat3 pq, pa, pw, vq, va, vw, qq, qw, aa, ww;
  bool qq_identity = false;    // qq = I exactly (RIEKF): skip that product
  bool bias_identity = false;  // aa = ww = I exactly (MEKF)

  /// The blocks as plain row-major scalars for the SIMD kernels.
  PhiBlocks blocks() const {
    PhiBlocks b;
    b.t = t;
    auto put = [](double* dst, const Mat3& M) {
      for (int r = 0; r < 3; ++r)
        for (int k = 0; k < 3; ++k) dst[3 * r + k] = M(r, k);
    };
    put(b.pq, pq);
    put(b.pa, pa);
    put(b.pw, pw);
    put(b.vq, vq);
    put(b.va, va);
    put(b.vw, vw);
    put(b.qq, qq);
    put(b.qw, qw);
    put(b.aa, aa);
    put(b.ww, ww);
    b.qq_identity = qq_identity;
    b.bias_identity = bias_identity;
    return b;
  }

  /// Φ X for a 15×C block (P_xc of the online calibration) by the pattern:
  /// ten 3×3 products instead of a dense 15×15 one.
  template <int C>
  Eigen::Matrix<double, kErrDim, C> apply(const Eigen::Matrix<double, kErrDim, C>& X) const {
    Eigen::Matrix<double, kErrDim, C> Y;
    const auto xp = X.template middleRows<3>(kP), xv = X.template middleRows<3>(kV), xq = X.template middleRows<3>(kQ),
               xa = X.template middleRows<3>(kBA), xw = X.template middleRows<3>(kBW);
    Y.template middleRows<3>(kP).noalias() = xp + t * xv + pq * xq + pa * xa + pw * xw;
    Y.template middleRows<3>(kV).noalias() = xv + vq * xq + va * xa + vw * xw;
    if (qq_identity) Y.template middleRows<3>(kQ).noalias() = xq + qw * xw;
    else Y.template middleRows<3>(kQ).noalias() = qq * xq + qw * xw;
    if (bias_identity) {
      Y.template middleRows<3>(kBA) = xa;
      Y.template middleRows<3>(kBW) = xw;
    } else {
      Y.template middleRows<3>(kBA).noalias() = aa * xa;
      Y.template middleRows<3>(kBW).noalias() = ww * xw;
    }
    return Y;
  }

  Mat15 dense() const {
    Mat15 F = Mat15::Identity();
    F.block<3, 3>(kP, kV) = t * Mat3::Identity();
    F.block<3, 3>(kP, kQ) = pq;
    F.block<3, 3>(kP, kBA) = pa;
    F.block<3, 3>(kP, kBW) = pw;
    F.block<3, 3>(kV, kQ) = vq;
    F.block<3, 3>(kV, kBA) = va;
    F.block<3, 3>(kV, kBW) = vw;
    F.block<3, 3>(kQ, kQ) = qq;
    F.block<3, 3>(kQ, kBW) = qw;
    F.block<3, 3>(kBA, kBA) = aa;
    F.block<3, 3>(kBW, kBW) = ww;
    return F;
  }
  /// The inverse of dense() for a matrix known to have the pattern.
  static StructuredPhi from_dense(const Mat15& F, double t) {
    StructuredPhi s;
    // (identity flags stay false: the general products are used)
    s.t = t;
    s.pq = F.block<3, 3>(kP, kQ);
    s.pa = F.block<3, 3>(kP, kBA);
    s.pw = F.block<3, 3>(kP, kBW);
    s.vq = F.block<3, 3>(kV, kQ);
    s.va = F.block<3, 3>(kV, kBA);
    s.vw = F.block<3, 3>(kV, kBW);
    s.qq = F.block<3, 3>(kQ, kQ);
    s.qw = F.block<3, 3>(kQ, kBW);
    s.aa = F.block<3, 3>(kBA, kBA);
    s.ww = F.block<3, 3>(kBW, kBW);
    return s;
  }
};

/// P ← Φ P Φᵀ exploiting the pattern of StructuredPhi, by the SIMD kernel of
/// covariance_kernels.hpp: ≈ 1.2k + 0.6k multiply-adds instead of 2×3375 for
/// the dense form (BM_CovarianceDense vs BM_CovarianceStructured); the result
/// is exactly symmetric.
inline void propagate_covariance(const Mat15& P, const StructuredPhi& F, Mat15* out) {
  PaddedMat15 res;
  phi_p_phit(P.data(), F.blocks(), &res);
  res.store_upper_symmetric(out);
}
inline void propagate_covariance(Mat15& P, const StructuredPhi& F) { propagate_covariance(P, F, &P); }

/// Where a model's Q_d goes. block(bi, bj, M) with bi ≤ bj adds M to block
/// (bi, bj) of a symmetric matrix (M symmetric when bi == bj); diag(b, s) adds
/// s I to block (b, b).
///   DenseSink: both triangles of a Mat15 (discretize(), tests, doubling).
///   UpperSink: the upper triangle of the propagation kernel's padded output,
///              which PaddedMat15::store_upper_symmetric mirrors (the hot path:
///              no transposed copies).
struct DenseSink {
  Mat15* Q;
  void block(int bi, int bj, const Mat3& M) const {
    Q->block<3, 3>(bi, bj) += M;
    if (bi != bj) Q->block<3, 3>(bj, bi) += M.transpose();
  }
  void diag(int b, double s) const { Q->block<3, 3>(b, b).diagonal().array() += s; }
  void dense(const Mat15& M) const { *Q += M; }
};
struct UpperSink {
  PaddedMat15* P;
  void block(int bi, int bj, const Mat3& M) const {
    for (int c = 0; c < 3; ++c)
      for (int r = 0; r < 3; ++r) P->c[bj + c][bi + r] += M(r, c);
  }
  void diag(int b, double s) const {
    for (int k = 0; k < 3; ++k) P->c[b + k][b + k] += s;
  }
  void dense(const Mat15& M) const {
    for (int j = 0; j < kErrDim; ++j)
      for (int i = 0; i <= j; ++i) P->c[j][i] += M(i, j);
  }
};

/// Doubling for intervals too long for one closed-form Q_d (|ω̂| dt > 1 rad):
/// with h = dt/2ᵏ, Φ(2h) = Φ(h)², Q_d(2h) = Φ(h) Q_d(h) Φ(h)ᵀ + Q_d(h).
/// `step(h, Phi, Qd)` fills the dense Φ(h) and adds Q_d(h) into a zero Qd.
template <class Step, class Sink>
void doubling_discretize(double dt, double theta, Step&& step, const Sink& out) {
  int k = 0;
  double h = dt;
  while (theta > SkewExp::kMaxGramTheta && k < 30) {
    theta *= 0.5;
    h *= 0.5;
    ++k;
  }
  Mat15 F, Q = Mat15::Zero();
  step(h, &F, &Q);
  for (int i = 0; i < k; ++i) {
    Q = (F * Q * F.transpose()).eval() + Q;
    F = (F * F).eval();
  }
  out.dense(0.5 * (Q + Q.transpose()));
}

// ---------------------------------------------------------------------------
// Updates.
// ---------------------------------------------------------------------------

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
inline bool valid_covariance(const Mat15& P) {
  if (!P.allFinite()) return false;
  const double scale = P.cwiseAbs().maxCoeff();
  if (!((P - P.transpose()).cwiseAbs().maxCoeff() <= 1e-9 * scale)) return false;
  const Eigen::LLT<Mat15> llt(0.5 * (P + P.transpose()));
  return llt.info() == Eigen::Success;
}

// ---------------------------------------------------------------------------
// Fixed-size copy of the rig.
// ---------------------------------------------------------------------------

/// The cameras, extrinsics and markers of a Rig in fixed-size arrays, so the
/// per-sample code touches no std::vector (and no heap).
struct RigArrays {
  int n_cameras = 0;
  int n_markers = 0;
  std::array<Camera, kMaxCameras> cameras{};
  std::array<Extrinsic, kMaxCameras> extrinsics{};
  std::array<Vec3, kMaxMarkers> markers{};

  RigArrays() = default;
  explicit RigArrays(const Rig& rig, const char* who) {
    OITRACK_CHECK(rig.n_cameras() >= 1, std::string(who) + ": the rig has no camera.");
    OITRACK_CHECK(rig.n_cameras() <= kMaxCameras, std::string(who) + ": the rig has " +
                                                      std::to_string(rig.n_cameras()) + " cameras; at most " +
                                                      std::to_string(kMaxCameras) + " are supported.");
    OITRACK_CHECK(rig.extrinsics.size() == rig.cameras.size(),
                  std::string(who) + ": the rig needs one extrinsic per camera (got " +
                      std::to_string(rig.extrinsics.size()) + " for " + std::to_string(rig.n_cameras()) +
                      " cameras).");
    OITRACK_CHECK(rig.n_markers() >= 1, std::string(who) + ": the rig has no marker.");
    OITRACK_CHECK(rig.n_markers() <= kMaxMarkers, std::string(who) + ": the rig has " +
                                                      std::to_string(rig.n_markers()) + " markers; at most " +
                                                      std::to_string(kMaxMarkers) + " are supported.");
    n_cameras = rig.n_cameras();
    n_markers = rig.n_markers();
    for (int c = 0; c < n_cameras; ++c) {
      cameras[static_cast<std::size_t>(c)] = rig.cameras[static_cast<std::size_t>(c)];
      extrinsics[static_cast<std::size_t>(c)] = rig.extrinsics[static_cast<std::size_t>(c)];
      OITRACK_CHECK(extrinsics[static_cast<std::size_t>(c)].R.allFinite() &&
                        extrinsics[static_cast<std::size_t>(c)].T.allFinite(),
                    std::string(who) + ": extrinsic of camera " + std::to_string(c) + " is not finite.");
    }
    for (int i = 0; i < n_markers; ++i) {
      markers[static_cast<std::size_t>(i)] = rig.markers[static_cast<std::size_t>(i)];
      OITRACK_CHECK(markers[static_cast<std::size_t>(i)].allFinite(),
                    std::string(who) + ": marker " + std::to_string(i) + " is not finite.");
    }
  }
  const Camera& camera(int c) const { return cameras[static_cast<std::size_t>(c)]; }
  const Extrinsic& extrinsic(int c) const { return extrinsics[static_cast<std::size_t>(c)]; }
  const Vec3& marker(int i) const { return markers[static_cast<std::size_t>(i)]; }
};

/// Checks the noise figures of a FilterConfig (constructor time).
inline void check_config(const FilterConfig& cfg, const char* who) {
  const std::string w(who);
  OITRACK_CHECK(std::isfinite(cfg.accel_noise) && cfg.accel_noise >= 0.0, w + ": accel_noise must be ≥ 0.");
  OITRACK_CHECK(std::isfinite(cfg.gyro_noise) && cfg.gyro_noise >= 0.0, w + ": gyro_noise must be ≥ 0.");
  OITRACK_CHECK(std::isfinite(cfg.accel_bias_walk) && cfg.accel_bias_walk >= 0.0,
                w + ": accel_bias_walk must be ≥ 0.");
  OITRACK_CHECK(std::isfinite(cfg.gyro_bias_walk) && cfg.gyro_bias_walk >= 0.0,
                w + ": gyro_bias_walk must be ≥ 0.");
  OITRACK_CHECK(std::isfinite(cfg.pixel_noise) && cfg.pixel_noise > 0.0, w + ": pixel_noise must be > 0.");
  OITRACK_CHECK(cfg.gravity.allFinite(), w + ": gravity is not finite.");
  OITRACK_CHECK(std::isfinite(cfg.gyro_sensitivity_error) && cfg.gyro_sensitivity_error >= 0.0 &&
                    std::isfinite(cfg.accel_sensitivity_error) && cfg.accel_sensitivity_error >= 0.0 &&
                    std::isfinite(cfg.sensitivity_horizon) && cfg.sensitivity_horizon > 0.0,
                w + ": the sensitivity errors must be ≥ 0 and their horizon > 0.");
}

/// Unit quaternion with the given vector part and a non-negative scalar part
/// √(1 − |δ|²) (|δ| ≥ 1 gives the half-turn about δ).
inline Quat quat_from_vec(const Vec3& d) {
  const double n2 = d.squaredNorm();
  if (n2 >= 1.0) {
    const Vec3 u = d / std::sqrt(n2);
    return Quat(0.0, u.x(), u.y(), u.z());
  }
  return Quat(std::sqrt(1.0 - n2), d.x(), d.y(), d.z());
}

/// Vector part of q with the sign that makes the scalar part non-negative.
inline Vec3 quat_vec_positive(const Quat& q) { return q.w() < 0.0 ? Vec3(-q.vec()) : Vec3(q.vec()); }

// ---------------------------------------------------------------------------
// The marker filter shared by the RIEKF and the MEKF (and, with its own
// correction, the indirect EKF): everything but the error definition.
// ---------------------------------------------------------------------------

/// A model supplies (all static):
///   kKind, kName
///   Lin linearize(const NavState& x, const ImuSample& u, double dt)
///   StructuredPhi transition(const Lin&)                      Φ = exp(AΔt)
///   void propagate_state(const Lin&, const ImuSample&, const Vec3& g, NavState*)
///                                                             = propagate_nominal
///   void add_noise(const Lin&, const FilterConfig&, Mat15* Qd)  Q_d += ∫ΦQΦᵀ
///   Mat15 error_dynamics(const NavState& x, const ImuSample& u)  A (dense)
///   double attitude_angle(const Vec15& c)                     rotation angle of c's attitude part
///   Mat3 point_q_jacobian(const Mat3& R, const Vec3& Bm)      ∂m̂/∂(attitude error)
///       (∂m̂/∂e_p = I for both error definitions; other blocks are 0)
///   NavState retract(const NavState& x, const Vec15& c)       x̂ ⊕ c, c = −δê
///   Vec15 local(const NavState& x, const NavState& xhat)      x ⊖ x̂: retract(x̂, local(x, x̂)) = x
///   NavState inject(const NavState& truth, const Vec15& de)   the estimate with error de
///   Vec15 error(const NavState& est, const NavState& truth)   δe
template <class Model>
class MarkerFilter : public Estimator {
 public:
  MarkerFilter(const Rig& rig, const FilterConfig& cfg) : rig_(rig, Model::kName), cfg_(cfg) {
    check_config(cfg, Model::kName);
    r_pixel_ = cfg.pixel_noise * cfg.pixel_noise;  // R_d = ξ_y² I (41)
    Pbuf_[0].setIdentity();
    Pbuf_[1].setIdentity();
  }

  EstimatorKind kind() const override { return Model::kKind; }

  void initialize(const NavState& x0, const Mat15& P0, double t) override {
    const std::string who(Model::kName);
    OITRACK_CHECK(x0.finite(), who + ": initial state is not finite.");
    OITRACK_CHECK(x0.q.norm() > 1e-6, who + ": initial attitude quaternion has zero norm.");
    OITRACK_CHECK(std::isfinite(t), who + ": initial time is not finite.");
    OITRACK_CHECK(valid_covariance(P0),
                  who + ": initial covariance must be finite, symmetric and positive definite.");
    x_ = x0;
    x_.q.normalize();
    cov() = 0.5 * (P0 + P0.transpose());
    t_ = t;
    // The calibration is a property of the unit: its estimate and variance
    // survive a (re-)initialisation, the correlation with the old pose not.
    cal_.Pxc.setZero();
  }

  /// Prediction (§III-C): the state by propagate_nominal, P ← Φ P Φᵀ + Q_d with
  /// Φ, Q_d linearised at the estimate and input at the start of the interval.
  /// dt = 0 does nothing; dt < 0, non-finite dt or input are refused (counted).
  void propagate(const ImuSample& u, double dt) override {
    if (!(dt >= 0.0) || !std::isfinite(dt) || !u.accel.allFinite() || !u.gyro.allFinite()) {
      ++stats_.rejected_propagations;
      return;
    }
    if (dt == 0.0) return;
    NavState x = x_;
#if OITRACK_X86_DISPATCH
    const bool ok = simd::isa() == simd::Isa::Avx2Fma ? propagate_avx2(u, dt, &x)
                                                       : propagate_step<simd::GenericKernels>(u, dt, &x);
#else
    const bool ok = propagate_step<simd::GenericKernels>(u, dt, &x);
#endif
    if (!ok) {
      ++stats_.rejected_propagations;
      return;
    }
    if (aug_) {
      cal_.Pxc = pxc_next_;
      cal_.Pcc.diagonal() += cal_walk_ * dt;
    }
    x_ = x;
    flip();
    t_ += dt;
    ++stats_.propagations;
  }

  bool predict_observation(int marker, int camera, Vec2* y, Mat2x15* H) const override {
    if (marker < 0 || marker >= rig_.n_markers || camera < 0 || camera >= rig_.n_cameras) return false;
    Vec2 yy;
    Mat23 Hp, Hq;
    if (!marker_rows(x_, x_.q.toRotationMatrix(), marker, camera, &yy, H ? &Hp : nullptr, H ? &Hq : nullptr))
      return false;
    if (y) *y = yy;
    if (H) {
      H->setZero();
      H->template block<2, 3>(0, kP) = Hp;
      H->template block<2, 3>(0, kQ) = Hq;
    }
    return true;
  }

  /// Batch correction (sequential scalar rows, see ScalarBatch) with
  /// R_d = ξ_y² I (41), then the model's group action x̂ ← x̂ ⊕ K E. Invalid or
  /// behind-the-camera observations are skipped and counted; a batch whose
  /// result is not finite or not PD is refused as a whole (state unchanged).
  ///
  /// With iterations enabled (set_iterations; off by default = the paper's
  /// EKF), a correction whose pose change exceeds the trigger is repeated as
  /// Gauss–Newton on the manifold (iterated EKF): at x_i, with the prior
  /// residual b_i = x_i ⊖ x̂ (Model::local, the inverse of retract) and H_i,
  ///   d = K_i (y_m − ŷ(x_i) + H_i b_i) − b_i,   x_{i+1} = x_i ⊕ d,
  /// K_i = P H_iᵀ (H_i P H_iᵀ + R_d)⁻¹ (the Jacobian of ⊖ is taken as I), and
  /// P from the last linearisation. The NIS reported is that of the prior.
  /// In steady tracking corrections are far below the trigger: one pass.
  CorrectionResult correct(const MarkerObs* obs, int n) override {
    CorrectionResult res;
    if (obs == nullptr || n <= 0) return res;
    if (aug_) return correct_augmented(obs, n);
    Mat15& P = spare();  // the result; committed by flip()
    NavState x_lin = x_, x_new = x_;
    Vec15 b = Vec15::Zero();  // x_lin ⊖ x̂
    double nis = 0.0;
    bool ok = true;
    for (int it = 0;; ++it) {
      CorrectionResult pass;
      ScalarBatch batch(cov());
      double nis_i = 0.0;
      bool ok_i = true;
      const Mat3 R = x_lin.q.toRotationMatrix();
      for (int k = 0; k < n; ++k) {
        const MarkerObs& o = obs[k];
        Vec2 y;
        Mat23 Hp, Hq;
        if (o.marker < 0 || o.marker >= rig_.n_markers || o.camera < 0 || o.camera >= rig_.n_cameras ||
            !o.px.allFinite() || !marker_rows(x_lin, R, o.marker, o.camera, &y, &Hp, &Hq)) {
          ++pass.rejected;
          continue;
        }
        // E = y_m − ŷ(x_i) + H_i b_i  (b_0 = 0 on the first pass: E = y_m − ŷ).
        Vec2 E = o.px - y;
        if (it > 0) E += Hp * b.segment<3>(kP) + Hq * b.segment<3>(kQ);
        ok_i = batch.update(Hp.row(0), Hq.row(0), E[0], r_pixel_, &nis_i) &&
               batch.update(Hp.row(1), Hq.row(1), E[1], r_pixel_, &nis_i);
        ++pass.used;  // on failure it is refused with the rest of the batch in commit()
        if (!ok_i) break;
      }
      const Vec15 ci = batch.correction();
      if (it == 0) {
        batch.finish(&P);
        res = pass;
        nis = nis_i;
      } else if (!ok_i || pass.used != res.used || !ci.allFinite()) {
        break;  // the re-linearisation lost observations or failed: keep the previous iterate
      }
      ok = ok_i;
      if (!ok || res.used == 0) break;
      const Vec15 d = ci - b;
      const NavState x_next = Model::retract(x_lin, d);
      if (!x_next.finite()) break;
      if (it > 0) batch.finish(&P);
      x_new = x_next;
      if (it + 1 >= iter_.max_iterations) break;
      const double scale = it == 0 ? 1.0 : 0.01;  // trigger, then convergence at 1 % of it
      if (!(Model::attitude_angle(d) > scale * iter_.trigger_angle ||
            d.template segment<3>(kP).norm() > scale * iter_.trigger_position))
        break;
      x_lin = x_new;
      b = Model::local(x_lin, x_);
      ++stats_.iterations;
    }
    stats_.rejected_observations += res.rejected;
    return commit(res, ok, x_new, nis, 2 * res.used);
  }

  // --- Online calibration (online_calibration.hpp) ---------------------------

  bool enable_calibration(const OnlineCalibrationOptions& o) override {
    aug_ = o.any();
    cal_ = CalibrationBlock{};
    cal_.Pcc = o.prior();
    cal_walk_ = o.walk();
    return aug_;
  }
  const CalibrationBlock* calibration() const override { return aug_ ? &cal_ : nullptr; }
  void set_calibration(const CalibrationBlock& c) override {
    if (aug_) cal_ = c;
  }
  void set_exposure(double time_offset_used, const Vec3& gyro) override {
    t_ins_ = time_offset_used;
    gyro_ctx_ = gyro;
  }
  bool predict_observation_aug(int marker, int camera, Vec2* y, Mat2x19* H) const override {
    if (!aug_ || marker < 0 || marker >= rig_.n_markers || camera < 0 || camera >= rig_.n_cameras) return false;
    Vec2 yy;
    Mat23 Hp, Hq;
    Mat2xC Hc;
    if (!marker_rows(x_, x_.q.toRotationMatrix(), marker, camera, &yy, &Hp, &Hq, &Hc)) return false;
    if (y) *y = yy;
    if (H) {
      H->setZero();
      H->template block<2, 3>(0, kP) = Hp;
      H->template block<2, 3>(0, kQ) = Hq;
      H->template rightCols<kCalDim>() = Hc;
    }
    return true;
  }

  /// Options of the iterated correction (see correct()).
  struct Iterations {
    int max_iterations = 1;                        // 1: the plain EKF update
    double trigger_angle = 1.0 * 3.14159265358979 / 180.0;  // rad of attitude change
    double trigger_position = 0.01;                // m
  };
  void set_iterations(const Iterations& it) { iter_ = it; }
  const Iterations& iterations() const { return iter_; }

  const NavState& state() const override { return x_; }
  const Mat15& covariance() const override { return cov(); }
  double time() const override { return t_; }

  void restore(const NavState& x, const Mat15& P, double t) override {
    x_ = x;
    if (x_.q.norm() > 0.0) x_.q.normalize();
    cov() = P;
    t_ = t;
  }

  Vec15 error(const NavState& truth) const override { return Model::error(x_, truth); }

  // --- Extensions (non-virtual) --------------------------------------------

  const FilterStats& stats() const { return stats_; }
  const FilterConfig& config() const { return cfg_; }
  const RigArrays& rig_arrays() const { return rig_; }

  /// Marker i in C, m̂ = p̂ + R(q̂) Bm_i (14), and D = ∂m̂/∂δe (3×15, (38)).
  bool predict_point(int marker, Vec3* m, Mat3x15* D = nullptr) const {
    if (marker < 0 || marker >= rig_.n_markers) return false;
    const Mat3 R = x_.q.toRotationMatrix();
    const Vec3& Bm = rig_.marker(marker);
    if (m) *m = x_.p + R * Bm;
    if (D) {
      D->setZero();
      D->template block<3, 3>(0, kP).setIdentity();
      D->template block<3, 3>(0, kQ) = Model::point_q_jacobian(R, Bm);
    }
    return true;
  }

  /// A of the error system at the current estimate and input u.
  Mat15 error_dynamics(const ImuSample& u) const { return Model::error_dynamics(x_, u); }

  /// The dense Φ and Q_d the next propagate(u, dt) would use.
  void discretize(const ImuSample& u, double dt, Mat15* Phi, Mat15* Qd) const {
    const typename Model::Lin lin = Model::linearize(x_, u, dt);
    if (Phi) *Phi = Model::transition(lin).dense();
    if (Qd) {
      Qd->setZero();
      Model::add_noise(lin, noise_config(u, dt), Qd);
    }
  }

  /// The group action x̂ ⊕ c (c = −δê) and its inverse view, for tests and tools.
  static NavState retract(const NavState& x, const Vec15& c) { return Model::retract(x, c); }
  static NavState inject(const NavState& truth, const Vec15& de) { return Model::inject(truth, de); }
  static Vec15 error_between(const NavState& est, const NavState& truth) { return Model::error(est, truth); }

 protected:
  /// ŷ of marker i in camera c with distortion, and the two non-zero 2×3
  /// blocks of H = ∂ŷ/∂δe: H_p = J_proj R_c, H_q = J_proj R_c ∂m̂/∂(att).
  /// With the augmentation, the marker is at Bm + b̂ and shifted by
  /// (t̂_ins − t̂) ṁ, and Hc = [H_td, H_b] (online_calibration.hpp).
  bool marker_rows(const NavState& x, const Mat3& R, int marker, int camera, Vec2* y, Mat23* Hp, Mat23* Hq,
                   Mat2xC* Hc = nullptr) const {
    Vec3 Bm = rig_.marker(marker);
    const Extrinsic& ex = rig_.extrinsic(camera);
    Vec3 m = x.p;
    Vec3 mdot = Vec3::Zero();
    if (aug_) {
      Bm += cal_.marker_offset();
      const Vec3 r = R * Bm;
      mdot = x.v + (R * (gyro_ctx_ - x.bw)).cross(r);
      m += r + (t_ins_ - cal_.time_offset()) * mdot;
    } else {
      m += R * Bm;
    }
    const Vec3 Xc = ex.R * m + ex.T;
    Mat23 J;
    if (!rig_.camera(camera).project(Xc, y, Hp ? &J : nullptr)) return false;
    if (Hp) {
      *Hp = J * ex.R;
      *Hq = *Hp * Model::point_q_jacobian(R, Bm);
      if (Hc) {
        Hc->col(kCalT) = -(*Hp * mdot);
        Hc->template rightCols<3>() = *Hp * R;
      }
    }
    return true;
  }

  /// correct() with the augmentation: the dense sequential rows of
  /// AugmentedBatch on the joint covariance (one pass: the iterated form is
  /// not used here), then x̂ ← x̂ ⊕ c_x, ĉ ← ĉ + c_c.
  CorrectionResult correct_augmented(const MarkerObs* obs, int n) {
    CorrectionResult res;
    AugmentedBatch batch(cal_.joint(cov()));
    const Mat3 R = x_.q.toRotationMatrix();
    double nis = 0.0;
    bool ok = true;
    for (int k = 0; k < n && ok; ++k) {
      const MarkerObs& o = obs[k];
      Vec2 y;
      Mat23 Hp, Hq;
      Mat2xC Hc;
      if (o.marker < 0 || o.marker >= rig_.n_markers || o.camera < 0 || o.camera >= rig_.n_cameras ||
          !o.px.allFinite() || !marker_rows(x_, R, o.marker, o.camera, &y, &Hp, &Hq, &Hc)) {
        ++res.rejected;
        continue;
      }
      const Vec2 E = o.px - y;
      for (int r = 0; r < 2 && ok; ++r) {
        Row19 h = Row19::Zero();
        h.template segment<3>(kP) = Hp.row(r);
        h.template segment<3>(kQ) = Hq.row(r);
        h.template tail<kCalDim>() = Hc.row(r);
        ok = batch.update(h, E[r], r_pixel_, &nis);
      }
      ++res.used;
    }
    stats_.rejected_observations += res.rejected;
    CalibrationBlock cal = cal_;
    NavState x_new = x_;
    if (ok && res.used > 0) {
      const Vec19& d = batch.correction();
      x_new = Model::retract(x_, d.template head<kErrDim>());
      cal.split(batch.covariance(), &spare());
      cal.c += d.template tail<kCalDim>();
      ok = cal.finite();
    }
    res = commit(res, ok, x_new, nis, 2 * res.used);
    if (res.applied) cal_ = cal;
    return res;
  }

  /// The noise figures of a step with input u: the rig's, grown with the
  /// rate and acceleration by the sensitivity errors (estimator.hpp).
  OITRACK_KERNEL_INLINE FilterConfig noise_config(const ImuSample& u, double dt) const {
    if (!cfg_.motion_dependent() && !u.shock) return cfg_;
    return cfg_.in_motion(u.gyro - x_.bw, x_.q * (u.accel - x_.ba) + cfg_.gravity, dt, u.shock);
  }

  /// One prediction into x and spare(): Φ P Φᵀ + Q_d on the upper triangle of
  /// a padded matrix, then mirrored into the spare buffer (the current P
  /// survives a refused step). False if the result is not finite.
  template <class Kernels>
  OITRACK_KERNEL_INLINE bool propagate_step(const ImuSample& u, double dt, NavState* x) {
    const typename Model::Lin lin = Model::linearize(x_, u, dt);
    Model::propagate_state(lin, u, cfg_.gravity, x);
    PaddedMat15 Pn;
    const StructuredPhi F = Model::transition(lin);
    Kernels::phi_p_phit(cov().data(), F.blocks(), &Pn);
    Model::add_noise(lin, noise_config(u, dt), UpperSink{&Pn});
    // Online calibration: P_xc ← Φ P_xc with the same Φ (online_calibration.hpp).
    if (aug_) pxc_next_ = F.apply(cal_.Pxc);
    return Kernels::store_upper_symmetric(Pn, spare().data()) && x->finite() && (!aug_ || pxc_next_.allFinite());
  }
#if OITRACK_X86_DISPATCH
  /// The whole step compiled for AVX2 + FMA (the 3×3 and state arithmetic
  /// around the kernels gains ≈ 10 % from FMA contraction).
  OITRACK_TARGET_AVX2 __attribute__((flatten, noinline)) bool propagate_avx2(const ImuSample& u, double dt,
                                                                             NavState* x) {
    return propagate_step<simd::Avx2Kernels>(u, dt, x);
  }
#endif

  /// Final checks and commit of an update: the corrected state x_new and the
  /// covariance in spare() (or refusal of the whole batch).
  CorrectionResult commit(CorrectionResult res, bool ok, const NavState& x_new, double nis, int dof) {
    if (ok && res.used == 0) return res;
    if (!ok || !x_new.finite() || !plausible_covariance(spare())) {
      ++stats_.rejected_updates;
      stats_.rejected_observations += res.used;
      res.rejected += res.used;
      res.used = 0;
      return res;
    }
    x_ = x_new;
    flip();
    res.applied = true;
    res.nis = nis;
    res.dof = dof;
    ++stats_.corrections;
    return res;
  }

  RigArrays rig_;
  FilterConfig cfg_;
  double r_pixel_ = 0.25;
  NavState x_;
  // Double-buffered covariance: steps write the spare one and flip() on success.
  Mat15 Pbuf_[2];
  int cur_ = 0;
  Mat15& cov() { return Pbuf_[cur_]; }
  const Mat15& cov() const { return Pbuf_[cur_]; }
  Mat15& spare() { return Pbuf_[cur_ ^ 1]; }
  void flip() { cur_ ^= 1; }
  double t_ = 0.0;
  FilterStats stats_;
  Iterations iter_;
  // Online calibration: off unless enable_calibration() switched it on.
  bool aug_ = false;
  CalibrationBlock cal_;
  VecC cal_walk_ = VecC::Zero();
  Mat15xC pxc_next_ = Mat15xC::Zero();  // Φ P_xc of the step in progress
  double t_ins_ = 0.0;             // t̂_d with which the frame being corrected was placed
  Vec3 gyro_ctx_ = Vec3::Zero();   // gyro held over the interval ending at it
};

}  // namespace kalman
}  // namespace oitrack
