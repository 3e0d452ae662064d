#pragma once
// Products with S⁻¹ of a frame's stacked observations, S = HPHᵀ + σ²I
// (2n × 2n), without forming S: with P = LLᵀ (L a D × D square root) and
// G = HL, S = GGᵀ + σ²I and, by the matrix inversion lemma with
// M = σ²I_D + GᵀG,
//   xᵀS⁻¹y = (xᵀy − (Gᵀx)ᵀM⁻¹(Gᵀy)) / σ².
// Fixed-size D × D work, no heap: the batch NIS (batch_nis.hpp, x = y = ν) and
// the tool's scale score (marker_scale.hpp, x = h and y = ν or h) use it.
#include <Eigen/Cholesky>
#include <Eigen/Core>

namespace oitrack {

template <int D>
struct InformationForm {
  using MatD = Eigen::Matrix<double, D, D>;
  using RowsD = Eigen::Matrix<double, 2, D>;
  MatD GtG = MatD::Zero();

  /// One observation's rows H (2 × D): adds GᵀG and returns G = HL, for the
  /// caller's sums of Gᵀx.
  RowsD add(const RowsD& H, const MatD& L) {
    // Small fixed-size products: lazyProduct keeps Eigen from its GEMM path.
    const RowsD G = H.lazyProduct(L);
    GtG.noalias() += G.transpose().lazyProduct(G);
    return G;
  }

  /// M = σ²I + GᵀG, factorised.
  Eigen::LDLT<MatD> factor(double sigma2) const {
    MatD M = GtG;
    M.diagonal().array() += sigma2;
    return Eigen::LDLT<MatD>(M);
  }
};

}  // namespace oitrack
