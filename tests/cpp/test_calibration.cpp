// Camera and stereo calibration (calibration/{chessboard,camera_calibration,
// point_list}.hpp): OpenCV's stereo chessboard set against OpenCV's own
// reference figures (../shared/data/opencv-stereo/README.md), point lists of
// a synthetic 4-LED target against the camera that made them, and the
// messages bad input gets.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "draws.hpp"
#include "oitrack/calibration/camera_calibration.hpp"
#include "oitrack/calibration/chessboard.hpp"
#include "oitrack/calibration/gravity.hpp"
#include "oitrack/calibration/point_list.hpp"
#include "oitrack/model/rig.hpp"

namespace test_calibration {  // one namespace per test file: the files also build as one unity translation unit

namespace {

namespace fs = std::filesystem;
using namespace oitrack;

const std::string kData = std::string(OITRACK_SHARED_DATA) + "/opencv-stereo/";

std::vector<std::string> stereo_set(const std::string& side) {
  std::vector<std::string> out;
  for (int i : {1, 2, 3, 4, 5, 6, 7, 8, 9, 11, 12, 13, 14}) {
    char name[32];
    std::snprintf(name, sizeof name, "%s%02d.jpg", side.c_str(), i);
    out.push_back(kData + name);
  }
  return out;
}

// Calibrating the set takes a second or so: once per test run.
const MonoCalibration& left_mono() {
  static const MonoCalibration m = calibrate_mono_images(stereo_set("left"), Chessboard(9, 6, 1.0));
  return m;
}

const StereoCalibration& right_left_stereo() {
  static const StereoCalibration s = [] {
    StereoOptions o;
    o.name0 = "right";
    o.name1 = "left";
    return calibrate_stereo_images(stereo_set("right"), stereo_set("left"), Chessboard(9, 6, 1.0), o);
  }();
  return s;
}

/// A scratch folder under the system temp dir, removed at the end of the test.
struct TempDir {
  fs::path path;
  TempDir() {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    path = fs::temp_directory_path() /
           ("oitrack-calib-" + std::string(info->name()) + "-" + std::to_string(std::random_device{}()));
    fs::create_directories(path);
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path, ec);
  }
  std::string file(const std::string& name) const { return (path / name).string(); }
};

template <class F>
std::string error_of(F&& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "(no error)";
}

// --- chessboard images ------------------------------------------------------

TEST(CalibrationChessboard, FindsEveryBoardOfTheLeftSet) {
  const Chessboard board(9, 6, 1.0);
  const auto det = find_chessboards(stereo_set("left"), board);
  ASSERT_EQ(det.size(), 13u);
  for (const auto& d : det) {
    EXPECT_TRUE(d.found) << d.image << ": " << d.reason;
    EXPECT_EQ(d.corners.size(), 54u);
    EXPECT_EQ(d.size, cv::Size(640, 480));
  }
  const auto obj = board.object_points();
  ASSERT_EQ(obj.size(), 54u);
  EXPECT_FLOAT_EQ(obj[10].x, 1.0f);  // corner 10 = column 1, row 1
  EXPECT_FLOAT_EQ(obj[10].y, 1.0f);
}

TEST(CalibrationChessboard, ReportsABoardThatIsNotThere) {
  const cv::Mat blank(480, 640, CV_8U, cv::Scalar(128));
  const BoardDetection d = find_chessboard(blank, Chessboard(9, 6, 1.0), "blank");
  EXPECT_FALSE(d.found);
  EXPECT_NE(d.reason.find("not found"), std::string::npos) << d.reason;
  EXPECT_TRUE(d.corners.empty());
}

TEST(CalibrationChessboard, RejectsABadBoardSpec) {
  EXPECT_NE(error_of([] { Chessboard(2, 6, 1.0); }).find("inner corners"), std::string::npos);
  EXPECT_NE(error_of([] { Chessboard(9, 6, 0.0); }).find("square"), std::string::npos);
}

TEST(CalibrationChessboard, SymmetricBoardsGetOneNumbering) {
  const Chessboard b(8, 6, 1.0);
  ASSERT_TRUE(b.symmetric());
  EXPECT_FALSE(Chessboard(9, 6, 1.0).symmetric());
  std::vector<cv::Point2f> c = {{500, 400}, {300, 300}, {100, 100}};
  canonical_corner_order(b, &c);
  EXPECT_FLOAT_EQ(c.front().x, 100.0f);
}

// --- mono: OpenCV's reference figures -----------------------------------------

TEST(CalibrationMono, ReproducesOpenCVsReferenceOnTheLeftSet) {
  const MonoCalibration& m = left_mono();
  EXPECT_NEAR(m.rms, 0.196334638034, 0.01);
  const Camera& c = m.camera;
  const double k_l1 = std::abs(c.fx - 532.80992189) + std::abs(c.fy - 532.93346422) +
                      std::abs(c.cx - 342.4952186) + std::abs(c.cy - 233.8879292);
  EXPECT_LE(k_l1, 10.0) << "fx " << c.fx << " fy " << c.fy << " cx " << c.cx << " cy " << c.cy;
  const double ref[5] = {-0.281325576, 0.0291130406, 0.0012123433, -0.000140825372, 0.154865844};
  ASSERT_EQ(c.n_dist, 5);
  double d_l1 = 0.0;
  for (int i = 0; i < 5; ++i) d_l1 += std::abs(c.dist[i] - ref[i]);
  EXPECT_LE(d_l1, 0.05);
  EXPECT_EQ(c.width, 640);
  EXPECT_EQ(c.height, 480);
  EXPECT_EQ(m.per_view.size(), 13u);
  EXPECT_TRUE(m.rejected.empty());
  EXPECT_EQ(m.poses.size(), 13u);
  for (const auto& v : m.per_view) EXPECT_LT(v.rms, 0.5) << v.view;
  EXPECT_EQ(m.intrinsic_std.size(), 9u);
}

TEST(CalibrationMono, ReportHasTheCameraAndTheFigures) {
  const json j = mono_report_json(left_mono());
  EXPECT_EQ(j["camera"]["width"], 640);
  EXPECT_EQ(j["camera"]["K"][2][2], 1.0);
  EXPECT_EQ(j["camera"]["dist"].size(), 5u);
  EXPECT_EQ(j["calibration"]["per_view"].size(), 13u);
  EXPECT_TRUE(j["calibration"]["per_view"][0].contains("image"));
  EXPECT_EQ(j["calibration"]["flags"], 0);
  EXPECT_TRUE(j["calibration"]["rejected"].empty());
}

TEST(CalibrationMono, ImagesWithoutTheBoardAreRejectedWithTheReason) {
  TempDir tmp;
  const std::string blank = tmp.file("blank.png");
  cv::imwrite(blank, cv::Mat(480, 640, CV_8U, cv::Scalar(200)));
  auto imgs = stereo_set("left");
  imgs.resize(4);
  imgs.push_back(blank);
  const MonoCalibration m = calibrate_mono_images(imgs, Chessboard(9, 6, 1.0));
  EXPECT_EQ(m.per_view.size(), 4u);
  ASSERT_EQ(m.rejected.size(), 1u);
  EXPECT_EQ(m.rejected[0].view, blank);
  EXPECT_NE(m.rejected[0].reason.find("not found"), std::string::npos);
}

TEST(CalibrationMono, BadImagesSayWhatToFix) {
  TempDir tmp;
  const Chessboard board(9, 6, 1.0);
  // No images at all.
  EXPECT_NE(error_of([&] { calibrate_mono_images({}, board); }).find("no images"), std::string::npos);
  // Too few views.
  auto two = stereo_set("left");
  two.resize(2);
  EXPECT_NE(error_of([&] { calibrate_mono_images(two, board); }).find("at least 3"), std::string::npos);
  // The board is in none of them (wrong --board).
  auto three = stereo_set("left");
  three.resize(3);
  const std::string none = error_of([&] { calibrate_mono_images(three, Chessboard(7, 4, 1.0)); });
  EXPECT_NE(none.find("no chessboard 7x4"), std::string::npos) << none;
  EXPECT_NE(none.find("--board"), std::string::npos) << none;
  // Mixed image sizes.
  const std::string small = tmp.file("small.png");
  cv::Mat img = cv::imread(three[0], cv::IMREAD_GRAYSCALE), half;
  cv::resize(img, half, cv::Size(320, 240));
  cv::imwrite(small, half);
  auto mixed = three;
  mixed.push_back(small);
  const std::string sz = error_of([&] { calibrate_mono_images(mixed, board); });
  EXPECT_NE(sz.find("320x240"), std::string::npos) << sz;
  EXPECT_NE(sz.find("same size"), std::string::npos) << sz;
  // An unreadable image and a missing one: IoError naming the file.
  const std::string junk = tmp.file("junk.jpg");
  std::ofstream(junk) << "not a jpeg";
  auto bad = three;
  bad.push_back(junk);
  EXPECT_THROW(calibrate_mono_images(bad, board), IoError);
  EXPECT_NE(error_of([&] { calibrate_mono_images(bad, board); }).find("junk.jpg"), std::string::npos);
  EXPECT_THROW(calibrate_mono_images({tmp.file("missing.jpg")}, board), IoError);
}

// --- stereo --------------------------------------------------------------------

TEST(CalibrationStereo, RightAsCameraZeroGivesTheKnownBaseline) {
  const StereoCalibration& s = right_left_stereo();
  EXPECT_LT(s.rms, 0.5);
  EXPECT_NEAR(s.baseline(), 3.34, 0.05);
  // X_left = R·X_right + T: the left camera's centre in the right camera's frame.
  const Vec3 left_centre = s.extrinsic.centre();
  EXPECT_LT(left_centre.x(), 0.0);
  EXPECT_GT(std::abs(left_centre.x()), 0.9 * s.baseline());  // mostly a horizontal baseline
  EXPECT_NEAR(s.extrinsic.R.determinant(), 1.0, 1e-9);
  EXPECT_EQ(s.flags, cv::CALIB_FIX_INTRINSIC);
  EXPECT_EQ(s.per_view.size(), 13u);
  EXPECT_EQ(s.cam0.name, "right");
  EXPECT_EQ(s.cam1.name, "left");
  // Fixed intrinsics: the stereo cameras are the mono ones.
  EXPECT_DOUBLE_EQ(s.cam0.fx, s.mono0.camera.fx);
  EXPECT_DOUBLE_EQ(s.cam1.dist[0], s.mono1.camera.dist[0]);
  // Camera 1's mono calibration is the left set's.
  EXPECT_NEAR(s.mono1.camera.fx, left_mono().camera.fx, 1e-6);
  // E = [T]× R.
  const Mat3 E = skew(s.extrinsic.T) * s.extrinsic.R;
  EXPECT_LT((E / E.norm() - s.E / s.E.norm()).cwiseAbs().maxCoeff(), 1e-6);
}

TEST(CalibrationStereo, WritesARigThatValidates) {
  const StereoCalibration& s = right_left_stereo();
  const json j = stereo_rig_json(s);
  const Rig rig = Rig::from_json(j);
  EXPECT_EQ(rig.n_cameras(), 2);
  EXPECT_EQ(rig.cameras[0].name, "right");
  EXPECT_NEAR((rig.extrinsics[1].T - s.extrinsic.T).norm(), 0.0, 1e-12);
  EXPECT_EQ(j["calibration"]["defaults"], json({"markers", "imu", "camera"}));
  EXPECT_NEAR(j["calibration"]["baseline"].get<double>(), s.baseline(), 1e-12);
  EXPECT_EQ(j["calibration"]["mono"].size(), 2u);

  // Updating keeps the other keys, replaces cameras / stereo / calibration.
  json base = j;
  base["markers"] = {{0.1, 0.0, 0.0}, {0.0, 0.1, 0.0}, {0.0, 0.0, 0.1}};
  base["gravity"] = {0.0, 9.81, 0.0};
  base["notes"] = "kept";
  base["cameras"][0]["K"][0][0] = 1.0;
  const json u = stereo_rig_json(s, base);
  EXPECT_EQ(u["notes"], "kept");
  EXPECT_EQ(u["markers"], base["markers"]);
  EXPECT_EQ(u["gravity"], base["gravity"]);
  EXPECT_DOUBLE_EQ(u["cameras"][0]["K"][0][0].get<double>(), s.cam0.fx);
  EXPECT_TRUE(u["calibration"]["defaults"].empty());

  json three = j;
  three["cameras"].push_back(j["cameras"][0]);
  EXPECT_THROW(stereo_rig_json(s, three), RigError);
  json broken = j;
  broken["imu"].erase("gyro_noise");
  EXPECT_NE(error_of([&] { stereo_rig_json(s, broken); }).find("imu.gyro_noise"), std::string::npos);
}

TEST(CalibrationStereo, PairsImagesByNumberOrByOrder) {
  const auto p = pair_images({"r/right02.jpg", "r/right01.jpg", "r/right10.jpg"}, {"l/left01.jpg", "l/left2.jpg", "l/left03.jpg"});
  EXPECT_TRUE(p.by_number);
  ASSERT_EQ(p.pairs.size(), 2u);
  EXPECT_EQ(p.pairs[0], std::make_pair(std::string("r/right01.jpg"), std::string("l/left01.jpg")));
  EXPECT_EQ(p.pairs[1], std::make_pair(std::string("r/right02.jpg"), std::string("l/left2.jpg")));
  ASSERT_EQ(p.rejected.size(), 2u);
  EXPECT_EQ(p.rejected[0].view, "r/right10.jpg");
  EXPECT_EQ(p.rejected[1].view, "l/left03.jpg");

  const auto q = pair_images({"b_cam.png", "a_cam.png"}, {"y.png", "x.png"});
  EXPECT_FALSE(q.by_number);
  EXPECT_EQ(q.pairs[0], std::make_pair(std::string("a_cam.png"), std::string("x.png")));

  EXPECT_NE(error_of([] { pair_images({"a.png", "b.png"}, {"x.png"}); }).find("as many"), std::string::npos);
  EXPECT_NE(error_of([] { pair_images({"a1.png"}, {"a1.png"}); }).find("both cameras"), std::string::npos);
  EXPECT_NE(error_of([] { pair_images({}, {"a1.png"}); }).find("--cam0"), std::string::npos);
}

TEST(CalibrationStereo, PairsMissingABoardAreRejected) {
  TempDir tmp;
  const std::string blank = tmp.file("left99.png");
  cv::imwrite(blank, cv::Mat(480, 640, CV_8U, cv::Scalar(90)));
  const std::string blank_r = tmp.file("right99.png");
  cv::imwrite(blank_r, cv::Mat(480, 640, CV_8U, cv::Scalar(90)));
  auto r = stereo_set("right"), l = stereo_set("left");
  r.resize(4);
  l.resize(5);  // left05 has no partner
  r.push_back(tmp.file("right98.png"));
  cv::imwrite(r.back(), cv::imread(stereo_set("right")[5], cv::IMREAD_GRAYSCALE));  // a board; left98 missing
  l.push_back(blank);
  r.push_back(blank_r);
  const StereoCalibration s = calibrate_stereo_images(r, l, Chessboard(9, 6, 1.0));
  EXPECT_EQ(s.per_view.size(), 4u);
  // left05 (no partner), right98 (no partner), left99 and right99 (no board).
  ASSERT_EQ(s.rejected.size(), 4u);
  std::string all;
  for (const auto& x : s.rejected) all += x.view + ": " + x.reason + "\n";
  EXPECT_NE(all.find("left05.jpg: no camera-0 image numbered 5"), std::string::npos) << all;
  EXPECT_NE(all.find("left99.png: chessboard 9x6 not found"), std::string::npos) << all;
  EXPECT_NE(all.find("right99.png: chessboard 9x6 not found"), std::string::npos) << all;
  EXPECT_NE(all.find("right98.png: no camera-1 image numbered 98"), std::string::npos) << all;
  EXPECT_EQ(s.mono0.rejected.size(), 1u);  // right99
  EXPECT_EQ(s.mono1.per_view.size(), 5u);  // left01-05 all usable alone
}

// --- point lists: synthetic 4-LED target -----------------------------------------

// The paper's sensors: Wiimote cameras, 1024×768 blob coordinates.
Camera wiimote(double fx, double fy, double cx, double cy, double k1, double k2) {
  Camera c(fx, fy, cx, cy, 1024, 768);
  const double d[5] = {k1, k2, 0.0, 0.0, 0.0};
  c.set_distortion(d, 5);
  return c;
}

const std::vector<Vec3> kLeds = {{0.0, 0.0, 0.0}, {0.20, 0.0, 0.0}, {0.17, 0.13, 0.0}, {0.02, 0.15, 0.0}};

Mat3 rot(double ax, double ay, double az) {
  return (Eigen::AngleAxisd(az, Vec3::UnitZ()) * Eigen::AngleAxisd(ay, Vec3::UnitY()) *
          Eigen::AngleAxisd(ax, Vec3::UnitX()))
      .toRotationMatrix();
}

/// Placements of the target (X_cam0 = R·X_target + t) spread over camera 0's
/// image at 0.7–1.5 m, tilted up to ±40°.
std::vector<Extrinsic> placements(const Camera& cam, int n, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::vector<Extrinsic> out;
  Vec3 centroid = Vec3::Zero();
  for (const Vec3& p : kLeds) centroid += p / 4.0;
  while (static_cast<int>(out.size()) < n) {
    Extrinsic e;
    const Vec3 a = fixtures::draws<3>(u, rng);
    e.R = rot(0.7 * (a[0] - 0.5) * 2.0, 0.7 * (a[1] - 0.5) * 2.0, 3.1 * (a[2] - 0.5));
    const double px = 150.0 + 724.0 * u(rng), py = 120.0 + 528.0 * u(rng), z = 0.7 + 0.8 * u(rng);
    e.T = z * Vec3((px - cam.cx) / cam.fx, (py - cam.cy) / cam.fy, 1.0) - e.R * centroid;
    bool ok = true;
    for (const Vec3& p : kLeds) {
      Vec2 q;
      ok = ok && cam.project(e.apply(p), &q) && cam.in_image(q);
    }
    if (ok) out.push_back(e);
  }
  return out;
}

std::string csv_row(const std::string& view, int camera, int point, const Vec2& px) {
  std::ostringstream s;
  s << std::setprecision(10) << view << "," << camera << "," << point << "," << px.x() << "," << px.y() << "\n";
  return s.str();
}

TEST(CalibrationPoints, RecoversTheIntrinsicsOfASyntheticWiimote) {
  const Camera truth = wiimote(1334.0, 1329.0, 515.3, 380.7, -0.06, 0.03);
  std::string csv = "# synthetic 4-LED target\nview,camera,point,x,y\n";
  int n = 0;
  for (const Extrinsic& e : placements(truth, 20, 7)) {
    for (int k = 0; k < 4; ++k) {
      Vec2 px;
      ASSERT_TRUE(truth.project(e.apply(kLeds[static_cast<std::size_t>(k)]), &px));
      csv += csv_row("v" + std::to_string(n), 0, k, px);
    }
    ++n;
  }
  // A view with a hidden LED is left out with the reason.
  csv += "hidden,0,0,500,400\nhidden,0,1,600,400\nhidden,0,2,600,500\n";
  const PointList pl = parse_point_csv(csv, "views.csv");
  const PlanarTarget target = make_planar_target(kLeds);
  const MonoCalibration m = calibrate_points_mono(target, pl, "", cv::Size(1024, 768));
  EXPECT_LT(m.rms, 1e-3);
  EXPECT_NEAR(m.camera.fx, truth.fx, 0.05);
  EXPECT_NEAR(m.camera.fy, truth.fy, 0.05);
  EXPECT_NEAR(m.camera.cx, truth.cx, 0.05);
  EXPECT_NEAR(m.camera.cy, truth.cy, 0.05);
  EXPECT_NEAR(m.camera.dist[0], truth.dist[0], 1e-3);
  EXPECT_EQ(m.per_view.size(), 20u);
  ASSERT_EQ(m.rejected.size(), 1u);
  EXPECT_EQ(m.rejected[0].view, "hidden");
  EXPECT_NE(m.rejected[0].reason.find("only 3 of the 4"), std::string::npos) << m.rejected[0].reason;
  const json j = mono_report_json(m);
  EXPECT_EQ(j["calibration"]["rejected"][0]["view"], "hidden");
}

TEST(CalibrationPoints, StereoRecoversTheRig) {
  const Camera c0 = wiimote(1334.0, 1334.0, 511.5, 383.5, -0.04, 0.0);
  const Camera c1 = wiimote(1310.0, 1312.0, 505.0, 390.0, -0.03, 0.01);
  Extrinsic st;  // camera 0 in camera 1
  st.R = rot(0.01, 0.12, -0.02);
  st.T = Vec3(-0.25, 0.01, 0.03);
  std::string csv = "camera,view,x,y,point,blob_size\n";  // columns in any order, extras ignored
  int used = 0;
  for (const Extrinsic& e : placements(c0, 60, 11)) {
    std::string rows;
    int seen1 = 0;
    for (int k = 0; k < 4; ++k) {
      const Vec3 X0 = e.apply(kLeds[static_cast<std::size_t>(k)]);
      Vec2 p0 = Vec2::Zero(), p1 = Vec2::Zero();
      ASSERT_TRUE(c0.project(X0, &p0));
      std::ostringstream r0;
      r0 << std::setprecision(10) << "0,f" << used << "," << p0.x() << "," << p0.y() << "," << k << ",3\n";
      rows += r0.str();
      if (c1.project(st.apply(X0), &p1) && c1.in_image(p1)) {
        std::ostringstream r1;
        r1 << std::setprecision(10) << "1,f" << used << "," << p1.x() << "," << p1.y() << "," << k << ",3\n";
        rows += r1.str();
        ++seen1;
      }
    }
    if (seen1 < 4) continue;  // keep views both cameras see whole
    csv += rows;
    if (++used == 20) break;
  }
  ASSERT_EQ(used, 20);
  const PointList pl = parse_point_csv(csv);
  StereoOptions o;
  o.name0 = "right";
  o.name1 = "left";
  const StereoCalibration s =
      calibrate_points_stereo(make_planar_target(kLeds), pl, "0", "1", cv::Size(1024, 768), cv::Size(1024, 768), o);
  EXPECT_LT(s.rms, 1e-3);
  EXPECT_NEAR(s.cam0.fx, c0.fx, 0.05);
  EXPECT_NEAR(s.cam1.fy, c1.fy, 0.05);
  EXPECT_LT((s.extrinsic.T - st.T).norm(), 1e-4);
  EXPECT_LT((s.extrinsic.R - st.R).cwiseAbs().maxCoeff(), 1e-4);
  EXPECT_EQ(s.per_view.size(), 20u);
  const Rig rig = Rig::from_json(stereo_rig_json(s));
  EXPECT_EQ(rig.cameras[1].name, "left");

  // Refining the intrinsics jointly starts from the solution and stays there.
  o.refine = true;
  const StereoCalibration r =
      calibrate_points_stereo(make_planar_target(kLeds), pl, "0", "1", cv::Size(1024, 768), cv::Size(1024, 768), o);
  EXPECT_TRUE(r.flags & cv::CALIB_USE_INTRINSIC_GUESS);
  EXPECT_NEAR(r.cam1.fx, c1.fx, 0.05);
  EXPECT_LT((r.extrinsic.T - st.T).norm(), 1e-4);
}

TEST(CalibrationPoints, TargetsMustBePlanarAndGeneral) {
  EXPECT_NE(error_of([] { make_planar_target({{0, 0, 0}, {1, 0, 0}, {0, 1, 0}}); }).find("at least 4"), std::string::npos);
  EXPECT_NE(error_of([] { make_planar_target({{0, 0, 0}, {1, 0, 0}, {2, 0, 0}, {3, 0, 0}}); }).find("one line"),
            std::string::npos);
  EXPECT_NE(error_of([] { make_planar_target({{0, 0, 0}, {0.2, 0, 0}, {0, 0.2, 0}, {0.2, 0.2, 0.05}}); }).find("not planar"),
            std::string::npos);
  EXPECT_NE(error_of([] { make_planar_target({{0, 0, 0}, {0.1, 0, 0}, {0.2, 0, 0}, {0.1, 0.2, 0}}); }).find("three of the four"),
            std::string::npos);
  EXPECT_NE(error_of([] { make_planar_target({{0, 0, 0}, {0, 0, 0}, {0.2, 0, 0}, {0.1, 0.2, 0}}); }).find("coincide"),
            std::string::npos);
  // A tilted plane is fine: it is expressed in its own frame, distances kept.
  const Mat3 R = rot(0.3, -0.5, 0.2);
  std::vector<Vec3> tilted;
  for (const Vec3& p : kLeds) tilted.push_back(R * p + Vec3(1, 2, 3));
  const PlanarTarget t = make_planar_target(tilted);
  for (const auto& p : t.plane) EXPECT_EQ(p.z, 0.0f);
  const cv::Point3f d = t.plane[2] - t.plane[0];
  EXPECT_NEAR(std::hypot(d.x, d.y), (kLeds[2] - kLeds[0]).norm(), 1e-6);
}

TEST(CalibrationPoints, ReadsTargetsInTheirFormats) {
  const auto a = parse_target("# LEDs\nx,y\n0,0\n0.2,0\n0.17,0.13\n0.02,0.15\n");
  ASSERT_EQ(a.size(), 4u);
  EXPECT_DOUBLE_EQ(a[2].x(), 0.17);
  const auto b = parse_target("point,x,y,z\n1,0.2,0,0\n0,0,0,0\n2,0.17,0.13,0\n3,0.02,0.15,0\n");
  EXPECT_DOUBLE_EQ(b[1].x(), 0.2);
  const auto c = read_target("0,0;0.2,0;0.17,0.13;0.02,0.15");
  EXPECT_DOUBLE_EQ(c[3].y(), 0.15);
  EXPECT_THROW(read_target("/nonexistent/target.csv"), IoError);
  EXPECT_NE(error_of([] { parse_target("point,x,y\n0,0,0\n2,1,1\n"); }).find("1 is missing"), std::string::npos);
  EXPECT_NE(error_of([] { parse_target("x,y\n0,zero\n"); }).find("line 2"), std::string::npos);
}

TEST(CalibrationPoints, BadPointListsSayWhatToFix) {
  const PlanarTarget target = make_planar_target(kLeds);
  const cv::Size wii(1024, 768);
  EXPECT_NE(error_of([] { parse_point_csv("view,camera,x,y\n"); }).find("'point'"), std::string::npos);
  EXPECT_NE(error_of([] { parse_point_csv("view,camera,point,x,y\n0,0,0,1.5,abc\n"); }).find("line 2"), std::string::npos);
  EXPECT_NE(error_of([] { parse_point_csv("view,camera,point,x,y\n0,0,0,1,1\n0,0,0,2,2\n"); }).find("twice"),
            std::string::npos);
  EXPECT_NE(error_of([] { parse_point_csv("view,camera,point,x,y\n0,0,-1,1,1\n"); }).find("0-based"), std::string::npos);
  EXPECT_NE(error_of([] { parse_point_csv("view,camera,point,x,y\n"); }).find("no rows"), std::string::npos);

  // Point index beyond the target; a blob outside the image.
  const PointList far = parse_point_csv("view,camera,point,x,y\n0,0,4,10,10\n");
  EXPECT_NE(error_of([&] { calibrate_points_mono(target, far, "0", wii); }).find("target has 4 points"), std::string::npos);
  const PointList out = parse_point_csv("view,camera,point,x,y\n0,0,1,1500,10\n");
  EXPECT_NE(error_of([&] { calibrate_points_mono(target, out, "0", wii); }).find("--size"), std::string::npos);

  // Too few views; collinear blobs (target edge-on).
  const Camera truth = wiimote(1334.0, 1334.0, 511.5, 383.5, 0.0, 0.0);
  std::string csv = "view,camera,point,x,y\n";
  const auto poses = placements(truth, 2, 3);
  for (std::size_t v = 0; v < poses.size(); ++v)
    for (int k = 0; k < 4; ++k) {
      Vec2 px = Vec2::Zero();
      ASSERT_TRUE(truth.project(poses[v].apply(kLeds[static_cast<std::size_t>(k)]), &px));
      csv += csv_row(std::to_string(v), 0, k, px);
    }
  csv += "edge,0,0,100,100\nedge,0,1,200,100.05\nedge,0,2,300,100\nedge,0,3,400,100.1\n";
  const std::string few = error_of([&] { calibrate_points_mono(target, parse_point_csv(csv), "0", wii); });
  EXPECT_NE(few.find("2 usable views; need at least 3"), std::string::npos) << few;
  EXPECT_NE(few.find("edge: the image points are degenerate"), std::string::npos) << few;

  // Camera selection.
  const PointList two = parse_point_csv("view,camera,point,x,y\n0,0,0,1,1\n0,1,0,1,1\n");
  EXPECT_NE(error_of([&] { calibrate_points_mono(target, two, "", wii); }).find("--camera"), std::string::npos);
  EXPECT_NE(error_of([&] { calibrate_points_mono(target, two, "7", wii); }).find("no rows for camera '7'"),
            std::string::npos);
  const StereoOptions so;
  EXPECT_NE(error_of([&] { calibrate_points_stereo(target, two, "0", "0", wii, wii, so); }).find("different"),
            std::string::npos);
}

}  // namespace
// Gravity and the accelerometer bias from rests in several poses: noiseless
// windows give both back exactly; rests that do not determine the bias are refused.
GravityEstimate rest_at(const Quat& q, const Vec3& G, const Vec3& b) {
  GravityEstimate w;
  w.q = q;
  w.mean_accel_B = b - q.conjugate() * G;  // (10) at rest
  w.imu_used = 2500;  // 10 s at 250 Hz
  w.attitude_var = 1e-8;
  return w;
}

