// The rest criterion shared by the tracker and the gravity calibration
// (model/rest_detector.hpp): the window's statistics and its span.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "draws.hpp"
#include "oitrack/model/rest_detector.hpp"

namespace test_rest_detector {
namespace {

using namespace oitrack;

ImuSample sample(double t, const Vec3& gyro, const Vec3& accel) {
  ImuSample u;
  u.t = t;
  u.gyro = gyro;
  u.accel = accel;
  return u;
}

TEST(RestWindow, MeanAndAxisStdMatchTheSamplesInTheWindow) {
  std::mt19937 g(3);
  std::normal_distribution<double> n(0.0, 1.0);
  RestWindow w;
  w.reserve(1000);
  std::vector<ImuSample> all;
  for (int k = 0; k < 2000; ++k) {
    const Vec3 gn = fixtures::draws<3>(n, g), an = fixtures::draws<3>(n, g);
    const ImuSample u = sample(0.004 * k, Vec3(0.0, 0.0, 0.001) + Vec3(0.01, 0.02, 0.03).cwiseProduct(gn),
                               Vec3(0.0, 9.81, 0.0) + Vec3(0.1, 0.2, 0.05).cwiseProduct(an));
    all.push_back(u);
    w.push(u, 1.0);
  }
  // The window keeps the newest samples spanning just over 1 s.
  ASSERT_GT(w.size(), 2);
  EXPECT_GE(w.t1() - w.t0(), 1.0 - 1e-9);
  EXPECT_LT(w.t1() - w.t0(), 1.0 + 0.004 + 1e-9);
  const int n0 = static_cast<int>(all.size()) - w.size();
  Vec3 mg = Vec3::Zero(), ma = Vec3::Zero();
  for (int k = n0; k < static_cast<int>(all.size()); ++k) {
    mg += all[static_cast<std::size_t>(k)].gyro;
    ma += all[static_cast<std::size_t>(k)].accel;
  }
  mg /= w.size();
  ma /= w.size();
  Vec3 vg = Vec3::Zero(), va = Vec3::Zero();
  for (int k = n0; k < static_cast<int>(all.size()); ++k) {
    vg += (all[static_cast<std::size_t>(k)].gyro - mg).cwiseAbs2();
    va += (all[static_cast<std::size_t>(k)].accel - ma).cwiseAbs2();
  }
  EXPECT_LT((w.mean_gyro() - mg).norm(), 1e-12);
  EXPECT_LT((w.mean_accel() - ma).norm(), 1e-12);
  EXPECT_LT((w.std_gyro() - (vg / w.size()).cwiseSqrt()).norm(), 1e-9);
  EXPECT_LT((w.std_accel() - (va / w.size()).cwiseSqrt()).norm(), 1e-9);
  EXPECT_NEAR(w.std_gyro()[2], 0.03, 0.005);
}

TEST(RestLimits, StillOnlyWithinEveryAxisLimitAndGravityLikeOnlyInTheRange) {
  RestLimits lim;
  lim.gyro_std = 0.01;
  lim.accel_std = 0.05;
  EXPECT_TRUE(lim.still(Vec3(0.01, 0.0, 0.005), Vec3(0.05, 0.01, 0.0)));
  EXPECT_FALSE(lim.still(Vec3(0.0, 0.0101, 0.0), Vec3::Zero()));
  EXPECT_FALSE(lim.still(Vec3::Zero(), Vec3(0.0, 0.0, 0.051)));
  EXPECT_TRUE(lim.gravity_like(Vec3(0.0, 9.81, 0.0)));
  EXPECT_FALSE(lim.gravity_like(Vec3(0.0, 8.9, 0.0)));
  EXPECT_FALSE(lim.gravity_like(Vec3(0.0, 0.0, 10.7)));
}

TEST(RestWindow, FullRingDropsTheOldestAndAnUnreservedWindowStaysEmpty) {
  RestWindow w;
  w.push(sample(0.0, Vec3::Zero(), Vec3::Zero()), 1.0);
  EXPECT_EQ(w.size(), 0);
  w.reserve(10);
  for (int k = 0; k < 25; ++k) w.push(sample(0.001 * k, Vec3::Constant(k), Vec3::Zero()), 100.0);
  EXPECT_EQ(w.size(), 10);
  EXPECT_DOUBLE_EQ(w.t0(), 0.015);
  EXPECT_DOUBLE_EQ(w.mean_gyro()[0], 19.5);
  w.clear();
  EXPECT_EQ(w.size(), 0);
}

}  // namespace
}  // namespace test_rest_detector
