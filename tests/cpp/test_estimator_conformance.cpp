// The conformance suite of the estimator cores (as manif tests its groups:
// one generic suite, instantiated for every model): Riekf, Mekf and
// IndirectEkf, the three kalman::MarkerFilter<Model> of filter/. Each typed
// test checks one property every estimator must have — its Jacobians against
// finite differences of the true nonlinear system, the exact discretisation,
// the group actions, the update, covariance health, the covariance kernels,
// convergence and NEES consistency on a scenario with known associations, the
// online-calibration augmentation — with the seeds, trial counts and
// tolerances of Traits<F>. Where an estimator legitimately differs (the
// indirect EKF's correction triangulates, so it uses only markers seen in two
// cameras and has no augmentation; the RIEKF and the MEKF have different
// attitude errors; tolerances and NEES bands differ per filter) the traits
// say so. Estimator-specific tests stay in test_riekf.cpp (invariance, the
// paper's formulas, the iterated update) and test_baselines.cpp.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include <unsupported/Eigen/MatrixFunctions>

#include "fixtures.hpp"
#include "oitrack/filter/indirect_ekf.hpp"
#include "oitrack/filter/marker_filter.hpp"
#include "oitrack/filter/nominal_propagation.hpp"
#include "oitrack/filter/mekf.hpp"
#include "oitrack/filter/online_calibration.hpp"
#include "oitrack/filter/riekf.hpp"

