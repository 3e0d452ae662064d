// Estimator-core micro-benchmarks (Google Benchmark). Targets on the 2-core
// reference machine, portable build (the kernels pick AVX2 + FMA at run time,
// see covariance_kernels.hpp): BM_RIEKF_Predict ≤ 1 µs median (one propagate
// at 250 Hz), BM_RIEKF_Correct_3x2 ≤ 3 µs median (3 markers × 2 cameras, one
// batch). MEKF and indirect EKF equivalents for comparison, and the covariance
// step alone: dense Eigen Φ P Φᵀ vs the structured kernel (dispatched and
// baseline-ISA). The _Calib variants run with the online calibration on
// (time offset and IMU position: the 19-state augmentation of
// online_calibration.hpp); targets ≤ 1.5 µs and ≤ 4 µs.
//
// BM_Replay_Rail_*: the whole tracker over 20 s of the rail scenario.
//
//   oitrack_bench --benchmark_repetitions=5 [--benchmark_filter=RIEKF]
#include <benchmark/benchmark.h>

#include <vector>

#include "oitrack/filter/indirect_ekf.hpp"
#include "oitrack/filter/marker_filter.hpp"
#include "oitrack/filter/nominal_propagation.hpp"
#include "oitrack/filter/mekf.hpp"
#include "oitrack/filter/replay.hpp"
#include "oitrack/filter/riekf.hpp"
#include "oitrack/sim/scenario.hpp"

