// Rig file v1 (rig-file.md): a valid file loads; each kind of invalid file is
// rejected with a message naming the key and the fault; unknown keys survive.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <functional>
#include <limits>

#include <sys/stat.h>
#include <unistd.h>

#include "fixtures.hpp"
#include "oitrack/filter/estimator.hpp"  // FilterConfig::from_rig of the sensitivity errors
#include "oitrack/model/marker_facing.hpp"
#include "oitrack/model/rig.hpp"

namespace test_rig {  // one namespace per test file: the files also build as one unity translation unit

using namespace oitrack;

namespace {
// The example of rig-file.md.
using fixtures::kRigFileExample;
json spec() { return json::parse(kRigFileExample); }

// Expects from_json to throw a RigError whose message contains every fragment.
void expect_rejected(const json& j, std::initializer_list<const char*> fragments) {
  try {
    (void)Rig::from_json(j, "test.json");
    ADD_FAILURE() << "accepted an invalid rig: " << j.dump();
  } catch (const RigError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("test.json"), std::string::npos) << msg;
    for (const char* f : fragments) EXPECT_NE(msg.find(f), std::string::npos) << "'" << f << "' not in: " << msg;
  }
}

json with(std::function<void(json&)> edit) {
  json j = spec();
  edit(j);
  return j;
}
}  // namespace

TEST(Rig, LoadsTheSpecExample) {
  const Rig rig = Rig::from_string(kRigFileExample);
  ASSERT_EQ(rig.n_cameras(), 2);
  EXPECT_EQ(rig.cameras[0].name, "right");
  EXPECT_EQ(rig.cameras[1].width, 1024);
  EXPECT_DOUBLE_EQ(rig.cameras[0].fx, 1334.0);
  EXPECT_DOUBLE_EQ(rig.cameras[0].cy, 383.5);
  EXPECT_EQ(rig.cameras[0].n_dist, 5);
  EXPECT_TRUE(rig.extrinsics[0].R.isIdentity());
  EXPECT_DOUBLE_EQ(rig.extrinsics[1].T.x(), 0.25);
  // X₁ = R·X₀ + T: camera 1's centre lies at −T in camera 0's frame.
  EXPECT_NEAR(rig.extrinsics[1].centre().x(), -0.25, 1e-15);
  ASSERT_EQ(rig.n_markers(), 3);
  EXPECT_DOUBLE_EQ(rig.markers[1].y(), 0.05);
  EXPECT_DOUBLE_EQ(rig.imu.gyro_scale, 0.0012786);
  EXPECT_DOUBLE_EQ(rig.camera.pixel_noise, 0.5);
  ASSERT_TRUE(rig.gravity.has_value());
  EXPECT_DOUBLE_EQ(rig.gravity->y(), 9.81);
}

TEST(Rig, GravityIsOptional) {
  const Rig rig = Rig::from_json(with([](json& j) { j.erase("gravity"); }));
  EXPECT_FALSE(rig.gravity.has_value());
  EXPECT_FALSE(rig.to_json().contains("gravity"));
}

TEST(Rig, MarkerFrontIsOptionalADirectionOrAny) {
  // Absent: read from the layout (the example's markers lie 2 cm in front of
  // the IMU: +z). A direction is normalised and declared; "any" declares that
  // no facing is known (markers seen from every side).
  const Rig plain = Rig::from_json(with([](json&) {}));
  EXPECT_FALSE(plain.marker_front.has_value());
  EXPECT_FALSE(plain.markers_any_side);
  EXPECT_FALSE(plain.to_json().contains("marker_front"));
  const MarkerFacing guessed = marker_facing(plain);
  EXPECT_FALSE(guessed.declared);
  EXPECT_NEAR(guessed.front_B.z(), 1.0, 1e-9);
  const Rig back = Rig::from_json(with([](json& j) { j["marker_front"] = {0.0, 0.0, -2.0}; }));
  ASSERT_TRUE(back.marker_front.has_value());
  EXPECT_NEAR(back.marker_front->z(), -1.0, 1e-12);
  EXPECT_TRUE(marker_facing(back).declared);
  EXPECT_NEAR(marker_facing(back).front_B.z(), -1.0, 1e-12);
  EXPECT_EQ(Rig::from_json(back.to_json()).marker_front->z(), back.marker_front->z());
  const Rig any = Rig::from_json(with([](json& j) { j["marker_front"] = "any"; }));
  EXPECT_TRUE(any.markers_any_side);
  EXPECT_EQ(any.to_json()["marker_front"], "any");
  EXPECT_TRUE(marker_facing(any).declared);
  EXPECT_EQ(marker_facing(any).front_B.norm(), 0.0);
  // No guess when the markers' plane is within the rig's own IMU error of the
  // IMU (5 mm): the guess would be as likely wrong as right.
  Rig flat = plain;
  for (Vec3& m : flat.markers) m.z() = 0.005;
  EXPECT_EQ(marker_facing(flat).front_B.norm(), 0.0);
  for (Vec3& m : flat.markers) m.z() = 0.012;
  EXPECT_NEAR(marker_facing(flat).front_B.z(), 1.0, 0.2);
  expect_rejected(with([](json& j) { j["marker_front"] = "front"; }), {"'marker_front'", "\"any\""});
  expect_rejected(with([](json& j) { j["marker_front"] = {0.0, 0.0, 0.0}; }), {"'marker_front'", "zero vector"});
  expect_rejected(with([](json& j) { j["marker_front"] = {0.0, 1.0}; }), {"'marker_front'", "shape"});
}