namespace oitrack {
namespace test_estimator_conformance {  // one namespace per test file: the files also build as one unity translation unit
namespace {

using namespace fixtures;

// ---------------------------------------------------------------------------
// Traits: what differs per estimator. Each number is the one of the
// per-filter test the suite replaces (named beside it: test_riekf's Riekf*,
// test_baselines' Mekf* / IndirectEkf*, test_covariance_kernels',
// test_online_calibration's); "new" marks a check the suite adds for a filter
// that did not have it, with the other filters' tolerance.
// ---------------------------------------------------------------------------

/// The 95 % two-sided standard-normal quantile of the NEES band.
constexpr double kZ95 = 1.959964;

template <class F>
struct Traits;

template <>
struct Traits<Riekf> {
  static constexpr const char* kName = "RIEKF";
  using Model = riekf::Model;
  static constexpr EstimatorKind kKind = EstimatorKind::RIEKF;
  /// δ ≈ half the rotation vector of e_q = q̂ ∗ q⁻¹ (camera frame).
  static constexpr bool kHalfAngle = true;
  static Vec3 attitude_error(const Quat& est, const Quat& truth) {
    const Quat dq = est * truth.conjugate();
    return dq.w() < 0 ? Vec3(-dq.vec()) : Vec3(dq.vec());
  }
  // RiekfJacobian.*
  static constexpr std::uint64_t kErrorDynamicsSeed = 11;
  static constexpr int kErrorDynamicsTrials = 20;
  static constexpr std::uint64_t kDiscretisationSeed = 12;
  static constexpr std::uint64_t kObservationSeed = 13;
  static constexpr int kObservationTrials = 10;
  static constexpr std::uint64_t kPointSeed = 15;  // RiekfJacobian.PointJacobianMatchesFiniteDifference
  // RiekfError.InjectAndErrorAreInverseAndRetractSubtractsTheError (the attitude convention: new)
  static constexpr std::uint64_t kInjectSeed = 16;
  static constexpr double kInjectScale = 0.1;
  // RiekfUpdate.MovesTheStateTowardsTheTruth, RiekfCovariance.StaysSymmetricPositiveDefinite…
  static constexpr std::uint64_t kUpdateSeed = 21;
  static constexpr int kUpdateTrials = 200;
  static constexpr std::uint64_t kSpdSeed = 22;
  static constexpr int kSpdCycles = 3000;
  // CovarianceKernels.RiekfPropagateEqualsDiscretize
  static constexpr std::uint64_t kKernelSeed = 31;
  // The six observations of IndirectEkfUpdate.UsesOnlyMarkersSeenInTwoCameras:
  // the direct filter uses every one (used = 6 there; rejected, dof: new).
  static constexpr int kUsedOfSix = 6, kRejectedOfSix = 0, kDofOfSix = 12;
  // RiekfScenario.ConvergesAndTracksWithKnownAssociations
  static constexpr std::uint64_t kScenarioSeed = 77;
  static constexpr double kScenarioP0Attitude = 0.05;
  static constexpr double kScenarioFinalPos = 1e-3;
  static constexpr double kScenarioLatePos = 3e-3;  // new
  static constexpr double kScenarioAttitudeDeg = 0.2;
  static constexpr double kScenarioGyroBias = 2e-3;
  static constexpr double kScenarioAccelBias = 0.05;
  // RiekfNees.MonteCarloAverageInsideTheChiSquareBand
  static constexpr int kNeesRuns = 40;
  static constexpr double kNeesDuration = 4.0;
  static constexpr std::uint64_t kNeesScenarioSeed = 1000, kNeesErrorSeed = 5000;
  static constexpr double kNeesInside = 0.9, kNeesMeanTol = 1.5;
  // OnlineCalibration.{AugmentedJacobiansMatchFiniteDifferences,CrossCovariancePropagation}Riekf
  static constexpr bool kHasCalibration = true;
};

template <>
struct Traits<Mekf> {
  static constexpr const char* kName = "MEKF";
  using Model = mekf::Model;
  static constexpr EstimatorKind kKind = EstimatorKind::MEKF;
  /// δθ = 2 vec(δq), δq = q⁻¹ ∗ q̂ (body frame; ≈ the rotation vector).
  static constexpr bool kHalfAngle = false;
  static Vec3 attitude_error(const Quat& est, const Quat& truth) {
    const Quat dq = truth.conjugate() * est;
    const Vec3 dv = dq.w() < 0 ? Vec3(-dq.vec()) : Vec3(dq.vec());
    return 2.0 * dv;
  }
  // MekfJacobian.*
  static constexpr std::uint64_t kErrorDynamicsSeed = 41;
  static constexpr int kErrorDynamicsTrials = 20;
  static constexpr std::uint64_t kDiscretisationSeed = 42;
  static constexpr std::uint64_t kObservationSeed = 43;
  static constexpr int kObservationTrials = 10;
  static constexpr std::uint64_t kPointSeed = 47;  // new
  // MekfError.InjectErrorRetractAndLocalAreConsistent (retract(−δ) and the
  // accelerometer bias of local(): new)
  static constexpr std::uint64_t kInjectSeed = 44;
  static constexpr double kInjectScale = 0.2;
  // MekfUpdate.MovesTheStateTowardsTheTruth, MekfCovariance.StaysSymmetricPositiveDefinite…
  static constexpr std::uint64_t kUpdateSeed = 45;
  static constexpr int kUpdateTrials = 200;
  static constexpr std::uint64_t kSpdSeed = 46;
  static constexpr int kSpdCycles = 2000;
  // CovarianceKernels.MekfPropagateEqualsDiscretize
  static constexpr std::uint64_t kKernelSeed = 32;
  static constexpr int kUsedOfSix = 6, kRejectedOfSix = 0, kDofOfSix = 12;  // new
  // MekfScenario.ConvergesAndTracksWithKnownAssociations
  static constexpr std::uint64_t kScenarioSeed = 77;
  static constexpr double kScenarioP0Attitude = 0.1;
  static constexpr double kScenarioFinalPos = 1e-3;
  static constexpr double kScenarioLatePos = 3e-3;  // new
  static constexpr double kScenarioAttitudeDeg = 0.2;
  static constexpr double kScenarioGyroBias = 2e-3;
  static constexpr double kScenarioAccelBias = 0.05;
  // MekfNees.MonteCarloAverageIsConsistent: fewer runs than the RIEKF's; the
  // MEKF's linearisation is as good for small errors, so it must be
  // consistent too (checks its A, Φ, Q_d, H together).
  static constexpr int kNeesRuns = 25;
  static constexpr double kNeesDuration = 3.0;
  static constexpr std::uint64_t kNeesScenarioSeed = 2000, kNeesErrorSeed = 6000;
  static constexpr double kNeesInside = 0.85, kNeesMeanTol = 2.0;
  // OnlineCalibration.{AugmentedJacobiansMatchFiniteDifferences,CrossCovariancePropagation}Mekf
  static constexpr bool kHasCalibration = true;
};

template <>
struct Traits<IndirectEkf> {
  static constexpr const char* kName = "indirect EKF";
  using Model = riekf::Model;  // the RIEKF's error, propagation and group actions
  static constexpr EstimatorKind kKind = EstimatorKind::IndirectEKF;
  static constexpr bool kHalfAngle = true;
  static Vec3 attitude_error(const Quat& est, const Quat& truth) { return Traits<Riekf>::attitude_error(est, truth); }
  static constexpr std::uint64_t kErrorDynamicsSeed = 56;  // new
  static constexpr int kErrorDynamicsTrials = 20;
  static constexpr std::uint64_t kDiscretisationSeed = 57;  // new
  // IndirectEkfJacobian.ObservationMatchesProjectionWithDistortion
  static constexpr std::uint64_t kObservationSeed = 52;
  static constexpr int kObservationTrials = 5;
  static constexpr std::uint64_t kPointSeed = 51;  // IndirectEkfJacobian.PointMeasurementMatchesFiniteDifference
  static constexpr std::uint64_t kInjectSeed = 58;  // new
  static constexpr double kInjectScale = 0.1;
  // IndirectEkfUpdate.MovesTheStateTowardsTheTruth, IndirectEkfCovariance.StaysSymmetricPositiveDefinite
  static constexpr std::uint64_t kUpdateSeed = 54;
  static constexpr int kUpdateTrials = 100;
  static constexpr std::uint64_t kSpdSeed = 55;
  static constexpr int kSpdCycles = 1000;
  static constexpr std::uint64_t kKernelSeed = 33;  // new
  // IndirectEkfUpdate.UsesOnlyMarkersSeenInTwoCameras: the single-camera
  // view and the duplicate cannot be triangulated; 3 dof per marker.
  static constexpr int kUsedOfSix = 4, kRejectedOfSix = 2, kDofOfSix = 6;
  // IndirectEkfScenario.ConvergesAndTracksWithKnownAssociations
  static constexpr std::uint64_t kScenarioSeed = 78;
  static constexpr double kScenarioP0Attitude = 0.05;
  static constexpr double kScenarioFinalPos = 1e-3;  // new
  static constexpr double kScenarioLatePos = 3e-3;
  static constexpr double kScenarioAttitudeDeg = 0.5;
  static constexpr double kScenarioGyroBias = 3e-3;
  static constexpr double kScenarioAccelBias = 0.05;  // new
  // new: the MEKF's run count and band
  static constexpr int kNeesRuns = 25;
  static constexpr double kNeesDuration = 3.0;
  static constexpr std::uint64_t kNeesScenarioSeed = 3000, kNeesErrorSeed = 7000;
  static constexpr double kNeesInside = 0.85, kNeesMeanTol = 2.0;
  // OnlineCalibration.IndirectEkfHasNoAugmentation: a baseline of the paper's.
  static constexpr bool kHasCalibration = false;
};

template <class F>
class EstimatorConformance : public ::testing::Test {};

using Estimators = ::testing::Types<Riekf, Mekf, IndirectEkf>;

struct EstimatorName {
  template <class F>
  static std::string GetName(int) {
    if (std::is_same<F, Riekf>::value) return "Riekf";
    if (std::is_same<F, Mekf>::value) return "Mekf";
    return "IndirectEkf";
  }
};

TYPED_TEST_SUITE(EstimatorConformance, Estimators, EstimatorName);

/// The six exact observations of marker/camera pairs (0,0) (0,1) (1,0) (2,1)
/// (2,0) (2,0): one single-camera view and one duplicate.
template <class F>
std::vector<MarkerObs> six_observations(const F& f) {
  std::vector<MarkerObs> obs;
  for (const auto& ic : {std::pair<int, int>{0, 0}, {0, 1}, {1, 0}, {2, 1}, {2, 0}, {2, 0}}) {
    Vec2 y = Vec2::Zero();
    EXPECT_TRUE(f.predict_observation(ic.first, ic.second, &y, nullptr));
    obs.push_back(MarkerObs{ic.first, ic.second, y + Vec2(0.4, -0.3)});
  }
  return obs;
}

// ---------------------------------------------------------------------------
// Jacobians.
// ---------------------------------------------------------------------------

/// A of the filter against the TRUE nonlinear error system: a truth and an
/// estimate with error ±ε e_j are both propagated by the nonlinear model with
/// the same input (each with its own biases) over ±h, and the error's time
/// derivative is differenced (central in ε and in time).
TYPED_TEST(EstimatorConformance, ErrorDynamicsMatchesNonlinearErrorSystem) {
  using F = TypeParam;
  std::mt19937_64 g(Traits<F>::kErrorDynamicsSeed);
  const FilterConfig cfg = filter_config();
  for (int trial = 0; trial < Traits<F>::kErrorDynamicsTrials; ++trial) {
    const NavState truth = random_state(g);
    const ImuSample u = random_input(g);
    // A is evaluated at the estimate; the finite differences are around δe = 0,
    // where the estimate equals the truth.
    F f(verging_rig(), cfg);
    f.initialize(truth, Mat15::Identity(), 0.0);
    const Mat15 A = f.error_dynamics(u);
    const double eps = 1e-5, h = 1e-4;
    Mat15 Afd;
    for (int j = 0; j < 15; ++j) {
      Vec15 col = Vec15::Zero();
      for (int se = -1; se <= 1; se += 2) {
        const Vec15 de = se * eps * Vec15::Unit(j);
        const NavState est0 = F::inject(truth, de);
        Vec15 rate = Vec15::Zero();
        for (int st = -1; st <= 1; st += 2) {
          NavState xt = truth, xe = est0;
          kalman::propagate_nominal(xt, u, st * h, cfg.gravity);
          kalman::propagate_nominal(xe, u, st * h, cfg.gravity);
          rate += st * F::error_between(xe, xt) / (2.0 * h);
        }
        col += se * rate / (2.0 * eps);
      }
      Afd.col(j) = col;
    }
    const double err = max_abs(A - Afd);
    EXPECT_LT(err, 2e-4 * (1.0 + max_abs(A))) << "trial " << trial << "\nA =\n"
                                               << A << "\nfinite differences =\n"
                                               << Afd;
  }
}

/// Φ(Δt) vs the matrix exponential of A, over a range of Δt (including
/// |ω̂|Δt > 1 rad), and Q_d vs a fine Simpson integration of
/// ∫ exp(As) Q exp(As)ᵀ ds (Q the model's continuous process noise).
TYPED_TEST(EstimatorConformance, TransitionIsMatrixExponentialAndQdIsIntegral) {
  using F = TypeParam;
  std::mt19937_64 g(Traits<F>::kDiscretisationSeed);
  const FilterConfig cfg = filter_config();
  const Mat15 Q = Traits<F>::Model::process_noise(cfg);
  for (double dt : {1e-4, 4e-3, 1e-2, 0.05, 0.4, 1.5}) {
    const NavState x = random_state(g);
    const ImuSample u = random_input(g);
    F f(verging_rig(), cfg);
    f.initialize(x, Mat15::Identity(), 0.0);
    const Mat15 A = f.error_dynamics(u);
    Mat15 Phi, Qd;
    f.discretize(u, dt, &Phi, &Qd);
    const Mat15 expA = (A * dt).exp();
    EXPECT_LT(max_abs(Phi - expA), 1e-11 * (1.0 + max_abs(expA))) << "dt = " << dt;
    // Composite Simpson, 2·400 intervals.
    const int n = 800;
    const double hs = dt / n;
    Mat15 ref = Mat15::Zero();
    const Mat15 step = (A * hs).exp();
    Mat15 E = Mat15::Identity();
    for (int k = 0; k <= n; ++k) {
      const double w = (k == 0 || k == n) ? 1.0 : (k % 2 ? 4.0 : 2.0);
      ref += w * (E * Q * E.transpose());
      E = (E * step).eval();
    }
    ref *= hs / 3.0;
    // Compare in the correlation metric: |ΔQ_ij| / √(Q_ii Q_jj).
    double worst = 0.0;
    for (int i = 0; i < 15; ++i)
      for (int j = 0; j < 15; ++j)
        worst = std::max(worst, std::abs(Qd(i, j) - ref(i, j)) / std::sqrt(ref(i, i) * ref(j, j)));
    EXPECT_LT(worst, 1e-10) << "dt = " << dt;  // measured ≈ 1e-13
    EXPECT_LT(max_abs(Qd - Qd.transpose()), 1e-20 + 1e-14 * max_abs(Qd));
  }
}

/// H of predict_observation (distortion on) against the projection of an
/// estimate carrying the error ±ε e_j, injected through the filter's group action.
TYPED_TEST(EstimatorConformance, ObservationMatchesProjectionWithDistortion) {
  using F = TypeParam;
  const int trials = Traits<F>::kObservationTrials;
  std::mt19937_64 g(Traits<F>::kObservationSeed);
  const Rig rig = verging_rig(true);
  ASSERT_TRUE(rig.cameras[0].has_distortion());
  F f(rig, filter_config());
  int checked = 0;
  for (int trial = 0; trial < trials; ++trial) {
    NavState truth = random_state(g);
    f.initialize(truth, Mat15::Identity(), 0.0);
    for (int i = 0; i < rig.n_markers(); ++i)
      for (int c = 0; c < rig.n_cameras(); ++c) {
        Vec2 y0 = Vec2::Zero();
        Mat2x15 H;
        if (!f.predict_observation(i, c, &y0, &H)) continue;
        const double eps = 1e-6;
        Mat2x15 Hfd;
        bool ok = true;
        for (int j = 0; j < 15; ++j) {
          Vec2 yp = Vec2::Zero(), ym = Vec2::Zero();
          f.restore(F::inject(truth, eps * Vec15::Unit(j)), Mat15::Identity(), 0.0);
          ok = ok && f.predict_observation(i, c, &yp, nullptr);
          f.restore(F::inject(truth, -eps * Vec15::Unit(j)), Mat15::Identity(), 0.0);
          ok = ok && f.predict_observation(i, c, &ym, nullptr);
          Hfd.col(j) = (yp - ym) / (2.0 * eps);
        }
        f.restore(truth, Mat15::Identity(), 0.0);
        ASSERT_TRUE(ok);
        EXPECT_LT(max_abs(H - Hfd), 1e-5 * (1.0 + max_abs(H))) << "H =\n" << H << "\nfd =\n" << Hfd;
        ++checked;
      }
  }
  EXPECT_GT(checked, trials);
}

/// ∂m̂/∂δe of predict_point (the marker in C; the indirect EKF's
/// measurement) against the error injected with the filter's group action.
TYPED_TEST(EstimatorConformance, PointJacobianMatchesFiniteDifference) {
  using F = TypeParam;
  std::mt19937_64 g(Traits<F>::kPointSeed);
  F f(verging_rig(), filter_config());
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
        f.restore(F::inject(truth, 1e-6 * Vec15::Unit(j)), Mat15::Identity(), 0.0);
        f.predict_point(i, &mp);
        f.restore(F::inject(truth, -1e-6 * Vec15::Unit(j)), Mat15::Identity(), 0.0);
        f.predict_point(i, &mm);
        Dfd.col(j) = (mp - mm) / 2e-6;
      }
      f.restore(truth, Mat15::Identity(), 0.0);
      EXPECT_LT((D - Dfd).cwiseAbs().maxCoeff(), 1e-8);
    }
  }
}

