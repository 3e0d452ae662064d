#pragma once
// The one rest criterion, for the tracker's start when the rig has no
// gravity (filter/tracker.hpp) and for `oitrack calibrate gravity`
// (calibration/gravity.hpp). At rest the model (9)–(13) gives v̇ = 0, so the
// IMU reads its noise about a constant: a window of samples is at rest when
// every axis of the gyro and of the accelerometer scatters by at most its
// limit (a multiple of the sensor's per-sample noise, the caller's choice),
// and the mean specific force has the norm of gravity. The callers add that
// the optical poses seen in the window agree.
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <vector>

#include "oitrack/model/geometry.hpp"
#include "oitrack/model/measurement.hpp"

namespace oitrack {

struct RestLimits {
  double gyro_std = 0.0;   // rad/s, the largest per-axis standard deviation allowed
  double accel_std = 0.0;  // m/s²
  double min_norm = 9.0, max_norm = 10.6;  // m/s², |mean specific force| (rig-file.md's plausible gravity)

  /// The gyro, the accelerometer, or both scatter no more than their limit on every axis.
  bool gyro_still(const Vec3& std_axes) const { return std_axes.maxCoeff() <= gyro_std; }
  bool accel_still(const Vec3& std_axes) const { return std_axes.maxCoeff() <= accel_std; }
  bool still(const Vec3& gyro_std_axes, const Vec3& accel_std_axes) const {
    return gyro_still(gyro_std_axes) && accel_still(accel_std_axes);
  }
  /// The mean specific force (bias removed where known) is gravity's.
  bool gravity_like(const Vec3& mean_accel) const {
    const double n = mean_accel.norm();
    return n >= min_norm && n <= max_norm;
  }
};

/// Mean and per-axis standard deviation of a set of IMU samples, kept as
/// running sums; a ring of the samples (preallocated) lets the oldest go.
class RestWindow {
 public:
  /// Capacity in samples (start-up only: it allocates).
  void reserve(std::size_t capacity) {
    ring_.assign(std::max<std::size_t>(capacity, 3), ImuSample{});
    clear();
  }
  void clear() {
    head_ = n_ = 0;
    sg_ = sg2_ = sa_ = sa2_ = Vec3::Zero();
  }
  /// Adds u and lets the oldest samples go while the rest still span
  /// duration_s (the window stays just over it); a full ring drops the oldest.
  void push(const ImuSample& u, double duration_s) {
    if (ring_.empty()) return;  // not reserved: never at rest
    if (n_ == static_cast<int>(ring_.size())) pop();
    ring_[index(n_++)] = u;
    sg_ += u.gyro;
    sg2_ += u.gyro.cwiseAbs2();
    sa_ += u.accel;
    sa2_ += u.accel.cwiseAbs2();
    while (n_ > 2 && u.t - ring_[index(1)].t >= duration_s) pop();
  }

  int size() const { return n_; }
  /// Time of the oldest and the newest sample (size() > 0).
  double t0() const { return ring_[index(0)].t; }
  double t1() const { return ring_[index(n_ - 1)].t; }
  Vec3 mean_gyro() const { return sg_ / n(); }
  Vec3 mean_accel() const { return sa_ / n(); }
  Vec3 std_gyro() const { return axis_std(sg_, sg2_); }
  Vec3 std_accel() const { return axis_std(sa_, sa2_); }

 private:
  double n() const { return static_cast<double>(std::max(n_, 1)); }
  Vec3 axis_std(const Vec3& s, const Vec3& s2) const {
    const Vec3 m = s / n();
    return (s2 / n() - m.cwiseAbs2()).cwiseMax(0.0).cwiseSqrt();
  }
  std::size_t index(int i) const { return static_cast<std::size_t>((head_ + i) % static_cast<int>(ring_.size())); }
  void pop() {
    const ImuSample& o = ring_[index(0)];
    sg_ -= o.gyro;
    sg2_ -= o.gyro.cwiseAbs2();
    sa_ -= o.accel;
    sa2_ -= o.accel.cwiseAbs2();
    head_ = (head_ + 1) % static_cast<int>(ring_.size());
    --n_;
  }
  std::vector<ImuSample> ring_;
  int head_ = 0, n_ = 0;
  Vec3 sg_ = Vec3::Zero(), sg2_ = Vec3::Zero(), sa_ = Vec3::Zero(), sa2_ = Vec3::Zero();
};

}  // namespace oitrack
