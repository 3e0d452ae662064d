// The scenario generator (sim/scenario.hpp): the default rig, validation and
// the stream writer, compiled here once.
#include "oitrack/sim/scenario.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

namespace oitrack::sim {

ScenarioKind parse_scenario_kind(const std::string& s) {
  if (s == "static") return ScenarioKind::Static;
  if (s == "rail") return ScenarioKind::Rail;
  if (s == "sinusoid") return ScenarioKind::Sinusoid;
  if (s == "handheld") return ScenarioKind::Handheld;
  throw Error("unknown scenario kind '" + s + "' (expected static, rail, sinusoid or handheld).");
}

Rig default_rig(double imu_rate, double camera_rate) {
  Rig rig;
  for (const char* name : {"right", "left"}) {
    Camera cam(1330.0, 1330.0, 511.5, 383.5, 1024, 768);
    cam.name = name;
    rig.cameras.push_back(cam);
  }
  rig.extrinsics.resize(2);
  const double yaw = 10.0 * kDeg;
  const Mat3 M = Eigen::AngleAxisd(yaw, Vec3::UnitY()).toRotationMatrix();  // camera 1 axes in C
  const Vec3 c1(-0.25, 0.0, 0.0);                                            // camera 1 centre in C
  rig.extrinsics[1].R = M.transpose();
  rig.extrinsics[1].T = -M.transpose() * c1;
  rig.markers = {Vec3(0.06, 0.0, 0.02), Vec3(-0.03, 0.05, 0.02), Vec3(-0.03, -0.05, 0.02)};
  rig.imu = adis16355_spec(imu_rate);
  rig.camera.rate_hz = camera_rate;
  rig.camera.pixel_noise = 0.5;
  rig.gravity = Vec3(0.0, 9.81, 0.0);
  return rig;
}

namespace detail {

std::string fmt_num(double x) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%g", x);
  return buf;
}

void check_finite_positive(double x, const char* key, double max) {
  if (!std::isfinite(x) || !(x > 0.0))
    throw Error(std::string("scenario: ") + key + " must be a positive number, got " + fmt_num(x) + ".");
  if (x > max) throw Error(std::string("scenario: ") + key + " must be at most " + fmt_num(max) + ", got " + fmt_num(x) + ".");
}

void check_nonneg(const std::optional<double>& x, const char* key) {
  if (x && (!std::isfinite(*x) || *x < 0.0))
    throw Error(std::string("scenario: ") + key + " must not be negative, got " + fmt_num(*x) + ".");
}

std::vector<std::uint8_t> write_stream(std::vector<StreamEvent>& ev, const std::vector<ImuPayload>& imu,
                                       const std::vector<CameraPayload>& cam,
                                       const std::vector<std::int32_t>& res, const std::string& banner) {
  std::stable_sort(ev.begin(), ev.end(), [](const StreamEvent& a, const StreamEvent& b) {
    return a.key != b.key ? a.key < b.key : a.prio < b.prio;
  });
  WireWriter w;
  w.bytes.reserve(imu.size() * 24 + cam.size() * (12 + 5 * kMaxBlobs) + res.size() * 16 + 300);
  for (const StreamEvent& e : ev) {
    if (e.reset_seq) w.seq.fill(0);
    switch (e.type) {
      case FrameType::Imu: w.imu(e.t_us, imu[e.index]); break;
      case FrameType::Camera: w.camera(e.t_us, cam[e.index]); break;
      case FrameType::Resolver: w.resolver(e.t_us, res[e.index]); break;
      case FrameType::Text: w.text(e.t_us, banner); break;
    }
  }
  return std::move(w.bytes);
}

}  // namespace detail

