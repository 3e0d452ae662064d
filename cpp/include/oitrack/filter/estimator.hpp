#pragma once
// The interface every estimator implements — the RIEKF of the paper and the
// baselines it is compared with (MEKF, indirect EKF, optical only) — so the
// tracker, oitrack-rt and oitrack.replay drive any of them the same way.
#include <cmath>
#include <string>

#include "oitrack/filter/online_calibration.hpp"
#include "oitrack/filter/state.hpp"
#include "oitrack/model/measurement.hpp"
#include "oitrack/model/rig.hpp"

namespace oitrack {

/// Noise figures of Q (26) and R_d (41), and the gravity vector in C.
struct FilterConfig {
  double accel_noise = 0.018;      // ξa
  double gyro_noise = 8.7e-4;      // ξω
  double accel_bias_walk = 1e-3;   // ξab
  double gyro_bias_walk = 1e-4;    // ξωb
  double pixel_noise = 0.5;        // ξy
  Vec3 gravity = Vec3(0.0, 9.81, 0.0);  // C G
  // Motion-dependent input noise for Q (26) (docs/model.md §14; the rig's
  // `imu.*_sensitivity_error`, ε): a relative error ε of the rate ω (scale
  // factor, misalignment) is nearly constant over the interval T between two
  // camera frames, so its angle there is ε|ω|T. White noise of density
  // ε|ω|√T has that variance after T, so ξ² grows by ε²|ω|²T for the gyro,
  // and by ε²|a|²T with the kinematic acceleration a = R f + g for the
  // accelerometer (the gravity part of a scale error is a slowly turning
  // offset the bias walk already covers).
  double gyro_sensitivity_error = 0.0;   // ε_ω
  double accel_sensitivity_error = 0.0;  // ε_a
  double sensitivity_horizon = 0.04;     // T, s: the camera period

  static FilterConfig from_rig(const Rig& rig) {
    FilterConfig c;
    c.accel_noise = rig.imu.accel_noise;
    c.gyro_noise = rig.imu.gyro_noise;
    c.accel_bias_walk = rig.imu.accel_bias_walk;
    c.gyro_bias_walk = rig.imu.gyro_bias_walk;
    c.pixel_noise = rig.camera.pixel_noise;
    c.gyro_sensitivity_error = rig.imu.gyro_sensitivity_error;
    c.accel_sensitivity_error = rig.imu.accel_sensitivity_error;
    c.sensitivity_horizon = 1.0 / rig.camera.rate_hz;
    if (rig.gravity) c.gravity = *rig.gravity;
    return c;
  }

  bool motion_dependent() const { return gyro_sensitivity_error > 0.0 || accel_sensitivity_error > 0.0; }

  /// The figures for one step of length dt with bias-corrected rate w and
  /// kinematic acceleration a (either frame: only their norms count). A
  /// shock sample (ImuSample::shock: an impact rings the sensor, and what it
  /// reads is not the tool's motion) is doubted as a whole over its own
  /// interval: ξa² grows by |a|²dt, so that one sample adds |a|dt to σ_v.
  FilterConfig in_motion(const Vec3& w, const Vec3& a, double dt, bool shock) const {
    FilterConfig c = *this;
    const double eg = gyro_sensitivity_error, ea = accel_sensitivity_error, T = sensitivity_horizon;
    c.gyro_noise = std::sqrt(gyro_noise * gyro_noise + eg * eg * w.squaredNorm() * T);
    c.accel_noise =
        std::sqrt(accel_noise * accel_noise + a.squaredNorm() * (ea * ea * T + (shock ? std::max(dt, 0.0) : 0.0)));
    return c;
  }
};

struct CorrectionResult {
  int used = 0;         // observations applied
  int rejected = 0;     // observations the estimator refused (behind a camera, …)
  double nis = 0.0;     // innovation Eᵀ S⁻¹ E of the batch
  int dof = 0;          // its degrees of freedom (2 per observation used)
  bool applied = false;
};

enum class EstimatorKind { RIEKF, MEKF, IndirectEKF, OpticalOnly };

inline const char* to_string(EstimatorKind k) {
  switch (k) {
    case EstimatorKind::RIEKF: return "riekf";
    case EstimatorKind::MEKF: return "mekf";
    case EstimatorKind::IndirectEKF: return "indirect";
    case EstimatorKind::OpticalOnly: return "optical";
  }
  return "?";
}

class Estimator {
 public:
  virtual ~Estimator() = default;
  virtual EstimatorKind kind() const = 0;

  /// Sets state, covariance (in this estimator's own error definition) and time.
  virtual void initialize(const NavState& x0, const Mat15& P0, double t) = 0;

  /// Integrates (9)–(13) and the Riccati equation over dt ≥ 0 with the input
  /// held at u. Advances time() by dt.
  virtual void propagate(const ImuSample& u, double dt) = 0;

  /// Predicted (distorted) image of marker i in camera c and H = ∂ŷ/∂δe
  /// (2×15, the usual sign: H = −C of the paper's (36)–(37)). False when the
  /// marker is at or behind that camera.
  virtual bool predict_observation(int marker, int camera, Vec2* y, Mat2x15* H) const = 0;

  /// Discrete correction with the given associated observations, all taken
  /// at time(). Applies the invariant group actions (29)–(33) (or the
  /// estimator's own). Never leaves a non-finite state.
  virtual CorrectionResult correct(const MarkerObs* obs, int n) = 0;

  virtual const NavState& state() const = 0;
  virtual const Mat15& covariance() const = 0;
  virtual double time() const = 0;
  /// Overwrites state, covariance and time (history re-propagation).
  virtual void restore(const NavState& x, const Mat15& P, double t) = 0;

  /// The estimation error δe of x̂ against a true state, in this estimator's
  /// own error definition (for NEES: δeᵀ P⁻¹ δe).
  virtual Vec15 error(const NavState& truth) const = 0;

  // --- Online calibration (online_calibration.hpp). Estimators without it
  // keep these defaults: enable_calibration() says false and nothing changes.

  /// Augments the state with the calibration states o switches on (prior
  /// from o); true when this estimator supports it and o switches any on.
  virtual bool enable_calibration(const OnlineCalibrationOptions& /*o*/) { return false; }
  /// The calibration block, or nullptr when the augmentation is off.
  virtual const CalibrationBlock* calibration() const { return nullptr; }
  /// Overwrites the calibration block (history re-propagation).
  virtual void set_calibration(const CalibrationBlock& /*c*/) {}
  /// The context of the next correction: the time offset estimate with which
  /// the frame was placed on the IMU's clock (t̂_ins), the gyro reading held
  /// over that interval (for the markers' velocity ṁ) and its mean over the
  /// camera period before it (the rotation known to be real).
  virtual void set_exposure(double /*time_offset_used*/, const Vec3& /*gyro*/, const Vec3& /*gyro_mean*/) {}
  /// Iterate the next corrections (Gauss–Newton: re-linearised at each
  /// iterate, with the prior) where the estimator can; off by default.
  virtual void set_iterated(bool /*on*/) {}
  /// The blobs' noise ξy for the next corrections, px (R_d (41); the tracker
  /// raises it to what the innovations show: blob_noise.hpp).
  virtual void set_pixel_noise(double px) = 0;
  /// predict_observation with the augmented rows H = ∂ŷ/∂[δe, e_c] (2×19).
  /// False when the augmentation is off or the marker is behind the camera.
  virtual bool predict_observation_aug(int /*marker*/, int /*camera*/, Vec2* /*y*/, Mat2x19* /*H*/) const {
    return false;
  }
};

}  // namespace oitrack
