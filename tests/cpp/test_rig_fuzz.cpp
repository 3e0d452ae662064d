// A bounded-time mutation fuzzer of the rig reader (issue 14 item 4), in the
// style of WireFuzz / AppFuzz: valid rig texts get byte flips, insertions,
// deletions, truncations, deep nesting, hostile numbers, deleted keys and
// swapped types. Every outcome must be a Rig that validates with every field
// finite and in RigLimits' ranges, or a one-line RigError naming the file:
// never another exception, a crash or a hang.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <random>
#include <string>
#include <vector>

#include "fixtures.hpp"
#include "oitrack/model/rig.hpp"
#include "oitrack/sim/scenario.hpp"

namespace test_rig_fuzz {  // one namespace per test file: the files also build as one unity translation unit

using namespace oitrack;

namespace {

// The seeds: the spec's example, the simulator's default rig, a three-camera
// rig with 14 distortion coefficients, count ranges and an unknown section.
std::vector<json> seeds() {
  std::vector<json> s;
  s.push_back(json::parse(fixtures::kRigFileExample));
  s.push_back(sim::default_rig(250.0, 25.0).to_json());
  json j = json::parse(fixtures::kRigFileExample);
  j["cameras"].push_back(j["cameras"][1]);
  j["cameras"][2]["dist"] = {-0.3, 0.1, 1e-3, -1e-3, -0.02, 0.01, 0.02, 0.003, 1e-3, -2e-4, 5e-4, 1e-4, 0.02, -0.01};
  j["stereo"] = json::array({j["stereo"], {{"R", {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}}}, {"T", {-0.25, 0.0, 0.0}}}});
  j["imu"]["gyro_range"] = 8191;
  j["imu"]["accel_range"] = 8191;
  j["calibration"] = {{"rms", 0.21}, {"per_view", {{{"view", 1}, {"rms", 0.2}}, {{"view", 2}, {"rms", 0.3}}}}};
  j["markers"].push_back({0.0, 0.0, 0.08});
  s.push_back(j);
  for (const json& v : s) EXPECT_NO_THROW((void)Rig::from_json(v)) << v.dump();
  return s;
}

const char* const kHostileNumbers[] = {
    "1e400", "-1e400", "1e308", "-1e308", "1.7976931348623157e308", "4294967296", "18446744073709551616",
    "99999999999999999999999999", "1e7", "1e8", "0", "-0", "-1", "1e-400", "5e-324", "0.5", "8191", "32767",
    "32768", "65536", "65537", "1e6", "1e-12", "NaN", "Infinity", "-", "1e", "0x10", "01", "1.", ".5"};

struct Slot {
  json* parent;
  std::string key;  // object parent
  std::size_t index;
};

std::vector<Slot> slots(json& root) {
  std::vector<Slot> out;
  std::vector<json*> todo{&root};
  while (!todo.empty()) {
    json* v = todo.back();
    todo.pop_back();
    if (v->is_object()) {
      for (auto it = v->begin(); it != v->end(); ++it) {
        out.push_back({v, it.key(), 0});
        todo.push_back(&it.value());
      }
    } else if (v->is_array()) {
      for (std::size_t i = 0; i < v->size(); ++i) {
        out.push_back({v, {}, i});
        todo.push_back(&(*v)[i]);
      }
    }
  }
  return out;
}

json& at(const Slot& s) { return s.parent->is_object() ? (*s.parent)[s.key] : (*s.parent)[s.index]; }

// Structural mutations on the document: delete a key, swap a type, put in a
// hostile number, scale a number, duplicate an entry.
void mutate_json(json& j, std::mt19937_64& rng) {
  std::vector<Slot> sl = slots(j);
  if (sl.empty()) return;
  const Slot& s = sl[std::uniform_int_distribution<std::size_t>(0, sl.size() - 1)(rng)];
  json& v = at(s);
  switch (std::uniform_int_distribution<int>(0, 5)(rng)) {
    case 0:  // delete the key / entry
      if (s.parent->is_object())
        s.parent->erase(s.key);
      else
        s.parent->erase(s.index);
      break;
    case 1: {  // swap the type
      const json others[] = {"text", json::array(), json::object(), true, nullptr, 1.5, -7, json::array({1, 2, 3})};
      v = others[std::uniform_int_distribution<std::size_t>(0, std::size(others) - 1)(rng)];
      break;
    }
    case 2: {  // a hostile number
      const double xs[] = {1e308, -1e308, 4294967296.0, 1e7, 1e8, 0.0, -1.0, 5e-324, 1e-13, 65537.0, 32768.0, 1e6};
      v = xs[std::uniform_int_distribution<std::size_t>(0, std::size(xs) - 1)(rng)];
      break;
    }
    case 3:  // scale a number by 10^k
      if (v.is_number()) v = v.get<double>() * std::pow(10.0, std::uniform_int_distribution<int>(-8, 8)(rng));
      break;
    case 4:  // negate
      if (v.is_number()) v = -v.get<double>();
      break;
    case 5:  // duplicate an array entry (more cameras, markers, coefficients)
      if (s.parent->is_array()) s.parent->push_back(v);
      break;
  }
}

// Byte-level mutations of the text.
void mutate_text(std::string& t, std::mt19937_64& rng) {
  auto pos = [&](std::size_t n) { return std::uniform_int_distribution<std::size_t>(0, n)(rng); };
  switch (std::uniform_int_distribution<int>(0, 7)(rng)) {
    case 0:  // flip a bit
      if (!t.empty()) t[pos(t.size() - 1)] ^= static_cast<char>(1u << std::uniform_int_distribution<int>(0, 7)(rng));
      break;
    case 1: {  // insert a structural or odd byte
      const char cs[] = "{}[]\",:0123456789eE.-+ ntf\\\n\x01\xff";
      t.insert(pos(t.size()), 1, cs[pos(sizeof cs - 2)]);
      break;
    }
    case 2: {  // delete a range
      if (t.empty()) break;
      const std::size_t p = pos(t.size() - 1);
      t.erase(p, pos(std::min<std::size_t>(64, t.size() - p)));
      break;
    }
    case 3:  // truncate
      t.resize(pos(t.size()));
      break;
    case 4: {  // deep nesting, balanced or not, arrays or objects
      const std::size_t depths[] = {10, 63, 64, 65, 1000, 100000};
      const std::size_t d = depths[pos(std::size(depths) - 1)];
      const bool obj = pos(1) == 1, close = pos(1) == 1;
      std::string open, shut;
      for (std::size_t i = 0; i < d; ++i) open += obj ? "{\"k\":" : "[";
      if (close) {
        shut = obj ? "0" : "";
        shut.append(d, obj ? '}' : ']');
      }
      t.insert(pos(t.size()), open + shut);
      break;
    }
    case 5: {  // replace a number token with a hostile one
      std::vector<std::size_t> starts;
      for (std::size_t i = 0; i < t.size(); ++i)
        if ((t[i] == '-' || (t[i] >= '0' && t[i] <= '9')) && (i == 0 || std::string(" [:,").find(t[i - 1]) != std::string::npos))
          starts.push_back(i);
      if (starts.empty()) break;
      const std::size_t s = starts[pos(starts.size() - 1)];
      std::size_t e = s;
      while (e < t.size() && std::string("0123456789+-.eE").find(t[e]) != std::string::npos) ++e;
      t.replace(s, e - s, kHostileNumbers[pos(std::size(kHostileNumbers) - 1)]);
      break;
    }
    case 6: {  // duplicate a chunk
      if (t.empty()) break;
      const std::size_t p = pos(t.size() - 1);
      t.insert(pos(t.size()), t.substr(p, pos(200)));
      break;
    }
    case 7:  // a very long string or number
      t.insert(pos(t.size()), pos(1) ? "\"" + std::string(100000, 'x') + "\"" : std::string(100000, '7'));
      break;
  }
}

// Python turns a message into a str: it must be well-formed UTF-8.
bool valid_utf8(const std::string& s) {
  for (std::size_t i = 0; i < s.size();) {
    const auto c = static_cast<unsigned char>(s[i]);
    std::size_t n = c < 0x80 ? 1 : (c >> 5) == 0x6 ? 2 : (c >> 4) == 0xe ? 3 : (c >> 3) == 0x1e ? 4 : 0;
    if (n == 0 || i + n > s.size() || (n == 2 && c < 0xc2)) return false;
    std::uint32_t cp = n == 1 ? c : n == 2 ? (c & 0x1f) : n == 3 ? (c & 0x0f) : (c & 0x07);
    for (std::size_t k = 1; k < n; ++k) {
      const auto d = static_cast<unsigned char>(s[i + k]);
      if ((d & 0xc0) != 0x80) return false;
      cp = (cp << 6) | (d & 0x3f);
    }
    if ((n == 3 && cp < 0x800) || (n == 4 && (cp < 0x10000 || cp > 0x10ffff)) || (cp >= 0xd800 && cp <= 0xdfff))
      return false;
    i += n;
  }
  return true;
}

// Every field of an accepted rig is finite and within RigLimits.
void expect_plausible(const Rig& r, const std::string& text) {
  using L = RigLimits;
  const std::string at = "accepted: " + text.substr(0, 2000);
  EXPECT_NO_THROW(r.validate("fuzz.json")) << at;
  ASSERT_GE(r.n_cameras(), L::min_cameras) << at;
  ASSERT_LE(r.n_cameras(), L::max_cameras) << at;
  ASSERT_EQ(r.extrinsics.size(), r.cameras.size()) << at;
  for (std::size_t i = 0; i < r.cameras.size(); ++i) {
    const Camera& c = r.cameras[i];
    EXPECT_LE(c.name.size(), L::max_name_bytes);
    EXPECT_TRUE(c.width >= 1 && c.width <= L::max_image_size && c.height >= 1 && c.height <= L::max_image_size) << at;
    EXPECT_TRUE(c.fx >= L::min_focal && c.fx <= L::max_focal && c.fy >= L::min_focal && c.fy <= L::max_focal) << at;
    EXPECT_LE(std::abs(c.cx), L::max_principal_ratio * c.width) << at;
    EXPECT_LE(std::abs(c.cy), L::max_principal_ratio * c.height) << at;
    EXPECT_TRUE(c.n_dist == 0 || c.n_dist == 4 || c.n_dist == 5 || c.n_dist == 8 || c.n_dist == 12 || c.n_dist == 14);
    EXPECT_TRUE(c.dist.allFinite()) << at;
    EXPECT_LE(c.dist.cwiseAbs().maxCoeff(), L::max_dist_k) << at;
    EXPECT_LE(std::max(std::abs(c.dist[12]), std::abs(c.dist[13])), L::max_dist_tau) << at;
    const Extrinsic& e = r.extrinsics[i];
    EXPECT_TRUE(e.R.allFinite() && e.T.allFinite()) << at;
    EXPECT_LT((e.R.transpose() * e.R - Mat3::Identity()).cwiseAbs().maxCoeff(), 1e-9) << at;
    EXPECT_GT(e.R.determinant(), 0.0) << at;
    if (i > 0) {
      EXPECT_TRUE(e.T.norm() > L::min_baseline && e.T.norm() <= L::max_baseline) << at;
    }
  }
  ASSERT_GE(r.n_markers(), L::min_markers) << at;
  ASSERT_LE(r.n_markers(), L::max_markers) << at;
  for (const Vec3& m : r.markers) EXPECT_TRUE(m.allFinite() && m.norm() <= L::max_marker_radius) << at;
  const ImuSpec& u = r.imu;
  EXPECT_TRUE(u.rate_hz >= L::min_imu_rate && u.rate_hz <= L::max_imu_rate) << at;
  EXPECT_TRUE(u.gyro_scale >= L::min_scale && u.gyro_scale <= L::max_gyro_scale) << at;
  EXPECT_TRUE(u.accel_scale >= L::min_scale && u.accel_scale <= L::max_accel_scale) << at;
  for (double x : {u.gyro_range, u.accel_range})
    EXPECT_TRUE(x >= L::min_count_range && x <= L::max_count_range && x == std::floor(x)) << at;
  EXPECT_TRUE(u.gyro_noise >= L::min_noise && u.gyro_noise <= L::max_gyro_noise) << at;
  EXPECT_TRUE(u.accel_noise >= L::min_noise && u.accel_noise <= L::max_accel_noise) << at;
  EXPECT_TRUE(u.gyro_bias_walk >= L::min_noise && u.gyro_bias_walk <= L::max_gyro_bias_walk) << at;
  EXPECT_TRUE(u.accel_bias_walk >= L::min_noise && u.accel_bias_walk <= L::max_accel_bias_walk) << at;
  EXPECT_TRUE(r.camera.rate_hz >= L::min_camera_rate && r.camera.rate_hz <= L::max_camera_rate) << at;
  EXPECT_TRUE(r.camera.pixel_noise >= L::min_pixel_noise && r.camera.pixel_noise <= L::max_pixel_noise) << at;
  if (r.gravity) {
    EXPECT_TRUE(r.gravity->norm() >= L::min_gravity && r.gravity->norm() <= L::max_gravity) << at;
  }
}

}  // namespace

