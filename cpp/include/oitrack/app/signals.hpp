#pragma once
// How a run of oitrack-rt stops: the stop flag every stage reads, SIGINT /
// SIGTERM from a signalfd, and the kick that interrupts a blocked write(2).
//
// SIGINT/SIGTERM (blocked in all threads by block_stop_signals(), taken from
// a signalfd by the reader): the estimator finishes the frame in hand and
// stops without draining the ring. A consumer that has stopped reading is
// not waited for: a thread blocked in write(2) on it is interrupted with
// kick_signal() (a handler without SA_RESTART, so write(2) returns EINTR),
// every 50 ms until the run is over, and PoseWriter gives that line and the
// rest up; they are counted as not written. Nothing is kicked before a stop,
// so the pose path has no extra system call. A second signal while stopping
// exits at once.
#include <poll.h>
#include <pthread.h>
#include <signal.h>
#include <sys/signalfd.h>
#include <unistd.h>

#include <atomic>
#include <mutex>

#include "oitrack/app/spsc_queue.hpp"

namespace oitrack::app {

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

/// Interrupts a write(2) blocked on a stalled consumer at a stop. Its
/// handler does nothing.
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

/// The run's stop: a flag, the signal that set it, and the doorbells whose
/// sleepers must see it at once.
class StopControl {
 public:
  static constexpr int kMaxBells = 4;

  /// At start-up.
  void wake_on_stop(Doorbell& b) {
    if (n_ < kMaxBells) bells_[n_++] = &b;
  }
  void request() {
    stop_.store(true);
    for (int i = 0; i < n_; ++i) bells_[i]->notify();
  }
  bool requested() const { return stop_.load(); }
  const std::atomic<bool>* flag() const { return &stop_; }

  void set_signal(int s) { signal_.store(s); }
  int signal() const { return signal_.load(); }

 private:
  std::atomic<bool> stop_{false};
  std::atomic<int> signal_{0};
  Doorbell* bells_[kMaxBells] = {};
  int n_ = 0;
};

/// The threads that kick_signal() may interrupt after a stop. A thread is
/// enrolled while it runs; it leaves under the mutex, so no kick reaches a
/// finished thread.
class ThreadKicker {
 public:
  enum Who : unsigned { kEstimator = 1, kReader = 2, kWriter = 4 };

  class Enrolment {
   public:
    Enrolment(ThreadKicker* k, int slot) : k_(k), slot_(slot) {}
    Enrolment(Enrolment&& o) noexcept : k_(o.k_), slot_(o.slot_) { o.k_ = nullptr; }
    Enrolment(const Enrolment&) = delete;
    Enrolment& operator=(const Enrolment&) = delete;
    Enrolment& operator=(Enrolment&&) = delete;
    ~Enrolment() { leave(); }
    void leave() {
      if (k_ == nullptr) return;
      std::lock_guard<std::mutex> lk(k_->m_);
      k_->set_[slot_] = false;
      k_ = nullptr;
    }

   private:
    ThreadKicker* k_;
    int slot_;
  };

  /// The calling thread is `who` until the Enrolment ends.
  Enrolment enrol(Who who) {
    const int slot = slot_of(who);
    std::lock_guard<std::mutex> lk(m_);
    tid_[slot] = pthread_self();
    set_[slot] = true;
    return Enrolment(this, slot);
  }

  /// Sends kick_signal() to the chosen threads still running, not to the caller.
  void kick(unsigned which) {
    std::lock_guard<std::mutex> lk(m_);
    const pthread_t self = pthread_self();
    for (int slot = 0; slot < 3; ++slot)
      if ((which & (1u << slot)) != 0 && set_[slot] && !pthread_equal(tid_[slot], self))
        pthread_kill(tid_[slot], kick_signal());
  }

 private:
  static int slot_of(Who w) { return w == kEstimator ? 0 : w == kReader ? 1 : 2; }
  std::mutex m_;
  pthread_t tid_[3] = {};
  bool set_[3] = {false, false, false};
};

/// SIGINT/SIGTERM from the signalfd (-1: none, and every call does nothing).
class SignalWatcher {
 public:
  SignalWatcher(int fd, StopControl& stop) : fd_(fd), stop_(stop) {}
  int fd() const { return fd_; }
  bool enabled() const { return fd_ >= 0; }

  /// Reads the pending signal and requests the stop.
  void take() {
    signalfd_siginfo si;
    const ssize_t k = ::read(fd_, &si, sizeof si);
    stop_.set_signal(k == static_cast<ssize_t>(sizeof si) ? static_cast<int>(si.ssi_signo) : SIGTERM);
    stop_.request();
  }

  /// Waits up to timeout_ms; true if a signal was taken.
  bool poll(int timeout_ms) {
    if (fd_ < 0) return false;
    pollfd p{fd_, POLLIN, 0};
    if (::poll(&p, 1, timeout_ms) > 0 && (p.revents & POLLIN)) {
      take();
      return true;
    }
    return false;
  }

  /// As poll(), and a second signal while stopping exits at once. The
  /// estimator calls this too while it sleeps, so a reader blocked in
  /// write(2) by a stalled pose consumer (inline hand-off) does not leave the
  /// process deaf to signals.
  void watch(int timeout_ms) {
    if (fd_ < 0) return;
    pollfd p{fd_, POLLIN, 0};
    if (::poll(&p, 1, timeout_ms) > 0 && (p.revents & POLLIN)) {
      if (stop_.requested()) {
        static const char msg[] = "oitrack-rt: second signal: exiting at once\n";
        ssize_t w = ::write(STDERR_FILENO, msg, sizeof msg - 1);
        (void)w;
        _exit(1);
      }
      take();
    }
  }

 private:
  int fd_;
  StopControl& stop_;
};

}  // namespace oitrack::app
