#pragma once
// Random vectors whose components are drawn in order. The arguments of a
// call such as Vec3(n(g), n(g), n(g)) are evaluated in an unspecified order
// (GCC right to left, clang left to right): a test written that way draws
// different data with each compiler.
#include <Eigen/Core>

namespace oitrack::fixtures {

template <int N, class Dist, class Gen>
Eigen::Matrix<double, N, 1> draws(Dist& d, Gen& g) {
  Eigen::Matrix<double, N, 1> v;
  for (int i = 0; i < N; ++i) v[i] = d(g);
  return v;
}

}  // namespace oitrack::fixtures
