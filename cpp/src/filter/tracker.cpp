// The tracker's implementation (filter/tracker.hpp describes what it does and
// why). Compiled once into liboitrack.a: its Eigen-heavy bodies are
// instantiated here, not in every program that includes the header.
#include "oitrack/filter/tracker.hpp"

#include <optional>

#include <Eigen/Cholesky>
#include <Eigen/LU>

#include "oitrack/filter/covariance_kernels.hpp"
#include "oitrack/io/frame_measurements.hpp"
#include "oitrack/optical/tool_design.hpp"

namespace oitrack {

namespace {
// The fixed chi-square gates of the pose checks, computed once.
const double kChi2Attitude999 = chi2_quantile(3, 0.999);    // candidate_by_attitude
const double kChi2Attitude9999 = chi2_quantile(3, 0.9999);  // the attitude veto
const double kChi2Pose999 = chi2_quantile(6, 0.999);        // consistent_with_prediction
// The attitude drift and bias tests (attitude_drift.hpp, bias_prior.hpp), χ²(3):
// they fail at 1e-5 and pass again below 1 %.
const double kChi2TestFail = chi2_quantile(3, 0.99999);
const double kChi2TestPass = chi2_quantile(3, 0.99);
// The widest predicted attitude σ against which a pose is judged by its
// rotation-vector difference. An identified pose's σ is the profile's
// (optical/pose_profile.hpp), some degrees for a small flat layout: a
// tighter bound refused every pose after such a start, re-initialising with
// v = 0 frame after frame.
constexpr double kJudgeAttitudeSigma = 20.0 * 0.017453292519943295;

}  // namespace

Mat15 error_jacobian(const Estimator& est) {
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

Tracker::Tracker(const Rig& rig, const TrackerOptions& opt, const std::vector<MarkerSymmetry>* symmetries)
    : rig_(rig), opt_(opt) {
  window_quantile_.fill(-1.0);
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
  stats_.gravity_in_rig = gravity_known_;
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
  if (symmetries) {
    symmetries_ = *symmetries;
  } else {
    try {
      const ToolDesignReport report = check_tool_design(rig_, 0.0);
      symmetries_ = symmetries_of(report);
      design_warnings_ = report.warnings;
    } catch (const Error& e) {
      design_skipped_ = e.what();
    }
  }
  unit_facing_ = marker_facing(rig_);
  est_ = new_estimator();
  stats_.rig_time_offset = rig.camera.time_offset;
  stats_.gravity = cfg_.gravity;
  OITRACK_CHECK(std::isfinite(opt.scale_test_z) && opt.scale_test_z >= 0.0,
                "Tracker: scale_test_z must be ≥ 0 (0: off).");
  OITRACK_CHECK(std::isfinite(opt.scale_test_tau_s) && opt.scale_test_tau_s > 0.0,
                "Tracker: scale_test_tau_s must be positive.");
  OITRACK_CHECK(std::isfinite(opt.noise_tolerance) && opt.noise_tolerance >= 1.0 &&
                    opt.noise_tolerance <= TrackerOptions::kMaxNoiseTolerance,
                "Tracker: noise_tolerance must be in [1, 10] (1: the rig's pixel_noise as it is).");
  OITRACK_CHECK(std::isfinite(opt.noise_tau_s) && opt.noise_tau_s > 0.0, "Tracker: noise_tau_s must be positive.");
  OITRACK_CHECK(std::isfinite(opt.coast_limit_s) && opt.coast_limit_s > 0.0,
                "Tracker: coast_limit_s must be positive.");
  OITRACK_CHECK(std::isfinite(opt.max_imu_gap_s) && opt.max_imu_gap_s > 0.0,
                "Tracker: max_imu_gap_s must be positive.");
  OITRACK_CHECK(std::isfinite(opt.shock_jerk) && opt.shock_jerk >= 0.0, "Tracker: shock_jerk must be ≥ 0 (0: off).");
  OITRACK_CHECK(std::isfinite(opt.shock_hindsight_jerk) && opt.shock_hindsight_jerk >= 0.0,
                "Tracker: shock_hindsight_jerk must be ≥ 0 (0: off).");
  OITRACK_CHECK(opt.max_hypotheses >= 0 && opt.max_hypotheses <= kMaxPoseCandidates,
                "Tracker: max_hypotheses must be in 0.." + std::to_string(kMaxPoseCandidates) + ".");
  OITRACK_CHECK(std::isfinite(opt.hypothesis_margin) && opt.hypothesis_margin > 0.0,
                "Tracker: hypothesis_margin must be positive.");
  OITRACK_CHECK(std::isfinite(opt.hypothesis_window_s) && opt.hypothesis_window_s > 0.0,
                "Tracker: hypothesis_window_s must be positive.");
  hyp_opt_.margin = opt.hypothesis_margin;
  hyp_opt_.window_s = opt.hypothesis_window_s;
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
    // Its frame: e_θ = c·θ (θ in C) or c·R̂ᵀθ (in B), at an attitude away
    // from the identity; otherwise the Jacobian is taken at each use.
    NavState x0;
    x0.q = rotvec_to_quat(Vec3(0.3, -0.6, 0.9));
    est_->initialize(x0, Mat15::Identity(), 0.0);
    const Mat3 A = error_jacobian(*est_).block<3, 3>(kQ, kQ);
    const Mat3 AR = A * x0.q.toRotationMatrix();
    const double cw = A.trace() / 3.0, cb = AR.trace() / 3.0;
    if (std::abs(cw) > 1e-6 && (A - cw * Mat3::Identity()).norm() < 1e-5 * std::abs(cw)) {
      att_frame_ = AttitudeFrame::World;
      att_factor_ = cw;
    } else if (std::abs(cb) > 1e-6 && (AR - cb * Mat3::Identity()).norm() < 1e-5 * std::abs(cb)) {
      att_frame_ = AttitudeFrame::Body;
      att_factor_ = cb;
    }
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
  hist_.reserve(static_cast<std::size_t>(std::ceil(opt.history_s * imu_rate)) + 4);
  events_.reserve(static_cast<std::size_t>(std::ceil(opt.history_s * cam_rate)) + 8);
  if (!gravity_known_) {
    rest_.reserve(static_cast<std::size_t>(std::ceil(opt.rest_duration_s * imu_rate)) + 4);
    const double rate = rig.imu.rate_hz;
    rest_limits_.gyro_std =
        opt.rest_gyro_std > 0.0 ? opt.rest_gyro_std : std::max(3.0 * cfg_.gyro_noise * std::sqrt(rate), 0.005);
    rest_limits_.accel_std =
        opt.rest_accel_std > 0.0 ? opt.rest_accel_std : std::max(3.0 * cfg_.accel_noise * std::sqrt(rate), 0.05);
  }
}

bool Tracker::push(const Frame& f, Estimate* out) {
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

bool Tracker::push_imu(const ImuSample& u, Estimate* out) {
  for (int i = 0; i < n_bank_; ++i)
    if (!bank_out_[static_cast<std::size_t>(i)]) bank_[static_cast<std::size_t>(i)]->push_imu(u, nullptr);
  const bool taken = ingest_imu(u);
  if (bank_requested_) start_bank();
  if (n_bank_) update_bank();
  if (!taken || !initialized_) return false;
  const Entry& h = hist_.newest();
  if (!h.has_state) return false;
  if (out) fill_estimate(h, out);
  return true;
}

bool Tracker::ingest_imu(const ImuSample& u) {
  ++stats_.imu;
  if (!std::isfinite(u.t) || !u.gyro.allFinite() || !u.accel.allFinite()) {
    ++stats_.imu_invalid;
    return false;
  }
  if (hist_.size() > 0 && !(u.t > hist_.newest().t)) {
    ++stats_.imu_out_of_order;
    return false;
  }
  if (u.saturated) ++stats_.imu_saturated;
  if (hist_.size() > 0 && u.t - hist_.newest().t > opt_.max_imu_gap_s) {
    // A forward jump of the IMU clock: never integrate across it.
    ++stats_.clock_jumps;
    if (initialized_) enter_hold(status_reason::kClockJump, hist_.newest().t);
    clear_rings();
  }
  Entry& e = hist_.push();  // the oldest entry falls out when the ring is full
  e.t = u.t;
  e.u = u;
  if (hist_.size() > 1 && opt_.shock_jerk > 0.0) {
    const ImuSample& prev = hist_[hist_.size() - 2].u;
    if ((u.accel - prev.accel).norm() > opt_.shock_jerk * (u.t - prev.t)) {
      e.u.shock = true;
      ++stats_.imu_shocks;
    }
  }
  e.has_state = false;
  e.flags = 0;
  prune_events();

  int start = hist_.size() - 1;
  if (!initialized_ && !gravity_known_) {
    double t_init;
    if (rest_update(u, &t_init)) start = first_index_at_or_after(t_init);
  }
  forward_from(start);
  return true;
}

void Tracker::push_camera(const BlobSet& stamped) {
  for (int i = 0; i < n_bank_; ++i)
    if (!bank_out_[static_cast<std::size_t>(i)]) bank_[static_cast<std::size_t>(i)]->push_camera(stamped);
  ingest_camera(stamped);
  if (bank_requested_) start_bank();
  if (n_bank_) update_bank();
}

void Tracker::ingest_camera(const BlobSet& stamped) {
  ++stats_.camera;
  if (!std::isfinite(stamped.t)) return;
  // On the IMU's clock: the exposure is the stamp less the rig's offset and
  // the online estimate of the rest (fixed per frame, so the history stays
  // ordered; the filter accounts for later changes of the estimate).
  const double used = calib_on_ ? est_->calibration()->time_offset() : 0.0;
  BlobSet bs = stamped;
  bs.t -= rig_.camera.time_offset + used;
  if (!std::isfinite(first_camera_t_)) first_camera_t_ = bs.t;
  const double newest = hist_.size() > 0 ? hist_.newest().t : -std::numeric_limits<double>::infinity();
  if (bs.t > newest) {
    // Ahead of the IMU: wait until an IMU sample passes it.
    insert_event(bs, used).arrival_t = bs.t;
    ++stats_.camera_pending;
    return;
  }
  // Late: rewind, apply, re-propagate.
  const double oldest_ok = std::max(newest - opt_.history_s, hist_[0].t);
  if (bs.t < oldest_ok || (initialized_ && bs.t < anchor_t_)) {
    ++stats_.camera_too_old;
    return;
  }
  CamEvent& late = insert_event(bs, used);
  late.late = true;
  late.arrival_t = newest;
  ++stats_.camera_late;
  ++stats_.rewinds;
  next_flags_ |= kLateCorrection;
  if (initialized_) {
    // The newest history entry at or before t_c that carries a state not
    // older than the last (re)initialisation; else the initialisation anchor.
    int k = -1;
    for (int j = hist_.size() - 1; j >= 0; --j) {
      const Entry& h = hist_[j];
      if (h.t <= bs.t) {
        if (h.has_state && h.t >= anchor_t_) k = j;
        break;
      }
    }
    if (k >= 0) {
      rewind_to(k);
    } else {
      est_->restore(anchor_x_, anchor_P_, anchor_t_);
      if (calib_on_) est_->set_calibration(anchor_cal_);
      restore_status(anchor_st_, anchor_x_);
      k = first_index_at_or_after(anchor_t_);
      unapply_events_after(anchor_t_);
      stats_.repropagated_samples += static_cast<std::uint64_t>(hist_.size() - k);
    }
    forward_from(k);
  } else {
    forward_from(first_index_at_or_after(bs.t));
  }
}

bool Tracker::take_warning(std::string* msg) {
  if (warning_.empty()) return false;
  *msg = std::move(warning_);
  warning_.clear();
  return true;
}

Tracker::CamEvent& Tracker::insert_event(const BlobSet& bs, double offset_used) {
  bool dropped = false;
  CamEvent& e = events_.insert(bs.t, &dropped);  // full: the oldest (least useful) is dropped
  if (dropped) ++stats_.camera_overflow;
  e.b = bs;
  e.offset_used = offset_used;
  e.applied = false;
  e.seen = false;
  e.late = false;
  e.hindsight = false;
  return e;
}

void Tracker::prune_events() {
  if (hist_.size() == 0) return;
  const double newest = hist_.newest().t;
  const double keep_from = std::max(newest - opt_.history_s, hist_[0].t);
  while (events_.size() > 0 && events_[0].applied && events_[0].b.t < keep_from) events_.remove_at(0);
}

void Tracker::forward_from(int j0) {
  for (int j = std::max(j0, 0); j >= 0;) j = forward_pass(j);
}

bool Tracker::request_hindsight_shock(double t) {
  if (!(opt_.shock_hindsight_jerk > 0.0)) return false;
  // As far back as the divergence test looks (its frames may have been
  // corrected, partly, with the tap in the state).
  const double from = std::max(anchor_t_, t - 0.5 * cam_period2_ * opt_.max_nis_failures);
  double best = opt_.shock_hindsight_jerk;
  int pick = -1;
  for (int j = hist_.size() - 1; j >= 1; --j) {
    const Entry& h = hist_[j];
    const Entry& p = hist_[j - 1];
    if (h.t <= from) break;
    // Samples whose interval starts before the exposure; the state before the sample must be stored.
    if (!(p.t < t) || h.u.shock || !p.has_state || p.t < anchor_t_) continue;
    const double jerk = (h.u.accel - p.u.accel).norm() / (h.t - p.t);
    if (jerk > best) {
      best = jerk;
      pick = j;
    }
  }
  hindsight_j_ = pick;
  hindsight_t_ = t;
  return pick >= 0;
}

int Tracker::rewind_for_shock() {
  const int j = hindsight_j_;
  hindsight_j_ = -1;
  // The tap rings on for a few samples after its fastest change: those of the
  // next kShockRing s (up to the frame) are doubted too.
  for (int i = j; i < hist_.size() && hist_[i - 1].t < hindsight_t_ && hist_[i].t <= hist_[j].t + kShockRing; ++i) {
    if (hist_[i].u.shock) continue;
    hist_[i].u.shock = true;
    ++stats_.imu_shocks;
    ++stats_.shocks_in_hindsight;
  }
  rewind_to(j - 1);
  return j - 1;
}

void Tracker::rewind_to(int k) {
  const Entry& h = hist_[k];
  est_->restore(h.x, h.P, h.t);
  if (calib_on_) est_->set_calibration(h.cal);
  restore_status(h.st, h.x);
  unapply_events_after(h.t);
  stats_.repropagated_samples += static_cast<std::uint64_t>(hist_.size() - k);
}

int Tracker::forward_pass(int j0) {
  int ev = 0;
  for (int j = j0; j < hist_.size(); ++j) {
    Entry& h = hist_[j];
    ImuSample hold = h.u;
    if (j > 0) {
      const Entry& prev = hist_[j - 1];
      hold.gyro = 0.5 * (prev.u.gyro + h.u.gyro);
      hold.accel = 0.5 * (prev.u.accel + h.u.accel);
    }
    std::uint32_t flags = 0;
    while (ev < events_.size() && events_[ev].b.t <= h.t) {
      CamEvent& e = events_[ev];
      if (!e.applied) {
        if (initialized_ && !hold_reason_) {
          const double dt = e.b.t - est_->time();
          if (dt > opt_.max_imu_gap_s) enter_hold(status_reason::kClockJump, est_->time());
          else if (dt > 0.0) propagate_checked(hold, dt, &flags);
        }
        flags |= process_camera(e, hold.gyro);
        if (hindsight_j_ >= 0) return rewind_for_shock();  // e is applied again from there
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
  return -1;
}

void Tracker::restore_status(const TrackStatus& s, const NavState& held) {
  last_corr_t_ = s.last_corr_t;
  last_accept_t_ = s.last_accept_t;
  last_saturated_t_ = s.last_saturated_t;
  last_shock_t_ = s.last_shock_t;
  nis_fail_run_ = s.nis_fail_run;
  nis_window_ = s.nis_window;
  scale_ = s.scale;
  drift_ = s.drift;
  bias_ = s.bias;
  const bool noise_changed = noise_.k2 != s.noise.k2;
  noise_ = s.noise;
  if (noise_changed) est_->set_pixel_noise(pixel_noise_used());
  calib_held_ = s.calib_held;
  calib_P_ = s.calib_P;
  verified_ = s.verified;
  hold_reason_ = s.hold_reason;
  lost_ = s.lost;
  diverged_ = s.diverged;
  converged_ = s.converged;
  ambiguous_ = s.ambiguous;
  if (hold_reason_) held_x_ = held;
}

void Tracker::propagate_checked(const ImuSample& u, double dt, std::uint32_t* flags) {
  const double t_after = est_->time() + dt;
  est_->propagate(u, dt);
  if (!est_->state().finite() || !kalman::all_finite(est_->covariance())) diverge(t_after, flags);
}

void Tracker::check_blowup(std::uint32_t* flags) {
  const Mat15& P = est_->covariance();
  const double sp = std::sqrt(std::max({P(kP, kP), P(kP + 1, kP + 1), P(kP + 2, kP + 2)}));
  const double sv = std::sqrt(std::max({P(kV, kV), P(kV + 1, kV + 1), P(kV + 2, kV + 2)}));
  if (!(sp <= opt_.diverge_sigma_p) || !(sv <= opt_.diverge_sigma_v) || !est_->state().finite())
    diverge(est_->time(), flags);
}

void Tracker::diverge(double t, std::uint32_t* flags) {
  ++stats_.divergences;
  enter_hold(status_reason::kDiverged, t);
  reset_calibration();
  diverged_ = true;
  *flags |= kDiverged;
}

void Tracker::enter_hold(std::uint32_t reason, double t) {
  NavState x = last_good_.finite() ? last_good_ : last_stored_finite(t);
  x.v.setZero();
  if (!x.ba.allFinite()) x.ba.setZero();
  if (!x.bw.allFinite()) x.bw.setZero();
  initialize_standard(x, prior_std(Eigen::Matrix<double, 6, 6>::Identity() * 0.01), t);
  decouple_calibration();
  held_x_ = x;
  hold_reason_ |= reason;
  lost_ = true;
  converged_ = false;
  nis_fail_run_ = 0;
  drift_.clear();
}

void Tracker::clear_rings() {
  hist_.clear();
  events_.clear();
  rest_.clear();
}

void Tracker::on_device_reset() {
  ++stats_.device_resets;
  end_bank();
  bank_requested_ = false;
  if (initialized_) enter_hold(status_reason::kDeviceReset, est_->time());
  clear_rings();
}

NavState Tracker::last_stored_finite(double t) const {
  for (int j = hist_.size() - 1; j >= 0; --j) {
    const Entry& h = hist_[j];
    if (h.has_state && h.t < t && h.x.finite()) return h.x;
  }
  return last_good_.finite() ? last_good_ : anchor_x_;
}

Mat15 Tracker::prior_std(const Eigen::Matrix<double, 6, 6>& pose_cov) const {
  Mat15 S = Mat15::Zero();
  S.block<3, 3>(kP, kP) = pose_cov.topLeftCorner<3, 3>();
  S.block<3, 3>(kP, kQ) = pose_cov.topRightCorner<3, 3>();
  S.block<3, 3>(kQ, kP) = pose_cov.bottomLeftCorner<3, 3>();
  S.block<3, 3>(kQ, kQ) = pose_cov.bottomRightCorner<3, 3>();
  S.block<3, 3>(kV, kV) = Mat3::Identity() * (opt_.init_sigma_v * opt_.init_sigma_v);
  S.block<3, 3>(kBA, kBA) = Mat3::Identity() * (rig_.imu.accel_bias_sigma * rig_.imu.accel_bias_sigma);
  S.block<3, 3>(kBW, kBW) = Mat3::Identity() * (rig_.imu.gyro_bias_sigma * rig_.imu.gyro_bias_sigma);
  return S;
}

int Tracker::cameras_seen(const MarkerObs* obs, int n) {
  unsigned mask = 0;
  for (int k = 0; k < n; ++k) mask |= 1u << static_cast<unsigned>(obs[k].camera);
  int c = 0;
  for (; mask; mask &= mask - 1) ++c;
  return c;
}

bool Tracker::apply_correction(const MarkerObs* obs, int n, double t, CorrectionSource source, std::uint32_t* flags, bool count,
                        const AssociationResult* assoc) {
  const NavState before = est_->state();
  const Mat15 P_before = est_->covariance();
  const double t_before = est_->time();
  // After the IMU alone carried the track beyond the coast limit the
  // correction is a large jump, and one step linearised at the coasted state
  // leaves a share of it (the projection's Jacobian at the wrong depth): it is
  // iterated.
  const bool jump = t - last_corr_t_ > opt_.coast_limit_s;
  if (jump) est_->set_iterated(true);
  const CorrectionResult r = est_->correct(obs, n);
  if (jump) est_->set_iterated(false);
  if (!est_->state().finite() || !kalman::all_finite(est_->covariance())) {
    est_->restore(before, P_before, t_before);
    return false;
  }
  if (!r.applied) return false;
  push_drift(before, P_before, t);
  const bool bias_was = bias_.excess;
  bias_.update(est_->state().ba, t, rig_.imu.accel_bias_sigma, cfg_.accel_bias_walk, kChi2TestFail, kChi2TestPass);
  if (bias_.excess && !bias_was) widen_attitude(est_->state().ba.norm() / cfg_.gravity.norm(), attitude_to_c());
  last_good_ = est_->state();
  // After such a jump the track is verified again, as after a
  // re-initialisation, before a pose is OK.
  if (jump) {
    verified_ = 0;
    converged_ = false;
  }
  last_corr_t_ = std::max(last_corr_t_, t);
  last_accept_t_ = std::max(last_accept_t_, std::max(t, arrival_t_));
  nis_fail_run_ = 0;
  lost_ = false;
  veto_since_ = std::numeric_limits<double>::quiet_NaN();
  // Converged: a few consistent corrections since the (re-)initialisation
  // (its velocity prior is wide) and a well determined pose.
  if (verified_ < kMinVerified) ++verified_;
  const bool was_converged = converged_;
  // Once converged it stays so until the next (re-)initialisation: a pose σ
  // that later rises above the bounds makes the pose uncertain (fill_estimate),
  // not the track new (the NIS window, the held calibration).
  converged_ = converged_ || (verified_ >= kMinVerified && pose_sigma_ok());
  // The NIS window counts from convergence on: before it the covariance is
  // wide and the innovations look small whatever the blobs' noise.
  // (Not the drift test: a track that converged degrees off got there by
  // corrections its P did not allow, and it remembers them.)
  if (converged_ && !was_converged) nis_window_.clear();
  if (converged_ && calib_held_) release_calibration();
  if (assoc) push_window(*assoc);
  if (assoc && converged_) push_scale(assoc->scale, t, count);
  // Not in a bank's hypotheses: the wrong pose's larger innovations would
  // widen its own R, and the bank tells them apart by those innovations.
  if (assoc && converged_ && !hypothesis_) push_noise(*assoc, t, count);
  *flags |= kCorrected;
  if (count) {
    ++stats_.corrections;
    stats_.observations_used += static_cast<std::uint64_t>(r.used > 0 ? r.used : n);
    if (assoc && assoc->dof > 0 && std::isfinite(assoc->nis)) {
      stats_.nis_sum += assoc->nis;
      stats_.nis_dof += static_cast<std::uint64_t>(assoc->dof);
    }
  }
  log_obs(t, obs, n, source);
  return true;
}

void Tracker::push_window(const AssociationResult& a) {
  // The pairs the batch test removed count too, and the near misses: with
  // blobs noisier than the rig says, the kept ones alone look consistent.
  // (Only frames with kept pairs: without them the prediction may have grown
  // wide enough for a reflection to be a near miss of a hidden marker.)
  nis_window_.push(a.nis + a.removed_d2 + a.near_d2, a.dof + 2 * (a.nis_removed + a.near_missed),
                   opt_.window_nis_prob, [this](int k, double p) {
                     if (k < 0 || k >= static_cast<int>(window_quantile_.size())) return chi2_quantile(k, p);
                     double& q = window_quantile_[static_cast<std::size_t>(k)];
                     if (q < 0.0) q = chi2_quantile(k, p);
                     return q;
                   });
}

Mat3 Tracker::attitude_to_c() const {
  switch (att_frame_) {
    case AttitudeFrame::World: return Mat3::Identity() / att_factor_;
    case AttitudeFrame::Body: return est_->state().q.toRotationMatrix() / att_factor_;
    default: return Eigen::PartialPivLU<Mat3>(Mat3(error_jacobian(*est_).block<3, 3>(kQ, kQ))).inverse();
  }
}

void Tracker::widen_attitude(double theta, const Mat3& Ai) {
  const double b = std::min(cfg_.gravity.norm() * theta, rig_.imu.accel_bias_sigma);
  const Mat3 A = Eigen::PartialPivLU<Mat3>(Ai).inverse();
  Mat15 P = est_->covariance();
  P.block<3, 3>(kQ, kQ) += theta * theta * A * A.transpose();
  P.block<3, 3>(kBA, kBA) += b * b * Mat3::Identity();
  if (P.allFinite()) est_->restore(est_->state(), P, est_->time());  // a NaN or infinite theta: nothing
}

void Tracker::push_drift(const NavState& before, const Mat15& P_before, double t) {
  const NavState& x = est_->state();
  const Mat3 Ai = attitude_to_c();
  const Mat3 dP = Ai * Mat3(P_before.block<3, 3>(kQ, kQ) - est_->covariance().block<3, 3>(kQ, kQ)) * Ai.transpose();
  if (!Ai.allFinite() || !dP.allFinite()) return;
  drift_.push(quat_to_rotvec(x.q * before.q.conjugate()), dP, t);
  const double d2 = drift_.d2();
  const bool was = drift_.excess;
  drift_.excess = drift_.excess ? d2 > kChi2TestPass : d2 > kChi2TestFail;
  if (drift_.excess && !was) widen_attitude(drift_.s.norm(), Ai);
}

void Tracker::push_noise(const AssociationResult& a, double t, bool count) {
  // As the NIS window counts them: the pairs the batch test removed and the
  // near misses too, or the gates would hide the excess.
  const double k2 = noise_.k2;
  noise_.push(a.nis + a.removed_d2 + a.near_d2, a.dof + 2 * (a.nis_removed + a.near_missed), t, opt_.noise_tau_s,
              opt_.noise_tolerance);
  if (noise_.k2 != k2) est_->set_pixel_noise(pixel_noise_used());
  if (noise_.k2 > k2) {
    // The blobs were noisier than the filter took them for: the share of P
    // their corrections built is too small by the same ratio, and a state
    // pulled off by them would keep a σ it does not have. P (with the
    // calibration's rows) grows by that ratio, which keeps it positive and
    // errs on the safe side where the IMU's share dominates.
    const double r = noise_.k2 / k2;
    est_->restore(est_->state(), r * est_->covariance(), est_->time());
    if (calib_on_) {
      CalibrationBlock cal = *est_->calibration();
      cal.Pxc *= r;
      cal.Pcc *= r;
      est_->set_calibration(cal);
    }
  }
  if (!count) return;
  stats_.blob_noise_px = sigma_px_ * noise_.measured();
  stats_.blob_noise_used_px = pixel_noise_used();
}

void Tracker::push_scale(const ScaleScore& sc, double t, bool count) {
  scale_.push(sc, t, opt_.scale_test_tau_s);
  // Failed: either memory at the bounds; passed again: both below 80 % of
  // either. Off (scale_test_z = 0), the scale is still measured and reported.
  const bool was = scale_.excess;
  const double share = was ? 0.8 : 1.0;
  scale_.excess =
      opt_.scale_test_z > 0.0 && (scale_beyond(scale_.slow, share) || scale_beyond(scale_.fast, share));
  if (!count) return;
  if (scale_.excess && !was) ++stats_.scale_mismatches;
  stats_.tool_scale = scale_.slow.estimate();
  stats_.tool_scale_sigma = scale_.slow.sigma();
  stats_.tool_scale_depth = scale_.slow.estimate() * est_->state().p.norm();
}

bool Tracker::scale_beyond(const ScaleMemory& m, double share) const {
  // The depth error a stereo pair that sees the tool scaled by 1 + λ makes
  // at the tool's distance from camera 0 (the frame C's origin): λ d.
  return std::abs(m.z()) >= share * opt_.scale_test_z &&
         std::abs(m.estimate()) * est_->state().p.norm() >= share * opt_.ok_sigma_p;
}

Vec3 Tracker::period_gyro(double t, const Vec3& at) const {
  // Up to the first sample at or after t: what an on-time frame has too.
  Vec3 s = Vec3::Zero();
  int n = 0;
  for (int j = hist_.first_at_or_after(t - 0.5 * cam_period2_, [](const Entry& h) { return h.t; });
       j < hist_.size(); ++j) {
    s += hist_[j].u.gyro;
    ++n;
    if (hist_[j].t >= t) break;
  }
  return n >= 3 ? Vec3(s / n) : at;
}

std::uint32_t Tracker::process_camera(CamEvent& e, const Vec3& gyro) {
  const bool count = !e.seen;
  arrival_t_ = e.arrival_t;
  if (calib_on_) est_->set_exposure(e.offset_used, gyro, period_gyro(e.b.t, gyro));
  if (!count) ++stats_.camera_reapplied;
  std::uint32_t flags = 0;
  if (!initialized_) {
    if (count) ++stats_.init_attempts;
    try_initialise(e.b, &flags, count);
    return flags;
  }
  const double t = e.b.t;
  maybe_warn(t);
  constexpr CorrectionSource kId = CorrectionSource::Identification;
  if (opt_.kind == EstimatorKind::OpticalOnly) {
    const Identification id = identify(e.b);
    if (id.ok && id.n_obs > 0) {
      if (count) ++stats_.identifications;
      if (apply_correction(id.obs.data(), id.n_obs, t, CorrectionSource::Identification, &flags, count)) {
        log_health(e, kId, FrameOutcome::Applied, id.n_obs, nullptr);
        return flags;
      }
      log_health(e, kId, FrameOutcome::Refused, id.n_obs, nullptr);
    } else {
      log_health(e, kId, FrameOutcome::NotIdentified, 0, nullptr);
    }
    if (count) ++stats_.camera_no_markers;
    return flags;
  }
  const bool stale = t - last_corr_t_ > opt_.lost_after_s;
  if (stale || track_sigma() > opt_.max_track_sigma) lost_ = true;
  if (!lost_ && !diverged_) {
    const AssociationResult a = assoc_.associate(*est_, rig_, e.b, pixel_noise_used());
    // The frame's identification, a symmetric layout's candidate picked by
    // the predicted attitude (the gyro keeps it when the accelerometer
    // misleads the gravity hint): searched once, when a rule below needs it.
    std::optional<Identification> by_attitude;
    auto identified = [&]() -> const Identification& {
      if (!by_attitude) {
        by_attitude = identify(e.b);
        if (by_attitude->ambiguous) {
          const int c = candidate_by_attitude(*by_attitude);
          if (c >= 0) by_attitude = candidate_identification(*by_attitude, c);
        }
      }
      return *by_attitude;
    };
    // A lone pair after the track has coasted is not applied: the gates have
    // grown wide enough for a reflection to fall in one, and one pair cannot
    // vouch for itself. Its innovation goes into the NIS window all the same.
    const bool lone = a.n == 1 && t - last_corr_t_ > cam_period2_;
    if (lone) push_window(a);
    // Evidence against the state: a batch that failed the NIS test, or
    // blobs enough for the markers while none (or a lone pair) fell in a gate.
    // (Predicted outside every image while the tool's blobs are seen counts:
    // a prediction that ran away must not stop the count.)
    const bool unexplained = (a.assigned == 0 || lone) && e.b.n >= std::min(3, rig_.n_markers());
    // Unexplained blobs that do not form the tool, not even two of its
    // markers (reflections while the markers are hidden), are rejected
    // blobs, not evidence against a track that was consistent so far: it
    // coasts (tracker-cli.md, COASTING) until lost_after_s. After a failed
    // test they count. (tool_in is the identification without the priors,
    // the LEDs facing the cameras and gravity from the accelerometer: what a
    // runaway prediction or a shock may break.)
    const bool against = unexplained && (nis_fail_run_ > 0 || nis_window_.excess || tool_in(e.b));
    if ((a.batch_rejected || against) && !e.hindsight && request_hindsight_shock(t)) {
      e.hindsight = true;
      return flags;  // nothing counted: forward_pass rewinds and applies this frame again
    }
    if (hypothesis_ && count) {
      // A blob in a gate is explained, uniquely or not: the pairs dropped as
      // ambiguous or by the batch test count by their distances, and only the
      // blobs no marker took are charged as unexplained. (Charging the
      // dropped ones would let chance differences of the gates decide between
      // hypotheses that the blobs cannot tell apart.)
      const int pairs = a.n + a.ambiguous + a.nis_removed;
      evidence_.add(t, (a.n > 0 ? a.nis : 0.0) + a.ambiguous_d2 + a.removed_d2, 2 * pairs, e.b.n - pairs,
                    opt_.gate_chi2, hyp_opt_.window_s);
    }
    if (count) {
      stats_.blobs_rejected += static_cast<std::uint64_t>(a.blobs_rejected);
      stats_.ambiguous += static_cast<std::uint64_t>(a.ambiguous);
      stats_.nis_removed += static_cast<std::uint64_t>(a.nis_removed);
    }
    if ((a.n == 0 || lone) && a.ambiguous > 0) {
      // Every pair dropped as ambiguous (markers close together in the image
      // while the gates are wide, as after an initialisation, or more markers
      // than a camera reports blobs): the rigid fit labels the blobs where
      // the nearest neighbours cannot. A correction when it agrees with the
      // prediction; otherwise nothing is applied.
      const Identification& id = identified();
      if (unique_pose(id) && consistent_with_prediction(id) &&
          apply_correction(id.obs.data(), id.n_obs, t, kId, &flags, count)) {
        log_health(e, kId, FrameOutcome::Applied, id.n_obs, nullptr);
        if (count) {
          ++stats_.identifications;
          ++stats_.ambiguities_identified;
        }
        return flags;
      }
    }
    if (a.n > 0 && !lone) {
      if (apply_correction(a.obs.data(), a.n, t, CorrectionSource::Tracking, &flags, count, &a)) {
        log_health(e, CorrectionSource::Tracking, FrameOutcome::Applied, a.n, &a);
        return flags;
      }
      log_health(e, CorrectionSource::Tracking, FrameOutcome::Refused, a.n, &a);
    }
    if (against) {
      // The blobs may still identify the tool. When they do, uniquely (or,
      // for a symmetric layout, one candidate has the predicted attitude,
      // which the gyro keeps when the accelerometer misleads), and away from
      // the prediction, it is the prediction that is wrong (an impact, a
      // motion beyond the IMU's model): re-initialise on them now rather than
      // hold after max_nis_failures frames of running away.
      const Identification& id = identified();
      if (unique_pose(id) && !consistent_with_prediction(id)) {
        initialise_from(id, t, t - anchor_t_ > 2.0 && biases_plausible(), &flags);
        log_health(e, kId, FrameOutcome::Reinitialised, id.n_obs, nullptr);
        if (count) {
          ++stats_.identifications;
          ++stats_.reinitialisations;
          ++stats_.reinit_unexplained;
        }
        flags |= kReinitialised;
        return flags;
      }
    }
    if (a.n == 0 || lone)
      log_health(e, CorrectionSource::Tracking,
                 a.batch_rejected ? FrameOutcome::BatchRejected : FrameOutcome::NoAssociation, 0, &a);
    if (a.batch_rejected || against) {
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
  Identification id = identify(e.b);
  ambiguous_ = id.ambiguous;
  if (id.ambiguous) {
    const int c = resolve_ambiguity(id, t, count);
    if (c >= 0) {
      id = candidate_identification(id, c);
      ambiguous_ = false;
    }
  }
  if (!unique_pose(id)) {
    log_health(e, kId, FrameOutcome::NotIdentified, 0, nullptr);
    if (count) ++stats_.camera_no_markers;
    return flags;
  }
  if (count) ++stats_.identifications;
  if (!diverged_ && !hold_reason_ && consistent_with_prediction(id)) {
    if (apply_correction(id.obs.data(), id.n_obs, t, CorrectionSource::Identification, &flags, count)) {
      log_health(e, kId, FrameOutcome::Applied, id.n_obs, nullptr);
      if (count) ++stats_.reacquisitions;
      return flags;
    }
  }
  // Its attitude contradicts the one the gyro kept through a plain loss of a
  // track that had converged: refused for attitude_veto_s (tracker_options.hpp).
  if (!diverged_ && !hold_reason_ && converged_ && opt_.attitude_veto_s > 0.0 &&
      attitude_d2(id.q, id.cov.bottomRightCorner<3, 3>()) > kChi2Attitude9999) {
    if (std::isnan(veto_since_)) veto_since_ = t;
    if (t - veto_since_ < opt_.attitude_veto_s) {
      log_health(e, kId, FrameOutcome::Refused, id.n_obs, nullptr);
      if (count) {
        ++stats_.attitude_vetoes;
        ++stats_.camera_no_markers;
      }
      return flags;
    }
  }
  // The prediction disagrees with the identified pose: re-initialise on it.
  // The biases survive a plain loss when they are plausible and the last
  // (re)initialisation is not recent; never a divergence.
  const bool keep = !diverged_ && !(hold_reason_ & status_reason::kDeviceReset) && t - anchor_t_ > 2.0 &&
                    biases_plausible();
  initialise_from(id, t, keep, &flags);
  log_health(e, kId, FrameOutcome::Reinitialised, id.n_obs, nullptr);
  if (count) ++stats_.reinitialisations;
  flags |= kReinitialised;
  return flags;
}

void Tracker::log_health(const CamEvent& e, CorrectionSource source, FrameOutcome outcome, int kept,
                         const AssociationResult* a) {
  if (!health_log_ || e.seen) return;
  CorrectionRecord r;
  r.t = e.b.t;
  r.source = source;
  r.outcome = outcome;
  r.blobs = e.b.n;
  r.kept = kept;
  if (a) {
    r.predicted = a->predicted;
    r.assigned = a->assigned;
    r.ambiguous = a->ambiguous;
    r.nis_removed = a->nis_removed;
    r.blobs_rejected = a->blobs_rejected;
    r.near_missed = a->near_missed;
    if (a->n > 0) {
      r.nis = a->nis;
      r.dof = a->dof;
      r.nis_threshold = assoc_.batch_threshold(a->n);
    }
  }
  const int frame = static_cast<int>(health_log_->frames.size());
  health_log_->frames.push_back(r);
  if (!a) return;
  for (int k = 0; k < a->n; ++k) {
    InnovationRecord in;
    in.frame = frame;
    in.marker = a->obs[static_cast<std::size_t>(k)].marker;
    in.camera = a->obs[static_cast<std::size_t>(k)].camera;
    assoc_.innovation(*a, k, &in.innovation, &in.S);
    in.d2 = a->d2[static_cast<std::size_t>(k)];
    health_log_->innovations.push_back(in);
  }
}

Mat15 Tracker::initialize_standard(const NavState& x, const Mat15& S, double t) {
  est_->initialize(x, Mat15::Identity(), t);
  const Mat15 J = error_jacobian(*est_);
  Mat15 P0 = J * (0.5 * (S + S.transpose())) * J.transpose();
  P0 = 0.5 * (P0 + P0.transpose());
  est_->initialize(x, P0.allFinite() ? P0 : S, t);
  return J;
}

bool Tracker::standard_covariance(Mat15* Ps, Mat15* J, Mat15* Ji) const {
  Mat15 Jl = error_jacobian(*est_);
  const Eigen::FullPivLU<Mat15> lu(Jl);
  if (!lu.isInvertible()) return false;
  const Mat15 Jil = lu.inverse();
  *Ps = Jil * est_->covariance() * Jil.transpose();
  if (J) *J = Jl;
  if (Ji) *Ji = Jil;
  return Ps->allFinite();
}

bool Tracker::predicted_pose_cov(Eigen::Matrix<double, 6, 6>* C) const {
  Mat15 Ps;
  if (!standard_covariance(&Ps)) return false;
  *C << Ps.block<3, 3>(kP, kP), Ps.block<3, 3>(kP, kQ), Ps.block<3, 3>(kQ, kP), Ps.block<3, 3>(kQ, kQ);
  return true;
}

double Tracker::attitude_d2(const Quat& q, const Mat3& cov) const {
  constexpr double nan = std::numeric_limits<double>::quiet_NaN();
  Eigen::Matrix<double, 6, 6> C;
  if (!predicted_pose_cov(&C)) return nan;
  const double sq = std::sqrt(std::max(C.bottomRightCorner<3, 3>().diagonal().maxCoeff(), 0.0));
  if (!(sq < kJudgeAttitudeSigma)) return nan;
  const Vec3 d = quat_to_rotvec(q * est_->state().q.conjugate());
  const Eigen::LDLT<Mat3> ldlt(Mat3(C.bottomRightCorner<3, 3>() + cov));
  if (ldlt.info() != Eigen::Success) return nan;
  return d.dot(ldlt.solve(d));
}

int Tracker::candidate_by_attitude(const Identification& id) const {
  int pick = -1;
  for (int i = 0; i < id.n_candidates; ++i) {  // a unique result is candidates[0]
    const PoseCandidate& c = id.candidates[static_cast<std::size_t>(i)];
    const double d2 = attitude_d2(c.q, c.cov.bottomRightCorner<3, 3>());
    if (std::isnan(d2)) return -1;
    if (!(d2 < kChi2Attitude999)) continue;
    if (pick >= 0) return -1;  // two agree: the attitude does not decide
    pick = i;
  }
  return pick;
}

bool Tracker::consistent_with_prediction(const Identification& id) const {
  const NavState& x = est_->state();
  Eigen::Matrix<double, 6, 6> C;
  if (!predicted_pose_cov(&C)) return false;
  const double sp = std::sqrt(std::max(C.topLeftCorner<3, 3>().diagonal().maxCoeff(), 0.0));
  const double sq = std::sqrt(std::max(C.bottomRightCorner<3, 3>().diagonal().maxCoeff(), 0.0));
  if (!(sp < opt_.max_track_sigma) || !(sq < kJudgeAttitudeSigma)) return false;
  Eigen::Matrix<double, 6, 1> d;
  d.head<3>() = id.p - x.p;
  d.tail<3>() = quat_to_rotvec(id.q * x.q.conjugate());
  const Eigen::Matrix<double, 6, 6> S = C + id.cov;
  Eigen::LDLT<Eigen::Matrix<double, 6, 6>> ldlt(S);
  if (ldlt.info() != Eigen::Success) return false;
  const double d2 = d.dot(ldlt.solve(d));
  return std::isfinite(d2) && d2 < kChi2Pose999;
}

bool Tracker::biases_plausible() const {
  const NavState& x = est_->state();
  return x.ba.allFinite() && x.bw.allFinite() && !bias_.excess &&
         x.ba.cwiseAbs().maxCoeff() < 4.0 * rig_.imu.accel_bias_sigma &&
         x.bw.cwiseAbs().maxCoeff() < 4.0 * rig_.imu.gyro_bias_sigma;
}

void Tracker::initialise_from(const Identification& id, double t, bool keep, std::uint32_t* flags) {
  NavState x0;
  x0.p = id.p;
  x0.q = id.q.normalized();
  Mat15 S = prior_std(id.cov);
  bool kept = false;
  if (initialized_ && keep) {
    const NavState& x = est_->state();
    Mat15 Ps;
    if (x.finite() && standard_covariance(&Ps)) {
      kept = true;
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
  // The calibration is held until the track converges (hold_calibration);
  // the IMU origin's share of the held P_bb, negligible, stands in for the
  // one release_calibration adds.
  CalibrationBlock cal;
  Mat15xC Sxc = Mat15xC::Zero();
  if (calib_on_) {
    decouple_calibration();
    cal = *est_->calibration();
    hold_calibration(&cal);
    add_imu_origin_share(x0.q, cal.Pcc, &S, &Sxc);
  }
  const Mat15 J = initialize_standard(x0, S, t);
  if (calib_on_) {
    // J maps the standard perturbation (truth − estimate) to the
    // estimator's error; the calibration's error ĉ − c is minus it.
    cal.Pxc = -(J * Sxc);
    est_->set_calibration(cal);
  }
  anchor_x_ = x0;
  anchor_P_ = est_->covariance();
  if (calib_on_) anchor_cal_ = *est_->calibration();
  anchor_t_ = t;
  last_good_ = x0;
  last_corr_t_ = t;
  last_accept_t_ = std::max(t, arrival_t_);
  nis_fail_run_ = 0;
  nis_window_.clear();
  drift_.clear();
  if (!kept) bias_.reset(t);
  lost_ = false;
  diverged_ = false;
  veto_since_ = std::numeric_limits<double>::quiet_NaN();
  hold_reason_ = 0;
  ambiguous_ = false;
  converged_ = false;  // until corrections leave the pose well determined
  verified_ = 0;
  anchor_st_ = status();
  // Frames after t were tried before; run them again on the new state.
  unapply_events_after(t);
  log_obs(t, id.obs.data(), id.n_obs, CorrectionSource::Identification);
  *flags |= kCorrected;
}

void Tracker::try_initialise(const BlobSet& b, std::uint32_t* flags, bool count) {
  const Identification id = identify(b);
  if (id.ambiguous && gravity_known_) resolve_ambiguity(id, b.t, count);
  if (!unique_pose(id)) {
    count_id_failure(b, id);
    if (!gravity_known_ && (id.ambiguous || id.contested))
      ambiguous_t_[static_cast<std::size_t>(ambiguous_head_++ % kIdentRing)] = b.t;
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

bool Tracker::rest_update(const ImuSample& u, double* t_init) {
  rest_.push(u, opt_.rest_duration_s);  // the window just over rest_duration_s
  const double t0 = rest_.t0();
  if (u.t - t0 < opt_.rest_duration_s * 0.999 || rest_.size() < 10) return false;
  if (!rest_limits_.still(rest_.std_gyro(), rest_.std_accel()) || !rest_limits_.gravity_like(rest_.mean_accel()))
    return false;
  const Vec3 mg = rest_.mean_gyro(), ma = rest_.mean_accel();
  // The identified poses in the window must agree (the unit did not move).
  if (!have_last_ident_ || last_ident_t() < t0) return false;
  const int ni = std::min(ident_head_, kIdentRing);
  const IdentRecord& ref = idents_[static_cast<std::size_t>((ident_head_ - 1) % kIdentRing)];
  // The window's records, newest first, and each one's pose offset from the newest.
  const auto record = [&](int k) -> const IdentRecord& {
    return idents_[static_cast<std::size_t>((ident_head_ - 1 - k) % kIdentRing)];
  };
  const auto offset = [&](const IdentRecord& r) {
    Vec6 d;
    d.head<3>() = r.p - ref.p;
    d.tail<3>() = quat_to_rotvec(r.q * ref.q.conjugate());
    return d;
  };
  int used = 0;
  double chi2 = 0.0;
  for (int k = 1; k < ni && record(k).t >= t0; ++k) {
    const Vec6 d = offset(record(k));
    const Mat6 S = 4.0 * (record(k).cov + ref.cov);
    chi2 += d.dot(S.ldlt().solve(d));
    ++used;
  }
  if (used > 0 && chi2 > chi2_quantile(6 * used, 0.99999)) return false;
  // Without the rig's gravity nothing later tells a wrong labeling from the
  // right one: a rest with frames left ambiguous (a near-symmetric layout,
  // whose lone unique frame is a coin toss) must show its one pose on at
  // least four times as many.
  int ambiguous = 0;
  for (int k = 0; k < std::min(ambiguous_head_, kIdentRing); ++k)
    if (ambiguous_t_[static_cast<std::size_t>((ambiguous_head_ - 1 - k) % kIdentRing)] >= t0) ++ambiguous;
  if (4 * ambiguous > used + 1) return false;
  // The unit rested: the identified poses in the window are independent
  // looks at one pose. Their information-weighted mean (about the newest)
  // fixes G_C's direction, which no later frame corrects, to a σ √n smaller
  // than one frame's attitude (degrees for a small or flat layout).
  Mat6 info = Mat6::Zero();
  Vec6 eta = Vec6::Zero();
  for (int k = 0; k <= used; ++k) {
    const Eigen::LDLT<Mat6> ldlt(record(k).cov);
    if (ldlt.info() != Eigen::Success || !(ldlt.vectorD().minCoeff() > 0.0)) continue;
    const Mat6 W = ldlt.solve(Mat6::Identity());
    info += W;
    eta += W * offset(record(k));
  }
  Identification at_rest = last_ident_;
  const Eigen::LDLT<Mat6> info_ldlt(info);
  if (info_ldlt.info() == Eigen::Success && info_ldlt.vectorD().minCoeff() > 0.0) {
    const Vec6 mean = info_ldlt.solve(eta);
    const Mat6 cov = info_ldlt.solve(Mat6::Identity());
    if (mean.allFinite() && cov.allFinite()) {
      at_rest.p = ref.p + mean.head<3>();
      at_rest.q = (rotvec_to_quat(mean.tail<3>()) * ref.q).normalized();
      at_rest.cov = 0.5 * (cov + cov.transpose());
    }
  }
  // At rest: G_C = −R(q̂)·mean specific force; ω̂_b = mean gyro.
  cfg_.gravity = -(at_rest.q.normalized() * ma);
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
  const double t_at = (ti >= hist_[0].t) ? ti : u.t;
  initialise_from(at_rest, t_at, false, &flags);
  initialized_ = true;
  stats_.init_time = t_at;
  next_flags_ |= kJustInitialised | flags;
  *t_init = t_at;
  return true;
}

bool Tracker::tool_in(const BlobSet& b) const {
  const Identification id = identify(b, false);
  return unique_pose(id) || id.ambiguous || id.marker_pair;
}

Identification Tracker::identify(const BlobSet& b, bool priors) const {
  IdentifyOptions io;
  if (!priors) io.facing = FacingPrior::None;
  if (priors && gravity_known_ && hist_.size() > 0) {
    Vec3 a = Vec3::Zero();
    int n = 0;
    for (int j = hist_.size() - 1; j >= 0 && n < 8; --j) {
      const Entry& h = hist_[j];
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
  io.unit_facing = unit_facing_;
  io.symmetries = symmetries_.data();
  io.n_symmetries = static_cast<int>(symmetries_.size());
  return identify_markers(rig_id_, b, pixel_noise_used(), io);
}

bool Tracker::pose_sigma_ok(const Mat15& P, const CalibrationBlock* cal, const Quat& q) const {
  const double sp2 = opt_.ok_sigma_p * opt_.ok_sigma_p;
  const double sq = opt_.ok_sigma_deg * 0.017453292519943295 * att_scale_;
  const double sq2 = sq * sq;
  const Vec3 pp = marker_frame_on() && cal ? Vec3(marker_origin_cov(P, *cal, q).diagonal()) : Vec3(P.diagonal().segment<3>(kP));
  for (int k = 0; k < 3; ++k)
    if (!(pp[k] <= sp2) || !(P(kQ + k, kQ + k) <= sq2)) return false;
  return true;
}

Mat3 Tracker::marker_origin_cov(const Mat15& P, const CalibrationBlock& cal, const Quat& q) {
  const Mat3 R = q.toRotationMatrix();
  const Mat3 Ppb = cal.Pxc.template block<3, 3>(kP, kCalB) * R.transpose();
  return P.template block<3, 3>(kP, kP) + Ppb + Ppb.transpose() +
         R * cal.Pcc.template block<3, 3>(kCalB, kCalB) * R.transpose();
}

Mat15 Tracker::pose_covariance() const {
  if (!last_out_) return Mat15::Constant(std::numeric_limits<double>::quiet_NaN());
  const Entry& h = *last_out_;
  Mat15 P = h.P;
  if (marker_frame_on()) {
    // The reported point p + R b̂: δp' = δp + R δb (as P_diag, without the
    // lever arm of the attitude error), so Cov(δp', δx) = P_px + R P_bx.
    const Mat3 R = h.x.q.toRotationMatrix();
    const Eigen::Matrix<double, 3, kErrDim> Rbx = R * h.cal.Pxc.template middleCols<3>(kCalB).transpose();
    P.middleRows<3>(kP) += Rbx;
    P.middleCols<3>(kP) += Rbx.transpose();
    P.block<3, 3>(kP, kP) = marker_origin_cov(h.P, h.cal, h.x.q);
  }
  return P;
}

void Tracker::count_id_failure(const BlobSet& b, const Identification& id) {
  unsigned mask = 0;
  for (int k = 0; k < b.n; ++k) mask |= 1u << static_cast<unsigned>(b.blobs[static_cast<std::size_t>(k)].camera);
  int cams = 0;
  for (; mask; mask &= mask - 1) ++cams;
  if (cams < 2) ++stats_.id_fail_cameras;
  else if (id.ambiguous || id.contested) ++stats_.id_fail_ambiguous;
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

void Tracker::maybe_warn(double t) {
  // Innovations steadily beyond the noise figures, or a σ above the OK
  // bounds: say once what it means.
  if (!nis_window_.excess && !noise_.excess) inconsistent_since_ = t;
  if (!warned_inconsistent_ && t - inconsistent_since_ >= kNoPoseWarnAfter && warning_.empty()) {
    // The stretch without OK poses, and blobs noisier than the tolerance, are said by this.
    warned_inconsistent_ = warned_not_ok_ = warned_noise_ = true;
    char head[96];
    std::snprintf(head, sizeof head, "innovations inconsistent for %.0f s: ", t - inconsistent_since_);
    warning_ = head + inconsistency_advice();
  }
  if (!warned_uncertain_ && t - uncertain_since_ >= kNoPoseWarnAfter && warning_.empty()) {
    warned_uncertain_ = warned_not_ok_ = true;
    char head[96];
    std::snprintf(head, sizeof head, "poses INVALID for %.0f s for their uncertainty alone: ", t - uncertain_since_);
    warning_ = head + uncertainty_advice();
  }
  if (!warned_scale_ && scale_.excess && warning_.empty()) {
    warned_scale_ = warned_not_ok_ = true;  // the stretch without OK poses is said by this
    warning_ = "the tool's scale contradicts the rig: " + scale_advice();
  }
  // Blobs noisier than the rig says but within the tolerance: the poses are
  // OK with the wider σ the measured noise gives, and the rig should say so.
  if (!(noise_.factor() >= kNoisyFactor) || nis_window_.excess || noise_.excess)
    noisy_since_ = std::numeric_limits<double>::quiet_NaN();
  else if (!(noisy_since_ <= t)) noisy_since_ = t;
  if (!warned_noise_ && !warned_inconsistent_ && t - noisy_since_ >= kNoPoseWarnAfter && warning_.empty()) {
    warned_noise_ = true;
    char msg[512];
    std::snprintf(msg, sizeof msg,
                  "the blobs are noisier than camera.pixel_noise = %.2f px: the innovations show %.2f px, and the "
                  "filter runs with that (the tracker accepts up to %.2g × the rig's figure, --noise-tolerance). Set "
                  "camera.pixel_noise to it in the rig file, or, if the blobs were as the rig says before, has a "
                  "camera moved since its calibration?",
                  sigma_px_, sigma_px_ * noise_.measured(), opt_.noise_tolerance);
    warning_ = msg;
  }
  // Poses, but none OK for a while, or few over the last seconds, for
  // whatever reasons: name them.
  const bool none = stats_.poses > 0 && t - not_ok_since_ >= kNoPoseWarnAfter;
  const bool few = std::isfinite(recent_t0_) && t - recent_t0_ >= 2.0 * kNoPoseWarnAfter &&
                   recent_ok_ < kFewOkShare * recent_poses_;
  if (!warned_not_ok_ && (none || few) && warning_.empty()) {
    warned_not_ok_ = true;
    std::string why;
    std::uint32_t seen = 0;  // the reasons of a fifth of the poses not OK or more
    const double n = none ? static_cast<double>(not_ok_poses_) : recent_poses_ - recent_ok_;
    for (std::size_t k = 0; k < not_ok_counts_.size(); ++k) {
      const double c = none ? static_cast<double>(not_ok_counts_[k]) : recent_counts_[k];
      if (!(c > 0.0) || c * 5.0 < n) continue;
      seen |= 1u << k;
      char b[64];
      std::snprintf(b, sizeof b, "%s%s %.0f %%", why.empty() ? "" : ", ", reasons_to_string(1u << k).c_str(),
                    100.0 * std::min(c / n, 1.0));
      why += b;
    }
    char head[96];
    if (none) std::snprintf(head, sizeof head, "no OK pose for %.0f s (", t - not_ok_since_);
    else
      std::snprintf(head, sizeof head, "few OK poses (%.0f %% over about the last %.0f s; of the others ",
                    100.0 * recent_ok_ / recent_poses_, kNoPoseWarnAfter);
    warning_ = head + why + "): " + not_ok_advice(seen);
  }
  if (warned_ || stats_.poses > 0 || !std::isfinite(first_camera_t_) || t - first_camera_t_ < kNoPoseWarnAfter) return;
  warned_ = true;
  char head[96];
  std::snprintf(head, sizeof head, "no pose %.0f s after the first CAMERA frame: ", t - first_camera_t_);
  warning_ = head + stats_.no_pose_cause(sigma_px_);
}

std::string Tracker::not_ok_advice(std::uint32_t seen) {
  // The advice of the likeliest root cause: re-initialising, coasting and
  // losing the track follow from the others.
  namespace sr = status_reason;
  constexpr std::uint32_t held = sr::kDiverged | sr::kClockJump | sr::kDeviceReset | sr::kSaturated | sr::kShock;
  if (seen & sr::kMiscalibrated) {
    warned_scale_ = true;
    return scale_advice();
  }
  if (seen & sr::kInconsistent) {
    warned_inconsistent_ = warned_noise_ = true;
    return inconsistency_advice();
  }
  if (seen & sr::kAmbiguous) return "ambiguous labelings of a symmetric marker layout (see `oitrack rig check`).";
  if (seen & held) return "the pose is held (" + reasons_to_string(seen & held) + ") until the markers are identified again.";
  if (seen & sr::kLost) return "the track is lost and the blobs not identified: " + stats_.no_pose_cause(sigma_px_) + ".";
  if (seen & (sr::kCoasting | sr::kCoastLimit))
    return "no camera frame accepted (markers hidden, out of view, or their blobs rejected).";
  warned_uncertain_ = true;
  return uncertainty_advice();
}

std::string Tracker::inconsistency_advice() const {
  // The drift and bias tests speak only when the innovations themselves pass.
  const bool innovations_pass = !nis_window_.excess && !noise_.excess && nis_fail_run_ == 0;
  if (drift_.excess && innovations_pass) {
    char msg[512];
    std::snprintf(msg, sizeof msg,
                  "the camera frames keep turning the attitude the same way, further than its σ allows (d² = %.1f "
                  "over the last few seconds against χ²(3)): the track has settled off in attitude, and the poses "
                  "are INVALID (inconsistent) until its corrections agree with its covariance again. A small or flat "
                  "marker layout shows its tilt poorly at this distance and blob noise (see `oitrack rig check`).",
                  drift_.d2());
    return msg;
  }
  if (bias_.excess && innovations_pass) {
    const Vec3 ba = est_->state().ba;
    char msg[600];
    std::snprintf(msg, sizeof msg,
                  "the accelerometer bias estimate (%.2f, %.2f, %.2f) m/s² lies far outside its prior (σ %.2g m/s² "
                  "per axis, d² = %.1f against χ²(3)): the track has most likely settled off in attitude and holds "
                  "the gravity it cannot explain as a bias, so the poses are INVALID (inconsistent) until the "
                  "estimate is plausible again. A small or flat marker layout shows its tilt poorly (see `oitrack "
                  "rig check`); an accelerometer whose bias is really that large needs a wider prior "
                  "in the rig (imu.accel_bias_sigma).",
                  ba.x(), ba.y(), ba.z(), rig_.imu.accel_bias_sigma, bias_.d2);
    return msg;
  }
  // The gates and the NIS removal drop the worst pairs, so the NIS understates the blobs' noise.
  const double mean = stats_.nis_dof > 0 ? stats_.mean_nis_per_dof() : 0.0;
  const double nis = std::max(nis_window_.nis_per_dof(), mean);
  char msg[600];
  std::snprintf(msg, sizeof msg,
                "NIS per degree of freedom %.2f (about 1 when the noise figures hold); the poses are INVALID "
                "(inconsistent). Are the blobs noisier than camera.pixel_noise = %.2f px allows (the accepted "
                "innovations suggest %.2f px, and the gates drop the worst; the tracker accepts up to %.2g × it, "
                "--noise-tolerance), or has a camera moved since its calibration?",
                nis, sigma_px_,
                std::max(pixel_noise_used() * std::sqrt(std::max(nis, 1.0)),
                         noise_.dof > 0.0 ? sigma_px_ * noise_.measured() : 0.0),
                opt_.noise_tolerance);
  return msg;
}

std::string Tracker::scale_advice() const {
  // The memory that failed (the long one when both did: the more precise).
  const ScaleMemory& m = scale_beyond(scale_.slow, 0.8) ? scale_.slow : scale_.fast;
  const double l = m.estimate(), d = est_->state().p.norm();
  char msg[600];
  std::snprintf(msg, sizeof msg,
                "the blobs show the tool %.2f ± %.2f %% %s than the rig's marker layout (z = %.1f), i.e. a depth "
                "error of up to %.1f mm at %.2f m against the OK bound of %.3g mm; the poses are INVALID "
                "(miscalibrated). Has a camera moved since the stereo calibration (`oitrack calibrate stereo`), or "
                "are the markers not where the rig says (`oitrack calibrate sensor-unit`)?",
                100.0 * std::abs(l), 100.0 * m.sigma(), l > 0.0 ? "larger" : "smaller", m.z(),
                1e3 * std::abs(l) * d, d, opt_.ok_sigma_p * 1e3);
  return msg;
}

std::string Tracker::uncertainty_advice() const {
  const Mat15 P = pose_covariance();  // of the pose last written
  const double sp = std::sqrt(std::max(P.diagonal().segment<3>(kP).maxCoeff(), 0.0));
  const double sq = std::sqrt(std::max(P.diagonal().segment<3>(kQ).maxCoeff(), 0.0)) / att_scale_;
  char msg[400];
  std::snprintf(msg, sizeof msg,
                "position σ %.1f mm, attitude σ %.2f° against the OK bounds of %.3g mm and %.3g°; the blobs "
                "(camera.pixel_noise = %.2f px) at this distance do not determine the pose better. Cameras "
                "closer or further apart, a larger marker layout, or wider bounds (--ok-sigma MM,DEG) make "
                "them OK.",
                sp * 1e3, sq * 57.29577951308232, opt_.ok_sigma_p * 1e3, opt_.ok_sigma_deg, sigma_px_);
  return msg;
}

void Tracker::fill_estimate(const Entry& h, Estimate* out) {
  last_out_ = &h;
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
    // Held (hold_calibration): ĉ is as uncertain as when it was held.
    if (h.st.calib_held) out->calib_sigma = h.st.calib_P.diagonal().cwiseMax(0.0).cwiseSqrt();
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
    out->P_diag.segment<3>(kP) = marker_origin_cov(h.P, h.cal, x.q).diagonal();  // of the reported point
  }
  std::uint32_t f = next_flags_;
  next_flags_ = 0;
  const double since_accept = h.t - last_accept_t_;
  if (since_accept > opt_.coast_after_s) f |= kCoasting;
  if (lost_ || diverged_) f |= kLost;
  out->flags = f;
  // Pose status (see the header comment).
  namespace sr = status_reason;
  std::uint32_t r = hold_reason_;
  const double since = h.t - last_corr_t_;
  // Lost for staleness alone is coasting, bounded by the coast limit; lost
  // for any other cause (σ too large, a hold) is INVALID.
  if (lost_ && since <= opt_.lost_after_s) r |= sr::kLost;
  if (since_accept > cam_period2_) r |= sr::kCoasting;
  if (since > opt_.coast_limit_s) r |= sr::kCoastLimit;
  if (last_saturated_t_ >= last_corr_t_) r |= sr::kSaturated;
  if (last_shock_t_ >= last_corr_t_) r |= sr::kShock;
  // Not converged since a (re-)initialisation, nor before the NIS test over
  // several frames has had frames enough. Since then, while camera frames
  // come, a pose block too uncertain to vouch for (coasting has its own
  // bound, the coast limit).
  const bool window_short = opt_.window_nis_prob > 0.0 && opt_.kind != EstimatorKind::OpticalOnly &&
                            nis_window_.n < track::NisWindow::kMinFrames;
  const bool fresh = since_accept <= cam_period2_;
  const bool sigma_ok = !fresh || pose_sigma_ok(h.P, calib_on_ ? &h.cal : nullptr, x.q);
  if (!converged_ || window_short) r |= sr::kInitialising;
  else if (!sigma_ok) r |= sr::kUncertain;
  // Not OK for the pose σ alone, converging or converged: maybe_warn says so
  // when it lasts.
  const bool sigma_only = fresh && !sigma_ok && verified_ >= kMinVerified && !(r & ~(sr::kInitialising | sr::kUncertain));
  if (!sigma_only) uncertain_since_ = std::numeric_limits<double>::quiet_NaN();
  else if (!(uncertain_since_ <= h.t)) uncertain_since_ = h.t;
  if (nis_fail_run_ > 0 || nis_window_.excess || noise_.excess || drift_.excess || bias_.excess)
    r |= sr::kInconsistent;
  if (scale_.excess) r |= sr::kMiscalibrated;
  if (ambiguous_) r |= sr::kAmbiguous;
  out->reasons = r;
  if (r == 0) {
    not_ok_since_ = std::numeric_limits<double>::quiet_NaN();
    not_ok_counts_.fill(0);
    not_ok_poses_ = 0;
  } else {
    if (!(not_ok_since_ <= h.t)) not_ok_since_ = h.t;
    ++not_ok_poses_;
    for (std::size_t k = 0; k < not_ok_counts_.size(); ++k) not_ok_counts_[k] += (r >> k) & 1u;
  }
  // The same over the last few seconds, leaky: a few OK poses now and then
  // must not hide that most are not.
  const double w = std::isfinite(recent_t_) && h.t > recent_t_ ? std::exp(-(h.t - recent_t_) / kNoPoseWarnAfter) : 1.0;
  if (!std::isfinite(recent_t_)) recent_t0_ = h.t;
  recent_t_ = std::isfinite(recent_t_) ? std::max(recent_t_, h.t) : h.t;
  recent_poses_ = w * recent_poses_ + 1.0;
  recent_ok_ = w * recent_ok_ + (r == 0 ? 1.0 : 0.0);
  for (std::size_t k = 0; k < recent_counts_.size(); ++k) recent_counts_[k] = w * recent_counts_[k] + ((r >> k) & 1u);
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

std::unique_ptr<Estimator> Tracker::new_estimator() {
  std::unique_ptr<Estimator> e = make_estimator(opt_.kind, rig_, cfg_);
  e->set_pixel_noise(pixel_noise_used());
  calib_on_ = e->enable_calibration(calib_opt_);
  stats_.calib_time_offset = calib_on_ && calib_opt_.time_offset;
  stats_.calib_imu_position = calib_on_ && calib_opt_.imu_position;
  stats_.pose_in_marker_frame = marker_frame_on();
  return e;
}

void Tracker::add_imu_origin_share(const Quat& q, const MatC& Pcc, Mat15* S, Mat15xC* Sxc) const {
  if (!calib_opt_.imu_position) return;
  // The markers fix p + R(Bm + b); with b uncertain, so is the IMU origin:
  // p − p̂ = −R(b − b̂), i.e. S_pp += R P_bb Rᵀ and cov(p, c) = −R cov(b, c),
  // the whole rows of b (with −R P_bb alone the joint is not positive
  // semi-definite once t_d and b are correlated).
  const Mat3 R = q.toRotationMatrix();
  S->block<3, 3>(kP, kP) += R * Pcc.block<3, 3>(kCalB, kCalB) * R.transpose();
  Sxc->block<3, kCalDim>(kP, 0) = -R * Pcc.block<3, kCalDim>(kCalB, 0);
}

void Tracker::hold_calibration(CalibrationBlock* cal) {
  // While held: a tiny P_cc on the states that are on (positive definite, c
  // does not move), none on those that are off.
  constexpr double kHeldT = 1e-14, kHeldB = 1e-12;  // s², m²
  if (!calib_held_) calib_P_ = cal->Pcc;  // a re-initialisation while held keeps the first
  calib_held_ = true;
  const MatC prior = calib_opt_.prior();
  cal->Pcc.setZero();
  if (prior(kCalT, kCalT) > 0.0) cal->Pcc(kCalT, kCalT) = kHeldT;
  for (int k = 0; k < 3; ++k)
    if (prior(kCalB + k, kCalB + k) > 0.0) cal->Pcc(kCalB + k, kCalB + k) = kHeldB;
  cal->Pxc.setZero();
}

void Tracker::release_calibration() {
  calib_held_ = false;
  CalibrationBlock cal = *est_->calibration();
  const MatC Pcc = 0.5 * (calib_P_ + calib_P_.transpose());
  // In the standard perturbation (add_imu_origin_share). Not there: c stays
  // pinned, and the poses are of the markers' frame as the rig has it.
  Mat15 S, J, Ji;
  if (!standard_covariance(&S, &J, &Ji)) return;
  Mat15xC Sxc = -(Ji * cal.Pxc);
  add_imu_origin_share(est_->state().q, Pcc, &S, &Sxc);
  cal.Pcc = Pcc;
  Mat15 P = J * S * J.transpose();
  P = 0.5 * (P + P.transpose());
  cal.Pxc = -(J * Sxc);
  if (!P.allFinite() || !cal.finite()) return;
  est_->restore(est_->state(), P, est_->time());
  est_->set_calibration(cal);
}

void Tracker::decouple_calibration() {
  if (!calib_on_) return;
  CalibrationBlock cal = *est_->calibration();
  cal.Pxc.setZero();
  cal.Pcc = 0.5 * (cal.Pcc + cal.Pcc.transpose());
  if (!cal.finite() || cal.Pcc.llt().info() != Eigen::Success) return reset_calibration();
  est_->set_calibration(cal);
}

}  // namespace oitrack
