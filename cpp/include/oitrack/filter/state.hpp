#pragma once
// The state x = [p, v, q, a_b, ω_b] ∈ ℝ¹⁶ of (9)–(13) and its 15-dim error.
#include "oitrack/model/geometry.hpp"

namespace oitrack {

constexpr int kErrDim = 15;
using Vec15 = Eigen::Matrix<double, 15, 1>;
using Mat15 = Eigen::Matrix<double, 15, 15>;
using Mat2x15 = Eigen::Matrix<double, 2, 15>;
using Mat3x15 = Eigen::Matrix<double, 3, 15>;

// Error-state blocks, in the order of the paper's δe = [e_p, e_v, δ, e_a, e_ω].
constexpr int kP = 0, kV = 3, kQ = 6, kBA = 9, kBW = 12;

struct NavState {
  Vec3 p = Vec3::Zero();       // C p: IMU origin in camera 0's frame, m
  Vec3 v = Vec3::Zero();       // C v, m/s
  Quat q = Quat::Identity();   // BC q: body → camera
  Vec3 ba = Vec3::Zero();      // B a_b, m/s²
  Vec3 bw = Vec3::Zero();      // B ω_b, rad/s
  bool finite() const {
    return p.allFinite() && v.allFinite() && q.coeffs().allFinite() && ba.allFinite() && bw.allFinite();
  }
};

}  // namespace oitrack
