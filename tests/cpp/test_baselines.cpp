// The baselines the paper compares the RIEKF with: the MEKF (filter/mekf.hpp)
// and the indirect EKF on triangulated markers (filter/indirect_ekf.hpp).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include "filter_test_scenario.hpp"
#include "oitrack/filter/indirect_ekf.hpp"
#include "oitrack/filter/mekf.hpp"
#include "oitrack/filter/riekf.hpp"

namespace oitrack {
namespace test_baselines {  // one namespace per test file: the files also build as one unity translation unit
namespace {

using namespace filter_test;

// ---------------------------------------------------------------------------
// Mekf*
// ---------------------------------------------------------------------------

TEST(MekfJacobian, ErrorDynamicsMatchesNonlinearErrorSystem) { check_error_dynamics<Mekf>(41, 20); }

TEST(MekfJacobian, TransitionIsMatrixExponentialAndQdIsIntegral) {
  check_discretisation<Mekf>(42, [](const FilterConfig& c) { return mekf::Model::process_noise(c); });
}

TEST(MekfJacobian, ObservationMatchesProjectionWithDistortion) { check_observation_jacobian<Mekf>(43, 10); }

TEST(MekfError, InjectErrorRetractAndLocalAreConsistent) {
  std::mt19937_64 g(44);
  for (int trial = 0; trial < 50; ++trial) {
    const NavState truth = random_state(g);
    const Vec15 de = 0.2 * randn15(g);
    const NavState est = Mekf::inject(truth, de);
    EXPECT_LT((Mekf::error_between(est, truth) - de).norm(), 1e-12);
    // The attitude error lives in B: q̂ = q ∗ δq.
    const Quat dq = truth.q.conjugate() * est.q;
    const Vec3 dv = dq.w() < 0 ? Vec3(-dq.vec()) : Vec3(dq.vec());
    EXPECT_LT((2.0 * dv - de.segment<3>(kQ)).norm(), 1e-12);
    const NavState other = random_state(g);
    const NavState back = Mekf::retract(est, mekf::Model::local(other, est));
    EXPECT_LT((back.p - other.p).norm() + quat_distance(back.q, other.q) + (back.bw - other.bw).norm(), 1e-12);
  }
}

TEST(MekfUpdate, MovesTheStateTowardsTheTruth) { check_update_moves_towards_truth<Mekf>(45, 200); }

TEST(MekfCovariance, StaysSymmetricPositiveDefiniteOverThousandsOfCycles) {
  check_covariance_stays_spd<Mekf>(46, 2000);
}

TEST(MekfScenario, ConvergesAndTracksWithKnownAssociations) {
  const FilterConfig cfg = make_config();
  const Rig rig = make_rig(true);
  ScenarioOptions o;
  o.duration = 6.0;
  const ScenarioData d = make_scenario(rig, cfg, o, 77);
  Mekf f(rig, cfg);
  NavState x0 = d.truth0;
  x0.ba.setZero();
  x0.bw.setZero();
  f.initialize(x0, diag_cov(0.01, 0.05, 0.1, 0.2, 0.02, false), 0.0);
  run_filter(f, d, [](std::size_t, const Mekf&) {});
  const NavState& T = d.truth.back();
  EXPECT_LT((f.state().p - T.p).norm(), 1e-3);
  EXPECT_LT(quat_distance(f.state().q, T.q), 0.2 * M_PI / 180.0);
  EXPECT_LT((f.state().bw - T.bw).norm(), 2e-3);
  EXPECT_LT((f.state().ba - T.ba).norm(), 0.05);
  EXPECT_EQ(f.stats().rejected_updates, 0);
}

TEST(MekfNees, MonteCarloAverageIsConsistent) {
  // As RiekfNees, fewer runs: the MEKF's linearisation is as good for small
  // errors, so it must be consistent too (checks its A, Φ, Q_d, H together).
  const FilterConfig cfg = make_config();
  const Rig rig = make_rig(true);
  const int N = 25;
  ScenarioOptions o;
  o.duration = 3.0;
  const Mat15 P0 = diag_cov(0.005, 0.02, 1.0 * M_PI / 180.0, 0.05, 0.005, false);
  std::vector<double> sum;
  for (int run = 0; run < N; ++run) {
    const ScenarioData d = make_scenario(rig, cfg, o, 2000 + run);
    std::mt19937_64 g(6000 + run);
    Mekf f(rig, cfg);
    f.initialize(Mekf::inject(d.truth0, sample(P0, g)), P0, 0.0);
    if (sum.empty()) sum.assign(d.frames.size(), 0.0);
    run_filter(f, d, [&](std::size_t j, const Mekf& flt) {
      sum[j] += nees(flt.error(d.frames[j].truth), flt.covariance());
    });
  }
  const double lo = chi2_quantile(15.0 * N, -1.959964) / N, hi = chi2_quantile(15.0 * N, 1.959964) / N;
  int inside = 0;
  double mean = 0.0;
  for (double s : sum) {
    inside += (s / N >= lo && s / N <= hi);
    mean += s / N;
  }
  mean /= static_cast<double>(sum.size());
  std::printf("[ nees ] MEKF: %d runs, mean %.2f (15 expected), %.0f %% of frames in [%.2f, %.2f]\n", N, mean,
              100.0 * inside / static_cast<double>(sum.size()), lo, hi);
  EXPECT_GE(static_cast<double>(inside) / static_cast<double>(sum.size()), 0.85) << "mean " << mean;
  EXPECT_NEAR(mean, 15.0, 2.0);
}

// ---------------------------------------------------------------------------
// IndirectEkf*
// ---------------------------------------------------------------------------

TEST(IndirectEkfJacobian, PointMeasurementMatchesFiniteDifference) {
  // ∂ẑ/∂δe of the triangulated-point measurement, the error injected with
  // the RIEKF group action.
  std::mt19937_64 g(51);
  IndirectEkf f(make_rig(), make_config());
  for (int trial = 0; trial < 10; ++trial) {
    const NavState truth = random_state(g);
    f.initialize(truth, Mat15::Identity(), 0.0);
    for (int i = 0; i < 3; ++i) {
      Vec3 m0 = Vec3::Zero();
      Mat3x15 D;
      ASSERT_TRUE(f.predict_point(i, &m0, &D));
      Mat3x15 Dfd;
      for (int j = 0; j < 15; ++j) {
        Vec3 mp = Vec3::Zero(), mm = Vec3::Zero();
        f.restore(IndirectEkf::inject(truth, 1e-6 * Vec15::Unit(j)), Mat15::Identity(), 0.0);
        f.predict_point(i, &mp);
        f.restore(IndirectEkf::inject(truth, -1e-6 * Vec15::Unit(j)), Mat15::Identity(), 0.0);
        f.predict_point(i, &mm);
        Dfd.col(j) = (mp - mm) / 2e-6;
      }
      f.restore(truth, Mat15::Identity(), 0.0);
      EXPECT_LT((D - Dfd).cwiseAbs().maxCoeff(), 1e-8);
    }
  }
}

TEST(IndirectEkfJacobian, ObservationMatchesProjectionWithDistortion) {
  check_observation_jacobian<IndirectEkf>(52, 5);
}

TEST(IndirectEkfJacobian, PropagationIsTheRiekfs) {
  std::mt19937_64 g(53);
  const FilterConfig cfg = make_config();
  Riekf r(make_rig(), cfg);
  IndirectEkf i(make_rig(), cfg);
  const NavState x = random_state(g);
  const Mat15 P0 = diag_cov(0.01, 0.05, 0.05, 0.1, 0.01, true);
  r.initialize(x, P0, 0.0);
  i.initialize(x, P0, 0.0);
  for (int k = 0; k < 50; ++k) {
    const ImuSample u = random_input(g);
    r.propagate(u, 0.004);
    i.propagate(u, 0.004);
  }
  EXPECT_TRUE(r.covariance() == i.covariance());
  EXPECT_EQ(r.state().p, i.state().p);
  EXPECT_EQ(i.kind(), EstimatorKind::IndirectEKF);
}

TEST(IndirectEkfUpdate, MovesTheStateTowardsTheTruth) { check_update_moves_towards_truth<IndirectEkf>(54, 100); }

TEST(IndirectEkfUpdate, UsesOnlyMarkersSeenInTwoCameras) {
  const Rig rig = make_rig();
  IndirectEkf f(rig, make_config());
  NavState x;
  x.p = Vec3(0.0, 0.0, 1.0);
  f.initialize(x, diag_cov(0.01, 0.05, 0.05, 0.1, 0.01, true), 0.0);
  std::vector<MarkerObs> obs;
  auto add = [&](int i, int c) {
    Vec2 y = Vec2::Zero();
    ASSERT_TRUE(f.predict_observation(i, c, &y, nullptr));
    obs.push_back(MarkerObs{i, c, y + Vec2(0.4, -0.3)});
  };
  add(0, 0);
  add(0, 1);
  add(1, 0);  // one camera only: unusable for triangulation
  add(2, 1);
  add(2, 0);
  add(2, 0);  // duplicate view
  const CorrectionResult r = f.correct(obs.data(), static_cast<int>(obs.size()));
  EXPECT_TRUE(r.applied);
  EXPECT_EQ(r.used, 4);
  EXPECT_EQ(r.rejected, 2);
  EXPECT_EQ(r.dof, 6);
  // The direct filter uses every observation, even the single-camera one.
  Riekf d(rig, make_config());
  d.initialize(x, diag_cov(0.01, 0.05, 0.05, 0.1, 0.01, true), 0.0);
  const CorrectionResult rd = d.correct(obs.data(), static_cast<int>(obs.size()));
  EXPECT_EQ(rd.used, 6);
}

TEST(IndirectEkfCovariance, StaysSymmetricPositiveDefinite) { check_covariance_stays_spd<IndirectEkf>(55, 1000); }

TEST(IndirectEkfScenario, ConvergesAndTracksWithKnownAssociations) {
  const FilterConfig cfg = make_config();
  const Rig rig = make_rig(true);
  ScenarioOptions o;
  o.duration = 6.0;
  const ScenarioData d = make_scenario(rig, cfg, o, 78);
  IndirectEkf f(rig, cfg);
  NavState x0 = d.truth0;
  x0.ba.setZero();
  x0.bw.setZero();
  f.initialize(x0, diag_cov(0.01, 0.05, 0.05, 0.2, 0.02, true), 0.0);
  double worst_late = 0.0;
  run_filter(f, d, [&](std::size_t j, const IndirectEkf& flt) {
    if (d.frames[j].t > 3.0) worst_late = std::max(worst_late, (flt.state().p - d.frames[j].truth.p).norm());
  });
  const NavState& T = d.truth.back();
  EXPECT_LT(worst_late, 3e-3);
  EXPECT_LT(quat_distance(f.state().q, T.q), 0.5 * M_PI / 180.0);
  EXPECT_LT((f.state().bw - T.bw).norm(), 3e-3);
  EXPECT_EQ(f.stats().rejected_updates, 0);
}

}  // namespace
}  // namespace test_baselines
}  // namespace oitrack
