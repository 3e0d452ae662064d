// Gravity and the accelerometer bias at rest (calibration/gravity.hpp).
#include "oitrack/calibration/gravity.hpp"

namespace oitrack {

GravityEstimate estimate_gravity_detailed(const Rig& rig, const std::vector<ImuSample>& imu,
                                          const std::vector<BlobSet>& frames, const GravityOptions& opt) {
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
  RestWindow w;
  w.reserve(imu.size());
  const double half = 0.5 / std::max(rig.imu.rate_hz, 1.0);
  for (const ImuSample& s : imu)
    if (s.t >= t0 - half && s.t <= t1 + half) w.push(s, std::numeric_limits<double>::infinity());
  est.imu_used = w.size();
  est.duration = t1 - t0;
  if (est.duration < opt.min_duration_s)
    throw Error("estimate_gravity: the identified camera frames span " + fmt_g(est.duration) + " s; record at least " +
                fmt_g(opt.min_duration_s) + " s with the sensor unit still and the markers in view.");
  OITRACK_CHECK(w.size() >= 10, "estimate_gravity: only " + std::to_string(w.size()) +
                                     " IMU samples fall within the identified camera frames; are the IMU and camera "
                                     "timestamps on the same clock?");

  // Stillness: scatter of the IMU against its white noise (σ = ξ·√rate per sample, plus quantisation).
  double rate = rig.imu.rate_hz;
  if (imu.size() > 2 && imu.back().t > imu.front().t)
    rate = static_cast<double>(imu.size() - 1) / (imu.back().t - imu.front().t);
  const double sg = detail::sample_sigma(rig.imu.gyro_noise, rig.imu.gyro_scale, rate);
  const double sa = detail::sample_sigma(rig.imu.accel_noise, rig.imu.accel_scale, rate);
  RestLimits lim;
  lim.gyro_std = est.gyro_limit = opt.noise_factor * sg + 2e-3;  // + 0.1 °/s for bias drift over the period
  lim.accel_std = est.accel_limit = opt.noise_factor * sa + 0.02;
  lim.min_norm = opt.min_norm;
  lim.max_norm = opt.max_norm;
  est.mean_gyro_B = w.mean_gyro();
  est.mean_accel_B = w.mean_accel();
  est.gyro_std = w.std_gyro().maxCoeff();
  est.accel_std = w.std_accel().maxCoeff();
  if (!lim.gyro_still(w.std_gyro()))
    throw Error("estimate_gravity: the sensor unit was not at rest: the gyro scatters by " + fmt_g(est.gyro_std) +
                " rad/s (limit " + fmt_g(est.gyro_limit) + " rad/s from imu.gyro_noise); hold it still (on a table) while recording.");
  if (!lim.accel_still(w.std_accel()))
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
  for (const Mat6& c : covs) est.attitude_var += c.bottomRightCorner<3, 3>().trace() / 3.0;
  est.attitude_var /= static_cast<double>(covs.size()) * static_cast<double>(covs.size());
  if (worst_p > opt.pose_factor || worst_q > opt.pose_factor)
    throw Error("estimate_gravity: the sensor unit was not at rest: its optical pose moves by " +
                fmt_g(std::max(worst_p, worst_q)) + " standard deviations (limit " + fmt_g(opt.pose_factor) +
                "); hold it still while recording.");

  est.gravity_C = -(est.q * (est.mean_accel_B - opt.accel_bias_B));
  const double n = est.gravity_C.norm();
  if (!lim.gravity_like(est.gravity_C))
    throw Error("estimate_gravity: the mean specific force is " + fmt_g(n) + " m/s², not gravity (" +
                fmt_g(opt.min_norm) + "–" + fmt_g(opt.max_norm) + "); check imu.accel_scale and the accelerometer bias.");
  return est;
}

Vec3 estimate_gravity(const Rig& rig, const std::vector<ImuSample>& imu, const std::vector<BlobSet>& frames,
                      const GravityOptions& opt) {
  return estimate_gravity_detailed(rig, imu, frames, opt).gravity_C;
}

std::vector<GravityEstimate> rest_windows(const Rig& rig, const std::vector<ImuSample>& imu,
                                          const std::vector<BlobSet>& frames, const GravityBiasOptions& opt) {
  std::vector<GravityEstimate> out;
  if (imu.empty() || frames.empty() || !(opt.window_s > 0.0)) return out;
  GravityOptions wo = opt.rest;
  wo.accel_bias_B = Vec3::Zero();
  wo.min_duration_s = std::min(wo.min_duration_s, 0.5 * opt.window_s);
  std::size_t fi = 0, ii = 0;
  for (double t = frames.front().t; t <= frames.back().t; t += opt.window_s) {
    const double t1 = t + opt.window_s;
    std::vector<BlobSet> wf;
    std::vector<ImuSample> wi;
    while (fi < frames.size() && frames[fi].t < t) ++fi;
    for (std::size_t k = fi; k < frames.size() && frames[k].t < t1; ++k) wf.push_back(frames[k]);
    while (ii < imu.size() && imu[ii].t < t) ++ii;
    for (std::size_t k = ii; k < imu.size() && imu[k].t < t1; ++k) wi.push_back(imu[k]);
    if (wf.size() < static_cast<std::size_t>(wo.min_frames) || wi.size() < 10) continue;
    try {
      out.push_back(estimate_gravity_detailed(rig, wi, wf, wo));
    } catch (const Error&) {
      // not at rest, or the markers not identified: not a rest window
    }
  }
  return out;
}

std::vector<RestPose> rest_poses(const std::vector<GravityEstimate>& windows, const GravityBiasOptions& opt) {
  std::vector<RestPose> poses;
  for (const GravityEstimate& w : windows) {
    RestPose* hit = nullptr;
    for (RestPose& p : poses)
      if (quat_to_rotvec(w.q * p.q.conjugate()).norm() < opt.same_pose_rad) hit = &p;
    const double n = static_cast<double>(w.imu_used);
    if (!hit) {
      poses.push_back({w.q, w.mean_accel_B, n, w.attitude_var});
      continue;
    }
    const double a = n / (hit->n_imu + n);
    hit->mean_accel_B = (1.0 - a) * hit->mean_accel_B + a * w.mean_accel_B;
    hit->q = hit->q.slerp(a, w.q);
    // The frames' attitude errors are independent (pixel noise), so the windows' combine.
    hit->attitude_var = (hit->attitude_var > 0.0 && w.attitude_var > 0.0)
                            ? 1.0 / (1.0 / hit->attitude_var + 1.0 / w.attitude_var)
                            : std::max(hit->attitude_var, w.attitude_var);
    hit->n_imu += n;
  }
  return poses;
}

GravityBiasEstimate estimate_gravity_and_bias(const Rig& rig, const std::vector<RestPose>& poses, int windows,
                                              const GravityBiasOptions& opt) {
  using detail::fmt_g;
  GravityBiasEstimate est;
  est.windows = windows;
  OITRACK_CHECK(!poses.empty(), "estimate_gravity_and_bias: no window of the recording was at rest with the markers "
                                "identified; rest the sensor unit still for a few seconds in each pose.");
  est.poses = static_cast<int>(poses.size());
  for (std::size_t i = 0; i < poses.size(); ++i)
    for (std::size_t j = i + 1; j < poses.size(); ++j) {
      const Vec3 a = poses[i].mean_accel_B.normalized(), b = poses[j].mean_accel_B.normalized();
      est.max_tilt_rad = std::max(est.max_tilt_rad, std::atan2(a.cross(b).norm(), a.dot(b)));
    }
  if (est.poses < opt.min_poses)
    throw Error("estimate_gravity_and_bias: the recording rests in " + std::to_string(est.poses) + " pose" +
                (est.poses == 1 ? "" : "s") + " (need " + std::to_string(opt.min_poses) +
                " at different attitudes: e.g. flat, on one side, on one end); with one pose the bias is absorbed into "
                "gravity, or give the accelerometer bias.");

  // Weighted least squares on [−R_iᵀ  I]·[G; a_b] = ā_i. The noise of ā_i:
  // the accelerometer's white noise over the rest, and the optical attitude
  // error of the pose times |G|.
  const double sa2 = std::pow(detail::sample_sigma(rig.imu.accel_noise, rig.imu.accel_scale, rig.imu.rate_hz), 2);
  Mat6 N = Mat6::Zero();
  Vec6 rhs = Vec6::Zero();
  std::vector<double> var(poses.size());
  for (std::size_t i = 0; i < poses.size(); ++i) {
    Eigen::Matrix<double, 3, 6> A;
    A << -poses[i].q.toRotationMatrix().transpose(), Mat3::Identity();
    var[i] = sa2 / std::max(1.0, poses[i].n_imu) + poses[i].mean_accel_B.squaredNorm() * poses[i].attitude_var + 1e-8;
    N.noalias() += A.transpose() * A / var[i];
    rhs.noalias() += A.transpose() * poses[i].mean_accel_B / var[i];
  }
  const Eigen::LDLT<Mat6> ldlt(N);
  OITRACK_CHECK(ldlt.info() == Eigen::Success && ldlt.isPositive(),
                "estimate_gravity_and_bias: the rest poses do not determine the bias; tilt the unit about two "
                "different axes between them.");
  const Vec6 x = ldlt.solve(rhs);
  const Mat6 cov = ldlt.solve(Mat6::Identity());
  double chi2 = 0.0, rss = 0.0;
  for (std::size_t i = 0; i < poses.size(); ++i) {
    const Vec3 r = poses[i].mean_accel_B - (x.tail<3>() - poses[i].q.conjugate() * x.head<3>());
    chi2 += r.squaredNorm() / var[i];
    rss += r.squaredNorm();
  }
  const int dof = 3 * est.poses - 6;
  est.chi2_dof = dof > 0 ? chi2 / dof : 0.0;
  est.rms_residual = std::sqrt(rss / (3.0 * est.poses));
  const double inflate = std::max(1.0, est.chi2_dof);  // the model's noise, or the residual's if larger
  est.gravity_C = x.head<3>();
  est.accel_bias_B = x.tail<3>();
  est.gravity_sigma_C = (inflate * cov.diagonal().head<3>()).cwiseMax(0.0).cwiseSqrt();
  est.accel_bias_sigma_B = (inflate * cov.diagonal().tail<3>()).cwiseMax(0.0).cwiseSqrt();
  if (!(est.accel_bias_sigma_B.maxCoeff() <= opt.max_bias_sigma))
    throw Error("estimate_gravity_and_bias: the " + std::to_string(est.poses) +
                " rest poses leave the accelerometer bias uncertain by " + fmt_g(est.accel_bias_sigma_B.maxCoeff()) +
                " m/s² (limit " + fmt_g(opt.max_bias_sigma) + "; largest tilt between them " +
                fmt_g(est.max_tilt_rad * 180.0 / M_PI) + "°); add rests tilted about another axis, ideally 90° apart.");
  const double n = est.gravity_C.norm();
  if (!(n >= opt.rest.min_norm && n <= opt.rest.max_norm))
    throw Error("estimate_gravity_and_bias: |G| comes out as " + fmt_g(n) + " m/s², not gravity; check imu.accel_scale.");
  return est;
}

GravityBiasEstimate estimate_gravity_and_bias(const Rig& rig, const std::vector<GravityEstimate>& windows,
                                              const GravityBiasOptions& opt) {
  return estimate_gravity_and_bias(rig, rest_poses(windows, opt), static_cast<int>(windows.size()), opt);
}

}  // namespace oitrack
