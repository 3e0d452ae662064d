#pragma once
// A whole simulated recording: a trajectory, the IMU and the cameras sampled
// on one device clock, merged into a wire-protocol stream the way the
// firmware sends it (IMU frames at their instants, a CAMERA frame after the
// IMU frames up to `readout_delay` later than its exposure, RESOLVER frames
// on the rail, a TEXT boot banner first), plus the rig file and the ground
// truth. Deterministic for a seed.
//
// Times in the configuration (durations, occlusion windows, the camera
// phase, the faults) are seconds since the scenario start. Times in the
// output (t, camera_t, resolver_t) are one continuous physical timeline:
// t = t0_us/1e6 + seconds since the start, which is the device clock as the
// decoder unwraps it (continuous across a uint32 wrap of t_us) as long as no
// clock fault is configured. The device clock itself is in t_device /
// camera_t_device with device_epoch / camera_epoch (resets before the sample).
//
// Faults (all off by default), for tests of the tracker's pose status:
//   * device_reset_at: the device restarts (wire-protocol.md "Device reset"):
//     nothing is sent for reset_gap seconds (frames due then, and CAMERA
//     frames exposed before the reset but read out after it, are lost); the
//     firmware then sends its boot banner (TEXT, seq 0) first, every per-type
//     seq starts again at 0 and t_us at reset_t0_us + the time since it came
//     back. The physical motion and the IMU's biases go on through it.
//   * clock_jump_at / clock_jump_by: from that moment on the device clock
//     reads clock_jump_by seconds more (frames keep their rate and seq). A
//     jump of 2^31 µs (35.8 min) or more looks like a backward jump on the
//     wire (t_us is a uint32 of µs); t_device is the clock the device meant.
//   * saturate_from / saturate_duration: every IMU count on all six axes is
//     driven to ±imu_count_limit (the sign of the reading) for that interval,
//     as a shock or a sensor fault does; imu_saturated marks those samples.
//   * blackout_from / blackout_duration: no blob at all in any camera, marker
//     or spurious (CAMERA frames are still sent, every slot empty). Unlike an
//     occlusion of all markers, which leaves spurious blobs.
//
// An imperfect sensor unit (for the online calibration):
//   * camera_stamp_offset: CAMERA frames carry t_us = exposure + this (a
//     read-out delay nobody measured); camera_t stays the true exposure.
//   * rig_marker_offset: the rig file written puts every marker this much
//     (B) from where the LEDs are relative to the IMU (an IMU mounted a few
//     mm from where the rig says); the truth is the IMU's true pose.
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

ScenarioKind parse_scenario_kind(const std::string& s);

/// Default rig: two Wiimote-like cameras (1024×768, f = 1330 px, principal
/// point at the centre, no distortion), camera 1 ("left") 0.25 m to the left
/// of camera 0 ("right", the reference C) and turned 10° towards it (optical
/// axes cross at 1.4 m); the three markers of the rig-file example; ADIS16355
/// figures; pixel noise 0.5 px; gravity [0, 9.81, 0] in C (y down).
Rig default_rig(double imu_rate = 250.0, double camera_rate = 25.0);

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
  // Faults (see the file comment), seconds since the start; absent: none.
  std::optional<double> device_reset_at;  // the device restarts
  double reset_gap = 0.2;                 // s without frames while it reboots
  std::uint32_t reset_t0_us = 0;          // device clock when it is back
  bool reset_banner = true;               // false: no banner after the reset (reset seen by the clock alone)
  std::optional<double> clock_jump_at;    // the device clock jumps forward ...
  double clock_jump_by = 0.0;             // ... by this many seconds (> 0, at most a day)
  std::optional<double> saturate_from;    // IMU counts at ±imu_count_limit ...
  double saturate_duration = 0.0;         // ... for this long
  std::optional<double> blackout_from;    // no blobs in any camera ...
  double blackout_duration = 0.0;         // ... for this long
  double camera_stamp_offset = 0.0;       // s, CAMERA stamps − exposure (|·| ≤ 0.05)
  Vec3 rig_marker_offset = Vec3::Zero();  // m, the rig file's markers − the true ones (|·| ≤ 0.1)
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
  // The device clock at every IMU sample (s, unwrapped within its epoch:
  // t0_us/1e6 + time since the start [+ clock_jump_by], or after a reset
  // reset_t0_us/1e6 + time since the device came back [+ clock_jump_by]);
  // NaN for samples the device never sent (during the reboot). Equal to t
  // without clock faults. On the wire, t_us = round(t_device·1e6) mod 2^32.
  std::vector<double> t_device;
  std::vector<std::uint8_t> device_epoch;   // device resets before the sample (0 or 1)
  std::vector<std::uint8_t> imu_sent;       // 1: its IMU frame is in the stream
  std::vector<std::uint8_t> imu_saturated;  // 1: a count at ±imu_count_limit
  // The same for the camera frames (exposure instants).
  std::vector<double> camera_t_device;
  std::vector<std::uint8_t> camera_epoch, camera_sent;
  // Fault landmarks (indices into t / camera_t; -1 or NaN: none).
  int reset_index = -1;         // first IMU sample sent after the reset
  int camera_reset_index = -1;  // first camera frame sent after the reset
  int clock_jump_index = -1;    // first IMU sample on the jumped clock
  double t_reset = std::numeric_limits<double>::quiet_NaN();  // the device stops (output time base)
  double t_boot = std::numeric_limits<double>::quiet_NaN();   // its boot banner (output time base)
  // Recorded poses (BROAD): X_C = R_C_W·X_W + t_C_W for their world frame W
  // (ENU); identity for the synthetic scenarios.
  Mat3 R_C_W = Mat3::Identity();
  Vec3 t_C_W = Vec3::Zero();
};

