#pragma once
// All outputs of a run as one PoseSink: the pose stream leads, the --status
// stream follows it line for line, and the other sinks (UDP, OpenIGTLink, …)
// get every pose the pose stream took, through a FanoutSink.
//
//  * The TUM line is formatted once here and handed to every stream with the
//    pose (PoseRecord::tum_line): a pose it cannot print (not finite) goes
//    nowhere and is counted.
//  * A pose the pose stream did not take goes nowhere else either; once a
//    stream failed or was given up at a stop, nothing more is written and
//    later poses count as not written.
//  * At the end (finish()), after a failed pose stream, the status stream is
//    cut back to the lines of the poses that reached it.
// Whoever writes (one thread at a time) owns the counters; written() is
// readable from any thread, for the periodic --stats line.
#include <atomic>
#include <cstdint>
#include <memory>
#include <string_view>

#include "oitrack/app/line_sinks.hpp"
#include "oitrack/app/pose_sink.hpp"
#include "oitrack/app/rt_stats.hpp"
#include "oitrack/app/spsc_queue.hpp"

namespace oitrack::app {

class PoseOutputs final : public PoseSink {
 public:
  explicit PoseOutputs(PoseWriter& poses) : tum_(poses, LineSink::Lines::Tum) {}
  PoseOutputs(const PoseOutputs&) = delete;
  PoseOutputs& operator=(const PoseOutputs&) = delete;

  /// --status (at start-up).
  void set_status(PoseWriter& w) { status_ = std::make_unique<LineSink>(w, LineSink::Lines::Status); }
  /// A further sink (at start-up). False when there is no room.
  bool add(PoseSink& s) { return rest_.add(s); }

  /// A write(2) blocked by a stalled consumer is given up once *stop is set
  /// and the write interrupted (PoseWriter::set_stop_flag).
  void set_stop_flag(const std::atomic<bool>* stop) {
    tum_.writer().set_stop_flag(stop);
    if (status_) status_->writer().set_stop_flag(stop);
  }

  bool write(const PoseRecord& pose) override {
    if (!writing_) {  // an output gone: counted as not written
      count_produced(pose.status);
      return false;
    }
    char line[160];
    const int n = format_tum_line(line, sizeof line, pose.t, pose.position(), pose.attitude());
    if (n < 0) {  // never print a pose a reader would reject
      ++non_finite_;
      return false;
    }
    count_produced(pose.status);
    PoseRecord r = pose;
    r.tum_line = std::string_view(line, static_cast<std::size_t>(n));
    const bool ok = tum_.write(r);
    if (ok) {
      written_.store(written_.load(std::memory_order_relaxed) + 1, std::memory_order_relaxed);
      if (status_ && !status_->write(r) && !status_->abandoned()) ++output_errors_;
      rest_.write(r);
      latency_.record(monotonic_ns() - pose.arrival_ns);
    } else if (!tum_.abandoned()) {
      ++output_errors_;
    }
    if (error() != 0 || abandoned()) writing_ = false;
    return ok;
  }

  bool ready() const override { return tum_.ready() && (!status_ || status_->ready()); }
  void flush() override {
    tum_.flush();
    if (status_) status_->flush();
    rest_.flush();
  }
  /// The pose stream's failure first, then the status stream's.
  int error() const override {
    if (const int e = tum_.error()) return e;
    return status_ ? status_->error() : 0;
  }
  bool abandoned() const override { return tum_.abandoned() || (status_ && status_->abandoned()); }

  /// After the last write and flush(): keeps the status stream line-parallel
  /// and fills c's pose counters (produced, by_status, poses, status_lines,
  /// not_written, non_finite, output_errors).
  void finish(RtCounters* c) {
    if (status_ && tum_.error() != 0) status_->writer().keep_first_lines(tum_.writer().lines_written());
    c->produced = produced_;
    for (std::size_t k = 0; k < 3; ++k) c->by_status[k] = by_status_[k];
    c->non_finite = non_finite_;
    c->output_errors = output_errors_;
    c->poses = tum_.writer().lines_written();
    c->status_lines = status_ ? status_->writer().lines_written() : 0;
    c->not_written = c->produced > c->poses ? c->produced - c->poses : 0;
  }

  /// Pose lines handed to the pose stream so far (any thread).
  std::uint64_t written() const { return written_.load(std::memory_order_relaxed); }
  /// read(2) return → pose written, per pose (read after the run).
  const LatencyHistogram& latency() const { return latency_; }

 private:
  void count_produced(PoseStatus s) {
    ++produced_;
    ++by_status_[status_index(s)];
  }

  LineSink tum_;
  std::unique_ptr<LineSink> status_;
  FanoutSink rest_;
  bool writing_ = true;
  std::uint64_t produced_ = 0, non_finite_ = 0, output_errors_ = 0;
  std::uint64_t by_status_[3] = {0, 0, 0};
  std::atomic<std::uint64_t> written_{0};
  LatencyHistogram latency_;
};

}  // namespace oitrack::app
