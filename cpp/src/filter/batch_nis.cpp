// The covariance square roots of the information-form batch NIS
// (filter/batch_nis.hpp) and the scale score (filter/marker_scale.hpp): their
// decompositions are compiled here once.
#include "oitrack/filter/batch_nis.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

namespace oitrack {

template <int D>
Eigen::Matrix<double, D, D> covariance_sqrt(const Eigen::Matrix<double, D, D>& P) {
  using Mat = Eigen::Matrix<double, D, D>;
  const Mat Ps = 0.5 * (P + P.transpose());
  Eigen::LLT<Mat> llt(Ps);
  if (llt.info() == Eigen::Success) return llt.matrixL();
  Eigen::SelfAdjointEigenSolver<Mat> es(Ps);
  const Eigen::Matrix<double, D, 1> ev = es.eigenvalues().cwiseMax(0.0).cwiseSqrt();
  return es.eigenvectors() * ev.asDiagonal();  // not triangular, but G = HL only needs LLᵀ = P
}

// The pose block (6), with the calibration (10), the error state (15), the augmented one (19).
template Eigen::Matrix<double, 6, 6> covariance_sqrt<6>(const Eigen::Matrix<double, 6, 6>&);
template Eigen::Matrix<double, 10, 10> covariance_sqrt<10>(const Eigen::Matrix<double, 10, 10>&);
template Mat15 covariance_sqrt<kErrDim>(const Mat15&);
template Mat19 covariance_sqrt<kAugDim>(const Mat19&);

}  // namespace oitrack
