#pragma once
// Ground-truth motions of the sensor unit for the simulator, each with
// analytic derivatives (no numerical differentiation): position, velocity and
// acceleration of the IMU origin in camera 0's frame C, the attitude q = BCq
// (body → C) and the body-frame angular rate and acceleration. These feed the
// model (9)–(13): ṗ = v, v̇ = a, q̇ = ½ q ∗ ω_B.
//
//   Static      one pose
//   Rail        the paper's experiment: back-and-forth min-jerk strokes of
//               varying length and speed with pauses along a line in C, with
//               a slight carriage wobble (lateral and attitude) while moving
//   Sinusoid    one translation axis and optionally one rotation axis, for
//               bandwidth studies
//   Handheld    smooth random 6-DoF motion: sums of sinusoids in a band
//   Sampled     timestamped poses (BROAD): cubic Hermite position with
//               finite-difference tangents, slerp attitude
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <vector>

#include "oitrack/error.hpp"
#include "oitrack/model/geometry.hpp"
#include "oitrack/sim/random.hpp"

namespace oitrack::sim {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180.0;

/// The true state of the sensor unit at time t (seconds since the scenario
/// start).
struct TruthSample {
  double t = 0.0;
  Vec3 p = Vec3::Zero();           // C: IMU origin, m
  Vec3 v = Vec3::Zero();           // C: m/s
  Vec3 a = Vec3::Zero();           // C: m/s² (kinematic, without gravity)
  Quat q = Quat::Identity();       // body → C
  Vec3 w_body = Vec3::Zero();      // B: angular rate, rad/s (q̇ = ½ q ∗ ω_B)
  Vec3 alpha_body = Vec3::Zero();  // B: dω_B/dt, rad/s²
  bool finite() const {
    return std::isfinite(t) && p.allFinite() && v.allFinite() && a.allFinite() && q.coeffs().allFinite() &&
           w_body.allFinite() && alpha_body.allFinite();
  }
};

class Trajectory {
 public:
  virtual ~Trajectory() = default;
  virtual TruthSample at(double t) const = 0;
};

// --- scalar building blocks -------------------------------------------------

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
  static SineSum random_band(Rng& rng, int n, double f_lo, double f_hi, double peak, double exponent) {
    SineSum s;
    if (n <= 0 || peak == 0.0) return s;
    std::vector<double> f(static_cast<std::size_t>(n)), w(static_cast<std::size_t>(n));
    double sum = 0.0;
    for (int k = 0; k < n; ++k) {
      f[static_cast<std::size_t>(k)] = f_lo * std::pow(f_hi / f_lo, rng.uniform());
      w[static_cast<std::size_t>(k)] = std::pow(f[static_cast<std::size_t>(k)], -exponent);
      sum += w[static_cast<std::size_t>(k)];
    }
    for (int k = 0; k < n; ++k)
      s.add(peak * w[static_cast<std::size_t>(k)] / sum, 2.0 * kPi * f[static_cast<std::size_t>(k)],
            rng.uniform(0.0, 2.0 * kPi));
    return s;
  }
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

/// Body → C of a sensor unit whose face (body +z, where the markers sit)
/// looks back at the cameras, body x along camera x and body y up (−y_C):
/// a half turn about x.
inline Quat facing_cameras() { return Quat(0.0, 1.0, 0.0, 0.0); }

/// Two unit vectors completing d (unit) to an orthonormal basis.
inline void perpendiculars(const Vec3& d, Vec3* u1, Vec3* u2) {
  const Vec3 helper = std::abs(d.x()) < 0.9 ? Vec3::UnitX() : Vec3::UnitZ();
  *u1 = d.cross(helper).normalized();
  *u2 = d.cross(*u1).normalized();
}

// --- Static ----------------------------------------------------------------

struct StaticParams {
  Vec3 p = Vec3(-0.05, 0.0, 0.9);
  Quat q = facing_cameras();
};

class StaticTrajectory : public Trajectory {
 public:
  explicit StaticTrajectory(const StaticParams& prm) : prm_(prm) { prm_.q.normalize(); }
  TruthSample at(double t) const override {
    TruthSample s;
    s.t = t;
    s.p = prm_.p;
    s.q = prm_.q;
    return s;
  }

