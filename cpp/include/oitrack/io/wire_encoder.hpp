#pragma once
// Wire-protocol v1 encoder (../shared/spec/wire-protocol.md): what the sensor
// unit's firmware sends. Used by the device emulator, the simulator and tests.
// The encode_* functions write into a caller buffer of at least
// kMaxFrameSize bytes and never allocate; the append_* / WireWriter helpers
// grow a std::vector for offline use.
#include <array>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <string_view>
#include <vector>

#include "oitrack/io/crc16.hpp"
#include "oitrack/io/frame.hpp"

namespace oitrack {

namespace wire {
inline void put_u16(std::uint8_t* p, std::uint16_t v) {
  p[0] = static_cast<std::uint8_t>(v & 0xFFu);
  p[1] = static_cast<std::uint8_t>(v >> 8);
}
inline void put_u32(std::uint8_t* p, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) p[i] = static_cast<std::uint8_t>((v >> (8 * i)) & 0xFFu);
}
}  // namespace wire

/// Writes one frame (12 + n bytes) to `out` and returns its size, or 0 when
/// n > kMaxPayload: an oversized payload is a caller bug, and returning 0
/// keeps this usable where exceptions are unwelcome.
inline std::size_t encode_frame(std::uint8_t type, std::uint16_t seq, std::uint32_t t_us, const std::uint8_t* payload,
                                std::size_t n, std::uint8_t* out) {
  if (n > kMaxPayload) return 0;
  out[0] = kSync0;
  out[1] = kSync1;
  out[2] = type;
  out[3] = static_cast<std::uint8_t>(n);
  wire::put_u16(out + 4, seq);
  wire::put_u32(out + 6, t_us);
  // memmove: a caller may have assembled the payload in place at out + 10.
  if (n > 0) std::memmove(out + kHeaderSize, payload, n);
  wire::put_u16(out + kHeaderSize + n, crc16_ccitt(out + 2, kHeaderSize - 2 + n));
  return kHeaderSize + n + kCrcSize;
}

inline std::size_t encode_imu(std::uint16_t seq, std::uint32_t t_us, const ImuPayload& imu, std::uint8_t* out) {
  std::uint8_t* p = out + kHeaderSize;
  for (int i = 0; i < 3; ++i) wire::put_u16(p + 2 * i, static_cast<std::uint16_t>(imu.gyro[i]));
  for (int i = 0; i < 3; ++i) wire::put_u16(p + 6 + 2 * i, static_cast<std::uint16_t>(imu.accel[i]));
  return encode_frame(static_cast<std::uint8_t>(FrameType::Imu), seq, t_us, p, 12, out);
}

/// Sends cameras × slots records in blobs[] order (camera-major). Returns 0
/// when that exceeds one frame's payload.
inline std::size_t encode_camera(std::uint16_t seq, std::uint32_t t_us, const CameraPayload& cam, std::uint8_t* out) {
  const std::size_t count = static_cast<std::size_t>(cam.cameras) * cam.slots;
  if (count > kMaxBlobs) return 0;
  std::uint8_t* p = out + kHeaderSize;
  for (std::size_t i = 0; i < count; ++i) {
    const RawBlob& b = cam.blobs[i];
    wire::put_u16(p + kBlobBytes * i, b.x);
    wire::put_u16(p + kBlobBytes * i + 2, b.y);
    p[kBlobBytes * i + 4] = b.size;
  }
  return encode_frame(static_cast<std::uint8_t>(FrameType::Camera), seq, t_us, p, kBlobBytes * count, out);
}

inline std::size_t encode_resolver(std::uint16_t seq, std::uint32_t t_us, std::int32_t position_um, std::uint8_t* out) {
  std::uint8_t* p = out + kHeaderSize;
  wire::put_u32(p, static_cast<std::uint32_t>(position_um));
  return encode_frame(static_cast<std::uint8_t>(FrameType::Resolver), seq, t_us, p, 4, out);
}

