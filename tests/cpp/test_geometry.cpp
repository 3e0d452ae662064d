// Quaternion identities of the paper's §II-G on Eigen's Hamilton product.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "draws.hpp"
#include "oitrack/model/geometry.hpp"

namespace test_geometry {  // one namespace per test file: the files also build as one unity translation unit

using namespace oitrack;

namespace {
Quat random_quat(std::mt19937& g) {
  std::normal_distribution<double> n;
  return Quat(fixtures::draws<4>(n, g)).normalized();
}
Vec3 random_vec(std::mt19937& g, double s = 1.0) {
  std::normal_distribution<double> n(0.0, s);
  return fixtures::draws<3>(n, g);
}
}  // namespace

TEST(Geometry, HamiltonProductMatchesPaperEq20) {
  std::mt19937 g(1);
  for (int k = 0; k < 100; ++k) {
    const Quat s = random_quat(g), q = random_quat(g);
    const Quat r = s * q;
    // (20): s∗q = [s₀q₀ − s̃·q̃ ; s₀q̃ + q₀s̃ + s̃×q̃]
    EXPECT_NEAR(r.w(), s.w() * q.w() - s.vec().dot(q.vec()), 1e-14);
    const Vec3 v = s.w() * q.vec() + q.w() * s.vec() + s.vec().cross(q.vec());
    EXPECT_LT((r.vec() - v).norm(), 1e-14);
  }
}

TEST(Geometry, RotationIsConjugation) {
  std::mt19937 g(2);
  for (int k = 0; k < 100; ++k) {
    const Quat q = random_quat(g);
    const Vec3 a = random_vec(g);
    const Quat pa(0.0, a.x(), a.y(), a.z());
    const Quat r = q * pa * q.inverse();  // R(q)a = q∗a∗q⁻¹
    EXPECT_LT((r.vec() - q.toRotationMatrix() * a).norm(), 1e-13);
    EXPECT_NEAR(r.w(), 0.0, 1e-13);
  }
}

TEST(Geometry, ExpLogRoundTrip) {
  std::mt19937 g(3);
  for (int k = 0; k < 200; ++k) {
    Vec3 u = random_vec(g);
    if (u.norm() > 1.5) u *= 1.5 / u.norm();  // |u| < π/2: log is its inverse
    const Quat q = quat_exp(u);
    EXPECT_NEAR(q.norm(), 1.0, 1e-14);
    EXPECT_LT((quat_log(q) - u).norm(), 1e-12);
  }
  for (double n : {0.0, 1e-12, 1e-9, 1e-7, 1e-5}) {
    const Vec3 u = Vec3(1, -2, 0.5).normalized() * n;
    EXPECT_LT((quat_log(quat_exp(u)) - u).norm(), 1e-15 + 1e-10 * n);
  }
}

TEST(Geometry, ExpIsRotationByTwiceTheNorm) {
  const Vec3 axis = Vec3(0.3, -0.4, 0.866).normalized();
  const double angle = 1.1;
  const Quat q = rotvec_to_quat(angle * axis);
  const Eigen::AngleAxisd aa(angle, axis);
  EXPECT_LT((q.toRotationMatrix() - aa.toRotationMatrix()).norm(), 1e-14);
  EXPECT_NEAR(quat_angle(q), angle, 1e-14);
  EXPECT_LT((quat_to_rotvec(q) - angle * axis).norm(), 1e-13);
}

TEST(Geometry, ExpMatchesFirstOrderCorrection) {
  // (29)–(33): q̂ ← exp(K_q E)∗q̂ ≈ [1, K_q E]∗q̂ to first order.
  const Vec3 u(1e-4, -2e-4, 3e-4);
  const Quat a = quat_exp(u);
  const Quat b = Quat(1.0, u.x(), u.y(), u.z()).normalized();
  EXPECT_LT((a.coeffs() - b.coeffs()).norm(), 2.0 * std::pow(u.norm(), 3));
}

TEST(Geometry, SkewIsCrossProduct) {
  std::mt19937 g(4);
  for (int k = 0; k < 50; ++k) {
    const Vec3 a = random_vec(g), b = random_vec(g);
    EXPECT_LT((skew(a) * b - a.cross(b)).norm(), 1e-14);
    EXPECT_EQ((skew(a) + skew(a).transpose()).norm(), 0.0);
  }
}

TEST(Geometry, NormIsPreservedByTheKinematics) {
  // (21): q̇ = q∗a + b∗q with pure a, b keeps ‖q‖; the exponential update does too.
  Quat q = Quat::Identity();
  for (int k = 0; k < 100000; ++k) q = q * quat_exp(Vec3(1e-3, 2e-3, -1e-3));
  EXPECT_NEAR(q.norm(), 1.0, 1e-10);  // round-off only: no drift per step
}

TEST(Geometry, DistanceIsSymmetricAndShortest) {
  const Quat a = rotvec_to_quat(Vec3(0, 0, 0.2));
  const Quat b = rotvec_to_quat(Vec3(0, 0, -0.3));
  EXPECT_NEAR(quat_distance(a, b), 0.5, 1e-13);
  EXPECT_NEAR(quat_distance(b, a), 0.5, 1e-13);
  Quat neg = a;
  neg.coeffs() = -neg.coeffs();  // same rotation
  EXPECT_NEAR(quat_distance(a, neg), 0.0, 1e-7);
}

TEST(Geometry, PositiveWIsTheSameRotationWithWAtLeastZero) {
  // A rotation by 300° about (1, 2, 3): its quaternion from exp has w < 0.
  const Quat q = rotvec_to_quat(Vec3(1, 2, 3).normalized() * (300.0 * M_PI / 180.0));
  ASSERT_LT(q.w(), 0.0);
  const Quat c = positive_w(q);
  EXPECT_GT(c.w(), 0.0);
  EXPECT_TRUE(c.coeffs().isApprox(-q.coeffs(), 1e-15));
  EXPECT_TRUE(c.toRotationMatrix().isApprox(q.toRotationMatrix(), 1e-12));
  const Quat p = rotvec_to_quat(Vec3(0.1, -0.2, 0.3));  // w > 0: unchanged
  EXPECT_EQ(positive_w(p).coeffs(), p.coeffs());
  EXPECT_EQ(positive_w(c).coeffs(), c.coeffs());  // idempotent
}
}  // namespace test_geometry
