#pragma once
// The tracker: decoded frames in, one pose per IMU frame out. It owns an
// Estimator (RIEKF, MEKF, indirect EKF or optical only) and does everything
// around it that a real stream needs (model.md §III-C and wire-protocol.md):
//
// Timing (continuous-discrete, §III-C)
//   * A prediction at every IMU sample. Input hold: over (t_{k−1}, t_k] the
//     input is the mean ½(u_{k−1} + u_k) of the two samples that bound the
//     interval (first-order hold, integrated as a constant: the trapezoidal
//     rule), u_k alone for the very first sample. The pose at t_k therefore
//     uses u_k, whose timestamp is t_k: causal.
//   * A CAMERA exposure at t_c inside (t_{k−1}, t_k]: propagate to t_c with
//     that interval's hold, correct, propagate on to t_k. Any rate ratio.
//   * A CAMERA frame ahead of the newest IMU sample waits (pending) until an
//     IMU sample passes its time. One that arrives after IMU frames with later
//     timestamps (late, ≤ history_s): the state is rewound to the last history
//     entry at or before t_c, the frame applied there, and every later IMU
//     sample (and any later camera frame) re-applied, so the next estimate
//     includes it. Frames older than history_s, than the ring, or than the
//     last (re)initialisation are counted (camera_too_old) and dropped.
//   * History: a fixed ring of (t, u, x, P) per IMU sample, sized at
//     construction from history_s and max_imu_rate_hz; camera frames (blob
//     sets) in a fixed ring too. No heap per sample.
// Output is causal: the pose for an IMU frame uses only measurements with
// timestamps ≤ its t that had arrived by then.
//
// Initialisation
//   * From the first CAMERA frame whose markers identify_markers finds in ≥ 2
//     cameras (triangulation + Umeyama): p̂, q̂ from the fit; v̂ = 0 with σ
//     init_sigma_v; â_b = 0 with σ init_sigma_ba; ω̂_b = 0 with σ
//     init_sigma_bw (or the mean gyro at rest, see below). P₀ is built in a
//     standard perturbation (p = p̂ + δp, v = v̂ + δv, q = exp(θ/2)∗q̂ with θ in
//     C, biases additive in B) from the identification's covariance of [p; θ]
//     and these priors, and mapped to the estimator's own error definition by
//     the Jacobian of Estimator::error() at x̂₀ (central differences), so the
//     tracker needs no knowledge of a filter's convention.
//   * Gravity from the rig; where the rig has none, the unit must rest first:
//     over rest_duration_s the per-axis standard deviations of gyro and accel
//     stay below thresholds (from the rig's noise densities), the optical
//     poses identified in that window agree within their covariances, then
//     G_C = −R(q̂)·mean(f) and ω̂_b = mean(ω_m). No pose before that.
//
// Association and robustness
//   * Tracking: the Associator (association.hpp): χ²(2) gate on S = HPHᵀ + R,
//     global-nearest-neighbour assignment, ambiguity rejection, batch NIS.
//   * At start, after lost_after_s without a correction, when the position σ
//     exceeds max_track_sigma, or after a divergence: identify_markers. After
//     a loss, an identified pose that agrees with the (coasted) prediction is
//     used as a correction; otherwise the filter is re-initialised on it
//     (v̂ = 0), keeping the biases when they are plausible (within 4σ of their
//     priors), the last (re)initialisation is over 2 s old and it is not a
//     divergence.
//   * Coasting: no correction for coast_after_s → flag kCoasting; the IMU
//     alone carries the estimate and P grows.
//   * Divergence: max_nis_failures consecutive camera frames whose batch NIS
//     fails or whose blobs (≥ 3) all fall outside the gates, a non-finite state or covariance, or σ_p > diverge_sigma_p /
//     σ_v > diverge_sigma_v: the pose is held at the last finite value with
//     v = 0 and a reset covariance, flagged kDiverged, and the next identified
//     frame re-initialises. A non-finite pose is never output.
//
// Pose status (tracker-cli.md, filter/pose_status.hpp), decided causally for
// every pose from the track's own state:
//   * INVALID: the pose is held (divergence, a forward jump of the IMU clock
//     beyond max_imu_gap_s, a device reset, a saturated IMU sample: a bound,
//     not a reading) until the next identified frame
//     re-initialises; the track is lost (identifying again); the IMU was
//     saturated since the last accepted camera frame; the last frame's
//     innovations failed the NIS test; the filter has not converged since
//     its (re-)initialisation (fewer than five corrections, or position σ >
//     ok_sigma_p or attitude σ > ok_sigma_deg); or the IMU alone has carried it for longer than
//     coast_limit_s.
//   * COASTING: otherwise, when no camera frame was accepted within two
//     camera periods (the rig's camera.rate_hz).
//   * OK: otherwise.
// A held pose is the last corrected state (never a blown-up one), v = 0,
// and is not propagated: a consumer that ignores the status still never
// sees a pose run away.
//
// Device reset (Frame::device_epoch changes, wire-protocol.md): the pose is
// held, history and camera rings are cleared (nothing from the old clock is
// re-applied) and the next identified CAMERA frame re-initialises.
//
// OpticalOnly runs through the same tracker: every frame is identified and
// its observations fitted (triangulation + Umeyama), the pose held between
// frames.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/LU>

#include "oitrack/error.hpp"
#include "oitrack/filter/association.hpp"
#include "oitrack/filter/estimator.hpp"
#include "oitrack/filter/indirect_ekf.hpp"
#include "oitrack/filter/mekf.hpp"
#include "oitrack/filter/optical_only.hpp"
#include "oitrack/filter/pose_status.hpp"
#include "oitrack/filter/riekf.hpp"
#include "oitrack/filter/state.hpp"
#include "oitrack/io/frame.hpp"
#include "oitrack/model/measurement.hpp"
#include "oitrack/model/rig.hpp"
#include "oitrack/optical/identification.hpp"

namespace oitrack {

inline EstimatorKind parse_estimator_kind(const std::string& s) {
  if (s == "riekf") return EstimatorKind::RIEKF;
  if (s == "mekf") return EstimatorKind::MEKF;
  if (s == "indirect" || s == "indirect_ekf" || s == "iekf") return EstimatorKind::IndirectEKF;
  if (s == "optical" || s == "optical_only") return EstimatorKind::OpticalOnly;
  throw Error("unknown filter '" + s + "' (expected riekf, mekf, indirect or optical).");
}

inline std::unique_ptr<Estimator> make_estimator(EstimatorKind kind, const Rig& rig, const FilterConfig& cfg) {
  switch (kind) {
    case EstimatorKind::RIEKF: return std::make_unique<Riekf>(rig, cfg);
    case EstimatorKind::MEKF: return std::make_unique<Mekf>(rig, cfg);
    case EstimatorKind::IndirectEKF: return std::make_unique<IndirectEkf>(rig, cfg);
    case EstimatorKind::OpticalOnly: return std::make_unique<OpticalOnly>(rig, cfg);
  }
  throw Error("make_estimator: unknown estimator kind.");
}

struct TrackerOptions {
  EstimatorKind kind = EstimatorKind::RIEKF;
  double history_s = 0.15;        // how late a CAMERA frame may be (≥ the protocol's 0.1 s)
  double max_imu_rate_hz = 0.0;   // sizes the history ring; 0: max(1000, 2 × rig rate)
  double max_camera_rate_hz = 0.0;  // sizes the camera ring; 0: max(200, 2 × rig rate)
  double gate_chi2 = 13.8155;     // per-pair gate, χ²(2) 99.9 %
  double ambiguity_margin = 8.0;  // Δd² below which two arrangements are ambiguous
  double batch_prob = 0.999;      // batch NIS test
  double coast_after_s = 0.1;     // no correction for this long → kCoasting
  double lost_after_s = 0.5;      // no correction for this long → identify again
  double max_track_sigma = 0.05;  // m: position σ above which association is not trusted
  int max_nis_failures = 5;       // consecutive batch-NIS failures → divergence
  double diverge_sigma_p = 100.0;  // m
  double diverge_sigma_v = 50.0;   // m/s
  double rest_duration_s = 1.0;   // rest needed at the start when the rig has no gravity
  double rest_gyro_std = 0.0;     // rad/s per axis; 0: max(3 ξω √rate, 0.005)
  double rest_accel_std = 0.0;    // m/s² per axis; 0: max(3 ξa √rate, 0.05)
  double init_sigma_v = 0.5;      // m/s, prior on v at initialisation
  double init_sigma_ba = 0.3;     // m/s², prior on the accelerometer bias
  double init_sigma_bw = 0.0175;  // rad/s (1 °/s), prior on the gyro bias
  double pixel_noise = 0.0;       // px; 0: the rig's ξy
  // Pose status (tracker-cli.md "Pose status").
  double coast_limit_s = 0.5;     // IMU-only beyond this since the last accepted camera frame → INVALID
  double ok_sigma_p = 0.003;      // m: position σ (largest axis) above which a pose is not verified
  double ok_sigma_deg = 1.0;      // °: attitude σ above which a pose is not verified
  double max_imu_gap_s = 0.25;    // s: an IMU clock jump beyond this holds the pose and re-initialises
  // An IMU shock: the specific force changes between two samples faster than
  // this (m/s³). A hand-held tool's rigid motion stays below a few thousand
  // (BROAD's fast trials: 2,000–7,300 at most); an impact on the housing
  // rings the sensor at tens of thousands. The sample is doubted in the
  // filter (estimator.hpp) and poses are INVALID ("shock") until the next
  // accepted camera frame. 0: off.
  double shock_jerk = 2.0e4;
  // Online calibration by state augmentation (online_calibration.hpp; the
  // RIEKF and the MEKF): the camera time offset beyond the rig's
  // camera.time_offset, and the IMU's position relative to the markers
  // (observable only while the tool rotates; harmless while it does not,
  // since the pose is of the markers' frame by default).
  bool calib_time_offset = true;
  bool calib_imu_position = true;
  double calib_sigma_time_offset = 0.01;   // s, prior σ
  double calib_sigma_imu_position = 0.02;  // m, prior σ per axis
  // The frame the pose is of: true (default), the body frame B as the rig's
  // markers define it (where the rig says the IMU is: the tool as designed);
  // false, the IMU's own frame as the online calibration locates it. They
  // differ by the online marker offset b̂ only, so they are the same without
  // calib_imu_position. The IMU's own origin stays as uncertain as b̂ until
  // the tool turns, while the markers' frame is known from the first frames.
  bool pose_in_marker_frame = true;
  // Noise overrides for the filter (0: the rig's figures).
  double accel_noise = 0.0, gyro_noise = 0.0, accel_bias_walk = 0.0, gyro_bias_walk = 0.0;
};

struct Estimate {
  // Flag bits.
  static constexpr std::uint32_t kCoasting = 1u << 0;          // no correction for coast_after_s
  static constexpr std::uint32_t kJustInitialised = 1u << 1;   // first pose after the initialisation
  static constexpr std::uint32_t kReinitialised = 1u << 2;     // first pose after a re-initialisation
  static constexpr std::uint32_t kLost = 1u << 3;              // track lost: identifying again
  static constexpr std::uint32_t kCorrected = 1u << 4;         // a camera correction since the last pose
  static constexpr std::uint32_t kLateCorrection = 1u << 5;    // a late frame folded in since the last pose
  static constexpr std::uint32_t kDiverged = 1u << 6;          // divergence detected, pose held
  static constexpr std::uint32_t kBatchRejected = 1u << 7;     // a batch failed the NIS test since the last pose

