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
//   * Prediction failure: a frame whose blobs (≥ 3) all fall outside the
//     gates but identify the tool, uniquely and away from the prediction:
//     re-initialised on it at once (an impact or a motion beyond the IMU's
//     model moved the prediction; the blobs did not move).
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

#include "oitrack/error.hpp"
#include "oitrack/filter/association.hpp"
#include "oitrack/filter/estimator.hpp"
#include "oitrack/filter/filter_health.hpp"
#include "oitrack/filter/hypothesis_bank.hpp"
#include "oitrack/filter/pose_status.hpp"
#include "oitrack/filter/state.hpp"
#include "oitrack/io/frame.hpp"
#include "oitrack/model/measurement.hpp"
#include "oitrack/model/rig.hpp"
#include "oitrack/optical/identification.hpp"

namespace oitrack {

/// "riekf", "mekf", "indirect" (or "indirect_ekf", "iekf"), "optical" (or
/// "optical_only"); anything else is an Error that names the choices.
EstimatorKind parse_estimator_kind(const std::string& s);
/// A new estimator of that kind (filter/make_estimator.cpp: the one place that
/// knows every concrete estimator).
std::unique_ptr<Estimator> make_estimator(EstimatorKind kind, const Rig& rig, const FilterConfig& cfg);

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
  // A symmetric tool whose identification leaves k poses that neither gravity
  // nor the prediction separates (its symmetry axis near vertical): a bank of
  // k tracks runs on the same frames until one explains the blobs clearly
  // better (hypothesis_bank.hpp); no pose is OK before. Off for k beyond
  // max_hypotheses (0: off).
  int max_hypotheses = 4;
  double hypothesis_margin = HypothesisOptions{}.margin;      // χ² by which the selected one must beat every other
  double hypothesis_window_s = HypothesisOptions{}.window_s;  // s, forgetting time of their evidence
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
  std::uint64_t reinit_unexplained = 0;  // ... of them at once: no blob in a gate, but the tool identified elsewhere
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
  // Symmetric tools (TrackerOptions::max_hypotheses).
  std::uint64_t hypothesis_banks = 0;      // banks of pose hypotheses started
  std::uint64_t hypothesis_decisions = 0;  // ... decided by the innovations
  double hypothesis_decision_s = std::nan("");  // the last decision's time after its bank started, s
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

  /// One line: the counts, the NIS, the online calibration, why there is no pose.
  std::string summary() const;

  /// "online calibration: …" with the estimates and their σ.
  std::string calibration_summary() const;

  /// The most frequent reason why the markers could not be identified.
  std::string no_pose_cause(double pixel_noise) const;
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
Mat15 error_jacobian(const Estimator& est);

class Tracker {
 public:
  Tracker(const Rig& rig, const TrackerOptions& opt = {});

  Tracker(const Tracker&) = delete;
  Tracker& operator=(const Tracker&) = delete;

  /// Feeds one decoded frame. Returns true when an IMU frame produced a pose
  /// (only after initialisation), written to *out.
  bool push(const Frame& f, Estimate* out);

  /// The same for samples already in physical units (tests, other front ends).
  bool push_imu(const ImuSample& u, Estimate* out);

  void push_camera(const BlobSet& stamped);

  /// Once, some seconds after the first CAMERA frame without any pose: a
  /// one-line reason (never a silent zero). True when *msg was set.
  bool take_warning(std::string* msg);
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
  /// Optional filter-health log (filter_health.hpp; heap: for offline
  /// analysis only). nullptr switches it off.
  void set_health_log(FilterHealthLog* log) { health_log_ = log; }
  /// The full 15×15 error covariance of the pose push() last wrote, in the
  /// estimator's error definition (with the pose in the marker frame, the
  /// position rows are of the reported point, as Estimate::P_diag); NaN
  /// before the first pose. Valid until the next push.
  Mat15 pose_covariance() const;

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
  std::size_t ring_index(int i) const;
  Entry& hist_at(int i) { return hist_[ring_index(i)]; }
  const Entry& hist_at(int i) const { return hist_[ring_index(i)]; }

  int first_index_at_or_after(double t) const;

  // ---- camera ring: events_ slots; order_ is a permutation of them, the
  // used ones first (sorted by t), then the free ones.
  int insert_event(const BlobSet& bs, double offset_used);
  void remove_event_at(int pos) {
    const int slot = order_[static_cast<std::size_t>(pos)];
    for (int k = pos; k + 1 < n_events_; ++k) order_[static_cast<std::size_t>(k)] = order_[static_cast<std::size_t>(k + 1)];
    --n_events_;
    order_[static_cast<std::size_t>(n_events_)] = slot;  // first of the free ones
  }
  CamEvent& event(int pos) { return events_[static_cast<std::size_t>(order_[static_cast<std::size_t>(pos)])]; }
  void prune_events();
  void unapply_events_after(double t) {
    for (int k = 0; k < n_events_; ++k)
      if (event(k).b.t > t) event(k).applied = false;
  }