/// Text longer than one payload is cut at a UTF-8 character boundary so the
/// receiver never sees half a character.
inline std::size_t encode_text(std::uint16_t seq, std::uint32_t t_us, std::string_view text, std::uint8_t* out) {
  std::size_t n = text.size();
  if (n > kMaxPayload) {
    n = kMaxPayload;
    while (n > 0 && (static_cast<std::uint8_t>(text[n]) & 0xC0u) == 0x80u) --n;
  }
  return encode_frame(static_cast<std::uint8_t>(FrameType::Text), seq, t_us,
                      reinterpret_cast<const std::uint8_t*>(text.data()), n, out);
}

// --- std::vector appenders (offline: recordings, tests) ---------------------

/// Appends the frame encode(buf) writes into a frame-sized buffer; returns its size.
template <class Encode>
std::size_t append_encoded(std::vector<std::uint8_t>& v, Encode&& encode) {
  std::array<std::uint8_t, kMaxFrameSize> buf;
  const std::size_t k = encode(buf.data());
  v.insert(v.end(), buf.begin(), buf.begin() + static_cast<std::ptrdiff_t>(k));
  return k;
}
inline std::size_t append_frame(std::vector<std::uint8_t>& v, std::uint8_t type, std::uint16_t seq,
                                std::uint32_t t_us, const std::uint8_t* payload, std::size_t n) {
  return append_encoded(v, [&](std::uint8_t* b) { return encode_frame(type, seq, t_us, payload, n, b); });
}
inline std::size_t append_imu(std::vector<std::uint8_t>& v, std::uint16_t seq, std::uint32_t t_us,
                              const ImuPayload& imu) {
  return append_encoded(v, [&](std::uint8_t* b) { return encode_imu(seq, t_us, imu, b); });
}
inline std::size_t append_camera(std::vector<std::uint8_t>& v, std::uint16_t seq, std::uint32_t t_us,
                                 const CameraPayload& cam) {
  return append_encoded(v, [&](std::uint8_t* b) { return encode_camera(seq, t_us, cam, b); });
}
inline std::size_t append_resolver(std::vector<std::uint8_t>& v, std::uint16_t seq, std::uint32_t t_us,
                                   std::int32_t position_um) {
  return append_encoded(v, [&](std::uint8_t* b) { return encode_resolver(seq, t_us, position_um, b); });
}
inline std::size_t append_text(std::vector<std::uint8_t>& v, std::uint16_t seq, std::uint32_t t_us,
                               std::string_view text) {
  return append_encoded(v, [&](std::uint8_t* b) { return encode_text(seq, t_us, text, b); });
}

/// A growing byte stream with the firmware's per-type sequence counters:
/// each call sends the type's current seq and then increments it (wrapping at
/// 65536). Set seq[type] directly to simulate lost frames.
class WireWriter {
 public:
  std::vector<std::uint8_t> bytes;
  std::array<std::uint16_t, 256> seq{};  // indexed by raw type

  void imu(std::uint32_t t_us, const ImuPayload& p) { append_imu(bytes, next(FrameType::Imu), t_us, p); }
  void camera(std::uint32_t t_us, const CameraPayload& p) {
    append_camera(bytes, next(FrameType::Camera), t_us, p);
  }
  void resolver(std::uint32_t t_us, std::int32_t position_um) {
    append_resolver(bytes, next(FrameType::Resolver), t_us, position_um);
  }
  void text(std::uint32_t t_us, std::string_view s) { append_text(bytes, next(FrameType::Text), t_us, s); }
  /// Any type, including ones a v1 reader does not know.
  void raw(std::uint8_t type, std::uint32_t t_us, const std::uint8_t* payload, std::size_t n) {
    append_frame(bytes, type, seq[type]++, t_us, payload, n);
  }

  /// Empties the stream but keeps the counters: the device does not reset
  /// them when the host stops listening.
  void clear() { bytes.clear(); }

 private:
  std::uint16_t next(FrameType t) { return seq[static_cast<std::uint8_t>(t)]++; }
};

}  // namespace oitrack
