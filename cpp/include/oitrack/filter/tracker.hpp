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
//     init_sigma_v; â_b = 0 with σ imu.accel_bias_sigma; ω̂_b = 0 with σ
//     imu.gyro_bias_sigma (or the mean gyro at rest, see below). P₀ is built in a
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
//     A lone pair after two camera periods without a correction is not
//     applied (a reflection in a gate grown wide while coasting). A frame
//     whose every pair is ambiguous is labelled by identify_markers' rigid
//     fit when that pose agrees with the prediction.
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
//   * IMU shock (shock_jerk): a sample whose specific force jumps faster than
//     rigid motion can is doubted in the filter. A frame left unexplained
//     takes the fastest jump of the last max_nis_failures camera periods
//     above shock_hindsight_jerk for one in hindsight: rewound, re-applied.
//   * Divergence: max_nis_failures consecutive camera frames whose batch NIS
//     fails or whose blobs (≥ 3) all fall outside the gates while forming
//     the tool (tool_in) or after a failed NIS test (blobs that are not the
//     tool, reflections while the markers are hidden, are rejected: the
//     track coasts), a non-finite state or covariance, or σ_p >
//     diverge_sigma_p / σ_v > diverge_sigma_v: the pose is held at the last
//     finite value with v = 0 and a reset covariance, flagged kDiverged, and
//     the next identified frame re-initialises. A non-finite pose is never
//     output.
//
// Pose status: decided causally for every pose from the track's own state,
// by the rules in filter/pose_status.hpp.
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
#include "oitrack/filter/estimate.hpp"
#include "oitrack/filter/estimator.hpp"
#include "oitrack/filter/estimator_factory.hpp"
#include "oitrack/filter/filter_health.hpp"
#include "oitrack/filter/hypothesis_bank.hpp"
#include "oitrack/filter/pose_status.hpp"
#include "oitrack/filter/state.hpp"
#include "oitrack/filter/state_history.hpp"
#include "oitrack/filter/track_records.hpp"
#include "oitrack/filter/tracker_options.hpp"
#include "oitrack/filter/tracker_stats.hpp"
#include "oitrack/io/frame.hpp"
#include "oitrack/model/measurement.hpp"
#include "oitrack/model/rest_detector.hpp"
#include "oitrack/model/rig.hpp"
#include "oitrack/optical/identification.hpp"

namespace oitrack {

/// One association the tracker used (for logs and tests).
struct AssociationRecord {
  double t = 0.0;
  int marker = 0, camera = 0;
  Vec2 px = Vec2::Zero();
  CorrectionSource source = CorrectionSource::Tracking;  // gated GNN, or identification (init, re-acquisition, optical only)
};

/// Mean-preserving map between the standard perturbation δ_std (see the header
/// comment) and an estimator's error: J = ∂ error / ∂ δ_std at its state.
Mat15 error_jacobian(const Estimator& est);

class Tracker {
 public:
  Tracker(const Rig& rig, const TrackerOptions& opt = {}) : Tracker(rig, opt, nullptr) {}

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
  /// The tool-design check of the rig's markers (optical/tool_design.hpp, at
  /// the cameras' typical working distance), run once at construction: its
  /// warning lines, and why it could not run (empty when it ran). A rig the
  /// check cannot judge is still tracked, without its symmetries.
  const std::vector<std::string>& tool_design_warnings() const { return design_warnings_; }
  const std::string& tool_design_skipped() const { return design_skipped_; }
  /// Capacity of the IMU history ring (entries).
  std::size_t history_capacity() const { return hist_.capacity(); }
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
  // symmetries: the layout's, when known (a bank's hypotheses take their
  // parent's); null: found from the rig (tool_design.hpp), at most 0.2 s for
  // 12 markers, with the check's warnings.
  Tracker(const Rig& rig, const TrackerOptions& opt, const std::vector<MarkerSymmetry>* symmetries);

