#pragma once
// Φ = exp(AΔt) with the block pattern that both error definitions give it,
// P ← Φ P Φᵀ on that pattern (the SIMD kernel of covariance_kernels.hpp),
// where a model's Q_d is written (DenseSink, UpperSink), and the doubling
// for intervals too long for one closed-form Q_d.
#include <Eigen/Core>

#include "oitrack/filter/covariance_kernels.hpp"
#include "oitrack/filter/skew_exp.hpp"
#include "oitrack/filter/state.hpp"

namespace oitrack {
namespace kalman {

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

/// A model's Q_d (Model::add_noise_direct, closed form for |ω|Δt ≤ 1 rad),
/// by doubling_discretize beyond that; Model::Lin has w (the rate of K), dt
/// and E = SkewExp(w, dt), so a sub-step is the same Lin with h for dt.
template <class Model, class Config, class Sink>
OITRACK_KERNEL_INLINE void add_noise_doubling(const typename Model::Lin& l, const Config& cfg, const Sink& Qd) {
  const double theta = l.E.theta();
  if (!(theta > SkewExp::kMaxGramTheta)) {
    Model::add_noise_direct(l, cfg, Qd);
    return;
  }
  doubling_discretize(
      l.dt, theta,
      [&](double h, Mat15* F, Mat15* Q) {
        typename Model::Lin lh = l;
        lh.dt = h;
        lh.E = SkewExp(l.w, h);
        *F = Model::transition(lh).dense();
        Model::add_noise_direct(lh, cfg, DenseSink{Q});
      },
      Qd);
}

/// A model's add_noise (Q_d += ∫ Φ(s) Q Φ(s)ᵀ ds) by add_noise_doubling over
/// its add_noise_direct, into a dense Q_d or any sink: derive `struct Model :
/// NoiseByDoubling<Model>` and give add_noise_direct.
template <class Model>
struct NoiseByDoubling {
  template <class Lin, class Config>
  static void add_noise(const Lin& l, const Config& cfg, Mat15* Qd) {
    add_noise_doubling<Model>(l, cfg, DenseSink{Qd});
  }
  template <class Lin, class Config, class Sink>
  OITRACK_KERNEL_INLINE static void add_noise(const Lin& l, const Config& cfg, const Sink& Qd) {
    add_noise_doubling<Model>(l, cfg, Qd);
  }
};

}  // namespace kalman
}  // namespace oitrack
