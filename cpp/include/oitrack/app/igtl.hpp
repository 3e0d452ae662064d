#pragma once
// `--igtl [HOST:]PORT`: an OpenIGTLink server that streams one TRANSFORM
// message per pose to every connected client (3D Slicer, PLUS, pyigtl, …).
//
//  * Device name `ToolToReference` (--igtl-device): Tool = the sensor unit's
//    body frame B, Reference = camera 0's frame C. The 4×4 matrix maps B to C
//    (X_C = R·X_B + t) with the translation in **millimetres**, as
//    OpenIGTLink expects (the TUM stream is in metres).
//  * The message time stamp is the pose's device time t (seconds, the TUM
//    line's first field), so a client can match TRANSFORMs with TUM lines.
//  * The pose status travels as PLUS sends it, in header version 2 metadata
//    (the message and its layout: igtl_message.hpp). --igtl-valid-only sends
//    only the poses whose TransformStatus is OK.
//  * Sockets are ours, non-blocking, served by one thread with poll(2): the
//    pose's writer (PoseSink::write) only copies it into a lock-free ring and
//    rings an eventfd (when the server thread sleeps). A client that cannot take a
//    message at once (its socket buffer is full) skips that pose — counted,
//    never waited for; a message is never cut, because the unsent rest of a
//    partial send is finished before the next one.
//  * Bytes sent by clients (e.g. GET_ or STATUS messages) are read and
//    ignored; a client that closes is forgotten.
#include <poll.h>
#include <sys/eventfd.h>
#include <sys/socket.h>
#include <netdb.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <arpa/inet.h>
#include <unistd.h>

#include <array>
#include <atomic>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <string>
#include <thread>

#include <igtlTransformMessage.h>
#include <igtl_util.h>

#include "oitrack/app/igtl_message.hpp"
#include "oitrack/app/pose_sink.hpp"
#include "oitrack/app/spsc_queue.hpp"
#include "oitrack/error.hpp"
#include "oitrack/filter/pose_status.hpp"

namespace oitrack::app {

struct IgtlStats {
  std::uint64_t clients = 0;        // connections accepted
  std::uint64_t refused = 0;        // connections refused (too many clients)
  std::uint64_t poses = 0;          // poses taken from the estimator
  std::uint64_t messages = 0;       // TRANSFORM messages sent (all clients)
  std::uint64_t slow_drops = 0;     // a client's socket was full: pose skipped for it
  std::uint64_t queue_drops = 0;    // the server thread was behind: pose skipped for all
  std::uint64_t not_valid = 0;      // --igtl-valid-only: INVALID poses not sent
};

class IgtlServer final : public PoseSink {
 public:
  static constexpr int kMaxClients = 16;
  static constexpr const char* kDeviceName = "ToolToReference";  // the default device name
  static constexpr std::size_t kMaxMessage = igtl_message::kMaxMessage;

  IgtlServer() = default;
  IgtlServer(const IgtlServer&) = delete;
  IgtlServer& operator=(const IgtlServer&) = delete;
  ~IgtlServer() override {
    stop();
    for (auto& c : clients_)
      if (c.fd >= 0) ::close(c.fd);
    if (listen_fd_ >= 0) ::close(listen_fd_);
    if (event_fd_ >= 0) ::close(event_fd_);
  }

  /// "PORT" (all IPv4 interfaces) or "HOST:PORT"; port 0 picks a free one
  /// (see port()). Binds and listens at once so that a busy port is a
  /// start-up error. Throws Error.
  void open(const std::string& spec, const std::string& device = kDeviceName, bool valid_only = false) {
    if (device.empty() || device.size() > 20) throw Error("--igtl-device: '" + device + "' is not 1 to 20 characters");
    device_ = device;
    valid_only_ = valid_only;
    std::string host = "0.0.0.0", port = spec;
    const auto colon = spec.rfind(':');
    if (colon != std::string::npos) {
      host = spec.substr(0, colon);
      port = spec.substr(colon + 1);
      if (host.size() >= 2 && host.front() == '[' && host.back() == ']') host = host.substr(1, host.size() - 2);
    }
    char* end = nullptr;
    const long pn = port.empty() ? -1 : std::strtol(port.c_str(), &end, 10);
    if (port.empty() || *end != '\0' || pn < 0 || pn > 65535)
      throw Error("--igtl: '" + spec + "' is not PORT or HOST:PORT (port 0-65535)");
    addrinfo hints{};
    hints.ai_family = AF_UNSPEC;
    hints.ai_socktype = SOCK_STREAM;
    hints.ai_flags = AI_PASSIVE;
    addrinfo* res = nullptr;
    const int rc = getaddrinfo(host.c_str(), port.c_str(), &hints, &res);
    if (rc != 0) throw Error("--igtl: cannot resolve '" + host + "': " + gai_strerror(rc));
    int err = 0;
    for (addrinfo* a = res; a != nullptr && listen_fd_ < 0; a = a->ai_next) {
      const int fd = ::socket(a->ai_family, a->ai_socktype | SOCK_NONBLOCK | SOCK_CLOEXEC, a->ai_protocol);
      if (fd < 0) {
        err = errno;
        continue;
      }
      const int one = 1;
      setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
      if (::bind(fd, a->ai_addr, a->ai_addrlen) == 0 && ::listen(fd, 8) == 0) {
        listen_fd_ = fd;
      } else {
        err = errno;
        ::close(fd);
      }
    }
    freeaddrinfo(res);
    if (listen_fd_ < 0) throw Error("--igtl: cannot listen on " + host + ":" + port + ": " + std::strerror(err));
    sockaddr_storage ss{};
    socklen_t len = sizeof ss;
    getsockname(listen_fd_, reinterpret_cast<sockaddr*>(&ss), &len);
    port_ = ntohs(ss.ss_family == AF_INET6 ? reinterpret_cast<sockaddr_in6*>(&ss)->sin6_port
                                           : reinterpret_cast<sockaddr_in*>(&ss)->sin_port);
    address_ = host + ":" + std::to_string(port_);
    event_fd_ = eventfd(0, EFD_NONBLOCK | EFD_CLOEXEC);
    if (event_fd_ < 0) throw Error(std::string("--igtl: eventfd: ") + std::strerror(errno));
    msg_ = igtl::TransformMessage::New();
    msg_->SetDeviceName(device_.c_str());
  }