  double t = 0.0;
  Vec3 p = Vec3::Zero(), v = Vec3::Zero();
  Quat q = Quat::Identity();
  Vec3 ba = Vec3::Zero(), bw = Vec3::Zero();
  Vec3 w_body = Vec3::Zero();  // ω_m − ω̂_b, B, rad/s
  Vec3 a = Vec3::Zero();       // G + R(q̂)(a_m − â_b): acceleration in C, m/s²
  Vec15 P_diag = Vec15::Zero();  // in the estimator's error definition (position: of the reported point)
  // Online calibration (zero when off): [t̂_d (s), b̂ (m, B)] and their σ.
  VecC calib = VecC::Zero(), calib_sigma = VecC::Zero();
  std::uint32_t flags = 0;
  PoseStatus status = PoseStatus::Invalid;
  std::uint32_t reasons = 0;  // status_reason bits: why it is not OK
};

constexpr std::uint32_t kCoasting = Estimate::kCoasting;
constexpr std::uint32_t kJustInitialised = Estimate::kJustInitialised;
constexpr std::uint32_t kReinitialised = Estimate::kReinitialised;
constexpr std::uint32_t kLost = Estimate::kLost;
constexpr std::uint32_t kCorrected = Estimate::kCorrected;
constexpr std::uint32_t kLateCorrection = Estimate::kLateCorrection;
constexpr std::uint32_t kDiverged = Estimate::kDiverged;
constexpr std::uint32_t kBatchRejected = Estimate::kBatchRejected;

struct TrackerStats {
  std::uint64_t imu = 0, camera = 0, resolver = 0, text = 0, other = 0;
  std::uint64_t imu_out_of_order = 0;   // IMU frames not newer than the last one: dropped
  std::uint64_t imu_invalid = 0;        // non-finite IMU values: dropped
  std::uint64_t poses = 0;              // estimates output
  std::uint64_t corrections = 0;        // camera corrections applied
  std::uint64_t observations_used = 0;  // (marker, camera) observations in them
  std::uint64_t blobs_rejected = 0;     // blobs not associated while tracking (spurious, gated, ambiguous)
  std::uint64_t ambiguous = 0;          // pairs dropped as ambiguous
  std::uint64_t nis_removed = 0;        // pairs removed by the batch NIS test
  std::uint64_t batches_rejected = 0;   // camera frames whose batch failed the NIS test
  std::uint64_t camera_late = 0;        // arrived after a newer IMU frame: rewound and re-propagated
  std::uint64_t camera_too_old = 0;     // older than the history (or the last initialisation): dropped
  std::uint64_t camera_pending = 0;     // ahead of the IMU: waited for it
  std::uint64_t camera_overflow = 0;    // dropped because the camera ring was full
  std::uint64_t camera_no_markers = 0;  // frames that gave no correction while initialised
  std::uint64_t camera_reapplied = 0;   // frames re-applied during a re-propagation
  std::uint64_t identifications = 0;    // identify_markers calls that succeeded
  std::uint64_t init_attempts = 0;      // frames tried for the initialisation
  std::uint64_t reinitialisations = 0;
  std::uint64_t reacquisitions = 0;     // lost track regained by a correction (no re-init)
  std::uint64_t divergences = 0;
  std::uint64_t status_ok = 0, status_coasting = 0, status_invalid = 0;  // poses by PoseStatus
  std::uint64_t clock_jumps = 0;        // forward IMU clock jumps beyond max_imu_gap_s: pose held
  std::uint64_t device_resets = 0;      // device resets seen (Frame::device_epoch)
  std::uint64_t imu_saturated = 0;      // IMU samples with a count at the sensor's range
  std::uint64_t imu_shocks = 0;         // IMU samples flagged as a shock (TrackerOptions::shock_jerk)
  // Why identification failed before the first pose (for "never a silent zero").
  std::uint64_t id_fail_cameras = 0;    // markers in fewer than two cameras
  std::uint64_t id_fail_markers = 0;    // fewer than three markers seen by two cameras
  std::uint64_t id_fail_ambiguous = 0;  // several labelings fit equally well
  std::uint64_t id_fail_geometry = 0;   // no labeling matched the rig's markers
  std::uint64_t id_fail_residual = 0;   // the best labeling's residuals exceeded the gate
  std::uint64_t coasting_samples = 0;   // poses output with kCoasting
  std::uint64_t lost_samples = 0;       // poses output with kLost
  std::uint64_t rewinds = 0;            // history rewinds
  std::uint64_t repropagated_samples = 0;
  double init_time = std::nan("");      // device time of the (first) initialisation
  bool gravity_estimated = false;
  Vec3 gravity = Vec3::Zero();          // G in C used by the filter
  // Online calibration (tracker options calib_*): the newest estimate.
  bool calib_time_offset = false, calib_imu_position = false;
  bool pose_in_marker_frame = false;  // poses are of the rig's marker frame (p + R b̂)
  double rig_time_offset = 0.0;         // the rig's camera.time_offset, s
  VecC calib = VecC::Zero(), calib_sigma = VecC::Zero();
  double nis_sum = 0.0;                 // Σ batch NIS of the applied corrections
  std::uint64_t nis_dof = 0;            // Σ their degrees of freedom

  std::string summary() const {
    auto u = [](std::uint64_t v) { return std::to_string(v); };
    std::string s;
    s.reserve(512);
    s += "tracker: imu " + u(imu) + ", camera " + u(camera) + ", resolver " + u(resolver) + ", text " + u(text);
    s += "; poses " + u(poses) + " (status OK " + u(status_ok) + ", COASTING " + u(status_coasting) + ", INVALID " +
         u(status_invalid) + ")";
    s += "; corrections " + u(corrections) + " with " + u(observations_used) + " observations";
    if (nis_dof > 0) {
      char b[32];
      std::snprintf(b, sizeof b, "%.2f", nis_sum / static_cast<double>(nis_dof));
      s += " (NIS/dof " + std::string(b) + ")";
    }
    s += "; blobs rejected " + u(blobs_rejected) + ", ambiguous " + u(ambiguous) + ", NIS-removed " + u(nis_removed) +
         ", batches rejected " + u(batches_rejected);
    // A CAMERA frame read out after later IMU frames is normal (wire-protocol.md):
    // only the frames that could not be used are problems.
    s += "; camera frames applied at their exposure time " + u(camera_late + camera_pending);
    if (camera_too_old) s += ", too old for the history (dropped) " + u(camera_too_old);
    if (camera_overflow) s += ", dropped on a full camera ring " + u(camera_overflow);
    if (imu_out_of_order) s += "; imu out of order " + u(imu_out_of_order);
    if (imu_invalid) s += "; imu invalid " + u(imu_invalid);
    s += "; init attempts " + u(init_attempts) + ", re-initialisations " + u(reinitialisations) + ", re-acquisitions " +
         u(reacquisitions) + ", divergences " + u(divergences);
    if (clock_jumps) s += "; IMU clock jumps " + u(clock_jumps);
    if (device_resets) s += "; device resets " + u(device_resets);
    if (imu_saturated) s += "; IMU saturated samples " + u(imu_saturated);
    if (imu_shocks) s += "; IMU shocks " + u(imu_shocks);
    if (gravity_estimated) s += "; gravity estimated at rest";
    if (calib_time_offset || calib_imu_position) s += "; " + calibration_summary();
    if (poses == 0 && camera > 0) s += "; no pose: " + no_pose_cause(0.0);
    return s;
  }

