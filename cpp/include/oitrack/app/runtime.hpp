#pragma once
// The threads of oitrack-rt.
//
//   reader thread:    poll(2) on the input and a signalfd → read(2) into the
//                     wire decoder → each good Frame (stamped with the time
//                     its bytes were read) into the SPSC ring
//   estimator thread: pop → Tracker::push → TUM line formatted into a stack
//                     buffer → write(2) → UDP datagram / OpenIGTLink ring
//   writer thread:    recording files only: the estimator hands each pose
//                     through a second SPSC ring to this thread, which
//                     formats and writes it (and feeds UDP / OpenIGTLink), so
//                     the estimator — the replay's bottleneck — only
//                     estimates. It is woken once per kPoseBatch poses.
//
// No heap and no lock after start-up: the ring, the decoder, the histograms
// and the output buffers are all preallocated; the only shared state is the
// ring's two indices and a few atomics.
//
// Inline hand-off (live inputs, the default): when the ring is empty and the
// estimator thread is not working, the reader runs the estimator on the frame
// itself instead of queueing it, so a frame that finds the system idle costs
// no wake-up of a second thread. An atomic token says who owns the estimator
// (tracker, outputs, counters); the reader takes it only while the ring is
// empty, so frames are still processed in arrival order. Whenever the token is
// taken or frames are queued, frames go through the ring as below.
// `handoff = Queue` (oitrack-rt --handoff queue) always queues.
//
// Busy polling (oitrack-rt --busy-poll, off by default): the reader polls a
// live input without a timeout in a loop instead of sleeping in poll(2). It
// costs a core, and buys what sleeping costs on a virtual machine: the
// wake-up, and the caches and predictors that the idle core lost (measured
// on this project's VMs: the IMU step took ≈ 20 µs after a 4 ms sleep and
// ≈ 3 µs while the core stayed busy; bench/latency).
//
// Waiting (the latency-relevant choice): the estimator spins on the ring for
// up to spin_ns (50 µs by default) after its last frame — inside a burst
// (a CAMERA frame and the IMU frames it came with) the next frame is there
// long before that — and then sleeps on a futex Doorbell that the reader
// rings after each push; a sleeping consumer therefore costs the reader one
// futex_wake, and there is no timed sleep anywhere in the path (the futex
// wait has a 100 ms timeout only to serve --stats and as a safety net).
//
// Full ring: a recording file is never dropped from — the reader blocks (on
// a second Doorbell) until the estimator made room (back-pressure). A live
// source (device, pty, FIFO, pipe) does not wait for us, so the newest frame
// is dropped and counted as overflow (an SPSC producer cannot discard the
// oldest without racing the consumer; for an estimator that integrates every
// IMU sample either choice is a gap of the same size).
//
// End of input (EOF, a hung-up terminal, a read error): the decoder is
// finished, everything queued is processed, then the estimator stops (the
// writer writes every pose handed to it before it stops).
// SIGINT/SIGTERM (blocked in all threads, taken from a signalfd by the
// reader): the estimator finishes the frame in hand and stops without
// draining the ring. A consumer that has stopped reading is not waited for:
// a thread blocked in write(2) on it is interrupted with kKickSignal (a
// handler without SA_RESTART, so write(2) returns EINTR), every 50 ms until
// the run is over, and PoseWriter gives that line and the rest up; they are
// counted as not written. Nothing is kicked before a stop, so the pose path
// has no extra system call. A second signal while stopping exits at once.
//
// Pose status (tracker-cli.md, "Pose status"): each pose carries
// Estimate::status to the outputs: the --status line, the UDP datagram and
// the OpenIGTLink metadata; the writer counts poses per status.
#include <pthread.h>
#include <signal.h>
#include <sys/signalfd.h>
#include <poll.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cerrno>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <exception>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

#include "oitrack/app/input.hpp"
#include "oitrack/app/pose_output.hpp"
#include "oitrack/app/rt_stats.hpp"
#include "oitrack/app/spsc_queue.hpp"
#include "oitrack/app/udp.hpp"
#include "oitrack/filter/pose_status.hpp"
#include "oitrack/io/frame.hpp"
#include "oitrack/io/tum.hpp"
#include "oitrack/io/wire_decoder.hpp"