 private:
  StaticParams prm_;
};

// --- Rail ------------------------------------------------------------------

/// The paper's rail experiment. All lengths in metres, speeds m/s, times s.
struct RailParams {
  Vec3 origin = Vec3(-0.05, 0.0, 0.9);       // rail centre (carriage at 0), C
  Vec3 direction = Vec3(0.04, 1.0, 0.06);    // mostly along camera y (normalised)
  Quat attitude = facing_cameras();          // carriage attitude, body → C
  double half_length = 0.10;                 // carriage travel ±half_length
  double min_stroke = 0.03;
  double min_speed = 0.05;                   // peak speed of a stroke, drawn in
  double max_speed = 0.5;                    //   [min_speed, max_speed]
  double max_accel = 3.0;                    // m/s²: short strokes are slowed down to this
  double min_pause = 0.2;
  double max_pause = 1.5;
  double rest_start = 2.0;                   // carriage at rest at the start
  double wobble_position = 3e-4;             // lateral wobble at max_speed, m
  double wobble_angle = 0.4 * kDeg;          // attitude wobble at max_speed, rad
  double wobble_f_lo = 1.0, wobble_f_hi = 4.0;
};

/// One min-jerk stroke (or a pause when s0 == s1) on [t0, t0 + T].
struct RailSegment {
  double t0 = 0.0, T = 1.0, s0 = 0.0, s1 = 0.0;
};

class RailTrajectory : public Trajectory {
 public:
  RailTrajectory(const RailParams& prm, double duration, std::uint64_t seed) : prm_(prm) {
    OITRACK_CHECK(prm.direction.norm() > 1e-9, "rail: the direction must not be zero.");
    OITRACK_CHECK(prm.half_length > 0.0, "rail: half_length must be positive.");
    OITRACK_CHECK(prm.min_speed > 0.0 && prm.max_speed >= prm.min_speed,
                  "rail: speeds must satisfy 0 < min_speed <= max_speed.");
    OITRACK_CHECK(prm.max_accel > 0.0, "rail: max_accel must be positive.");
    OITRACK_CHECK(prm.min_pause >= 0.0 && prm.max_pause >= prm.min_pause,
                  "rail: pauses must satisfy 0 <= min_pause <= max_pause.");
    OITRACK_CHECK(prm.min_stroke > 0.0 && prm.min_stroke <= prm.half_length,
                  "rail: min_stroke must be positive and at most half_length.");
    dir_ = prm.direction.normalized();
    perpendiculars(dir_, &u1_, &u2_);
    prm_.attitude.normalize();
    Rng rng(seed, Stream::Trajectory);
    // Strokes until the duration is covered; the carriage holds afterwards.
    double t = 0.0, s = 0.0, sign = rng.uniform() < 0.5 ? 1.0 : -1.0;
    if (prm.rest_start > 0.0) {
      segs_.push_back({0.0, prm.rest_start, 0.0, 0.0});
      t = prm.rest_start;
    }
    const double L = prm.half_length;
    while (t < duration + 1.0) {
      double room = sign > 0 ? L - s : s + L;
      if (room < prm.min_stroke) {
        sign = -sign;
        room = sign > 0 ? L - s : s + L;
      }
      const double len = rng.uniform(prm.min_stroke, room);
      const double vpk = rng.uniform(prm.min_speed, prm.max_speed);
      // Min-jerk: peak speed 15/8·L/T, peak acceleration 10/√3·L/T².
      const double T = std::max(1.875 * len / vpk, std::sqrt(5.773502691896258 * len / prm.max_accel));
      const double s1 = std::clamp(s + sign * len, -L, L);
      segs_.push_back({t, T, s, s1});
      t += T;
      s = s1;
      const double pause = rng.uniform(prm.min_pause, prm.max_pause);
      if (pause > 0.0) {
        segs_.push_back({t, pause, s, s});
        t += pause;
      }
      sign = -sign;
    }
    for (int k = 0; k < 3; ++k) {
      wob_ang_[static_cast<std::size_t>(k)] =
          SineSum::random_band(rng, 2, prm.wobble_f_lo, prm.wobble_f_hi, prm.wobble_angle, 0.0);
    }
    wob_lat_[0] = SineSum::random_band(rng, 2, prm.wobble_f_lo, prm.wobble_f_hi, prm.wobble_position, 0.0);
    wob_lat_[1] = SineSum::random_band(rng, 2, prm.wobble_f_lo, prm.wobble_f_hi, prm.wobble_position, 0.0);
  }