TEST(Rig, RoundedRotationAndIntegralFloatSizesAreAccepted) {
  // A rotation printed with 4 decimals is rounding: taken, made orthonormal.
  const Mat3 R0 = Eigen::AngleAxisd(0.3, Vec3(0.2, 0.9, 0.1).normalized()).toRotationMatrix();
  json Rj = json::array();
  for (int i = 0; i < 3; ++i) {
    json row = json::array();
    for (int k = 0; k < 3; ++k) row.push_back(std::round(R0(i, k) * 1e4) / 1e4);
    Rj.push_back(row);
  }
  const Rig rig = Rig::from_json(with([&](json& j) {
    j["stereo"]["R"] = Rj;
    j["cameras"][0]["width"] = 1024.0;
  }));
  const Mat3& R = rig.extrinsics[1].R;
  EXPECT_LT((R.transpose() * R - Mat3::Identity()).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_GT(R.determinant(), 0.0);
  EXPECT_LT((R - R0).cwiseAbs().maxCoeff(), 1e-4);
  EXPECT_EQ(rig.cameras[0].width, 1024);
  // Beyond rounding it is no rotation, and 1024.5 px is no size.
  expect_rejected(with([&](json& j) { j["stereo"]["R"][0][1] = R0(0, 1) + 0.01; }), {"'stereo.R'", "not a rotation"});
  expect_rejected(with([](json& j) { j["cameras"][0]["width"] = 1024.5; }), {"'cameras[0].width'", "positive integer"});
}

TEST(Rig, RejectsEachKindOfBadFile) {
  expect_rejected(json::array(), {"(top level)", "object"});
  expect_rejected(with([](json& j) { j["format"] = "oitrack-rig/2"; }), {"'format'", "oitrack-rig/1"});
  expect_rejected(with([](json& j) { j.erase("format"); }), {"'format'", "missing"});
  expect_rejected(with([](json& j) { j.erase("cameras"); }), {"'cameras'", "missing"});
  expect_rejected(with([](json& j) { j["cameras"].erase(1); }), {"'cameras'", "at least 2"});
  expect_rejected(with([](json& j) { j["cameras"][1].erase("K"); }), {"'cameras[1].K'", "missing"});
  expect_rejected(with([](json& j) { j["cameras"][0]["K"] = {{1, 0, 0}, {0, 1, 0}}; }), {"'cameras[0].K'", "shape"});
  expect_rejected(with([](json& j) { j["cameras"][0]["K"][0][0] = 0.0; }), {"'cameras[0].K'", "not invertible"});
  expect_rejected(with([](json& j) { j["cameras"][0]["K"][0][1] = 2.0; }), {"'cameras[0].K'", "skew"});
  expect_rejected(with([](json& j) { j["cameras"][0]["K"][1][1] = std::numeric_limits<double>::quiet_NaN(); }),
                  {"'cameras[0].K[1][1]'"});
  expect_rejected(with([](json& j) { j["cameras"][0]["K"][0][2] = "511"; }), {"'cameras[0].K[0][2]'", "number"});
  expect_rejected(with([](json& j) { j["cameras"][1]["dist"] = {0.1, 0.2, 0.0}; }), {"'cameras[1].dist'", "0, 4, 5, 8, 12 or 14"});
  expect_rejected(with([](json& j) { j["cameras"][0]["width"] = -3; }), {"'cameras[0].width'", "positive integer"});
  expect_rejected(with([](json& j) { j["cameras"][0]["height"] = 7.5; }), {"'cameras[0].height'", "positive integer"});
  expect_rejected(with([](json& j) { j.erase("stereo"); }), {"'stereo'", "missing"});
  expect_rejected(with([](json& j) { j["stereo"]["R"] = {{1, 0, 0}, {0, 2, 0}, {0, 0, 1}}; }), {"'stereo.R'", "not a rotation"});
  expect_rejected(with([](json& j) { j["stereo"]["R"] = {{-1, 0, 0}, {0, 1, 0}, {0, 0, 1}}; }), {"'stereo.R'", "not a rotation"});
  expect_rejected(with([](json& j) { j["stereo"]["T"] = {0.25, 0.0}; }), {"'stereo.T'", "shape"});
  expect_rejected(with([](json& j) { j["stereo"]["T"] = {0.0, 0.0, 0.0}; }), {"'stereo.T'", "zero baseline"});
  expect_rejected(with([](json& j) { j["stereo"] = json::array({j["stereo"], j["stereo"]}); }), {"'stereo'", "needs 1 entries"});
  expect_rejected(with([](json& j) { j["markers"].erase(2); }), {"'markers'", "at least 3"});
  expect_rejected(with([](json& j) { j["markers"][1] = {0.06, 0.0, 0.02}; }), {"'markers'", "coincide"});
  expect_rejected(with([](json& j) { j["markers"] = {{0, 0, 0}, {0.1, 0, 0}, {0.2, 0, 0}}; }), {"'markers'", "one line"});
  expect_rejected(with([](json& j) { j["markers"][0] = {0.06, 0.0}; }), {"'markers[0]'", "shape"});
  expect_rejected(with([](json& j) { j["imu"]["gyro_noise"] = -1e-3; }), {"'imu.gyro_noise'", "negative"});
  expect_rejected(with([](json& j) { j["imu"].erase("accel_scale"); }), {"'imu.accel_scale'", "missing"});
  expect_rejected(with([](json& j) { j["imu"]["rate_hz"] = 0; }), {"'imu.rate_hz'", "positive"});
  expect_rejected(with([](json& j) { j["camera"]["pixel_noise"] = -0.5; }), {"'camera.pixel_noise'", "positive"});
  expect_rejected(with([](json& j) { j["camera"] = 25.0; }), {"'camera'", "object"});
  expect_rejected(with([](json& j) { j["gravity"] = {0.0, 0.0, 0.0}; }), {"'gravity'", "magnitude"});
  expect_rejected(with([](json& j) { j["gravity"] = {0.0, std::numeric_limits<double>::infinity(), 0.0}; }),
                  {"'gravity[1]'", "not finite"});
}

TEST(Rig, RejectsBrokenJsonAndMissingFiles) {
  EXPECT_THROW((void)Rig::from_string("{\"format\": ", "x.json"), RigError);
  try {
    (void)Rig::load("/nonexistent/rig.json");
    FAIL();
  } catch (const RigError& e) {
    EXPECT_NE(std::string(e.what()).find("cannot open"), std::string::npos);
  }
}

TEST(Rig, SaveKeepsUnknownKeysAndRoundTrips) {
  json j = spec();
  j["calibration"] = {{"rms", 0.21}, {"views", 13}};
  j["imu"]["model"] = "ADIS16355";
  j["cameras"][0]["serial"] = "W-1";
  Rig rig = Rig::from_json(j);
  rig.markers[0].x() = 0.07;
  const std::string path = ::testing::TempDir() + "/oitrack_rig_roundtrip.json";
  rig.save(path);
  const Rig back = Rig::load(path);
  std::remove(path.c_str());
  EXPECT_DOUBLE_EQ(back.markers[0].x(), 0.07);
  EXPECT_EQ(back.document["calibration"]["views"], 13);
  EXPECT_EQ(back.document["imu"]["model"], "ADIS16355");
  EXPECT_EQ(back.document["cameras"][0]["serial"], "W-1");
  EXPECT_EQ(back.cameras[1].n_dist, 5);
  EXPECT_LT((back.extrinsics[1].T - rig.extrinsics[1].T).norm(), 1e-15);
}

TEST(Rig, MoreThanTwoCamerasUseAStereoList) {
  json j = spec();
  j["cameras"].push_back(j["cameras"][1]);
  j["stereo"] = json::array({j["stereo"], {{"R", {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}}}, {"T", {-0.25, 0.0, 0.0}}}});
  const Rig rig = Rig::from_json(j);
  ASSERT_EQ(rig.n_cameras(), 3);
  EXPECT_DOUBLE_EQ(rig.extrinsics[2].T.x(), -0.25);
  const Rig back = Rig::from_json(rig.to_json());
  EXPECT_TRUE(back.to_json()["stereo"].is_array());
  EXPECT_DOUBLE_EQ(back.extrinsics[2].T.x(), -0.25);
}

