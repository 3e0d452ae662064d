#pragma once
// A trajectory through recorded poses (BROAD's optical ground truth; see
// trajectory.hpp for the parametric ones). Bodies in
// cpp/src/sim/sampled_trajectory.cpp.
#include <cstddef>
#include <memory>
#include <utility>
#include <vector>

#include "oitrack/model/geometry.hpp"
#include "oitrack/sim/trajectory.hpp"

namespace oitrack::sim {

/// Timestamped poses (t strictly increasing; p and q may hold NaN where the
/// optical tracking lost the body). Position: cubic Hermite through the
/// samples with three-point finite-difference tangents (one-sided next to a
/// gap or an end), so v is continuous and a piecewise linear. Attitude: slerp
/// between neighbours, so ω_B is constant on each interval and α = 0. A time
/// outside the samples or in an interval that touches a NaN gives a
/// non-finite sample (check TruthSample::finite()).
class SampledTrajectory : public Trajectory {
 public:
  /// Throws Error for fewer than 2 samples, unequal lengths or times that
  /// do not increase strictly.
  SampledTrajectory(std::vector<double> t, std::vector<Vec3> p, std::vector<Quat> q);

  TruthSample at(double t) const override;

  /// The samples' own pose (NaN where missing) and finite-difference
  /// velocity: the ground truth at the sample instants.
  TruthSample sample(std::size_t i) const;
  std::size_t size() const { return t_.size(); }
  const std::vector<double>& times() const { return t_; }

 private:
  std::vector<double> t_;
  std::vector<Vec3> p_;
  std::vector<Quat> q_;
  std::vector<Vec3> m_;  // tangents dp/dt at the samples
};

inline std::unique_ptr<SampledTrajectory> make_sampled(std::vector<double> t, std::vector<Vec3> p,
                                                       std::vector<Quat> q) {
  return std::make_unique<SampledTrajectory>(std::move(t), std::move(p), std::move(q));
}

}  // namespace oitrack::sim
