#pragma once
// The right-invariant EKF of Claasen, Martin & Picard 2011 (§III-B), in the
// product's OpenCV camera axes, with lens distortion and N cameras.
//
// Error (right-invariant, all in the camera frame C), the paper's §III-B2:
//   e_p = p̂ − p,  e_v = v̂ − v,  e_q = q̂ ∗ q⁻¹ ≈ [1, δ],
//   e_a = R(q)(â_b − a_b),  e_ω = R(q)(ω̂_b − ω_b),
//   δe = [e_p, e_v, δ, e_a, e_ω] ∈ ℝ¹⁵   (δ: vector part of e_q with e_q,0 ≥ 0,
//                                          ≈ half the rotation vector of q̂ q⁻¹).
//
// Error dynamics (34)–(35), â = R(q̂)(a_m − â_b), ω̂ = R(q̂)(ω_m − ω̂_b) in C:
//   ė_p = e_v,  ė_v = −2[â]× δ − e_a + ν̃_a,  δ̇ = −½ e_ω + ½ ν̃_ω,
//   ė_a = [ω̂]× e_a − ν̃_ab,  ė_ω = [ω̂]× e_ω − ν̃_ωb
// (the input noises ν̃ = R(q) ν are white with the same ξ² I), i.e.
// A as in model.md, M = [0; diag(−I, −½I, I, I)] (39), Q = M Q̃ Mᵀ (26).
// A depends on the estimate only through â and ω̂ in C — the invariance of §III-A3.
//
// Discretisation (§III-C). Over one IMU interval A is held at its value at the
// start; then Φ = exp(AΔt) in closed form (no truncation; W = [ω̂]×, Γ_n of
// kalman::SkewExp):
//   Φ_pv = Δt I, Φ_pq = −Δt²[â]×, Φ_pa = −Γ₂, Φ_pω = [â]× Γ₃,
//   Φ_vq = −2Δt[â]×, Φ_va = −Γ₁, Φ_vω = [â]× Γ₂, Φ_qq = I, Φ_qω = −½Γ₁,
//   Φ_aa = Φ_ωω = Γ₀ = exp(W Δt),
// and Q_d = ∫₀^Δt Φ(s) Q Φ(s)ᵀ ds exactly, from the Gram integrals ∫Γ_i Γ_jᵀ
// (see add_noise; for |ω̂|Δt > 1 rad by interval doubling).
//
// Output (14)–(17) generalised: marker i in camera c,
//   ŷ = π_c(R_c (p̂ + R(q̂) Bm_i) + T_c)   (π_c = Camera::project, with distortion)
//   H = ∂ŷ/∂δe = J_π,c · R_c · D_i,   D_i = [I, 0, −2[R(q̂)Bm_i]×, 0, 0]  (38)
// which is minus the paper's C_i (36)–(37): E = y_m − ŷ ≈ −H δe + η.
//
// Correction: K = P Hᵀ S⁻¹, S = H P Hᵀ + ξ_y² I (41), c = K E = −δê (the
// paper's K absorbs the sign: its K = −[K_p … K_ω]ᵀ), applied with the group
// actions (29)–(33):
//   p̂ ← p̂ + c_p,  v̂ ← v̂ + c_v,  q̂ ← exp(c_q) ∗ q̂  (quat_exp, left = in C),
//   â_b ← â_b + R(q̂⁺)ᵀ c_a,  ω̂_b ← ω̂_b + R(q̂⁺)ᵀ c_ω.
// The covariance update is the sequential scalar form of kalman::ScalarBatch
// (algebraically the batch K = P Hᵀ S⁻¹; exactly symmetric, PD).
#include "oitrack/filter/marker_filter.hpp"

