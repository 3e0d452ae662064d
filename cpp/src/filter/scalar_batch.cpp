// The covariance check of an initialisation (filter/scalar_batch.hpp): its
// Cholesky factorisation is compiled here once, not in every includer.
#include "oitrack/filter/scalar_batch.hpp"

#include <Eigen/Cholesky>

namespace oitrack {
namespace kalman {

bool valid_covariance(const Mat15& P) {
  if (!P.allFinite()) return false;
  const double scale = P.cwiseAbs().maxCoeff();
  if (!((P - P.transpose()).cwiseAbs().maxCoeff() <= 1e-9 * scale)) return false;
  const Eigen::LLT<Mat15> llt(0.5 * (P + P.transpose()));
  return llt.info() == Eigen::Success;
}

}  // namespace kalman
}  // namespace oitrack
