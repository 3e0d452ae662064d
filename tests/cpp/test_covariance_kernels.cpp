// The SIMD covariance kernels (covariance_kernels.hpp): both ISA versions
// against dense Eigen references, the exact mirror and its finiteness check,
// (the filters' hot-path prediction against Φ P Φᵀ + Q_d of discretize() is
// PropagateEqualsDiscretize of test_estimator_conformance.cpp).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <random>

#include "fixtures.hpp"
#include "oitrack/filter/augmented_batch.hpp"
#include "oitrack/filter/covariance_kernels.hpp"
#include "oitrack/filter/scalar_batch.hpp"
#include "oitrack/filter/structured_phi.hpp"

namespace test_covariance_kernels {  // one namespace per test file: the files also build as one unity translation unit

namespace {

using namespace oitrack;
using namespace oitrack::kalman;

double max_abs_of(const Mat15& M) { return M.cwiseAbs().maxCoeff(); }

using fixtures::random_spd;

StructuredPhi random_phi(std::mt19937_64& g, int variant) {
  std::normal_distribution<double> n(0.0, 1.0);
  StructuredPhi F;
  F.t = 0.004 * (1 + variant);
  for (Mat3* m : {&F.pq, &F.pa, &F.pw, &F.vq, &F.va, &F.vw, &F.qq, &F.qw, &F.aa, &F.ww})
    for (int k = 0; k < 9; ++k) (*m)(k % 3, k / 3) = n(g);
  if (variant % 2) {
    F.qq.setIdentity();
    F.qq_identity = true;
  }
  if (variant % 3 == 0) {
    F.aa.setIdentity();
    F.ww.setIdentity();
    F.bias_identity = true;
  }
  return F;
}

bool have_avx2() { return simd::cpu_has_avx2_fma(); }

/// Runs f(generic) and, where the CPU has it, f(avx2).
template <class Fn>
void for_each_isa(Fn&& f) {
  f(false);
  if (have_avx2()) f(true);
}

TEST(CovarianceKernels, PhiPPhiTMatchesDenseOnBothIsas) {
  std::mt19937_64 g(21);
  for (int trial = 0; trial < 24; ++trial) {
    const StructuredPhi F = random_phi(g, trial);
    const Mat15 P = random_spd(g);
    const Mat15 ref = F.dense() * P * F.dense().transpose();
    for_each_isa([&](bool avx) {
      PaddedMat15 out;
      Mat15 Q = Mat15::Constant(std::numeric_limits<double>::quiet_NaN());
#if OITRACK_X86_DISPATCH
      if (avx) {
        simd::phi_p_phit_avx2(P.data(), F.blocks(), &out);
        ASSERT_TRUE(simd::store_upper_symmetric_avx2(out, Q.data()));
      } else
#endif
      {
        simd::phi_p_phit_generic(P.data(), F.blocks(), &out);
        ASSERT_TRUE(simd::store_upper_symmetric_generic(out, Q.data()));
      }
      EXPECT_LT(max_abs_of(Q - ref), 1e-13 * max_abs_of(ref)) << "trial " << trial << " avx " << avx;
      EXPECT_TRUE(Q == Q.transpose());
    });
  }
}

TEST(CovarianceKernels, StoreMirrorsTheUpperTriangleAndFlagsNonFinite) {
  std::mt19937_64 g(22);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for_each_isa([&](bool avx) {
    auto store = [&](const PaddedMat15& Y, Mat15* P) {
#if OITRACK_X86_DISPATCH
      if (avx) return simd::store_upper_symmetric_avx2(Y, P->data());
#endif
      return simd::store_upper_symmetric_generic(Y, P->data());
    };
    PaddedMat15 Y;
    for (int j = 0; j < 16; ++j)
      for (int i = 0; i < 16; ++i) Y.c[j][i] = (i < 15 && j < 15) ? u(g) : 0.0;
    // Garbage below the diagonal must not matter.
    for (int j = 0; j < 15; ++j)
      for (int i = j + 1; i < 15; ++i) Y.c[j][i] = std::numeric_limits<double>::quiet_NaN();
    Mat15 P;
    ASSERT_TRUE(store(Y, &P));
    for (int j = 0; j < 15; ++j)
      for (int i = 0; i < 15; ++i) ASSERT_EQ(P(i, j), i <= j ? Y.c[j][i] : Y.c[i][j]);
    // Any non-finite element of the upper triangle is reported.
    for (int j = 0; j < 15; ++j)
      for (int i = 0; i <= j; ++i) {
        PaddedMat15 Z = Y;
        Z.c[j][i] = (i + j) % 2 ? std::numeric_limits<double>::infinity() : std::numeric_limits<double>::quiet_NaN();
        EXPECT_FALSE(store(Z, &P)) << i << "," << j << " avx " << avx;
      }
  });
}

TEST(CovarianceKernels, AllFiniteFindsEveryNonFiniteElement) {
  Mat15 P = Mat15::Constant(1.5);
  EXPECT_TRUE(all_finite(P));
  for (int k = 0; k < 225; ++k) {
    Mat15 Q = P;
    Q.data()[k] = k % 2 ? -std::numeric_limits<double>::infinity() : std::numeric_limits<double>::quiet_NaN();
    EXPECT_FALSE(all_finite(Q)) << k;
    EXPECT_FALSE(simd::all_finite_generic(Q.data(), 225)) << k;
#if OITRACK_X86_DISPATCH
    if (have_avx2()) {
      EXPECT_FALSE(simd::all_finite_avx2(Q.data(), 225)) << k;
    }
#endif
  }
}

TEST(CovarianceKernels, Rank1UpdateMatchesTheFormulaOnBothIsas) {
  std::mt19937_64 g(23);
  std::normal_distribution<double> n(0.0, 1.0);
  for (int trial = 0; trial < 20; ++trial) {
    const Mat15 P = random_spd(g);
    double hp[3], hq[3];
    Vec15 h = Vec15::Zero();
    for (int k = 0; k < 3; ++k) {
      h[kP + k] = hp[k] = 1000.0 * n(g);
      h[kQ + k] = hq[k] = 100.0 * n(g);
    }
    Vec15 c0;
    for (int k = 0; k < 15; ++k) c0[k] = 0.01 * n(g);
    const double e = n(g), r = 0.25;
    const Vec15 phi = P * h;
    const double s = h.dot(phi) + r;
    const double nu = e - h.dot(c0);
    const Mat15 P_ref = P - phi * phi.transpose() / s;
    const Vec15 c_ref = c0 + phi * (nu / s);
    for_each_isa([&](bool avx) {
      PaddedMat15 Pp;
      Pp.load(P);
      alignas(64) double c[16];
      for (int k = 0; k < 15; ++k) c[k] = c0[k];
      c[15] = 0.0;
      double nis = 0.0;
#if OITRACK_X86_DISPATCH
      const bool ok = avx ? simd::rank1_update_avx2(Pp, c, hp, hq, e, r, &nis)
                          : simd::rank1_update_generic(Pp, c, hp, hq, e, r, &nis);
#else
      const bool ok = simd::rank1_update_generic(Pp, c, hp, hq, e, r, &nis);
#endif
      ASSERT_TRUE(ok);
      Mat15 Q;
      Pp.store(&Q);
      EXPECT_LT(max_abs_of(Q - P_ref), 1e-12 * max_abs_of(P)) << "avx " << avx;
      EXPECT_LT((Eigen::Map<const Vec15>(c) - c_ref).norm(), 1e-12 * (1.0 + c_ref.norm()));
      EXPECT_NEAR(nis, nu * nu / s, 1e-12 * nu * nu / s);
    });
  }
}

TEST(CovarianceKernels, JointRank2UpdateIsTheBatchUpdateOnBothIsas) {
  // One marker observation's two rows in one pass (augmented_batch.hpp)
  // against the dense K = P Hᵀ S⁻¹ of the same two rows.
  std::mt19937_64 g(29);
  std::normal_distribution<double> n(0.0, 1.0);
  auto load = [](const Mat19& M, PaddedMat19* Pp) {
    for (int j = 0; j < kAugDim; ++j) {
      for (int i = 0; i < kAugDim; ++i) Pp->c[j][i] = M(i, j);
      Pp->c[j][kAugDim] = 0.0;
    }
  };
  auto dense = [](const PaddedMat19& Pp) {
    Mat19 M;
    for (int j = 0; j < kAugDim; ++j)
      for (int i = 0; i < kAugDim; ++i) M(i, j) = Pp.c[j][i];
    return M;
  };
  for (int trial = 0; trial < 20; ++trial) {
    Mat19 A;
    for (int j = 0; j < kAugDim; ++j)
      for (int i = 0; i < kAugDim; ++i) A(i, j) = 0.01 * n(g);
    const Mat19 P = A * A.transpose() + 1e-6 * Mat19::Identity();
    alignas(64) double h1[20] = {}, h2[20] = {}, c0[20] = {};
    for (int j : kJointCols) {
      h1[j] = 300.0 * n(g);
      h2[j] = 300.0 * n(g);
    }
    for (int k = 0; k < kAugDim; ++k) c0[k] = 0.01 * n(g);
    const double e1 = n(g), e2 = n(g), r = 0.25;
    Mat2x19 H;
    for (int j = 0; j < kAugDim; ++j) {
      H(0, j) = h1[j];
      H(1, j) = h2[j];
    }
    const Vec19 c0v = Eigen::Map<const Vec19>(c0);
    const Vec2 nu = Vec2(e1, e2) - H * c0v;
    const Mat2 S = H * P * H.transpose() + r * Mat2::Identity();
    const Eigen::Matrix<double, kAugDim, 2> K = P * H.transpose() * S.inverse();
    const Mat19 P_ref = P - K * H * P;
    const Vec19 c_ref = c0v + K * nu;
    const double nis_ref = nu.dot(S.inverse() * nu);
    for_each_isa([&](bool avx) {
      PaddedMat19 Pp;
      load(P, &Pp);
      alignas(64) double c[20];
      std::copy(c0, c0 + 20, c);
      double nis = 0.0;
#if OITRACK_X86_DISPATCH
      const bool ok = avx ? simd::joint_rank2_update_avx2(Pp, c, h1, h2, e1, e2, r, &nis)
                          : simd::joint_rank2_update_generic(Pp, c, h1, h2, e1, e2, r, &nis);
#else
      const bool ok = simd::joint_rank2_update_generic(Pp, c, h1, h2, e1, e2, r, &nis);
#endif
      ASSERT_TRUE(ok);
      EXPECT_LT((dense(Pp) - P_ref).cwiseAbs().maxCoeff(), 1e-10 * P.cwiseAbs().maxCoeff()) << "avx " << avx;
      double dc = 0.0;
      for (int k = 0; k < kAugDim; ++k) dc = std::max(dc, std::abs(c[k] - c_ref[k]));
      EXPECT_LT(dc, 1e-10) << "avx " << avx;
      EXPECT_NEAR(nis, nis_ref, 1e-10 * nis_ref) << "avx " << avx;
      // A row that is not finite refuses the update.
      alignas(64) double hbad[20];
      std::copy(h2, h2 + 20, hbad);
      hbad[kQ] = std::numeric_limits<double>::quiet_NaN();
      EXPECT_FALSE(kalman::joint_rank2_update(Pp, c, h1, hbad, e1, e2, r, &nis));
    });
  }
}

TEST(CovarianceKernels, IsaCanBeForcedToTheBaseline) {
  ::setenv("OITRACK_SIMD", "generic", 1);
  EXPECT_EQ(simd::detect_isa(), simd::Isa::Generic);
  ::unsetenv("OITRACK_SIMD");
  EXPECT_EQ(simd::detect_isa(), have_avx2() ? simd::Isa::Avx2Fma : simd::Isa::Generic);
}

// The filters' propagate() against discretize(): PropagateEqualsDiscretize of
// test_estimator_conformance.cpp, for every estimator.

}  // namespace
}  // namespace test_covariance_kernels
