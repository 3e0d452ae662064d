// The simulator: trajectories, IMU, cameras, scenario streams, BROAD conversion.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <set>
#include <vector>

#include "fixtures.hpp"
#include "oitrack/io/frame_measurements.hpp"
#include "oitrack/io/wire_decoder.hpp"
#include "oitrack/model/measurement.hpp"
#include "oitrack/sim/broad.hpp"
#include "oitrack/sim/camera_sim.hpp"
#include "oitrack/sim/imu_sim.hpp"
#include "oitrack/sim/sampled_trajectory.hpp"
#include "oitrack/sim/scenario.hpp"
#include "oitrack/sim/trajectory.hpp"

namespace test_sim {  // one namespace per test file: the files also build as one unity translation unit

using namespace oitrack;
using namespace oitrack::sim;

namespace {

// Central differences of the analytic quantities, compared with the next
// derivative the trajectory reports.
void expect_derivatives(const Trajectory& tr, double t, double h, double tol_rel, const char* what) {
  SCOPED_TRACE(std::string(what) + " at t = " + std::to_string(t));
  const TruthSample s = tr.at(t), sm = tr.at(t - h), sp = tr.at(t + h);
  ASSERT_TRUE(s.finite());
  auto close = [&](const Vec3& analytic, const Vec3& fd, const char* name) {
    const double scale = std::max(1e-3, analytic.norm());
    EXPECT_LT((analytic - fd).norm(), tol_rel * scale + 1e-7)
        << name << ": analytic " << analytic.transpose() << " vs FD " << fd.transpose();
  };
  close(s.v, (sp.p - sm.p) / (2 * h), "v = dp/dt");
  close(s.a, (sp.v - sm.v) / (2 * h), "a = dv/dt");
  close(s.w_body, quat_to_rotvec(sm.q.conjugate() * sp.q) / (2 * h), "w_body from q");
  close(s.alpha_body, (sp.w_body - sm.w_body) / (2 * h), "alpha = dw/dt");
  EXPECT_NEAR(s.q.norm(), 1.0, 1e-12);
}

std::vector<Frame> decode(const ScenarioOutput& out, DecoderStats* st = nullptr) {
  return decode_all(out.stream.data(), out.stream.size(), out.rig.n_cameras(), st);
}

}  // namespace

// --- trajectories ------------------------------------------------------------

TEST(SimTrajectory, StaticHasZeroDerivatives) {
  const auto tr = make_static();
  const TruthSample s = tr->at(3.0);
  EXPECT_EQ(s.v.norm(), 0.0);
  EXPECT_EQ(s.a.norm(), 0.0);
  EXPECT_EQ(s.w_body.norm(), 0.0);
  expect_derivatives(*tr, 1.0, 1e-4, 1e-6, "static");
}

TEST(SimTrajectory, RailDerivativesMatchFiniteDifferences) {
  const auto tr = make_rail(RailParams{}, 30.0, 7);
  int moving = 0;
  for (double t = 2.05; t < 30.0; t += 0.613) {
    if (tr->at(t).v.norm() > 1e-3) ++moving;
    expect_derivatives(*tr, t, 1e-5, 2e-4, "rail");
  }
  EXPECT_GT(moving, 10);
}

TEST(SimTrajectory, RailStrokesStayOnTheRail) {
  RailParams prm;
  const auto tr = make_rail(prm, 60.0, 3);
  double s_min = 1, s_max = -1, v_max = 0;
  for (double t = 0; t < 60.0; t += 0.01) {
    const TruthSample s = tr->at(t);
    const double c = tr->carriage(t).x;
    s_min = std::min(s_min, c);
    s_max = std::max(s_max, c);
    v_max = std::max(v_max, s.v.norm());
    // Position along the rail is the resolver's reading; lateral wobble is small.
    const Vec3 rel = s.p - tr->origin();
    EXPECT_NEAR(rel.dot(tr->direction()), c, 1e-9);
    EXPECT_LT((rel - tr->direction() * c).norm(), 1e-3);
    // The face stays towards the cameras.
    EXPECT_LT(quat_distance(s.q, facing_cameras()), 2.0 * kDeg);
  }
  EXPECT_GE(s_min, -prm.half_length - 1e-12);
  EXPECT_LE(s_max, prm.half_length + 1e-12);
  EXPECT_GT(s_max - s_min, 0.1);
  EXPECT_GT(v_max, prm.min_speed);
  EXPECT_LE(v_max, prm.max_speed * 1.01);
  // At rest at the start: no motion at all (the tracker's gravity init).
  EXPECT_EQ(tr->at(1.0).v.norm(), 0.0);
  EXPECT_EQ(tr->at(1.0).w_body.norm(), 0.0);
  // Mostly along camera y.
  EXPECT_GT(std::abs(tr->direction().y()), 0.99);
}

TEST(SimTrajectory, SinusoidDerivativesMatchFiniteDifferences) {
  SinusoidParams prm;
  prm.axis = Vec3(1, 1, 0);
  prm.frequency = 2.0;
  prm.amplitude = 0.03;
  prm.rotation_axis = Vec3(0.3, 0.2, 1);
  prm.rotation_amplitude = 15 * kDeg;
  prm.rotation_frequency = 1.5;
  prm.rest_start = 0.5;
  const auto tr = make_sinusoid(prm);
  for (double t = 0.13; t < 5.0; t += 0.37) expect_derivatives(*tr, t, 1e-5, 2e-5, "sinusoid");
  // Pure sinusoid after the ramp: peak acceleration A·ω².
  double amax = 0;
  for (double t = 2.0; t < 4.0; t += 1e-3) amax = std::max(amax, tr->at(t).a.norm());
  EXPECT_NEAR(amax, 0.03 * std::pow(2 * kPi * 2.0, 2), 1e-3);
}

TEST(SimTrajectory, HandheldDerivativesMatchFiniteDifferences) {
  const auto tr = make_handheld(HandheldParams{}, 11);
  for (double t = 0.21; t < 20.0; t += 0.77) expect_derivatives(*tr, t, 1e-5, 2e-5, "handheld");
}

TEST(SimTrajectory, HandheldStaysInViewAndInBounds) {
  HandheldParams prm;
  const auto tr = make_handheld(prm, 5);
  const Rig rig = default_rig();
  double amp_p = 0, amp_q = 0;
  for (double t = 0; t < 60.0; t += 0.05) {
    const TruthSample s = tr->at(t);
    amp_p = std::max(amp_p, (s.p - prm.center).cwiseAbs().maxCoeff());
    amp_q = std::max(amp_q, quat_distance(s.q, prm.attitude));
    for (int c = 0; c < 2; ++c)
      for (const Vec3& m : rig.markers) {
        Vec2 px;
        EXPECT_TRUE(marker_pixel(rig, c, s.p, s.q, m, &px)) << "t = " << t;
      }
  }
  EXPECT_LE(amp_p, prm.position_amplitude + 1e-12);
  EXPECT_GT(amp_p, 0.01);
  EXPECT_GT(amp_q, 8 * kDeg);
  EXPECT_LT(amp_q, 60 * kDeg);
}

TEST(SimTrajectory, SampledInterpolatesAndDifferentiates) {
  const auto src = make_handheld(HandheldParams{}, 2);
  std::vector<double> t;
  std::vector<Vec3> p;
  std::vector<Quat> q;
  for (int k = 0; k <= 1000; ++k) {
    const TruthSample s = src->at(0.01 * k);
    t.push_back(s.t);
    p.push_back(s.p);
    q.push_back(s.q);
  }
  // A gap of lost samples.
  for (int k = 500; k < 505; ++k) p[static_cast<std::size_t>(k)].setConstant(std::nan(""));
  const auto tr = make_sampled(t, p, q);
  for (double tt = 2.0037; tt < 9.9; tt += 0.0713) {
    const TruthSample s = tr->at(tt), ref = src->at(tt);
    if (tt > 4.98 && tt < 5.06) {
      EXPECT_FALSE(s.finite()) << tt;
      continue;
    }
    ASSERT_TRUE(s.finite()) << tt;
    EXPECT_LT((s.p - ref.p).norm(), 2e-5);
    EXPECT_LT((s.v - ref.v).norm(), 5e-3);
    EXPECT_LT(quat_distance(s.q, ref.q), 1e-4);
    // Slerp: the interval's mean rate (off by about α·Δt/2).
    EXPECT_LT((s.w_body - ref.w_body).norm(), 0.05);
    // Inside an interval the reported derivatives are the interpolant's.
    const double from_knot = std::abs(tt * 100.0 - std::round(tt * 100.0)) / 100.0;
    if (from_knot > 1e-5) expect_derivatives(*tr, tt, 1e-6, 1e-4, "sampled");
  }
  EXPECT_FALSE(tr->at(-1.0).finite());
  EXPECT_FALSE(tr->at(11.0).finite());
  EXPECT_THROW(make_sampled({0.0, 0.0}, {Vec3::Zero(), Vec3::Zero()}, {Quat::Identity(), Quat::Identity()}), Error);
}

// --- IMU ---------------------------------------------------------------------

TEST(SimImu, AtRestReadsGravityUp) {
  const auto tr = make_static();
  ImuSimParams prm;
  prm.spec.gyro_noise = prm.spec.accel_noise = prm.spec.gyro_bias_walk = prm.spec.accel_bias_walk = 0.0;
  ImuSimulator imu(prm, 1);
  const TruthSample s = tr->at(0.5);
  const ImuReading r = imu.step(s);
  const Vec3 expect = -(s.q.conjugate() * prm.gravity);
  EXPECT_LT((r.clean.accel - expect).norm(), 1e-12);
  EXPECT_NEAR(r.clean.accel.norm(), 9.81, 1e-12);
  // Facing the cameras the body y axis points up (−y in C): +9.81 on y.
  EXPECT_NEAR(r.clean.accel.y(), 9.81, 1e-12);
  // "Up" in B is −R(q)ᵀĝ: the accelerometer points there.
  const Vec3 up_b = -(s.q.conjugate() * prm.gravity.normalized());
  EXPECT_NEAR(r.clean.accel.dot(up_b), 9.81, 1e-12);
  EXPECT_EQ(r.counts.accel[1], static_cast<std::int16_t>(std::lround(9.81 / kAdisAccelScale)));
  EXPECT_EQ(r.counts.gyro[0], 0);
}

TEST(SimImu, NoiseStdMatchesDensityTimesSqrtRate) {
  const auto tr = make_static();
  ImuSimParams prm;
  prm.spec.rate_hz = 1000.0;
  prm.spec.gyro_bias_walk = prm.spec.accel_bias_walk = 0.0;
  ImuSimulator imu(prm, 42);
  const int n = 40000;
  Vec3 sw = Vec3::Zero(), sw2 = Vec3::Zero(), sa = Vec3::Zero(), sa2 = Vec3::Zero();
  for (int k = 0; k < n; ++k) {
    const ImuReading r = imu.step(tr->at(k / 1000.0));
    const Vec3 ew = r.noisy.gyro - r.clean.gyro, ea = r.noisy.accel - r.clean.accel;
    sw += ew;
    sw2 += ew.cwiseProduct(ew);
    sa += ea;
    sa2 += ea.cwiseProduct(ea);
  }
  const double sig_w = kAdisGyroNoise * std::sqrt(1000.0), sig_a = kAdisAccelNoise * std::sqrt(1000.0);
  EXPECT_NEAR(imu.gyro_sigma(), sig_w, 1e-15);
  for (int k = 0; k < 3; ++k) {
    EXPECT_NEAR(std::sqrt(sw2[k] / n - std::pow(sw[k] / n, 2)), sig_w, 0.03 * sig_w);
    EXPECT_NEAR(std::sqrt(sa2[k] / n - std::pow(sa[k] / n, 2)), sig_a, 0.03 * sig_a);
  }
}

TEST(SimImu, BiasStartsWhereGivenAndWalks) {
  const auto tr = make_static();
  ImuSimParams prm;
  prm.accel_bias0 = Vec3(-0.3, -0.1, -0.2);
  prm.gyro_bias0 = Vec3(0.01, 0.005, 0.0);
  prm.spec.accel_bias_walk = 0.01;
  ImuSimulator imu(prm, 9);
  const double dt = 1.0 / 250.0;
  ImuReading prev = imu.step(tr->at(0.0));
  EXPECT_EQ(prev.accel_bias, prm.accel_bias0);
  EXPECT_EQ(prev.gyro_bias, prm.gyro_bias0);
  double s2 = 0;
  const int n = 20000;
  for (int k = 1; k <= n; ++k) {
    const ImuReading r = imu.step(tr->at(k * dt));
    s2 += (r.accel_bias - prev.accel_bias).squaredNorm() / 3.0;
    prev = r;
  }
  EXPECT_NEAR(std::sqrt(s2 / n), 0.01 * std::sqrt(dt), 0.03 * 0.01 * std::sqrt(dt));
  Vec3 ba, bw;
  random_initial_biases(5, &ba, &bw);
  for (int k = 0; k < 3; ++k) {
    EXPECT_GE(ba[k], -0.4);
    EXPECT_LE(ba[k], 0.0);
    EXPECT_GE(bw[k], 0.0);
    EXPECT_LE(bw[k], 0.7 * kDeg);
  }
}

TEST(SimImu, QuantisationRoundsAndSaturates) {
  bool sat = false;
  EXPECT_EQ(to_count(1.0, 0.3, 32767, &sat), 3);
  EXPECT_EQ(to_count(1.06, 0.3, 32767, &sat), 4);
  EXPECT_EQ(to_count(-1.06, 0.3, 32767, &sat), -4);
  EXPECT_FALSE(sat);
  EXPECT_EQ(to_count(1e9, 0.3, 32767, &sat), 32767);
  EXPECT_TRUE(sat);
  sat = false;
  EXPECT_EQ(to_count(-1e9, 0.3, 8191, &sat), -8191);
  EXPECT_TRUE(sat);
  const ImuSpec spec = adis16355_spec();
  const Vec3 g(0.1234, -0.5, 2.0), a(9.81, -3.3, 0.01);
  const ImuPayload p = quantize_imu(g, a, spec.gyro_scale, spec.accel_scale);
  const ImuSample s = dequantize_imu(p, spec, 0.0);
  EXPECT_LE((s.gyro - g).cwiseAbs().maxCoeff(), 0.5 * spec.gyro_scale + 1e-15);
  EXPECT_LE((s.accel - a).cwiseAbs().maxCoeff(), 0.5 * spec.accel_scale + 1e-15);
  // The simulator saturates a huge rotation rate at the limit.
  SinusoidParams fast;
  fast.rotation_amplitude = 3.0;
  fast.rotation_frequency = 10.0;  // peak 188 rad/s > 41.9 rad/s full scale
  ImuSimParams prm;
  ImuSimulator imu(prm, 1);
  const auto tr = make_sinusoid(fast);
  bool any = false;
  for (double t = 0; t < 0.2; t += 0.004) any = any || imu.step(tr->at(t)).saturated;
  EXPECT_TRUE(any);
}

// --- cameras -----------------------------------------------------------------

TEST(SimCamera, NoiselessProjectionEqualsCameraProject) {
  const Rig rig = fixtures::default_rig_distorted();
  CameraSimParams prm;
  prm.pixel_noise = 0.0;
  prm.shuffle = false;
  CameraSimulator cs(rig, prm, 3);
  const auto tr = make_handheld(HandheldParams{}, 4);
  int n = 0;
  for (int f = 0; f < 50; ++f) {
    const TruthSample s = tr->at(0.1 + 0.2 * f);
    const CameraShot shot = cs.shoot(s.p, s.q, s.t, f);
    for (const LabelledObs& o : shot.obs) {
      Vec2 px;
      const Vec3 m = s.p + s.q * rig.markers[static_cast<std::size_t>(o.marker)];
      ASSERT_TRUE(rig.cameras[static_cast<std::size_t>(o.camera)].project(
          rig.extrinsics[static_cast<std::size_t>(o.camera)].apply(m), &px));
      EXPECT_EQ(o.px_true, px);
      EXPECT_LE((o.px_meas - px).cwiseAbs().maxCoeff(), 1.0 / 32.0 + 1e-12);
      ASSERT_GE(o.slot, 0);
      const RawBlob& b = shot.payload.blob(o.camera, o.slot);
      EXPECT_EQ(b.x_px(), o.px_meas.x());
      EXPECT_EQ(b.y_px(), o.px_meas.y());
      EXPECT_GT(b.size, 0);
      ++n;
    }
    EXPECT_EQ(static_cast<int>(shot.obs.size()), 6);  // 3 markers × 2 cameras, all in view
  }
  EXPECT_EQ(n, 300);
}

TEST(SimCamera, PixelNoiseHasTheRigStd) {
  const Rig rig = default_rig();
  CameraSimParams prm;
  prm.pixel_noise = 0.5;
  CameraSimulator cs(rig, prm, 8);
  const TruthSample s = make_static()->at(0.0);
  double s2 = 0, s1 = 0;
  int n = 0;
  for (int f = 0; f < 3000; ++f)
    for (const LabelledObs& o : cs.shoot(s.p, s.q, 0.0, f).obs) {
      const Vec2 e = o.px_meas - o.px_true;
      s1 += e.x() + e.y();
      s2 += e.squaredNorm();
      n += 2;
    }
  EXPECT_NEAR(std::sqrt(s2 / n), std::sqrt(0.25 + 1.0 / (12 * 256)), 0.01);
  EXPECT_NEAR(s1 / n, 0.0, 0.01);
}

TEST(SimCamera, FieldOfViewDropsPointsOutsideAndBehind) {
  const Rig rig = default_rig();
  CameraSimParams prm;
  prm.pixel_noise = 0.0;
  CameraSimulator cs(rig, prm, 1);
  // Far to the right: outside both images (x/z ≈ 0.55 in camera 0 and 0.57 in
  // camera 1, against tan 21° ≈ 0.38).
  const Quat q = facing_cameras();
  CameraShot shot = cs.shoot(Vec3(0.5, 0.0, 0.9), q, 0.0, 0);
  EXPECT_TRUE(shot.obs.empty());
  for (int c = 0; c < 2; ++c)
    for (int k = 0; k < 4; ++k) EXPECT_TRUE(shot.payload.blob(c, k).empty());
  // Behind the cameras.
  shot = cs.shoot(Vec3(0.0, 0.0, -0.9), q, 0.0, 0);
  EXPECT_TRUE(shot.obs.empty());
  // Off-centre but in view: every reported blob is a valid in-image projection.
  shot = cs.shoot(Vec3(0.3, 0.0, 1.2), q, 0.0, 0);
  for (const LabelledObs& o : shot.obs) {
    Vec2 px;
    EXPECT_TRUE(marker_pixel(rig, o.camera, Vec3(0.3, 0.0, 1.2), q, rig.markers[static_cast<std::size_t>(o.marker)], &px));
    EXPECT_TRUE(rig.cameras[static_cast<std::size_t>(o.camera)].in_image(o.px_meas));
  }
  // Partly out of view: markers near the bottom image edge are cut one by one.
  std::set<std::size_t> counts;
  for (double y = 0.25; y < 0.45; y += 0.005) counts.insert(cs.shoot(Vec3(-0.05, y, 0.9), q, 0.0, 0).obs.size());
  EXPECT_GE(counts.size(), 3u);
}

TEST(SimCamera, SlotLimitAndSpuriousBlobs) {
  Rig rig = default_rig();
  rig.markers = {Vec3(0.06, 0, 0.02), Vec3(-0.03, 0.05, 0.02), Vec3(-0.03, -0.05, 0.02),
                 Vec3(0.0, 0.07, 0.0),  Vec3(0.05, 0.05, 0.0),  Vec3(-0.06, 0.0, 0.01)};
  CameraSimParams prm;
  prm.slots = 4;
  CameraSimulator cs(rig, prm, 2);
  const TruthSample s = make_static()->at(0.0);
  std::set<int> dropped_markers;
  for (int f = 0; f < 40; ++f) {
    const CameraShot shot = cs.shoot(s.p, s.q, 0.0, f);
    EXPECT_EQ(shot.obs.size(), 12u);
    for (int c = 0; c < 2; ++c) {
      int in_slots = 0, dropped = 0;
      for (const LabelledObs& o : shot.obs)
        if (o.camera == c) (o.slot >= 0 ? in_slots : dropped)++;
      EXPECT_EQ(in_slots, 4);
      EXPECT_EQ(dropped, 2);
      for (int k = 0; k < 4; ++k) EXPECT_FALSE(shot.payload.blob(c, k).empty());
    }
    for (const LabelledObs& o : shot.obs)
      if (o.slot < 0) dropped_markers.insert(o.marker);
  }
  EXPECT_GE(dropped_markers.size(), 4u);  // which ones are lost varies
  // Spurious blobs: marker −1, anywhere in the image.
  CameraSimParams sp;
  sp.spurious_rate = 2.0;
  sp.slots = 8;
  CameraSimulator cs2(default_rig(), sp, 3);
  int n_spur = 0, frames = 500;
  for (int f = 0; f < frames; ++f)
    for (const LabelledObs& o : cs2.shoot(s.p, s.q, 0.0, f).obs)
      if (o.marker < 0) {
        ++n_spur;
        EXPECT_TRUE(default_rig().cameras[0].in_image(o.px_meas));
      }
  EXPECT_NEAR(n_spur / (2.0 * frames), 2.0, 0.15);
}

TEST(SimCamera, ShuffledUnlabeledSlotOrder) {
  const Rig rig = default_rig();
  CameraSimulator cs(rig, CameraSimParams{}, 6);
  const TruthSample s = make_static()->at(0.0);
  std::set<std::vector<int>> orders;
  for (int f = 0; f < 60; ++f) {
    const CameraShot shot = cs.shoot(s.p, s.q, 0.0, f);
    std::vector<int> order(3, -1);
    for (const LabelledObs& o : shot.obs)
      if (o.camera == 0) order[static_cast<std::size_t>(o.slot)] = o.marker;
    orders.insert(order);
  }
  EXPECT_EQ(orders.size(), 6u);  // all 3! orders occur
}

TEST(SimCamera, OcclusionHidesChosenMarkersInChosenCameras) {
  ScenarioConfig c;
  c.kind = ScenarioKind::Static;
  c.duration = 3.0;
  c.occlusions.push_back({1.0, 2.0, 0b010u, 0b01u});  // marker 1 from camera 0
  c.occlusions.push_back({2.5, 2.7, 0xFFFFFFFFu, 0xFFFFFFFFu});  // everything
  const ScenarioOutput out = run_scenario(c);
  std::map<int, int> per_frame;
  for (const LabelledObs& o : out.observations) {
    const double t = out.camera_t[static_cast<std::size_t>(o.frame)];
    const bool hidden1 = t >= 1.0 && t < 2.0 && o.marker == 1 && o.camera == 0;
    const bool all = t >= 2.5 && t < 2.7;
    EXPECT_FALSE(hidden1 || all) << "t = " << t;
    per_frame[o.frame]++;
  }
  for (std::size_t f = 0; f < out.camera_t.size(); ++f) {
    const double t = out.camera_t[f];
    const int expect = (t >= 2.5 && t < 2.7) ? 0 : (t >= 1.0 && t < 2.0) ? 5 : 6;
    EXPECT_EQ(per_frame[static_cast<int>(f)], expect) << "t = " << t;
  }
}

// --- scenarios ---------------------------------------------------------------

TEST(SimScenario, DeterministicPerSeed) {
  ScenarioConfig c;
  c.kind = ScenarioKind::Handheld;
  c.duration = 2.0;
  c.spurious_rate = 0.3;
  c.seed = 77;
  const ScenarioOutput a = run_scenario(c), b = run_scenario(c);
  EXPECT_EQ(a.stream, b.stream);
  EXPECT_EQ(a.rig.to_json(), b.rig.to_json());
  ASSERT_EQ(a.p.size(), b.p.size());
  for (std::size_t i = 0; i < a.p.size(); ++i) EXPECT_EQ(a.p[i], b.p[i]);
  c.seed = 78;
  const ScenarioOutput d = run_scenario(c);
  EXPECT_NE(a.stream, d.stream);
  EXPECT_NE(a.p.back(), d.p.back());
  EXPECT_NE(a.accel_bias.front(), d.accel_bias.front());
}

TEST(SimScenario, StreamDecodesWithCameraFramesAfterLaterImuFrames) {
  for (const double delay : {0.0, 0.012, 0.1}) {
    SCOPED_TRACE("readout delay " + std::to_string(delay));
    ScenarioConfig c;
    c.kind = ScenarioKind::Rail;
    c.duration = 4.0;
    c.readout_delay = delay;
    c.camera_rate = 30.0;  // 250/30: not an integer
    c.camera_phase = 0.0031;
    DecoderStats st;
    const ScenarioOutput out = run_scenario(c);
    const std::vector<Frame> frames = decode(out, &st);
    EXPECT_EQ(st.crc_errors, 0u);
    EXPECT_EQ(st.lost, 0u);
    EXPECT_EQ(st.late_dropped, 0u);
    EXPECT_EQ(st.garbage_bytes, 0u);
    EXPECT_EQ(st.frames_by_type.imu, out.t.size());
    EXPECT_EQ(st.frames_by_type.camera, out.camera_t.size());
    EXPECT_EQ(st.frames_by_type.resolver, out.resolver_t.size());
    EXPECT_EQ(st.frames_by_type.text, 1u);
    ASSERT_EQ(frames.front().type, FrameType::Text);
    EXPECT_EQ(std::string(frames.front().text.bytes.data(), frames.front().text.length), out.banner);
    EXPECT_EQ(out.camera_t.size(), static_cast<std::size_t>(std::floor((4.0 - 0.0031) * 30.0)) + 1);
    double last_imu = -1;
    std::size_t cam = 0, imu = 0;
    for (std::size_t i = 0; i < frames.size(); ++i) {
      const Frame& f = frames[i];
      if (f.type == FrameType::Imu) {
        EXPECT_NEAR(f.t, out.t[imu], 1e-9);
        ++imu;
        last_imu = f.t;
      } else if (f.type == FrameType::Camera) {
        EXPECT_NEAR(f.t, out.camera_t[cam], 1e-9);
        ++cam;
        // All IMU frames up to t + delay came first, none after it.
        EXPECT_LE(last_imu, f.t + delay + 1e-9);
        if (imu < out.t.size()) {
          EXPECT_GT(out.t[imu], f.t + delay - 1e-9);
        }
        if (delay > 0.0 && imu > 0 && f.t + delay <= out.t.back()) {
          EXPECT_GT(last_imu, f.t + delay - 0.004 - 1e-9);
        }
        EXPECT_EQ(f.camera.cameras, 2);
        EXPECT_EQ(f.camera.slots, 4);
      }
    }
    EXPECT_EQ(cam, out.camera_t.size());
  }
}

TEST(SimScenario, DecodedImuMatchesTruthPlusBiasWithinNoise) {
  ScenarioConfig c;
  c.kind = ScenarioKind::Handheld;
  c.duration = 3.0;
  const ScenarioOutput out = run_scenario(c);
  const std::vector<Frame> frames = decode(out);
  std::size_t k = 0;
  double e_a = 0, e_w = 0;
  for (const Frame& f : frames) {
    if (f.type != FrameType::Imu) continue;
    const ImuSample s = to_imu_sample(f, out.rig.imu);
    e_a += (s.accel - out.imu_clean[k].accel - out.accel_bias[k]).squaredNorm() / 3;
    e_w += (s.gyro - out.imu_clean[k].gyro - out.gyro_bias[k]).squaredNorm() / 3;
    ++k;
  }
  ASSERT_EQ(k, out.t.size());
  const double sa = kAdisAccelNoise * std::sqrt(250.0), sw = kAdisGyroNoise * std::sqrt(250.0);
  EXPECT_NEAR(std::sqrt(e_a / k), std::sqrt(sa * sa + std::pow(kAdisAccelScale, 2) / 12), 0.1 * sa);
  EXPECT_NEAR(std::sqrt(e_w / k), std::sqrt(sw * sw + std::pow(kAdisGyroScale, 2) / 12), 0.1 * sw);
}

TEST(SimScenario, LabelledObservationsMatchTheDecodedBlobs) {
  ScenarioConfig c;
  c.kind = ScenarioKind::Rail;
  c.duration = 3.0;
  c.spurious_rate = 0.5;
  const ScenarioOutput out = run_scenario(c);
  std::vector<Frame> cams;
  for (const Frame& f : decode(out))
    if (f.type == FrameType::Camera) cams.push_back(f);
  ASSERT_EQ(cams.size(), out.camera_t.size());
  int spurious = 0;
  for (const LabelledObs& o : out.observations) {
    if (o.marker < 0) ++spurious;
    if (o.slot < 0) continue;
    const RawBlob& b = cams[static_cast<std::size_t>(o.frame)].camera.blob(o.camera, o.slot);
    EXPECT_EQ(b.x_px(), o.px_meas.x());
    EXPECT_EQ(b.y_px(), o.px_meas.y());
  }
  EXPECT_GT(spurious, 0);
}

TEST(SimScenario, TimestampWrapIsContinuous) {
  ScenarioConfig c;
  c.kind = ScenarioKind::Sinusoid;
  c.duration = 2.0;
  c.t0_us = 0xFFFFFFFFu - 999999u;  // wraps 1 s in
  const ScenarioOutput out = run_scenario(c);
  DecoderStats st;
  const std::vector<Frame> frames = decode(out, &st);
  EXPECT_EQ(st.wraps, 1u);
  EXPECT_EQ(st.late_dropped, 0u);
  std::size_t k = 0;
  for (const Frame& f : frames)
    if (f.type == FrameType::Imu) {
      EXPECT_NEAR(f.t, out.t[k], 1e-9);
      ++k;
    }
  EXPECT_EQ(k, out.t.size());
  EXPECT_NEAR(out.t.back() - out.t.front(), 2.0, 1e-9);
  EXPECT_GT(out.t.back(), kWrapSeconds);
}

TEST(SimScenario, RailResolverAndRig) {
  ScenarioConfig c;
  c.kind = ScenarioKind::Rail;
  c.duration = 20.0;
  c.gravity_in_rig = false;
  c.pixel_noise = 0.8;
  const ScenarioOutput out = run_scenario(c);
  EXPECT_EQ(out.resolver_t.size(), 1001u);
  EXPECT_FALSE(out.rig.gravity.has_value());
  EXPECT_EQ(out.rig.camera.pixel_noise, 0.8);
  EXPECT_NO_THROW(Rig::from_json(out.rig.to_json()));
  // Resolver = carriage position = truth projected on the rail line.
  std::size_t k = 0;
  double max_err = 0, span = 0;
  for (std::size_t r = 0; r < out.resolver_t.size(); ++r) {
    while (k < out.t.size() && out.t[k] < out.resolver_t[r] - 1e-9) ++k;
    ASSERT_NEAR(out.t[k], out.resolver_t[r], 1e-9);
    const double s = (out.p[k] - out.rail_origin).dot(out.rail_direction);
    max_err = std::max(max_err, std::abs(s * 1e6 - out.resolver_um[r]));
    span = std::max(span, std::abs(s));
  }
  EXPECT_LE(max_err, 0.5 + 1e-6);
  EXPECT_GT(span, 0.02);
  // Static and hand-held scenarios have no resolver.
  c.kind = ScenarioKind::Static;
  EXPECT_TRUE(run_scenario(c).resolver_t.empty());
}

TEST(SimScenario, DefaultRigMatchesThePaper) {
  const Rig rig = default_rig();
  ASSERT_EQ(rig.n_cameras(), 2);
  EXPECT_EQ(rig.cameras[0].width, 1024);
  EXPECT_EQ(rig.cameras[0].height, 768);
  EXPECT_NEAR(rig.cameras[1].fx, 1330.0, 1e-12);
  EXPECT_NEAR(rig.extrinsics[1].T.norm(), 0.25, 1e-12);
  EXPECT_NEAR(rig.extrinsics[1].centre().x(), -0.25, 1e-12);  // camera 1 is left of camera 0
  EXPECT_NEAR(quat_angle(Quat(rig.extrinsics[1].R)), 10 * kDeg, 1e-12);
  EXPECT_NEAR(rig.imu.gyro_scale, 0.0012786, 1e-7);
  EXPECT_NEAR(rig.imu.accel_scale, 0.024732, 1e-6);
  EXPECT_NEAR(rig.imu.gyro_noise, 8.7266e-4, 1e-7);
  EXPECT_NEAR(rig.imu.accel_noise, 0.018142, 1e-6);
  EXPECT_EQ(*rig.gravity, Vec3(0, 9.81, 0));
  EXPECT_NO_THROW(rig.validate());
  // The scene centre is seen near the middle of both images.
  for (int c = 0; c < 2; ++c) {
    Vec2 px;
    ASSERT_TRUE(marker_pixel(rig, c, Vec3(-0.05, 0, 0.9), facing_cameras(), Vec3::Zero(), &px));
    EXPECT_LT((px - Vec2(511.5, 383.5)).norm(), 120.0);
  }
}

TEST(SimScenario, BadConfigurationsAreRejectedWithASentence) {
  auto bad = [](auto mutate, const char* fragment) {
    ScenarioConfig c;
    mutate(c);
    try {
      run_scenario(c);
      ADD_FAILURE() << "accepted: " << fragment;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
    }
  };
  bad([](ScenarioConfig& c) { c.duration = -1; }, "duration");
  bad([](ScenarioConfig& c) { c.imu_rate = 0; }, "imu_rate");
  bad([](ScenarioConfig& c) { c.readout_delay = 0.2; }, "readout_delay");
  bad([](ScenarioConfig& c) { c.pixel_noise = -1.0; }, "pixel_noise");
  bad([](ScenarioConfig& c) { c.slots = 30; }, "slots");
  bad([](ScenarioConfig& c) { c.occlusions.push_back({2.0, 1.0}); }, "occlusion");
  EXPECT_THROW(parse_scenario_kind("circle"), Error);
}

TEST(SimScenario, IntegratingTheCleanImuReproducesTheTrajectory) {
  ScenarioConfig c;
  c.kind = ScenarioKind::Handheld;
  c.duration = 10.0;
  c.imu_rate = 1000.0;
  const ScenarioOutput out = run_scenario(c);
  // Strapdown with the exact sample values (trapezoidal in a, midpoint in ω).
  Vec3 p = out.p[0], v = out.v[0];
  Quat q = out.q[0];
  for (std::size_t k = 0; k + 1 < out.t.size(); ++k) {
    const double dt = out.t[k + 1] - out.t[k];
    const Vec3 w_mid = 0.5 * (out.imu_clean[k].gyro + out.imu_clean[k + 1].gyro);
    const Vec3 a0 = q * out.imu_clean[k].accel + out.gravity;
    const Quat q1 = (q * rotvec_to_quat(w_mid * dt)).normalized();
    const Vec3 a1 = q1 * out.imu_clean[k + 1].accel + out.gravity;
    p += v * dt + (a0 / 3.0 + a1 / 6.0) * dt * dt;
    v += 0.5 * (a0 + a1) * dt;
    q = q1;
  }
  EXPECT_LT((p - out.p.back()).norm(), 0.01);
  EXPECT_LT(quat_distance(q, out.q.back()), 1e-3);
}

// --- BROAD -------------------------------------------------------------------

TEST(SimBroad, SyntheticTrialRoundTrip) {
  // A hand-held motion expressed in an ENU frame as if OptiTrack had seen it.
  const auto src = make_handheld(HandheldParams{}, 12);
  const double rate = kBroadRate;
  BroadInput in;
  in.rate = rate;
  const Mat3 R_EC = (Mat3() << 1, 0, 0, 0, 0, 1, 0, -1, 0).finished();  // C→ENU: y down → −Up
  const Vec3 G_enu(0, 0, -9.81);
  for (int k = 0; k < 1500; ++k) {
    const TruthSample s = src->at(k / rate);
    const Quat q_enu = Quat(R_EC) * s.q;
    in.opt_pos.push_back(R_EC * s.p + Vec3(2, 3, 1));
    in.opt_quat.push_back(Vec4(q_enu.w(), q_enu.x(), q_enu.y(), q_enu.z()));
    in.gyro.push_back(s.w_body);
    in.acc.push_back(q_enu.conjugate() * (R_EC * s.a - G_enu));
    in.movement.push_back(k > 400);
  }
  in.opt_pos[700].setConstant(std::nan(""));
  BroadConfig cfg;
  const ScenarioOutput out = broad_to_stream(in, cfg);
  EXPECT_NO_THROW(out.rig.validate());
  EXPECT_LT((out.gravity - Vec3(0, 9.81, 0)).norm(), 1e-12);
  EXPECT_EQ(out.saturated_samples, 0);
  ASSERT_EQ(out.t.size(), 1500u);
  EXPECT_FALSE(out.p[700].allFinite());
  // Truth: the optical pose in C; the IMU agrees with it (R·f + G = a).
  for (std::size_t k = 10; k < 1490; k += 97) {
    if (!out.p[k].allFinite()) continue;
    EXPECT_LT((out.R_C_W * in.opt_pos[k] + out.t_C_W - out.p[k]).norm(), 1e-9);
    const TruthSample s = src->at(k / rate);
    const Vec3 a_c = out.q[k] * in.acc[k] + out.gravity;
    EXPECT_LT((out.R_C_W.transpose() * a_c - R_EC * s.a).norm(), 1e-9);
  }
  // Estimated biases are zero for this clean input.
  EXPECT_LT(out.gyro_bias[0].norm(), 1e-9);
  EXPECT_LT(out.accel_bias[0].norm(), 1e-6);
  // Camera frames at 25 Hz see every marker in both cameras.
  EXPECT_EQ(out.camera_t.size(), static_cast<std::size_t>(std::floor(1499 / rate * 25.0)) + 1);
  std::size_t expect = 0;
  for (std::size_t f = 0; f < out.camera_t.size(); ++f) expect += out.camera_p[f].allFinite() ? 6 : 0;
  EXPECT_EQ(out.observations.size(), expect);
  EXPECT_GT(expect, 6 * (out.camera_t.size() - 2));
  DecoderStats st;
  const auto frames = decode(out, &st);
  EXPECT_EQ(st.frames_by_type.imu, 1500u);
  EXPECT_EQ(st.frames_by_type.camera, out.camera_t.size());
  EXPECT_EQ(st.late_dropped, 0u);
  // The decoded IMU is the input within quantisation.
  std::size_t k = 0;
  for (const Frame& f : frames)
    if (f.type == FrameType::Imu) {
      const ImuSample s = to_imu_sample(f, out.rig.imu);
      EXPECT_LE((s.accel - in.acc[k]).cwiseAbs().maxCoeff(), 0.5 * kMyonAccelScale + 1e-12);
      EXPECT_LE((s.gyro - in.gyro[k]).cwiseAbs().maxCoeff(), 0.5 * kMyonGyroScale + 1e-12);
      ++k;
    }
}

// --- faults (device reset, clock jump, saturation, blackout) ---------------------

namespace {

/// Every frame of a clean simulated stream as sent, each decoded on its own
/// (a fresh Decoder per frame): the raw seq / t_us / payload whatever the
/// decoder's time base would make of the sequence.
std::vector<Frame> raw_frames(const ScenarioOutput& out) {
  std::vector<Frame> v;
  const std::vector<std::uint8_t>& s = out.stream;
  std::size_t pos = 0;
  while (pos < s.size()) {
    EXPECT_TRUE(pos + kHeaderSize + kCrcSize <= s.size() && s[pos] == kSync0 && s[pos + 1] == kSync1) << pos;
    if (pos + 4 > s.size()) break;
    const std::size_t len = kHeaderSize + s[pos + 3] + kCrcSize;
    const auto one = decode_all(s.data() + pos, len, out.rig.n_cameras());
    EXPECT_EQ(one.size(), 1u) << "frame at byte " << pos;
    if (one.size() == 1) v.push_back(one[0]);
    pos += len;
  }
  return v;
}

std::uint32_t wire_us_of(double t_device) {
  return static_cast<std::uint32_t>(static_cast<std::uint64_t>(std::llround(t_device * 1e6)) & 0xFFFFFFFFull);
}

ScenarioConfig fault_base() {
  ScenarioConfig c;
  c.kind = ScenarioKind::Static;
  c.duration = 4.0;
  c.seed = 5;
  return c;
}

}  // namespace

TEST(SimFaults, NoFaultKeepsTheDeviceClockOnTheTimeline) {
  const ScenarioOutput out = run_scenario(fault_base());
  ASSERT_EQ(out.t_device.size(), out.t.size());
  for (std::size_t k = 0; k < out.t.size(); ++k) {
    EXPECT_EQ(out.t_device[k], out.t[k]);
    EXPECT_EQ(out.device_epoch[k], 0);
    EXPECT_EQ(out.imu_sent[k], 1);
    EXPECT_EQ(out.imu_saturated[k], 0);
  }
  EXPECT_EQ(out.reset_index, -1);
  EXPECT_EQ(out.clock_jump_index, -1);
  EXPECT_TRUE(std::isnan(out.t_reset));
  EXPECT_EQ(out.camera_t_device, out.camera_t);
}

TEST(SimFaults, DeviceResetRestartsClockAndSeqAfterABanner) {
  ScenarioConfig c = fault_base();
  c.t0_us = 500'000'000;  // far from the restart value: a real backwards jump
  c.device_reset_at = 2.0;
  c.reset_gap = 0.2;
  c.reset_t0_us = 1500;
  const ScenarioOutput out = run_scenario(c);
  const std::vector<Frame> fr = raw_frames(out);

  // Exactly two banners, both TEXT seq 0: the start and the restart.
  std::vector<std::size_t> banners;
  for (std::size_t i = 0; i < fr.size(); ++i)
    if (fr[i].type == FrameType::Text) banners.push_back(i);
  ASSERT_EQ(banners.size(), 2u);
  EXPECT_EQ(banners[0], 0u);
  const std::size_t b = banners[1];
  EXPECT_EQ(fr[b].seq, 0);
  EXPECT_EQ(fr[b].t_us, 1500u);
  EXPECT_EQ(std::string(fr[b].text.bytes.data(), fr[b].text.length), out.banner);

  // Before it: one device epoch; after it: every type starts again at seq 0
  // and counts up without a gap, on the new clock.
  for (int part = 0; part < 2; ++part) {
    const std::size_t lo = part == 0 ? 1 : b + 1, hi = part == 0 ? b : fr.size();
    std::map<FrameType, int> next;
    std::uint32_t last_imu_us = 0;
    int n_imu = 0;
    for (std::size_t i = lo; i < hi; ++i) {
      const Frame& f = fr[i];
      EXPECT_EQ(f.seq, next[f.type]++) << "part " << part << " frame " << i;
      if (f.type != FrameType::Imu) continue;
      if (n_imu++ > 0) {
        EXPECT_EQ(f.t_us - last_imu_us, 4000u);
      }
      last_imu_us = f.t_us;
      if (part == 0) {
        EXPECT_GE(f.t_us, c.t0_us);
        EXPECT_LT(f.t_us, c.t0_us + 2'000'000u);  // nothing on the old clock from the reset on
      } else {
        EXPECT_GE(f.t_us, 1500u);
        EXPECT_LT(f.t_us, 1500u + 1'800'001u);
      }
    }
    EXPECT_GT(next[FrameType::Imu], 400) << part;
    EXPECT_GT(next[FrameType::Camera], 40) << part;
  }
  // The first IMU frame after the banner: the first sample at or after boot.
  std::size_t first_imu = b + 1;
  while (fr[first_imu].type != FrameType::Imu) ++first_imu;
  EXPECT_EQ(fr[first_imu].seq, 0);
  EXPECT_EQ(fr[first_imu].t_us, 1500u);  // boot at 2.2 s falls on a sample (250 Hz)

  // The truth: one continuous physical timeline; the device clock per sample.
  ASSERT_EQ(out.t_device.size(), out.t.size());
  EXPECT_NEAR(out.t_reset - out.t_start, 2.0, 1e-12);
  EXPECT_NEAR(out.t_boot - out.t_start, 2.2, 1e-12);
  std::vector<std::uint32_t> sent_us;
  for (std::size_t k = 0; k < out.t.size(); ++k) {
    EXPECT_NEAR(out.t[k] - out.t_start, k / 250.0, 1e-9);
    const double rel = out.t[k] - out.t_start;
    EXPECT_EQ(out.device_epoch[k], rel >= 2.0 - 1e-9 ? 1 : 0);
    const bool in_gap = rel >= 2.0 - 1e-9 && rel < 2.2 - 1e-9;
    EXPECT_EQ(out.imu_sent[k], in_gap ? 0 : 1) << k;
    if (in_gap) {
      EXPECT_TRUE(std::isnan(out.t_device[k]));
      continue;
    }
    const double expect = rel < 2.0 ? out.t[k] : 1500e-6 + (out.t[k] - out.t_boot);
    EXPECT_NEAR(out.t_device[k], expect, 1e-9);
    sent_us.push_back(wire_us_of(out.t_device[k]));
  }
  ASSERT_GE(out.reset_index, 0);
  EXPECT_EQ(out.imu_sent[static_cast<std::size_t>(out.reset_index)], 1);
  EXPECT_EQ(out.imu_sent[static_cast<std::size_t>(out.reset_index) - 1], 0);
  EXPECT_NEAR(out.t[static_cast<std::size_t>(out.reset_index)], out.t_boot, 1e-9);
  // t_device is what went on the wire, frame for frame.
  std::vector<std::uint32_t> wire;
  for (const Frame& f : fr)
    if (f.type == FrameType::Imu) wire.push_back(f.t_us);
  EXPECT_EQ(wire, sent_us);
  // Camera frames: lost while rebooting (including the one exposed just
  // before the reset and read out after it), the rest on the device clock.
  std::vector<std::uint32_t> cam_wire, cam_sent;
  for (const Frame& f : fr)
    if (f.type == FrameType::Camera) cam_wire.push_back(f.t_us);
  for (std::size_t k = 0; k < out.camera_t.size(); ++k) {
    const double rel = out.camera_t[k] - out.t_start;
    const bool lost = rel + c.readout_delay >= 2.0 - 1e-9 && rel < 2.2 - 1e-9;
    EXPECT_EQ(out.camera_sent[k], lost ? 0 : 1) << k;
    if (out.camera_sent[k]) cam_sent.push_back(wire_us_of(out.camera_t_device[k]));
  }
  EXPECT_EQ(cam_wire, cam_sent);
  EXPECT_EQ(out.camera_sent[static_cast<std::size_t>(out.camera_reset_index)], 1);
  // The whole stream is clean for a decoder (its reset handling aside).
  DecoderStats st;
  decode(out, &st);
  EXPECT_EQ(st.crc_errors, 0u);
  EXPECT_EQ(st.garbage_bytes, 0u);
  EXPECT_EQ(st.frames_by_type.text, 2u);
}

TEST(SimFaults, DeviceResetWithoutGapOrBannerStillRestartsEveryCounter) {
  ScenarioConfig c = fault_base();
  c.kind = ScenarioKind::Rail;  // RESOLVER frames too
  c.t0_us = 100'000'000;
  c.device_reset_at = 1.5;
  c.reset_gap = 0.0;
  c.reset_banner = false;
  const ScenarioOutput out = run_scenario(c);
  const std::vector<Frame> fr = raw_frames(out);
  std::size_t text = 0, first_new = fr.size();
  for (std::size_t i = 0; i < fr.size(); ++i) {
    text += fr[i].type == FrameType::Text;
    if (first_new == fr.size() && fr[i].type != FrameType::Text && fr[i].t_us < c.t0_us) first_new = i;
  }
  EXPECT_EQ(text, 1u);
  ASSERT_LT(first_new, fr.size());
  EXPECT_EQ(fr[first_new].t_us, 0u);
  std::map<FrameType, int> next;
  for (std::size_t i = first_new; i < fr.size(); ++i) {
    EXPECT_LT(fr[i].t_us, c.t0_us);  // never the old clock again
    EXPECT_EQ(fr[i].seq, next[fr[i].type]++) << i;
  }
  EXPECT_GT(next[FrameType::Resolver], 50);
  // No sample is lost to a gap: every IMU sample went out.
  for (std::uint8_t s : out.imu_sent) EXPECT_EQ(s, 1);
  EXPECT_NEAR(out.t[static_cast<std::size_t>(out.reset_index)] - out.t_start, 1.5, 1e-9);
}

TEST(SimFaults, ClockJumpMovesTheDeviceClockForwardOnce) {
  for (const double jump : {5.0, 3 * 3600.0}) {
    SCOPED_TRACE(jump);
    ScenarioConfig c = fault_base();
    c.t0_us = 4'290'000'000u;  // the jump crosses the uint32 wrap too
    c.clock_jump_at = 1.0;
    c.clock_jump_by = jump;
    const ScenarioOutput out = run_scenario(c);
    const std::vector<Frame> fr = raw_frames(out);
    int jumps = 0;
    std::uint16_t last_seq = 0;
    std::uint32_t last_us = 0;
    bool have = false;
    const std::uint32_t step = 4000u, jumped = static_cast<std::uint32_t>(4000ull + std::llround(jump * 1e6));
    for (const Frame& f : fr) {
      if (f.type != FrameType::Imu) continue;
      if (have) {
        EXPECT_EQ(f.seq, static_cast<std::uint16_t>(last_seq + 1));  // seq unchanged by the jump
        const std::uint32_t d = f.t_us - last_us;
        if (d != step) {
          EXPECT_EQ(d, jumped);
          ++jumps;
        }
      }
      have = true;
      last_seq = f.seq;
      last_us = f.t_us;
    }
    EXPECT_EQ(jumps, 1);
    ASSERT_GE(out.clock_jump_index, 0);
    const auto j = static_cast<std::size_t>(out.clock_jump_index);
    EXPECT_NEAR(out.t[j] - out.t_start, 1.0, 1e-9);
    EXPECT_NEAR(out.t_device[j] - out.t[j], jump, 1e-6);
    EXPECT_NEAR(out.t_device[j - 1], out.t[j - 1], 1e-9);
    EXPECT_NEAR(out.t[j] - out.t[j - 1], 0.004, 1e-9);  // the physical timeline does not jump
    // Camera frames exposed after the jump carry the jumped clock as well.
    for (std::size_t k = 0; k < out.camera_t.size(); ++k)
      EXPECT_NEAR(out.camera_t_device[k] - out.camera_t[k], out.camera_t[k] - out.t_start >= 1.0 - 1e-9 ? jump : 0.0,
                  1e-6);
  }
}

TEST(SimFaults, SaturationPinsEveryCountAtTheLimitForTheInterval) {
  for (const int limit : {32767, 8191}) {
    SCOPED_TRACE(limit);
    ScenarioConfig c = fault_base();
    c.imu_count_limit = limit;
    c.saturate_from = 1.0;
    c.saturate_duration = 0.5;
    const ScenarioOutput out = run_scenario(c);
    EXPECT_EQ(out.rig.imu.gyro_range, static_cast<double>(limit));
    EXPECT_EQ(out.rig.imu.accel_range, static_cast<double>(limit));
    const std::vector<Frame> fr = raw_frames(out);
    std::size_t k = 0;
    int pinned = 0;
    for (const Frame& f : fr) {
      if (f.type != FrameType::Imu) continue;
      const double rel = out.t[k] - out.t_start;
      const bool in = rel >= 1.0 - 1e-9 && rel < 1.5 - 1e-9;
      int at_limit = 0;
      for (int a = 0; a < 3; ++a) {
        at_limit += std::abs(f.imu.gyro[static_cast<std::size_t>(a)]) == limit;
        at_limit += std::abs(f.imu.accel[static_cast<std::size_t>(a)]) == limit;
        EXPECT_LE(std::abs(f.imu.gyro[static_cast<std::size_t>(a)]), limit);
        EXPECT_LE(std::abs(f.imu.accel[static_cast<std::size_t>(a)]), limit);
      }
      EXPECT_EQ(at_limit, in ? 6 : 0) << "t " << rel;
      EXPECT_EQ(out.imu_saturated[k], in ? 1 : 0);
      // What the tracker sees: a saturated sample.
      EXPECT_EQ(to_imu_sample(f, out.rig.imu).saturated, in);
      pinned += in;
      ++k;
    }
    EXPECT_EQ(pinned, 125);
    EXPECT_EQ(out.saturated_samples, 125);
  }
}

TEST(SimFaults, BlackoutEmptiesEverySlotButKeepsTheFrames) {
  ScenarioConfig c = fault_base();
  c.spurious_rate = 1.0;
  const ScenarioOutput ref = run_scenario(c);
  c.blackout_from = 1.0;
  c.blackout_duration = 0.6;
  const ScenarioOutput out = run_scenario(c);
  ASSERT_EQ(out.camera_t.size(), ref.camera_t.size());
  const std::vector<Frame> fr = raw_frames(out), fr_ref = raw_frames(ref);
  ASSERT_EQ(fr.size(), fr_ref.size());
  int dark = 0, frames = 0;
  std::size_t k = 0;
  for (std::size_t i = 0; i < fr.size(); ++i) {
    if (fr[i].type != FrameType::Camera) {
      EXPECT_EQ(fr[i].t_us, fr_ref[i].t_us);
      continue;
    }
    const double rel = out.camera_t[k++] - out.t_start;
    const bool in = rel >= 1.0 - 1e-9 && rel < 1.6 - 1e-9;
    int blobs = 0, blobs_ref = 0;
    for (int cam = 0; cam < 2; ++cam)
      for (int s = 0; s < c.slots; ++s) {
        blobs += !fr[i].camera.blob(cam, s).empty();
        blobs_ref += !fr_ref[i].camera.blob(cam, s).empty();
      }
    ++frames;
    if (in) {
      EXPECT_EQ(blobs, 0) << rel;
      EXPECT_GT(blobs_ref, 0);
      ++dark;
    } else {
      // The rest is exactly the run without the blackout.
      EXPECT_EQ(blobs, blobs_ref);
      for (std::size_t b = 0; b < 8; ++b) EXPECT_EQ(fr[i].camera.blobs[b].x, fr_ref[i].camera.blobs[b].x);
    }
  }
  EXPECT_EQ(dark, 15);  // 0.6 s at 25 Hz
  EXPECT_EQ(frames, static_cast<int>(ref.camera_t.size()));
  for (const LabelledObs& o : out.observations) {
    const double rel = out.camera_t[static_cast<std::size_t>(o.frame)] - out.t_start;
    EXPECT_FALSE(rel >= 1.0 - 1e-9 && rel < 1.6 - 1e-9);
  }
  // An occlusion of every marker is not a blackout: spurious blobs remain.
  c.blackout_from.reset();
  c.occlusions.push_back({1.0, 1.6});
  const ScenarioOutput occ = run_scenario(c);
  int spurious_in = 0;
  for (const LabelledObs& o : occ.observations) {
    const double rel = occ.camera_t[static_cast<std::size_t>(o.frame)] - occ.t_start;
    if (rel >= 1.0 && rel < 1.6 - 1e-9) {
      EXPECT_EQ(o.marker, -1);
      ++spurious_in;
    }
  }
  EXPECT_GT(spurious_in, 0);
}

TEST(SimFaults, BadFaultSettingsAreRejectedWithASentence) {
  auto bad = [](auto mutate, const char* fragment) {
    ScenarioConfig c = fault_base();
    mutate(c);
    try {
      run_scenario(c);
      ADD_FAILURE() << "accepted: " << fragment;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
    }
  };
  bad([](ScenarioConfig& c) { c.device_reset_at = -1.0; }, "device_reset_at");
  bad([](ScenarioConfig& c) { c.device_reset_at = 1.0; c.reset_gap = -0.1; }, "reset_gap");
  bad([](ScenarioConfig& c) { c.clock_jump_at = 1.0; }, "clock_jump_by");  // by = 0: no jump
  bad([](ScenarioConfig& c) { c.clock_jump_at = 1.0; c.clock_jump_by = -5; }, "clock_jump_by");
  bad([](ScenarioConfig& c) { c.saturate_from = std::nan(""); }, "saturate_from");
  bad([](ScenarioConfig& c) { c.saturate_from = 1.0; c.saturate_duration = -1; }, "saturate_duration");
  bad([](ScenarioConfig& c) { c.blackout_from = 1.0; c.blackout_duration = INFINITY; }, "blackout_duration");
}
}  // namespace test_sim
