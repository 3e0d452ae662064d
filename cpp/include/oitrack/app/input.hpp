#pragma once
// oitrack-rt's `--input`: a serial device or pseudo-terminal, a recording
// file, a FIFO, or `-` for standard input (tracker-cli.md).
//
//  * A terminal device (isatty) is put in raw mode at --baud, 8N1, no flow
//    control (hardware or software), receiver on, modem lines ignored
//    (CLOCAL), VMIN = 1 / VTIME = 0 so that read(2) returns as soon as a byte
//    is there. It is a *live* source: the device does not wait for us.
//  * A regular file is read as fast as possible in large chunks; it is not
//    live, so the reader applies back-pressure instead of dropping frames.
//  * A FIFO (or a pipe or socket on standard input) is live; a FIFO opened
//    before its writer waits for the writer, and its end is the writer's
//    close.
// Every descriptor except an inherited standard input is opened
// O_NONBLOCK and read after poll(2), so the reader thread can also watch the
// signal descriptor and never blocks in read(2) itself.
#include <cerrno>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <string>

#include <fcntl.h>
#include <poll.h>
#include <sys/stat.h>
#include <termios.h>
#include <unistd.h>

#include "oitrack/error.hpp"

namespace oitrack::app {

enum class InputKind { Tty, File, Fifo, Stream };

inline const char* to_string(InputKind k) {
  switch (k) {
    case InputKind::Tty: return "serial device";
    case InputKind::File: return "file";
    case InputKind::Fifo: return "FIFO";
    case InputKind::Stream: return "stream";
  }
  return "?";
}

/// The termios constant for a baud rate; 0 when the rate is not one Linux
/// knows.
inline speed_t baud_constant(long baud) {
  switch (baud) {
    case 1200: return B1200;
    case 2400: return B2400;
    case 4800: return B4800;
    case 9600: return B9600;
    case 19200: return B19200;
    case 38400: return B38400;
    case 57600: return B57600;
    case 115200: return B115200;
    case 230400: return B230400;
#ifdef B460800
    case 460800: return B460800;
#endif
#ifdef B500000
    case 500000: return B500000;
#endif
#ifdef B576000
    case 576000: return B576000;
#endif
#ifdef B921600
    case 921600: return B921600;
#endif
#ifdef B1000000
    case 1000000: return B1000000;
#endif
#ifdef B1152000
    case 1152000: return B1152000;
#endif
#ifdef B1500000
    case 1500000: return B1500000;
#endif
#ifdef B2000000
    case 2000000: return B2000000;
#endif
#ifdef B2500000
    case 2500000: return B2500000;
#endif
#ifdef B3000000
    case 3000000: return B3000000;
#endif
#ifdef B3500000
    case 3500000: return B3500000;
#endif
#ifdef B4000000
    case 4000000: return B4000000;
#endif
    default: return 0;
  }
}

inline const char* supported_bauds() {
  return "1200, 2400, 4800, 9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 576000, 921600, "
         "1000000, 1152000, 1500000, 2000000, 2500000, 3000000, 3500000, 4000000";
}

/// Raw 8N1 at `baud`, no flow control. Throws IoError naming the device.
inline void configure_raw_tty(int fd, long baud, const std::string& name) {
  const speed_t sp = baud_constant(baud);
  if (sp == 0) throw IoError(name + ": unsupported baud rate " + std::to_string(baud) + " (use one of " + supported_bauds() + ")");
  termios tio;
  if (tcgetattr(fd, &tio) != 0) throw IoError(name + ": cannot read the terminal settings: " + std::strerror(errno));
  cfmakeraw(&tio);                              // no echo, no canonical mode, no CR/LF mapping, 8 bits
  tio.c_cflag &= ~static_cast<tcflag_t>(PARENB | CSTOPB | CSIZE);
  tio.c_cflag |= CS8 | CREAD | CLOCAL;          // 8N1, receiver on, ignore modem control lines
#ifdef CRTSCTS
  tio.c_cflag &= ~static_cast<tcflag_t>(CRTSCTS);  // no hardware flow control
#endif
  tio.c_iflag &= ~static_cast<tcflag_t>(IXON | IXOFF | IXANY);  // no software flow control
  tio.c_cc[VMIN] = 1;
  tio.c_cc[VTIME] = 0;
  if (cfsetispeed(&tio, sp) != 0 || cfsetospeed(&tio, sp) != 0)
    throw IoError(name + ": cannot set " + std::to_string(baud) + " baud: " + std::strerror(errno));
  if (tcsetattr(fd, TCSANOW, &tio) != 0)
    throw IoError(name + ": cannot configure the serial line: " + std::strerror(errno));
}

/// An open input. Closes what it opened.
class Input {
 public:
  Input() = default;
  Input(const Input&) = delete;
  Input& operator=(const Input&) = delete;
  Input(Input&& o) noexcept { *this = std::move(o); }
  Input& operator=(Input&& o) noexcept {
    if (this != &o) {
      close();
      fd_ = o.fd_;
      owned_ = o.owned_;
      kind_ = o.kind_;
      name_ = std::move(o.name_);
      o.fd_ = -1;
      o.owned_ = false;
    }
    return *this;
  }
  ~Input() { close(); }