  int port() const { return port_; }
  const std::string& device() const { return device_; }
  const std::string& address() const { return address_; }

  void start() {
    if (listen_fd_ < 0 || thread_.joinable()) return;
    running_.store(true);
    thread_ = std::thread([this] { loop(); });
  }

  /// Sends what is queued, then stops the thread.
  void stop() {
    if (!thread_.joinable()) return;
    running_.store(false);
    wake();
    thread_.join();
  }

  /// The sink's write: never blocks, never allocates, never fails the run
  /// (a pose the server thread has no room for is counted, not sent).
  bool write(const PoseRecord& pose) override {
    PoseRecord r = pose;
    r.tum_line = {};  // not valid on the server thread
    if (!ring_.try_push(r)) {
      queue_drops_.fetch_add(1, std::memory_order_relaxed);
      return false;
    }
    std::atomic_thread_fence(std::memory_order_seq_cst);
    if (sleeping_.load(std::memory_order_relaxed)) wake();
    return true;
  }

  /// Valid after stop().
  IgtlStats stats() const {
    IgtlStats s = stats_;
    s.queue_drops = queue_drops_.load();
    return s;
  }
  int connected() const { return n_connected_.load(std::memory_order_relaxed); }

 private:
  struct Client {
    int fd = -1;
    std::array<std::uint8_t, 512> pending{};
    std::size_t pending_len = 0;  // unsent bytes of the last message: pending[off, len)
    std::size_t pending_off = 0;
  };

  void wake() {
    const std::uint64_t one = 1;
    ssize_t r = ::write(event_fd_, &one, sizeof one);
    (void)r;
  }

  void loop() {
    std::array<pollfd, 2 + kMaxClients> fds{};
    std::array<int, 2 + kMaxClients> who{};
    for (;;) {
      const bool run = running_.load();
      drain_ring();
      if (!run) break;
      int n = 0;
      fds[n] = {event_fd_, POLLIN, 0};
      who[n++] = -1;
      fds[n] = {listen_fd_, POLLIN, 0};
      who[n++] = -2;
      for (int i = 0; i < kMaxClients; ++i) {
        if (clients_[i].fd < 0) continue;
        short ev = POLLIN;
        if (clients_[i].pending_len > clients_[i].pending_off) ev |= POLLOUT;
        fds[n] = {clients_[i].fd, ev, 0};
        who[n++] = i;
      }
      sleeping_.store(true, std::memory_order_seq_cst);
      if (!ring_.empty() || !running_.load()) {
        sleeping_.store(false);
        continue;
      }
      const int k = ::poll(fds.data(), static_cast<nfds_t>(n), 1000);
      sleeping_.store(false, std::memory_order_relaxed);
      if (k <= 0) continue;
      for (int j = 0; j < n; ++j) {
        if (fds[j].revents == 0) continue;
        if (who[j] == -1) {
          std::uint64_t v;
          ssize_t r = ::read(event_fd_, &v, sizeof v);
          (void)r;
        } else if (who[j] == -2) {
          accept_all();
        } else {
          service(clients_[who[j]], fds[j].revents);
        }
      }
    }
  }