  /// "online calibration: …" with the estimates and their σ.
  std::string calibration_summary() const {
    char b[256];
    std::string s = "online calibration:";
    if (calib_time_offset) {
      std::snprintf(b, sizeof b, " camera time offset %+.2f ± %.2f ms (stamps − exposure, rig %+.2f ms)",
                    1e3 * (rig_time_offset + calib[kCalT]), 1e3 * calib_sigma[kCalT], 1e3 * rig_time_offset);
      s += b;
    }
    if (calib_imu_position) {
      std::snprintf(b, sizeof b, "%s marker offset [%+.2f, %+.2f, %+.2f] ± [%.2f, %.2f, %.2f] mm (IMU frame)",
                    calib_time_offset ? "," : "", 1e3 * calib[kCalB], 1e3 * calib[kCalB + 1], 1e3 * calib[kCalB + 2],
                    1e3 * calib_sigma[kCalB], 1e3 * calib_sigma[kCalB + 1], 1e3 * calib_sigma[kCalB + 2]);
      s += b;
    }
    return s;
  }

  /// The most frequent reason why the markers could not be identified.
  std::string no_pose_cause(double pixel_noise) const {
    const std::uint64_t c[] = {id_fail_cameras, id_fail_markers, id_fail_ambiguous, id_fail_geometry, id_fail_residual};
    int k = -1;
    for (int i = 0; i < 5; ++i)
      if (c[i] > 0 && (k < 0 || c[i] > c[k])) k = i;
    char px[48] = "";
    if (pixel_noise > 0.0) std::snprintf(px, sizeof px, " for pixel_noise %.3g px", pixel_noise);
    std::string why;
    switch (k) {
      case 0: why = "the markers were seen in fewer than two cameras"; break;
      case 1: why = "fewer than three markers were seen by two cameras (occluded, out of view, or too few LEDs lit)"; break;
      case 2:
        why = "ambiguous labelings: several poses of the tool fit the blobs equally well (a symmetric marker layout; "
              "see `oitrack rig check`)";
        break;
      case 3: why = "no labeling of the blobs matches the rig's marker geometry (check `markers` and the stereo calibration)"; break;
      case 4: why = std::string("the best labeling's reprojection residuals are above the gate") + px; break;
      default:
        if (identifications > 0 && gravity_estimated == false && !std::isfinite(init_time))
          why = "waiting for the unit to rest (the rig has no gravity)";
        else
          why = "no CAMERA frame could be identified";
    }
    if (k >= 0) why += " (" + std::to_string(c[k]) + " of " + std::to_string(init_attempts) + " frames tried)";
    return why;
  }
};

/// One association the tracker used (for logs and tests).
struct AssociationRecord {
  double t = 0.0;
  int marker = 0, camera = 0;
  Vec2 px = Vec2::Zero();
  int source = 0;  // 0 tracking (gated GNN), 1 identification (init, re-acquisition, optical only)
};

/// Mean-preserving map between the standard perturbation δ_std (see the header
/// comment) and an estimator's error: J = ∂ error / ∂ δ_std at its state.
inline Mat15 error_jacobian(const Estimator& est) {
  const NavState x = est.state();
  Mat15 J;
  const double h = 1e-6;
  for (int k = 0; k < kErrDim; ++k) {
    Vec15 e[2];
    for (int s = 0; s < 2; ++s) {
      Vec15 d = Vec15::Zero();
      d[k] = s == 0 ? h : -h;
      NavState tr = x;
      tr.p = x.p + d.segment<3>(kP);
      tr.v = x.v + d.segment<3>(kV);
      tr.q = (quat_exp(0.5 * d.segment<3>(kQ)) * x.q).normalized();
      tr.ba = x.ba + d.segment<3>(kBA);
      tr.bw = x.bw + d.segment<3>(kBW);
      e[s] = est.error(tr);
    }
    J.col(k) = (e[0] - e[1]) / (2.0 * h);
  }
  return J;
}

class Tracker {
 public:
  Tracker(const Rig& rig, const TrackerOptions& opt = {}) : rig_(rig), opt_(opt) {
    OITRACK_CHECK(rig.n_cameras() >= 2, "Tracker: the rig needs at least two cameras.");
    OITRACK_CHECK(rig.n_markers() >= 3, "Tracker: the rig needs at least three markers.");
    OITRACK_CHECK(std::isfinite(opt.history_s) && opt.history_s >= 0.0 && opt.history_s <= 10.0,
                  "Tracker: history_s must be between 0 and 10 s.");
    OITRACK_CHECK(opt.gate_chi2 > 0.0 && opt.batch_prob > 0.0 && opt.batch_prob < 1.0,
                  "Tracker: gate_chi2 must be positive and batch_prob in (0, 1).");
    OITRACK_CHECK(opt.rest_duration_s > 0.0 && opt.rest_duration_s <= 60.0,
                  "Tracker: rest_duration_s must be in (0, 60] s.");
    cfg_ = FilterConfig::from_rig(rig);
    if (opt.accel_noise > 0.0) cfg_.accel_noise = opt.accel_noise;
    if (opt.gyro_noise > 0.0) cfg_.gyro_noise = opt.gyro_noise;
    if (opt.accel_bias_walk > 0.0) cfg_.accel_bias_walk = opt.accel_bias_walk;
    if (opt.gyro_bias_walk > 0.0) cfg_.gyro_bias_walk = opt.gyro_bias_walk;
    if (opt.pixel_noise > 0.0) cfg_.pixel_noise = opt.pixel_noise;
    sigma_px_ = cfg_.pixel_noise;
    gravity_known_ = rig.gravity.has_value();
    OITRACK_CHECK(std::isfinite(opt.calib_sigma_time_offset) && opt.calib_sigma_time_offset > 0.0 &&
                      opt.calib_sigma_time_offset <= 0.1,
                  "Tracker: calib_sigma_time_offset must be in (0, 0.1] s.");
    OITRACK_CHECK(std::isfinite(opt.calib_sigma_imu_position) && opt.calib_sigma_imu_position > 0.0 &&
                      opt.calib_sigma_imu_position <= 0.5,
                  "Tracker: calib_sigma_imu_position must be in (0, 0.5] m.");
    calib_opt_.time_offset = opt.calib_time_offset;
    calib_opt_.imu_position = opt.calib_imu_position;
    calib_opt_.sigma_time_offset = opt.calib_sigma_time_offset;
    calib_opt_.sigma_imu_position = opt.calib_sigma_imu_position;
    rig_id_ = rig_;
    est_ = new_estimator();
    stats_.rig_time_offset = rig.camera.time_offset;
    stats_.gravity = cfg_.gravity;
    OITRACK_CHECK(std::isfinite(opt.coast_limit_s) && opt.coast_limit_s > 0.0,
                  "Tracker: coast_limit_s must be positive.");
    OITRACK_CHECK(std::isfinite(opt.max_imu_gap_s) && opt.max_imu_gap_s > 0.0,
                  "Tracker: max_imu_gap_s must be positive.");
    OITRACK_CHECK(std::isfinite(opt.shock_jerk) && opt.shock_jerk >= 0.0, "Tracker: shock_jerk must be ≥ 0 (0: off).");
    cam_period2_ = 2.0 / rig.camera.rate_hz;
    {
      // The estimator's attitude error for a known small rotation (RIEKF:
      // the quaternion's vector part, θ/2; MEKF: θ).
      const double th = 1e-4;
      est_->initialize(NavState{}, Mat15::Identity(), 0.0);
      NavState tr;
      tr.q = quat_exp(Vec3(0.5 * th, 0.0, 0.0));
      const double e = est_->error(tr).segment<3>(kQ).norm();
      att_scale_ = e > 0.0 && std::isfinite(e) ? e / th : 1.0;
      est_ = new_estimator();
    }

    AssociationOptions ao;
    ao.gate_chi2 = opt.gate_chi2;
    ao.ambiguity_margin = opt.ambiguity_margin;
    ao.batch_prob = opt.batch_prob;
    assoc_.set_options(ao);

    const double imu_rate = opt.max_imu_rate_hz > 0.0 ? opt.max_imu_rate_hz : std::max(1000.0, 2.0 * rig.imu.rate_hz);
    const double cam_rate =
        opt.max_camera_rate_hz > 0.0 ? opt.max_camera_rate_hz : std::max(200.0, 2.0 * rig.camera.rate_hz);
    hist_.resize(static_cast<std::size_t>(std::ceil(opt.history_s * imu_rate)) + 4);
    events_.resize(static_cast<std::size_t>(std::ceil(opt.history_s * cam_rate)) + 8);
    order_.resize(events_.size());
    if (!gravity_known_) {
      rest_.resize(static_cast<std::size_t>(std::ceil(opt.rest_duration_s * imu_rate)) + 4);
      const double rate = rig.imu.rate_hz;
      rest_gyro_std_ = opt.rest_gyro_std > 0.0 ? opt.rest_gyro_std : std::max(3.0 * cfg_.gyro_noise * std::sqrt(rate), 0.005);
      rest_accel_std_ =
          opt.rest_accel_std > 0.0 ? opt.rest_accel_std : std::max(3.0 * cfg_.accel_noise * std::sqrt(rate), 0.05);
    }
  }

