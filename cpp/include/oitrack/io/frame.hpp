#pragma once
// Decoded wire-protocol frames (../shared/spec/wire-protocol.md). Fixed size,
// no heap: a Frame can be copied through a lock-free queue.
#include <algorithm>
#include <array>
#include <cstddef>
#include <cstdint>

#include "oitrack/model/limits.hpp"

namespace oitrack {

enum class FrameType : std::uint8_t { Imu = 0x01, Camera = 0x02, Resolver = 0x03, Text = 0x04 };

constexpr std::uint8_t kSync0 = 0xA5;
constexpr std::uint8_t kSync1 = 0x5A;
constexpr std::size_t kHeaderSize = 10;  // sync(2) type length seq(2) t_us(4)
constexpr std::size_t kCrcSize = 2;
constexpr std::size_t kMaxPayload = 255;
constexpr std::size_t kMaxFrameSize = kHeaderSize + kMaxPayload + kCrcSize;
constexpr std::size_t kBlobBytes = 5;
static_assert(kMaxBlobs == kMaxPayload / kBlobBytes, "a BlobSet holds exactly one CAMERA frame's records");
constexpr std::uint16_t kEmptySlot = 0xFFFF;
constexpr double kWrapSeconds = 4294.967296;  // 2^32 µs
constexpr double kLatenessWindow = 0.100;     // s, wire-protocol.md

/// One blob record as sent: 1/16-pixel coordinates, x = y = 0xFFFF when empty.
struct RawBlob {
  std::uint16_t x = kEmptySlot;
  std::uint16_t y = kEmptySlot;
  std::uint8_t size = 0;
  bool empty() const { return x == kEmptySlot && y == kEmptySlot; }
  double x_px() const { return x / 16.0; }
  double y_px() const { return y / 16.0; }
};

struct ImuPayload {
  std::array<std::int16_t, 3> gyro{};   // raw counts, body axes
  std::array<std::int16_t, 3> accel{};  // raw counts, body axes
};

/// blobs[c * slots + s] is slot s of camera c.
struct CameraPayload {
  std::uint8_t cameras = 0;
  std::uint8_t slots = 0;
  std::array<RawBlob, kMaxBlobs> blobs{};
  const RawBlob& blob(int cam, int slot) const { return blobs[static_cast<std::size_t>(cam * slots + slot)]; }
  RawBlob& blob(int cam, int slot) { return blobs[static_cast<std::size_t>(cam * slots + slot)]; }
};

struct TextPayload {
  std::uint8_t length = 0;
  std::array<char, kMaxPayload> bytes{};
};

/// A frame that passed sync, length, CRC and payload checks.
struct Frame {
  FrameType type = FrameType::Imu;
  std::uint8_t raw_type = 0x01;  // as on the wire (unknown types are skipped, never emitted)
  std::uint16_t seq = 0;
  std::uint32_t t_us = 0;  // as on the wire
  double t = 0.0;          // host time, s: t_us/1e6 + 4294.967296·wraps + the offset of the last device reset
  std::uint32_t device_epoch = 0;  // device resets seen before this frame (wire-protocol.md)
  ImuPayload imu{};
  CameraPayload camera{};
  std::int32_t resolver_um = 0;
  TextPayload text{};
};

/// dst = src as far as a reader of dst can tell: the header and the part of
/// the payload that src's type uses (an IMU frame is one cache line of the
/// ≈ 620-byte Frame). Other parts of dst keep stale contents, which nothing
/// reads for that type; the frame ring hands frames over with this.
inline void assign_used(Frame& dst, const Frame& src) {
  dst.type = src.type;
  dst.raw_type = src.raw_type;
  dst.seq = src.seq;
  dst.t_us = src.t_us;
  dst.t = src.t;
  dst.device_epoch = src.device_epoch;
  switch (src.type) {
    case FrameType::Imu: dst.imu = src.imu; break;
    case FrameType::Camera: {
      dst.camera.cameras = src.camera.cameras;
      dst.camera.slots = src.camera.slots;
      const std::size_t n = std::min<std::size_t>(kMaxBlobs, std::size_t{src.camera.cameras} * src.camera.slots);
      std::copy_n(src.camera.blobs.begin(), n, dst.camera.blobs.begin());
      break;
    }
    case FrameType::Resolver: dst.resolver_um = src.resolver_um; break;
    case FrameType::Text:
      dst.text.length = src.text.length;
      std::copy_n(src.text.bytes.begin(), src.text.length, dst.text.bytes.begin());
      break;
  }
}

}  // namespace oitrack
