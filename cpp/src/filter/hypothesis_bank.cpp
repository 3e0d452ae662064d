// The tracker's bank of pose hypotheses for symmetric tools
// (filter/hypothesis_bank.hpp says how they are told apart; tracker.hpp how
// the rest of the track works). Each hypothesis is a whole Tracker, seeded
// with one candidate pose and fed the same frames, so late frames, the
// online calibration and the divergence tests work in it as in any track.
// The bank is allocated when it starts (at most four times a second), never per
// sample.
#include "oitrack/filter/tracker.hpp"

namespace oitrack {

namespace {
constexpr double kBankCooldownS = 0.25;  // s between two bank starts
}  // namespace

int Tracker::resolve_ambiguity(const Identification& id, double t, bool count) {
  if (id.n_candidates < 2) return -1;
  if (initialized_ && !diverged_ && !hold_reason_) {
    // After a loss the coasted prediction may still tell the candidates
    // apart: by the whole pose, else by the attitude alone (the gyro keeps it
    // for many seconds; the k poses differ by a rotation).
    int pick = -1;
    for (int i = 0; i < id.n_candidates; ++i) {
      if (!consistent_with_prediction(candidate_identification(id, i))) continue;
      if (pick >= 0) {
        pick = -1;  // two agree: the pose does not decide
        break;
      }
      pick = i;
    }
    if (pick < 0) pick = candidate_by_attitude(id);
    if (pick >= 0) return pick;
  }
  if (count && !hypothesis_ && n_bank_ == 0 && !bank_requested_ && gravity_known_ &&
      opt_.kind != EstimatorKind::OpticalOnly && id.n_candidates <= opt_.max_hypotheses &&
      t - bank_started_ >= kBankCooldownS) {
    bank_id_ = id;
    bank_t_ = t;
    bank_requested_ = true;
  }
  return -1;
}

void Tracker::start_bank() {
  bank_requested_ = false;
  if (tracking()) return;  // the track was found meanwhile
  const int k = bank_id_.n_candidates;
  TrackerOptions o = opt_;
  o.max_hypotheses = 0;
  bank_.clear();
  for (int i = 0; i < k; ++i) {
    bank_.push_back(std::unique_ptr<Tracker>(new Tracker(rig_, o, &symmetries_)));
    bank_.back()->seed_hypothesis(*this, i, bank_t_);
    bank_out_[static_cast<std::size_t>(i)] = false;
  }
  n_bank_ = k;
  bank_started_ = bank_t_;
  // The candidates of a k-fold symmetry (or a flat tool's flip) differ by
  // rotations about one axis of the body.
  const Vec3 d = quat_to_rotvec(bank_id_.candidates[0].q.conjugate() * bank_id_.candidates[1].q);
  bank_axis_B_ = d.norm() > 1e-9 ? Vec3(d.normalized()) : Vec3::Zero();
  bank_ref_set_.fill(false);
  bank_excitation_ = 0.0;
  ++stats_.hypothesis_banks;
}

void Tracker::seed_hypothesis(const Tracker& parent, int candidate, double t) {
  hypothesis_ = true;
  warned_ = true;
  cfg_ = parent.cfg_;
  gravity_known_ = true;
  sigma_px_ = parent.sigma_px_;
  noise_ = parent.noise_;  // the blobs are the same
  est_ = new_estimator();
  epoch_ = parent.epoch_;
  first_camera_t_ = parent.first_camera_t_;
  have_rest_bw_ = parent.have_rest_bw_;
  rest_bw_ = parent.rest_bw_;
  rest_bw_sigma_ = parent.rest_bw_sigma_;
  // The parent's inputs (the states will be this hypothesis' own) and the
  // camera frames after t that it has not processed yet.
  const int n = std::min(parent.hist_.size(), static_cast<int>(hist_.capacity()));
  hist_.reset_to(n);
  for (int j = 0; j < n; ++j) {
    const Entry& src = parent.hist_[parent.hist_.size() - n + j];
    Entry& e = hist_[j];
    e.t = src.t;
    e.u = src.u;
    e.has_state = false;
    e.flags = 0;
  }
  for (int k = 0; k < parent.events_.size(); ++k) {
    const CamEvent& ev = parent.events_[k];
    if (ev.b.t > t) insert_event(ev.b, ev.offset_used);
  }
  // Start from the parent's biases and calibration when it had a plausible track.
  const bool keep = parent.initialized_ && !parent.diverged_ &&
                    !(parent.hold_reason_ & status_reason::kDeviceReset) && parent.biases_plausible();
  if (keep) est_->restore(parent.est_->state(), parent.est_->covariance(), parent.est_->time());
  if (calib_on_ && parent.calib_on_) {
    est_->set_calibration(*parent.est_->calibration());
    calib_held_ = parent.calib_held_;  // a held calibration's own covariance comes along
    calib_P_ = parent.calib_P_;
  }
  initialized_ = keep;
  std::uint32_t flags = 0;
  initialise_from(candidate_identification(parent.bank_id_, candidate), t, keep, &flags);
  initialized_ = true;
  stats_.init_time = t;
  forward_from(first_index_at_or_after(t));
}

void Tracker::update_bank() {
  if (tracking()) return end_bank();  // identified on its own
  std::array<bool, kMaxPoseCandidates> alive{}, converged{};
  std::array<HypothesisEvidence, kMaxPoseCandidates> ev{};
  // The cheapest hypothesis still tracking: what one that drops out is judged against.
  int best = -1;
  for (int i = 0; i < n_bank_; ++i) {
    const Tracker& h = *bank_[static_cast<std::size_t>(i)];
    if (!bank_out_[static_cast<std::size_t>(i)] && h.tracking() &&
        (best < 0 || h.evidence_.cost < bank_[static_cast<std::size_t>(best)]->evidence_.cost))
      best = i;
  }
  int n_alive = 0;
  for (int i = 0; i < n_bank_; ++i) {
    const std::size_t s = static_cast<std::size_t>(i);
    const Tracker& h = *bank_[s];
    if (!h.tracking() && !bank_out_[s]) {
      // Out for good. Lost, held or even diverged while it explained the
      // blobs as well as the best: no evidence against it (of two tracks the
      // blobs cannot tell apart, one may diverge alone), so no rival wins by it.
      if (best >= 0 &&
          !h.evidence_.worse_than(bank_[static_cast<std::size_t>(best)]->evidence_, hyp_opt_.loser_sigmas))
        return end_bank();
      bank_out_[s] = true;
    }
    alive[s] = !bank_out_[s];
    converged[s] = h.converged_ && h.nis_fail_run_ == 0;
    ev[s] = h.evidence_;
    n_alive += alive[s] ? 1 : 0;
  }
  if (n_alive == 0) return end_bank();
  // How far the tool has turned its symmetry axis or moved across it since
  // each track converged (every track sees the same motion).
  for (int i = 0; i < n_bank_ && bank_axis_B_.norm() > 0.0; ++i) {
    const std::size_t s = static_cast<std::size_t>(i);
    const Tracker& h = *bank_[s];
    if (!alive[s] || !converged[s]) continue;
    const Quat& q = h.est_->state().q;
    const Vec3 c = h.markers_centroid(h.est_->state().p, q);
    if (!bank_ref_set_[s]) {
      bank_ref_q_[s] = q;
      bank_ref_c_[s] = c;
      bank_ref_set_[s] = true;
      continue;
    }
    const Vec3 u0 = bank_ref_q_[s] * bank_axis_B_, u = q * bank_axis_B_;
    const double tilt = std::acos(std::clamp(u.dot(u0), -1.0, 1.0));
    const Vec3 shift = c - bank_ref_c_[s];
    const double across = (shift - u0 * u0.dot(shift)).norm();
    bank_excitation_ = std::max({bank_excitation_, tilt / hyp_opt_.min_tilt_rad, across / hyp_opt_.min_shift_m});
  }
  if (!(bank_excitation_ >= 1.0)) return;
  const int w = select_hypothesis(ev.data(), alive.data(), converged.data(), n_bank_, hyp_opt_);
  if (w < 0) return;
  const Tracker& h = *bank_[static_cast<std::size_t>(w)];
  ++stats_.hypothesis_decisions;
  stats_.hypothesis_decision_s = h.est_->time() - bank_t_;
  adopt(h);
  end_bank();
}

Vec3 Tracker::markers_centroid(const Vec3& p, const Quat& q) const {
  Vec3 c = rig_.marker_centroid();
  if (calib_on_ && calib_opt_.imu_position) c += est_->calibration()->marker_offset();
  return p + q * c;
}

void Tracker::adopt(const Tracker& h) {
  const double t = h.est_->time();
  est_->restore(h.est_->state(), h.est_->covariance(), t);
  if (calib_on_ && h.calib_on_) est_->set_calibration(*h.est_->calibration());
  restore_status(h.status(), h.est_->state());
  ambiguous_ = false;
  last_good_ = h.last_good_;
  anchor_x_ = est_->state();
  anchor_P_ = est_->covariance();
  if (calib_on_) anchor_cal_ = *est_->calibration();
  anchor_t_ = t;
  anchor_st_ = status();
  if (!initialized_) {
    initialized_ = true;
    stats_.init_time = t;
    next_flags_ |= kJustInitialised;
  } else {
    ++stats_.reinitialisations;
    next_flags_ |= kReinitialised;
  }
  unapply_events_after(t);
  // The newest sample carries the adopted state: its pose is written now.
  if (hist_.size() > 0 && hist_.newest().t == t) {
    Entry& e = hist_.newest();
    e.x = est_->state();
    e.P = est_->covariance();
    if (calib_on_) e.cal = *est_->calibration();
    e.has_state = true;
    e.st = status();
  }
}

}  // namespace oitrack