namespace oitrack::app {

struct QueuedFrame {
  Frame frame;
  std::int64_t arrival_ns = 0;  // CLOCK_MONOTONIC when read(2) returned its last byte
};

/// A pose on its way to the writer thread (after --predict).
struct QueuedPose {
  double t;
  double p[3];
  double q[4];  // x y z w
  std::int64_t arrival_ns;
  PoseStatus status;
};

constexpr std::size_t kQueueCapacity = 4096;
constexpr std::size_t kPoseCapacity = 4096;
constexpr std::size_t kPoseBatch = 256;  // the writer sleeps until this many poses wait
using PoseQueue = SpscQueue<QueuedPose, kPoseCapacity>;
constexpr std::size_t kLowWater = kQueueCapacity / 2;  // a blocked file reader resumes here
using FrameQueue = SpscQueue<QueuedFrame, kQueueCapacity>;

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

/// Sinks besides the pose stream; the estimator calls them after the line
/// was written. All may be null.
struct PoseSinks {
  // --status: one "t STATUS" line per pose line (t exactly as on the pose line).
  PoseWriter* status = nullptr;
  // One datagram per pose: the TUM line's 8 fields, ' ', the STATUS word, '\n' (udp.hpp).
  UdpSender* udp = nullptr;
  // Called with the pose as written (after --predict); used for OpenIGTLink.
  void (*extra)(void* ctx, double t, const Vec3& p, const Quat& q, PoseStatus status) = nullptr;
  void* extra_ctx = nullptr;
};

/// Formats the --status line for a TUM line: its first field (t, byte for
/// byte), a space, the status word, '\n'. Returns the length, 0 if it does
/// not fit.
inline std::size_t format_status_line(char* out, std::size_t cap, const char* tum_line, std::size_t n,
                                      PoseStatus st) {
  const void* sp = std::memchr(tum_line, ' ', n);
  const std::size_t tn = sp != nullptr ? static_cast<std::size_t>(static_cast<const char*>(sp) - tum_line) : 0;
  const char* w = to_string(st);
  const std::size_t wn = std::strlen(w);
  if (tn == 0 || tn + 1 + wn + 1 > cap) return 0;
  std::memcpy(out, tum_line, tn);
  out[tn] = ' ';
  std::memcpy(out + tn + 1, w, wn);
  out[tn + 1 + wn] = '\n';
  return tn + wn + 2;
}

/// The UDP payload for a TUM line (ending in '\n'): the line without its
/// '\n', a space, the status word, '\n'. Returns the length, 0 if it does
/// not fit.
inline std::size_t format_udp_payload(char* out, std::size_t cap, const char* tum_line, std::size_t n,
                                      PoseStatus st) {
  if (n < 2 || tum_line[n - 1] != '\n') return 0;
  const char* w = to_string(st);
  const std::size_t wn = std::strlen(w);
  if (n + 1 + wn > cap) return 0;
  std::memcpy(out, tum_line, n - 1);
  out[n - 1] = ' ';
  std::memcpy(out + n, w, wn);
  out[n + wn] = '\n';
  return n + wn + 1;
}

/// Interrupts a write(2) blocked on a stalled consumer at a stop (see the
/// header comment). Its handler does nothing.
inline int kick_signal() { return SIGRTMIN; }

inline void install_kick_handler() {
  static std::once_flag once;
  std::call_once(once, [] {
    struct sigaction sa {};
    sa.sa_handler = [](int) {};
    sigemptyset(&sa.sa_mask);
    sa.sa_flags = 0;  // no SA_RESTART: a blocked write(2) returns EINTR
    sigaction(kick_signal(), &sa, nullptr);
  });
}

/// How a frame reaches the estimator (see the header comment).
enum class Handoff { Inline, Queue };

struct RuntimeConfig {
  Handoff handoff = Handoff::Inline;
  bool busy_poll = false;       // live input: poll(2) without sleeping (see the header comment)
  double predict_s = 0.0;
  double stats_period_s = 0.0;  // 0: no periodic line
  std::int64_t spin_ns = 50000;
  int signal_fd = -1;           // signalfd of SIGINT/SIGTERM, read by the reader thread
  int stats_fd = STDERR_FILENO;
};

struct RuntimeResult {
  StopReason reason = StopReason::None;
  int signal = 0;           // which signal stopped us
  int read_errno = 0;       // for HangUp / ReadError
  DecoderStats decoder;
  RtCounters counters;
  ReaderCounters reader;
  std::size_t queue_high_water = 0;
  LatencyHistogram processing;  // Tracker::push + format + write, per frame
  LatencyHistogram processing_imu;     // the same, IMU frames only
  LatencyHistogram processing_camera;  // the same, CAMERA frames only
  LatencyHistogram latency;     // read(2) return → pose written, per pose
  std::uint64_t tracker_exceptions = 0;
  std::uint64_t inline_frames = 0;  // frames the reader processed itself (inline hand-off)
  bool writer_thread = false;       // poses went through the writer thread (recording files)
};

inline std::size_t status_index(PoseStatus s) {
  return s == PoseStatus::Ok ? 0 : s == PoseStatus::Coasting ? 1 : 2;
}

/// Drives Input → Decoder → ring → TrackerT → outputs. TrackerT needs
/// `bool push(const Frame&, EstimateT*)`; EstimateT needs t, p, v, a, q,
/// w_body and status (a PoseStatus).
template <class TrackerT, class EstimateT>
class Runtime {
 public:
  Runtime(Input& input, int n_cameras, TrackerT& tracker, PoseWriter& out, PoseSinks sinks, RuntimeConfig cfg)
      : input_(input), tracker_(tracker), out_(out), sinks_(sinks), cfg_(cfg), decoder_(n_cameras) {
    queue_ = std::make_unique<FrameQueue>();
    result_ = std::make_unique<RuntimeResult>();
    w_counters_ = std::make_unique<RtCounters>();
    interval_ = std::make_unique<LatencyHistogram>();
    if (!input_.live()) poses_ = std::make_unique<PoseQueue>();
    out_.set_stop_flag(&abort_);
    if (sinks_.status != nullptr) sinks_.status->set_stop_flag(&abort_);
  }

