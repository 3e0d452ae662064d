#pragma once
// `--stats [S]`: one line every S seconds on stderr while the run goes on:
// frames, poses, the decoder's and the ring's troubles, and the processing
// time per frame since the previous line. The estimator token's owner prints
// it (between frames, or while it waits for one, so a silent device still
// gets its lines); formatted on the stack, one write(2), no heap.
#include <unistd.h>

#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <memory>

#include "oitrack/app/frame_reader.hpp"
#include "oitrack/app/pose_outputs.hpp"
#include "oitrack/app/rt_stats.hpp"

namespace oitrack::app {

class StatsPrinter {
 public:
  /// period_s ≤ 0: no lines (every call is then a cheap no-op).
  StatsPrinter(double period_s, int fd, const FrameReader& reader, const FrameRing& ring, const PoseOutputs& outputs)
      : period_ns_(static_cast<std::int64_t>(period_s * 1e9)), fd_(fd), reader_(reader), ring_(ring),
        outputs_(outputs) {}

  bool enabled() const { return period_ns_ > 0; }
  void start(std::int64_t now) {
    if (enabled()) next_ns_ = now + period_ns_;
  }
  bool due(std::int64_t now) const { return next_ns_ != 0 && now >= next_ns_; }

  /// One frame's processing time, for the next line's histogram.
  void record(std::int64_t ns) { interval_->record(ns); }

  /// Prints the line if it is due; `c` holds the estimator's frame counters.
  void maybe_print(std::int64_t now, const RtCounters& c) {
    if (!due(now)) return;
    if (start_ns_ == 0) start_ns_ = now - period_ns_;
    const DecoderStats d = reader_.live_decoder_stats();
    char hist[200];
    interval_->format(hist, sizeof hist);
    char line[640];
    const int n = std::snprintf(
        line, sizeof line,
        "oitrack-rt: stats %.1f s: frames %llu (imu %llu, camera %llu), poses %llu; crc %llu, lost %llu, "
        "too late (dropped) %llu, garbage %llu B; overflow %llu, queue %zu/%zu; processing %s\n",
        static_cast<double>(now - start_ns_) / 1e9, static_cast<unsigned long long>(c.frames),
        static_cast<unsigned long long>(c.imu), static_cast<unsigned long long>(c.camera),
        static_cast<unsigned long long>(outputs_.written()), static_cast<unsigned long long>(d.crc_errors),
        static_cast<unsigned long long>(d.lost), static_cast<unsigned long long>(d.late_dropped),
        static_cast<unsigned long long>(d.garbage_bytes),
        static_cast<unsigned long long>(reader_.counters().overflow), ring_.queue.size(), kQueueCapacity, hist);
    if (n > 0) {
      ssize_t w = ::write(fd_, line, std::min(static_cast<std::size_t>(n), sizeof line - 1));
      (void)w;
    }
    interval_->clear();
    next_ns_ = now + period_ns_;
  }

 private:
  const std::int64_t period_ns_;
  const int fd_;
  const FrameReader& reader_;
  const FrameRing& ring_;
  const PoseOutputs& outputs_;
  std::unique_ptr<LatencyHistogram> interval_ = std::make_unique<LatencyHistogram>();
  std::int64_t next_ns_ = 0, start_ns_ = 0;
};

}  // namespace oitrack::app