// ---------------------------------------------------------------------------
// The error and the group actions.
// ---------------------------------------------------------------------------

TYPED_TEST(EstimatorConformance, InjectErrorRetractAndLocalAreConsistent) {
  using F = TypeParam;
  using T = Traits<F>;
  std::mt19937_64 g(T::kInjectSeed);
  for (int trial = 0; trial < 50; ++trial) {
    const NavState truth = random_state(g);
    const Vec15 de = T::kInjectScale * randn15(g);
    const NavState est = F::inject(truth, de);
    EXPECT_LT((F::error_between(est, truth) - de).norm(), 1e-12);
    // The attitude error in the filter's frame and scale (MEKF: in B, q̂ = q ∗ δq).
    EXPECT_LT((T::attitude_error(est.q, truth.q) - de.template segment<3>(kQ)).norm(), 1e-12);
    // Retracting with c = −δe returns to the truth up to second order.
    const Vec15 small = 1e-4 * randn15(g);
    const NavState e2 = F::inject(truth, small);
    const NavState r2 = F::retract(e2, -small);
    EXPECT_LT(F::error_between(r2, truth).norm(), 1e-7);
    // local() inverts retract() exactly.
    const NavState other = random_state(g);
    const NavState back = F::retract(est, T::Model::local(other, est));
    EXPECT_LT((back.p - other.p).norm() + quat_distance(back.q, other.q) + (back.ba - other.ba).norm() +
                  (back.bw - other.bw).norm(),
              1e-12);
  }
}