namespace oitrack {

namespace riekf {

/// Everything the RIEKF's Φ and Q_d need: â, ω̂ in C and exp([ω̂]× s).
struct Lin {
  Vec3 a;  // â = R(q̂)(a_m − â_b)
  Vec3 w;  // ω̂ = R(q̂)(ω_m − ω̂_b)
  double dt;
  kalman::SkewExp E;
};

/// a = [â]× times K = [k]× and K² (k = ω̂Δt) in closed form, from
/// [u]×[v]× = v uᵀ − (u·v) I:  aK = k âᵀ − (â·k) I,  aK² = k mᵀ − (â·k) K with
/// m = â × k (3×3 products cost more than these rank-one forms).
struct SkewProducts {
  Mat3 a, aK, aK2;
  Vec3 m;     // â × k
  double d;   // â·k
  SkewProducts(const Vec3& ahat, const kalman::SkewExp& E)
      : a(skew(ahat)), m(ahat.cross(E.k())), d(ahat.dot(E.k())) {
    aK.noalias() = E.k() * ahat.transpose();
    aK.diagonal().array() -= d;
    aK2.noalias() = E.k() * m.transpose();
    aK2 -= d * E.K();
  }
  /// a Γ_n = c₀ a + c₁ aK + c₂ aK² for Γ_n = c₀ I + c₁ K + c₂ K².
  Mat3 a_gamma(const Vec3& c) const { return weighted_sum(0.0, {c[0], c[1], c[2]}, {&a, &aK, &aK2}); }
};

struct Model : kalman::NoiseByDoubling<Model> {
  static constexpr EstimatorKind kKind = EstimatorKind::RIEKF;
  static constexpr const char* kName = "Riekf";
  using Lin = riekf::Lin;

  OITRACK_KERNEL_INLINE static Lin linearize(const NavState& x, const ImuSample& u, double dt) {
    const Mat3 R = x.q.toRotationMatrix();
    const Vec3 a = R * (u.accel - x.ba);
    const Vec3 w = R * (u.gyro - x.bw);
    return Lin{a, w, dt, kalman::SkewExp(w, dt)};
  }

  /// kalman::propagate_nominal from the linearisation already at hand: with
  /// R₀ = R(q̂), R₀ Γ_n([w_B]×) f = Γ_n([ω̂]×) â, and q̂ ∗ exp(½ w_B dt) =
  /// exp(½ ω̂ dt) ∗ q̂ — so no second SkewExp.
  OITRACK_KERNEL_INLINE static void propagate_state(const Lin& l, const ImuSample&, const Vec3& g, NavState* x) {
    const double dt = l.dt;
    x->p += x->v * dt + 0.5 * dt * dt * g + l.E.gamma_apply(2, l.a);
    x->v += dt * g + l.E.gamma_apply(1, l.a);
    x->q = (rotvec_to_quat(dt * l.w) * x->q).normalized();
  }

  /// A (34)–(35).
  static Mat15 error_dynamics(const NavState& x, const ImuSample& u) {
    const Lin l = linearize(x, u, 0.0);
    Mat15 A = Mat15::Zero();
    A.block<3, 3>(kP, kV).setIdentity();
    A.block<3, 3>(kV, kQ) = -2.0 * skew(l.a);
    A.block<3, 3>(kV, kBA) = -Mat3::Identity();
    A.block<3, 3>(kQ, kBW) = -0.5 * Mat3::Identity();
    A.block<3, 3>(kBA, kBA) = skew(l.w);
    A.block<3, 3>(kBW, kBW) = skew(l.w);
    return A;
  }

  /// M (39): 15×12, the noise input of ė = A e − M ν̃, ν̃ = [ν̃_a, ν̃_ω, ν̃_ab, ν̃_ωb].
  static Eigen::Matrix<double, 15, 12> noise_input() {
    Eigen::Matrix<double, 15, 12> M = Eigen::Matrix<double, 15, 12>::Zero();
    M.block<3, 3>(kV, 0) = -Mat3::Identity();
    M.block<3, 3>(kQ, 3) = -0.5 * Mat3::Identity();
    M.block<3, 3>(kBA, 6).setIdentity();
    M.block<3, 3>(kBW, 9).setIdentity();
    return M;
  }

