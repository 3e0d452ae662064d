#pragma once
// Gravity in the camera frame from a recording at rest: the G of (10) (the
// paper's CG = R(WCq)·WG (3)), needed by the filter when the rig file has no
// "gravity". At rest the model (9)–(13) gives v̇ = 0 = G + R(q)(a_m − a_b), so
//
//     G = −R(q̄)·(ā_m − a_b)
//
// with q̄ the optical attitude (markers identified and the pose refined on
// the reprojection error) and ā_m the mean specific force. The accelerometer
// bias a_b is not observable at rest; pass it if known (sensor-unit
// calibration, a previous run), otherwise it is an error of |a_b| in G.
//
// Refuses (oitrack::Error with what to fix) when the unit was not at rest
// (gyro or accelerometer scatter beyond the rig's noise figures, or the
// optical pose moving), when too few frames were identified, or when |G| is
// not that of gravity.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "oitrack/error.hpp"
#include "oitrack/model/measurement.hpp"
#include "oitrack/model/rig.hpp"
#include "oitrack/optical/identification.hpp"

namespace oitrack {

struct GravityOptions {
  IdentifyOptions identify;          // for the unlabeled blobs
  double pixel_noise = 0.0;          // px; 0: the rig's camera.pixel_noise
  Vec3 accel_bias_B = Vec3::Zero();  // known accelerometer bias, subtracted
  double noise_factor = 4.0;         // allowed IMU scatter: factor × the rig's per-sample σ (ξ·√rate)
  double pose_factor = 4.0;          // allowed optical scatter: factor × the pose's own σ
  double min_duration_s = 0.5;       // the rest period must be at least this long
  int min_frames = 5;                // identified camera frames needed
  double min_norm = 9.0, max_norm = 10.6;  // m/s², as rig-file.md's check
};

struct GravityEstimate {
  Vec3 gravity_C = Vec3::Zero();   // G in C, m/s²
  Quat q = Quat::Identity();       // mean optical attitude, body → C
  Vec3 p = Vec3::Zero();           // mean optical position, m
  Vec3 mean_accel_B = Vec3::Zero();
  Vec3 mean_gyro_B = Vec3::Zero();  // at rest: the gyro bias
  double gyro_std = 0.0, accel_std = 0.0;       // largest per-axis sample std
  double gyro_limit = 0.0, accel_limit = 0.0;   // the thresholds used
  int frames_used = 0, imu_used = 0;
  double duration = 0.0;  // s
};

namespace detail {

inline std::string fmt_g(double x) {
  char b[48];
  std::snprintf(b, sizeof b, "%.4g", x);
  return b;
}

inline double max_axis_std(const std::vector<Vec3>& v, Vec3* mean) {
  Vec3 m = Vec3::Zero();
  for (const Vec3& x : v) m += x;
  m /= static_cast<double>(v.size());
  Vec3 var = Vec3::Zero();
  for (const Vec3& x : v) var += (x - m).cwiseAbs2();
  var /= std::max<double>(1.0, static_cast<double>(v.size()) - 1.0);
  if (mean) *mean = m;
  return std::sqrt(var.maxCoeff());
}

/// Chordal mean of attitudes (all in one hemisphere of the first).
inline Quat mean_attitude(const std::vector<Quat>& qs) {
  Vec4 acc = Vec4::Zero();
  for (const Quat& q : qs) acc += (q.coeffs().dot(qs.front().coeffs()) < 0.0 ? -1.0 : 1.0) * q.coeffs();
  Quat m;
  m.coeffs() = acc.normalized();
  return m;
}

}  // namespace detail

/// Estimates G in C from IMU samples and camera frames recorded at rest (see
/// the top of this file). Throws Error naming the fault.
inline GravityEstimate estimate_gravity_detailed(const Rig& rig, const std::vector<ImuSample>& imu,
                                                 const std::vector<BlobSet>& frames, const GravityOptions& opt = {}) {
  using detail::fmt_g;
  GravityEstimate est;
  const double sigma = opt.pixel_noise > 0.0 ? opt.pixel_noise : rig.camera.pixel_noise;
  OITRACK_CHECK(!imu.empty(), "estimate_gravity: no IMU samples; record the sensor unit at rest for a few seconds.");
  OITRACK_CHECK(!frames.empty(), "estimate_gravity: no camera frames; the markers must be in view of the cameras.");

  // Optical attitude of every identified frame.
  std::vector<Quat> qs;
  std::vector<Vec3> ps;
  std::vector<Mat6> covs;
  double t0 = std::numeric_limits<double>::infinity(), t1 = -t0;
  for (const BlobSet& f : frames) {
    const Identification id = identify_markers(rig, f, sigma, opt.identify);
    if (!id.ok) continue;
    qs.push_back(id.q);
    ps.push_back(id.p);
    covs.push_back(id.cov);
    t0 = std::min(t0, f.t);
    t1 = std::max(t1, f.t);
  }
  est.frames_used = static_cast<int>(qs.size());
  if (est.frames_used < opt.min_frames)
    throw Error("estimate_gravity: only " + std::to_string(est.frames_used) + " of " + std::to_string(frames.size()) +
                " camera frames show the markers identifiably (need " + std::to_string(opt.min_frames) +
                "); keep all markers in view of both cameras while at rest.");

  // IMU samples over the identified span.
  std::vector<Vec3> gy, ac;
  const double half = 0.5 / std::max(rig.imu.rate_hz, 1.0);
  for (const ImuSample& s : imu) {
    if (s.t < t0 - half || s.t > t1 + half) continue;
    gy.push_back(s.gyro);
    ac.push_back(s.accel);
  }
  est.imu_used = static_cast<int>(gy.size());
  est.duration = t1 - t0;
  if (est.duration < opt.min_duration_s)
    throw Error("estimate_gravity: the identified camera frames span " + fmt_g(est.duration) + " s; record at least " +
                fmt_g(opt.min_duration_s) + " s with the sensor unit still and the markers in view.");
  OITRACK_CHECK(gy.size() >= 10, "estimate_gravity: only " + std::to_string(gy.size()) +
                                     " IMU samples fall within the identified camera frames; are the IMU and camera "
                                     "timestamps on the same clock?");

  // Stillness: scatter of the IMU against its white noise (σ = ξ·√rate per sample, plus quantisation).
  double rate = rig.imu.rate_hz;
  if (imu.size() > 2 && imu.back().t > imu.front().t)
    rate = static_cast<double>(imu.size() - 1) / (imu.back().t - imu.front().t);
  const double sg = std::hypot(rig.imu.gyro_noise * std::sqrt(rate), rig.imu.gyro_scale / std::sqrt(12.0));
  const double sa = std::hypot(rig.imu.accel_noise * std::sqrt(rate), rig.imu.accel_scale / std::sqrt(12.0));
  est.gyro_limit = opt.noise_factor * sg + 2e-3;  // + 0.1 °/s for bias drift over the period
  est.accel_limit = opt.noise_factor * sa + 0.02;
  est.gyro_std = detail::max_axis_std(gy, &est.mean_gyro_B);
  est.accel_std = detail::max_axis_std(ac, &est.mean_accel_B);
  if (est.gyro_std > est.gyro_limit)
    throw Error("estimate_gravity: the sensor unit was not at rest: the gyro scatters by " + fmt_g(est.gyro_std) +
                " rad/s (limit " + fmt_g(est.gyro_limit) + " rad/s from imu.gyro_noise); hold it still (on a table) while recording.");
  if (est.accel_std > est.accel_limit)
    throw Error("estimate_gravity: the sensor unit was not at rest: the accelerometer scatters by " +
                fmt_g(est.accel_std) + " m/s² (limit " + fmt_g(est.accel_limit) +
                " m/s² from imu.accel_noise); hold it still (on a table) while recording.");

  // Stillness of the optical pose against its own covariance.
  est.q = detail::mean_attitude(qs);
  for (const Vec3& p : ps) est.p += p;
  est.p /= static_cast<double>(ps.size());
  double worst_p = 0.0, worst_q = 0.0;
  for (std::size_t k = 0; k < qs.size(); ++k) {
    const Vec3 dp = ps[k] - est.p;
    const Vec3 dq = quat_to_rotvec(qs[k] * est.q.conjugate());
    const Mat3 Cp = covs[k].topLeftCorner<3, 3>() + Mat3::Identity() * 1e-8;  // + (0.1 mm)²
    const Mat3 Cq = covs[k].bottomRightCorner<3, 3>() + Mat3::Identity() * 1e-8;
    worst_p = std::max(worst_p, std::sqrt(dp.dot(Cp.ldlt().solve(dp)) / 3.0));
    worst_q = std::max(worst_q, std::sqrt(dq.dot(Cq.ldlt().solve(dq)) / 3.0));
  }
  if (worst_p > opt.pose_factor || worst_q > opt.pose_factor)
    throw Error("estimate_gravity: the sensor unit was not at rest: its optical pose moves by " +
                fmt_g(std::max(worst_p, worst_q)) + " standard deviations (limit " + fmt_g(opt.pose_factor) +
                "); hold it still while recording.");

  est.gravity_C = -(est.q * (est.mean_accel_B - opt.accel_bias_B));
  const double n = est.gravity_C.norm();
  if (!(n >= opt.min_norm && n <= opt.max_norm))
    throw Error("estimate_gravity: the mean specific force is " + fmt_g(n) + " m/s², not gravity (" +
                fmt_g(opt.min_norm) + "–" + fmt_g(opt.max_norm) + "); check imu.accel_scale and the accelerometer bias.");
  return est;
}

/// G in camera 0's frame (m/s², pointing to the ground) from a recording at rest.
inline Vec3 estimate_gravity(const Rig& rig, const std::vector<ImuSample>& imu, const std::vector<BlobSet>& frames,
                             const GravityOptions& opt = {}) {
  return estimate_gravity_detailed(rig, imu, frames, opt).gravity_C;
}

}  // namespace oitrack
