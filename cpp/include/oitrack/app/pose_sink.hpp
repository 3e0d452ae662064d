#pragma once
// Where oitrack-rt's poses go: one small interface, PoseSink, for every
// output (the TUM stream and --status: line_sinks.hpp; --udp: udp.hpp;
// --igtl: igtl.hpp), for their composition (PoseOutputs, pose_outputs.hpp;
// FanoutSink, here) and for the writer thread (ThreadedSink, a decorator:
// threaded_sink.hpp).
//
// A sink is called by one thread at a time (the estimator token's owner, or
// the writer thread), never allocates and never locks in write(). A virtual
// call per pose and sink is the price of the uniform interface.
//
// Pose status (tracker-cli.md, "Pose status"): each pose carries
// Estimate::status to every sink: the --status line, the UDP datagram and
// the OpenIGTLink metadata; PoseOutputs counts poses per status.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "oitrack/filter/pose_status.hpp"
#include "oitrack/io/tum.hpp"
#include "oitrack/model/geometry.hpp"

namespace oitrack::app {

/// A pose as the outputs see it (after --predict). Trivially copyable: it
/// travels through the writer thread's ring.
struct PoseRecord {
  double t = 0.0;                      // s, device clock
  double p[3] = {0.0, 0.0, 0.0};       // m, body origin in camera 0's frame
  double q[4] = {0.0, 0.0, 0.0, 1.0};  // x y z w, body → camera 0
  PoseStatus status = PoseStatus::Invalid;
  std::int64_t arrival_ns = 0;  // CLOCK_MONOTONIC when read(2) returned the frame's last byte
  // Its TUM line, '\n'-terminated, while PoseOutputs hands it to its streams
  // (formatted once, so that every stream carries t byte for byte); empty
  // elsewhere. Valid only during write().
  std::string_view tum_line;

  Vec3 position() const { return Vec3(p[0], p[1], p[2]); }
  Quat attitude() const { return Quat(q[3], q[0], q[1], q[2]); }
};

inline PoseRecord make_pose_record(double t, const Vec3& p, const Quat& q, PoseStatus st, std::int64_t arrival_ns) {
  PoseRecord r;
  r.t = t;
  for (int i = 0; i < 3; ++i) r.p[i] = p[i];
  for (int i = 0; i < 4; ++i) r.q[i] = q.coeffs()[i];
  r.status = st;
  r.arrival_ns = arrival_ns;
  return r;
}

/// Index of a status in RtCounters::by_status: OK, COASTING, INVALID.
inline std::size_t status_index(PoseStatus s) {
  return s == PoseStatus::Ok ? 0 : s == PoseStatus::Coasting ? 1 : 2;
}

/// The pose's TUM line: pose.tum_line if set, else formatted into buf
/// (cap ≥ 160). Empty when the pose cannot be printed (not finite).
inline std::string_view tum_line_of(const PoseRecord& pose, char* buf, std::size_t cap) {
  if (!pose.tum_line.empty()) return pose.tum_line;
  const int n = format_tum_line(buf, cap, pose.t, pose.position(), pose.attitude());
  return n < 0 ? std::string_view() : std::string_view(buf, static_cast<std::size_t>(n));
}

class PoseSink {
 public:
  virtual ~PoseSink() = default;
  /// One pose. False when it did not reach the output (failed, given up at
  /// a stop, dropped, not finite).
  virtual bool write(const PoseRecord& pose) = 0;
  /// Whether write() would return without blocking now; the inline hand-off
  /// asks before it processes a frame on the reader thread.
  virtual bool ready() const { return true; }
  /// End of the run: what is buffered goes out.
  virtual void flush() {}
  /// errno of a failure that ends the run (closed pipe, full disk), 0 if none.
  /// Lossy sinks (UDP, OpenIGTLink) count their drops and never fail.
  virtual int error() const { return 0; }
  /// A write blocked by a stalled consumer was given up at a stop (not an
  /// error); the sink takes nothing more.
  virtual bool abandoned() const { return false; }
};

/// Every pose to every sink, in the order added (no heap: a fixed array).
class FanoutSink final : public PoseSink {
 public:
  static constexpr int kMaxSinks = 8;

  /// At start-up. False when full.
  bool add(PoseSink& s) {
    if (n_ == kMaxSinks) return false;
    sinks_[n_++] = &s;
    return true;
  }
  int size() const { return n_; }

  /// True when every sink took the pose.
  bool write(const PoseRecord& pose) override {
    bool all = true;
    for (int i = 0; i < n_; ++i) all = sinks_[i]->write(pose) && all;
    return all;
  }
  bool ready() const override {
    for (int i = 0; i < n_; ++i)
      if (!sinks_[i]->ready()) return false;
    return true;
  }
  void flush() override {
    for (int i = 0; i < n_; ++i) sinks_[i]->flush();
  }
  int error() const override {
    for (int i = 0; i < n_; ++i)
      if (const int e = sinks_[i]->error()) return e;
    return 0;
  }
  bool abandoned() const override {
    for (int i = 0; i < n_; ++i)
      if (sinks_[i]->abandoned()) return true;
    return false;
  }

 private:
  PoseSink* sinks_[kMaxSinks] = {};
  int n_ = 0;
};

}  // namespace oitrack::app
