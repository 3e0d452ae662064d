// The real-time pieces of oitrack-rt (cpp/include/oitrack/app): the SPSC
// ring and its doorbell, the histogram, options, inputs (file, FIFO, pty),
// the pose writer, UDP, prediction, the two-thread runtime with a scripted
// tracker, the no-allocation steady state, and a bounded fuzz of the input
// path (decoder + tracker) in AppFuzz.*.
#include <gtest/gtest.h>

#include <fcntl.h>
#include <netinet/in.h>
#include <poll.h>
#include <pthread.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/signalfd.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <termios.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <future>
#include <new>
#include <random>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "fixtures.hpp"
#include "oitrack/app/input.hpp"
#include "oitrack/app/options.hpp"
#include "oitrack/app/pose_output.hpp"
#include "oitrack/app/rt_stats.hpp"
#include "oitrack/app/pose_outputs.hpp"
#include "oitrack/app/pose_sink.hpp"
#include "oitrack/app/runtime.hpp"
#include "oitrack/app/threaded_sink.hpp"
#include "oitrack/app/spsc_queue.hpp"
#include "oitrack/app/udp.hpp"
#include "oitrack/io/tum.hpp"
#include "oitrack/io/wire_decoder.hpp"
#include "oitrack/io/wire_encoder.hpp"
#include "oitrack/filter/tracker.hpp"

// ---------------------------------------------------------------------------
// Allocation counting for the no-heap checks: every global operator new of
// this test binary goes through here; it counts only while a thread has
// switched counting on, and otherwise behaves as the default one.
namespace {
std::atomic<long> g_allocs{0};
thread_local bool g_count_allocs = false;
std::atomic<bool> g_count_all_threads{false};
bool counting() { return g_count_allocs || g_count_all_threads.load(std::memory_order_relaxed); }
void* counted_alloc(std::size_t n) {
  if (counting()) g_allocs.fetch_add(1, std::memory_order_relaxed);
  void* p = std::malloc(n != 0 ? n : 1);
  if (p == nullptr) throw std::bad_alloc();
  return p;
}
void* counted_aligned_alloc(std::size_t n, std::size_t a) {
  if (counting()) g_allocs.fetch_add(1, std::memory_order_relaxed);
  if (a < sizeof(void*)) a = sizeof(void*);
  void* p = nullptr;
  if (posix_memalign(&p, a, n != 0 ? n : 1) != 0) throw std::bad_alloc();
  return p;
}
struct CountAllocs {
  long start;
  bool all;
  /// all_threads: count in every thread (threads started meanwhile too).
  explicit CountAllocs(bool all_threads = false) : start(g_allocs.load()), all(all_threads) {
    g_count_allocs = true;
    if (all) g_count_all_threads.store(true);
  }
  ~CountAllocs() {
    g_count_allocs = false;
    if (all) g_count_all_threads.store(false);
  }
  long count() const { return g_allocs.load() - start; }
};
}  // namespace

