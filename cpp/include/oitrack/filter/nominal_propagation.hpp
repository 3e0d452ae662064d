#pragma once
// The nominal state ODE (9)–(13), noise-free, input held over dt.
#include "oitrack/filter/skew_exp.hpp"
#include "oitrack/filter/state.hpp"
#include "oitrack/model/geometry.hpp"
#include "oitrack/model/measurement.hpp"

namespace oitrack {
namespace kalman {

/// Integrates ṗ = v, v̇ = G + R(q)(a_m − a_b), q̇ = ½ q ∗ (ω_m − ω_b), ḃ = 0
/// exactly over dt with u held: with f = a_m − a_b, w = ω_m − ω_b (in B) and
/// R(q(s)) = R(q₀) exp([w]× s),
///   v ← v + G dt + R(q₀) Γ₁(dt) f,   p ← p + v dt + ½ G dt² + R(q₀) Γ₂(dt) f,
///   q ← q ∗ exp(½ w dt)   (rotvec_to_quat: a rotation by |w| dt about w).
/// dt may be negative (used by the tests for central differences).
OITRACK_KERNEL_INLINE void propagate_nominal(NavState& x, const ImuSample& u, double dt, const Vec3& g) {
  const Vec3 f = u.accel - x.ba;
  const Vec3 w = u.gyro - x.bw;
  const SkewExp E(w, dt);
  const Mat3 R0 = x.q.toRotationMatrix();
  x.p += x.v * dt + 0.5 * dt * dt * g + R0 * E.gamma_apply(2, f);
  x.v += dt * g + R0 * E.gamma_apply(1, f);
  x.q = (x.q * rotvec_to_quat(dt * w)).normalized();
}

}  // namespace kalman
}  // namespace oitrack
