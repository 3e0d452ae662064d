#pragma once
// The pose stream of oitrack-rt (`--output`, tracker-cli.md): TUM lines
// written with write(2) from a caller's stack buffer, no stdio and no heap.
//
//  * Standard output, and any output fed from a live input, gets one write(2)
//    per line: a line is on its way to the reader as soon as it is formatted.
//  * A regular output file fed from a recording file is buffered in a
//    preallocated 64 KiB block (replay throughput) and flushed at the end.
// Also here: --predict, the constant-acceleration / constant-rate
// extrapolation of a pose.
#include <poll.h>
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <array>
#include <cerrno>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <string>

#include "oitrack/error.hpp"
#include "oitrack/model/geometry.hpp"

namespace oitrack::app {

/// Pose at t + h from the pose at t, for --predict:
///   p(t+h) = p + v·h + ½·a·h²      (a: acceleration in camera 0's frame)
///   q(t+h) = q ⊗ exp(ω_B·h / 2)    (body rate held constant; the paper's
///                                   attitude kinematics q̇ = ½ q ⊗ [0, ω])
inline void predict_pose(const Vec3& p, const Vec3& v, const Vec3& a, const Quat& q, const Vec3& w_body, double h,
                         Vec3* p_out, Quat* q_out) {
  *p_out = p + v * h + 0.5 * h * h * a;
  *q_out = (q * rotvec_to_quat(w_body * h)).normalized();
}

class PoseWriter {
 public:
  static constexpr std::size_t kBufferSize = 64 * 1024;

  PoseWriter() = default;
  PoseWriter(const PoseWriter&) = delete;
  PoseWriter& operator=(const PoseWriter&) = delete;
  ~PoseWriter() {
    flush();
    if (owned_ && fd_ >= 0) ::close(fd_);
  }

  /// "-" is standard output. Throws IoError naming the file.
  void open(const std::string& path) {
    if (path == "-") {
      fd_ = STDOUT_FILENO;
      owned_ = false;
      name_ = "standard output";
    } else {
      fd_ = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
      if (fd_ < 0) throw IoError("cannot open the output '" + path + "' for writing: " + std::strerror(errno));
      owned_ = true;
      name_ = path;
    }
    struct stat st;
    regular_ = fstat(fd_, &st) == 0 && S_ISREG(st.st_mode);
  }

  /// Buffering is allowed only for a regular file that is not stdout.
  void allow_buffering(bool on) { buffered_ = on && owned_ && regular_; }
  bool buffered() const { return buffered_; }
  bool is_stdout() const { return fd_ == STDOUT_FILENO; }

  /// Writes one complete line. False once the output failed (closed pipe,
  /// disk full); the line is then lost and failed() says why.
  bool write_line(const char* s, std::size_t n) {
    if (error_ != 0) return false;
    if (buffered_) {
      if (used_ + n > kBufferSize && !flush()) return false;
      if (n <= kBufferSize) {
        std::memcpy(buf_.data() + used_, s, n);
        used_ += n;
        return true;
      }
    }
    return write_all(s, n);
  }

  bool flush() {
    if (used_ == 0 || error_ != 0) return error_ == 0;
    const bool ok = write_all(buf_.data(), used_);
    used_ = 0;
    return ok;
  }

  /// Whether one more line can be written without blocking: always for a
  /// regular file; otherwise poll(2) for POLLOUT (a pipe then has room for
  /// PIPE_BUF bytes, more than a line). A failed output does not block either.
  bool ready() const {
    if (regular_ || error_ != 0) return true;
    pollfd p{fd_, POLLOUT, 0};
    return ::poll(&p, 1, 0) == 1 && (p.revents & (POLLOUT | POLLERR | POLLHUP)) != 0;
  }

  /// errno of the failure, 0 if none (EPIPE: the reader went away).
  int failed() const { return error_; }
  const std::string& name() const { return name_; }

 private:
  bool write_all(const char* s, std::size_t n) {
    while (n > 0) {
      const ssize_t k = ::write(fd_, s, n);
      if (k > 0) {
        s += k;
        n -= static_cast<std::size_t>(k);
        continue;
      }
      if (k < 0 && errno == EINTR) continue;
      if (k < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) {
        // An inherited non-blocking descriptor: wait until it takes more.
        pollfd p{fd_, POLLOUT, 0};
        ::poll(&p, 1, 100);
        continue;
      }
      error_ = k < 0 ? errno : EIO;
      return false;
    }
    return true;
  }

  int fd_ = -1;
  bool owned_ = false;
  bool regular_ = false;
  bool buffered_ = false;
  int error_ = 0;
  std::string name_;
  std::size_t used_ = 0;
  std::array<char, kBufferSize> buf_{};
};

}  // namespace oitrack::app