// ---------------------------------------------------------------------------
// The update.
// ---------------------------------------------------------------------------

/// One correction with exact (noise-free) pixels from the truth moves an
/// estimate with a random error towards the truth.
TYPED_TEST(EstimatorConformance, UpdateMovesTheStateTowardsTheTruth) {
  using F = TypeParam;
  const int trials = Traits<F>::kUpdateTrials;
  std::mt19937_64 g(Traits<F>::kUpdateSeed);
  const Rig rig = verging_rig(true);
  FilterConfig cfg = filter_config();
  cfg.pixel_noise = 0.05;
  F f(rig, cfg);
  const Mat15 P0 = diag_cov(0.01, 0.05, 3.0 * M_PI / 180.0, 0.1, 0.01, Traits<F>::kHalfAngle);
  int better_pose = 0, done = 0;
  double sum_ratio = 0.0;
  for (int trial = 0; trial < trials; ++trial) {
    NavState truth = random_state(g);
    truth.p = Vec3(0.0, 0.0, 1.0) + 0.05 * randn3(g);
    const Vec15 de = sample(P0, g);
    f.initialize(F::inject(truth, de), P0, 0.0);
    const std::vector<MarkerObs> obs = exact_observations(rig, truth);
    if (obs.size() < 6) continue;
    const Vec15 before = f.error(truth);
    const CorrectionResult r = f.correct(obs.data(), static_cast<int>(obs.size()));
    ASSERT_TRUE(r.applied);
    const Vec15 after = f.error(truth);
    // The pose (p, attitude) is observed in one frame: compare its error in
    // the prior's metric.
    Eigen::Matrix<double, 6, 1> b, a;
    b << before.segment<3>(kP), before.segment<3>(kQ);
    a << after.segment<3>(kP), after.segment<3>(kQ);
    Eigen::Matrix<double, 6, 6> W = Eigen::Matrix<double, 6, 6>::Zero();
    W.topLeftCorner<3, 3>() = P0.block<3, 3>(kP, kP).inverse();
    W.bottomRightCorner<3, 3>() = P0.block<3, 3>(kQ, kQ).inverse();
    const double nb = b.dot(W * b), na = a.dot(W * a);
    if (na < nb) ++better_pose;
    sum_ratio += std::sqrt(na / nb);
    ++done;
    // And the whole error in the prior metric does not grow.
    EXPECT_LE(nees(after, P0), nees(before, P0) * (1.0 + 1e-9));
  }
  ASSERT_GT(done, trials / 2);
  EXPECT_EQ(better_pose, done);
  EXPECT_LT(sum_ratio / done, 0.1) << "mean pose-error ratio after/before";
}

