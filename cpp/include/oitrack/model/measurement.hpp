#pragma once
// Measurements in physical units, as the estimator sees them. Fixed size.
#include <array>
#include <cmath>
#include <cstdint>

#include "oitrack/model/geometry.hpp"
#include "oitrack/model/limits.hpp"

namespace oitrack {

/// u = [a_m, ω_m] of the model (9)–(13): specific force and angular rate in B.
struct ImuSample {
  double t = 0.0;  // s, unwrapped device time
  Vec3 gyro = Vec3::Zero();   // rad/s
  Vec3 accel = Vec3::Zero();  // m/s²
  bool saturated = false;     // a raw count at the sensor's range (the value is a bound, not a reading)
  bool shock = false;         // the specific force jumped faster than a hand-held tool moves (an impact)
};

/// One unlabeled blob in one camera (distorted pixel coordinates as measured).
struct Blob {
  int camera = 0;
  Vec2 px = Vec2::Zero();
  int size = 0;
};

/// One exposure of all cameras: blobs of unknown identity.
struct BlobSet {
  double t = 0.0;
  int n = 0;
  std::array<Blob, kMaxBlobs> blobs{};
  void push(int camera, const Vec2& px, int size = 0) {
    if (n < static_cast<int>(kMaxBlobs)) blobs[static_cast<std::size_t>(n++)] = Blob{camera, px, size};
  }
};

/// A blob associated with a marker: y_i (or y_{i+l}) of (16).
struct MarkerObs {
  int marker = 0;
  int camera = 0;
  Vec2 px = Vec2::Zero();
};

}  // namespace oitrack
