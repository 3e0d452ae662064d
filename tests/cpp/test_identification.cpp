// Identification of unlabeled blobs (optical/identification.hpp): random poses
// of a default-like rig (two 1024×768 cameras, f ≈ 1330 px, 0.25 m baseline,
// the rig-file example's three markers) with pixel noise, shuffled slots,
// spurious blobs and hidden markers. The labels must be right or ok = false.
//
// Also the two calibrations that run on identified frames of a simulated
// recording: the sensor unit (calibration/sensor_unit.hpp, suite SensorUnit)
// and gravity at rest (calibration/gravity.hpp, suite Gravity).
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <functional>
#include <string>
#include <random>
#include <tuple>
#include <vector>

#include "fixtures.hpp"
#include "oitrack/calibration/gravity.hpp"
#include "oitrack/calibration/sensor_unit.hpp"
#include "oitrack/io/frame_measurements.hpp"
#include "oitrack/io/wire_decoder.hpp"
#include "oitrack/optical/identification.hpp"
#include "oitrack/optical/pose_profile.hpp"
#include "oitrack/optical/tool_design.hpp"
#include "oitrack/sim/scenario.hpp"

namespace test_identification {  // one namespace per test file: the files also build as one unity translation unit

namespace {

using namespace oitrack;
using fixtures::toed_in_rig;
using fixtures::true_sensor_unit;
using fixtures::with_gravity;

// Sensor unit facing the cameras: 180° about x, then a random tilt.
Quat random_attitude(std::mt19937& rng, double max_tilt_deg) {
  std::normal_distribution<double> n(0.0, 1.0);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const Vec3 axis = fixtures::draws<3>(n, rng).normalized();
  const double angle = max_tilt_deg * M_PI / 180.0 * std::cbrt(u(rng));
  return (Eigen::AngleAxisd(angle, axis) * Quat(0.0, 1.0, 0.0, 0.0)).normalized();
}

struct Scene {
  Quat q;
  Vec3 p;
  BlobSet blobs;
  std::vector<int> label;  // per blob: marker, −1 spurious
};

struct SceneOptions {
  double z_min = 0.6, z_max = 1.8;
  double tilt_deg = 35.0;
  double noise = 0.5;
  int max_spurious = 0;     // per camera, never beyond 4 blobs per camera
  bool hide_one = false;    // one marker hidden in one camera
  int slots = 4;
  // Spurious blobs near the markers: within two tool extents of a marker's
  // image instead of anywhere in the image.
  bool spurious_near = false;
  double x_span = 0.25;     // lateral spread of the positions, × z
};

bool make_scene(const Rig& rig, std::mt19937& rng, const SceneOptions& so, Scene* s) {
  std::uniform_real_distribution<double> u(-1.0, 1.0), uz(so.z_min, so.z_max), u01(0.0, 1.0);
  std::normal_distribution<double> noise(0.0, so.noise);
  const double z = uz(rng);
  const Vec2 lateral = fixtures::draws<2>(u, rng);
  s->p = Vec3(-0.125 + so.x_span * z * lateral[0], 0.2 * z * lateral[1], z);
  s->q = random_attitude(rng, so.tilt_deg);
  const int hidden_marker = so.hide_one ? static_cast<int>(u01(rng) * rig.n_markers()) % rig.n_markers() : -1;
  const int hidden_camera = so.hide_one ? (u01(rng) < 0.5 ? 0 : 1) : -1;
  s->blobs = BlobSet{};
  s->label.clear();
  for (int c = 0; c < rig.n_cameras(); ++c) {
    std::vector<std::pair<Vec2, int>> blobs;
    const Camera& cam = rig.cameras[static_cast<std::size_t>(c)];
    for (int m = 0; m < rig.n_markers(); ++m) {
      Vec2 px;
      const Vec3 X = rig.extrinsics[static_cast<std::size_t>(c)].apply(s->p + s->q * rig.markers[static_cast<std::size_t>(m)]);
      if (!cam.project(X, &px)) return false;
      px += fixtures::draws<2>(noise, rng);
      px = (px * 16.0).array().round() / 16.0;  // the wire's 1/16 px
      if (!cam.in_image(px)) return false;      // keep the scenes where all markers are in view
      if (m == hidden_marker && c == hidden_camera) continue;
      blobs.emplace_back(px, m);
    }
    const int room = std::max(0, so.slots - static_cast<int>(blobs.size()));
    const int n_spur = std::min(room, so.max_spurious > 0 ? static_cast<int>(u01(rng) * (so.max_spurious + 1)) : 0);
    const std::size_t n_markers_seen = blobs.size();
    double extent = 0.0;  // the tool's size in this image
    for (const auto& a : blobs)
      for (const auto& b : blobs) extent = std::max(extent, (a.first - b.first).norm());
    for (int k = 0; k < n_spur; ++k) {
      if (so.spurious_near && !blobs.empty()) {
        const Vec2 at = blobs[static_cast<std::size_t>(u01(rng) * (static_cast<double>(n_markers_seen) - 1e-9))].first;
        const Vec2 px = at + 2.0 * extent * fixtures::draws<2>(u, rng);
        // Not on top of a marker's blob: one within the noise of it is that
        // marker as far as any image can tell.
        bool apart = true;
        for (std::size_t i = 0; i < n_markers_seen; ++i)
          apart = apart && (px - blobs[i].first).norm() > std::max(4.0, 6.0 * so.noise);
        if (apart && cam.in_image(px)) blobs.emplace_back(px, -1);
      } else {
        blobs.emplace_back(fixtures::draws<2>(u01, rng).cwiseProduct(Vec2(1023.0, 767.0)), -1);
      }
    }
    std::shuffle(blobs.begin(), blobs.end(), rng);
    for (const auto& b : blobs) {
      s->blobs.push(c, b.first);
      s->label.push_back(b.second);
    }
  }
  return true;
}

// Every associated observation must carry the marker that made its blob.
int wrong_labels(const Scene& s, const Identification& id) {
  int wrong = 0;
  for (int k = 0; k < id.n_obs; ++k) {
    const MarkerObs& o = id.obs[static_cast<std::size_t>(k)];
    int truth = -2;
    for (int b = 0; b < s.blobs.n; ++b)
      if (s.blobs.blobs[static_cast<std::size_t>(b)].camera == o.camera &&
          s.blobs.blobs[static_cast<std::size_t>(b)].px == o.px)
        truth = s.label[static_cast<std::size_t>(b)];
    wrong += truth != o.marker;
  }
  return wrong;
}

struct Stats {
  int trials = 0, ok = 0, wrong = 0, wrong_pose = 0;
  // Poses beyond 5σ allowed: 0.2 % of the identified frames.
  int wrong_pose_allowed() const { return ok / 500; }
};

// The accelerometer at rest, as identify_markers' gravity hint: a_m = −R(q)ᵀG.
Vec3 accel_at_rest(const Quat& q) { return -(q.conjugate() * Vec3(0.0, 9.81, 0.0)); }

Stats run(const Rig& rig, const SceneOptions& so, int n, unsigned seed, bool gravity_hint = true) {
  std::mt19937 rng(seed);
  Stats st;
  while (st.trials < n) {
    Scene s;
    if (!make_scene(rig, rng, so, &s)) continue;
    ++st.trials;
    IdentifyOptions opt;
    if (gravity_hint) opt.accel_B = accel_at_rest(s.q);
    const Identification id = identify_markers(rig, s.blobs, so.noise, opt);
    if (!id.ok) continue;
    ++st.ok;
    const int w = wrong_labels(s, id);
    st.wrong += w > 0;
    // A right labeling must give the right pose: within 5σ (6-dof Mahalanobis < 36.5, p ≈ 5e-6 for a
    // Gaussian error). The linearised covariance is somewhat optimistic for the farthest, most tilted
    // poses, so a rare few land beyond it; the mean NEES is CovarianceIsConsistent's job.
    Eigen::Matrix<double, 6, 1> e;
    e.head<3>() = s.p - id.p;
    e.tail<3>() = quat_to_rotvec(s.q * id.q.conjugate());
    if (w == 0 && e.dot(id.cov.ldlt().solve(e)) > 36.5) ++st.wrong_pose;
  }
  return st;
}

TEST(Identification, AllMarkersVisible) {
  const Rig rig = with_gravity(toed_in_rig());
  SceneOptions so;  // 0.6–1.8 m
  const Stats st = run(rig, so, 1500, 21);
  EXPECT_EQ(st.wrong, 0);
  EXPECT_LE(st.wrong_pose, st.wrong_pose_allowed());
  EXPECT_GT(st.ok, 0.95 * st.trials) << st.ok << " of " << st.trials;
}

TEST(Identification, WithoutGravityHintCloseRange) {
  // Without the accelerometer only the images separate the example triangle's
  // 120° relabelings (3 mm of side length): reliable at close range, and
  // ambiguous (ok = false, never wrong) further away.
  const Rig rig = toed_in_rig();
  SceneOptions so;
  so.z_min = 0.45;
  so.z_max = 0.7;
  const Stats near = run(rig, so, 800, 32, false);
  EXPECT_EQ(near.wrong, 0);
  EXPECT_LE(near.wrong_pose, near.wrong_pose_allowed());
  EXPECT_GT(near.ok, 0.95 * near.trials) << near.ok << " of " << near.trials;
  so.z_min = 0.7;
  so.z_max = 1.8;
  const Stats far = run(rig, so, 800, 33, false);
  EXPECT_EQ(far.wrong, 0);
  EXPECT_LE(far.wrong_pose, far.wrong_pose_allowed());
}

TEST(Identification, ParallelCamerasOfTheRigFileExample) {
  const Rig rig = with_gravity(toed_in_rig(0.0));
  SceneOptions so;
  so.z_min = 0.8;
  const Stats st = run(rig, so, 1000, 22);
  EXPECT_EQ(st.wrong, 0);
  EXPECT_LE(st.wrong_pose, st.wrong_pose_allowed());
  EXPECT_GT(st.ok, 0.95 * st.trials) << st.ok << " of " << st.trials;
}

TEST(Identification, SpuriousBlobs) {
  const Rig rig = with_gravity(toed_in_rig());
  SceneOptions so;
  so.max_spurious = 4;  // fills the slots: up to 4 blobs per camera
  const Stats st = run(rig, so, 1500, 23);
  EXPECT_EQ(st.wrong, 0);
  EXPECT_LE(st.wrong_pose, st.wrong_pose_allowed());
  EXPECT_GT(st.ok, 0.9 * st.trials) << st.ok << " of " << st.trials;
}

TEST(Identification, OneMarkerHiddenInOneCamera) {
  // Three markers: only two are triangulated, so no pose, but never a wrong label.
  const Rig rig = with_gravity(toed_in_rig());
  SceneOptions so;
  so.hide_one = true;
  so.max_spurious = 2;
  const Stats st = run(rig, so, 800, 24);
  EXPECT_EQ(st.wrong, 0);
  EXPECT_EQ(st.ok, 0);
}

TEST(Identification, TwoMarkersOfTheToolAreAMarkerPairReflectionsAreNot) {
  // One marker hidden in one camera: no pose, but the two markers seen by
  // both cameras triangulate as far apart as two markers (marker_pair), which
  // tells the tracker that the tool is in view. Blobs anywhere in the images
  // (reflections) almost never do.
  const Rig rig = with_gravity(toed_in_rig());
  std::mt19937 rng(41);
  SceneOptions so;
  so.hide_one = true;
  so.max_spurious = 2;
  int pair = 0, n = 0;
  for (int t = 0; t < 400; ++t) {
    Scene s;
    if (!make_scene(rig, rng, so, &s)) continue;
    ++n;
    const Identification id = identify_markers(rig, s.blobs, so.noise);
    EXPECT_FALSE(id.ok);
    pair += id.marker_pair;
  }
  std::uniform_real_distribution<double> u(0.0, 1.0);
  int spurious_pair = 0;
  const int trials = 1000;
  for (int t = 0; t < trials; ++t) {
    BlobSet b;
    for (int c = 0; c < 2; ++c)
      for (int k = 0; k < 4; ++k) b.push(c, fixtures::draws<2>(u, rng).cwiseProduct(Vec2(1023.0, 767.0)));
    spurious_pair += identify_markers(rig, b, 0.5).marker_pair;
  }
  std::printf("[marker pair] two markers of the tool: %d of %d; four random blobs per camera: %d of %d\n", pair, n,
              spurious_pair, trials);
  EXPECT_GE(pair * 100, n * 95);
  EXPECT_LE(spurious_pair * 100, trials * 2);
}

TEST(Identification, FourMarkersOneHiddenUsesTheSingleCameraBlob) {
  const Rig rig =
      with_gravity(toed_in_rig(10.0, {{0.06, 0.0, 0.02}, {-0.03, 0.05, 0.02}, {-0.03, -0.05, 0.02}, {0.01, 0.02, 0.06}}));
  SceneOptions so;
  so.hide_one = true;
  so.slots = 5;
  std::mt19937 rng(25);
  int trials = 0, ok = 0, wrong = 0, with_single = 0;
  while (trials < 600) {
    Scene s;
    if (!make_scene(rig, rng, so, &s)) continue;
    ++trials;
    IdentifyOptions opt;
    opt.accel_B = accel_at_rest(s.q);
    const Identification id = identify_markers(rig, s.blobs, so.noise, opt);
    if (!id.ok) continue;
    ++ok;
    wrong += wrong_labels(s, id) > 0;
    with_single += id.n_obs == 7 && id.markers_found == 4 && id.markers_triangulated >= 3;
  }
  EXPECT_EQ(wrong, 0);
  EXPECT_GT(ok, 0.9 * trials) << ok << " of " << trials;
  EXPECT_GT(with_single, 0.9 * ok);  // the marker seen by one camera is associated too
}

// The first n scenes (seeded) that identify_markers, with the gravity hint,
// identifies uniquely, and with right labels only if asked.
struct Identified {
  Scene s;
  Identification id;
};
std::vector<Identified> identified_scenes(const Rig& rig, const SceneOptions& so, unsigned seed, std::size_t n,
                                          bool right_labels_only = false) {
  std::mt19937 rng(seed);
  std::vector<Identified> out;
  while (out.size() < n) {
    Scene s;
    if (!make_scene(rig, rng, so, &s)) continue;
    IdentifyOptions opt;
    opt.accel_B = accel_at_rest(s.q);
    Identification id = identify_markers(rig, s.blobs, so.noise, opt);
    if (!id.ok || (right_labels_only && wrong_labels(s, id) > 0)) continue;
    out.push_back(Identified{s, id});
  }
  return out;
}

TEST(Identification, CovarianceIsConsistent) {
  const Rig rig = with_gravity(toed_in_rig());
  SceneOptions so;
  double nees = 0.0;
  int n = 0;
  for (const Identified& r : identified_scenes(rig, so, 26, 400)) {
    const Scene& s = r.s;
    const Identification& id = r.id;
    Eigen::Matrix<double, 6, 1> e;
    e.head<3>() = s.p - id.p;
    e.tail<3>() = quat_to_rotvec(s.q * id.q.conjugate());  // q_true = exp(θ/2)∗q̂
    nees += e.dot(id.cov.ldlt().solve(e));
    ++n;
  }
  // E[NEES] = 6; quantisation adds a little to the 0.5 px noise.
  EXPECT_NEAR(nees / n, 6.0, 1.0);
}

TEST(Identification, ASmallFlatLayoutsTiltCovarianceIsItsProfiles) {
  // Four markers within 11 × 6 cm and 2 cm deep, 2 px blobs at 0.8–1.5 m (the
  // trust sweep's units whose tracks started tens of degrees off with a σ of
  // 2°): refine_pose's σ²(JᵀJ)⁻¹ puts the true tilt far out in its tail (3.7 %
  // of the poses beyond its 99.9 % ellipsoid); the profile-widened covariance
  // the identification reports brings a third of them in. The rest are
  // 20–53° off, 5 of 7 in the cost's other basin (the mirrored tilt), which
  // no local covariance reaches.
  const Rig rig = with_gravity(toed_in_rig(10.0, {Vec3(-0.058, 0.040, -0.015), Vec3(0.043, -0.012, -0.007),
                                                  Vec3(-0.057, 0.009, -0.021), Vec3(0.023, 0.047, -0.002)}));
  SceneOptions so;
  so.noise = 2.0;
  so.z_min = 0.8;
  so.z_max = 1.5;
  const double gate = 16.27;  // χ²₃(0.999)
  int n = 0, beyond_linear = 0, beyond_profile = 0, widened = 0;
  for (const Identified& r : identified_scenes(rig, so, 41, 300, true)) {
    const Scene& s = r.s;
    const Identification& id = r.id;
    ++n;
    const PoseRefinement lin = refine_pose(rig, id.obs.data(), id.n_obs, so.noise, id.q, id.p);
    ASSERT_TRUE(lin.ok);
    const Vec3 e = quat_to_rotvec(s.q * id.q.conjugate());
    const Mat3 Ql = lin.cov.bottomRightCorner<3, 3>(), Qw = id.cov.bottomRightCorner<3, 3>();
    beyond_linear += e.dot(Ql.ldlt().solve(e)) > gate;
    beyond_profile += e.dot(Qw.ldlt().solve(e)) > gate;
    widened += Qw.trace() > 1.2 * Ql.trace();
    // Never narrower, and the position's share of the tilt moves with it: the
    // position marginal only grows.
    // (id.cov is at the identification's own refinement, within 1e-3 of lin's.)
    const double pl = lin.cov.topLeftCorner<3, 3>().trace(), pw = id.cov.topLeftCorner<3, 3>().trace();
    EXPECT_GE(Qw.trace(), Ql.trace() * (1.0 - 1e-3));
    EXPECT_GE(pw, pl * (1.0 - 1e-3));
  }
  EXPECT_GT(widened, n / 3);
  EXPECT_GT(beyond_linear, 8) << "the scenes do not show the linearisation's tail";
  EXPECT_LE(beyond_profile, 0.7 * beyond_linear) << beyond_linear << " beyond the linearised σ";
}

TEST(Identification, AWellSeenPosesCovarianceIsBarelyWidened) {
  // Where the cost is nearly quadratic over the pose's uncertainty (the
  // example triangle at 0.6–1.8 m, 0.5 px), the profile changes the attitude
  // variance by the few per cent the projection's curvature gives at 3σ.
  const Rig rig = with_gravity(toed_in_rig());
  SceneOptions so;
  std::vector<double> ratio;
  for (const Identified& r : identified_scenes(rig, so, 42, 200)) {
    const Identification& id = r.id;
    const PoseRefinement lin = refine_pose(rig, id.obs.data(), id.n_obs, so.noise, id.q, id.p);
    ASSERT_TRUE(lin.ok);
    ratio.push_back(id.cov.bottomRightCorner<3, 3>().trace() / lin.cov.bottomRightCorner<3, 3>().trace());
  }
  std::sort(ratio.begin(), ratio.end());
  EXPECT_GT(ratio.front(), 1.0 - 1e-3);
  EXPECT_LT(ratio[ratio.size() / 2], 1.1);
  EXPECT_LT(ratio[ratio.size() * 9 / 10], 1.5);
}

TEST(Identification, RejectsWhatCannotBeIdentified) {
  const Rig rig = toed_in_rig();
  BlobSet empty;
  EXPECT_FALSE(identify_markers(rig, empty, 0.5).ok);
  // Only spurious blobs.
  std::mt19937 rng(27);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  int ok = 0;
  for (int t = 0; t < 300; ++t) {
    BlobSet b;
    for (int c = 0; c < 2; ++c)
      for (int k = 0; k < 4; ++k) b.push(c, fixtures::draws<2>(u, rng).cwiseProduct(Vec2(1023.0, 767.0)));
    ok += identify_markers(rig, b, 0.5).ok;
  }
  EXPECT_EQ(ok, 0);
  // Markers seen by one camera only.
  Scene s;
  SceneOptions so;
  while (!make_scene(rig, rng, so, &s)) {
  }
  BlobSet one;
  for (int k = 0; k < s.blobs.n; ++k)
    if (s.blobs.blobs[static_cast<std::size_t>(k)].camera == 0) one.push(0, s.blobs.blobs[static_cast<std::size_t>(k)].px);
  IdentifyOptions opt;
  opt.accel_B = accel_at_rest(s.q);
  const Rig rg = with_gravity(rig);
  EXPECT_FALSE(identify_markers(rg, one, 0.5, opt).ok);
  EXPECT_TRUE(identify_markers(rg, s.blobs, 0.5, opt).ok);
  EXPECT_FALSE(identify_markers(rg, s.blobs, 0.0, opt).ok);  // pixel noise must be positive
  // A gravity hint that contradicts every labeling facing the cameras: nothing
  // is plausible (the facing declared: a guessed one gives way, see below).
  opt.accel_B = -opt.accel_B;
  for (const Vec3& m : rig.markers) opt.front_B += m;
  EXPECT_FALSE(identify_markers(rg, s.blobs, 0.5, opt).ok);
}

TEST(Identification, FacingPriorOffMeansSymmetricRigIsAmbiguous) {
  // The example triangle is isosceles (|m0 m1| = |m0 m2|): a labeling and its
  // mirror (180° about the symmetry axis) place the markers identically.
  // The same when the rig says the markers are seen from every side
  // (marker_front "any"); with the facing guessed from the layout, mostly unique.
  const Rig rig = toed_in_rig();
  Rig any = rig;
  any.markers_any_side = true;
  IdentifyOptions opt;
  opt.facing = FacingPrior::None;
  std::mt19937 rng(28);
  SceneOptions so;
  int ok = 0, ambiguous = 0, ok_any = 0, ambiguous_any = 0, ok_guess = 0;
  for (int t = 0; t < 100; ++t) {
    Scene s;
    if (!make_scene(rig, rng, so, &s)) continue;
    const Identification id = identify_markers(rig, s.blobs, 0.5, opt);
    ok += id.ok;
    ambiguous += id.ambiguous;
    const Identification ia = identify_markers(any, s.blobs, 0.5);
    ok_any += ia.ok;
    ambiguous_any += ia.ambiguous;
    ok_guess += identify_markers(rig, s.blobs, 0.5).ok;
  }
  EXPECT_EQ(ok, 0);
  EXPECT_GT(ambiguous, 90);
  EXPECT_EQ(ok_any, 0);
  EXPECT_GT(ambiguous_any, 90);
  EXPECT_GT(ok_guess, 50);  // the rest: its near-symmetric 120° relabelings, which gravity decides
}

TEST(Identification, AsymmetricRigNeedsNoPrior) {
  // A clearly scalene triangle (sides 0.121, 0.143, 0.112 m: at least 9 mm apart, several times the
  // triangulation's depth noise at 1 m).
  const Rig rig = toed_in_rig(10.0, {{0.08, 0.0, 0.02}, {-0.03, 0.05, 0.02}, {-0.05, -0.06, 0.02}});
  IdentifyOptions opt;
  opt.facing = FacingPrior::None;
  std::mt19937 rng(29);
  SceneOptions so;
  so.z_max = 1.0;
  int trials = 0, ok = 0, wrong = 0;
  while (trials < 500) {
    Scene s;
    if (!make_scene(rig, rng, so, &s)) continue;
    ++trials;
    const Identification id = identify_markers(rig, s.blobs, 0.5, opt);
    if (!id.ok) continue;
    ++ok;
    wrong += wrong_labels(s, id) > 0;
  }
  EXPECT_EQ(wrong, 0);
  EXPECT_GT(ok, 0.9 * trials) << ok << " of " << trials;
}

TEST(Identification, AGuessedFacingThatIsWrongForTheUnitGivesWay) {
  // The scalene triangle below built with the IMU 2 cm in front of the
  // markers' plane instead of behind it: the facing guessed from the layout
  // (from the IMU towards the markers) points away from the cameras and no
  // labeling passes it, so the blobs decide alone. Declared, it stands.
  const std::vector<Vec3> m = {{0.08, 0.0, 0.02}, {-0.03, 0.05, 0.02}, {-0.05, -0.06, 0.02}};
  std::vector<Vec3> in_front = m;
  for (Vec3& x : in_front) x.z() = -x.z();
  const Rig rig = toed_in_rig(10.0, m), built = toed_in_rig(10.0, in_front);
  IdentifyOptions declared;
  declared.front_B = Vec3(0.0, 0.0, -1.0);  // the guess, declared
  std::mt19937 rng(31);
  SceneOptions so;
  so.z_max = 1.0;
  int trials = 0, ok = 0, wrong = 0, ok_declared = 0;
  while (trials < 200) {
    Scene s;
    if (!make_scene(rig, rng, so, &s)) continue;
    ++trials;
    const Identification id = identify_markers(built, s.blobs, 0.5);
    ok_declared += identify_markers(built, s.blobs, 0.5, declared).ok;
    if (!id.ok) continue;
    ++ok;
    wrong += wrong_labels(s, id) > 0;
  }
  EXPECT_EQ(wrong, 0);
  EXPECT_GT(ok, 0.9 * trials) << ok << " of " << trials;
  EXPECT_EQ(ok_declared, 0);
}

TEST(Identification, AssociateWithPose) {
  const Rig rig = toed_in_rig();
  std::mt19937 rng(30);
  SceneOptions so;
  so.max_spurious = 1;
  Scene s;
  while (!make_scene(rig, rng, so, &s)) {
  }
  MarkerObs obs[kMaxMarkers * kMaxCameras];
  int idx[kMaxMarkers * kMaxCameras];
  const int n = associate_with_pose(rig, s.blobs, s.q, s.p, 4.0, obs, kMaxMarkers * kMaxCameras, idx);
  EXPECT_EQ(n, 6);
  for (int k = 0; k < n; ++k) EXPECT_EQ(s.label[static_cast<std::size_t>(idx[k])], obs[k].marker);
  const PoseRefinement r = refine_pose(rig, obs, n, 0.5, s.q, s.p + Vec3(0.01, -0.01, 0.02));
  ASSERT_TRUE(r.ok);
  EXPECT_LT((r.p - s.p).norm(), 0.01);
  EXPECT_LT(quat_distance(r.q, s.q), 0.02);
}

TEST(Identification, FastEnoughForEveryFrame) {
  const Rig rig = with_gravity(toed_in_rig());
  std::mt19937 rng(31);
  SceneOptions so;
  so.max_spurious = 1;  // 3 markers + 1 spurious blob per camera
  std::vector<Scene> scenes;
  while (scenes.size() < 200) {
    Scene s;
    if (make_scene(rig, rng, so, &s)) scenes.push_back(s);
  }
  int ok = 0;
  const auto t0 = std::chrono::steady_clock::now();
  for (int rep = 0; rep < 5; ++rep)
    for (const Scene& s : scenes) {
      IdentifyOptions opt;
      opt.accel_B = accel_at_rest(s.q);
      ok += identify_markers(rig, s.blobs, 0.5, opt).ok;
    }
  const double us = std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count() /
                    (5.0 * static_cast<double>(scenes.size()));
  RecordProperty("identify_us", std::to_string(us));
  std::printf("identify_markers: %.1f µs per frame (%d ok)\n", us, ok);
  EXPECT_LT(us, 500.0);  // loose: a shared CI machine; about 20–50 µs on an idle one
}

// --- issue 13: identification by the proper rigid fit --------------------------

// Labels of a pose candidate: wrong when any observation carries another marker than made its blob.
int wrong_candidate_labels(const Scene& s, const PoseCandidate& c) {
  Identification id;
  id.n_obs = c.n_obs;
  std::copy(c.obs.begin(), c.obs.begin() + c.n_obs, id.obs.begin());
  return wrong_labels(s, id);
}

struct UniqueStats {
  int trials = 0, unique = 0, correct = 0, wrong = 0, ambiguous = 0;
  double us = 0.0;  // mean time per call
};

UniqueStats run_unique(const Rig& rig, const SceneOptions& so, int n, unsigned seed, bool gravity_hint,
                       const IdentifyOptions& base = {}) {
  std::mt19937 rng(seed);
  UniqueStats st;
  double total_us = 0.0;
  while (st.trials < n) {
    Scene s;
    if (!make_scene(rig, rng, so, &s)) continue;
    ++st.trials;
    IdentifyOptions opt = base;
    if (gravity_hint) opt.accel_B = accel_at_rest(s.q);
    const auto t0 = std::chrono::steady_clock::now();
    const Identification id = identify_markers(rig, s.blobs, so.noise, opt);
    total_us += std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count();
    st.ambiguous += id.ambiguous;
    if (!id.ok) continue;
    ++st.unique;
    EXPECT_EQ(id.n_candidates, 1);
    EXPECT_EQ(id.candidates[0].n_obs, id.n_obs);
    if (wrong_labels(s, id) > 0)
      ++st.wrong;
    else if (id.markers_found == rig.n_markers())
      ++st.correct;
  }
  st.us = total_us / st.trials;
  return st;
}

void print_stats(const char* what, const UniqueStats& st) {
  std::printf("%s: %d trials, %d unique (%d correct, %d wrong), %d ambiguous, %.1f µs per call\n", what, st.trials,
              st.unique, st.correct, st.wrong, st.ambiguous, st.us);
}

// An isosceles trapezoid (top 80 mm, bottom 160 mm, height 120 mm): mirror
// symmetric; its mirror labeling is the 180° turn about the axis, which faces
// the LEDs away.
std::vector<Vec3> trapezoid(double shift = 0.0) {
  return {{0.04, 0.06, 0.02}, {-0.04, 0.06, 0.02}, {-0.08, -0.06, 0.02}, {0.08 + shift, -0.06, 0.02}};
}

// Four markers whose distances are equal in pairs (|AC| = |BC|, |AD| = |BD|),
// mirror symmetric about x = 0 and not planar: the mirror labeling needs a
// reflection, so the proper pose is unique (every relabeling misfits ≥ 23 mm).
std::vector<Vec3> equal_pairs_tool() { return {{0.05, 0.0, 0.02}, {-0.05, 0.0, 0.02}, {0.0, 0.04, 0.02}, {0.0, -0.06, 0.10}}; }

SceneOptions far_noisy(double z_min, double z_max, double noise) {
  SceneOptions so;
  so.z_min = z_min;
  so.z_max = z_max;
  so.noise = noise;
  so.tilt_deg = 30.0;
  so.slots = 8;
  so.max_spurious = 4;
  so.spurious_near = true;
  so.x_span = 0.12;
  return so;
}

TEST(Identification, MirrorSymmetricTrapezoidAt3mWith3pxAndNearSpuriousBlobs) {
  const Rig rig = toed_in_rig(5.0, trapezoid());
  for (double noise : {1.4, 3.0}) {
    const UniqueStats st = run_unique(rig, far_noisy(2.6, 3.2, noise), 400, 40, false);
    print_stats(noise < 2 ? "trapezoid 3 m 1.4 px" : "trapezoid 3 m 3 px", st);
    EXPECT_EQ(st.wrong, 0);
    // Issue 13 asks for 99 %; the rest are reported ambiguous.
    EXPECT_GE(st.correct, 0.99 * st.trials);
  }
}

TEST(Identification, AMirrorSymmetricToolIsNeverUniqueNotEvenInANoisyFrame) {
  // Seen from every side, the trapezoid's two poses (a 180° turn about its
  // axis) fit any blobs alike. A noisy frame, one blob displaced by 4–9σ,
  // may leave the full labelings of both just beyond the χ² gate; the search
  // must not then find one of them within it, on a subset of the blobs, and
  // call that pose unique.
  Rig rig = toed_in_rig(5.0, trapezoid());
  rig.markers_any_side = true;
  std::mt19937 rng(47);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  SceneOptions so = far_noisy(1.0, 2.5, 1.5);
  so.max_spurious = 0;
  int trials = 0, unique = 0, ambiguous = 0, contested = 0;
  while (trials < 400) {
    Scene s;
    if (!make_scene(rig, rng, so, &s)) continue;
    ++trials;
    const int k = static_cast<int>(u01(rng) * s.blobs.n) % s.blobs.n;
    const double angle = 2.0 * M_PI * u01(rng), r = (4.0 + 5.0 * u01(rng)) * so.noise;
    s.blobs.blobs[static_cast<std::size_t>(k)].px += r * Vec2(std::cos(angle), std::sin(angle));
    const Identification id = identify_markers(rig, s.blobs, so.noise);
    unique += id.ok;
    ambiguous += id.ambiguous;
    contested += id.contested;
  }
  std::printf("mirror-symmetric trapezoid, one blob 4-9 sigma off: %d trials, %d unique, %d ambiguous, %d contested\n",
              trials, unique, ambiguous, contested);
  EXPECT_EQ(unique, 0);
  EXPECT_GT(ambiguous, trials / 2);
}

TEST(Identification, AUniquePoseOfASymmetricToolIsCheckedAgainstItsTwin) {
  // A frame of trust-sweep unit 1439: a flat mirror-symmetric trapezoid, its
  // IMU 10 mm behind the markers' plane (no facing prior), 2 px blobs, one
  // marker hidden in camera 0 and a reflection there. Its two poses (180°
  // about the mirror line, which stood vertical: gravity cannot tell them
  // apart) explain these blobs alike, but the search, exploring blob subsets
  // in its own order, reached one labeling and not the other and called the
  // pose unique (the track it started was 180° off, and OK). Checked against
  // the layout's symmetries (symmetries_of), the frame is ambiguous: the pose
  // and its twin. The same holds with the blobs moved by up to ±1 px.
  Rig rig = sim::default_rig();
  rig.markers = {{-0.052682, -0.002431, 0.010248},
                 {0.074043, -0.002431, 0.010248},
                 {0.052724, 0.069216, 0.010248},
                 {-0.031362, 0.069216, 0.010248}};
  rig.gravity = Vec3(0.0, 9.81, 0.0);
  rig.validate("unit 1439");
  const std::vector<MarkerSymmetry> sym = symmetries_of(check_tool_design(rig, 0.0));
  ASSERT_EQ(sym.size(), 1u);
  BlobSet frame;
  for (const auto& [c, x, y] : std::vector<std::tuple<int, double, double>>{{0, 505.875, 313.4375},
                                                                          {0, 375.3125, 310.0625},
                                                                          {0, 816.875, 653.4375},
                                                                          {0, 532.3125, 416.0},
                                                                          {1, 510.1875, 311.6875},
                                                                          {1, 631.6875, 317.875},
                                                                          {1, 485.125, 416.8125},
                                                                          {1, 658.1875, 414.3125}})
    frame.push(c, Vec2(x, y));
  IdentifyOptions alone;
  alone.accel_B = Vec3(-0.05256, 9.41685, -0.08965);
  IdentifyOptions checked = alone;
  checked.symmetries = sym.data();
  checked.n_symmetries = static_cast<int>(sym.size());
  std::mt19937 rng(59);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  int unique_alone = 0, unique = 0, twins = 0;
  const int trials = 100;
  for (int k = 0; k < trials; ++k) {
    BlobSet b = frame;
    if (k > 0)
      for (int i = 0; i < b.n; ++i) b.blobs[static_cast<std::size_t>(i)].px += fixtures::draws<2>(u, rng);
    unique_alone += identify_markers(rig, b, 2.0, alone).ok;
    const Identification id = identify_markers(rig, b, 2.0, checked);
    unique += id.ok;
    twins += id.ambiguous && id.n_candidates == 2 &&
             std::abs(quat_angle(id.candidates[1].q * id.candidates[0].q.conjugate()) - M_PI) < 0.05;
    if (k == 0) {
      EXPECT_TRUE(id.ambiguous);
      EXPECT_LT(std::abs(id.candidates[1].chi2 - id.candidates[0].chi2), 0.01);  // a twin: the same fit
    }
  }
  std::printf("unit 1439's frame and %d variants: unique by the search alone %d, with the twins checked %d; "
              "ambiguous as the pose and its 180-degree twin %d\n", trials - 1, unique_alone, unique, twins);
  EXPECT_GT(unique_alone, 0);  // what the check is for
  EXPECT_EQ(unique, 0);
  EXPECT_GE(twins, unique_alone);
}

TEST(Identification, TheUnitsFacingHoldsForARigCopyTheCalibrationMoved) {
  // The trapezoid's plane is 20 mm in front of the IMU: the LEDs' facing is
  // guessed from the rig file and picks one of the two poses. The online
  // calibration moves the markers of the copy identification uses; 15 mm
  // towards the IMU would drop the guess, 15 mm away would make one where the
  // rig file has none. unit_facing keeps the rig file's answer.
  const Rig rig = toed_in_rig(5.0, trapezoid());
  Rig moved = rig;
  for (Vec3& m : moved.markers) m.z() -= 0.015;
  ASSERT_GT(marker_facing(rig).front_B.norm(), 0.0);
  ASSERT_EQ(marker_facing(moved).front_B.norm(), 0.0);
  IdentifyOptions keep;
  keep.unit_facing = marker_facing(rig);
  std::mt19937 rng(48);
  SceneOptions so;
  int trials = 0, unique_kept = 0, ambiguous_moved = 0;
  while (trials < 100) {
    Scene s;
    if (!make_scene(moved, rng, so, &s)) continue;
    ++trials;
    unique_kept += identify_markers(moved, s.blobs, so.noise, keep).ok;
    ambiguous_moved += identify_markers(moved, s.blobs, so.noise).ambiguous;
  }
  EXPECT_GT(unique_kept, 90);
  EXPECT_GT(ambiguous_moved, 90);
}

TEST(Identification, NearSymmetricTrapezoidAt3m) {
  const Rig rig = toed_in_rig(5.0, trapezoid(0.005));  // one corner 5 mm off the symmetric place
  const UniqueStats st = run_unique(rig, far_noisy(2.6, 3.2, 3.0), 400, 41, false);
  print_stats("near-symmetric trapezoid 3 m 3 px", st);
  EXPECT_EQ(st.wrong, 0);
  EXPECT_GE(st.correct, 0.99 * st.trials);  // the rest ambiguous
}

TEST(Identification, EqualPairDistancesToolIsUniqueAt2_4m) {
  // The user's case in issue 13: 0 poses at 2.4 m with the distance-based search.
  const Rig rig = toed_in_rig(5.0, equal_pairs_tool());
  SceneOptions so = far_noisy(2.3, 2.5, 0.5);
  so.max_spurious = 0;
  const UniqueStats s05 = run_unique(rig, so, 400, 42, false);
  print_stats("equal pairs 2.4 m 0.5 px", s05);
  EXPECT_EQ(s05.wrong, 0);
  EXPECT_GE(s05.correct, 0.99 * s05.trials);
  // Far away, the tool reflected through a plane across the line of sight
  // (depth reversed: a relabeling) images nearly as the tool does; only the
  // facing of the LEDs (+z in B here, the layout is not planar so give it)
  // separates them once the noise hides the perspective.
  IdentifyOptions front;
  front.front_B = Vec3(0.0, 0.0, 1.0);
  so.noise = 1.4;
  const UniqueStats s14 = run_unique(rig, so, 400, 42, false, front);
  print_stats("equal pairs 2.4 m 1.4 px, front_B", s14);
  EXPECT_EQ(s14.wrong, 0);
  EXPECT_GE(s14.correct, 0.85 * s14.trials);  // the rest ambiguous (the depth-reversed relabeling)
}

TEST(Identification, WiimoteBlobNoiseOnTheExampleTriangle) {
  // Issue 13: pixel_noise ≥ 1.4 px gave 0 poses. With the gravity hint the
  // example triangle is unique at 1.4 and 2 px.
  const Rig rig = with_gravity(toed_in_rig());
  for (double noise : {1.4, 2.0}) {
    SceneOptions so;
    so.noise = noise;
    so.z_min = 0.8;
    so.z_max = 2.0;
    so.slots = 6;
    so.max_spurious = 3;
    so.spurious_near = true;
    const UniqueStats st = run_unique(rig, so, 500, 44, true);
    print_stats(noise < 2 ? "example triangle 1.4 px" : "example triangle 2 px", st);
    EXPECT_EQ(st.wrong, 0);
    EXPECT_GE(st.correct, 0.95 * st.trials);
  }
}

TEST(Identification, EquilateralTriangleIsAmbiguousWithItsThreeRotations) {
  const double r = 0.06;
  std::vector<Vec3> tri;
  for (int k = 0; k < 3; ++k)
    tri.emplace_back(r * std::cos(2.0 * M_PI * k / 3.0), r * std::sin(2.0 * M_PI * k / 3.0), 0.02);
  const Rig rig = with_gravity(toed_in_rig(10.0, tri));
  std::mt19937 rng(45);
  SceneOptions so;
  so.z_max = 2.0;
  int trials = 0, three = 0, truth_among = 0, rotations = 0, unique_hint = 0, wrong_hint = 0;
  while (trials < 300) {
    Scene s;
    if (!make_scene(rig, rng, so, &s)) continue;
    ++trials;
    const Identification id = identify_markers(rig, s.blobs, so.noise);
    EXPECT_FALSE(id.ok);
    if (id.ambiguous && id.n_candidates == 3) ++three;
    bool truth = false, cyclic = true;
    for (int i = 0; i < id.n_candidates; ++i) {
      const PoseCandidate& c = id.candidates[static_cast<std::size_t>(i)];
      truth = truth || wrong_candidate_labels(s, c) == 0;
      // Its labels are the truth's shifted by one cyclic step k: marker m is labeled m + k (mod 3).
      int k = -1;
      for (int o = 0; o < c.n_obs; ++o) {
        const MarkerObs& ob = c.obs[static_cast<std::size_t>(o)];
        for (int b = 0; b < s.blobs.n; ++b)
          if (s.blobs.blobs[static_cast<std::size_t>(b)].camera == ob.camera &&
              s.blobs.blobs[static_cast<std::size_t>(b)].px == ob.px) {
            const int kk = (ob.marker - s.label[static_cast<std::size_t>(b)] + 3) % 3;
            if (k < 0) k = kk;
            cyclic = cyclic && kk == k;
          }
      }
      // The mirror relabelings are excluded by properness and facing.
    }
    truth_among += truth;
    rotations += cyclic && id.n_candidates == 3;
    // The gravity hint picks the right one of the three.
    IdentifyOptions opt;
    opt.accel_B = accel_at_rest(s.q);
    const Identification g = identify_markers(rig, s.blobs, so.noise, opt);
    if (g.ok) {
      ++unique_hint;
      wrong_hint += wrong_labels(s, g) > 0;
    }
  }
  EXPECT_GE(three, 0.99 * trials);
  EXPECT_GE(truth_among, 0.99 * trials);
  EXPECT_GE(rotations, 0.99 * trials);
  EXPECT_EQ(wrong_hint, 0);
  EXPECT_GE(unique_hint, 0.99 * trials);
}

TEST(Identification, TimePerCallFourMarkersEightBlobsPerCamera) {
  // Measured, not asserted (a shared machine): 4 markers + 4 spurious blobs near them per camera.
  const Rig rig = with_gravity(toed_in_rig(5.0, trapezoid()));
  SceneOptions so = far_noisy(1.0, 2.0, 0.5);
  so.max_spurious = 8;  // always fills the 8 slots
  const UniqueStats st = run_unique(rig, so, 300, 46, true);
  print_stats("4 markers, 8 blobs per camera, 1-2 m", st);
  RecordProperty("identify_4m8b_us", std::to_string(st.us));
  EXPECT_EQ(st.wrong, 0);
  // At 3 m with 3 px of blob noise the tilt of the flat trapezoid is barely
  // seen; a spurious blob near a marker then sometimes fits as well as the
  // marker: 5 wrong of 2999 unique answers in 3000 trials (0.17 %; seeds
  // 47–49 with 200 trials: 1, 1, 0): a rate, not zero.
  const UniqueStats st3 = run_unique(rig, far_noisy(2.6, 3.2, 3.0), 200, 47, true);
  print_stats("4 markers, ≤ 8 blobs per camera, 3 m 3 px", st3);
  RecordProperty("identify_4m8b_3m_us", std::to_string(st3.us));
  EXPECT_GE(st3.unique, 0.95 * 200);
  EXPECT_LE(st3.wrong, 0.01 * st3.unique);
}

// --- sensor-unit calibration and gravity on simulated recordings -------------

struct Recording {
  sim::ScenarioOutput out;
  std::vector<ImuSample> imu;
  std::vector<BlobSet> frames;
};

Recording record(const sim::ScenarioConfig& c) {
  Recording r;
  r.out = sim::run_scenario(c);
  for (const Frame& f : decode_all(r.out.stream.data(), r.out.stream.size(), r.out.rig.n_cameras())) {
    if (f.type == FrameType::Imu) r.imu.push_back(to_imu_sample(f, r.out.rig.imu));
    if (f.type == FrameType::Camera) r.frames.push_back(to_blob_set(f));
  }
  return r;
}

TEST(SensorUnit, RecoversTheMarkersWithinAMillimetre) {
  sim::ScenarioConfig c;
  // A calibration recording: a minute of turning the unit by up to ±34° about
  // every axis (the hand-held default is ±25°), as a user would record it.
  c.kind = sim::ScenarioKind::Handheld;
  c.duration = 60.0;
  c.seed = 5;
  c.handheld.angle_amplitude = 0.6;
  c.rig = true_sensor_unit();
  const Recording rec = record(c);
  Rig nominal = rec.out.rig;
  nominal.markers = sim::default_rig().markers;
  const SensorUnitCalibration cal = calibrate_sensor_unit(nominal, rec.imu, rec.frames, {});
  ASSERT_EQ(cal.markers_B.size(), 3u);
  for (std::size_t i = 0; i < 3; ++i) {
    const double err = (cal.markers_B[i] - rec.out.rig.markers[i]).norm();
    EXPECT_LT(err, 1e-3) << "marker " << i << ": " << cal.markers_B[i].transpose() << " vs "
                         << rec.out.rig.markers[i].transpose();
    // The nominal rig was off by several mm.
    EXPECT_GT((nominal.markers[i] - rec.out.rig.markers[i]).norm(), 4e-3);
  }
  EXPECT_LT((cal.gravity_C - rec.out.gravity).norm(), 0.05);
  EXPECT_LT((cal.accel_bias_B - rec.out.accel_bias.front()).norm(), 0.05);
  EXPECT_LT((cal.gyro_bias_B - rec.out.gyro_bias.front()).norm(), 2e-3);
  EXPECT_GT(cal.frames_used, 0.9 * cal.frames);
  EXPECT_LT(cal.reprojection_rms_px, 1.0);
  EXPECT_FALSE(cal.message.empty());
  std::printf("%s\n", cal.message.c_str());
}

std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST(SensorUnit, TooLittleRotationSaysWhatToFix) {
  sim::ScenarioConfig c;
  c.kind = sim::ScenarioKind::Rail;  // translation along a rail, no rotation to speak of
  c.duration = 12.0;
  const Recording rec = record(c);
  const std::string msg = error_of([&] { calibrate_sensor_unit(rec.out.rig, rec.imu, rec.frames, {}); });
  EXPECT_NE(msg.find("too little rotation"), std::string::npos) << msg;
  EXPECT_NE(msg.find("two different axes"), std::string::npos) << msg;
  // No camera frames, or no markers in view.
  EXPECT_NE(error_of([&] { calibrate_sensor_unit(rec.out.rig, rec.imu, {}, {}); }).find("no camera frames"), std::string::npos);
  std::vector<BlobSet> empty(rec.frames.size());
  for (std::size_t i = 0; i < empty.size(); ++i) empty[i].t = rec.frames[i].t;
  EXPECT_NE(error_of([&] { calibrate_sensor_unit(rec.out.rig, rec.imu, empty, {}); }).find("could be identified"),
            std::string::npos);
}

TEST(Gravity, AtRest) {
  sim::ScenarioConfig c;
  c.kind = sim::ScenarioKind::Static;
  c.duration = 3.0;
  c.seed = 6;
  c.gravity = Vec3(0.8, 9.7, -1.2).normalized() * 9.81;
  c.gravity_in_rig = false;
  c.static_pose.q = (rotvec_to_quat(Vec3(0.2, -0.3, 0.1)) * sim::facing_cameras()).normalized();
  const Recording rec = record(c);
  ASSERT_FALSE(rec.out.rig.gravity.has_value());
  // The accelerometer bias is not observable at rest: with it given, G is exact
  // to the noise; without, G is off by about |a_b|.
  GravityOptions opt;
  opt.accel_bias_B = rec.out.accel_bias.front();
  const GravityEstimate g = estimate_gravity_detailed(rec.out.rig, rec.imu, rec.frames, opt);
  EXPECT_LT((g.gravity_C - *c.gravity).norm(), 0.05) << g.gravity_C.transpose();
  EXPECT_LT(quat_distance(g.q, c.static_pose.q), 0.01);
  // The mean gyro is the bias to the white noise: σ = ξω/√T per axis; 4σ in norm.
  const double sigma_bw = rec.out.rig.imu.gyro_noise / std::sqrt(g.duration);
  EXPECT_LT((g.mean_gyro_B - rec.out.gyro_bias.front()).norm(), 4.0 * std::sqrt(3.0) * sigma_bw);
  EXPECT_GT(g.frames_used, 60);
  const Vec3 g0 = estimate_gravity(rec.out.rig, rec.imu, rec.frames);
  EXPECT_LT((g0 - *c.gravity).norm(), rec.out.accel_bias.front().norm() + 0.05);
}

TEST(Gravity, RefusesAMovingUnit) {
  sim::ScenarioConfig c;
  c.kind = sim::ScenarioKind::Handheld;
  c.duration = 6.0;
  c.handheld.rest_start = 0.0;
  c.gravity_in_rig = false;
  const Recording rec = record(c);
  const std::string msg = error_of([&] { estimate_gravity(rec.out.rig, rec.imu, rec.frames); });
  EXPECT_NE(msg.find("not at rest"), std::string::npos) << msg;
  // And wrong scales: the specific force is not gravity.
  sim::ScenarioConfig s;
  s.kind = sim::ScenarioKind::Static;
  s.duration = 2.0;
  Recording st = record(s);
  for (ImuSample& x : st.imu) x.accel *= 0.5;
  const std::string m2 = error_of([&] { estimate_gravity(st.out.rig, st.imu, st.frames); });
  EXPECT_NE(m2.find("not gravity"), std::string::npos) << m2;
  EXPECT_NE(error_of([&] { estimate_gravity(st.out.rig, {}, st.frames); }).find("no IMU samples"), std::string::npos);
}

}  // namespace

// --- tool design (optical/tool_design.hpp) -------------------------------------

namespace {

bool any_contains(const std::vector<std::string>& w, const std::string& s) {
  for (const std::string& x : w)
    if (x.find(s) != std::string::npos) return true;
  return false;
}

TEST(ToolDesign, EquilateralTriangleIsThreeFoldSymmetric) {
  std::vector<Vec3> tri;
  for (int k = 0; k < 3; ++k) tri.emplace_back(0.06 * std::cos(2.0 * M_PI * k / 3.0), 0.06 * std::sin(2.0 * M_PI * k / 3.0), 0.02);
  const ToolDesignReport r = check_tool_design(toed_in_rig(10.0, tri), 1.5);
  EXPECT_TRUE(r.ambiguous);
  EXPECT_EQ(r.symmetry_order, 3);
  int flips = 0, turns = 0;
  for (const ToolLabeling& l : r.labelings) {
    EXPECT_TRUE(l.symmetry);
    EXPECT_LT(l.residual_m, 1e-9);
    if (l.faces_away) {
      ++flips;
      EXPECT_NEAR(l.angle_rad, M_PI, 1e-6);
    } else {
      ++turns;
      EXPECT_NEAR(l.angle_rad, 2.0 * M_PI / 3.0, 1e-6);
    }
  }
  EXPECT_EQ(turns, 2);
  EXPECT_EQ(flips, 3);
  EXPECT_TRUE(any_contains(r.warnings, "3-fold symmetric")) << r.warnings.size();
}

TEST(ToolDesign, RigFileExampleTriangleIsNearSymmetric) {
  const Rig rig = toed_in_rig();  // the rig-file example's markers
  // At 0.8 m the 120° relabelings are near-symmetric; at 1.5 m (σ ≈ 2.8 mm)
  // below the noise: ambiguous, as identify_markers finds without a gravity hint.
  for (double D : {0.8, 1.5}) {
    const ToolDesignReport far = check_tool_design(rig, D);
    EXPECT_EQ(far.symmetry_order, 1);  // the mirror flip is exact but turns the LEDs away
    bool flip = false;
    for (const ToolLabeling& l : far.labelings)
      if (l.symmetry) flip = flip || (l.faces_away && l.perm == std::vector<int>{0, 2, 1});
    EXPECT_TRUE(flip);
    EXPECT_EQ(far.ambiguous, D > 1.0);
    EXPECT_EQ(far.near_symmetric, D < 1.0);
    // The 120° relabelings (0→1, 1→2, 2→0 and back) misfit by 2.0 mm.
    int cyclic = 0;
    for (const ToolLabeling& l : far.labelings)
      if (!l.faces_away && (l.perm == std::vector<int>{1, 2, 0} || l.perm == std::vector<int>{2, 0, 1})) {
        ++cyclic;
        EXPECT_NEAR(l.residual_m, 0.0020, 0.0002);
        EXPECT_EQ(l.ambiguous, D > 1.0);
      }
    EXPECT_EQ(cyclic, 2);
    EXPECT_TRUE(any_contains(far.warnings, "0→1, 1→2, 2→0")) << far.warnings.front();
    // Seen from every side (marker_front "any"), the flip is not removed.
    Rig any = rig;
    any.markers_any_side = true;
    const ToolDesignReport omni = check_tool_design(any, D);
    EXPECT_EQ(omni.front_B.norm(), 0.0);
    EXPECT_EQ(omni.symmetry_order, 2);
    EXPECT_TRUE(any_contains(far.warnings, D > 1.0 ? "ambiguous: the relabeling" : "near-symmetric: the relabeling"));
    EXPECT_TRUE(any_contains(far.warnings, "distances |m0 m1| and |m0 m2| differ by 0.0 mm"));
  }
  // Close up the triangulation noise is small enough: no near-symmetry left.
  const ToolDesignReport near = check_tool_design(rig, 0.4);
  EXPECT_FALSE(near.near_symmetric);
  EXPECT_FALSE(near.ambiguous);
}

TEST(ToolDesign, ScaleneTriangleIsFine) {
  const Rig rig = toed_in_rig(10.0, {{0.08, 0.0, 0.02}, {-0.03, 0.05, 0.02}, {-0.05, -0.06, 0.02}});
  const ToolDesignReport r = check_tool_design(rig, 1.0);
  EXPECT_FALSE(r.ambiguous);
  EXPECT_FALSE(r.near_symmetric);
  EXPECT_FALSE(r.degenerate);
  EXPECT_TRUE(r.warnings.empty()) << r.warnings.front();
  EXPECT_GT(r.distance_ratio, 3.0);
  EXPECT_EQ(r.distances_m.size(), 3u);
  EXPECT_NEAR(r.distances_m[0], std::hypot(0.11, 0.05), 1e-12);
  // σ_d grows with the distance squared (depth of a 0.25 m baseline).
  // σ_d grows between linearly (lateral) and with the square (depth) of the distance.
  const double growth = check_tool_design(rig, 2.0).sigma_distance_m / r.sigma_distance_m;
  EXPECT_GT(growth, 2.0);
  EXPECT_LT(growth, 4.0);
}

TEST(ToolDesign, CollinearMarkersWarn) {
  const ToolDesignReport line = check_tool_design(toed_in_rig(10.0, {{0.0, 0.0, 0.02}, {0.05, 0.0, 0.02}, {0.12, 0.001, 0.02}}), 1.0);
  EXPECT_TRUE(line.degenerate);
  EXPECT_TRUE(any_contains(line.warnings, "collinear"));
  // Four markers, three of them on a line: a warning, not degenerate.
  const ToolDesignReport three =
      check_tool_design(toed_in_rig(10.0, {{0.0, 0.0, 0.02}, {0.05, 0.0, 0.02}, {0.12, 0.0, 0.02}, {0.03, 0.09, 0.02}}), 1.0);
  EXPECT_FALSE(three.degenerate);
  EXPECT_TRUE(any_contains(three.warnings, "markers 0, 1, 2 are nearly collinear"));
}

TEST(ToolDesign, EqualPairsNonPlanarToolHasNoProperSymmetry) {
  const ToolDesignReport r = check_tool_design(toed_in_rig(5.0, equal_pairs_tool()), 2.4);
  EXPECT_FALSE(r.ambiguous);
  EXPECT_FALSE(r.near_symmetric);
  EXPECT_LT(r.min_distance_diff_m, 1e-12);  // equal in pairs
  EXPECT_TRUE(any_contains(r.warnings, "distances alone cannot tell"));
}

TEST(ToolDesign, TypicalWorkingDistanceIsWhereTheAxesCross) {
  // Camera 1 0.25 m to the left, toed in by 10°: the axes cross at 0.25 / tan 10° ≈ 1.42 m.
  EXPECT_NEAR(typical_working_distance(toed_in_rig(10.0)), 0.25 / std::tan(10.0 * M_PI / 180.0), 1e-6);
  EXPECT_DOUBLE_EQ(typical_working_distance(toed_in_rig(0.0)), 1.5);  // parallel
  EXPECT_NE(check_tool_design(toed_in_rig(0.0), 0.0).distance_m, 0.0);
  Rig two = toed_in_rig();
  two.markers.resize(2);
  EXPECT_THROW(check_tool_design(two, 1.0), RigError);
}

}  // namespace
}  // namespace test_identification
