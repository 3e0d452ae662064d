#pragma once
// Bytes → frames: the reader stage of oitrack-rt.
//
//   poll(2) on the input and the signalfd → read(2) into the wire decoder →
//   each good Frame, stamped with the time its bytes were read, to the
//   estimator: inline, or through the SPSC FrameRing.
//
// Inline hand-off (live inputs, the default): when the ring is empty and the
// estimator thread is not working, the reader runs the estimator on the frame
// itself instead of queueing it, so a frame that finds the system idle costs
// no wake-up of a second thread. The estimator decides (try_inline, a token:
// estimator_loop.hpp); whenever it declines, the frame goes through the ring.
// `handoff = Queue` (oitrack-rt --handoff queue) always queues, and a
// recording file is always queued: there the two threads work as a
// pipeline, which replays faster than one thread doing both.
//
// Busy polling (oitrack-rt --busy-poll, off by default): the reader polls a
// live input without a timeout in a loop instead of sleeping in poll(2). It
// costs a core, and buys what sleeping costs on a virtual machine: the
// wake-up, and the caches and predictors that the idle core lost (measured
// on this project's VMs: the IMU step took ≈ 20 µs after a 4 ms sleep and
// ≈ 3 µs while the core stayed busy; bench/latency).
//
// Full ring: a recording file is never dropped from — the reader blocks (on
// a second Doorbell) until the estimator made room (back-pressure). A live
// source (device, pty, FIFO, pipe) does not wait for us, so the newest frame
// is dropped and counted as overflow (an SPSC producer cannot discard the
// oldest without racing the consumer; for an estimator that integrates every
// IMU sample either choice is a gap of the same size).
//
// End of input (EOF, a hung-up terminal, a read error): the decoder is
// finished and the ring marked so (eof); the estimator processes what is
// queued and stops. The reader stays the signal watcher until the estimator
// is done, and after a stop kicks whoever is blocked writing poses.
#include <poll.h>
#include <unistd.h>

#include <array>
#include <atomic>
#include <cerrno>
#include <cstdint>
#include <memory>

#include "oitrack/app/input.hpp"
#include "oitrack/app/rt_stats.hpp"
#include "oitrack/app/signals.hpp"
#include "oitrack/app/spsc_queue.hpp"
#include "oitrack/io/frame.hpp"
#include "oitrack/io/wire_decoder.hpp"

namespace oitrack::app {

struct QueuedFrame {
  Frame frame;
  std::int64_t arrival_ns = 0;  // CLOCK_MONOTONIC when read(2) returned its last byte
};

constexpr std::size_t kQueueCapacity = 4096;
constexpr std::size_t kLowWater = kQueueCapacity / 2;  // a blocked file reader resumes here
using FrameQueue = SpscQueue<QueuedFrame, kQueueCapacity>;

/// The hand-off from reader to estimator: the ring, its two doorbells
/// (a frame was pushed; room was made) and the end of input.
struct FrameRing {
  FrameQueue queue;
  Doorbell data, space;
  std::atomic<bool> eof{false};
};

/// How a frame reaches the estimator (see the header comment).
enum class Handoff { Inline, Queue };

/// Why the run ended.
enum class StopReason { None, EndOfInput, HangUp, ReadError, Signal, OutputClosed, OutputError };

inline const char* to_string(StopReason r) {
  switch (r) {
    case StopReason::None: return "running";
    case StopReason::EndOfInput: return "end of input";
    case StopReason::HangUp: return "hang-up: the input's other side closed it (device unplugged, emulator gone)";
    case StopReason::ReadError: return "input read error";
    case StopReason::Signal: return "stopped by signal";
    case StopReason::OutputClosed: return "output closed by its reader";  // main adds which one
    case StopReason::OutputError: return "output failed";
  }
  return "?";
}

class FrameReader {
 public:
  FrameReader(Input& input, int n_cameras, FrameRing& ring, StopControl& stop, SignalWatcher& signals,
              ThreadKicker& kicker, Handoff handoff, bool busy_poll)
      : input_(input), decoder_(n_cameras), ring_(ring), stop_(stop), signals_(signals), kicker_(kicker),
        inline_ok_(input.live() && handoff == Handoff::Inline), busy_poll_(busy_poll) {}