  Tracker(const Tracker&) = delete;
  Tracker& operator=(const Tracker&) = delete;

  /// Feeds one decoded frame. Returns true when an IMU frame produced a pose
  /// (only after initialisation), written to *out.
  bool push(const Frame& f, Estimate* out) {
    if (f.device_epoch != epoch_) {
      epoch_ = f.device_epoch;
      on_device_reset();
    }
    switch (f.type) {
      case FrameType::Imu: return push_imu(to_imu_sample(f, rig_.imu), out);
      case FrameType::Camera: push_camera(to_blob_set(f)); return false;
      case FrameType::Resolver: ++stats_.resolver; return false;
      case FrameType::Text: ++stats_.text; return false;
    }
    ++stats_.other;
    return false;
  }

  /// The same for samples already in physical units (tests, other front ends).
  bool push_imu(const ImuSample& u, Estimate* out) {
    ++stats_.imu;
    if (!std::isfinite(u.t) || !u.gyro.allFinite() || !u.accel.allFinite()) {
      ++stats_.imu_invalid;
      return false;
    }
    if (n_hist_ > 0 && !(u.t > hist_at(n_hist_ - 1).t)) {
      ++stats_.imu_out_of_order;
      return false;
    }
    if (u.saturated) ++stats_.imu_saturated;
    if (n_hist_ > 0 && u.t - hist_at(n_hist_ - 1).t > opt_.max_imu_gap_s) {
      // A forward jump of the IMU clock: never integrate across it.
      ++stats_.clock_jumps;
      if (initialized_) enter_hold(status_reason::kClockJump, hist_at(n_hist_ - 1).t);
      clear_rings();
    }
    // Append to the ring (the oldest entry falls out when it is full).
    if (n_hist_ == static_cast<int>(hist_.size())) {
      head_ = (head_ + 1) % static_cast<int>(hist_.size());
      --n_hist_;
    }
    Entry& e = hist_at(n_hist_);
    ++n_hist_;
    e.t = u.t;
    e.u = u;
    if (n_hist_ > 1 && opt_.shock_jerk > 0.0) {
      const ImuSample& prev = hist_at(n_hist_ - 2).u;
      if ((u.accel - prev.accel).norm() > opt_.shock_jerk * (u.t - prev.t)) {
        e.u.shock = true;
        ++stats_.imu_shocks;
      }
    }
    e.has_state = false;
    e.flags = 0;
    prune_events();

    int start = n_hist_ - 1;
    if (!initialized_ && !gravity_known_) {
      double t_init;
      if (rest_update(u, &t_init)) start = first_index_at_or_after(t_init);
    }
    forward_from(start);
    if (!initialized_) return false;
    const Entry& h = hist_at(n_hist_ - 1);
    if (!h.has_state) return false;
    if (out) fill_estimate(h, out);
    return true;
  }

  void push_camera(const BlobSet& stamped) {
    ++stats_.camera;
    if (!std::isfinite(stamped.t)) return;
    // On the IMU's clock: the exposure is the stamp less the rig's offset and
    // the online estimate of the rest (fixed per frame, so the history stays
    // ordered; the filter accounts for later changes of the estimate).
    const double used = calib_on_ ? est_->calibration()->time_offset() : 0.0;
    BlobSet bs = stamped;
    bs.t -= rig_.camera.time_offset + used;
    if (!std::isfinite(first_camera_t_)) first_camera_t_ = bs.t;
    const double newest = n_hist_ > 0 ? hist_at(n_hist_ - 1).t : -std::numeric_limits<double>::infinity();
    if (bs.t > newest) {
      // Ahead of the IMU: wait until an IMU sample passes it.
      if (insert_event(bs, used) >= 0) ++stats_.camera_pending;
      return;
    }
    // Late: rewind, apply, re-propagate.
    const double oldest_ok = std::max(newest - opt_.history_s, hist_at(0).t);
    if (bs.t < oldest_ok || (initialized_ && bs.t < anchor_t_)) {
      ++stats_.camera_too_old;
      return;
    }
    const int ev = insert_event(bs, used);
    if (ev < 0) return;
    events_[static_cast<std::size_t>(ev)].late = true;
    ++stats_.camera_late;
    ++stats_.rewinds;
    next_flags_ |= kLateCorrection;
    if (initialized_) {
      // The newest history entry at or before t_c that carries a state not
      // older than the last (re)initialisation; else the initialisation anchor.
      int k = -1;
      for (int j = n_hist_ - 1; j >= 0; --j) {
        const Entry& h = hist_at(j);
        if (h.t <= bs.t) {
          if (h.has_state && h.t >= anchor_t_) k = j;
          break;
        }
      }
      double t0;
      if (k >= 0) {
        const Entry& h = hist_at(k);
        est_->restore(h.x, h.P, h.t);
        if (calib_on_) est_->set_calibration(h.cal);
        restore_status(h.st, h.x);
        t0 = h.t;
      } else {
        est_->restore(anchor_x_, anchor_P_, anchor_t_);
        if (calib_on_) est_->set_calibration(anchor_cal_);
        restore_status(anchor_st_, anchor_x_);
        t0 = anchor_t_;
        k = first_index_at_or_after(anchor_t_);
      }
      unapply_events_after(t0);
      stats_.repropagated_samples += static_cast<std::uint64_t>(n_hist_ - k);
      forward_from(k);
    } else {
      forward_from(first_index_at_or_after(bs.t));
    }
  }

  /// Once, some seconds after the first CAMERA frame without any pose: a
  /// one-line reason (never a silent zero). True when *msg was set.
  bool take_warning(std::string* msg) {
    if (warning_.empty()) return false;
    *msg = std::move(warning_);
    warning_.clear();
    return true;
  }
  bool initialized() const { return initialized_; }
  const TrackerStats& stats() const { return stats_; }
  const Estimator& estimator() const { return *est_; }
  const TrackerOptions& options() const { return opt_; }
  const FilterConfig& filter_config() const { return cfg_; }
  /// The online calibration block, nullptr when it is off (or unsupported).
  const CalibrationBlock* calibration() const { return calib_on_ ? est_->calibration() : nullptr; }
  const Rig& rig() const { return rig_; }
  /// Capacity of the IMU history ring (entries).
  std::size_t history_capacity() const { return hist_.size(); }
  /// Optional log of every association used in a correction (heap: for tests
  /// and offline analysis only). nullptr switches it off.
  void set_association_log(std::vector<AssociationRecord>* log) { assoc_log_ = log; }

 private:
  // Status of the track that the re-propagation must roll back with the state.
  struct TrackStatus {
    double last_corr_t = 0.0;
    double last_saturated_t = -std::numeric_limits<double>::infinity();
    double last_shock_t = -std::numeric_limits<double>::infinity();
    int nis_fail_run = 0;
    int verified = 0;  // corrections since the last (re-)initialisation
    std::uint32_t hold_reason = 0;  // status_reason bits; non-zero: the pose is held
    bool lost = false;
    bool diverged = false;
    bool converged = false;
    bool ambiguous = false;
  };

  struct Entry {
    double t = 0.0;
    ImuSample u;
    NavState x;
    Mat15 P = Mat15::Zero();
    CalibrationBlock cal;  // with the online calibration
    bool has_state = false;
    std::uint32_t flags = 0;
    TrackStatus st;
  };
  struct CamEvent {
    BlobSet b;
    double offset_used = 0.0;  // t̂_d with which b.t was placed
    bool applied = false;
    bool seen = false;  // processed at least once (stats are counted once)
    bool late = false;
  };
  struct IdentRecord {
    double t = 0.0;
    Vec3 p = Vec3::Zero();
    Quat q = Quat::Identity();
    Eigen::Matrix<double, 6, 6> cov = Eigen::Matrix<double, 6, 6>::Identity();
  };
  // Ring index of entry i (0 ≤ i < capacity): a compare, not a division (this
  // runs a dozen times per IMU sample).
  std::size_t ring_index(int i) const {
    const int n = static_cast<int>(hist_.size());
    const int k = head_ + i;
    return static_cast<std::size_t>(k >= n ? k - n : k);
  }
  Entry& hist_at(int i) { return hist_[ring_index(i)]; }
  const Entry& hist_at(int i) const { return hist_[ring_index(i)]; }

  int first_index_at_or_after(double t) const {
    int j = n_hist_;
    while (j > 0 && hist_at(j - 1).t >= t) --j;
    return j;
  }

