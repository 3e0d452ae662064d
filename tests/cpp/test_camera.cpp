// Camera model (model/camera.hpp) against OpenCV's projectPoints: every
// distortion-coefficient count the rig file allows, the tilted sensor included;
// undistortion round trips; analytic Jacobians against finite differences.
#include <gtest/gtest.h>

#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <random>
#include <vector>

#include "draws.hpp"
#include "oitrack/model/camera.hpp"

namespace test_camera {  // one namespace per test file: the files also build as one unity translation unit

namespace {

using namespace oitrack;

// Moderate random coefficients, in OpenCV's order, as a calibration produces.
std::vector<double> random_dist(std::mt19937& rng, int n) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const double scale[14] = {0.3, 0.1, 0.005, 0.005, 0.05, 0.05, 0.02, 0.01, 0.005, 0.002, 0.005, 0.002, 0.03, 0.03};
  std::vector<double> d(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) d[static_cast<std::size_t>(i)] = scale[i] * u(rng);
  return d;
}

Camera random_camera(std::mt19937& rng, int n_dist) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const Vec4 r = fixtures::draws<4>(u, rng);
  Camera cam(1330.0 + 50.0 * r[0], 1330.0 + 50.0 * r[1], 511.5 + 20.0 * r[2], 383.5 + 20.0 * r[3], 1024, 768);
  const std::vector<double> d = random_dist(rng, n_dist);
  cam.set_distortion(d.data(), n_dist);
  return cam;
}

// A point in the camera frame whose ray lies inside the field of view.
Vec3 random_point(std::mt19937& rng) {
  std::uniform_real_distribution<double> u(-1.0, 1.0), z(0.4, 3.0);
  const double depth = z(rng);
  const Vec2 r = fixtures::draws<2>(u, rng);
  return Vec3(0.38 * r[0] * depth, 0.29 * r[1] * depth, depth);
}

cv::Mat cv_K(const Camera& c) {
  return (cv::Mat_<double>(3, 3) << c.fx, 0.0, c.cx, 0.0, c.fy, c.cy, 0.0, 0.0, 1.0);
}

cv::Mat cv_dist(const Camera& c) {
  cv::Mat d(1, c.n_dist, CV_64F);
  for (int i = 0; i < c.n_dist; ++i) d.at<double>(0, i) = c.dist[i];
  return d;
}

class CameraVsOpenCV : public ::testing::TestWithParam<int> {};

TEST_P(CameraVsOpenCV, ProjectMatchesProjectPoints) {
  const int n_dist = GetParam();
  std::mt19937 rng(100 + static_cast<unsigned>(n_dist));
  for (int trial = 0; trial < 20; ++trial) {
    const Camera cam = random_camera(rng, n_dist);
    std::vector<cv::Point3d> pts;
    std::vector<Vec3> X;
    for (int i = 0; i < 50; ++i) {
      X.push_back(random_point(rng));
      pts.emplace_back(X.back().x(), X.back().y(), X.back().z());
    }
    std::vector<cv::Point2d> img;
    cv::Mat jac;
    const cv::Mat zero = cv::Mat::zeros(3, 1, CV_64F);
    cv::projectPoints(pts, zero, zero, cv_K(cam), n_dist ? cv_dist(cam) : cv::Mat(), img, jac);
    for (std::size_t i = 0; i < X.size(); ++i) {
      Vec2 px;
      Mat23 J;
      ASSERT_TRUE(cam.project(X[i], &px, &J));
      EXPECT_NEAR(px.x(), img[i].x, 1e-7) << "n_dist " << n_dist << " point " << i;
      EXPECT_NEAR(px.y(), img[i].y, 1e-7) << "n_dist " << n_dist << " point " << i;
      // With rvec = 0 the tvec columns (3..5) of OpenCV's Jacobian are d(pixel)/dX.
      for (int r = 0; r < 2; ++r)
        for (int k = 0; k < 3; ++k)
          EXPECT_NEAR(J(r, k), jac.at<double>(static_cast<int>(2 * i) + r, 3 + k), 1e-6 * (1.0 + std::abs(J(r, k))));
    }
  }
}

