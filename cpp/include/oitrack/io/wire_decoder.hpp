#pragma once
// Incremental wire-protocol v1 reader (../shared/spec/wire-protocol.md).
//
// Bytes may arrive in any chunking; the decoder keeps at most one frame's
// worth of unparsed bytes in a fixed buffer and never allocates while
// decoding, so it can sit on the serial-read thread of the real-time tracker.
//
// Accounting: every fed byte ends up either in a CRC-valid frame (emitted,
// unknown-type, or late-dropped) or in garbage_bytes (including the first
// sync byte of every discarded candidate), or is still pending until finish().
//
// Timestamps: IMU, CAMERA and RESOLVER share one device clock. The decoder
// keeps the newest time seen (raw and unwrapped) and places each frame by the
// signed 32-bit difference d = int32(t_us - newest_raw):
//   * d > 0: the frame is newer (crossing a wrap when the raw value went
//     backwards by more than 2^31 µs) and becomes the newest;
//   * -100 ms <= d <= 0: accepted where it falls, e.g. a CAMERA frame read out
//     after later IMU frames, even when it lies before a wrap they are after;
//   * d < -100 ms: late_dropped.
// The frame's time is t = t_us/1e6 + 4294.967296·epoch, epoch = floor(its
// unwrapped µs / 2^32). The first timed frame anchors epoch 0, so a late
// frame from before that first frame's wrap gets epoch -1: t is then
// negative, but continuous.
// TEXT frames get a time by the same rule but are never dropped and never
// move or anchor the clock (a boot banner may carry a stale t_us).
// kResyncAfterLate consecutive late frames re-anchor the clock on the latest
// one (counted in clock_resyncs): a device reset restarts t_us, and the
// plain rule would otherwise drop everything for up to 35 min.
#include <algorithm>
#include <array>
#include <bitset>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

#include "oitrack/error.hpp"
#include "oitrack/io/crc16.hpp"
#include "oitrack/io/frame.hpp"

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
  std::uint64_t wraps = 0;          // device clock wrap-arounds seen
  std::uint64_t garbage_bytes = 0;  // skipped while searching for sync
  std::uint64_t truncated = 0;      // partial frame at end of input
  // Clock re-anchored after Decoder::kResyncAfterLate consecutive late
  // frames (see wire_decoder.hpp's header comment).
  std::uint64_t clock_resyncs = 0;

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
    if (clock_resyncs > 0) s += "; clock resyncs " + u(clock_resyncs);
    return s;
  }
};

class Decoder {
 public:
  static constexpr std::size_t kBufferSize = 2 * kMaxFrameSize;
  static constexpr std::int64_t kLatenessUs = 100000;  // kLatenessWindow in µs
  static constexpr std::uint64_t kResyncAfterLate = 256;

  /// n_cameras from the rig: it fixes how a CAMERA payload splits into slots.
  explicit Decoder(int n_cameras) : n_cameras_(n_cameras) {
    if (n_cameras < 1 || static_cast<std::size_t>(n_cameras) > kMaxBlobs)
      throw Error("Decoder: the number of cameras must be between 1 and " + std::to_string(kMaxBlobs) + ", not " +
                  std::to_string(n_cameras) + ".");
  }

  /// Calls on_frame(const Frame&) for each good frame, in stream order. The
  /// Frame reference is only valid during the call.
  template <class F>
  void feed(const std::uint8_t* data, std::size_t n, F&& on_frame) {
    while (n > 0) {
      compact();
      const std::size_t k = std::min(n, kBufferSize - tail_);
      std::memcpy(buf_.data() + tail_, data, k);
      tail_ += k;
      data += k;
      n -= k;
      stats_.bytes += k;
      process(false, on_frame);
    }
  }

  /// End of input: frames hidden behind a partial one (a false sync whose
  /// length runs past the end) are still emitted; the partial one is counted
  /// as truncated. The clock and seq state are kept; reset() starts afresh.
  template <class F>
  void finish(F&& on_frame) {
    truncated_seen_ = false;
    process(true, on_frame);
    if (truncated_seen_) ++stats_.truncated;
    head_ = tail_ = 0;
  }
  /// Same, but any frames left in the tail are counted and not delivered.
  void finish() {
    finish([](const Frame&) {});
  }

  const DecoderStats& stats() const { return stats_; }
  int n_cameras() const { return n_cameras_; }

  void reset() {
    head_ = tail_ = 0;
    stats_ = DecoderStats{};
    have_seq_.reset();
    have_clock_ = false;
    late_run_ = 0;
  }

