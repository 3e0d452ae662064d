#pragma once
// The blobs' noise as the tracking innovations show it, against the rig's
// camera.pixel_noise ξy. That figure is a tuning parameter (detection noise
// plus calibration error, rig-file.md), and a user's guess is often low:
// blobs 1.4 × noisier than it fail the NIS test over ten frames at once,
// and every pose is INVALID while each is within its (understated) σ of
// the truth. The tracker therefore measures the factor k and runs the filter
// with R_d = k²ξy² I (41), k in [1, tolerance]: the poses' σ then says what
// the blobs really allow, and a mismatch beyond the tolerance still fails
// the NIS test, and so does a measured k significantly beyond it (excess):
// the ten-frame test alone, at the wider R, fails only now and then. k is
// never below 1: the rig's figure is a floor.
#include <algorithm>
#include <cmath>
#include <limits>

namespace oitrack {

struct BlobNoise {
  // The frames' NIS at the rig's R: each frame's NIS, taken with R = k²ξy²,
  // times the k² in use then (exact when the innovation covariance is R's
  // alone; with the state's share in it, an underestimate, so k approaches
  // its value from below and is a fixed point where the NIS is consistent).
  double nis = 0.0;
  double dof = 0.0;  // their degrees of freedom; both weighed e^{−age/τ}
  double t = std::numeric_limits<double>::quiet_NaN();  // the last frame's exposure
  double k2 = 1.0;   // the variance factor in use, in [1, tolerance²]
  bool excess = false;  // k beyond the tolerance (a one-sided test at 4σ of the mean NIS; out again at 2σ)

  /// Frames enough for a measured factor (about five of two cameras' three markers).
  static constexpr double kMinDof = 60.0;

  /// One tracking frame's NIS and dof (taken with the factor in use) at
  /// exposure t_frame; tolerance ≥ 1 bounds k (1: k stays 1).
  void push(double frame_nis, int frame_dof, double t_frame, double tau, double tolerance) {
    if (frame_dof <= 0 || !(frame_nis >= 0.0) || !std::isfinite(frame_nis)) return;
    const double w = std::isfinite(t) && t_frame > t ? std::exp(-(t_frame - t) / tau) : 1.0;
    nis = w * nis + frame_nis * k2;
    dof = w * dof + frame_dof;
    if (!std::isfinite(t) || t_frame > t) t = t_frame;
    if (dof < kMinDof) return;
    const double tol2 = tolerance * tolerance;
    // Less two standard deviations of the mean (√(2/dof) per unit): blobs
    // as noisy as the rig says leave k at 1, not at its noise above 1.
    k2 = std::clamp(nis / dof - 2.0 * std::sqrt(2.0 / dof), 1.0, tol2);
    // Off at tolerance 1 (the rig's figure as it is): the ten-frame test then judges alone.
    excess = tolerance > 1.0 && nis / dof > tol2 * (1.0 + (excess ? 2.0 : 4.0) * std::sqrt(2.0 / dof));
  }
  /// The measured factor k (unbounded; NaN before any frame).
  double measured() const { return dof > 0.0 ? std::sqrt(nis / dof) : std::numeric_limits<double>::quiet_NaN(); }
  double factor() const { return std::sqrt(k2); }
};

}  // namespace oitrack
