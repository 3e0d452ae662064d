// Triangulation (optical/triangulation.hpp): OpenCV's own test cases, random
// points against cv::triangulatePoints, the full camera model, covariance
// against Monte-Carlo, degenerate geometry.
#include <gtest/gtest.h>

#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <random>
#include <vector>

#include "fixtures.hpp"
#include "oitrack/optical/triangulation.hpp"

namespace test_triangulation {  // one namespace per test file: the files also build as one unity translation unit

namespace {

using namespace oitrack;

Mat34 mat34(std::initializer_list<double> v) {
  Mat34 P;
  auto it = v.begin();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) P(r, c) = *it++;
  return P;
}

TEST(Triangulation, OpenCVCaseSimple) {
  // OpenCV's test_triangulation.cpp, "regression_10929"-style simple case.
  const Mat34 P[2] = {mat34({250, 0, 200, 0, 0, 250, 150, 0, 0, 0, 1, 0}),
                      mat34({250, 0, 200, -250, 0, 250, 150, 0, 0, 0, 1, 0})};
  const Vec2 x[2] = {Vec2(200, 0), Vec2(170, 1)};
  const Vec3 X = triangulate_dlt(P, x, 2);
  EXPECT_NEAR(X.x(), 0.0, 0.1);
  EXPECT_NEAR(X.y(), -5.0, 0.1);
  EXPECT_NEAR(X.z(), 25.0 / 3.0, 0.1);
}

TEST(Triangulation, OpenCVCaseCalibratedStereo) {
  Mat3 K1, K2, R2;
  K1 << 6137.147949, 0.0, 644.974609, 0.0, 6137.147949, 573.442749, 0.0, 0.0, 1.0;
  K2 << 6137.147949, 0.0, 644.674438, 0.0, 6137.147949, 573.079834, 0.0, 0.0, 1.0;
  Mat34 Rt2;
  Rt2 << 0.998297, 0.0064108, -0.0579766, 143.614334, -0.0065818, 0.999975, -0.00275888, -5.160085, 0.0579574,
      0.00313577, 0.998314, 96.066109;
  Mat34 Rt1 = Mat34::Zero();
  Rt1.leftCols<3>().setIdentity();
  const Mat34 P[2] = {K1 * Rt1, K2 * Rt2};
  const Vec2 x[2] = {Vec2(438, 19), Vec2(452.3636, 16.452225)};
  const Vec3 X = triangulate_dlt(P, x, 2);
  EXPECT_NEAR(X.x(), -81.049530, 2.0);
  EXPECT_NEAR(X.y(), -215.702804, 2.0);
  EXPECT_NEAR(X.z(), 2401.645449, 2.0);
}

TEST(Triangulation, DltMatchesOpenCVOnRandomPoints) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::normal_distribution<double> noise(0.0, 0.7);
  Mat3 K;
  K << 1334.0, 0.0, 511.5, 0.0, 1334.0, 383.5, 0.0, 0.0, 1.0;
  for (int trial = 0; trial < 20; ++trial) {
    Mat34 Rt2;
    Rt2.leftCols<3>() = rotvec_to_quat(Vec3(0.05, 0.2, 0.05).cwiseProduct(fixtures::draws<3>(u, rng))).toRotationMatrix();
    Rt2.col(3) = Vec3(-0.25, 0.0, 0.0) + Vec3(0.05, 0.02, 0.02).cwiseProduct(fixtures::draws<3>(u, rng));
    Mat34 Rt1 = Mat34::Zero();
    Rt1.leftCols<3>().setIdentity();
    const Mat34 P[2] = {K * Rt1, K * Rt2};
    cv::Mat P1(3, 4, CV_64F), P2(3, 4, CV_64F);
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 4; ++c) {
        P1.at<double>(r, c) = P[0](r, c);
        P2.at<double>(r, c) = P[1](r, c);
      }
    const int n = 30;
    cv::Mat x1(2, n, CV_64F), x2(2, n, CV_64F);
    std::vector<Vec2> e1, e2;
    for (int i = 0; i < n; ++i) {
      const Vec3 X = Vec3(0.0, 0.0, 1.5) + Vec3(0.4, 0.3, 1.0).cwiseProduct(fixtures::draws<3>(u, rng));
      for (int v = 0; v < 2; ++v) {
        const Vec3 h = P[v] * X.homogeneous();
        const Vec2 px = h.hnormalized() + fixtures::draws<2>(noise, rng);
        (v == 0 ? e1 : e2).push_back(px);
        cv::Mat& m = v == 0 ? x1 : x2;
        m.at<double>(0, i) = px.x();
        m.at<double>(1, i) = px.y();
      }
    }
    cv::Mat Xh;
    cv::triangulatePoints(P1, P2, x1, x2, Xh);
    ASSERT_EQ(Xh.type(), CV_64F);
    for (int i = 0; i < n; ++i) {
      const Vec2 x[2] = {e1[static_cast<std::size_t>(i)], e2[static_cast<std::size_t>(i)]};
      const Vec3 X = triangulate_dlt(P, x, 2);
      const double w = Xh.at<double>(3, i);
      const Vec3 Xcv(Xh.at<double>(0, i) / w, Xh.at<double>(1, i) / w, Xh.at<double>(2, i) / w);
      EXPECT_LT((X - Xcv).norm(), 1e-8 * X.norm()) << "trial " << trial << " point " << i;
    }
  }
}