  /// Carriage position along the rail (what the resolver measures), m, with
  /// its derivatives; jerk in *jerk if given.
  Scalar3 carriage(double t, double* jerk = nullptr) const {
    if (jerk) *jerk = 0.0;
    if (segs_.empty()) return {};
    auto it = std::upper_bound(segs_.begin(), segs_.end(), t, [](double x, const RailSegment& g) { return x < g.t0; });
    if (it == segs_.begin()) return {segs_.front().s0, 0.0, 0.0};
    const RailSegment& g = *(it - 1);
    const double tau = (t - g.t0) / g.T;
    if (tau >= 1.0) return {g.s1, 0.0, 0.0};
    const double L = g.s1 - g.s0;
    const double t2 = tau * tau, t3 = t2 * tau;
    if (jerk) *jerk = L * (60.0 - 360.0 * tau + 360.0 * t2) / (g.T * g.T * g.T);
    return {g.s0 + L * t3 * (10.0 - 15.0 * tau + 6.0 * t2), L * 30.0 * t2 * (1.0 - 2.0 * tau + t2) / g.T,
            L * 60.0 * tau * (1.0 - 3.0 * tau + 2.0 * t2) / (g.T * g.T)};
  }

  TruthSample at(double t) const override {
    double jerk = 0.0;
    const Scalar3 s = carriage(t, &jerk);
    // Wobble grows with the carriage speed (none at rest): e = (ṡ/v_max)².
    const double iv2 = 1.0 / (prm_.max_speed * prm_.max_speed);
    const Scalar3 e{s.d * s.d * iv2, 2.0 * s.d * s.dd * iv2, 2.0 * (s.dd * s.dd + s.d * jerk) * iv2};
    TruthSample r;
    r.t = t;
    const Scalar3 l1 = e * wob_lat_[0].eval(t), l2 = e * wob_lat_[1].eval(t);
    r.p = prm_.origin + dir_ * s.x + u1_ * l1.x + u2_ * l2.x;
    r.v = dir_ * s.d + u1_ * l1.d + u2_ * l2.d;
    r.a = dir_ * s.dd + u1_ * l1.dd + u2_ * l2.dd;
    const std::array<Vec3, 3> axes{Vec3::UnitX(), Vec3::UnitY(), Vec3::UnitZ()};
    const std::array<Scalar3, 3> th{e * wob_ang_[0].eval(t), e * wob_ang_[1].eval(t), e * wob_ang_[2].eval(t)};
    chain_attitude(prm_.attitude, axes, th, &r.q, &r.w_body, &r.alpha_body);
    return r;
  }

  const Vec3& origin() const { return prm_.origin; }
  const Vec3& direction() const { return dir_; }
  const std::vector<RailSegment>& segments() const { return segs_; }
  const RailParams& params() const { return prm_; }

