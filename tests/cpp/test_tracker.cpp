// Tests of the tracker (timing, history, initialisation, gating, coasting,
// divergence), the association of unlabeled blobs, and the optical-only
// baseline. Data: the simulator (sim/scenario.hpp) at the paper's rates.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <memory>
#include <numeric>
#include <random>
#include <string>
#include <vector>

#include "fixtures.hpp"
#include "tracker_runs.hpp"
#include "oitrack/filter/association.hpp"
#include "oitrack/filter/attitude_drift.hpp"
#include "oitrack/filter/batch_nis.hpp"
#include "oitrack/filter/blob_noise.hpp"
#include "oitrack/filter/optical_only.hpp"
#include "oitrack/filter/replay.hpp"
#include "oitrack/filter/riekf.hpp"
#include "oitrack/filter/tracker.hpp"
#include "oitrack/io/frame_measurements.hpp"
#include "oitrack/io/wire_decoder.hpp"
#include "oitrack/io/wire_encoder.hpp"
#include "oitrack/optical/tool_design.hpp"
#include "oitrack/sim/scenario.hpp"

namespace test_tracker {  // one namespace per test file: the files also build as one unity translation unit

namespace {

using namespace oitrack;
using fixtures::equilateral_rig;
using fixtures::rail;
using fixtures::run;
using fixtures::run_frames;
using fixtures::frames_of;
using fixtures::truth_index;
using fixtures::TrackRun;

constexpr double kRad2Deg = 180.0 / 3.14159265358979323846;

double pos_rmse(const TrackRun& r, const sim::ScenarioOutput& sc, double t_from) {
  double s = 0.0;
  int n = 0;
  for (std::size_t k = 0; k < r.est.size(); ++k) {
    if (r.est[k].t - sc.t_start < t_from || r.idx[k] >= sc.t.size()) continue;
    s += (r.est[k].p - sc.p[r.idx[k]]).squaredNorm();
    ++n;
  }
  return n ? std::sqrt(s / n) : std::nan("");
}

double ori_rmse_deg(const TrackRun& r, const sim::ScenarioOutput& sc, double t_from) {
  double s = 0.0;
  int n = 0;
  for (std::size_t k = 0; k < r.est.size(); ++k) {
    if (r.est[k].t - sc.t_start < t_from || r.idx[k] >= sc.t.size()) continue;
    const double a = quat_distance(r.est[k].q, sc.q[r.idx[k]]);
    s += a * a;
    ++n;
  }
  return n ? std::sqrt(s / n) * kRad2Deg : std::nan("");
}

bool all_finite(const TrackRun& r) {
  for (const Estimate& e : r.est)
    if (!e.p.allFinite() || !e.v.allFinite() || !e.q.coeffs().allFinite() || !e.P_diag.allFinite() ||
        !e.ba.allFinite() || !e.bw.allFinite())
      return false;
  return true;
}

// A fixed test pose facing the cameras at 0.9 m.
NavState test_pose() {
  NavState x;
  x.p = Vec3(-0.05, 0.01, 0.9);
  x.q = (sim::facing_cameras() * Quat(Eigen::AngleAxisd(0.2, Vec3(0.3, 1.0, 0.2).normalized()))).normalized();
  return x;
}

Mat15 small_P(double sp = 1e-3, double sq = 2e-3) {
  Mat15 P = Mat15::Identity() * 1e-4;
  P.block<3, 3>(kP, kP) = Mat3::Identity() * sp * sp;
  P.block<3, 3>(kQ, kQ) = Mat3::Identity() * sq * sq;
  return P;
}

/// Predicted blobs of all markers in all cameras for the estimator's state.
BlobSet predicted_blobs(const Estimator& est, const Rig& rig, double t, Vec2 offset = Vec2::Zero()) {
  BlobSet b;
  b.t = t;
  for (int c = 0; c < rig.n_cameras(); ++c)
    for (int i = 0; i < rig.n_markers(); ++i) {
      Vec2 y;
      if (est.predict_observation(i, c, &y, nullptr)) b.push(c, y + offset);
    }
  return b;
}

}  // namespace

// ---------------------------------------------------------------------------
// Association
// ---------------------------------------------------------------------------

TEST(Association, ChiSquareQuantiles) {
  EXPECT_NEAR(chi2_quantile(2, 0.999), 13.8155, 1e-3);
  EXPECT_NEAR(chi2_quantile(2, 0.95), 5.9915, 1e-3);
  EXPECT_NEAR(chi2_quantile(1, 0.999), 10.827566, 1e-5);
  EXPECT_NEAR(chi2_quantile(6, 0.999), 22.457744, 1e-5);
  EXPECT_NEAR(chi2_quantile(12, 0.999), 32.909490, 1e-5);
  EXPECT_NEAR(chi2_quantile(300, 0.975), 349.874469, 1e-4);
  EXPECT_NEAR(chi2_quantile(300, 0.025), 253.912323, 1e-4);
  EXPECT_NEAR(gamma_p(3.0, 2.5), 0.4561868841, 1e-9);
}

TEST(Association, AssignsShuffledBlobsAndRejectsSpurious) {
  const Rig rig = sim::default_rig();
  OpticalOnly est(rig, FilterConfig::from_rig(rig));
  est.initialize(test_pose(), small_P(), 0.0);
  BlobSet truth = predicted_blobs(est, rig, 0.0);
  ASSERT_EQ(truth.n, 6);
  // Reverse the order, add noise-like offsets and two spurious blobs.
  BlobSet b;
  b.t = 0.0;
  b.push(0, Vec2(100.0, 120.0));
  for (int k = truth.n - 1; k >= 0; --k) b.push(truth.blobs[k].camera, truth.blobs[k].px + Vec2(0.3, -0.2));
  b.push(1, Vec2(900.0, 50.0));
  Associator a;
  const AssociationResult r = a.associate(est, rig, b, 0.5);
  ASSERT_EQ(r.n, 6);
  EXPECT_EQ(r.blobs_rejected, 2);
  EXPECT_FALSE(r.batch_rejected);
  for (int k = 0; k < r.n; ++k) {
    Vec2 y;
    ASSERT_TRUE(est.predict_observation(r.obs[k].marker, r.obs[k].camera, &y, nullptr));
    EXPECT_LT((r.obs[k].px - y).norm(), 1.0) << "marker " << r.obs[k].marker << " camera " << r.obs[k].camera;
  }
}

TEST(Association, DropsAmbiguousPairs) {
  const Rig rig = sim::default_rig();
  OpticalOnly est(rig, FilterConfig::from_rig(rig));
  est.initialize(test_pose(), small_P(), 0.0);
  BlobSet b = predicted_blobs(est, rig, 0.0);
  Vec2 y0;
  ASSERT_TRUE(est.predict_observation(0, 0, &y0, nullptr));
  b.push(0, y0 + Vec2(0.4, 0.3));  // a reflection right next to marker 0 in camera 0
  Associator a;
  const AssociationResult r = a.associate(est, rig, b, 0.5);
  EXPECT_EQ(r.n, 5);
  EXPECT_GE(r.ambiguous, 1);
  for (int k = 0; k < r.n; ++k) EXPECT_FALSE(r.obs[k].marker == 0 && r.obs[k].camera == 0);
}

TEST(Association, NearMissesAreTheBlobsJustOutsideTheGates) {
  // Marker 0's blob in camera 0 moved 4 px (σ of S ≈ 0.5 px: d² ≈ 60, outside
  // the gate, inside near_chi2), marker 1's in camera 1 moved 40 px (beyond
  // it), marker 2's in camera 0 hidden with a reflection 300 px away.
  const Rig rig = sim::default_rig();
  OpticalOnly est(rig, FilterConfig::from_rig(rig));
  est.initialize(test_pose(), small_P(1e-5, 1e-5), 0.0);
  BlobSet b;
  b.t = 0.0;
  for (int c = 0; c < rig.n_cameras(); ++c)
    for (int i = 0; i < rig.n_markers(); ++i) {
      Vec2 px;
      ASSERT_TRUE(est.predict_observation(i, c, &px, nullptr));
      if (i == 0 && c == 0) px += Vec2(4.0, 0.0);
      if (i == 1 && c == 1) px += Vec2(0.0, 40.0);
      if (i == 2 && c == 0) px.x() += px.x() < 500 ? 300.0 : -300.0;
      b.push(c, px);
    }
  Associator a;
  const AssociationResult r = a.associate(est, rig, b, 0.5);
  EXPECT_EQ(r.n, 3);
  EXPECT_EQ(r.near_missed, 1);
  EXPECT_DOUBLE_EQ(r.near_d2, 2.0 * a.options().gate_chi2);  // d² ≈ 60, counted at 2·gate
}

TEST(Association, BatchNisRejectsAConsistentOffset) {
  // Every blob 1.6 px off in the same direction: each passes the χ²(2) gate
  // (d² ≈ 10), together they do not.
  const Rig rig = sim::default_rig();
  OpticalOnly est(rig, FilterConfig::from_rig(rig));
  est.initialize(test_pose(), small_P(1e-5, 1e-5), 0.0);
  const BlobSet b = predicted_blobs(est, rig, 0.0, Vec2(1.6, 0.0));
  Associator a;
  const AssociationResult r = a.associate(est, rig, b, 0.5);
  EXPECT_EQ(r.assigned, 6);
  EXPECT_TRUE(r.batch_rejected);
  EXPECT_EQ(r.n, 0);
  EXPECT_EQ(r.blobs_rejected, 6);
}

TEST(Association, BatchNisMatchesDenseFormula) {
  const Rig rig = sim::default_rig();
  OpticalOnly est(rig, FilterConfig::from_rig(rig));
  Mat15 P = small_P(3e-3, 5e-3);
  P(kP, kQ + 1) = P(kQ + 1, kP) = 0.3 * 3e-3 * 5e-3;
  est.initialize(test_pose(), P, 0.0);
  std::vector<Mat2x15> H;
  std::vector<Vec2> nu;
  for (int c = 0; c < 2; ++c)
    for (int i = 0; i < 3; ++i) {
      Vec2 y;
      Mat2x15 h;
      ASSERT_TRUE(est.predict_observation(i, c, &y, &h));
      H.push_back(h);
      nu.push_back(Vec2(0.3 * (i + 1), -0.2 * (c + 1)));
    }
  const int n = static_cast<int>(H.size());
  Eigen::MatrixXd Hs(2 * n, 15);
  Eigen::VectorXd v(2 * n);
  for (int k = 0; k < n; ++k) {
    Hs.middleRows<2>(2 * k) = H[k];
    v.segment<2>(2 * k) = nu[k];
  }
  const Eigen::MatrixXd S = Hs * P * Hs.transpose() + 0.25 * Eigen::MatrixXd::Identity(2 * n, 2 * n);
  const double dense = v.dot(S.ldlt().solve(v));
  const double fast = batch_nis(P, 0.25, n, [&](int k, Mat2x15* h, Vec2* e) {
    *h = H[k];
    *e = nu[k];
  });
  EXPECT_NEAR(fast, dense, 1e-8 * dense);
  const double info = batch_nis_information(covariance_sqrt(P), 0.25, n, [&](int k, Mat2x15* h, Vec2* e) {
    *h = H[k];
    *e = nu[k];
  });
  EXPECT_NEAR(info, dense, 1e-8 * dense);
  // Rows touching the velocity block take the information form; same value.
  Mat2x15 hv = H[0];
  hv(0, kV + 1) = 40.0;
  Hs.middleRows<2>(0) = hv;
  const Eigen::MatrixXd Sv = Hs * P * Hs.transpose() + 0.25 * Eigen::MatrixXd::Identity(2 * n, 2 * n);
  const double dense_v = v.dot(Sv.ldlt().solve(v));
  const double fast_v = batch_nis(P, 0.25, n, [&](int k, Mat2x15* h, Vec2* e) {
    *h = k == 0 ? hv : H[k];
    *e = nu[k];
  });
  EXPECT_NEAR(fast_v, dense_v, 1e-8 * dense_v);
  EXPECT_GT(std::abs(dense_v - dense), 1e-6 * dense);  // the velocity term matters here
  // The per-pair innovation covariance, on both paths.
  for (const Mat2x15& h : {H[1], hv}) {
    const Mat2 ref = h * P * h.transpose();
    EXPECT_LT((innovation_covariance(h, P) - ref).cwiseAbs().maxCoeff(), 1e-12 * ref.cwiseAbs().maxCoeff());
  }
}

template <int D>
void expect_scale_score_is_dense(std::mt19937_64& g) {
  // a = hᵀS⁻¹ν and I = hᵀS⁻¹h, S = HPHᵀ + σ²I, without the 2n×2n matrix.
  std::normal_distribution<double> N(0.0, 1.0);
  using MatD = Eigen::Matrix<double, D, D>;
  MatD A;
  for (int j = 0; j < D; ++j)
    for (int i = 0; i < D; ++i) A(i, j) = N(g);
  const MatD P = 1e-4 * (A * A.transpose() + MatD::Identity());
  const int n = 5;
  Eigen::MatrixXd H(2 * n, D);
  Eigen::VectorXd nu(2 * n), h(2 * n);
  for (int i = 0; i < 2 * n; ++i) {
    for (int j = 0; j < D; ++j) H(i, j) = 300.0 * N(g);
    nu[i] = N(g);
    h[i] = 50.0 * N(g);
  }
  const double s2 = 0.36;
  const Eigen::MatrixXd S = H * P * H.transpose() + s2 * Eigen::MatrixXd::Identity(2 * n, 2 * n);
  const double a = h.dot(S.ldlt().solve(nu)), info = h.dot(S.ldlt().solve(h));
  const ScaleScore s = scale_score<D>(covariance_sqrt(P), s2, n, [&](int k, Eigen::Matrix<double, 2, D>* Hk, Vec2* v, Vec2* hk) {
    *Hk = H.middleRows<2>(2 * k);
    *v = nu.segment<2>(2 * k);
    *hk = h.segment<2>(2 * k);
  });
  EXPECT_NEAR(s.a, a, 1e-7 * std::abs(info));
  EXPECT_NEAR(s.info, info, 1e-7 * info);
}

TEST(Association, ScaleScoreMatchesDenseFormula) {
  std::mt19937_64 g(17);
  for (int rep = 0; rep < 3; ++rep) {
    expect_scale_score_is_dense<kErrDim>(g);
    expect_scale_score_is_dense<kAugDim>(g);
  }
}

TEST(Association, ScaleScoreMeasuresAToolScaledAgainstTheRig) {
  // The blobs of a tool 1 % larger than the rig's layout (about its markers'
  // centroid), at the predicted pose: the score's estimate a / I is that 1 %.
  // The rig's own tool: 0.
  const Rig rig = sim::default_rig();
  Rig larger = rig;
  const Vec3 c = rig.marker_centroid();
  for (Vec3& m : larger.markers) m = c + 1.01 * (m - c);
  OpticalOnly est(rig, FilterConfig::from_rig(rig)), big(larger, FilterConfig::from_rig(larger));
  est.initialize(test_pose(), small_P(1e-5, 1e-5), 0.0);
  big.initialize(test_pose(), small_P(1e-5, 1e-5), 0.0);
  Associator a;
  const AssociationResult r = a.associate(est, rig, predicted_blobs(big, larger, 0.0), 0.5);
  ASSERT_EQ(r.n, 6);
  EXPECT_NEAR(r.scale.a / r.scale.info, 0.01, 5e-4);
  const AssociationResult same = a.associate(est, rig, predicted_blobs(est, rig, 0.0), 0.5);
  ASSERT_EQ(same.n, 6);
  EXPECT_NEAR(same.scale.a / same.scale.info, 0.0, 1e-9);
  EXPECT_NEAR(same.scale.info, r.scale.info, 1e-9 * r.scale.info);
}

TEST(MarkerScale, ForgettingWeighsTheFramesAndZIsUnitNormalUnderTheModel) {
  // Frames a_k ~ N(0, I_k) (the model): z = A/√V over many runs has unit
  // variance, in both memories; the estimate of equal frames is a / I
  // whatever their ages.
  MarkerScale m;
  for (int k = 0; k < 50; ++k) m.push(ScaleScore{2.0, 400.0}, 0.04 * k, 5.0);
  EXPECT_NEAR(m.slow.estimate(), 2.0 / 400.0, 1e-15);
  EXPECT_NEAR(m.fast.estimate(), 2.0 / 400.0, 1e-15);
  const double f = std::exp(-0.04 / 5.0);
  double I = 0.0, V = 0.0;
  for (int k = 0; k < 50; ++k) {
    I = f * I + 400.0;
    V = f * f * V + 400.0;
  }
  EXPECT_NEAR(m.slow.sigma(), std::sqrt(V) / I, 1e-12);
  EXPECT_GT(m.fast.sigma(), 1.2 * m.slow.sigma());  // the short memory: fewer frames
  std::mt19937_64 g(3);
  std::normal_distribution<double> N(0.0, 1.0);
  std::uniform_real_distribution<double> U(1e3, 1e5);
  double slow2 = 0.0, fast2 = 0.0;
  const int runs = 2000;
  for (int r = 0; r < runs; ++r) {
    MarkerScale s;
    for (int k = 0; k < 300; ++k) {
      const double info = U(g);
      s.push(ScaleScore{std::sqrt(info) * N(g), info}, 0.04 * k, 5.0);
    }
    slow2 += s.slow.z() * s.slow.z();
    fast2 += s.fast.z() * s.fast.z();
  }
  EXPECT_NEAR(slow2 / runs, 1.0, 0.1);  // 2000 draws of χ²(1): σ of the mean 0.032
  EXPECT_NEAR(fast2 / runs, 1.0, 0.1);
  // A frame without information changes nothing.
  const MarkerScale before = m;
  m.push(ScaleScore{}, 10.0, 5.0);
  EXPECT_EQ(m.slow.A, before.slow.A);
  EXPECT_EQ(m.t, before.t);
}

TEST(AttitudeDrift, IsChiSquareForAConsistentFiltersCorrectionsAndFailsOnAPull) {
  // Corrections at 25 Hz drawn from their own covariance ΔP (what a
  // consistent filter's are): d² is χ²(3). A pull of 0.6 of their σ per
  // frame, always the same way, fails it within a few seconds (at steady
  // state d² ≈ (0.6 τ/Δt)² / (τ/2Δt) ≈ 54; a pull below ≈ 0.45 σ passes).
  std::mt19937_64 g(12);
  std::normal_distribution<double> n01;
  Mat3 L;
  L << 2e-3, 0.0, 0.0, 5e-4, 1e-3, 0.0, -3e-4, 2e-4, 4e-4;  // ΔP = LLᵀ, rad²
  const Mat3 dP = L * L.transpose();
  auto draw = [&] { return Vec3(L * Vec3(n01(g), n01(g), n01(g))); };
  const double in = chi2_quantile(3, 0.99999);
  AttitudeDrift d;
  double sum = 0.0;
  int n = 0, beyond = 0;
  for (int k = 0; k < 20000; ++k) {
    d.push(draw(), dP, 0.04 * k);
    if (k < 250) continue;  // a few memories in
    const double d2 = d.d2();
    sum += d2;
    beyond += d2 > in;
    ++n;
  }
  EXPECT_NEAR(sum / n, 3.0, 0.25);
  EXPECT_EQ(beyond, 0);
  const Vec3 pull = 0.6 * L.col(0);
  int k = 0;
  for (; k < 500 && !(d.d2() > in); ++k) d.push(draw() + pull, dP, 800.0 + 0.04 * k);
  EXPECT_LT(k, 100) << "no failure within 4 s";
  d.clear();
  EXPECT_EQ(d.d2(), 0.0);
}

TEST(BlobNoise, MeasuresTheFactorLeavesOneAtOneAndFailsBeyondTheTolerance) {
  // Frames of 12 dof at 25 Hz whose innovations are k × the rig's noise:
  // taken with R = k2 ξy², their NIS is (k² / k2) χ²(12).
  std::mt19937_64 g(11);
  std::chi_squared_distribution<double> chi2(12.0);
  auto run = [&](BlobNoise* n, double k, int frames, double t0, double tol, int* at_one, int* excess) {
    for (int f = 0; f < frames; ++f) {
      n->push(k * k / n->k2 * chi2(g), 12, t0 + 0.04 * f, 10.0, tol);
      *at_one += n->k2 == 1.0 ? 1 : 0;
      *excess += n->excess ? 1 : 0;
    }
  };
  int one = 0, over = 0;
  BlobNoise right;
  run(&right, 1.0, 1500, 0.0, 1.5, &one, &over);
  EXPECT_GE(one, 1500 * 95 / 100);  // the deadband: the rig's figure stays
  EXPECT_EQ(over, 0);
  EXPECT_NEAR(right.measured(), 1.0, 0.05);

  BlobNoise noisy;  // 1.4 × the rig's figure: measured, within the tolerance
  one = over = 0;
  run(&noisy, 1.4, 750, 0.0, 1.5, &one, &over);
  EXPECT_LT(one, 10);  // within the first frames (kMinDof) only
  EXPECT_EQ(over, 0);
  EXPECT_NEAR(noisy.factor(), 1.4, 0.05);

  BlobNoise beyond;  // 2 ×: the factor at the tolerance, and the excess fails
  one = over = 0;
  run(&beyond, 2.0, 750, 0.0, 1.5, &one, &over);
  EXPECT_EQ(beyond.k2, 2.25);
  EXPECT_TRUE(beyond.excess);
  EXPECT_GT(over, 700);
  one = over = 0;  // the blobs as the rig says again: back within the memory's few τ
  run(&beyond, 1.0, 1500, 30.0, 1.5, &one, &over);
  EXPECT_FALSE(beyond.excess);
  EXPECT_EQ(beyond.k2, 1.0);
  EXPECT_LT(over, 500);  // 20 s of 60

  BlobNoise off;  // tolerance 1: the rig's figure as it is, the ten-frame test judges
  one = over = 0;
  run(&off, 2.0, 750, 0.0, 1.0, &one, &over);
  EXPECT_EQ(one, 750);
  EXPECT_EQ(over, 0);
  EXPECT_NEAR(off.measured(), 2.0, 0.1);
}

// ---------------------------------------------------------------------------
// OpticalOnly
// ---------------------------------------------------------------------------

TEST(OpticalOnly, FitsThePoseFromExactObservations) {
  const Rig rig = sim::default_rig();
  const NavState truth = test_pose();
  OpticalOnly ref(rig, FilterConfig::from_rig(rig));
  ref.initialize(truth, small_P(), 0.0);
  const BlobSet b = predicted_blobs(ref, rig, 0.0);
  std::vector<MarkerObs> obs;
  for (int k = 0; k < b.n; ++k) {
    // Label by nearest prediction (exact here).
    for (int i = 0; i < rig.n_markers(); ++i) {
      Vec2 y;
      if (ref.predict_observation(i, b.blobs[k].camera, &y, nullptr) && (y - b.blobs[k].px).norm() < 1e-9)
        obs.push_back(MarkerObs{i, b.blobs[k].camera, b.blobs[k].px});
    }
  }
  ASSERT_EQ(obs.size(), 6u);
  OpticalOnly est(rig, FilterConfig::from_rig(rig));
  NavState wrong = truth;
  wrong.p += Vec3(0.02, -0.01, 0.03);
  wrong.q = (quat_exp(Vec3(0.05, 0.0, 0.02)) * wrong.q).normalized();
  est.initialize(wrong, small_P(), 0.0);
  est.propagate(ImuSample{}, 0.04);
  const CorrectionResult r = est.correct(obs.data(), static_cast<int>(obs.size()));
  EXPECT_TRUE(r.applied);
  EXPECT_LT((est.state().p - truth.p).norm(), 1e-7);
  EXPECT_LT(quat_distance(est.state().q, truth.q), 1e-7);
  // The pose covariance is positive definite and small (sub-mm, sub-0.1°).
  const Mat15& P = est.covariance();
  EXPECT_GT((P.block<3, 3>(kP, kP).llt().matrixL().determinant()), 0.0);
  EXPECT_LT(std::sqrt(P.block<3, 3>(kP, kP).trace()), 5e-3);
  // Only one camera: no triangulation, no update.
  std::vector<MarkerObs> one;
  for (const MarkerObs& o : obs)
    if (o.camera == 0) one.push_back(o);
  const NavState before = est.state();
  EXPECT_FALSE(est.correct(one.data(), static_cast<int>(one.size())).applied);
  EXPECT_EQ(est.state().p, before.p);
}

TEST(OpticalOnly, PropagateOnlyAdvancesTime) {
  const Rig rig = sim::default_rig();
  OpticalOnly est(rig, FilterConfig::from_rig(rig));
  const NavState x = test_pose();
  est.initialize(x, small_P(), 1.0);
  ImuSample u;
  u.accel = Vec3(5.0, -3.0, 20.0);
  u.gyro = Vec3(1.0, 2.0, -1.0);
  est.propagate(u, 0.25);
  EXPECT_DOUBLE_EQ(est.time(), 1.25);
  EXPECT_EQ(est.state().p, x.p);
  EXPECT_EQ(est.state().q.coeffs(), x.q.coeffs());
}

TEST(OpticalOnly, ObservationJacobianMatchesNumeric) {
  // H = ∂ŷ/∂δe with δe = error(truth): perturb the estimate along each error
  // coordinate and compare.
  const Rig rig = sim::default_rig();
  const NavState truth = test_pose();
  const FilterConfig cfg = FilterConfig::from_rig(rig);
  OpticalOnly base(rig, cfg);
  base.initialize(truth, small_P(), 0.0);
  for (int c = 0; c < 2; ++c)
    for (int i = 0; i < 3; ++i) {
      Vec2 y0;
      Mat2x15 H;
      ASSERT_TRUE(base.predict_observation(i, c, &y0, &H));
      for (int k : {kP, kP + 1, kP + 2, kQ, kQ + 1, kQ + 2}) {
        const double h = 1e-6;
        NavState x = truth;
        Vec3 d = Vec3::Zero();
        d[k % 3] = h;
        if (k < kV)
          x.p += d;
        else
          x.q = (rotvec_to_quat(d) * truth.q).normalized();
        OpticalOnly pert(rig, cfg);
        pert.initialize(x, small_P(), 0.0);
        EXPECT_NEAR(pert.error(truth)[k], h, 1e-9);
        Vec2 y;
        ASSERT_TRUE(pert.predict_observation(i, c, &y, nullptr));
        const Vec2 num = (y - y0) / h;
        EXPECT_LT((num - H.col(k)).norm(), 1e-3 * (1.0 + H.col(k).norm())) << "col " << k;
      }
    }
}

// ---------------------------------------------------------------------------
// Tracker
// ---------------------------------------------------------------------------

TEST(Tracker, ErrorJacobianOfTheRiekf) {
  // The tracker maps P₀ into each estimator's error by J = ∂error/∂δ_std.
  // For the RIEKF: e_p = δp... δ = −θ/2, e_a = −R(q)δba.
  const Rig rig = sim::default_rig();
  Riekf f(rig, FilterConfig::from_rig(rig));
  NavState x = test_pose();
  x.ba = Vec3(0.1, -0.2, 0.05);
  f.initialize(x, Mat15::Identity(), 0.0);
  const Mat15 J = error_jacobian(f);
  const Mat3 R = x.q.toRotationMatrix();
  EXPECT_LT((J.block<3, 3>(kP, kP) + Mat3::Identity()).norm(), 1e-6);
  EXPECT_LT((J.block<3, 3>(kQ, kQ) + 0.5 * Mat3::Identity()).norm(), 1e-6);
  EXPECT_LT((J.block<3, 3>(kBA, kBA) + R).norm(), 1e-6);
}

TEST(Tracker, RailAccuracyRiekf) {
  const sim::ScenarioOutput sc = sim::run_scenario(rail(20.0));
  const TrackRun r = run(sc);
  ASSERT_TRUE(all_finite(r));
  ASSERT_FALSE(r.est.empty());
  EXPECT_TRUE(r.est.front().flags & kJustInitialised);
  const double ep = pos_rmse(r, sc, 3.0), eq = ori_rmse_deg(r, sc, 3.0);
  std::printf("[rail 20 s riekf] position RMSE %.3f mm, orientation RMSE %.4f deg; %s\n", ep * 1e3, eq,
              r.stats.summary().c_str());
  EXPECT_LT(ep, 1.5e-3);
  EXPECT_LT(eq, 0.3);
  EXPECT_EQ(r.stats.divergences, 0u);
  EXPECT_EQ(r.stats.reinitialisations, 0u);
  // A pose for every IMU frame after the initialisation.
  EXPECT_EQ(r.stats.poses, r.est.size());
  EXPECT_GE(r.est.size(), sc.t.size() - 10);
}

TEST(Tracker, RunsTheToolDesignCheckOnceAndTracksARigTheCheckCannotJudge) {
  const Rig tri = equilateral_rig();
  const Tracker t(tri);
  EXPECT_TRUE(t.tool_design_skipped().empty()) << t.tool_design_skipped();
  EXPECT_EQ(t.tool_design_warnings(), check_tool_design(tri, 0.0).warnings);
  bool said = false;
  for (const std::string& w : t.tool_design_warnings()) said |= w.find("3-fold symmetric") != std::string::npos;
  EXPECT_TRUE(said);

  // Camera 1 beside camera 0 looking the other way: no point ahead of both
  // for the check's noise figure. The check says why it did not run; the
  // tracker is built.
  Rig facing = sim::default_rig();
  facing.extrinsics[1].R = Eigen::AngleAxisd(M_PI, Vec3::UnitY()).toRotationMatrix();
  facing.extrinsics[1].T = Vec3(0.25, 0.0, 0.0);
  facing.validate("back-to-back cameras");
  EXPECT_THROW(check_tool_design(facing, 0.0), Error);
  std::unique_ptr<Tracker> f;
  ASSERT_NO_THROW(f = std::make_unique<Tracker>(facing));
  EXPECT_NE(f->tool_design_skipped().find("not seen by two"), std::string::npos) << f->tool_design_skipped();
  EXPECT_TRUE(f->tool_design_warnings().empty());
}

TEST(Tracker, EveryEstimatorKindTracks) {
  const sim::ScenarioOutput sc = sim::run_scenario(rail(10.0, 3));
  for (EstimatorKind k : {EstimatorKind::RIEKF, EstimatorKind::MEKF, EstimatorKind::IndirectEKF, EstimatorKind::OpticalOnly}) {
    TrackerOptions opt;
    opt.kind = k;
    const TrackRun r = run(sc, opt);
    ASSERT_TRUE(all_finite(r)) << to_string(k);
    ASSERT_GT(r.est.size(), sc.t.size() / 2) << to_string(k);
    const double ep = pos_rmse(r, sc, 3.0), eq = ori_rmse_deg(r, sc, 3.0);
    std::printf("[rail 10 s %s] position RMSE %.3f mm, orientation RMSE %.4f deg, corrections %llu\n", to_string(k),
                ep * 1e3, eq, static_cast<unsigned long long>(r.stats.corrections));
    EXPECT_LT(ep, k == EstimatorKind::OpticalOnly ? 0.02 : 0.005) << to_string(k);
    // Optical tracking's attitude from 3 markers 10 cm apart at 0.9 m is noisy (depth σ ≈ 2 mm).
    EXPECT_LT(eq, k == EstimatorKind::OpticalOnly ? 3.0 : 0.3) << to_string(k);
  }
}

TEST(Tracker, LateFramesGiveTheSameStateAsOnTimeFrames) {
  // Readout 0 (a CAMERA frame right after the IMU frame of its instant) and
  // 100 ms (after 25 newer IMU frames): the rewind re-propagates, so the
  // state once every frame is in is the same to rounding.
  sim::ScenarioConfig c = rail(8.0, 5);
  c.readout_delay = 0.0;
  const sim::ScenarioOutput on_time = sim::run_scenario(c);
  c.readout_delay = 0.1;
  const sim::ScenarioOutput late = sim::run_scenario(c);
  const TrackRun a = run(on_time), b = run(late);
  ASSERT_TRUE(all_finite(a) && all_finite(b));
  EXPECT_GT(b.stats.camera_late, 150u);
  EXPECT_EQ(b.stats.camera_too_old, 0u);
  EXPECT_GT(b.stats.repropagated_samples, 20u * b.stats.camera_late);
  EXPECT_LT((a.final_state.p - b.final_state.p).norm(), 1e-9);
  EXPECT_LT(quat_distance(a.final_state.q, b.final_state.q), 1e-9);
  EXPECT_LT((a.final_P - b.final_P).norm(), 1e-12);
  // Output at arrival time: the late stream's poses lack the last ≤ 100 ms
  // of camera data (IMU-only prediction over that time), yet stay close.
  const double ea = pos_rmse(a, on_time, 3.0), eb = pos_rmse(b, late, 3.0);
  std::printf("[late frames] RMSE on time %.3f mm, 100 ms late %.3f mm\n", ea * 1e3, eb * 1e3);
  EXPECT_LT(ea, 1.5e-3);
  EXPECT_LT(eb, 3.0e-3);
}

TEST(Tracker, PendingFrameBetweenImuSamplesEqualsLateFrame) {
  // Exposure between IMU samples (phase 1.3 ms) and a non-integer rate
  // ratio (250 / 30 Hz). Readout 1 ms: the frame arrives before the next IMU
  // frame and waits; readout 90 ms: it is late. Same state in the end.
  sim::ScenarioConfig c = rail(8.0, 7);
  c.camera_rate = 30.0;
  c.camera_phase = 0.0013;
  c.readout_delay = 0.001;
  const sim::ScenarioOutput early = sim::run_scenario(c);
  c.readout_delay = 0.09;
  const sim::ScenarioOutput late = sim::run_scenario(c);
  const TrackRun a = run(early), b = run(late);
  // With a 1 ms readout about half of the 240 exposures (placed by the
  // estimated time offset) have no IMU sample yet when they arrive: pending.
  EXPECT_GT(a.stats.camera_pending, 100u);
  EXPECT_EQ(a.stats.camera_pending + a.stats.camera_late, a.stats.camera);
  EXPECT_EQ(b.stats.camera_late, b.stats.camera);
  EXPECT_LT((a.final_state.p - b.final_state.p).norm(), 1e-9);
  EXPECT_LT(quat_distance(a.final_state.q, b.final_state.q), 1e-9);
  const double ea = pos_rmse(a, early, 3.0), qa = ori_rmse_deg(a, early, 3.0);
  std::printf("[30 Hz camera, phase 1.3 ms] position RMSE %.3f mm, orientation %.4f deg\n", ea * 1e3, qa);
  EXPECT_LT(ea, 1.5e-3);
  EXPECT_LT(qa, 0.3);
}

TEST(Tracker, OutputIsCausal) {
  // CAMERA frames sent 30 ms *before* their exposure time (impossible for a
  // device, a test of the pending buffer): no pose before t_c may change.
  // Without the online time offset, whose estimate at a frame's arrival
  // places it on the IMU clock (so with it the two runs differ slightly).
  sim::ScenarioConfig c = rail(6.0, 9);
  c.readout_delay = 0.0;
  const sim::ScenarioOutput sc = sim::run_scenario(c);
  std::vector<Frame> frames = frames_of(sc);
  std::vector<Frame> early;
  std::vector<std::pair<double, Frame>> keyed;
  for (const Frame& f : frames) keyed.emplace_back(f.type == FrameType::Camera ? f.t - 0.03 : f.t, f);
  std::stable_sort(keyed.begin(), keyed.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
  for (auto& kf : keyed) early.push_back(kf.second);
  TrackerOptions opt;
  opt.calib_time_offset = false;
  const TrackRun a = run_frames(sc, frames, opt), b = run_frames(sc, early, opt);
  // Index b's poses by time.
  std::size_t checked = 0;
  std::size_t ib = 0;
  for (std::size_t ia = 0; ia < a.est.size(); ++ia) {
    while (ib < b.est.size() && b.est[ib].t < a.est[ia].t) ++ib;
    if (ib >= b.est.size() || b.est[ib].t != a.est[ia].t) continue;
    // The last camera exposure at or before this pose: poses strictly before
    // the next exposure use the same data in both runs, except that in `a`
    // the frame at exactly t arrives after the pose.
    const double t = a.est[ia].t - sc.t_start;
    const double phase = std::fmod(t + 1e-9, 0.04);
    if (phase < 1e-6) continue;  // an exposure at exactly this IMU instant
    EXPECT_LT((a.est[ia].p - b.est[ib].p).norm(), 1e-12) << "t = " << t;
    ++checked;
  }
  EXPECT_GT(checked, 1000u);
  EXPECT_GT(b.stats.camera_pending, 100u);
}

TEST(Tracker, FramesBeyondTheHistoryAreCountedAndDropped) {
  const sim::ScenarioOutput sc = sim::run_scenario(rail(8.0, 11));
  std::vector<Frame> frames = frames_of(sc);
  // Deliver every 10th CAMERA frame 0.2 s late (beyond history_s = 0.15).
  std::vector<std::pair<double, Frame>> keyed;
  int cam = 0, moved = 0;
  for (const Frame& f : frames) {
    double key = f.t;
    if (f.type == FrameType::Camera && (cam++ % 10) == 5) {
      key += 0.2;
      ++moved;
    } else if (f.type == FrameType::Camera) {
      key += 0.012;
    }
    keyed.emplace_back(key, f);
  }
  std::stable_sort(keyed.begin(), keyed.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
  std::vector<Frame> reordered;
  for (auto& kf : keyed) reordered.push_back(kf.second);
  const TrackRun r = run_frames(sc, reordered, TrackerOptions{});
  EXPECT_EQ(static_cast<int>(r.stats.camera_too_old), moved);
  EXPECT_LT(pos_rmse(r, sc, 3.0), 1.5e-3);
  // A history shorter than the readout delay: nothing can be used.
  sim::ScenarioConfig c = rail(3.0, 11);
  c.readout_delay = 0.08;
  const sim::ScenarioOutput sc2 = sim::run_scenario(c);
  TrackerOptions opt;
  opt.history_s = 0.05;
  const TrackRun r2 = run(sc2, opt);
  EXPECT_TRUE(r2.est.empty());
  // All but the exposures in the last 50 ms, which arrive after the last IMU frame.
  EXPECT_GE(r2.stats.camera_too_old + 2, r2.stats.camera);
}

TEST(Tracker, CoastsThroughOcclusionAndReacquires) {
  sim::ScenarioConfig c = rail(16.0, 13);
  c.occlusions.push_back(sim::Occlusion{8.0, 11.0});  // all markers, all cameras
  const sim::ScenarioOutput sc = sim::run_scenario(c);
  const TrackRun r = run(sc);
  ASSERT_TRUE(all_finite(r));
  double max_sp_in = 0.0, max_err_after = 0.0, sp_before = 0.0;
  int coasting_in = 0, in = 0;
  for (std::size_t k = 0; k < r.est.size(); ++k) {
    const double t = r.est[k].t - sc.t_start;
    const double sp = std::sqrt(r.est[k].P_diag[0]);
    if (t > 7.5 && t < 8.0) sp_before = sp;
    if (t > 8.2 && t < 11.0) {
      ++in;
      coasting_in += (r.est[k].flags & kCoasting) ? 1 : 0;
      max_sp_in = std::max(max_sp_in, sp);
    }
    if (t > 11.5) max_err_after = std::max(max_err_after, (r.est[k].p - sc.p[r.idx[k]]).norm());
  }
  std::printf("[occlusion 3 s] position sigma before %.2f mm, max during %.1f mm; max error after 11.5 s %.2f mm; %s\n",
              sp_before * 1e3, max_sp_in * 1e3, max_err_after * 1e3, r.stats.summary().c_str());
  EXPECT_EQ(coasting_in, in);
  EXPECT_GT(max_sp_in, 5.0 * sp_before);
  EXPECT_LT(max_err_after, 5e-3);
  EXPECT_GT(r.stats.coasting_samples, 600u);
}

TEST(Tracker, EstimatesGravityAtRest) {
  sim::ScenarioConfig c = rail(12.0, 17);
  c.gravity_in_rig = false;
  const sim::ScenarioOutput sc = sim::run_scenario(c);
  ASSERT_FALSE(sc.rig.gravity.has_value());
  const TrackRun r = run(sc);
  ASSERT_FALSE(r.est.empty());
  EXPECT_TRUE(r.stats.gravity_estimated);
  const double t_init = r.est.front().t - sc.t_start;
  const double angle = std::acos(std::clamp(r.stats.gravity.normalized().dot(sc.gravity.normalized()), -1.0, 1.0));
  std::printf("[gravity at rest] first pose at %.3f s, gravity %.3f m/s^2, direction error %.3f deg, RMSE %.3f mm\n",
              t_init, r.stats.gravity.norm(), angle * kRad2Deg, pos_rmse(r, sc, 3.0) * 1e3);
  EXPECT_GE(t_init, 0.99);
  EXPECT_LT(t_init, 1.5);
  EXPECT_LT(angle * kRad2Deg, 5.0);  // the accelerometer bias (≤ 0.7 m/s²) is folded in
  EXPECT_LT(pos_rmse(r, sc, 3.0), 1.5e-3);
}

TEST(Tracker, HandheldWithHiddenMarkerAndSpuriousBlobsAssociatesCorrectly) {
  sim::ScenarioConfig c;
  c.kind = sim::ScenarioKind::Handheld;
  c.duration = 16.0;
  c.seed = 21;
  c.spurious_rate = 0.5;
  c.occlusions.push_back(sim::Occlusion{5.0, 8.0, 1u << 1, 0xFFFFFFFFu});  // marker 1 hidden
  c.occlusions.push_back(sim::Occlusion{10.0, 12.0, 1u << 2, 1u << 1});    // marker 2 hidden in camera 1
  const sim::ScenarioOutput sc = sim::run_scenario(c);
  const TrackRun r = run(sc, TrackerOptions{}, /*log=*/true);
  ASSERT_TRUE(all_finite(r));
  int wrong = 0, matched = 0;
  for (const AssociationRecord& a : r.assoc) {
    // The labelled observation with this camera and pixel in that frame (the
    // record's t is the exposure on the IMU's clock: the stamp less the online
    // time-offset estimate, within a few ms of it).
    auto it = std::lower_bound(sc.camera_t.begin(), sc.camera_t.end(), a.t);
    if (it == sc.camera_t.end() || (it != sc.camera_t.begin() && a.t - *(it - 1) < *it - a.t)) --it;
    ASSERT_LT(std::abs(*it - a.t), 0.01);
    const int frame = static_cast<int>(it - sc.camera_t.begin());
    bool found = false;
    for (const sim::LabelledObs& o : sc.observations)
      if (o.frame == frame && o.camera == a.camera && o.slot >= 0 && (o.px_meas - a.px).norm() < 1e-6) {
        found = true;
        ++matched;
        if (o.marker != a.marker) ++wrong;
        break;
      }
    EXPECT_TRUE(found);
  }
  const double ep = pos_rmse(r, sc, 3.0), eq = ori_rmse_deg(r, sc, 3.0);
  std::printf("[handheld, spurious, hidden] %d associations checked, %d wrong; RMSE %.3f mm, %.4f deg; %s\n", matched,
              wrong, ep * 1e3, eq, r.stats.summary().c_str());
  EXPECT_EQ(wrong, 0);
  EXPECT_GT(matched, 1500);
  EXPECT_GT(r.stats.blobs_rejected, 100u);
  EXPECT_LT(ep, 3.0e-3);
  EXPECT_LT(eq, 0.6);
}

TEST(Tracker, MonteCarloNeesOfTheRiekfIsConsistent) {
  // N runs of a hand-held motion, NEES = δeᵀP⁻¹δe with Estimator::error(truth),
  // averaged over the runs per epoch (every 10th IMU sample after 3 s).
  const int N = 20;
  const double dur = 8.0;
  std::vector<double> sum;
  for (int run_i = 0; run_i < N; ++run_i) {
    sim::ScenarioConfig c;
    c.kind = sim::ScenarioKind::Handheld;
    c.duration = dur;
    c.seed = 100 + static_cast<std::uint64_t>(run_i);
    // The simulated IMU has no scale-factor or misalignment error: the rig
    // says so, or the filter's motion-dependent noise (sized for a real
    // MEMS IMU) makes it conservative and NEES cannot test consistency.
    Rig rig = sim::default_rig();
    rig.imu.gyro_sensitivity_error = rig.imu.accel_sensitivity_error = 0.0;
    c.rig = rig;
    const sim::ScenarioOutput sc = sim::run_scenario(c);
    Tracker tr(sc.rig, TrackerOptions{});
    const std::vector<Frame> frames = frames_of(sc);
    Estimate e;
    std::size_t epoch = 0;
    for (const Frame& f : frames) {
      if (!tr.push(f, &e)) continue;
      const std::size_t i = truth_index(sc, e.t);
      if (i % 10 != 0 || e.t - sc.t_start < 3.0) continue;
      NavState truth;
      truth.p = sc.p[i];
      truth.v = sc.v[i];
      truth.q = sc.q[i];
      truth.ba = sc.accel_bias[i];
      truth.bw = sc.gyro_bias[i];
      const Vec15 d = tr.estimator().error(truth);
      const double nees = d.dot(tr.estimator().covariance().ldlt().solve(d));
      if (sum.size() <= epoch) sum.push_back(0.0);
      sum[epoch++] += nees;
    }
  }
  const double lo = chi2_quantile(15 * N, 0.025) / N, hi = chi2_quantile(15 * N, 0.975) / N;
  int inside = 0;
  double mean = 0.0;
  for (double s : sum) {
    const double a = s / N;
    mean += a;
    inside += (a >= lo && a <= hi) ? 1 : 0;
  }
  mean /= static_cast<double>(sum.size());
  const double frac = static_cast<double>(inside) / static_cast<double>(sum.size());
  std::printf("[NEES, %d runs] mean averaged NEES %.2f (15 expected), band [%.2f, %.2f], %.0f%% of %zu epochs inside\n",
              N, mean, lo, hi, 100.0 * frac, sum.size());
  EXPECT_GT(mean, lo);
  EXPECT_LT(mean, hi);
  EXPECT_GT(frac, 0.8);
}

TEST(Tracker, BiasesConverge) {
  const sim::ScenarioOutput sc = sim::run_scenario(rail(40.0, 23));
  const TrackRun r = run(sc);
  ASSERT_FALSE(r.est.empty());
  const Estimate& last = r.est.back();
  const std::size_t i = r.idx.back();
  const double e_ba = (last.ba - sc.accel_bias[i]).norm(), e_bw = (last.bw - sc.gyro_bias[i]).norm();
  std::printf("[biases after 40 s] accel bias error %.4f m/s^2 (true |b| %.3f), gyro bias error %.4f deg/s (true |b| %.3f)\n",
              e_ba, sc.accel_bias[i].norm(), e_bw * kRad2Deg, sc.gyro_bias[i].norm() * kRad2Deg);
  EXPECT_LT(e_ba, 0.05);
  EXPECT_LT(e_bw * kRad2Deg, 0.1);
}

TEST(Tracker, RecoversFromAnImuFault) {
  // 0.3 s of saturated gyro and accelerometer counts in the middle of a run:
  // the estimate must stay finite, the filter detect the divergence (or lose
  // the track) and re-initialise, and track again afterwards.
  const sim::ScenarioOutput sc = sim::run_scenario(rail(14.0, 29));
  std::vector<Frame> frames = frames_of(sc);
  for (Frame& f : frames) {
    const double t = f.t - sc.t_start;
    if (f.type == FrameType::Imu && t > 6.0 && t < 6.3) {
      f.imu.gyro = {32767, -32767, 32767};
      f.imu.accel = {32767, 32767, -32767};
    }
  }
  const TrackRun r = run_frames(sc, frames, TrackerOptions{});
  ASSERT_TRUE(all_finite(r));
  double max_err_after = 0.0;
  for (std::size_t k = 0; k < r.est.size(); ++k)
    if (r.est[k].t - sc.t_start > 8.0) max_err_after = std::max(max_err_after, (r.est[k].p - sc.p[r.idx[k]]).norm());
  std::printf("[IMU fault] %s; max error after 8 s %.2f mm\n", r.stats.summary().c_str(), max_err_after * 1e3);
  EXPECT_GE(r.stats.reinitialisations + r.stats.reacquisitions, 1u);
  EXPECT_LT(max_err_after, 5e-3);
}

TEST(Tracker, AnAttitudeTheGyroLostOnlyDelaysTheReinitialisation) {
  // While every marker is hidden (6–7 s) the gyro x axis reads 1 rad/s too
  // much for 0.2 s: the kept attitude is 11.5° off, far beyond its σ.
  // The identified poses after the occlusion contradict it; they are refused
  // for attitude_veto_s (what a wrong labeling would need), then the blobs
  // win. No pose on the wrong attitude is OK meanwhile.
  sim::ScenarioConfig c = rail(12.0, 37);
  c.occlusions.push_back(sim::Occlusion{6.0, 7.0});
  const sim::ScenarioOutput sc = sim::run_scenario(c);
  std::vector<Frame> frames = frames_of(sc);
  const int counts = static_cast<int>(std::lround(1.0 / sc.rig.imu.gyro_scale));
  for (Frame& f : frames) {
    const double t = f.t - sc.t_start;
    if (f.type == FrameType::Imu && t > 6.2 && t < 6.4) f.imu.gyro[0] = static_cast<std::int16_t>(f.imu.gyro[0] + counts);
  }
  for (double veto : {0.0, 1.0}) {
    TrackerOptions opt;
    opt.attitude_veto_s = veto;
    const TrackRun r = run_frames(sc, frames, opt);
    ASSERT_TRUE(all_finite(r));
    double worst_ok_deg = 0.0, first_ok_after = -1.0, max_err_late = 0.0;
    for (std::size_t k = 0; k < r.est.size(); ++k) {
      const double t = r.est[k].t - sc.t_start;
      const double deg = 2.0 * std::acos(std::min(1.0, std::abs(r.est[k].q.dot(sc.q[r.idx[k]])))) * kRad2Deg;
      if (r.est[k].status == PoseStatus::Ok) {
        worst_ok_deg = std::max(worst_ok_deg, deg);
        if (t > 7.0 && first_ok_after < 0.0) first_ok_after = t - 7.0;
      }
      if (t > 10.0) max_err_late = std::max(max_err_late, (r.est[k].p - sc.p[r.idx[k]]).norm());
    }
    std::printf("[gyro wrong while hidden, veto %.1f s] first OK %.2f s after the markers return, worst OK %.2f deg, "
                "max error after 10 s %.2f mm; %s\n",
                veto, first_ok_after, worst_ok_deg, max_err_late * 1e3, r.stats.summary().c_str());
    EXPECT_LT(worst_ok_deg, 1.0);
    EXPECT_GT(first_ok_after, veto);
    EXPECT_LT(first_ok_after, veto + 1.5);
    EXPECT_LT(max_err_late, 3e-3);
    if (veto > 0.0) EXPECT_GE(r.stats.attitude_vetoes, 10u);
    else EXPECT_EQ(r.stats.attitude_vetoes, 0u);
  }
}

TEST(Tracker, RejectsBadImuSamples) {
  const Rig rig = sim::default_rig();
  Tracker tr(rig);
  Estimate e;
  ImuSample u;
  u.t = 1.0;
  u.accel = Vec3(0, -9.81, 0);
  EXPECT_FALSE(tr.push_imu(u, &e));  // not initialised
  ImuSample bad = u;
  bad.t = 1.004;
  bad.gyro.x() = std::nan("");
  EXPECT_FALSE(tr.push_imu(bad, &e));
  ImuSample old = u;
  old.t = 0.9;
  EXPECT_FALSE(tr.push_imu(old, &e));
  EXPECT_EQ(tr.stats().imu_invalid, 1u);
  EXPECT_EQ(tr.stats().imu_out_of_order, 1u);
  EXPECT_FALSE(tr.initialized());
}

TEST(Tracker, ReplayMatchesTheTracker) {
  const sim::ScenarioOutput sc = sim::run_scenario(rail(5.0, 31));
  const TrackRun r = run(sc);
  const ReplayResult rr = replay(sc.rig, sc.stream.data(), sc.stream.size(), TrackerOptions{});
  ASSERT_EQ(rr.n, r.est.size());
  for (std::size_t k = 0; k < rr.n; k += 97) {
    EXPECT_EQ(rr.t[k], r.est[k].t);
    EXPECT_EQ(rr.p[3 * k + 1], r.est[k].p.y());
    EXPECT_EQ(rr.q[4 * k + 3], positive_w(r.est[k].q).w());  // replay hands out qw >= 0
    EXPECT_EQ(rr.flags[k], r.est[k].flags);
  }
  EXPECT_EQ(rr.tracker.poses, rr.n);
  EXPECT_GT(rr.resolver_t.size(), 200u);
  EXPECT_EQ(rr.decoder.crc_errors, 0u);
}

// The filter-health log (filter_health.hpp): one record per camera frame
// processed while initialised, the kept pairs' innovations, and their
// consistency on a clean simulation.
TEST(FilterHealth, RecordsEveryFrameAndConsistentInnovations) {
  const sim::ScenarioOutput sc = sim::run_scenario(rail(20.0, 33));
  ReplayOptions ro;
  ro.record_health = true;
  ro.record_covariance = true;
  const ReplayResult rr = replay(sc.rig, sc.stream.data(), sc.stream.size(), TrackerOptions{}, ro);
  const FilterHealthLog& h = rr.health;
  // Every camera frame processed after the initialisation is logged once
  // (one still pending at the end of the stream may never be processed).
  const std::size_t processed = rr.tracker.camera - rr.tracker.init_attempts - rr.tracker.camera_too_old;
  ASSERT_LE(h.frames.size(), processed);
  ASSERT_GE(h.frames.size() + 1, processed);
  std::size_t applied = 0, pairs = 0;
  double nis = 0.0, dof = 0.0;
  for (std::size_t k = 0; k < h.frames.size(); ++k) {
    const CorrectionRecord& f = h.frames[k];
    if (k > 0) {
      EXPECT_GE(f.t, h.frames[k - 1].t - 0.2);  // arrival order, late frames within the history
    }
    if (f.outcome != FrameOutcome::Applied || f.source != CorrectionSource::Tracking) continue;
    ++applied;
    pairs += static_cast<std::size_t>(f.kept);
    EXPECT_EQ(f.dof, 2 * f.kept);
    ASSERT_TRUE(std::isfinite(f.nis));
    EXPECT_LE(f.nis, f.nis_threshold);  // an applied batch passed the test
    EXPECT_LE(f.kept, f.assigned);
    nis += f.nis;
    dof += f.dof;
  }
  EXPECT_GT(applied, 0.95 * static_cast<double>(h.frames.size()));
  EXPECT_EQ(h.innovations.size(), pairs);
  const double nis_per_dof = nis / dof;
  EXPECT_GT(nis_per_dof, 0.6);
  EXPECT_LT(nis_per_dof, 1.5);
  // Each pair's S and ν give the association's own Mahalanobis distance, and
  // the whitened innovations have unit variance.
  double w2 = 0.0;
  for (const InnovationRecord& in : h.innovations) {
    ASSERT_GE(in.frame, 0);
    ASSERT_LT(in.frame, static_cast<int>(h.frames.size()));
    EXPECT_NEAR(in.innovation.dot(in.S.ldlt().solve(in.innovation)), in.d2, 1e-9 * (1.0 + in.d2));
    EXPECT_GT(in.S.determinant(), 0.0);
    w2 += in.d2;
  }
  EXPECT_GT(w2 / (2.0 * static_cast<double>(pairs)), 0.6);
  EXPECT_LT(w2 / (2.0 * static_cast<double>(pairs)), 1.5);
  // The full covariance: symmetric, its diagonal the reported one.
  ASSERT_EQ(rr.P.size(), rr.n * 225);
  for (std::size_t k = 0; k < rr.n; k += 101) {
    const Eigen::Map<const Mat15> P(rr.P.data() + 225 * k);
    EXPECT_LT((P - P.transpose()).cwiseAbs().maxCoeff(), 1e-12 * P.cwiseAbs().maxCoeff());
    for (int i = 0; i < 15; ++i) EXPECT_DOUBLE_EQ(P(i, i), rr.P_diag[15 * k + static_cast<std::size_t>(i)]);
    EXPECT_EQ(P.llt().info(), Eigen::Success);
  }
}

// An over-confident pixel noise shows in the health log: NIS well above its
// degrees of freedom (the gates cut the tails) and batches the test rejects.
TEST(FilterHealth, OverconfidentPixelNoiseShowsInTheNis) {
  sim::ScenarioConfig c = rail(12.0, 35);
  c.pixel_noise = 1.0;
  const sim::ScenarioOutput sc = sim::run_scenario(c);
  TrackerOptions opt;
  opt.pixel_noise = 0.2;  // the filter believes 0.2 px; the blobs have 1 px
  ReplayOptions ro;
  ro.record_health = true;
  const ReplayResult rr = replay(sc.rig, sc.stream.data(), sc.stream.size(), opt, ro);
  double nis = 0.0, dof = 0.0;
  std::size_t rejected = 0;
  for (const CorrectionRecord& f : rr.health.frames) {
    if (f.outcome == FrameOutcome::BatchRejected) ++rejected;
    if (std::isfinite(f.nis) && f.dof > 0) {
      nis += f.nis;
      dof += f.dof;
    }
  }
  ASSERT_GT(dof, 0.0);
  EXPECT_GT(nis / dof, 2.0);
  EXPECT_GT(rejected, rr.health.frames.size() / 10);
  EXPECT_EQ(rejected, rr.tracker.batches_rejected);
}

// ---------------------------------------------------------------------------
// Pose status (tracker-cli.md "Pose status") and faults
// ---------------------------------------------------------------------------

namespace {

struct StatusCount {
  std::size_t ok = 0, coasting = 0, invalid = 0;
  std::size_t n() const { return ok + coasting + invalid; }
};

/// Counts statuses of the poses with t − t_start in [t0, t1), and the largest
/// error of an OK pose over the whole run (truth by idx).
StatusCount count_status(const TrackRun& r, const sim::ScenarioOutput& sc, double t0, double t1,
                         double* worst_ok = nullptr) {
  StatusCount c;
  double w = 0.0;
  for (std::size_t k = 0; k < r.est.size(); ++k) {
    const Estimate& e = r.est[k];
    if (e.status == PoseStatus::Ok && r.idx[k] < sc.t.size()) w = std::max(w, (e.p - sc.p[r.idx[k]]).norm());
    const double t = e.t - sc.t_start;
    if (t < t0 || t >= t1) continue;
    if (e.status == PoseStatus::Ok) ++c.ok;
    else if (e.status == PoseStatus::Coasting) ++c.coasting;
    else ++c.invalid;
  }
  if (worst_ok) *worst_ok = w;
  return c;
}

}  // namespace

TEST(PoseStatus, RailIsOkOnceConvergedAndInvalidBefore) {
  const sim::ScenarioOutput sc = sim::run_scenario(rail(20.0, 41));
  const TrackRun r = run(sc);
  ASSERT_FALSE(r.est.empty());
  // The first pose follows the initialisation: not verified yet.
  EXPECT_EQ(r.est.front().status, PoseStatus::Invalid);
  EXPECT_TRUE(r.est.front().reasons & status_reason::kInitialising);
  double worst = 0.0;
  const StatusCount c = count_status(r, sc, 2.0, 1e9, &worst);
  std::printf("[status rail] OK %zu COASTING %zu INVALID %zu after 2 s; worst OK pose %.2f mm\n", c.ok, c.coasting,
              c.invalid, worst * 1e3);
  EXPECT_GE(c.ok, c.n() * 99 / 100);
  EXPECT_LT(worst, 5e-3);
  EXPECT_EQ(r.stats.status_ok + r.stats.status_coasting + r.stats.status_invalid, r.stats.poses);
}

TEST(PoseStatus, ReadOutDelayUpToTheProtocolsWindowIsNoCoasting) {
  // A sensor read out up to 95 ms after the exposure (the protocol allows
  // 100): each frame is accepted within two camera periods of the last, so a
  // steady stream stays OK, counted from when the frames arrive; an
  // occlusion still coasts. The pose is then a longer prediction: the worst
  // OK pose grows with the delay, within the σ bound of an OK pose.
  for (double delay : {0.012, 0.045, 0.07, 0.095}) {
    sim::ScenarioConfig cfg = rail(12.0, 17);
    cfg.readout_delay = delay;
    cfg.occlusions.push_back(sim::Occlusion{8.0, 9.0});
    const sim::ScenarioOutput sc = sim::run_scenario(cfg);
    const TrackRun r = run(sc);
    double worst = 0.0;
    const StatusCount steady = count_status(r, sc, 3.0, 8.0, &worst);
    const StatusCount hidden = count_status(r, sc, 8.0 + delay + 0.09, 8.4);  // then beyond the coast limit
    std::printf("[status read-out %.0f ms] OK %zu/%zu in 3-8 s; hidden: COASTING %zu/%zu; worst OK %.2f mm\n",
                delay * 1e3, steady.ok, steady.n(), hidden.coasting, hidden.n(), worst * 1e3);
    EXPECT_EQ(steady.ok, steady.n()) << delay;
    EXPECT_EQ(hidden.coasting, hidden.n()) << delay;
    EXPECT_LT(worst, 7e-3) << delay;
  }
}

TEST(PoseStatus, OcclusionCoastsThenIsInvalidBeyondTheCoastLimit) {
  sim::ScenarioConfig cfg = rail(16.0, 13);
  cfg.occlusions.push_back(sim::Occlusion{8.0, 11.0});  // all markers, all cameras
  const sim::ScenarioOutput sc = sim::run_scenario(cfg);
  TrackerOptions opt;
  opt.coast_limit_s = 0.5;
  const TrackRun r = run(sc, opt);
  double worst = 0.0;
  const StatusCount before = count_status(r, sc, 7.0, 8.0, &worst);
  const StatusCount coast = count_status(r, sc, 8.15, 8.45);   // 2 camera periods < IMU-only < 0.5 s
  const StatusCount beyond = count_status(r, sc, 8.6, 11.0);   // beyond the limit
  const StatusCount after = count_status(r, sc, 12.0, 16.0);
  std::printf("[status occlusion] before %zu/%zu OK, coasting %zu/%zu, beyond %zu/%zu INVALID, after %zu/%zu OK\n",
              before.ok, before.n(), coast.coasting, coast.n(), beyond.invalid, beyond.n(), after.ok, after.n());
  EXPECT_EQ(before.ok, before.n());
  EXPECT_EQ(coast.coasting, coast.n());
  EXPECT_EQ(beyond.invalid, beyond.n());
  EXPECT_GE(after.ok, after.n() * 99 / 100);
  EXPECT_LT(worst, 5e-3);
}

TEST(PoseStatus, SaturatedImuIsInvalidAndNoOkPoseIsFarOff) {
  // 1 s of IMU counts at the int16 limits (a shock, or a sensor fault).
  const sim::ScenarioOutput sc = sim::run_scenario(rail(16.0, 29));
  std::vector<Frame> frames = frames_of(sc);
  for (Frame& f : frames) {
    const double t = f.t - sc.t_start;
    if (f.type == FrameType::Imu && t > 6.0 && t < 7.0) {
      f.imu.gyro = {32767, -32768, 32767};
      f.imu.accel = {32767, 32767, -32768};
    }
  }
  const TrackRun r = run_frames(sc, frames, TrackerOptions{});
  ASSERT_TRUE(all_finite(r));
  double worst = 0.0;
  const StatusCount during = count_status(r, sc, 6.01, 7.0, &worst);
  const StatusCount after = count_status(r, sc, 9.0, 16.0);
  double worst_pose = 0.0;  // held, not integrated from clipped counts
  for (std::size_t k = 0; k < r.est.size(); ++k) worst_pose = std::max(worst_pose, (r.est[k].p - sc.p[r.idx[k]]).norm());
  EXPECT_LT(worst_pose, 0.1);
  std::printf("[status saturation] during %zu/%zu INVALID, after %zu/%zu OK; worst OK %.2f mm, worst pose %.0f mm; %s\n",
              during.invalid, during.n(), after.ok, after.n(), worst * 1e3, worst_pose * 1e3,
              r.stats.summary().c_str());
  EXPECT_EQ(during.invalid, during.n());
  EXPECT_GE(after.ok, after.n() * 98 / 100);
  EXPECT_LT(worst, 5e-3);
  EXPECT_GE(r.stats.imu_saturated, 240u);
}

TEST(PoseStatus, RigRangeMarksFourteenBitSaturation) {
  Rig rig = sim::default_rig();
  rig.imu.gyro_range = 8191;  // ADIS16355: 14 bits
  Frame f;
  f.type = FrameType::Imu;
  f.imu.gyro = {8190, 0, 0};
  EXPECT_FALSE(to_imu_sample(f, rig.imu).saturated);
  f.imu.gyro = {0, -8192, 0};
  EXPECT_TRUE(to_imu_sample(f, rig.imu).saturated);
  f.imu.gyro = {0, 0, 0};
  f.imu.accel = {0, 0, 32767};
  EXPECT_TRUE(to_imu_sample(f, rig.imu).saturated);
}

/// Applies edit(blob, camera 0?) to every blob of the CAMERA frames with
/// t − t_start in [t0, t1] (two cameras).
template <class Edit>
void edit_blobs(std::vector<Frame>* frames, const sim::ScenarioOutput& sc, double t0, double t1, Edit&& edit) {
  for (Frame& f : *frames) {
    const double t = f.t - sc.t_start;
    if (f.type != FrameType::Camera || t < t0 || t > t1) continue;
    for (int s = 0; s < 2 * f.camera.slots; ++s) {
      RawBlob& b = f.camera.blobs[static_cast<std::size_t>(s)];
      if (!b.empty()) edit(b, s < f.camera.slots);
    }
  }
}

TEST(PoseStatus, BlobsNoRigidPoseExplainsAreRejectedNotADivergence) {
  // 1.5 s of blobs that no rigid pose explains (camera 0's shifted 40 px
  // down, camera 1's 40 px up: off the epipolar lines). They are not the
  // tool: rejected, so the IMU carries the pose, COASTING up to the coast
  // limit and INVALID beyond it (tracker-cli.md), never OK, and no
  // divergence is declared on them.
  const sim::ScenarioOutput sc = sim::run_scenario(rail(16.0, 5));
  std::vector<Frame> frames = frames_of(sc);
  edit_blobs(&frames, sc, 6.0, 7.5, [](RawBlob& b, bool camera0) {
    b.y = static_cast<std::uint16_t>(camera0 ? std::min(b.y + 40 * 16, 760 * 16) : std::max(b.y - 40 * 16, 16));
  });
  const TrackRun r = run_frames(sc, frames, TrackerOptions{});
  ASSERT_TRUE(all_finite(r));
  double worst_ok = 0.0;
  (void)count_status(r, sc, 0.0, 1e9, &worst_ok);
  const StatusCount coasting = count_status(r, sc, 6.1, 6.45);  // within the 0.5 s coast limit
  const StatusCount beyond = count_status(r, sc, 6.55, 7.5);
  const StatusCount after = count_status(r, sc, 10.0, 16.0);
  std::printf("[status rejected blobs] coasting %zu/%zu, beyond the limit invalid %zu/%zu; divergences %llu; "
              "worst OK pose %.2f mm; after %zu/%zu OK\n",
              coasting.coasting, coasting.n(), beyond.invalid, beyond.n(),
              static_cast<unsigned long long>(r.stats.divergences), worst_ok * 1e3, after.ok, after.n());
  EXPECT_EQ(coasting.coasting, coasting.n());
  EXPECT_EQ(beyond.invalid, beyond.n());
  EXPECT_EQ(count_status(r, sc, 6.1, 7.5).ok, 0u);  // OK up to two camera periods after the last accepted frame
  EXPECT_EQ(r.stats.divergences, 0u);
  EXPECT_LT(worst_ok, 5e-3);
  EXPECT_GE(after.ok, after.n() * 98 / 100);
}

TEST(PoseStatus, DivergenceHoldsTheLastGoodPose) {
  // 1.5 s of the tool's blobs 12 px noisy per coordinate (the rig says 0.5):
  // most fall just outside the gates (near misses, which fail the NIS window
  // with the few pairs inside), frame after frame nothing explains the blobs,
  // the tracker declares a divergence and must hold the last good pose; no
  // pose the pairs inside the gates pulled away is OK.
  const sim::ScenarioOutput sc = sim::run_scenario(rail(16.0, 5));
  std::vector<Frame> frames = frames_of(sc);
  std::mt19937_64 g(5);
  std::normal_distribution<double> n(0.0, 12.0 * 16.0);
  edit_blobs(&frames, sc, 6.0, 7.5, [&](RawBlob& b, bool) {
    const double dx = n(g);
    const double dy = n(g);
    b.x = static_cast<std::uint16_t>(std::clamp(b.x + dx, 16.0, 1000.0 * 16));
    b.y = static_cast<std::uint16_t>(std::clamp(b.y + dy, 16.0, 760.0 * 16));
  });
  const TrackRun r = run_frames(sc, frames, TrackerOptions{});
  ASSERT_TRUE(all_finite(r));
  double worst_ok = 0.0, worst = 0.0;
  (void)count_status(r, sc, 0.0, 1e9, &worst_ok);
  bool held = false;
  for (std::size_t k = 0; k < r.est.size(); ++k) {
    const Estimate& e = r.est[k];
    worst = std::max(worst, (e.p - sc.p[r.idx[k]]).norm());
    if (e.reasons & status_reason::kDiverged) {
      held = true;
      EXPECT_EQ(e.status, PoseStatus::Invalid);
      EXPECT_EQ(e.v.norm(), 0.0);
    }
  }
  const StatusCount after = count_status(r, sc, 10.0, 16.0);
  std::printf("[status divergence] divergences %llu; worst pose %.1f mm, worst OK pose %.2f mm; after %zu/%zu OK\n",
              static_cast<unsigned long long>(r.stats.divergences), worst * 1e3, worst_ok * 1e3, after.ok, after.n());
  EXPECT_TRUE(held);
  EXPECT_GE(r.stats.divergences, 1u);
  EXPECT_LT(worst, 0.3);  // held where it was last verified: the rail moves ≤ 0.3 m
  EXPECT_LT(worst_ok, 5e-3);
  EXPECT_GE(after.ok, after.n() * 98 / 100);
}

TEST(PoseStatus, AfterCoastingBeyondTheLimitTheFirstCorrectionIsVerifiedAgain) {
  // The sinusoid (fast) with every marker hidden for 0.7 s, beyond the coast
  // limit (0.5 s): the IMU alone carries the track centimetres off, and the
  // first frame back pulls it onto the blobs in one linearised jump. That
  // pose is not vouched for: OK again only after five fresh corrections.
  sim::ScenarioConfig c;
  c.kind = sim::ScenarioKind::Sinusoid;
  c.duration = 12.0;
  c.seed = 5;
  c.occlusions.push_back(sim::Occlusion{6.0, 6.7});
  const sim::ScenarioOutput sc = sim::run_scenario(c);
  const TrackRun r = run(sc);
  double worst_ok = 0.0, first_ok = 1e9, coasted = 0.0;
  (void)count_status(r, sc, 0.0, 1e9, &worst_ok);
  for (std::size_t k = 0; k < r.est.size(); ++k) {
    const double t = r.est[k].t - sc.t_start;
    if (t > 6.0 && t < 6.7) coasted = std::max(coasted, (r.est[k].p - sc.p[r.idx[k]]).norm());
    if (t >= 6.7 && r.est[k].status == PoseStatus::Ok) first_ok = std::min(first_ok, t);
  }
  const StatusCount after = count_status(r, sc, 7.5, 12.0);
  std::printf("[status after the coast limit] coasted up to %.1f mm; first OK pose %.3f s after the markers are back; "
              "worst OK pose %.2f mm; OK %zu/%zu from 7.5 s\n",
              coasted * 1e3, first_ok - 6.7, worst_ok * 1e3, after.ok, after.n());
  EXPECT_GT(coasted, 0.01);
  EXPECT_GE(first_ok - 6.7, 4 * 0.04);  // five corrections: the first frame back and four more
  EXPECT_LT(worst_ok, 5e-3);
  EXPECT_GE(after.ok, after.n() * 98 / 100);
}

TEST(PoseStatus, MarkersHiddenAmongReflectionsIsCoasting) {
  // All markers hidden for 0.4 s while reflections (three spurious blobs per
  // camera and frame on average) stay in view: the blobs do not form the
  // tool, so they are rejected and the pose coasts on the IMU (tracker-cli.md:
  // "markers hidden, out of view or rejected"), with no divergence, and is
  // OK again once the markers are back.
  sim::ScenarioConfig c = rail(12.0, 3);
  c.spurious_rate = 3.0;
  c.occlusions.push_back(sim::Occlusion{6.0, 6.4});
  const sim::ScenarioOutput sc = sim::run_scenario(c);
  const TrackRun r = run(sc);
  ASSERT_TRUE(all_finite(r));
  double worst_ok = 0.0, worst_hidden = 0.0;
  (void)count_status(r, sc, 0.0, 1e9, &worst_ok);
  for (std::size_t k = 0; k < r.est.size(); ++k) {
    const double t = r.est[k].t - sc.t_start;
    if (t > 6.0 && t < 6.4) worst_hidden = std::max(worst_hidden, (r.est[k].p - sc.p[r.idx[k]]).norm());
  }
  const StatusCount hidden = count_status(r, sc, 6.1, 6.4);
  const StatusCount after = count_status(r, sc, 7.0, 12.0);
  std::printf("[status hidden among reflections] coasting %zu/%zu, worst %.1f mm; divergences %llu; after %zu/%zu OK, "
              "worst OK pose %.2f mm\n",
              hidden.coasting, hidden.n(), worst_hidden * 1e3, static_cast<unsigned long long>(r.stats.divergences),
              after.ok, after.n(), worst_ok * 1e3);
  EXPECT_EQ(hidden.coasting, hidden.n());
  EXPECT_EQ(r.stats.divergences, 0u);
  EXPECT_LT(worst_hidden, 0.02);
  EXPECT_GE(after.ok, after.n() * 98 / 100);
  EXPECT_LT(worst_ok, 5e-3);
}

TEST(PoseStatus, ForwardClockJumpHoldsAndReinitialises) {
  // The device clock jumps 10 s forward at 6 s (IMU and cameras alike).
  const sim::ScenarioOutput sc = sim::run_scenario(rail(14.0, 7));
  std::vector<Frame> frames = frames_of(sc);
  const double jump = 10.0, at = sc.t_start + 6.0;
  for (Frame& f : frames)
    if (f.type != FrameType::Text && f.t >= at) f.t += jump;
  Tracker tr(sc.rig);
  Estimate e;
  double worst = 0.0, worst_ok = 0.0, t_prev = -1e300;
  std::size_t after = 0, after_ok = 0, jumped_invalid = 0;
  for (const Frame& f : frames) {
    if (!tr.push(f, &e)) continue;
    ASSERT_GT(e.t, t_prev);
    t_prev = e.t;
    const double t_dev = e.t >= at + jump ? e.t - jump : e.t;
    const double err = (e.p - sc.p[truth_index(sc, t_dev)]).norm();
    worst = std::max(worst, err);
    if (e.status == PoseStatus::Ok) worst_ok = std::max(worst_ok, err);
    if (e.reasons & status_reason::kClockJump) {
      ++jumped_invalid;
      EXPECT_EQ(e.status, PoseStatus::Invalid);
    }
    if (t_dev > at + 2.0) {
      ++after;
      after_ok += e.status == PoseStatus::Ok;
    }
  }
  std::printf("[status clock jump] %zu held poses; worst pose %.1f mm, worst OK %.2f mm; after %zu/%zu OK; %s\n",
              jumped_invalid, worst * 1e3, worst_ok * 1e3, after_ok, after, tr.stats().summary().c_str());
  EXPECT_EQ(tr.stats().clock_jumps, 1u);
  EXPECT_GE(jumped_invalid, 1u);
  EXPECT_LT(worst, 0.1);  // no pose metres off
  EXPECT_LT(worst_ok, 5e-3);
  EXPECT_GE(after_ok, after * 98 / 100);
}

TEST(PoseStatus, DeviceResetThirtySecondsInResumesTracking) {
  // Re-encode a rail run as a device that restarts 30 s in: clock and seq
  // start again at 0, banner first, 0.2 s of silence.
  const sim::ScenarioOutput sc = sim::run_scenario(rail(40.0, 11));
  const std::vector<Frame> frames = frames_of(sc);
  const double t_reset = sc.t_start + 30.0;
  WireWriter w;
  std::vector<double> t_orig;  // device time of the frames written, in order
  bool reset = false;
  for (const Frame& f : frames) {
    if (f.type == FrameType::Text) continue;
    if (!reset && f.t >= t_reset) {
      reset = true;
      w.seq.fill(0);
      w.text(1000, "oitrack-fw boot");
    }
    if (reset && f.t < t_reset + 0.2) continue;  // rebooting
    const double rel = reset ? f.t - t_reset : f.t - sc.t_start;
    const std::uint32_t t_us = static_cast<std::uint32_t>(std::llround(rel * 1e6)) + (reset ? 0u : 1000000u);
    if (f.type == FrameType::Imu) w.imu(t_us, f.imu);
    else if (f.type == FrameType::Camera) w.camera(t_us, f.camera);
    else continue;
    t_orig.push_back(f.t);
  }
  DecoderStats ds;
  const std::vector<Frame> got = decode_all(w.bytes.data(), w.bytes.size(), sc.rig.n_cameras(), &ds);
  EXPECT_EQ(ds.device_resets, 1u);
  EXPECT_EQ(ds.lost, 0u);
  Tracker tr(sc.rig);
  Estimate e;
  std::size_t i = 0, after = 0, after_ok = 0;
  double t_prev = -1e300, worst_ok = 0.0, se = 0.0, se_before = 0.0;
  std::size_t n_before = 0;
  double offset = 0.0;
  for (const Frame& f : got) {
    if (f.type == FrameType::Text) continue;
    const double t_dev = t_orig[i++];
    if (!tr.push(f, &e)) continue;
    offset = f.t - t_dev;  // host − original device time, constant per epoch
    ASSERT_GT(e.t, t_prev) << "output time must keep increasing";
    t_prev = e.t;
    const double err = (e.p - sc.p[truth_index(sc, e.t - offset)]).norm();
    if (e.status == PoseStatus::Ok) worst_ok = std::max(worst_ok, err);
    const double rel = t_dev - sc.t_start;
    if (rel > 32.2) {
      ++after;
      after_ok += e.status == PoseStatus::Ok;
      se += err * err;
    } else if (rel > 22.0 && rel < 30.0) {
      se_before += err * err;
      ++n_before;
    }
  }
  const double rmse_after = std::sqrt(se / static_cast<double>(after));
  const double rmse_before = std::sqrt(se_before / static_cast<double>(n_before));
  std::printf("[status device reset] after 2 s: %zu/%zu OK, RMSE %.3f mm (before the reset %.3f mm); worst OK %.2f mm\n",
              after_ok, after, rmse_after * 1e3, rmse_before * 1e3, worst_ok * 1e3);
  EXPECT_EQ(tr.stats().device_resets, 1u);
  EXPECT_GE(after_ok, after * 98 / 100);
  EXPECT_LT(rmse_after, std::max(1.5 * rmse_before, 1.2e-3));
  EXPECT_LT(worst_ok, 5e-3);
}

TEST(PoseStatus, NoPoseSaysWhyOnce) {
  // All markers hidden for the whole run: no pose, and one warning naming it.
  sim::ScenarioConfig cfg = rail(8.0, 3);
  cfg.occlusions.push_back(sim::Occlusion{0.0, 100.0});
  const sim::ScenarioOutput sc = sim::run_scenario(cfg);
  Tracker tr(sc.rig);
  Estimate e;
  int warnings = 0;
  std::string msg, w;
  for (const Frame& f : frames_of(sc)) {
    EXPECT_FALSE(tr.push(f, &e));
    while (tr.take_warning(&w)) {
      ++warnings;
      msg = w;
    }
  }
  std::printf("[no pose] %s\n[no pose] %s\n", msg.c_str(), tr.stats().summary().c_str());
  EXPECT_EQ(warnings, 1);
  EXPECT_NE(msg.find("fewer than two cameras"), std::string::npos) << msg;
  EXPECT_NE(tr.stats().summary().find("no pose: "), std::string::npos);
}

namespace {

sim::ScenarioConfig handheld_with_occlusions(std::uint64_t seed) {
  sim::ScenarioConfig c;
  c.kind = sim::ScenarioKind::Handheld;
  c.duration = 20.0;
  c.seed = seed;
  c.spurious_rate = 0.5;
  c.occlusions.push_back(sim::Occlusion{5.0, 8.0, 1u << 1, 0xFFFFFFFFu});  // marker 1 hidden
  c.occlusions.push_back(sim::Occlusion{10.0, 12.0, 1u << 2, 1u << 1});    // marker 2 hidden in camera 1
  c.occlusions.push_back(sim::Occlusion{14.0, 14.3});                     // everything, 0.3 s
  return c;
}

}  // namespace

TEST(PoseStatus, HandheldWithOcclusionsAndSpuriousBlobs) {
  const sim::ScenarioOutput sc = sim::run_scenario(handheld_with_occlusions(23));
  const TrackRun r = run(sc);
  double worst = 0.0;
  const StatusCount c = count_status(r, sc, 2.0, 1e9, &worst);
  std::printf("[status handheld] OK %zu COASTING %zu INVALID %zu after 2 s (%.1f %% OK); worst OK pose %.2f mm\n", c.ok,
              c.coasting, c.invalid, 100.0 * c.ok / c.n(), worst * 1e3);
  EXPECT_GE(c.ok * 100, c.n() * 97);
  EXPECT_LT(worst, 5e-3);
}

TEST(PoseStatus, DamagedStreamStaysTrustworthy) {
  // The hand-held stream through a bad serial link: flipped bytes, dropped
  // chunks, garbage with false syncs (A5 5A) inserted.
  const sim::ScenarioOutput sc = sim::run_scenario(handheld_with_occlusions(31));
  std::vector<std::uint8_t> bytes;
  bytes.reserve(sc.stream.size() + sc.stream.size() / 50);
  std::mt19937_64 g(77);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  std::size_t flips = 0, drops = 0, junk = 0;
  for (std::size_t i = 0; i < sc.stream.size(); ++i) {
    const double x = u01(g);
    if (x < 2e-4) {  // a dropped chunk
      i += 1 + static_cast<std::size_t>(u01(g) * 60);
      ++drops;
      continue;
    }
    std::uint8_t b = sc.stream[i];
    if (x < 6e-4) {
      b ^= static_cast<std::uint8_t>(1u << static_cast<unsigned>(u01(g) * 8));
      ++flips;
    }
    bytes.push_back(b);
    if (x > 1.0 - 2e-4) {  // garbage with a false sync and a plausible header
      const std::uint8_t fake[] = {0xA5, 0x5A, 0x01, 12, 0x10, 0x00, 0x20, 0x30};
      bytes.insert(bytes.end(), fake, fake + sizeof fake);
      for (int k = 0; k < 10; ++k) bytes.push_back(static_cast<std::uint8_t>(g()));
      ++junk;
    }
  }
  DecoderStats ds;
  const std::vector<Frame> frames = decode_all(bytes.data(), bytes.size(), sc.rig.n_cameras(), &ds);
  const TrackRun r = run_frames(sc, frames, TrackerOptions{});
  double worst = 0.0;
  const StatusCount c = count_status(r, sc, 2.0, 1e9, &worst);
  std::printf("[status damaged] %zu flips, %zu drops, %zu junk; crc errors %llu, lost %llu; OK %zu COASTING %zu "
              "INVALID %zu (%.1f %% OK); worst OK pose %.2f mm\n",
              flips, drops, junk, static_cast<unsigned long long>(ds.crc_errors),
              static_cast<unsigned long long>(ds.lost), c.ok, c.coasting, c.invalid, 100.0 * c.ok / c.n(), worst * 1e3);
  EXPECT_GT(ds.crc_errors, 100u);
  EXPECT_GE(c.ok * 100, c.n() * 95);
  EXPECT_LT(worst, 5e-3);
}

TEST(PoseStatus, EquilateralTriangleOnTheRailIsResolvedByGravity) {
  // The natural first design: three LEDs at 120°. The optics leave three
  // poses; the accelerometer's gravity direction at rest picks one.
  sim::ScenarioConfig cfg = rail(20.0, 43);
  cfg.rig = equilateral_rig();
  const sim::ScenarioOutput sc = sim::run_scenario(cfg);
  const TrackRun run_ = run(sc);
  double worst = 0.0;
  const StatusCount c = count_status(run_, sc, 8.0, 1e9, &worst);
  const std::size_t expected = static_cast<std::size_t>(12.0 * sc.rig.imu.rate_hz);
  const double ep = pos_rmse(run_, sc, 8.0), eq = ori_rmse_deg(run_, sc, 8.0);
  std::printf("[equilateral rail] %zu poses after 8 s (of %zu samples), OK %zu; RMSE %.3f mm / %.3f deg; worst OK %.2f "
              "mm; %s\n",
              c.n(), expected, c.ok, ep * 1e3, eq, worst * 1e3, run_.stats.summary().c_str());
  EXPECT_GE(c.ok * 100, expected * 95);
  EXPECT_LT(ep, 1.5e-3);
  EXPECT_LT(eq, 0.3);
  EXPECT_LT(worst, 5e-3);
}
}  // namespace test_tracker

namespace test_tracker {
namespace {

// Under cameras that look down (gravity along camera 0's optical axis), a
// tool facing them holds its marker plane horizontal: an equilateral
// triangle's symmetry axis is vertical and gravity cannot tell its three
// 120° rotations apart. The tilt stays below what the identification's
// gravity test resolves (≈ 17°), so only the motion decides.
sim::ScenarioConfig equilateral_under_cameras(sim::ScenarioKind kind, double duration, std::uint64_t seed) {
  sim::ScenarioConfig c;
  c.kind = kind;
  c.duration = duration;
  c.seed = seed;
  c.gravity = Vec3(0.0, 0.0, 9.81);
  c.rig = equilateral_rig();
  c.handheld.angle_amplitude = 8.0 / kRad2Deg;
  return c;
}

}  // namespace

TEST(HypothesisBank, SelectsOnlyAClearConsistentWinner) {
  HypothesisOptions o;
  std::array<HypothesisEvidence, 3> ev{};
  std::array<bool, 3> alive{true, true, true}, conv{true, true, true};
  // Ten frames of 6 dof each: hypothesis 1 consistent, the others not.
  for (int f = 0; f < 10; ++f) {
    const double t = 0.04 * f;
    ev[0].add(t, 30.0, 6, 0, 13.8, o.window_s);
    ev[1].add(t, 6.0, 6, 0, 13.8, o.window_s);
    ev[2].add(t, 6.0, 4, 1, 13.8, o.window_s);
  }
  EXPECT_EQ(select_hypothesis(ev.data(), alive.data(), conv.data(), 3, o), 1);
  // Not before it has converged, nor with a rival within the margin.
  conv[1] = false;
  EXPECT_EQ(select_hypothesis(ev.data(), alive.data(), conv.data(), 3, o), -1);
  conv[1] = true;
  HypothesisEvidence close = ev[1];
  close.cost += 0.5 * o.margin;
  std::array<HypothesisEvidence, 3> ev2{ev[0], ev[1], close};
  EXPECT_EQ(select_hypothesis(ev2.data(), alive.data(), conv.data(), 3, o), -1);
  // Nor against a rival that explains the blobs as well on its own (its NIS
  // per dof inside its band), however much more it costs: small differences
  // of two tracks the blobs cannot tell apart add up to that.
  std::array<HypothesisEvidence, 2> twins{};
  for (int f = 0; f < 50; ++f) {
    twins[0].add(0.04 * f, 16.0, 16, 0, 13.8, o.window_s);
    twins[1].add(0.04 * f, 17.5, 16, 0, 13.8, o.window_s);
  }
  ASSERT_GT(twins[1].cost - twins[0].cost, o.margin);
  EXPECT_EQ(select_hypothesis(twins.data(), alive.data(), conv.data(), 2, o), -1);
  // The same with four reflections a frame, unexplained for both alike; but a
  // rival that leaves three of the markers' blobs unexplained too loses.
  std::array<HypothesisEvidence, 2> refl{}, off{};
  for (int f = 0; f < 50; ++f) {
    refl[0].add(0.04 * f, 16.0, 16, 4, 13.8, o.window_s);
    refl[1].add(0.04 * f, 17.5, 16, 4, 13.8, o.window_s);
  }
  EXPECT_EQ(select_hypothesis(refl.data(), alive.data(), conv.data(), 2, o), -1);
  for (int f = 0; f < 10; ++f) {
    off[0].add(0.04 * f, 12.0, 12, 4, 13.8, o.window_s);
    off[1].add(0.04 * f, 6.0, 6, 7, 13.8, o.window_s);
  }
  EXPECT_EQ(select_hypothesis(off.data(), alive.data(), conv.data(), 2, o), 0);
  // Costs of different frames do not compare (one has taken the next frame already).
  off[1].add(0.4, 6.0, 6, 7, 13.8, o.window_s);
  EXPECT_EQ(select_hypothesis(off.data(), alive.data(), conv.data(), 2, o), -1);
  // A rival that is out does not count; a winner whose own NIS is too large never wins.
  alive[2] = false;
  EXPECT_EQ(select_hypothesis(ev2.data(), alive.data(), conv.data(), 3, o), 1);
  std::array<HypothesisEvidence, 2> bad{};
  for (int f = 0; f < 10; ++f) {
    bad[0].add(0.04 * f, 40.0, 6, 0, 13.8, o.window_s);
    bad[1].add(0.04 * f, 200.0, 6, 0, 13.8, o.window_s);
  }
  EXPECT_EQ(select_hypothesis(bad.data(), alive.data(), conv.data(), 2, o), -1);
  // Forgetting: old evidence fades with the window.
  HypothesisEvidence e;
  e.add(0.0, 100.0, 6, 0, 13.8, 2.0);
  e.add(2.0, 0.0, 6, 0, 13.8, 2.0);
  EXPECT_NEAR(e.cost, 100.0 * std::exp(-1.0), 1e-9);
}

TEST(HypothesisBank, EquilateralTriangleUnderCamerasIsResolvedByTheMotion) {
  // Hand-held after a second at rest (the first bank decides once it moves);
  // hidden completely for 2 s at 7 s (the re-identification is ambiguous
  // again; the attitude the gyro kept picks the pose); the IMU saturated for
  // 50 ms at 13 s (the pose is held and nothing of it trusted: another bank
  // decides).
  sim::ScenarioConfig cfg = equilateral_under_cameras(sim::ScenarioKind::Handheld, 20.0, 7);
  cfg.occlusions.push_back(sim::Occlusion{7.0, 9.0});
  cfg.saturate_from = 13.0;
  cfg.saturate_duration = 0.05;
  const sim::ScenarioOutput sc = sim::run_scenario(cfg);
  const TrackRun r = run(sc);
  const StatusCount a = count_status(r, sc, 4.0, 7.0), b = count_status(r, sc, 10.0, 13.0),
                    c = count_status(r, sc, 14.5, 20.0);
  double worst = 0.0, wq = 0.0;
  for (std::size_t k = 0; k < r.est.size(); ++k) {
    const Estimate& e = r.est[k];
    if (e.status != PoseStatus::Ok || r.idx[k] >= sc.t.size()) continue;
    worst = std::max(worst, (e.p - sc.p[r.idx[k]]).norm());
    wq = std::max(wq, quat_distance(e.q, sc.q[r.idx[k]]) * kRad2Deg);
  }
  TrackerOptions off;
  off.max_hypotheses = 0;
  const TrackRun r0 = run(sc, off);
  std::printf("[equilateral under cameras] initialised at %.2f s; OK %zu/%zu in 4–7 s, %zu/%zu in 10–13 s, %zu/%zu in "
              "14.5–20 s; RMSE after 14.5 s %.3f mm / %.3f deg; worst OK %.2f mm / %.2f deg; without the bank: %zu "
              "poses\n[equilateral under cameras] %s\n",
              r.stats.init_time - sc.t_start, a.ok, a.n(), b.ok, b.n(), c.ok, c.n(), pos_rmse(r, sc, 14.5) * 1e3,
              ori_rmse_deg(r, sc, 14.5), worst * 1e3, wq, r0.est.size(), r.stats.summary().c_str());
  // The first bank after the saturation may see its last saturated samples
  // (its tracks hold and are out); the next one, 0.25 s later, decides.
  EXPECT_GE(r.stats.hypothesis_banks, 2u);
  EXPECT_EQ(r.stats.hypothesis_decisions, 2u);
  EXPECT_LT(r.stats.init_time - sc.t_start, 4.0);  // 1 s rest, 1 s fade-in, then at most 2 s of motion
  EXPECT_LT(r.stats.hypothesis_decision_s, 1.0);   // the last bank: the tool was moving
  for (const StatusCount* s : {&a, &b, &c}) EXPECT_GE(s->ok * 100, s->n() * 99);
  EXPECT_LT(pos_rmse(r, sc, 14.5), 1.5e-3);
  EXPECT_LT(ori_rmse_deg(r, sc, 14.5), 0.8);
  EXPECT_LT(worst, 5e-3);
  EXPECT_LT(wq, 2.0);
  EXPECT_EQ(r0.est.size(), 0u);
}

TEST(HypothesisBank, AtRestNothingIsDecided) {
  // The same tool at rest: no motion tells the three poses apart, so no pose
  // is written and the warning says why.
  const sim::ScenarioConfig cfg = equilateral_under_cameras(sim::ScenarioKind::Static, 12.0, 5);
  const sim::ScenarioOutput sc = sim::run_scenario(cfg);
  Tracker tr(sc.rig);
  Estimate e;
  std::size_t poses = 0;
  std::string msg, w;
  for (const Frame& f : frames_of(sc)) {
    poses += tr.push(f, &e) ? 1 : 0;
    while (tr.take_warning(&w)) msg = w;
  }
  std::printf("[equilateral at rest] %s\n[equilateral at rest] %s\n", msg.c_str(), tr.stats().summary().c_str());
  EXPECT_EQ(poses, 0u);
  EXPECT_GE(tr.stats().hypothesis_banks, 1u);
  EXPECT_EQ(tr.stats().hypothesis_decisions, 0u);
  EXPECT_NE(msg.find("ambiguous"), std::string::npos) << msg;
  EXPECT_NE(msg.find("bank of pose hypotheses"), std::string::npos) << msg;
}

TEST(HypothesisBank, TwoPosesNoMotionTellsApartAreNeverDecided) {
  // A planar mirror-symmetric trapezoid with the IMU in the markers' plane
  // (so no facing prior: the LEDs may face either way) on the rail, which
  // runs along gravity: the two poses, 180° apart about that axis, agree
  // with every blob, the gravity and the rail's motion. Chance differences
  // between the two tracks must not pick one: no pose is OK, and the
  // warning says why.
  sim::ScenarioConfig cfg = rail(20.0, 35);
  Rig rig = sim::default_rig();
  rig.markers = {Vec3(-0.0345, 0.0, 0.0), Vec3(0.0345, 0.0, 0.0), Vec3(0.0182, 0.0223, 0.0), Vec3(-0.0182, 0.0223, 0.0)};
  cfg.rig = rig;
  cfg.pixel_noise = 1.0;
  cfg.readout_delay = 0.017;
  cfg.rig_marker_offset = Vec3(0.003, -0.003, 0.0025);
  cfg.occlusions.push_back(sim::Occlusion{5.4, 5.72});
  cfg.occlusions.push_back(sim::Occlusion{5.1, 7.8, 1u});
  const sim::ScenarioOutput sc = sim::run_scenario(cfg);
  // Poses, OK poses, OK poses more than 5° off, and the last warning of a
  // tracker on the scenario's frames.
  struct Counts {
    std::size_t poses = 0, ok = 0, wrong = 0;
    std::string warning;
  };
  auto track = [&sc](Tracker& tr) {
    Counts n;
    Estimate e;
    std::string w;
    for (const Frame& f : frames_of(sc)) {
      if (tr.push(f, &e)) {
        ++n.poses;
        const std::size_t k = truth_index(sc, e.t);
        if (e.status == PoseStatus::Ok) {
          ++n.ok;
          if (k < sc.q.size() && quat_distance(e.q, sc.q[k]) * kRad2Deg > 5.0) ++n.wrong;
        }
      }
      while (tr.take_warning(&w)) n.warning = w;
    }
    return n;
  };
  Tracker tr(sc.rig);
  const Counts two = track(tr);
  std::printf("[trapezoid, two poses] OK %zu, of them %zu more than 5 deg off\n[trapezoid, two poses] %s\n"
              "[trapezoid, two poses] %s\n", two.ok, two.wrong, two.warning.c_str(), tr.stats().summary().c_str());
  EXPECT_EQ(two.ok, 0u);
  EXPECT_EQ(two.wrong, 0u);
  EXPECT_EQ(tr.stats().hypothesis_decisions, 0u);
  EXPECT_GE(tr.stats().hypothesis_banks, 1u);
  EXPECT_NE(two.warning.find("ambiguous"), std::string::npos) << two.warning;
  // The rig saying which way the LEDs face (marker_front, +z in B: towards
  // the cameras here) removes the flipped pose: tracked from the start.
  Rig declared = sc.rig;
  declared.marker_front = Vec3(0.0, 0.0, 1.0);
  Tracker td(declared);
  const Counts one = track(td);
  std::printf("[trapezoid, marker_front declared] %zu poses, OK %zu, of them %zu more than 5 deg off\n", one.poses,
              one.ok, one.wrong);
  EXPECT_EQ(one.wrong, 0u);
  EXPECT_GE(one.ok * 100, (sc.t.size() - 500) * 90);  // the first two seconds aside
}

TEST(PoseStatus, MarkersCrowdedInTheImageAfterTheInitialisationAreLabelledByTheRigidFit) {
  // Five markers, three pairs of them 22–27 mm apart, on the sinusoid (fast
  // from the start), the camera reporting 4 blobs: right after the
  // initialisation (v̂ = 0, σ 0.5 m/s) every gate holds two blobs, so every
  // pair is ambiguous. The identification's rigid fit labels them: the track
  // converges instead of re-initialising for ever with no pose OK.
  sim::ScenarioConfig cfg;
  cfg.kind = sim::ScenarioKind::Sinusoid;
  cfg.duration = 20.0;
  cfg.seed = 3;
  Rig rig = sim::default_rig();
  rig.markers = {Vec3(-0.0285, -0.0378, 0.0045), Vec3(0.0129, 0.0124, 0.0112), Vec3(-0.0066, -0.0462, -0.0032),
                 Vec3(0.0295, -0.0081, 0.0070), Vec3(0.0180, 0.0262, -0.0051)};
  cfg.rig = rig;
  const sim::ScenarioOutput sc = sim::run_scenario(cfg);
  const TrackRun r = run(sc);
  double worst = 0.0;
  const StatusCount c = count_status(r, sc, 2.0, 20.0, &worst);
  std::printf("[five crowded markers] OK %zu/%zu after 2 s, worst OK %.2f mm; %s\n", c.ok, c.n(), worst * 1e3,
              r.stats.summary().c_str());
  EXPECT_GE(r.stats.ambiguities_identified, 1u);
  EXPECT_GE(c.ok * 100, c.n() * 95);
  EXPECT_LT(worst, 5e-3);
  EXPECT_LE(r.stats.reinitialisations, 2u);
}

/// The scenario's frames with 0.16 s of a 30 m/s² accelerometer error on x
/// from 6 s, ramping in and out over 20 ms (below shock_jerk).
std::vector<Frame> with_accel_error(const sim::ScenarioOutput& sc) {
  std::vector<Frame> frames = frames_of(sc);
  const double scale = sc.rig.imu.accel_scale;
  for (Frame& f : frames) {
    const double t = f.t - sc.t_start;
    if (f.type != FrameType::Imu || t < 6.0 || t > 6.16) continue;
    const double ramp = std::min({1.0, (t - 6.0) / 0.02, (6.16 - t) / 0.02});
    f.imu.accel[0] = static_cast<std::int16_t>(std::clamp(f.imu.accel[0] + ramp * 30.0 / scale, -32000.0, 32000.0));
  }
  return frames;
}

TEST(PoseStatus, PredictionFailureReinitialisesAtOnce) {
  // 0.16 s of a 30 m/s² accelerometer error that ramps in and out below the
  // shock threshold (a motion beyond the IMU's model): the prediction runs
  // away, then out of the images, and no blob falls in a gate. The blobs
  // still identify the tool (the default rig's nearly equilateral triangle
  // by the attitude the gyro kept, since the accelerometer now misleads the
  // gravity hint), so the tracker re-initialises on the first such frame
  // rather than coasting away for lost_after_s. The poses between the
  // onset and the next camera frame cannot know: they are the IMU's alone,
  // within two camera periods of an accepted frame. OK again once the new
  // track has converged and its innovations have passed the NIS test over
  // five frames (track::NisWindow).
  const sim::ScenarioOutput sc = sim::run_scenario(rail(14.0, 31));
  const std::vector<Frame> frames = with_accel_error(sc);
  const TrackRun r = run_frames(sc, frames, TrackerOptions{});
  double worst = 0.0, first_ok = std::nan("");
  for (std::size_t k = 0; k < r.est.size(); ++k) {
    const double t = r.est[k].t - sc.t_start;
    if (t < 6.06 || r.est[k].status != PoseStatus::Ok) continue;
    worst = std::max(worst, (r.est[k].p - sc.p[r.idx[k]]).norm());
    if (std::isnan(first_ok) && t > 6.1) first_ok = t;
  }
  const StatusCount c = count_status(r, sc, 6.8, 14.0);
  std::printf("[prediction failure] first OK pose again at %.2f s; OK %zu of %zu after 6.8 s; worst OK after the first "
              "frame %.2f mm; %s\n",
              first_ok, c.ok, c.n(), worst * 1e3, r.stats.summary().c_str());
  ASSERT_TRUE(all_finite(r));
  EXPECT_EQ(r.stats.imu_shocks, 0u);
  EXPECT_GE(r.stats.reinit_unexplained, 1u);
  EXPECT_EQ(r.stats.divergences, 0u);
  EXPECT_LT(worst, 5e-3);
  EXPECT_LT(first_ok, 6.8);
  EXPECT_GE(c.ok * 100, c.n() * 99);
}

TEST(PoseStatus, PredictionFailureWithOneMarkerHiddenIsNotCoasting) {
  // The accelerometer error of PredictionFailureReinitialisesAtOnce while
  // marker 2 is hidden (5.9–7 s): two markers are too few to identify the
  // tool, but their blobs triangulate as far apart as two of its markers
  // (Identification::marker_pair), so the unexplained frames count against
  // the prediction: INVALID from the first one and a divergence (pose held),
  // never COASTING away on the IMU's error. OK again once the third marker
  // is back and the new track has converged.
  sim::ScenarioConfig cfg = rail(14.0, 31);
  cfg.occlusions.push_back(sim::Occlusion{5.9, 7.0, 1u << 2});
  const sim::ScenarioOutput sc = sim::run_scenario(cfg);
  const std::vector<Frame> frames = with_accel_error(sc);
  const TrackRun r = run_frames(sc, frames, TrackerOptions{});
  ASSERT_TRUE(all_finite(r));
  double worst_trusted = 0.0, worst_held = 0.0;
  for (std::size_t k = 0; k < r.est.size(); ++k) {
    const double t = r.est[k].t - sc.t_start;
    const double err = (r.est[k].p - sc.p[r.idx[k]]).norm();
    if (t >= 6.08 && r.est[k].status != PoseStatus::Invalid) worst_trusted = std::max(worst_trusted, err);
    if (r.est[k].reasons & status_reason::kDiverged) worst_held = std::max(worst_held, err);
  }
  const StatusCount during = count_status(r, sc, 6.08, 7.0);
  const StatusCount after = count_status(r, sc, 8.0, 14.0);
  std::printf("[prediction failure, marker hidden] 6.08–7 s: INVALID %zu/%zu; worst OK or COASTING pose from 6.08 s "
              "%.2f mm; held pose %.1f mm off at most; divergences %llu; after 8 s OK %zu/%zu\n",
              during.invalid, during.n(), worst_trusted * 1e3, worst_held * 1e3,
              static_cast<unsigned long long>(r.stats.divergences), after.ok, after.n());
  EXPECT_EQ(during.invalid, during.n());
  EXPECT_LT(worst_trusted, 5e-3);
  EXPECT_GE(r.stats.divergences, 1u);
  EXPECT_LT(worst_held, 0.1);
  EXPECT_GE(after.ok * 100, after.n() * 99);
}

TEST(PoseStatus, BlobsFarNoisierThanTheRigSaysAreNeverOk) {
  // The rig says pixel_noise 0.5 px; the blobs have 1 or 2 px, beyond the
  // tracker's tolerance of 1.5 × (noise_tolerance). Each frame, once the
  // gates and the NIS removal have dropped its worst pairs, passes its own
  // test, and the pose drifts mm off while it looks verified; the measured
  // blob noise and the NIS test over the last frames (the removed pairs
  // included) see the steady excess: INVALID (inconsistent), never OK. At
  // 0.5 px, OK as usual, with the rig's figure.
  for (double noise : {0.5, 1.0, 2.0}) {
    sim::ScenarioConfig cfg = rail(20.0, 5);
    cfg.pixel_noise = noise;
    sim::ScenarioOutput sc = sim::run_scenario(cfg);
    Rig rig = sc.rig;
    rig.camera.pixel_noise = 0.5;
    sc.rig = rig;
    const TrackRun r = run(sc);
    double worst_ok = 0.0;
    const StatusCount c = count_status(r, sc, 2.0, 1e9, &worst_ok);
    std::size_t inconsistent = 0;
    for (const Estimate& e : r.est) inconsistent += (e.reasons & status_reason::kInconsistent) ? 1 : 0;
    std::printf("[status noise %.1f px, rig 0.5] OK %zu/%zu after 2 s, worst OK %.2f mm, inconsistent %zu; NIS/dof %.2f\n",
                noise, c.ok, c.n(), worst_ok * 1e3, inconsistent, r.stats.nis_dof > 0 ? r.stats.nis_sum / static_cast<double>(r.stats.nis_dof) : 0.0);
    if (noise <= 0.5) {
      EXPECT_GE(c.ok * 100, c.n() * 98);
      EXPECT_LT(worst_ok, 5e-3);
      EXPECT_TRUE(r.warnings.empty()) << r.warnings[0];
      EXPECT_EQ(r.stats.blob_noise_used_px, 0.5);  // measured within its noise of the rig's: left as it is
    } else {
      EXPECT_EQ(c.ok, 0u) << noise;
      EXPECT_GT(inconsistent, c.n() / 3) << noise;  // the rest: re-identifying after the NIS window failed
      // Said once, with a figure beyond the rig's (the gates keep the
      // accepted innovations below the blobs' own noise when it is far off).
      ASSERT_EQ(r.warnings.size(), 1u);
      const std::string& said = r.warnings[0];
      std::printf("[status noise %.1f px, rig 0.5] %s\n", noise, said.c_str());
      EXPECT_NE(said.find("inconsistent"), std::string::npos) << said;
      const std::size_t at = said.find("the accepted innovations suggest ");
      ASSERT_NE(at, std::string::npos) << said;
      const double px = std::atof(said.c_str() + at + 33);
      EXPECT_GT(px, 0.75) << said;
      EXPECT_LT(px, 1.5 * noise) << said;
    }
  }
}

TEST(PoseStatus, BlobsSomewhatNoisierThanTheRigSaysAreMeasuredAndOk) {
  // The rig says 0.5 px, the blobs have 0.7 (a guess 40 % low): the ten-frame
  // NIS test fails nearly always at the rig's figure, and every pose was
  // INVALID while each was well within a few σ. The tracker measures the
  // blobs' noise (blob_noise.hpp), runs the filter with it, and the poses are
  // OK with the σ it gives; it says once that the rig is low. With the
  // tolerance at 1 (the rig's figure as it is), the old behaviour.
  sim::ScenarioConfig cfg = rail(20.0, 5);
  cfg.pixel_noise = 0.7;
  sim::ScenarioOutput sc = sim::run_scenario(cfg);
  sc.rig.camera.pixel_noise = 0.5;
  const TrackRun r = run(sc);
  TrackerOptions as_is;
  as_is.noise_tolerance = 1.0;
  const TrackRun old = run(sc, as_is);
  double worst_ok = 0.0, worst_z = 0.0;
  const StatusCount c = count_status(r, sc, 3.0, 1e9, &worst_ok), c_old = count_status(old, sc, 3.0, 1e9);
  for (std::size_t k = 0; k < r.est.size(); ++k) {
    if (r.est[k].status != PoseStatus::Ok) continue;
    const double sigma = std::sqrt(r.est[k].P_diag.segment<3>(kP).sum());
    worst_z = std::max(worst_z, (r.est[k].p - sc.p[r.idx[k]]).norm() / sigma);
  }
  std::printf("[blobs 0.7 px, rig 0.5] OK %zu/%zu after 3 s (tolerance 1: %zu), worst OK %.2f mm (%.1f σ); "
              "blob noise %.3f px, filter's %.3f px\n",
              c.ok, c.n(), c_old.ok, worst_ok * 1e3, worst_z, r.stats.blob_noise_px, r.stats.blob_noise_used_px);
  for (const std::string& w : r.warnings) std::printf("[blobs 0.7 px, rig 0.5] %s\n", w.c_str());
  for (const std::string& w : old.warnings) std::printf("[blobs 0.7 px, rig 0.5, tolerance 1] %s\n", w.c_str());
  EXPECT_GE(c.ok * 100, c.n() * 98);
  EXPECT_LT(worst_ok, 5e-3);
  EXPECT_LT(worst_z, 4.5);  // of the σ the pose reports (3-D, as the trust sweep)
  EXPECT_NEAR(r.stats.blob_noise_px, 0.7, 0.05);
  EXPECT_NEAR(r.stats.blob_noise_used_px, 0.7, 0.05);
  ASSERT_EQ(r.warnings.size(), 1u);
  EXPECT_NE(r.warnings[0].find("noisier than camera.pixel_noise = 0.50 px"), std::string::npos) << r.warnings[0];
  EXPECT_LT(c_old.ok * 5, c_old.n());  // at the rig's figure: mostly INVALID (inconsistent)
  EXPECT_EQ(old.stats.blob_noise_used_px, 0.5);
  // The OK poses between them reset the 'no OK pose for 5 s' clock; the
  // share over the last seconds says it all the same, once.
  ASSERT_EQ(old.warnings.size(), 1u);
  EXPECT_EQ(old.warnings[0].rfind("few OK poses (", 0), 0u) << old.warnings[0];
  EXPECT_NE(old.warnings[0].find("inconsistent"), std::string::npos) << old.warnings[0];
}

TEST(PoseStatus, ACameraKnockedAlongItsEpipolarLinesIsMiscalibrated) {
  // At 10 s camera 1 turns 0.1° about its vertical axis (a knock): its blobs
  // move 2.3 px along their epipolar lines, so identification, the gates and
  // both NIS tests still pass, and the stereo depth is millimetres off. The
  // tool's scale test sees the tool 0.4 % smaller than the rig: the poses are
  // INVALID (miscalibrated) within seconds, and it is said once. Before the
  // knock the scale is the rig's and the poses are OK.
  const sim::ScenarioOutput sc = sim::run_scenario(rail(25.0, 5));
  std::vector<Frame> frames = frames_of(sc);
  const Camera& cam = sc.rig.cameras[1];
  const double d = 0.1 * sim::kDeg, cd = std::cos(d), sd = std::sin(d);
  edit_blobs(&frames, sc, 10.0, 1e9, [&](RawBlob& b, bool camera0) {
    if (camera0) return;
    const double x = (b.x_px() - cam.cx) / cam.fx, y = (b.y_px() - cam.cy) / cam.fy;
    const double xr = cd * x + sd, zr = -sd * x + cd;  // R_y(d) [x, y, 1]
    b.x = static_cast<std::uint16_t>(std::lround(16.0 * (cam.fx * xr / zr + cam.cx)));
    b.y = static_cast<std::uint16_t>(std::lround(16.0 * (cam.fy * y / zr + cam.cy)));
  });
  const TrackRun clean = run(sc);
  const TrackRun r = run_frames(sc, frames, TrackerOptions{});
  ASSERT_TRUE(all_finite(r));
  const StatusCount before = count_status(r, sc, 3.0, 10.0), after = count_status(r, sc, 16.0, 25.0);
  double first = std::nan(""), worst_after = 0.0, worst_clean = 0.0;
  for (std::size_t k = 0; k < r.est.size(); ++k) {
    const double t = r.est[k].t - sc.t_start;
    if (std::isnan(first) && (r.est[k].reasons & status_reason::kMiscalibrated)) first = t;
    if (t >= 10.0 && r.est[k].status == PoseStatus::Ok)
      worst_after = std::max(worst_after, (r.est[k].p - sc.p[r.idx[k]]).norm());
  }
  (void)count_status(clean, sc, 0.0, 1e9, &worst_clean);
  std::printf("[knocked camera] OK before %zu/%zu, after 16 s %zu/%zu; miscalibrated from %.2f s; worst OK after "
              "the knock %.2f mm (no knock: %.2f); tool scale %+.3f ± %.3f %% (no knock %+.3f ± %.3f %%)\n",
              before.ok, before.n(), after.ok, after.n(), first, worst_after * 1e3, worst_clean * 1e3,
              100 * r.stats.tool_scale, 100 * r.stats.tool_scale_sigma, 100 * clean.stats.tool_scale,
              100 * clean.stats.tool_scale_sigma);
  EXPECT_GE(before.ok * 100, before.n() * 98);
  EXPECT_EQ(after.ok, 0u);
  EXPECT_GT(first, 10.0);
  EXPECT_EQ(r.stats.scale_mismatches, 1u);
  EXPECT_GT(std::abs(r.stats.tool_scale), 0.003);
  EXPECT_GT(std::abs(r.stats.tool_scale), 10.0 * r.stats.tool_scale_sigma);
  ASSERT_EQ(r.warnings.size(), 1u);  // the stretch without OK poses is said by it
  std::printf("[knocked camera] %s\n", r.warnings[0].c_str());
  EXPECT_NE(r.warnings[0].find("smaller than the rig's marker layout"), std::string::npos) << r.warnings[0];
  EXPECT_NE(r.warnings[0].find("Has a camera moved since the stereo calibration"), std::string::npos);
  // Without the knock: the rig's scale, nothing said.
  EXPECT_EQ(clean.stats.scale_mismatches, 0u);
  EXPECT_LT(std::abs(clean.stats.tool_scale), 4.0 * clean.stats.tool_scale_sigma);
  EXPECT_TRUE(clean.warnings.empty());
  // Switched off, the knocked poses stay OK.
  TrackerOptions off;
  off.scale_test_z = 0.0;
  EXPECT_GT(count_status(run_frames(sc, frames, off), sc, 16.0, 25.0).ok, after.n() / 2);
}

TEST(PoseStatus, TapBelowTheShockThresholdIsAShockInHindsight) {
  // A tap on the housing rings the accelerometer for three samples (+40, +25,
  // +10 m/s²); its fastest change, 10,000 m/s³, is below shock_jerk, which
  // fast motion nearly reaches. Integrated, it moves the prediction off the
  // blobs before the next camera frame. In hindsight the tracker takes that
  // sample for a shock: it rewinds to before it, doubts it, and applies the
  // frame again, whose blobs then fall in the gates. No re-initialisation, no
  // divergence, no OK pose off. With shock_hindsight_jerk = 0 the frame is
  // unexplained and the track is re-initialised on the identified blobs.
  const sim::ScenarioConfig cfg = rail(10.0, 31);
  const sim::ScenarioOutput sc = sim::run_scenario(cfg);
  std::vector<Frame> frames = frames_of(sc);
  const double scale = sc.rig.imu.accel_scale;
  const double tap[3] = {40.0, 25.0, 10.0};
  int k = 0;
  for (Frame& f : frames) {
    if (f.type != FrameType::Imu || f.t - sc.t_start < 6.01 || k >= 3) continue;
    f.imu.accel[0] = static_cast<std::int16_t>(std::clamp(f.imu.accel[0] + tap[k++] / scale, -32000.0, 32000.0));
  }
  TrackerOptions off;
  off.shock_hindsight_jerk = 0.0;
  const TrackRun on_run = run_frames(sc, frames, TrackerOptions{});
  const TrackRun off_run = run_frames(sc, frames, off);
  // The poses between the tap and the arrival of the next frame (its exposure
  // plus the read-out delay) are the IMU's alone: causal output cannot know
  // yet (as in PredictionFailureReinitialisesAtOnce).
  double t_next = 1e9;
  for (const double tc : sc.camera_t)
    if (tc - sc.t_start > 6.01) t_next = std::min(t_next, tc - sc.t_start + cfg.readout_delay);
  double worst = 0.0, worst_before = 0.0;
  for (std::size_t i = 0; i < on_run.est.size(); ++i) {
    if (on_run.est[i].status != PoseStatus::Ok) continue;
    const double e = (on_run.est[i].p - sc.p[on_run.idx[i]]).norm();
    double& w = on_run.est[i].t - sc.t_start < t_next + 1e-3 ? worst_before : worst;  // ≤: the frame follows that sample
    w = std::max(w, e);
  }
  const StatusCount c = count_status(on_run, sc, 6.3, 10.0);
  std::printf("[tap in hindsight] on: %s\n  OK %zu of %zu after 6.3 s, worst OK from the next frame's arrival (%.3f s) on %.2f "
              "mm (before it %.2f mm)\n  off: %s\n",
              on_run.stats.summary().c_str(), c.ok, c.n(), t_next, worst * 1e3, worst_before * 1e3,
              off_run.stats.summary().c_str());
  ASSERT_TRUE(all_finite(on_run));
  EXPECT_GE(on_run.stats.shocks_in_hindsight, 1u);
  EXPECT_EQ(on_run.stats.reinitialisations, 0u);
  EXPECT_EQ(on_run.stats.divergences, 0u);
  EXPECT_LT(worst, 5e-3);
  EXPECT_GE(c.ok * 100, c.n() * 99);
  EXPECT_EQ(off_run.stats.shocks_in_hindsight, 0u);
  EXPECT_GE(off_run.stats.reinit_unexplained + off_run.stats.divergences, 1u);
}

}  // namespace test_tracker
