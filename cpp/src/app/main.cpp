// oitrack-rt: the real-time tracker (../shared/spec/tracker-cli.md).
//
//   oitrack-rt --rig RIG.json --input SRC [--baud N] [--output DST] [options]
//
// Poses go to the pose stream (stdout by default), one TUM line per accepted
// IMU frame after initialisation; everything else goes to stderr. The
// stages, threads, rings and waiting strategy are described in
// app/runtime.hpp and the stage headers it names.
#include <fcntl.h>
#include <pthread.h>
#include <unistd.h>
#include <sched.h>
#include <sys/mman.h>
#include <sys/signalfd.h>

#include <algorithm>
#include <cerrno>
#include <memory>
#include <cstdio>
#include <cstring>
#include <string>

#include "oitrack/app/input.hpp"
#include "oitrack/app/options.hpp"
#include "oitrack/app/pose_output.hpp"
#include "oitrack/app/pose_outputs.hpp"
#include "oitrack/app/runtime.hpp"
#include "oitrack/app/signals.hpp"
#include "oitrack/app/udp.hpp"
#include "oitrack/error.hpp"
#include "oitrack/filter/tracker.hpp"
#include "oitrack/model/rig.hpp"
#include "oitrack/optical/tool_design.hpp"
#if OITRACK_WITH_IGTL
#include "oitrack/app/igtl.hpp"
#endif

#ifndef OITRACK_VERSION
#define OITRACK_VERSION "0.0.0"
#endif

namespace {

using namespace oitrack;
using namespace oitrack::app;

// One line on stderr: newlines inside a message become spaces.
void say(const std::string& what) {
  std::string s = "oitrack-rt: " + what;
  for (char& c : s)
    if (c == '\n' || c == '\r') c = ' ';
  s += '\n';
  ssize_t w = ::write(STDERR_FILENO, s.data(), s.size());
  (void)w;
}

// --realtime: lock memory, SCHED_FIFO for the calling thread (the reader
// thread, started afterwards, inherits it), prefault some stack.
void go_realtime() {
  if (mlockall(MCL_CURRENT | MCL_FUTURE) != 0)
    say(std::string("warning: --realtime: cannot lock memory (mlockall: ") + std::strerror(errno) +
        "); pages may be swapped out. Raise RLIMIT_MEMLOCK or grant CAP_IPC_LOCK.");
  sched_param sp{};
  const int hi = sched_get_priority_max(SCHED_FIFO);
  sp.sched_priority = hi > 0 ? std::min(80, hi) : 1;
  const int rc = pthread_setschedparam(pthread_self(), SCHED_FIFO, &sp);
  if (rc != 0)
    say(std::string("warning: --realtime: cannot switch to SCHED_FIFO (") + std::strerror(rc) +
        "); running with normal scheduling. Grant CAP_SYS_NICE (e.g. setcap cap_sys_nice,cap_ipc_lock+ep "
        "oitrack-rt) or an rtprio limit in /etc/security/limits.conf.");
  volatile char stack[256 * 1024];
  for (std::size_t i = 0; i < sizeof stack; i += 4096) stack[i] = 0;
}

std::string u(std::uint64_t v) { return std::to_string(v); }

const char* signal_name(int sig) { return sig == SIGINT ? "SIGINT" : sig == SIGTERM ? "SIGTERM" : "signal"; }

// A signal while waiting for the reader of an output FIFO: nothing ran yet.
int stopped_before_start(int sig_fd, const std::string& what) {
  signalfd_siginfo si{};
  const ssize_t k = ::read(sig_fd, &si, sizeof si);
  const int sig = k == static_cast<ssize_t>(sizeof si) ? static_cast<int>(si.ssi_signo) : SIGTERM;
  say(std::string("stopped by signal (") + signal_name(sig) + ") while waiting for a reader of " + what +
      "; nothing was tracked");
  return 0;
}


// Started with fd 0, 1 or 2 closed, the next open() (the signalfd, the input)
// would take its number and be read or written as that stream. Each closed
// one gets /dev/null; true for each that was closed.
struct ClosedStdio {
  bool in = false, out = false;
};
ClosedStdio reopen_closed_stdio() {
  ClosedStdio c;
  for (int fd = 0; fd <= 2; ++fd) {
    if (::fcntl(fd, F_GETFD) != -1 || errno != EBADF) continue;
    const int n = ::open("/dev/null", fd == 0 ? O_RDONLY : O_WRONLY);
    if (n >= 0 && n != fd) {
      ::dup2(n, fd);
      ::close(n);
    }
    if (fd == 0) c.in = true;
    if (fd == 1) c.out = true;
  }
  return c;
}

}  // namespace

