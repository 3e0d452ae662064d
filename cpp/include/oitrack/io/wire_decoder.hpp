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
// A forward jump beyond the lateness window (d > 100 ms) waits for the next
// frame of its type: if that one follows it, the jump is taken (a gap in the
// data, or the clock jumped); if it continues the old timeline, the jumped
// frame was a bad stamp and is dropped (time_outliers). Frames of other types
// that fit the old timeline meanwhile pass as usual. A jump is held at most
// kJumpHold frames, and only when it happens.
// The frame's time is t = t_us/1e6 + 4294.967296·epoch, epoch = floor(its
// unwrapped µs / 2^32). The first timed frame anchors epoch 0, so a late
// frame from before that first frame's wrap gets epoch -1: t is then
// negative, but continuous.
// TEXT frames get a time by the same rule but are never dropped and never
// move or anchor the clock.
//
// Device reset (wire-protocol.md): the device clock and every seq restart
// near 0. Three signs are taken for it:
//   * the boot banner: a TEXT frame with seq 0 more than 100 ms behind the
//     newest time, or stamped in the first kBootUs of a clock and more than
//     10 ms behind or 100 ms ahead of the newest time (a reset after more
//     than 2^31 µs of uptime looks like a forward jump on the wire; a boot
//     loop resets within the lateness window);
//   * a held forward jump whose frames are stamped in the first kBootUs of a
//     clock with every type's seq restarted below kRestartSeq;
//   * a persistent joint backwards jump: kResetRun consecutive timed frames,
//     each more than 100 ms behind the newest time, consistent among
//     themselves, at least half of them IMU. They are held (not dropped)
//     until the run is confirmed or broken.
// Then the per-type seq state is forgotten (a restart is no loss), the next
// timed frame (or the run's first) anchors the new clock, and host time =
// device time + an offset chosen so that the new clock starts 101 ms after
// the newest frame so far: no output time repeats or goes back, and frames of
// the new clock that are up to 100 ms late still land after the old ones.
// Frame::device_epoch counts the resets, so the tracker can re-initialise.
#include <algorithm>
#include <array>
#include <bitset>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

#include "oitrack/error.hpp"
#include "oitrack/io/crc16.hpp"
#include "oitrack/io/decoder_stats.hpp"
#include "oitrack/io/frame.hpp"
#include "oitrack/io/frame_payload.hpp"
#include "oitrack/io/frame_scan.hpp"

namespace oitrack {

class Decoder {
 public:
  static constexpr std::size_t kBufferSize = 2 * kMaxFrameSize;
  static constexpr std::int64_t kLatenessUs = 100000;  // kLatenessWindow in µs
  static constexpr std::size_t kResetRun = 16;  // late frames in a row that make a reset
  static constexpr std::size_t kJumpHold = 8;   // frames held at most while a forward jump waits
  static constexpr std::uint32_t kBootUs = 10000000;  // a fresh clock: the first 10 s after boot
  static constexpr std::int64_t kBannerSlackUs = 10000;  // a TEXT frame may be stamped this far behind
  static constexpr std::uint16_t kRestartSeq = 64;       // a seq "near 0" after a restart

  /// n_cameras from the rig: it fixes how a CAMERA payload splits into slots.
  explicit Decoder(int n_cameras) : n_cameras_(n_cameras) {
    if (n_cameras < 1 || static_cast<std::size_t>(n_cameras) > kMaxBlobs)
      throw Error("Decoder: the number of cameras must be between 1 and " + std::to_string(kMaxBlobs) + ", not " +
                  std::to_string(n_cameras) + ".");
  }

  /// Calls on_frame(const Frame&) for each good frame, in stream order (but
  /// for a forward jump held for its type's next frame, which frames on the
  /// old timeline pass meanwhile). The Frame reference is only valid during
  /// the call.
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
    if (n_jump_ > 0) confirm_jump(on_frame);  // nothing came to contradict it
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
    n_run_ = 0;
    run_imu_ = 0;
    n_jump_ = 0;
    reanchor_pending_ = false;
    device_epoch_ = 0;
    offset_us_ = 0;
    wraps_base_ = 0;
    newest_t_ = 0.0;
  }

 private:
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
      std::size_t total = 0;
      const Candidate c = frame_candidate(p, avail, &total);
      if (c == Candidate::Incomplete && !at_end) return;
      if (c != Candidate::Frame) {
        if (c == Candidate::Incomplete && avail >= 2) truncated_seen_ = true;
        if (c == Candidate::BadCrc) ++stats_.crc_errors;
        skip_garbage(1);
        continue;
      }
      const std::size_t n = p[3];
      if (!payload_fits(p[2], n, n_cameras_)) {
        ++stats_.malformed;
        skip_garbage(1);
        continue;
      }
      head_ += total;  // before the callback, which may throw
      accept(p, n, on_frame);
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