void validate(const ScenarioConfig& c) {
  using namespace detail;
  check_finite_positive(c.duration, "duration", 1e5);
  check_finite_positive(c.imu_rate, "imu_rate", 10000.0);
  check_finite_positive(c.camera_rate, "camera_rate", 1000.0);
  if (!std::isfinite(c.camera_phase) || c.camera_phase < 0.0)
    throw Error("scenario: camera_phase must be a non-negative number of seconds, got " + fmt_num(c.camera_phase) + ".");
  if (!std::isfinite(c.readout_delay) || c.readout_delay < 0.0 || c.readout_delay > kLatenessWindow + 1e-12)
    throw Error("scenario: readout_delay must be between 0 and 0.1 s (the protocol's lateness window), got " +
                fmt_num(c.readout_delay) + ".");
  if (!std::isfinite(c.camera_stamp_offset) || std::abs(c.camera_stamp_offset) > 0.05)
    throw Error("scenario: camera_stamp_offset must be within ±0.05 s, got " + fmt_num(c.camera_stamp_offset) + ".");
  if (!c.rig_marker_offset.allFinite() || c.rig_marker_offset.norm() > 0.1)
    throw Error("scenario: rig_marker_offset must be finite and at most 0.1 m long.");
  check_nonneg(c.gyro_noise, "gyro_noise");
  check_nonneg(c.accel_noise, "accel_noise");
  check_nonneg(c.gyro_bias_walk, "gyro_bias_walk");
  check_nonneg(c.accel_bias_walk, "accel_bias_walk");
  check_nonneg(c.pixel_noise, "pixel_noise");
  if ((c.accel_bias && !c.accel_bias->allFinite()) || (c.gyro_bias && !c.gyro_bias->allFinite()))
    throw Error("scenario: initial biases must be finite.");
  if (!std::isfinite(c.spurious_rate) || c.spurious_rate < 0.0)
    throw Error("scenario: spurious_rate must not be negative, got " + fmt_num(c.spurious_rate) + ".");
  if (c.slots < 1) throw Error("scenario: slots must be at least 1, got " + std::to_string(c.slots) + ".");
  if (!std::isfinite(c.resolver_rate) || c.resolver_rate < 0.0 || c.resolver_rate > 10000.0)
    throw Error("scenario: resolver_rate must be between 0 (none) and 10000 Hz, got " + fmt_num(c.resolver_rate) + ".");
  if (c.imu_count_limit < 1 || c.imu_count_limit > 32767)
    throw Error("scenario: imu_count_limit must be in 1..32767, got " + std::to_string(c.imu_count_limit) + ".");
  for (std::size_t i = 0; i < c.occlusions.size(); ++i) {
    const Occlusion& o = c.occlusions[i];
    if (!std::isfinite(o.t0) || !std::isfinite(o.t1) || o.t1 < o.t0)
      throw Error("scenario: occlusion " + std::to_string(i) + " needs finite times with t0 <= t1.");
  }
  auto check_time = [](const std::optional<double>& t, const char* key) {
    if (t && (!std::isfinite(*t) || *t < 0.0))
      throw Error(std::string("scenario: ") + key + " must be a non-negative number of seconds since the start, got " +
                  fmt_num(*t) + ".");
  };
  auto check_span = [](double d, const char* key) {
    if (!std::isfinite(d) || d < 0.0 || d > 1e5)
      throw Error(std::string("scenario: ") + key + " must be between 0 and 1e5 s, got " + fmt_num(d) + ".");
  };
  check_time(c.device_reset_at, "device_reset_at");
  check_span(c.reset_gap, "reset_gap");
  check_time(c.clock_jump_at, "clock_jump_at");
  if (c.clock_jump_at && (!std::isfinite(c.clock_jump_by) || !(c.clock_jump_by > 0.0) || c.clock_jump_by > 86400.0))
    throw Error("scenario: clock_jump_by must be a forward jump of more than 0 and at most 86400 s, got " +
                fmt_num(c.clock_jump_by) + ".");
  check_time(c.saturate_from, "saturate_from");
  check_span(c.saturate_duration, "saturate_duration");
  check_time(c.blackout_from, "blackout_from");
  check_span(c.blackout_duration, "blackout_duration");
  if (c.gravity) {
    const double n = c.gravity->norm();
    if (!c.gravity->allFinite() || n < 9.0 || n > 10.6)
      throw Error("scenario: gravity must have the magnitude of gravity (9.0–10.6 m/s²), got " + fmt_num(n) + ".");
  }
  const int nc = c.rig ? c.rig->n_cameras() : 2;
  if (static_cast<std::size_t>(nc * c.slots) > kMaxBlobs)
    throw Error("scenario: cameras × slots = " + std::to_string(nc * c.slots) +
                " blob records do not fit in one CAMERA frame (at most " + std::to_string(kMaxBlobs) + ").");
}