void* operator new(std::size_t n) { return counted_alloc(n); }
void* operator new[](std::size_t n) { return counted_alloc(n); }
void* operator new(std::size_t n, const std::nothrow_t&) noexcept {
  try {
    return counted_alloc(n);
  } catch (...) {
    return nullptr;
  }
}
void* operator new[](std::size_t n, const std::nothrow_t&) noexcept {
  try {
    return counted_alloc(n);
  } catch (...) {
    return nullptr;
  }
}
void* operator new(std::size_t n, std::align_val_t a) { return counted_aligned_alloc(n, static_cast<std::size_t>(a)); }
void* operator new[](std::size_t n, std::align_val_t a) {
  return counted_aligned_alloc(n, static_cast<std::size_t>(a));
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
void operator delete(void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete(void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }

namespace {

using namespace oitrack;
using namespace oitrack::app;
using Bytes = std::vector<std::uint8_t>;

// A temporary directory removed at the end of the test.
struct TempDir {
  std::string path;
  TempDir() {
    char tmpl[] = "/tmp/oitrack-app-XXXXXX";
    path = mkdtemp(tmpl);
  }
  ~TempDir() {
    const std::string cmd = "rm -rf '" + path + "'";
    if (std::system(cmd.c_str()) != 0) {
    }
  }
  std::string file(const std::string& name) const { return path + "/" + name; }
};

void write_file(const std::string& path, const Bytes& b) {
  std::ofstream f(path, std::ios::binary);
  f.write(reinterpret_cast<const char*>(b.data()), static_cast<std::streamsize>(b.size()));
}
std::string read_text(const std::string& path) {
  std::ifstream f(path);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}
std::vector<std::string> lines_of(const std::string& s) {
  std::vector<std::string> out;
  std::istringstream in(s);
  std::string l;
  while (std::getline(in, l)) out.push_back(l);
  return out;
}

ImuPayload imu_payload(int k) {
  ImuPayload p;
  p.gyro = {static_cast<std::int16_t>(k % 1000), 2, 3};
  p.accel = {0, 0, 400};
  return p;
}

CameraPayload camera_payload() {
  CameraPayload c;
  c.cameras = 2;
  c.slots = 4;
  for (int cam = 0; cam < 2; ++cam)
    for (int s = 0; s < 3; ++s) c.blob(cam, s) = RawBlob{static_cast<std::uint16_t>(16 * (400 + 50 * s)), 16 * 380, 3};
  return c;
}

// n IMU frames at 4 ms with a CAMERA frame every 10th.
Bytes make_stream(int n, std::uint32_t t0 = 1000000) {
  WireWriter w;
  for (int k = 0; k < n; ++k) {
    const std::uint32_t t = t0 + static_cast<std::uint32_t>(4000 * k);
    w.imu(t, imu_payload(k));
    if (k % 10 == 5) w.camera(t - 2000, camera_payload());
  }
  return w.bytes;
}

// A scripted tracker: one pose per IMU frame, optionally slow or non-finite.
struct FakeEstimate {
  double t = 0.0;
  Vec3 p = Vec3::Zero(), v = Vec3::Zero(), a = Vec3::Zero(), w_body = Vec3::Zero();
  Quat q = Quat::Identity();
  PoseStatus status = PoseStatus::Ok;
};
struct FakeTracker {
  std::vector<double> imu_t;  // reserved up front: the push path must not allocate
  std::atomic<std::uint64_t> frames{0};
  int delay_us = 0;
  int nan_every = 0;  // every n-th pose non-finite
  bool cycle_status = false;  // pose k: OK, COASTING, INVALID for k mod 3 = 0, 1, 2
  FakeTracker() { imu_t.reserve(1 << 20); }
  bool push(const Frame& f, FakeEstimate* e) {
    frames.fetch_add(1, std::memory_order_relaxed);
    if (delay_us > 0) std::this_thread::sleep_for(std::chrono::microseconds(delay_us));
    if (f.type != FrameType::Imu) return false;
    if (imu_t.size() < imu_t.capacity()) imu_t.push_back(f.t);
    e->t = f.t;
    e->p = Vec3(f.imu.gyro[0] * 1e-3, 0.25, 1.5);
    e->v = Vec3(0.1, 0.0, 0.0);
    e->q = Quat(Eigen::AngleAxisd(0.1, Vec3::UnitZ()));
    if (nan_every > 0 && imu_t.size() % static_cast<std::size_t>(nan_every) == 0) e->p.x() = std::nan("");
    e->status = cycle_status ? static_cast<PoseStatus>((imu_t.size() - 1) % 3) : PoseStatus::Ok;
    return true;
  }
};

using FakeRuntime = Runtime<FakeTracker, FakeEstimate>;

// Runs f with a deadline; fails the test (instead of hanging) when it is late.
template <class F>
bool finishes_within(std::chrono::seconds limit, F f) {
  auto fut = std::async(std::launch::async, f);
  if (fut.wait_for(limit) != std::future_status::ready) {
    ADD_FAILURE() << "did not finish within " << limit.count() << " s";
    fut.wait();  // a hang will show as the ctest timeout
    return false;
  }
  fut.get();
  return true;
}

// =========================================================== SPSC queue ====

TEST(AppSpscQueue, FifoOrderFullAndEmpty) {
  SpscQueue<int, 8> q;
  EXPECT_TRUE(q.empty());
  int v = -1;
  EXPECT_FALSE(q.try_pop(&v));
  for (int i = 0; i < 8; ++i) EXPECT_TRUE(q.try_push(i)) << i;
  EXPECT_TRUE(q.full());
  EXPECT_FALSE(q.try_push(99));
  EXPECT_EQ(q.size(), 8u);
  EXPECT_EQ(q.high_water(), 8u);
  for (int i = 0; i < 8; ++i) {
    ASSERT_TRUE(q.try_pop(&v));
    EXPECT_EQ(v, i);
  }
  EXPECT_TRUE(q.empty());
  // Wrap the indices many times.
  for (int i = 0; i < 1000; ++i) {
    ASSERT_TRUE(q.try_push(i));
    ASSERT_TRUE(q.try_pop(&v));
    ASSERT_EQ(v, i);
  }
}

TEST(AppSpscQueue, ClaimCommitFrontPop) {
  SpscQueue<std::uint64_t, 4> q;
  for (std::uint64_t i = 0; i < 4; ++i) {
    auto* s = q.claim();
    ASSERT_NE(s, nullptr);
    *s = 10 + i;
    q.commit();
  }
  EXPECT_EQ(q.claim(), nullptr);
  for (std::uint64_t i = 0; i < 4; ++i) {
    const auto* f = q.front();
    ASSERT_NE(f, nullptr);
    EXPECT_EQ(*f, 10 + i);
    q.pop();
  }
  EXPECT_EQ(q.front(), nullptr);
}

TEST(AppSpscQueue, TwoThreadsKeepEveryValueInOrder) {
  static SpscQueue<std::uint64_t, 64> q;  // small: forces many full/empty transitions
  Doorbell data, space;
  constexpr std::uint64_t kN = 300000;
  std::atomic<bool> bad{false};
  std::thread consumer([&] {
    std::uint64_t expect = 0;
    while (expect < kN) {
      const auto* f = q.front();
      if (f == nullptr) {
        const auto key = data.prepare_wait();
        if (q.front() == nullptr) data.wait(key, 50000000);
        data.done_wait();
        continue;
      }
      if (*f != expect) bad = true;
      ++expect;
      q.pop();
      space.notify();
    }
  });
  for (std::uint64_t i = 0; i < kN;) {
    if (q.try_push(i)) {
      ++i;
      data.notify();
      continue;
    }
    const auto key = space.prepare_wait();
    if (q.full()) space.wait(key, 50000000);
    space.done_wait();
  }
  consumer.join();
  EXPECT_FALSE(bad.load());
  EXPECT_TRUE(q.empty());
}

TEST(AppDoorbell, WakesASleeperPromptly) {
  Doorbell bell;
  std::atomic<int> flag{0};
  std::atomic<std::int64_t> woke_after{-1};
  std::thread waiter([&] {
    const auto t0 = monotonic_ns();
    while (flag.load() == 0) {
      const auto key = bell.prepare_wait();
      if (flag.load() == 0) bell.wait(key, 5000000000LL);
      bell.done_wait();
    }
    woke_after = monotonic_ns() - t0;
  });
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  flag = 1;
  bell.notify();
  waiter.join();
  EXPECT_GE(woke_after.load(), 40000000);
  EXPECT_LT(woke_after.load(), 2000000000LL);  // not the 5 s timeout
  EXPECT_EQ(bell.wakeups(), 1u);
  bell.notify();  // nobody waits: no system call
  EXPECT_EQ(bell.wakeups(), 1u);
}

// ============================================================ histogram ====

TEST(AppHistogram, BucketsAreMonotonicAndTight) {
  for (int i = 0; i + 1 < LatencyHistogram::kBuckets; ++i)
    ASSERT_LT(LatencyHistogram::lower(i), LatencyHistogram::lower(i + 1)) << i;
  std::mt19937_64 g(7);
  for (int k = 0; k < 100000; ++k) {
    const std::uint64_t v = g() >> (24 + g() % 40);
    const int i = LatencyHistogram::index(v);
    ASSERT_LE(LatencyHistogram::lower(i), v);
    if (i + 1 < LatencyHistogram::kBuckets) {
      ASSERT_GT(LatencyHistogram::lower(i + 1), v);
    }
  }
}

TEST(AppHistogram, PercentilesWithinTwoPercent) {
  LatencyHistogram h;
  std::vector<std::uint64_t> v;
  std::mt19937_64 g(3);
  std::lognormal_distribution<double> d(std::log(20000.0), 0.8);
  for (int i = 0; i < 50000; ++i) {
    const auto x = static_cast<std::uint64_t>(d(g));
    v.push_back(x);
    h.record(static_cast<std::int64_t>(x));
  }
  std::sort(v.begin(), v.end());
  for (double p : {0.5, 0.9, 0.99, 0.999}) {
    const double exact = static_cast<double>(v[static_cast<std::size_t>(p * (v.size() - 1))]);
    EXPECT_NEAR(static_cast<double>(h.percentile(p)), exact, 0.02 * exact) << p;
  }
  EXPECT_EQ(h.min(), v.front());
  EXPECT_EQ(h.max(), v.back());
  EXPECT_EQ(h.count(), v.size());
  char buf[200];
  EXPECT_GT(h.format(buf, sizeof buf), 20);
  EXPECT_NE(std::string(buf).find("p90"), std::string::npos);
  LatencyHistogram e;
  EXPECT_EQ(e.percentile(0.5), 0u);
  e.merge(h);
  EXPECT_EQ(e.count(), h.count());
  e.clear();
  EXPECT_EQ(e.count(), 0u);
}

// ============================================================== options ====

Options parse(std::vector<std::string> a) {
  a.insert(a.begin(), "oitrack-rt");
  std::vector<const char*> argv;
  for (auto& s : a) argv.push_back(s.c_str());
  return parse_options(static_cast<int>(argv.size()), argv.data());
}

TEST(AppOptions, ParsesEverything) {
  const Options o = parse({"--rig", "r.json", "--input=/dev/ttyUSB0", "--baud", "460800", "--output", "out.tum",
                           "--filter", "mekf", "--predict", "12.5", "--igtl", "18944", "--udp", "127.0.0.1:5000",
                           "--stats", "2", "--realtime", "--busy-poll", "--handoff", "queue"});
  EXPECT_EQ(o.rig, "r.json");
  EXPECT_EQ(o.input, "/dev/ttyUSB0");
  EXPECT_EQ(o.baud, 460800);
  EXPECT_EQ(o.output, "out.tum");
  EXPECT_EQ(o.filter, EstimatorKind::MEKF);
  EXPECT_DOUBLE_EQ(o.predict_ms, 12.5);
  EXPECT_EQ(o.igtl, "18944");
  EXPECT_EQ(o.udp, "127.0.0.1:5000");
  EXPECT_DOUBLE_EQ(o.stats_s, 2.0);
  EXPECT_TRUE(o.realtime);
  EXPECT_TRUE(o.busy_poll);
  EXPECT_TRUE(o.queue_handoff);
}

TEST(AppOptions, DefaultsAndOptionalStatsValue) {
  Options o = parse({"--rig", "r", "--input", "-"});
  EXPECT_EQ(o.output, "-");
  EXPECT_EQ(o.baud, 115200);
  EXPECT_EQ(o.filter, EstimatorKind::RIEKF);
  EXPECT_EQ(o.stats_s, 0.0);
  EXPECT_FALSE(o.busy_poll);
  EXPECT_FALSE(o.queue_handoff);
  o = parse({"--rig", "r", "--stats", "--input", "-"});
  EXPECT_DOUBLE_EQ(o.stats_s, 1.0);
  o = parse({"--rig", "r", "--input", "-", "--stats"});
  EXPECT_DOUBLE_EQ(o.stats_s, 1.0);
  o = parse({"--rig", "r", "--input", "-", "--stats=0.5"});
  EXPECT_DOUBLE_EQ(o.stats_s, 0.5);
  EXPECT_EQ(parse({"--filter", "optical", "--rig", "r", "--input", "x"}).filter, EstimatorKind::OpticalOnly);
  EXPECT_EQ(parse({"--filter", "indirect", "--rig", "r", "--input", "x"}).filter, EstimatorKind::IndirectEKF);
  EXPECT_TRUE(parse({"--help"}).help);
  EXPECT_TRUE(parse({"--version"}).version);
}

TEST(AppOptions, ErrorsNameTheProblem) {
  auto msg = [](std::vector<std::string> a) -> std::string {
    try {
      parse(std::move(a));
    } catch (const UsageError& e) {
      return e.what();
    }
    return "";
  };
  EXPECT_NE(msg({"--input", "x"}).find("--rig"), std::string::npos);
  EXPECT_NE(msg({"--rig", "r"}).find("--input"), std::string::npos);
  EXPECT_NE(msg({"--rig", "r", "--input", "x", "--filter", "ukf"}).find("ukf"), std::string::npos);
  EXPECT_NE(msg({"--rig", "r", "--input", "x", "--baud", "fast"}).find("--baud"), std::string::npos);
  EXPECT_NE(msg({"--rig", "r", "--input", "x", "--predict", "-3"}).find("--predict"), std::string::npos);
  EXPECT_NE(msg({"--rig", "r", "--input", "x", "--bogus"}).find("--bogus"), std::string::npos);
  EXPECT_NE(msg({"--rig", "r", "--input", "x", "stray"}).find("stray"), std::string::npos);
  EXPECT_NE(msg({"--rig"}).find("--rig"), std::string::npos);
  EXPECT_NE(msg({"--rig", "r", "--input", "x", "--stats=-1"}).find("--stats"), std::string::npos);
  EXPECT_NE(msg({"--rig", "r", "--input", "x", "--busy-poll=1"}).find("--busy-poll"), std::string::npos);
  EXPECT_NE(std::string(usage_text()).find("--input"), std::string::npos);
}

// ================================================================ input ====

TEST(AppInput, MissingFileAndDirectoryAreClearErrors) {
  TempDir d;
  try {
    Input::open(d.file("nope.bin"));
    FAIL();
  } catch (const IoError& e) {
    EXPECT_NE(std::string(e.what()).find("nope.bin"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("No such file"), std::string::npos);
  }
  EXPECT_THROW(Input::open(d.path), IoError);
  EXPECT_THROW(Input::open(""), IoError);
}

TEST(AppInput, KindsOfInput) {
  TempDir d;
  write_file(d.file("s.bin"), make_stream(3));
  Input f = Input::open(d.file("s.bin"));
  EXPECT_EQ(f.kind(), InputKind::File);
  EXPECT_FALSE(f.live());
  ASSERT_EQ(mkfifo(d.file("fifo").c_str(), 0600), 0);
  Input q = Input::open(d.file("fifo"));  // does not wait for a writer
  EXPECT_EQ(q.kind(), InputKind::Fifo);
  EXPECT_TRUE(q.live());
  Input n = Input::open("/dev/null");
  EXPECT_EQ(n.kind(), InputKind::Stream);
}

TEST(AppInput, PtyIsRaw8N1WithoutFlowControl) {
  const int master = posix_openpt(O_RDWR | O_NOCTTY);
  ASSERT_GE(master, 0);
  ASSERT_EQ(grantpt(master), 0);
  ASSERT_EQ(unlockpt(master), 0);
  const std::string slave = ptsname(master);
  {
    Input in = Input::open(slave, 460800);
    EXPECT_EQ(in.kind(), InputKind::Tty);
    termios t;
    ASSERT_EQ(tcgetattr(in.fd(), &t), 0);
    EXPECT_EQ(cfgetispeed(&t), static_cast<speed_t>(B460800));
    EXPECT_EQ(t.c_cflag & CSIZE, static_cast<tcflag_t>(CS8));
    EXPECT_EQ(t.c_cflag & (PARENB | CSTOPB | CRTSCTS), 0u);
    EXPECT_NE(t.c_cflag & CLOCAL, 0u);
    EXPECT_EQ(t.c_lflag & (ICANON | ECHO | ISIG), 0u);
    EXPECT_EQ(t.c_iflag & (IXON | IXOFF | ICRNL | ISTRIP), 0u);
    EXPECT_EQ(t.c_oflag & OPOST, 0u);
    EXPECT_EQ(t.c_cc[VMIN], 1);
    // Bytes that a cooked terminal would mangle (CR, ^C, ^S, 0xFF) pass.
    const std::uint8_t probe[] = {0x0D, 0x03, 0x13, 0x11, 0xFF, 0xA5, 0x5A, 0x0A};
    ASSERT_EQ(write(master, probe, sizeof probe), static_cast<ssize_t>(sizeof probe));
    std::uint8_t got[16];
    std::size_t n = 0;
    for (int tries = 0; tries < 100 && n < sizeof probe; ++tries) {
      pollfd p{in.fd(), POLLIN, 0};
      poll(&p, 1, 20);
      std::size_t k = 0;
      int err = 0;
      if (read_some(in.fd(), got + n, sizeof got - n, &k, &err) == ReadResult::Data) n += k;
    }
    ASSERT_EQ(n, sizeof probe);
    EXPECT_EQ(std::memcmp(got, probe, sizeof probe), 0);
  }
  try {
    Input::open(slave, 12345);
    FAIL();
  } catch (const IoError& e) {
    EXPECT_NE(std::string(e.what()).find("12345"), std::string::npos);
  }
  close(master);
}

// ========================================================== pose output ====

TEST(AppPoseWriter, FileAndBufferedFileAndClosedPipe) {
  TempDir d;
  char line[160];
  const int n = format_tum_line(line, sizeof line, 1.5, Vec3(1, 2, 3), Quat::Identity());
  ASSERT_GT(n, 0);
  {
    PoseWriter w;
    w.open(d.file("a.tum"));
    for (int i = 0; i < 3; ++i) ASSERT_TRUE(w.write_line(line, static_cast<std::size_t>(n)));
    EXPECT_EQ(lines_of(read_text(d.file("a.tum"))).size(), 3u);  // unbuffered: there at once
  }
  {
    PoseWriter w;
    w.open(d.file("b.tum"));
    w.allow_buffering(true);
    EXPECT_TRUE(w.buffered());
    for (int i = 0; i < 10000; ++i) ASSERT_TRUE(w.write_line(line, static_cast<std::size_t>(n)));
  }
  EXPECT_EQ(lines_of(read_text(d.file("b.tum"))).size(), 10000u);
  EXPECT_THROW(PoseWriter().open(d.file("no/such/dir.tum")), IoError);

  int p[2];
  ASSERT_EQ(pipe(p), 0);
  close(p[0]);
  signal(SIGPIPE, SIG_IGN);
  // A PoseWriter on a pipe whose reader is gone: EPIPE, no crash.
  const int saved = dup(STDOUT_FILENO);
  dup2(p[1], STDOUT_FILENO);
  {
    PoseWriter w;
    w.open("-");
    EXPECT_FALSE(w.write_line(line, static_cast<std::size_t>(n)));
    EXPECT_EQ(w.failed(), EPIPE);
  }
  dup2(saved, STDOUT_FILENO);
  close(saved);
  close(p[1]);
}

TEST(AppPredict, ConstantAccelerationAndBodyRate) {
  const Vec3 p(0.1, 0.2, 1.0), v(0.5, 0.0, -0.2), a(0.0, 1.0, 0.0), w(0.0, 0.0, 2.0);
  const Quat q(Eigen::AngleAxisd(0.3, Vec3::UnitX()));
  Vec3 p2;
  Quat q2;
  predict_pose(p, v, a, q, w, 0.02, &p2, &q2);
  EXPECT_NEAR((p2 - (p + 0.02 * v + 0.5 * 0.0004 * a)).norm(), 0.0, 1e-15);
  const Quat expect = q * Quat(Eigen::AngleAxisd(0.04, Vec3::UnitZ()));
  EXPECT_NEAR(quat_distance(q2, expect), 0.0, 1e-12);
  predict_pose(p, v, a, q, w, 0.0, &p2, &q2);
  EXPECT_EQ(p2, p);
  EXPECT_NEAR(quat_distance(q2, q), 0.0, 1e-15);
}

// ================================================================== UDP ====

// A UDP socket bound to a free loopback port; *target is its "127.0.0.1:PORT". −1 on failure.
int udp_receiver(std::string* target) {
  const int rx = socket(AF_INET, SOCK_DGRAM, 0);
  if (rx < 0) return -1;
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t len = sizeof a;
  if (bind(rx, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0 ||
      getsockname(rx, reinterpret_cast<sockaddr*>(&a), &len) != 0) {
    close(rx);
    return -1;
  }
  *target = "127.0.0.1:" + std::to_string(ntohs(a.sin_port));
  return rx;
}

TEST(AppUdp, OneDatagramPerPoseEqualToTheLine) {
  std::string target;
  const int rx = udp_receiver(&target);
  ASSERT_GE(rx, 0);
  UdpSender s;
  s.open(target);
  char line[160];
  const int n = format_tum_line(line, sizeof line, 2.25, Vec3(0.1, -0.2, 1.3), Quat(0.9, 0.1, 0.2, 0.3));
  ASSERT_TRUE(s.send(line, static_cast<std::size_t>(n)));
  char got[256];
  pollfd p{rx, POLLIN, 0};
  ASSERT_EQ(poll(&p, 1, 2000), 1);
  const ssize_t k = recv(rx, got, sizeof got, 0);
  ASSERT_EQ(k, n);
  EXPECT_EQ(std::string(got, static_cast<std::size_t>(k)), std::string(line, static_cast<std::size_t>(n)));
  EXPECT_EQ(s.sent(), 1u);
  close(rx);

  std::string h, port;
  split_host_port("[::1]:9", "--udp", &h, &port);
  EXPECT_EQ(h, "::1");
  EXPECT_EQ(port, "9");
  EXPECT_THROW(split_host_port("localhost", "--udp", &h, &port), Error);
  EXPECT_THROW(split_host_port("localhost:0", "--udp", &h, &port), Error);
  EXPECT_THROW(split_host_port(":5", "--udp", &h, &port), Error);
  UdpSender bad;
  EXPECT_THROW(bad.open("no.such.host.invalid:5000"), Error);
}

// ============================================================ pose sinks ====

// Records what it is given, and from which thread.
struct RecordingSink final : PoseSink {
  std::vector<double> t;
  std::vector<std::string> lines;  // the tum_line it was handed (empty if none)
  std::vector<std::thread::id> threads;
  int flushes = 0;
  int err = 0;
  bool take = true;
  bool is_ready = true;
  bool write(const PoseRecord& p) override {
    t.push_back(p.t);
    lines.emplace_back(p.tum_line);
    threads.push_back(std::this_thread::get_id());
    return take;
  }
  bool ready() const override { return is_ready; }
  void flush() override { ++flushes; }
  int error() const override { return err; }
};

PoseRecord pose_at(double t, PoseStatus st = PoseStatus::Ok) {
  return make_pose_record(t, Vec3(0.1, 0.2, 1.5), Quat(Eigen::AngleAxisd(0.1, Vec3::UnitZ())), st, monotonic_ns());
}

TEST(AppPoseSink, FanoutCallsEverySinkInOrder) {
  RecordingSink a, b, c;
  FanoutSink fan;
  ASSERT_TRUE(fan.add(a));
  ASSERT_TRUE(fan.add(b));
  ASSERT_TRUE(fan.add(c));
  EXPECT_EQ(fan.size(), 3);
  for (int k = 0; k < 5; ++k) EXPECT_TRUE(fan.write(pose_at(k)));
  for (const RecordingSink* s : {&a, &b, &c}) EXPECT_EQ(s->t, (std::vector<double>{0, 1, 2, 3, 4}));
  // One sink refusing: the others still get the pose; the fan-out says so.
  b.take = false;
  EXPECT_FALSE(fan.write(pose_at(5)));
  EXPECT_EQ(a.t.size(), 6u);
  EXPECT_EQ(c.t.size(), 6u);
  fan.flush();
  EXPECT_EQ(a.flushes + b.flushes + c.flushes, 3);
  EXPECT_TRUE(fan.ready());
  c.is_ready = false;
  EXPECT_FALSE(fan.ready());
  EXPECT_EQ(fan.error(), 0);
  b.err = EPIPE;
  EXPECT_EQ(fan.error(), EPIPE);
  FanoutSink full;
  for (int k = 0; k < FanoutSink::kMaxSinks; ++k) EXPECT_TRUE(full.add(a));
  EXPECT_FALSE(full.add(a));
}

TEST(AppPoseSink, ThreadedSinkDeliversEveryPoseInOrderFromOneThread) {
  RecordingSink inner;
  inner.t.reserve(100000);
  StopControl stop;
  ThreadedSink ts(inner, stop);
  ts.start();
  const int kPoses = 3 * static_cast<int>(ThreadedSink::kCapacity) + 17;  // several rings' worth: the producer waits
  for (int k = 0; k < kPoses; ++k) ASSERT_TRUE(ts.write(pose_at(k)));
  ts.flush();  // the writer wrote everything, flushed the inner sink, ended
  ASSERT_EQ(inner.t.size(), static_cast<std::size_t>(kPoses));
  for (int k = 0; k < kPoses; ++k) ASSERT_EQ(inner.t[static_cast<std::size_t>(k)], k);
  for (const auto& id : inner.threads) ASSERT_EQ(id, inner.threads[0]);
  EXPECT_NE(inner.threads[0], std::this_thread::get_id());
  EXPECT_EQ(inner.flushes, 1);
  for (const auto& l : inner.lines) ASSERT_TRUE(l.empty());  // no line crosses threads
  EXPECT_EQ(ts.error(), 0);
  EXPECT_FALSE(stop.requested());
}

TEST(AppPoseSink, ThreadedSinkPublishesAnInnerFailureAndStops) {
  RecordingSink inner;
  StopControl stop;
  ThreadedSink ts(inner, stop);
  inner.err = ENOSPC;  // fails at its first pose
  ts.start();
  EXPECT_TRUE(ts.write(pose_at(0)));
  for (int i = 0; i < 2000 && !stop.requested(); ++i) {
    ts.write(pose_at(1));  // a batch wakes the writer
    std::this_thread::sleep_for(std::chrono::microseconds(100));
  }
  EXPECT_TRUE(stop.requested());
  EXPECT_EQ(ts.error(), ENOSPC);
  // Stopped: a full ring no longer blocks the producer.
  for (std::size_t k = 0; k < 2 * ThreadedSink::kCapacity; ++k) ts.write(pose_at(2));
  ts.flush();
  EXPECT_EQ(ts.error(), ENOSPC);
}

TEST(AppPoseOutputs, PoseStreamLeadsAndEveryStreamGetsItsLine) {
  TempDir d;
  PoseWriter out, status;
  out.open(d.file("o.tum"));
  status.open(d.file("s.txt"));
  RecordingSink extra;
  PoseOutputs outs(out);
  outs.set_status(status);
  ASSERT_TRUE(outs.add(extra));
  EXPECT_TRUE(outs.write(pose_at(1.5, PoseStatus::Coasting)));
  PoseRecord bad = pose_at(2.0);
  bad.p[1] = std::nan("");
  EXPECT_FALSE(outs.write(bad));  // not finite: nowhere
  EXPECT_TRUE(outs.write(pose_at(2.5, PoseStatus::Invalid)));
  EXPECT_EQ(outs.written(), 2u);
  outs.flush();
  RtCounters c;
  outs.finish(&c);
  EXPECT_EQ(c.produced, 2u);
  EXPECT_EQ(c.non_finite, 1u);
  EXPECT_EQ(c.poses, 2u);
  EXPECT_EQ(c.status_lines, 2u);
  EXPECT_EQ(c.by_status[1], 1u);
  EXPECT_EQ(c.by_status[2], 1u);
  EXPECT_EQ(c.not_written, 0u);
  EXPECT_EQ(outs.latency().count(), 2u);
  const auto poses = lines_of(read_text(d.file("o.tum")));
  ASSERT_EQ(poses.size(), 2u);
  // The other sinks get the pose stream's line itself, formatted once.
  ASSERT_EQ(extra.lines.size(), 2u);
  EXPECT_EQ(extra.lines[0], poses[0] + "\n");
  EXPECT_EQ(extra.lines[1], poses[1] + "\n");
  EXPECT_EQ(lines_of(read_text(d.file("s.txt"))),
            (std::vector<std::string>{"1.500000 COASTING", "2.500000 INVALID"}));
}

TEST(AppPoseOutputs, APoseThePoseStreamRefusedGoesNowhereElse) {
  PoseWriter out;
  out.open("/dev/full");  // every write fails (ENOSPC)
  RecordingSink extra;
  PoseOutputs outs(out);
  outs.add(extra);
  EXPECT_FALSE(outs.write(pose_at(1.0)));
  EXPECT_EQ(outs.error(), ENOSPC);
  EXPECT_FALSE(outs.write(pose_at(2.0)));  // after a failure: counted, not written
  EXPECT_TRUE(extra.t.empty());
  RtCounters c;
  outs.finish(&c);
  EXPECT_EQ(c.produced, 2u);
  EXPECT_EQ(c.poses, 0u);
  EXPECT_EQ(c.not_written, 2u);
  EXPECT_EQ(c.output_errors, 1u);
}

TEST(AppUdp, SinkSendsTheLineAndTheStatus) {
  std::string target;
  const int rx = udp_receiver(&target);
  ASSERT_GE(rx, 0);
  UdpSender s;
  s.open(target);
  PoseSink& sink = s;
  const PoseRecord r = pose_at(3.25, PoseStatus::Coasting);
  ASSERT_TRUE(sink.write(r));  // no tum_line: the sink formats it
  char line[160];
  const int n = format_tum_line(line, sizeof line, r.t, r.position(), r.attitude());
  char got[256];
  pollfd p{rx, POLLIN, 0};
  ASSERT_EQ(poll(&p, 1, 2000), 1);
  const ssize_t k = recv(rx, got, sizeof got, 0);
  ASSERT_GT(k, 0);
  EXPECT_EQ(std::string(got, static_cast<std::size_t>(k)),
            std::string(line, static_cast<std::size_t>(n - 1)) + " COASTING\n");
  close(rx);
}

// ============================================================== runtime ====

struct RunOut {
  RuntimeResult result;
  std::vector<std::string> lines;
};

RunOut run_fake(Input& in, FakeTracker& tr, const std::string& out_path, RuntimeConfig cfg = {}) {
  PoseWriter w;
  w.open(out_path);
  w.allow_buffering(!in.live());
  RunOut r;
  {
    PoseOutputs outs(w);
    FakeRuntime rt(in, 2, tr, outs, cfg);
    r.result = rt.run();
  }
  w.flush();
  r.lines = lines_of(read_text(out_path));
  return r;
}

// A thread that opens the FIFO `path` for writing (after `delay`), writes `s`
// in chunks of `chunk` bytes (0: all at once), sleeping `pause` after every
// `pause_every`-th chunk, closes it and sets *done. `s` must outlive it.
std::thread write_fifo(const std::string& path, const Bytes& s, std::size_t chunk = 0, std::size_t pause_every = 0,
                       std::chrono::microseconds pause = {}, std::chrono::milliseconds delay = {},
                       std::atomic<bool>* done = nullptr) {
  return std::thread([=, &s] {
    std::this_thread::sleep_for(delay);
    const int fd = open(path.c_str(), O_WRONLY);
    if (fd < 0) return;
    const std::size_t step = chunk == 0 ? s.size() : chunk;
    for (std::size_t off = 0, k = 0; off < s.size(); off += step, ++k) {
      const std::size_t n = std::min(step, s.size() - off);
      if (write(fd, s.data() + off, n) != static_cast<ssize_t>(n)) break;
      if (pause_every != 0 && k % pause_every == 0) std::this_thread::sleep_for(pause);
    }
    close(fd);
    if (done != nullptr) done->store(true);
  });
}

TEST(AppRuntime, FileInputLosesNothingUnderBackPressure) {
  TempDir d;
  const int kImu = 20000;  // 5× the ring: the reader must wait for the slow estimator
  write_file(d.file("s.bin"), make_stream(kImu));
  Input in = Input::open(d.file("s.bin"));
  FakeTracker tr;
  tr.delay_us = 0;
  RuntimeConfig cfg;
  cfg.handoff = Handoff::Queue;  // files are queued whatever the hand-off; explicit here
  RunOut r;
  ASSERT_TRUE(finishes_within(std::chrono::seconds(60), [&] { r = run_fake(in, tr, d.file("o.tum"), cfg); }));
  EXPECT_EQ(r.result.reason, StopReason::EndOfInput);
  EXPECT_EQ(r.result.reader.overflow, 0u);
  EXPECT_EQ(r.result.counters.imu, static_cast<std::uint64_t>(kImu));
  EXPECT_EQ(r.result.counters.camera, static_cast<std::uint64_t>(kImu / 10));
  EXPECT_EQ(r.result.counters.poses, static_cast<std::uint64_t>(kImu));
  ASSERT_EQ(r.lines.size(), static_cast<std::size_t>(kImu));
  // In arrival order, one per IMU frame, parseable TUM.
  std::istringstream all(read_text(d.file("o.tum")));
  const auto poses = read_tum(all, "o.tum");
  ASSERT_EQ(poses.size(), static_cast<std::size_t>(kImu));
  for (int k = 0; k < kImu; ++k) ASSERT_NEAR(poses[static_cast<std::size_t>(k)].t, 1.0 + 0.004 * k, 1e-9) << k;
  EXPECT_EQ(r.result.processing.count(), r.result.counters.frames);
  EXPECT_EQ(r.result.latency.count(), r.result.counters.poses);
  EXPECT_TRUE(r.result.writer_thread);  // a recording: the writer thread formats and writes
}

// A FIFO for the poses with its read end open for blocking reads, so that a
// PoseWriter opens the write end at once. −1 on failure.
int make_pose_fifo(const std::string& path) {
  if (mkfifo(path.c_str(), 0600) != 0) return -1;
  const int fd = open(path.c_str(), O_RDONLY | O_NONBLOCK);
  if (fd >= 0 && fcntl(fd, F_SETFL, 0) != 0) {
    close(fd);
    return -1;
  }
  return fd;
}

// File input, poses into a pipe read slowly: the writer thread blocks in
// write(2), the pose ring fills, the estimator waits for it and the reader for
// the estimator. Nothing is lost and the order is kept.
TEST(AppRuntime, SlowPoseReaderOnAFileLosesNothing) {
  TempDir d;
  const int kImu = 20000;  // ≈ 1.5 MB of lines: many times the pipe and the pose ring
  write_file(d.file("s.bin"), make_stream(kImu));
  const std::string out_fifo = d.file("out");
  const int out_rd = make_pose_fifo(out_fifo);
  ASSERT_GE(out_rd, 0);
  auto w = std::make_unique<PoseWriter>();
  w->open(out_fifo);  // before the drain starts: a FIFO without a writer reads as its end
  std::string text;
  std::thread drain([&] {
    std::vector<char> buf(4096);
    ssize_t k;
    while ((k = read(out_rd, buf.data(), buf.size())) > 0) {
      text.append(buf.data(), static_cast<std::size_t>(k));
      std::this_thread::sleep_for(std::chrono::microseconds(300));
    }
  });
  Input in = Input::open(d.file("s.bin"));
  FakeTracker tr;
  RuntimeResult res;
  const bool ok = finishes_within(std::chrono::seconds(60), [&] {
    PoseOutputs outs(*w);
    FakeRuntime rt(in, 2, tr, outs, RuntimeConfig{});
    res = rt.run();
  });
  w.reset();  // closes the FIFO: the drain sees its end
  drain.join();
  close(out_rd);
  ASSERT_TRUE(ok);
  EXPECT_EQ(res.reason, StopReason::EndOfInput);
  EXPECT_TRUE(res.writer_thread);
  EXPECT_EQ(res.counters.poses, static_cast<std::uint64_t>(kImu));
  std::istringstream all(text);
  const auto poses = read_tum(all, "out");
  ASSERT_EQ(poses.size(), static_cast<std::size_t>(kImu));
  for (int k = 0; k < kImu; ++k) ASSERT_NEAR(poses[static_cast<std::size_t>(k)].t, 1.0 + 0.004 * k, 1e-9) << k;
}

// File input, and the pose reader goes away after a few lines (`| head`): the
// run ends promptly with "output closed" and does not replay the rest.
TEST(AppRuntime, ClosedPoseReaderEndsAFileReplay) {
  signal(SIGPIPE, SIG_IGN);  // as oitrack-rt does: the closed reader shows as EPIPE
  TempDir d;
  const int kImu = 200000;
  write_file(d.file("s.bin"), make_stream(kImu));
  const std::string out_fifo = d.file("out");
  const int out_rd = make_pose_fifo(out_fifo);
  ASSERT_GE(out_rd, 0);
  PoseWriter w;
  w.open(out_fifo);
  std::thread head([&] {
    char buf[512];
    std::size_t got = 0;
    ssize_t k;
    while (got < 2000 && (k = read(out_rd, buf, sizeof buf)) > 0) got += static_cast<std::size_t>(k);
    close(out_rd);
  });
  Input in = Input::open(d.file("s.bin"));
  FakeTracker tr;
  RuntimeResult res;
  const bool ok = finishes_within(std::chrono::seconds(60), [&] {
    PoseOutputs outs(w);
    FakeRuntime rt(in, 2, tr, outs, RuntimeConfig{});
    res = rt.run();
  });
  head.join();
  ASSERT_TRUE(ok);
  EXPECT_EQ(res.reason, StopReason::OutputClosed);
  EXPECT_GE(res.counters.output_errors, 1u);
  EXPECT_LT(res.counters.poses, static_cast<std::uint64_t>(kImu / 4));
  EXPECT_LT(tr.frames.load(), static_cast<std::uint64_t>(kImu / 2));  // stopped early, did not replay it all
}

TEST(AppRuntime, SlowEstimatorBackPressureOnFile) {
  TempDir d;
  const int kImu = 6000;
  write_file(d.file("s.bin"), make_stream(kImu));
  Input in = Input::open(d.file("s.bin"));
  FakeTracker tr;
  tr.delay_us = 20;  // slower than the reader: the ring fills
  RuntimeConfig cfg;
  cfg.handoff = Handoff::Queue;
  RunOut r;
  ASSERT_TRUE(finishes_within(std::chrono::seconds(60), [&] { r = run_fake(in, tr, d.file("o.tum"), cfg); }));
  EXPECT_EQ(r.result.reader.overflow, 0u);
  EXPECT_GT(r.result.reader.backpressure, 0u);
  EXPECT_EQ(r.result.queue_high_water, kQueueCapacity);
  EXPECT_EQ(r.lines.size(), static_cast<std::size_t>(kImu));
}

TEST(AppRuntime, FileIsAlwaysQueuedWhateverTheHandoff) {
  TempDir d;
  const int kImu = 6000;
  write_file(d.file("s.bin"), make_stream(kImu));
  RunOut r[2];
  std::uint64_t tracker_frames[2] = {0, 0};
  for (int k = 0; k < 2; ++k) {
    Input in = Input::open(d.file("s.bin"));
    FakeTracker tr;
    RuntimeConfig cfg;
    cfg.handoff = k == 0 ? Handoff::Inline : Handoff::Queue;
    ASSERT_TRUE(finishes_within(std::chrono::seconds(60), [&] { r[k] = run_fake(in, tr, d.file("o.tum"), cfg); }));
    tracker_frames[k] = tr.frames.load();
  }
  // A recording file goes through the ring with either hand-off (the two
  // threads as a pipeline); the poses are the same.
  EXPECT_EQ(r[0].result.inline_frames, 0u);
  EXPECT_EQ(r[0].result.reader.queued, r[0].result.counters.frames);
  EXPECT_EQ(r[1].result.inline_frames, 0u);
  EXPECT_EQ(r[1].result.reader.queued, r[1].result.counters.frames);
  EXPECT_EQ(tracker_frames[0], tracker_frames[1]);
  EXPECT_EQ(r[0].result.counters.poses, static_cast<std::uint64_t>(kImu));
  EXPECT_EQ(r[0].lines, r[1].lines);
  EXPECT_EQ(r[0].result.processing.count(), r[0].result.counters.frames);
}

TEST(AppRuntime, InlineHandoffOnALiveInputKeepsTheOrder) {
  // A FIFO written in bursts: some frames find the estimator idle (inline),
  // others arrive while it is busy (queued); the poses stay in order. Read
  // sleeping in poll(2), then with --busy-poll (spinning between the bursts).
  for (const bool busy : {false, true}) {
    SCOPED_TRACE(busy ? "busy poll" : "sleeping poll");
    TempDir d;
    const std::string fifo = d.file("fifo");
    ASSERT_EQ(mkfifo(fifo.c_str(), 0600), 0);
    Input in = Input::open(fifo);
    FakeTracker tr;
    // Slow (a sleep: ≈ 60 µs here) to keep the reader busy; not with the busy
    // poll, whose reader must catch up with the writer to find the FIFO empty.
    tr.delay_us = busy ? 0 : 5;
    const int kImu = 4000;
    const Bytes s = make_stream(kImu);
    std::thread writer = write_fifo(fifo, s, 700, 4, std::chrono::microseconds(1000));
    RuntimeConfig cfg;
    cfg.busy_poll = busy;
    RunOut r;
    const bool ok = finishes_within(std::chrono::seconds(60), [&] { r = run_fake(in, tr, d.file("o.tum"), cfg); });
    writer.join();
    ASSERT_TRUE(ok);
    EXPECT_EQ(r.result.reason, StopReason::EndOfInput);
    EXPECT_FALSE(r.result.writer_thread);  // live input: poses are written by whoever processed the frame
    if (busy)
      EXPECT_GT(r.result.reader.empty_polls, 0u);
    else
      EXPECT_EQ(r.result.reader.empty_polls, 0u);
    EXPECT_GT(r.result.inline_frames, 0u);
    EXPECT_EQ(r.result.reader.overflow, 0u);
    EXPECT_EQ(r.result.inline_frames + r.result.reader.queued, r.result.counters.frames);
    ASSERT_EQ(tr.imu_t.size(), static_cast<std::size_t>(kImu));
    for (std::size_t k = 1; k < tr.imu_t.size(); ++k) ASSERT_GT(tr.imu_t[k], tr.imu_t[k - 1]) << k;
    EXPECT_EQ(r.lines.size(), tr.imu_t.size());
  }
}

TEST(AppRuntime, StalledPoseReaderDoesNotStallALiveInput) {
  // Poses into a pipe that nobody reads until the input is finished: the
  // reader keeps draining the FIFO (frames beyond the ring are dropped and
  // counted) instead of blocking in the pose write with the inline hand-off.
  TempDir d;
  const std::string in_fifo = d.file("in"), out_fifo = d.file("out");
  ASSERT_EQ(mkfifo(in_fifo.c_str(), 0600), 0);
  const int out_rd = make_pose_fifo(out_fifo);
  ASSERT_GE(out_rd, 0);
  Input in = Input::open(in_fifo);
  FakeTracker tr;
  const Bytes s = make_stream(20000);
  std::atomic<bool> written{false};
  std::thread writer = write_fifo(in_fifo, s, 0, 0, {}, {}, &written);
  auto w = std::make_unique<PoseWriter>();
  w->open(out_fifo);
  RuntimeResult res;
  std::thread run([&] {
    PoseOutputs outs(*w);
    FakeRuntime rt(in, 2, tr, outs, RuntimeConfig{});
    res = rt.run();
  });
  for (int i = 0; i < 2000 && !written.load(); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(5));
  EXPECT_TRUE(written.load()) << "the input was not drained while the pose output was stalled";
  // Now read the poses (to the end: the writer closes when the run is over).
  std::size_t lines = 0;
  std::thread drain([&] {
    std::vector<char> buf(1 << 16);
    ssize_t k;
    while ((k = read(out_rd, buf.data(), buf.size())) > 0)
      lines += static_cast<std::size_t>(std::count(buf.data(), buf.data() + k, '\n'));
  });
  run.join();
  writer.join();
  w.reset();
  drain.join();
  close(out_rd);
  EXPECT_EQ(res.reason, StopReason::EndOfInput);
  EXPECT_GT(res.reader.overflow, 0u);
  EXPECT_EQ(lines, res.counters.poses);
}

TEST(AppRuntime, NonFinitePosesAreNeverWritten) {
  TempDir d;
  write_file(d.file("s.bin"), make_stream(1000));
  Input in = Input::open(d.file("s.bin"));
  FakeTracker tr;
  tr.nan_every = 7;
  RunOut r = run_fake(in, tr, d.file("o.tum"));
  EXPECT_EQ(r.result.counters.non_finite, 1000u / 7);
  EXPECT_EQ(r.lines.size(), 1000u - 1000u / 7);
  for (const auto& l : r.lines) EXPECT_EQ(l.find("nan"), std::string::npos) << l;
}

TEST(AppRuntime, PredictShiftsTimeAndPosition) {
  TempDir d;
  write_file(d.file("s.bin"), make_stream(10));
  Input in = Input::open(d.file("s.bin"));
  FakeTracker tr;
  RuntimeConfig cfg;
  cfg.predict_s = 0.010;
  RunOut r = run_fake(in, tr, d.file("o.tum"), cfg);
  std::istringstream all(read_text(d.file("o.tum")));
  const auto poses = read_tum(all, "o.tum");
  ASSERT_EQ(poses.size(), 10u);
  EXPECT_NEAR(poses[0].t, 1.010, 1e-9);
  EXPECT_NEAR(poses[0].p.x(), 0.0 + 0.1 * 0.010, 1e-9);  // v = 0.1 m/s along x
}

TEST(AppRuntime, DamagedAndTruncatedFileIsNotFatal) {
  TempDir d;
  Bytes s = make_stream(2000);
  std::mt19937 g(11);
  for (int k = 0; k < 300; ++k) s[g() % s.size()] ^= static_cast<std::uint8_t>(1u << (g() % 8));
  s.resize(s.size() - 7);  // cut inside the last frame
  write_file(d.file("s.bin"), s);
  Input in = Input::open(d.file("s.bin"));
  FakeTracker tr;
  RunOut r = run_fake(in, tr, d.file("o.tum"));
  EXPECT_EQ(r.result.reason, StopReason::EndOfInput);
  EXPECT_GT(r.result.decoder.crc_errors, 0u);
  EXPECT_GT(r.result.decoder.lost, 0u);
  EXPECT_EQ(r.result.decoder.truncated, 1u);
  EXPECT_EQ(r.lines.size(), r.result.decoder.frames_by_type.imu);
  EXPECT_GT(r.lines.size(), 1500u);
}

TEST(AppRuntime, PtyWhoseMasterClosesEndsTheRun) {
  TempDir d;
  const int master = posix_openpt(O_RDWR | O_NOCTTY);
  ASSERT_GE(master, 0);
  ASSERT_EQ(grantpt(master), 0);
  ASSERT_EQ(unlockpt(master), 0);
  Input in = Input::open(ptsname(master), 115200);
  FakeTracker tr;
  const Bytes s = make_stream(500);
  std::thread device([&] {
    // In pieces, like a serial line; then the device disappears.
    for (std::size_t off = 0; off < s.size(); off += 100) {
      const std::size_t n = std::min<std::size_t>(100, s.size() - off);
      if (write(master, s.data() + off, n) != static_cast<ssize_t>(n)) break;
      std::this_thread::sleep_for(std::chrono::microseconds(300));
    }
    for (int i = 0; i < 400 && tr.frames.load() < 550; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(5));
    close(master);
  });
  RunOut r;
  const bool ok = finishes_within(std::chrono::seconds(20), [&] { r = run_fake(in, tr, d.file("o.tum")); });
  device.join();
  ASSERT_TRUE(ok);
  EXPECT_EQ(r.result.reason, StopReason::HangUp) << to_string(r.result.reason);  // not "end of input"
  EXPECT_EQ(r.result.counters.imu, 500u);
  EXPECT_EQ(r.lines.size(), 500u);
  EXPECT_EQ(r.result.decoder.crc_errors, 0u);
}

TEST(AppRuntime, FifoWaitsForItsWriterAndEndsWithIt) {
  TempDir d;
  const std::string fifo = d.file("fifo");
  ASSERT_EQ(mkfifo(fifo.c_str(), 0600), 0);
  Input in = Input::open(fifo);
  FakeTracker tr;
  const Bytes s = make_stream(300);
  // The reader is polling for 200 ms before there is a writer.
  std::thread writer = write_fifo(fifo, s, 0, 0, {}, std::chrono::milliseconds(200));
  RunOut r;
  const bool ok = finishes_within(std::chrono::seconds(20), [&] { r = run_fake(in, tr, d.file("o.tum")); });
  writer.join();
  ASSERT_TRUE(ok);
  EXPECT_EQ(r.result.reason, StopReason::EndOfInput);
  EXPECT_EQ(r.lines.size(), 300u);
}

TEST(AppRuntime, LiveOverflowIsCounted) {
  TempDir d;
  const std::string fifo = d.file("fifo");
  ASSERT_EQ(mkfifo(fifo.c_str(), 0600), 0);
  Input in = Input::open(fifo);
  FakeTracker tr;
  tr.delay_us = 50;
  const int kImu = 20000;
  const Bytes s = make_stream(kImu);
  std::thread writer = write_fifo(fifo, s);
  RuntimeConfig cfg;
  cfg.handoff = Handoff::Queue;  // inline, the slow reader would leave the data in the FIFO instead
  RunOut r;
  const bool ok = finishes_within(std::chrono::seconds(60), [&] { r = run_fake(in, tr, d.file("o.tum"), cfg); });
  writer.join();
  ASSERT_TRUE(ok);
  EXPECT_GT(r.result.reader.overflow, 0u);
  EXPECT_EQ(r.result.reader.overflow + r.result.counters.frames,
            r.result.decoder.frames_by_type.imu + r.result.decoder.frames_by_type.camera);
  EXPECT_EQ(r.lines.size(), r.result.counters.imu);
}

TEST(AppRuntime, SignalStopsAfterTheCurrentFrame) {
  TempDir d;
  const std::string fifo = d.file("fifo");
  ASSERT_EQ(mkfifo(fifo.c_str(), 0600), 0);
  // A signalfd for SIGUSR1, blocked here so the reader thread inherits it.
  sigset_t set, old;
  sigemptyset(&set);
  sigaddset(&set, SIGUSR1);
  ASSERT_EQ(pthread_sigmask(SIG_BLOCK, &set, &old), 0);
  const int sfd = signalfd(-1, &set, SFD_CLOEXEC | SFD_NONBLOCK);
  ASSERT_GE(sfd, 0);
  Input in = Input::open(fifo);
  FakeTracker tr;
  RuntimeConfig cfg;
  cfg.signal_fd = sfd;
  const Bytes s = make_stream(100);
  int wfd = -1;
  std::thread writer([&] {
    wfd = open(fifo.c_str(), O_WRONLY);  // and keep it open: the input never ends
    if (write(wfd, s.data(), s.size()) != static_cast<ssize_t>(s.size())) {
    }
    for (int i = 0; i < 400 && tr.frames.load() < 110; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(5));
    kill(getpid(), SIGUSR1);
  });
  RunOut r;
  const bool ok = finishes_within(std::chrono::seconds(20), [&] { r = run_fake(in, tr, d.file("o.tum"), cfg); });
  writer.join();
  close(wfd);
  close(sfd);
  pthread_sigmask(SIG_SETMASK, &old, nullptr);
  ASSERT_TRUE(ok);
  EXPECT_EQ(r.result.reason, StopReason::Signal);
  EXPECT_EQ(r.result.signal, SIGUSR1);
  EXPECT_EQ(r.lines.size(), 100u);
}

TEST(AppRuntime, PeriodicStatsLine) {
  TempDir d;
  const std::string fifo = d.file("fifo");
  ASSERT_EQ(mkfifo(fifo.c_str(), 0600), 0);
  Input in = Input::open(fifo);
  FakeTracker tr;
  int sp[2];
  ASSERT_EQ(pipe(sp), 0);
  fcntl(sp[0], F_SETFL, O_NONBLOCK);
  RuntimeConfig cfg;
  cfg.stats_period_s = 0.1;
  cfg.stats_fd = sp[1];
  const Bytes s = make_stream(50);
  std::thread writer([&] {
    const int fd = open(fifo.c_str(), O_WRONLY);
    if (write(fd, s.data(), s.size()) != static_cast<ssize_t>(s.size())) {
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(450));  // silent device: stats still come
    close(fd);
  });
  RunOut r = run_fake(in, tr, d.file("o.tum"), cfg);
  writer.join();
  char buf[8192];
  const ssize_t k = read(sp[0], buf, sizeof buf);
  close(sp[0]);
  close(sp[1]);
  ASSERT_GT(k, 0);
  const auto lines = lines_of(std::string(buf, static_cast<std::size_t>(k)));
  EXPECT_GE(lines.size(), 3u);
  EXPECT_NE(lines[0].find("poses"), std::string::npos);
  EXPECT_NE(lines[0].find("p90"), std::string::npos);
}

// ======================================================== pose status ====

TEST(AppOptions, StatusCoastLimitAndIgtlOptions) {
  Options o = parse({"--rig", "r", "--input", "x", "--output", "p.tum", "--status", "s.txt", "--coast-limit", "1.5",
                     "--igtl", "0", "--igtl-device=Needle", "--igtl-valid-only"});
  EXPECT_EQ(o.status, "s.txt");
  EXPECT_DOUBLE_EQ(o.coast_limit_s, 1.5);
  EXPECT_EQ(o.igtl_device, "Needle");
  EXPECT_TRUE(o.igtl_valid_only);
  o = parse({"--rig", "r", "--input", "x"});
  EXPECT_DOUBLE_EQ(o.coast_limit_s, 0.5);
  EXPECT_EQ(o.igtl_device, "ToolToReference");
  EXPECT_FALSE(o.igtl_valid_only);
  EXPECT_TRUE(o.status.empty());
  EXPECT_DOUBLE_EQ(parse({"--rig", "r", "--input", "x", "--coast-limit", "3600"}).coast_limit_s, 3600.0);

  auto msg = [](std::vector<std::string> a) -> std::string {
    a.insert(a.begin(), {"--rig", "r", "--input", "x"});
    try {
      parse(std::move(a));
    } catch (const UsageError& e) {
      return e.what();
    }
    return "";
  };
  for (const char* bad : {"0", "-1", "nan", "inf", "3600.5", "1e300", "abc", ""}) {
    const std::string m = msg({"--coast-limit", bad});
    EXPECT_EQ(m.find("--coast-limit"), 0u) << bad << ": " << m;
    EXPECT_EQ(m.find('\n'), std::string::npos);
  }
  EXPECT_EQ(msg({"--coast-limit"}).find("--coast-limit"), 0u);
  EXPECT_EQ(msg({"--stats", "1e300"}).find("--stats"), 0u);  // the same bounds for every seconds option
  EXPECT_EQ(msg({"--stats=0"}).find("--stats"), 0u);
  EXPECT_EQ(msg({"--predict", "nan"}).find("--predict"), 0u);
  EXPECT_EQ(msg({"--igtl", "0", "--igtl-device", "ABCDEFGHIJKLMNOPQRSTU"}).find("--igtl-device"), 0u);  // 21
  EXPECT_EQ(msg({"--igtl", "0", "--igtl-device", "two words"}).find("--igtl-device"), 0u);
  EXPECT_EQ(msg({"--igtl-valid-only"}).find("--igtl-valid-only"), 0u);  // without --igtl
  EXPECT_EQ(msg({"--igtl-device", "X"}).find("--igtl-device"), 0u);
  EXPECT_EQ(msg({"--igtl", "0", "--igtl-valid-only=1"}).find("--igtl-valid-only"), 0u);
  EXPECT_EQ(msg({"--status", "-"}).find("--status"), 0u);  // stdout is already the pose stream
  EXPECT_EQ(msg({"--output", "a.tum", "--status", "a.tum"}).find("--status"), 0u);
  EXPECT_EQ(msg({"--status", ""}).find("--status"), 0u);
  const std::string help = usage_text();
  for (const char* k : {"--status", "--coast-limit", "--igtl-device", "--igtl-valid-only", "Exit status", "  0  ",
                        "  1  ", "  2  ", "TransformStatus"})
    EXPECT_NE(help.find(k), std::string::npos) << k;
}

TEST(AppOptions, PoseFrame) {
  const Options d = parse({"--rig", "r", "--input", "x"});
  EXPECT_TRUE(d.pose_in_marker_frame);
  EXPECT_TRUE(d.calib_imu_position);
  EXPECT_TRUE(d.calib_time_offset);
  EXPECT_FALSE(parse({"--rig", "r", "--input", "x", "--pose-frame", "imu"}).pose_in_marker_frame);
  EXPECT_TRUE(parse({"--rig", "r", "--input", "x", "--pose-frame=markers"}).pose_in_marker_frame);
  EXPECT_FALSE(parse({"--rig", "r", "--input", "x", "--no-calib-imu-position"}).calib_imu_position);
  EXPECT_TRUE(parse({"--rig", "r", "--input", "x", "--calib-imu-position"}).calib_imu_position);
  EXPECT_FALSE(parse({"--rig", "r", "--input", "x", "--no-calib-time-offset"}).calib_time_offset);
  EXPECT_TRUE(d.scale_test);
  EXPECT_FALSE(parse({"--rig", "r", "--input", "x", "--no-scale-test"}).scale_test);
  try {
    parse({"--rig", "r", "--input", "x", "--no-scale-test=1"});
    ADD_FAILURE() << "accepted --no-scale-test=1";
  } catch (const UsageError& e) {
    EXPECT_EQ(std::string(e.what()), "--no-scale-test takes no value");
  }
  try {
    parse({"--rig", "r", "--input", "x", "--pose-frame", "tool"});
    ADD_FAILURE() << "accepted --pose-frame tool";
  } catch (const UsageError& e) {
    EXPECT_EQ(std::string(e.what()), "--pose-frame: 'tool' is not imu or markers");
  }
  EXPECT_NE(std::string(usage_text()).find("--pose-frame F"), std::string::npos);
}

TEST(AppOptions, NoiseTolerance) {
  EXPECT_EQ(parse({"--rig", "r", "--input", "x"}).noise_tolerance, TrackerOptions{}.noise_tolerance);
  EXPECT_EQ(parse({"--rig", "r", "--input", "x", "--noise-tolerance", "1"}).noise_tolerance, 1.0);
  EXPECT_EQ(parse({"--rig", "r", "--input", "x", "--noise-tolerance=2.5"}).noise_tolerance, 2.5);
  for (const char* bad : {"0.9", "11", "nan", "x", ""}) {
    try {
      parse({"--rig", "r", "--input", "x", "--noise-tolerance", bad});
      ADD_FAILURE() << "accepted --noise-tolerance " << bad;
    } catch (const UsageError& e) {
      EXPECT_EQ(std::string(e.what()), std::string("--noise-tolerance: '") + bad + "' is not a number from 1 to 10");
    }
  }
  EXPECT_NE(std::string(usage_text()).find("--noise-tolerance X"), std::string::npos);
}

TEST(AppStatusLine, StatusLineAndDatagramCarryTheLinesTime) {
  char line[160];
  const int n = format_tum_line(line, sizeof line, 4294.967297, Vec3(0.1, -0.2, 1.3), Quat(0.9, 0.1, 0.2, 0.3));
  ASSERT_GT(n, 0);
  const std::string tum(line, static_cast<std::size_t>(n));
  const std::string t = tum.substr(0, tum.find(' '));
  EXPECT_EQ(t, "4294.967297");
  const PoseStatus all[] = {PoseStatus::Ok, PoseStatus::Coasting, PoseStatus::Invalid};
  for (PoseStatus st : all) {
    char sl[48];
    const std::size_t m = format_status_line(sl, sizeof sl, line, static_cast<std::size_t>(n), st);
    EXPECT_EQ(std::string(sl, m), t + " " + to_string(st) + "\n");
    char dg[176];
    const std::size_t k = format_udp_payload(dg, sizeof dg, line, static_cast<std::size_t>(n), st);
    const std::string d(dg, k);
    EXPECT_EQ(d, tum.substr(0, tum.size() - 1) + " " + to_string(st) + "\n");
    // A reader of the first 8 fields still gets the pose.
    std::istringstream in(d);
    std::vector<std::string> f;
    std::string w;
    while (in >> w) f.push_back(w);
    ASSERT_EQ(f.size(), 9u);
    std::istringstream tin(tum);
    for (std::size_t i = 0; i < 8; ++i) {
      tin >> w;
      EXPECT_EQ(f[i], w);
    }
    EXPECT_EQ(f[8], to_string(st));
  }
  char tiny[8];
  volatile std::size_t tiny_cap = sizeof tiny;  // opaque to the optimiser (no false bounds warnings)
  EXPECT_EQ(format_status_line(tiny, tiny_cap, line, static_cast<std::size_t>(n), PoseStatus::Coasting), 0u);
  EXPECT_EQ(format_udp_payload(tiny, tiny_cap, line, static_cast<std::size_t>(n), PoseStatus::Ok), 0u);
}

// ============================================================ whole lines ====

TEST(AppPoseWriter, DevFullIsAnErrorWithNothingWritten) {
  char line[160];
  const int n = format_tum_line(line, sizeof line, 1.5, Vec3(1, 2, 3), Quat::Identity());
  PoseWriter w;
  w.open("/dev/full");
  EXPECT_FALSE(w.write_line(line, static_cast<std::size_t>(n)));
  EXPECT_EQ(w.failed(), ENOSPC);
  EXPECT_FALSE(w.write_line(line, static_cast<std::size_t>(n)));  // sticky, no second attempt
  EXPECT_EQ(w.lines_written(), 0u);
  EXPECT_FALSE(w.abandoned());
}

// In a child process (the limit is per process): RLIMIT_FSIZE makes the write
// that crosses it short and the next one fail with EFBIG — the partial-write
// case of a full disk. The file must end with a whole line, and
// lines_written() must equal the lines in it.
TEST(AppPoseWriter, ShortWriteAtAFileLimitIsCutBackToAWholeLine) {
  TempDir d;
  char line[160];
  const int n = format_tum_line(line, sizeof line, 1.5, Vec3(1, 2, 3), Quat::Identity());
  ASSERT_GT(n, 0);
  for (const bool buffered : {false, true}) {
    SCOPED_TRACE(buffered ? "buffered" : "unbuffered");
    const std::string path = d.file(buffered ? "b.tum" : "u.tum");
    int pfd[2];
    ASSERT_EQ(pipe(pfd), 0);
    const pid_t pid = fork();
    ASSERT_GE(pid, 0);
    if (pid == 0) {
      signal(SIGXFSZ, SIG_IGN);
      rlimit lim{};
      lim.rlim_cur = lim.rlim_max = 100000 + 37;  // not a multiple of the line length
      setrlimit(RLIMIT_FSIZE, &lim);
      std::uint64_t res[3] = {0, 0, 0};
      {
        PoseWriter w;
        w.open(path);
        w.allow_buffering(buffered);
        for (int i = 0; i < 5000 && w.write_line(line, static_cast<std::size_t>(n)); ++i) {
        }
        w.flush();
        res[0] = w.lines_written();
        res[1] = static_cast<std::uint64_t>(w.failed());
        res[2] = static_cast<std::uint64_t>(w.cut_failed());
      }
      if (write(pfd[1], res, sizeof res) != static_cast<ssize_t>(sizeof res)) _exit(3);
      _exit(0);
    }
    close(pfd[1]);
    std::uint64_t res[3] = {0, 0, 0};
    const ssize_t k = read(pfd[0], res, sizeof res);
    close(pfd[0]);
    int st = 0;
    waitpid(pid, &st, 0);
    ASSERT_EQ(k, static_cast<ssize_t>(sizeof res));
    EXPECT_EQ(res[1], static_cast<std::uint64_t>(EFBIG));
    EXPECT_EQ(res[2], 0u);
    const std::string text = read_text(path);
    ASSERT_FALSE(text.empty());
    EXPECT_EQ(text.back(), '\n');
    EXPECT_EQ(text.size() % static_cast<std::size_t>(n), 0u);
    const auto lines = lines_of(text);
    EXPECT_EQ(lines.size(), res[0]);
    EXPECT_EQ(lines.size(), 100037u / static_cast<std::size_t>(n));  // every line that fitted whole
    for (const auto& l : lines) ASSERT_EQ(l + "\n", std::string(line, static_cast<std::size_t>(n)));
  }
}

TEST(AppRuntime, StatusStreamHasOneLinePerPoseLineWithItsTime) {
  TempDir d;
  const int kImu = 3000;
  write_file(d.file("s.bin"), make_stream(kImu));
  for (const bool file_input : {true, false}) {
    SCOPED_TRACE(file_input ? "file (writer thread)" : "FIFO (inline)");
    FakeTracker tr;
    tr.cycle_status = true;
    tr.nan_every = 101;  // not written: no status line either
    std::thread feeder;
    Bytes s;
    Input in;
    if (file_input) {
      in = Input::open(d.file("s.bin"));
    } else {
      const std::string fifo = d.file("in");
      unlink(fifo.c_str());
      ASSERT_EQ(mkfifo(fifo.c_str(), 0600), 0);
      in = Input::open(fifo);
      s = make_stream(kImu);
      feeder = write_fifo(fifo, s, 900, 1, std::chrono::microseconds(200));
    }
    PoseWriter out, status;
    out.open(d.file("o.tum"));
    status.open(d.file("status.txt"));
    out.allow_buffering(!in.live());
    status.allow_buffering(!in.live());
    PoseOutputs outs(out);
    outs.set_status(status);
    RuntimeResult res;
    {
      FakeRuntime rt(in, 2, tr, outs, RuntimeConfig{});
      res = rt.run();
    }
    if (feeder.joinable()) feeder.join();
    out.flush();
    status.flush();
    const auto poses = lines_of(read_text(d.file("o.tum")));
    const auto st = lines_of(read_text(d.file("status.txt")));
    const std::size_t expect = static_cast<std::size_t>(kImu - kImu / 101);
    ASSERT_EQ(poses.size(), expect);
    ASSERT_EQ(st.size(), poses.size());
    std::uint64_t count[3] = {0, 0, 0};
    std::size_t k = 0;  // pose index in the tracker (including the non-finite ones)
    for (std::size_t i = 0; i < st.size(); ++i, ++k) {
      if ((k + 1) % 101 == 0) ++k;  // the tracker's NaN pose: skipped in both streams
      const std::string t = poses[i].substr(0, poses[i].find(' '));
      const auto want = static_cast<PoseStatus>(k % 3);
      ASSERT_EQ(st[i], t + " " + to_string(want)) << i;
      ++count[status_index(want)];
    }
    EXPECT_EQ(res.counters.by_status[0], count[0]);
    EXPECT_EQ(res.counters.by_status[1], count[1]);
    EXPECT_EQ(res.counters.by_status[2], count[2]);
    EXPECT_EQ(res.counters.produced, expect);
    EXPECT_EQ(res.counters.poses, expect);
    EXPECT_EQ(res.counters.status_lines, expect);
    EXPECT_EQ(res.counters.not_written, 0u);
    EXPECT_EQ(res.writer_thread, file_input);
  }
}

// SIGINT/SIGTERM while the pose consumer has stopped reading (a FIFO nobody
// reads): the run stops within a second and counts the line it could not
// write, with a live input (the estimator thread blocked in write(2)) and
// with a recording (the writer thread blocked).
TEST(AppRuntime, SignalWithAStalledPoseConsumerStopsAtOnce) {
  for (const bool file_input : {false, true}) {
    SCOPED_TRACE(file_input ? "file input" : "FIFO input");
    signal(SIGPIPE, SIG_IGN);  // the feeder may write into the closed input at the end
    TempDir d;
    sigset_t set, old;
    sigemptyset(&set);
    sigaddset(&set, SIGUSR1);
    ASSERT_EQ(pthread_sigmask(SIG_BLOCK, &set, &old), 0);
    const int sfd = signalfd(-1, &set, SFD_CLOEXEC | SFD_NONBLOCK);
    ASSERT_GE(sfd, 0);
    const std::string out_fifo = d.file("out");
    const int out_rd = make_pose_fifo(out_fifo);  // opened, never read
    ASSERT_GE(out_rd, 0);
    const Bytes s = make_stream(40000);
    std::thread feeder;
    int in_wfd = -1;
    Input in;
    const std::string fifo = d.file("in");  // outlives the feeder
    if (file_input) {
      write_file(d.file("s.bin"), s);
      in = Input::open(d.file("s.bin"));
    } else {
      ASSERT_EQ(mkfifo(fifo.c_str(), 0600), 0);
      in = Input::open(fifo);
      feeder = std::thread([&] {
        in_wfd = open(fifo.c_str(), O_WRONLY);  // kept open: the input does not end
        for (std::size_t off = 0; off < s.size(); off += 4096) {
          const std::size_t n = std::min<std::size_t>(4096, s.size() - off);
          if (write(in_wfd, s.data() + off, n) != static_cast<ssize_t>(n)) break;
        }
      });
    }
    FakeTracker tr;
    PoseWriter w;
    w.open(out_fifo);
    RuntimeConfig cfg;
    cfg.signal_fd = sfd;
    RuntimeResult res;
    std::atomic<bool> done{false};
    std::thread run([&] {
      PoseOutputs outs(w);
      FakeRuntime rt(in, 2, tr, outs, cfg);
      res = rt.run();
      done.store(true);
    });
    // Until the pipe is full and the writing thread is blocked.
    std::this_thread::sleep_for(std::chrono::milliseconds(400));
    EXPECT_FALSE(done.load());
    const auto t0 = std::chrono::steady_clock::now();
    kill(getpid(), SIGUSR1);
    for (int i = 0; i < 300 && !done.load(); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(10));
    const double dt = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    EXPECT_TRUE(done.load()) << "no stop within 3 s of the signal";
    if (!done.load()) close(out_rd);  // unblock it to end the test
    run.join();
    in.close();  // a feeder blocked on the full input FIFO gets EPIPE
    if (feeder.joinable()) feeder.join();
    if (in_wfd >= 0) close(in_wfd);
    close(out_rd);
    close(sfd);
    pthread_sigmask(SIG_SETMASK, &old, nullptr);
    EXPECT_LT(dt, 1.0);
    EXPECT_EQ(res.reason, StopReason::Signal);
    EXPECT_TRUE(w.abandoned());
    EXPECT_EQ(w.failed(), 0);
    EXPECT_GE(res.counters.not_written, 1u);
    EXPECT_EQ(res.counters.poses + res.counters.not_written, res.counters.produced);
    EXPECT_EQ(res.counters.output_errors, 0u);
    EXPECT_GT(res.counters.poses, 100u);  // a pipe's worth went out before the stall
  }
}

// ====================================================== no heap, steady ====

TEST(AppNoAlloc, InputPathAndOutputsDoNotAllocate) {
  TempDir d;
  const Bytes s = make_stream(5000);
  Decoder dec(2);
  auto q = std::make_unique<FrameQueue>();
  LatencyHistogram h;
  PoseWriter w;
  w.open(d.file("o.tum"));
  UdpSender udp;
  {
    std::string target;
    const int rx = udp_receiver(&target);
    udp.open(target);
    close(rx);  // datagrams now fail (ECONNREFUSED): that path must not allocate either
  }
  Doorbell bell;
  long allocs = 0;
  std::size_t lines = 0;
  {
    CountAllocs count;
    for (std::size_t off = 0; off < s.size(); off += 61) {
      dec.feed(s.data() + off, std::min<std::size_t>(61, s.size() - off), [&](const Frame& f) {
        QueuedFrame* slot = q->claim();
        slot->frame = f;
        slot->arrival_ns = monotonic_ns();
        q->commit();
        bell.notify();
      });
      while (const QueuedFrame* f = q->front()) {
        if (f->frame.type == FrameType::Imu) {
          char line[160];
          Vec3 p;
          Quat qq;
          predict_pose(Vec3(1, 2, 3), Vec3::Zero(), Vec3::Zero(), Quat::Identity(), Vec3(0, 0, 1), 0.01, &p, &qq);
          const int n = format_tum_line(line, sizeof line, f->frame.t, p, qq);
          w.write_line(line, static_cast<std::size_t>(n));
          udp.send(line, static_cast<std::size_t>(n));
          ++lines;
        }
        h.record(monotonic_ns() - f->arrival_ns);
        q->pop();
      }
    }
    allocs = count.count();
  }
  EXPECT_EQ(lines, 5000u);
  EXPECT_EQ(allocs, 0);
}

TEST(AppNoAlloc, RuntimeSteadyStateDoesNotAllocate) {
  // The whole two-thread runtime with the scripted tracker, both hand-offs
  // (inline: the pose path runs on the reader thread; queue: on the
  // estimator thread), counting in every thread: allocations may happen at
  // start-up (thread, ring); per frame there must be none.
  TempDir d;
  auto count_for = [&](int n_imu, Handoff h) {
    write_file(d.file("s.bin"), make_stream(n_imu));
    Input in = Input::open(d.file("s.bin"));
    FakeTracker tr;
    PoseWriter w;
    w.open(d.file("o.tum"));
    RuntimeConfig cfg;
    cfg.handoff = h;
    long n = 0;
    {
      PoseOutputs outs(w);
      FakeRuntime rt(in, 2, tr, outs, cfg);
      CountAllocs count(true);
      rt.run();
      n = count.count();
    }
    EXPECT_EQ(tr.imu_t.size(), static_cast<std::size_t>(n_imu));
    return n;
  };
  EXPECT_EQ(count_for(20000, Handoff::Inline), count_for(200, Handoff::Inline));
  EXPECT_EQ(count_for(20000, Handoff::Queue), count_for(200, Handoff::Queue));
}

// ================================================================ fuzz =====
// The real tracker behind the decoder, fed randomly damaged streams in random
// chunks, for a bounded time: no crash, no exception, no non-finite pose.

// A static sensor unit 1 m in front of the cameras, body axes = camera axes:
// consistent IMU (gravity up in -y of C … the accelerometer reads -g) and
// exact marker images, so the tracker initialises and runs.
Bytes make_tracked_stream(const Rig& rig, int n_imu, std::uint32_t t0) {
  WireWriter w;
  const Vec3 p(0.02, -0.01, 1.0);
  const Quat q = Quat::Identity();
  const Vec3 f_b = q.conjugate() * (-*rig.gravity);  // specific force at rest
  ImuPayload imu;
  for (int i = 0; i < 3; ++i) {
    imu.gyro[i] = 0;
    imu.accel[i] = static_cast<std::int16_t>(std::lround(f_b[i] / rig.imu.accel_scale));
  }
  CameraPayload cam;
  cam.cameras = 2;
  cam.slots = 4;
  for (int c = 0; c < 2; ++c) {
    for (int m = 0; m < rig.n_markers(); ++m) {
      const Vec3 X0 = p + q * rig.markers[static_cast<std::size_t>(m)];
      Vec2 px;
      rig.cameras[static_cast<std::size_t>(c)].project(rig.extrinsics[static_cast<std::size_t>(c)].apply(X0), &px);
      cam.blob(c, m) = RawBlob{static_cast<std::uint16_t>(std::lround(px.x() * 16)),
                               static_cast<std::uint16_t>(std::lround(px.y() * 16)), 4};
    }
    cam.blob(c, 3) = RawBlob{};
  }
  for (int k = 0; k < n_imu; ++k) {
    const std::uint32_t t = t0 + static_cast<std::uint32_t>(4000 * k);
    w.imu(t, imu);
    if (k % 10 == 9) w.camera(t - 8000, cam);
  }
  return w.bytes;
}

TEST(AppFuzz, DamagedStreamsThroughDecoderAndTracker) {
  const Rig rig = Rig::from_string(fixtures::kRigFileExampleStereoTNegated);
  std::mt19937_64 g(20240601);
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(4500);
  int rounds = 0;
  std::uint64_t poses = 0, frames = 0;
  while (std::chrono::steady_clock::now() < deadline) {
    ++rounds;
    // Near a wrap now and then.
    const std::uint32_t t0 = (g() % 4 == 0) ? 0xFFFFFFFFu - static_cast<std::uint32_t>(g() % 3000000)
                                            : static_cast<std::uint32_t>(g());
    Bytes s = make_tracked_stream(rig, 200 + static_cast<int>(g() % 800), t0);
    const int mutations = static_cast<int>(g() % 60);
    for (int m = 0; m < mutations && !s.empty(); ++m) {
      const std::size_t at = g() % s.size();
      switch (g() % 7) {
        case 0: s[at] ^= static_cast<std::uint8_t>(1u << (g() % 8)); break;               // bit flip
        case 1: s[at] = static_cast<std::uint8_t>(g()); break;                            // byte
        case 2: s.erase(s.begin() + static_cast<std::ptrdiff_t>(at),                      // drop bytes
                        s.begin() + static_cast<std::ptrdiff_t>(std::min(s.size(), at + 1 + g() % 40)));
          break;
        case 3: {  // garbage burst
          Bytes b(1 + g() % 300);
          for (auto& x : b) x = static_cast<std::uint8_t>(g());
          s.insert(s.begin() + static_cast<std::ptrdiff_t>(at), b.begin(), b.end());
          break;
        }
        case 4: {  // false sync with a plausible header
          const std::uint8_t fs[] = {kSync0, kSync1, static_cast<std::uint8_t>(1 + g() % 4),
                                     static_cast<std::uint8_t>(g())};
          s.insert(s.begin() + static_cast<std::ptrdiff_t>(at), fs, fs + 4);
          break;
        }
        case 5: {  // a valid frame with random content (passes the CRC)
          std::uint8_t payload[255];
          const std::size_t n = g() % 60;
          for (std::size_t i = 0; i < n; ++i) payload[i] = static_cast<std::uint8_t>(g());
          Bytes f;
          append_frame(f, static_cast<std::uint8_t>(1 + g() % 5), static_cast<std::uint16_t>(g()),
                       static_cast<std::uint32_t>(g()), payload, n);
          s.insert(s.begin() + static_cast<std::ptrdiff_t>(at), f.begin(), f.end());
          break;
        }
        default: {  // a valid IMU frame with extreme counts
          ImuPayload p;
          for (int i = 0; i < 3; ++i) {
            p.gyro[i] = static_cast<std::int16_t>(g());
            p.accel[i] = static_cast<std::int16_t>(g());
          }
          Bytes f;
          append_imu(f, static_cast<std::uint16_t>(g()), t0 + static_cast<std::uint32_t>(g() % 4000000), p);
          s.insert(s.begin() + static_cast<std::ptrdiff_t>(at), f.begin(), f.end());
          break;
        }
      }
    }
    if (g() % 3 == 0 && !s.empty()) s.resize(g() % s.size());  // truncated
    Decoder dec(rig.n_cameras());
    Tracker tracker(rig);
    Estimate est;
    auto on_frame = [&](const Frame& f) {
      ++frames;
      bool have = false;
      try {
        have = tracker.push(f, &est);
      } catch (const std::exception& e) {
        ADD_FAILURE() << "Tracker::push threw: " << e.what();
      }
      if (have) {
        ++poses;
        char line[160];
        // A pose either formats (finite) or is suppressed; never NaN text.
        const int n = format_tum_line(line, sizeof line, est.t, est.p, est.q);
        if (n > 0) {
          ASSERT_EQ(std::string(line).find("nan"), std::string::npos);
        }
      }
    };
    std::size_t off = 0;
    while (off < s.size()) {
      const std::size_t n = std::min<std::size_t>(s.size() - off, 1 + g() % 200);
      dec.feed(s.data() + off, n, on_frame);
      off += n;
    }
    dec.finish(on_frame);
  }
  RecordProperty("rounds", rounds);
  EXPECT_GT(rounds, 3);
  EXPECT_GT(frames, 0u);
  std::printf("[ fuzz     ] %d rounds, %llu frames, %llu poses\n", rounds, static_cast<unsigned long long>(frames),
              static_cast<unsigned long long>(poses));
}

}  // namespace
