#pragma once
// The wire protocol's framing (wire-protocol.md): sync, length, CRC. One rule
// for the streaming Decoder (wire_decoder.hpp), which adds the payload and
// clock checks, and for scanning a whole recording into frame spans (the
// device emulator's and the MCAP writer's raw chunks, through the bindings).
// After a bad candidate the search resumes at its second byte.
#include <cstddef>
#include <cstdint>
#include <cstring>

#include "oitrack/io/crc16.hpp"
#include "oitrack/io/frame.hpp"

namespace oitrack {

inline std::uint16_t wire_u16(const std::uint8_t* p) {
  return static_cast<std::uint16_t>(p[0] | (static_cast<unsigned>(p[1]) << 8));
}
inline std::uint32_t wire_u32(const std::uint8_t* p) {
  return static_cast<std::uint32_t>(p[0]) | (static_cast<std::uint32_t>(p[1]) << 8) |
         (static_cast<std::uint32_t>(p[2]) << 16) | (static_cast<std::uint32_t>(p[3]) << 24);
}

/// What `avail` bytes starting with kSync0 at p begin with.
enum class Candidate : std::uint8_t {
  NotSync,     // the second sync byte is wrong
  Incomplete,  // too few bytes for the header or the length it gives
  BadCrc,      // complete, but the CRC does not match
  Frame,       // a CRC-valid frame of *total bytes
};

inline Candidate frame_candidate(const std::uint8_t* p, std::size_t avail, std::size_t* total) {
  if (avail >= 2 && p[1] != kSync1) return Candidate::NotSync;
  *total = avail >= 4 ? kHeaderSize + p[3] + kCrcSize : kMaxFrameSize + 1;
  if (avail < *total) return Candidate::Incomplete;
  const std::size_t n = p[3];
  if (crc16_ccitt(p + 2, kHeaderSize - 2 + n) != wire_u16(p + kHeaderSize + n)) return Candidate::BadCrc;
  return Candidate::Frame;
}

/// A CRC-valid frame in a buffer: bytes [start, end) and its header fields.
struct FrameSpan {
  std::size_t start = 0, end = 0;
  std::uint8_t type = 0;
  std::uint16_t seq = 0;
  std::uint32_t t_us = 0;
};

/// Calls on_span(const FrameSpan&) for every CRC-valid frame of a complete
/// buffer, in order (whatever its type or payload).
template <class F>
void scan_frames(const std::uint8_t* data, std::size_t n, F&& on_span) {
  std::size_t pos = 0;
  while (pos < n) {
    const void* q = std::memchr(data + pos, kSync0, n - pos);
    if (!q) return;
    pos = static_cast<std::size_t>(static_cast<const std::uint8_t*>(q) - data);
    std::size_t total = 0;
    if (frame_candidate(data + pos, n - pos, &total) != Candidate::Frame) {
      ++pos;
      continue;
    }
    const std::uint8_t* p = data + pos;
    on_span(FrameSpan{pos, pos + total, p[2], wire_u16(p + 4), wire_u32(p + 6)});
    pos += total;
  }
}

}  // namespace oitrack