// ---------------------------------------------------------------------------
// Hostile and implausible files (issue 14 item 4): each is a RigError whose one
// line names the file and the key, never a crash, a hang or another exception.

namespace {
std::string rejection(const std::function<void()>& f) {
  try {
    f();
  } catch (const RigError& e) {
    return e.what();
  } catch (const std::exception& e) {
    ADD_FAILURE() << "not a RigError: " << e.what();
    return {};
  }
  ADD_FAILURE() << "accepted";
  return {};
}

void expect_text_rejected(const std::string& text, std::initializer_list<const char*> fragments) {
  const std::string msg = rejection([&] { (void)Rig::from_string(text, "test.json"); });
  EXPECT_EQ(msg.rfind("test.json", 0), 0u) << msg;
  EXPECT_EQ(msg.find('\n'), std::string::npos) << msg;
  EXPECT_LT(msg.size(), 600u) << msg;
  for (const char* f : fragments) EXPECT_NE(msg.find(f), std::string::npos) << "'" << f << "' not in: " << msg;
}

// The spec text with the first `from` replaced by `to`.
std::string spec_text_with(const std::string& from, const std::string& to) {
  std::string s = kRigFileExample;
  const std::size_t p = s.find(from);
  EXPECT_NE(p, std::string::npos) << from;
  return p == std::string::npos ? s : s.replace(p, from.size(), to);
}

std::string temp_path(const std::string& name) { return ::testing::TempDir() + "/oitrack_rig_" + name; }

void write_file(const std::string& path, const std::string& text) {
  std::ofstream f(path, std::ios::binary);
  f << text;
}
}  // namespace

