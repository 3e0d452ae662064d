// Wire protocol v1 (../shared/spec/wire-protocol.md): encoder layout, decoder
// round trips under any chunking, damage handling, seq and clock accounting.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <map>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "oitrack/io/crc16.hpp"
#include "oitrack/io/frame_measurements.hpp"
#include "oitrack/io/frame_scan.hpp"
#include "oitrack/io/wire_decoder.hpp"
#include "oitrack/io/wire_encoder.hpp"

namespace test_wire_protocol {  // one namespace per test file: the files also build as one unity translation unit

namespace {

using namespace oitrack;
using Bytes = std::vector<std::uint8_t>;

constexpr std::uint8_t kImu = 0x01, kCam = 0x02, kRes = 0x03, kText = 0x04;
constexpr std::uint64_t k2_32 = 1ull << 32;

// Portable across standard libraries (unlike std::uniform_int_distribution),
// so a seed means the same stream everywhere.
struct Rng {
  std::mt19937_64 g;
  explicit Rng(std::uint64_t seed) : g(seed) {}
  std::uint64_t operator()(std::uint64_t n) { return g() % n; }
  std::uint8_t byte() { return static_cast<std::uint8_t>(g()); }
};

double t_of(std::uint64_t ext_us) {
  return static_cast<double>(ext_us % k2_32) / 1e6 + kWrapSeconds * static_cast<double>(ext_us / k2_32);
}

// A stream plus the frames a decoder must emit from it, in order.
struct Builder {
  explicit Builder(int n_cameras = 2) : ncam(n_cameras) {}
  int ncam;
  WireWriter w;
  std::vector<Frame> expect;

