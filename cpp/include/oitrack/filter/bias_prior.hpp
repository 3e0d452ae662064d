#pragma once
// A test of the accelerometer bias estimate against its prior: is it still a
// bias, or has it absorbed a tilt?
//
// A track that settled degrees off in attitude (a small layout's poorly seen
// tilt, an early overconfident correction) sees gravity turned in the body:
// 9.81 sin 5° = 0.86 m/s² of specific force it cannot explain. The filter
// explains it by the accelerometer bias, the only state that can hold a
// constant specific force, and then its attitude σ shrinks while the pose is
// wrong. Its corrections are small and spread over many frames, so neither
// the NIS tests nor the attitude drift test (attitude_drift.hpp) need see it.
// The bias they leave behind is far outside its prior.
//
// The bias starts at 0 with covariance P₀ = σ₀²I (the rig's
// imu.accel_bias_sigma) and walks with ξ_ab. In a consistent filter the estimate
// b̂ = Σ δb_k has covariance P₀ + ξ²t·I − P_bb(t) ≤ (σ₀² + ξ²t)·I, so
//   d² = |b̂|² / (σ₀² + ξ²t)
// is at most χ²(3) in distribution (conservative: it ignores what P_bb has
// learnt). The test fails above χ²₃(1 − 10⁻⁵) and passes again below χ²₃(0.99),
// the attitude drift test's hysteresis.
#include <algorithm>
#include <cmath>

#include "oitrack/model/geometry.hpp"

namespace oitrack {

/// Part of the track's rolled-back status.
struct BiasPrior {
  double t0 = 0.0;      // when the bias was set to its prior
  double d2 = 0.0;      // the last update's statistic
  bool excess = false;  // failing (with hysteresis)

  void reset(double t) { *this = BiasPrior{t}; }

  /// ba: the estimate at t, m/s²; sigma0: its prior σ per axis, m/s²; walk:
  /// ξ_ab, m/s³/√Hz.
  void update(const Vec3& ba, double t, double sigma0, double walk, double enter, double leave) {
    const double var = sigma0 * sigma0 + walk * walk * std::max(t - t0, 0.0);
    const double d = var > 0.0 ? ba.squaredNorm() / var : 0.0;
    d2 = std::isfinite(d) ? d : 0.0;
    excess = excess ? d2 > leave : d2 > enter;
  }
};

}  // namespace oitrack