  /// Runs the threads to the end; the calling thread is the estimator.
  /// `before_reader` runs on the calling thread just before the reader thread
  /// is started (e.g. to switch to SCHED_FIFO so that it inherits it).
  template <class F>
  RuntimeResult& run(F&& before_reader) {
    install_kick_handler();
    before_reader();
    if (cfg_.stats_period_s > 0.0) next_stats_ns_ = monotonic_ns() + period_ns();
    estimator_tid_.store(pthread_self());
    std::thread writer;
    if (poses_) {
      writer = std::thread([this] { writer_main(); });
    }
    std::thread reader([this] { reader_main(); });
    estimator_main();
    if (poses_) {
      estimator_done_.store(true, std::memory_order_release);
      pose_bell_.notify();
      writer.join();  // (the writer cleared its tid: no kick reaches a finished thread)
      RtCounters& c = result_->counters;
      const RtCounters& w = *w_counters_;
      c.produced = w.produced;
      c.non_finite = w.non_finite;
      c.output_errors = w.output_errors;
      for (std::size_t k = 0; k < 3; ++k) c.by_status[k] = w.by_status[k];
      result_->writer_thread = true;
      finish_stop_reason();
    }
    // The status stream is one line per pose line: after a failed pose output
    // (lines cut or not written), drop the status lines of the poses that did
    // not reach it.
    if (sinks_.status != nullptr && out_.failed() != 0) sinks_.status->keep_first_lines(out_.lines_written());
    {
      RtCounters& c = result_->counters;
      c.poses = out_.lines_written();
      c.status_lines = sinks_.status != nullptr ? sinks_.status->lines_written() : 0;
      c.not_written = c.produced > c.poses ? c.produced - c.poses : 0;
    }
    consumer_done_.store(true, std::memory_order_release);
    reader.join();
    result_->decoder = decoder_.stats();
    result_->reader = reader_counters_snapshot();
    result_->queue_high_water = queue_->high_water();
    if (result_->reason == StopReason::None) result_->reason = input_reason_;
    return *result_;
  }
  RuntimeResult& run() {
    return run([] {});
  }