TEST(RigHostile, NestingAMillionDeepIsRefusedBeforeParsing) {
  const std::string deep = std::string(1000000, '[') + std::string(1000000, ']');
  expect_text_rejected(deep, {"nested deeper than 64", "1:65"});
  // Inside an unknown key of a valid rig: the key path is named.
  expect_text_rejected(spec_text_with("\"gravity\"", "\"extra\": {\"x\": " + deep + "}, \"gravity\""),
                       {"nested deeper than 64", "'extra.x[0][0]"});
  // Unbalanced (no closing brackets at all) and objects alike.
  expect_text_rejected(std::string(1000000, '['), {"nested deeper than 64"});
  std::string objs;
  for (int i = 0; i < 100000; ++i) objs += "{\"a\":";
  expect_text_rejected(objs, {"nested deeper than 64", "'a.a.a"});
  // 64 levels are still fine for an unknown key (a calibration report may nest).
  const std::string ok = spec_text_with("\"gravity\"", "\"extra\": " + std::string(63, '[') + std::string(63, ']') +
                                                           ", \"gravity\"");
  EXPECT_NO_THROW((void)Rig::from_string(ok, "test.json"));
  // A json built in memory is checked too.
  json j = spec(), *v = &j["extra"];
  for (int i = 0; i < 100; ++i) v = &((*v)["a"] = json::object());
  expect_rejected(j, {"nested deeper than 64"});
}

TEST(RigHostile, NumbersBeyondDoubleRangeNameLineColumnAndKey) {
  expect_text_rejected(spec_text_with("\"rate_hz\": 250.0", "\"rate_hz\": 1e400"),
                       {"'imu.rate_hz'", "1e400", "beyond the range of a double", "test.json:13:22:"});
  expect_text_rejected(spec_text_with("511.5], [0.0, 1334.0", "511.5], [0.0, -1e400"),
                       {"'cameras[0].K[1][1]'", "-1e400"});
  expect_text_rejected(spec_text_with("\"gravity\"", "\"report\": {\"rms\": 2e999}, \"gravity\""), {"'report.rms'"});
  // A 400-digit integer overflows a double too.
  expect_text_rejected(spec_text_with("\"width\": 1024", "\"width\": " + std::string(400, '9')),
                       {"'cameras[0].width'", "beyond the range of a double"});
  // 1e308 is a double, but no plausible value of any key.
  expect_text_rejected(spec_text_with("\"rate_hz\": 250.0", "\"rate_hz\": 1e308"),
                       {"'imu.rate_hz'", "1e+308", "[1, 10000] Hz"});
  // Underflow reads as 0, which the ranges then refuse.
  expect_text_rejected(spec_text_with("\"gyro_noise\": 8.7e-4", "\"gyro_noise\": 1e-400"), {"'imu.gyro_noise'", "zero"});
}

