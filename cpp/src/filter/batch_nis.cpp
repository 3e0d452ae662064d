// The covariance square root of the information-form batch NIS
// (filter/batch_nis.hpp): its decompositions are compiled here once.
#include "oitrack/filter/batch_nis.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

namespace oitrack {

Mat15 covariance_sqrt(const Mat15& P) {
  const Mat15 Ps = 0.5 * (P + P.transpose());
  Eigen::LLT<Mat15> llt(Ps);
  if (llt.info() == Eigen::Success) return llt.matrixL();
  Eigen::SelfAdjointEigenSolver<Mat15> es(Ps);
  const Vec15 ev = es.eigenvalues().cwiseMax(0.0).cwiseSqrt();
  return es.eigenvectors() * ev.asDiagonal();  // not triangular, but G = HL only needs LLᵀ = P
}

}  // namespace oitrack
