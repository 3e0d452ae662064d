#pragma once
// The multiplicative EKF (MEKF, the paper's §III-A2 and its refs [12], [13]):
// the comparison for the RIEKF. Same state, model (9)–(13), measurement model
// and batch update as riekf.hpp; the error is not invariant: the attitude error
// lives in the body frame B and the bias errors are plain differences in B.
//
// Error (like every estimator here, "estimate relative to truth", so that
// e_p, e_v have the same meaning and H = ∂ŷ/∂δe the same sign for all):
//   e_p = p̂ − p,  e_v = v̂ − v,  δq = q⁻¹ ∗ q̂ ≈ [1, θ/2]  (θ in B; q̂ = q ∗ δq),
//   e_a = â_b − a_b,  e_ω = ω̂_b − ω_b,
//   δe = [e_p, e_v, θ, e_a, e_ω],  θ = 2·vec(δq) with δq₀ ≥ 0.
// (Equivalently q = q̂ ∗ δq⁻¹: the textbook MEKF's q = q̂ ∗ δq(θ') with θ' = −θ.)
//
// Error dynamics, f̂ = a_m − â_b, ŵ = ω_m − ω̂_b (in B), R = R(q̂):
//   ė_p = e_v,  ė_v = −R[f̂]× θ − R e_a + R(q)ν_a,
//   θ̇ = −[ŵ]× θ − e_ω + ν_ω,  ė_a = −ν_ab,  ė_ω = −ν_ωb.
// A therefore depends on the attitude estimate itself (through R), not only on
// invariant quantities — the point of the paper's comparison.
//
// Φ = exp(AΔt) in closed form with B = −R[f̂]× and Γ_n of W = −[ŵ]×:
//   Φ_pv = Δt I, Φ_pq = BΓ₂, Φ_pa = −½Δt² R, Φ_pω = −BΓ₃,
//   Φ_vq = BΓ₁, Φ_va = −Δt R, Φ_vω = −BΓ₂, Φ_qq = Γ₀, Φ_qω = −Γ₁, Φ_aa = Φ_ωω = I;
// Q_d = ∫ Φ Q Φᵀ exactly as in riekf.hpp (Q = diag(0, ξa², ξω², ξab², ξωb²)·I).
//
// Output: m̂ = p̂ + R(q̂)Bm, ∂m̂/∂δe = [I, 0, −R(q̂)[Bm]×, 0, 0], H = J_π R_c ∂m̂/∂δe.
// Correction c = K E = −δê with
//   p̂ ← p̂ + c_p, v̂ ← v̂ + c_v, q̂ ← q̂ ∗ exp(½ c_θ) (right = in B),
//   â_b ← â_b + c_a, ω̂_b ← ω̂_b + c_ω.
// As usual for the MEKF, the covariance is not reset after the attitude update
// (the reset Jacobian is I to first order).
#include "oitrack/filter/marker_filter.hpp"
#include "oitrack/filter/nominal_propagation.hpp"

namespace oitrack {

namespace mekf {

struct Lin {
  Mat3 R;   // R(q̂)
  Mat3 B;   // −R(q̂)[f̂]×
  Vec3 w;   // −ŵ: exp(W s) with W = [w]× = −[ŵ]×
  double dt;
  kalman::SkewExp E;  // of W = −[ŵ]×
};

struct Model : kalman::NoiseByDoubling<Model> {
  static constexpr EstimatorKind kKind = EstimatorKind::MEKF;
  static constexpr const char* kName = "Mekf";
  using Lin = mekf::Lin;

  OITRACK_KERNEL_INLINE static Lin linearize(const NavState& x, const ImuSample& u, double dt) {
    const Mat3 R = x.q.toRotationMatrix();
    const Vec3 f = u.accel - x.ba;
    const Vec3 w = u.gyro - x.bw;
    return Lin{R, -R * skew(f), -w, dt, kalman::SkewExp(-w, dt)};
  }

  OITRACK_KERNEL_INLINE static void propagate_state(const Lin& l, const ImuSample& u, const Vec3& g, NavState* x) {
    kalman::propagate_nominal(*x, u, l.dt, g);
  }

  static Mat15 error_dynamics(const NavState& x, const ImuSample& u) {
    const Mat3 R = x.q.toRotationMatrix();
    const Vec3 f = u.accel - x.ba;
    const Vec3 w = u.gyro - x.bw;
    Mat15 A = Mat15::Zero();
    A.block<3, 3>(kP, kV).setIdentity();
    A.block<3, 3>(kV, kQ) = -R * skew(f);
    A.block<3, 3>(kV, kBA) = -R;
    A.block<3, 3>(kQ, kQ) = -skew(w);
    A.block<3, 3>(kQ, kBW) = -Mat3::Identity();
    return A;
  }