  // ---- camera ring: events_ slots, order_ holds the used slots sorted by t.
  int insert_event(const BlobSet& bs, double offset_used) {
    if (n_events_ == static_cast<int>(events_.size())) {
      // Full: drop the oldest (it is the least useful).
      ++stats_.camera_overflow;
      remove_event_at(0);
    }
    int slot = -1;
    for (int s = 0; s < static_cast<int>(events_.size()); ++s) {
      bool used = false;
      for (int k = 0; k < n_events_ && !used; ++k) used = order_[static_cast<std::size_t>(k)] == s;
      if (!used) {
        slot = s;
        break;
      }
    }
    if (slot < 0) return -1;
    CamEvent& e = events_[static_cast<std::size_t>(slot)];
    e.b = bs;
    e.offset_used = offset_used;
    e.applied = false;
    e.seen = false;
    e.late = false;
    int pos = n_events_;
    while (pos > 0 && events_[static_cast<std::size_t>(order_[static_cast<std::size_t>(pos - 1)])].b.t > bs.t) --pos;
    for (int k = n_events_; k > pos; --k) order_[static_cast<std::size_t>(k)] = order_[static_cast<std::size_t>(k - 1)];
    order_[static_cast<std::size_t>(pos)] = slot;
    ++n_events_;
    return slot;
  }
  void remove_event_at(int pos) {
    for (int k = pos; k + 1 < n_events_; ++k) order_[static_cast<std::size_t>(k)] = order_[static_cast<std::size_t>(k + 1)];
    --n_events_;
  }
  CamEvent& event(int pos) { return events_[static_cast<std::size_t>(order_[static_cast<std::size_t>(pos)])]; }
  void prune_events() {
    if (n_hist_ == 0) return;
    const double newest = hist_at(n_hist_ - 1).t;
    const double keep_from = std::max(newest - opt_.history_s, hist_at(0).t);
    while (n_events_ > 0 && event(0).applied && event(0).b.t < keep_from) remove_event_at(0);
  }
  void unapply_events_after(double t) {
    for (int k = 0; k < n_events_; ++k)
      if (event(k).b.t > t) event(k).applied = false;
  }

  // ---- the forward pass: apply pending camera events in time order and
  // propagate through history entries j0 … newest, storing their states.
  void forward_from(int j0) {
    if (j0 < 0) j0 = 0;
    int ev = 0;
    for (int j = j0; j < n_hist_; ++j) {
      Entry& h = hist_at(j);
      ImuSample hold = h.u;
      if (j > 0) {
        const Entry& prev = hist_at(j - 1);
        hold.gyro = 0.5 * (prev.u.gyro + h.u.gyro);
        hold.accel = 0.5 * (prev.u.accel + h.u.accel);
      }
      std::uint32_t flags = 0;
      while (ev < n_events_ && event(ev).b.t <= h.t) {
        CamEvent& e = event(ev);
        if (!e.applied) {
          if (initialized_ && !hold_reason_) {
            const double dt = e.b.t - est_->time();
            if (dt > opt_.max_imu_gap_s) enter_hold(status_reason::kClockJump, est_->time());
            else if (dt > 0.0) propagate_checked(hold, dt, &flags);
          }
          flags |= process_camera(e, hold.gyro);
          e.applied = true;
          e.seen = true;
        }
        ++ev;
      }
      if (initialized_) {
        if (h.u.saturated) {
          // The sample is a bound, not a reading: integrating it would drive
          // the state anywhere. Hold the last good pose; a camera frame after
          // the saturation re-initialises.
          last_saturated_t_ = h.t;
          if (!hold_reason_) enter_hold(status_reason::kSaturated, est_->time());
        }
        if (h.u.shock) last_shock_t_ = h.t;
        if (!hold_reason_) {
          const double dt = h.t - est_->time();
          if (dt > opt_.max_imu_gap_s) enter_hold(status_reason::kClockJump, est_->time());
          else if (dt > 0.0) propagate_checked(hold, dt, &flags);
          if (!hold_reason_) check_blowup(&flags);
        }
        if (hold_reason_) est_->restore(held_x_, est_->covariance(), h.t);  // held, not propagated
        h.x = est_->state();
        // memcpy: glibc's wide copy, ≈ 2× Eigen's 16-byte assignment loop here.
        std::memcpy(h.P.data(), est_->covariance().data(), sizeof(Mat15));
        if (calib_on_) h.cal = *est_->calibration();
        h.has_state = true;
        h.st = status();
      } else {
        h.has_state = false;
      }
      h.flags = flags;
      next_flags_ |= flags;
    }
  }

  TrackStatus status() const {
    return TrackStatus{last_corr_t_, last_saturated_t_, last_shock_t_, nis_fail_run_, verified_, hold_reason_,
                       lost_,        diverged_,         converged_,    ambiguous_};
  }
  // held: the state stored with s (the held pose when s is a hold).
  void restore_status(const TrackStatus& s, const NavState& held) {
    last_corr_t_ = s.last_corr_t;
    last_saturated_t_ = s.last_saturated_t;
    last_shock_t_ = s.last_shock_t;
    nis_fail_run_ = s.nis_fail_run;
    verified_ = s.verified;
    hold_reason_ = s.hold_reason;
    lost_ = s.lost;
    diverged_ = s.diverged;
    converged_ = s.converged;
    ambiguous_ = s.ambiguous;
    if (hold_reason_) held_x_ = held;
  }

  // A non-finite result (the estimators promise never to leave one, this is
  // the tracker's own guard) is a divergence: the pose is held at the last
  // finite one. No copies on the normal path.
  void propagate_checked(const ImuSample& u, double dt, std::uint32_t* flags) {
    const double t_after = est_->time() + dt;
    est_->propagate(u, dt);
    if (!est_->state().finite() || !kalman::all_finite(est_->covariance())) diverge(t_after, flags);
  }

  void check_blowup(std::uint32_t* flags) {
    const Mat15& P = est_->covariance();
    const double sp = std::sqrt(std::max({P(kP, kP), P(kP + 1, kP + 1), P(kP + 2, kP + 2)}));
    const double sv = std::sqrt(std::max({P(kV, kV), P(kV + 1, kV + 1), P(kV + 2, kV + 2)}));
    if (!(sp <= opt_.diverge_sigma_p) || !(sv <= opt_.diverge_sigma_v) || !est_->state().finite())
      diverge(est_->time(), flags);
  }

  /// Divergence: hold the last corrected pose (never the blown-up one).
  void diverge(double t, std::uint32_t* flags) {
    ++stats_.divergences;
    enter_hold(status_reason::kDiverged, t);
    reset_calibration();
    diverged_ = true;
    *flags |= kDiverged;
  }

  /// Holds the last good pose (the last corrected state, else the newest
  /// finite one), v = 0, with the initial priors as covariance; not
  /// propagated until the next identified frame re-initialises.
  void enter_hold(std::uint32_t reason, double t) {
    NavState x = last_good_.finite() ? last_good_ : last_stored_finite(t);
    x.v.setZero();
    if (!x.ba.allFinite()) x.ba.setZero();
    if (!x.bw.allFinite()) x.bw.setZero();
    Mat15 S = prior_std(Eigen::Matrix<double, 6, 6>::Identity() * 0.01);
    est_->initialize(x, Mat15::Identity(), t);
    const Mat15 J = error_jacobian(*est_);
    Mat15 P0 = J * S * J.transpose();
    if (!P0.allFinite()) P0 = S;
    est_->initialize(x, P0, t);
    decouple_calibration();
    held_x_ = x;
    hold_reason_ |= reason;
    lost_ = true;
    converged_ = false;
    nis_fail_run_ = 0;
  }

  void clear_rings() {
    n_hist_ = 0;
    head_ = 0;
    n_events_ = 0;
    n_rest_ = 0;
    rest_head_ = 0;
    for (int k = 0; k < 3; ++k) sg_[k] = sg2_[k] = sa_[k] = sa2_[k] = 0.0;
  }

  /// The device restarted: nothing of the old clock is re-applied; the pose
  /// is held until the next identified CAMERA frame (as after a start).
  void on_device_reset() {
    ++stats_.device_resets;
    if (initialized_) enter_hold(status_reason::kDeviceReset, est_->time());
    clear_rings();
  }

  /// The newest finite state in the history before t (else the last corrected one).
  NavState last_stored_finite(double t) const {
    for (int j = n_hist_ - 1; j >= 0; --j) {
      const Entry& h = hist_at(j);
      if (h.has_state && h.t < t && h.x.finite()) return h.x;
    }
    return last_good_.finite() ? last_good_ : anchor_x_;
  }

  /// The standard-perturbation covariance: pose block given, priors elsewhere.
  Mat15 prior_std(const Eigen::Matrix<double, 6, 6>& pose_cov) const {
    Mat15 S = Mat15::Zero();
    S.block<3, 3>(kP, kP) = pose_cov.topLeftCorner<3, 3>();
    S.block<3, 3>(kP, kQ) = pose_cov.topRightCorner<3, 3>();
    S.block<3, 3>(kQ, kP) = pose_cov.bottomLeftCorner<3, 3>();
    S.block<3, 3>(kQ, kQ) = pose_cov.bottomRightCorner<3, 3>();
    S.block<3, 3>(kV, kV) = Mat3::Identity() * (opt_.init_sigma_v * opt_.init_sigma_v);
    S.block<3, 3>(kBA, kBA) = Mat3::Identity() * (opt_.init_sigma_ba * opt_.init_sigma_ba);
    S.block<3, 3>(kBW, kBW) = Mat3::Identity() * (opt_.init_sigma_bw * opt_.init_sigma_bw);
    return S;
  }

  double position_sigma() const {
    const Mat15& P = est_->covariance();
    return std::sqrt(std::max({P(kP, kP), P(kP + 1, kP + 1), P(kP + 2, kP + 2), 0.0}));
  }

  static int cameras_seen(const MarkerObs* obs, int n) {
    unsigned mask = 0;
    for (int k = 0; k < n; ++k) mask |= 1u << static_cast<unsigned>(obs[k].camera);
    int c = 0;
    for (; mask; mask &= mask - 1) ++c;
    return c;
  }

  void log_obs(double t, const MarkerObs* obs, int n, int source) {
    if (!assoc_log_) return;
    for (int k = 0; k < n; ++k) assoc_log_->push_back(AssociationRecord{t, obs[k].marker, obs[k].camera, obs[k].px, source});
  }

