#pragma once
// A test of the track's attitude by its own corrections: does the filter
// keep turning the pose the same way, further than its covariance says a
// consistent filter's corrections would?
//
// A small, flat layout barely shows its tilt in the blobs, and a track that
// started off (a noisy first frame, a reflection taken for a marker, a
// camera stamp offset not yet calibrated) can settle degrees off with an
// attitude σ of a fraction of a degree: the IMU's share of P shrinks while
// the state is wrong, and the blobs pull it back frame after frame by a
// little. Those frames' innovations, spread over all 2n degrees of freedom,
// pass the NIS tests; their pull on the attitude does not.
//
// In a consistent filter the corrections δx_k = K_k ν_k are white with
// covariance K_k S_k K_kᵀ = P⁻_k − P⁺_k. So with forgetting (weights
// w_k = e^{−(t − t_k)/τ}) the attitude part
//   s = Σ w_k δθ_k  ~  N(0, C),  C = Σ w_k² (P⁻_k − P⁺_k)_θθ,
// with δθ the rotation vector of q⁺ q⁻* in C (a fixed frame: the sum means
// something), and d² = sᵀC⁻¹s is χ²(3). A track that keeps being pulled one
// way fails it.
#include <cmath>
#include <limits>

#include <Eigen/Cholesky>

#include "oitrack/model/geometry.hpp"

namespace oitrack {

/// Part of the track's rolled-back status.
struct AttitudeDrift {
  static constexpr double kTau = 3.0;  // s of memory: the slow pull of a few degrees over a few seconds
  Vec3 s = Vec3::Zero();  // Σ w δθ, rad
  Mat3 C = Mat3::Zero();  // Σ w² ΔP_θθ, rad²
  double t = -std::numeric_limits<double>::infinity();  // the last correction's exposure
  bool excess = false;  // failing (the tracker's hysteresis)

  void clear() { *this = AttitudeDrift{}; }

  void push(const Vec3& dtheta, const Mat3& dP, double t_frame) {
    const double age = t_frame > t && std::isfinite(t) ? t_frame - t : 0.0;
    const double f = std::exp(-age / kTau);
    s = f * s + dtheta;
    C = f * f * C + 0.5 * (dP + dP.transpose());
    if (t_frame > t) t = t_frame;
  }

  /// sᵀC⁻¹s (0 while C is not positive definite).
  double d2() const {
    const Eigen::LDLT<Mat3> ldlt(C);
    if (ldlt.info() != Eigen::Success || !(ldlt.vectorD().minCoeff() > 0.0)) return 0.0;
    const double d = s.dot(ldlt.solve(s));
    return std::isfinite(d) ? d : 0.0;
  }
};

}  // namespace oitrack
