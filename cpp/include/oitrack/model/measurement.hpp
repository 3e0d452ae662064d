#pragma once
// Measurements in physical units, as the estimator sees them. Fixed size.
#include <array>
#include <cmath>
#include <cstdint>

#include "oitrack/io/frame.hpp"
#include "oitrack/model/geometry.hpp"
#include "oitrack/model/rig.hpp"

namespace oitrack {

constexpr int kMaxCameras = 8;
constexpr int kMaxMarkers = 16;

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

inline ImuSample to_imu_sample(const Frame& f, const ImuSpec& spec) {
  ImuSample s;
  s.t = f.t;
  for (int k = 0; k < 3; ++k) {
    s.gyro[k] = f.imu.gyro[static_cast<std::size_t>(k)] * spec.gyro_scale;
    s.accel[k] = f.imu.accel[static_cast<std::size_t>(k)] * spec.accel_scale;
    if (std::abs(static_cast<double>(f.imu.gyro[static_cast<std::size_t>(k)])) >= spec.gyro_range ||
        std::abs(static_cast<double>(f.imu.accel[static_cast<std::size_t>(k)])) >= spec.accel_range)
      s.saturated = true;
  }
  return s;
}

inline BlobSet to_blob_set(const Frame& f) {
  BlobSet b;
  b.t = f.t;
  for (int c = 0; c < f.camera.cameras; ++c)
    for (int s = 0; s < f.camera.slots; ++s) {
      const RawBlob& r = f.camera.blob(c, s);
      if (!r.empty()) b.push(c, Vec2(r.x_px(), r.y_px()), r.size);
    }
  return b;
}

}  // namespace oitrack