/// Which of six observations (one single-camera view, one duplicate) the
/// correction uses: all of them for the direct filters, only the markers
/// seen in two cameras for the indirect one (Traits::k*OfSix).
TYPED_TEST(EstimatorConformance, CorrectionCountsTheObservationsItCanUse) {
  using F = TypeParam;
  const Rig rig = verging_rig();
  F f(rig, filter_config());
  NavState x;
  x.p = Vec3(0.0, 0.0, 1.0);
  f.initialize(x, diag_cov(0.01, 0.05, 0.05, 0.1, 0.01, true), 0.0);
  EXPECT_EQ(f.kind(), Traits<F>::kKind);
  const std::vector<MarkerObs> obs = six_observations(f);
  const CorrectionResult r = f.correct(obs.data(), static_cast<int>(obs.size()));
  EXPECT_TRUE(r.applied);
  EXPECT_EQ(r.used, Traits<F>::kUsedOfSix);
  EXPECT_EQ(r.rejected, Traits<F>::kRejectedOfSix);
  EXPECT_EQ(r.dof, Traits<F>::kDofOfSix);
}

// ---------------------------------------------------------------------------
// The covariance.
// ---------------------------------------------------------------------------

/// Thousands of random predict/correct cycles (random inputs, intervals and
/// observation subsets, outliers included): P stays exactly symmetric and PD.
TYPED_TEST(EstimatorConformance, CovarianceStaysSymmetricPositiveDefiniteOverThousandsOfCycles) {
  using F = TypeParam;
  const int cycles = Traits<F>::kSpdCycles;
  std::mt19937_64 g(Traits<F>::kSpdSeed);
  std::uniform_real_distribution<double> U(0.0, 1.0);
  const Rig rig = verging_rig(true, 4);
  F f(rig, filter_config());
  NavState x0;
  x0.p = Vec3(0.0, 0.0, 1.0);
  f.initialize(x0, diag_cov(0.05, 0.2, 0.5, 0.3, 0.03, Traits<F>::kHalfAngle), 0.0);
  int bad_sym = 0, bad_pd = 0, applied = 0;
  for (int k = 0; k < cycles; ++k) {
    for (int s = 0; s < 10; ++s) {
      ImuSample u;
      u.accel = Vec3(0.0, -9.81, 0.0) + 2.0 * randn3(g);
      u.gyro = 1.0 * randn3(g);
      f.propagate(u, U(g) < 0.01 ? 0.05 : 0.004 * (0.5 + U(g)));
    }
    // Keep the estimate in the working volume (the test is about P).
    NavState x = f.state();
    x.p = Vec3(0.0, 0.0, 1.0) + 0.05 * randn3(g);
    x.v = 0.1 * randn3(g);
    f.restore(x, f.covariance(), f.time());
    std::vector<MarkerObs> obs;
    for (int i = 0; i < rig.n_markers(); ++i)
      for (int c = 0; c < rig.n_cameras(); ++c) {
        if (U(g) < 0.3) continue;
        Vec2 y = Vec2::Zero();
        if (!f.predict_observation(i, c, &y, nullptr)) continue;
        const double sd = U(g) < 0.05 ? 50.0 : 1.0;
        obs.push_back(MarkerObs{i, c, y + sd * Vec2(randn3(g).head<2>())});
      }
    if (!obs.empty() && f.correct(obs.data(), static_cast<int>(obs.size())).applied) ++applied;
    const Mat15& P = f.covariance();
    if (P != P.transpose()) ++bad_sym;
    const Eigen::LLT<Mat15> llt(P);
    if (llt.info() != Eigen::Success || !P.allFinite()) ++bad_pd;
  }
  EXPECT_EQ(bad_sym, 0);
  EXPECT_EQ(bad_pd, 0);
  EXPECT_GT(applied, cycles / 2);
  EXPECT_EQ(f.stats().rejected_updates, 0);
}

