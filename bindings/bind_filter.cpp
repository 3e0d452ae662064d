// oitrack._core: the estimator side — offline replay of a wire stream through
// the tracker (one call, no Python per sample); the tracker's options and
// statistics and the estimator kinds as typed records and enums (fields.hpp).
#include <cstring>
#include <functional>
#include <map>
#include <optional>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include <pybind11/native_enum.h>

#include "bindings.hpp"
#include "byte_view.hpp"
#include "columns.hpp"
#include "fields.hpp"
#include "numpy_convert.hpp"
#include "oitrack/filter/estimation_error.hpp"
#include "oitrack/filter/pose_status.hpp"
#include "oitrack/filter/replay.hpp"
#include "oitrack/filter/tracker.hpp"

namespace oitrack::py_bind {

namespace {

/// The estimator kind: an EstimatorKind, or its name ("riekf", "mekf", "indirect", "optical").
struct KindCodec {
  // (Names are taken too; the stub shows the enum.)
  static constexpr auto name = py::detail::const_name<EstimatorKind>();
  static EstimatorKind from(const py::handle& v, const Slot& s) {
    if (py::isinstance<py::str>(v)) return parse_estimator_kind(v.cast<std::string>());
    try {
      return v.cast<EstimatorKind>();
    } catch (const py::cast_error&) {
      throw Error(s.label + " must be an EstimatorKind or its name, got " + type_name(v) + ".");
    }
  }
  static py::object to(EstimatorKind k) { return py::cast(k); }
  static py::object plain(EstimatorKind k) { return py::str(to_string(k)); }
};

/// The estimator kind as its name (the statistics, which read like the command line).
struct KindNameCodec {
  static constexpr auto name = py::detail::const_name("str");
  static py::object to(EstimatorKind k) { return py::str(to_string(k)); }
};

/// replay()'s statistics: the decoder's and the tracker's, one object.
struct ReplayStats {
  DecoderStats decoder;
  TrackerStats tracker;
  EstimatorKind filter = EstimatorKind::RIEKF;
  Vec3 gravity = Vec3::Zero();
};

void bind_options(py::module_& m) {
  // A new TrackerOptions field is one line here (it then appears in the stub,
  // in TrackerOptions.fields, tracker_defaults() and `oitrack replay --list-options`).
  using O = TrackerOptions;
  Fields<O>(m, "TrackerOptions",
            "The tracker's options (filter/tracker.hpp TrackerOptions); 0 means 'from the rig' where noted.",
            Policy::options("tracker option"))
      .field<KindCodec>("filter", &O::kind, "the estimator")
      .field("history_s", &O::history_s, "s, how late a CAMERA frame may be (>= the protocol's 0.1 s)")
      .field("max_imu_rate_hz", &O::max_imu_rate_hz, "sizes the history ring; 0: max(1000, 2 x the rig's rate)")
      .field("max_camera_rate_hz", &O::max_camera_rate_hz, "sizes the camera ring; 0: max(200, 2 x the rig's rate)")
      .field("gate_chi2", &O::gate_chi2, "per-pair gate, chi2(2) 99.9 %")
      .field("ambiguity_margin", &O::ambiguity_margin, "d2 difference below which two arrangements are ambiguous")
      .field("batch_prob", &O::batch_prob, "batch NIS test probability")
      .field("window_nis_prob", &O::window_nis_prob,
             "NIS test over the last 10 tracking corrections together (failed: INVALID, inconsistent); 0: off")
      .field("scale_test_z", &O::scale_test_z,
             "z-score of the tool's scale against the rig above which (and a depth error above ok_sigma_p) poses are "
             "INVALID, miscalibrated; 0: off")
      .field("scale_test_tau_s", &O::scale_test_tau_s, "s, the long memory of the tool's scale test (its short one: a tenth)")
      .field("noise_tolerance", &O::noise_tolerance,
             "factor by which the blobs may be noisier than the rig's pixel_noise: the filter runs with the noise the "
             "innovations show, up to this (filter/blob_noise.hpp); 1: the rig's figure as it is")
      .field("noise_tau_s", &O::noise_tau_s, "s, the memory of the measured blob noise")
      .field("coast_after_s", &O::coast_after_s, "s without a correction before FLAG_COASTING")
      .field("lost_after_s", &O::lost_after_s, "s without a correction before identifying again")
      .field("attitude_veto_s", &O::attitude_veto_s,
             "s for which identified poses contradicting the gyro-kept attitude are refused after a loss; 0: off")
      .field("coast_limit_s", &O::coast_limit_s, "s IMU-only since the last accepted camera frame before INVALID")
      .field("ok_sigma_p", &O::ok_sigma_p, "m, position sigma (largest axis) above which a pose is not verified")
      .field("ok_sigma_deg", &O::ok_sigma_deg, "deg, attitude sigma above which a pose is not verified")
      .field("max_imu_gap_s", &O::max_imu_gap_s, "s, an IMU clock jump beyond this holds the pose, re-initialises")
      .field("max_track_sigma", &O::max_track_sigma, "m, position sigma above which association is not trusted")
      .field("max_nis_failures", &O::max_nis_failures, "consecutive batch-NIS failures that make a divergence")
      .field("diverge_sigma_p", &O::diverge_sigma_p, "m")
      .field("diverge_sigma_v", &O::diverge_sigma_v, "m/s")
      .field("rest_duration_s", &O::rest_duration_s, "s of rest needed at the start when the rig has no gravity")
      .field("rest_gyro_std", &O::rest_gyro_std, "rad/s per axis; 0: max(3 gyro_noise sqrt(rate), 0.005)")
      .field("rest_accel_std", &O::rest_accel_std, "m/s2 per axis; 0: max(3 accel_noise sqrt(rate), 0.05)")
      .field("init_sigma_v", &O::init_sigma_v, "m/s, prior on v at initialisation")
      .field("pixel_noise", &O::pixel_noise, "px; 0: the rig's")
      .field("accel_noise", &O::accel_noise, "0: the rig's")
      .field("gyro_noise", &O::gyro_noise, "0: the rig's")
      .field("accel_bias_walk", &O::accel_bias_walk, "0: the rig's")
      .field("gyro_bias_walk", &O::gyro_bias_walk, "0: the rig's")
      .field("calib_time_offset", &O::calib_time_offset, "estimate the camera time offset online")
      .field("calib_imu_position", &O::calib_imu_position, "estimate the IMU's position to the markers online")
      .field("pose_in_marker_frame", &O::pose_in_marker_frame, "poses of the rig's marker frame, not the IMU's own")
      .field("shock_jerk", &O::shock_jerk, "m/s3, a change of the specific force faster than this is a shock; 0: off")
      .field("shock_hindsight_jerk", &O::shock_hindsight_jerk,
             "m/s3, an unexplained frame takes the fastest change of the last max_nis_failures camera periods above "
             "this for a shock; 0: off")
      .field("calib_sigma_time_offset", &O::calib_sigma_time_offset, "s, prior sigma")
      .field("calib_sigma_imu_position", &O::calib_sigma_imu_position, "m, prior sigma per axis")
      .field("max_hypotheses", &O::max_hypotheses, "a symmetric tool's k poses run as a bank of k tracks up to this k; 0: off")
      .field("hypothesis_margin", &O::hypothesis_margin, "chi2 by which the selected hypothesis must beat every other")
      .field("hypothesis_window_s", &O::hypothesis_window_s, "s, forgetting time of the hypotheses' evidence")
      .finish();
}

void bind_stats(py::module_& m) {
  // A new TrackerStats counter is one line here.
  using S = TrackerStats;
  Fields<S>(m, "TrackerStats", "The tracker's counters (filter/tracker.hpp TrackerStats), read-only.",
            Policy::keys("TrackerStats"))
      .readonly("imu", &S::imu, "IMU frames")
      .readonly("camera", &S::camera, "CAMERA frames")
      .readonly("resolver", &S::resolver, "RESOLVER frames")
      .readonly("text", &S::text, "TEXT frames")
      .readonly("other", &S::other, "frames of other types")
      .readonly("imu_out_of_order", &S::imu_out_of_order, "IMU frames not newer than the last one: dropped")
      .readonly("imu_invalid", &S::imu_invalid, "non-finite IMU values: dropped")
      .readonly("poses", &S::poses, "estimates output")
      .readonly("corrections", &S::corrections, "camera corrections applied")
      .readonly("observations_used", &S::observations_used, "(marker, camera) observations in them")
      .readonly("blobs_rejected", &S::blobs_rejected, "blobs not associated while tracking")
      .readonly("ambiguous", &S::ambiguous, "pairs dropped as ambiguous")
      .readonly("nis_removed", &S::nis_removed, "pairs removed by the batch NIS test")
      .readonly("ambiguities_identified", &S::ambiguities_identified,
                "frames whose pairs were all ambiguous, labelled by the identification")
      .readonly("attitude_vetoes", &S::attitude_vetoes,
                "identified poses refused after a loss: their attitude contradicted the gyro's")
      .readonly("batches_rejected", &S::batches_rejected, "camera frames whose batch failed the NIS test")
      .readonly("camera_late", &S::camera_late, "arrived after a newer IMU frame: rewound, re-propagated")
      .readonly("camera_too_old", &S::camera_too_old, "older than the history: dropped")
      .readonly("camera_pending", &S::camera_pending, "ahead of the IMU: waited for it")
      .readonly("camera_overflow", &S::camera_overflow, "dropped because the camera ring was full")
      .readonly("camera_no_markers", &S::camera_no_markers, "frames that gave no correction while initialised")
      .readonly("camera_reapplied", &S::camera_reapplied, "frames re-applied during a re-propagation")
      .readonly("identifications", &S::identifications, "successful identifications")
      .readonly("init_attempts", &S::init_attempts, "frames tried for the initialisation")
      .readonly("reinitialisations", &S::reinitialisations, "")
      .readonly("reinit_unexplained", &S::reinit_unexplained, "... at once: no blob in a gate, the tool identified elsewhere")
      .readonly("reacquisitions", &S::reacquisitions, "lost track regained by a correction")
      .readonly("divergences", &S::divergences, "")
      .readonly("status_ok", &S::status_ok, "poses OK")
      .readonly("status_coasting", &S::status_coasting, "poses COASTING")
      .readonly("status_invalid", &S::status_invalid, "poses INVALID")
      .readonly("clock_jumps", &S::clock_jumps, "forward IMU clock jumps beyond max_imu_gap_s")
      .readonly("device_resets", &S::device_resets, "device resets seen")
      .readonly("imu_saturated", &S::imu_saturated, "IMU samples with a count at the sensor's range")
      .readonly("imu_shocks", &S::imu_shocks, "IMU samples flagged as a shock (shock_jerk)")
      .readonly("shocks_in_hindsight", &S::shocks_in_hindsight,
                "of them, flagged when a frame was unexplained (shock_hindsight_jerk)")
      .readonly("id_fail_cameras", &S::id_fail_cameras, "identification failed: markers in fewer than two cameras")
      .readonly("id_fail_markers", &S::id_fail_markers, "... fewer than three markers seen by two cameras")
      .readonly("id_fail_ambiguous", &S::id_fail_ambiguous, "... several labelings fit equally well")
      .readonly("id_fail_geometry", &S::id_fail_geometry, "... no labeling matched the rig's markers")
      .readonly("id_fail_residual", &S::id_fail_residual, "... the best labeling's residuals exceeded the gate")
      .readonly("hypothesis_banks", &S::hypothesis_banks, "banks of pose hypotheses started (symmetric tool)")
      .readonly("hypothesis_decisions", &S::hypothesis_decisions, "... decided by the innovations")
      .readonly("hypothesis_decision_s", &S::hypothesis_decision_s, "s from the last decided bank's start to its decision")
      .readonly("coasting_samples", &S::coasting_samples, "poses output with FLAG_COASTING")
      .readonly("lost_samples", &S::lost_samples, "poses output with FLAG_LOST")
      .readonly("rewinds", &S::rewinds, "history rewinds")
      .readonly("repropagated_samples", &S::repropagated_samples, "")
      .readonly("init_time", &S::init_time, "device time of the first initialisation (NaN: none)")
      .readonly("gravity_estimated", &S::gravity_estimated, "gravity was estimated at rest")
      .readonly("gravity_in_rig", &S::gravity_in_rig, "the rig gives gravity (else it is estimated at rest)")
      .readonly("gravity", &S::gravity, "G in C used by the filter, m/s2")
      .readonly("calib_time_offset", &S::calib_time_offset, "the time-offset calibration ran")
      .readonly("calib_imu_position", &S::calib_imu_position, "the IMU-position calibration ran")
      .readonly("pose_in_marker_frame", &S::pose_in_marker_frame, "poses are of the rig's marker frame")
      .readonly("rig_time_offset", &S::rig_time_offset, "the rig's camera.time_offset, s")
      .readonly("calibration", &S::calib, "newest online calibration [time offset s, marker offset x y z m]")
      .readonly("calibration_sigma", &S::calib_sigma, "its standard deviations")
      .readonly("tool_scale", &S::tool_scale,
                "the tool's scale in the images against the rig, a fraction (filter/marker_scale.hpp); NaN: not tested")
      .readonly("tool_scale_sigma", &S::tool_scale_sigma, "its standard deviation")
      .readonly("tool_scale_depth", &S::tool_scale_depth, "m, the depth error it means at the tool's distance")
      .readonly("scale_mismatches", &S::scale_mismatches, "times the scale test started to fail (miscalibrated)")
      .readonly("blob_noise_px", &S::blob_noise_px,
                "px, the blobs' noise the converged tracking frames show (filter/blob_noise.hpp); NaN: none yet")
      .readonly("blob_noise_used_px", &S::blob_noise_used_px,
                "px, the figure the filter ran with last (the rig's pixel_noise up to noise_tolerance times it)")
      .readonly("nis_sum", &S::nis_sum, "sum of the batch NIS of the applied corrections")
      .readonly("nis_dof", &S::nis_dof, "sum of their degrees of freedom")
      .computed("mean_nis_per_dof",
                [](const S& s) { return s.mean_nis_per_dof(); },
                "nis_sum / nis_dof (NaN without corrections)")
      .computed("summary", [](const S& s) { return s.summary(); }, "one line for a log")
      .finish();

  Fields<ReplayStats>(m, "ReplayStats", "replay()'s statistics: decoder, tracker, filter, gravity.",
                      Policy::keys("ReplayStats"))
      .readonly<RecordCodec<DecoderStats>>("decoder", &ReplayStats::decoder, "the decoder's counters")
      .readonly<RecordCodec<TrackerStats>>("tracker", &ReplayStats::tracker, "the tracker's counters")
      .readonly<KindNameCodec>("filter", &ReplayStats::filter, "the estimator's name (riekf, mekf, indirect, optical)")
      .readonly("gravity", &ReplayStats::gravity, "G in C, m/s2")
      .finish();
}

/// status_reason's bits as a type, for a Python enum.IntFlag.
enum class StatusReason : std::uint32_t {
  Coasting = status_reason::kCoasting,
  CoastLimit = status_reason::kCoastLimit,
  Saturated = status_reason::kSaturated,
  Diverged = status_reason::kDiverged,
  ClockJump = status_reason::kClockJump,
  DeviceReset = status_reason::kDeviceReset,
  Ambiguous = status_reason::kAmbiguous,
  Initialising = status_reason::kInitialising,
  Lost = status_reason::kLost,
  Inconsistent = status_reason::kInconsistent,
  Shock = status_reason::kShock,
  Uncertain = status_reason::kUncertain,
  Miscalibrated = status_reason::kMiscalibrated,
};

/// The filter-health log (filter/filter_health.hpp) as numpy columns.
struct FilterHealthColumns {
  // One row per camera frame processed while initialised.
  py::array_t<double> t, nis, nis_threshold;
  py::array_t<std::uint8_t> source, outcome;
  py::array_t<std::int32_t> blobs, predicted, assigned, kept, ambiguous, nis_removed, blobs_rejected, near_missed, dof;
  // One row per kept pair of a tracking correction.
  py::array_t<std::int32_t> innovation_frame, innovation_marker, innovation_camera;
  py::array_t<double> innovation, innovation_cov, innovation_d2;
};

FilterHealthColumns health_columns(const FilterHealthLog& log) {
  FilterHealthColumns h;
  const std::size_t nf = log.frames.size(), ni = log.innovations.size();
  std::vector<double> t(nf), nis(nf), thr(nf);
  std::vector<std::uint8_t> src(nf), out(nf);
  std::vector<std::int32_t> cnt[9];
  for (auto& c : cnt) c.resize(nf);
  for (std::size_t k = 0; k < nf; ++k) {
    const CorrectionRecord& r = log.frames[k];
    t[k] = r.t;
    nis[k] = r.nis;
    thr[k] = r.nis_threshold;
    src[k] = static_cast<std::uint8_t>(r.source);
    out[k] = static_cast<std::uint8_t>(r.outcome);
    const int v[9] = {r.blobs,       r.predicted,      r.assigned,    r.kept, r.ambiguous,
                      r.nis_removed, r.blobs_rejected, r.near_missed, r.dof};
    for (int j = 0; j < 9; ++j) cnt[j][k] = v[j];
  }
  const auto F = static_cast<py::ssize_t>(nf);
  h.t = adopt(std::move(t), {F});
  h.nis = adopt(std::move(nis), {F});
  h.nis_threshold = adopt(std::move(thr), {F});
  h.source = adopt(std::move(src), {F});
  h.outcome = adopt(std::move(out), {F});
  py::array_t<std::int32_t>* dst[9] = {&h.blobs,       &h.predicted,      &h.assigned,    &h.kept, &h.ambiguous,
                                       &h.nis_removed, &h.blobs_rejected, &h.near_missed, &h.dof};
  for (int j = 0; j < 9; ++j) *dst[j] = adopt(std::move(cnt[j]), {F});
  std::vector<std::int32_t> fr(ni), mk(ni), cam(ni);
  std::vector<double> nu(2 * ni), S(4 * ni), d2(ni);
  for (std::size_t k = 0; k < ni; ++k) {
    const InnovationRecord& r = log.innovations[k];
    fr[k] = r.frame;
    mk[k] = r.marker;
    cam[k] = r.camera;
    nu[2 * k] = r.innovation.x();
    nu[2 * k + 1] = r.innovation.y();
    for (int a = 0; a < 2; ++a)
      for (int b = 0; b < 2; ++b) S[4 * k + static_cast<std::size_t>(2 * a + b)] = r.S(a, b);
    d2[k] = r.d2;
  }
  const auto I = static_cast<py::ssize_t>(ni);
  h.innovation_frame = adopt(std::move(fr), {I});
  h.innovation_marker = adopt(std::move(mk), {I});
  h.innovation_camera = adopt(std::move(cam), {I});
  h.innovation = adopt(std::move(nu), {I, 2});
  h.innovation_cov = adopt(std::move(S), {I, 2, 2});
  h.innovation_d2 = adopt(std::move(d2), {I});
  return h;
}

/// The associations a replay used, one row per observation (record_associations).
struct AssociationColumns {
  py::array_t<double> t;   // exposure on the IMU's clock, s
  py::array_t<std::int32_t> marker, camera;
  py::array_t<double> px;  // (a, 2)
  py::array_t<std::int32_t> source;  // CorrectionSource values
};

/// The estimator after the last frame (late frames folded in).
struct FinalState {
  double t = 0.0;
  py::array_t<double> p, q, v, accel_bias, gyro_bias, cov_diag;

