#pragma once
// exp(W s) of a skew W = [w]× on [0, t], its iterated integrals
// Γ_n(t) = ∫…∫ exp(W s) and the Gram integrals ∫Γ_i Γ_jᵀ ds: the closed forms
// of Φ = exp(AΔt) and Q_d = ∫ Φ Q Φᵀ ds of both error definitions (riekf.hpp,
// mekf.hpp) and of the held-input state ODE (nominal_propagation.hpp).
#include <cmath>

#include <Eigen/Core>

#include "oitrack/filter/covariance_kernels.hpp"
#include "oitrack/model/geometry.hpp"

namespace oitrack {
namespace kalman {

namespace detail {

constexpr int kGramIdx = 4;     // Gram integrals for i, j ∈ {0, 1, 2, 3}
constexpr int kGramTerms = 30;  // coefficients c_m for m = 0 … 29
constexpr int kFact = 40;

/// c_m(i, j) of  ∫₀ᵗ Γ_i(s) Γ_j(s)ᵀ ds = t^{i+j+1} Σ_m c_m(i,j) Kᵐ  (K = W t):
/// Γ_i(s) = Σ_k s^{i+k} Wᵏ/(i+k)!, Wᵀ = −W, so
///   c_m(i,j) = [Σ_{k=0}^{m} (−1)^{m−k} / ((i+k)! (j+m−k)!)] / (i+j+m+1).
struct GramTable {
  double c[kGramIdx][kGramIdx][kGramTerms];
  double inv_fact[kFact];
  constexpr GramTable() : c{}, inv_fact{} {
    double f = 1.0;
    inv_fact[0] = 1.0;
    for (int k = 1; k < kFact; ++k) {
      f *= static_cast<double>(k);
      inv_fact[k] = 1.0 / f;
    }
    for (int i = 0; i < kGramIdx; ++i)
      for (int j = 0; j < kGramIdx; ++j)
        for (int m = 0; m < kGramTerms; ++m) {
          double s = 0.0;
          for (int k = 0; k <= m; ++k) s += (((m - k) % 2) ? -1.0 : 1.0) * inv_fact[i + k] * inv_fact[j + m - k];
          c[i][j][m] = s / static_cast<double>(i + j + m + 1);
        }
  }
};

inline constexpr GramTable kGramTable{};

}  // namespace detail

/// exp(W s), W = [w]×, on [0, t] and its iterated integrals
///   Γ_0(t) = exp(W t),  Γ_{n+1}(t) = ∫₀ᵗ Γ_n(s) ds,
///   Γ_n(t) = tⁿ (I/n! + f_{n+1}(θ) K + f_{n+2}(θ) K²),  K = W t, θ = |w| |t|,
/// with f_k(θ) = Σ_r (−θ²)ʳ/(2r+k)!  (f_1 = sin θ/θ, f_2 = (1 − cos θ)/θ², …).
/// t may be negative (backward integration in tests).
class SkewExp {
 public:
  /// Largest θ for which gram() is accurate to ≈ 1e-16 relative; callers
  /// subdivide the interval beyond it.
  static constexpr double kMaxGramTheta = 1.0;

  OITRACK_KERNEL_INLINE SkewExp(const Vec3& w, double t) : t_(t), k_(w * t) {
    const Vec3& wt = k_;
    K_ = skew(wt);
    th2_ = wt.squaredNorm();
    // K² = k kᵀ − |k|² I  ([u]×[v]× = v uᵀ − (u·v) I; cheaper than a 3×3 product).
    K2_.noalias() = wt * wt.transpose();
    K2_.diagonal().array() -= th2_;
    const double th = std::sqrt(th2_);
    const auto& T = detail::kGramTable;
    if (th < 1.0) {
      // Series, with the first neglected term (θ²)ⁿ/(2n+k)! below 1e-18 relative.
      const int nt = th2_ < 1e-4 ? 4 : th2_ < 1e-2 ? 6 : th2_ < 1e-1 ? 9 : 13;
      for (int k = 1; k <= 6; ++k) {
        double s = 0.0;
        for (int r = nt - 1; r >= 0; --r) s = s * (-th2_) + T.inv_fact[2 * r + k];
        f_[k] = s;
      }
      f_[0] = 1.0 - th2_ * f_[2];  // cos θ (f₂ = (1 − cos θ)/θ²), without a libm call
    } else {
      // Closed form and the recurrence f_{k+2} = (1/k! − f_k)/θ² (stable for θ ≥ 1).
      f_[0] = std::cos(th);
      f_[1] = std::sin(th) / th;
      f_[2] = (1.0 - f_[0]) / th2_;
      for (int k = 1; k <= 4; ++k) f_[k + 2] = (T.inv_fact[k] - f_[k]) / th2_;
    }
  }

