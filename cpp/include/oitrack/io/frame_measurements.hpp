#pragma once
// Decoded frames become measurements here (io → model, never the other way):
// IMU counts to physical units with the rig's scales and the saturation flag,
// a CAMERA frame's occupied slots to a BlobSet (wire-protocol.md, rig-file.md).
#include <cmath>
#include <cstddef>

#include "oitrack/io/frame.hpp"
#include "oitrack/model/measurement.hpp"
#include "oitrack/model/rig.hpp"

namespace oitrack {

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