TEST_P(CameraVsOpenCV, UndistortRoundTrip) {
  const int n_dist = GetParam();
  std::mt19937 rng(200 + static_cast<unsigned>(n_dist));
  for (int trial = 0; trial < 20; ++trial) {
    const Camera cam = random_camera(rng, n_dist);
    for (int i = 0; i < 50; ++i) {
      const Vec3 X = random_point(rng);
      Vec2 px, xy, upx;
      ASSERT_TRUE(cam.project(X, &px));
      ASSERT_TRUE(cam.undistort_normalized(px, &xy));
      EXPECT_NEAR(xy.x(), X.x() / X.z(), 1e-10);
      EXPECT_NEAR(xy.y(), X.y() / X.z(), 1e-10);
      ASSERT_TRUE(cam.undistort_pixel(px, &upx));
      EXPECT_NEAR(upx.x(), cam.fx * X.x() / X.z() + cam.cx, 1e-7);
      Vec3 r;
      ASSERT_TRUE(cam.ray(px, &r));
      EXPECT_NEAR((r - X / X.z()).norm(), 0.0, 1e-10);
    }
  }
}

TEST_P(CameraVsOpenCV, JacobiansMatchFiniteDifferences) {
  const int n_dist = GetParam();
  std::mt19937 rng(300 + static_cast<unsigned>(n_dist));
  for (int trial = 0; trial < 20; ++trial) {
    const Camera cam = random_camera(rng, n_dist);
    for (int i = 0; i < 20; ++i) {
      const Vec3 X = random_point(rng);
      Vec2 px;
      Mat23 J;
      ASSERT_TRUE(cam.project(X, &px, &J));
      const double h = 1e-6;
      for (int k = 0; k < 3; ++k) {
        Vec3 a = X, b = X;
        a[k] += h;
        b[k] -= h;
        Vec2 pa, pb;
        ASSERT_TRUE(cam.project(a, &pa));
        ASSERT_TRUE(cam.project(b, &pb));
        const Vec2 fd = (pa - pb) / (2.0 * h);
        EXPECT_NEAR(J(0, k), fd.x(), 1e-5 * (1.0 + std::abs(fd.x())));
        EXPECT_NEAR(J(1, k), fd.y(), 1e-5 * (1.0 + std::abs(fd.y())));
      }
      const Vec2 xy(X.x() / X.z(), X.y() / X.z());
      Mat2 Jd;
      cam.distort(xy, &Jd);
      const double hd = 1e-7;
      for (int k = 0; k < 2; ++k) {
        Vec2 a = xy, b = xy;
        a[k] += hd;
        b[k] -= hd;
        const Vec2 fd = (cam.distort(a) - cam.distort(b)) / (2.0 * hd);
        EXPECT_NEAR(Jd(0, k), fd.x(), 1e-6);
        EXPECT_NEAR(Jd(1, k), fd.y(), 1e-6);
      }
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Camera, CameraVsOpenCV, ::testing::Values(0, 4, 5, 8, 12, 14),
                         [](const ::testing::TestParamInfo<int>& i) { return "dist" + std::to_string(i.param); });

TEST(Camera, TiltOnlyStillCountsAsDistortion) {
  Camera cam(1000.0, 1000.0, 500.0, 400.0, 1000, 800);
  double d[14] = {0};
  d[12] = 0.02;
  cam.set_distortion(d, 14);
  EXPECT_TRUE(cam.has_distortion());
  Vec2 px, xy;
  ASSERT_TRUE(cam.project(Vec3(0.1, -0.2, 1.0), &px));
  EXPECT_GT(std::abs(px.y() - (400.0 - 200.0)), 1e-3);  // the tilt moves the image
  ASSERT_TRUE(cam.undistort_normalized(px, &xy));
  EXPECT_NEAR((xy - Vec2(0.1, -0.2)).norm(), 0.0, 1e-10);
}

TEST(Camera, BehindTheCameraIsRejected) {
  const Camera cam(1330.0, 1330.0, 511.5, 383.5, 1024, 768);
  Vec2 px;
  EXPECT_FALSE(cam.project(Vec3(0.0, 0.0, -1.0), &px));
  EXPECT_FALSE(cam.project(Vec3(0.1, 0.0, 0.0), &px));
  EXPECT_TRUE(cam.project(Vec3(0.0, 0.0, 1.0), &px));
  EXPECT_NEAR(px.x(), 511.5, 1e-12);
}

TEST(Camera, InImage) {
  const Camera cam(1330.0, 1330.0, 511.5, 383.5, 1024, 768);
  EXPECT_TRUE(cam.in_image(Vec2(0.0, 0.0)));
  EXPECT_TRUE(cam.in_image(Vec2(1023.0, 767.0)));
  EXPECT_FALSE(cam.in_image(Vec2(1024.0, 100.0)));
  EXPECT_FALSE(cam.in_image(Vec2(100.0, -1.0)));
}

}  // namespace
}  // namespace test_camera