/// The filter's propagate() (kernels, Q_d written into the padded upper
/// triangle) equals Φ P Φᵀ + Q_d from discretize(), which
/// TransitionIsMatrixExponentialAndQdIsIntegral checks against expm and a
/// Simpson integral. dt = 1.5 s takes the interval-doubling path of Q_d.
TYPED_TEST(EstimatorConformance, PropagateEqualsDiscretize) {
  using F = TypeParam;
  std::mt19937_64 g(Traits<F>::kKernelSeed);
  for (double dt : {4e-3, 0.05, 1.5}) {
    const NavState x = random_state(g);
    const ImuSample u = random_input(g);
    F f(verging_rig(), filter_config());
    const Mat15 P0 = 1e-4 * random_spd(g);
    f.initialize(x, P0, 0.0);
    Mat15 Phi, Qd;
    f.discretize(u, dt, &Phi, &Qd);
    const Mat15 ref = Phi * P0 * Phi.transpose() + Qd;
    f.propagate(u, dt);
    ASSERT_EQ(f.stats().propagations, 1);
    const Mat15& P = f.covariance();
    EXPECT_LT(max_abs(P - ref), 1e-12 * max_abs(ref)) << "dt = " << dt;
    EXPECT_TRUE(P == P.transpose());
  }
}