  /// Q (continuous) of the MEKF error: diag(0, ξa², ξω², ξab², ξωb²) ⊗ I₃.
  static Mat15 process_noise(const FilterConfig& cfg) {
    Mat15 Q = Mat15::Zero();
    Q.block<3, 3>(kV, kV).diagonal().setConstant(cfg.accel_noise * cfg.accel_noise);
    Q.block<3, 3>(kQ, kQ).diagonal().setConstant(cfg.gyro_noise * cfg.gyro_noise);
    Q.block<3, 3>(kBA, kBA).diagonal().setConstant(cfg.accel_bias_walk * cfg.accel_bias_walk);
    Q.block<3, 3>(kBW, kBW).diagonal().setConstant(cfg.gyro_bias_walk * cfg.gyro_bias_walk);
    return Q;
  }

  OITRACK_KERNEL_INLINE static kalman::StructuredPhi transition(const Lin& l) {
    const double t = l.dt;
    const Mat3 G0 = l.E.gamma(0), G1 = l.E.gamma(1), G2 = l.E.gamma(2), G3 = l.E.gamma(3);
    kalman::StructuredPhi F;
    F.t = t;
    F.pq.noalias() = l.B * G2;
    F.pa = (-0.5 * t * t) * l.R;
    F.pw.noalias() = -l.B * G3;
    F.vq.noalias() = l.B * G1;
    F.va = -t * l.R;
    F.vw.noalias() = -l.B * G2;
    F.qq = G0;
    F.qw = -G1;
    F.aa.setIdentity();
    F.ww.setIdentity();
    F.bias_identity = true;
    return F;
  }

  /// Q_d += ∫ Φ(s) Q Φ(s)ᵀ ds with the noise columns of Φ(s):
  /// L_v = [sI; I], L_θ = [BΓ₂; BΓ₁; Γ₀], L_a = [−½s²R; −sR; 0; I],
  /// L_ω = [−BΓ₃; −BΓ₂; −Γ₁; 0; I].
  /// (add_noise: NoiseByDoubling, structured_phi.hpp, over add_noise_direct below.)
  ///
  /// add_noise for |ŵ|Δt ≤ 1: every block is a combination of I, K, K², R,
  /// B, BK, BK², BBᵀ, BKBᵀ, BK²Bᵀ (K = −[ŵ]×Δt) with scalar weights from the
  /// Gram and Γ coefficients (as in riekf.hpp).
  template <class Sink>
  OITRACK_KERNEL_INLINE static void add_noise_direct(const Lin& l, const FilterConfig& cfg, const Sink& Q) {
    const double t = l.dt, t2 = t * t, t3 = t2 * t;
    const double qa = cfg.accel_noise * cfg.accel_noise;
    const double qw = cfg.gyro_noise * cfg.gyro_noise;
    const double qab = cfg.accel_bias_walk * cfg.accel_bias_walk;
    const double qwb = cfg.gyro_bias_walk * cfg.gyro_bias_walk;
    const kalman::SkewExp& E = l.E;
    const Mat3& K = E.K();
    const Mat3& K2 = E.K2();
    const Mat3& B = l.B;
    const Mat3 BK = B * K, BK2 = B * K2;
    const Mat3 BBt = B * B.transpose(), BKBt = BK * B.transpose(), BK2Bt = BK2 * B.transpose();
    auto bb = [&](double ci, const Vec3& c) { return weighted_sum(ci, {c[0], c[1], c[2]}, {&BBt, &BKBt, &BK2Bt}); };
    auto lin_b = [&](const Vec3& c) { return weighted_sum(0.0, {c[0], c[1], c[2]}, {&B, &BK, &BK2}); };
    auto lin_k = [&](const Vec3& c) { return weighted_sum(c[0], {c[1], c[2]}, {&K, &K2}); };
    const Vec3 g10 = E.gram_coeffs(1, 0), g11 = E.gram_coeffs(1, 1), g20 = E.gram_coeffs(2, 0),
               g21 = E.gram_coeffs(2, 1), g22 = E.gram_coeffs(2, 2);
    Vec3 g31 = Vec3::Zero(), g32 = Vec3::Zero(), g33 = Vec3::Zero();
    if (qwb > 0.0) {
      g31 = E.gram_coeffs(3, 1);
      g32 = E.gram_coeffs(3, 2);
      g33 = E.gram_coeffs(3, 3);
    }
    // Columns: ν_a → v: [sI; I]·qa.  ν_ω → θ: [BΓ₂; BΓ₁; Γ₀]·qw.
    // ν_ab → e_a: [−½s²R; −sR; 0; I]·qab.  ν_ωb → e_ω: [−BΓ₃; −BΓ₂; −Γ₁; 0; I]·qwb.
    Q.block(kP, kP, bb(qa * t3 / 3.0 + qab * t2 * t3 / 20.0, qw * g22 + qwb * g33));
    Q.block(kP, kV, bb(qa * t2 / 2.0 + qab * t2 * t2 / 8.0, qw * g21 + qwb * g32));
    Q.block(kP, kQ, lin_b(qw * g20 + qwb * g31));
    Q.block(kV, kV, bb(qa * t + qab * t3 / 3.0, qw * g11 + qwb * g22));
    Q.block(kV, kQ, lin_b(qw * g10 + qwb * g21));
    Q.block(kQ, kQ, lin_k(Vec3(qw * t, 0.0, 0.0) + qwb * g11));
    if (qab > 0.0) {
      Q.block(kP, kBA, (-qab * t3 / 6.0) * l.R);
      Q.block(kV, kBA, (-qab * t2 / 2.0) * l.R);
      Q.diag(kBA, qab * t);
    }
    if (qwb > 0.0) {
      Q.block(kP, kBW, lin_b(-qwb * E.gamma_coeffs(4)));
      Q.block(kV, kBW, lin_b(-qwb * E.gamma_coeffs(3)));
      Q.block(kQ, kBW, lin_k(-qwb * E.gamma_coeffs(2)));
      Q.diag(kBW, qwb * t);
    }
  }

