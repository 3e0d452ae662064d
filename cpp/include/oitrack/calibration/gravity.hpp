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
#include "oitrack/model/rest_detector.hpp"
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
  double duration = 0.0;      // s
  double attitude_var = 0.0;  // rad² per axis, of q: the frames' own, averaged (independent pixel noise)
};

namespace detail {

inline std::string fmt_g(double x) {
  char b[48];
  std::snprintf(b, sizeof b, "%.4g", x);
  return b;
}

/// The per-sample σ of an IMU axis at rest: white noise of density `noise`
/// sampled at `rate`, plus the quantisation of one count `scale`.
inline double sample_sigma(double noise, double scale, double rate) {
  return std::hypot(noise * std::sqrt(rate), scale / std::sqrt(12.0));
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
GravityEstimate estimate_gravity_detailed(const Rig& rig, const std::vector<ImuSample>& imu,
                                          const std::vector<BlobSet>& frames, const GravityOptions& opt = {});

/// G in camera 0's frame (m/s², pointing to the ground) from a recording at rest.
Vec3 estimate_gravity(const Rig& rig, const std::vector<ImuSample>& imu, const std::vector<BlobSet>& frames,
                      const GravityOptions& opt = {});

// ---------------------------------------------------------------------------
// Gravity and the accelerometer bias from several rest poses. At rest i the
// model (10) gives  ā_i = a_b − R(q_i)ᵀ G,  linear in (G, a_b). One pose
// determines only G − R(q)·a_b (the bias is absorbed into G, as above); poses
// tilted about two different axes separate them. Each rest is a window of the
// recording that estimate_gravity_detailed accepts (its stillness tests are
// the one rest criterion); windows at the same attitude are one pose.

struct GravityBiasOptions {
  GravityOptions rest;          // per-window acceptance (its accel_bias_B is not used)
  double window_s = 1.0;        // recordings are cut into windows this long
  double same_pose_rad = 0.087;  // windows within 5° of attitude are one pose
  int min_poses = 3;
  double max_bias_sigma = 0.03;  // m/s² per axis: refused beyond this
};

struct GravityBiasEstimate {
  Vec3 gravity_C = Vec3::Zero(), accel_bias_B = Vec3::Zero();  // m/s²
  Vec3 gravity_sigma_C = Vec3::Zero(), accel_bias_sigma_B = Vec3::Zero();  // 1σ per axis
  int windows = 0;           // still windows used
  int poses = 0;             // distinct attitudes among them
  double max_tilt_rad = 0.0;  // largest angle between two poses' gravity directions in B
  double rms_residual = 0.0;  // m/s², of ā_i against the fit
  double chi2_dof = 0.0;      // the residual against the model's noise (1: as expected)
};

/// One attitude the unit rested in: its still windows pooled.
struct RestPose {
  Quat q = Quat::Identity();
  Vec3 mean_accel_B = Vec3::Zero();
  double n_imu = 0.0;         // IMU samples
  double attitude_var = 0.0;  // rad² per axis, of q
};

/// The still windows of one recording (window_s long), each as estimate_gravity_detailed sees it.
/// Windows that are not at rest, or show too few identified frames, are left out.
std::vector<GravityEstimate> rest_windows(const Rig& rig, const std::vector<ImuSample>& imu,
                                          const std::vector<BlobSet>& frames, const GravityBiasOptions& opt);

/// The rest windows grouped by attitude (within opt.same_pose_rad), pooled
/// with their IMU sample counts as weights.
std::vector<RestPose> rest_poses(const std::vector<GravityEstimate>& windows, const GravityBiasOptions& opt);

/// Gravity in C and the accelerometer bias in B from rest poses at several
/// attitudes (rest_poses of `windows` still windows; see above). Throws Error
/// saying which poses to add when they do not determine the bias.
GravityBiasEstimate estimate_gravity_and_bias(const Rig& rig, const std::vector<RestPose>& poses, int windows,
                                              const GravityBiasOptions& opt = {});

/// The same from the still windows themselves.
GravityBiasEstimate estimate_gravity_and_bias(const Rig& rig, const std::vector<GravityEstimate>& windows,
                                              const GravityBiasOptions& opt = {});

}  // namespace oitrack