  static std::int64_t signed_diff(std::uint32_t a, std::uint32_t b) {
    std::int64_t d = static_cast<std::int64_t>(static_cast<std::uint32_t>(a - b));
    if (d >= (std::int64_t{1} << 31)) d -= std::int64_t{1} << 32;
    return d;
  }

  double host_time(std::uint32_t raw, std::int64_t ext) const {
    const double t = static_cast<double>(raw) / 1e6 + kWrapSeconds * static_cast<double>(floor_div_2_32(ext));
    return offset_us_ == 0 ? t : t + static_cast<double>(offset_us_) * 1e-6;
  }

  void anchor(std::uint32_t raw, std::int64_t ext) {
    newest_raw_ = raw;
    newest_ext_ = ext;
    newest_t_ = host_time(raw, ext);
    const std::int64_t e = floor_div_2_32(ext);
    const std::uint64_t w = wraps_base_ + static_cast<std::uint64_t>(e > 0 ? e : 0);
    if (w > stats_.wraps) stats_.wraps = w;
  }

  /// A reset is recognised: forget the seq state; the next timed frame anchors.
  void announce_reset() {
    ++device_epoch_;
    ++stats_.device_resets;
    have_seq_.reset();
    reanchor_pending_ = true;
  }

  /// The new clock starts at raw, 101 ms after the newest host time so far.
  void start_epoch(std::uint32_t raw) {
    reanchor_pending_ = false;
    wraps_base_ = stats_.wraps;
    const std::int64_t want_us = static_cast<std::int64_t>(std::ceil(newest_t_ * 1e6)) + kLatenessUs + 1000;
    offset_us_ = want_us - static_cast<std::int64_t>(raw);
    have_clock_ = true;
    anchor(raw, raw);
  }

  template <class F>
  void emit(Frame& f, F& on_frame) {
    f.device_epoch = device_epoch_;
    by_type(stats_.frames_by_type, f.raw_type) += 1;
    on_frame(static_cast<const Frame&>(f));
  }

  /// The held run of late frames was no reset: they are late, dropped.
  void drop_run() {
    for (std::size_t i = 0; i < n_run_; ++i) {
      count_seq(run_[i].raw_type, run_[i].seq);
      ++stats_.late_dropped;
    }
    n_run_ = 0;
    run_imu_ = 0;
  }

  /// The held forward jump was bad stamps: they are dropped (TEXT frames
  /// held behind them are delivered).
  template <class F>
  void drop_jump(F& on_frame) {
    const std::size_t n = n_jump_;
    n_jump_ = 0;
    for (std::size_t i = 0; i < n; ++i) {
      if (jump_[i].type == FrameType::Text) {
        text(jump_[i], on_frame);
        continue;
      }
      count_seq(jump_[i].raw_type, jump_[i].seq);
      ++stats_.time_outliers;
    }
  }

  /// The held forward jump is real: a device reset when its frames carry a
  /// fresh clock and restarted seqs, else newer time. Replays the frames.
  template <class F>
  void confirm_jump(F& on_frame) {
    const std::size_t n = n_jump_;
    n_jump_ = 0;
    bool fresh = jump_[0].t_us < kBootUs;
    for (std::size_t i = 0; i < n && fresh; ++i) fresh = jump_[i].type == FrameType::Text || jump_[i].seq < kRestartSeq;
    if (fresh) {
      announce_reset();
      start_epoch(jump_[0].t_us);
    }
    for (std::size_t i = 0; i < n; ++i) {
      if (jump_[i].type == FrameType::Text) text(jump_[i], on_frame);
      else timed(jump_[i], false, on_frame);
    }
  }

  /// f while a forward jump is held; true when f was taken into the jump.
  template <class F>
  bool jump_step(Frame& f, F& on_frame) {
    const std::int64_t dj = signed_diff(f.t_us, jump_newest_raw_);
    const bool same_type = f.raw_type == jump_[0].raw_type;
    if (dj >= -kLatenessUs) {  // it follows the jump
      if (dj > 0) jump_newest_raw_ = f.t_us;
      jump_[n_jump_++] = f;
      if (same_type || n_jump_ == kJumpHold) confirm_jump(on_frame);
      return true;
    }
    const std::int64_t d = signed_diff(f.t_us, newest_raw_);
    if (d >= -kLatenessUs && d <= kLatenessUs) {  // on the old timeline
      if (same_type) drop_jump(on_frame);          // its type went on without the jump
      return false;
    }
    drop_jump(on_frame);  // neither: f is judged on its own
    return false;
  }