  static double attitude_angle(const Vec15& c) { return c.segment<3>(kQ).norm(); }

  /// ∂m̂/∂θ of m̂ = p̂ + R(q̂)Bm with q̂ = q ∗ exp(θ/2): −R(q̂)[Bm]×.
  static Mat3 point_q_jacobian(const Mat3& R, const Vec3& Bm) { return -R * skew(Bm); }

  static NavState retract(const NavState& x, const Vec15& c) {
    NavState y;
    y.p = x.p + c.segment<3>(kP);
    y.v = x.v + c.segment<3>(kV);
    y.q = (x.q * quat_exp(0.5 * c.segment<3>(kQ))).normalized();
    y.ba = x.ba + c.segment<3>(kBA);
    y.bw = x.bw + c.segment<3>(kBW);
    return y;
  }

  /// x ⊖ x̂, the inverse of retract.
  static Vec15 local(const NavState& x, const NavState& xhat) {
    Vec15 c;
    c.segment<3>(kP) = x.p - xhat.p;
    c.segment<3>(kV) = x.v - xhat.v;
    c.segment<3>(kQ) = 2.0 * quat_log(xhat.q.conjugate() * x.q);
    c.segment<3>(kBA) = x.ba - xhat.ba;
    c.segment<3>(kBW) = x.bw - xhat.bw;
    return c;
  }

  static NavState inject(const NavState& truth, const Vec15& de) {
    NavState x;
    x.p = truth.p + de.segment<3>(kP);
    x.v = truth.v + de.segment<3>(kV);
    x.q = (truth.q * quat_from_vec(0.5 * de.segment<3>(kQ))).normalized();
    x.ba = truth.ba + de.segment<3>(kBA);
    x.bw = truth.bw + de.segment<3>(kBW);
    return x;
  }

  static Vec15 error(const NavState& est, const NavState& truth) {
    Vec15 e;
    e.segment<3>(kP) = est.p - truth.p;
    e.segment<3>(kV) = est.v - truth.v;
    e.segment<3>(kQ) = 2.0 * quat_vec_positive(truth.q.conjugate() * est.q);
    e.segment<3>(kBA) = est.ba - truth.ba;
    e.segment<3>(kBW) = est.bw - truth.bw;
    return e;
  }
};

}  // namespace mekf

// Compiled once, in cpp/src/filter/mekf.cpp (see riekf.hpp).
namespace kalman {
extern template class MarkerFilter<mekf::Model>;
}  // namespace kalman

/// Multiplicative EKF with body-frame attitude error (header comment).
class Mekf final : public kalman::MarkerFilter<mekf::Model> {
 public:
  Mekf(const Rig& rig, const FilterConfig& cfg);
  ~Mekf() override;
};

}  // namespace oitrack
