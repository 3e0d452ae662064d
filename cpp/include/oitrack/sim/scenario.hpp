#pragma once
// A whole simulated recording: a trajectory, the IMU and the cameras sampled
// on one device clock, merged into a wire-protocol stream the way the
// firmware sends it (IMU frames at their instants, a CAMERA frame after the
// IMU frames up to `readout_delay` later than its exposure, RESOLVER frames
// on the rail, a TEXT boot banner first), plus the rig file and the ground
// truth. Deterministic for a seed.
//
// Times in the configuration (durations, occlusion windows, the camera
// phase) are seconds since the scenario start. Times in the output are the
// device clock as the decoder unwraps it: t = t0_us/1e6 + seconds since the
// start (continuous across a uint32 wrap of t_us).
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "oitrack/error.hpp"
#include "oitrack/io/frame.hpp"
#include "oitrack/io/wire_encoder.hpp"
#include "oitrack/model/measurement.hpp"
#include "oitrack/model/rig.hpp"
#include "oitrack/sim/camera_sim.hpp"
#include "oitrack/sim/imu_sim.hpp"
#include "oitrack/sim/trajectory.hpp"

namespace oitrack::sim {

enum class ScenarioKind { Static, Rail, Sinusoid, Handheld };

inline const char* to_string(ScenarioKind k) {
  switch (k) {
    case ScenarioKind::Static: return "static";
    case ScenarioKind::Rail: return "rail";
    case ScenarioKind::Sinusoid: return "sinusoid";
    case ScenarioKind::Handheld: return "handheld";
  }
  return "?";
}

inline ScenarioKind parse_scenario_kind(const std::string& s) {
  if (s == "static") return ScenarioKind::Static;
  if (s == "rail") return ScenarioKind::Rail;
  if (s == "sinusoid") return ScenarioKind::Sinusoid;
  if (s == "handheld") return ScenarioKind::Handheld;
  throw Error("unknown scenario kind '" + s + "' (expected static, rail, sinusoid or handheld).");
}

/// Default rig: two Wiimote-like cameras (1024×768, f = 1330 px, principal
/// point at the centre, no distortion), camera 1 ("left") 0.25 m to the left
/// of camera 0 ("right", the reference C) and turned 10° towards it (optical
/// axes cross at 1.4 m); the three markers of the rig-file example; ADIS16355
/// figures; pixel noise 0.5 px; gravity [0, 9.81, 0] in C (y down).
inline Rig default_rig(double imu_rate = 250.0, double camera_rate = 25.0) {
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

/// The rig figure for a noiseless camera: the 1/16-px quantisation's own
/// standard deviation (a rig file needs pixel_noise > 0).
constexpr double kQuantPixelSigma = 1.0 / (16.0 * 3.4641016151377544);

struct ScenarioConfig {
  ScenarioKind kind = ScenarioKind::Rail;
  double duration = 10.0;  // s
  std::uint64_t seed = 1;
  double imu_rate = 250.0;      // Hz
  double camera_rate = 25.0;    // Hz (any ratio to the IMU rate)
  double camera_phase = 0.0;    // s, first exposure after the start
  double readout_delay = 0.012; // s, 0 … 0.1 (wire-protocol.md's lateness window)
  // Noise overrides (absent: the rig's figures); they are written to the rig.
  std::optional<double> gyro_noise, accel_noise, gyro_bias_walk, accel_bias_walk, pixel_noise;
  // Initial biases in B (absent: random like the paper's Fig. 2).
  std::optional<Vec3> accel_bias, gyro_bias;
  std::vector<Occlusion> occlusions;
  double spurious_rate = 0.0;   // per camera per frame
  int slots = 4;                // blob records per camera
  double resolver_rate = 50.0;  // Hz, rail only; 0: no RESOLVER frames
  bool gravity_in_rig = true;   // false: the tracker must estimate it at rest
  std::optional<Vec3> gravity;  // G in C (absent: the rig's, else [0, 9.81, 0])
  bool boot_banner = true;      // a TEXT frame first
  std::uint32_t t0_us = 0;      // device clock at the start (near 2^32: forces a wrap)
  int imu_count_limit = 32767;  // saturation, counts
  std::optional<Rig> rig;       // absent: default_rig()
  StaticParams static_pose;
  RailParams rail;
  SinusoidParams sinusoid;
  HandheldParams handheld;
};

struct ScenarioOutput {
  std::vector<std::uint8_t> stream;  // wire protocol v1
  Rig rig;
  std::string banner;
  double t_start = 0.0;  // device time of the start, s
  // Truth at every IMU sample (device time).
  std::vector<double> t;
  std::vector<Vec3> p, v;
  std::vector<Quat> q;
  std::vector<Vec3> accel_bias, gyro_bias;  // in B
  // The noiseless IMU samples in physical units (bias-free, unquantised).
  std::vector<ImuSample> imu_clean;
  // Camera frames: exposure time, true pose, and the labelled blobs.
  std::vector<double> camera_t;
  std::vector<Vec3> camera_p;
  std::vector<Quat> camera_q;
  std::vector<LabelledObs> observations;  // .frame indexes camera_t
  // Rail: RESOLVER samples (carriage position along the rail, µm) and the line.
  std::vector<double> resolver_t;
  std::vector<std::int32_t> resolver_um;
  Vec3 rail_origin = Vec3::Zero();
  Vec3 rail_direction = Vec3::Zero();
  Vec3 gravity = Vec3::Zero();  // G in C used by the simulation
  int saturated_samples = 0;    // IMU samples with a clipped count
  // Recorded poses (BROAD): X_C = R_C_W·X_W + t_C_W for their world frame W
  // (ENU); identity for the synthetic scenarios.
  Mat3 R_C_W = Mat3::Identity();
  Vec3 t_C_W = Vec3::Zero();
};

namespace detail {

inline std::string fmt_num(double x) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%g", x);
  return buf;
}

inline void check_finite_positive(double x, const char* key, double max) {
  if (!std::isfinite(x) || !(x > 0.0))
    throw Error(std::string("scenario: ") + key + " must be a positive number, got " + fmt_num(x) + ".");
  if (x > max) throw Error(std::string("scenario: ") + key + " must be at most " + fmt_num(max) + ", got " + fmt_num(x) + ".");
}

inline void check_nonneg(const std::optional<double>& x, const char* key) {
  if (x && (!std::isfinite(*x) || *x < 0.0))
    throw Error(std::string("scenario: ") + key + " must not be negative, got " + fmt_num(*x) + ".");
}

/// One frame of the merged stream, ordered by (key, prio): key is the µs
/// since the start at which the firmware sends it.
struct StreamEvent {
  std::int64_t key = 0;
  int prio = 0;  // 0 text, 1 IMU, 2 resolver, 3 camera: a camera frame follows IMU frames of equal key
  FrameType type = FrameType::Imu;
  std::uint32_t t_us = 0;
  std::size_t index = 0;
};

inline std::uint32_t device_us(std::uint32_t t0_us, std::int64_t rel_us) {
  return static_cast<std::uint32_t>((static_cast<std::uint64_t>(t0_us) + static_cast<std::uint64_t>(rel_us)) &
                                    0xFFFFFFFFull);
}

inline double device_s(std::uint32_t t0_us, std::int64_t rel_us) {
  return static_cast<double>(static_cast<std::int64_t>(t0_us) + rel_us) * 1e-6;
}

/// Sorts the events and writes them with per-type sequence counters.
inline std::vector<std::uint8_t> write_stream(std::vector<StreamEvent>& ev, const std::vector<ImuPayload>& imu,
                                              const std::vector<CameraPayload>& cam,
                                              const std::vector<std::int32_t>& res, const std::string& banner) {
  std::stable_sort(ev.begin(), ev.end(), [](const StreamEvent& a, const StreamEvent& b) {
    return a.key != b.key ? a.key < b.key : a.prio < b.prio;
  });
  WireWriter w;
  w.bytes.reserve(imu.size() * 24 + cam.size() * (12 + 5 * kMaxBlobs) + res.size() * 16 + 300);
  for (const StreamEvent& e : ev) {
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

/// Throws Error with a sentence naming the first bad setting.
inline void validate(const ScenarioConfig& c) {
  using namespace detail;
  check_finite_positive(c.duration, "duration", 1e5);
  check_finite_positive(c.imu_rate, "imu_rate", 10000.0);
  check_finite_positive(c.camera_rate, "camera_rate", 1000.0);
  if (!std::isfinite(c.camera_phase) || c.camera_phase < 0.0)
    throw Error("scenario: camera_phase must be a non-negative number of seconds, got " + fmt_num(c.camera_phase) + ".");
  if (!std::isfinite(c.readout_delay) || c.readout_delay < 0.0 || c.readout_delay > kLatenessWindow + 1e-12)
    throw Error("scenario: readout_delay must be between 0 and 0.1 s (the protocol's lateness window), got " +
                fmt_num(c.readout_delay) + ".");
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

/// The rig the scenario writes: the configured (or default) rig with the
/// scenario's rates, noise overrides and gravity choice.
inline Rig scenario_rig(const ScenarioConfig& c, Vec3* G) {
  Rig rig = c.rig ? *c.rig : default_rig(c.imu_rate, c.camera_rate);
  rig.imu.rate_hz = c.imu_rate;
  rig.camera.rate_hz = c.camera_rate;
  if (c.gyro_noise) rig.imu.gyro_noise = *c.gyro_noise;
  if (c.accel_noise) rig.imu.accel_noise = *c.accel_noise;
  if (c.gyro_bias_walk) rig.imu.gyro_bias_walk = *c.gyro_bias_walk;
  if (c.accel_bias_walk) rig.imu.accel_bias_walk = *c.accel_bias_walk;
  if (c.pixel_noise) rig.camera.pixel_noise = *c.pixel_noise;
  *G = c.gravity ? *c.gravity : (rig.gravity ? *rig.gravity : Vec3(0.0, 9.81, 0.0));
  if (c.gravity_in_rig)
    rig.gravity = *G;
  else
    rig.gravity.reset();
  return rig;
}

inline std::unique_ptr<Trajectory> make_trajectory(const ScenarioConfig& c) {
  switch (c.kind) {
    case ScenarioKind::Static: return make_static(c.static_pose);
    case ScenarioKind::Rail: return make_rail(c.rail, c.duration, c.seed);
    case ScenarioKind::Sinusoid: return make_sinusoid(c.sinusoid);
    case ScenarioKind::Handheld: return make_handheld(c.handheld, c.seed);
  }
  throw Error("scenario: unknown kind.");
}

inline ScenarioOutput run_scenario(const ScenarioConfig& c) {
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
    const ImuReading r = imu.step(s);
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
    ev.push_back({rel, 1, FrameType::Imu, device_us(c.t0_us, rel), imu_pl.size()});
    imu_pl.push_back(r.counts);
  }

  // Camera exposures at phase + k/rate; sent readout_delay later.
  const std::int64_t delay_us = std::llround(c.readout_delay * 1e6);
  for (std::size_t k = 0;; ++k) {
    const std::int64_t rel = std::llround((c.camera_phase + static_cast<double>(k) / c.camera_rate) * 1e6);
    if (rel > end_us) break;
    const double ts = static_cast<double>(rel) * 1e-6;
    const TruthSample s = traj->at(ts);
    CameraShot shot = cams.shoot(s.p, s.q, ts, static_cast<int>(out.camera_t.size()));
    out.camera_t.push_back(device_s(c.t0_us, rel));
    out.camera_p.push_back(s.p);
    out.camera_q.push_back(s.q);
    out.observations.insert(out.observations.end(), shot.obs.begin(), shot.obs.end());
    ev.push_back({rel + delay_us, 3, FrameType::Camera, device_us(c.t0_us, rel), cam_pl.size()});
    cam_pl.push_back(shot.payload);
  }

  // The rail's resolver.
  if (rail && c.resolver_rate > 0.0) {
    for (std::size_t k = 0;; ++k) {
      const std::int64_t rel = std::llround(static_cast<double>(k) * 1e6 / c.resolver_rate);
      if (rel > end_us) break;
      const double s = rail->carriage(static_cast<double>(rel) * 1e-6).x;
      ev.push_back({rel, 2, FrameType::Resolver, device_us(c.t0_us, rel), out.resolver_um.size()});
      out.resolver_t.push_back(device_s(c.t0_us, rel));
      out.resolver_um.push_back(static_cast<std::int32_t>(std::llround(s * 1e6)));
    }
  }

  out.stream = write_stream(ev, imu_pl, cam_pl, out.resolver_um, out.banner);
  out.rig = std::move(rig);
  return out;
}

}  // namespace oitrack::sim