TEST(RigHostile, BrokenJsonNamesLineColumnAndKey) {
  expect_text_rejected(spec_text_with("\"pixel_noise\": 0.5", "\"pixel_noise\": 0.5.1"),
                       {"test.json:17:", "not valid JSON", "'camera.pixel_noise'"});
  expect_text_rejected(spec_text_with("\"accel_scale\": 0.024732", "\"accel_scale\": tru"),
                       {"test.json:14:", "'imu.accel_scale'"});
  expect_text_rejected("{\"format\": ", {"not valid JSON", "test.json:1:"});
  expect_text_rejected("{\"format\": \"oitrack-rig/1\"} trailing", {"not valid JSON"});
  expect_text_rejected(spec_text_with("\"rate_hz\": 250.0", "\"rate_hz\": NaN"), {"'imu.rate_hz'", "not valid JSON"});
  expect_text_rejected(std::string("{\"format\": \"\n\x01\xff\"}"), {"not valid JSON"});
  expect_text_rejected("", {"empty"});
  expect_text_rejected(" \n\t ", {"empty"});
}

TEST(RigHostile, FilesThatAreNotRigFilesAreNamed) {
  const std::string dir = ::testing::TempDir();
  std::string msg = rejection([&] { (void)Rig::load(dir); });
  EXPECT_NE(msg.find(dir + ": is a directory"), std::string::npos) << msg;

  msg = rejection([] { (void)Rig::load("/nonexistent/rig.json"); });
  EXPECT_NE(msg.find("/nonexistent/rig.json: cannot open the rig file (No such file"), std::string::npos) << msg;

  const std::string empty = temp_path("empty.json");
  write_file(empty, "");
  msg = rejection([&] { (void)Rig::load(empty); });
  EXPECT_NE(msg.find(empty + ": empty rig file"), std::string::npos) << msg;

  const std::string big = temp_path("big.json");
  write_file(big, std::string(RigLimits::max_file_bytes + 1, ' '));
  msg = rejection([&] { (void)Rig::load(big); });
  EXPECT_NE(msg.find(big + ": 16777217 bytes, larger than the 16 MiB"), std::string::npos) << msg;
  std::remove(big.c_str());
  // The same limit for text handed over directly.
  msg = rejection([] { (void)Rig::from_string(std::string(RigLimits::max_file_bytes + 1, ' '), "t.json"); });
  EXPECT_NE(msg.find("t.json: 16777217 bytes"), std::string::npos) << msg;

  // A file whose read fails even for root: /proc/self/mem at offset 0 (unmapped).
  msg = rejection([] { (void)Rig::load("/proc/self/mem"); });
  EXPECT_NE(msg.find("/proc/self/mem: cannot read the rig file"), std::string::npos) << msg;
  // A device with no end is capped at the limit, not read forever.
  msg = rejection([] { (void)Rig::load("/dev/zero"); });
  EXPECT_NE(msg.find("/dev/zero: larger than the 16 MiB"), std::string::npos) << msg;

  const std::string locked = temp_path("locked.json");
  write_file(locked, kRigFileExample);
  ::chmod(locked.c_str(), 0);
  if (::geteuid() != 0) {  // root reads it anyway
    msg = rejection([&] { (void)Rig::load(locked); });
    EXPECT_NE(msg.find(locked + ": cannot open the rig file (Permission denied)"), std::string::npos) << msg;
  }
  std::remove(locked.c_str());
  std::remove(empty.c_str());
  // And a good file still loads.
  const std::string good = temp_path("good.json");
  write_file(good, kRigFileExample);
  EXPECT_EQ(Rig::load(good).cameras[1].name, "left");
  std::remove(good.c_str());
}