  /// Q = M Q̃ Mᵀ (26), Q̃ = diag(ξa² I, ξω² I, ξab² I, ξωb² I).
  static Mat15 process_noise(const FilterConfig& cfg) {
    Eigen::Matrix<double, 12, 1> qt;
    qt << Vec3::Constant(cfg.accel_noise * cfg.accel_noise), Vec3::Constant(cfg.gyro_noise * cfg.gyro_noise),
        Vec3::Constant(cfg.accel_bias_walk * cfg.accel_bias_walk),
        Vec3::Constant(cfg.gyro_bias_walk * cfg.gyro_bias_walk);
    const Eigen::Matrix<double, 15, 12> M = noise_input();
    return M * qt.asDiagonal() * M.transpose();
  }

  /// Φ = exp(A Δt), closed form (header comment).
  OITRACK_KERNEL_INLINE static kalman::StructuredPhi transition(const Lin& l) {
    const double t = l.dt;
    const SkewProducts sp(l.a, l.E);
    const Mat3& a = sp.a;
    const Mat3 G0 = l.E.gamma(0), G1 = l.E.gamma(1), G2 = l.E.gamma(2);
    kalman::StructuredPhi F;
    F.t = t;
    F.pq = (-t * t) * a;
    F.pa = -G2;
    F.pw = sp.a_gamma(l.E.gamma_coeffs(3));
    F.vq = (-2.0 * t) * a;
    F.va = -G1;
    F.vw = sp.a_gamma(l.E.gamma_coeffs(2));
    F.qq.setIdentity();
    F.qq_identity = true;
    F.qw = -0.5 * G1;
    F.aa = G0;
    F.ww = G0;
    return F;
  }