  // A timed (IMU, CAMERA, RESOLVER) frame in f, t not yet set. hold: a late
  // frame may start or extend a run that could be a reset, a frame far ahead
  // waits for its type's next frame (the header comment).
  template <class F>
  void timed(Frame& f, bool hold, F& on_frame) {
    if (reanchor_pending_) start_epoch(f.t_us);
    if (!have_clock_) {
      have_clock_ = true;
      anchor(f.t_us, f.t_us);
    }
    if (hold && n_jump_ > 0 && jump_step(f, on_frame)) return;
    const std::int64_t d = signed_diff(f.t_us, newest_raw_);
    if (hold && d > kLatenessUs) {
      if (n_run_ > 0) drop_run();
      jump_[0] = f;
      n_jump_ = 1;
      jump_newest_raw_ = f.t_us;
      return;
    }
    if (d < -kLatenessUs) {
      if (!hold) {
        count_seq(f.raw_type, f.seq);
        ++stats_.late_dropped;
        return;
      }
      if (n_run_ > 0 && signed_diff(f.t_us, run_newest_raw_) < -kLatenessUs) drop_run();
      if (n_run_ == 0 || signed_diff(f.t_us, run_newest_raw_) > 0) run_newest_raw_ = f.t_us;
      run_[n_run_++] = f;
      if (f.type == FrameType::Imu) ++run_imu_;
      if (n_run_ < kResetRun) return;
      if (2 * run_imu_ < static_cast<int>(kResetRun)) {
        drop_run();
        return;
      }
      // A persistent joint backwards jump: a reset. Replay the run on the new clock.
      const std::size_t n = n_run_;
      n_run_ = 0;
      run_imu_ = 0;
      announce_reset();
      start_epoch(run_[0].t_us);
      for (std::size_t i = 0; i < n; ++i) timed(run_[i], false, on_frame);
      return;
    }
    if (n_run_ > 0) drop_run();
    count_seq(f.raw_type, f.seq);
    const std::int64_t ext = newest_ext_ + d;
    if (d > 0) anchor(f.t_us, ext);
    f.t = host_time(f.t_us, ext);
    emit(f, on_frame);
  }

  template <class F>
  void accept(const std::uint8_t* p, std::size_t n, F& on_frame) {
    const std::uint8_t type = p[2];
    const std::uint16_t seq = wire_u16(p + 4);
    const std::uint32_t t_us = wire_u32(p + 6);
    const std::uint8_t* pl = p + kHeaderSize;
    if (type < 0x01 || type > 0x04) {
      count_seq(type, seq);
      ++stats_.frames_by_type.unknown;
      return;
    }
    Frame& f = frame_;
    parse_frame(type, seq, t_us, pl, n, n_cameras_, &f);
    if (f.type != FrameType::Text) {
      timed(f, true, on_frame);
      return;
    }
    if (n_jump_ > 0) {
      // Behind a held jump, in stream order; a banner settles the jump first.
      if (seq != 0 && n_jump_ < kJumpHold) {
        jump_[n_jump_++] = f;
        return;
      }
      confirm_jump(on_frame);
    }
    text(f, on_frame);
  }

  // TEXT: never checked, never anchoring. A boot banner (seq 0, behind the
  // clock or on a fresh one out of step with it) announces a reset; it
  // carries the newest host time so far.
  template <class F>
  void text(Frame& f, F& on_frame) {
    const std::uint16_t seq = f.seq;
    const std::uint32_t t_us = f.t_us;
    const std::uint8_t type = f.raw_type;
    if (seq == 0 && have_clock_ && !reanchor_pending_) {
      const std::int64_t d = signed_diff(t_us, newest_raw_);
      if (d < -kLatenessUs || (t_us < kBootUs && (d < -kBannerSlackUs || d > kLatenessUs))) {
        if (n_run_ > 0) drop_run();
        announce_reset();
      }
    }
    count_seq(type, seq);
    if (reanchor_pending_ || !have_clock_) {
      f.t = have_clock_ ? newest_t_ : static_cast<double>(t_us) / 1e6;
    } else {
      const std::int64_t d = signed_diff(t_us, newest_raw_);
      f.t = host_time(t_us, newest_ext_ + d);
    }
    emit(f, on_frame);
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
  std::int64_t newest_ext_ = 0;  // unwrapped µs of the newest frame, this device epoch
  double newest_t_ = 0.0;        // its host time, s
  // Device resets.
  std::uint32_t device_epoch_ = 0;
  std::int64_t offset_us_ = 0;   // host − device µs since the last reset
  std::uint64_t wraps_base_ = 0; // wraps before the last reset
  bool reanchor_pending_ = false;
  std::array<Frame, kResetRun> run_{};  // late frames that may be a reset
  std::size_t n_run_ = 0;
  int run_imu_ = 0;
  std::uint32_t run_newest_raw_ = 0;
  std::array<Frame, kJumpHold> jump_{};  // a forward jump waiting for its type's next frame
  std::size_t n_jump_ = 0;
  std::uint32_t jump_newest_raw_ = 0;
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