  Frame start(std::uint8_t type, std::uint64_t ext_us) {
    Frame f;
    f.type = static_cast<FrameType>(type);
    f.raw_type = type;
    f.seq = w.seq[type];
    f.t_us = static_cast<std::uint32_t>(ext_us % k2_32);
    f.t = t_of(ext_us);
    return f;
  }
  void imu(std::uint64_t ext_us, const ImuPayload& p) {
    Frame f = start(kImu, ext_us);
    f.imu = p;
    w.imu(f.t_us, p);
    expect.push_back(f);
  }
  void camera(std::uint64_t ext_us, const CameraPayload& c) {
    Frame f = start(kCam, ext_us);
    f.camera = c;
    w.camera(f.t_us, c);
    expect.push_back(f);
  }
  void resolver(std::uint64_t ext_us, std::int32_t um) {
    Frame f = start(kRes, ext_us);
    f.resolver_um = um;
    w.resolver(f.t_us, um);
    expect.push_back(f);
  }
  void text(std::uint64_t ext_us, const std::string& s) {
    Frame f = start(kText, ext_us);
    f.text.length = static_cast<std::uint8_t>(s.size());
    std::memcpy(f.text.bytes.data(), s.data(), s.size());
    w.text(f.t_us, s);
    expect.push_back(f);
  }
  void unknown(std::uint8_t type, std::uint32_t t_us, const Bytes& payload) {
    w.raw(type, t_us, payload.data(), payload.size());
  }
  const Bytes& bytes() const { return w.bytes; }
};

ImuPayload imu_payload(std::int16_t base) {
  ImuPayload p;
  for (int i = 0; i < 3; ++i) {
    p.gyro[i] = static_cast<std::int16_t>(base + i);
    p.accel[i] = static_cast<std::int16_t>(-base - 10 * i);
  }
  return p;
}

CameraPayload camera_payload(int cams, int slots, std::uint16_t base) {
  CameraPayload c;
  c.cameras = static_cast<std::uint8_t>(cams);
  c.slots = static_cast<std::uint8_t>(slots);
  for (int k = 0; k < cams; ++k)
    for (int s = 0; s < slots; ++s) {
      if (s == slots - 1 && slots > 1) continue;  // leave one slot empty
      c.blob(k, s) = RawBlob{static_cast<std::uint16_t>(base + 100 * k + s), static_cast<std::uint16_t>(base + 7 * s),
                             static_cast<std::uint8_t>(s + 1)};
    }
  return c;
}

ImuPayload random_imu(Rng& r) {
  ImuPayload p;
  for (auto& v : p.gyro) v = static_cast<std::int16_t>(r.g());
  for (auto& v : p.accel) v = static_cast<std::int16_t>(r.g());
  if (r(4) == 0) p.gyro[r(3)] = static_cast<std::int16_t>(0x5AA5);  // A5 5A on the wire
  return p;
}

CameraPayload random_camera(Rng& r, int ncam) {
  CameraPayload c;
  c.cameras = static_cast<std::uint8_t>(ncam);
  c.slots = static_cast<std::uint8_t>(r(6) == 0 ? 1 + r(4) : 4);
  for (int k = 0; k < ncam; ++k)
    for (int s = 0; s < c.slots; ++s) {
      if (r(3) == 0) continue;
      RawBlob b{static_cast<std::uint16_t>(r(16 * 1024)), static_cast<std::uint16_t>(r(16 * 768)), r.byte()};
      if (r(5) == 0) b.x = 0x5AA5;
      c.blob(k, s) = b;
    }
  return c;
}

std::string random_text(Rng& r) {
  std::string s(r(256), '\0');
  for (auto& ch : s) ch = static_cast<char>(r.byte());
  if (s.size() >= 4 && r(2) == 0) {
    const std::size_t i = r(s.size() - 3);
    s[i] = static_cast<char>(0xA5);
    s[i + 1] = 0x5A;
    s[i + 2] = 0x01;
    s[i + 3] = 0x0C;  // looks like an IMU header
  }
  return s;
}

// 250 Hz IMU, cameras every 10th sample read out up to 60 ms late, resolver,
// the odd TEXT and unknown-type frame. start_us near 2^32 gives a wrap.
Builder random_stream(std::uint64_t seed, int n_imu, std::uint64_t start_us = 1000000, int ncam = 2) {
  Rng r(seed);
  Builder b(ncam);
  for (std::uint8_t t = 0; t < 8; ++t) b.w.seq[t] = static_cast<std::uint16_t>(r.g());
  std::uint64_t t = start_us;
  for (int i = 0; i < n_imu; ++i) {
    t += 4000;
    b.imu(t, random_imu(r));
    if (i % 10 == 9) b.camera(t - r(60000), random_camera(r, ncam));
    if (i % 7 == 3) b.resolver(t, static_cast<std::int32_t>(r.g()));
    if (r(25) == 0) b.text(t, random_text(r));  // TEXT time = the newest time: passes any rule
    if (r(20) == 0) {
      Bytes p(r(40));
      for (auto& x : p) x = r.byte();
      b.unknown(static_cast<std::uint8_t>(0x05 + r(250)), static_cast<std::uint32_t>(t), p);
    }
  }
  return b;
}

::testing::AssertionResult same_frame(const Frame& a, const Frame& b, bool check_t = true) {
  auto fail = [&](const char* what) {
    return ::testing::AssertionFailure() << what << " differs (type " << int(a.raw_type) << "/" << int(b.raw_type)
                                         << ", seq " << a.seq << "/" << b.seq << ")";
  };
  if (a.type != b.type || a.raw_type != b.raw_type) return fail("type");
  if (a.seq != b.seq) return fail("seq");
  if (a.t_us != b.t_us) return fail("t_us");
  if (check_t && a.t != b.t) return fail("t");
  switch (a.type) {
    case FrameType::Imu:
      if (a.imu.gyro != b.imu.gyro || a.imu.accel != b.imu.accel) return fail("imu payload");
      break;
    case FrameType::Camera: {
      if (a.camera.cameras != b.camera.cameras || a.camera.slots != b.camera.slots) return fail("camera layout");
      for (int k = 0; k < a.camera.cameras; ++k)
        for (int s = 0; s < a.camera.slots; ++s) {
          const RawBlob &x = a.camera.blob(k, s), &y = b.camera.blob(k, s);
          if (x.x != y.x || x.y != y.y || x.size != y.size) return fail("blob");
        }
      break;
    }
    case FrameType::Resolver:
      if (a.resolver_um != b.resolver_um) return fail("resolver");
      break;
    case FrameType::Text:
      if (a.text.length != b.text.length || std::memcmp(a.text.bytes.data(), b.text.bytes.data(), a.text.length) != 0)
        return fail("text");
      break;
  }
  return ::testing::AssertionSuccess();
}

::testing::AssertionResult same_frames(const std::vector<Frame>& got, const std::vector<Frame>& want) {
  if (got.size() != want.size())
    return ::testing::AssertionFailure() << "got " << got.size() << " frames, want " << want.size();
  for (std::size_t i = 0; i < got.size(); ++i) {
    auto r = same_frame(got[i], want[i]);
    if (!r) return r << " at frame " << i;
  }
  return ::testing::AssertionSuccess();
}

// Every frame in got must appear in want, in order (a subsequence).
::testing::AssertionResult subsequence(const std::vector<Frame>& got, const std::vector<Frame>& want) {
  std::size_t j = 0;
  for (std::size_t i = 0; i < got.size(); ++i) {
    while (j < want.size() && !same_frame(got[i], want[j])) ++j;
    if (j == want.size())
      return ::testing::AssertionFailure() << "emitted frame " << i << " (type " << int(got[i].raw_type) << ", seq "
                                           << got[i].seq << ") was never encoded (or is out of order)";
    ++j;
  }
  return ::testing::AssertionSuccess();
}

// Feeds in chunks chosen by next_chunk(), then finish().
std::vector<Frame> decode_chunked(const Bytes& bytes, int ncam, const std::function<std::size_t()>& next_chunk,
                                  DecoderStats* stats = nullptr, bool finish = true) {
  Decoder dec(ncam);
  std::vector<Frame> out;
  auto push = [&out](const Frame& f) { out.push_back(f); };
  std::size_t i = 0;
  while (i < bytes.size()) {
    const std::size_t k = std::min(std::max<std::size_t>(next_chunk(), 1), bytes.size() - i);
    dec.feed(bytes.data() + i, k, push);
    i += k;
  }
  if (finish) dec.finish(push);
  if (stats) *stats = dec.stats();
  return out;
}

std::vector<Frame> decode(const Bytes& bytes, int ncam = 2, DecoderStats* stats = nullptr) {
  return decode_all(bytes.data(), bytes.size(), ncam, stats);
}

Bytes encoded_frame(std::uint8_t type, std::uint16_t seq, std::uint32_t t_us, const Bytes& payload) {
  Bytes v;
  append_frame(v, type, seq, t_us, payload.data(), payload.size());
  return v;
}

void append(Bytes& a, const Bytes& b) { a.insert(a.end(), b.begin(), b.end()); }

// ---------------------------------------------------------------------------

TEST(WireEncoder, FrameLayoutMatchesSpec) {
  ImuPayload p;
  p.gyro = {1, -2, 0x1234};
  p.accel = {-32768, 32767, 981};
  std::uint8_t buf[kMaxFrameSize];
  ASSERT_EQ(encode_imu(0xBEEF, 0x12345678u, p, buf), 24u);
  const std::uint8_t head[] = {0xA5, 0x5A, 0x01, 12, 0xEF, 0xBE, 0x78, 0x56, 0x34, 0x12};
  EXPECT_EQ(0, std::memcmp(buf, head, sizeof head));
  const std::uint8_t pay[] = {0x01, 0x00, 0xFE, 0xFF, 0x34, 0x12, 0x00, 0x80, 0xFF, 0x7F, 0xD5, 0x03};
  EXPECT_EQ(0, std::memcmp(buf + 10, pay, sizeof pay));
  const std::uint16_t crc = crc16_ccitt(buf + 2, 8 + 12);
  EXPECT_EQ(buf[22], crc & 0xFF);
  EXPECT_EQ(buf[23], crc >> 8);

  EXPECT_EQ(encode_resolver(7, 1, -5, buf), 16u);
  EXPECT_EQ(buf[10], 0xFB);
  EXPECT_EQ(buf[13], 0xFF);
}

TEST(WireEncoder, FrameSizesMatchBandwidthSection) {
  std::uint8_t buf[kMaxFrameSize];
  EXPECT_EQ(encode_imu(0, 0, ImuPayload{}, buf), 24u);
  CameraPayload c = camera_payload(2, 4, 500);
  EXPECT_EQ(encode_camera(0, 0, c, buf), 52u);
  // Blob records: x, y little-endian 1/16 px, then size; empty = FFFF FFFF.
  EXPECT_EQ(buf[10], 500 & 0xFF);
  EXPECT_EQ(buf[11], 500 >> 8);
  EXPECT_EQ(buf[14], 1);
  const std::uint8_t* last = buf + 10 + 5 * 3;  // camera 0, slot 3: empty
  EXPECT_EQ(last[0], 0xFF);
  EXPECT_EQ(last[1], 0xFF);
  EXPECT_EQ(last[2], 0xFF);
  EXPECT_EQ(last[3], 0xFF);
}

TEST(WireEncoder, RejectsOversizedPayloadsAndCutsTextAtCharacterBoundary) {
  std::uint8_t buf[kMaxFrameSize + 8];
  Bytes big(256, 0);
  EXPECT_EQ(encode_frame(0x09, 0, 0, big.data(), big.size(), buf), 0u);
  CameraPayload c;
  c.cameras = 3;
  c.slots = 18;  // 270 bytes
  EXPECT_EQ(encode_camera(0, 0, c, buf), 0u);
  c.slots = 17;  // 255 bytes: the largest
  EXPECT_EQ(encode_camera(0, 0, c, buf), kMaxFrameSize);

  std::string s(254, 'a');
  s += "\xC3\xA9";  // 'é' straddles byte 255
  const std::size_t n = encode_text(0, 0, s, buf);
  EXPECT_EQ(n, kHeaderSize + 254 + kCrcSize);
  EXPECT_EQ(buf[3], 254);
}

TEST(WireWriter, KeepsPerTypeSequenceCounters) {
  WireWriter w;
  w.seq[kCam] = 65535;
  w.imu(0, ImuPayload{});
  w.imu(4000, ImuPayload{});
  w.camera(0, camera_payload(2, 4, 1));
  w.camera(40000, camera_payload(2, 4, 1));
  w.resolver(0, 3);
  w.text(0, "boot");
  EXPECT_EQ(w.seq[kImu], 2);
  EXPECT_EQ(w.seq[kCam], 1);
  EXPECT_EQ(w.seq[kRes], 1);
  EXPECT_EQ(w.seq[kText], 1);
  const auto frames = decode(w.bytes);
  ASSERT_EQ(frames.size(), 6u);
  EXPECT_EQ(frames[1].seq, 1);
  EXPECT_EQ(frames[2].seq, 65535);
  EXPECT_EQ(frames[3].seq, 0);
  w.clear();
  EXPECT_TRUE(w.bytes.empty());
  EXPECT_EQ(w.seq[kImu], 2);
}

TEST(WireDecoder, RoundTripAllTypes) {
  Builder b(2);
  b.text(1000, "oitrack fw 1.0");
  b.imu(4000, imu_payload(100));
  b.imu(8000, imu_payload(-300));
  b.camera(6000, camera_payload(2, 4, 1234));
  b.resolver(8000, -123456789);
  b.text(8000, "");
  b.unknown(0x42, 9000, {1, 2, 3});
  b.imu(12000, imu_payload(32000));
  DecoderStats st;
  const auto frames = decode(b.bytes(), 2, &st);
  EXPECT_TRUE(same_frames(frames, b.expect));
  EXPECT_EQ(st.frames_by_type.imu, 3u);
  EXPECT_EQ(st.frames_by_type.camera, 1u);
  EXPECT_EQ(st.frames_by_type.resolver, 1u);
  EXPECT_EQ(st.frames_by_type.text, 2u);
  EXPECT_EQ(st.frames_by_type.unknown, 1u);
  EXPECT_EQ(st.bytes, b.bytes().size());
  EXPECT_EQ(st.crc_errors + st.malformed + st.lost + st.late_dropped + st.garbage_bytes + st.truncated, 0u);

  const Frame& cam = frames[3];
  EXPECT_EQ(cam.camera.cameras, 2);
  EXPECT_EQ(cam.camera.slots, 4);
  EXPECT_DOUBLE_EQ(cam.camera.blob(1, 2).x_px(), (1234 + 100 + 2) / 16.0);
  EXPECT_TRUE(cam.camera.blob(0, 3).empty());
  EXPECT_EQ(std::string(frames[0].text.bytes.data(), frames[0].text.length), "oitrack fw 1.0");
  EXPECT_DOUBLE_EQ(frames[2].t, 0.008);
}

TEST(WireDecoder, EveryChunkSizeGivesSameFrames) {
  const Builder b = random_stream(1, 40);
  const Bytes& bytes = b.bytes();
  ASSERT_GT(bytes.size(), 1000u);
  const auto whole = decode(bytes);
  ASSERT_TRUE(same_frames(whole, b.expect));
  for (std::size_t chunk = 1; chunk <= bytes.size(); chunk += (chunk < 300 ? 1 : 97)) {
    DecoderStats st;
    const auto got = decode_chunked(bytes, 2, [chunk] { return chunk; }, &st);
    ASSERT_TRUE(same_frames(got, b.expect)) << "chunk size " << chunk;
    ASSERT_EQ(st.garbage_bytes, 0u);
  }
}

TEST(WireDecoder, RandomChunkSizesGiveSameFrames) {
  const Builder b = random_stream(2, 200);
  Rng r(3);
  for (int trial = 0; trial < 50; ++trial) {
    const std::size_t maxc = 1 + r(trial % 2 ? 20 : 2000);
    const auto got = decode_chunked(b.bytes(), 2, [&] { return 1 + r(maxc); });
    ASSERT_TRUE(same_frames(got, b.expect)) << "trial " << trial;
  }
}

TEST(WireDecoder, SingleBitFlipsNeverLetBadFrameThrough) {
  const Builder b = random_stream(4, 60);
  Rng r(5);
  for (int trial = 0; trial < 600; ++trial) {
    Bytes bytes = b.bytes();
    const std::size_t bit = r(bytes.size() * 8);
    bytes[bit / 8] ^= static_cast<std::uint8_t>(1u << (bit % 8));
    DecoderStats st;
    const auto got = decode_chunked(bytes, 2, [&] { return 1 + r(64); }, &st);
    ASSERT_TRUE(subsequence(got, b.expect)) << "bit " << bit;
    // At most the one frame that holds the flip is lost.
    ASSERT_GE(got.size() + 1, b.expect.size()) << "bit " << bit;
    ASSERT_EQ(st.bytes, bytes.size());
  }
}

TEST(WireDecoder, RandomGarbageNeverLetsBadFrameThroughAndResyncs) {
  Rng r(6);
  for (int trial = 0; trial < 100; ++trial) {
    Builder b(2);
    Bytes bytes;
    std::uint64_t garbage = 0;
    auto junk = [&] {
      const std::size_t n0 = bytes.size();
      const std::size_t n = r(3) == 0 ? 0 : r(300);
      for (std::size_t i = 0; i < n; ++i) bytes.push_back(r(30) == 0 ? 0xA5 : r(30) == 0 ? 0x5A : r.byte());
      // A false header whose frame would swallow the real one after it.
      if (n > 0 && r(3) == 0) bytes.insert(bytes.end(), {0xA5, 0x5A, static_cast<std::uint8_t>(1 + r(4)), r.byte()});
      garbage += bytes.size() - n0;
    };
    std::size_t frame_bytes = 0;
    for (int i = 0; i < 30; ++i) {
      junk();
      const std::size_t before = b.bytes().size();
      if (i % 5 == 4)
        b.camera(4000 * i, random_camera(r, 2));
      else
        b.imu(4000 * i, random_imu(r));
      bytes.insert(bytes.end(), b.bytes().begin() + static_cast<std::ptrdiff_t>(before), b.bytes().end());
      frame_bytes += b.bytes().size() - before;
    }
    junk();
    DecoderStats st;
    const auto got = decode_chunked(bytes, 2, [&] { return 1 + r(100); }, &st);
    ASSERT_TRUE(same_frames(got, b.expect)) << "trial " << trial;
    ASSERT_EQ(st.garbage_bytes, garbage) << "trial " << trial;
    ASSERT_EQ(st.bytes, frame_bytes + garbage);
  }
}

TEST(WireDecoder, FalseSyncInPayloadsAndGarbage) {
  Builder b(2);
  ImuPayload p;
  p.gyro = {0x5AA5, 0x5AA5, 0x5AA5};  // A5 5A A5 5A A5 5A
  p.accel = {0x0C5A, 0x5AA5, static_cast<std::int16_t>(0xA501)};
  b.imu(4000, p);
  CameraPayload c = camera_payload(2, 4, 0);
  c.blob(0, 0) = RawBlob{0x5AA5, 0x0C01, 0xA5};
  c.blob(1, 1) = RawBlob{0xA5A5, 0x015A, 0x0C};
  b.camera(2000, c);
  b.text(4000, std::string("\xA5\x5A\x01\x0C\x00\x00\x00\x00\x00\x00\xA5\x5A", 12));
  Bytes bytes;
  // Garbage: a false IMU header whose frame would overlap the real ones, a
  // doubled sync byte, and a lone sync byte at the very end.
  append(bytes, {0xA5, 0x5A, 0x01, 0x0C, 0x00, 0x00, 0x10, 0x20, 0xA5, 0xA5});
  append(bytes, b.bytes());
  append(bytes, {0xA5});
  DecoderStats st;
  for (std::size_t chunk : {1u, 3u, 11u, 1000u}) {
    const auto got = decode_chunked(bytes, 2, [chunk] { return chunk; }, &st);
    ASSERT_TRUE(same_frames(got, b.expect)) << "chunk " << chunk;
    EXPECT_EQ(st.garbage_bytes, 11u);
    EXPECT_EQ(st.truncated, 0u);  // a lone A5 is not a frame
    EXPECT_GE(st.crc_errors, 1u);
  }
}

TEST(WireDecoder, ResumesAtByteAfterDiscardedSync) {
  // A TEXT frame that carries a whole IMU frame: intact, only the TEXT
  // comes out; with its CRC broken, the search resumes inside and finds the
  // IMU frame.
  Bytes inner = encoded_frame(kImu, 9, 5000, Bytes(12, 0x11));
  Bytes outer = encoded_frame(kText, 0, 5000, inner);
  DecoderStats st;
  auto got = decode(outer, 2, &st);
  ASSERT_EQ(got.size(), 1u);
  EXPECT_EQ(got[0].type, FrameType::Text);
  outer.back() ^= 0x40;
  got = decode(outer, 2, &st);
  ASSERT_EQ(got.size(), 1u);
  EXPECT_EQ(got[0].type, FrameType::Imu);
  EXPECT_EQ(got[0].seq, 9);
  EXPECT_EQ(st.crc_errors, 1u);
  EXPECT_EQ(st.garbage_bytes, outer.size() - inner.size());
}

TEST(FrameScan, FindsTheDecodersFramesInGarbageAndFalseSyncs) {
  // The same streams as RandomGarbageNeverLetsBadFrameThroughAndResyncs: the
  // spans scan_frames finds are exactly the frames the decoder emits, and
  // their bytes are the encoder's.
  Rng r(6);
  for (int trial = 0; trial < 50; ++trial) {
    Builder b(2);
    Bytes bytes;
    std::vector<std::pair<std::size_t, std::size_t>> where;
    for (int i = 0; i < 30; ++i) {
      const std::size_t n = r(3) == 0 ? 0 : r(300);
      for (std::size_t k = 0; k < n; ++k) bytes.push_back(r(30) == 0 ? 0xA5 : r(30) == 0 ? 0x5A : r.byte());
      if (n > 0 && r(3) == 0) bytes.insert(bytes.end(), {0xA5, 0x5A, static_cast<std::uint8_t>(1 + r(4)), r.byte()});
      const std::size_t before = b.bytes().size();
      if (i % 5 == 4)
        b.camera(4000 * i, random_camera(r, 2));
      else
        b.imu(4000 * i, random_imu(r));
      where.emplace_back(bytes.size(), bytes.size() + b.bytes().size() - before);
      bytes.insert(bytes.end(), b.bytes().begin() + static_cast<std::ptrdiff_t>(before), b.bytes().end());
    }
    std::vector<FrameSpan> spans;
    scan_frames(bytes.data(), bytes.size(), [&](const FrameSpan& f) { spans.push_back(f); });
    ASSERT_EQ(spans.size(), b.expect.size()) << "trial " << trial;
    for (std::size_t k = 0; k < spans.size(); ++k) {
      EXPECT_EQ(spans[k].start, where[k].first);
      EXPECT_EQ(spans[k].end, where[k].second);
      EXPECT_EQ(spans[k].type, b.expect[k].raw_type);
      EXPECT_EQ(spans[k].seq, b.expect[k].seq);
      EXPECT_EQ(spans[k].t_us, b.expect[k].t_us);
    }
  }
}

TEST(FrameScan, ResumesAtTheByteAfterABadCandidateAndKeepsUnknownTypes) {
  Bytes inner = encoded_frame(0x7E, 3, 42, Bytes(5, 0x22));  // a type v1 does not know: still a frame
  Bytes outer = encoded_frame(kText, 0, 5000, inner);
  std::vector<FrameSpan> spans;
  auto scan = [&](const Bytes& b) {
    spans.clear();
    scan_frames(b.data(), b.size(), [&](const FrameSpan& f) { spans.push_back(f); });
  };
  scan(outer);
  ASSERT_EQ(spans.size(), 1u);
  EXPECT_EQ(spans[0].type, kText);
  EXPECT_EQ(spans[0].end, outer.size());
  outer.back() ^= 0x40;  // the outer CRC broken: the inner frame is found
  scan(outer);
  ASSERT_EQ(spans.size(), 1u);
  EXPECT_EQ(spans[0].type, 0x7E);
  EXPECT_EQ(spans[0].start, kHeaderSize);
  EXPECT_EQ(spans[0].end - spans[0].start, inner.size());
  scan(Bytes(outer.begin(), outer.begin() + 5));  // truncated: nothing
  EXPECT_TRUE(spans.empty());
}

TEST(WireDecoder, LongGarbageNeverStalls) {
  Rng r(7);
  Decoder dec(2);
  std::vector<Frame> got;
  auto push = [&got](const Frame& f) { got.push_back(f); };
  Bytes junk(1 << 20);
  for (auto& x : junk) x = r(50) == 0 ? 0xA5 : r.byte();
  for (std::size_t i = 0; i < junk.size(); i += 4096) dec.feed(junk.data() + i, 4096, push);
  const std::uint64_t g0 = dec.stats().garbage_bytes;
  EXPECT_GT(g0, junk.size() - kMaxFrameSize);  // at most one candidate pending
  // Junk without any sync byte, then a frame: out within the same feed.
  Bytes clean(kMaxFrameSize, 0x00);
  append(clean, encoded_frame(kImu, 0, 1000, Bytes(12, 3)));
  dec.feed(clean.data(), clean.size(), push);
  ASSERT_EQ(got.size(), 1u);
  EXPECT_EQ(dec.stats().garbage_bytes + 24, junk.size() + clean.size());
}

TEST(WireDecoder, SeqGapsCountedExactly) {
  Builder b(2);
  b.w.seq[kImu] = 10;  // the first frame of a type is the baseline
  b.imu(4000, imu_payload(1));
  b.imu(8000, imu_payload(2));
  b.w.seq[kImu] = 15;  // 12, 13, 14 lost
  b.imu(12000, imu_payload(3));
  b.camera(10000, camera_payload(2, 4, 1));
  b.w.seq[kCam] += 4;  // 4 lost
  b.camera(12000, camera_payload(2, 4, 1));
  b.resolver(12000, 1);
  b.w.seq[kRes] += 1;
  b.resolver(12000, 2);
  b.w.seq[0x33] = 100;
  b.unknown(0x33, 12000, {});
  b.w.seq[0x33] = 102;
  b.unknown(0x33, 12000, {});
  b.w.seq[kImu] = 15;  // a duplicate seq is not 65535 lost frames
  b.imu(16000, imu_payload(4));
  DecoderStats st;
  const auto got = decode(b.bytes(), 2, &st);
  EXPECT_TRUE(same_frames(got, b.expect));
  EXPECT_EQ(st.lost_by_type.imu, 3u);
  EXPECT_EQ(st.lost_by_type.camera, 4u);
  EXPECT_EQ(st.lost_by_type.resolver, 1u);
  EXPECT_EQ(st.lost_by_type.text, 0u);
  EXPECT_EQ(st.lost_by_type.unknown, 1u);
  EXPECT_EQ(st.lost, 9u);
}

TEST(WireDecoder, SeqGapsAcrossWrapAt65536) {
  Builder b(2);
  b.w.seq[kImu] = 65534;
  for (int i = 0; i < 4; ++i) b.imu(4000 * (i + 1), imu_payload(0));  // 65534 65535 0 1: no loss
  b.w.seq[kImu] = 65533;  // 2 -> 65533: 65531 lost
  b.imu(20000, imu_payload(0));
  b.w.seq[kImu] = 3;  // 65533 -> 3: 65534 65535 0 1 2 lost
  b.imu(24000, imu_payload(0));
  DecoderStats st;
  const auto got = decode(b.bytes(), 2, &st);
  EXPECT_TRUE(same_frames(got, b.expect));
  EXPECT_EQ(st.lost_by_type.imu, 65531u + 5u);
  EXPECT_EQ(st.lost, st.lost_by_type.imu);
}

TEST(WireDecoder, BrokenFramesShowUpAsLost) {
  Builder b(2);
  for (int i = 0; i < 5; ++i) b.imu(4000 * (i + 1), imu_payload(0));
  Bytes bytes = b.bytes();
  bytes[24 * 2 + 12] ^= 1;  // payload of the third
  DecoderStats st;
  const auto got = decode(bytes, 2, &st);
  EXPECT_EQ(got.size(), 4u);
  EXPECT_EQ(st.crc_errors, 1u);
  EXPECT_EQ(st.lost, 1u);
}

TEST(WireDecoder, TimeWrapUnwrapsContinuously) {
  Builder b(2);
  const std::uint64_t start = k2_32 - 40 * 4000 + 123;
  for (int i = 0; i < 100; ++i) b.imu(start + 4000ull * i, imu_payload(0));
  DecoderStats st;
  const auto got = decode(b.bytes(), 2, &st);
  ASSERT_TRUE(same_frames(got, b.expect));
  for (std::size_t i = 1; i < got.size(); ++i) ASSERT_NEAR(got[i].t - got[i - 1].t, 0.004, 1e-9) << i;
  EXPECT_GT(got.back().t, kWrapSeconds);
  EXPECT_EQ(st.wraps, 1u);
  EXPECT_EQ(st.late_dropped, 0u);

  // Several wraps in steps just under 2^31 µs.
  Builder m(2);
  for (int i = 0; i < 12; ++i) m.imu(500000ull + 2000000000ull * i, imu_payload(0));
  const auto gm = decode(m.bytes(), 2, &st);
  ASSERT_TRUE(same_frames(gm, m.expect));
  for (std::size_t i = 1; i < gm.size(); ++i) ASSERT_NEAR(gm[i].t - gm[i - 1].t, 2000.0, 1e-6);
  EXPECT_EQ(st.wraps, (500000ull + 2000000000ull * 11) / k2_32);
}

TEST(WireDecoder, LateCameraStraddlingWrapKeepsItsEpoch) {
  Builder b(2);
  for (std::uint64_t t = k2_32 - 8000; t <= k2_32 + 8000; t += 4000) b.imu(t, imu_payload(0));
  b.camera(k2_32 - 6000, camera_payload(2, 4, 7));  // exposed before the wrap, read out after
  b.imu(k2_32 + 12000, imu_payload(0));
  b.camera(k2_32 + 2000, camera_payload(2, 4, 7));
  b.resolver(k2_32 - 86000, 5);  // 98 ms late, still before the wrap
  DecoderStats st;
  const auto got = decode(b.bytes(), 2, &st);
  ASSERT_TRUE(same_frames(got, b.expect));
  EXPECT_NEAR(got[5].t, kWrapSeconds - 0.006, 1e-9);
  EXPECT_NEAR(got[7].t, kWrapSeconds + 0.002, 1e-9);
  EXPECT_NEAR(got[8].t, kWrapSeconds - 0.086, 1e-9);
  EXPECT_EQ(st.wraps, 1u);

  // A late frame from before the very first frame's wrap: epoch -1.
  WireWriter e;
  e.imu(1000, imu_payload(0));
  e.camera(static_cast<std::uint32_t>(k2_32 - 5000), camera_payload(2, 4, 7));
  const auto ge = decode(e.bytes, 2, &st);
  ASSERT_EQ(ge.size(), 2u);
  EXPECT_NEAR(ge[1].t, -0.005, 1e-9);
  EXPECT_EQ(st.wraps, 0u);
}

TEST(WireDecoder, LatenessWindowAgainstNewestTime) {
  // b.* frames must come out; b.w.* frames go on the wire but are late.
  Builder b(2);
  for (int i = 1; i <= 250; ++i) b.imu(4000ull * i, imu_payload(0));  // newest: 1.000 s
  b.camera(900000, camera_payload(2, 4, 1));                         // exactly 100 ms: passes
  b.imu(950000, imu_payload(0));                                      // 50 ms back: passes
  b.w.camera(899999, camera_payload(2, 4, 1));                        // 100.001 ms
  b.w.imu(850000, imu_payload(0));
  b.w.resolver(800000, 1);
  b.imu(1004000, imu_payload(0));
  // Newer than the previous CAMERA frame, yet 101 ms older than the newest.
  b.w.camera(903000, camera_payload(2, 4, 1));
  b.camera(904000, camera_payload(2, 4, 1));  // 100 ms
  DecoderStats st;
  const auto got = decode(b.bytes(), 2, &st);
  EXPECT_TRUE(same_frames(got, b.expect));
  EXPECT_EQ(st.late_dropped, 4u);
  EXPECT_EQ(st.lost, 0u);  // late frames arrived; their seq is no gap
  EXPECT_EQ(st.device_resets, 0u);
}

TEST(WireDecoder, TextTimeIsNeitherCheckedNorAnchoring) {
  Builder b(2);
  b.text(3000000000ull, "boot banner with a stale clock");
  b.imu(1000, imu_payload(0));
  b.imu(20000000, imu_payload(0));
  b.text(0, "old");  // 20 s back: still emitted
  b.imu(20004000, imu_payload(0));
  DecoderStats st;
  const auto got = decode(b.bytes(), 2, &st);
  EXPECT_TRUE(same_frames(got, b.expect));
  EXPECT_EQ(st.late_dropped, 0u);
}

// A device reset: clock and every seq restart near 0 (wire-protocol.md).
struct ResetStream {
  Builder b{2};
  std::size_t n_before = 0;
  double last_before = 0.0;
};

// The old clock runs from base_us for n_before IMU periods.
ResetStream stream_with_reset(bool banner, int n_after, std::uint64_t base_us = 30000000, int n_before = 500) {
  ResetStream r;
  r.b.text(base_us > 1000 ? 1000 : 0, "oitrack-fw 1.0 boot");
  for (int i = 1; i <= n_before; ++i) {
    r.b.imu(base_us + 4000ull * i, imu_payload(0));
    if (i % 10 == 0) r.b.camera(base_us + 4000ull * i - 12000, camera_payload(2, 4, 1));
  }
  r.n_before = r.b.expect.size();
  r.last_before = r.b.expect.back().t;
  for (auto& s : r.b.w.seq) s = 0;
  if (banner) r.b.text(100, "oitrack-fw 1.0 boot");
  for (int i = 1; i <= n_after; ++i) {
    r.b.imu(4000ull * i, imu_payload(0));
    if (i % 10 == 0) r.b.camera(4000ull * i - 12000, camera_payload(2, 4, 1));
  }
  return r;
}

void expect_reset_handled(const ResetStream& r, const std::vector<Frame>& got, const DecoderStats& st) {
  ASSERT_EQ(got.size(), r.b.expect.size());  // nothing dropped
  EXPECT_EQ(st.device_resets, 1u);
  EXPECT_EQ(st.lost, 0u);  // the seq restart is no loss
  EXPECT_EQ(st.late_dropped, 0u);
  double newest = -1e300;
  double first_new = 0.0;
  for (std::size_t i = 0; i < got.size(); ++i) {
    const Frame& f = got[i];
    const Frame& w = r.b.expect[i];
    ASSERT_EQ(f.seq, w.seq);
    ASSERT_EQ(f.t_us, w.t_us);
    if (i < r.n_before) {
      ASSERT_EQ(f.device_epoch, 0u);
      ASSERT_DOUBLE_EQ(f.t, w.t);
    } else {
      ASSERT_EQ(f.device_epoch, 1u);
      if (f.type == FrameType::Imu && first_new == 0.0) first_new = f.t;
      // Host time = device time + one offset for the whole new epoch.
      if (f.type != FrameType::Text) {
        ASSERT_NEAR(f.t - w.t, got.back().t - r.b.expect.back().t, 1e-9);
      }
    }
    if (f.type == FrameType::Imu) {
      ASSERT_GT(f.t, newest) << "IMU time must keep increasing, frame " << i;
      newest = f.t;
    }
    if (i >= r.n_before && f.type != FrameType::Text) {
      ASSERT_GT(f.t, r.last_before);  // never back into the old epoch
    }
  }
  EXPECT_GT(first_new, r.last_before + 0.1);
  EXPECT_LT(first_new, r.last_before + 0.12);
}

TEST(WireDecoder, DeviceResetByBootBanner) {
  const ResetStream r = stream_with_reset(true, 300);
  DecoderStats st;
  const auto got = decode(r.b.bytes(), 2, &st);
  expect_reset_handled(r, got, st);
}

TEST(WireDecoder, DeviceResetByPersistentBackwardsJump) {
  // No banner (lost on the line): the joint backwards jump is held, then taken.
  const ResetStream r = stream_with_reset(false, 300);
  DecoderStats st;
  const auto got = decode(r.b.bytes(), 2, &st);
  expect_reset_handled(r, got, st);
}

TEST(WireDecoder, DeviceResetAfterLongUptime) {
  // After more than 2^31 µs of uptime (here 40 min) the restarted clock is a
  // forward jump on the wire, not a backwards one: the banner, or without it
  // the fresh clock with every seq restarted, makes it a reset, not a wrap.
  for (bool banner : {true, false}) {
    const ResetStream r = stream_with_reset(banner, 300, 2400000000ull);
    DecoderStats st;
    const auto got = decode(r.b.bytes(), 2, &st);
    SCOPED_TRACE(banner ? "banner" : "no banner");
    expect_reset_handled(r, got, st);
    EXPECT_EQ(st.wraps, 0u);
    EXPECT_EQ(st.time_outliers, 0u);
  }
}

TEST(WireDecoder, BootLoopResetInsideTheLatenessWindowByBanner) {
  // A watchdog reset 56 ms after boot: the banner is only 56 ms behind.
  const ResetStream r = stream_with_reset(true, 100, 0, 14);
  DecoderStats st;
  const auto got = decode(r.b.bytes(), 2, &st);
  expect_reset_handled(r, got, st);
}

TEST(WireDecoder, FrameStampedFarAheadIsATimeOutlier) {
  // One frame whose stamp jumps ahead while its type goes on without it: a
  // bad stamp, dropped; no reset, no loss, the clock untouched.
  struct Case {
    std::uint8_t type;
    std::uint64_t ahead_us;
  };
  for (const Case c : {Case{kImu, 10000000}, Case{kImu, 1000000}, Case{kImu, 300000}, Case{kCam, 10000000}}) {
    Builder b(2);
    for (int i = 1; i <= 200; ++i) {
      const std::uint64_t t = 1000000ull + 4000ull * i;
      if (i == 100) {
        if (c.type == kImu) b.w.imu(static_cast<std::uint32_t>(t + c.ahead_us), imu_payload(0));
        else b.w.camera(static_cast<std::uint32_t>(t + c.ahead_us), camera_payload(2, 4, 1));
      }
      if (c.type == kImu && i == 100) continue;  // the outlier took this sample's seq
      b.imu(t, imu_payload(0));
      if (i % 10 == 0 && !(c.type == kCam && i == 100)) b.camera(t - 12000, camera_payload(2, 4, 1));
    }
    DecoderStats st;
    const auto got = decode(b.bytes(), 2, &st);
    SCOPED_TRACE(std::to_string(c.type) + " +" + std::to_string(c.ahead_us) + " us");
    EXPECT_TRUE(same_frames(got, b.expect));
    EXPECT_EQ(st.time_outliers, 1u);
    EXPECT_EQ(st.device_resets, 0u);
    EXPECT_EQ(st.lost, 0u);
    EXPECT_EQ(st.late_dropped, 0u);
  }
}

TEST(WireDecoder, ForwardJumpAfterAGapWaitsOneFrame) {
  // 150 ms of data lost: the first frame after the gap waits for the next
  // IMU frame, then both come out on the same clock; a CAMERA frame of
  // before the gap that arrives in between passes first.
  Builder b(2);
  for (int i = 1; i <= 50; ++i) b.imu(4000ull * i, imu_payload(0));
  b.w.seq[kImu] = static_cast<std::uint16_t>(b.w.seq[kImu] + 37);
  b.imu(200000 + 150000, imu_payload(0));
  b.camera(196000, camera_payload(2, 4, 1));
  b.imu(354000, imu_payload(0));
  std::vector<Frame> want(b.expect.begin(), b.expect.begin() + 50);
  want.push_back(b.expect[51]);  // the camera frame passes the held one
  want.push_back(b.expect[50]);
  want.push_back(b.expect[52]);
  Decoder dec(2);
  std::vector<Frame> got;
  const Bytes& bytes = b.bytes();
  // Fed in three pieces: the frames before the gap, the jumped one (held),
  // then the CAMERA and the next IMU frame, which releases it.
  const std::size_t imu_len = 24, cam_len = 52;
  auto push = [&](const Frame& f) { got.push_back(f); };
  dec.feed(bytes.data(), 50 * imu_len, push);
  dec.feed(bytes.data() + 50 * imu_len, imu_len, push);
  const std::size_t seen_after_jump = got.size();
  dec.feed(bytes.data() + 51 * imu_len, cam_len + imu_len, push);
  dec.finish(push);
  EXPECT_EQ(seen_after_jump, 50u);  // held
  EXPECT_TRUE(same_frames(got, want));
  EXPECT_EQ(dec.stats().lost, 37u);
  EXPECT_EQ(dec.stats().time_outliers, 0u);
  EXPECT_EQ(dec.stats().device_resets, 0u);
}

TEST(WireDecoder, ShortBackwardsBurstIsNoReset) {
  Builder b(2);
  for (int i = 1; i <= 100; ++i) b.imu(5000000ull + 4000ull * i, imu_payload(0));
  std::vector<Frame> want = b.expect;
  const std::size_t burst = Decoder::kResetRun - 1;
  for (std::size_t i = 0; i < burst; ++i) b.w.imu(static_cast<std::uint32_t>(1000000 + 4000 * i), imu_payload(0));
  for (int i = 101; i <= 120; ++i) b.imu(5000000ull + 4000ull * i, imu_payload(0));
  want.insert(want.end(), b.expect.begin() + 100, b.expect.end());
  DecoderStats st;
  const auto got = decode(b.bytes(), 2, &st);
  EXPECT_TRUE(same_frames(got, want));
  EXPECT_EQ(st.late_dropped, burst);
  EXPECT_EQ(st.device_resets, 0u);
  EXPECT_EQ(st.lost, 0u);
}

TEST(WireDecoder, TextSeqZeroAheadOfTheClockIsNoReset) {
  // TEXT seq wrapping to 0 with a current time: an ordinary message.
  Builder b(2);
  for (int i = 1; i <= 50; ++i) b.imu(4000ull * i, imu_payload(0));
  b.w.seq[kText] = 0;
  b.text(200000, "warning");
  for (int i = 51; i <= 60; ++i) b.imu(4000ull * i, imu_payload(0));
  DecoderStats st;
  const auto got = decode(b.bytes(), 2, &st);
  EXPECT_TRUE(same_frames(got, b.expect));
  EXPECT_EQ(st.device_resets, 0u);
}

TEST(WireDecoder, ForwardJumpOfAnHourIsTakenAsAReset) {
  // 3600 s > 2^31 µs: on the wire it looks like a backwards jump (t_us is a
  // uint32), so it cannot be placed; it is handled as a device reset, and
  // time still goes forward.
  Builder b(2);
  for (int i = 1; i <= 100; ++i) b.imu(2000000ull + 4000ull * i, imu_payload(0));
  const double before = b.expect.back().t;
  for (int i = 101; i <= 200; ++i) b.imu(2000000ull + 3600000000ull + 4000ull * i, imu_payload(0));
  DecoderStats st;
  const auto got = decode(b.bytes(), 2, &st);
  ASSERT_EQ(got.size(), 200u);
  EXPECT_EQ(st.device_resets, 1u);
  EXPECT_EQ(st.lost, 0u);
  EXPECT_EQ(st.late_dropped, 0u);
  for (std::size_t i = 1; i < got.size(); ++i) ASSERT_GT(got[i].t, got[i - 1].t);
  EXPECT_NEAR(got[100].t, before + 0.101, 0.002);
}

TEST(WireDecoder, ForwardJumpOfSecondsKeepsTheClock) {
  // Below 2^31 µs a forward jump is just newer time: placed as it is; the
  // tracker decides what a gap means.
  Builder b(2);
  for (int i = 1; i <= 50; ++i) b.imu(4000ull * i, imu_payload(0));
  for (int i = 51; i <= 80; ++i) b.imu(600000000ull + 4000ull * i, imu_payload(0));
  DecoderStats st;
  const auto got = decode(b.bytes(), 2, &st);
  EXPECT_TRUE(same_frames(got, b.expect));
  EXPECT_EQ(st.device_resets, 0u);
}

TEST(WireDecoder, TwoResetsAndAWrapKeepTimeIncreasing) {
  Builder b(2);
  std::uint64_t t0 = k2_32 - 400000;  // wraps 0.4 s in
  for (int i = 1; i <= 250; ++i) b.imu(t0 + 4000ull * i, imu_payload(0));
  for (int k = 0; k < 2; ++k) {
    for (auto& s : b.w.seq) s = 0;
    b.text(0, "boot");
    for (int i = 1; i <= 100; ++i) b.imu(4000ull * i, imu_payload(0));
  }
  DecoderStats st;
  const auto got = decode(b.bytes(), 2, &st);
  ASSERT_EQ(got.size(), b.expect.size());
  EXPECT_EQ(st.device_resets, 2u);
  EXPECT_EQ(st.wraps, 1u);
  EXPECT_EQ(st.lost, 0u);
  double newest = -1e300;
  for (const auto& f : got)
    if (f.type == FrameType::Imu) {
      ASSERT_GT(f.t, newest);
      newest = f.t;
    }
  EXPECT_EQ(got.back().device_epoch, 2u);
}

TEST(WireDecoder, TruncatedInputCounted) {
  Builder b(2);
  for (int i = 0; i < 5; ++i) b.imu(4000ull * (i + 1), imu_payload(0));
  b.camera(18000, camera_payload(2, 4, 1));
  const Bytes& full = b.bytes();
  const std::vector<Frame> head(b.expect.begin(), b.expect.end() - 1);
  for (std::size_t cut = 1; cut < 52; ++cut) {
    const Bytes bytes(full.begin(), full.end() - static_cast<std::ptrdiff_t>(cut));
    DecoderStats st;
    const auto got = decode(bytes, 2, &st);
    ASSERT_TRUE(same_frames(got, head)) << "cut " << cut;
    ASSERT_EQ(st.truncated, cut <= 50 ? 1u : 0u) << "cut " << cut;  // 1 byte left: a lone A5
    ASSERT_EQ(st.crc_errors, 0u);
  }
  // Without finish() the partial frame is just pending.
  Decoder dec(2);
  int count = 0;
  dec.feed(full.data(), full.size() - 10, [&](const Frame&) { ++count; });
  EXPECT_EQ(count, 5);
  EXPECT_EQ(dec.stats().truncated, 0u);
  dec.finish();
  EXPECT_EQ(dec.stats().truncated, 1u);
  dec.feed(full.data() + 24 * 5, 52, [&](const Frame&) { ++count; });  // the stream goes on
  EXPECT_EQ(count, 6);
}

TEST(WireDecoder, FinishRecoversFramesBehindFalseSync) {
  Bytes bytes = encoded_frame(kImu, 0, 4000, Bytes(12, 1));
  append(bytes, {0xA5, 0x5A, kText, 0xFF});  // claims 255 bytes that never come
  append(bytes, encoded_frame(kImu, 1, 8000, Bytes(12, 2)));
  append(bytes, encoded_frame(kImu, 2, 12000, Bytes(12, 3)));
  Decoder dec(2);
  std::vector<std::uint16_t> seqs;
  auto push = [&](const Frame& f) { seqs.push_back(f.seq); };
  dec.feed(bytes.data(), bytes.size(), push);
  EXPECT_EQ(seqs, std::vector<std::uint16_t>{0});
  dec.finish(push);
  EXPECT_EQ(seqs, (std::vector<std::uint16_t>{0, 1, 2}));
  EXPECT_EQ(dec.stats().truncated, 1u);
  EXPECT_EQ(dec.stats().garbage_bytes, 4u);
}

TEST(WireDecoder, UnknownTypeSkippedByLength) {
  Builder b(2);
  b.imu(4000, imu_payload(1));
  b.unknown(0x7F, 5000, encoded_frame(kImu, 77, 5000, Bytes(12, 9)));  // holds a valid frame: not emitted
  b.unknown(0x00, 5000, {});
  b.unknown(0xFF, 5000, Bytes(255, 0xA5));
  b.imu(8000, imu_payload(2));
  DecoderStats st;
  const auto got = decode(b.bytes(), 2, &st);
  EXPECT_TRUE(same_frames(got, b.expect));
  EXPECT_EQ(st.frames_by_type.unknown, 3u);
  EXPECT_EQ(st.crc_errors + st.malformed + st.garbage_bytes + st.lost, 0u);
}

TEST(WireDecoder, MalformedPayloadsCounted) {
  Builder b(2);
  b.camera(1000, camera_payload(2, 4, 1));
  b.w.camera(2000, camera_payload(1, 3, 1));  // N = 15: not a multiple of 10
  b.camera(3000, camera_payload(2, 1, 1));
  b.camera(3000, camera_payload(2, 0, 1));  // N = 0: a multiple of 10, an exposure with no slots
  b.camera(4000, camera_payload(2, 4, 1));
  b.imu(4000, imu_payload(0));
  b.w.raw(kImu, 5000, Bytes(11, 0).data(), 11);
  b.imu(8000, imu_payload(0));
  b.resolver(8000, 1);
  b.w.raw(kRes, 8000, Bytes(5, 0).data(), 5);
  b.resolver(8000, 2);
  DecoderStats st;
  const auto got = decode(b.bytes(), 2, &st);
  EXPECT_TRUE(same_frames(got, b.expect));
  EXPECT_EQ(st.malformed, 3u);
  EXPECT_EQ(st.crc_errors, 0u);
  EXPECT_EQ(st.lost, 3u);  // a discarded frame is a gap in its type's seq
  EXPECT_EQ(st.lost_by_type.camera, 1u);
  int empty = 0;
  for (const auto& f : got)
    if (f.type == FrameType::Camera && f.camera.slots == 0) {
      EXPECT_EQ(to_blob_set(f).n, 0);
      ++empty;
    }
  EXPECT_EQ(empty, 1);

  // For a three-camera rig the N = 15 and N = 0 CAMERA frames are well formed.
  const auto got3 = decode(b.bytes(), 3, &st);
  ASSERT_EQ(st.frames_by_type.camera, 2u);
  EXPECT_EQ(st.malformed, 3u + 2u);  // N = 40, 10, 40; the IMU and RESOLVER ones
  std::size_t cams = 0;
  for (const auto& f : got3)
    if (f.type == FrameType::Camera) {
      EXPECT_EQ(f.camera.cameras, 3);
      EXPECT_EQ(f.camera.slots, f.t_us == 2000 ? 1 : 0);
      ++cams;
    }
  EXPECT_EQ(cams, 2u);
}

TEST(WireDecoder, LargestCameraFrame) {
  Builder b(3);
  b.camera(1000, camera_payload(3, 17, 5));
  const auto got = decode(b.bytes(), 3);
  ASSERT_TRUE(same_frames(got, b.expect));
  EXPECT_EQ(got[0].camera.slots, 17);
}

TEST(WireDecoder, ResetClearsState) {
  Builder b(2);
  b.imu(5000000, imu_payload(0));
  Decoder dec(2);
  int n = 0;
  dec.feed(b.bytes().data(), b.bytes().size(), [&](const Frame&) { ++n; });
  dec.feed(b.bytes().data(), 5, [&](const Frame&) { ++n; });
  dec.reset();
  EXPECT_EQ(dec.stats().bytes, 0u);
  const Bytes old = encoded_frame(kImu, 100, 1000, Bytes(12, 0));  // 5 s back: fine after reset
  dec.feed(old.data(), old.size(), [&](const Frame& f) {
    ++n;
    EXPECT_DOUBLE_EQ(f.t, 0.001);
  });
  EXPECT_EQ(n, 2);
  EXPECT_EQ(dec.stats().late_dropped + dec.stats().lost + dec.stats().garbage_bytes, 0u);
}

TEST(WireDecoder, RejectsBadCameraCount) {
  EXPECT_THROW(Decoder(0), Error);
  EXPECT_THROW(Decoder(-1), Error);
  EXPECT_THROW(Decoder(52), Error);
  EXPECT_NO_THROW(Decoder(51));
}

TEST(WireDecoder, SummaryNamesCounters) {
  Builder b(2);
  b.imu(4000, imu_payload(0));
  Bytes bytes = b.bytes();
  append(bytes, {1, 2, 3});
  DecoderStats st;
  decode(bytes, 2, &st);
  const std::string s = st.summary();
  EXPECT_EQ(s.find('\n'), std::string::npos);
  EXPECT_NE(s.find("imu 1"), std::string::npos) << s;
  EXPECT_NE(s.find("crc errors 0"), std::string::npos) << s;
  EXPECT_NE(s.find("late dropped 0"), std::string::npos) << s;
  EXPECT_NE(s.find("garbage 3 B of 27 B"), std::string::npos) << s;
}

TEST(WireDecoder, DecodeAllMatchesIncremental) {
  const Builder b = random_stream(8, 300, k2_32 - 500000);
  DecoderStats st;
  const auto all = decode(b.bytes(), 2, &st);
  EXPECT_TRUE(same_frames(all, b.expect));
  EXPECT_EQ(st.wraps, 1u);
  const auto inc = decode_chunked(b.bytes(), 2, [] { return std::size_t{37}; });
  EXPECT_TRUE(same_frames(inc, all));
}

// Random mutations of random streams, bounded to ~2 s. A 16-bit CRC lets a
// false frame through with probability 2^-16 per false candidate (e.g. a
// deletion inside a frame joins its intact header to foreign bytes), so the
// checks are: structure always, and a leak rate far below anything
// systematic.
TEST(WireFuzz, RandomMutations) {
  const auto t0 = std::chrono::steady_clock::now();
  Rng r(2024);
  std::size_t iters = 0, emitted = 0, foreign = 0, time_breaks = 0, tail_want = 0, tail_got = 0, resets_seen = 0;
  for (; iters < 3000; ++iters) {
    if (std::chrono::steady_clock::now() - t0 > std::chrono::milliseconds(1800)) break;
    const bool wrap = r(2) == 0;
    Builder b = random_stream(r.g(), 20 + static_cast<int>(r(40)), wrap ? k2_32 - r(300000) : 100000 + r(1000000000));
    Bytes bytes = b.bytes();
    const int muts = 1 + static_cast<int>(r(6));
    for (int m = 0; m < muts && !bytes.empty(); ++m) {
      const std::size_t at = r(bytes.size());
      switch (r(6)) {
        case 0: bytes[at] ^= static_cast<std::uint8_t>(1u << r(8)); break;
        case 1: bytes[at] = r.byte(); break;
        case 2: {
          Bytes junk(1 + r(40));
          for (auto& x : junk) x = r(8) == 0 ? 0xA5 : r(8) == 0 ? 0x5A : r.byte();
          bytes.insert(bytes.begin() + static_cast<std::ptrdiff_t>(at), junk.begin(), junk.end());
          break;
        }
        case 3: {
          const std::size_t n = std::min<std::size_t>(1 + r(30), bytes.size() - at);
          bytes.erase(bytes.begin() + static_cast<std::ptrdiff_t>(at), bytes.begin() + static_cast<std::ptrdiff_t>(at + n));
          break;
        }
        case 4: {
          const std::size_t n = std::min<std::size_t>(1 + r(200), bytes.size() - at);
          const Bytes dup(bytes.begin() + static_cast<std::ptrdiff_t>(at), bytes.begin() + static_cast<std::ptrdiff_t>(at + n));
          const std::size_t to = r(bytes.size());
          bytes.insert(bytes.begin() + static_cast<std::ptrdiff_t>(to), dup.begin(), dup.end());
          break;
        }
        default: bytes.resize(at); break;
      }
    }
    // A clean tail, newer than everything: the decoder must recover for it.
    const std::size_t clean_from = b.expect.size();
    const std::size_t bytes_from = b.bytes().size();
    const std::uint64_t t_end = (wrap ? k2_32 : 1000000000) + 1000000;
    for (int i = 0; i < 5; ++i) b.imu(t_end + 4000ull * i, random_imu(r));
    bytes.insert(bytes.end(), b.bytes().begin() + static_cast<std::ptrdiff_t>(bytes_from), b.bytes().end());

    std::map<std::pair<int, int>, const Frame*> known;
    for (const auto& f : b.expect) known[{f.raw_type, f.seq}] = &f;
    DecoderStats st;
    const auto got = decode_chunked(bytes, 2, [&] { return 1 + r(r(2) ? 8 : 600); }, &st);
    ASSERT_EQ(st.bytes, bytes.size());
    ASSERT_EQ(st.frames_by_type.total() - st.frames_by_type.unknown, got.size());
    ASSERT_LE(st.garbage_bytes, st.bytes);
    // Unwrapped time: an intact frame's t may differ from the encoder's only
    // by a whole number of wraps, the same for the whole stream (the first
    // timed frame to get through anchors epoch 0). TEXT frames before that
    // anchor are not placed on the clock.
    bool anchored = false;
    long epoch_offset = 0;
    std::uint32_t epoch = 0;
    double epoch_dt = 0.0;
    for (const auto& f : got) {
      switch (f.type) {
        case FrameType::Imu:
        case FrameType::Resolver:
        case FrameType::Text: break;
        case FrameType::Camera:
          ASSERT_EQ(f.camera.cameras, 2);
          ASSERT_GE(f.camera.slots, 1);
          ASSERT_LE(f.camera.slots * 2u, kMaxBlobs);
          break;
        default: FAIL() << "emitted type " << int(f.raw_type);
      }
      ++emitted;
      auto it = known.find({f.raw_type, f.seq});
      if (it == known.end() || !same_frame(f, *it->second, false)) {
        ++foreign;
        continue;
      }
      if (f.type == FrameType::Text && (!anchored || f.device_epoch != epoch)) continue;
      const double dt = f.t - it->second->t;
      if (f.device_epoch != epoch) {
        // A mutation can make a real-looking reset (a duplicated seq-0 TEXT
        // behind the clock is a boot banner): a new offset from there on.
        epoch = f.device_epoch;
        epoch_dt = dt;
        ++resets_seen;
        continue;
      }
      if (epoch > 0) {
        if (std::abs(dt - epoch_dt) > 1e-6) ++time_breaks;
        continue;
      }
      const long k = std::lround(dt / kWrapSeconds);
      if (std::abs(dt - static_cast<double>(k) * kWrapSeconds) > 1e-6 || (anchored && k != epoch_offset)) ++time_breaks;
      if (!anchored) epoch_offset = k;
      anchored = true;
    }
    tail_want += b.expect.size() - clean_from;
    for (std::size_t i = clean_from; i < b.expect.size(); ++i)
      for (const auto& f : got)
        if (same_frame(f, b.expect[i], false)) {
          ++tail_got;
          break;
        }
  }
  EXPECT_GT(iters, 50u);
  EXPECT_LE(foreign * 2000, emitted) << foreign << " foreign of " << emitted << " in " << iters << " iterations";
  EXPECT_LE(time_breaks * 2000, emitted) << time_breaks << " clock breaks";
  EXPECT_LE(resets_seen * 50, iters) << resets_seen << " resets in " << iters << " mutated streams";
  EXPECT_GE(tail_got * 1000, tail_want * 999) << tail_got << " of " << tail_want;
  RecordProperty("iterations", static_cast<int>(iters));
  RecordProperty("foreign", static_cast<int>(foreign));
  if (std::getenv("OITRACK_FUZZ_VERBOSE"))
    std::printf("fuzz: %zu iterations, %zu frames, %zu foreign, %zu clock breaks, tail %zu/%zu\n", iters, emitted,
                foreign, time_breaks, tail_got, tail_want);
}

}  // namespace
}  // namespace test_wire_protocol