  FinalState(double t_, const NavState& x, const Vec15& P_diag)
      : t(t_), p(vec3_array(x.p)), q(to_array(std::vector<double>{x.q.x(), x.q.y(), x.q.z(), x.q.w()})), v(vec3_array(x.v)),
        accel_bias(vec3_array(x.ba)), gyro_bias(vec3_array(x.bw)),
        cov_diag(to_array(std::vector<double>(P_diag.data(), P_diag.data() + kErrDim))) {}
};

/// The replay's columns as typed attributes (numpy arrays, one row per pose).
struct ReplayColumns {
  py::array_t<double> t, p, q, v, accel_bias, gyro_bias, w_body, accel, cov_diag;
  py::array_t<double> cov;  // (n, 15, 15) with record_covariance, else (0, 15, 15)
  py::array_t<std::uint32_t> flags;
  py::array_t<std::uint8_t> status;    // PoseStatus values
  py::array_t<std::uint32_t> reasons;  // StatusReason bits
  py::array_t<double> calibration, calibration_sigma;  // (n, 4) or (0, 4) when off
  py::array_t<double> resolver_t;
  py::array_t<std::int32_t> resolver_um;
  std::optional<AssociationColumns> associations;  // with record_associations
  std::optional<FilterHealthColumns> health;  // with record_health
  std::optional<FinalState> final_state;  // once initialised
  ReplayStats stats;
  std::vector<std::string> warnings;  // the tracker's one-line warnings, in order
};

}  // namespace

void wrap_filter(py::module_& m) {
  py::native_enum<PoseStatus>(m, "PoseStatus", "enum.IntEnum",
                              "Pose status (tracker-cli.md, Pose status): whether a consumer may trust a pose.")
      .value("OK", PoseStatus::Ok, "verified by a recent consistent camera frame, IMU in range")
      .value("COASTING", PoseStatus::Coasting, "IMU only since the last accepted camera frame, within the limit")
      .value("INVALID", PoseStatus::Invalid, "not to be trusted (the reasons say why)")
      .finalize();
  py::native_enum<StatusReason>(m, "StatusReason", "enum.IntFlag",
                                "Why a pose is not OK: the bits of the reasons column (filter/pose_status.hpp).")
      .value("COASTING", StatusReason::Coasting)
      .value("COAST_LIMIT", StatusReason::CoastLimit)
      .value("SATURATED", StatusReason::Saturated)
      .value("DIVERGED", StatusReason::Diverged)
      .value("CLOCK_JUMP", StatusReason::ClockJump)
      .value("DEVICE_RESET", StatusReason::DeviceReset)
      .value("AMBIGUOUS", StatusReason::Ambiguous)
      .value("INITIALISING", StatusReason::Initialising)
      .value("LOST", StatusReason::Lost)
      .value("INCONSISTENT", StatusReason::Inconsistent)
      .value("SHOCK", StatusReason::Shock)
      .value("UNCERTAIN", StatusReason::Uncertain)
      .value("MISCALIBRATED", StatusReason::Miscalibrated)
      .finalize();

  py::native_enum<EstimatorKind>(m, "EstimatorKind", "enum.Enum", "The estimators (filter/estimator.hpp).")
      .value("RIEKF", EstimatorKind::RIEKF, "the right-invariant EKF (the paper's)")
      .value("MEKF", EstimatorKind::MEKF, "the multiplicative EKF")
      .value("INDIRECT", EstimatorKind::IndirectEKF, "the indirect (error-state) EKF")
      .value("OPTICAL", EstimatorKind::OpticalOnly, "triangulation + Umeyama per frame, no IMU")
      .finalize();
  py::native_enum<FrameOutcome>(m, "FrameOutcome", "enum.IntEnum",
                                "What a camera frame did to the track (filter/filter_health.hpp).")
      .value("APPLIED", FrameOutcome::Applied, "the correction was applied")
      .value("BATCH_REJECTED", FrameOutcome::BatchRejected, "tracking: the kept pairs failed the batch NIS test")
      .value("NO_ASSOCIATION", FrameOutcome::NoAssociation,
             "tracking: no pair fell in a gate, or none was kept, or a lone pair after coasting (not applied)")
      .value("NOT_IDENTIFIED", FrameOutcome::NotIdentified, "lost or held: the identification found no pose")
      .value("REINITIALISED", FrameOutcome::Reinitialised, "lost or held: re-initialised on the identified pose")
      .value("REFUSED", FrameOutcome::Refused, "the estimator refused the update")
      .finalize();
  py::native_enum<CorrectionSource>(m, "CorrectionSource", "enum.IntEnum",
                                    "How a frame's observations were found (filter/filter_health.hpp).")
      .value("TRACKING", CorrectionSource::Tracking, "gated global-nearest-neighbour association")
      .value("IDENTIFICATION", CorrectionSource::Identification, "identify_markers")
      .finalize();
  py::class_<FilterHealthColumns>(m, "FilterHealth",
                                  "The filter-health log of a replay (filter/filter_health.hpp): one row per camera "
                                  "frame processed while initialised, and one per kept pair of a tracking correction.")
      .def_readonly("t", &FilterHealthColumns::t, "(f,) exposure time on the IMU's clock, s")
      .def_readonly("source", &FilterHealthColumns::source, "(f,) uint8 CorrectionSource values")
      .def_readonly("outcome", &FilterHealthColumns::outcome, "(f,) uint8 FrameOutcome values")
      .def_readonly("blobs", &FilterHealthColumns::blobs, "(f,) blobs in the frame")
      .def_readonly("predicted", &FilterHealthColumns::predicted, "(f,) tracking: pairs predicted inside the image")
      .def_readonly("assigned", &FilterHealthColumns::assigned, "(f,) tracking: pairs the assignment made")
      .def_readonly("kept", &FilterHealthColumns::kept, "(f,) observations in the correction")
      .def_readonly("ambiguous", &FilterHealthColumns::ambiguous, "(f,) tracking: pairs dropped as ambiguous")
      .def_readonly("nis_removed", &FilterHealthColumns::nis_removed, "(f,) tracking: pairs the batch NIS test removed")
      .def_readonly("blobs_rejected", &FilterHealthColumns::blobs_rejected, "(f,) tracking: blobs not used")
      .def_readonly("near_missed", &FilterHealthColumns::near_missed,
                    "(f,) tracking: markers left without a blob while a free blob lies just outside the gate "
                    "(d² < 400; the NIS window counts them)")
      .def_readonly("nis", &FilterHealthColumns::nis, "(f,) batch NIS of the kept pairs (NaN without)")
      .def_readonly("dof", &FilterHealthColumns::dof, "(f,) its degrees of freedom, 2 per kept pair")
      .def_readonly("nis_threshold", &FilterHealthColumns::nis_threshold, "(f,) the test's chi2(dof) at batch_prob")
      .def_readonly("innovation_frame", &FilterHealthColumns::innovation_frame, "(m,) row of the pair's frame")
      .def_readonly("innovation_marker", &FilterHealthColumns::innovation_marker, "(m,) marker")
      .def_readonly("innovation_camera", &FilterHealthColumns::innovation_camera, "(m,) camera")
      .def_readonly("innovation", &FilterHealthColumns::innovation, "(m, 2) y_m - y_hat, px")
      .def_readonly("innovation_cov", &FilterHealthColumns::innovation_cov, "(m, 2, 2) S = H P H^T + xi_y^2 I, px^2")
      .def_readonly("innovation_d2", &FilterHealthColumns::innovation_d2, "(m,) nu^T S^-1 nu");
  m.def(
      "estimator_name", [](EstimatorKind k) { return std::string(to_string(k)); }, py::arg("kind"),
      "The estimator's name as the command lines take it (riekf, mekf, indirect, optical).");
  m.def(
      "estimation_errors",
      [](EstimatorKind kind, const DArray& est_p, const DArray& est_v, const DArray& est_q, const DArray& est_ba,
         const DArray& est_bw, const DArray& truth_p, const DArray& truth_v, const DArray& truth_q,
         const DArray& truth_ba, const DArray& truth_bw) {
        const py::ssize_t n = est_p.ndim() == 2 ? est_p.shape(0) : -1;
        auto check = [n](const DArray& a, py::ssize_t cols, const char* name) {
          if (a.ndim() != 2 || a.shape(0) != n || a.shape(1) != cols)
            throw py::value_error(std::string("estimation_errors: ") + name + " must have shape (n, " +
                                  std::to_string(cols) + ") like est_p.");
        };
        if (n < 0) throw py::value_error("estimation_errors: est_p must have shape (n, 3).");
        check(est_v, 3, "est_v");
        check(est_q, 4, "est_q");
        check(est_ba, 3, "est_ba");
        check(est_bw, 3, "est_bw");
        check(truth_p, 3, "truth_p");
        check(truth_v, 3, "truth_v");
        check(truth_q, 4, "truth_q");
        check(truth_ba, 3, "truth_ba");
        check(truth_bw, 3, "truth_bw");
        auto state = [](const DArray& p, const DArray& v, const DArray& q, const DArray& ba, const DArray& bw,
                        py::ssize_t i) {
          NavState x;
          x.p = Vec3(p.at(i, 0), p.at(i, 1), p.at(i, 2));
          x.v = Vec3(v.at(i, 0), v.at(i, 1), v.at(i, 2));
          x.q = Quat(q.at(i, 3), q.at(i, 0), q.at(i, 1), q.at(i, 2)).normalized();  // x y z w
          x.ba = Vec3(ba.at(i, 0), ba.at(i, 1), ba.at(i, 2));
          x.bw = Vec3(bw.at(i, 0), bw.at(i, 1), bw.at(i, 2));
          return x;
        };
        return rows(static_cast<std::size_t>(n), kErrDim, [&](std::size_t k, double* row) {
          const auto i = static_cast<py::ssize_t>(k);
          const Vec15 e = estimation_error(kind, state(est_p, est_v, est_q, est_ba, est_bw, i),
                                           state(truth_p, truth_v, truth_q, truth_ba, truth_bw, i));
          for (int j = 0; j < kErrDim; ++j) row[j] = e[j];
        });
      },
      py::arg("kind"), py::arg("est_p"), py::arg("est_v"), py::arg("est_q"), py::arg("est_ba"), py::arg("est_bw"),
      py::arg("truth_p"), py::arg("truth_v"), py::arg("truth_q"), py::arg("truth_ba"), py::arg("truth_bw"),
      "The estimation errors (n, 15) = [e_p, e_v, e_q, e_a, e_w] of n estimated states against n true ones, in "
      "the error definition of the estimator `kind` (filter/estimation_error.hpp: the estimators' own). "
      "Quaternions scalar last.");
  bind_options(m);
  bind_stats(m);

  using A = AssociationColumns;
  Columns<A>(m, "AssociationColumns", "The associations a replay used (record_associations): one row each.")
      .col("t", &A::t, "(a,) the exposure on the IMU's clock (the stamp less the time offsets), s")
      .col("marker", &A::marker, "(a,) int32")
      .col("camera", &A::camera, "(a,) int32")
      .col("px", &A::px, "(a, 2) the blob, px")
      .col("source", &A::source, "(a,) int32 CorrectionSource values")
      .finish();
  using F = FinalState;
  Columns<F>(m, "FinalState", "The estimator after the last frame of a replay (late frames folded in).")
      .col("t", &F::t, "s")
      .col("p", &F::p, "(3,) m")
      .col("q", &F::q, "(4,) x, y, z, w")
      .col("v", &F::v, "(3,) m/s")
      .col("accel_bias", &F::accel_bias, "(3,) m/s^2")
      .col("gyro_bias", &F::gyro_bias, "(3,) rad/s")
      .col("cov_diag", &F::cov_diag, "(15,) the diagonal of the error covariance")
      .finish();

  py::class_<ReplayColumns>(m, "ReplayColumns",
                            "The result of replay(): numpy arrays with one row per pose, the final state and stats.")
      .def_readonly("t", &ReplayColumns::t)
      .def_readonly("p", &ReplayColumns::p)
      .def_readonly("q", &ReplayColumns::q)
      .def_readonly("v", &ReplayColumns::v)
      .def_readonly("accel_bias", &ReplayColumns::accel_bias)
      .def_readonly("gyro_bias", &ReplayColumns::gyro_bias)
      .def_readonly("w_body", &ReplayColumns::w_body)
      .def_readonly("accel", &ReplayColumns::accel)
      .def_readonly("cov_diag", &ReplayColumns::cov_diag)
      .def_readonly("cov", &ReplayColumns::cov, "(n, 15, 15) full covariance with record_covariance, else (0, 15, 15)")
      .def_readonly("flags", &ReplayColumns::flags)
      .def_readonly("status", &ReplayColumns::status, "(n,) uint8, PoseStatus values")
      .def_readonly("reasons", &ReplayColumns::reasons, "(n,) uint32, StatusReason bits")
      .def_readonly("calibration", &ReplayColumns::calibration,
                    "(n, 4) online calibration [time offset s, marker offset x y z m] per pose; (0, 4) when off")
      .def_readonly("calibration_sigma", &ReplayColumns::calibration_sigma, "(n, 4) their standard deviations")
      .def_readonly("resolver_t", &ReplayColumns::resolver_t)
      .def_readonly("resolver_um", &ReplayColumns::resolver_um)
      .def_readonly("associations", &ReplayColumns::associations)
      .def_readonly("health", &ReplayColumns::health, "a FilterHealth with record_health, else None")
      .def_readonly("final", &ReplayColumns::final_state)
      .def_readonly("stats", &ReplayColumns::stats, "a ReplayStats")
      .def_readonly("warnings", &ReplayColumns::warnings,
                    "the tracker's one-line warnings, in order (oitrack-rt prints them on stderr)");

  m.attr("FLAG_COASTING") = kCoasting;
  m.attr("FLAG_JUST_INITIALISED") = kJustInitialised;
  m.attr("FLAG_REINITIALISED") = kReinitialised;
  m.attr("FLAG_LOST") = kLost;
  m.attr("FLAG_CORRECTED") = kCorrected;
  m.attr("FLAG_LATE_CORRECTION") = kLateCorrection;
  m.attr("FLAG_DIVERGED") = kDiverged;
  m.attr("FLAG_BATCH_REJECTED") = kBatchRejected;

  m.def(
      "replay",
      [](const std::string& rig_json, const py::object& data, const TrackerOptions& opt, bool record_associations,
         bool record_health, bool record_covariance) {
        const Rig rig = Rig::from_string(rig_json, "rig");
        const ByteView stream = byte_view(data, "replay: the stream");
        const std::uint8_t* bytes = stream.data;
        const std::size_t nbytes = stream.size;
        ReplayOptions ro;
        ro.record_associations = record_associations;
        ro.record_health = record_health;
        ro.record_covariance = record_covariance;
        ReplayResult r;
        {
          py::gil_scoped_release release;
          r = replay(rig, bytes, nbytes, opt, ro);
        }
        const auto n = static_cast<py::ssize_t>(r.n);
        ReplayColumns out;
        out.t = adopt(std::move(r.t), {n});
        out.p = adopt(std::move(r.p), {n, 3});
        out.q = adopt(std::move(r.q), {n, 4});
        out.v = adopt(std::move(r.v), {n, 3});
        out.accel_bias = adopt(std::move(r.ba), {n, 3});
        out.gyro_bias = adopt(std::move(r.bw), {n, 3});
        out.w_body = adopt(std::move(r.w_body), {n, 3});
        out.accel = adopt(std::move(r.a), {n, 3});
        out.cov_diag = adopt(std::move(r.P_diag), {n, 15});
        const auto ncov = static_cast<py::ssize_t>(r.P.size() / (kErrDim * kErrDim));
        out.cov = adopt(std::move(r.P), {ncov, kErrDim, kErrDim});
        if (record_health) out.health = health_columns(r.health);
        out.flags = adopt(std::move(r.flags), {n});
        out.status = adopt(std::move(r.status), {n});
        out.reasons = adopt(std::move(r.reasons), {n});
        const auto nc = static_cast<py::ssize_t>(r.calib.size() / kCalDim);
        out.calibration = adopt(std::move(r.calib), {nc, kCalDim});
        out.calibration_sigma = adopt(std::move(r.calib_sigma), {nc, kCalDim});
        const auto nr = static_cast<py::ssize_t>(r.resolver_t.size());
        out.resolver_t = adopt(std::move(r.resolver_t), {nr});
        out.resolver_um = adopt(std::move(r.resolver_um), {nr});
        if (record_associations) {
          const auto na = static_cast<py::ssize_t>(r.associations.size());
          std::vector<double> at(r.associations.size()), apx(2 * r.associations.size());
          std::vector<std::int32_t> am(r.associations.size()), ac(r.associations.size()), as(r.associations.size());
          for (std::size_t k = 0; k < r.associations.size(); ++k) {
            const AssociationRecord& a = r.associations[k];
            at[k] = a.t;
            am[k] = a.marker;
            ac[k] = a.camera;
            as[k] = static_cast<std::int32_t>(a.source);
            apx[2 * k] = a.px.x();
            apx[2 * k + 1] = a.px.y();
          }
          AssociationColumns& ad = out.associations.emplace();
          ad.t = adopt(std::move(at), {na});
          ad.marker = adopt(std::move(am), {na});
          ad.camera = adopt(std::move(ac), {na});
          ad.px = adopt(std::move(apx), {na, 2});
          ad.source = adopt(std::move(as), {na});
        }
        if (r.initialised) out.final_state.emplace(r.final_t, r.final_state, r.final_P_diag);
        out.stats = ReplayStats{r.decoder, r.tracker, r.kind, r.gravity};
        out.warnings = std::move(r.warnings);
        return out;
      },
      py::arg("rig_json"), py::arg("data"), py::arg("options") = TrackerOptions{}, py::arg("record_associations") = false,
      py::arg("record_health") = false, py::arg("record_covariance") = false,
      R"doc(Replay a wire-protocol stream (bytes-like) through the tracker.

rig_json: the rig file's JSON text. options: a TrackerOptions (its filter: the estimator). Returns a
ReplayColumns whose attributes are numpy arrays, one row per IMU sample after initialisation (exactly the poses
oitrack-rt prints): t, p (n,3), q (n,4, x y z w, w >= 0), v, accel_bias, gyro_bias,
w_body, accel (n,3), cov_diag (n,15), flags (n,), status (n,) uint8 PoseStatus,
reasons (n,) uint32 StatusReason bits; resolver_t, resolver_um; with
record_associations the (marker, camera, px) pairs used in corrections; with
record_health a FilterHealth (per camera frame: outcome, counts, batch NIS; per
kept pair: innovation, S); with record_covariance cov (n,15,15); final:
the estimator after the last frame (late frames folded in) or None; stats
(a ReplayStats: decoder, tracker, filter, gravity); and warnings, the tracker's
one-line warnings (no pose, no OK pose and why). The GIL is released while it runs.)doc");
}

}  // namespace oitrack::py_bind