  /// Applies one correction with the given observations; returns whether it
  /// took. A non-finite result is rolled back.
  bool apply_correction(const MarkerObs* obs, int n, double t, int source, std::uint32_t* flags, bool count,
                        double nis_hint, int dof_hint) {
    const NavState before = est_->state();
    const Mat15 P_before = est_->covariance();
    const double t_before = est_->time();
    const CorrectionResult r = est_->correct(obs, n);
    if (!est_->state().finite() || !kalman::all_finite(est_->covariance())) {
      est_->restore(before, P_before, t_before);
      return false;
    }
    if (!r.applied) return false;
    last_good_ = est_->state();
    last_corr_t_ = std::max(last_corr_t_, t);
    nis_fail_run_ = 0;
    lost_ = false;
    // Converged: a few consistent corrections since the (re-)initialisation
    // (its velocity prior is wide) and a well determined pose.
    if (verified_ < kMinVerified) ++verified_;
    converged_ = verified_ >= kMinVerified && pose_sigma_ok();
    *flags |= kCorrected;
    if (count) {
      ++stats_.corrections;
      stats_.observations_used += static_cast<std::uint64_t>(r.used > 0 ? r.used : n);
      if (dof_hint > 0 && std::isfinite(nis_hint)) {
        stats_.nis_sum += nis_hint;
        stats_.nis_dof += static_cast<std::uint64_t>(dof_hint);
      }
    }
    log_obs(t, obs, n, source);
    return true;
  }

  /// One camera frame at est_->time() == e.b.t (or before initialisation).
  std::uint32_t process_camera(CamEvent& e, const Vec3& gyro) {
    const bool count = !e.seen;
    if (calib_on_) est_->set_exposure(e.offset_used, gyro);
    if (!count) ++stats_.camera_reapplied;
    std::uint32_t flags = 0;
    if (!initialized_) {
      if (count) ++stats_.init_attempts;
      try_initialise(e.b, &flags);
      return flags;
    }
    const double t = e.b.t;
    if (opt_.kind == EstimatorKind::OpticalOnly) {
      const Identification id = identify(e.b);
      if (id.ok && id.n_obs > 0) {
        if (count) ++stats_.identifications;
        if (apply_correction(id.obs.data(), id.n_obs, t, 1, &flags, count, 0.0, 0)) return flags;
      }
      if (count) ++stats_.camera_no_markers;
      return flags;
    }
    const bool stale = t - last_corr_t_ > opt_.lost_after_s;
    if (stale || position_sigma() > opt_.max_track_sigma) lost_ = true;
    if (!lost_ && !diverged_) {
      const AssociationResult a = assoc_.associate(*est_, rig_, e.b, sigma_px_);
      if (count) {
        stats_.blobs_rejected += static_cast<std::uint64_t>(a.blobs_rejected);
        stats_.ambiguous += static_cast<std::uint64_t>(a.ambiguous);
        stats_.nis_removed += static_cast<std::uint64_t>(a.nis_removed);
      }
      if (a.n > 0 && apply_correction(a.obs.data(), a.n, t, 0, &flags, count, a.nis, a.dof)) return flags;
      // Evidence against the state: a batch that failed the NIS test, or
      // blobs enough for the markers while none fell in a gate.
      const bool unexplained = a.assigned == 0 && a.predicted > 0 && e.b.n >= std::min(3, rig_.n_markers());
      if (a.batch_rejected || unexplained) {
        if (a.batch_rejected) flags |= kBatchRejected;
        if (count && a.batch_rejected) ++stats_.batches_rejected;
        if (++nis_fail_run_ >= opt_.max_nis_failures) {
          if (count) ++stats_.divergences;
          enter_hold(status_reason::kDiverged, t);
          reset_calibration();
          diverged_ = true;
          flags |= kDiverged;
        }
      }
      if (count) ++stats_.camera_no_markers;
      return flags;
    }
    // Lost, diverged or held: identify.
    const Identification id = identify(e.b);
    ambiguous_ = id.ambiguous;
    if (!id.ok || id.n_obs <= 0 || cameras_seen(id.obs.data(), id.n_obs) < 2) {
      if (count) ++stats_.camera_no_markers;
      return flags;
    }
    if (count) ++stats_.identifications;
    if (!diverged_ && !hold_reason_ && consistent_with_prediction(id)) {
      if (apply_correction(id.obs.data(), id.n_obs, t, 1, &flags, count, 0.0, 0)) {
        if (count) ++stats_.reacquisitions;
        return flags;
      }
    }
    // The prediction disagrees with the identified pose: re-initialise on it.
    // The biases survive a plain loss when they are plausible and the last
    // (re)initialisation is not recent; never a divergence.
    const bool keep = !diverged_ && !(hold_reason_ & status_reason::kDeviceReset) && t - anchor_t_ > 2.0 &&
                      biases_plausible();
    initialise_from(id, t, keep, &flags);
    if (count) ++stats_.reinitialisations;
    flags |= kReinitialised;
    return flags;
  }

  /// Does an identified pose agree with the filter's prediction, whose pose
  /// uncertainty is small enough for a linear correction?
  bool consistent_with_prediction(const Identification& id) const {
    const NavState& x = est_->state();
    const Mat15 J = error_jacobian(*est_);
    Eigen::FullPivLU<Mat15> lu(J);
    if (!lu.isInvertible()) return false;
    const Mat15 Ji = lu.inverse();
    const Mat15 Ps = Ji * est_->covariance() * Ji.transpose();
    Eigen::Matrix<double, 6, 6> C;
    C << Ps.block<3, 3>(kP, kP), Ps.block<3, 3>(kP, kQ), Ps.block<3, 3>(kQ, kP), Ps.block<3, 3>(kQ, kQ);
    const double sp = std::sqrt(std::max(C.topLeftCorner<3, 3>().diagonal().maxCoeff(), 0.0));
    const double sq = std::sqrt(std::max(C.bottomRightCorner<3, 3>().diagonal().maxCoeff(), 0.0));
    if (!(sp < opt_.max_track_sigma) || !(sq < 5.0 * 0.017453292519943295)) return false;
    Eigen::Matrix<double, 6, 1> d;
    d.head<3>() = id.p - x.p;
    d.tail<3>() = quat_to_rotvec(id.q * x.q.conjugate());
    const Eigen::Matrix<double, 6, 6> S = C + id.cov;
    Eigen::LDLT<Eigen::Matrix<double, 6, 6>> ldlt(S);
    if (ldlt.info() != Eigen::Success) return false;
    const double d2 = d.dot(ldlt.solve(d));
    return std::isfinite(d2) && d2 < chi2_quantile(6, 0.999);
  }

  /// Bias estimates within 4σ of their priors (per axis).
  bool biases_plausible() const {
    const NavState& x = est_->state();
    return x.ba.allFinite() && x.bw.allFinite() && x.ba.cwiseAbs().maxCoeff() < 4.0 * opt_.init_sigma_ba &&
           x.bw.cwiseAbs().maxCoeff() < 4.0 * opt_.init_sigma_bw;
  }

  /// Sets the estimator on an identified pose at time t, v̂ = 0 with its
  /// prior. keep: keep the biases with their covariance.
  void initialise_from(const Identification& id, double t, bool keep, std::uint32_t* flags) {
    NavState x0;
    x0.p = id.p;
    x0.q = id.q.normalized();
    Mat15 S = prior_std(id.cov);
    if (initialized_ && keep) {
      const NavState& x = est_->state();
      const Mat15 J = error_jacobian(*est_);
      Eigen::FullPivLU<Mat15> lu(J);
      if (lu.isInvertible() && x.finite()) {
        const Mat15 Ji = lu.inverse();
        const Mat15 Ps = Ji * est_->covariance() * Ji.transpose();
        x0.ba = x.ba;
        x0.bw = x.bw;
        S.block<3, 3>(kBA, kBA) = Ps.block<3, 3>(kBA, kBA);
        S.block<3, 3>(kBW, kBW) = Ps.block<3, 3>(kBW, kBW);
        S.block<3, 3>(kBA, kBW) = Ps.block<3, 3>(kBA, kBW);
        S.block<3, 3>(kBW, kBA) = Ps.block<3, 3>(kBW, kBA);
      }
    } else if (have_rest_bw_) {
      x0.bw = rest_bw_;
      S.block<3, 3>(kBW, kBW) = Mat3::Identity() * (rest_bw_sigma_ * rest_bw_sigma_);
    }
    // The identified pose put the markers at Bm + b̂; with b̂ uncertain, so is
    // the IMU origin: p_id − p = R(b − b̂), i.e. S_pp += R P_bb Rᵀ and
    // S_pc = −R P_bc (the calibration's own c and P_cc carry on).
    CalibrationBlock cal;
    Mat15xC Sxc = Mat15xC::Zero();
    if (calib_on_) {
      decouple_calibration();
      cal = *est_->calibration();
      if (calib_opt_.imu_position) {
        const Mat3 R = x0.q.toRotationMatrix();
        const Mat3 Pbb = cal.Pcc.block<3, 3>(kCalB, kCalB);
        S.block<3, 3>(kP, kP) += R * Pbb * R.transpose();
        // cov(p, c) = −R cov(b, c): the whole rows of b, its correlation with
        // t_d included (with −R P_bb alone the joint is not positive
        // semi-definite once t_d and b are correlated, as after a re-initialisation).
        Sxc.block<3, kCalDim>(kP, 0) = -R * cal.Pcc.block<3, kCalDim>(kCalB, 0);
      }
    }
    S = 0.5 * (S + S.transpose());
    est_->initialize(x0, Mat15::Identity(), t);
    const Mat15 J = error_jacobian(*est_);
    Mat15 P0 = J * S * J.transpose();
    P0 = 0.5 * (P0 + P0.transpose());
    est_->initialize(x0, P0, t);
    if (calib_on_) {
      // J maps the standard perturbation (truth − estimate) to the
      // estimator's error; the calibration's error ĉ − c is minus it.
      cal.Pxc = -(J * Sxc);
      est_->set_calibration(cal);
    }
    anchor_x_ = x0;
    anchor_P_ = P0;
    if (calib_on_) anchor_cal_ = *est_->calibration();
    anchor_t_ = t;
    last_good_ = x0;
    last_corr_t_ = t;
    nis_fail_run_ = 0;
    lost_ = false;
    diverged_ = false;
    hold_reason_ = 0;
    ambiguous_ = false;
    converged_ = false;  // until corrections leave the pose well determined
    verified_ = 0;
    anchor_st_ = status();
    // Frames after t were tried before; run them again on the new state.
    unapply_events_after(t);
    log_obs(t, id.obs.data(), id.n_obs, 1);
    *flags |= kCorrected;
  }

