// The RIEKF core (filter/riekf.hpp) and the shared Kalman pieces
// (filter/marker_filter.hpp and the headers it names): the paper's formulas
// (Q, C_i), update algebra and input checks, the iterated update, invariance
// and convergence against the MEKF. What every estimator must satisfy
// (Jacobians against finite differences, exact discretisation, group actions,
// covariance health, scenario convergence, NEES) is in
// test_estimator_conformance.cpp.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <random>
#include <vector>

#include <unsupported/Eigen/MatrixFunctions>

#include "fixtures.hpp"
#include "oitrack/filter/marker_filter.hpp"
#include "oitrack/filter/nominal_propagation.hpp"
#include "oitrack/filter/mekf.hpp"
#include "oitrack/filter/riekf.hpp"

namespace oitrack {
namespace test_riekf {  // one namespace per test file: the files also build as one unity translation unit
namespace {

using namespace fixtures;

// ---------------------------------------------------------------------------
// Kalman*: shared pieces.
// ---------------------------------------------------------------------------

TEST(KalmanSkewExp, GammaMatchesMatrixExponential) {
  // exp of the block matrix [[W, I, 0, 0, 0], [0, 0, I, 0, 0], …] · t has
  // Γ_0 … Γ_4 in its first block row.
  std::mt19937_64 g(1);
  for (double scale : {0.0, 1e-9, 1e-3, 0.3, 0.99, 1.01, 3.0, 10.0}) {
    for (double t : {0.004, -0.01, 0.7}) {
      const Vec3 w = (scale / std::abs(t)) * randn3(g).normalized();
      Eigen::Matrix<double, 15, 15> M = Eigen::Matrix<double, 15, 15>::Zero();
      M.block<3, 3>(0, 0) = skew(w);
      for (int b = 0; b < 4; ++b) M.block<3, 3>(3 * b, 3 * b + 3).setIdentity();
      const Eigen::Matrix<double, 15, 15> X = (M * t).exp();
      const kalman::SkewExp E(w, t);
      for (int n = 0; n <= 4; ++n) {
        const Mat3 ref = X.block<3, 3>(0, 3 * n);
        EXPECT_LT((E.gamma(n) - ref).cwiseAbs().maxCoeff(), 1e-13 * (1.0 + ref.cwiseAbs().maxCoeff()))
            << "n = " << n << ", θ = " << scale << ", t = " << t;
        const Vec3 x = randn3(g);
        EXPECT_LT((E.gamma_apply(n, x) - ref * x).norm(), 1e-13 * (1.0 + (ref * x).norm()));
      }
    }
  }
}

TEST(KalmanSkewExp, GramMatchesQuadrature) {
  std::mt19937_64 g(2);
  for (double theta : {0.0, 1e-4, 0.05, 0.2, 0.6, 1.0}) {
    const double t = 0.01;
    const Vec3 w = (theta / t) * randn3(g).normalized();
    const kalman::SkewExp E(w, t);
    const int n = 2000;  // Simpson
    for (int i = 0; i <= 3; ++i)
      for (int j = 0; j <= 3; ++j) {
        Mat3 ref = Mat3::Zero();
        for (int k = 0; k <= n; ++k) {
          const double s = t * k / n;
          const kalman::SkewExp Es(w, s);
          const double c = (k == 0 || k == n) ? 1.0 : (k % 2 ? 4.0 : 2.0);
          ref += c * Es.gamma(i) * Es.gamma(j).transpose();
        }
        ref *= t / n / 3.0;
        const Mat3 G = E.gram(i, j);
        EXPECT_LT((G - ref).cwiseAbs().maxCoeff(), 1e-11 * ref.cwiseAbs().maxCoeff())
            << "i = " << i << ", j = " << j << ", θ = " << theta;
      }
  }
}

TEST(KalmanPropagateNominal, MatchesRungeKuttaOfTheModel) {
  // ṗ = v, v̇ = G + R(q)(a_m − a_b), q̇ = ½ q ∗ (ω_m − ω_b) with RK4 on the
  // quaternion (renormalised), 20000 steps.
  std::mt19937_64 g(3);
  const Vec3 G(0.0, 9.81, 0.0);
  for (int trial = 0; trial < 5; ++trial) {
    const NavState x0 = random_state(g);
    const ImuSample u = random_input(g);
    const double dt = trial == 4 ? 0.5 : 0.01;
    NavState x = x0;
    kalman::propagate_nominal(x, u, dt, G);
    using V10 = Eigen::Matrix<double, 10, 1>;
    auto f = [&](const V10& s) {
      V10 d;
      const Quat q(s[6], s[7], s[8], s[9]);
      d.segment<3>(0) = s.segment<3>(3);
      d.segment<3>(3) = G + q.normalized() * (u.accel - x0.ba);
      const Vec3 w = u.gyro - x0.bw;
      const Quat qd = q * Quat(0.0, w.x(), w.y(), w.z());
      d[6] = 0.5 * qd.w();
      d.segment<3>(7) = 0.5 * qd.vec();
      return d;
    };
    V10 s;
    s << x0.p, x0.v, x0.q.w(), x0.q.vec();
    const int n = 20000;
    const double h = dt / n;
    for (int k = 0; k < n; ++k) {
      const V10 k1 = f(s), k2 = f(s + 0.5 * h * k1), k3 = f(s + 0.5 * h * k2), k4 = f(s + h * k3);
      s += h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4);
    }
    const Quat qr = Quat(s[6], s[7], s[8], s[9]).normalized();
    EXPECT_LT((x.p - s.segment<3>(0)).norm(), 1e-11);
    EXPECT_LT((x.v - s.segment<3>(3)).norm(), 1e-10);
    EXPECT_LT(quat_distance(x.q, qr), 1e-11);
  }
}

TEST(KalmanCovariance, StructuredPropagationMatchesDense) {
  std::mt19937_64 g(4);
  for (int trial = 0; trial < 20; ++trial) {
    kalman::StructuredPhi F;
    F.t = 0.004 * (1 + trial);
    for (Mat3* m : {&F.pq, &F.pa, &F.pw, &F.vq, &F.va, &F.vw, &F.qq, &F.qw, &F.aa, &F.ww}) *m = Mat3::Random();
    Mat15 L = Mat15::Random();
    Mat15 P = L * L.transpose() + Mat15::Identity();
    const Mat15 ref = F.dense() * P * F.dense().transpose();
    kalman::propagate_covariance(P, F);
    EXPECT_LT((P - ref).cwiseAbs().maxCoeff(), 1e-12 * ref.cwiseAbs().maxCoeff());
    EXPECT_TRUE(P == P.transpose());
    EXPECT_TRUE(kalman::StructuredPhi::from_dense(F.dense(), F.t).dense() == F.dense());
  }
}

TEST(KalmanUpdate, SequentialScalarRowsEqualBatchJosephUpdate) {
  std::mt19937_64 g(5);
  constexpr int kRows = 12;
  for (int trial = 0; trial < 50; ++trial) {
    Mat15 L = Mat15::Random();
    Mat15 P0 = L * L.transpose() + 0.1 * Mat15::Identity();
    P0 = (0.5 * (P0 + P0.transpose())).eval();  // exactly symmetric
    Eigen::Matrix<double, kRows, 15> H = Eigen::Matrix<double, kRows, 15>::Zero();
    H.leftCols<3>() = Eigen::Matrix<double, kRows, 3>::Random() * 1000.0;
    H.middleCols<3>(kQ) = Eigen::Matrix<double, kRows, 3>::Random() * 100.0;
    const Eigen::Matrix<double, kRows, 1> E = Eigen::Matrix<double, kRows, 1>::Random() * 10.0;
    const double r = 0.25;
    Mat15 Pb = P0;
    Vec15 cb;
    double nisb = 0.0;
    ASSERT_TRUE(kalman::joseph_update<kRows>(Pb, H, E, r * Eigen::Matrix<double, kRows, kRows>::Identity(), &cb, &nisb));
    kalman::ScalarBatch seq(P0);
    double niss = 0.0;
    for (int i = 0; i < kRows; ++i) ASSERT_TRUE(seq.update(H.block<1, 3>(i, 0), H.block<1, 3>(i, kQ), E[i], r, &niss));
    Mat15 Ps;
    ASSERT_TRUE(seq.finish(&Ps));
    const Vec15 cs = seq.correction();
    EXPECT_LT((Ps - Pb).cwiseAbs().maxCoeff(), 1e-9 * P0.cwiseAbs().maxCoeff());
    EXPECT_LT((cs - cb).norm(), 1e-8 * (1.0 + cb.norm()));
    EXPECT_NEAR(niss, nisb, 1e-8 * (1.0 + nisb));
    EXPECT_TRUE(Ps == Ps.transpose());
  }
}

TEST(KalmanUpdate, RefusesNonPositiveInnovationVariance) {
  Mat15 P = Mat15::Identity();
  Eigen::Matrix<double, 1, 3> hp(1, 0, 0), hq(0, 0, 0);
  EXPECT_FALSE(kalman::ScalarBatch(P).update(hp, hq, 1.0, -2.0, nullptr));
  P(0, 0) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(kalman::ScalarBatch(P).update(hp, hq, 1.0, 1.0, nullptr));
}

// ---------------------------------------------------------------------------
// Riekf*: the paper's Jacobians.
// ---------------------------------------------------------------------------

TEST(RiekfJacobian, NoiseInputAndQMatchModel) {
  // M (39) and Q = M Q̃ Mᵀ (26): diag(0, ξa², ¼ξω², ξab², ξωb²).
  const FilterConfig cfg = filter_config();
  const Mat15 Q = riekf::Model::process_noise(cfg);
  Vec15 d;
  d << Vec3::Zero(), Vec3::Constant(cfg.accel_noise * cfg.accel_noise),
      Vec3::Constant(0.25 * cfg.gyro_noise * cfg.gyro_noise), Vec3::Constant(cfg.accel_bias_walk * cfg.accel_bias_walk),
      Vec3::Constant(cfg.gyro_bias_walk * cfg.gyro_bias_walk);
  EXPECT_LT((Q - Mat15(d.asDiagonal())).cwiseAbs().maxCoeff(), 1e-20);
}

TEST(RiekfJacobian, ObservationIsMinusPaperC) {
  // Without distortion, camera 0: H = −C_i of (36) in OpenCV axes,
  // C_i = (1/γ²)·diag(fx, fy)·[−γ 0 α; 0 −γ β]·D_i.
  const Rig rig = verging_rig(false);
  Riekf f(rig, filter_config());
  std::mt19937_64 g(14);
  NavState x = random_state(g);
  f.initialize(x, Mat15::Identity(), 0.0);
  for (int i = 0; i < rig.n_markers(); ++i) {
    Vec2 y;
    Mat2x15 H;
    ASSERT_TRUE(f.predict_observation(i, 0, &y, &H));
    const Vec3 mr = x.q * rig.markers[static_cast<std::size_t>(i)];
    const Vec3 m = x.p + mr;
    Mat3x15 D = Mat3x15::Zero();
    D.block<3, 3>(0, kP).setIdentity();
    D.block<3, 3>(0, kQ) = -2.0 * skew(mr);
    Mat23 B;
    B << -m.z(), 0.0, m.x(), 0.0, -m.z(), m.y();
    const Mat2x15 C = (1.0 / (m.z() * m.z())) * Eigen::DiagonalMatrix<double, 2>(rig.cameras[0].fx, rig.cameras[0].fy) * B * D;
    EXPECT_LT((H + C).cwiseAbs().maxCoeff(), 1e-9 * H.cwiseAbs().maxCoeff());
  }
}

// ---------------------------------------------------------------------------
// Riekf*: updates and covariance.
// ---------------------------------------------------------------------------

TEST(RiekfUpdate, RejectsObservationsBehindCameraAndBadInput) {
  const Rig rig = verging_rig();
  Riekf f(rig, filter_config());
  NavState x;
  x.p = Vec3(0.0, 0.0, 1.0);
  const Mat15 P0 = diag_cov(0.01, 0.05, 0.05, 0.1, 0.01, true);
  f.initialize(x, P0, 0.0);
  Vec2 y;
  ASSERT_TRUE(f.predict_observation(0, 0, &y, nullptr));
  MarkerObs obs[5] = {{0, 0, y + Vec2(1.0, 0.0)},
                      {7, 0, y},
                      {0, 5, y},
                      {1, 0, Vec2(std::numeric_limits<double>::quiet_NaN(), 3.0)},
                      {1, -1, y}};
  const CorrectionResult r = f.correct(obs, 5);
  EXPECT_TRUE(r.applied);
  EXPECT_EQ(r.used, 1);
  EXPECT_EQ(r.rejected, 4);
  EXPECT_EQ(r.dof, 2);
  EXPECT_TRUE(f.state().finite());
  // Behind the camera: the state is moved behind camera 0.
  x.p = Vec3(0.0, 0.0, -1.0);
  f.initialize(x, P0, 0.0);
  MarkerObs behind[1] = {{0, 0, Vec2(500.0, 400.0)}};
  const CorrectionResult rb = f.correct(behind, 1);
  EXPECT_FALSE(rb.applied);
  EXPECT_EQ(rb.rejected, 1);
  EXPECT_EQ(f.state().p, x.p);
  EXPECT_GE(f.stats().rejected_observations, 5);
  EXPECT_FALSE(f.predict_observation(0, 0, &y, nullptr));
}

TEST(RiekfUpdate, NeverLeavesANonFiniteState) {
  const Rig rig = verging_rig();
  Riekf f(rig, filter_config());
  NavState x;
  x.p = Vec3(0.0, 0.0, 1.0);
  const Mat15 P0 = diag_cov(0.01, 0.05, 0.05, 0.1, 0.01, true);
  f.initialize(x, P0, 0.0);
  // A covariance that overflows the update: refused as a whole.
  Mat15 Pbad = P0;
  Pbad(0, 0) = std::numeric_limits<double>::infinity();
  f.restore(x, Pbad, 0.0);
  Vec2 y;
  ASSERT_TRUE(f.predict_observation(0, 0, &y, nullptr));
  MarkerObs obs[1] = {{0, 0, y + Vec2(1.0, 1.0)}};
  const CorrectionResult r = f.correct(obs, 1);
  EXPECT_FALSE(r.applied);
  EXPECT_TRUE(f.state().finite());
  EXPECT_EQ(f.stats().rejected_updates, 1);
  // Non-finite / negative propagation input: refused, state kept.
  f.initialize(x, P0, 0.0);
  ImuSample u;
  u.accel = Vec3(std::numeric_limits<double>::quiet_NaN(), 0.0, 0.0);
  f.propagate(u, 0.004);
  ImuSample u2;
  f.propagate(u2, -0.004);
  f.propagate(u2, std::numeric_limits<double>::infinity());
  EXPECT_TRUE(f.state().finite());
  EXPECT_EQ(f.time(), 0.0);
  EXPECT_EQ(f.stats().rejected_propagations, 3);
  // Bad initial covariance is an Error (not the hot path).
  EXPECT_THROW(f.initialize(x, -P0, 0.0), Error);
}

TEST(RiekfUpdate, IteratedCorrectionReachesTheReprojectionMinimum) {
  // From a 20° / 2 cm error with exact pixels, the plain update leaves a
  // visible residual; the opt-in iterated update (Gauss–Newton on the
  // manifold) fits the image to noise level in one frame. For corrections
  // below the trigger it is exactly the plain update.
  const Rig rig = verging_rig(true);
  FilterConfig cfg = filter_config();
  std::mt19937_64 g(23);
  int better = 0;
  for (int trial = 0; trial < 20; ++trial) {
    NavState truth = random_state(g);
    truth.p = Vec3(0.0, 0.0, 1.0) + 0.05 * randn3(g);
    NavState x0 = truth;
    x0.q = (truth.q * Quat(Eigen::AngleAxisd(20.0 * M_PI / 180.0, randn3(g).normalized()))).normalized();
    x0.p += 0.02 * randn3(g).normalized();
    const Mat15 P0 = diag_cov(0.03, 0.1, 0.4, 0.1, 0.01, true);
    const std::vector<MarkerObs> obs = exact_observations(rig, truth);
    Riekf plain(rig, cfg), iter(rig, cfg);
    Riekf::Iterations it;
    it.max_iterations = 10;
    iter.set_iterations(it);
    plain.initialize(x0, P0, 0.0);
    iter.initialize(x0, P0, 0.0);
    const CorrectionResult rp = plain.correct(obs.data(), static_cast<int>(obs.size()));
    const CorrectionResult ri = iter.correct(obs.data(), static_cast<int>(obs.size()));
    ASSERT_TRUE(rp.applied && ri.applied);
    EXPECT_NEAR(rp.nis, ri.nis, 1e-9 * rp.nis);  // NIS of the prior in both
    auto fit = [&](const Riekf& f) {
      double chi2 = 0.0;
      for (const MarkerObs& o : obs) {
        Vec2 y = Vec2::Zero();
        if (f.predict_observation(o.marker, o.camera, &y, nullptr)) chi2 += (o.px - y).squaredNorm();
      }
      return chi2 / (cfg.pixel_noise * cfg.pixel_noise);
    };
    const double ep = quat_distance(plain.state().q, truth.q), ei = quat_distance(iter.state().q, truth.q);
    EXPECT_LT(fit(iter), 1.0);
    EXPECT_LT(ei, 0.2 * M_PI / 180.0);
    better += (ei < ep && fit(iter) < fit(plain));
    EXPECT_GT(iter.stats().iterations, 0);
  }
  EXPECT_EQ(better, 20);
  // Small corrections: one pass, bit-identical to the plain update.
  NavState x;
  x.p = Vec3(0.0, 0.0, 1.0);
  Riekf plain(rig, cfg), iter(rig, cfg);
  Riekf::Iterations it;
  it.max_iterations = 10;
  iter.set_iterations(it);
  const Mat15 P0 = diag_cov(0.001, 0.01, 0.01, 0.1, 0.01, true);
  plain.initialize(x, P0, 0.0);
  iter.initialize(x, P0, 0.0);
  Vec2 y = Vec2::Zero();
  ASSERT_TRUE(plain.predict_observation(1, 1, &y, nullptr));
  MarkerObs o[1] = {{1, 1, y + Vec2(0.5, -0.5)}};
  plain.correct(o, 1);
  iter.correct(o, 1);
  EXPECT_TRUE(plain.covariance() == iter.covariance());
  EXPECT_EQ(plain.state().p, iter.state().p);
  EXPECT_EQ(iter.stats().iterations, 0);
}

TEST(RiekfConstruction, RejectsRigsBeyondTheFixedSizes) {
  Rig rig = verging_rig();
  for (int i = 0; i < kMaxMarkers; ++i) rig.markers.push_back(Vec3(0.01 * i, 0.2, 0.0));
  EXPECT_THROW(Riekf(rig, filter_config()), Error);
  Rig rig2 = verging_rig();
  rig2.extrinsics.pop_back();
  EXPECT_THROW(Riekf(rig2, filter_config()), Error);
  FilterConfig bad = filter_config();
  bad.pixel_noise = 0.0;
  EXPECT_THROW(Riekf(verging_rig(), bad), Error);
}

// ---------------------------------------------------------------------------
// Riekf*: invariance (§III-A3).
// ---------------------------------------------------------------------------

/// φ_{q0}: (p, v, q, a_b, ω_b) ↦ (p, v, q ∗ q0, q0⁻¹ a_b q0, q0⁻¹ ω_b q0).
NavState act(const NavState& x, const Quat& q0) {
  NavState y = x;
  y.q = x.q * q0;
  y.ba = q0.conjugate() * x.ba;
  y.bw = q0.conjugate() * x.bw;
  return y;
}

TEST(RiekfInvariance, ErrorDynamicsDependOnlyOnCameraFrameQuantities) {
  // A(x̂, u) = A(φ_{q0}(x̂), q0⁻¹ u q0): A only sees â and ω̂ in C.
  std::mt19937_64 g(31);
  const FilterConfig cfg = filter_config();
  for (int trial = 0; trial < 10; ++trial) {
    const NavState x = random_state(g);
    const ImuSample u = random_input(g);
    const Quat q0 = random_quat(g);
    ImuSample u0 = u;
    u0.accel = q0.conjugate() * u.accel;
    u0.gyro = q0.conjugate() * u.gyro;
    Riekf a(verging_rig(), cfg), b(verging_rig(), cfg);
    a.initialize(x, Mat15::Identity(), 0.0);
    b.initialize(act(x, q0), Mat15::Identity(), 0.0);
    EXPECT_LT((a.error_dynamics(u) - b.error_dynamics(u0)).cwiseAbs().maxCoeff(), 1e-12);
    Mat15 Fa, Qa, Fb, Qb;
    a.discretize(u, 0.004, &Fa, &Qa);
    b.discretize(u0, 0.004, &Fb, &Qb);
    EXPECT_LT((Fa - Fb).cwiseAbs().maxCoeff(), 1e-12);
    EXPECT_LT((Qa - Qb).cwiseAbs().maxCoeff(), 1e-20);
  }
}

TEST(RiekfInvariance, GainsAndCovarianceDoNotDependOnTheTrueAttitude) {
  // Two experiments related by the group action: the body (IMU and markers)
  // turned by q0 inside the sensor unit: q ↦ q ∗ q0, Bm ↦ q0⁻¹ Bm q0, inputs
  // and biases rotated likewise. The camera images are identical. The RIEKF
  // started from φ_{q0}(x̂₀) with the same P₀ must produce the same P(t), the
  // same error δe(t) and an estimate φ_{q0}(x̂(t)) — independent of q0.
  const FilterConfig cfg = filter_config();
  const Rig rig = verging_rig(true);
  ScenarioOptions o;
  o.duration = 2.0;
  const ScenarioData d = make_scenario(rig, cfg, o, 32);
  std::mt19937_64 g(33);
  const Quat q0 = random_quat(g);
  Rig rig0 = rig;
  for (Vec3& m : rig0.markers) m = q0.conjugate() * m;
  const Mat15 P0 = diag_cov(0.01, 0.05, 0.2, 0.1, 0.01, true);
  const NavState x0 = Riekf::inject(d.truth0, sample(P0, g));
  Riekf a(rig, cfg), b(rig0, cfg);
  a.initialize(x0, P0, 0.0);
  b.initialize(act(x0, q0), P0, 0.0);
  double worst_P = 0.0, worst_e = 0.0, worst_x = 0.0;
  std::size_t j = 0;
  for (std::size_t k = 0; k < d.imu.size(); ++k) {
    ImuSample u0 = d.imu[k];
    u0.accel = q0.conjugate() * u0.accel;
    u0.gyro = q0.conjugate() * u0.gyro;
    a.propagate(d.imu[k], d.dt);
    b.propagate(u0, d.dt);
    if (j < d.frames.size() && static_cast<std::size_t>(d.frame_after[j]) == k + 1) {
      const auto& fr = d.frames[j++];
      const CorrectionResult ra = a.correct(fr.obs.data(), static_cast<int>(fr.obs.size()));
      const CorrectionResult rb = b.correct(fr.obs.data(), static_cast<int>(fr.obs.size()));
      EXPECT_NEAR(ra.nis, rb.nis, 1e-6 * (1.0 + ra.nis));
      worst_P = std::max(worst_P, (a.covariance() - b.covariance()).cwiseAbs().maxCoeff() /
                                      a.covariance().cwiseAbs().maxCoeff());
      worst_e = std::max(worst_e, (a.error(fr.truth) - b.error(act(fr.truth, q0))).norm());
      const NavState xb = act(a.state(), q0);
      worst_x = std::max(worst_x, quat_distance(xb.q, b.state().q) + (xb.ba - b.state().ba).norm() +
                                      (xb.p - b.state().p).norm());
    }
  }
  EXPECT_LT(worst_P, 1e-8);
  EXPECT_LT(worst_e, 1e-8);
  EXPECT_LT(worst_x, 1e-8);

  // Contrast: the MEKF's covariance does depend on q0 (its errors live in B).
  Mekf ma(rig, cfg), mb(rig0, cfg);
  const Mat15 P0m = diag_cov(0.01, 0.05, 0.2, 0.1, 0.01, false);
  ma.initialize(x0, P0m, 0.0);
  mb.initialize(act(x0, q0), P0m, 0.0);
  std::size_t jm = 0;
  double diff_m = 0.0;
  for (std::size_t k = 0; k < 50 * 10; ++k) {
    ImuSample u0 = d.imu[k];
    u0.accel = q0.conjugate() * u0.accel;
    u0.gyro = q0.conjugate() * u0.gyro;
    ma.propagate(d.imu[k], d.dt);
    mb.propagate(u0, d.dt);
    if (jm < d.frames.size() && static_cast<std::size_t>(d.frame_after[jm]) == k + 1) {
      const auto& fr = d.frames[jm++];
      ma.correct(fr.obs.data(), static_cast<int>(fr.obs.size()));
      mb.correct(fr.obs.data(), static_cast<int>(fr.obs.size()));
      diff_m = std::max(diff_m, (ma.covariance() - mb.covariance()).cwiseAbs().maxCoeff() /
                                    ma.covariance().cwiseAbs().maxCoeff());
    }
  }
  EXPECT_GT(diff_m, 1e-3);
}

// ---------------------------------------------------------------------------
// Riekf*: convergence against the MEKF.
// ---------------------------------------------------------------------------

/// First time after which the attitude error stays < 2° and the position
/// error < 5 mm until the end; +∞ if never.
template <class F>
double convergence_time(F& f, const ScenarioData& d) {
  double t_conv = std::numeric_limits<double>::infinity();
  bool in = false;
  run_filter(f, d, [&](std::size_t j, const F& flt) {
    const NavState& x = flt.state();
    const bool ok = quat_distance(x.q, d.frames[j].truth.q) < 2.0 * M_PI / 180.0 &&
                    (x.p - d.frames[j].truth.p).norm() < 5e-3 && x.finite();
    if (ok && !in) t_conv = d.frames[j].t;
    if (!ok) t_conv = std::numeric_limits<double>::infinity();
    in = ok;
  });
  return t_conv;
}

TEST(RiekfConvergence, FromNinetyDegreesNotSlowerThanTheMekfInMostRuns) {
  // 90° initial attitude error about a random axis, 0.4 m/s² and 2°/s bias
  // errors, 3 cm / 0.1 m/s position and velocity errors; both filters (the
  // paper's plain EKF updates) get the same data, known associations and the
  // same isotropic P₀ in their own coordinates. Convergence: attitude < 2°
  // and position < 5 mm from then on (capped at the 15 s horizon).
  //
  // Measured (these seeds): the RIEKF is not slower in 47/60 runs (91/120
  // with 120), total 506.6 s vs 507.1 s (997.5 vs 988.7), median 7.54 s vs
  // 7.68 s, converged 39 vs 40 (81 vs 86) within 15 s. "Not slower" counts
  // the ties of the runs where neither converges (about a third: the first
  // linearised update at ~90° makes both overconfident at a wrong attitude;
  // the opt-in iterated update does not change the ranking). So from 90° the
  // two are alike. The assertions are those facts with a margin:
  // a majority of not-slower runs, totals and medians within 5 %, converged
  // counts within 5 % of the runs.
  const FilterConfig cfg = filter_config();
  const Rig rig = verging_rig(true);
  ScenarioOptions o;
  o.duration = 15.0;
  const int runs = 60;
  std::vector<double> tr_all, tm_all;
  int r_not_slower = 0, r_conv = 0, m_conv = 0;
  for (int run = 0; run < runs; ++run) {
    const ScenarioData d = make_scenario(rig, cfg, o, 700 + run);
    std::mt19937_64 g(900 + run);
    const Vec3 axis = randn3(g).normalized();
    NavState x0 = d.truth0;
    x0.q = (d.truth0.q * Quat(Eigen::AngleAxisd(M_PI / 2.0, axis))).normalized();
    x0.p += 0.03 * randn3(g).normalized();
    x0.v += 0.1 * randn3(g).normalized();
    x0.ba += 0.4 * randn3(g).normalized();
    x0.bw += (2.0 * M_PI / 180.0) * randn3(g).normalized();
    Riekf r(rig, cfg);
    Mekf m(rig, cfg);
    r.initialize(x0, diag_cov(0.05, 0.2, M_PI / 2.0, 0.5, 0.05, true), 0.0);
    m.initialize(x0, diag_cov(0.05, 0.2, M_PI / 2.0, 0.5, 0.05, false), 0.0);
    const double tr = std::min(convergence_time(r, d), o.duration);
    const double tm = std::min(convergence_time(m, d), o.duration);
    tr_all.push_back(tr);
    tm_all.push_back(tm);
    r_not_slower += (tr <= tm);
    r_conv += (tr < o.duration);
    m_conv += (tm < o.duration);
  }
  auto total = [](const std::vector<double>& v) { double s = 0.0; for (double x : v) s += x; return s; };
  auto median = [](std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return 0.5 * (v[v.size() / 2 - 1] + v[v.size() / 2]);
  };
  std::printf("[ convergence ] RIEKF total %.1f s median %.2f s converged %d/%d | MEKF total %.1f s median %.2f s "
              "converged %d/%d | RIEKF not slower in %d/%d\n",
              total(tr_all), median(tr_all), r_conv, runs, total(tm_all), median(tm_all), m_conv, runs, r_not_slower,
              runs);
  EXPECT_GT(r_not_slower, 0.6 * runs);
  EXPECT_LE(total(tr_all), 1.05 * total(tm_all));
  EXPECT_LE(median(tr_all), 1.05 * median(tm_all));
  EXPECT_GE(r_conv, m_conv - runs / 20);
}

}  // namespace
}  // namespace test_riekf
}  // namespace oitrack