TEST(RigFuzz, MutatedRigFilesAreAcceptedPlausibleOrRefusedWithARigError) {
  const std::vector<json> base = seeds();
  std::mt19937_64 rng(14);
  const auto t0 = std::chrono::steady_clock::now();
  const auto deadline = t0 + std::chrono::milliseconds(3000);
  std::size_t rounds = 0, accepted = 0, refused = 0;
  double slowest_ms = 0.0;
  while (std::chrono::steady_clock::now() < deadline && !::testing::Test::HasFailure()) {
    ++rounds;
    json j = base[rounds % base.size()];
    const int n_json = std::uniform_int_distribution<int>(0, 2)(rng);
    for (int k = 0; k < n_json; ++k) mutate_json(j, rng);
    std::string text = j.dump(rounds % 2 ? 2 : -1);
    const int n_text = std::uniform_int_distribution<int>(n_json == 0 ? 1 : 0, 3)(rng);
    for (int k = 0; k < n_text; ++k) mutate_text(text, rng);

    const auto r0 = std::chrono::steady_clock::now();
    try {
      const Rig r = Rig::from_string(text, "fuzz.json");
      ++accepted;
      expect_plausible(r, text);
    } catch (const RigError& e) {
      ++refused;
      const std::string msg = e.what();
      EXPECT_EQ(msg.rfind("fuzz.json", 0), 0u) << msg;
      EXPECT_EQ(msg.find('\n'), std::string::npos) << msg;
      EXPECT_LT(msg.size(), 1000u) << msg;
      EXPECT_TRUE(valid_utf8(msg)) << msg;
    } catch (const std::exception& e) {
      ADD_FAILURE() << "round " << rounds << ": " << e.what() << " (not a RigError) for: " << text.substr(0, 2000);
    }
    const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - r0).count();
    slowest_ms = std::max(slowest_ms, ms);
  }
  std::printf("rig fuzz: %zu rounds, %zu accepted, %zu refused, slowest %.1f ms\n", rounds, accepted, refused,
              slowest_ms);
  RecordProperty("rounds", static_cast<int>(rounds));
  EXPECT_GT(rounds, 1000u);
  EXPECT_GT(accepted, 0u);  // the fuzzer also explores files that stay valid
  EXPECT_GT(refused, 0u);
  EXPECT_LT(slowest_ms, 500.0);  // linear in the (≤ 16 MiB) text: no round comes near a hang
}
}  // namespace test_rig_fuzz
