#pragma once
// A directed test of the tool's scale: do the blobs, frame after frame, show
// the markers larger or smaller than the rig's layout?
//
// A camera turned out of its calibration about the axis across the baseline
// (a knock) moves its blobs along their epipolar lines: identification still
// pairs them, and each frame's residual is a fraction of a pixel that the NIS
// tests (per frame, and over ten frames) do not see beside the blobs' noise.
// But the stereo pair then measures every depth wrong by the same relative
// error, so it sees the tool scaled about the cameras — a pose millimetres off
// in depth — and a tool scaled by 1 + λ about its markers' centroid is what
// the innovations keep showing. (A rig whose marker layout is wrong by a
// scale shows the same; both are calibrations the poses cannot be vouched for
// with.)
//
// The score (Rao) test of λ = 0 in y = ŷ + λh + noise, with h = ∂ŷ/∂λ the
// image motion of that scaling and ν, S the frame's innovations and their
// covariance: a = hᵀS⁻¹ν, I = hᵀS⁻¹h; under the model a ~ N(0, I), and since
// a consistent filter's innovations are white, sums over frames are normal
// too. Over frames with forgetting (weights w_k = e^{−(t − t_k)/τ}):
//   λ̂ = Σw_k a_k / Σw_k I_k,   σ(λ̂) = √(Σw_k² I_k) / Σw_k I_k,   z = λ̂ / σ,
// with two memories τ (a small error, precisely) and τ/10 (a knock, soon).
// One frame's a and I come from the information form of S⁻¹
// (information_form.hpp): no 2n×2n matrix, no heap.
#include <algorithm>
#include <cmath>
#include <limits>

#include <Eigen/Cholesky>

#include "oitrack/filter/information_form.hpp"

namespace oitrack {

/// One frame's score a = hᵀS⁻¹ν and its information I = hᵀS⁻¹h (0: none).
struct ScaleScore {
  double a = 0.0;
  double info = 0.0;
};

/// The score of n observations, S = HPHᵀ + σ²I, with L a square root of P
/// (D × D) and row(k, &H, &ν, &h) the k-th (2 × D rows, innovation, ∂ŷ/∂λ),
/// in the information form (information_form.hpp).
template <int D, class GetRow>
ScaleScore scale_score(const Eigen::Matrix<double, D, D>& L, double sigma2, int n, GetRow&& row) {
  using VecD = Eigen::Matrix<double, D, 1>;
  InformationForm<D> inf;
  VecD Gtv = VecD::Zero(), Gth = VecD::Zero();
  double htv = 0.0, hth = 0.0;
  for (int k = 0; k < n; ++k) {
    Eigen::Matrix<double, 2, D> H;
    Eigen::Vector2d nu, h;
    row(k, &H, &nu, &h);
    const Eigen::Matrix<double, 2, D> G = inf.add(H, L);
    Gtv.noalias() += G.transpose().lazyProduct(nu);
    Gth.noalias() += G.transpose().lazyProduct(h);
    htv += h.dot(nu);
    hth += h.squaredNorm();
  }
  const VecD Mh = inf.factor(sigma2).solve(Gth);
  ScaleScore s;
  s.a = (htv - Mh.dot(Gtv)) / sigma2;
  s.info = (hth - Mh.dot(Gth)) / sigma2;
  if (!std::isfinite(s.a) || !(s.info > 0.0) || !std::isfinite(s.info)) s = ScaleScore{};
  return s;
}

/// The frames' scores summed with forgetting (time constant tau), as the
/// header comment says.
struct ScaleMemory {
  double A = 0.0;  // Σ w a
  double I = 0.0;  // Σ w I
  double V = 0.0;  // Σ w² I: the variance of A under the model

  void push(const ScaleScore& s, double f) {
    A = f * A + s.a;
    I = f * I + s.info;
    V = f * f * V + s.info;
  }
  double estimate() const { return I > 0.0 ? A / I : 0.0; }
  double sigma() const { return I > 0.0 ? std::sqrt(V) / I : std::numeric_limits<double>::infinity(); }
  double z() const { return V > 0.0 ? A / std::sqrt(V) : 0.0; }
};

/// The test's two memories: a long one (tau), sensitive to a small scale
/// error, and one a tenth as long, which sees a large one soon after a
/// camera is knocked. Part of the track's rolled-back status.
struct MarkerScale {
  static constexpr double kFastShare = 0.1;
  ScaleMemory slow, fast;
  double t = -std::numeric_limits<double>::infinity();  // the last frame's exposure
  bool excess = false;  // the test failed at the last frame (the tracker's hysteresis)

  void push(const ScaleScore& s, double t_frame, double tau) {
    if (!(s.info > 0.0)) return;
    const double age = t_frame > t && std::isfinite(t) ? t_frame - t : 0.0;
    slow.push(s, std::exp(-age / tau));
    fast.push(s, std::exp(-age / (kFastShare * tau)));
    t = std::max(t, t_frame);
  }
};

}  // namespace oitrack
