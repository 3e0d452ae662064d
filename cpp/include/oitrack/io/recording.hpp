#pragma once
// A whole recording as measurements, for the offline calibrations (sensor unit,
// gravity): the IMU samples and the camera frames of a wire stream, each in
// time order, within a window of device time. Frames the decoder drops stay
// dropped. (Replay and oitrack-rt feed the tracker frame by frame instead.)
#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "oitrack/io/frame_measurements.hpp"
#include "oitrack/io/wire_decoder.hpp"
#include "oitrack/model/measurement.hpp"
#include "oitrack/model/rig.hpp"

namespace oitrack {

struct RecordedMeasurements {
  std::vector<ImuSample> imu;    // strictly increasing t
  std::vector<BlobSet> frames;   // by exposure time, exact repeats removed
};

/// The measurements of a stream within [t0, t1] (device seconds; NaN: open).
inline RecordedMeasurements read_measurements(const Rig& rig, const std::uint8_t* bytes, std::size_t n, double t0,
                                              double t1) {
  RecordedMeasurements d;
  d.imu.reserve(n / 24 + 1);
  Decoder dec(rig.n_cameras());
  const auto in_window = [&](double t) { return !(t < t0) && !(t > t1); };
  auto on_frame = [&](const Frame& f) {
    if (!in_window(f.t)) return;
    if (f.type == FrameType::Imu) {
      // Late or repeated IMU frames would break the calibrations' time order.
      if (d.imu.empty() || f.t > d.imu.back().t) d.imu.push_back(to_imu_sample(f, rig.imu));
    } else if (f.type == FrameType::Camera) {
      d.frames.push_back(to_blob_set(f));
    }
  };
  dec.feed(bytes, n, on_frame);
  dec.finish(on_frame);
  // CAMERA frames arrive after later IMU frames.
  std::stable_sort(d.frames.begin(), d.frames.end(), [](const BlobSet& a, const BlobSet& b) { return a.t < b.t; });
  d.frames.erase(std::unique(d.frames.begin(), d.frames.end(), [](const BlobSet& a, const BlobSet& b) { return a.t == b.t; }),
                 d.frames.end());
  return d;
}

}  // namespace oitrack
