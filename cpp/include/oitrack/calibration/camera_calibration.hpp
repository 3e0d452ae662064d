#pragma once
// Mono and stereo camera calibration with OpenCV (Zhang's planar method, the
// model of Bouguet's toolbox the paper used [17]).
//
//  - Mono: cv::calibrateCamera on the views where the target was found; the
//    intrinsics (fx, fy, cx, cy, OpenCV distortion) go to a `Camera`.
//  - Stereo: each camera is calibrated alone first, then cv::stereoCalibrate
//    with camera 0's points as imagePoints1, so the returned R, T are camera
//    0's pose in camera 1: X₁ = R·X₀ + T — the rig file's stereo.R / stereo.T
//    and the paper's (5) (R_St, t_St). By default the intrinsics are held
//    (CALIB_FIX_INTRINSIC); `refine` lets stereoCalibrate adjust them too.
//
// Translations come out in the unit of the target's coordinates (metres when
// the square size is given in metres). Errors for bad input are
// oitrack::Error with a sentence saying what to fix.
#include <algorithm>
#include <cctype>
#include <cfloat>
#include <cmath>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include <opencv2/calib3d.hpp>

#include "oitrack/calibration/chessboard.hpp"
#include "oitrack/error.hpp"
#include "oitrack/model/camera.hpp"
#include "oitrack/model/rig.hpp"

