#pragma once
// The marker filter shared by the RIEKF and the MEKF (and, with its own
// correction, the indirect EKF): everything but the error definition, which
// a Model supplies (see below; riekf.hpp, mekf.hpp). Its pieces, one header
// each: skew_exp.hpp (closed-form Φ and Q_d), nominal_propagation.hpp (the
// state ODE), structured_phi.hpp (P ← Φ P Φᵀ), scalar_batch.hpp (the update),
// augmented_batch.hpp (the update with the online calibration on),
// rig_arrays.hpp (the rig without heap). The per-sample members are defined
// in marker_filter_impl.hpp and compiled once, in riekf.cpp and mekf.cpp.
//
// Sign convention of every estimator here (see riekf.hpp): δe is "estimate
// relative to truth" (e_p = p̂ − p, …). With E = y_m − ŷ and H = ∂ŷ/∂δe the
// linearised measurement is E ≈ −H δe + η. The correction c applied with the
// estimator's group action (x̂ ← x̂ ⊕ c) is minus the estimated error,
//   c = −δê = K E,   K = P Hᵀ S⁻¹,  S = H P Hᵀ + R_d.
#include <cmath>
#include <string>

#include <Eigen/Core>

#include "oitrack/error.hpp"
#include "oitrack/filter/covariance_kernels.hpp"
#include "oitrack/filter/estimator.hpp"
#include "oitrack/filter/online_calibration.hpp"
#include "oitrack/filter/rig_arrays.hpp"
#include "oitrack/filter/scalar_batch.hpp"
#include "oitrack/filter/state.hpp"
#include "oitrack/filter/structured_phi.hpp"
#include "oitrack/model/camera.hpp"
#include "oitrack/model/geometry.hpp"
#include "oitrack/model/measurement.hpp"
#include "oitrack/model/projection.hpp"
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

  void initialize(const NavState& x0, const Mat15& P0, double t) override;

  /// Prediction (§III-C): the state by propagate_nominal, P ← Φ P Φᵀ + Q_d with
  /// Φ, Q_d linearised at the estimate and input at the start of the interval.
  /// dt = 0 does nothing; dt < 0, non-finite dt or input are refused (counted).
  void propagate(const ImuSample& u, double dt) override;

  bool predict_observation(int marker, int camera, Vec2* y, Mat2x15* H) const override;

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
  CorrectionResult correct(const MarkerObs* obs, int n) override;

  // --- Online calibration (online_calibration.hpp) ---------------------------

  bool enable_calibration(const OnlineCalibrationOptions& o) override {
    aug_ = o.any();
    cal_ = CalibrationBlock{};
    cal_.Pcc = o.prior();
    cal_walk_ = o.walk();
    td_prior_var_ = o.time_offset ? o.sigma_time_offset * o.sigma_time_offset : 0.0;
    return aug_;
  }
  const CalibrationBlock* calibration() const override { return aug_ ? &cal_ : nullptr; }
  void set_calibration(const CalibrationBlock& c) override {
    if (aug_) cal_ = c;
  }
  void set_exposure(double time_offset_used, const Vec3& gyro, const Vec3& gyro_mean) override {
    t_ins_ = time_offset_used;
    gyro_ctx_ = gyro;
    gyro_mean_ctx_ = gyro_mean;
  }
  bool predict_observation_aug(int marker, int camera, Vec2* y, Mat2x19* H) const override;

  /// Options of the iterated correction (see correct()).
  struct Iterations {
    int max_iterations = 1;                        // 1: the plain EKF update
    double trigger_angle = 1.0 * 3.14159265358979 / 180.0;  // rad of attitude change
    double trigger_position = 0.01;                // m
  };
  void set_iterations(const Iterations& it) { iter_ = it; }
  void set_iterated(bool on) override { iter_.max_iterations = on ? kIteratedPasses : 1; }
  void set_pixel_noise(double px) override {
    cfg_.pixel_noise = px;
    r_pixel_ = px * px;
  }
  static constexpr int kIteratedPasses = 5;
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
                   Mat2xC* Hc = nullptr) const;

  /// correct() with the augmentation: the dense sequential rows of
  /// AugmentedBatch on the joint covariance (one pass: the iterated form is
  /// not used here), then x̂ ← x̂ ⊕ c_x, ĉ ← ĉ + c_c.
  CorrectionResult correct_augmented(const MarkerObs* obs, int n);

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
    const PhiBlocks F = Model::transition(lin).blocks();
    Kernels::phi_p_phit(cov().data(), F, &Pn);
    Model::add_noise(lin, noise_config(u, dt), UpperSink{&Pn});
    // Online calibration: P_xc ← Φ P_xc with the same Φ (online_calibration.hpp).
    const bool pxc_ok = !aug_ || phi_apply<kCalDim>(F, cal_.Pxc.data(), pxc_next_.data());
    return Kernels::store_upper_symmetric(Pn, spare().data()) && x->finite() && pxc_ok;
  }
#if OITRACK_X86_DISPATCH
  /// The whole step compiled for AVX2 + FMA (the 3×3 and state arithmetic
  /// around the kernels gains ≈ 10 % from FMA contraction). clang 14's
  /// flatten inlines only the direct calls, so the models' per-step functions
  /// (linearize, transition, add_noise, SkewExp) are always_inline: out of
  /// line they ran as baseline-ISA code without FMA.
  OITRACK_TARGET_AVX2 __attribute__((flatten, noinline)) bool propagate_avx2(const ImuSample& u, double dt,
                                                                             NavState* x) {
    return propagate_step<simd::Avx2Kernels>(u, dt, x);
  }
#endif

  /// Final checks and commit of an update: the corrected state x_new and the
  /// covariance in spare() (or refusal of the whole batch).
  CorrectionResult commit(CorrectionResult res, bool ok, const NavState& x_new, double nis, int dof);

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
  double td_prior_var_ = 0.0;      // σ² of t_d's prior (0: not estimated)
  double t_ins_ = 0.0;             // t̂_d with which the frame being corrected was placed
  Vec3 gyro_ctx_ = Vec3::Zero();   // gyro held over the interval ending at it
  Vec3 gyro_mean_ctx_ = Vec3::Zero();  // its mean over the camera period before it
};

}  // namespace kalman
}  // namespace oitrack
