#pragma once
// The marker filter's per-sample members (marker_filter.hpp declares them):
// the prediction, the corrections and the measurement rows. Only the files
// that instantiate a MarkerFilter include this (riekf.cpp, mekf.cpp): every
// other user calls those instantiations, compiled once at -O3.
#include <cmath>
#include <string>

#include "oitrack/filter/augmented_batch.hpp"
#include "oitrack/filter/marker_filter.hpp"

namespace oitrack {
namespace kalman {

template <class Model>
void MarkerFilter<Model>::initialize(const NavState& x0, const Mat15& P0, double t) {
  const std::string who(Model::kName);
  OITRACK_CHECK(x0.finite(), who + ": initial state is not finite.");
  OITRACK_CHECK(x0.q.norm() > 1e-6, who + ": initial attitude quaternion has zero norm.");
  OITRACK_CHECK(std::isfinite(t), who + ": initial time is not finite.");
  OITRACK_CHECK(valid_covariance(P0),
                who + ": initial covariance must be finite, symmetric and positive definite.");
  x_ = x0;
  x_.q.normalize();
  cov() = 0.5 * (P0 + P0.transpose());
  t_ = t;
  // The calibration is a property of the unit: its estimate and variance
  // survive a (re-)initialisation, the correlation with the old pose not.
  cal_.Pxc.setZero();
}

template <class Model>
void MarkerFilter<Model>::propagate(const ImuSample& u, double dt) {
  if (!(dt >= 0.0) || !std::isfinite(dt) || !u.accel.allFinite() || !u.gyro.allFinite()) {
    ++stats_.rejected_propagations;
    return;
  }
  if (dt == 0.0) return;
  NavState x = x_;
#if OITRACK_X86_DISPATCH
  const bool ok = simd::isa() == simd::Isa::Avx2Fma ? propagate_avx2(u, dt, &x)
                                                     : propagate_step<simd::GenericKernels>(u, dt, &x);
#else
  const bool ok = propagate_step<simd::GenericKernels>(u, dt, &x);
#endif
  if (!ok) {
    ++stats_.rejected_propagations;
    return;
  }
  if (aug_) {
    cal_.Pxc = pxc_next_;
    cal_.Pcc.diagonal() += cal_walk_ * dt;
  }
  x_ = x;
  flip();
  t_ += dt;
  ++stats_.propagations;
}

template <class Model>
bool MarkerFilter<Model>::predict_observation(int marker, int camera, Vec2* y, Mat2x15* H) const {
  if (marker < 0 || marker >= rig_.n_markers || camera < 0 || camera >= rig_.n_cameras) return false;
  Vec2 yy;
  Mat23 Hp, Hq;
  if (!marker_rows(x_, x_.q.toRotationMatrix(), marker, camera, &yy, H ? &Hp : nullptr, H ? &Hq : nullptr))
    return false;
  if (y) *y = yy;
  if (H) {
    H->setZero();
    H->template block<2, 3>(0, kP) = Hp;
    H->template block<2, 3>(0, kQ) = Hq;
  }
  return true;
}

template <class Model>
CorrectionResult MarkerFilter<Model>::correct(const MarkerObs* obs, int n) {
  CorrectionResult res;
  if (obs == nullptr || n <= 0) return res;
  if (aug_) return correct_augmented(obs, n);
  Mat15& P = spare();  // the result; committed by flip()
  NavState x_lin = x_, x_new = x_;
  Vec15 b = Vec15::Zero();  // x_lin ⊖ x̂
  double nis = 0.0;
  bool ok = true;
  for (int it = 0;; ++it) {
    CorrectionResult pass;
    ScalarBatch batch(cov());
    double nis_i = 0.0;
    bool ok_i = true;
    const Mat3 R = x_lin.q.toRotationMatrix();
    for (int k = 0; k < n; ++k) {
      const MarkerObs& o = obs[k];
      Vec2 y;
      Mat23 Hp, Hq;
      if (o.marker < 0 || o.marker >= rig_.n_markers || o.camera < 0 || o.camera >= rig_.n_cameras ||
          !o.px.allFinite() || !marker_rows(x_lin, R, o.marker, o.camera, &y, &Hp, &Hq)) {
        ++pass.rejected;
        continue;
      }
      // E = y_m − ŷ(x_i) + H_i b_i  (b_0 = 0 on the first pass: E = y_m − ŷ).
      Vec2 E = o.px - y;
      if (it > 0) E += Hp * b.segment<3>(kP) + Hq * b.segment<3>(kQ);
      ok_i = batch.update(Hp.row(0), Hq.row(0), E[0], r_pixel_, &nis_i) &&
             batch.update(Hp.row(1), Hq.row(1), E[1], r_pixel_, &nis_i);
      ++pass.used;  // on failure it is refused with the rest of the batch in commit()
      if (!ok_i) break;
    }
    const Vec15 ci = batch.correction();
    if (it == 0) {
      batch.finish(&P);
      res = pass;
      nis = nis_i;
    } else if (!ok_i || pass.used != res.used || !ci.allFinite()) {
      break;  // the re-linearisation lost observations or failed: keep the previous iterate
    }
    ok = ok_i;
    if (!ok || res.used == 0) break;
    const Vec15 d = ci - b;
    const NavState x_next = Model::retract(x_lin, d);
    if (!x_next.finite()) break;
    if (it > 0) batch.finish(&P);
    x_new = x_next;
    if (it + 1 >= iter_.max_iterations) break;
    const double scale = it == 0 ? 1.0 : 0.01;  // trigger, then convergence at 1 % of it
    if (!(Model::attitude_angle(d) > scale * iter_.trigger_angle ||
          d.template segment<3>(kP).norm() > scale * iter_.trigger_position))
      break;
    x_lin = x_new;
    b = Model::local(x_lin, x_);
    ++stats_.iterations;
  }
  stats_.rejected_observations += res.rejected;
  return commit(res, ok, x_new, nis, 2 * res.used);
}

template <class Model>
bool MarkerFilter<Model>::predict_observation_aug(int marker, int camera, Vec2* y, Mat2x19* H) const {
  if (!aug_ || marker < 0 || marker >= rig_.n_markers || camera < 0 || camera >= rig_.n_cameras) return false;
  Vec2 yy;
  Mat23 Hp, Hq;
  Mat2xC Hc;
  if (!marker_rows(x_, x_.q.toRotationMatrix(), marker, camera, &yy, &Hp, &Hq, &Hc)) return false;
  if (y) *y = yy;
  if (H) {
    H->setZero();
    H->template block<2, 3>(0, kP) = Hp;
    H->template block<2, 3>(0, kQ) = Hq;
    H->template rightCols<kCalDim>() = Hc;
  }
  return true;
}

template <class Model>
bool MarkerFilter<Model>::marker_rows(const NavState& x, const Mat3& R, int marker, int camera, Vec2* y, Mat23* Hp,
                                      Mat23* Hq, Mat2xC* Hc) const {
  Vec3 Bm = rig_.marker(marker);
  const Extrinsic& ex = rig_.extrinsic(camera);
  Vec3 m = x.p;
  Vec3 mdot = Vec3::Zero();
  Vec3 r = Vec3::Zero();  // R Bm with the offset: the time offset's rows need it again
  if (aug_) {
    Bm += cal_.marker_offset();
    r = R * Bm;
    mdot = x.v + (R * (gyro_ctx_ - x.bw)).cross(r);
    m += r + (t_ins_ - cal_.time_offset()) * mdot;
  } else {
    m += R * Bm;
  }
  if (!project_point(rig_.camera(camera), ex, m, y, Hp)) return false;
  if (Hp) {
    *Hq = *Hp * Model::point_q_jacobian(R, Bm);
    if (Hc) {
      // t_d is seen through the motion only where it is known to be real: a
      // velocity within 3σ of zero (at rest) is the estimate's own noise, and
      // a rotation counts by its mean over the camera period (a vibration the
      // IMU reads may not move the images); an image that moves, by the
      // rest, less than kTdMinShift σ_px over t_d's prior σ tells nothing of
      // t_d (online_calibration.hpp).
      Vec3 real = (R * (gyro_mean_ctx_ - x.bw)).cross(r);
      if (!(x.v.squaredNorm() < 3.0 * cov().template block<3, 3>(kV, kV).trace())) real += x.v;  // 3σ of its rms axis
      if ((*Hp * real).squaredNorm() * td_prior_var_ < kTdMinShift * kTdMinShift * r_pixel_)
        Hc->col(kCalT).setZero();
      else
        Hc->col(kCalT) = -(*Hp * mdot);
      Hc->template rightCols<3>() = *Hp * R;
    }
  }
  return true;
}

template <class Model>
CorrectionResult MarkerFilter<Model>::correct_augmented(const MarkerObs* obs, int n) {
  // The joint [δe, e_c] update, iterated as correct() is (set_iterations):
  // each pass linearises at the last iterate (x_lin, c_lin), with the prior.
  CorrectionResult res;
  NavState x_lin = x_, x_new = x_;
  CalibrationBlock cal = cal_, c_lin = cal_;
  Vec19 b = Vec19::Zero();  // [x_lin ⊖ x̂, c_lin − ĉ]
  double nis = 0.0;
  bool ok = true;
  for (int it = 0;; ++it) {
    CorrectionResult pass;
    AugmentedBatch batch(cal_.joint(cov()));
    const Mat3 R = x_lin.q.toRotationMatrix();
    double nis_i = 0.0;
    bool ok_i = true;
    // The rows at the iterate: its state and its calibration.
    std::swap(cal_, c_lin);
    for (int k = 0; k < n && ok_i; ++k) {
      const MarkerObs& o = obs[k];
      Vec2 y;
      Mat23 Hp, Hq;
      Mat2xC Hc;
      if (o.marker < 0 || o.marker >= rig_.n_markers || o.camera < 0 || o.camera >= rig_.n_cameras ||
          !o.px.allFinite() || !marker_rows(x_lin, R, o.marker, o.camera, &y, &Hp, &Hq, &Hc)) {
        ++pass.rejected;
        continue;
      }
      Mat2x19 H = Mat2x19::Zero();
      H.template middleCols<3>(kP) = Hp;
      H.template middleCols<3>(kQ) = Hq;
      H.template rightCols<kCalDim>() = Hc;
      // E = y_m − ŷ(x_i) + H_i b_i  (b_0 = 0 on the first pass: E = y_m − ŷ).
      ok_i = batch.update(H, o.px - y + H * b, r_pixel_, &nis_i);
      ++pass.used;
    }
    std::swap(cal_, c_lin);
    if (it == 0) {
      res = pass;
      nis = nis_i;
    } else if (!ok_i || pass.used != res.used) {
      break;  // the re-linearisation lost observations or failed: keep the previous iterate
    }
    ok = ok_i;
    if (!ok || res.used == 0) break;
    const Vec19& ci = batch.correction();
    if (!ci.allFinite()) {
      ok = it > 0;
      break;
    }
    const Vec19 d = ci - b;
    const NavState x_next = Model::retract(x_lin, d.template head<kErrDim>());
    CalibrationBlock c_next = cal_;
    Mat15 P_next;
    c_next.split(batch.covariance(), &P_next);
    c_next.c = c_lin.c + d.template tail<kCalDim>();
    if (!x_next.finite() || !c_next.finite()) {
      ok = it > 0;
      break;
    }
    x_new = x_next;
    cal = c_next;
    spare() = P_next;
    if (it + 1 >= iter_.max_iterations) break;
    const double scale = it == 0 ? 1.0 : 0.01;  // trigger, then convergence at 1 % of it
    if (!(Model::attitude_angle(d.template head<kErrDim>()) > scale * iter_.trigger_angle ||
          d.template segment<3>(kP).norm() > scale * iter_.trigger_position))
      break;
    x_lin = x_new;
    c_lin.c = cal.c;
    b.template head<kErrDim>() = Model::local(x_lin, x_);
    b.template tail<kCalDim>() = c_lin.c - cal_.c;
    ++stats_.iterations;
  }
  stats_.rejected_observations += res.rejected;
  res = commit(res, ok, x_new, nis, 2 * res.used);
  if (res.applied) cal_ = cal;
  return res;
}

template <class Model>
CorrectionResult MarkerFilter<Model>::commit(CorrectionResult res, bool ok, const NavState& x_new, double nis,
                                             int dof) {
  if (ok && res.used == 0) return res;
  if (!ok || !x_new.finite() || !plausible_covariance(spare())) {
    ++stats_.rejected_updates;
    stats_.rejected_observations += res.used;
    res.rejected += res.used;
    res.used = 0;
    return res;
  }
  x_ = x_new;
  flip();
  res.applied = true;
  res.nis = nis;
  res.dof = dof;
  ++stats_.corrections;
  return res;
}

}  // namespace kalman
}  // namespace oitrack