  void try_initialise(const BlobSet& b, std::uint32_t* flags) {
    const Identification id = identify(b);
    if (!id.ok || id.n_obs <= 0 || cameras_seen(id.obs.data(), id.n_obs) < 2) {
      count_id_failure(b, id);
      maybe_warn(b.t);
      return;
    }
    ++stats_.identifications;
    if (!gravity_known_) {
      // Remember it for the rest detector; initialise once the unit is at rest.
      IdentRecord& r = idents_[static_cast<std::size_t>(ident_head_ % kIdentRing)];
      r.t = b.t;
      r.p = id.p;
      r.q = id.q;
      r.cov = id.cov;
      ++ident_head_;
      last_ident_ = id;
      have_last_ident_ = true;
      maybe_warn(b.t);
      return;
    }
    initialise_from(id, b.t, false, flags);
    initialized_ = true;
    stats_.init_time = b.t;
    next_flags_ |= kJustInitialised;
  }

  /// Rest detector (gravity unknown). Returns true and the initialisation time
  /// when the unit has rested for rest_duration_s with an identified pose.
  bool rest_update(const ImuSample& u, double* t_init) {
    const int cap = static_cast<int>(rest_.size());
    if (n_rest_ == cap) pop_rest();
    rest_[static_cast<std::size_t>((rest_head_ + n_rest_) % cap)] = u;
    ++n_rest_;
    for (int k = 0; k < 3; ++k) {
      sg_[k] += u.gyro[k];
      sg2_[k] += u.gyro[k] * u.gyro[k];
      sa_[k] += u.accel[k];
      sa2_[k] += u.accel[k] * u.accel[k];
    }
    // Keep the window just over rest_duration_s.
    while (n_rest_ > 2 && u.t - rest_[static_cast<std::size_t>((rest_head_ + 1) % cap)].t >= opt_.rest_duration_s)
      pop_rest();
    const double t0 = rest_[static_cast<std::size_t>(rest_head_)].t;
    if (u.t - t0 < opt_.rest_duration_s * 0.999 || n_rest_ < 10) return false;
    const double n = n_rest_;
    Vec3 mg, ma;
    for (int k = 0; k < 3; ++k) {
      mg[k] = sg_[k] / n;
      ma[k] = sa_[k] / n;
      const double vg = std::max(sg2_[k] / n - mg[k] * mg[k], 0.0);
      const double va = std::max(sa2_[k] / n - ma[k] * ma[k], 0.0);
      if (std::sqrt(vg) > rest_gyro_std_ || std::sqrt(va) > rest_accel_std_) return false;
    }
    const double gn = ma.norm();
    if (gn < 9.0 || gn > 10.6) return false;
    // The identified poses in the window must agree (the unit did not move).
    if (!have_last_ident_ || last_ident_t() < t0) return false;
    const int ni = std::min(ident_head_, kIdentRing);
    int used = 0;
    double chi2 = 0.0;
    const IdentRecord& ref = idents_[static_cast<std::size_t>((ident_head_ - 1) % kIdentRing)];
    for (int k = 0; k < ni; ++k) {
      const IdentRecord& r = idents_[static_cast<std::size_t>((ident_head_ - 1 - k) % kIdentRing)];
      if (r.t < t0) break;
      if (k == 0) continue;
      Eigen::Matrix<double, 6, 1> d;
      d.head<3>() = r.p - ref.p;
      d.tail<3>() = quat_to_rotvec(r.q * ref.q.conjugate());
      const Eigen::Matrix<double, 6, 6> S = 4.0 * (r.cov + ref.cov);
      chi2 += d.dot(S.ldlt().solve(d));
      ++used;
    }
    if (used > 0 && chi2 > chi2_quantile(6 * used, 0.99999)) return false;
    // At rest: G_C = −R(q̂)·mean specific force; ω̂_b = mean gyro.
    cfg_.gravity = -(last_ident_.q.normalized() * ma);
    est_ = new_estimator();
    stats_.gravity = cfg_.gravity;
    stats_.gravity_estimated = true;
    gravity_known_ = true;
    rest_bw_ = mg;
    rest_bw_sigma_ = std::sqrt(4.0 * cfg_.gyro_noise * cfg_.gyro_noise / (u.t - t0) + 1e-6);
    have_rest_bw_ = true;
    const double ti = last_ident_t();
    std::uint32_t flags = 0;
    // Initialise at the identified frame when the history still holds the IMU
    // samples after it; otherwise at the newest sample (the unit is at rest).
    const double t_at = (ti >= hist_at(0).t) ? ti : u.t;
    initialise_from(last_ident_, t_at, false, &flags);
    initialized_ = true;
    stats_.init_time = t_at;
    next_flags_ |= kJustInitialised | flags;
    *t_init = t_at;
    return true;
  }
  double last_ident_t() const { return idents_[static_cast<std::size_t>((ident_head_ - 1) % kIdentRing)].t; }
  void pop_rest() {
    const ImuSample& o = rest_[static_cast<std::size_t>(rest_head_)];
    for (int k = 0; k < 3; ++k) {
      sg_[k] -= o.gyro[k];
      sg2_[k] -= o.gyro[k] * o.gyro[k];
      sa_[k] -= o.accel[k];
      sa2_[k] -= o.accel[k] * o.accel[k];
    }
    rest_head_ = (rest_head_ + 1) % static_cast<int>(rest_.size());
    --n_rest_;
  }

  /// identify_markers with the accelerometer's gravity direction as a prior
  /// when the unit is near rest (|a_m| ≈ g): it tells apart labelings that a
  /// symmetric marker layout leaves to the optics alone (e.g. the 120°
  /// rotations of an equilateral triangle whose plane is not horizontal).
  Identification identify(const BlobSet& b) const {
    IdentifyOptions io;
    if (gravity_known_ && n_hist_ > 0) {
      Vec3 a = Vec3::Zero();
      int n = 0;
      for (int j = n_hist_ - 1; j >= 0 && n < 8; --j) {
        const Entry& h = hist_at(j);
        if (h.t > b.t + 0.02) continue;
        if (h.t < b.t - 0.05) break;
        a += h.u.accel;
        ++n;
      }
      if (n > 0) {
        a /= n;
        if (std::abs(a.norm() - cfg_.gravity.norm()) < 1.5) {
          io.accel_B = a;
          io.gravity_C = cfg_.gravity;
        }
      }
    }
    if (calib_on_ && calib_opt_.imu_position) {
      // Identify with the markers where the calibration now puts them.
      const Vec3 off = est_->calibration()->marker_offset();
      for (std::size_t i = 0; i < rig_.markers.size(); ++i) rig_id_.markers[i] = rig_.markers[i] + off;
    }
    return identify_markers(rig_id_, b, sigma_px_, io);
  }

  /// The pose block of P within the bounds of a verified pose.
  bool pose_sigma_ok() const {
    return pose_sigma_ok(est_->covariance(), calib_on_ ? est_->calibration() : nullptr, est_->state().q);
  }
  bool pose_sigma_ok(const Mat15& P, const CalibrationBlock* cal, const Quat& q) const {
    const double sp2 = opt_.ok_sigma_p * opt_.ok_sigma_p;
    const double sq = opt_.ok_sigma_deg * 0.017453292519943295 * att_scale_;
    const double sq2 = sq * sq;
    const Vec3 pp = marker_frame_on() && cal ? marker_origin_cov_diag(P, *cal, q) : Vec3(P.diagonal().segment<3>(kP));
    for (int k = 0; k < 3; ++k)
      if (!(pp[k] <= sp2) || !(P(kQ + k, kQ + k) <= sq2)) return false;
    return true;
  }
  bool marker_frame_on() const { return opt_.pose_in_marker_frame && calib_on_ && calib_opt_.imu_position; }
  /// Variances of the marker origin p + R b̂: the position error plus R δb
  /// with their cross-covariance (the attitude term |b̂|·δθ, a few µm for a
  /// lever of centimetres, is left out).
  static Vec3 marker_origin_cov_diag(const Mat15& P, const CalibrationBlock& cal, const Quat& q) {
    const Mat3 R = q.toRotationMatrix();
    const Mat3 Ppb = cal.Pxc.template block<3, 3>(kP, kCalB) * R.transpose();
    const Mat3 C = P.template block<3, 3>(kP, kP) + Ppb + Ppb.transpose() +
                   R * cal.Pcc.template block<3, 3>(kCalB, kCalB) * R.transpose();
    return C.diagonal();
  }