  /// Opens `spec` ("-" = standard input). Throws IoError with a sentence that
  /// names the input and the reason.
  static Input open(const std::string& spec, long baud = 115200) {
    Input in;
    if (spec.empty()) throw IoError("the input is empty: give a device, a file, a FIFO or '-'");
    if (spec == "-") {
      in.fd_ = STDIN_FILENO;
      in.owned_ = false;
      in.name_ = "standard input";
    } else {
      in.name_ = spec;
      const int fd = ::open(spec.c_str(), O_RDONLY | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
      if (fd < 0) throw IoError("cannot open the input '" + spec + "': " + std::strerror(errno));
      in.fd_ = fd;
      in.owned_ = true;
    }
    struct stat st;
    if (fstat(in.fd_, &st) != 0) throw IoError("cannot examine the input '" + in.name_ + "': " + std::strerror(errno));
    if (S_ISDIR(st.st_mode)) throw IoError("the input '" + in.name_ + "' is a directory, not a stream");
    if (S_ISREG(st.st_mode)) {
      in.kind_ = InputKind::File;
    } else if (S_ISFIFO(st.st_mode)) {
      in.kind_ = InputKind::Fifo;
    } else if (S_ISCHR(st.st_mode) && isatty(in.fd_)) {
      in.kind_ = InputKind::Tty;
      // Standard input that is a terminal is somebody's console: leave it be.
      if (in.owned_) configure_raw_tty(in.fd_, baud, "the input '" + in.name_ + "'");
    } else {
      in.kind_ = InputKind::Stream;  // sockets, character devices that are no tty
    }
    return in;
  }

  int fd() const { return fd_; }
  InputKind kind() const { return kind_; }
  /// Live sources drop (and count) on overflow; files apply back-pressure.
  bool live() const { return kind_ != InputKind::File; }
  const std::string& name() const { return name_; }

  void close() {
    if (owned_ && fd_ >= 0) ::close(fd_);
    fd_ = -1;
    owned_ = false;
  }

 private:
  int fd_ = -1;
  bool owned_ = false;
  InputKind kind_ = InputKind::Stream;
  std::string name_;
};

/// What one read attempt gave.
enum class ReadResult { Data, Again, End };

/// One read(2) into buf. End covers EOF, a hung-up terminal (EIO: a pty whose
/// master was closed, a USB adapter unplugged) and any other read error, whose
/// errno is left in *err (0 for a plain EOF).
inline ReadResult read_some(int fd, std::uint8_t* buf, std::size_t cap, std::size_t* got, int* err) {
  *got = 0;
  *err = 0;
  for (;;) {
    const ssize_t n = ::read(fd, buf, cap);
    if (n > 0) {
      *got = static_cast<std::size_t>(n);
      return ReadResult::Data;
    }
    if (n == 0) return ReadResult::End;
    if (errno == EINTR) continue;
    if (errno == EAGAIN || errno == EWOULDBLOCK) return ReadResult::Again;
    *err = errno;
    return ReadResult::End;
  }
}

}  // namespace oitrack::app
