#pragma once
// oitrack-rt's real-time pipeline, built from its stages, read top-down:
//
//   bytes → frames    FrameReader (frame_reader.hpp), the reader thread:
//                     poll(2)/read(2) → wire decoder → inline hand-off or
//                     the SPSC FrameRing
//   frames → poses    EstimatorLoop (estimator_loop.hpp), the calling
//                     thread: Tracker::push → --predict → PoseSink::write
//   poses → outputs   PoseOutputs (pose_outputs.hpp): the TUM stream, then
//                     --status, UDP, OpenIGTLink; for a recording file
//                     behind a ThreadedSink (threaded_sink.hpp), the writer
//                     thread, so that the estimator only estimates
//   stopping          StopControl, signals and kicks (signals.hpp)
//   --stats           StatsPrinter (stats_printer.hpp)
//
// No heap and no lock after start-up: the rings, the decoder, the histograms
// and the output buffers are all preallocated; the only shared state is the
// rings' indices and a few atomics. The sinks see one thread at a time: the
// estimator token's owner for a live input, the writer thread for a file.
#include <cstdint>
#include <memory>
#include <thread>

#include "oitrack/app/estimator_loop.hpp"
#include "oitrack/app/frame_reader.hpp"
#include "oitrack/app/input.hpp"
#include "oitrack/app/pose_outputs.hpp"
#include "oitrack/app/rt_stats.hpp"
#include "oitrack/app/signals.hpp"
#include "oitrack/app/stats_printer.hpp"
#include "oitrack/app/threaded_sink.hpp"

namespace oitrack::app {

struct RuntimeConfig {
  Handoff handoff = Handoff::Inline;
  bool busy_poll = false;       // live input: poll(2) without sleeping (frame_reader.hpp)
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
  LatencyHistogram processing;  // Tracker::push + the pose's way into the sink, per frame
  LatencyHistogram processing_imu;     // the same, IMU frames only
  LatencyHistogram processing_camera;  // the same, CAMERA frames only
  LatencyHistogram latency;     // read(2) return → pose written, per pose
  std::uint64_t tracker_exceptions = 0;
  std::uint64_t inline_frames = 0;  // frames the reader processed itself (inline hand-off)
  bool writer_thread = false;       // poses went through the writer thread (recording files)
};

/// Input → FrameReader → EstimatorLoop<TrackerT, EstimateT> → PoseOutputs.
template <class TrackerT, class EstimateT>
class Runtime {
 public:
  Runtime(Input& input, int n_cameras, TrackerT& tracker, PoseOutputs& outputs, RuntimeConfig cfg)
      : input_(input), outputs_(outputs), signals_(cfg.signal_fd, stop_) {
    stop_.wake_on_stop(ring_->data);
    stop_.wake_on_stop(ring_->space);
    outputs_.set_stop_flag(stop_.flag());
    reader_ = std::make_unique<FrameReader>(input, n_cameras, *ring_, stop_, signals_, kicker_, cfg.handoff,
                                            cfg.busy_poll);
    stats_ = std::make_unique<StatsPrinter>(cfg.stats_period_s, cfg.stats_fd, *reader_, *ring_, outputs_);
    if (!input_.live()) writer_ = std::make_unique<ThreadedSink>(outputs_, stop_, &kicker_);
    PoseSink& sink = writer_ ? static_cast<PoseSink&>(*writer_) : outputs_;
    estimator_ = std::make_unique<Estimator>(tracker, *ring_, sink, stop_, signals_, kicker_, *stats_,
                                             typename Estimator::Config{cfg.predict_s, cfg.spin_ns});
  }

  /// Runs the stages to the end; the calling thread is the estimator.
  /// `before_reader` runs on the calling thread just before the reader thread
  /// is started (e.g. to switch to SCHED_FIFO so that it inherits it).
  template <class F>
  RuntimeResult& run(F&& before_reader) {
    install_kick_handler();
    before_reader();
    stats_->start(monotonic_ns());
    ThreadKicker::Enrolment estimator_enrolled = kicker_.enrol(ThreadKicker::kEstimator);
    if (writer_) writer_->start();
    std::thread reader([this] {
      reader_->run([this](const Frame& f, std::int64_t arrival) { return estimator_->try_inline(f, arrival); });
    });
    estimator_->run();  // ends with the sink flushed (the writer thread joined)
    RuntimeResult& r = *result_;
    r.writer_thread = writer_ != nullptr;
    const int err = writer_ ? writer_->error() : outputs_.error();
    if (err != 0)
      r.reason = err == EPIPE ? StopReason::OutputClosed : StopReason::OutputError;
    else if (stop_.requested()) {
      r.reason = StopReason::Signal;
      r.signal = stop_.signal();
    }
    const EstimatorStats& es = estimator_->stats();
    r.counters = es.counters;
    outputs_.finish(&r.counters);  // the pose counters
    r.processing = es.processing;
    r.processing_imu = es.processing_imu;
    r.processing_camera = es.processing_camera;
    r.tracker_exceptions = es.tracker_exceptions;
    r.inline_frames = es.inline_frames;
    r.latency = outputs_.latency();
    estimator_enrolled.leave();
    reader_->consumer_done();
    reader.join();
    r.decoder = reader_->decoder_stats();
    r.reader = reader_->counters();
    r.queue_high_water = ring_->queue.high_water();
    r.read_errno = reader_->read_errno();
    if (r.reason == StopReason::None) r.reason = reader_->reason();
    return r;
  }
  RuntimeResult& run() {
    return run([] {});
  }

 private:
  using Estimator = EstimatorLoop<TrackerT, EstimateT>;

  Input& input_;
  PoseOutputs& outputs_;
  StopControl stop_;
  SignalWatcher signals_;
  ThreadKicker kicker_;
  std::unique_ptr<FrameRing> ring_ = std::make_unique<FrameRing>();
  std::unique_ptr<FrameReader> reader_;
  std::unique_ptr<StatsPrinter> stats_;
  std::unique_ptr<ThreadedSink> writer_;  // recording files only: the writer thread
  std::unique_ptr<Estimator> estimator_;
  std::unique_ptr<RuntimeResult> result_ = std::make_unique<RuntimeResult>();
};

}  // namespace oitrack::app