TEST(RigHostile, EveryNumberHasAPlausibleRange) {
  // {edit, key, fragment of the message}: the value and the allowed range.
  struct Case {
    std::function<void(json&)> edit;
    const char* key;
    const char* what;
  };
  const Case cases[] = {
      {[](json& j) { j["cameras"][0]["width"] = 4294967296LL; }, "'cameras[0].width'", "4294967296 is outside the plausible range [1, 65536] px"},
      {[](json& j) { j["cameras"][1]["height"] = 65537; }, "'cameras[1].height'", "[1, 65536]"},
      {[](json& j) { j["cameras"][0]["height"] = 0; }, "'cameras[0].height'", "positive integer"},
      {[](json& j) { j["cameras"][0]["K"][0][0] = 2e6; }, "'cameras[0].K[0][0]'", "fx 2e+06 is outside the plausible range [1, 1e+06] px"},
      {[](json& j) { j["cameras"][0]["K"][1][1] = 0.5; }, "'cameras[0].K[1][1]'", "fy 0.5"},
      {[](json& j) { j["cameras"][1]["K"][0][2] = 10241.0; }, "'cameras[1].K[0][2]'", "cx 10241 is outside the plausible range [-10240, 10240] px"},
      {[](json& j) { j["cameras"][1]["K"][1][2] = -7681.0; }, "'cameras[1].K[1][2]'", "cy -7681"},
      {[](json& j) { j["cameras"][0]["dist"][0] = 1e308; }, "'cameras[0].dist[0]'", "k1 1e+308 is outside the plausible range [-10000, 10000]"},
      {[](json& j) { j["cameras"][0]["dist"][3] = -101.0; }, "'cameras[0].dist[3]'", "p2 -101"},
      {[](json& j) { j["cameras"][0]["dist"] = json::array({0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1.2, 0}); },
       "'cameras[0].dist[12]'", "τx 1.2 is outside the plausible range [-1, 1] rad"},
      {[](json& j) { j["cameras"][0]["name"] = std::string(300, 'x'); }, "'cameras[0].name'", "256 bytes"},
      {[](json& j) { j["stereo"]["T"] = {150.0, 0.0, 0.0}; }, "'stereo.T'", "baseline |T| = 150 m is outside the plausible range (1e-09, 100] m"},
      {[](json& j) { j["markers"][2] = {0.0, 11.0, 0.0}; }, "'markers[2]'", "|m| = 11 m is outside the plausible range [0, 10] m"},
      {[](json& j) { j["markers"] = json::array(); for (int i = 0; i < 17; ++i) j["markers"].push_back({0.01 * i, 0.001 * i * i, 0}); },
       "'markers'", "at most 16"},
      {[](json& j) { j["imu"]["rate_hz"] = 1e7; }, "'imu.rate_hz'", "1e+07 is outside the plausible range [1, 10000] Hz"},
      {[](json& j) { j["imu"]["rate_hz"] = 1e8; }, "'imu.rate_hz'", "1e+08"},
      {[](json& j) { j["imu"]["rate_hz"] = 0.5; }, "'imu.rate_hz'", "[1, 10000] Hz"},
      {[](json& j) { j["camera"]["rate_hz"] = 20000.0; }, "'camera.rate_hz'", "[0.1, 10000] Hz"},
      {[](json& j) { j["camera"]["rate_hz"] = -25.0; }, "'camera.rate_hz'", "negative value -25: must be positive"},
      {[](json& j) { j["imu"]["gyro_scale"] = 2.0; }, "'imu.gyro_scale'", "[1e-09, 1] rad/s per count"},
      {[](json& j) { j["imu"]["accel_scale"] = 0.0; }, "'imu.accel_scale'", "zero: must be positive"},
      {[](json& j) { j["imu"]["gyro_noise"] = 0.0; }, "'imu.gyro_noise'", "zero: must be positive, in [1e-12, 1] rad/s/√Hz; a zero noise figure makes the filter's covariance singular"},
      {[](json& j) { j["imu"]["accel_noise"] = 11.0; }, "'imu.accel_noise'", "[1e-12, 10] m/s²/√Hz"},
      {[](json& j) { j["imu"]["gyro_bias_walk"] = 0.0; }, "'imu.gyro_bias_walk'", "zero"},
      {[](json& j) { j["imu"]["accel_bias_walk"] = -1e-3; }, "'imu.accel_bias_walk'", "negative"},
      {[](json& j) { j["imu"]["accel_bias_walk"] = 1e3; }, "'imu.accel_bias_walk'", "[1e-12, 10] m/s³/√Hz"},
      {[](json& j) { j["camera"]["pixel_noise"] = 0.0; }, "'camera.pixel_noise'", "zero: must be positive, in [1e-06, 100] px"},
      {[](json& j) { j["camera"]["pixel_noise"] = 101.0; }, "'camera.pixel_noise'", "101 is outside"},
      {[](json& j) { j["gravity"] = {0.0, 1e308, 0.0}; }, "'gravity'", "magnitude"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.key);
    expect_rejected(with(c.edit), {c.key, c.what});
  }
  // A value just past a bound prints as itself, not rounded onto the bound.
  expect_rejected(with([](json& j) { j["imu"]["rate_hz"] = 10000.000000001; }), {"10000.000000001 is outside"});
}