  void accept_all() {
    for (;;) {
      const int fd = ::accept4(listen_fd_, nullptr, nullptr, SOCK_NONBLOCK | SOCK_CLOEXEC);
      if (fd < 0) return;
      Client* slot = nullptr;
      for (auto& c : clients_)
        if (c.fd < 0) {
          slot = &c;
          break;
        }
      if (slot == nullptr) {
        ::close(fd);
        ++stats_.refused;
        continue;
      }
      const int one = 1;
      setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
      slot->fd = fd;
      slot->pending_len = slot->pending_off = 0;
      ++stats_.clients;
      n_connected_.fetch_add(1, std::memory_order_relaxed);
    }
  }

  void drop(Client& c) {
    ::close(c.fd);
    c.fd = -1;
    c.pending_len = c.pending_off = 0;
    n_connected_.fetch_sub(1, std::memory_order_relaxed);
  }

  void service(Client& c, short revents) {
    if (c.fd < 0) return;
    if (revents & (POLLIN | POLLHUP | POLLERR)) {
      std::uint8_t sink[1024];
      for (;;) {
        const ssize_t r = ::recv(c.fd, sink, sizeof sink, MSG_DONTWAIT);
        if (r > 0) continue;
        if (r == 0 || (errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR)) {
          drop(c);
          return;
        }
        break;
      }
    }
    if (revents & POLLOUT) flush_pending(c);
  }

  // Returns false when the client was dropped.
  bool flush_pending(Client& c) {
    while (c.pending_off < c.pending_len) {
      const ssize_t k = ::send(c.fd, c.pending.data() + c.pending_off, c.pending_len - c.pending_off,
                               MSG_DONTWAIT | MSG_NOSIGNAL);
      if (k > 0) {
        c.pending_off += static_cast<std::size_t>(k);
        continue;
      }
      if (k < 0 && (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR)) return true;
      drop(c);
      return false;
    }
    c.pending_len = c.pending_off = 0;
    return true;
  }

  void drain_ring() {
    PoseRecord pose;
    while (ring_.try_pop(&pose)) send_pose(pose);
  }

  void send_pose(const PoseRecord& pose) {
    ++stats_.poses;
    if (valid_only_ && pose.status == PoseStatus::Invalid) {
      ++stats_.not_valid;
      return;
    }
    igtl::Matrix4x4 m;
    igtl_message::to_matrix(pose, m);
    msg_->SetMatrix(m);
    const double t = pose.t > 0.0 && std::isfinite(pose.t) ? pose.t : 0.0;
    const double sec = std::floor(t);
    double frac = std::round((t - sec) * 4294967296.0);
    if (frac >= 4294967295.0) frac = 4294967295.0;
    msg_->SetTimeStamp(static_cast<unsigned int>(sec), static_cast<unsigned int>(frac));
    msg_->Pack();
    const std::size_t size = igtl_message::pack_v2(static_cast<const std::uint8_t*>(msg_->GetPackPointer()),
                                     static_cast<std::size_t>(msg_->GetPackSize()), pose.status, ++message_id_,
                                     wire_.data());
    if (size == 0) return;  // not the library's layout: never send a broken message
    const std::uint8_t* data = wire_.data();
    for (auto& c : clients_) {
      if (c.fd < 0) continue;
      if (c.pending_len > c.pending_off && !flush_pending(c)) continue;
      if (c.fd < 0) continue;
      if (c.pending_len > c.pending_off) {
        ++stats_.slow_drops;
        continue;
      }
      const ssize_t k = ::send(c.fd, data, size, MSG_DONTWAIT | MSG_NOSIGNAL);
      if (k == static_cast<ssize_t>(size)) {
        ++stats_.messages;
      } else if (k > 0) {
        // The rest must follow before anything else, or the stream breaks.
        const std::size_t rest = size - static_cast<std::size_t>(k);
        if (rest <= c.pending.size()) {
          std::memcpy(c.pending.data(), data + k, rest);
          c.pending_off = 0;
          c.pending_len = rest;
          ++stats_.messages;
        } else {
          drop(c);
        }
      } else if (k < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) {
        ++stats_.slow_drops;
      } else {
        drop(c);
      }
    }
  }

  int listen_fd_ = -1;
  int event_fd_ = -1;
  int port_ = 0;
  std::string address_;
  std::array<Client, kMaxClients> clients_{};
  std::atomic<int> n_connected_{0};
  SpscQueue<PoseRecord, 4096> ring_;  // ~16 s of poses at 250 Hz: rides out a starved server thread
  std::atomic<bool> sleeping_{false};
  std::atomic<bool> running_{false};
  std::atomic<std::uint64_t> queue_drops_{0};
  IgtlStats stats_;
  std::string device_ = kDeviceName;
  bool valid_only_ = false;
  std::uint32_t message_id_ = 0;
  std::array<std::uint8_t, kMaxMessage> wire_{};  // the v2 message being sent
  igtl::TransformMessage::Pointer msg_;
  std::thread thread_;
};

}  // namespace oitrack::app