  /// Q_d += ∫₀^Δt Φ(s) Q Φ(s)ᵀ ds. Q is block diagonal with isotropic blocks
  /// (ξa² on v, ¼ξω² on δ, ξab² on e_a, ξωb² on e_ω), so Q_d is the sum over
  /// the noise columns j of q_j ∫ L_j(s) L_j(s)ᵀ ds with L_j the column block j
  /// of Φ(s):  L_v = [sI; I], L_q = [−s²[â]×; −2s[â]×; I],
  /// L_a = [−Γ₂; −Γ₁; 0; Γ₀], L_ω = [[â]×Γ₃; [â]×Γ₂; −½Γ₁; 0; Γ₀].
  /// (add_noise: NoiseByDoubling, structured_phi.hpp, over add_noise_direct below.)
  ///
  /// add_noise for |ω̂|Δt ≤ 1. Every block is a combination of nine fixed
  /// 3×3 matrices (I, K, K², a, aK, aK², a aᵀ, aKaᵀ, aK²aᵀ with a = [â]×,
  /// K = [ω̂]×Δt) with scalar weights from the Gram coefficients
  /// ∫Γ_iΓ_jᵀ = g₀ I + g₁ K + g₂ K², which keeps the 3×3 work small.
  template <class Sink>
  OITRACK_KERNEL_INLINE static void add_noise_direct(const Lin& l, const FilterConfig& cfg, const Sink& Q) {
    const double t = l.dt, t2 = t * t, t3 = t2 * t;
    const double qa = cfg.accel_noise * cfg.accel_noise;
    const double qw = 0.25 * cfg.gyro_noise * cfg.gyro_noise;
    const double qab = cfg.accel_bias_walk * cfg.accel_bias_walk;
    const double qwb = cfg.gyro_bias_walk * cfg.gyro_bias_walk;
    const Mat3 a = skew(l.a);
    Mat3 aaT = -(l.a * l.a.transpose());  // [â]×[â]×ᵀ = |â|² I − â âᵀ
    aaT.diagonal().array() += l.a.squaredNorm();
    if (!(qab > 0.0 || qwb > 0.0)) {
      // Accelerometer and gyro white noise only.
      Q.block(kP, kP, (qw * t2 * t3 / 5.0) * aaT);
      Q.diag(kP, qa * t3 / 3.0);
      Q.block(kV, kV, (qw * 4.0 * t3 / 3.0) * aaT);
      Q.diag(kV, qa * t);
      Mat3 pv = (qw * t2 * t2 / 2.0) * aaT;
      pv.diagonal().array() += qa * t2 / 2.0;
      Q.block(kP, kV, pv);
      Q.block(kP, kQ, (-qw * t3 / 3.0) * a);
      Q.block(kV, kQ, (-qw * t2) * a);
      Q.diag(kQ, qw * t);
      return;
    }
    const kalman::SkewExp& E = l.E;
    const Mat3& K = E.K();
    const Mat3& K2 = E.K2();
    const SkewProducts sp(l.a, E);
    // a K aᵀ = (â·k) a,  a K² aᵀ = m mᵀ + |k|² â âᵀ − |k|² |â|² I  (m = â × k).
    const Mat3 aKaT = sp.d * a;
    Mat3 aK2aT = sp.m * sp.m.transpose() + (E.k().squaredNorm() * l.a) * l.a.transpose();
    aK2aT.diagonal().array() -= E.k().squaredNorm() * l.a.squaredNorm();
    const Vec3 g10 = E.gram_coeffs(1, 0), g11 = E.gram_coeffs(1, 1), g20 = E.gram_coeffs(2, 0),
               g21 = E.gram_coeffs(2, 1), g22 = E.gram_coeffs(2, 2), g30 = E.gram_coeffs(3, 0),
               g31 = E.gram_coeffs(3, 1), g32 = E.gram_coeffs(3, 2), g33 = E.gram_coeffs(3, 3);
    // Columns: ν̃_a → v: [sI; I]·qa.  ½ν̃_ω → δ: [−s²a; −2sa; I]·qw.
    // ν̃_ab → e_a: [−Γ₂; −Γ₁; 0; Γ₀]·qab.  ν̃_ωb → e_ω: [aΓ₃; aΓ₂; −½Γ₁; 0; Γ₀]·qwb.
    auto iso = [&](double ci, double ck, double ck2, double ca, double cak, double cak2) OITRACK_LAMBDA_INLINE {
      return weighted_sum(ci, {ck, ck2, ca, cak, cak2}, {&K, &K2, &aaT, &aKaT, &aK2aT});
    };
    auto lin_a = [&](double c0, double c1, double c2) OITRACK_LAMBDA_INLINE { return sp.a_gamma(Vec3(c0, c1, c2)); };
    auto lin_k = [&](double c0, double c1, double c2) OITRACK_LAMBDA_INLINE { return weighted_sum(c0, {c1, c2}, {&K, &K2}); };
    Q.block(kP, kP, iso(qa * t3 / 3.0 + qab * g22[0], qab * g22[1], qab * g22[2],
                        qw * t2 * t3 / 5.0 + qwb * g33[0], qwb * g33[1], qwb * g33[2]));
    Q.block(kP, kV, iso(qa * t2 / 2.0 + qab * g21[0], qab * g21[1], qab * g21[2],
                        qw * t2 * t2 / 2.0 + qwb * g32[0], qwb * g32[1], qwb * g32[2]));
    Q.block(kP, kQ, lin_a(-qw * t3 / 3.0 - 0.5 * qwb * g31[0], -0.5 * qwb * g31[1], -0.5 * qwb * g31[2]));
    Q.block(kP, kBA, lin_k(-qab * g20[0], -qab * g20[1], -qab * g20[2]));
    Q.block(kP, kBW, lin_a(qwb * g30[0], qwb * g30[1], qwb * g30[2]));
    Q.block(kV, kV, iso(qa * t + qab * g11[0], qab * g11[1], qab * g11[2],
                        qw * 4.0 * t3 / 3.0 + qwb * g22[0], qwb * g22[1], qwb * g22[2]));
    Q.block(kV, kQ, lin_a(-qw * t2 - 0.5 * qwb * g21[0], -0.5 * qwb * g21[1], -0.5 * qwb * g21[2]));
    Q.block(kV, kBA, lin_k(-qab * g10[0], -qab * g10[1], -qab * g10[2]));
    Q.block(kV, kBW, lin_a(qwb * g20[0], qwb * g20[1], qwb * g20[2]));
    Q.block(kQ, kQ, lin_k(qw * t + 0.25 * qwb * g11[0], 0.25 * qwb * g11[1], 0.25 * qwb * g11[2]));
    Q.block(kQ, kBW, lin_k(-0.5 * qwb * g10[0], -0.5 * qwb * g10[1], -0.5 * qwb * g10[2]));
    Q.diag(kBA, qab * t);
    Q.diag(kBW, qwb * t);
  }

