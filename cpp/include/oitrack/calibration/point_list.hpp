#pragma once
// Calibration from point lists. The paper's cameras are Wiimote image
// sensors, which report the coordinates of up to four bright blobs rather
// than images; each was calibrated with a planar target of four LEDs [17]
// (§IV-A). Here the blob coordinates of each view of a planar target are read
// from a CSV file, matched to the target's known geometry, and calibrated
// with the same OpenCV calls as chessboard images (camera_calibration.hpp),
// giving the same outputs.
//
// Point list (CSV, UTF-8/ASCII; '#' starts a comment line; blank lines are
// skipped):
//
//   view,camera,point,x,y
//   0,0,0,412.25,300.50
//   0,0,1,618.00,297.75
//   ...
//
//   view    a placement of the target (any token without a comma: a frame
//           number, a time); in a stereo list both cameras' rows of one view
//           must be of the same placement
//   camera  which sensor saw it (any token; usually 0 and 1, camera 0 being
//           the rig's reference)
//   point   0-based index of the target point (LED) the blob is
//   x, y    the blob's pixel coordinates as the sensor reports them
//           (OpenCV convention: x right, y down, origin at the centre of the
//           top-left pixel; the Wiimote reports 0..1023 × 0..767)
// The header names the columns (any order; other columns are ignored);
// without a header the five columns are in this order. Rows of a view need
// not be adjacent; a point missing from a view is simply absent. A view
// needs at least 4 target points, not three of them on one line.
//
// Target (CSV): the planar target's points in metres, one row per point, in
// the order of the `point` index, with a header `x,y[,z]` (optionally a
// `point` column giving the index explicitly); without a header, 2 columns
// are x,y and 3 are x,y,z. Inline, "x,y;x,y;x,y;x,y" is accepted too. At
// least 4 points, no two coinciding, not all on a line, and all in one plane
// (within 1e-3 of the target's extent; a plane other than z = 0 is fine).
#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <string>
#include <tuple>
#include <vector>

#include <Eigen/Eigenvalues>
#include <Eigen/SVD>

#include "oitrack/calibration/camera_calibration.hpp"
#include "oitrack/error.hpp"

namespace oitrack {

struct PointObservation {
  std::string view;
  std::string camera;
  int point = 0;
  double x = 0.0, y = 0.0;
  int line = 0;  // 1-based line in the file, for messages
};

struct PointList {
  std::vector<PointObservation> rows;
  std::string where = "point list";

  /// Distinct camera ids, in order of first appearance.
  std::vector<std::string> cameras() const {
    std::vector<std::string> out;
    for (const auto& r : rows)
      if (std::find(out.begin(), out.end(), r.camera) == out.end()) out.push_back(r.camera);
    return out;
  }
  /// Distinct view ids, in order of first appearance.
  std::vector<std::string> views() const {
    std::vector<std::string> out;
    std::set<std::string> seen;
    for (const auto& r : rows)
      if (seen.insert(r.view).second) out.push_back(r.view);
    return out;
  }
};

/// Parses a point list (format above). Throws Error naming the line at fault.
PointList parse_point_csv(const std::string& text, const std::string& where = "point list");

PointList read_point_csv(const std::string& path);

/// Parses target coordinates (format above).
std::vector<Vec3> parse_target(const std::string& text, const std::string& where = "target");

/// A target given as a file, or inline as "x,y;x,y;…".
std::vector<Vec3> read_target(const std::string& path_or_inline);

/// The target's points in a frame where they lie on z = 0 (what
/// calibrateCamera needs without an initial guess). A target already at z = 0
/// keeps its coordinates.
struct PlanarTarget {
  std::vector<Vec3> points;        // as given
  std::vector<cv::Point3f> plane;  // in the plane frame, z = 0
  double extent = 0.0;             // largest distance between two points, m
};

PlanarTarget make_planar_target(const std::vector<Vec3>& pts, const std::string& where = "target");

namespace detail {

struct PointView {
  std::string id;
  std::map<int, Vec2> px;  // target point → pixel
};

}  // namespace detail

/// Mono calibration of one camera of a point list. `camera` empty: the list's
/// only camera (Error if it has several).
MonoCalibration calibrate_points_mono(const PlanarTarget& target, const PointList& pl, std::string camera,
                                      cv::Size size, const CalibrationOptions& opt = {});

/// Stereo calibration of cameras `cam0` (the reference) and `cam1` of a point
/// list: each alone on all its views, then stereoCalibrate on the views both
/// saw, with the target points both saw.
StereoCalibration calibrate_points_stereo(const PlanarTarget& target, const PointList& pl,
                                          const std::string& cam0, const std::string& cam1, cv::Size size0,
                                          cv::Size size1, const StereoOptions& opt = {});

}  // namespace oitrack