namespace {

using namespace oitrack;

Rig bench_rig() {
  Rig rig;
  Camera c0(1330.0, 1325.0, 512.0, 384.0, 1024, 768), c1(1320.0, 1318.0, 505.0, 390.0, 1024, 768);
  const double d0[5] = {-0.12, 0.08, 1.2e-3, -8e-4, 0.02};
  const double d1[5] = {-0.09, 0.05, -6e-4, 9e-4, -0.01};
  c0.set_distortion(d0, 5);
  c1.set_distortion(d1, 5);
  rig.cameras = {c0, c1};
  Extrinsic e1;
  e1.R = Eigen::AngleAxisd(-0.25, Vec3::UnitY()).toRotationMatrix();
  e1.T = -e1.R * Vec3(0.25, 0.01, 0.0);
  rig.extrinsics = {Extrinsic{}, e1};
  rig.markers = {Vec3(0.06, 0.0, 0.0), Vec3(-0.03, 0.05, 0.0), Vec3(-0.02, -0.04, 0.03)};
  return rig;
}

NavState bench_state() {
  NavState x;
  x.p = Vec3(0.01, -0.02, 1.0);
  x.v = Vec3(0.1, 0.05, -0.02);
  x.q = Quat(Eigen::AngleAxisd(0.4, Vec3(0.3, 0.8, 0.2).normalized()));
  x.ba = Vec3(0.02, -0.03, 0.01);
  x.bw = Vec3(0.002, 0.001, -0.003);
  return x;
}

Mat15 bench_cov() {
  Vec15 d;
  d << Vec3::Constant(1e-6), Vec3::Constant(1e-4), Vec3::Constant(1e-5), Vec3::Constant(1e-3), Vec3::Constant(1e-5);
  return d.asDiagonal();
}

ImuSample bench_imu() {
  ImuSample u;
  u.accel = Vec3(0.3, -9.7, 0.8);
  u.gyro = Vec3(0.4, -0.3, 0.6);
  return u;
}

/// One propagate over 4 ms (250 Hz). P grows without corrections; restore
/// every 4096 steps keeps it in range (amortised, < 1 ns per step).
OnlineCalibrationOptions calib_on() {
  OnlineCalibrationOptions o;
  o.time_offset = true;
  o.imu_position = true;
  return o;
}

template <class F>
void predict(benchmark::State& st, bool calib = false, const FilterConfig& cfg = FilterConfig{}) {
  F f(bench_rig(), cfg);
  if (calib) f.enable_calibration(calib_on());
  const NavState x0 = bench_state();
  const Mat15 P0 = bench_cov();
  f.initialize(x0, P0, 0.0);
  const CalibrationBlock* cb = f.calibration();
  const CalibrationBlock cal0 = cb ? *cb : CalibrationBlock{};
  const ImuSample u = bench_imu();
  int k = 0;
  for (auto _ : st) {
    f.propagate(u, 0.004);
    benchmark::DoNotOptimize(f.covariance().data());
    if (++k == 4096) {
      f.restore(x0, P0, 0.0);
      if (cb) f.set_calibration(cal0);
      k = 0;
    }
  }
}

/// One batch correction of 3 markers × 2 cameras (12 rows), pixels 0.3 px
/// off the prediction. The prior is restored every iteration (included in the
/// timing; see BM_Restore for its share).
template <class F>
void correct_3x2(benchmark::State& st, bool calib = false) {
  F f(bench_rig(), FilterConfig{});
  if (calib) f.enable_calibration(calib_on());
  const NavState x0 = bench_state();
  const Mat15 P0 = bench_cov();
  f.initialize(x0, P0, 0.0);
  f.set_exposure(0.0, bench_imu().gyro, bench_imu().gyro);
  const CalibrationBlock* cb = f.calibration();
  const CalibrationBlock cal0 = cb ? *cb : CalibrationBlock{};
  std::vector<MarkerObs> obs;
  for (int i = 0; i < 3; ++i)
    for (int c = 0; c < 2; ++c) {
      Vec2 y;
      if (f.predict_observation(i, c, &y, nullptr)) obs.push_back(MarkerObs{i, c, y + Vec2(0.3, -0.2)});
    }
  if (obs.size() != 6) st.SkipWithError("bench scenario: not all markers visible");
  for (auto _ : st) {
    f.restore(x0, P0, 0.0);
    if (cb) f.set_calibration(cal0);
    const CorrectionResult r = f.correct(obs.data(), static_cast<int>(obs.size()));
    benchmark::DoNotOptimize(r);
    benchmark::DoNotOptimize(f.state().p.data());
  }
}

void BM_RIEKF_Predict(benchmark::State& st) { predict<Riekf>(st); }
void BM_RIEKF_Correct_3x2(benchmark::State& st) { correct_3x2<Riekf>(st); }
void BM_RIEKF_Predict_Calib(benchmark::State& st) { predict<Riekf>(st, true); }
// As the tracker runs it: the rig's figures with its (default) sensitivity
// errors, so every step's noise grows with the motion, and the calibration on.
void BM_RIEKF_Predict_Tracker(benchmark::State& st) { predict<Riekf>(st, true, FilterConfig::from_rig(bench_rig())); }
void BM_RIEKF_Correct_3x2_Calib(benchmark::State& st) { correct_3x2<Riekf>(st, true); }
void BM_MEKF_Predict(benchmark::State& st) { predict<Mekf>(st); }
void BM_MEKF_Correct_3x2(benchmark::State& st) { correct_3x2<Mekf>(st); }
void BM_IndirectEKF_Correct_3x2(benchmark::State& st) { correct_3x2<IndirectEkf>(st); }

void BM_Restore(benchmark::State& st) {
  Riekf f(bench_rig(), FilterConfig{});
  const NavState x0 = bench_state();
  const Mat15 P0 = bench_cov();
  f.initialize(x0, P0, 0.0);
  for (auto _ : st) {
    f.restore(x0, P0, 0.0);
    benchmark::DoNotOptimize(f.covariance().data());
  }
}

/// The covariance step alone: dense Φ P Φᵀ vs the structured SIMD kernel.
/// P is reset every 4096 steps (repeated products without Q_d would drift
/// into subnormal or huge values, whose arithmetic is much slower).
template <class Step>
void covariance_steps(benchmark::State& st, Step&& step) {
  const Mat15 P0 = bench_cov();
  Mat15 P = P0;
  int k = 0;
  for (auto _ : st) {
    step(P);
    benchmark::DoNotOptimize(P.data());
    if (++k == 4096) {
      P = P0;
      k = 0;
    }
  }
}

void BM_CovarianceDense(benchmark::State& st) {
  Riekf f(bench_rig(), FilterConfig{});
  f.initialize(bench_state(), bench_cov(), 0.0);
  Mat15 F, Qd;
  f.discretize(bench_imu(), 0.004, &F, &Qd);
  covariance_steps(st, [&](Mat15& P) {
    const Mat15 T = F * P;
    P.noalias() = T * F.transpose();
  });
}

void BM_CovarianceStructured(benchmark::State& st) {
  const riekf::Lin l = riekf::Model::linearize(bench_state(), bench_imu(), 0.004);
  const kalman::StructuredPhi F = riekf::Model::transition(l);
  covariance_steps(st, [&](Mat15& P) { kalman::propagate_covariance(P, F); });
}

/// The same kernel restricted to the baseline ISA (what OITRACK_SIMD=generic
/// or a CPU without AVX2 + FMA runs).
void BM_CovarianceStructuredGeneric(benchmark::State& st) {
  const riekf::Lin l = riekf::Model::linearize(bench_state(), bench_imu(), 0.004);
  const kalman::PhiBlocks F = riekf::Model::transition(l).blocks();
  covariance_steps(st, [&](Mat15& P) {
    kalman::PaddedMat15 out;
    kalman::simd::phi_p_phit_generic(P.data(), F, &out);
    kalman::simd::store_upper_symmetric_generic(out, P.data());
  });
}

/// The whole tracker in C++ (decoder, association, late frames re-applied at
/// their exposure, the default online calibration), as oitrack.replay runs
/// it less the numpy arrays: 20 s of the rail scenario per iteration;
/// items are IMU samples (items_per_second: IMU samples/s).
void replay_rail(benchmark::State& st, EstimatorKind kind) {
  sim::ScenarioConfig c;
  c.kind = sim::ScenarioKind::Rail;
  c.duration = 20.0;
  c.seed = 1;
  const sim::ScenarioOutput out = sim::run_scenario(c);
  TrackerOptions opt;
  opt.kind = kind;
  std::size_t poses = 0;
  for (auto _ : st) {
    const ReplayResult r = replay(out.rig, out.stream.data(), out.stream.size(), opt, ReplayOptions{});
    poses = r.n;
    benchmark::DoNotOptimize(r.p.data());
  }
  if (poses + 10 < out.t.size()) st.SkipWithError("replay: poses missing");
  st.SetItemsProcessed(static_cast<std::int64_t>(st.iterations()) * static_cast<std::int64_t>(out.t.size()));
}
void BM_Replay_Rail_RIEKF(benchmark::State& st) { replay_rail(st, EstimatorKind::RIEKF); }
void BM_Replay_Rail_MEKF(benchmark::State& st) { replay_rail(st, EstimatorKind::MEKF); }

}  // namespace

BENCHMARK(BM_RIEKF_Predict);
BENCHMARK(BM_RIEKF_Correct_3x2);
BENCHMARK(BM_RIEKF_Predict_Calib);
BENCHMARK(BM_RIEKF_Predict_Tracker);
BENCHMARK(BM_RIEKF_Correct_3x2_Calib);
BENCHMARK(BM_MEKF_Predict);
BENCHMARK(BM_MEKF_Correct_3x2);
BENCHMARK(BM_IndirectEKF_Correct_3x2);
BENCHMARK(BM_Restore);
BENCHMARK(BM_CovarianceDense);
BENCHMARK(BM_CovarianceStructured);
BENCHMARK(BM_CovarianceStructuredGeneric);
BENCHMARK(BM_Replay_Rail_RIEKF)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Replay_Rail_MEKF)->Unit(benchmark::kMillisecond);
