// Online calibration by state augmentation (filter/online_calibration.hpp):
// the time-offset column and the augmented correction of the RIEKF (the
// augmented Jacobians against finite differences and the cross-covariance
// propagation, for every estimator, are in test_estimator_conformance.cpp),
// the augmentation's exact identity with the plain filter where it is off, and
// the tracker on imperfect sensor units from the simulator: CAMERA stamps
// 8 ms after the exposure, and an IMU 17 mm from where the rig file says.
// Each scenario test prints its figures (the README quotes them).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include "fixtures.hpp"
#include "tracker_runs.hpp"
#include "oitrack/filter/online_calibration.hpp"
#include "oitrack/filter/riekf.hpp"
#include "oitrack/filter/tracker.hpp"
#include "oitrack/io/wire_decoder.hpp"
#include "oitrack/sim/scenario.hpp"

namespace test_online_calibration {  // one namespace per test file: the files also build as one unity translation unit

namespace {

using namespace oitrack;
using namespace oitrack::fixtures;

// ---------------------------------------------------------------------------
// The estimator.
// ---------------------------------------------------------------------------

TEST(OnlineCalibration, TimeOffsetColumnIsMinusTheImageVelocity) {
  // H_td = −J R_c ṁ: a marker moving at ṁ shows, t_d later, ṁ t_d further on.
  Riekf f(verging_rig(), filter_config());
  OnlineCalibrationOptions o;
  o.imu_position = false;
  ASSERT_TRUE(f.enable_calibration(o));
  const NavState x = moving_state();
  f.initialize(x, Mat15::Identity() * 1e-4, 0.0);
  f.set_exposure(0.0, x.bw, x.bw);  // ω_m − ω̂_b = 0: no rotation
  Vec2 y0;
  Mat2x19 H;
  ASSERT_TRUE(f.predict_observation_aug(0, 0, &y0, &H));
  // The same marker, the state moved on by dt with constant v and no rotation.
  Riekf g(verging_rig(), filter_config());
  NavState x2 = x;
  const double dt = 1e-5;
  x2.p += x.v * dt;
  g.initialize(x2, Mat15::Identity() * 1e-4, 0.0);
  Vec2 y1;
  ASSERT_TRUE(g.predict_observation(0, 0, &y1, nullptr));
  EXPECT_LT((H.col(kErrDim + kCalT) + (y1 - y0) / dt).norm(), 1e-3 * (y1 - y0).norm() / dt);
}

TEST(OnlineCalibration, AtRestAGyroReadingWhoseMeanIsNilTellsNothing) {
  // At rest, a gyro reading whose mean over the camera period is nil (a
  // vibration the images need not show) leaves H_td = 0; the same reading as
  // its own mean (a real turn) gives it.
  Riekf f(verging_rig(), filter_config());
  OnlineCalibrationOptions o;
  o.imu_position = false;
  ASSERT_TRUE(f.enable_calibration(o));
  NavState x = moving_state();
  x.v.setZero();
  f.initialize(x, Mat15::Identity() * 1e-4, 0.0);
  const Vec3 w = x.bw + Vec3(3.0, -2.0, 2.5);
  Vec2 y;
  Mat2x19 H;
  f.set_exposure(0.0, w, x.bw);
  ASSERT_TRUE(f.predict_observation_aug(0, 0, &y, &H));
  EXPECT_EQ(H.col(kErrDim + kCalT).norm(), 0.0);
  f.set_exposure(0.0, w, w);
  ASSERT_TRUE(f.predict_observation_aug(0, 0, &y, &H));
  EXPECT_GT(H.col(kErrDim + kCalT).norm(), 100.0);  // px/s (213)
}

TEST(OnlineCalibration, AFarPriorIsCorrectedFullyWhenIterated) {
  // A coasted prior 8 cm off in depth with a wide P (as after a long
  // occlusion): one step linearised there leaves a share of the error (the
  // projection's Jacobian at the wrong depth); the iterated augmented
  // correction lands on the markers. Small corrections take one pass and
  // are bit-identical to the plain update.
  const Rig rig = verging_rig();
  NavState truth = moving_state();
  truth.v.setZero();  // no motion: t_d's rows stay out of it
  const std::vector<MarkerObs> obs = exact_observations(rig, truth);
  ASSERT_EQ(obs.size(), 6u);
  NavState x0 = truth;
  x0.p += Vec3(0.01, -0.01, 0.08);
  Mat15 P0 = Mat15::Identity() * 1e-4;
  P0.block<3, 3>(kP, kP) = Mat3::Identity() * (0.04 * 0.04);
  P0.block<3, 3>(kV, kV) = Mat3::Identity() * (0.05 * 0.05);
  Riekf plain(rig, filter_config()), iter(rig, filter_config());
  for (Riekf* f : {&plain, &iter}) {
    ASSERT_TRUE(f->enable_calibration(both_on()));
    f->initialize(x0, P0, 0.0);
    f->set_exposure(0.0, x0.bw, x0.bw);
  }
  iter.set_iterated(true);
  ASSERT_TRUE(plain.correct(obs.data(), 6).applied);
  ASSERT_TRUE(iter.correct(obs.data(), 6).applied);
  // The markers' frame (p + R b̂: the marker offset shares a single frame's
  // shift with p) and the fit of the blobs.
  auto origin_err = [&](const Riekf& f) {
    return (f.state().p + f.state().q * f.calibration()->marker_offset() - truth.p).norm();
  };
  auto fit = [&](const Riekf& f) {
    double chi2 = 0.0;
    for (const MarkerObs& o : obs) {
      Vec2 y = Vec2::Zero();
      Mat2x19 H;
      if (f.predict_observation_aug(o.marker, o.camera, &y, &H)) chi2 += (o.px - y).squaredNorm();
    }
    return chi2;
  };
  const double ep = origin_err(plain), ei = origin_err(iter);
  std::printf("[far prior, 80 mm in depth] one step leaves %.2f mm (fit %.3g px2), iterated %.3f mm (fit %.3g px2; %llu iterations)\n",
              ep * 1e3, fit(plain), ei * 1e3, fit(iter), static_cast<unsigned long long>(iter.stats().iterations));
  EXPECT_GT(ep, 0.005);
  EXPECT_LT(ei, 0.1 * ep);
  EXPECT_GT(iter.stats().iterations, 0u);
  // Small: one pass, the same numbers.
  Riekf a(rig, filter_config()), b(rig, filter_config());
  for (Riekf* f : {&a, &b}) {
    ASSERT_TRUE(f->enable_calibration(both_on()));
    f->initialize(truth, Mat15::Identity() * 1e-6, 0.0);
    f->set_exposure(0.0, truth.bw, truth.bw);
  }
  b.set_iterated(true);
  MarkerObs o[1] = {{obs[0].marker, obs[0].camera, obs[0].px + Vec2(0.5, -0.5)}};
  a.correct(o, 1);
  b.correct(o, 1);
  EXPECT_TRUE(a.covariance() == b.covariance());
  EXPECT_TRUE(a.state().p == b.state().p);
  EXPECT_TRUE(a.calibration()->c == b.calibration()->c);
}

TEST(OnlineCalibration, SwitchedOffStatesNeverMove) {
  Riekf f(verging_rig(), filter_config());
  OnlineCalibrationOptions o;  // time offset only
  ASSERT_TRUE(f.enable_calibration(o));
  f.initialize(moving_state(), Mat15::Identity() * 1e-4, 0.0);
  f.set_exposure(0.0, Vec3(0.5, 0.1, -0.2), Vec3(0.5, 0.1, -0.2));
  std::vector<MarkerObs> obs;
  for (int m = 0; m < 3; ++m)
    for (int c = 0; c < 2; ++c) {
      Vec2 y;
      ASSERT_TRUE(f.predict_observation(m, c, &y, nullptr));
      obs.push_back(MarkerObs{m, c, y + Vec2(1.5, -0.7)});
    }
  const CorrectionResult r = f.correct(obs.data(), static_cast<int>(obs.size()));
  ASSERT_TRUE(r.applied);
  const CalibrationBlock& cb = *f.calibration();
  EXPECT_NE(cb.c[kCalT], 0.0);
  EXPECT_TRUE(cb.marker_offset().isZero(0.0));
  EXPECT_TRUE((cb.Pcc.bottomRightCorner<3, 3>().isZero(0.0)));
  EXPECT_LT(cb.Pcc(kCalT, kCalT), o.sigma_time_offset * o.sigma_time_offset);
}

TEST(OnlineCalibration, AugmentedCorrectionEqualsTheDenseBatchUpdate) {
  // The sequential rows of AugmentedBatch are the batch K = P Hᵀ S⁻¹ on the
  // joint covariance.
  Riekf f(verging_rig(), filter_config());
  ASSERT_TRUE(f.enable_calibration(both_on()));
  std::mt19937_64 g(5);
  Mat15 P0 = Mat15::Identity() * 1e-4;
  P0.block<3, 3>(kP, kP) *= 4.0;
  f.initialize(moving_state(), P0, 0.0);
  f.set_exposure(0.0, Vec3(0.3, -0.4, 0.2), Vec3(0.3, -0.4, 0.2));
  // Some correlation between pose and calibration first (a propagation).
  ImuSample u;
  u.gyro = Vec3(0.3, -0.4, 0.2);
  u.accel = Vec3(0.5, -9.7, 0.4);
  for (int k = 0; k < 10; ++k) f.propagate(u, 0.004);
  const Mat19 Pj = f.calibration()->joint(f.covariance());
  std::vector<MarkerObs> obs;
  Eigen::Matrix<double, 12, kAugDim> H;
  Eigen::Matrix<double, 12, 1> E;
  std::normal_distribution<double> n(0.0, 1.0);
  int row = 0;
  for (int m = 0; m < 3; ++m)
    for (int c = 0; c < 2; ++c) {
      Vec2 y;
      Mat2x19 Hm;
      ASSERT_TRUE(f.predict_observation_aug(m, c, &y, &Hm));
      const Vec2 z = y + fixtures::draws<2>(n, g);
      obs.push_back(MarkerObs{m, c, z});
      H.middleRows<2>(row) = Hm;
      E.segment<2>(row) = z - y;
      row += 2;
    }
  const double r = filter_config().pixel_noise * filter_config().pixel_noise;
  const Eigen::Matrix<double, 12, 12> S = H * Pj * H.transpose() + r * Eigen::Matrix<double, 12, 12>::Identity();
  const Eigen::Matrix<double, kAugDim, 12> K = Pj * H.transpose() * S.inverse();
  const Vec19 c_ref = K * E;
  const Mat19 P_ref = Pj - K * H * Pj;
  const VecC cal_before = f.calibration()->c;
  const CorrectionResult res = f.correct(obs.data(), static_cast<int>(obs.size()));
  ASSERT_TRUE(res.applied);
  EXPECT_NEAR(res.nis, E.dot(S.ldlt().solve(E)), 1e-9 * res.nis);
  EXPECT_LT((f.calibration()->c - cal_before - c_ref.tail<kCalDim>()).norm(), 1e-9 * (1.0 + c_ref.norm()));
  const Mat19 P_after = f.calibration()->joint(f.covariance());
  EXPECT_LT((P_after - P_ref).cwiseAbs().maxCoeff(), 1e-9 * Pj.cwiseAbs().maxCoeff());
}

// ---------------------------------------------------------------------------
// The tracker on imperfect sensor units.
// ---------------------------------------------------------------------------

struct Figures {
  double rmse = 0.0;     // m, position
  double lag = 0.0;      // s, least-squares lag of the estimate behind the truth
  double ok_share = 0.0;
  double worst_ok = 0.0; // m
};

Figures figures(const TrackRun& r, const sim::ScenarioOutput& sc, double t_from) {
  Figures f;
  double s = 0.0, ev = 0.0, vv = 0.0;
  int n = 0, ok = 0;
  for (std::size_t k = 0; k < r.est.size(); ++k) {
    if (r.est[k].t - sc.t_start < t_from || r.idx[k] >= sc.t.size()) continue;
    const Vec3 e = r.est[k].p - sc.p[r.idx[k]];
    s += e.squaredNorm();
    // p̂(t) ≈ p(t − lag) = p(t) − lag·v: lag = −Σ e·v / Σ |v|².
    ev += e.dot(sc.v[r.idx[k]]);
    vv += sc.v[r.idx[k]].squaredNorm();
    ++n;
    if (r.est[k].status == PoseStatus::Ok) {
      ++ok;
      f.worst_ok = std::max(f.worst_ok, e.norm());
    }
  }
  f.rmse = n ? std::sqrt(s / n) : std::nan("");
  f.lag = vv > 0.0 ? -ev / vv : std::nan("");
  f.ok_share = n ? static_cast<double>(ok) / n : 0.0;
  return f;
}

TEST(OnlineCalibration, EightMillisecondStampOffsetOnTheRail) {
  sim::ScenarioConfig c = rail(20.0, 3);
  c.camera_stamp_offset = 0.008;
  const sim::ScenarioOutput sc = sim::run_scenario(c);
  TrackerOptions off;
  off.calib_time_offset = false;
  const TrackRun base = run(sc, off);
  const TrackRun on = run(sc, TrackerOptions{});
  ASSERT_FALSE(on.est.empty());
  // t̂_d after 10 s of rail motion.
  double td10 = std::nan(""), sd10 = std::nan("");
  for (std::size_t k = 0; k < on.est.size(); ++k)
    if (on.est[k].t - sc.t_start >= 10.0) {
      td10 = on.est[k].calib[kCalT];
      sd10 = on.est[k].calib_sigma[kCalT];
      break;
    }
  const Figures fb = figures(base, sc, 10.0), fo = figures(on, sc, 10.0);
  std::printf("8 ms stamp offset, rail: t_d after 10 s %.3f ms (σ %.3f ms), final %.3f ms; after 10 s RMSE %.3f mm, "
              "lag %.3f ms (without the calibration: %.3f mm, lag %.3f ms); OK %.1f %%, worst OK %.2f mm\n",
              1e3 * td10, 1e3 * sd10, 1e3 * on.stats.calib[kCalT], 1e3 * fo.rmse, 1e3 * fo.lag, 1e3 * fb.rmse,
              1e3 * fb.lag, 100.0 * fo.ok_share, 1e3 * fo.worst_ok);
  EXPECT_NEAR(td10, 0.008, 0.0005);
  EXPECT_LT(fo.rmse, 0.001);
  EXPECT_LT(std::abs(fo.lag), 0.001);
  EXPECT_GT(fb.lag, 0.004);  // the offset is real: without the calibration the pose lags
  EXPECT_GE(fo.ok_share, 0.95);
  EXPECT_LT(fo.worst_ok, 0.005);
}

TEST(OnlineCalibration, NoStampOffsetKeepsTheIdealRail) {
  // On by default: where there is nothing to calibrate it stays at zero and
  // costs no accuracy.
  const sim::ScenarioOutput sc = sim::run_scenario(rail(20.0, 3));
  TrackerOptions off;
  off.calib_time_offset = false;
  const Figures fb = figures(run(sc, off), sc, 5.0);
  const TrackRun on = run(sc, TrackerOptions{});
  const Figures fo = figures(on, sc, 5.0);
  std::printf("ideal rail: RMSE %.3f mm with the time-offset calibration (t_d %.3f ± %.3f ms), %.3f mm without\n",
              1e3 * fo.rmse, 1e3 * on.stats.calib[kCalT], 1e3 * on.stats.calib_sigma[kCalT], 1e3 * fb.rmse);
  EXPECT_LT(fo.rmse, 0.0009);
  EXPECT_LT(fo.rmse, 1.1 * fb.rmse);
  EXPECT_LT(std::abs(on.stats.calib[kCalT]), 3.0 * on.stats.calib_sigma[kCalT] + 1e-4);
}

class ImuOffset : public ::testing::TestWithParam<std::uint64_t> {};

TEST_P(ImuOffset, SeventeenMillimetresFromWhereTheRigSays) {
  sim::ScenarioConfig c;
  c.kind = sim::ScenarioKind::Handheld;
  c.duration = 40.0;
  c.seed = GetParam();
  const Vec3 off(0.010, -0.012, 0.007);  // 17.1 mm
  c.rig_marker_offset = off;
  const sim::ScenarioOutput sc = sim::run_scenario(c);
  TrackerOptions plain;
  plain.calib_imu_position = false;
  TrackerOptions lever;  // the default: the IMU position estimated; its pose compared with the IMU's truth
  lever.pose_in_marker_frame = false;
  const TrackRun base = run(sc, plain);
  const TrackRun on = run(sc, lever);
  ASSERT_FALSE(on.est.empty());
  // 20 s of motion: the hand-held scenario rests for 1 s and fades in over 1 s.
  const double t20 = c.handheld.rest_start + c.handheld.ramp + 20.0;
  Vec3 b20 = Vec3::Constant(std::nan(""));
  for (const Estimate& e : on.est)
    if (e.t - sc.t_start >= t20) {
      b20 = e.calib.segment<3>(kCalB);
      break;
    }
  const Figures fb = figures(base, sc, t20), fo = figures(on, sc, t20);
  const Vec3 b = on.stats.calib.segment<3>(kCalB);
  std::printf("IMU 17.1 mm off, hand-held (seed %d): marker offset error after 20 s of motion %.2f mm, final %.2f mm "
              "(σ %.2f mm); RMSE from then on %.2f mm (without the calibration %.2f mm); OK %.1f %%, worst OK %.2f mm\n",
              static_cast<int>(c.seed), 1e3 * (b20 + off).norm(), 1e3 * (b + off).norm(),
              1e3 * on.stats.calib_sigma.tail<3>().maxCoeff(), 1e3 * fo.rmse, 1e3 * fb.rmse, 100.0 * fo.ok_share,
              1e3 * fo.worst_ok);
  EXPECT_LT((b20 + off).norm(), 0.002);
  EXPECT_LT(fo.rmse, 0.003);
  EXPECT_GT(fb.rmse, 0.010);  // the offset is real: without the calibration ~17 mm
}

INSTANTIATE_TEST_SUITE_P(OnlineCalibration, ImuOffset, ::testing::Values(4u, 7u, 11u));

}  // namespace
}  // namespace test_online_calibration
