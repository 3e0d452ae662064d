#pragma once
// The writer thread as a decorator of a PoseSink: write() copies the pose
// into a preallocated SPSC ring and returns; one thread of its own takes the
// poses out in order and writes them to the inner sink, which therefore
// sees a single thread. oitrack-rt uses it for recording files, so the
// estimator — the replay's bottleneck — only estimates, while formatting and
// write(2) run beside it.
//
//  * Batching: the writer sleeps on a futex Doorbell until kBatch poses wait
//    (or the run ends), so a replay costs one wake-up per kBatch poses.
//  * Never drops: a full ring blocks write() (a recording is not live) until
//    the writer drained half of it; only a slow output causes that.
//  * At a stop (StopControl) write() gives up waiting; after an inner
//    failure the writer publishes it (error()) and requests the stop. The
//    writer is enrolled with the ThreadKicker, so a stop interrupts it in a
//    write(2) on a stalled consumer.
//  * flush() ends the writer: everything queued is written, the inner sink
//    flushed, the thread joined. No heap and no lock after start().
#include <atomic>
#include <cstddef>
#include <memory>
#include <thread>

#include "oitrack/app/pose_sink.hpp"
#include "oitrack/app/signals.hpp"
#include "oitrack/app/spsc_queue.hpp"

namespace oitrack::app {

class ThreadedSink final : public PoseSink {
 public:
  static constexpr std::size_t kCapacity = 4096;
  static constexpr std::size_t kBatch = 256;  // the writer sleeps until this many poses wait
  using Ring = SpscQueue<PoseRecord, kCapacity>;

  ThreadedSink(PoseSink& inner, StopControl& stop, ThreadKicker* kicker = nullptr)
      : inner_(inner), stop_(stop), kicker_(kicker), ring_(std::make_unique<Ring>()) {
    stop_.wake_on_stop(space_bell_);
  }
  ThreadedSink(const ThreadedSink&) = delete;
  ThreadedSink& operator=(const ThreadedSink&) = delete;
  ~ThreadedSink() override {
    if (thread_.joinable()) flush();
  }

  void start() {
    if (!thread_.joinable()) thread_ = std::thread([this] { writer_main(); });
  }

  /// Producer side (one thread). False when the pose was not queued (a stop).
  bool write(const PoseRecord& pose) override {
    for (;;) {
      if (PoseRecord* slot = ring_->claim()) {
        *slot = pose;
        slot->tum_line = {};
        ring_->commit();
        if (ring_->size() >= kBatch) bell_.notify();  // one load while the writer is awake
        return true;
      }
      if (stop_.requested()) return false;  // the writer is not draining for us
      bell_.notify();
      const auto key = space_bell_.prepare_wait();
      if (ring_->size() > kCapacity / 2 && !stop_.requested()) space_bell_.wait(key, 100000000);
      space_bell_.done_wait();
    }
  }

  void flush() override {
    if (!thread_.joinable()) return;
    done_.store(true, std::memory_order_release);
    bell_.notify();
    thread_.join();
  }

  /// The inner sink's failure, as the writer published it.
  int error() const override { return error_.load(std::memory_order_acquire); }

 private:
  void writer_main() {
    ThreadKicker::Enrolment enrolled = kicker_ != nullptr ? kicker_->enrol(ThreadKicker::kWriter)
                                                          : ThreadKicker::Enrolment(nullptr, 0);
    for (;;) {
      while (const PoseRecord* p = ring_->front()) {
        const PoseRecord r = *p;
        ring_->pop();
        if (ring_->size() <= kCapacity / 2) space_bell_.notify();
        inner_.write(r);
        if (error_.load(std::memory_order_relaxed) == 0) {
          if (const int e = inner_.error()) {
            error_.store(e, std::memory_order_release);
            stop_.request();
          }
        }
      }
      if (done_.load(std::memory_order_acquire) && ring_->front() == nullptr) break;
      const auto key = bell_.prepare_wait();
      if (ring_->size() < kBatch && !done_.load()) bell_.wait(key, 100000000);
      bell_.done_wait();
    }
    inner_.flush();
    if (error_.load() == 0 && inner_.error() != 0) error_.store(inner_.error(), std::memory_order_release);
  }

  PoseSink& inner_;
  StopControl& stop_;
  ThreadKicker* kicker_;
  std::unique_ptr<Ring> ring_;
  Doorbell bell_, space_bell_;
  std::atomic<bool> done_{false};
  std::atomic<int> error_{0};
  std::thread thread_;
};

}  // namespace oitrack::app