 private:
  // ---------------------------------------------------------------- reader --
  void reader_main() {
    reader_tid_.store(pthread_self());  // kicked at a stop (see kick())
    struct ClearTid {  // at the thread's end, under the kick mutex
      Runtime* rt;
      ~ClearTid() {
        std::lock_guard<std::mutex> lk(rt->kick_mutex_);
        rt->reader_tid_.store(0);
      }
    } clear_tid{this};
    const bool live = input_.live();
    // A recording file always goes through the ring: there the two threads
    // work as a pipeline, which replays faster than one thread doing both.
    const bool inline_ok = live && cfg_.handoff == Handoff::Inline;
    std::int64_t arrival = 0;
    auto on_frame = [&](const Frame& f) {
      if (inline_ok && try_inline(f, arrival)) return;
      for (;;) {
        QueuedFrame* slot = queue_->claim();
        if (slot != nullptr) {
          assign_used(slot->frame, f);
          slot->arrival_ns = arrival;
          queue_->commit();
          r_queued_.fetch_add(1, std::memory_order_relaxed);
          data_bell_.notify();
          return;
        }
        if (live) {
          r_overflow_.fetch_add(1, std::memory_order_relaxed);
          return;
        }
        if (abort_.load(std::memory_order_relaxed)) return;
        // Sleep until the estimator has drained the ring to the low-water
        // mark: waking for every freed slot would cost two system calls per
        // frame once the estimator is the bottleneck.
        r_backpressure_.fetch_add(1, std::memory_order_relaxed);
        const auto key = space_bell_.prepare_wait();
        if (queue_->size() > kLowWater && !abort_.load()) space_bell_.wait(key, 100000000);
        space_bell_.done_wait();
        // A signal while blocked: look at the signalfd without waiting.
        if (cfg_.signal_fd >= 0) poll_signal(0);
      }
    };

    ReadBuffer& buf = *read_buf_;
    pollfd fds[2] = {{input_.fd(), POLLIN, 0}, {cfg_.signal_fd, POLLIN, 0}};
    const nfds_t nfds = cfg_.signal_fd >= 0 ? 2 : 1;
    StopReason why = StopReason::EndOfInput;
    int err = 0;
    while (!abort_.load(std::memory_order_relaxed)) {
      if (input_.kind() != InputKind::File) {
        static constexpr timespec kNoWait{0, 0};
        const int k = ::ppoll(fds, nfds, cfg_.busy_poll ? &kNoWait : nullptr, nullptr);
        if (k == 0) {
          r_empty_polls_.fetch_add(1, std::memory_order_relaxed);
          continue;
        }
        if (k < 0) {
          if (errno == EINTR) continue;
          why = StopReason::ReadError;
          err = errno;
          break;
        }
        if (nfds == 2 && (fds[1].revents & POLLIN)) {
          take_signal();
          break;
        }
        if (fds[0].revents == 0) continue;
        if ((fds[0].revents & POLLNVAL) != 0) {
          why = StopReason::ReadError;
          err = EBADF;
          break;
        }
      } else if (cfg_.signal_fd >= 0 && poll_signal(0)) {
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
      arrival = monotonic_ns();
      r_reads_.fetch_add(1, std::memory_order_relaxed);
      r_bytes_.fetch_add(got, std::memory_order_relaxed);
      decoder_.feed(buf.data(), got, on_frame);
      publish_decoder_counters();
    }
    if (!abort_.load()) {
      arrival = monotonic_ns();
      decoder_.finish(on_frame);
      publish_decoder_counters();
      input_reason_ = why;
      result_->read_errno = err;
    }
    eof_.store(true, std::memory_order_release);
    data_bell_.notify();
    // Stay the signal watcher until the estimator is done (it may still be
    // draining a full ring from a file), and after a stop interrupt whoever
    // is blocked writing to a stalled consumer.
    while (!consumer_done_.load(std::memory_order_acquire)) {
      if (abort_.load()) kick(kKickEstimator | kKickWriter);
      if (cfg_.signal_fd >= 0)
        watch_signal(50);
      else
        ::poll(nullptr, 0, 50);
    }
  }

  // Waits up to timeout_ms for SIGINT/SIGTERM; a second one while stopping
  // exits at once. The estimator thread calls this too while it sleeps, so a
  // reader blocked in write(2) by a stalled pose consumer (inline hand-off)
  // does not leave the process deaf to signals.
  void watch_signal(int timeout_ms) {
    pollfd p{cfg_.signal_fd, POLLIN, 0};
    if (::poll(&p, 1, timeout_ms) > 0 && (p.revents & POLLIN)) {
      if (abort_.load()) {
        static const char msg[] = "oitrack-rt: second signal: exiting at once\n";
        ssize_t w = ::write(STDERR_FILENO, msg, sizeof msg - 1);
        (void)w;
        _exit(1);
      }
      take_signal();
    }
  }

  // Sends kick_signal() to the chosen threads that are still running (a
  // tid is cleared, under the mutex, before its thread is joined). Only
  // after a stop.
  enum : unsigned { kKickEstimator = 1, kKickReader = 2, kKickWriter = 4 };
  void kick(unsigned which) {
    std::lock_guard<std::mutex> lk(kick_mutex_);
    const pthread_t self = pthread_self();
    auto send = [&](const std::atomic<pthread_t>& tid) {
      const pthread_t t = tid.load();
      if (t != 0 && !pthread_equal(t, self)) pthread_kill(t, kick_signal());
    };
    if (which & kKickEstimator) send(estimator_tid_);
    if (which & kKickReader) send(reader_tid_);
    if (which & kKickWriter) send(writer_tid_);
  }

  // The reader processes `f` itself if the estimator is idle: the ring empty
  // (so nothing earlier is pending) and the token free. The ring is checked
  // again while holding the token, since only this thread pushes. Not while
  // the pose output would block (a stalled consumer): the reader must keep
  // draining the input, so the frame goes to the ring as before.
  bool try_inline(const Frame& f, std::int64_t arrival) {
    if (queue_->front() != nullptr || !try_own()) return false;
    if (queue_->front() != nullptr || !out_.ready() || (sinks_.status != nullptr && !sinks_.status->ready())) {
      release();
      return false;
    }
    if (!abort_.load(std::memory_order_relaxed)) {
      ++result_->inline_frames;
      process(f, arrival);
    }
    release();
    return true;
  }

  bool try_own() { return !owner_.exchange(true, std::memory_order_acquire); }
  void own() {
    while (owner_.exchange(true, std::memory_order_acquire)) cpu_relax();
  }
  // After a stop: the reader may hold the token while blocked in a write to
  // a stalled consumer (inline hand-off); interrupt it until it lets go.
  void own_at_stop() {
    for (unsigned spins = 0; !try_own(); ++spins) {
      if (spins < 1000) {
        cpu_relax();
        continue;
      }
      if (abort_.load()) kick(kKickReader);
      ::poll(nullptr, 0, 20);
    }
  }
  void release() { owner_.store(false, std::memory_order_release); }

  // Returns true if a signal was taken.
  bool poll_signal(int timeout_ms) {
    pollfd p{cfg_.signal_fd, POLLIN, 0};
    if (::poll(&p, 1, timeout_ms) > 0 && (p.revents & POLLIN)) {
      take_signal();
      return true;
    }
    return false;
  }

  void take_signal() {
    signalfd_siginfo si;
    const ssize_t k = ::read(cfg_.signal_fd, &si, sizeof si);
    signal_no_.store(k == static_cast<ssize_t>(sizeof si) ? static_cast<int>(si.ssi_signo) : SIGTERM);
    stop_all();
  }

  void publish_decoder_counters() {
    const DecoderStats& s = decoder_.stats();
    d_crc_.store(s.crc_errors, std::memory_order_relaxed);
    d_lost_.store(s.lost, std::memory_order_relaxed);
    d_late_.store(s.late_dropped, std::memory_order_relaxed);
    d_garbage_.store(s.garbage_bytes, std::memory_order_relaxed);
  }

  ReaderCounters reader_counters_snapshot() const {
    ReaderCounters c;
    c.reads = r_reads_.load();
    c.bytes = r_bytes_.load();
    c.queued = r_queued_.load();
    c.overflow = r_overflow_.load();
    c.backpressure = r_backpressure_.load();
    c.empty_polls = r_empty_polls_.load();
    return c;
  }

  // ------------------------------------------------------------- estimator --
  const QueuedFrame* wait_front() {
    std::int64_t spin_start = 0;
    for (unsigned spins = 0;; ++spins) {
      if (const QueuedFrame* p = queue_->front()) return p;
      if (abort_.load(std::memory_order_relaxed)) return nullptr;
      if (eof_.load(std::memory_order_acquire)) return queue_->front();
      if ((spins & 63u) == 0) {
        const std::int64_t now = monotonic_ns();
        if (spins == 0) spin_start = now;
        if (cfg_.stats_period_s > 0.0 && try_own()) {  // next_stats_ns_ is owned with the token
          maybe_print_stats(now);
          release();
        }
        if (now - spin_start < cfg_.spin_ns) {
          cpu_relax();
          continue;
        }
      } else {
        cpu_relax();
        continue;
      }
      const auto key = data_bell_.prepare_wait();
      if (queue_->front() == nullptr && !eof_.load() && !abort_.load()) {
        ++result_->counters.wakeups;
        data_bell_.wait(key, 100000000);
      }
      data_bell_.done_wait();
      if (cfg_.signal_fd >= 0 && queue_->front() == nullptr) watch_signal(0);  // woken without a frame
      spins = static_cast<unsigned>(-1);  // restart the spin phase
    }
  }

  void estimator_main() {
    for (;;) {
      const QueuedFrame* qf = wait_front();
      if (qf == nullptr) break;
      own();
      bool stop = false;
      // Drain what is queued while holding the token (the reader meanwhile
      // queues behind us), then give it back before waiting.
      while (qf != nullptr && !stop) {
        stop = process(qf->frame, qf->arrival_ns);
        queue_->pop();
        if (queue_->size() <= kLowWater) space_bell_.notify();  // one load unless the reader waits
        qf = queue_->front();
      }
      release();
      if (stop) break;
    }
    own_at_stop();  // the reader may still be inside try_inline after an abort
    if (!poses_) {
      out_.flush();
      if (sinks_.status != nullptr) sinks_.status->flush();
      finish_stop_reason();
    }
    release();
  }

  // After the pose output is done with (flushed).
  void finish_stop_reason() {
    const int err = output_errno();
    if (err != 0 && result_->reason == StopReason::None)
      result_->reason = err == EPIPE ? StopReason::OutputClosed : StopReason::OutputError;
    if (abort_.load() && result_->reason == StopReason::None) {
      result_->reason = StopReason::Signal;
      result_->signal = signal_no_.load();
    }
  }

  // errno of a failed pose or status output, 0 if none; the writer thread publishes it.
  int output_errno() const { return poses_ ? w_errno_.load(std::memory_order_acquire) : writers_errno(); }
  int writers_errno() const {
    if (out_.failed() != 0) return out_.failed();
    return sinks_.status != nullptr ? sinks_.status->failed() : 0;
  }
  bool writers_abandoned() const {
    return out_.abandoned() || (sinks_.status != nullptr && sinks_.status->abandoned());
  }

  // One frame through the tracker and the outputs; the caller owns the token.
  // Returns true when the run must stop (output failed or a signal).
  bool process(const Frame& f, std::int64_t arrival) {
    RtCounters& c = result_->counters;
    const std::int64_t t0 = monotonic_ns();
    ++c.frames;
    switch (f.type) {
      case FrameType::Imu: ++c.imu; break;
      case FrameType::Camera: ++c.camera; break;
      case FrameType::Resolver: ++c.resolver; break;
      case FrameType::Text: ++c.text; break;
    }
    bool have = false;
    try {
      have = tracker_.push(f, &est_);
    } catch (const std::exception&) {
      ++result_->tracker_exceptions;  // a bug, but never fatal for the stream
      have = false;
    }
    if (f.type == FrameType::Camera) relay_tracker_warning(tracker_, 0);
    bool wrote = false;
    if (have) {
      if (poses_)
        hand_to_writer(est_, arrival);
      else
        wrote = emit(est_);
    }
    const std::int64_t t1 = monotonic_ns();
    result_->processing.record(t1 - t0);
    if (f.type == FrameType::Imu)
      result_->processing_imu.record(t1 - t0);
    else if (f.type == FrameType::Camera)
      result_->processing_camera.record(t1 - t0);
    interval_->record(t1 - t0);
    if (wrote) result_->latency.record(t1 - arrival);
    if (output_errno() != 0) {
      stop_all();
      return true;
    }
    if (abort_.load(std::memory_order_relaxed)) return true;
    if (next_stats_ns_ != 0 && t1 >= next_stats_ns_) maybe_print_stats(t1);
    return false;
  }

  // A tracker's one-line warnings (Tracker::take_warning: no pose yet, and
  // why) go to stderr as they come; trackers without them are fine too.
  template <class T>
  static auto relay_tracker_warning(T& t, int) -> decltype(t.take_warning(static_cast<std::string*>(nullptr)), void()) {
    std::string w;
    if (!t.take_warning(&w)) return;
    w = "oitrack-rt: warning: " + w + "\n";
    ssize_t n = ::write(STDERR_FILENO, w.data(), w.size());
    (void)n;
  }
  template <class T>
  static void relay_tracker_warning(T&, long) {}

  void stop_all() {
    abort_.store(true);
    data_bell_.notify();
    space_bell_.notify();
    pose_space_bell_.notify();
  }

  // The pose as written: after --predict.
  void output_pose(const EstimateT& est, double* t, Vec3* p, Quat* q) const {
    *t = est.t;
    *p = est.p;
    *q = est.q;
    if (cfg_.predict_s > 0.0) {
      predict_pose(est.p, est.v, est.a, est.q, est.w_body, cfg_.predict_s, p, q);
      *t += cfg_.predict_s;
    }
  }

  // Returns true when a line was written.
  bool emit(const EstimateT& est) {
    double t;
    Vec3 p;
    Quat q;
    output_pose(est, &t, &p, &q);
    return write_pose(result_->counters, t, p, q, est.status) == Written::Yes;
  }

  // The pose line, then its status line, datagram and OpenIGTLink message.
  // Counts into c: produced / per status (every finite pose), poses (lines
  // handed to the pose output), non_finite, output_errors.
  enum class Written { Yes, NotFinite, Failed };
  Written write_pose(RtCounters& c, double t, const Vec3& p, const Quat& q, PoseStatus st) {
    char line[160];
    const int n = format_tum_line(line, sizeof line, t, p, q);
    if (n < 0) {  // never print a pose a reader would reject
      ++c.non_finite;
      return Written::NotFinite;
    }
    ++c.produced;
    ++c.by_status[status_index(st)];
    const auto len = static_cast<std::size_t>(n);
    if (!out_.write_line(line, len)) {
      if (!out_.abandoned()) ++c.output_errors;
      return Written::Failed;
    }
    ++c.poses;
    if (sinks_.status != nullptr) {
      char sl[48];
      const std::size_t m = format_status_line(sl, sizeof sl, line, len, st);
      if (!sinks_.status->write_line(sl, m) && !sinks_.status->abandoned()) ++c.output_errors;
    }
    if (sinks_.udp != nullptr) {
      char dg[176];
      const std::size_t m = format_udp_payload(dg, sizeof dg, line, len, st);
      if (m > 0) sinks_.udp->send(dg, m);
    }
    if (sinks_.extra != nullptr) sinks_.extra(sinks_.extra_ctx, t, p, q, st);
    return Written::Yes;
  }

  // ---------------------------------------------------------------- writer --
  // Estimator side: never drops (a recording is not live); waits while the
  // writer is a full ring behind, which only a slow output causes.
  void hand_to_writer(const EstimateT& est, std::int64_t arrival) {
    double t;
    Vec3 p;
    Quat q;
    output_pose(est, &t, &p, &q);
    for (;;) {
      if (QueuedPose* slot = poses_->claim()) {
        slot->t = t;
        for (int i = 0; i < 3; ++i) slot->p[i] = p[i];
        for (int i = 0; i < 4; ++i) slot->q[i] = q.coeffs()[i];
        slot->arrival_ns = arrival;
        slot->status = est.status;
        poses_->commit();
        if (poses_->size() >= kPoseBatch) pose_bell_.notify();  // one load while the writer is awake
        return;
      }
      if (abort_.load()) return;  // the output failed or a signal: the writer is not draining for us
      pose_bell_.notify();
      const auto key = pose_space_bell_.prepare_wait();
      if (poses_->size() > kPoseCapacity / 2 && !abort_.load()) pose_space_bell_.wait(key, 100000000);
      pose_space_bell_.done_wait();
    }
  }

  void writer_main() {
    writer_tid_.store(pthread_self());  // kicked at a stop (see kick())
    struct ClearTid {  // at the thread's end, under the kick mutex
      Runtime* rt;
      ~ClearTid() {
        std::lock_guard<std::mutex> lk(rt->kick_mutex_);
        rt->writer_tid_.store(0);
      }
    } clear_tid{this};
    RtCounters& wc = *w_counters_;
    bool writing = true;  // false once an output failed or was given up at a stop
    for (;;) {
      while (const QueuedPose* qp = poses_->front()) {
        const QueuedPose r = *qp;
        poses_->pop();
        if (poses_->size() <= kPoseCapacity / 2) pose_space_bell_.notify();
        if (!writing) {  // output gone: counted as not written
          ++wc.produced;
          ++wc.by_status[status_index(r.status)];
          continue;
        }
        const Written wr =
            write_pose(wc, r.t, Vec3(r.p[0], r.p[1], r.p[2]), Quat(r.q[3], r.q[0], r.q[1], r.q[2]), r.status);
        if (wr == Written::Yes) {
          w_poses_.fetch_add(1, std::memory_order_relaxed);
          result_->latency.record(monotonic_ns() - r.arrival_ns);
        }
        if (const int e = writers_errno()) {
          w_errno_.store(e, std::memory_order_release);
          writing = false;
          stop_all();
        } else if (writers_abandoned()) {
          writing = false;
        }
      }
      if (estimator_done_.load(std::memory_order_acquire) && poses_->front() == nullptr) break;
      const auto key = pose_bell_.prepare_wait();
      if (poses_->size() < kPoseBatch && !estimator_done_.load()) pose_bell_.wait(key, 100000000);
      pose_bell_.done_wait();
    }
    out_.flush();
    if (sinks_.status != nullptr) sinks_.status->flush();
    if (w_errno_.load() == 0 && writers_errno() != 0) w_errno_.store(writers_errno());
  }

  std::int64_t period_ns() const { return static_cast<std::int64_t>(cfg_.stats_period_s * 1e9); }

  void maybe_print_stats(std::int64_t now) {
    if (next_stats_ns_ == 0 || now < next_stats_ns_) return;
    const RtCounters& c = result_->counters;
    if (start_ns_ == 0) start_ns_ = now - period_ns();
    char hist[200];
    interval_->format(hist, sizeof hist);
    char line[640];
    const int n = std::snprintf(
        line, sizeof line,
        "oitrack-rt: stats %.1f s: frames %llu (imu %llu, camera %llu), poses %llu; crc %llu, lost %llu, "
        "too late (dropped) %llu, garbage %llu B; overflow %llu, queue %zu/%zu; processing %s\n",
        static_cast<double>(now - start_ns_) / 1e9, static_cast<unsigned long long>(c.frames),
        static_cast<unsigned long long>(c.imu), static_cast<unsigned long long>(c.camera),
        static_cast<unsigned long long>(poses_ ? w_poses_.load() : c.poses),
        static_cast<unsigned long long>(d_crc_.load()),
        static_cast<unsigned long long>(d_lost_.load()), static_cast<unsigned long long>(d_late_.load()),
        static_cast<unsigned long long>(d_garbage_.load()), static_cast<unsigned long long>(r_overflow_.load()),
        queue_->size(), kQueueCapacity, hist);
    if (n > 0) {
      ssize_t w = ::write(cfg_.stats_fd, line, std::min(static_cast<std::size_t>(n), sizeof line - 1));
      (void)w;
    }
    interval_->clear();
    next_stats_ns_ = now + period_ns();
  }

  Input& input_;
  TrackerT& tracker_;
  PoseWriter& out_;
  PoseSinks sinks_;
  RuntimeConfig cfg_;
  Decoder decoder_;  // reader thread only (read by run() after the join)
  std::unique_ptr<FrameQueue> queue_;
  std::unique_ptr<PoseQueue> poses_;  // recording files only: to the writer thread
  std::unique_ptr<RuntimeResult> result_;
  std::unique_ptr<LatencyHistogram> interval_;
  using ReadBuffer = std::array<std::uint8_t, 64 * 1024>;  // files: large chunks; a tty returns what it has
  std::unique_ptr<ReadBuffer> read_buf_ = std::make_unique<ReadBuffer>();
  Doorbell data_bell_, space_bell_, pose_bell_, pose_space_bell_;
  std::atomic<bool> eof_{false}, abort_{false}, consumer_done_{false}, estimator_done_{false};
  std::atomic<std::uint64_t> w_poses_{0};  // the writer's line count, for the periodic line
  std::unique_ptr<RtCounters> w_counters_;  // the writer thread's own (read after its join)
  std::atomic<int> w_errno_{0};  // the writer's output failure
  std::atomic<pthread_t> estimator_tid_{0}, reader_tid_{0}, writer_tid_{0};  // to kick (see the header comment)
  std::mutex kick_mutex_;
  std::atomic<bool> owner_{false};  // the estimator token (inline hand-off)
  EstimateT est_{};                 // owned with the token
  std::atomic<int> signal_no_{0};
  StopReason input_reason_ = StopReason::EndOfInput;  // written by the reader, read after join
  std::atomic<std::uint64_t> r_reads_{0}, r_bytes_{0}, r_queued_{0}, r_overflow_{0}, r_backpressure_{0},
      r_empty_polls_{0};
  std::atomic<std::uint64_t> d_crc_{0}, d_lost_{0}, d_late_{0}, d_garbage_{0};
  std::int64_t next_stats_ns_ = 0, start_ns_ = 0;
};

/// Blocks SIGINT and SIGTERM in the calling thread (and the threads it
/// starts afterwards) and returns a signalfd for them; SIGPIPE is ignored so
/// a closed pose reader shows as EPIPE, SIGXFSZ so that a file-size limit
/// shows as EFBIG. -1 on failure.
inline int block_stop_signals() {
  sigset_t set;
  sigemptyset(&set);
  sigaddset(&set, SIGINT);
  sigaddset(&set, SIGTERM);
  if (pthread_sigmask(SIG_BLOCK, &set, nullptr) != 0) return -1;
  ::signal(SIGPIPE, SIG_IGN);
  ::signal(SIGXFSZ, SIG_IGN);
  return signalfd(-1, &set, SFD_CLOEXEC | SFD_NONBLOCK);
}

}  // namespace oitrack::app