int main(int argc, char** argv) {
  const ClosedStdio closed = reopen_closed_stdio();
  Options opt;
  try {
    opt = parse_options(argc, argv);
  } catch (const Error& e) {
    say(e.what());
    return 2;
  }
  if (opt.help) {
    std::fputs(usage_text(), stdout);
    return 0;
  }
  if (opt.version) {
    std::printf("oitrack-rt %s\n", OITRACK_VERSION);
    return 0;
  }
#if !OITRACK_WITH_IGTL
  if (!opt.igtl.empty()) {
    say("--igtl: this oitrack-rt was built without OpenIGTLink (install libopenigtlink-dev and rebuild)");
    return 2;
  }
#endif

  if (closed.in && opt.input == "-") {
    say("--input -: standard input is closed");
    return 2;
  }
  if (closed.out && (opt.output == "-" || opt.status == "-")) {
    say(std::string(opt.output == "-" ? "--output" : "--status") + " -: standard output is closed");
    return 2;
  }

  // Signals first: from here on SIGINT/SIGTERM are taken by the reader thread.
  const int sig_fd = block_stop_signals();
  if (sig_fd < 0) {
    say(std::string("cannot set up signal handling: ") + std::strerror(errno));
    return 2;
  }

  // Everything that can fail on bad input fails here, before any output.
  Rig rig;
  Input input;
  PoseWriter out;
  PoseWriter status_out;
  UdpSender udp;
#if OITRACK_WITH_IGTL
  IgtlServer igtl;
#endif
  std::unique_ptr<Tracker> tracker;
  try {
    rig = Rig::load(opt.rig);
    input = Input::open(opt.input, opt.baud);
    TrackerOptions topt;
    topt.kind = opt.filter;
    topt.coast_limit_s = opt.coast_limit_s;
    topt.ok_sigma_p = 1e-3 * opt.ok_sigma_mm;
    topt.ok_sigma_deg = opt.ok_sigma_deg;
    topt.calib_time_offset = opt.calib_time_offset;
    if (!opt.scale_test) topt.scale_test_z = 0.0;
    topt.noise_tolerance = opt.noise_tolerance;
    topt.calib_imu_position = opt.calib_imu_position;
    topt.pose_in_marker_frame = opt.pose_in_marker_frame;
    tracker = std::make_unique<Tracker>(rig, topt);
    // The tool-design check of `oitrack rig check`: a symmetric or
    // near-symmetric marker layout is said before any pose.
    for (const std::string& w : tracker->tool_design_warnings()) say("warning: tool design: " + w);
    if (!tracker->tool_design_skipped().empty())
      say("note: tool-design check skipped: " + tracker->tool_design_skipped());
    if (!out.open(opt.output, sig_fd)) return stopped_before_start(sig_fd, "the output '" + opt.output + "'");
    out.allow_buffering(!input.live());
    if (!opt.status.empty()) {
      if (!status_out.open(opt.status, sig_fd))
        return stopped_before_start(sig_fd, "the status output '" + opt.status + "'");
      if (status_out.same_file(out) || (status_out.is_stdout() && out.is_stdout()))
        throw UsageError("--status: '" + opt.status + "' is the same file as the --output; give it its own file");
      status_out.allow_buffering(!input.live());
    }
    if (!opt.udp.empty()) udp.open(opt.udp);
#if OITRACK_WITH_IGTL
    if (!opt.igtl.empty()) {
      igtl.open(opt.igtl, opt.igtl_device, opt.igtl_valid_only);
      say("OpenIGTLink server on " + igtl.address() + ", device '" + igtl.device() + "'" +
          (opt.igtl_valid_only ? ", valid poses only" : ""));
    }
#endif
  } catch (const std::exception& e) {
    say(e.what());
    return 2;
  }

  PoseOutputs outputs(out);
  if (status_out.is_open()) outputs.set_status(status_out);
  if (udp.is_open()) outputs.add(udp);
#if OITRACK_WITH_IGTL
  if (!opt.igtl.empty()) {
    outputs.add(igtl);
    igtl.start();  // before --realtime: the network thread stays SCHED_OTHER
  }
#endif
  RuntimeConfig cfg;
  cfg.handoff = opt.queue_handoff ? Handoff::Queue : Handoff::Inline;
  cfg.busy_poll = opt.busy_poll;
  cfg.predict_s = opt.predict_ms / 1000.0;
  cfg.stats_period_s = opt.stats_s;
  cfg.signal_fd = sig_fd;

  auto rt = std::make_unique<Runtime<Tracker, Estimate>>(input, rig.n_cameras(), *tracker, outputs, cfg);
  RuntimeResult& r = rt->run([&] {
    if (opt.realtime) go_realtime();
  });
#if OITRACK_WITH_IGTL
  igtl.stop();
#endif

  // ---------------------------------------------------------------- summary --
  // Which output failed, if one did (the pose stream first: it stops the run).
  const PoseWriter* failed_out = out.failed() != 0 ? &out : status_out.failed() != 0 ? &status_out : nullptr;
  std::string why = to_string(r.reason);
  if (r.reason == StopReason::Signal) why += std::string(" (") + signal_name(r.signal) + ")";
  if ((r.reason == StopReason::HangUp || r.reason == StopReason::ReadError) && r.read_errno != 0)
    why += std::string(": ") + std::strerror(r.read_errno);
  if (r.reason == StopReason::OutputClosed && failed_out != nullptr)
    why += std::string(": ") + failed_out->name() + ": " + std::strerror(failed_out->failed());
  if (r.reason == StopReason::OutputError) why += " (the output error line below)";
  say("summary: " + why + "; input " + input.name() + " (" + to_string(input.kind()) + "), filter " +
      to_string(opt.filter));
  if (r.reason == StopReason::OutputError && failed_out != nullptr) {
    // The one report of an output error (exit status 1).
    std::string m = "output error: writing " + failed_out->name() + " failed (" + std::strerror(failed_out->failed()) +
                    "); it ends with its last whole line, " + u(failed_out->lines_written()) + " lines";
    if (failed_out->cut_failed() != 0)
      m += std::string(" (but cutting off a partial line failed: ") + std::strerror(failed_out->cut_failed()) + ")";
    say(m);
  }
  say(r.decoder.summary());
  const TrackerStats& ts = tracker->stats();
  say(ts.summary());
  const RtCounters& c = r.counters;
  // Late CAMERA frames are the normal case (exposure → readout → transfer
  // takes tens of ms): they are folded in by re-propagation. Only frames
  // that could not be used are problems.
  say("camera frames applied late (normal readout delay): " + u(ts.camera_late) +
      "; not used: too old for the history " + u(ts.camera_too_old) + ", beyond the protocol's 100 ms (decoder) " +
      u(r.decoder.late_dropped) + ", camera ring overflow " + u(ts.camera_overflow));
  say("poses written " + u(c.poses) + " (" + out.name() + "); poses not written: " + u(c.not_written) +
      "; not finite (not written) " + u(c.non_finite) + "; output errors " + u(c.output_errors) +
      "; tracker exceptions " + u(r.tracker_exceptions));
  say("status: OK " + u(c.by_status[0]) + ", COASTING " + u(c.by_status[1]) + ", INVALID " + u(c.by_status[2]) +
      (status_out.is_open() ? "; status lines written " + u(c.status_lines) + " (" + status_out.name() + ")" : ""));
  say("queue: frames " + u(r.reader.queued) + ", overflow (live input, dropped) " + u(r.reader.overflow) +
      ", back-pressure waits " + u(r.reader.backpressure) + ", high water " + u(r.queue_high_water) + "/" +
      u(kQueueCapacity) + "; reads " + u(r.reader.reads) + ", empty polls " + u(r.reader.empty_polls) +
      ", consumer sleeps " + u(c.wakeups) + ", processed inline by the reader " + u(r.inline_frames) +
      (r.writer_thread ? "; poses written by the writer thread" : ""));
  char buf[256];
  r.processing.format(buf, sizeof buf);
  say(std::string("processing per frame: ") + buf);
  r.processing_imu.format(buf, sizeof buf);
  say(std::string("  IMU frames: ") + buf);
  r.processing_camera.format(buf, sizeof buf);
  say(std::string("  CAMERA frames: ") + buf);
  r.latency.format(buf, sizeof buf);
  say(std::string("read-to-pose latency: ") + buf);
  if (udp.is_open())
    say("udp " + udp.target() + ": sent " + u(udp.sent()) + ", dropped " + u(udp.dropped()) + ", errors " +
        u(udp.errors()));
#if OITRACK_WITH_IGTL
  if (!opt.igtl.empty()) {
    const IgtlStats s = igtl.stats();
    say("igtl " + igtl.address() + ": clients " + u(s.clients) + ", messages " + u(s.messages) +
        ", skipped for slow clients " + u(s.slow_drops) + ", skipped (server behind) " + u(s.queue_drops) +
        (opt.igtl_valid_only ? ", INVALID not sent " + u(s.not_valid) : ""));
  }
#endif
  if (r.reason == StopReason::OutputError) return 1;
  return 0;
}
