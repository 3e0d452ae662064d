#pragma once
// The paper's comparison (§IV-A): optical tracking alone. Each CAMERA frame's
// associated marker images are triangulated (Hartley & Zisserman, every marker
// seen in ≥ 2 cameras) and the body pose is fitted to the 3D markers by
// Umeyama's absolute orientation (fit_pose); the pose is held until the next
// frame. propagate() only advances time: the IMU is not used at all.
//
// Error definition (for error() / NEES and the covariance):
//   δe = [p̂ − p, v̂ − v, φ, â_b − a_b, ω̂_b − ω_b],  q̂ = exp(φ/2) ∗ q  (φ in C),
// so H = ∂ŷ/∂δe of marker i in camera c is J_π · R_c · [I, 0, −[R(q̂)Bm_i]×, 0, 0].
// The pose block of P is σ²(ΣHᵀH)⁻¹ of the fitted pose over the observations
// used, the velocity (a finite difference of the last two fits) gets twice the
// position covariance over the frame interval squared, and the biases (not
// estimated) keep their initial variance.
#include <array>
#include <cmath>

#include "oitrack/error.hpp"
#include "oitrack/filter/estimator.hpp"
#include "oitrack/model/projection.hpp"
#include "oitrack/model/rig.hpp"

namespace oitrack {

class OpticalOnly final : public Estimator {
 public:
  OpticalOnly(const Rig& rig, const FilterConfig& cfg) : rig_(rig), cfg_(cfg) {
    OITRACK_CHECK(rig.n_cameras() >= 2, "OpticalOnly: the rig needs at least two cameras to triangulate.");
    OITRACK_CHECK(rig.n_markers() >= 3, "OpticalOnly: the rig needs at least three markers for a pose.");
  }

  EstimatorKind kind() const override { return EstimatorKind::OpticalOnly; }

  void initialize(const NavState& x0, const Mat15& P0, double t) override {
    x_ = x0;
    P_ = P0;
    t_ = t;
    t_fit_ = t;
    have_fit_ = true;
  }

  void propagate(const ImuSample& /*u*/, double dt) override {
    if (dt > 0.0) t_ += dt;
  }

  bool predict_observation(int marker, int camera, Vec2* y, Mat2x15* H) const override {
    if (marker < 0 || marker >= rig_.n_markers() || camera < 0 || camera >= rig_.n_cameras()) return false;
    const Vec3 rm = x_.q * rig_.markers[static_cast<std::size_t>(marker)];
    Mat23 JR;
    if (!project_point(rig_.cameras[static_cast<std::size_t>(camera)], rig_.extrinsics[static_cast<std::size_t>(camera)],
                       x_.p + rm, y, H ? &JR : nullptr))
      return false;
    if (H) {
      H->setZero();
      H->block<2, 3>(0, kP) = JR;
      H->block<2, 3>(0, kQ) = -JR * skew(rm);
    }
    return true;
  }

  /// Triangulates every marker seen in ≥ 2 cameras and fits the pose to them.
  CorrectionResult correct(const MarkerObs* obs, int n) override;
  void set_pixel_noise(double px) override { cfg_.pixel_noise = px; }

  const NavState& state() const override { return x_; }
  const Mat15& covariance() const override { return P_; }
  double time() const override { return t_; }

  void restore(const NavState& x, const Mat15& P, double t) override {
    x_ = x;
    P_ = P;
    // The held fit is as old as the restored state's last correction; without
    // a record of it, keep the finite-difference base at the restored time.
    if (t < t_fit_) t_fit_ = t;
    t_ = t;
  }

  Vec15 error(const NavState& truth) const override { return error_between(x_, truth); }
  /// Its error definition: q̂ = exp(φ/2) ∗ q (φ in C, full angle), the rest additive.
  static Vec15 error_between(const NavState& est, const NavState& truth) {
    Vec15 e;
    e.segment<3>(kP) = est.p - truth.p;
    e.segment<3>(kV) = est.v - truth.v;
    e.segment<3>(kQ) = quat_to_rotvec(est.q * truth.q.conjugate());
    e.segment<3>(kBA) = est.ba - truth.ba;
    e.segment<3>(kBW) = est.bw - truth.bw;
    return e;
  }

 private:
  Rig rig_;
  FilterConfig cfg_;
  NavState x_;
  Mat15 P_ = Mat15::Identity();
  double t_ = 0.0;
  double t_fit_ = 0.0;
  bool have_fit_ = false;
};

}  // namespace oitrack