 private:
  static std::uint16_t get_u16(const std::uint8_t* p) {
    return static_cast<std::uint16_t>(p[0] | (static_cast<unsigned>(p[1]) << 8));
  }
  static std::uint32_t get_u32(const std::uint8_t* p) {
    return static_cast<std::uint32_t>(p[0]) | (static_cast<std::uint32_t>(p[1]) << 8) |
           (static_cast<std::uint32_t>(p[2]) << 16) | (static_cast<std::uint32_t>(p[3]) << 24);
  }
  static std::int64_t floor_div_2_32(std::int64_t v) {
    return v >= 0 ? (v >> 32) : -((-v + 0xFFFFFFFFll) >> 32);
  }

  void compact() {
    if (head_ == tail_) {
      head_ = tail_ = 0;
    } else if (tail_ == kBufferSize) {
      // process() leaves less than one frame pending, so this frees room.
      std::memmove(buf_.data(), buf_.data() + head_, tail_ - head_);
      tail_ -= head_;
      head_ = 0;
    }
  }

  void skip_garbage(std::size_t k) {
    head_ += k;
    stats_.garbage_bytes += k;
  }

  // Parses everything complete in the buffer. at_end: an incomplete candidate
  // is given up (one byte skipped) instead of waited for.
  template <class F>
  void process(bool at_end, F& on_frame) {
    while (head_ < tail_) {
      const std::uint8_t* p = buf_.data() + head_;
      const std::size_t avail = tail_ - head_;
      if (p[0] != kSync0) {
        const void* q = std::memchr(p + 1, kSync0, avail - 1);
        skip_garbage(q ? static_cast<std::size_t>(static_cast<const std::uint8_t*>(q) - p) : avail);
        continue;
      }
      if (avail >= 2 && p[1] != kSync1) {
        skip_garbage(1);
        continue;
      }
      const std::size_t total = avail >= 4 ? kHeaderSize + p[3] + kCrcSize : kMaxFrameSize + 1;
      if (avail < total) {
        if (!at_end) return;
        if (avail >= 2) truncated_seen_ = true;
        skip_garbage(1);
        continue;
      }
      const std::size_t n = p[3];
      if (crc16_ccitt(p + 2, kHeaderSize - 2 + n) != get_u16(p + kHeaderSize + n)) {
        ++stats_.crc_errors;
        skip_garbage(1);
        continue;
      }
      if (!payload_ok(p[2], n)) {
        ++stats_.malformed;
        skip_garbage(1);
        continue;
      }
      head_ += total;  // before the callback, which may throw
      accept(p, n, on_frame);
    }
  }

  bool payload_ok(std::uint8_t type, std::size_t n) const {
    switch (type) {
      case static_cast<std::uint8_t>(FrameType::Imu): return n == 12;
      case static_cast<std::uint8_t>(FrameType::Resolver): return n == 4;
      case static_cast<std::uint8_t>(FrameType::Camera): {
        const std::size_t rec = kBlobBytes * static_cast<std::size_t>(n_cameras_);
        return n > 0 && n % rec == 0 && n / kBlobBytes <= kMaxBlobs;
      }
      default: return true;  // TEXT: any length; unknown: skipped by length
    }
  }

  static std::uint64_t& by_type(FrameCounts& c, std::uint8_t type) {
    switch (type) {
      case static_cast<std::uint8_t>(FrameType::Imu): return c.imu;
      case static_cast<std::uint8_t>(FrameType::Camera): return c.camera;
      case static_cast<std::uint8_t>(FrameType::Resolver): return c.resolver;
      case static_cast<std::uint8_t>(FrameType::Text): return c.text;
      default: return c.unknown;
    }
  }

  void count_seq(std::uint8_t type, std::uint16_t seq) {
    if (have_seq_[type]) {
      // A repeated seq is a duplicate, not 65535 lost frames.
      const std::uint16_t gap = static_cast<std::uint16_t>(seq - last_seq_[type] - 1u);
      if (seq != last_seq_[type]) {
        stats_.lost += gap;
        by_type(stats_.lost_by_type, type) += gap;
      }
    }
    have_seq_[type] = true;
    last_seq_[type] = seq;
  }

  void anchor(std::uint32_t raw, std::int64_t ext) {
    late_run_ = 0;
    newest_raw_ = raw;
    newest_ext_ = ext;
    const std::int64_t e = floor_div_2_32(ext);
    if (e > 0 && static_cast<std::uint64_t>(e) > stats_.wraps) stats_.wraps = static_cast<std::uint64_t>(e);
  }

