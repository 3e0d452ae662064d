#pragma once
// The building blocks of the simulator's analytic motions (trajectory.hpp):
// scalar functions of time carried with their first two derivatives, sums
// of sinusoids, a C² ramp and attitudes chained from body-axis rotations, so
// that every trajectory has exact velocity, acceleration, body rate and
// angular acceleration (no numerical differentiation).
#include <array>
#include <cmath>
#include <cstddef>
#include <vector>

#include "oitrack/model/geometry.hpp"
#include "oitrack/sim/random.hpp"

namespace oitrack::sim {

/// A scalar function of time with its first and second derivatives.
struct Scalar3 {
  double x = 0.0, d = 0.0, dd = 0.0;
};
inline Scalar3 operator*(const Scalar3& a, const Scalar3& b) {
  return {a.x * b.x, a.d * b.x + a.x * b.d, a.dd * b.x + 2.0 * a.d * b.d + a.x * b.dd};
}
inline Scalar3 operator+(const Scalar3& a, const Scalar3& b) { return {a.x + b.x, a.d + b.d, a.dd + b.dd}; }
inline Scalar3 operator*(double k, const Scalar3& a) { return {k * a.x, k * a.d, k * a.dd}; }

/// x(t) = Σ A_k sin(ω_k t + φ_k).
struct SineSum {
  std::vector<double> amp, omega, phase;
  void add(double a, double w, double ph) {
    amp.push_back(a);
    omega.push_back(w);
    phase.push_back(ph);
  }
  Scalar3 eval(double t) const {
    Scalar3 r;
    for (std::size_t k = 0; k < amp.size(); ++k) {
      const double s = std::sin(omega[k] * t + phase[k]), c = std::cos(omega[k] * t + phase[k]);
      r.x += amp[k] * s;
      r.d += amp[k] * omega[k] * c;
      r.dd -= amp[k] * omega[k] * omega[k] * s;
    }
    return r;
  }
  /// n components, frequencies log-uniform in [f_lo, f_hi] Hz, random phases,
  /// amplitudes ∝ f^(−exponent) scaled so that Σ|A_k| = peak (a bound on |x|).
  static SineSum random_band(Rng& rng, int n, double f_lo, double f_hi, double peak, double exponent);
};

/// C² ramp from 0 (t ≤ t0) to 1 (t ≥ t0 + T): the quintic 10τ³ − 15τ⁴ + 6τ⁵.
inline Scalar3 smooth_ramp(double t, double t0, double T) {
  if (!(T > 0.0)) return {t >= t0 ? 1.0 : 0.0, 0.0, 0.0};
  const double tau = (t - t0) / T;
  if (tau <= 0.0) return {0.0, 0.0, 0.0};
  if (tau >= 1.0) return {1.0, 0.0, 0.0};
  const double t2 = tau * tau, t3 = t2 * tau;
  return {t3 * (10.0 - 15.0 * tau + 6.0 * t2), 30.0 * t2 * (1.0 - 2.0 * tau + t2) / T,
          60.0 * tau * (1.0 - 3.0 * tau + 2.0 * t2) / (T * T)};
}

/// Attitude q = q0 ∗ exp(θ₁n₁/2) ∗ exp(θ₂n₂/2) ∗ … (unit body axes n_i), with
/// its body rate and acceleration from the angles' derivatives. Built from
/// the right: for P the product right of factor i with body rate ω and
/// acceleration α, A_i·P has ω' = Pᵀnθ̇ + ω and α' = Pᵀnθ̈ − ω × (Pᵀnθ̇) + α
/// (Ṗ = P[ω]×).
template <std::size_t N>
inline void chain_attitude(const Quat& q0, const std::array<Vec3, N>& axes, const std::array<Scalar3, N>& th, Quat* q,
                           Vec3* w, Vec3* alpha) {
  Quat P = Quat::Identity();
  Vec3 om = Vec3::Zero(), al = Vec3::Zero();
  for (std::size_t k = N; k-- > 0;) {
    const Vec3 u = P.conjugate() * axes[k];
    const Vec3 ud = u * th[k].d;
    al = u * th[k].dd - om.cross(ud) + al;
    om = ud + om;
    P = Quat(Eigen::AngleAxisd(th[k].x, axes[k])) * P;
  }
  *q = (q0 * P).normalized();
  *w = om;
  *alpha = al;
}

/// Two unit vectors completing d (unit) to an orthonormal basis.
inline void perpendiculars(const Vec3& d, Vec3* u1, Vec3* u2) {
  const Vec3 helper = std::abs(d.x()) < 0.9 ? Vec3::UnitX() : Vec3::UnitZ();
  *u1 = d.cross(helper).normalized();
  *u2 = d.cross(*u1).normalized();
}

}  // namespace oitrack::sim
