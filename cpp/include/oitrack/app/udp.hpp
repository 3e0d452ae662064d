#pragma once
// `--udp HOST:PORT`: one datagram per pose, a PoseSink (format_udp_payload).
//
// Datagram format (v2, with the pose status): ASCII, the pose's TUM line
// (the 8 fields written to the pose stream, byte for byte), a space, the
// status word, one '\n'; no NUL, at most 140 bytes:
//   t        device time in seconds (unwrapped), 6 decimals
//   tx ty tz position of the body (IMU) origin in camera 0's frame, metres,
//            9 decimals
//   qx..qw   unit quaternion body → camera 0, Hamilton, scalar last, qw ≥ 0,
//            9 decimals
//   STATUS   OK, COASTING or INVALID (tracker-cli.md, "Pose status")
// e.g. "12.345678 0.100000000 -0.200000000 1.300000000 0.1 … 0.9 OK\n".
// Compatible with v1 (which was the TUM line alone): a receiver that takes
// the first 8 whitespace-separated fields still gets the pose; one that
// wants the status takes the 9th. Text was chosen over a packed struct: it
// is endian-free, lossless at the stream's precision, trivially debuggable
// (`nc -ul PORT`), and equal to the stdout line plus one word.
//
// The socket is non-blocking and connected: a send that would block (socket
// buffer full) or fails (e.g. ICMP port unreachable while nobody listens)
// drops that datagram and counts it; the pipeline never waits for the
// network.
#include <cerrno>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <string>

#include <netdb.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/types.h>
#include <unistd.h>

#include "oitrack/app/pose_sink.hpp"
#include "oitrack/error.hpp"

namespace oitrack::app {

/// Splits "HOST:PORT" or "[V6ADDR]:PORT". Throws Error naming `what`.
inline void split_host_port(const std::string& s, const std::string& what, std::string* host, std::string* port) {
  std::string h, p;
  if (!s.empty() && s[0] == '[') {
    const auto close = s.find(']');
    if (close == std::string::npos || close + 1 >= s.size() || s[close + 1] != ':')
      throw Error(what + ": '" + s + "' is not [ADDRESS]:PORT");
    h = s.substr(1, close - 1);
    p = s.substr(close + 2);
  } else {
    const auto colon = s.rfind(':');
    if (colon == std::string::npos) throw Error(what + ": '" + s + "' is not HOST:PORT");
    h = s.substr(0, colon);
    p = s.substr(colon + 1);
  }
  if (h.empty()) throw Error(what + ": '" + s + "' has no host");
  char* end = nullptr;
  const long port_num = p.empty() ? -1 : std::strtol(p.c_str(), &end, 10);
  if (p.empty() || *end != '\0' || port_num < 1 || port_num > 65535)
    throw Error(what + ": port '" + p + "' is not a number between 1 and 65535");
  *host = h;
  *port = p;
}

/// The UDP payload for a TUM line (ending in '\n'): the line without its
/// '\n', a space, the status word, '\n'. Returns the length, 0 if it does
/// not fit.
inline std::size_t format_udp_payload(char* out, std::size_t cap, const char* tum_line, std::size_t n,
                                      PoseStatus st) {
  if (n < 2 || tum_line[n - 1] != '\n') return 0;
  const char* w = to_string(st);
  const std::size_t wn = std::strlen(w);
  if (n + 1 + wn > cap) return 0;
  std::memcpy(out, tum_line, n - 1);
  out[n - 1] = ' ';
  std::memcpy(out + n, w, wn);
  out[n + wn] = '\n';
  return n + wn + 1;
}

class UdpSender final : public PoseSink {
 public:
  UdpSender() = default;
  UdpSender(const UdpSender&) = delete;
  UdpSender& operator=(const UdpSender&) = delete;
  ~UdpSender() override {
    if (fd_ >= 0) ::close(fd_);
  }

  /// Resolves and connects (at start-up; this may allocate). Throws Error.
  void open(const std::string& host_port) {
    std::string host, port;
    split_host_port(host_port, "--udp", &host, &port);
    addrinfo hints{};
    hints.ai_family = AF_UNSPEC;
    hints.ai_socktype = SOCK_DGRAM;
    addrinfo* res = nullptr;
    const int rc = getaddrinfo(host.c_str(), port.c_str(), &hints, &res);
    if (rc != 0) throw Error("--udp: cannot resolve '" + host + "': " + gai_strerror(rc));
    int last_errno = 0;
    for (addrinfo* a = res; a != nullptr; a = a->ai_next) {
      const int fd = ::socket(a->ai_family, a->ai_socktype | SOCK_NONBLOCK | SOCK_CLOEXEC, a->ai_protocol);
      if (fd < 0) {
        last_errno = errno;
        continue;
      }
      if (::connect(fd, a->ai_addr, a->ai_addrlen) == 0) {
        fd_ = fd;
        break;
      }
      last_errno = errno;
      ::close(fd);
    }
    freeaddrinfo(res);
    if (fd_ < 0) throw Error("--udp: cannot send to " + host_port + ": " + std::strerror(last_errno));
    target_ = host_port;
  }

  bool is_open() const { return fd_ >= 0; }

  /// One datagram; never blocks. False when it was dropped.
  bool send(const char* data, std::size_t n) {
    if (fd_ < 0) return false;
    const ssize_t k = ::send(fd_, data, n, MSG_DONTWAIT | MSG_NOSIGNAL);
    if (k == static_cast<ssize_t>(n)) {
      ++sent_;
      return true;
    }
    if (k < 0 && (errno == EAGAIN || errno == EWOULDBLOCK || errno == ENOBUFS))
      ++dropped_;
    else
      ++errors_;  // ECONNREFUSED (nobody listens), network down, …
    return false;
  }

  /// The pose's datagram (the sink's write: never blocks, never fails the run).
  bool write(const PoseRecord& pose) override {
    char buf[160];
    const std::string_view l = tum_line_of(pose, buf, sizeof buf);
    char dg[176];
    const std::size_t m = l.empty() ? 0 : format_udp_payload(dg, sizeof dg, l.data(), l.size(), pose.status);
    return m > 0 && send(dg, m);
  }

  std::uint64_t sent() const { return sent_; }
  std::uint64_t dropped() const { return dropped_; }
  std::uint64_t errors() const { return errors_; }
  const std::string& target() const { return target_; }

 private:
  int fd_ = -1;
  std::string target_;
  std::uint64_t sent_ = 0, dropped_ = 0, errors_ = 0;
};

}  // namespace oitrack::app
