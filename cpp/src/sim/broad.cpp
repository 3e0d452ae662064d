// BROAD recordings as scenario streams (sim/broad.hpp), compiled here once.
#include "oitrack/sim/broad.hpp"
#include "oitrack/sim/sampled_trajectory.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace oitrack::sim {

namespace detail {

Mat3 enu_to_camera(const Vec3& extent) {
  Mat3 R;
  if (extent.x() >= extent.y())
    R << 1, 0, 0, 0, 0, -1, 0, 1, 0;  // look North: x = East
  else
    R << 0, -1, 0, 0, 0, -1, 1, 0, 0;  // look East: x = South
  return R;
}

void place_stereo(Rig& rig, double d, double baseline_ratio) {
  const double b = baseline_ratio * d;
  const Mat3 M = Eigen::AngleAxisd(std::atan2(b, d), Vec3::UnitY()).toRotationMatrix();
  rig.extrinsics[1].R = M.transpose();
  rig.extrinsics[1].T = -M.transpose() * Vec3(-b, 0.0, 0.0);
}

}  // namespace detail

ScenarioOutput broad_to_stream(const BroadInput& in, const BroadConfig& cfg) {
  using namespace detail;
  const std::size_t n = in.gyro.size();
  if (!(in.rate > 0.0 && std::isfinite(in.rate))) throw Error("broad: the sampling rate must be positive.");
  if (n < 2) throw Error("broad: needs at least 2 samples.");
  if (in.acc.size() != n || in.opt_pos.size() != n || in.opt_quat.size() != n)
    throw Error("broad: gyro, acc, opt_pos and opt_quat must have the same number of rows (" + std::to_string(n) +
                ").");
  if (!in.t.empty() && in.t.size() != n) throw Error("broad: t must be empty or have one entry per sample.");
  if (!in.movement.empty() && in.movement.size() != n)
    throw Error("broad: movement must be empty or have one entry per sample.");
  if (!(cfg.camera_rate > 0.0)) throw Error("broad: camera_rate must be positive.");
  if (!(cfg.readout_delay >= 0.0 && cfg.readout_delay <= kLatenessWindow + 1e-12))
    throw Error("broad: readout_delay must be between 0 and 0.1 s.");
  if (!(cfg.pixel_noise >= 0.0)) throw Error("broad: pixel_noise must not be negative.");
  if (!(cfg.baseline_ratio > 0.0 && cfg.baseline_ratio < 2.0)) throw Error("broad: baseline_ratio must be in (0, 2).");
  if (!(cfg.margin >= 0.0 && cfg.margin < 0.45)) throw Error("broad: margin must be in [0, 0.45).");
  if (!(cfg.camera_phase >= 0.0)) throw Error("broad: camera_phase must not be negative.");
  if (!(cfg.min_distance > 0.0 && std::isfinite(cfg.min_distance))) throw Error("broad: min_distance must be positive.");

  // Times (µs since the first sample).
  std::vector<std::int64_t> rel(n);
  for (std::size_t k = 0; k < n; ++k) {
    const double tk = in.t.empty() ? static_cast<double>(k) / in.rate : in.t[k] - in.t[0];
    rel[k] = std::llround(tk * 1e6);
    if (k > 0 && rel[k] <= rel[k - 1]) throw Error("broad: timestamps must increase (sample " + std::to_string(k) + ").");
  }

  // Optical pose in ENU; the bounding box of the valid positions.
  const double nan = std::numeric_limits<double>::quiet_NaN();
  std::vector<Quat> q_w(n);
  Vec3 lo = Vec3::Constant(std::numeric_limits<double>::infinity()), hi = -lo;
  std::size_t n_valid = 0;
  for (std::size_t k = 0; k < n; ++k) {
    const Vec4& w = in.opt_quat[k];
    q_w[k] = w.allFinite() && w.norm() > 0.5 ? Quat(w[0], w[1], w[2], w[3]).normalized() : Quat(nan, nan, nan, nan);
    if (in.opt_pos[k].allFinite() && q_w[k].coeffs().allFinite()) {
      lo = lo.cwiseMin(in.opt_pos[k]);
      hi = hi.cwiseMax(in.opt_pos[k]);
      ++n_valid;
    }
  }
  if (n_valid < 2) throw Error("broad: the optical data has fewer than 2 valid poses.");
  const Vec3 centre = 0.5 * (lo + hi), extent = hi - lo;
  const Mat3 R_CE = enu_to_camera(extent);
  const Quat q_CE(R_CE);

  // The virtual rig, far enough away that the whole motion (box corners
  // grown by the marker radius) stays inside both images with the margin.
  Rig rig = default_rig(in.rate, cfg.camera_rate);
  if (!cfg.markers.empty()) rig.markers = cfg.markers;
  // The virtual cameras see the markers from every side (no LED's emission
  // cone), and the rig says so: no facing prior.
  rig.markers_any_side = true;
  double r_mk = 0.0;
  for (const Vec3& m : rig.markers) r_mk = std::max(r_mk, m.norm());
  const Vec3 half = 0.5 * (R_CE * extent).cwiseAbs() + Vec3::Constant(r_mk);
  auto fits = [&](double d) {
    for (int c = 0; c < rig.n_cameras(); ++c) {
      const Camera& cam = rig.cameras[static_cast<std::size_t>(c)];
      for (int corner = 0; corner < 8; ++corner) {
        const Vec3 X0(corner & 1 ? half.x() : -half.x(), corner & 2 ? half.y() : -half.y(),
                      d + (corner & 4 ? half.z() : -half.z()));
        Vec2 px;
        if (!cam.project(rig.extrinsics[static_cast<std::size_t>(c)].apply(X0), &px)) return false;
        const double mx = cfg.margin * cam.width, my = cfg.margin * cam.height;
        if (px.x() < mx || px.x() > cam.width - mx || px.y() < my || px.y() > cam.height - my) return false;
      }
    }
    return true;
  };
  double d = std::max(cfg.min_distance, half.z() + 0.3);
  for (int it = 0;; ++it) {
    place_stereo(rig, d, cfg.baseline_ratio);
    if (fits(d)) break;
    if (it > 400) throw Error("broad: cannot place the virtual cameras to see the whole motion.");
    d *= 1.02;
  }
  const Vec3 t_CE = Vec3(0.0, 0.0, d) - R_CE * centre;
  const Vec3 G = R_CE * Vec3(0.0, 0.0, -cfg.gravity);
  rig.imu = cfg.imu;
  rig.imu.rate_hz = in.rate;
  rig.camera.rate_hz = cfg.camera_rate;
  rig.camera.pixel_noise = cfg.pixel_noise > 0.0 ? cfg.pixel_noise : kQuantPixelSigma;
  rig.gravity = G;
  rig.validate("BROAD virtual rig");

  // Truth in C.
  std::vector<double> ts(n);
  std::vector<Vec3> p_c(n);
  std::vector<Quat> q_c(n);
  for (std::size_t k = 0; k < n; ++k) {
    ts[k] = static_cast<double>(rel[k]) * 1e-6;
    const bool ok = in.opt_pos[k].allFinite() && q_w[k].coeffs().allFinite();
    p_c[k] = ok ? Vec3(R_CE * in.opt_pos[k] + t_CE) : Vec3::Constant(nan);
    q_c[k] = ok ? (q_CE * q_w[k]).normalized() : Quat(nan, nan, nan, nan);
  }
  const SampledTrajectory traj(ts, p_c, q_c);

  ScenarioOutput out;
  out.gravity = G;
  out.R_C_W = R_CE;
  out.t_C_W = t_CE;
  out.t_start = detail::device_s(cfg.t0_us, 0);
  out.banner = "oitrack-sim 0.1.0: BROAD trial " + cfg.name + ", imu " + fmt_num(in.rate) + " Hz, camera " +
               fmt_num(cfg.camera_rate) + " Hz, readout " + fmt_num(cfg.readout_delay * 1e3) + " ms";
  std::vector<StreamEvent> ev;
  std::vector<ImuPayload> imu_pl;
  std::vector<CameraPayload> cam_pl;
  if (cfg.boot_banner) ev.push_back({-1, 0, FrameType::Text, cfg.t0_us, 0});

  // Biases, estimated over the rest before the movement (less 0.5 s): gyro
  // mean; accelerometer mean minus the specific force of rest, −R(q)ᵀG.
  Vec3 ba = Vec3::Constant(nan), bw = Vec3::Constant(nan);
  if (!in.movement.empty()) {
    std::size_t first = 0;
    while (first < n && !in.movement[first]) ++first;
    const std::size_t m = static_cast<std::size_t>(std::max(0.0, static_cast<double>(first) - 0.5 * in.rate));
    if (static_cast<double>(m) >= 0.5 * in.rate) {
      Vec3 sw = Vec3::Zero(), sa = Vec3::Zero();
      std::size_t na = 0;
      for (std::size_t k = 0; k < m; ++k) {
        sw += in.gyro[k];
        if (q_c[k].coeffs().allFinite()) {
          sa += in.acc[k] - q_c[k].conjugate() * (-G);
          ++na;
        }
      }
      bw = sw / static_cast<double>(m);
      if (na > 0) ba = sa / static_cast<double>(na);
    }
  }

  // IMU frames: the real samples, quantised.
  for (std::size_t k = 0; k < n; ++k) {
    const TruthSample s = traj.sample(k);
    const double td = detail::device_s(cfg.t0_us, rel[k]);
    out.t.push_back(td);
    out.p.push_back(s.p);
    out.v.push_back(s.v);
    out.q.push_back(s.q);
    out.accel_bias.push_back(ba);
    out.gyro_bias.push_back(bw);
    ImuSample raw;
    raw.t = td;
    raw.gyro = in.gyro[k];
    raw.accel = in.acc[k];
    out.imu_clean.push_back(raw);
    bool sat = false;
    ev.push_back({rel[k], 1, FrameType::Imu, detail::device_us(cfg.t0_us, rel[k]), imu_pl.size()});
    imu_pl.push_back(quantize_imu(raw.gyro, raw.accel, rig.imu.gyro_scale, rig.imu.accel_scale, 32767, &sat));
    if (sat) ++out.saturated_samples;
    // No clock faults here: the device clock is the timeline.
    out.t_device.push_back(td);
    out.device_epoch.push_back(0);
    out.imu_sent.push_back(1);
    out.imu_saturated.push_back(sat ? 1 : 0);
  }

  // CAMERA frames from the interpolated optical pose.
  CameraSimParams cp;
  cp.pixel_noise = cfg.pixel_noise;
  cp.slots = cfg.slots;
  cp.spurious_rate = cfg.spurious_rate;
  cp.occlusions = cfg.occlusions;
  CameraSimulator cams(rig, cp, cfg.seed);
  const std::int64_t delay_us = std::llround(cfg.readout_delay * 1e6);
  for (std::size_t k = 0;; ++k) {
    const std::int64_t r = std::llround((cfg.camera_phase + static_cast<double>(k) / cfg.camera_rate) * 1e6);
    if (r > rel.back()) break;
    const double tc = static_cast<double>(r) * 1e-6;
    const TruthSample s = traj.at(tc);
    CameraShot shot = cams.shoot(s.p, s.q, tc, static_cast<int>(out.camera_t.size()));
    out.camera_t.push_back(detail::device_s(cfg.t0_us, r));
    out.camera_p.push_back(s.p);
    out.camera_q.push_back(s.q);
    out.camera_t_device.push_back(out.camera_t.back());
    out.camera_epoch.push_back(0);
    out.camera_sent.push_back(1);
    out.observations.insert(out.observations.end(), shot.obs.begin(), shot.obs.end());
    ev.push_back({r + delay_us, 3, FrameType::Camera, detail::device_us(cfg.t0_us, r), cam_pl.size()});
    cam_pl.push_back(shot.payload);
  }

  out.stream = write_stream(ev, imu_pl, cam_pl, out.resolver_um, out.banner);
  out.rig = std::move(rig);
  return out;
}

ScenarioOutput broad_to_stream(const std::vector<double>& t, const std::vector<Vec3>& gyro,
                               const std::vector<Vec3>& acc, const std::vector<Vec3>& opt_pos,
                               const std::vector<Vec4>& opt_quat_wxyz, double rate, const BroadConfig& cfg,
                               const std::vector<std::uint8_t>& movement) {
  BroadInput in;
  in.rate = rate;
  in.t = t;
  in.gyro = gyro;
  in.acc = acc;
  in.opt_pos = opt_pos;
  in.opt_quat = opt_quat_wxyz;
  in.movement = movement;
  return broad_to_stream(in, cfg);
}

}  // namespace oitrack::sim
