#pragma once
// Timing statistics of the real-time tracker without heap or locks: a fixed
// log-linear histogram (HDR-style) of nanosecond durations and plain
// counters. Percentiles are read from the histogram with a relative error
// below 1/(2·kSub) ≈ 1.6 %; min, max and mean are exact.
#include <algorithm>
#include <array>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <limits>

namespace oitrack::app {

class LatencyHistogram {
 public:
  // Values below kSub ns get one bucket each; above, every power of two is
  // split into kSub buckets. 2^40 ns ≈ 18 min caps the range.
  static constexpr int kSubBits = 5;
  static constexpr int kSub = 1 << kSubBits;
  static constexpr int kOctaves = 40 - kSubBits + 1;
  static constexpr int kBuckets = kSub + kOctaves * kSub;

  void record(std::int64_t ns) {
    if (ns < 0) ns = 0;
    const auto v = static_cast<std::uint64_t>(ns);
    ++counts_[static_cast<std::size_t>(index(v))];
    ++n_;
    sum_ += v;
    if (v < min_) min_ = v;
    if (v > max_) max_ = v;
  }

  void clear() {
    counts_.fill(0);
    n_ = 0;
    sum_ = 0;
    min_ = std::numeric_limits<std::uint64_t>::max();
    max_ = 0;
  }

  void merge(const LatencyHistogram& o) {
    for (int i = 0; i < kBuckets; ++i) counts_[static_cast<std::size_t>(i)] += o.counts_[static_cast<std::size_t>(i)];
    n_ += o.n_;
    sum_ += o.sum_;
    min_ = std::min(min_, o.min_);
    max_ = std::max(max_, o.max_);
  }

  std::uint64_t count() const { return n_; }
  std::uint64_t min() const { return n_ ? min_ : 0; }
  std::uint64_t max() const { return max_; }
  double mean() const { return n_ ? static_cast<double>(sum_) / static_cast<double>(n_) : 0.0; }

  /// The p-quantile (p in [0, 1]) in ns: the midpoint of the bucket that
  /// holds it, clamped to [min, max]. 0 when empty.
  std::uint64_t percentile(double p) const {
    if (n_ == 0) return 0;
    if (p <= 0.0) return min();
    if (p >= 1.0) return max_;
    const auto rank = static_cast<std::uint64_t>(p * static_cast<double>(n_ - 1)) + 1;  // 1-based
    std::uint64_t seen = 0;
    for (int i = 0; i < kBuckets; ++i) {
      seen += counts_[static_cast<std::size_t>(i)];
      if (seen >= rank) {
        const std::uint64_t lo = lower(i), hi = lower(i + 1);
        const std::uint64_t mid = lo + (hi - lo) / 2;
        return std::clamp(mid, min(), max_);
      }
    }
    return max_;
  }

  /// Bucket of a value (exposed for tests).
  static int index(std::uint64_t v) {
    if (v < static_cast<std::uint64_t>(kSub)) return static_cast<int>(v);
    const int msb = 63 - __builtin_clzll(v);  // ≥ kSubBits
    int octave = msb - kSubBits + 1;
    if (octave > kOctaves) return kBuckets - 1;
    const auto sub = static_cast<int>((v >> (msb - kSubBits)) & (kSub - 1));
    return kSub * octave + sub;
  }
  /// Smallest value in bucket i.
  static std::uint64_t lower(int i) {
    if (i < kSub) return static_cast<std::uint64_t>(i);
    const int octave = i / kSub, sub = i % kSub;
    const int msb = octave + kSubBits - 1;
    return (std::uint64_t{1} << msb) | (static_cast<std::uint64_t>(sub) << (msb - kSubBits));
  }

  /// "n 1234, mean 5.3 us, p50 5.1 us, p90 …" into buf (no heap). Returns the length.
  int format(char* buf, std::size_t cap) const {
    auto us = [](std::uint64_t ns) { return static_cast<double>(ns) / 1000.0; };
    const int k =
        std::snprintf(buf, cap, "n %llu, mean %.1f us, p50 %.1f us, p90 %.1f us, p99 %.1f us, p99.9 %.1f us, max %.1f us",
                      static_cast<unsigned long long>(n_), mean() / 1000.0, us(percentile(0.5)), us(percentile(0.9)),
                      us(percentile(0.99)), us(percentile(0.999)), us(max()));
    return k < 0 ? 0 : std::min(k, static_cast<int>(cap) - 1);
  }

 private:
  std::array<std::uint64_t, kBuckets> counts_{};
  std::uint64_t n_ = 0;
  std::uint64_t sum_ = 0;
  std::uint64_t min_ = std::numeric_limits<std::uint64_t>::max();
  std::uint64_t max_ = 0;
};

/// Counters of the estimator thread (owned by it; read by others only after
/// it finished, or as a torn-but-harmless snapshot for the periodic line).
struct RtCounters {
  std::uint64_t frames = 0;          // popped from the queue
  std::uint64_t imu = 0, camera = 0, resolver = 0, text = 0;
  std::uint64_t poses = 0;           // pose lines written (at the end: whole lines that reached the output)
  std::uint64_t produced = 0;        // finite poses the tracker gave for the outputs
  std::uint64_t not_written = 0;     // produced − poses: output failed, or a stalled consumer at a stop
  std::uint64_t status_lines = 0;    // --status lines written
  std::uint64_t by_status[3] = {0, 0, 0};  // produced poses by status: OK, COASTING, INVALID
  std::uint64_t non_finite = 0;      // estimates not written because not finite
  std::uint64_t output_errors = 0;   // failed line writes (pose or status stream)
  std::uint64_t wakeups = 0;         // futex sleeps of the consumer
};

/// Counters of the reader thread, published with relaxed atomics so the
/// estimator's periodic line can show them.
struct ReaderCounters {
  std::uint64_t reads = 0;           // successful read(2) calls
  std::uint64_t bytes = 0;
  std::uint64_t queued = 0;          // frames pushed into the queue
  std::uint64_t overflow = 0;        // live input, queue full: frame dropped
  std::uint64_t backpressure = 0;    // file input, queue full: producer waited
  std::uint64_t empty_polls = 0;     // --busy-poll: polls that found nothing
};

}  // namespace oitrack::app