  /// The reader thread's body. `try_inline(frame, arrival_ns)` processes a
  /// frame at once and returns true, or declines (false: the frame is queued).
  template <class TryInline>
  void run(TryInline&& try_inline) {
    ThreadKicker::Enrolment enrolled = kicker_.enrol(ThreadKicker::kReader);
    std::int64_t arrival = 0;
    auto on_frame = [&](const Frame& f) {
      if (inline_ok_ && try_inline(f, arrival)) return;
      push(f, arrival);
    };
    read_loop(on_frame, &arrival);
    ring_.eof.store(true, std::memory_order_release);
    ring_.data.notify();
    // Stay the signal watcher until the estimator is done (it may still be
    // draining a full ring from a file), and after a stop interrupt whoever
    // is blocked writing to a stalled consumer.
    while (!consumer_done_.load(std::memory_order_acquire)) {
      if (stop_.requested()) kicker_.kick(ThreadKicker::kEstimator | ThreadKicker::kWriter);
      if (signals_.enabled())
        signals_.watch(50);
      else
        ::poll(nullptr, 0, 50);
    }
  }

  /// The estimator is done: run() returns.
  void consumer_done() { consumer_done_.store(true, std::memory_order_release); }

  // After run(): why the input ended (EndOfInput unless it failed), its errno.
  StopReason reason() const { return reason_; }
  int read_errno() const { return read_errno_; }
  const DecoderStats& decoder_stats() const { return decoder_.stats(); }

  /// Any thread, for the periodic line: relaxed counters.
  ReaderCounters counters() const {
    ReaderCounters c;
    c.reads = reads_.load();
    c.bytes = bytes_.load();
    c.queued = queued_.load();
    c.overflow = overflow_.load();
    c.backpressure = backpressure_.load();
    c.empty_polls = empty_polls_.load();
    return c;
  }
  /// Any thread: the decoder's crc_errors, lost, late_dropped, garbage_bytes.
  DecoderStats live_decoder_stats() const {
    DecoderStats s;
    s.crc_errors = d_crc_.load(std::memory_order_relaxed);
    s.lost = d_lost_.load(std::memory_order_relaxed);
    s.late_dropped = d_late_.load(std::memory_order_relaxed);
    s.garbage_bytes = d_garbage_.load(std::memory_order_relaxed);
    return s;
  }