  // ---- the forward pass: apply pending camera events in time order and
  // propagate through history entries j0 … newest, storing their states.
  void forward_from(int j0);

  TrackStatus status() const {
    return TrackStatus{last_corr_t_, last_saturated_t_, last_shock_t_, nis_fail_run_, verified_, hold_reason_,
                       lost_,        diverged_,         converged_,    ambiguous_};
  }
  // held: the state stored with s (the held pose when s is a hold).
  void restore_status(const TrackStatus& s, const NavState& held);

  // A non-finite result (the estimators promise never to leave one, this is
  // the tracker's own guard) is a divergence: the pose is held at the last
  // finite one. No copies on the normal path.
  void propagate_checked(const ImuSample& u, double dt, std::uint32_t* flags);

  void check_blowup(std::uint32_t* flags);

  /// Divergence: hold the last corrected pose (never the blown-up one).
  void diverge(double t, std::uint32_t* flags);

  /// Holds the last good pose (the last corrected state, else the newest
  /// finite one), v = 0, with the initial priors as covariance; not
  /// propagated until the next identified frame re-initialises.
  void enter_hold(std::uint32_t reason, double t);

  void clear_rings();

  /// The device restarted: nothing of the old clock is re-applied; the pose
  /// is held until the next identified CAMERA frame (as after a start).
  void on_device_reset();

  /// The newest finite state in the history before t (else the last corrected one).
  NavState last_stored_finite(double t) const;

  /// The standard-perturbation covariance: pose block given, priors elsewhere.
  Mat15 prior_std(const Eigen::Matrix<double, 6, 6>& pose_cov) const;

  double position_sigma() const {
    const Mat15& P = est_->covariance();
    return std::sqrt(std::max({P(kP, kP), P(kP + 1, kP + 1), P(kP + 2, kP + 2), 0.0}));
  }

  static int cameras_seen(const MarkerObs* obs, int n);

  void log_obs(double t, const MarkerObs* obs, int n, int source) {
    if (!assoc_log_) return;
    for (int k = 0; k < n; ++k) assoc_log_->push_back(AssociationRecord{t, obs[k].marker, obs[k].camera, obs[k].px, source});
  }

  /// Applies one correction with the given observations; returns whether it
  /// took. A non-finite result is rolled back.
  bool apply_correction(const MarkerObs* obs, int n, double t, int source, std::uint32_t* flags, bool count,
                        double nis_hint, int dof_hint);

  /// One camera frame at est_->time() == e.b.t (or before initialisation).
  std::uint32_t process_camera(CamEvent& e, const Vec3& gyro);
  // The frame's health record (first processing only) and, for a tracking
  // correction, its kept pairs' innovations; a = nullptr for identification.
  void log_health(const CamEvent& e, CorrectionSource source, FrameOutcome outcome, int kept,
                  const AssociationResult* a);

  /// Does an identified pose agree with the filter's prediction, whose pose
  /// uncertainty is small enough for a linear correction?
  bool consistent_with_prediction(const Identification& id) const;
  /// Sets the estimator on x at t with S, a covariance in the standard
  /// perturbation, mapped to its own error: P = J S Jᵀ (J = error_jacobian at
  /// x; S itself if that is not finite). Returns J.
  Mat15 initialize_standard(const NavState& x, const Mat15& S, double t);
  /// The estimator's covariance mapped to the standard perturbation (Ji P Jiᵀ, J = error_jacobian).
  bool standard_covariance(Mat15* Ps) const;
  /// The prediction's covariance of [δp; θ] in the standard perturbation.
  bool predicted_pose_cov(Eigen::Matrix<double, 6, 6>* C) const;
  /// Of the identification's candidates (a unique one: itself), the only one
  /// whose attitude agrees with the prediction's (χ²₃ at 0.999), else −1;
  /// −1 too when the predicted attitude is uncertain (σ ≥ 5°).
  int candidate_by_attitude(const Identification& id) const;

  /// Bias estimates within 4σ of their priors (per axis).
  bool biases_plausible() const;

  /// Sets the estimator on an identified pose at time t, v̂ = 0 with its
  /// prior. keep: keep the biases with their covariance.
  void initialise_from(const Identification& id, double t, bool keep, std::uint32_t* flags);

  void try_initialise(const BlobSet& b, std::uint32_t* flags, bool count);

