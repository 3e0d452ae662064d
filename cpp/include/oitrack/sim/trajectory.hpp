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
//   Sampled     timestamped poses (BROAD): sampled_trajectory.hpp
//
// The parametric motions' bodies are in cpp/src/sim/trajectory.cpp.
#include <array>
#include <cmath>
#include <cstdint>
#include <memory>
#include <vector>

#include "oitrack/model/geometry.hpp"
#include "oitrack/sim/motion_primitives.hpp"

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

/// Body → C of a sensor unit whose face (body +z, where the markers sit)
/// looks back at the cameras, body x along camera x and body y up (−y_C):
/// a half turn about x.
inline Quat facing_cameras() { return Quat(0.0, 1.0, 0.0, 0.0); }

// --- Static ----------------------------------------------------------------

struct StaticParams {
  Vec3 p = Vec3(-0.05, 0.0, 0.9);
  Quat q = facing_cameras();
};

class StaticTrajectory : public Trajectory {
 public:
  explicit StaticTrajectory(const StaticParams& prm);
  TruthSample at(double t) const override;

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
  /// Strokes drawn from `seed` until `duration` (+1 s) is covered; throws
  /// Error for invalid parameters.
  RailTrajectory(const RailParams& prm, double duration, std::uint64_t seed);

  /// Carriage position along the rail (what the resolver measures), m, with
  /// its derivatives; jerk in *jerk if given.
  Scalar3 carriage(double t, double* jerk = nullptr) const;
  TruthSample at(double t) const override;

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
  explicit SinusoidTrajectory(const SinusoidParams& prm);
  TruthSample at(double t) const override;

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
  HandheldTrajectory(const HandheldParams& prm, std::uint64_t seed);
  TruthSample at(double t) const override;

 private:
  HandheldParams prm_;
  std::array<SineSum, 3> pos_, ang_;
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

}  // namespace oitrack::sim