  using TrackStatus = track::Status;
  using Entry = track::Entry;
  using CamEvent = track::CamEvent;
  using IdentRecord = track::IdentRecord;

  int first_index_at_or_after(double t) const {
    return hist_.first_at_or_after(t, [](const Entry& e) { return e.t; });
  }
  /// A camera frame into the time-sorted ring (the oldest dropped and
  /// counted when it is full).
  CamEvent& insert_event(const BlobSet& bs, double offset_used);
  void prune_events();
  void unapply_events_after(double t) {
    for (int k = 0; k < events_.size(); ++k)
      if (events_[k].b.t > t) events_[k].applied = false;
  }

  // ---- the forward pass: apply pending camera events in time order and
  // propagate through history entries j0 … newest, storing their states.
  void forward_from(int j0);
  /// One pass from j0: −1 when done, else the entry to pass again from (a
  /// shock in hindsight rewound the state there).
  int forward_pass(int j0);
  /// An unexplained frame at t: the sample to take for a shock in hindsight
  /// (set in hindsight_j_), if there is one.
  bool request_hindsight_shock(double t);
  /// Flags that sample and rewinds to the entry before it; returns its index.
  int rewind_for_shock();
  /// The track as it was at history entry k (state, calibration, status);
  /// the camera frames after it are to be applied again.
  void rewind_to(int k);