 private:
  RailParams prm_;
  Vec3 dir_, u1_, u2_;
  std::vector<RailSegment> segs_;
  std::array<SineSum, 3> wob_ang_;
  std::array<SineSum, 2> wob_lat_;
};

// --- Sinusoid --------------------------------------------------------------

struct SinusoidParams {
  Vec3 center = Vec3(-0.05, 0.0, 0.9);
  Quat attitude = facing_cameras();
  Vec3 axis = Vec3::UnitX();           // translation direction in C (normalised)
  double frequency = 1.0;              // Hz
  double amplitude = 0.02;             // m
  Vec3 rotation_axis = Vec3::UnitZ();  // in B (normalised)
  double rotation_frequency = 1.0;     // Hz
  double rotation_amplitude = 0.0;     // rad; 0: no rotation
  double phase = 0.0;                  // rad, both
  double rest_start = 0.0;             // at rest, then a 1 s C² fade-in
  double ramp = 1.0;
};

class SinusoidTrajectory : public Trajectory {
 public:
  explicit SinusoidTrajectory(const SinusoidParams& prm) : prm_(prm) {
    OITRACK_CHECK(prm.axis.norm() > 1e-9, "sinusoid: the axis must not be zero.");
    OITRACK_CHECK(prm.rotation_amplitude == 0.0 || prm.rotation_axis.norm() > 1e-9,
                  "sinusoid: the rotation axis must not be zero.");
    OITRACK_CHECK(prm.frequency >= 0.0 && prm.rotation_frequency >= 0.0,
                  "sinusoid: frequencies must not be negative.");
    prm_.axis.normalize();
    if (prm_.rotation_axis.norm() > 1e-9) prm_.rotation_axis.normalize();
    prm_.attitude.normalize();
    tr_.add(prm.amplitude, 2.0 * kPi * prm.frequency, prm.phase);
    rot_.add(prm.rotation_amplitude, 2.0 * kPi * prm.rotation_frequency, prm.phase);
  }
  TruthSample at(double t) const override {
    const Scalar3 env = (prm_.rest_start > 0.0) ? smooth_ramp(t, prm_.rest_start, prm_.ramp) : Scalar3{1.0, 0.0, 0.0};
    const double ts = t - prm_.rest_start;
    const Scalar3 x = env * tr_.eval(ts), th = env * rot_.eval(ts);
    TruthSample r;
    r.t = t;
    r.p = prm_.center + prm_.axis * x.x;
    r.v = prm_.axis * x.d;
    r.a = prm_.axis * x.dd;
    const std::array<Vec3, 1> axes{prm_.rotation_axis};
    const std::array<Scalar3, 1> ang{th};
    chain_attitude(prm_.attitude, axes, ang, &r.q, &r.w_body, &r.alpha_body);
    return r;
  }

 private:
  SinusoidParams prm_;
  SineSum tr_, rot_;
};

// --- Hand-held -------------------------------------------------------------

struct HandheldParams {
  Vec3 center = Vec3(-0.05, 0.0, 0.9);
  Quat attitude = facing_cameras();
  double position_amplitude = 0.04;  // bound per C axis, m
  double angle_amplitude = 25.0 * kDeg;  // bound per body axis, rad
  double f_lo = 0.1, f_hi = 3.0;     // Hz
  int components = 6;                // sinusoids per axis
  double exponent = 0.5;             // amplitude ∝ f^(−exponent)
  double rest_start = 1.0;           // at rest, then a C² fade-in over `ramp`
  double ramp = 1.0;
};

class HandheldTrajectory : public Trajectory {
 public:
  HandheldTrajectory(const HandheldParams& prm, std::uint64_t seed) : prm_(prm) {
    OITRACK_CHECK(prm.f_lo > 0.0 && prm.f_hi >= prm.f_lo, "handheld: the band must satisfy 0 < f_lo <= f_hi.");
    OITRACK_CHECK(prm.components >= 0 && prm.components <= 64, "handheld: components must be in 0..64.");
    prm_.attitude.normalize();
    Rng rng(seed, Stream::Trajectory);
    for (auto& s : pos_) s = SineSum::random_band(rng, prm.components, prm.f_lo, prm.f_hi, prm.position_amplitude, prm.exponent);
    for (auto& s : ang_) s = SineSum::random_band(rng, prm.components, prm.f_lo, prm.f_hi, prm.angle_amplitude, prm.exponent);
  }
  TruthSample at(double t) const override {
    const Scalar3 env = smooth_ramp(t, prm_.rest_start, prm_.ramp);
    TruthSample r;
    r.t = t;
    r.p = prm_.center;
    for (int k = 0; k < 3; ++k) {
      const Scalar3 x = env * pos_[static_cast<std::size_t>(k)].eval(t);
      r.p[k] += x.x;
      r.v[k] = x.d;
      r.a[k] = x.dd;
    }
    const std::array<Vec3, 3> axes{Vec3::UnitX(), Vec3::UnitY(), Vec3::UnitZ()};
    const std::array<Scalar3, 3> th{env * ang_[0].eval(t), env * ang_[1].eval(t), env * ang_[2].eval(t)};
    chain_attitude(prm_.attitude, axes, th, &r.q, &r.w_body, &r.alpha_body);
    return r;
  }

