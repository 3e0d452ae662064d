#pragma once
// The IMU as the model (9)–(13) sees it, run forwards:
//   a_m = R(q)ᵀ(a − G) + a_b + ν_a,   ω_m = ω_B + ω_b + ν_ω,
//   ȧ_b = ν_ab,   ω̇_b = ν_ωb,
// with white ν of densities ξ (discrete σ = ξ·√rate for the measurement
// noise, ξ·√Δt per step for the bias walks), then quantised to int16 counts
// with the rig's scales (saturating). Defaults are the ADIS16355 figures of
// model.md and initial biases like the paper's Fig. 2.
#include <algorithm>
#include <cmath>
#include <cstdint>

#include "oitrack/io/frame.hpp"
#include "oitrack/model/measurement.hpp"
#include "oitrack/model/rig.hpp"
#include "oitrack/sim/random.hpp"
#include "oitrack/sim/trajectory.hpp"

namespace oitrack::sim {

// ADIS16355 (model.md): 0.07326 °/s and 2.522 mg per count, 0.05 °/s/√Hz and
// 1.85 mg/√Hz white noise.
constexpr double kStandardGravity = 9.80665;
constexpr double kAdisGyroScale = 0.07326 * kDeg;                 // rad/s per count
constexpr double kAdisAccelScale = 2.522e-3 * kStandardGravity;   // m/s² per count
constexpr double kAdisGyroNoise = 0.05 * kDeg;                    // rad/s/√Hz
constexpr double kAdisAccelNoise = 1.85e-3 * kStandardGravity;    // m/s²/√Hz
constexpr double kAdisGyroBiasWalk = 1e-4;                        // rad/s²/√Hz (rig-file example)
constexpr double kAdisAccelBiasWalk = 1e-3;                       // m/s³/√Hz (rig-file example)

/// The ADIS16355 as an ImuSpec at the given rate.
inline ImuSpec adis16355_spec(double rate_hz = 250.0) {
  ImuSpec s;
  s.rate_hz = rate_hz;
  s.gyro_scale = kAdisGyroScale;
  s.accel_scale = kAdisAccelScale;
  s.gyro_noise = kAdisGyroNoise;
  s.accel_noise = kAdisAccelNoise;
  s.gyro_bias_walk = kAdisGyroBiasWalk;
  s.accel_bias_walk = kAdisAccelBiasWalk;
  return s;
}

/// Initial biases like the paper's Fig. 2: accelerometer uniform in
/// [−0.4, 0] m/s², gyro uniform in [0, 0.7] °/s, per axis.
inline void random_initial_biases(std::uint64_t seed, Vec3* accel_bias, Vec3* gyro_bias) {
  Rng rng(seed, Stream::Bias);
  for (int k = 0; k < 3; ++k) (*accel_bias)[k] = rng.uniform(-0.4, 0.0);
  for (int k = 0; k < 3; ++k) (*gyro_bias)[k] = rng.uniform(0.0, 0.7) * kDeg;
}

/// Specific force in B: R(q)ᵀ(a − G). At rest it is −R(q)ᵀG, i.e. +9.81
/// pointing up.
inline Vec3 specific_force(const TruthSample& s, const Vec3& G) { return s.q.conjugate() * (s.a - G); }

/// Physical value → count: round to nearest, saturate at ±limit.
inline std::int16_t to_count(double value, double scale, int limit, bool* saturated = nullptr) {
  const double c = std::round(value / scale);
  const double lim = static_cast<double>(limit);
  if (!(c <= lim) || !(c >= -lim)) {
    if (saturated) *saturated = true;
    return static_cast<std::int16_t>(std::isnan(c) ? 0 : (c > 0 ? limit : -limit));
  }
  return static_cast<std::int16_t>(c);
}

inline ImuPayload quantize_imu(const Vec3& gyro, const Vec3& accel, double gyro_scale, double accel_scale,
                               int limit = 32767, bool* saturated = nullptr) {
  ImuPayload p;
  for (int k = 0; k < 3; ++k) {
    p.gyro[static_cast<std::size_t>(k)] = to_count(gyro[k], gyro_scale, limit, saturated);
    p.accel[static_cast<std::size_t>(k)] = to_count(accel[k], accel_scale, limit, saturated);
  }
  return p;
}

/// Counts → physical units (what the tracker does with a decoded frame).
inline ImuSample dequantize_imu(const ImuPayload& p, const ImuSpec& spec, double t) {
  ImuSample s;
  s.t = t;
  for (int k = 0; k < 3; ++k) {
    s.gyro[k] = p.gyro[static_cast<std::size_t>(k)] * spec.gyro_scale;
    s.accel[k] = p.accel[static_cast<std::size_t>(k)] * spec.accel_scale;
  }
  return s;
}

struct ImuSimParams {
  ImuSpec spec = adis16355_spec();  // rate, scales, noise densities, bias walks
  Vec3 gravity = Vec3(0.0, 9.81, 0.0);  // G in C
  Vec3 accel_bias0 = Vec3::Zero();      // B, m/s²
  Vec3 gyro_bias0 = Vec3::Zero();       // B, rad/s
  int count_limit = 32767;              // int16; 8191 for a 14-bit part
};

/// One IMU sample in all its forms.
struct ImuReading {
  ImuSample clean;     // noiseless, bias-free, unquantised
  ImuSample noisy;     // with bias and noise, unquantised
  ImuPayload counts;   // what goes on the wire
  Vec3 accel_bias = Vec3::Zero();  // the bias in this sample, B
  Vec3 gyro_bias = Vec3::Zero();
  bool saturated = false;
};

class ImuSimulator {
 public:
  ImuSimulator(const ImuSimParams& prm, std::uint64_t seed)
      : prm_(prm), rng_(seed, Stream::ImuNoise), ba_(prm.accel_bias0), bw_(prm.gyro_bias0) {
    OITRACK_CHECK(prm.spec.rate_hz > 0.0, "IMU simulator: the rate must be positive.");
    OITRACK_CHECK(prm.spec.gyro_scale > 0.0 && prm.spec.accel_scale > 0.0,
                  "IMU simulator: the count scales must be positive.");
    OITRACK_CHECK(prm.spec.gyro_noise >= 0.0 && prm.spec.accel_noise >= 0.0 && prm.spec.gyro_bias_walk >= 0.0 &&
                      prm.spec.accel_bias_walk >= 0.0,
                  "IMU simulator: noise densities must not be negative.");
    OITRACK_CHECK(prm.count_limit > 0 && prm.count_limit <= 32767, "IMU simulator: count_limit must be in 1..32767.");
    sig_w_ = prm.spec.gyro_noise * std::sqrt(prm.spec.rate_hz);
    sig_a_ = prm.spec.accel_noise * std::sqrt(prm.spec.rate_hz);
  }