  // Places raw on the common clock (see the file comment). Returns false for
  // a late frame when `check` is set.
  bool place_time(std::uint32_t raw, bool check, double* t) {
    if (!have_clock_) {
      if (!check) {
        *t = static_cast<double>(raw) / 1e6;
        return true;
      }
      have_clock_ = true;
      anchor(raw, raw);
    }
    std::int64_t d = static_cast<std::int64_t>(static_cast<std::uint32_t>(raw - newest_raw_));
    if (d >= (std::int64_t{1} << 31)) d -= std::int64_t{1} << 32;
    const std::int64_t ext = newest_ext_ + d;
    if (check) {
      if (d < -kLatenessUs) {
        if (++late_run_ < kResyncAfterLate) return false;
        ++stats_.clock_resyncs;
        anchor(raw, ext);
      } else {
        late_run_ = 0;
        if (d > 0) anchor(raw, ext);
      }
    }
    *t = static_cast<double>(raw) / 1e6 + kWrapSeconds * static_cast<double>(floor_div_2_32(ext));
    return true;
  }

  template <class F>
  void accept(const std::uint8_t* p, std::size_t n, F& on_frame) {
    const std::uint8_t type = p[2];
    const std::uint16_t seq = get_u16(p + 4);
    const std::uint32_t t_us = get_u32(p + 6);
    const std::uint8_t* pl = p + kHeaderSize;
    count_seq(type, seq);
    if (type < 0x01 || type > 0x04) {
      ++stats_.frames_by_type.unknown;
      return;
    }
    const bool is_text = type == static_cast<std::uint8_t>(FrameType::Text);
    Frame& f = frame_;
    if (!place_time(t_us, !is_text, &f.t)) {
      ++stats_.late_dropped;
      return;
    }
    f.type = static_cast<FrameType>(type);
    f.raw_type = type;
    f.seq = seq;
    f.t_us = t_us;
    // Clear the other types' fields so a reused Frame never shows stale data.
    f.imu = ImuPayload{};
    f.camera.cameras = 0;
    f.camera.slots = 0;
    f.resolver_um = 0;
    f.text.length = 0;
    switch (f.type) {
      case FrameType::Imu:
        for (int i = 0; i < 3; ++i) f.imu.gyro[i] = static_cast<std::int16_t>(get_u16(pl + 2 * i));
        for (int i = 0; i < 3; ++i) f.imu.accel[i] = static_cast<std::int16_t>(get_u16(pl + 6 + 2 * i));
        ++stats_.frames_by_type.imu;
        break;
      case FrameType::Camera: {
        const std::size_t count = n / kBlobBytes;
        f.camera.cameras = static_cast<std::uint8_t>(n_cameras_);
        f.camera.slots = static_cast<std::uint8_t>(count / static_cast<std::size_t>(n_cameras_));
        for (std::size_t i = 0; i < count; ++i) {
          const std::uint8_t* b = pl + kBlobBytes * i;
          f.camera.blobs[i] = RawBlob{get_u16(b), get_u16(b + 2), b[4]};
        }
        for (std::size_t i = count; i < kMaxBlobs; ++i) f.camera.blobs[i] = RawBlob{};
        ++stats_.frames_by_type.camera;
        break;
      }
      case FrameType::Resolver:
        f.resolver_um = static_cast<std::int32_t>(get_u32(pl));
        ++stats_.frames_by_type.resolver;
        break;
      case FrameType::Text:
        f.text.length = static_cast<std::uint8_t>(n);
        if (n > 0) std::memcpy(f.text.bytes.data(), pl, n);
        ++stats_.frames_by_type.text;
        break;
    }
    on_frame(static_cast<const Frame&>(f));
  }

  int n_cameras_;
  std::array<std::uint8_t, kBufferSize> buf_{};
  std::size_t head_ = 0;  // unparsed bytes are buf_[head_, tail_)
  std::size_t tail_ = 0;
  DecoderStats stats_;
  std::array<std::uint16_t, 256> last_seq_{};
  std::bitset<256> have_seq_;
  bool have_clock_ = false;
  std::uint32_t newest_raw_ = 0;
  std::int64_t newest_ext_ = 0;  // unwrapped µs of the newest frame
  std::uint64_t late_run_ = 0;   // consecutive late frames
  bool truncated_seen_ = false;
  Frame frame_{};
};

/// Offline: decodes a whole recording (finish() included).
inline std::vector<Frame> decode_all(const std::uint8_t* data, std::size_t n, int n_cameras,
                                     DecoderStats* stats = nullptr) {
  Decoder dec(n_cameras);
  std::vector<Frame> out;
  out.reserve(n / 24 + 1);
  auto push = [&out](const Frame& f) { out.push_back(f); };
  dec.feed(data, n, push);
  dec.finish(push);
  if (stats) *stats = dec.stats();
  return out;
}

}  // namespace oitrack