// ---------------------------------------------------------------------------
// The online-calibration augmentation (filter/online_calibration.hpp).
// ---------------------------------------------------------------------------

/// The indirect EKF, a baseline of the paper's, has none.
template <class F>
void expect_no_augmentation(F& f) {
  EXPECT_FALSE(f.enable_calibration(both_on()));
  EXPECT_EQ(f.calibration(), nullptr);
}

TYPED_TEST(EstimatorConformance, AugmentedJacobiansMatchFiniteDifferences) {
  using F = TypeParam;
  F f(verging_rig(), filter_config());
  if constexpr (!Traits<F>::kHasCalibration) {
    expect_no_augmentation(f);
  } else {
    ASSERT_TRUE(f.enable_calibration(both_on()));
    f.initialize(moving_state(), Mat15::Identity() * 1e-4, 0.0);
    CalibrationBlock cb = *f.calibration();
    cb.c << 0.004, 0.003, -0.002, 0.005;
    f.set_calibration(cb);
    const Vec3 gyro(0.8, -1.2, 0.5);  // a fast turn: the lever term matters
    f.set_exposure(0.004, gyro, gyro);  // placed with the current t̂_d
    for (int m = 0; m < 3; ++m)
      for (int c = 0; c < 2; ++c) {
        Vec2 y;
        Mat2x19 H;
        ASSERT_TRUE(f.predict_observation_aug(m, c, &y, &H));
        // The navigation part equals the plain prediction's rows.
        Vec2 y15;
        Mat2x15 H15;
        ASSERT_TRUE(f.predict_observation(m, c, &y15, &H15));
        EXPECT_LT((y - y15).norm(), 1e-12);
        EXPECT_LT((H.template leftCols<kErrDim>() - H15).norm(), 1e-12);
        // ∂ŷ/∂ĉ by central differences (ĉ − c is the error, so H_c = ∂ŷ/∂ĉ).
        for (int k = 0; k < kCalDim; ++k) {
          const double h = 1e-6;
          Vec2 yp, ym;
          CalibrationBlock p = cb, q = cb;
          p.c[k] += h;
          q.c[k] -= h;
          f.set_calibration(p);
          ASSERT_TRUE(f.predict_observation(m, c, &yp, nullptr));
          f.set_calibration(q);
          ASSERT_TRUE(f.predict_observation(m, c, &ym, nullptr));
          f.set_calibration(cb);
          const Vec2 num = (yp - ym) / (2.0 * h);
          // The lever column ignores the lever's share of (t̂_ins − t̂)ṁ, zero here.
          EXPECT_LT((H.col(kErrDim + k) - num).norm(), 1e-5 * (1.0 + num.norm()))
              << "marker " << m << " camera " << c << " calibration state " << k;
        }
      }
  }
}

/// P_xc ← Φ P_xc by the block pattern equals the dense product.
TYPED_TEST(EstimatorConformance, CrossCovariancePropagation) {
  using F = TypeParam;
  F f(verging_rig(), filter_config());
  if constexpr (!Traits<F>::kHasCalibration) {
    expect_no_augmentation(f);
  } else {
    ASSERT_TRUE(f.enable_calibration(both_on()));
    f.initialize(moving_state(), Mat15::Identity() * 1e-4, 0.0);
    CalibrationBlock cb = *f.calibration();
    std::mt19937_64 g(3);
    std::normal_distribution<double> n(0.0, 1e-4);
    for (int i = 0; i < kErrDim; ++i)
      for (int j = 0; j < kCalDim; ++j) cb.Pxc(i, j) = n(g);
    f.set_calibration(cb);
    ImuSample u;
    u.gyro = Vec3(0.9, -0.4, 0.3);
    u.accel = Vec3(0.5, -9.7, 0.4);
    Mat15 Phi;
    f.discretize(u, 0.004, &Phi, nullptr);
    f.propagate(u, 0.004);
    const Mat15xC ref = Phi * cb.Pxc;
    EXPECT_LT((f.calibration()->Pxc - ref).cwiseAbs().maxCoeff(), 1e-12 * (1.0 + ref.cwiseAbs().maxCoeff()));
    const VecC walk = both_on().walk();
    EXPECT_LT((f.calibration()->Pcc.diagonal() - cb.Pcc.diagonal() - 0.004 * walk).cwiseAbs().maxCoeff(), 1e-18);
  }
}