TEST(RigHostile, RealCalibrationsAreStillAccepted) {
  // OpenCV's stereo sample (left_intrinsics.yml): 640×480, 5 coefficients.
  json j = spec();
  for (json& c : j["cameras"]) {
    c["width"] = 640;
    c["height"] = 480;
    c["K"] = {{535.91573396163199, 0.0, 342.28315473308373}, {0.0, 535.91573396163199, 235.57082909788173}, {0.0, 0.0, 1.0}};
    c["dist"] = {-0.26637260909660682, -0.038588898922304653, 0.0017831947042852964, -0.00028122100441115472,
                 0.23839153080878486};
  }
  EXPECT_NO_THROW((void)Rig::from_json(j));
  // A wide-angle lens with OpenCV's rational model: radial terms in the tens.
  j["cameras"][1]["dist"] = {20.5, 18.7, -0.002, 0.001, 0.9, 20.9, 30.1, 7.3};
  // A 14-coefficient fit with thin prism and a small sensor tilt; principal point off-centre.
  j["cameras"][0]["dist"] = {-0.3, 0.1, 1e-3, -1e-3, -0.02, 0.01, 0.02, 0.003, 1e-3, -2e-4, 5e-4, 1e-4, 0.02, -0.01};
  j["cameras"][0]["K"][0][2] = -120.0;
  // A wide baseline, an 8 kHz IMU, a 2 m sensor unit, a 1000 fps camera.
  j["stereo"]["T"] = {2.0, 0.1, 0.0};
  j["imu"]["rate_hz"] = 8000.0;
  j["markers"][0] = {2.0, 0.0, 0.02};
  j["camera"]["rate_hz"] = 1000.0;
  const Rig rig = Rig::from_json(j);
  EXPECT_DOUBLE_EQ(rig.cameras[1].dist[6], 30.1);
  EXPECT_DOUBLE_EQ(rig.cameras[0].dist[12], 0.02);
  EXPECT_DOUBLE_EQ(rig.imu.rate_hz, 8000.0);
}

TEST(RigRanges, SensitivityErrorsAreOptionalAndReachTheFilter) {
  // Absent: the consumer-MEMS defaults, not written back.
  const Rig plain = Rig::from_json(spec());
  EXPECT_DOUBLE_EQ(plain.imu.gyro_sensitivity_error, ImuSpec::kDefaultSensitivityError);
  EXPECT_DOUBLE_EQ(plain.imu.accel_sensitivity_error, ImuSpec::kDefaultSensitivityError);
  EXPECT_FALSE(plain.to_json()["imu"].contains("gyro_sensitivity_error"));
  const Rig tactical = Rig::from_json(with([](json& j) {
    j["imu"]["gyro_sensitivity_error"] = 0.002;
    j["imu"]["accel_sensitivity_error"] = 0.0;
  }));
  EXPECT_DOUBLE_EQ(tactical.imu.gyro_sensitivity_error, 0.002);
  EXPECT_DOUBLE_EQ(Rig::from_json(tactical.to_json()).imu.gyro_sensitivity_error, 0.002);
  EXPECT_DOUBLE_EQ(Rig::from_json(tactical.to_json()).imu.accel_sensitivity_error, 0.0);
  const FilterConfig cfg = FilterConfig::from_rig(tactical);
  EXPECT_DOUBLE_EQ(cfg.gyro_sensitivity_error, 0.002);
  EXPECT_DOUBLE_EQ(cfg.sensitivity_horizon, 1.0 / tactical.camera.rate_hz);
  // ξ² grows by ε²|ω|²T: 0.002 of 10 rad/s over T.
  const FilterConfig m = cfg.in_motion(Vec3(0.0, 10.0, 0.0), Vec3(3.0, 0.0, 0.0), 0.004, false);
  EXPECT_NEAR(m.gyro_noise * m.gyro_noise,
              cfg.gyro_noise * cfg.gyro_noise + 0.002 * 0.002 * 100.0 * cfg.sensitivity_horizon, 1e-15);
  EXPECT_DOUBLE_EQ(m.accel_noise, cfg.accel_noise);  // ε_a = 0
  // A shock sample: its whole reading doubted over its own interval, ξa² + |a|²Δt.
  const FilterConfig k = cfg.in_motion(Vec3::Zero(), Vec3(3.0, 0.0, 4.0), 0.004, true);
  EXPECT_NEAR(k.accel_noise * k.accel_noise, cfg.accel_noise * cfg.accel_noise + 25.0 * 0.004, 1e-15);
  EXPECT_DOUBLE_EQ(k.gyro_noise, cfg.gyro_noise);
  expect_rejected(with([](json& j) { j["imu"]["gyro_sensitivity_error"] = 0.5; }),
                  {"'imu.gyro_sensitivity_error'", "0.5 is outside the plausible range [0, 0.2]"});
  expect_rejected(with([](json& j) { j["imu"]["accel_sensitivity_error"] = -0.01; }),
                  {"'imu.accel_sensitivity_error'", "outside the plausible range"});
}