 private:
  HandheldParams prm_;
  std::array<SineSum, 3> pos_, ang_;
};

// --- Sampled ---------------------------------------------------------------

/// Timestamped poses (t strictly increasing; p and q may hold NaN where the
/// optical tracking lost the body). Position: cubic Hermite through the
/// samples with three-point finite-difference tangents (one-sided next to a
/// gap or an end), so v is continuous and a piecewise linear. Attitude: slerp
/// between neighbours, so ω_B is constant on each interval and α = 0. A time
/// outside the samples or in an interval that touches a NaN gives a
/// non-finite sample (check TruthSample::finite()).
class SampledTrajectory : public Trajectory {
 public:
  SampledTrajectory(std::vector<double> t, std::vector<Vec3> p, std::vector<Quat> q)
      : t_(std::move(t)), p_(std::move(p)), q_(std::move(q)) {
    OITRACK_CHECK(t_.size() >= 2, "sampled trajectory: needs at least 2 samples.");
    OITRACK_CHECK(p_.size() == t_.size() && q_.size() == t_.size(),
                  "sampled trajectory: t, p and q must have the same length.");
    for (std::size_t i = 1; i < t_.size(); ++i)
      OITRACK_CHECK(t_[i] > t_[i - 1], "sampled trajectory: timestamps must increase strictly (sample " +
                                           std::to_string(i) + ").");
    const std::size_t n = t_.size();
    for (std::size_t i = 0; i < n; ++i) {
      if (!q_[i].coeffs().allFinite() || q_[i].norm() < 1e-9) {
        q_[i].coeffs().setConstant(kNaN);
      } else {
        q_[i].normalize();
        // Keep neighbours in one hemisphere so slerp takes the short way.
        if (i > 0 && q_[i - 1].coeffs().allFinite() && q_[i - 1].dot(q_[i]) < 0.0) q_[i].coeffs() = -q_[i].coeffs();
      }
    }
    m_.assign(n, Vec3::Constant(kNaN));
    for (std::size_t i = 0; i < n; ++i) {
      if (!p_[i].allFinite()) continue;
      const bool lo = i > 0 && p_[i - 1].allFinite(), hi = i + 1 < n && p_[i + 1].allFinite();
      if (lo && hi) {
        const double h0 = t_[i] - t_[i - 1], h1 = t_[i + 1] - t_[i];
        const Vec3 d0 = (p_[i] - p_[i - 1]) / h0, d1 = (p_[i + 1] - p_[i]) / h1;
        m_[i] = (d0 * h1 + d1 * h0) / (h0 + h1);  // exact for quadratics
      } else if (hi) {
        m_[i] = (p_[i + 1] - p_[i]) / (t_[i + 1] - t_[i]);
      } else if (lo) {
        m_[i] = (p_[i] - p_[i - 1]) / (t_[i] - t_[i - 1]);
      }
    }
  }

