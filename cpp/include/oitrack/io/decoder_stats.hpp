#pragma once
// The wire decoder's counters (wire_decoder.hpp): what arrived, what was lost,
// damaged or late, by frame type.
#include <cstdint>
#include <string>

namespace oitrack {

/// Per-category counters. "unknown" lumps all types a v1 reader does not know.
struct FrameCounts {
  std::uint64_t imu = 0;
  std::uint64_t camera = 0;
  std::uint64_t resolver = 0;
  std::uint64_t text = 0;
  std::uint64_t unknown = 0;
  std::uint64_t total() const { return imu + camera + resolver + text + unknown; }
};

struct DecoderStats {
  std::uint64_t bytes = 0;      // fed
  FrameCounts frames_by_type;   // emitted (unknown: skipped by length)
  std::uint64_t crc_errors = 0;
  std::uint64_t malformed = 0;  // CRC fine, length wrong for the type
  // Sequence gaps: frames that never arrived intact, including the ones lost
  // to CRC errors or malformed payloads. Late-dropped frames did arrive and
  // are not in here.
  std::uint64_t lost = 0;
  FrameCounts lost_by_type;
  std::uint64_t late_dropped = 0;
  // Dropped for a timestamp far ahead of its type's timeline that the type's
  // next frame did not follow (a bad stamp; wire_decoder.hpp).
  std::uint64_t time_outliers = 0;
  std::uint64_t wraps = 0;          // device clock wrap-arounds seen
  std::uint64_t garbage_bytes = 0;  // skipped while searching for sync
  std::uint64_t truncated = 0;      // partial frame at end of input
  // Device resets recognised (boot banner or a persistent backwards jump;
  // see wire_decoder.hpp's header comment).
  std::uint64_t device_resets = 0;

  /// One line for a log or the tracker's stderr summary.
  std::string summary() const {
    auto u = [](std::uint64_t v) { return std::to_string(v); };
    std::string s;
    s.reserve(320);
    s += "frames: imu " + u(frames_by_type.imu) + ", camera " + u(frames_by_type.camera) + ", resolver " +
         u(frames_by_type.resolver) + ", text " + u(frames_by_type.text) + ", unknown " + u(frames_by_type.unknown);
    s += "; lost " + u(lost) + " (imu " + u(lost_by_type.imu) + ", camera " + u(lost_by_type.camera) + ", resolver " +
         u(lost_by_type.resolver) + ", text " + u(lost_by_type.text) + ", unknown " + u(lost_by_type.unknown) + ")";
    s += "; crc errors " + u(crc_errors) + "; malformed " + u(malformed) + "; late dropped " + u(late_dropped) +
         "; truncated " + u(truncated) + "; garbage " + u(garbage_bytes) + " B of " + u(bytes) + " B";
    s += "; clock wraps " + u(wraps);
    if (time_outliers > 0) s += "; time outliers " + u(time_outliers);
    if (device_resets > 0) s += "; device resets " + u(device_resets);
    return s;
  }
};

}  // namespace oitrack