 private:
  template <class OnFrame>
  void read_loop(OnFrame& on_frame, std::int64_t* arrival) {
    ReadBuffer& buf = *read_buf_;
    pollfd fds[2] = {{input_.fd(), POLLIN, 0}, {signals_.fd(), POLLIN, 0}};
    const nfds_t nfds = signals_.enabled() ? 2 : 1;
    StopReason why = StopReason::EndOfInput;
    int err = 0;
    while (!stop_.requested()) {
      if (input_.kind() != InputKind::File) {
        static constexpr timespec kNoWait{0, 0};
        const int k = ::ppoll(fds, nfds, busy_poll_ ? &kNoWait : nullptr, nullptr);
        if (k == 0) {
          empty_polls_.fetch_add(1, std::memory_order_relaxed);
          continue;
        }
        if (k < 0) {
          if (errno == EINTR) continue;
          why = StopReason::ReadError;
          err = errno;
          break;
        }
        if (nfds == 2 && (fds[1].revents & POLLIN)) {
          signals_.take();
          break;
        }
        if (fds[0].revents == 0) continue;
        if ((fds[0].revents & POLLNVAL) != 0) {
          why = StopReason::ReadError;
          err = EBADF;
          break;
        }
      } else if (signals_.poll(0)) {
        break;
      }
      std::size_t got = 0;
      const ReadResult rr = read_some(input_.fd(), buf.data(), buf.size(), &got, &err);
      if (rr == ReadResult::Again) {
        // POLLHUP without data on a terminal whose other side is gone: end.
        if ((fds[0].revents & (POLLHUP | POLLERR)) != 0 && input_.kind() == InputKind::Tty) {
          why = StopReason::HangUp;
          break;
        }
        continue;
      }
      if (rr == ReadResult::End) {
        // A terminal in raw mode has no end of file: read(2) gives 0 once it
        // was hung up (a pty whose master closed), EIO on some kernels.
        if (err == 0)
          why = input_.kind() == InputKind::Tty ? StopReason::HangUp : StopReason::EndOfInput;
        else if (err == EIO)
          why = StopReason::HangUp;
        else
          why = StopReason::ReadError;
        break;
      }
      *arrival = monotonic_ns();
      reads_.fetch_add(1, std::memory_order_relaxed);
      bytes_.fetch_add(got, std::memory_order_relaxed);
      decoder_.feed(buf.data(), got, on_frame);
      publish_decoder_counters();
    }
    if (!stop_.requested()) {
      *arrival = monotonic_ns();
      decoder_.finish(on_frame);
      publish_decoder_counters();
      reason_ = why;
      read_errno_ = err;
    }
  }

  void push(const Frame& f, std::int64_t arrival) {
    const bool live = input_.live();
    for (;;) {
      QueuedFrame* slot = ring_.queue.claim();
      if (slot != nullptr) {
        assign_used(slot->frame, f);
        slot->arrival_ns = arrival;
        ring_.queue.commit();
        queued_.fetch_add(1, std::memory_order_relaxed);
        ring_.data.notify();
        return;
      }
      if (live) {
        overflow_.fetch_add(1, std::memory_order_relaxed);
        return;
      }
      if (stop_.requested()) return;
      // Sleep until the estimator has drained the ring to the low-water
      // mark: waking for every freed slot would cost two system calls per
      // frame once the estimator is the bottleneck.
      backpressure_.fetch_add(1, std::memory_order_relaxed);
      const auto key = ring_.space.prepare_wait();
      if (ring_.queue.size() > kLowWater && !stop_.requested()) ring_.space.wait(key, 100000000);
      ring_.space.done_wait();
      signals_.poll(0);  // a signal while blocked: look at the signalfd without waiting
    }
  }

  void publish_decoder_counters() {
    const DecoderStats& s = decoder_.stats();
    d_crc_.store(s.crc_errors, std::memory_order_relaxed);
    d_lost_.store(s.lost, std::memory_order_relaxed);
    d_late_.store(s.late_dropped, std::memory_order_relaxed);
    d_garbage_.store(s.garbage_bytes, std::memory_order_relaxed);
  }

  Input& input_;
  Decoder decoder_;  // reader thread only (read by others after the join)
  FrameRing& ring_;
  StopControl& stop_;
  SignalWatcher& signals_;
  ThreadKicker& kicker_;
  const bool inline_ok_, busy_poll_;
  using ReadBuffer = std::array<std::uint8_t, 64 * 1024>;  // files: large chunks; a tty returns what it has
  std::unique_ptr<ReadBuffer> read_buf_ = std::make_unique<ReadBuffer>();
  std::atomic<bool> consumer_done_{false};
  StopReason reason_ = StopReason::EndOfInput;  // read after the join
  int read_errno_ = 0;
  std::atomic<std::uint64_t> reads_{0}, bytes_{0}, queued_{0}, overflow_{0}, backpressure_{0}, empty_polls_{0};
  std::atomic<std::uint64_t> d_crc_{0}, d_lost_{0}, d_late_{0}, d_garbage_{0};
};

}  // namespace oitrack::app
