#pragma once
// Online calibration by state augmentation (as OpenVINS estimates its
// camera-IMU time offset and extrinsics): the 15 navigation errors δe of the
// marker filters are joined by c = [t_d, b] ∈ ℝ⁴,
//   t_d  the camera time offset beyond the rig's `camera.time_offset`: a
//        CAMERA frame stamped t_s was exposed at t_s − t_d;
//   b    the marker offset in B: the markers sit at Bm_i + b in the IMU's
//        frame, i.e. the IMU is −b from where the rig file puts it.
// Both are constants with a small random walk (so they can follow a slow
// drift and P_cc never becomes singular); their errors e_c = ĉ − c are
// additive and do not enter the error dynamics (34)–(35), so
//   Φ_aug = diag(Φ, I),  Q_aug = diag(Q_d, q_c Δt):
//   P_xc ← Φ P_xc,  P_cc ← P_cc + q_c Δt.
//
// Output (14)–(17) with the augmentation. A frame is applied at
// τ = t_s − t̂_ins (t̂_ins: the estimate when the frame arrived, fixed so the
// history stays ordered); with t̂ the current estimate and
// ṁ = v̂ + ω̂_C × R(q̂)(Bm + b̂) (ω̂_C = R(q̂)(ω_m − ω̂_b)),
//   m̂ = p̂ + R(q̂)(Bm + b̂) + (t̂_ins − t̂) ṁ,
//   y = π_c(m(t_s − t_d)) ≈ π_c(m(τ) + (t̂_ins − t_d) ṁ)
// so, with E = y_m − ŷ ≈ −H δe as in riekf.hpp,
//   H_td = −J_π,c R_c ṁ,   H_b = J_π,c R_c R(q̂).
// The lever b is observable only when the tool rotates (without rotation it
// is a shift of p), t_d only when it moves. ṁ is the estimate's: at rest its
// noise would teach the filter a t_d never seen, so H_td = 0 for a pair whose
// image moves, by what of ṁ is known to be real (v̂ only beyond 3σ of zero,
// the rotation by the gyro's mean over the camera period: a vibration the
// IMU reads need not move the images), less than kTdMinShift σ_px over t_d's
// prior σ.
#include <cmath>

#include <Eigen/Core>

#include "oitrack/filter/state.hpp"

namespace oitrack {

constexpr int kCalDim = 4;             // [t_d, b_x, b_y, b_z]
constexpr double kTdMinShift = 0.5;    // see above
constexpr int kCalT = 0, kCalB = 1;    // offsets inside c
constexpr int kAugDim = kErrDim + kCalDim;
using VecC = Eigen::Matrix<double, kCalDim, 1>;
using MatC = Eigen::Matrix<double, kCalDim, kCalDim>;
// Row-major: phi_apply (phi_blocks.hpp) propagates its rows kCalDim wide.
using Mat15xC = Eigen::Matrix<double, kErrDim, kCalDim, Eigen::RowMajor>;
using Mat2xC = Eigen::Matrix<double, 2, kCalDim>;
using Vec19 = Eigen::Matrix<double, kAugDim, 1>;
using Mat19 = Eigen::Matrix<double, kAugDim, kAugDim>;
using Mat2x19 = Eigen::Matrix<double, 2, kAugDim>;
using Row19 = Eigen::Matrix<double, 1, kAugDim>;

/// Which calibration states the filter estimates, and their priors.
struct OnlineCalibrationOptions {
  bool time_offset = true;     // observable whenever the tool moves
  bool imu_position = false;   // observable only under rotation: off unless asked
  double sigma_time_offset = 0.01;   // s, prior σ of t_d
  double sigma_imu_position = 0.02;  // m, prior σ of each axis of b
  double time_offset_walk = 1e-5;    // s/√s
  double imu_position_walk = 1e-6;   // m/√s
  bool any() const { return time_offset || imu_position; }

  /// The prior covariance of c (a state switched off has zero variance and
  /// never moves).
  MatC prior() const {
    MatC P = MatC::Zero();
    if (time_offset) P(kCalT, kCalT) = sigma_time_offset * sigma_time_offset;
    if (imu_position)
      for (int k = 0; k < 3; ++k) P(kCalB + k, kCalB + k) = sigma_imu_position * sigma_imu_position;
    return P;
  }
  /// Random-walk intensity per second on the diagonal of P_cc.
  VecC walk() const {
    VecC q = VecC::Zero();
    if (time_offset) q[kCalT] = time_offset_walk * time_offset_walk;
    if (imu_position) q.segment<3>(kCalB).setConstant(imu_position_walk * imu_position_walk);
    return q;
  }
};

/// The calibration part of the augmented state: estimate, covariance and
/// cross-covariance with δe (in the estimator's own error definition).
struct CalibrationBlock {
  VecC c = VecC::Zero();
  Mat15xC Pxc = Mat15xC::Zero();
  MatC Pcc = MatC::Zero();

  double time_offset() const { return c[kCalT]; }
  Vec3 marker_offset() const { return c.segment<3>(kCalB); }
  VecC sigma() const { return Pcc.diagonal().cwiseMax(0.0).cwiseSqrt(); }
  bool finite() const { return c.allFinite() && Pxc.allFinite() && Pcc.allFinite(); }

  Mat19 joint(const Mat15& Pxx) const {
    Mat19 P;
    P.topLeftCorner<kErrDim, kErrDim>() = Pxx;
    P.topRightCorner<kErrDim, kCalDim>() = Pxc;
    P.bottomLeftCorner<kCalDim, kErrDim>() = Pxc.transpose();
    P.bottomRightCorner<kCalDim, kCalDim>() = Pcc;
    return P;
  }
  void split(const Mat19& P, Mat15* Pxx) {
    *Pxx = P.topLeftCorner<kErrDim, kErrDim>();
    Pxc = P.topRightCorner<kErrDim, kCalDim>();
    Pcc = P.bottomRightCorner<kCalDim, kCalDim>();
  }
};

}  // namespace oitrack