namespace oitrack {

/// Fewer views leave Zhang's method underdetermined (two homography
/// constraints per view on four intrinsics plus distortion).
constexpr int kMinCalibrationViews = 3;

struct ViewResidual {
  std::string view;  // image path or point-list view id
  double rms = 0.0;  // reprojection RMS of this view, px
};

struct Rejection {
  std::string view;    // image path or point-list view id
  std::string reason;  // a sentence
};

struct CalibrationOptions {
  int flags = 0;  // cv::CALIB_* for calibrateCamera (0: fx, fy, cx, cy, k1 k2 p1 p2 k3 all free)
  cv::TermCriteria criteria{cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 30, DBL_EPSILON};
  std::string name = "camera";  // Camera::name of the result
};

struct MonoCalibration {
  Camera camera;
  double rms = 0.0;                   // over all used views, px (calibrateCamera's return)
  std::vector<ViewResidual> per_view; // the used views, in input order
  std::vector<Rejection> rejected;    // views left out, with the reason
  std::vector<Extrinsic> poses;       // per used view: X_camera = R·X_target + T
  std::vector<double> intrinsic_std;  // standard deviations of fx fy cx cy and the n_dist coefficients
  int flags = 0;
  std::string view_key = "image";     // JSON name of a view: "image" or "view"
};

struct StereoOptions {
  CalibrationOptions mono;  // for each camera alone (mono.name unused: see names)
  bool refine = false;      // false: CALIB_FIX_INTRINSIC; true: intrinsics refined jointly
  cv::TermCriteria criteria{cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 100, 1e-6};
  std::string name0 = "cam0", name1 = "cam1";
};

struct StereoViewResidual {
  std::string view0, view1;     // the pair (image paths, or the view id twice)
  double rms0 = 0.0, rms1 = 0.0;  // px, in camera 0 and camera 1
};

struct StereoCalibration {
  MonoCalibration mono0, mono1;  // each camera alone
  Camera cam0, cam1;             // final intrinsics (the mono ones unless refine)
  Extrinsic extrinsic;           // camera 0 in camera 1: X₁ = R·X₀ + T
  Mat3 E = Mat3::Zero(), F = Mat3::Zero();
  double rms = 0.0;              // stereoCalibrate's RMS over both cameras, px
  std::vector<StereoViewResidual> per_view;
  std::vector<Rejection> rejected;  // pairs left out of the stereo step
  int flags = 0;                 // stereoCalibrate's flags
  std::string view_key = "image";
  double baseline() const { return extrinsic.T.norm(); }
};

// --- flags ------------------------------------------------------------------

/// The cv::CALIB_* flags by their OpenCV names without the prefix.
const std::vector<std::pair<std::string, int>>& calibration_flag_table();

std::vector<std::string> calibration_flag_names(int flags);

// --- conversions ------------------------------------------------------------

cv::Mat camera_matrix_cv(const Camera& c);

/// The camera's coefficients as OpenCV wants them (at least 5; 8, 12, 14 for
/// the richer models).
cv::Mat dist_coeffs_cv(const Camera& c);

Camera camera_from_cv(const cv::Mat& K, const cv::Mat& D, cv::Size size, const std::string& name);

Mat3 mat3_from_cv(const cv::Mat& m);

Extrinsic extrinsic_from_cv(const cv::Mat& rvec_or_R, const cv::Mat& t);

// --- mono -------------------------------------------------------------------

namespace detail {
/// "view: reason; …" of the first max_items rejections (for messages).
std::string calib_join_rejections(const std::vector<Rejection>& r, std::size_t max_items = 4);
}  // namespace detail

/// calibrateCamera on views of a planar target already matched to pixels:
/// object[v][k] (target frame, z = 0) ↔ image[v][k]. `labels` names the views
/// for the report. Throws Error with fewer than kMinCalibrationViews views.
MonoCalibration calibrate_camera_views(const std::vector<std::vector<cv::Point3f>>& object,
                                       const std::vector<std::vector<cv::Point2f>>& image,
                                       const std::vector<std::string>& labels, cv::Size size,
                                       const CalibrationOptions& opt);

/// Mono calibration from chessboard images (paths). Images without the board
/// are rejected with the reason; unreadable images throw IoError; images of
/// different sizes, no board anywhere or fewer than 3 boards throw Error.
MonoCalibration calibrate_mono_detections(const std::vector<BoardDetection>& det, const Chessboard& board,
                                          const CalibrationOptions& opt);

MonoCalibration calibrate_mono_images(const std::vector<std::string>& paths, const Chessboard& board,
                                      const CalibrationOptions& opt = {});

// --- stereo -----------------------------------------------------------------

/// stereoCalibrate on views both cameras saw, given each camera's mono
/// calibration: object[v] ↔ image0[v] (camera 0) ↔ image1[v] (camera 1).
StereoCalibration calibrate_stereo_views(const std::vector<std::vector<cv::Point3f>>& object,
                                         const std::vector<std::vector<cv::Point2f>>& image0,
                                         const std::vector<std::vector<cv::Point2f>>& image1,
                                         const std::vector<std::string>& labels0,
                                         const std::vector<std::string>& labels1, const MonoCalibration& mono0,
                                         const MonoCalibration& mono1, const StereoOptions& opt);

/// Images of camera 0 and camera 1 matched into pairs.
struct ImagePairing {
  std::vector<std::pair<std::string, std::string>> pairs;
  std::vector<Rejection> rejected;  // images without a partner
  bool by_number = false;           // paired by the number in the file name (else by sorted order)
};

/// Pairs camera 0's images with camera 1's: by the number in the file names
/// (left07.jpg ↔ right07.jpg) when every name carries one and the numbers are
/// unique per camera, images without a partner being rejected; otherwise by
/// sorted order, which needs as many images for each camera.
ImagePairing pair_images(std::vector<std::string> cam0, std::vector<std::string> cam1);

/// Stereo calibration from chessboard image pairs (paths of camera 0, the
/// reference, and of camera 1). Each camera is calibrated alone on all its
/// images showing the board, then the pairs where both show it go to
/// stereoCalibrate; the others are rejected with the reason.
StereoCalibration calibrate_stereo_images(const std::vector<std::string>& cam0,
                                          const std::vector<std::string>& cam1, const Chessboard& board,
                                          const StereoOptions& opt = {});

// --- reports and the rig file ------------------------------------------------

/// {name, width, height, K, dist} as in the rig file's cameras[i].
json camera_to_json(const Camera& c);

/// The "calibration" section of a mono result: rms, per_view, rejected, flags, …
json calibration_to_json(const MonoCalibration& m);

/// {"camera": {...}, "calibration": {...}}: what `oitrack calibrate mono` writes.
json mono_report_json(const MonoCalibration& m);

/// The "calibration" section of a stereo rig.
json calibration_to_json(const StereoCalibration& s);

/// Defaults for the rig keys calibration cannot know (rig-file.md's example
/// sensor unit and the ImuSpec / CameraSpec defaults): markers, imu, camera.
/// Only keys that are missing are filled; returns their names.
std::vector<std::string> fill_rig_defaults(json* rig);

/// A rig file (rig-file.md) with `base`'s keys, its cameras / stereo /
/// calibration replaced by the result. Required keys `base` lacks (all of
/// them for a new rig: pass an empty object) get defaults (fill_rig_defaults),
/// listed under calibration.defaults. The result is validated by
/// Rig::from_json (RigError naming the key if `base` has a broken key).
/// Throws RigError if `base` cannot take a stereo result (not an object, not
/// an oitrack-rig/1 file, more than two cameras). Cheap: call it before
/// calibrating.
void check_stereo_rig_base(const json& base, const std::string& where = "rig");

json stereo_rig_json(const StereoCalibration& s, const json& base = json::object(),
                     const std::string& where = "rig");

}  // namespace oitrack