  TrackStatus status() const {
    return TrackStatus{last_corr_t_, last_accept_t_, last_saturated_t_, last_shock_t_, nis_fail_run_, verified_,
                       hold_reason_, lost_,          diverged_,         converged_,    ambiguous_,    nis_window_,
                       scale_,       noise_,         drift_,            bias_,         calib_held_,   calib_P_};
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

  /// The largest position σ (axis) of the point the cameras see: the marker
  /// origin while the IMU position is calibrated online (the uncertain lever
  /// b̂ is no reason to distrust the association), else the IMU's.
  double track_sigma() const {
    const Mat15& P = est_->covariance();
    const Vec3 d = calib_on_ && calib_opt_.imu_position
                       ? Vec3(marker_origin_cov(P, *est_->calibration(), est_->state().q).diagonal())
                       : Vec3(P.diagonal().segment<3>(kP));
    return std::sqrt(std::max(d.maxCoeff(), 0.0));
  }

  static int cameras_seen(const MarkerObs* obs, int n);
  /// A unique identified pose whose observations span two cameras.
  static bool unique_pose(const Identification& id) {
    return id.ok && id.n_obs > 0 && cameras_seen(id.obs.data(), id.n_obs) >= 2;
  }

  void log_obs(double t, const MarkerObs* obs, int n, CorrectionSource source) {
    if (!assoc_log_) return;
    for (int k = 0; k < n; ++k) assoc_log_->push_back(AssociationRecord{t, obs[k].marker, obs[k].camera, obs[k].px, source});
  }

  /// Applies one correction with the given observations; returns whether it
  /// took. A non-finite result is rolled back. assoc: the association that
  /// chose them while tracking (its NIS feeds the statistics and the NIS
  /// window), nullptr for an identification.
  bool apply_correction(const MarkerObs* obs, int n, double t, CorrectionSource source, std::uint32_t* flags, bool count,
                        const AssociationResult* assoc = nullptr);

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
  /// The estimator's covariance mapped to the standard perturbation (Ji P Jiᵀ,
  /// J = error_jacobian), and J and Ji where asked; false when J is singular.
  bool standard_covariance(Mat15* Ps, Mat15* J = nullptr, Mat15* Ji = nullptr) const;
  /// The gyro's mean over the camera period before an exposure at t (up to
  /// the first sample at or after t, so that a frame read out late is
  /// applied as it would have been on time), or `at` when that spans fewer
  /// than 3 samples: the rotation the time offset's rule takes for real
  /// (MarkerFilter::set_exposure).
  Vec3 period_gyro(double t, const Vec3& at) const;
  /// The prediction's covariance of [δp; θ] in the standard perturbation.
  bool predicted_pose_cov(Eigen::Matrix<double, 6, 6>* C) const;
  /// Of the identification's candidates (a unique one: itself), the only one
  /// whose attitude agrees with the prediction's (χ²₃ at 0.999), else −1;
  /// −1 too when the predicted attitude is uncertain (σ ≥ 5°).
  int candidate_by_attitude(const Identification& id) const;
  /// χ²₃ of an attitude (with the covariance of its θ) against the
  /// prediction's; NaN when the predicted attitude is uncertain (σ ≥ 5°).
  double attitude_d2(const Quat& q, const Mat3& cov) const;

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

  /// identify_markers with the accelerometer's gravity direction as a prior
  /// when the unit is near rest (|a_m| ≈ g): it tells apart labelings that a
  /// symmetric marker layout leaves to the optics alone (e.g. the 120°
  /// rotations of an equilateral triangle whose plane is not horizontal).
  /// priors false: without the facing and gravity priors (tool_in).
  Identification identify(const BlobSet& b, bool priors = true) const;
  /// Whether the blobs form the tool anywhere, in two cameras (uniquely or
  /// not, or two of its markers: Identification::marker_pair), without the
  /// priors: blobs that do not are no evidence against the state
  /// (reflections while the markers are hidden).
  bool tool_in(const BlobSet& b) const;
  /// A tracking frame's scale score into the scale test (scale_); count: its
  /// first application (the statistics).
  void push_scale(const ScaleScore& sc, double t, bool count);
  /// Whether memory m fails the scale test at share of its bounds.
  bool scale_beyond(const ScaleMemory& m, double share) const;
  /// A tracking frame into the NIS window (nis_window_).
  void push_window(const AssociationResult& a);
  /// A converged tracking frame into the blobs' noise (noise_); the filter
  /// takes the factor it gives.
  void push_noise(const AssociationResult& a, double t, bool count);
  /// An applied correction's attitude part into the drift test (drift_):
  /// before, P_before the track before it.
  void push_drift(const NavState& before, const Mat15& P_before, double t);
  /// Maps the estimator's attitude error to a rotation vector in C (att_frame_).
  Mat3 attitude_to_c() const;
  /// The drift or the bias test began to fail: the attitude σ is too small
  /// (a track that settled off after a poor start), and so is that of the
  /// accelerometer bias, which holds the tilt against gravity. P gets back
  /// theta rad on the attitude (Ai: attitude_to_c()) and its specific force
  /// g·theta, at most the bias prior, on the bias; a positive block added
  /// keeps P, with the calibration's rows, positive.
  void widen_attitude(double theta, const Mat3& Ai);
  /// ξy as the filter runs with it: the rig's, times the measured factor.
  double pixel_noise_used() const { return sigma_px_ * noise_.factor(); }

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
  /// The markers' centroid in C for the pose (p, q), with the online marker offset.
  Vec3 markers_centroid(const Vec3& p, const Quat& q) const;

  /// Never a silent zero: once, kNoPoseWarnAfter s after the first CAMERA
  /// frame with no pose yet, say why; and once each when the innovations, or
  /// the pose σ against the OK bounds, have kept the poses INVALID that long,
  /// or when poses have come but none OK for that long, whatever the reasons;
  /// and once when the tool's scale test first fails (it has its memory).
  void maybe_warn(double t);
  /// What the warnings say of innovations beyond the noise figures, of a
  /// pose σ above the OK bounds, and of a tool scaled against the rig.
  std::string inconsistency_advice() const;
  std::string uncertainty_advice() const;
  /// What to do about poses not OK for the reasons seen (status_reason bits);
  /// marks the warning it stands for as given.
  std::string not_ok_advice(std::uint32_t seen);
  std::string scale_advice() const;

  void fill_estimate(const Entry& h, Estimate* out);

  /// The estimator for the kind and the current FilterConfig, with the
  /// online calibration switched on where it supports it.
  std::unique_ptr<Estimator> new_estimator();
  /// Back to the prior: after a divergence the calibration may be its cause.
  void reset_calibration() {
    if (calib_on_) est_->enable_calibration(calib_opt_);
    calib_held_ = false;  // the next hold keeps the prior
  }
  /// The calibration carries on across a hold, but not its cross-covariance
  /// with the state the hold replaced by a prior: the joint covariance must
  /// stay positive definite. A P_cc that is not (rounding in directions the
  /// motion never excited) goes back to the prior.
  void decouple_calibration();
  /// The calibration c = [t_d, b] is estimated only once a (re-)initialised
  /// track has converged: with the attitude still degrees off, as after a
  /// noisy first frame of a small layout, b and t_d soak up a tilt or a
  /// heading (a lever arm, a stamp offset and an attitude error all bend what
  /// the markers show of the motion), and the filter grows sure of both while
  /// wrong. hold_calibration pins c (P_cc → 0, saved); release_calibration
  /// puts P_cc back, with the IMU origin's share of P_bb (p = markers − R b),
  /// leaving the markers' frame as it was.
  void hold_calibration(CalibrationBlock* cal);
  void release_calibration();
  /// Adds to a covariance S in the standard perturbation, and to its
  /// cross-covariance Sxc with c, the IMU origin's share of P_cc's b.
  void add_imu_origin_share(const Quat& q, const MatC& Pcc, Mat15* S, Mat15xC* Sxc) const;

  static constexpr int kIdentRing = 64;
  static constexpr double kNoPoseWarnAfter = 5.0;  // s
  static constexpr double kFewOkShare = 0.2;       // fewer OK poses than this share over the last seconds: said once
  static constexpr double kNoisyFactor = 1.2;      // blobs this much noisier than the rig's ξy: said once
  static constexpr int kMinVerified = 5;           // corrections after a (re-)initialisation before OK
  static constexpr double kShockRing = 0.02;       // s an impact rings the accelerometer (shock in hindsight)

  Rig rig_;
  TrackerOptions opt_;
  FilterConfig cfg_;
  double sigma_px_ = 0.5;  // the rig's ξy (or TrackerOptions::pixel_noise)
  std::unique_ptr<Estimator> est_;
  OnlineCalibrationOptions calib_opt_;
  bool calib_on_ = false;
  double veto_since_ = std::numeric_limits<double>::quiet_NaN();  // first attitude veto since the loss
  mutable Rig rig_id_;  // the rig identification uses (markers moved by the calibration)
  std::vector<MarkerSymmetry> symmetries_;  // the layout's, which its identification checks (tool_design.hpp)
  std::vector<std::string> design_warnings_;
  std::string design_skipped_;
  MarkerFacing unit_facing_;  // of rig_ (the rig file), whatever the calibration moves
  CalibrationBlock anchor_cal_;
  Associator assoc_;
  bool initialized_ = false;
  bool gravity_known_ = true;

  HistoryRing<Entry> hist_;     // one per IMU sample (state_history.hpp)
  EventRing<CamEvent> events_;  // camera frames in exposure-time order

  // Track status.
  double last_corr_t_ = -std::numeric_limits<double>::infinity();
  // When the last accepted frame arrived (its exposure or later): the OK /
  // COASTING test counts from here, so a read-out delay is no coasting.
  double last_accept_t_ = -std::numeric_limits<double>::infinity();
  double arrival_t_ = 0.0;  // of the camera frame being processed
  int nis_fail_run_ = 0;
  track::NisWindow nis_window_;  // the NIS test over the last frames
  MarkerScale scale_;            // the tool's scale test over the converged tracking frames
  BlobNoise noise_;              // the blobs' noise those frames show (the filter's R_d)
  AttitudeDrift drift_;          // the attitude corrections since the (re-)initialisation
  BiasPrior bias_;               // the accelerometer bias estimate against its prior
  bool calib_held_ = false;      // hold_calibration
  MatC calib_P_ = MatC::Zero();  // P_cc when it was held
  // χ²(k) at window_nis_prob by k, filled as needed (< 0: not yet): the
  // window tests every camera frame, and the quantile is a Newton search.
  std::array<double, 2048> window_quantile_{};
  double inconsistent_since_ = 0.0;  // the window failing since (maybe_warn)
  bool warned_inconsistent_ = false;
  double uncertain_since_ = std::numeric_limits<double>::quiet_NaN();  // poses uncertain since (maybe_warn)
  bool warned_uncertain_ = false;
  bool warned_scale_ = false;
  double noisy_since_ = std::numeric_limits<double>::quiet_NaN();  // blobs noisier than the rig since (maybe_warn)
  bool warned_noise_ = false;
  // The poses since the last OK one: since when, how many, and how many had each reason bit (maybe_warn).
  double not_ok_since_ = std::numeric_limits<double>::quiet_NaN();
  std::uint64_t not_ok_poses_ = 0;
  std::array<std::uint64_t, status_reason::kCount> not_ok_counts_{};
  // The same, leaky over kNoPoseWarnAfter (maybe_warn: few OK poses), since recent_t0_.
  double recent_t0_ = std::numeric_limits<double>::quiet_NaN(), recent_t_ = std::numeric_limits<double>::quiet_NaN();
  double recent_poses_ = 0.0, recent_ok_ = 0.0;
  std::array<double, status_reason::kCount> recent_counts_{};
  bool warned_not_ok_ = false;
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
  // The frame of the estimator's attitude error (push_drift): c·θ in C, c·R̂ᵀθ, or neither.
  enum class AttitudeFrame : std::uint8_t { World, Body, Other };
  AttitudeFrame att_frame_ = AttitudeFrame::Other;
  double att_factor_ = 1.0;    // c
  std::uint32_t epoch_ = 0;    // device resets seen
  double first_camera_t_ = std::numeric_limits<double>::quiet_NaN();
  bool warned_ = false;
  std::string warning_;
  NavState anchor_x_;
  Mat15 anchor_P_ = Mat15::Identity();
  double anchor_t_ = -std::numeric_limits<double>::infinity();
  std::uint32_t next_flags_ = 0;
  int hindsight_j_ = -1;      // the sample a shock in hindsight starts at (−1: none)
  double hindsight_t_ = 0.0;  // the frame that asked for it
  TrackStatus anchor_st_;

  // Rest detection.
  RestWindow rest_;  // model/rest_detector.hpp
  RestLimits rest_limits_;
  std::array<IdentRecord, kIdentRing> idents_{};
  int ident_head_ = 0;
  Identification last_ident_{};
  bool have_last_ident_ = false;
  std::array<double, kIdentRing> ambiguous_t_{};  // frames left ambiguous before gravity is known (ring)
  int ambiguous_head_ = 0;
  Vec3 rest_bw_ = Vec3::Zero();
  double rest_bw_sigma_ = 0.0;
  bool have_rest_bw_ = false;

  // The bank (allocated when it starts).
  std::vector<std::unique_ptr<Tracker>> bank_;
  int n_bank_ = 0;                 // hypotheses running (0: no bank)
  std::array<bool, kMaxPoseCandidates> bank_out_{};  // lost, held or diverged: out for good
  Identification bank_id_{};       // the ambiguous identification it started from
  double bank_t_ = 0.0;            // its time
  Vec3 bank_axis_B_ = Vec3::Zero();  // the symmetry axis its candidates differ by, in B
  // Each hypothesis' attitude and markers' centroid when it first converged:
  // the motion since then is what can tell them apart.
  std::array<Quat, kMaxPoseCandidates> bank_ref_q_{};
  std::array<Vec3, kMaxPoseCandidates> bank_ref_c_{};
  std::array<bool, kMaxPoseCandidates> bank_ref_set_{};
  double bank_excitation_ = 0.0;   // the largest turn of / shift across that axis since, in units of the minimum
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