  /// Rotation angle of the attitude part of an error / correction (δ ≈ half-angle).
  static double attitude_angle(const Vec15& c) { return 2.0 * c.segment<3>(kQ).norm(); }

  /// ∂m̂/∂δ of m̂ = p̂ + R(q̂)Bm: −2[R(q̂)Bm]× (38).
  static Mat3 point_q_jacobian(const Mat3& R, const Vec3& Bm) { return -2.0 * skew(R * Bm); }

  /// x̂ ⊕ c with the invariant group actions (29)–(33); c = −δê.
  static NavState retract(const NavState& x, const Vec15& c) {
    NavState y;
    y.p = x.p + c.segment<3>(kP);
    y.v = x.v + c.segment<3>(kV);
    y.q = (quat_exp(c.segment<3>(kQ)) * x.q).normalized();
    const Mat3 Rt = y.q.toRotationMatrix().transpose();
    y.ba = x.ba + Rt * c.segment<3>(kBA);
    y.bw = x.bw + Rt * c.segment<3>(kBW);
    return y;
  }

  /// x ⊖ x̂, the inverse of retract: retract(x̂, local(x, x̂)) = x.
  static Vec15 local(const NavState& x, const NavState& xhat) {
    Vec15 c;
    const Mat3 R = x.q.toRotationMatrix();
    c.segment<3>(kP) = x.p - xhat.p;
    c.segment<3>(kV) = x.v - xhat.v;
    c.segment<3>(kQ) = quat_log(x.q * xhat.q.conjugate());
    c.segment<3>(kBA) = R * (x.ba - xhat.ba);
    c.segment<3>(kBW) = R * (x.bw - xhat.bw);
    return c;
  }

  /// The estimate whose error against `truth` is exactly de (|δ| < 1).
  static NavState inject(const NavState& truth, const Vec15& de) {
    NavState x;
    x.p = truth.p + de.segment<3>(kP);
    x.v = truth.v + de.segment<3>(kV);
    x.q = (quat_from_vec(de.segment<3>(kQ)) * truth.q).normalized();
    const Mat3 Rt = truth.q.toRotationMatrix().transpose();
    x.ba = truth.ba + Rt * de.segment<3>(kBA);
    x.bw = truth.bw + Rt * de.segment<3>(kBW);
    return x;
  }

  /// δe of an estimate against the truth (header comment).
  static Vec15 error(const NavState& est, const NavState& truth) {
    Vec15 e;
    const Mat3 R = truth.q.toRotationMatrix();
    e.segment<3>(kP) = est.p - truth.p;
    e.segment<3>(kV) = est.v - truth.v;
    e.segment<3>(kQ) = quat_vec_positive(est.q * truth.q.conjugate());
    e.segment<3>(kBA) = R * (est.ba - truth.ba);
    e.segment<3>(kBW) = R * (est.bw - truth.bw);
    return e;
  }
};

}  // namespace riekf

// Compiled once, in cpp/src/filter/riekf.cpp: a file that includes this
// header does not instantiate the filter again (docs/benchmarks.md, "Build time").
namespace kalman {
extern template class MarkerFilter<riekf::Model>;
}  // namespace kalman

/// The paper's direct RIEKF. See the header comment for the conventions.
class Riekf final : public kalman::MarkerFilter<riekf::Model> {
 public:
  /// Copies cameras, extrinsics and markers into fixed-size arrays; throws
  /// Error if the rig exceeds kMaxCameras / kMaxMarkers or the noise figures
  /// are invalid.
  Riekf(const Rig& rig, const FilterConfig& cfg);
  ~Riekf() override;
};

}  // namespace oitrack
