#pragma once
// Test helpers for the estimator cores (test_riekf.cpp, test_baselines.cpp):
// a stereo rig with distortion, random states and inputs, a self-contained
// scenario generator (analytic motion, exact held-input truth, noisy IMU and
// pixels, known associations), and Jacobian checks against finite differences
// of the true nonlinear system, shared by the three filters.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include <unsupported/Eigen/MatrixFunctions>

#include "oitrack/filter/indirect_ekf.hpp"
#include "oitrack/filter/marker_filter.hpp"
#include "oitrack/filter/mekf.hpp"
#include "oitrack/filter/riekf.hpp"

namespace oitrack::filter_test {

/// Two cameras about 25 cm apart, verging on a point 1 m in front of camera 0,
/// with 5-coefficient distortion (on by default); markers a few cm apart.
inline Rig make_rig(bool distortion = true, int n_markers = 3) {
  Rig rig;
  Camera c0(1330.0, 1325.0, 512.0, 384.0, 1024, 768);
  Camera c1(1320.0, 1318.0, 505.0, 390.0, 1024, 768);
  if (distortion) {
    const double d0[5] = {-0.12, 0.08, 1.2e-3, -8e-4, 0.02};
    const double d1[5] = {-0.09, 0.05, -6e-4, 9e-4, -0.01};
    c0.set_distortion(d0, 5);
    c1.set_distortion(d1, 5);
  }
  rig.cameras = {c0, c1};
  Extrinsic e1;
  e1.R = Eigen::AngleAxisd(-0.25, Vec3::UnitY()).toRotationMatrix() *
         Eigen::AngleAxisd(0.02, Vec3::UnitX()).toRotationMatrix();
  const Vec3 centre(0.25, 0.01, 0.0);  // camera 1's centre in C
  e1.T = -e1.R * centre;
  rig.extrinsics = {Extrinsic{}, e1};
  const Vec3 mk[4] = {Vec3(0.06, 0.0, 0.0), Vec3(-0.03, 0.05, 0.0), Vec3(-0.02, -0.04, 0.03),
                      Vec3(0.02, 0.03, -0.04)};
  for (int i = 0; i < n_markers; ++i) rig.markers.push_back(mk[i]);
  return rig;
}

inline FilterConfig make_config() {
  FilterConfig c;
  c.accel_noise = 0.018;
  c.gyro_noise = 8.7e-4;
  c.accel_bias_walk = 1e-3;
  c.gyro_bias_walk = 1e-4;
  c.pixel_noise = 0.5;
  c.gravity = Vec3(0.3, 9.7, 1.2).normalized() * 9.81;
  return c;
}

inline Vec3 randn3(std::mt19937_64& g) {
  std::normal_distribution<double> n(0.0, 1.0);
  return Vec3(n(g), n(g), n(g));
}
inline Vec15 randn15(std::mt19937_64& g) {
  std::normal_distribution<double> n(0.0, 1.0);
  Vec15 v;
  for (int i = 0; i < 15; ++i) v[i] = n(g);
  return v;
}
inline Quat random_quat(std::mt19937_64& g) {
  Vec4 c;
  std::normal_distribution<double> n(0.0, 1.0);
  for (int i = 0; i < 4; ++i) c[i] = n(g);
  c.normalize();
  return Quat(c[0], c[1], c[2], c[3]);
}

/// A state in front of the cameras with arbitrary attitude, velocity and biases.
inline NavState random_state(std::mt19937_64& g) {
  NavState x;
  x.p = Vec3(0.0, 0.0, 1.0) + 0.1 * randn3(g);
  x.v = 0.5 * randn3(g);
  x.q = random_quat(g);
  x.ba = 0.2 * randn3(g);
  x.bw = 0.05 * randn3(g);
  return x;
}
inline ImuSample random_input(std::mt19937_64& g) {
  ImuSample u;
  u.accel = 9.81 * Vec3(0.0, -1.0, 0.0) + 3.0 * randn3(g);
  u.gyro = 1.5 * randn3(g);
  return u;
}

/// Covariance of the random error used in the filter tests (in the units of
/// each filter's own error; attitude σ in radians of rotation).
inline Mat15 diag_cov(double sp, double sv, double s_att_rad, double sba, double sbw, bool half_angle) {
  Vec15 d;
  const double sq = half_angle ? 0.5 * s_att_rad : s_att_rad;
  d << Vec3::Constant(sp * sp), Vec3::Constant(sv * sv), Vec3::Constant(sq * sq), Vec3::Constant(sba * sba),
      Vec3::Constant(sbw * sbw);
  return d.asDiagonal();
}

template <class F>
constexpr bool is_half_angle() {
  return !std::is_same<F, Mekf>::value;  // RIEKF / indirect: δ ≈ half the rotation vector
}

/// Sample δe ~ N(0, P) through a Cholesky factor.
inline Vec15 sample(const Mat15& P, std::mt19937_64& g) {
  const Eigen::LLT<Mat15> llt(P);
  return llt.matrixL() * randn15(g);
}

/// Mahalanobis norm δeᵀ P⁻¹ δe.
inline double nees(const Vec15& e, const Mat15& P) {
  const Eigen::LLT<Mat15> llt(P);
  return e.dot(llt.solve(e));
}

/// Wilson–Hilferty quantile of χ²(k) for the standard-normal quantile z.
inline double chi2_quantile(double k, double z) {
  const double h = 2.0 / (9.0 * k);
  const double c = 1.0 - h + z * std::sqrt(h);
  return k * c * c * c;
}

// ---------------------------------------------------------------------------
// Scenario: analytic motion, exact held-input truth, noisy sensors.
// ---------------------------------------------------------------------------

struct ScenarioOptions {
  double imu_rate = 250.0;
  int imu_per_frame = 10;  // camera at 25 Hz
  double duration = 5.0;
  double motion = 1.0;  // scales the analytic motion amplitudes
  bool noise = true;
  bool bias_walk = true;
  Vec3 ba0 = Vec3(0.05, -0.08, 0.1);
  Vec3 bw0 = Vec3(0.004, -0.006, 0.003);
  Quat q0 = Quat::Identity();
};

struct FrameData {
  double t;
  std::vector<MarkerObs> obs;
  NavState truth;
};

struct ScenarioData {
  double dt;
  NavState truth0;
  std::vector<ImuSample> imu;       // measured inputs, imu[k] held on [t_k, t_k+1)
  std::vector<NavState> truth;      // truth at t_k (k = 0 … N)
  std::vector<FrameData> frames;    // after imu sample k = (j+1)·imu_per_frame
  std::vector<int> frame_after;     // frames[j] is taken at t of truth[frame_after[j]]
};

/// The body moves on p(t) = (0, 0, 1) + small sinusoids, with a bounded
/// analytic angular rate; the truth is integrated exactly (propagate_nominal)
/// with the analytic rate and the specific force of the analytic p̈ sampled
/// at the middle of each IMU interval and held — the filters' input model, so
/// the only discrepancies are the modelled noises. Associations are exact.
inline ScenarioData make_scenario(const Rig& rig, const FilterConfig& cfg, const ScenarioOptions& o,
                                  std::uint64_t seed) {
  std::mt19937_64 g(seed);
  std::normal_distribution<double> n01(0.0, 1.0);
  ScenarioData d;
  const double dt = 1.0 / o.imu_rate;
  d.dt = dt;
  const double A = o.motion;
  auto pos = [&](double t) {
    return Vec3(0.08 * A * std::sin(1.3 * t), 0.06 * A * std::sin(0.9 * t + 1.0),
                1.0 + 0.1 * A * std::sin(0.7 * t + 0.3));
  };
  auto vel = [&](double t) {
    return Vec3(0.08 * A * 1.3 * std::cos(1.3 * t), 0.06 * A * 0.9 * std::cos(0.9 * t + 1.0),
                0.1 * A * 0.7 * std::cos(0.7 * t + 0.3));
  };
  auto acc = [&](double t) {
    return Vec3(-0.08 * A * 1.69 * std::sin(1.3 * t), -0.06 * A * 0.81 * std::sin(0.9 * t + 1.0),
                -0.1 * A * 0.49 * std::sin(0.7 * t + 0.3));
  };
  auto rate = [&](double t) {
    return Vec3(0.6 * A * std::sin(1.1 * t + 0.2), 0.5 * A * std::cos(0.7 * t), 0.4 * A * std::sin(1.3 * t + 0.5));
  };
  NavState x;
  x.p = pos(0.0);
  x.v = vel(0.0);
  x.q = o.q0;
  x.ba = o.ba0;
  x.bw = o.bw0;
  d.truth0 = x;
  const int N = static_cast<int>(std::lround(o.duration * o.imu_rate));
  d.imu.reserve(static_cast<std::size_t>(N));
  d.truth.reserve(static_cast<std::size_t>(N + 1));
  d.truth.push_back(x);
  const double sa = o.noise ? cfg.accel_noise / std::sqrt(dt) : 0.0;
  const double sw = o.noise ? cfg.gyro_noise / std::sqrt(dt) : 0.0;
  const double sab = o.bias_walk ? cfg.accel_bias_walk * std::sqrt(dt) : 0.0;
  const double swb = o.bias_walk ? cfg.gyro_bias_walk * std::sqrt(dt) : 0.0;
  const double sy = o.noise ? cfg.pixel_noise : 0.0;
  for (int k = 0; k < N; ++k) {
    const double t = k * dt, tm = t + 0.5 * dt;
    const Vec3 w = rate(tm);
    const Quat qm = x.q * quat_exp(0.25 * dt * w);
    const Vec3 f = qm.conjugate() * (acc(tm) - cfg.gravity);
    ImuSample truth_u;
    truth_u.t = t;
    truth_u.accel = f + x.ba;
    truth_u.gyro = w + x.bw;
    ImuSample meas = truth_u;
    meas.accel += sa * Vec3(n01(g), n01(g), n01(g));
    meas.gyro += sw * Vec3(n01(g), n01(g), n01(g));
    d.imu.push_back(meas);
    kalman::propagate_nominal(x, truth_u, dt, cfg.gravity);
    x.ba += sab * Vec3(n01(g), n01(g), n01(g));
    x.bw += swb * Vec3(n01(g), n01(g), n01(g));
    d.truth.push_back(x);
    if ((k + 1) % o.imu_per_frame == 0) {
      FrameData fr;
      fr.t = (k + 1) * dt;
      fr.truth = x;
      for (int i = 0; i < rig.n_markers(); ++i)
        for (int c = 0; c < rig.n_cameras(); ++c) {
          const Extrinsic& e = rig.extrinsics[static_cast<std::size_t>(c)];
          const Vec3 Xc = e.apply(x.p + x.q * rig.markers[static_cast<std::size_t>(i)]);
          Vec2 px;
          if (!rig.cameras[static_cast<std::size_t>(c)].project(Xc, &px)) continue;
          px += sy * Vec2(n01(g), n01(g));
          fr.obs.push_back(MarkerObs{i, c, px});
        }
      d.frames.push_back(fr);
      d.frame_after.push_back(k + 1);
    }
  }
  return d;
}

/// Runs a filter over the scenario; `on_frame(j, filter)` after each correction.
template <class F, class OnFrame>
void run_filter(F& f, const ScenarioData& d, OnFrame&& on_frame) {
  std::size_t j = 0;
  for (std::size_t k = 0; k < d.imu.size(); ++k) {
    f.propagate(d.imu[k], d.dt);
    if (j < d.frames.size() && static_cast<std::size_t>(d.frame_after[j]) == k + 1) {
      const auto& fr = d.frames[j];
      f.correct(fr.obs.data(), static_cast<int>(fr.obs.size()));
      on_frame(j, f);
      ++j;
    }
  }
}

// ---------------------------------------------------------------------------
// Jacobian checks shared by the filters.
// ---------------------------------------------------------------------------

/// Max |a − b| / (scale), for reporting.
inline double max_abs(const Eigen::MatrixXd& m) { return m.cwiseAbs().maxCoeff(); }

/// A of filter F against the TRUE nonlinear error system: a truth and an
/// estimate with error ±ε e_j are both propagated by the nonlinear model with
/// the same input (each with its own biases) over ±h, and the error's time
/// derivative is differenced (central in ε and in time).
template <class F>
void check_error_dynamics(std::uint64_t seed, int trials) {
  std::mt19937_64 g(seed);
  const FilterConfig cfg = make_config();
  for (int trial = 0; trial < trials; ++trial) {
    const NavState truth = random_state(g);
    const ImuSample u = random_input(g);
    // A is evaluated at the estimate; the finite differences are around δe = 0,
    // where the estimate equals the truth.
    F f(make_rig(), cfg);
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

/// Φ(Δt) of filter F vs the matrix exponential of its A, over a range of Δt
/// (including |ω̂|Δt > 1 rad), and Q_d vs a fine Simpson integration of
/// ∫ exp(As) Q exp(As)ᵀ ds (Q the filter's continuous process noise).
template <class F, class Qfun>
void check_discretisation(std::uint64_t seed, Qfun&& continuous_Q) {
  std::mt19937_64 g(seed);
  const FilterConfig cfg = make_config();
  const Mat15 Q = continuous_Q(cfg);
  for (double dt : {1e-4, 4e-3, 1e-2, 0.05, 0.4, 1.5}) {
    const NavState x = random_state(g);
    const ImuSample u = random_input(g);
    F f(make_rig(), cfg);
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
/// estimate carrying the error ±ε e_j, injected through F's group action.
template <class F>
void check_observation_jacobian(std::uint64_t seed, int trials) {
  std::mt19937_64 g(seed);
  const Rig rig = make_rig(true);
  ASSERT_TRUE(rig.cameras[0].has_distortion());
  F f(rig, make_config());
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

/// One correction with exact (noise-free) pixels from the truth moves an
/// estimate with a random error towards the truth.
template <class F>
void check_update_moves_towards_truth(std::uint64_t seed, int trials) {
  std::mt19937_64 g(seed);
  const Rig rig = make_rig(true);
  FilterConfig cfg = make_config();
  cfg.pixel_noise = 0.05;
  F f(rig, cfg);
  const Mat15 P0 = diag_cov(0.01, 0.05, 3.0 * M_PI / 180.0, 0.1, 0.01, is_half_angle<F>());
  int better_pose = 0, done = 0;
  double sum_ratio = 0.0;
  for (int trial = 0; trial < trials; ++trial) {
    NavState truth = random_state(g);
    truth.p = Vec3(0.0, 0.0, 1.0) + 0.05 * randn3(g);
    const Vec15 de = sample(P0, g);
    f.initialize(F::inject(truth, de), P0, 0.0);
    std::vector<MarkerObs> obs;
    for (int i = 0; i < rig.n_markers(); ++i)
      for (int c = 0; c < rig.n_cameras(); ++c) {
        const Vec3 Xc = rig.extrinsics[static_cast<std::size_t>(c)].apply(truth.p + truth.q * rig.markers[static_cast<std::size_t>(i)]);
        Vec2 px;
        if (rig.cameras[static_cast<std::size_t>(c)].project(Xc, &px)) obs.push_back(MarkerObs{i, c, px});
      }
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

/// Thousands of random predict/correct cycles (random inputs, intervals and
/// observation subsets, outliers included): P stays exactly symmetric and PD.
template <class F>
void check_covariance_stays_spd(std::uint64_t seed, int cycles) {
  std::mt19937_64 g(seed);
  std::uniform_real_distribution<double> U(0.0, 1.0);
  const Rig rig = make_rig(true, 4);
  F f(rig, make_config());
  NavState x0;
  x0.p = Vec3(0.0, 0.0, 1.0);
  f.initialize(x0, diag_cov(0.05, 0.2, 0.5, 0.3, 0.03, is_half_angle<F>()), 0.0);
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

}  // namespace oitrack::filter_test
