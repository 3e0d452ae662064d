#pragma once
// The paper's "more precise calibration of the sensor unit" (§V): where the
// markers Bm_i are in the IMU body frame B. A recording with varied rotations
// (unlabeled blobs per camera frame, IMU samples) is processed in three
// stages; M is the frame of the markers' own geometry (initially the nominal
// rig.markers, re-aligned to them after every refinement).
//
//  1. Marker geometry in M: every frame is identified (identify_markers on the
//     nominal rig) and its pose (R_k, t_k) refined on the reprojection error;
//     then each marker m_i^M by Gauss–Newton over all frames (intersection),
//     alternating with the poses (resection) — a bundle adjustment with the
//     cameras fixed. The gauge is fixed by Umeyama-aligning m^M to the nominal
//     markers.
//  2. The gyro (hand-eye): for frame pairs (a, b), the optical increment
//     φ_M = log(R_aᵀR_b) and the integrated gyro φ_B = log(∏ exp((ω_m − ω_b)Δt))
//     satisfy φ_M = R_MB·φ_B (the body turns as one). R_MB by Wahba/Kabsch,
//     the gyro bias ω_b by least squares, alternated.
//  3. The accelerometer: the IMU origin moves as p(t) = c(t) + R_M(t)·r'
//     (c the markers' centroid, r' the IMU origin relative to it, in M), and
//     the model (10) gives p̈ = R(q)(a_m − a_b) + G with R(q) = R_M·R_MB. A
//     second divided difference of the camera-rate positions equals a
//     kernel-weighted integral of the acceleration,
//        DD[p]_k = (p₊ − p₀)/h₂ − (p₀ − p₋)/h₁ = ∫ K(s) p̈(s) ds,
//     K the hat function on [t₋, t₊] (exact for any spacing), so
//        DD[R_M]·r' + (∫K R ds)·a_b − (∫K ds)·G = ∫K R a_m ds − DD[c]
//     is linear in (r', a_b, G): the lever-arm term DD[R_M]·r' is the
//     ω×(ω×r) + α×r of the brief, integrated. The attitude between frames
//     comes from the gyro, aligned to the optical attitudes over a
//     sliding window, so its noise is averaged.
//  Finally Bm_i = R_MBᵀ(m_i^M − r), r = c^M + r'.
//
// Degenerate recordings (too little rotation about two axes, too little
// angular acceleration, too few identified frames) throw oitrack::Error with
// what to record instead.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "oitrack/calibration/gravity.hpp"
#include "oitrack/error.hpp"
#include "oitrack/model/measurement.hpp"
#include "oitrack/model/rig.hpp"
#include "oitrack/optical/absolute_orientation.hpp"
#include "oitrack/optical/identification.hpp"

namespace oitrack {

struct SensorUnitOptions {
  IdentifyOptions identify = [] {
    IdentifyOptions o;
    o.geometry_tol_m = 0.01;  // the nominal geometry may be off by this much
    return o;
  }();
  double pixel_noise = 0.0;        // px; 0: the rig's camera.pixel_noise
  int iterations = 4;              // resection/intersection alternations
  double rotation_lag_s = 0.6;     // frame-pair lag of the gyro hand-eye step
  double window_s = 0.2;           // half-width of the divided differences
  double attitude_window_s = 0.6;  // half-width of the gyro-to-optical attitude alignment
  double min_rotation_rad = 0.08;  // rms rotation increment needed about the second-best axis
  int min_frames = 100;            // identified frames needed
  bool use_gravity_hint = true;    // identify with the accelerometer and rig.gravity (when present)
};

struct SensorUnitCalibration {
  std::vector<Vec3> markers_B;      // the result: Bm_i, m
  std::vector<Vec3> markers_M;      // the markers in their own frame M (aligned to the nominal ones), m
  Quat q_MB = Quat::Identity();     // rotation B → M
  Vec3 imu_origin_M = Vec3::Zero(); // r: the IMU origin in M, m
  Vec3 imu_origin_sigma_M = Vec3::Zero();  // its standard deviation per axis (from the weights; windows overlap, so optimistic), m
  Vec3 gyro_bias_B = Vec3::Zero();  // rad/s
  Vec3 accel_bias_B = Vec3::Zero(); // m/s²
  Vec3 gravity_C = Vec3::Zero();    // G in C, m/s²
  double reprojection_rms_px = 0.0; // of the marker model over all frames
  double gyro_rms_rad = 0.0;        // residual of the rotation increments
  double accel_rms = 0.0;           // residual of the divided differences, m/s
  Vec3 rotation_spread_rad = Vec3::Zero();  // rms increment about the principal axes (descending)
  int frames = 0, frames_used = 0, rotation_pairs = 0, accel_windows = 0;
  std::string message;              // a summary for the user
};

namespace detail {

/// Integrates the gyro (bias removed) from ta to tb: the body-fixed increment
/// ΔR = R(ta)ᵀR(tb) as a quaternion. ω is linear between samples.
inline Quat integrate_gyro(const std::vector<ImuSample>& imu, double ta, double tb, const Vec3& bias) {
  Quat q = Quat::Identity();
  const std::size_t n = imu.size();
  if (n == 0 || !(tb > ta)) return q;
  // i: the last sample at or before ta (0 if none).
  auto it = std::upper_bound(imu.begin(), imu.end(), ta, [](double t, const ImuSample& s) { return t < s.t; });
  std::size_t i = it == imu.begin() ? 0 : static_cast<std::size_t>(it - imu.begin()) - 1;
  double t = ta;
  while (t < tb) {
    const double tn = i + 1 < n ? std::min(tb, std::max(t, imu[i + 1].t)) : tb;
    if (tn > t) {
      const double tm = 0.5 * (t + tn);
      Vec3 w = imu[i].gyro;
      if (i + 1 < n && tm > imu[i].t) {
        const double u = (tm - imu[i].t) / (imu[i + 1].t - imu[i].t);
        w = (1.0 - u) * imu[i].gyro + u * imu[i + 1].gyro;
      }
      q = (q * rotvec_to_quat((w - bias) * (tn - t))).normalized();  // midpoint of a linear ω
    }
    t = tn;
    if (i + 1 < n && imu[i + 1].t <= t) ++i;
  }
  return q;
}

/// Linear interpolation of the specific force at t.
inline Vec3 accel_at(const std::vector<ImuSample>& imu, double t) {
  auto it = std::upper_bound(imu.begin(), imu.end(), t, [](double x, const ImuSample& s) { return x < s.t; });
  if (it == imu.begin()) return imu.front().accel;
  if (it == imu.end()) return imu.back().accel;
  const ImuSample& a = *(it - 1);
  const ImuSample& b = *it;
  const double w = (t - a.t) / (b.t - a.t);
  return (1.0 - w) * a.accel + w * b.accel;
}

inline std::string fmt3(double x) {
  char b[48];
  std::snprintf(b, sizeof b, "%.3g", x);
  return b;
}

}  // namespace detail

/// Estimates the markers in B from a recording with varied rotations (see the
/// top of this file). `frames` are the camera frames (unlabeled blobs, t the
/// exposure time on the IMU's clock), `imu` the IMU samples (physical units),
/// both in time order. Throws Error naming what to fix.
SensorUnitCalibration calibrate_sensor_unit(const Rig& rig, const std::vector<ImuSample>& imu,
                                            const std::vector<BlobSet>& frames,
                                            const SensorUnitOptions& opt = {});

}  // namespace oitrack
