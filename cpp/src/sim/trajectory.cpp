// The simulator's parametric motions (sim/trajectory.hpp) and the random
// band of sim/motion_primitives.hpp.
#include "oitrack/sim/trajectory.hpp"

#include <algorithm>
#include <cmath>

#include "oitrack/error.hpp"

namespace oitrack::sim {

SineSum SineSum::random_band(Rng& rng, int n, double f_lo, double f_hi, double peak, double exponent) {
  SineSum s;
  if (n <= 0 || peak == 0.0) return s;
  std::vector<double> f(static_cast<std::size_t>(n)), w(static_cast<std::size_t>(n));
  double sum = 0.0;
  for (std::size_t k = 0; k < f.size(); ++k) {
    f[k] = f_lo * std::pow(f_hi / f_lo, rng.uniform());
    w[k] = std::pow(f[k], -exponent);
    sum += w[k];
  }
  for (std::size_t k = 0; k < f.size(); ++k) s.add(peak * w[k] / sum, 2.0 * kPi * f[k], rng.uniform(0.0, 2.0 * kPi));
  return s;
}

// --- Static ----------------------------------------------------------------

StaticTrajectory::StaticTrajectory(const StaticParams& prm) : prm_(prm) { prm_.q.normalize(); }

TruthSample StaticTrajectory::at(double t) const {
  TruthSample s;
  s.t = t;
  s.p = prm_.p;
  s.q = prm_.q;
  return s;
}

// --- Rail ------------------------------------------------------------------

RailTrajectory::RailTrajectory(const RailParams& prm, double duration, std::uint64_t seed) : prm_(prm) {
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
  for (SineSum& w : wob_ang_) w = SineSum::random_band(rng, 2, prm.wobble_f_lo, prm.wobble_f_hi, prm.wobble_angle, 0.0);
  for (SineSum& w : wob_lat_)
    w = SineSum::random_band(rng, 2, prm.wobble_f_lo, prm.wobble_f_hi, prm.wobble_position, 0.0);
}

Scalar3 RailTrajectory::carriage(double t, double* jerk) const {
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

TruthSample RailTrajectory::at(double t) const {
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

// --- Sinusoid --------------------------------------------------------------

SinusoidTrajectory::SinusoidTrajectory(const SinusoidParams& prm) : prm_(prm) {
  OITRACK_CHECK(prm.axis.norm() > 1e-9, "sinusoid: the axis must not be zero.");
  OITRACK_CHECK(prm.rotation_amplitude == 0.0 || prm.rotation_axis.norm() > 1e-9,
                "sinusoid: the rotation axis must not be zero.");
  OITRACK_CHECK(prm.frequency >= 0.0 && prm.rotation_frequency >= 0.0, "sinusoid: frequencies must not be negative.");
  prm_.axis.normalize();
  if (prm_.rotation_axis.norm() > 1e-9) prm_.rotation_axis.normalize();
  prm_.attitude.normalize();
  tr_.add(prm.amplitude, 2.0 * kPi * prm.frequency, prm.phase);
  rot_.add(prm.rotation_amplitude, 2.0 * kPi * prm.rotation_frequency, prm.phase);
}

TruthSample SinusoidTrajectory::at(double t) const {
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

// --- Hand-held -------------------------------------------------------------

HandheldTrajectory::HandheldTrajectory(const HandheldParams& prm, std::uint64_t seed) : prm_(prm) {
  OITRACK_CHECK(prm.f_lo > 0.0 && prm.f_hi >= prm.f_lo, "handheld: the band must satisfy 0 < f_lo <= f_hi.");
  OITRACK_CHECK(prm.components >= 0 && prm.components <= 64, "handheld: components must be in 0..64.");
  prm_.attitude.normalize();
  Rng rng(seed, Stream::Trajectory);
  for (auto& s : pos_) s = SineSum::random_band(rng, prm.components, prm.f_lo, prm.f_hi, prm.position_amplitude, prm.exponent);
  for (auto& s : ang_) s = SineSum::random_band(rng, prm.components, prm.f_lo, prm.f_hi, prm.angle_amplitude, prm.exponent);
}

TruthSample HandheldTrajectory::at(double t) const {
  const Scalar3 env = smooth_ramp(t, prm_.rest_start, prm_.ramp);
  TruthSample r;
  r.t = t;
  r.p = prm_.center;
  for (std::size_t k = 0; k < 3; ++k) {
    const Scalar3 x = env * pos_[k].eval(t);
    r.p[static_cast<Eigen::Index>(k)] += x.x;
    r.v[static_cast<Eigen::Index>(k)] = x.d;
    r.a[static_cast<Eigen::Index>(k)] = x.dd;
  }
  const std::array<Vec3, 3> axes{Vec3::UnitX(), Vec3::UnitY(), Vec3::UnitZ()};
  const std::array<Scalar3, 3> th{env * ang_[0].eval(t), env * ang_[1].eval(t), env * ang_[2].eval(t)};
  chain_attitude(prm_.attitude, axes, th, &r.q, &r.w_body, &r.alpha_body);
  return r;
}

}  // namespace oitrack::sim