  /// Rest detector (gravity unknown). Returns true and the initialisation time
  /// when the unit has rested for rest_duration_s with an identified pose.
  bool rest_update(const ImuSample& u, double* t_init);
  double last_ident_t() const { return idents_[static_cast<std::size_t>((ident_head_ - 1) % kIdentRing)].t; }
  void pop_rest();

  /// identify_markers with the accelerometer's gravity direction as a prior
  /// when the unit is near rest (|a_m| ≈ g): it tells apart labelings that a
  /// symmetric marker layout leaves to the optics alone (e.g. the 120°
  /// rotations of an equilateral triangle whose plane is not horizontal).
  Identification identify(const BlobSet& b) const;

  /// The pose block of P within the bounds of a verified pose.
  bool pose_sigma_ok() const {
    return pose_sigma_ok(est_->covariance(), calib_on_ ? est_->calibration() : nullptr, est_->state().q);
  }
  bool pose_sigma_ok(const Mat15& P, const CalibrationBlock* cal, const Quat& q) const;
  bool marker_frame_on() const { return opt_.pose_in_marker_frame && calib_on_ && calib_opt_.imu_position; }
  /// Variances of the marker origin p + R b̂: the position error plus R δb
  /// with their cross-covariance (the attitude term |b̂|·δθ, a few µm for a
  /// lever of centimetres, is left out).
  static Mat3 marker_origin_cov(const Mat15& P, const CalibrationBlock& cal, const Quat& q);

  void count_id_failure(const BlobSet& b, const Identification& id);

  // ---- symmetric tools: the bank of pose hypotheses (hypothesis_bank.hpp;
  // filter/hypothesis_bank.cpp). Each hypothesis is a whole track of its own
  // (late frames, online calibration and status included) fed the same frames.
  /// The sample or frame itself (push_imu and push_camera feed the bank around it).
  bool ingest_imu(const ImuSample& u);
  void ingest_camera(const BlobSet& stamped);
  /// An ambiguous identification at t: of its candidates the one the
  /// prediction agrees with (index), else −1 and a bank is asked for (started
  /// after the current push, when every frame up to t is in the history).
  int resolve_ambiguity(const Identification& id, double t, bool count);
  void start_bank();
  /// Adopts the selected hypothesis, or ends a bank that is moot.
  void update_bank();
  void end_bank() {
    n_bank_ = 0;
    bank_.clear();
  }
  /// This track as candidate `candidate` at t of parent's ambiguous identification.
  void seed_hypothesis(const Tracker& parent, int candidate, double t);
  /// Initialised and tracking: not lost, held or diverged (a hypothesis
  /// still in the running; a bank no longer needed).
  bool tracking() const { return initialized_ && !lost_ && !diverged_ && !hold_reason_; }
  /// Takes over hypothesis h's state at its newest time.
  void adopt(const Tracker& h);

  /// Never a silent zero: once, kNoPoseWarnAfter s after the first CAMERA
  /// frame with no pose yet, say why.
  void maybe_warn(double t);

  void fill_estimate(const Entry& h, Estimate* out);

  /// The estimator for the kind and the current FilterConfig, with the
  /// online calibration switched on where it supports it.
  std::unique_ptr<Estimator> new_estimator();
  /// Back to the prior: after a divergence the calibration may be its cause.
  void reset_calibration() {
    if (calib_on_) est_->enable_calibration(calib_opt_);
  }
  /// The calibration carries on across a hold, but not its cross-covariance
  /// with the state the hold replaced by a prior: the joint covariance must
  /// stay positive definite. A P_cc that is not (rounding in directions the
  /// motion never excited) goes back to the prior.
  void decouple_calibration();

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

  // The bank (allocated when it starts).
  std::vector<std::unique_ptr<Tracker>> bank_;
  int n_bank_ = 0;                 // hypotheses running (0: no bank)
  std::array<bool, kMaxPoseCandidates> bank_out_{};  // lost, held or diverged: out for good
  Identification bank_id_{};       // the ambiguous identification it started from
  double bank_t_ = 0.0;            // its time
  bool bank_requested_ = false;
  double bank_started_ = -std::numeric_limits<double>::infinity();  // device time of the last start
  HypothesisOptions hyp_opt_;
  bool hypothesis_ = false;        // this track is one of a bank: it collects evidence
  HypothesisEvidence evidence_;

  TrackerStats stats_;
  std::vector<AssociationRecord>* assoc_log_ = nullptr;
  FilterHealthLog* health_log_ = nullptr;
  const Entry* last_out_ = nullptr;  // the history entry of the last pose written
};

}  // namespace oitrack
