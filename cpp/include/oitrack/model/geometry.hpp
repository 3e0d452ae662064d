#pragma once
// Rotations and quaternions as the paper uses them (§II-G). Eigen's
// Quaterniond product *is* the Hamilton product of (20):
//   s∗q = [s₀q₀ − s̃·q̃ ; s₀q̃ + q₀s̃ + s̃×q̃],
// and R(q)a = q∗a∗q⁻¹ is q.toRotationMatrix()·a. Eigen's constructor order is
// (w, x, y, z); coeffs() stores (x, y, z, w) — the TUM / scipy order.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>
#include <cstddef>

namespace oitrack {

using Vec2 = Eigen::Vector2d;
using Vec3 = Eigen::Vector3d;
using Vec4 = Eigen::Vector4d;
using Mat2 = Eigen::Matrix2d;
using Mat3 = Eigen::Matrix3d;
using Mat23 = Eigen::Matrix<double, 2, 3>;
using Quat = Eigen::Quaterniond;

/// [a]× with [a]× b = a × b.
inline Mat3 skew(const Vec3& a) {
  Mat3 S;
  S << 0.0, -a.z(), a.y(), a.z(), 0.0, -a.x(), -a.y(), a.x(), 0.0;
  return S;
}

/// c·I + Σ wₙ Mₙ over 3×3 matrices, as one plain loop over the nine
/// coefficients. The covariance prediction builds its Φ and Q_d blocks from
/// these: inside the AVX2-compiled step GCC keeps an Eigen sum expression of
/// this size as an out-of-line baseline-ISA call, but inlines this loop and
/// contracts it to FMAs.
template <std::size_t N>
inline Mat3 weighted_sum(double c, const double (&w)[N], const Mat3* const (&m)[N]) {
  // c·I inside the loop: a scalar fix-up of the diagonal after the vector
  // stores would stall the next vector load of r (failed store forwarding).
  static constexpr double kI[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
  Mat3 r;
  for (int e = 0; e < 9; ++e) {
    double s = c * kI[e];
    for (std::size_t n = 0; n < N; ++n) s += w[n] * m[n]->data()[e];
    r.data()[e] = s;
  }
  return r;
}

/// Quaternion exponential of the pure quaternion [0, u]:
/// exp(u) = [cos|u|, sin|u|·u/|u|], a rotation by the angle 2|u| about u.
/// This is the exp of the paper's correction q̂ ← exp(K_q E) ∗ q̂ (29)–(33),
/// where e_q ≈ [1, δ] makes δ half the rotation vector.
inline Quat quat_exp(const Vec3& u) {
  const double n = u.norm();
  if (n < 1e-8) {
    // Taylor to second order keeps unit norm to machine precision.
    const Quat q(1.0 - 0.5 * n * n, u.x(), u.y(), u.z());
    return q.normalized();
  }
  const double s = std::sin(n) / n;
  return Quat(std::cos(n), s * u.x(), s * u.y(), s * u.z());
}

/// Inverse of quat_exp on unit quaternions, choosing the shorter rotation
/// (|result| ≤ π/2).
inline Vec3 quat_log(const Quat& q_in) {
  Quat q = q_in.normalized();
  if (q.w() < 0.0) q.coeffs() = -q.coeffs();
  const Vec3 v = q.vec();
  const double n = v.norm();
  if (n < 1e-12) return v;
  return (std::atan2(n, q.w()) / n) * v;
}

/// The sign convention of every pose the library hands out (oitrack-rt's
/// TUM, UDP and --predict lines, replay's arrays, hence the Python API):
/// q and −q are the same rotation, and the one with w ≥ 0 is given. Each
/// pose is canonical on its own, whatever the poses before it (a consumer
/// that joins a stream late sees the same numbers).
inline Quat positive_w(const Quat& q) { return q.w() < 0.0 ? Quat(Eigen::Vector4d(-q.coeffs())) : q; }

/// Rotation vector φ (axis·angle) → unit quaternion: exp(φ/2). Below
/// |φ|/2 = 0.1 by the Taylor series of sin x/x and cos x to x⁸ (truncation
/// < 3e-17; no libm call: this runs once per IMU sample in the prediction).
inline Quat rotvec_to_quat(const Vec3& phi) {
  const double x2 = 0.25 * phi.squaredNorm();  // (|φ|/2)²
  if (x2 >= 1e-2) return quat_exp(0.5 * phi);
  const double s = 1.0 + x2 * (-1.0 / 6 + x2 * (1.0 / 120 + x2 * (-1.0 / 5040 + x2 * (1.0 / 362880))));
  const double c = 1.0 + x2 * (-0.5 + x2 * (1.0 / 24 + x2 * (-1.0 / 720 + x2 * (1.0 / 40320))));
  const Vec3 v = (0.5 * s) * phi;
  return Quat(c, v.x(), v.y(), v.z());
}

/// Unit quaternion with the given vector part and a non-negative scalar part
/// √(1 − |δ|²) (|δ| ≥ 1 gives the half-turn about δ): the attitude error
/// e_q ≈ [1, δ] of the estimators, made exact.
inline Quat quat_from_vec(const Vec3& d) {
  const double n2 = d.squaredNorm();
  if (n2 >= 1.0) {
    const Vec3 u = d / std::sqrt(n2);
    return Quat(0.0, u.x(), u.y(), u.z());
  }
  return Quat(std::sqrt(1.0 - n2), d.x(), d.y(), d.z());
}

/// Vector part of q with the sign that makes the scalar part non-negative.
inline Vec3 quat_vec_positive(const Quat& q) { return q.w() < 0.0 ? Vec3(-q.vec()) : Vec3(q.vec()); }

/// Unit quaternion → rotation vector (axis·angle, angle in [0, π]).
inline Vec3 quat_to_rotvec(const Quat& q) { return 2.0 * quat_log(q); }

/// Angle of the rotation q, radians in [0, π].
inline double quat_angle(const Quat& q) { return quat_to_rotvec(q).norm(); }

/// Angle between two attitudes, radians.
inline double quat_distance(const Quat& a, const Quat& b) { return quat_angle(a * b.conjugate()); }

inline bool all_finite(const Eigen::Ref<const Eigen::MatrixXd>& m) { return m.allFinite(); }

}  // namespace oitrack