TEST(Triangulation, BadInputGivesNaN) {
  const Mat34 P[1] = {Mat34::Identity()};
  const Vec2 x[1] = {Vec2(0, 0)};
  EXPECT_FALSE(triangulate_dlt(P, x, 1).allFinite());
}

std::vector<MarkerObs> observe(const Rig& rig, const Vec3& X) {
  std::vector<MarkerObs> obs;
  for (int c = 0; c < rig.n_cameras(); ++c) {
    Vec2 px;
    if (rig.cameras[static_cast<std::size_t>(c)].project(rig.extrinsics[static_cast<std::size_t>(c)].apply(X), &px))
      obs.push_back(MarkerObs{0, c, px});
  }
  return obs;
}

TEST(Triangulation, FullCameraModelIsExact) {
  const Rig rig = fixtures::rig_file_example_distorted();
  std::mt19937 rng(12);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int trial = 0; trial < 200; ++trial) {
    const Vec3 X = Vec3(0.0, 0.0, 1.5) + Vec3(0.4, 0.25, 0.8).cwiseProduct(fixtures::draws<3>(u, rng));
    const std::vector<MarkerObs> obs = observe(rig, X);
    ASSERT_EQ(obs.size(), 2u);
    const Triangulated t = triangulate(rig, obs.data(), 2, 0.5);
    ASSERT_TRUE(t.ok) << "trial " << trial;
    EXPECT_LT((t.X - X).norm(), 1e-9);
    EXPECT_LT(t.rms_px, 1e-6);
    EXPECT_EQ(t.n_views, 2);
    EXPECT_GT(t.cov(2, 2), t.cov(0, 0));  // depth is the weak direction
  }
}

TEST(Triangulation, ThreeCameras) {
  json j = fixtures::rig_file_example_without_gravity();
  j["cameras"].push_back(j["cameras"][0]);
  json s1 = j["stereo"];
  json s2 = s1;
  s2["T"] = {0.0, 0.2, 0.05};
  s2["R"] = detail::mat_to_json(rotvec_to_quat(Vec3(0.1, 0.0, 0.0)).toRotationMatrix());
  j["stereo"] = json::array({s1, s2});
  const Rig rig = Rig::from_json(j);
  const Vec3 X(0.1, -0.05, 1.4);
  std::vector<MarkerObs> obs = observe(rig, X);
  ASSERT_EQ(obs.size(), 3u);
  obs[2].px += Vec2(0.3, -0.2);
  const Triangulated t3 = triangulate(rig, obs.data(), 3, 0.5);
  const Triangulated t2 = triangulate(rig, obs.data(), 2, 0.5);
  ASSERT_TRUE(t3.ok);
  ASSERT_TRUE(t2.ok);
  EXPECT_EQ(t3.n_views, 3);
  EXPECT_GT(t3.rms_px, 0.0);
  EXPECT_LT((t3.X - X).norm(), 3e-3);
  EXPECT_LT(t3.cov.trace(), t2.cov.trace());  // a third view can only help
}

