// The trajectory through recorded poses (sim/sampled_trajectory.hpp).
#include "oitrack/sim/sampled_trajectory.hpp"

#include <algorithm>
#include <limits>
#include <string>
#include <utility>

#include "oitrack/error.hpp"

namespace oitrack::sim {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

TruthSample nan_sample(double t) {
  TruthSample r;
  r.t = t;
  r.p = r.v = r.a = r.w_body = r.alpha_body = Vec3::Constant(kNaN);
  r.q = Quat(kNaN, kNaN, kNaN, kNaN);
  return r;
}

}  // namespace

SampledTrajectory::SampledTrajectory(std::vector<double> t, std::vector<Vec3> p, std::vector<Quat> q)
    : t_(std::move(t)), p_(std::move(p)), q_(std::move(q)) {
  OITRACK_CHECK(t_.size() >= 2, "sampled trajectory: needs at least 2 samples.");
  OITRACK_CHECK(p_.size() == t_.size() && q_.size() == t_.size(),
                "sampled trajectory: t, p and q must have the same length.");
  for (std::size_t i = 1; i < t_.size(); ++i)
    OITRACK_CHECK(t_[i] > t_[i - 1],
                  "sampled trajectory: timestamps must increase strictly (sample " + std::to_string(i) + ").");
  const std::size_t n = t_.size();
  for (std::size_t i = 0; i < n; ++i) {
    if (!q_[i].coeffs().allFinite() || q_[i].norm() < 1e-9) {
      q_[i].coeffs().setConstant(kNaN);
    } else {
      q_[i].normalize();
      // Keep neighbours in one hemisphere so slerp takes the short way.
      if (i > 0 && q_[i - 1].coeffs().allFinite() && q_[i - 1].dot(q_[i]) < 0.0) q_[i].coeffs() = -q_[i].coeffs();
    }
  }
  m_.assign(n, Vec3::Constant(kNaN));
  for (std::size_t i = 0; i < n; ++i) {
    if (!p_[i].allFinite()) continue;
    const bool lo = i > 0 && p_[i - 1].allFinite(), hi = i + 1 < n && p_[i + 1].allFinite();
    if (lo && hi) {
      const double h0 = t_[i] - t_[i - 1], h1 = t_[i + 1] - t_[i];
      const Vec3 d0 = (p_[i] - p_[i - 1]) / h0, d1 = (p_[i + 1] - p_[i]) / h1;
      m_[i] = (d0 * h1 + d1 * h0) / (h0 + h1);  // exact for quadratics
    } else if (hi) {
      m_[i] = (p_[i + 1] - p_[i]) / (t_[i + 1] - t_[i]);
    } else if (lo) {
      m_[i] = (p_[i] - p_[i - 1]) / (t_[i] - t_[i - 1]);
    }
  }
}

TruthSample SampledTrajectory::at(double t) const {
  TruthSample r;
  r.t = t;
  const std::size_t n = t_.size();
  if (!(t >= t_.front() && t <= t_.back())) return nan_sample(t);
  std::size_t i = static_cast<std::size_t>(std::upper_bound(t_.begin(), t_.end(), t) - t_.begin());
  i = i == 0 ? 0 : i - 1;
  if (i >= n - 1) i = n - 2;
  const double h = t_[i + 1] - t_[i];
  const double tau = (t - t_[i]) / h;
  const Vec3 &p0 = p_[i], &p1 = p_[i + 1], &m0 = m_[i], &m1 = m_[i + 1];
  // Cubic Hermite basis and its first two derivatives in τ.
  const double t2 = tau * tau, t3 = t2 * tau;
  const double h00 = 2 * t3 - 3 * t2 + 1, h10 = t3 - 2 * t2 + tau, h01 = -2 * t3 + 3 * t2, h11 = t3 - t2;
  const double d00 = 6 * t2 - 6 * tau, d10 = 3 * t2 - 4 * tau + 1, d01 = -6 * t2 + 6 * tau, d11 = 3 * t2 - 2 * tau;
  const double e00 = 12 * tau - 6, e10 = 6 * tau - 4, e01 = -12 * tau + 6, e11 = 6 * tau - 2;
  r.p = h00 * p0 + h10 * h * m0 + h01 * p1 + h11 * h * m1;
  r.v = (d00 * p0 + d10 * h * m0 + d01 * p1 + d11 * h * m1) / h;
  r.a = (e00 * p0 + e10 * h * m0 + e01 * p1 + e11 * h * m1) / (h * h);
  const Quat &q0 = q_[i], &q1 = q_[i + 1];
  const Vec3 phi = (q0.coeffs().allFinite() && q1.coeffs().allFinite()) ? quat_to_rotvec(q0.conjugate() * q1)
                                                                       : Vec3::Constant(kNaN);
  r.q = phi.allFinite() ? (q0 * rotvec_to_quat(tau * phi)).normalized() : Quat(kNaN, kNaN, kNaN, kNaN);
  r.w_body = phi / h;
  r.alpha_body = phi.allFinite() ? Vec3::Zero() : Vec3::Constant(kNaN);
  if (!r.finite()) return nan_sample(t);
  return r;
}

TruthSample SampledTrajectory::sample(std::size_t i) const {
  TruthSample r;
  r.t = t_[i];
  r.p = p_[i];
  r.v = m_[i];
  r.q = q_[i];
  r.a.setConstant(kNaN);
  r.w_body.setConstant(kNaN);
  r.alpha_body.setConstant(kNaN);
  return r;
}

}  // namespace oitrack::sim