Rig scenario_rig(const ScenarioConfig& c, Vec3* G) {
  Rig rig = c.rig ? *c.rig : default_rig(c.imu_rate, c.camera_rate);
  rig.imu.rate_hz = c.imu_rate;
  rig.camera.rate_hz = c.camera_rate;
  if (c.gyro_noise) rig.imu.gyro_noise = *c.gyro_noise;
  if (c.accel_noise) rig.imu.accel_noise = *c.accel_noise;
  if (c.gyro_bias_walk) rig.imu.gyro_bias_walk = *c.gyro_bias_walk;
  if (c.accel_bias_walk) rig.imu.accel_bias_walk = *c.accel_bias_walk;
  if (c.pixel_noise) rig.camera.pixel_noise = *c.pixel_noise;
  // The simulated part clips at imu_count_limit: a count there is saturated.
  rig.imu.gyro_range = std::min(rig.imu.gyro_range, static_cast<double>(c.imu_count_limit));
  rig.imu.accel_range = std::min(rig.imu.accel_range, static_cast<double>(c.imu_count_limit));
  *G = c.gravity ? *c.gravity : (rig.gravity ? *rig.gravity : Vec3(0.0, 9.81, 0.0));
  if (c.gravity_in_rig)
    rig.gravity = *G;
  else
    rig.gravity.reset();
  return rig;
}

std::unique_ptr<Trajectory> make_trajectory(const ScenarioConfig& c) {
  switch (c.kind) {
    case ScenarioKind::Static: return make_static(c.static_pose);
    case ScenarioKind::Rail: return make_rail(c.rail, c.duration, c.seed);
    case ScenarioKind::Sinusoid: return make_sinusoid(c.sinusoid);
    case ScenarioKind::Handheld: return make_handheld(c.handheld, c.seed);
  }
  throw Error("scenario: unknown kind.");
}