TEST(GravityAndBias, RestsInThreePosesGiveBothBack) {
  const Rig rig;
  const Vec3 G(0.8, 9.7, -1.2), b(0.06, -0.09, 0.04);
  const Quat q0 = rotvec_to_quat(Vec3(0.3, -0.2, 0.1));
  const std::vector<GravityEstimate> w = {
      rest_at(q0, G, b), rest_at(q0, G, b),  // two windows of one rest
      rest_at(q0 * rotvec_to_quat(Vec3(0.7, 0.0, 0.0)), G, b),
      rest_at(q0 * rotvec_to_quat(Vec3(0.0, 0.7, 0.0)), G, b)};
  const GravityBiasEstimate e = estimate_gravity_and_bias(rig, w);
  EXPECT_EQ(e.poses, 3);
  EXPECT_EQ(e.windows, 4);
  EXPECT_LT((e.gravity_C - G).norm(), 1e-9);
  EXPECT_LT((e.accel_bias_B - b).norm(), 1e-9);
  EXPECT_LT(e.rms_residual, 1e-9);
  EXPECT_GT(e.accel_bias_sigma_B.minCoeff(), 0.0);
  EXPECT_GT(e.max_tilt_rad, 0.3);
  EXPECT_LT(e.max_tilt_rad, M_PI);
}

TEST(GravityAndBias, RestsThatLeaveTheBiasOpenAreRefused) {
  const Rig rig;
  const Vec3 G(0.0, 9.81, 0.0), b(0.06, -0.09, 0.04);
  const Quat q0 = Quat::Identity();
  // Two poses: fewer than three.
  EXPECT_THROW(estimate_gravity_and_bias(rig, {rest_at(q0, G, b), rest_at(rotvec_to_quat(Vec3(0.7, 0, 0)), G, b)}),
               Error);
  // Three poses turned about one axis: one direction of the bias stays open.
  const std::vector<GravityEstimate> one_axis = {rest_at(q0, G, b), rest_at(rotvec_to_quat(Vec3(0.6, 0, 0)), G, b),
                                                 rest_at(rotvec_to_quat(Vec3(-0.6, 0, 0)), G, b)};
  try {
    estimate_gravity_and_bias(rig, one_axis);
    ADD_FAILURE() << "three rests about one axis were accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("tilt"), std::string::npos) << e.what();
  }
  EXPECT_THROW(estimate_gravity_and_bias(rig, {}), Error);
}

}  // namespace test_calibration
