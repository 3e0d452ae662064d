#pragma once
// The test rigs, configurations, random states and scenarios that several
// gtest files share (one place for each; a file that needs a deliberately
// different rig finds it here under a name that says how it differs):
//
//   rig-file texts   kRigFileExample (rig-file.md's example), its variants
//   rigs             verging_rig (the estimator tests'), toed_in_rig (the
//                    identification's Wiimote pair), default_rig_distorted,
//                    rig_file_example_distorted, equilateral_rig, ...
//   estimator tests  filter_config, random states / inputs / errors, NEES and
//                    χ² helpers, make_scenario (analytic motion, exact
//                    truth, known associations) and run_filter
//   simulator runs   rail (sim::ScenarioConfig of the rail scenario)
//
// Everything is inline in namespace oitrack::fixtures, so each test file
// builds on its own and the unity programs compile it once.
#include <cmath>
#include <cstdint>
#include <random>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "oitrack/filter/estimator.hpp"
#include "oitrack/filter/nominal_propagation.hpp"
#include "oitrack/model/geometry.hpp"
#include "oitrack/model/rig.hpp"
#include "oitrack/sim/scenario.hpp"
#include "draws.hpp"

namespace oitrack::fixtures {

// ---------------------------------------------------------------------------
// Rig-file texts.
// ---------------------------------------------------------------------------

/// The example of rig-file.md, as text (test_rig, test_rig_fuzz; without its
/// "gravity" key in test_triangulation).
inline constexpr const char* kRigFileExample = R"({
  "format": "oitrack-rig/1",
  "cameras": [
    {"name": "right", "width": 1024, "height": 768,
     "K": [[1334.0, 0.0, 511.5], [0.0, 1334.0, 383.5], [0.0, 0.0, 1.0]],
     "dist": [0.0, 0.0, 0.0, 0.0, 0.0]},
    {"name": "left", "width": 1024, "height": 768,
     "K": [[1334.0, 0.0, 511.5], [0.0, 1334.0, 383.5], [0.0, 0.0, 1.0]],
     "dist": [0.0, 0.0, 0.0, 0.0, 0.0]}
  ],
  "stereo": {"R": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "T": [0.25, 0.0, 0.0]},
  "markers": [[0.06, 0.0, 0.02], [-0.03, 0.05, 0.02], [-0.03, -0.05, 0.02]],
  "imu": {"rate_hz": 250.0,
          "gyro_scale": 0.0012786, "accel_scale": 0.024732,
          "gyro_noise": 8.7e-4, "accel_noise": 0.018,
          "gyro_bias_walk": 1e-4, "accel_bias_walk": 1e-3},
  "camera": {"rate_hz": 25.0, "pixel_noise": 0.5},
  "gravity": [0.0, 9.81, 0.0]
})";

/// The rig-file example with the stereo translation negated, T = (−0.25, 0, 0)
/// instead of (0.25, 0, 0) (test_app's fuzzer of the decoder and tracker).
inline constexpr const char* kRigFileExampleStereoTNegated = R"({
  "format": "oitrack-rig/1",
  "cameras": [
    {"name": "right", "width": 1024, "height": 768,
     "K": [[1334.0, 0.0, 511.5], [0.0, 1334.0, 383.5], [0.0, 0.0, 1.0]], "dist": [0.0, 0.0, 0.0, 0.0, 0.0]},
    {"name": "left", "width": 1024, "height": 768,
     "K": [[1334.0, 0.0, 511.5], [0.0, 1334.0, 383.5], [0.0, 0.0, 1.0]], "dist": [0.0, 0.0, 0.0, 0.0, 0.0]}
  ],
  "stereo": {"R": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "T": [-0.25, 0.0, 0.0]},
  "markers": [[0.06, 0.0, 0.02], [-0.03, 0.05, 0.02], [-0.03, -0.05, 0.02]],
  "imu": {"rate_hz": 250.0, "gyro_scale": 0.0012786, "accel_scale": 0.024732,
          "gyro_noise": 8.7e-4, "accel_noise": 0.018, "gyro_bias_walk": 1e-4, "accel_bias_walk": 1e-3},
  "camera": {"rate_hz": 25.0, "pixel_noise": 0.5},
  "gravity": [0.0, 9.81, 0.0]
})";