ScenarioOutput run_scenario(const ScenarioConfig& c) {
  using namespace detail;
  validate(c);
  ScenarioOutput out;
  Vec3 G;
  Rig rig = scenario_rig(c, &G);
  const double sim_pixel_noise = rig.camera.pixel_noise;
  if (!(rig.camera.pixel_noise > 0.0)) rig.camera.pixel_noise = kQuantPixelSigma;
  // Likewise a noiseless IMU: the rig file needs positive noise figures, so it
  // gets the count quantisation's density (scale/√(12·rate)) and a walk at the
  // reader's floor, while the simulator adds what was asked for.
  const ImuSpec sim_imu = rig.imu;
  if (!(rig.imu.gyro_noise > 0.0)) rig.imu.gyro_noise = rig.imu.gyro_scale / std::sqrt(12.0 * rig.imu.rate_hz);
  if (!(rig.imu.accel_noise > 0.0)) rig.imu.accel_noise = rig.imu.accel_scale / std::sqrt(12.0 * rig.imu.rate_hz);
  if (!(rig.imu.gyro_bias_walk > 0.0)) rig.imu.gyro_bias_walk = RigLimits::min_noise;
  if (!(rig.imu.accel_bias_walk > 0.0)) rig.imu.accel_bias_walk = RigLimits::min_noise;
  rig.validate("simulated rig");
  out.gravity = G;

  const std::unique_ptr<Trajectory> traj = make_trajectory(c);
  const auto* rail = dynamic_cast<const RailTrajectory*>(traj.get());
  if (rail) {
    out.rail_origin = rail->origin();
    out.rail_direction = rail->direction();
  }

  ImuSimParams ip;
  ip.spec = sim_imu;
  ip.gravity = G;
  ip.count_limit = c.imu_count_limit;
  random_initial_biases(c.seed, &ip.accel_bias0, &ip.gyro_bias0);
  if (c.accel_bias) ip.accel_bias0 = *c.accel_bias;
  if (c.gyro_bias) ip.gyro_bias0 = *c.gyro_bias;
  ImuSimulator imu(ip, c.seed);

  CameraSimParams cp;
  cp.pixel_noise = sim_pixel_noise;
  cp.slots = c.slots;
  cp.spurious_rate = c.spurious_rate;
  cp.occlusions = c.occlusions;
  CameraSimulator cams(rig, cp, c.seed);

  const std::int64_t end_us = static_cast<std::int64_t>(std::llround(c.duration * 1e6));
  out.t_start = device_s(c.t0_us, 0);
  std::vector<StreamEvent> ev;
  std::vector<ImuPayload> imu_pl;
  std::vector<CameraPayload> cam_pl;

  out.banner = std::string("oitrack-sim 0.1.0: scenario ") + to_string(c.kind) + ", seed " + std::to_string(c.seed) +
               ", imu " + fmt_num(c.imu_rate) + " Hz, camera " + fmt_num(c.camera_rate) + " Hz, readout " +
               fmt_num(c.readout_delay * 1e3) + " ms";
  if (c.boot_banner) ev.push_back({-1, 0, FrameType::Text, c.t0_us, 0});
  const DeviceClock clk(c.t0_us, c.device_reset_at, c.reset_gap, c.reset_t0_us, c.clock_jump_at, c.clock_jump_by);
  if (clk.has_reset) {
    out.t_reset = device_s(c.t0_us, clk.reset_rel);
    out.t_boot = device_s(c.t0_us, clk.boot_rel);
    // The firmware's first frame after the restart (the counters restart
    // with it even when the banner is left out).
    StreamEvent b{clk.boot_rel, 0, FrameType::Text, c.reset_t0_us, 0};
    b.reset_seq = true;
    if (c.reset_banner) ev.push_back(b);
  }
  const double nan = std::numeric_limits<double>::quiet_NaN();
  // [from, from + dur) on the µs grid the samples are on.
  auto in_window = [](const std::optional<double>& from, double dur, std::int64_t rel) {
    if (!from) return false;
    const std::int64_t a = std::llround(*from * 1e6), b = a + std::llround(dur * 1e6);
    return rel >= a && rel < b;
  };

  // IMU samples at k/rate (whole µs).
  const std::size_t n_imu = static_cast<std::size_t>(std::floor(c.duration * c.imu_rate + 1e-9)) + 1;
  for (auto* v : {&out.p, &out.v, &out.accel_bias, &out.gyro_bias}) v->reserve(n_imu);
  out.t.reserve(n_imu);
  out.q.reserve(n_imu);
  out.imu_clean.reserve(n_imu);
  imu_pl.reserve(n_imu);
  for (std::size_t k = 0;; ++k) {
    const std::int64_t rel = std::llround(static_cast<double>(k) * 1e6 / c.imu_rate);
    if (rel > end_us) break;
    const TruthSample s = traj->at(static_cast<double>(rel) * 1e-6);
    ImuReading r = imu.step(s);
    if (in_window(c.saturate_from, c.saturate_duration, rel)) {
      // A shock: every axis pinned at the part's limit, with the reading's sign.
      const auto lim = static_cast<std::int16_t>(c.imu_count_limit);
      for (int a = 0; a < 3; ++a) {
        r.counts.gyro[static_cast<std::size_t>(a)] = r.noisy.gyro[a] < 0.0 ? static_cast<std::int16_t>(-lim) : lim;
        r.counts.accel[static_cast<std::size_t>(a)] = r.noisy.accel[a] < 0.0 ? static_cast<std::int16_t>(-lim) : lim;
      }
      r.saturated = true;
    }
    const double td = device_s(c.t0_us, rel);
    out.t.push_back(td);
    out.p.push_back(s.p);
    out.v.push_back(s.v);
    out.q.push_back(s.q);
    out.accel_bias.push_back(r.accel_bias);
    out.gyro_bias.push_back(r.gyro_bias);
    ImuSample clean = r.clean;
    clean.t = td;
    out.imu_clean.push_back(clean);
    if (r.saturated) ++out.saturated_samples;
    const bool sent = clk.sends(rel, rel);
    const int epoch = clk.epoch(rel);
    out.t_device.push_back(sent ? static_cast<double>(clk.device_us(rel)) * 1e-6 : nan);
    out.device_epoch.push_back(static_cast<std::uint8_t>(epoch));
    out.imu_sent.push_back(sent ? 1 : 0);
    out.imu_saturated.push_back(r.saturated ? 1 : 0);
    if (sent && epoch == 1 && out.reset_index < 0) out.reset_index = static_cast<int>(out.t.size() - 1);
    if (clk.has_jump && out.clock_jump_index < 0 && rel >= clk.jump_rel && sent &&
        (epoch == 0 || clk.jump_rel >= clk.reset_rel))
      out.clock_jump_index = static_cast<int>(out.t.size() - 1);
    if (sent) ev.push_back(StreamEvent{rel, 1, FrameType::Imu, clk.wire_us(rel), imu_pl.size()});
    imu_pl.push_back(r.counts);
  }

  // Camera exposures at phase + k/rate; sent readout_delay later.
  const std::int64_t delay_us = std::llround(c.readout_delay * 1e6);
  const std::int64_t stamp_off_us = std::llround(c.camera_stamp_offset * 1e6);
  for (std::size_t k = 0;; ++k) {
    const std::int64_t rel = std::llround((c.camera_phase + static_cast<double>(k) / c.camera_rate) * 1e6);
    if (rel > end_us) break;
    const double ts = static_cast<double>(rel) * 1e-6;
    const TruthSample s = traj->at(ts);
    CameraShot shot = cams.shoot(s.p, s.q, ts, static_cast<int>(out.camera_t.size()));
    if (in_window(c.blackout_from, c.blackout_duration, rel)) {
      // Drawn all the same, so the frames after the blackout are those of a run without it.
      for (RawBlob& b : shot.payload.blobs) b = RawBlob{};
      shot.obs.clear();
    }
    const bool sent = clk.sends(rel, rel + delay_us);
    const int epoch = clk.epoch(rel);
    out.camera_t.push_back(device_s(c.t0_us, rel));
    out.camera_p.push_back(s.p);
    out.camera_q.push_back(s.q);
    out.camera_t_device.push_back(sent ? static_cast<double>(clk.device_us(rel)) * 1e-6 : nan);
    out.camera_epoch.push_back(static_cast<std::uint8_t>(epoch));
    out.camera_sent.push_back(sent ? 1 : 0);
    if (sent && epoch == 1 && out.camera_reset_index < 0) out.camera_reset_index = static_cast<int>(out.camera_t.size() - 1);
    out.observations.insert(out.observations.end(), shot.obs.begin(), shot.obs.end());
    if (sent)
      ev.push_back(StreamEvent{rel + delay_us, 3, FrameType::Camera, clk.wire_us(rel + stamp_off_us), cam_pl.size()});
    cam_pl.push_back(shot.payload);
  }

  // The rail's resolver.
  if (rail && c.resolver_rate > 0.0) {
    for (std::size_t k = 0;; ++k) {
      const std::int64_t rel = std::llround(static_cast<double>(k) * 1e6 / c.resolver_rate);
      if (rel > end_us) break;
      const double s = rail->carriage(static_cast<double>(rel) * 1e-6).x;
      if (clk.sends(rel, rel)) ev.push_back(StreamEvent{rel, 2, FrameType::Resolver, clk.wire_us(rel), out.resolver_um.size()});
      out.resolver_t.push_back(device_s(c.t0_us, rel));
      out.resolver_um.push_back(static_cast<std::int32_t>(std::llround(s * 1e6)));
    }
  }

  if (clk.has_reset && !c.reset_banner) {
    // No banner: the counters restart at the first frame the device sends after it.
    StreamEvent* first = nullptr;
    for (StreamEvent& e : ev)
      if (e.key >= clk.boot_rel && (!first || e.key < first->key || (e.key == first->key && e.prio < first->prio)))
        first = &e;
    if (first) first->reset_seq = true;
  }

  out.stream = write_stream(ev, imu_pl, cam_pl, out.resolver_um, out.banner);
  for (Vec3& m : rig.markers) m += c.rig_marker_offset;  // what the rig file says
  out.rig = std::move(rig);
  return out;
}

}  // namespace oitrack::sim