TEST(RigRanges, BiasSigmasAreOptionalAndRoundTrip) {
  // Absent: the consumer-MEMS defaults (30 mg, 1 °/s), not written back.
  const Rig plain = Rig::from_json(spec());
  EXPECT_DOUBLE_EQ(plain.imu.accel_bias_sigma, ImuSpec{}.accel_bias_sigma);
  EXPECT_DOUBLE_EQ(plain.imu.gyro_bias_sigma, ImuSpec{}.gyro_bias_sigma);
  EXPECT_FALSE(plain.to_json()["imu"].contains("accel_bias_sigma"));
  EXPECT_FALSE(plain.to_json()["imu"].contains("gyro_bias_sigma"));
  const Rig cheap = Rig::from_json(with([](json& j) {
    j["imu"]["accel_bias_sigma"] = 1.2;
    j["imu"]["gyro_bias_sigma"] = 0.05;
  }));
  EXPECT_DOUBLE_EQ(cheap.imu.accel_bias_sigma, 1.2);
  EXPECT_DOUBLE_EQ(Rig::from_json(cheap.to_json()).imu.accel_bias_sigma, 1.2);
  EXPECT_DOUBLE_EQ(Rig::from_json(cheap.to_json()).imu.gyro_bias_sigma, 0.05);
  expect_rejected(with([](json& j) { j["imu"]["accel_bias_sigma"] = 0.0; }),
                  {"'imu.accel_bias_sigma'", "a zero prior would fix the bias at 0"});
  expect_rejected(with([](json& j) { j["imu"]["gyro_bias_sigma"] = 2.0; }),
                  {"'imu.gyro_bias_sigma'", "outside the plausible range"});
}

TEST(RigRanges, GyroAndAccelRangeAreOptionalAndRoundTrip) {
  // Absent: the int16 default, and a rewrite does not add them.
  const Rig plain = Rig::from_json(spec());
  EXPECT_DOUBLE_EQ(plain.imu.gyro_range, 32767.0);
  EXPECT_DOUBLE_EQ(plain.imu.accel_range, 32767.0);
  EXPECT_FALSE(plain.to_json()["imu"].contains("gyro_range"));
  EXPECT_FALSE(plain.to_json()["imu"].contains("accel_range"));

  // The ADIS16355's 14 bits; 8191.0 reads like 8191.
  Rig adis = Rig::from_json(with([](json& j) {
    j["imu"]["gyro_range"] = 8191;
    j["imu"]["accel_range"] = 8191.0;
  }));
  EXPECT_DOUBLE_EQ(adis.imu.gyro_range, 8191.0);
  EXPECT_DOUBLE_EQ(adis.imu.accel_range, 8191.0);
  const std::string path = temp_path("ranges.json");
  adis.save(path);
  const Rig back = Rig::load(path);
  EXPECT_DOUBLE_EQ(back.imu.gyro_range, 8191.0);
  EXPECT_DOUBLE_EQ(back.imu.accel_range, 8191.0);
  EXPECT_TRUE(back.document["imu"]["gyro_range"].is_number_integer());

  // Set in memory: written; set back to the default after a file had it: the
  // file's value does not linger.
  Rig mem = plain;
  mem.imu.accel_range = 2047.0;
  EXPECT_EQ(mem.to_json()["imu"]["accel_range"], 2047);
  EXPECT_FALSE(mem.to_json()["imu"].contains("gyro_range"));
  EXPECT_DOUBLE_EQ(Rig::from_json(mem.to_json()).imu.accel_range, 2047.0);
  Rig reset = back;
  reset.imu.gyro_range = 32767.0;
  EXPECT_DOUBLE_EQ(Rig::from_json(reset.to_json()).imu.gyro_range, 32767.0);
  std::remove(path.c_str());

  expect_rejected(with([](json& j) { j["imu"]["gyro_range"] = 0; }), {"'imu.gyro_range'", "zero: must be positive, in [1, 32767] counts"});
  expect_rejected(with([](json& j) { j["imu"]["accel_range"] = 32768; }), {"'imu.accel_range'", "32768 is outside the plausible range [1, 32767] counts"});
  expect_rejected(with([](json& j) { j["imu"]["gyro_range"] = 8191.5; }), {"'imu.gyro_range'", "must be an integer, got 8191.5"});
  expect_rejected(with([](json& j) { j["imu"]["gyro_range"] = "8191"; }), {"'imu.gyro_range'", "must be a number"});
  expect_rejected(with([](json& j) { j["imu"]["accel_range"] = -8191; }), {"'imu.accel_range'", "negative"});
  // validate() catches an in-memory value that no file may carry.
  Rig bad = plain;
  bad.imu.gyro_range = 100.25;
  EXPECT_THROW(bad.validate(), RigError);
}
}  // namespace test_rig
