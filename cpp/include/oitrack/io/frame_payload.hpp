#pragma once
// The payload layouts of wire-protocol v1 (../shared/spec/wire-protocol.md),
// read: which lengths a type allows, and a CRC-valid frame's fields into a
// Frame. (wire_encoder.hpp writes them; the decoder frames and times them.)
#include <cstddef>
#include <cstdint>
#include <cstring>

#include "oitrack/io/frame.hpp"
#include "oitrack/io/frame_scan.hpp"

namespace oitrack {

/// Whether n payload bytes fit the type (CAMERA: whole blob records for
/// n_cameras cameras); TEXT takes any length, an unknown type is skipped by it.
inline bool payload_fits(std::uint8_t type, std::size_t n, int n_cameras) {
  switch (type) {
    case static_cast<std::uint8_t>(FrameType::Imu): return n == 12;
    case static_cast<std::uint8_t>(FrameType::Resolver): return n == 4;
    case static_cast<std::uint8_t>(FrameType::Camera): {
      const std::size_t rec = kBlobBytes * static_cast<std::size_t>(n_cameras);
      // N = 0 is a multiple too: an exposure with no slots (no blobs).
      return n % rec == 0 && n / kBlobBytes <= kMaxBlobs;
    }
    default: return true;
  }
}

/// A known type's header fields and payload (pl, n bytes, payload_fits) into
/// *f, t not set. The other types' fields are cleared, so a reused Frame never
/// shows stale data.
inline void parse_frame(std::uint8_t type, std::uint16_t seq, std::uint32_t t_us, const std::uint8_t* pl,
                        std::size_t n, int n_cameras, Frame* out) {
  Frame& f = *out;
  f.type = static_cast<FrameType>(type);
  f.raw_type = type;
  f.seq = seq;
  f.t_us = t_us;
  f.imu = ImuPayload{};
  f.camera.cameras = 0;
  f.camera.slots = 0;
  f.resolver_um = 0;
  f.text.length = 0;
  switch (f.type) {
    case FrameType::Imu:
      for (int i = 0; i < 3; ++i) f.imu.gyro[i] = static_cast<std::int16_t>(wire_u16(pl + 2 * i));
      for (int i = 0; i < 3; ++i) f.imu.accel[i] = static_cast<std::int16_t>(wire_u16(pl + 6 + 2 * i));
      break;
    case FrameType::Camera: {
      const std::size_t count = n / kBlobBytes;
      f.camera.cameras = static_cast<std::uint8_t>(n_cameras);
      f.camera.slots = static_cast<std::uint8_t>(count / static_cast<std::size_t>(n_cameras));
      for (std::size_t i = 0; i < count; ++i) {
        const std::uint8_t* b = pl + kBlobBytes * i;
        f.camera.blobs[i] = RawBlob{wire_u16(b), wire_u16(b + 2), b[4]};
      }
      for (std::size_t i = count; i < kMaxBlobs; ++i) f.camera.blobs[i] = RawBlob{};
      break;
    }
    case FrameType::Resolver: f.resolver_um = static_cast<std::int32_t>(wire_u32(pl)); break;
    case FrameType::Text:
      f.text.length = static_cast<std::uint8_t>(n);
      if (n > 0) std::memcpy(f.text.bytes.data(), pl, n);
      break;
  }
}

}  // namespace oitrack
