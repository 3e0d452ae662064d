#pragma once
// A bounded lock-free single-producer single-consumer ring and the futex
// "doorbell" the real-time tracker's threads sleep on.
//
// The ring is a fixed array (no heap after construction, no lock). The
// producer owns `tail_`, the consumer owns `head_`; each keeps a cached copy
// of the other's index so that the common case touches only its own cache
// line. Capacity is a power of two; one element is never wasted (indices run
// freely and are masked).
//
// Waiting: the consumer of oitrack-rt first spins briefly on the ring (a
// frame usually arrives within microseconds of the previous one in a burst),
// then sleeps on a Doorbell. A Doorbell is an event count on a 32-bit futex
// word: the waiter registers itself, re-checks its condition and sleeps only
// if the condition still fails; the notifier makes a system call only when
// somebody is registered. So the steady state at full load costs no system
// call, and a sleeping consumer is woken by the kernel as soon as the
// producer publishes — there is no timed sleep anywhere that would add
// latency (the futex wait has a timeout only as a safety net).
#include <atomic>
#include <cerrno>
#include <climits>
#include <cstddef>
#include <cstdint>
#include <ctime>
#include <new>
#include <type_traits>

#include <linux/futex.h>
#include <sys/syscall.h>
#include <unistd.h>

namespace oitrack::app {

// std::hardware_destructive_interference_size would do, but GCC warns that
// it may change between compiler versions (it is part of the ABI here).
constexpr std::size_t kCacheLine = 64;

/// CPU hint inside spin loops.
inline void cpu_relax() {
#if defined(__x86_64__) || defined(__i386__)
  __builtin_ia32_pause();
#elif defined(__aarch64__)
  asm volatile("yield" ::: "memory");
#else
  std::atomic_signal_fence(std::memory_order_seq_cst);
#endif
}

inline std::int64_t monotonic_ns() {
  timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1000000000LL + ts.tv_nsec;
}

/// Event count on a futex. Pattern (waiter):
///   auto key = bell.prepare_wait();
///   if (!condition()) bell.wait(key, timeout); bell.cancel_wait();
/// Notifier, after making the condition true: bell.notify().
class Doorbell {
 public:
  /// Registers a waiter and returns the epoch to wait on. The caller must
  /// re-check its condition after this and call done_wait() afterwards.
  std::uint32_t prepare_wait() {
    waiters_.fetch_add(1, std::memory_order_seq_cst);
    return epoch_.load(std::memory_order_seq_cst);
  }
  /// Sleeps until notify() moved the epoch past `key` (or the timeout, or a
  /// signal). Returns at once if it already moved.
  void wait(std::uint32_t key, std::int64_t timeout_ns) {
    timespec ts;
    ts.tv_sec = static_cast<time_t>(timeout_ns / 1000000000LL);
    ts.tv_nsec = static_cast<long>(timeout_ns % 1000000000LL);
    syscall(SYS_futex, reinterpret_cast<std::uint32_t*>(&epoch_), FUTEX_WAIT_PRIVATE, key, &ts, nullptr, 0);
  }
  void done_wait() { waiters_.fetch_sub(1, std::memory_order_seq_cst); }

  /// Wakes the waiters if there are any. Cheap (one load) when nobody waits.
  void notify() {
    std::atomic_thread_fence(std::memory_order_seq_cst);
    if (waiters_.load(std::memory_order_relaxed) == 0) return;
    epoch_.fetch_add(1, std::memory_order_seq_cst);
    syscall(SYS_futex, reinterpret_cast<std::uint32_t*>(&epoch_), FUTEX_WAKE_PRIVATE, INT_MAX, nullptr, nullptr, 0);
    ++wakeups_;
  }
  /// How many notify() calls made a system call (owned by the notifier).
  std::uint64_t wakeups() const { return wakeups_; }

 private:
  static_assert(sizeof(std::atomic<std::uint32_t>) == sizeof(std::uint32_t), "futex word must be 32 bits");
  std::atomic<std::uint32_t> epoch_{0};
  std::atomic<std::uint32_t> waiters_{0};
  std::uint64_t wakeups_ = 0;
};

/// Bounded SPSC ring of trivially copyable T with capacity N (a power of two).
template <class T, std::size_t N>
class SpscQueue {
  static_assert(N >= 2 && (N & (N - 1)) == 0, "capacity must be a power of two");
  static_assert(std::is_trivially_copyable<T>::value, "T is copied through the ring");

 public:
  static constexpr std::size_t kCapacity = N;

  // --- producer side -------------------------------------------------------
  /// Copies v in; false (nothing written) when the ring is full.
  bool try_push(const T& v) {
    const std::size_t t = tail_.load(std::memory_order_relaxed);
    if (t - head_cache_ >= N) {
      head_cache_ = head_.load(std::memory_order_acquire);
      if (t - head_cache_ >= N) return false;
    }
    slots_[t & (N - 1)] = v;
    tail_.store(t + 1, std::memory_order_release);
    const std::size_t depth = t + 1 - head_cache_;
    if (depth > high_water_) high_water_ = depth;
    return true;
  }
  /// Zero-copy variant: a slot to fill, or nullptr when full; then commit().
  T* claim() {
    const std::size_t t = tail_.load(std::memory_order_relaxed);
    if (t - head_cache_ >= N) {
      head_cache_ = head_.load(std::memory_order_acquire);
      if (t - head_cache_ >= N) return nullptr;
    }
    return &slots_[t & (N - 1)];
  }
  void commit() {
    const std::size_t t = tail_.load(std::memory_order_relaxed);
    tail_.store(t + 1, std::memory_order_release);
    const std::size_t depth = t + 1 - head_cache_;
    if (depth > high_water_) high_water_ = depth;
  }
  bool full() const { return tail_.load(std::memory_order_relaxed) - head_.load(std::memory_order_acquire) >= N; }
  /// Largest depth the producer has seen (producer-owned; an upper bound).
  std::size_t high_water() const { return high_water_; }

  // --- consumer side -------------------------------------------------------
  /// Pointer to the oldest element or nullptr when empty; release with pop().
  const T* front() {
    const std::size_t h = head_.load(std::memory_order_relaxed);
    if (h == tail_cache_) {
      tail_cache_ = tail_.load(std::memory_order_acquire);
      if (h == tail_cache_) return nullptr;
    }
    return &slots_[h & (N - 1)];
  }
  void pop() { head_.store(head_.load(std::memory_order_relaxed) + 1, std::memory_order_release); }
  bool try_pop(T* out) {
    const T* p = front();
    if (p == nullptr) return false;
    *out = *p;
    pop();
    return true;
  }

  // --- either side ---------------------------------------------------------
  bool empty() const { return head_.load(std::memory_order_acquire) == tail_.load(std::memory_order_acquire); }
  std::size_t size() const { return tail_.load(std::memory_order_acquire) - head_.load(std::memory_order_acquire); }

 private:
  alignas(kCacheLine) std::atomic<std::size_t> head_{0};  // consumer writes
  std::size_t tail_cache_ = 0;                            // consumer's copy of tail_
  alignas(kCacheLine) std::atomic<std::size_t> tail_{0};  // producer writes
  std::size_t head_cache_ = 0;                            // producer's copy of head_
  std::size_t high_water_ = 0;
  alignas(kCacheLine) T slots_[N];
};

}  // namespace oitrack::app
