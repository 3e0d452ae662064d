// Rig file v1 (rig-file.md): a valid file loads; each kind of invalid file is
// rejected with a message naming the key and the fault; unknown keys survive.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <functional>
#include <limits>

#include "oitrack/model/rig.hpp"

using namespace oitrack;

namespace {
// The example of rig-file.md.
const char* kSpecRig = R"({
  "format": "oitrack-rig/1",
  "cameras": [
    {"name": "right", "width": 1024, "height": 768,
     "K": [[1334.0, 0.0, 511.5], [0.0, 1334.0, 383.5], [0.0, 0.0, 1.0]],
     "dist": [0.0, 0.0, 0.0, 0.0, 0.0]},
    {"name": "left", "width": 1024, "height": 768,
     "K": [[1334.0, 0.0, 511.5], [0.0, 1334.0, 383.5], [0.0, 0.0, 1.0]],
     "dist": [0.0, 0.0, 0.0, 0.0, 0.0]}
  ],
  "stereo": {"R": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "T": [0.25, 0.0, 0.0]},
  "markers": [[0.06, 0.0, 0.02], [-0.03, 0.05, 0.02], [-0.03, -0.05, 0.02]],
  "imu": {"rate_hz": 250.0,
          "gyro_scale": 0.0012786, "accel_scale": 0.024732,
          "gyro_noise": 8.7e-4, "accel_noise": 0.018,
          "gyro_bias_walk": 1e-4, "accel_bias_walk": 1e-3},
  "camera": {"rate_hz": 25.0, "pixel_noise": 0.5},
  "gravity": [0.0, 9.81, 0.0]
})";

json spec() { return json::parse(kSpecRig); }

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
  const Rig rig = Rig::from_string(kSpecRig);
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