namespace detail {

std::string fmt_num(double x);

/// One frame of the merged stream, ordered by (key, prio): key is the µs
/// since the start at which the firmware sends it.
struct StreamEvent {
  std::int64_t key = 0;
  int prio = 0;  // 0 text, 1 IMU, 2 resolver, 3 camera: a camera frame follows IMU frames of equal key
  FrameType type = FrameType::Imu;
  std::uint32_t t_us = 0;
  std::size_t index = 0;
  bool reset_seq = false;  // the device restarted: every seq counter back to 0 before this frame
};

inline std::uint32_t device_us(std::uint32_t t0_us, std::int64_t rel_us) {
  return static_cast<std::uint32_t>((static_cast<std::uint64_t>(t0_us) + static_cast<std::uint64_t>(rel_us)) &
                                    0xFFFFFFFFull);
}

inline double device_s(std::uint32_t t0_us, std::int64_t rel_us) {
  return static_cast<double>(static_cast<std::int64_t>(t0_us) + rel_us) * 1e-6;
}

/// Sorts the events and writes them with per-type sequence counters.
std::vector<std::uint8_t> write_stream(std::vector<StreamEvent>& ev, const std::vector<ImuPayload>& imu,
                                       const std::vector<CameraPayload>& cam,
                                       const std::vector<std::int32_t>& res, const std::string& banner);

/// The device clock of a scenario with its faults: where a sample instant
/// (µs since the start) falls on it, and whether the device is up to send.
struct DeviceClock {
  std::uint32_t t0_us = 0;
  bool has_reset = false;
  std::int64_t reset_rel = 0, boot_rel = 0;  // the device stops at reset_rel, is back at boot_rel
  std::uint32_t reset_t0_us = 0;
  bool has_jump = false;
  std::int64_t jump_rel = 0, jump_us = 0;

  DeviceClock(std::uint32_t t0, const std::optional<double>& reset_at, double gap, std::uint32_t reset_t0,
              const std::optional<double>& jump_at, double jump_by)
      : t0_us(t0), reset_t0_us(reset_t0) {
    if (reset_at) {
      has_reset = true;
      reset_rel = std::llround(*reset_at * 1e6);
      boot_rel = reset_rel + std::llround(gap * 1e6);
    }
    if (jump_at) {
      has_jump = true;
      jump_rel = std::llround(*jump_at * 1e6);
      jump_us = std::llround(jump_by * 1e6);
    }
  }

  int epoch(std::int64_t rel) const { return has_reset && rel >= reset_rel ? 1 : 0; }
  bool up(std::int64_t rel) const { return !has_reset || rel < reset_rel || rel >= boot_rel; }
  /// A frame sampled at `rel` and due on the wire at `key` goes out: the
  /// device was up at both and did not restart in between (a CAMERA frame
  /// exposed before the reset is lost with the reset).
  bool sends(std::int64_t rel, std::int64_t key) const { return up(rel) && up(key) && epoch(rel) == epoch(key); }
  /// The device's µs at `rel` (unwrapped within its epoch; the wire carries it mod 2^32).
  std::int64_t device_us(std::int64_t rel) const {
    const bool after = epoch(rel) == 1;
    const std::int64_t start = after ? reset_rel : 0;
    std::int64_t d = after ? static_cast<std::int64_t>(reset_t0_us) + (rel - boot_rel)
                           : static_cast<std::int64_t>(t0_us) + rel;
    if (has_jump && rel >= jump_rel && jump_rel >= start) d += jump_us;
    return d;
  }
  std::uint32_t wire_us(std::int64_t rel) const {
    return static_cast<std::uint32_t>(static_cast<std::uint64_t>(device_us(rel)) & 0xFFFFFFFFull);
  }
};

}  // namespace detail

/// Throws Error with a sentence naming the first bad setting.
void validate(const ScenarioConfig& c);

/// The rig the scenario writes: the configured (or default) rig with the
/// scenario's rates, noise overrides and gravity choice.
Rig scenario_rig(const ScenarioConfig& c, Vec3* G);

std::unique_ptr<Trajectory> make_trajectory(const ScenarioConfig& c);

ScenarioOutput run_scenario(const ScenarioConfig& c);

}  // namespace oitrack::sim
