#pragma once
// BROAD trials (../shared/data/broad/README.md) as wire-protocol streams:
// the real IMU samples become IMU frames; the optical (OptiTrack) pose is the
// ground truth and, through a virtual stereo rig placed to see the whole
// motion and virtual markers on the body, gives the CAMERA frames at 25 Hz
// (interpolated between the 285.714 Hz samples: a non-integer rate ratio).
// The HDF5 reading is in Python (python/oitrack/broad.py).
//
// myon aktos-t figures used for the rig (BroadConfig defaults):
//   * count scales for ±2000 °/s and ±16 g in int16 (1.065e-3 rad/s and
//     4.79e-3 m/s² per count): the fast-translation trial peaks at 7.4 rad/s
//     and 52 m/s², far from saturating; the quantisation (σ = scale/√12) is
//     well below the sensor noise.
//   * white noise estimated from the rest phase before the movement of the
//     three trials (standard deviation of first differences / √2, divided by
//     √285.714 Hz): gyro 0.9–1.3e-4 rad/s/√Hz → 1.1e-4 (0.0063 °/s/√Hz);
//     accelerometer 2.5–4.4e-3 m/s²/√Hz (z the noisiest) → 3.3e-3
//     (0.34 mg/√Hz).
//   * bias random walks: not measurable from these short trials; the
//     rig-file example's tuning values (1e-4 rad/s²/√Hz, 1e-3 m/s³/√Hz).
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "oitrack/error.hpp"
#include "oitrack/sim/scenario.hpp"

namespace oitrack::sim {

constexpr double kBroadRate = 2000.0 / 7.0;                       // 285.714 Hz
constexpr double kMyonGyroScale = 2000.0 * kDeg / 32767.0;         // rad/s per count
constexpr double kMyonAccelScale = 16.0 * kStandardGravity / 32767.0;  // m/s² per count
constexpr double kMyonGyroNoise = 1.1e-4;                          // rad/s/√Hz
constexpr double kMyonAccelNoise = 3.3e-3;                         // m/s²/√Hz

struct BroadInput {
  double rate = kBroadRate;            // Hz
  std::vector<double> t;               // s; empty: k / rate
  std::vector<Vec3> gyro, acc;         // B: rad/s, m/s² (specific force)
  std::vector<Vec3> opt_pos;           // ENU, m; NaN rows where the markers were lost
  std::vector<Vec4> opt_quat;          // body → ENU, scalar first (w, x, y, z)
  std::vector<std::uint8_t> movement;  // optional: 1 for movement-phase samples
};

struct BroadConfig {
  std::string name = "broad";
  std::uint64_t seed = 1;
  double camera_rate = 25.0;
  double camera_phase = 0.0;     // s after the first sample
  double readout_delay = 0.012;  // s
  double pixel_noise = 0.5;      // px
  int slots = 4;
  double spurious_rate = 0.0;
  std::vector<Occlusion> occlusions;  // seconds since the first sample
  bool boot_banner = true;
  std::uint32_t t0_us = 0;
  ImuSpec imu = [] {
    ImuSpec s;
    s.rate_hz = kBroadRate;
    s.gyro_scale = kMyonGyroScale;
    s.accel_scale = kMyonAccelScale;
    s.gyro_noise = kMyonGyroNoise;
    s.accel_noise = kMyonAccelNoise;
    s.gyro_bias_walk = 1e-4;
    s.accel_bias_walk = 1e-3;
    return s;
  }();
  std::vector<Vec3> markers;    // B; empty: the default rig's three markers
  double baseline_ratio = 0.3;  // stereo baseline / distance to the motion's centre
  double margin = 0.1;          // image fraction kept free at each border
  double min_distance = 0.8;    // m: the cameras never come closer than this to the motion's centre
  double gravity = 9.81;        // m/s², along −Up
};

namespace detail {

/// ENU → C for cameras looking horizontally at the motion along the
/// horizontal axis in which the motion is thinner: image x to the right,
/// image y down (−Up), optical axis North (or East).
Mat3 enu_to_camera(const Vec3& extent);

/// Stereo pair converging on (0, 0, d): camera 1 at (−b, 0, 0) turned by
/// atan(b/d) towards camera 0.
void place_stereo(Rig& rig, double d, double baseline_ratio);

}  // namespace detail

ScenarioOutput broad_to_stream(const BroadInput& in, const BroadConfig& cfg);

/// The same with the arrays as separate arguments (quaternions w, x, y, z).
ScenarioOutput broad_to_stream(const std::vector<double>& t, const std::vector<Vec3>& gyro,
                               const std::vector<Vec3>& acc, const std::vector<Vec3>& opt_pos,
                               const std::vector<Vec4>& opt_quat_wxyz, double rate, const BroadConfig& cfg,
                               const std::vector<std::uint8_t>& movement = {});

}  // namespace oitrack::sim
