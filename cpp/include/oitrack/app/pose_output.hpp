#pragma once
// The pose stream of oitrack-rt (`--output`, tracker-cli.md): TUM lines
// written with write(2) from a caller's stack buffer, no stdio and no heap.
//
//  * Standard output, and any output fed from a live input, gets one write(2)
//    per line: a line is on its way to the reader as soon as it is formatted.
//  * A regular output file fed from a recording file is buffered in a
//    preallocated 64 KiB block (replay throughput) and flushed at the end.
//  * Lines are whole: see PoseWriter.
// Also here: --predict, the constant-acceleration / constant-rate
// extrapolation of a pose.
#include <poll.h>
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <atomic>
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

/// One output stream of whole lines (the pose stream, the --status stream).
///
/// Whole lines only: a short write at a full disk or a file-size limit
/// (ENOSPC, EDQUOT, EFBIG) is cut back with ftruncate(2) to the last whole
/// line, so a consumer never reads half a pose; lines_written() counts the
/// lines that reached the output. The first failure is sticky (failed()).
///
/// Stop without waiting: with set_stop_flag(), a write(2) blocked by a
/// consumer that has stopped reading is given up once the flag is set and
/// the write is interrupted (the runtime sends the writing thread a signal
/// without SA_RESTART: EINTR). The line and every later one are then not
/// written (abandoned()); that is not an output error. A pipe takes a line
/// (≤ PIPE_BUF bytes) whole or not at all, so nothing is cut there either.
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

  /// "-" is standard output. Throws IoError naming the file. A FIFO waits
  /// for its reader (as open(2) does); with a signal_fd it watches that
  /// descriptor meanwhile and returns false, nothing opened, when a signal
  /// is pending there (the caller reads it).
  bool open(const std::string& path, int signal_fd = -1) {
    if (path == "-") {
      fd_ = STDOUT_FILENO;
      owned_ = false;
      name_ = "standard output";
    } else {
      struct stat pst;
      const bool fifo = ::stat(path.c_str(), &pst) == 0 && S_ISFIFO(pst.st_mode);
      if (fifo && signal_fd >= 0) {
        for (;;) {
          fd_ = ::open(path.c_str(), O_WRONLY | O_NONBLOCK | O_CLOEXEC);
          if (fd_ >= 0) break;
          if (errno != ENXIO && errno != EINTR)
            throw IoError("cannot open the output '" + path + "' for writing: " + std::strerror(errno));
          pollfd p{signal_fd, POLLIN, 0};  // ENXIO: no reader yet
          if (::poll(&p, 1, 50) > 0 && (p.revents & POLLIN)) return false;
        }
        const int fl = ::fcntl(fd_, F_GETFL);
        if (fl >= 0) ::fcntl(fd_, F_SETFL, fl & ~O_NONBLOCK);  // our own file description: blocking writes
      } else {
        fd_ = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
      }
      if (fd_ < 0) throw IoError("cannot open the output '" + path + "' for writing: " + std::strerror(errno));
      owned_ = true;
      name_ = path;
    }
    struct stat st;
    regular_ = fstat(fd_, &st) == 0 && S_ISREG(st.st_mode);
    if (regular_) {
      dev_ = st.st_dev;
      ino_ = st.st_ino;
      start_ = ::lseek(fd_, 0, SEEK_CUR);
      if (start_ < 0) start_ = 0;
    }
    return true;
  }

  /// Buffering is allowed only for a regular file that is not stdout.
  void allow_buffering(bool on) { buffered_ = on && owned_ && regular_; }
  bool buffered() const { return buffered_; }
  bool is_stdout() const { return fd_ == STDOUT_FILENO; }
  bool is_open() const { return fd_ >= 0; }
  /// Both are the same regular file (two outputs would overwrite each other).
  bool same_file(const PoseWriter& o) const { return regular_ && o.regular_ && dev_ == o.dev_ && ino_ == o.ino_; }

  /// See the class comment. The flag is read only when a write is interrupted.
  void set_stop_flag(const std::atomic<bool>* stop) { stop_ = stop; }

  /// Writes one complete line. False once the output failed (closed pipe,
  /// disk full) or was abandoned; the line is then not written.
  bool write_line(const char* s, std::size_t n) {
    if (error_ != 0 || abandoned_) return false;
    if (buffered_) {
      if (used_ + n > kBufferSize && !flush()) return false;
      if (n <= kBufferSize) {
        std::memcpy(buf_.data() + used_, s, n);
        used_ += n;
        ++buffered_lines_;
        return true;
      }
    }
    if (!write_all(s, n, nullptr)) return false;
    ++lines_;
    return true;
  }

  bool flush() {
    if (used_ == 0 || error_ != 0 || abandoned_) return error_ == 0 && !abandoned_;
    std::size_t kept = 0;
    const bool ok = write_all(buf_.data(), used_, &kept);
    lines_ += ok ? buffered_lines_ : static_cast<std::uint64_t>(std::count(buf_.data(), buf_.data() + kept, '\n'));
    used_ = 0;
    buffered_lines_ = 0;
    return ok;
  }

  /// Keeps only the first n lines written (buffered or on the file), for a
  /// stream that must stay line-parallel to another one that failed. A
  /// regular file is cut back with ftruncate(2); what a pipe took stays.
  void keep_first_lines(std::uint64_t n) {
    if (lines_ >= n) {
      used_ = 0;  // the buffer holds only later lines
      buffered_lines_ = 0;
    } else if (lines_ + buffered_lines_ > n) {
      std::size_t cut = 0;
      for (std::uint64_t k = lines_; k < n; ++k) cut = static_cast<std::size_t>(
          static_cast<const char*>(std::memchr(buf_.data() + cut, '\n', used_ - cut)) - buf_.data()) + 1;
      used_ = cut;
      buffered_lines_ = n - lines_;
    }
    if (lines_ > n && regular_) {
      // Find where line n ends, reading the file back from where this writer started.
      // (Opened again for reading: the output descriptor is write-only.)
      const std::string self = owned_ ? name_ : "/proc/self/fd/" + std::to_string(fd_);
      const int rd = ::open(self.c_str(), O_RDONLY | O_CLOEXEC);
      if (rd < 0) {
        cut_errno_ = errno;
        return;
      }
      char chunk[4096];
      off_t off = start_;
      std::uint64_t seen = 0;
      while (seen < n) {
        const ssize_t k = ::pread(rd, chunk, sizeof chunk, off);
        if (k <= 0) break;
        for (ssize_t i = 0; i < k && seen < n; ++i) {
          ++off;
          if (chunk[i] == '\n') ++seen;
        }
      }
      ::close(rd);
      if (seen == n && ::ftruncate(fd_, off) == 0)
        lines_ = n;
      else
        cut_errno_ = seen == n ? errno : EIO;
    }
    if (error_ == 0) flush();
  }

  /// Whether one more line can be written without blocking: always for a
  /// regular file; otherwise poll(2) for POLLOUT (a pipe then has room for
  /// PIPE_BUF bytes, more than a line). A failed output does not block either.
  bool ready() const {
    if (regular_ || error_ != 0 || abandoned_) return true;
    pollfd p{fd_, POLLOUT, 0};
    return ::poll(&p, 1, 0) == 1 && (p.revents & (POLLOUT | POLLERR | POLLHUP)) != 0;
  }

  /// errno of the failure, 0 if none (EPIPE: the reader went away).
  int failed() const { return error_; }
  /// A blocked write was given up at a stop (see the class comment).
  bool abandoned() const { return abandoned_; }
  /// Whole lines that reached the output (buffered ones once flushed).
  std::uint64_t lines_written() const { return lines_; }
  /// The cut back to the last whole line failed (errno), 0 if none.
  int cut_failed() const { return cut_errno_; }
  const std::string& name() const { return name_; }

 private:
  bool stop_requested() const { return stop_ != nullptr && stop_->load(std::memory_order_relaxed); }

  // *kept: bytes of whole lines of s that reached the output when it fails.
  bool write_all(const char* s, std::size_t n, std::size_t* kept) {
    std::size_t done = 0;
    while (done < n) {
      const ssize_t k = ::write(fd_, s + done, n - done);
      if (k > 0) {
        done += static_cast<std::size_t>(k);
        continue;
      }
      if (k < 0 && errno == EINTR) {
        if (stop_requested()) return give_up();
        continue;
      }
      if (k < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) {
        // An inherited non-blocking descriptor: wait until it takes more.
        if (stop_requested()) return give_up();
        pollfd p{fd_, POLLOUT, 0};
        ::poll(&p, 1, 100);
        continue;
      }
      error_ = k < 0 ? errno : EIO;
      cut_to_whole_lines(s, done, kept);
      return false;
    }
    return true;
  }

  bool give_up() {
    abandoned_ = true;
    return false;
  }

  // After a failed write of s[0, n) of which `done` bytes went out: remove
  // the bytes after the last '\n' again (a regular file only; a pipe or a
  // terminal cannot take bytes back, and a pipe never takes part of a line).
  void cut_to_whole_lines(const char* s, std::size_t done, std::size_t* kept) {
    std::size_t whole = done;
    while (whole > 0 && s[whole - 1] != '\n') --whole;
    if (kept != nullptr) *kept = whole;
    const std::size_t partial = done - whole;
    if (partial == 0 || !regular_) return;
    const off_t end = ::lseek(fd_, 0, SEEK_CUR);
    if (end < static_cast<off_t>(partial) || ::ftruncate(fd_, end - static_cast<off_t>(partial)) != 0)
      cut_errno_ = end < 0 ? errno : (errno != 0 ? errno : EIO);
  }

  int fd_ = -1;
  bool owned_ = false;
  bool regular_ = false;
  bool buffered_ = false;
  bool abandoned_ = false;
  int error_ = 0;
  int cut_errno_ = 0;
  dev_t dev_ = 0;
  off_t start_ = 0;  // file offset of this writer's first line
  ino_t ino_ = 0;
  const std::atomic<bool>* stop_ = nullptr;
  std::string name_;
  std::uint64_t lines_ = 0;
  std::uint64_t buffered_lines_ = 0;
  std::size_t used_ = 0;
  std::array<char, kBufferSize> buf_{};
};

}  // namespace oitrack::app