/// The rig-file example as JSON, without its "gravity" key (the rig of
/// test_triangulation, which has no IMU part to speak of).
inline nlohmann::json rig_file_example_without_gravity() {
  nlohmann::json j = nlohmann::json::parse(kRigFileExample);
  j.erase("gravity");
  return j;
}

// ---------------------------------------------------------------------------
// Rigs.
// ---------------------------------------------------------------------------

/// The estimator tests' rig: two cameras about 25 cm apart, verging on a
/// point 1 m in front of camera 0, different intrinsics, 5-coefficient
/// distortion (on by default); up to four markers a few cm apart.
/// (test_estimator_conformance, test_riekf, test_baselines,
/// test_covariance_kernels, test_online_calibration.)
inline Rig verging_rig(bool distortion = true, int n_markers = 3) {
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

/// The rig-file example (without gravity) with lens distortion (5 and 8
/// coefficients) and a slightly rotated second camera (test_triangulation).
inline Rig rig_file_example_distorted() {
  nlohmann::json j = rig_file_example_without_gravity();
  j["cameras"][0]["dist"] = {-0.12, 0.05, 0.001, -0.0015, -0.01};
  j["cameras"][1]["dist"] = {-0.1, 0.03, -0.001, 0.001, 0.0, 0.01, 0.002, 0.0};
  const Mat3 R = rotvec_to_quat(Vec3(0.01, -0.08, 0.005)).toRotationMatrix();
  j["stereo"]["R"] = detail::mat_to_json(R);
  return Rig::from_json(j);
}

/// The simulator's default rig with the same 5-coefficient distortion in
/// both cameras (test_sim).
inline Rig default_rig_distorted() {
  Rig rig = sim::default_rig();
  const double d[5] = {-0.12, 0.05, 1e-3, -8e-4, 0.01};
  for (Camera& c : rig.cameras) c.set_distortion(d, 5);
  return rig;
}

/// The simulator's default rig with three LEDs at 120° on a 5 cm circle
/// (test_tracker: the symmetric tool only gravity or motion disambiguates).
inline Rig equilateral_rig() {
  Rig rig = sim::default_rig();
  rig.markers.clear();
  for (int k = 0; k < 3; ++k) {
    const double a = 2.0 * 3.14159265358979323846 * k / 3.0;
    rig.markers.push_back(Vec3(0.05 * std::cos(a), 0.05 * std::sin(a), 0.02));
  }
  return rig;
}

/// sim::default_rig's two cameras with camera 1 turned towards camera 0 by
/// `toe_in` (the optical axes cross at about 1.4 m for 10°), the rig-file
/// example's markers unless `markers` are given (test_identification), the
/// rig file's default IMU figures and no gravity.
inline Rig toed_in_rig(double toe_in_deg = 10.0, std::vector<Vec3> markers = {}) {
  Rig rig = sim::default_rig();
  const Mat3 M = Eigen::AngleAxisd(toe_in_deg * M_PI / 180.0, Vec3::UnitY()).toRotationMatrix();
  rig.extrinsics[1].R = M.transpose();
  rig.extrinsics[1].T = -M.transpose() * Vec3(-0.25, 0.0, 0.0);  // camera 1's centre in C
  if (!markers.empty()) rig.markers = std::move(markers);
  rig.imu = ImuSpec{};
  rig.gravity.reset();
  rig.validate("test rig");
  return rig;
}

/// `rig` with gravity (0, 9.81, 0) in C: the identification's gravity hint.
inline Rig with_gravity(Rig rig) {
  rig.gravity = Vec3(0.0, 9.81, 0.0);
  return rig;
}

/// The true sensor unit of the calibration tests: the simulator's default rig
/// with the IMU 4–6 mm and ≈ 4° away from where the nominal rig puts it, and
/// each marker off by up to 2 mm besides (test_identification).
inline Rig true_sensor_unit() {
  Rig rig = sim::default_rig();
  const Quat R = rotvec_to_quat(Vec3(0.03, -0.04, 0.05));
  const Vec3 t(0.004, -0.003, 0.005);
  const Vec3 extra[3] = {Vec3(0.0015, -0.001, 0.0005), Vec3(-0.001, 0.0012, -0.0015), Vec3(0.0005, 0.0015, 0.001)};
  for (std::size_t i = 0; i < rig.markers.size(); ++i) rig.markers[i] = R * rig.markers[i] + t + extra[i];
  return rig;
}

// ---------------------------------------------------------------------------
// The estimator tests: configuration, random states, inputs and errors.
// ---------------------------------------------------------------------------

/// The noise densities of the estimator tests, gravity off the camera axes.
inline FilterConfig filter_config() {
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
  return draws<3>(n, g);
}
inline Vec15 randn15(std::mt19937_64& g) {
  std::normal_distribution<double> n(0.0, 1.0);
  return draws<15>(n, g);
}
inline Quat random_quat(std::mt19937_64& g) {
  std::normal_distribution<double> n(0.0, 1.0);
  const Vec4 c = draws<4>(n, g).normalized();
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

/// A moving state with a gyro bias (the online-calibration Jacobians).
inline NavState moving_state() {
  NavState x;
  x.p = Vec3(0.03, -0.02, 0.95);
  x.v = Vec3(0.4, -0.2, 0.3);
  x.q = Quat(Eigen::AngleAxisd(0.4, Vec3(0.2, 1.0, -0.3).normalized())).normalized();
  x.bw = Vec3(0.01, -0.02, 0.005);
  return x;
}

/// Online calibration of both the time offset and the IMU position.
inline OnlineCalibrationOptions both_on() {
  OnlineCalibrationOptions o;
  o.time_offset = true;
  o.imu_position = true;
  return o;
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
inline double chi2_quantile_wh(double k, double z) {
  const double h = 2.0 / (9.0 * k);
  const double c = 1.0 - h + z * std::sqrt(h);
  return k * c * c * c;
}

/// A random symmetric positive definite 15×15 matrix (L Lᵀ + I, symmetrised).
inline Mat15 random_spd(std::mt19937_64& g) {
  std::normal_distribution<double> n(0.0, 1.0);
  Mat15 L;
  for (int j = 0; j < 15; ++j)
    for (int i = 0; i < 15; ++i) L(i, j) = n(g);
  Mat15 P = L * L.transpose() + Mat15::Identity();
  return 0.5 * (P + P.transpose());
}

/// Max |m_ij|, for reporting.
inline double max_abs(const Eigen::MatrixXd& m) { return m.cwiseAbs().maxCoeff(); }

// ---------------------------------------------------------------------------
// The estimator scenario: analytic motion, exact held-input truth, noisy
// sensors, known associations (no simulator, no decoder, no tracker).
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

/// The noiseless image of every marker of the pose x in every camera that sees it.
inline std::vector<MarkerObs> exact_observations(const Rig& rig, const NavState& x) {
  std::vector<MarkerObs> obs;
  for (int i = 0; i < rig.n_markers(); ++i)
    for (int c = 0; c < rig.n_cameras(); ++c) {
      const Vec3 Xc = rig.extrinsics[static_cast<std::size_t>(c)].apply(x.p + x.q * rig.markers[static_cast<std::size_t>(i)]);
      Vec2 px;
      if (rig.cameras[static_cast<std::size_t>(c)].project(Xc, &px)) obs.push_back(MarkerObs{i, c, px});
    }
  return obs;
}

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
    meas.accel += sa * draws<3>(n01, g);
    meas.gyro += sw * draws<3>(n01, g);
    d.imu.push_back(meas);
    kalman::propagate_nominal(x, truth_u, dt, cfg.gravity);
    x.ba += sab * draws<3>(n01, g);
    x.bw += swb * draws<3>(n01, g);
    d.truth.push_back(x);
    if ((k + 1) % o.imu_per_frame == 0) {
      FrameData fr;
      fr.t = (k + 1) * dt;
      fr.truth = x;
      fr.obs = exact_observations(rig, x);
      for (MarkerObs& o : fr.obs) o.px += sy * draws<2>(n01, g);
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
// Simulator scenarios.
// ---------------------------------------------------------------------------

/// The simulator's rail scenario (test_tracker; test_online_calibration with seed 3).
inline sim::ScenarioConfig rail(double duration, std::uint64_t seed = 1) {
  sim::ScenarioConfig c;
  c.kind = sim::ScenarioKind::Rail;
  c.duration = duration;
  c.seed = seed;
  return c;
}

}  // namespace oitrack::fixtures