// ---------------------------------------------------------------------------
// Convergence and consistency on the scenario with known associations.
// ---------------------------------------------------------------------------

/// From the true pose with zero biases (P₀ per filter), 6 s of the analytic
/// motion: the final pose and biases are close to the truth, the position
/// stays close after 3 s, and no update is refused.
TYPED_TEST(EstimatorConformance, ScenarioConvergesAndTracksWithKnownAssociations) {
  using F = TypeParam;
  using T = Traits<F>;
  const FilterConfig cfg = filter_config();
  const Rig rig = verging_rig(true);
  ScenarioOptions o;
  o.duration = 6.0;
  const ScenarioData d = make_scenario(rig, cfg, o, T::kScenarioSeed);
  F f(rig, cfg);
  NavState x0 = d.truth0;
  x0.ba.setZero();
  x0.bw.setZero();
  f.initialize(x0, diag_cov(0.01, 0.05, T::kScenarioP0Attitude, 0.2, 0.02, T::kHalfAngle), 0.0);
  double worst_late = 0.0;
  run_filter(f, d, [&](std::size_t j, const F& flt) {
    if (d.frames[j].t > 3.0) worst_late = std::max(worst_late, (flt.state().p - d.frames[j].truth.p).norm());
  });
  const NavState& X = d.truth.back();
  EXPECT_LT((f.state().p - X.p).norm(), T::kScenarioFinalPos);
  EXPECT_LT(worst_late, T::kScenarioLatePos);
  EXPECT_LT(quat_distance(f.state().q, X.q), T::kScenarioAttitudeDeg * M_PI / 180.0);
  EXPECT_LT((f.state().bw - X.bw).norm(), T::kScenarioGyroBias);
  EXPECT_LT((f.state().ba - X.ba).norm(), T::kScenarioAccelBias);
  EXPECT_EQ(f.stats().rejected_updates, 0);
  EXPECT_NEAR(f.time(), o.duration, 1e-9);
}

/// N runs of the self-contained scenario (analytic motion, exact held-input
/// truth, IMU noise and bias walks at the configured densities, 0.5 px
/// pixel noise, exact associations); x̂₀ = truth ⊕ δe₀ with δe₀ ~ N(0, P₀).
/// The run-averaged NEES at each camera frame must lie in the two-sided
/// 95 % band of χ²(15N)/N at (at least) Traits::kNeesInside of the frames,
/// and its time average must be within Traits::kNeesMeanTol of 15.
TYPED_TEST(EstimatorConformance, NeesMonteCarloAverageInsideTheChiSquareBand) {
  using F = TypeParam;
  using T = Traits<F>;
  const FilterConfig cfg = filter_config();
  const Rig rig = verging_rig(true);
  const int N = T::kNeesRuns;
  ScenarioOptions o;
  o.duration = T::kNeesDuration;
  const Mat15 P0 = diag_cov(0.005, 0.02, 1.0 * M_PI / 180.0, 0.05, 0.005, T::kHalfAngle);
  std::vector<double> sum;
  for (int run = 0; run < N; ++run) {
    const ScenarioData d = make_scenario(rig, cfg, o, T::kNeesScenarioSeed + static_cast<std::uint64_t>(run));
    std::mt19937_64 g(T::kNeesErrorSeed + static_cast<std::uint64_t>(run));
    F f(rig, cfg);
    f.initialize(F::inject(d.truth0, sample(P0, g)), P0, 0.0);
    if (sum.empty()) sum.assign(d.frames.size(), 0.0);
    run_filter(f, d, [&](std::size_t j, const F& flt) {
      sum[j] += nees(flt.error(d.frames[j].truth), flt.covariance());
    });
  }
  const double lo = chi2_quantile_wh(15.0 * N, -kZ95) / N, hi = chi2_quantile_wh(15.0 * N, kZ95) / N;
  int inside = 0;
  double mean = 0.0;
  for (double s : sum) {
    const double avg = s / N;
    inside += (avg >= lo && avg <= hi);
    mean += avg;
  }
  mean /= static_cast<double>(sum.size());
  const double frac = static_cast<double>(inside) / static_cast<double>(sum.size());
  std::printf("[ nees ] %s: %d runs, mean %.2f (15 expected), %.0f %% of frames in [%.2f, %.2f]\n", T::kName, N,
              mean, 100.0 * frac, lo, hi);
  EXPECT_GE(frac, T::kNeesInside) << "band [" << lo << ", " << hi << "], mean " << mean;
  EXPECT_NEAR(mean, 15.0, T::kNeesMeanTol);
}

}  // namespace
}  // namespace test_estimator_conformance
}  // namespace oitrack