  void count_id_failure(const BlobSet& b, const Identification& id) {
    unsigned mask = 0;
    for (int k = 0; k < b.n; ++k) mask |= 1u << static_cast<unsigned>(b.blobs[static_cast<std::size_t>(k)].camera);
    int cams = 0;
    for (; mask; mask &= mask - 1) ++cams;
    if (cams < 2) ++stats_.id_fail_cameras;
    else if (id.ambiguous) ++stats_.id_fail_ambiguous;
    else if (id.hypotheses == 0 && id.markers_triangulated < 3) {
      // Fewer candidate points than markers, or none consistent with the rig.
      int per_cam[kMaxCameras] = {};
      for (int k = 0; k < b.n; ++k) ++per_cam[b.blobs[static_cast<std::size_t>(k)].camera];
      int both = 0;
      for (int c = 0; c < rig_.n_cameras() && c < kMaxCameras; ++c) both += per_cam[c] >= 3 ? 1 : 0;
      if (both < 2) ++stats_.id_fail_markers;
      else ++stats_.id_fail_geometry;
    } else if (id.hypotheses == 0) {
      ++stats_.id_fail_geometry;
    } else {
      ++stats_.id_fail_residual;
    }
  }

  /// Never a silent zero: once, kNoPoseWarnAfter s after the first CAMERA
  /// frame with no pose yet, say why.
  void maybe_warn(double t) {
    if (warned_ || stats_.poses > 0 || !std::isfinite(first_camera_t_) || t - first_camera_t_ < kNoPoseWarnAfter) return;
    warned_ = true;
    char head[96];
    std::snprintf(head, sizeof head, "no pose %.0f s after the first CAMERA frame: ", t - first_camera_t_);
    warning_ = head + stats_.no_pose_cause(sigma_px_);
  }

  void fill_estimate(const Entry& h, Estimate* out) {
    const NavState& x = h.x;
    out->t = h.t;
    out->p = x.p;
    out->v = x.v;
    out->q = x.q;
    out->ba = x.ba;
    out->bw = x.bw;
    out->w_body = h.u.gyro - x.bw;
    out->a = cfg_.gravity + x.q * (h.u.accel - x.ba);
    out->P_diag = h.P.diagonal();
    if (calib_on_) {
      out->calib = h.cal.c;
      out->calib_sigma = h.cal.sigma();
      stats_.calib = out->calib;
      stats_.calib_sigma = out->calib_sigma;
    }
    if (marker_frame_on()) {
      // The rigid body's point R b̂ from the IMU: p + Rb̂, v + ω×Rb̂, a + ω×(ω×Rb̂)
      // (the angular acceleration is not estimated).
      const Vec3 r = x.q * h.cal.marker_offset(), w = x.q * out->w_body, wr = w.cross(r);
      out->p += r;
      out->v += wr;
      out->a += w.cross(wr);
      out->P_diag.segment<3>(kP) = marker_origin_cov_diag(h.P, h.cal, x.q);  // of the reported point
    }
    std::uint32_t f = next_flags_;
    next_flags_ = 0;
    if (h.t - last_corr_t_ > opt_.coast_after_s) f |= kCoasting;
    if (lost_ || diverged_) f |= kLost;
    out->flags = f;
    // Pose status (see the header comment).
    namespace sr = status_reason;
    std::uint32_t r = hold_reason_;
    const double since = h.t - last_corr_t_;
    // Lost for staleness alone is coasting, bounded by the coast limit; lost
    // for any other cause (σ too large, a hold) is INVALID.
    if (lost_ && since <= opt_.lost_after_s) r |= sr::kLost;
    if (since > cam_period2_) r |= sr::kCoasting;
    if (since > opt_.coast_limit_s) r |= sr::kCoastLimit;
    if (last_saturated_t_ >= last_corr_t_) r |= sr::kSaturated;
    if (last_shock_t_ >= last_corr_t_) r |= sr::kShock;
    // Not converged since a (re-)initialisation, or (while camera frames come)
    // a pose block too uncertain to vouch for, e.g. between the first frames
    // after a re-initialisation, while the velocity is still unknown.
    if (!converged_ || (since <= cam_period2_ && !pose_sigma_ok(h.P, calib_on_ ? &h.cal : nullptr, x.q)))
      r |= sr::kInitialising;
    if (nis_fail_run_ > 0) r |= sr::kInconsistent;
    if (ambiguous_) r |= sr::kAmbiguous;
    out->reasons = r;
    if (r & ~sr::kCoasting) {
      out->status = PoseStatus::Invalid;
      ++stats_.status_invalid;
    } else if (r & sr::kCoasting) {
      out->status = PoseStatus::Coasting;
      ++stats_.status_coasting;
    } else {
      out->status = PoseStatus::Ok;
      ++stats_.status_ok;
    }
    ++stats_.poses;
    if (f & kCoasting) ++stats_.coasting_samples;
    if (f & kLost) ++stats_.lost_samples;
  }

  /// The estimator for the kind and the current FilterConfig, with the
  /// online calibration switched on where it supports it.
  std::unique_ptr<Estimator> new_estimator() {
    std::unique_ptr<Estimator> e = make_estimator(opt_.kind, rig_, cfg_);
    calib_on_ = e->enable_calibration(calib_opt_);
    stats_.calib_time_offset = calib_on_ && calib_opt_.time_offset;
    stats_.calib_imu_position = calib_on_ && calib_opt_.imu_position;
    stats_.pose_in_marker_frame = marker_frame_on();
    return e;
  }
  /// Back to the prior: after a divergence the calibration may be its cause.
  void reset_calibration() {
    if (calib_on_) est_->enable_calibration(calib_opt_);
  }
  /// The calibration carries on across a hold, but not its cross-covariance
  /// with the state the hold replaced by a prior: the joint covariance must
  /// stay positive definite. A P_cc that is not (rounding in directions the
  /// motion never excited) goes back to the prior.
  void decouple_calibration() {
    if (!calib_on_) return;
    CalibrationBlock cal = *est_->calibration();
    cal.Pxc.setZero();
    cal.Pcc = 0.5 * (cal.Pcc + cal.Pcc.transpose());
    if (!cal.finite() || cal.Pcc.llt().info() != Eigen::Success) return reset_calibration();
    est_->set_calibration(cal);
  }

  static constexpr int kIdentRing = 64;
  static constexpr double kNoPoseWarnAfter = 5.0;  // s
  static constexpr int kMinVerified = 5;           // corrections after a (re-)initialisation before OK

  Rig rig_;
  TrackerOptions opt_;
  FilterConfig cfg_;
  double sigma_px_ = 0.5;
  std::unique_ptr<Estimator> est_;
  OnlineCalibrationOptions calib_opt_;
  bool calib_on_ = false;
  mutable Rig rig_id_;  // the rig identification uses (markers moved by the calibration)
  CalibrationBlock anchor_cal_;
  Associator assoc_;
  bool initialized_ = false;
  bool gravity_known_ = true;

  std::vector<Entry> hist_;
  int head_ = 0, n_hist_ = 0;
  std::vector<CamEvent> events_;
  std::vector<int> order_;
  int n_events_ = 0;

  // Track status.
  double last_corr_t_ = -std::numeric_limits<double>::infinity();
  int nis_fail_run_ = 0;
  bool lost_ = false, diverged_ = false;
  NavState last_good_;
  double last_saturated_t_ = -std::numeric_limits<double>::infinity();
  double last_shock_t_ = -std::numeric_limits<double>::infinity();
  std::uint32_t hold_reason_ = 0;  // non-zero: the pose is held (status_reason bits)
  NavState held_x_;
  bool converged_ = false;
  int verified_ = 0;
  bool ambiguous_ = false;
  double cam_period2_ = 0.08;  // two camera periods, s
  double att_scale_ = 1.0;     // the estimator's attitude error per radian
  std::uint32_t epoch_ = 0;    // device resets seen
  double first_camera_t_ = std::numeric_limits<double>::quiet_NaN();
  bool warned_ = false;
  std::string warning_;
  NavState anchor_x_;
  Mat15 anchor_P_ = Mat15::Identity();
  double anchor_t_ = -std::numeric_limits<double>::infinity();
  std::uint32_t next_flags_ = 0;
  TrackStatus anchor_st_;

  // Rest detection.
  std::vector<ImuSample> rest_;
  int rest_head_ = 0, n_rest_ = 0;
  double sg_[3] = {0, 0, 0}, sg2_[3] = {0, 0, 0}, sa_[3] = {0, 0, 0}, sa2_[3] = {0, 0, 0};
  double rest_gyro_std_ = 0.0, rest_accel_std_ = 0.0;
  std::array<IdentRecord, kIdentRing> idents_{};
  int ident_head_ = 0;
  Identification last_ident_{};
  bool have_last_ident_ = false;
  Vec3 rest_bw_ = Vec3::Zero();
  double rest_bw_sigma_ = 0.0;
  bool have_rest_bw_ = false;

  TrackerStats stats_;
  std::vector<AssociationRecord>* assoc_log_ = nullptr;
};

}  // namespace oitrack
