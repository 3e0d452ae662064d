#pragma once
// Frames → poses: the estimator stage of oitrack-rt.
//
//   pop a frame (or take one inline from the reader) → Tracker::push →
//   the pose after --predict → PoseSink::write
//
// The token: an atomic says who owns the estimator (tracker, sink, counters).
// The estimator thread takes it while it drains the ring; the reader takes
// it for the inline hand-off (frame_reader.hpp) only while the ring is
// empty, so frames are still processed in arrival order.
//
// Waiting (the latency-relevant choice): the estimator spins on the ring for
// up to spin_ns (50 µs by default) after its last frame — inside a burst
// (a CAMERA frame and the IMU frames it came with) the next frame is there
// long before that — and then sleeps on a futex Doorbell that the reader
// rings after each push; a sleeping consumer therefore costs the reader one
// futex_wake, and there is no timed sleep anywhere in the path (the futex
// wait has a 100 ms timeout only to serve --stats and as a safety net).
//
// Stops: end of input (everything queued is processed first), a failed
// sink (PoseSink::error) or a signal (the frame in hand is finished, the
// ring is not drained). The sink is flushed under the token at the end.
#include <unistd.h>

#include <atomic>
#include <cstdint>
#include <exception>
#include <memory>
#include <string>

#include "oitrack/app/frame_reader.hpp"
#include "oitrack/app/pose_output.hpp"
#include "oitrack/app/pose_sink.hpp"
#include "oitrack/app/rt_stats.hpp"
#include "oitrack/app/signals.hpp"
#include "oitrack/app/stats_printer.hpp"

namespace oitrack::app {

/// What the estimator counts and times (read after the run).
struct EstimatorStats {
  RtCounters counters;                 // frames, by type, wakeups
  LatencyHistogram processing;         // Tracker::push + the pose's way into the sink, per frame
  LatencyHistogram processing_imu;     // the same, IMU frames only
  LatencyHistogram processing_camera;  // the same, CAMERA frames only
  std::uint64_t tracker_exceptions = 0;
  std::uint64_t inline_frames = 0;  // frames the reader processed itself (inline hand-off)
};

/// TrackerT needs `bool push(const Frame&, EstimateT*)`; EstimateT needs t,
/// p, v, a, q, w_body and status (a PoseStatus).
template <class TrackerT, class EstimateT>
class EstimatorLoop {
 public:
  struct Config {
    double predict_s = 0.0;
    std::int64_t spin_ns = 50000;
  };

  EstimatorLoop(TrackerT& tracker, FrameRing& ring, PoseSink& sink, StopControl& stop, SignalWatcher& signals,
                ThreadKicker& kicker, StatsPrinter& stats, Config cfg)
      : tracker_(tracker), ring_(ring), sink_(sink), stop_(stop), signals_(signals), kicker_(kicker), stats_(stats),
        cfg_(cfg) {}

  /// The estimator thread's body, until the end of input or a stop.
  void run() {
    for (;;) {
      const QueuedFrame* qf = wait_front();
      if (qf == nullptr) break;
      own();
      bool stop = false;
      // Drain what is queued while holding the token (the reader meanwhile
      // queues behind us), then give it back before waiting.
      while (qf != nullptr && !stop) {
        stop = process(qf->frame, qf->arrival_ns);
        ring_.queue.pop();
        if (ring_.queue.size() <= kLowWater) ring_.space.notify();  // one load unless the reader waits
        qf = ring_.queue.front();
      }
      release();
      if (stop) break;
    }
    own_at_stop();  // the reader may still be inside try_inline after a stop
    sink_.flush();
    release();
  }

  /// Reader thread: processes `f` itself if the estimator is idle: the ring
  /// empty (nothing earlier pending) and the token free. The ring is checked
  /// again while holding the token, since only the reader pushes. Not while
  /// the sink would block (a stalled consumer): the reader must keep
  /// draining the input, so the frame goes to the ring as before.
  bool try_inline(const Frame& f, std::int64_t arrival) {
    if (ring_.queue.front() != nullptr || !try_own()) return false;
    if (ring_.queue.front() != nullptr || !sink_.ready()) {
      release();
      return false;
    }
    if (!stop_.requested()) {
      ++stats_out_->inline_frames;
      process(f, arrival);
    }
    release();
    return true;
  }

  EstimatorStats& stats() { return *stats_out_; }

 private:
  const QueuedFrame* wait_front() {
    std::int64_t spin_start = 0;
    for (unsigned spins = 0;; ++spins) {
      if (const QueuedFrame* p = ring_.queue.front()) return p;
      if (stop_.requested()) return nullptr;
      if (ring_.eof.load(std::memory_order_acquire)) return ring_.queue.front();
      if ((spins & 63u) == 0) {
        const std::int64_t now = monotonic_ns();
        if (spins == 0) spin_start = now;
        if (stats_.enabled() && try_own()) {  // the printer is owned with the token
          stats_.maybe_print(now, stats_out_->counters);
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
      const auto key = ring_.data.prepare_wait();
      if (ring_.queue.front() == nullptr && !ring_.eof.load() && !stop_.requested()) {
        ++stats_out_->counters.wakeups;
        ring_.data.wait(key, 100000000);
      }
      ring_.data.done_wait();
      if (ring_.queue.front() == nullptr) signals_.watch(0);  // woken without a frame
      spins = static_cast<unsigned>(-1);  // restart the spin phase
    }
  }

  // One frame through the tracker and into the sink; the caller owns the
  // token. Returns true when the run must stop (a sink failed or a signal).
  bool process(const Frame& f, std::int64_t arrival) {
    EstimatorStats& s = *stats_out_;
    RtCounters& c = s.counters;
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
      ++s.tracker_exceptions;  // a bug, but never fatal for the stream
      have = false;
    }
    if (f.type == FrameType::Camera) relay_tracker_warning(tracker_, 0);
    if (have) sink_.write(output_pose(est_, arrival));
    const std::int64_t t1 = monotonic_ns();
    s.processing.record(t1 - t0);
    if (f.type == FrameType::Imu)
      s.processing_imu.record(t1 - t0);
    else if (f.type == FrameType::Camera)
      s.processing_camera.record(t1 - t0);
    stats_.record(t1 - t0);
    if (sink_.error() != 0) {
      stop_.request();
      return true;
    }
    if (stop_.requested()) return true;
    if (stats_.due(t1)) stats_.maybe_print(t1, c);
    return false;
  }

  // The pose as written: after --predict.
  PoseRecord output_pose(const EstimateT& est, std::int64_t arrival) const {
    if (cfg_.predict_s <= 0.0) return make_pose_record(est.t, est.p, est.q, est.status, arrival);
    Vec3 p;
    Quat q;
    predict_pose(est.p, est.v, est.a, est.q, est.w_body, cfg_.predict_s, &p, &q);
    return make_pose_record(est.t + cfg_.predict_s, p, q, est.status, arrival);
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
      if (stop_.requested()) kicker_.kick(ThreadKicker::kReader);
      ::poll(nullptr, 0, 20);
    }
  }
  void release() { owner_.store(false, std::memory_order_release); }

  TrackerT& tracker_;
  FrameRing& ring_;
  PoseSink& sink_;
  StopControl& stop_;
  SignalWatcher& signals_;
  ThreadKicker& kicker_;
  StatsPrinter& stats_;  // owned with the token
  const Config cfg_;
  std::unique_ptr<EstimatorStats> stats_out_ = std::make_unique<EstimatorStats>();
  std::atomic<bool> owner_{false};  // the token
  EstimateT est_{};                 // owned with the token
};

}  // namespace oitrack::app
