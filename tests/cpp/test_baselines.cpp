// The baselines the paper compares the RIEKF with: the MEKF (filter/mekf.hpp)
// and the indirect EKF on triangulated markers (filter/indirect_ekf.hpp).
// What they share with the RIEKF (Jacobians, discretisation, group actions,
// updates, covariance health, scenario convergence, NEES, and which
// observations the indirect correction can use) is checked for all three in
// test_estimator_conformance.cpp; here, what only a baseline has.
#include <gtest/gtest.h>

#include <random>

#include "fixtures.hpp"
#include "oitrack/filter/indirect_ekf.hpp"
#include "oitrack/filter/mekf.hpp"
#include "oitrack/filter/riekf.hpp"

namespace oitrack {
namespace test_baselines {  // one namespace per test file: the files also build as one unity translation unit
namespace {

using namespace fixtures;

// ---------------------------------------------------------------------------
// IndirectEkf*
// ---------------------------------------------------------------------------

TEST(IndirectEkfJacobian, PropagationIsTheRiekfs) {
  std::mt19937_64 g(53);
  const FilterConfig cfg = filter_config();
  Riekf r(verging_rig(), cfg);
  IndirectEkf i(verging_rig(), cfg);
  const NavState x = random_state(g);
  const Mat15 P0 = diag_cov(0.01, 0.05, 0.05, 0.1, 0.01, true);
  r.initialize(x, P0, 0.0);
  i.initialize(x, P0, 0.0);
  for (int k = 0; k < 50; ++k) {
    const ImuSample u = random_input(g);
    r.propagate(u, 0.004);
    i.propagate(u, 0.004);
  }
  EXPECT_TRUE(r.covariance() == i.covariance());
  EXPECT_EQ(r.state().p, i.state().p);
  EXPECT_EQ(i.kind(), EstimatorKind::IndirectEKF);
}

}  // namespace
}  // namespace test_baselines
}  // namespace oitrack
