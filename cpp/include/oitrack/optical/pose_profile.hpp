#pragma once
// A pose's covariance as wide as its blobs leave it.
//
// refine_pose's σ²(JᵀJ)⁻¹ is the Laplace approximation at the minimum of the
// reprojection cost: right where the cost is quadratic over the pose's
// uncertainty. A small, flat layout far away or under noisy blobs is not that
// case: its tilt is seen only through the markers' depth differences, and the
// cost rises far slower than the quadratic away from the minimum (a curved,
// flat valley). There one frame's pose can be 20° off with a σ of 2°, and a
// filter started on that prior holds the wrong tilt with confidence, trading
// it against the accelerometer bias (a rail gives no rotation to separate
// them) for the rest of the run.
//
// widen_to_profile measures it: along each principal axis u of the attitude
// block, the profile χ² (the least cost with the rotation about u held at t,
// the other five pose coordinates free) is found where it first rises by
// k² = 9 on either side; where that is farther than kσ the linearisation says
// (where the cost is flatter), that axis of the covariance is stretched to
// t/k. Where the cost is quadratic it returns the covariance unchanged.
#include "oitrack/model/measurement.hpp"
#include "oitrack/model/rig.hpp"
#include "oitrack/optical/identification.hpp"

namespace oitrack {

struct ProfileOptions {
  double k = 3.0;           // the interval matched: Δχ² = k² at kσ
  double max_angle = 1.0;   // rad: the profile is followed no farther (σ ≤ max_angle/k)
  int max_iterations = 6;   // Gauss–Newton iterations per profile point
};

/// The covariance `cov` (of [δp; θ], as PoseRefinement::cov) of the pose
/// (q, p), which must be refine_pose's minimum on obs[0 .. n) at pixel_noise,
/// widened along the attitude axes where the profile χ² is flatter than the
/// quadratic. Returns `cov` itself when the pose cannot be profiled.
Mat6 widen_to_profile(const Rig& rig, const MarkerObs* obs, int n, double pixel_noise, const Quat& q, const Vec3& p,
                      const Mat6& cov, const ProfileOptions& opt = {});

}  // namespace oitrack
