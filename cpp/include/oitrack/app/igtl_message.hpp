#pragma once
// The OpenIGTLink TRANSFORM message oitrack-rt sends per pose (igtl.hpp
// serves it): the pose as a 4×4 matrix, and its status as PLUS sends it
// (tracker-cli.md, "Pose status"): header version 2 with metadata
// `TransformStatus` = "OK" for OK and COASTING poses, "INVALID" for INVALID
// ones, and `OitrackStatus` = the exact status ("OK", "COASTING", "INVALID").
//
// Debian's libOpenIGTLink 1.11 packs header version 1 only (no metadata):
// it packs the header fields and the TRANSFORM content, and pack_v2()
// below rebuilds the message as header version 2 around that content:
//
//   offset  size  field (all integers big-endian)
//   0       2     header version = 2
//   2       12    type "TRANSFORM" (NUL-padded)
//   14      20    device name (NUL-padded)
//   34      8     time stamp: u32 seconds, u32 fraction (2^-32 s)
//   42      8     body size = everything after the 58-byte header
//   50      8     CRC-64 (ECMA-182, as the library's crc64) of the body
//   -- body --
//   58      2     extended header size = 12
//   60      2     metadata header size = 2 + 8 * count = 18
//   62      4     metadata size = Σ (key size + value size)
//   66      4     message id (counts up per message)
//   70      48    content: 12 float32, R11 R21 R31 R12 R22 R32 R13 R23 R33
//                 TX TY TZ (columns of the upper 3×4, translation in mm)
//   118     2     metadata header: count = 2
//   120     8     entry 0: u16 key size 15, u16 value encoding 3
//                 (IANA MIBenum 3 = US-ASCII), u32 value size
//   128     8     entry 1: u16 key size 13, u16 encoding 3, u32 value size
//   136     ...   "TransformStatus", its value, "OitrackStatus", its value
//
// Clients that read header version 1 only (old Slicer builds) skip the
// message by its body size, as the protocol requires of them.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>

#include <igtlTransformMessage.h>
#include <igtl_util.h>

#include "oitrack/app/pose_sink.hpp"
#include "oitrack/filter/pose_status.hpp"

namespace oitrack::app {

/// PLUS's TransformStatus for a pose status: a COASTING pose is still usable.
inline const char* transform_status(PoseStatus s) { return s == PoseStatus::Invalid ? "INVALID" : "OK"; }

namespace igtl_message {

constexpr std::size_t kHeaderSize = 58, kExtHeaderSize = 12, kContentSize = 48;
constexpr std::size_t kMaxMessage = 256;

/// Rebuilds a header-version-1 TRANSFORM message (v1, n bytes, as the
/// library packs it) as header version 2 with the status metadata (the
/// layout is in the header comment) into out (kMaxMessage bytes). Returns
/// its size, 0 if v1 is not a 58 + 48-byte TRANSFORM.
inline std::size_t pack_v2(const std::uint8_t* v1, std::size_t n, PoseStatus st, std::uint32_t message_id,
                           std::uint8_t* out) {
  if (n != kHeaderSize + kContentSize) return 0;
  static const char k0[] = "TransformStatus", k1[] = "OitrackStatus";
  const char* v0 = transform_status(st);
  const char* vv1 = to_string(st);
  const std::size_t k0n = sizeof k0 - 1, k1n = sizeof k1 - 1, v0n = std::strlen(v0), v1n = std::strlen(vv1);
  const std::size_t meta_header = 2 + 8 * 2, meta = k0n + v0n + k1n + v1n;
  const std::size_t body = kExtHeaderSize + kContentSize + meta_header + meta;
  if (kHeaderSize + body > kMaxMessage) return 0;
  std::uint8_t* w = out;
  auto be = [&w](std::uint64_t v, int bytes) {
    for (int i = bytes - 1; i >= 0; --i) *w++ = static_cast<std::uint8_t>(v >> (8 * i));
  };
  auto put = [&w](const void* p, std::size_t k) {
    std::memcpy(w, p, k);
    w += k;
  };
  be(2, 2);                // header version
  put(v1 + 2, 12 + 20 + 8);  // type, device name, time stamp: as the library packed them
  be(body, 8);
  w += 8;                  // CRC: below, once the body is there
  std::uint8_t* const body_start = w;
  be(kExtHeaderSize, 2);
  be(meta_header, 2);
  be(meta, 4);
  be(message_id, 4);
  put(v1 + kHeaderSize, kContentSize);
  be(2, 2);
  be(k0n, 2);
  be(3, 2);  // US-ASCII
  be(v0n, 4);
  be(k1n, 2);
  be(3, 2);
  be(v1n, 4);
  put(k0, k0n);
  put(v0, v0n);
  put(k1, k1n);
  put(vv1, v1n);
  const igtl_uint64 crc = crc64(body_start, static_cast<igtl_uint64>(body), 0ULL);
  w = out + 50;
  be(crc, 8);
  return kHeaderSize + body;
}

/// Packs a pose the way it goes on the wire (exposed for tests).
inline void to_matrix(const PoseRecord& pose, igtl::Matrix4x4& m) {
  const double x = pose.q[0], y = pose.q[1], z = pose.q[2], w = pose.q[3];
  const double n = std::sqrt(x * x + y * y + z * z + w * w);
  const double a = x / n, b = y / n, c = z / n, d = w / n;
  const double R[3][3] = {{1 - 2 * (b * b + c * c), 2 * (a * b - c * d), 2 * (a * c + b * d)},
                          {2 * (a * b + c * d), 1 - 2 * (a * a + c * c), 2 * (b * c - a * d)},
                          {2 * (a * c - b * d), 2 * (b * c + a * d), 1 - 2 * (a * a + b * b)}};
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) m[i][j] = static_cast<float>(R[i][j]);
    m[i][3] = static_cast<float>(pose.p[i] * 1000.0);  // metres → millimetres
  }
  m[3][0] = m[3][1] = m[3][2] = 0.0f;
  m[3][3] = 1.0f;
}

}  // namespace igtl_message
}  // namespace oitrack::app