  double t() const { return t_; }
  double theta() const { return std::sqrt(th2_); }
  const Mat3& K() const { return K_; }
  /// k = w t, K = [k]×.
  const Vec3& k() const { return k_; }

  /// Γ_n(t), n ∈ {0, …, 4}.
  Mat3 gamma(int n) const {
    const double tn = ipow(t_, n);
    Mat3 G = (tn * f_[n + 1]) * K_ + (tn * f_[n + 2]) * K2_;
    G.diagonal().array() += tn * detail::kGramTable.inv_fact[n];
    return G;
  }

  /// (c₀, c₁, c₂) with Γ_n(t) = c₀ I + c₁ K + c₂ K².
  Vec3 gamma_coeffs(int n) const {
    const double tn = ipow(t_, n);
    return Vec3(tn * detail::kGramTable.inv_fact[n], tn * f_[n + 1], tn * f_[n + 2]);
  }

  /// Γ_n(t)·x without forming the matrix (two cross products).
  Vec3 gamma_apply(int n, const Vec3& x) const {
    const double tn = ipow(t_, n);
    const Vec3 kx = K_ * x;
    return tn * (detail::kGramTable.inv_fact[n] * x + f_[n + 1] * kx + f_[n + 2] * (K_ * kx));
  }

  /// ∫₀ᵗ Γ_i(s) Γ_j(s)ᵀ ds for i, j ∈ {0, …, 3}; needs theta() ≤ kMaxGramTheta.
  /// Kᵐ reduces with K³ = −θ² K to  c₀ I + S_odd K + S_even K².
  Mat3 gram(int i, int j) const {
    const Vec3 g = gram_coeffs(i, j);
    Mat3 G = g[1] * K_ + g[2] * K2_;
    G.diagonal().array() += g[0];
    return G;
  }
  /// (g₀, g₁, g₂) with gram(i, j) = g₀ I + g₁ K + g₂ K².
  // Always inlined: in the prediction's flattened AVX2 step GCC otherwise
  // keeps it out of line once the translation unit is large (4× slower).
  OITRACK_KERNEL_INLINE Vec3 gram_coeffs(int i, int j) const {
    const auto& c = detail::kGramTable.c[i][j];
    const int nt = th2_ < 1e-4 ? 4 : th2_ < 1e-2 ? 6 : th2_ < 1e-1 ? 9 : 13;  // 2·nt+1 < kGramTerms
    double s_odd = 0.0, s_even = 0.0;
    for (int r = nt - 1; r >= 0; --r) {
      s_odd = s_odd * (-th2_) + c[2 * r + 1];
      s_even = s_even * (-th2_) + c[2 * r + 2];
    }
    const double tp = ipow(t_, i + j + 1);
    return Vec3(tp * c[0], tp * s_odd, tp * s_even);
  }
  const Mat3& K2() const { return K2_; }

 private:
  static double ipow(double x, int n) {
    double r = 1.0;
    for (int k = 0; k < n; ++k) r *= x;
    return r;
  }
  double t_;
  Vec3 k_;
  double th2_;
  Mat3 K_, K2_;
  double f_[7];
};

}  // namespace kalman
}  // namespace oitrack
