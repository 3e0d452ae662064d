// Absolute orientation (optical/absolute_orientation.hpp): Umeyama's own
// example, random rigid and similarity transforms, degenerate inputs.
#include <gtest/gtest.h>

#include <random>
#include <vector>

#include "draws.hpp"
#include "oitrack/optical/absolute_orientation.hpp"

namespace test_absolute_orientation {  // one namespace per test file: the files also build as one unity translation unit

namespace {

using namespace oitrack;

Quat random_quat(std::mt19937& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  return Quat(fixtures::draws<4>(n, rng)).normalized();
}

TEST(Umeyama, PaperExample2D) {
  // S. Umeyama, PAMI 13(4) 1991, §IV: x = {(0,0), (1,0), (0,2)}, y = {(0,0), (−1,0), (0,2)}.
  Eigen::MatrixXd x(2, 3), y(2, 3);
  x << 0, 1, 0, 0, 0, 2;
  y << 0, -1, 0, 0, 0, 2;
  const Similarity s = umeyama_fit(x, y, true);
  ASSERT_TRUE(s.ok);
  EXPECT_NEAR(s.c, 0.7211103, 1e-6);
  EXPECT_NEAR(s.R(0, 0), 0.832050, 1e-6);
  EXPECT_NEAR(s.R(0, 1), 0.554700, 1e-6);
  EXPECT_NEAR(s.R(1, 0), -0.554700, 1e-6);
  EXPECT_NEAR(s.R(1, 1), 0.832050, 1e-6);
  EXPECT_NEAR(s.t(0), -0.8, 1e-6);
  EXPECT_NEAR(s.t(1), 0.4, 1e-6);
  EXPECT_NEAR(s.eps2, 0.533333, 1e-6);
  EXPECT_NEAR(s.R.determinant(), 1.0, 1e-12);  // a rotation, not the reflection y actually is
}

TEST(Umeyama, RandomRigidTransforms) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-0.1, 0.1);
  for (int trial = 0; trial < 200; ++trial) {
    const Quat q = random_quat(rng);
    const Vec3 p = Vec3(0.0, 0.0, 1.0) + 10.0 * fixtures::draws<3>(u, rng);
    const int n = 3 + trial % 6;
    std::vector<Vec3> b, c;
    for (int i = 0; i < n; ++i) {
      b.push_back(fixtures::draws<3>(u, rng));
      c.push_back(q * b.back() + p);
    }
    const PoseFit f = fit_pose(b.data(), c.data(), n);
    ASSERT_TRUE(f.ok);
    EXPECT_LT(quat_distance(f.q, q), 1e-9);
    EXPECT_LT((f.p - p).norm(), 1e-9);
    EXPECT_DOUBLE_EQ(f.scale, 1.0);
    EXPECT_LT(f.rms, 1e-9);
  }
}

TEST(Umeyama, RandomSimilarityTransforms) {
  std::mt19937 rng(8);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int trial = 0; trial < 200; ++trial) {
    const Quat q = random_quat(rng);
    const Vec3 p = fixtures::draws<3>(u, rng);
    const double s = std::exp(u(rng));
    std::vector<Vec3> b, c;
    for (int i = 0; i < 5; ++i) {
      b.push_back(fixtures::draws<3>(u, rng));
      c.push_back(s * (q * b.back()) + p);
    }
    const PoseFit f = fit_pose(b.data(), c.data(), 5, true);
    ASSERT_TRUE(f.ok);
    EXPECT_LT(quat_distance(f.q, q), 1e-9);
    EXPECT_LT((f.p - p).norm(), 1e-9);
    EXPECT_NEAR(f.scale, s, 1e-9);
    // The general-dimension helper agrees.
    Eigen::MatrixXd B(3, 5), C(3, 5);
    for (int i = 0; i < 5; ++i) {
      B.col(i) = b[static_cast<std::size_t>(i)];
      C.col(i) = c[static_cast<std::size_t>(i)];
    }
    const Similarity g = umeyama_fit(B, C, true);
    ASSERT_TRUE(g.ok);
    EXPECT_NEAR(g.c, s, 1e-9);
    EXPECT_LT((g.R - q.toRotationMatrix()).norm(), 1e-9);
    EXPECT_LT(g.eps2, 1e-18);
  }
}

TEST(Umeyama, NoisyMarkersGiveUmeyamaResidual) {
  std::mt19937 rng(9);
  std::normal_distribution<double> noise(0.0, 0.001);
  const std::vector<Vec3> body = {{0.06, 0.0, 0.02}, {-0.03, 0.05, 0.02}, {-0.03, -0.05, 0.02}, {0.0, 0.0, 0.05}};
  const Quat q = random_quat(rng);
  const Vec3 p(0.1, -0.05, 1.2);
  std::vector<Vec3> cam;
  for (const Vec3& b : body) cam.push_back(q * b + p + fixtures::draws<3>(noise, rng));
  const PoseFit f = fit_pose(body.data(), cam.data(), 4);
  ASSERT_TRUE(f.ok);
  double ss = 0.0;
  for (std::size_t i = 0; i < body.size(); ++i) ss += (cam[i] - (f.q * body[i] + f.p)).squaredNorm();
  EXPECT_NEAR(f.rms, std::sqrt(ss / 4.0), 1e-12);
  EXPECT_LT(quat_distance(f.q, q), 0.1);
  EXPECT_LT((f.p - p).norm(), 0.01);
}

TEST(Umeyama, ManyPointsBeyondTheFixedSize) {
  std::mt19937 rng(10);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const Quat q = random_quat(rng);
  const Vec3 p(1, 2, 3);
  std::vector<Vec3> b, c;
  for (int i = 0; i < 3 * kMaxMarkers; ++i) {
    b.push_back(fixtures::draws<3>(u, rng));
    c.push_back(q * b.back() + p);
  }
  const PoseFit f = fit_pose(b.data(), c.data(), static_cast<int>(b.size()));
  ASSERT_TRUE(f.ok);
  EXPECT_LT(quat_distance(f.q, q), 1e-9);
}

TEST(Umeyama, DegenerateInputsAreRejected) {
  const std::vector<Vec3> line = {{0, 0, 0}, {1, 0, 0}, {2, 0, 0}, {3, 0, 0}};
  EXPECT_FALSE(fit_pose(line.data(), line.data(), 4).ok);
  const std::vector<Vec3> two = {{0, 0, 0}, {1, 0, 0}};
  EXPECT_FALSE(fit_pose(two.data(), two.data(), 2).ok);
  const std::vector<Vec3> same = {{1, 1, 1}, {1, 1, 1}, {1, 1, 1}};
  EXPECT_FALSE(fit_pose(same.data(), same.data(), 3).ok);
  std::vector<Vec3> bad = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  std::vector<Vec3> nan = bad;
  nan[1].x() = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(fit_pose(bad.data(), nan.data(), 3).ok);
  EXPECT_TRUE(fit_pose(bad.data(), bad.data(), 3).ok);
  Eigen::MatrixXd x(2, 3), y(3, 3);
  x.setRandom();
  y.setRandom();
  EXPECT_FALSE(umeyama_fit(x, y).ok);  // dimensions differ
}

}  // namespace
}  // namespace test_absolute_orientation