  /// The sample at s.t. The bias walks over the time since the previous call.
  ImuReading step(const TruthSample& s) {
    if (have_last_) {
      const double dt = s.t - last_t_;
      if (dt > 0.0) {
        const double sw = prm_.spec.gyro_bias_walk * std::sqrt(dt), sa = prm_.spec.accel_bias_walk * std::sqrt(dt);
        for (int k = 0; k < 3; ++k) bw_[k] += rng_.normal(sw);
        for (int k = 0; k < 3; ++k) ba_[k] += rng_.normal(sa);
      }
    }
    have_last_ = true;
    last_t_ = s.t;
    ImuReading r;
    r.clean.t = r.noisy.t = s.t;
    r.clean.accel = specific_force(s, prm_.gravity);
    r.clean.gyro = s.w_body;
    r.accel_bias = ba_;
    r.gyro_bias = bw_;
    Vec3 na, nw;
    for (int k = 0; k < 3; ++k) nw[k] = rng_.normal(sig_w_);
    for (int k = 0; k < 3; ++k) na[k] = rng_.normal(sig_a_);
    r.noisy.gyro = r.clean.gyro + bw_ + nw;
    r.noisy.accel = r.clean.accel + ba_ + na;
    r.counts = quantize_imu(r.noisy.gyro, r.noisy.accel, prm_.spec.gyro_scale, prm_.spec.accel_scale,
                            prm_.count_limit, &r.saturated);
    return r;
  }

  const ImuSimParams& params() const { return prm_; }
  /// Discrete white-noise standard deviations per sample (ξ·√rate).
  double gyro_sigma() const { return sig_w_; }
  double accel_sigma() const { return sig_a_; }

 private:
  ImuSimParams prm_;
  Rng rng_;
  Vec3 ba_, bw_;
  double sig_w_ = 0.0, sig_a_ = 0.0;
  bool have_last_ = false;
  double last_t_ = 0.0;
};

}  // namespace oitrack::sim