TEST(Triangulation, CovarianceMatchesMonteCarlo) {
  const Rig rig = fixtures::rig_file_example_distorted();
  std::mt19937 rng(13);
  std::normal_distribution<double> noise(0.0, 0.5);
  const Vec3 X(0.15, -0.1, 1.6);
  const std::vector<MarkerObs> clean = observe(rig, X);
  const Triangulated ref = triangulate(rig, clean.data(), 2, 0.5);
  ASSERT_TRUE(ref.ok);
  const int N = 4000;
  Vec3 mean = Vec3::Zero();
  Mat3 S = Mat3::Zero();
  double maha = 0.0;
  const Mat3 info = ref.cov.inverse();
  for (int i = 0; i < N; ++i) {
    std::vector<MarkerObs> obs = clean;
    for (MarkerObs& o : obs) o.px += fixtures::draws<2>(noise, rng);
    const Triangulated t = triangulate(rig, obs.data(), 2, 0.5);
    ASSERT_TRUE(t.ok);
    const Vec3 e = t.X - X;
    mean += e;
    S += e * e.transpose();
    maha += e.dot(info * e);
  }
  mean /= N;
  S /= N;
  maha /= N;
  // E[eᵀΣ⁻¹e] = 3 (std of the mean of χ²₃ over N draws: √(6/N) ≈ 0.04).
  EXPECT_NEAR(maha, 3.0, 0.2);
  for (int k = 0; k < 3; ++k) {
    EXPECT_NEAR(S(k, k) / ref.cov(k, k), 1.0, 0.1) << "axis " << k;
    EXPECT_LT(std::abs(mean[k]), 4.0 * std::sqrt(ref.cov(k, k) / N) + 1e-6) << "bias on axis " << k;
  }
  // The depth-lateral correlation is reproduced too.
  const double rho_mc = S(0, 2) / std::sqrt(S(0, 0) * S(2, 2));
  const double rho = ref.cov(0, 2) / std::sqrt(ref.cov(0, 0) * ref.cov(2, 2));
  EXPECT_NEAR(rho_mc, rho, 0.05);
}

TEST(Triangulation, DegenerateGeometryIsRejected) {
  const Rig rig = fixtures::rig_file_example_distorted();
  const Vec3 X(0.1, 0.05, 1.5);
  std::vector<MarkerObs> obs = observe(rig, X);
  // One view only.
  EXPECT_FALSE(triangulate(rig, obs.data(), 1, 0.5).ok);
  // The same camera twice: parallel rays, no depth.
  std::vector<MarkerObs> same = {obs[0], obs[0]};
  EXPECT_FALSE(triangulate(rig, same.data(), 2, 0.5).ok);
  // Rays that meet behind the cameras: mirror camera 1's disparity about the
  // image of the point at infinity on camera 0's ray.
  Vec2 inf;
  ASSERT_TRUE(rig.cameras[1].project(rig.extrinsics[1].R * X, &inf));
  std::vector<MarkerObs> behind = obs;
  behind[1].px = inf - (obs[1].px - inf);
  EXPECT_FALSE(triangulate(rig, behind.data(), 2, 0.5).ok);
  // A camera index out of range is ignored, leaving one view.
  std::vector<MarkerObs> bad = obs;
  bad[1].camera = 5;
  EXPECT_FALSE(triangulate(rig, bad.data(), 2, 0.5).ok);
}

}  // namespace
}  // namespace test_triangulation
