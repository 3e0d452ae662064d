// Identification of unlabeled blobs (optical/identification.hpp): random poses
// of a default-like rig (two 1024×768 cameras, f ≈ 1330 px, 0.25 m baseline,
// the rig-file example's three markers) with pixel noise, shuffled slots,
// spurious blobs and hidden markers. The labels must be right or ok = false.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <random>
#include <vector>

#include "oitrack/optical/identification.hpp"

namespace {

using namespace oitrack;

// Two Wiimote-like cameras; camera 1 sits 0.25 m to the left of camera 0 and
// is turned towards it by `toe_in` (the optical axes cross at about 1.4 m for 10°).
Rig make_rig(double toe_in_deg = 10.0, std::vector<Vec3> markers = {}) {
  Rig rig;
  for (const char* name : {"right", "left"}) {
    Camera cam(1330.0, 1330.0, 511.5, 383.5, 1024, 768);
    cam.name = name;
    rig.cameras.push_back(cam);
  }
  rig.extrinsics.resize(2);
  const Mat3 M = Eigen::AngleAxisd(toe_in_deg * M_PI / 180.0, Vec3::UnitY()).toRotationMatrix();
  rig.extrinsics[1].R = M.transpose();
  rig.extrinsics[1].T = -M.transpose() * Vec3(-0.25, 0.0, 0.0);
  rig.markers = markers.empty() ? std::vector<Vec3>{{0.06, 0.0, 0.02}, {-0.03, 0.05, 0.02}, {-0.03, -0.05, 0.02}}
                                : markers;
  rig.validate("test rig");
  return rig;
}

// Sensor unit facing the cameras: 180° about x, then a random tilt.
Quat random_attitude(std::mt19937& rng, double max_tilt_deg) {
  std::normal_distribution<double> n(0.0, 1.0);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const Vec3 axis = Vec3(n(rng), n(rng), n(rng)).normalized();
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
};

bool make_scene(const Rig& rig, std::mt19937& rng, const SceneOptions& so, Scene* s) {
  std::uniform_real_distribution<double> u(-1.0, 1.0), uz(so.z_min, so.z_max), u01(0.0, 1.0);
  std::normal_distribution<double> noise(0.0, so.noise);
  const double z = uz(rng);
  s->p = Vec3(-0.125 + 0.25 * z * u(rng), 0.2 * z * u(rng), z);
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
      px += Vec2(noise(rng), noise(rng));
      px = (px * 16.0).array().round() / 16.0;  // the wire's 1/16 px
      if (!cam.in_image(px)) return false;      // keep the scenes where all markers are in view
      if (m == hidden_marker && c == hidden_camera) continue;
      blobs.emplace_back(px, m);
    }
    const int room = std::max(0, so.slots - static_cast<int>(blobs.size()));
    const int n_spur = std::min(room, so.max_spurious > 0 ? static_cast<int>(u01(rng) * (so.max_spurious + 1)) : 0);
    for (int k = 0; k < n_spur; ++k) blobs.emplace_back(Vec2(u01(rng) * 1023.0, u01(rng) * 767.0), -1);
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
};

Stats run(const Rig& rig, const SceneOptions& so, int n, unsigned seed) {
  std::mt19937 rng(seed);
  Stats st;
  while (st.trials < n) {
    Scene s;
    if (!make_scene(rig, rng, so, &s)) continue;
    ++st.trials;
    const Identification id = identify_markers(rig, s.blobs, so.noise);
    if (!id.ok) continue;
    ++st.ok;
    const int w = wrong_labels(s, id);
    st.wrong += w > 0;
    if (w == 0 && (quat_distance(id.q, s.q) > 0.05 || (id.p - s.p).norm() > 0.02)) ++st.wrong_pose;
  }
  return st;
}

TEST(Identification, AllMarkersVisible) {
  const Rig rig = make_rig();
  SceneOptions so;
  const Stats st = run(rig, so, 1500, 21);
  EXPECT_EQ(st.wrong, 0);
  EXPECT_EQ(st.wrong_pose, 0);
  EXPECT_GT(st.ok, 0.95 * st.trials) << st.ok << " of " << st.trials;
}

TEST(Identification, ParallelCamerasOfTheRigFileExample) {
  const Rig rig = make_rig(0.0);
  SceneOptions so;
  so.z_min = 0.8;
  const Stats st = run(rig, so, 1000, 22);
  EXPECT_EQ(st.wrong, 0);
  EXPECT_EQ(st.wrong_pose, 0);
  EXPECT_GT(st.ok, 0.95 * st.trials) << st.ok << " of " << st.trials;
}

TEST(Identification, SpuriousBlobs) {
  const Rig rig = make_rig();
  SceneOptions so;
  so.max_spurious = 4;  // fills the slots: up to 4 blobs per camera
  const Stats st = run(rig, so, 1500, 23);
  EXPECT_EQ(st.wrong, 0);
  EXPECT_EQ(st.wrong_pose, 0);
  EXPECT_GT(st.ok, 0.9 * st.trials) << st.ok << " of " << st.trials;
}