  TruthSample at(double t) const override {
    TruthSample r;
    r.t = t;
    const std::size_t n = t_.size();
    if (!(t >= t_.front() && t <= t_.back())) return nan_sample(t);
    std::size_t i = static_cast<std::size_t>(std::upper_bound(t_.begin(), t_.end(), t) - t_.begin());
    i = i == 0 ? 0 : i - 1;
    if (i >= n - 1) i = n - 2;
    const double h = t_[i + 1] - t_[i];
    const double tau = (t - t_[i]) / h;
    const Vec3 &p0 = p_[i], &p1 = p_[i + 1], &m0 = m_[i], &m1 = m_[i + 1];
    const double t2 = tau * tau, t3 = t2 * tau;
    const double h00 = 2 * t3 - 3 * t2 + 1, h10 = t3 - 2 * t2 + tau, h01 = -2 * t3 + 3 * t2, h11 = t3 - t2;
    const double d00 = 6 * t2 - 6 * tau, d10 = 3 * t2 - 4 * tau + 1, d01 = -6 * t2 + 6 * tau, d11 = 3 * t2 - 2 * tau;
    const double e00 = 12 * tau - 6, e10 = 6 * tau - 4, e01 = -12 * tau + 6, e11 = 6 * tau - 2;
    r.p = h00 * p0 + h10 * h * m0 + h01 * p1 + h11 * h * m1;
    r.v = (d00 * p0 + d10 * h * m0 + d01 * p1 + d11 * h * m1) / h;
    r.a = (e00 * p0 + e10 * h * m0 + e01 * p1 + e11 * h * m1) / (h * h);
    const Quat &q0 = q_[i], &q1 = q_[i + 1];
    const Vec3 phi = (q0.coeffs().allFinite() && q1.coeffs().allFinite()) ? quat_to_rotvec(q0.conjugate() * q1)
                                                                         : Vec3::Constant(kNaN);
    r.q = phi.allFinite() ? (q0 * rotvec_to_quat(tau * phi)).normalized() : Quat(kNaN, kNaN, kNaN, kNaN);
    r.w_body = phi / h;
    r.alpha_body = phi.allFinite() ? Vec3::Zero() : Vec3::Constant(kNaN);
    if (!r.finite()) return nan_sample(t);
    return r;
  }

  /// The samples' own pose (NaN where missing) and finite-difference
  /// velocity: the ground truth at the sample instants.
  TruthSample sample(std::size_t i) const {
    TruthSample r;
    r.t = t_[i];
    r.p = p_[i];
    r.v = m_[i];
    r.q = q_[i];
    r.a.setConstant(kNaN);
    r.w_body.setConstant(kNaN);
    r.alpha_body.setConstant(kNaN);
    return r;
  }
  std::size_t size() const { return t_.size(); }
  const std::vector<double>& times() const { return t_; }

 private:
  static constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
  static TruthSample nan_sample(double t) {
    TruthSample r;
    r.t = t;
    r.p = r.v = r.a = r.w_body = r.alpha_body = Vec3::Constant(kNaN);
    r.q = Quat(kNaN, kNaN, kNaN, kNaN);
    return r;
  }
  std::vector<double> t_;
  std::vector<Vec3> p_;
  std::vector<Quat> q_;
  std::vector<Vec3> m_;  // tangents dp/dt at the samples
};

// --- factories -------------------------------------------------------------

inline std::unique_ptr<StaticTrajectory> make_static(const StaticParams& prm = {}) {
  return std::make_unique<StaticTrajectory>(prm);
}
inline std::unique_ptr<RailTrajectory> make_rail(const RailParams& prm, double duration, std::uint64_t seed) {
  return std::make_unique<RailTrajectory>(prm, duration, seed);
}
inline std::unique_ptr<SinusoidTrajectory> make_sinusoid(const SinusoidParams& prm) {
  return std::make_unique<SinusoidTrajectory>(prm);
}
inline std::unique_ptr<HandheldTrajectory> make_handheld(const HandheldParams& prm, std::uint64_t seed) {
  return std::make_unique<HandheldTrajectory>(prm, seed);
}
inline std::unique_ptr<SampledTrajectory> make_sampled(std::vector<double> t, std::vector<Vec3> p,
                                                       std::vector<Quat> q) {
  return std::make_unique<SampledTrajectory>(std::move(t), std::move(p), std::move(q));
}

}  // namespace oitrack::sim