TEST(Identification, OneMarkerHiddenInOneCamera) {
  // Three markers: only two are triangulated, so no pose, but never a wrong label.
  const Rig rig = make_rig();
  SceneOptions so;
  so.hide_one = true;
  so.max_spurious = 2;
  const Stats st = run(rig, so, 800, 24);
  EXPECT_EQ(st.wrong, 0);
  EXPECT_EQ(st.ok, 0);
}

TEST(Identification, FourMarkersOneHiddenUsesTheSingleCameraBlob) {
  const Rig rig = make_rig(10.0, {{0.06, 0.0, 0.02}, {-0.03, 0.05, 0.02}, {-0.03, -0.05, 0.02}, {0.01, 0.02, 0.06}});
  SceneOptions so;
  so.hide_one = true;
  so.slots = 5;
  std::mt19937 rng(25);
  int trials = 0, ok = 0, wrong = 0, with_single = 0;
  while (trials < 600) {
    Scene s;
    if (!make_scene(rig, rng, so, &s)) continue;
    ++trials;
    const Identification id = identify_markers(rig, s.blobs, so.noise);
    if (!id.ok) continue;
    ++ok;
    wrong += wrong_labels(s, id) > 0;
    with_single += id.n_obs == 7 && id.markers_found == 4 && id.markers_triangulated >= 3;
  }
  EXPECT_EQ(wrong, 0);
  EXPECT_GT(ok, 0.9 * trials) << ok << " of " << trials;
  EXPECT_GT(with_single, 0.9 * ok);  // the marker seen by one camera is associated too
}

TEST(Identification, CovarianceIsConsistent) {
  const Rig rig = make_rig();
  SceneOptions so;
  std::mt19937 rng(26);
  double nees = 0.0;
  int n = 0;
  while (n < 400) {
    Scene s;
    if (!make_scene(rig, rng, so, &s)) continue;
    const Identification id = identify_markers(rig, s.blobs, so.noise);
    if (!id.ok) continue;
    Eigen::Matrix<double, 6, 1> e;
    e.head<3>() = s.p - id.p;
    e.tail<3>() = quat_to_rotvec(s.q * id.q.conjugate());  // q_true = exp(θ/2)∗q̂
    nees += e.dot(id.cov.ldlt().solve(e));
    ++n;
  }
  // E[NEES] = 6; quantisation adds a little to the 0.5 px noise.
  EXPECT_NEAR(nees / n, 6.0, 1.0);
}

TEST(Identification, RejectsWhatCannotBeIdentified) {
  const Rig rig = make_rig();
  BlobSet empty;
  EXPECT_FALSE(identify_markers(rig, empty, 0.5).ok);
  // Only spurious blobs.
  std::mt19937 rng(27);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  int ok = 0;
  for (int t = 0; t < 300; ++t) {
    BlobSet b;
    for (int c = 0; c < 2; ++c)
      for (int k = 0; k < 4; ++k) b.push(c, Vec2(u(rng) * 1023.0, u(rng) * 767.0));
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
  EXPECT_FALSE(identify_markers(rig, one, 0.5).ok);
  EXPECT_TRUE(identify_markers(rig, s.blobs, 0.5).ok);
  EXPECT_FALSE(identify_markers(rig, s.blobs, 0.0).ok);  // pixel noise must be positive
}

TEST(Identification, FacingPriorOffMeansSymmetricRigIsAmbiguous) {
  // The example triangle is isosceles (|m0 m1| = |m0 m2|): a labeling and its
  // mirror (180° about the symmetry axis) place the markers identically.
  const Rig rig = make_rig();
  IdentifyOptions opt;
  opt.facing = FacingPrior::None;
  std::mt19937 rng(28);
  SceneOptions so;
  int ok = 0, ambiguous = 0;
  for (int t = 0; t < 100; ++t) {
    Scene s;
    if (!make_scene(rig, rng, so, &s)) continue;
    const Identification id = identify_markers(rig, s.blobs, 0.5, opt);
    ok += id.ok;
    ambiguous += id.ambiguous;
  }
  EXPECT_EQ(ok, 0);
  EXPECT_GT(ambiguous, 90);
}

TEST(Identification, AsymmetricRigNeedsNoPrior) {
  const Rig rig = make_rig(10.0, {{0.07, 0.0, 0.02}, {-0.03, 0.05, 0.02}, {-0.02, -0.06, 0.02}});
  IdentifyOptions opt;
  opt.facing = FacingPrior::None;
  std::mt19937 rng(29);
  SceneOptions so;
  so.z_max = 1.4;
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

TEST(Identification, AssociateWithPose) {
  const Rig rig = make_rig();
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
  const Rig rig = make_rig();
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
    for (const Scene& s : scenes) ok += identify_markers(rig, s.blobs, 0.5).ok;
  const double us = std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count() /
                    (5.0 * static_cast<double>(scenes.size()));
  RecordProperty("identify_us", std::to_string(us));
  std::printf("identify_markers: %.1f µs per frame (%d ok)\n", us, ok);
  EXPECT_LT(us, 500.0);  // loose: a shared CI machine; about 20–50 µs on an idle one
}

}  // namespace
