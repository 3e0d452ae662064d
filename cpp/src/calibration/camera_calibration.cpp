// Camera and stereo calibration through OpenCV (calibration/camera_calibration.hpp),
// compiled here once.
#include "oitrack/calibration/camera_calibration.hpp"

#include <algorithm>
#include <cctype>
#include <cfloat>
#include <cmath>
#include <map>
#include <utility>

namespace oitrack {

const std::vector<std::pair<std::string, int>>& calibration_flag_table() {
  static const std::vector<std::pair<std::string, int>> t = {
      {"USE_INTRINSIC_GUESS", cv::CALIB_USE_INTRINSIC_GUESS},
      {"FIX_ASPECT_RATIO", cv::CALIB_FIX_ASPECT_RATIO},
      {"FIX_PRINCIPAL_POINT", cv::CALIB_FIX_PRINCIPAL_POINT},
      {"ZERO_TANGENT_DIST", cv::CALIB_ZERO_TANGENT_DIST},
      {"FIX_FOCAL_LENGTH", cv::CALIB_FIX_FOCAL_LENGTH},
      {"FIX_K1", cv::CALIB_FIX_K1},
      {"FIX_K2", cv::CALIB_FIX_K2},
      {"FIX_K3", cv::CALIB_FIX_K3},
      {"FIX_K4", cv::CALIB_FIX_K4},
      {"FIX_K5", cv::CALIB_FIX_K5},
      {"FIX_K6", cv::CALIB_FIX_K6},
      {"RATIONAL_MODEL", cv::CALIB_RATIONAL_MODEL},
      {"THIN_PRISM_MODEL", cv::CALIB_THIN_PRISM_MODEL},
      {"FIX_S1_S2_S3_S4", cv::CALIB_FIX_S1_S2_S3_S4},
      {"TILTED_MODEL", cv::CALIB_TILTED_MODEL},
      {"FIX_TAUX_TAUY", cv::CALIB_FIX_TAUX_TAUY},
      {"FIX_INTRINSIC", cv::CALIB_FIX_INTRINSIC},
      {"SAME_FOCAL_LENGTH", cv::CALIB_SAME_FOCAL_LENGTH},
  };
  return t;
}

std::vector<std::string> calibration_flag_names(int flags) {
  std::vector<std::string> out;
  for (const auto& [name, bit] : calibration_flag_table())
    if (flags & bit) out.push_back(name);
  return out;
}

cv::Mat camera_matrix_cv(const Camera& c) {
  return (cv::Mat_<double>(3, 3) << c.fx, 0.0, c.cx, 0.0, c.fy, c.cy, 0.0, 0.0, 1.0);
}

cv::Mat dist_coeffs_cv(const Camera& c) {
  const int n = std::max(5, c.n_dist);
  cv::Mat d(1, n, CV_64F);
  for (int i = 0; i < n; ++i) d.at<double>(0, i) = c.dist[i];
  return d;
}

Camera camera_from_cv(const cv::Mat& K, const cv::Mat& D, cv::Size size, const std::string& name) {
  cv::Mat k, d;
  K.convertTo(k, CV_64F);
  D.convertTo(d, CV_64F);
  Camera c(k.at<double>(0, 0), k.at<double>(1, 1), k.at<double>(0, 2), k.at<double>(1, 2), size.width, size.height);
  c.name = name;
  const int total = static_cast<int>(d.total());
  // The rig file takes 0, 4, 5, 8, 12 or 14 coefficients.
  int n = 14;
  for (int valid : {0, 4, 5, 8, 12, 14})
    if (valid >= total) {
      n = valid;
      break;
    }
  double coeffs[14] = {0};
  for (int i = 0; i < std::min(total, 14); ++i) coeffs[i] = d.at<double>(static_cast<int>(i));
  c.set_distortion(coeffs, n);
  return c;
}

Mat3 mat3_from_cv(const cv::Mat& m) {
  cv::Mat d;
  m.convertTo(d, CV_64F);
  Mat3 out;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) out(r, c) = d.at<double>(r, c);
  return out;
}

Extrinsic extrinsic_from_cv(const cv::Mat& rvec_or_R, const cv::Mat& t) {
  cv::Mat R;
  if (rvec_or_R.total() == 3)
    cv::Rodrigues(rvec_or_R, R);
  else
    R = rvec_or_R;
  cv::Mat tt;
  t.convertTo(tt, CV_64F);
  Extrinsic e;
  e.R = mat3_from_cv(R);
  for (int i = 0; i < 3; ++i) e.T[i] = tt.at<double>(i);
  return e;
}

namespace detail {

std::string calib_join_rejections(const std::vector<Rejection>& r, std::size_t max_items) {
  std::string s;
  for (std::size_t i = 0; i < r.size() && i < max_items; ++i) s += (i ? "; " : "") + r[i].view + ": " + r[i].reason;
  if (r.size() > max_items) s += "; and " + std::to_string(r.size() - max_items) + " more";
  return s;
}

bool calib_finite(const Camera& c) {
  return std::isfinite(c.fx) && std::isfinite(c.fy) && std::isfinite(c.cx) && std::isfinite(c.cy) && c.fx > 0.0 &&
         c.fy > 0.0 && c.dist.allFinite();
}

}  // namespace detail

MonoCalibration calibrate_camera_views(const std::vector<std::vector<cv::Point3f>>& object,
                                       const std::vector<std::vector<cv::Point2f>>& image,
                                       const std::vector<std::string>& labels, cv::Size size,
                                       const CalibrationOptions& opt) {
  if (object.size() != image.size() || labels.size() != image.size())
    throw Error("calibration: object points, image points and labels differ in number of views");
  if (static_cast<int>(image.size()) < kMinCalibrationViews)
    throw Error("calibration needs at least " + std::to_string(kMinCalibrationViews) + " usable views, got " +
                std::to_string(image.size()) + ": add views of the target from different angles");
  if (size.width <= 0 || size.height <= 0)
    throw Error("calibration: image size must be positive, got " + std::to_string(size.width) + "x" +
                std::to_string(size.height));
  for (std::size_t v = 0; v < image.size(); ++v)
    if (image[v].size() != object[v].size() || image[v].size() < 4)
      throw Error("calibration: view " + labels[v] + " has " + std::to_string(image[v].size()) +
                  " image points for " + std::to_string(object[v].size()) + " target points (need matching lists of at least 4)");
  cv::Mat K, D, std_in, std_ex, per_view;
  std::vector<cv::Mat> rvecs, tvecs;
  double rms = 0.0;
  try {
    rms = cv::calibrateCamera(object, image, size, K, D, rvecs, tvecs, std_in, std_ex, per_view, opt.flags, opt.criteria);
  } catch (const cv::Exception& e) {
    throw Error(std::string("calibration failed in OpenCV (degenerate views? check that the target is planar and seen "
                            "from varied angles): ") + e.what());
  }
  MonoCalibration out;
  out.camera = camera_from_cv(K, D, size, opt.name);
  if (!std::isfinite(rms) || !detail::calib_finite(out.camera))
    throw Error("calibration did not converge (non-finite result): the views are degenerate; add views at varied angles");
  out.rms = rms;
  out.flags = opt.flags;
  per_view.convertTo(per_view, CV_64F);
  for (std::size_t v = 0; v < image.size(); ++v) {
    out.per_view.push_back({labels[v], per_view.at<double>(static_cast<int>(v))});
    out.poses.push_back(extrinsic_from_cv(rvecs[v], tvecs[v]));
  }
  std_in.convertTo(std_in, CV_64F);
  const int n_std = std::min(static_cast<int>(std_in.total()), 4 + out.camera.n_dist);
  for (int i = 0; i < n_std; ++i) out.intrinsic_std.push_back(std_in.at<double>(i));
  return out;
}

MonoCalibration calibrate_mono_detections(const std::vector<BoardDetection>& det, const Chessboard& board,
                                          const CalibrationOptions& opt) {
  if (det.empty()) throw Error("no images given: pass the calibration images of one camera");
  std::vector<std::vector<cv::Point3f>> obj;
  std::vector<std::vector<cv::Point2f>> img;
  std::vector<std::string> labels;
  std::vector<Rejection> rejected;
  const std::vector<cv::Point3f> pts = board.object_points();
  for (const BoardDetection& d : det) {
    if (!d.found) {
      rejected.push_back({d.image, d.reason.empty() ? "chessboard not found" : d.reason});
      continue;
    }
    obj.push_back(pts);
    img.push_back(d.corners);
    labels.push_back(d.image);
  }
  if (img.empty())
    throw Error("no chessboard " + board.str() + " (inner corners) found in any of the " + std::to_string(det.size()) +
                " images: check --board (count the inner corners, columns x rows) and that the whole board is in view");
  if (static_cast<int>(img.size()) < kMinCalibrationViews)
    throw Error("only " + std::to_string(img.size()) + " of " + std::to_string(det.size()) + " images show the chessboard " +
                board.str() + "; need at least " + std::to_string(kMinCalibrationViews) +
                " views: add images of the whole board from different angles (left out: " +
                detail::calib_join_rejections(rejected) + ")");
  MonoCalibration out = calibrate_camera_views(obj, img, labels, det.front().size, opt);
  out.rejected = std::move(rejected);
  return out;
}

MonoCalibration calibrate_mono_images(const std::vector<std::string>& paths, const Chessboard& board,
                                      const CalibrationOptions& opt) {
  if (paths.empty()) throw Error("no images given: pass the calibration images of one camera");
  return calibrate_mono_detections(find_chessboards(paths, board), board, opt);
}

StereoCalibration calibrate_stereo_views(const std::vector<std::vector<cv::Point3f>>& object,
                                         const std::vector<std::vector<cv::Point2f>>& image0,
                                         const std::vector<std::vector<cv::Point2f>>& image1,
                                         const std::vector<std::string>& labels0,
                                         const std::vector<std::string>& labels1, const MonoCalibration& mono0,
                                         const MonoCalibration& mono1, const StereoOptions& opt) {
  if (object.size() != image0.size() || object.size() != image1.size() || labels0.size() != object.size() ||
      labels1.size() != object.size())
    throw Error("stereo calibration: the two cameras' views differ in number");
  if (static_cast<int>(object.size()) < kMinCalibrationViews)
    throw Error("stereo calibration needs at least " + std::to_string(kMinCalibrationViews) +
                " views seen by both cameras, got " + std::to_string(object.size()) +
                ": add views where the whole target is in both images");
  for (std::size_t v = 0; v < object.size(); ++v)
    if (image0[v].size() != object[v].size() || image1[v].size() != object[v].size() || object[v].size() < 4)
      throw Error("stereo calibration: view " + labels0[v] + " needs the same at least 4 target points in both cameras");

  cv::Mat K0 = camera_matrix_cv(mono0.camera), D0 = dist_coeffs_cv(mono0.camera);
  cv::Mat K1 = camera_matrix_cv(mono1.camera), D1 = dist_coeffs_cv(mono1.camera);
  int flags = cv::CALIB_FIX_INTRINSIC;
  if (opt.refine) {
    // Keep the model and constraints of the mono step; start from its values.
    const int keep = cv::CALIB_FIX_ASPECT_RATIO | cv::CALIB_FIX_PRINCIPAL_POINT | cv::CALIB_ZERO_TANGENT_DIST |
                     cv::CALIB_FIX_FOCAL_LENGTH | cv::CALIB_FIX_K1 | cv::CALIB_FIX_K2 | cv::CALIB_FIX_K3 |
                     cv::CALIB_FIX_K4 | cv::CALIB_FIX_K5 | cv::CALIB_FIX_K6 | cv::CALIB_RATIONAL_MODEL |
                     cv::CALIB_THIN_PRISM_MODEL | cv::CALIB_FIX_S1_S2_S3_S4 | cv::CALIB_TILTED_MODEL |
                     cv::CALIB_FIX_TAUX_TAUY;
    flags = cv::CALIB_USE_INTRINSIC_GUESS | (opt.mono.flags & keep);
  } else {
    // The richer distortion models must be named for OpenCV to use all the coefficients.
    flags |= opt.mono.flags & (cv::CALIB_RATIONAL_MODEL | cv::CALIB_THIN_PRISM_MODEL | cv::CALIB_TILTED_MODEL);
  }
  cv::Mat R, T, E, F, per_view;
  double rms = 0.0;
  try {
    rms = cv::stereoCalibrate(object, image0, image1, K0, D0, K1, D1,
                              cv::Size(mono0.camera.width, mono0.camera.height), R, T, E, F, per_view, flags,
                              opt.criteria);
  } catch (const cv::Exception& e) {
    throw Error(std::string("stereo calibration failed in OpenCV (degenerate views?): ") + e.what());
  }
  StereoCalibration out;
  out.mono0 = mono0;
  out.mono1 = mono1;
  out.cam0 = camera_from_cv(K0, D0, cv::Size(mono0.camera.width, mono0.camera.height), opt.name0);
  out.cam1 = camera_from_cv(K1, D1, cv::Size(mono1.camera.width, mono1.camera.height), opt.name1);
  // Keep the coefficient count of the mono step (dist_coeffs_cv pads to 5).
  for (Camera* c : {&out.cam0, &out.cam1}) {
    const int n = (c == &out.cam0 ? mono0 : mono1).camera.n_dist;
    const Dist d = c->dist;
    c->set_distortion(d.data(), n);
  }
  out.mono0.camera.name = opt.name0;
  out.mono1.camera.name = opt.name1;
  out.extrinsic = extrinsic_from_cv(R, T);
  out.E = mat3_from_cv(E);
  out.F = mat3_from_cv(F);
  out.rms = rms;
  out.flags = flags;
  if (!std::isfinite(rms) || !out.extrinsic.R.allFinite() || !out.extrinsic.T.allFinite() ||
      !detail::calib_finite(out.cam0) || !detail::calib_finite(out.cam1))
    throw Error("stereo calibration did not converge (non-finite result): add views at varied angles");
  if (out.baseline() < 1e-9)
    throw Error("stereo calibration gave a zero baseline: the two cameras' views are the same (same images for both?)");
  per_view.convertTo(per_view, CV_64F);
  for (std::size_t v = 0; v < object.size(); ++v)
    out.per_view.push_back({labels0[v], labels1[v], per_view.at<double>(static_cast<int>(v), 0),
                            per_view.at<double>(static_cast<int>(v), 1)});
  return out;
}

namespace detail {

std::string image_number(const std::string& path) {
  std::string stem = path.substr(path.find_last_of("/\\") == std::string::npos ? 0 : path.find_last_of("/\\") + 1);
  if (const auto dot = stem.find_last_of('.'); dot != std::string::npos && dot > 0) stem = stem.substr(0, dot);
  std::size_t end = stem.size();
  while (end > 0 && !std::isdigit(static_cast<unsigned char>(stem[end - 1]))) --end;
  std::size_t begin = end;
  while (begin > 0 && std::isdigit(static_cast<unsigned char>(stem[begin - 1]))) --begin;
  if (begin == end) return "";
  std::string digits = stem.substr(begin, end - begin);
  const auto nz = digits.find_first_not_of('0');
  return nz == std::string::npos ? "0" : digits.substr(nz);
}

bool number_less(const std::string& a, const std::string& b) {
  return a.size() != b.size() ? a.size() < b.size() : a < b;
}

}  // namespace detail

ImagePairing pair_images(std::vector<std::string> cam0, std::vector<std::string> cam1) {
  if (cam0.empty() || cam1.empty())
    throw Error(std::string("no images given for camera ") + (cam0.empty() ? "0 (--cam0)" : "1 (--cam1)"));
  for (const std::string& p : cam0)
    if (std::find(cam1.begin(), cam1.end(), p) != cam1.end())
      throw Error(p + " is given for both cameras: --cam0 and --cam1 must select different cameras' images");
  auto numbered = [](const std::vector<std::string>& v, std::map<std::string, std::string, bool (*)(const std::string&, const std::string&)>* m) {
    for (const std::string& p : v) {
      const std::string n = detail::image_number(p);
      if (n.empty() || !m->emplace(n, p).second) return false;
    }
    return true;
  };
  std::map<std::string, std::string, bool (*)(const std::string&, const std::string&)> n0(detail::number_less),
      n1(detail::number_less);
  ImagePairing out;
  if (numbered(cam0, &n0) && numbered(cam1, &n1)) {
    out.by_number = true;
    for (const auto& [n, p] : n0) {
      auto it = n1.find(n);
      if (it == n1.end())
        out.rejected.push_back({p, "no camera-1 image numbered " + n + " to pair with"});
      else
        out.pairs.emplace_back(p, it->second);
    }
    for (const auto& [n, p] : n1)
      if (!n0.count(n)) out.rejected.push_back({p, "no camera-0 image numbered " + n + " to pair with"});
    if (out.pairs.empty())
      throw Error("no image numbers match between the two cameras' images (e.g. " + cam0.front() + ", " + cam1.front() +
                  "): name each pair with the same number, e.g. right07.jpg / left07.jpg");
    return out;
  }
  if (cam0.size() != cam1.size())
    throw Error("cannot pair " + std::to_string(cam0.size()) + " camera-0 images with " + std::to_string(cam1.size()) +
                " camera-1 images: give as many of each, or number each pair alike (right07.jpg / left07.jpg)");
  std::sort(cam0.begin(), cam0.end());
  std::sort(cam1.begin(), cam1.end());
  for (std::size_t i = 0; i < cam0.size(); ++i) out.pairs.emplace_back(cam0[i], cam1[i]);
  return out;
}

StereoCalibration calibrate_stereo_images(const std::vector<std::string>& cam0,
                                          const std::vector<std::string>& cam1, const Chessboard& board,
                                          const StereoOptions& opt) {
  board.validate();
  const ImagePairing pairing = pair_images(cam0, cam1);
  const std::vector<BoardDetection> d0 = find_chessboards(cam0, board);
  const std::vector<BoardDetection> d1 = find_chessboards(cam1, board);
  CalibrationOptions mo = opt.mono;
  mo.name = opt.name0;
  MonoCalibration m0, m1;
  try {
    m0 = calibrate_mono_detections(d0, board, mo);
  } catch (const IoError&) {
    throw;
  } catch (const Error& e) {
    throw Error(std::string("camera 0 (--cam0): ") + e.what());
  }
  mo.name = opt.name1;
  try {
    m1 = calibrate_mono_detections(d1, board, mo);
  } catch (const IoError&) {
    throw;
  } catch (const Error& e) {
    throw Error(std::string("camera 1 (--cam1): ") + e.what());
  }
  auto lookup = [](const std::vector<BoardDetection>& d, const std::string& p) -> const BoardDetection& {
    for (const BoardDetection& x : d)
      if (x.image == p) return x;
    throw Error("internal: image " + p + " not detected");
  };
  std::vector<std::vector<cv::Point3f>> obj;
  std::vector<std::vector<cv::Point2f>> i0, i1;
  std::vector<std::string> l0, l1;
  std::vector<Rejection> rejected = pairing.rejected;
  const std::vector<cv::Point3f> pts = board.object_points();
  for (const auto& [p0, p1] : pairing.pairs) {
    const BoardDetection& a = lookup(d0, p0);
    const BoardDetection& b = lookup(d1, p1);
    if (!a.found || !b.found) {
      if (!a.found) rejected.push_back({p0, "chessboard " + board.str() + " not found; pair with " + p1 + " left out"});
      if (!b.found) rejected.push_back({p1, "chessboard " + board.str() + " not found; pair with " + p0 + " left out"});
      continue;
    }
    std::vector<cv::Point2f> c0 = a.corners, c1 = b.corners;
    canonical_corner_order(board, &c0);
    canonical_corner_order(board, &c1);
    obj.push_back(pts);
    i0.push_back(std::move(c0));
    i1.push_back(std::move(c1));
    l0.push_back(p0);
    l1.push_back(p1);
  }
  if (static_cast<int>(obj.size()) < kMinCalibrationViews)
    throw Error("only " + std::to_string(obj.size()) + " image pairs show the chessboard " + board.str() +
                " in both cameras; need at least " + std::to_string(kMinCalibrationViews) +
                ": add pairs with the whole board in both images (left out: " + detail::calib_join_rejections(rejected) +
                ")");
  StereoCalibration out = calibrate_stereo_views(obj, i0, i1, l0, l1, m0, m1, opt);
  out.rejected = std::move(rejected);
  return out;
}

json camera_to_json(const Camera& c) {
  json d = json::array();
  for (int k = 0; k < c.n_dist; ++k) d.push_back(c.dist[k]);
  return json{{"name", c.name}, {"width", c.width}, {"height", c.height}, {"K", detail::mat_to_json(c.K())}, {"dist", d}};
}

json calibration_to_json(const MonoCalibration& m) {
  json pv = json::array(), rj = json::array();
  for (const ViewResidual& v : m.per_view) pv.push_back({{m.view_key, v.view}, {"rms", v.rms}});
  for (const Rejection& r : m.rejected) rj.push_back({{m.view_key, r.view}, {"reason", r.reason}});
  json sd = json::object();
  static const char* names[] = {"fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3", "k4", "k5",
                                "k6", "s1", "s2", "s3", "s4", "tau_x", "tau_y"};
  for (std::size_t i = 0; i < m.intrinsic_std.size() && i < 18; ++i) sd[names[i]] = m.intrinsic_std[i];
  return json{{"rms", m.rms},
              {"n_views", m.per_view.size()},
              {"per_view", pv},
              {"rejected", rj},
              {"flags", m.flags},
              {"flag_names", calibration_flag_names(m.flags)},
              {"std", sd},
              {"opencv", CV_VERSION}};
}

json mono_report_json(const MonoCalibration& m) {
  return json{{"camera", camera_to_json(m.camera)}, {"calibration", calibration_to_json(m)}};
}

json calibration_to_json(const StereoCalibration& s) {
  json pv = json::array(), rj = json::array();
  for (const StereoViewResidual& v : s.per_view) {
    if (s.view_key == "image")
      pv.push_back({{"cam0", v.view0}, {"cam1", v.view1}, {"rms", {v.rms0, v.rms1}}});
    else
      pv.push_back({{s.view_key, v.view0}, {"rms", {v.rms0, v.rms1}}});
  }
  for (const Rejection& r : s.rejected) rj.push_back({{s.view_key, r.view}, {"reason", r.reason}});
  json mono = json::array({calibration_to_json(s.mono0), calibration_to_json(s.mono1)});
  return json{{"rms", s.rms},
              {"n_views", s.per_view.size()},
              {"per_view", pv},
              {"rejected", rj},
              {"flags", s.flags},
              {"flag_names", calibration_flag_names(s.flags)},
              {"baseline", s.baseline()},
              {"E", detail::mat_to_json(s.E)},
              {"F", detail::mat_to_json(s.F)},
              {"mono", mono},
              {"opencv", CV_VERSION}};
}

std::vector<std::string> fill_rig_defaults(json* rig) {
  std::vector<std::string> filled;
  if (!rig->contains("markers")) {
    (*rig)["markers"] = json::array({{0.06, 0.0, 0.02}, {-0.03, 0.05, 0.02}, {-0.03, -0.05, 0.02}});
    filled.push_back("markers");
  }
  if (!rig->contains("imu")) {
    const ImuSpec s;
    (*rig)["imu"] = json{{"rate_hz", s.rate_hz},         {"gyro_scale", s.gyro_scale},
                         {"accel_scale", s.accel_scale}, {"gyro_noise", s.gyro_noise},
                         {"accel_noise", s.accel_noise}, {"gyro_bias_walk", s.gyro_bias_walk},
                         {"accel_bias_walk", s.accel_bias_walk}};
    filled.push_back("imu");
  }
  if (!rig->contains("camera")) {
    const CameraSpec s;
    (*rig)["camera"] = json{{"rate_hz", s.rate_hz}, {"pixel_noise", s.pixel_noise}};
    filled.push_back("camera");
  }
  return filled;
}

void check_stereo_rig_base(const json& base, const std::string& where) {
  if (base.is_null()) return;
  if (!base.is_object()) throw RigError(where + ": the existing rig file is not a JSON object (fix it or write to a new --out)");
  if (auto it = base.find("format"); it != base.end() && *it != "oitrack-rig/1")
    throw RigError(where + ": key 'format': the existing file is " + it->dump() + ", not an oitrack-rig/1 rig");
  if (auto it = base.find("cameras"); it != base.end() && it->is_array() && it->size() > 2)
    throw RigError(where + ": key 'cameras': the existing rig has " + std::to_string(it->size()) +
                   " cameras; stereo calibration writes a two-camera rig: write it to a new file");
}

json stereo_rig_json(const StereoCalibration& s, const json& base,
                     const std::string& where) {
  check_stereo_rig_base(base, where);
  json j = base.is_null() ? json::object() : base;
  j["format"] = "oitrack-rig/1";
  j["cameras"] = json::array({camera_to_json(s.cam0), camera_to_json(s.cam1)});
  j["stereo"] = json{{"R", detail::mat_to_json(s.extrinsic.R)}, {"T", detail::vec_to_json(s.extrinsic.T)}};
  const std::vector<std::string> filled = fill_rig_defaults(&j);
  json cal = calibration_to_json(s);
  cal["defaults"] = filled;
  j["calibration"] = cal;
  (void)Rig::from_json(j, where);
  return j;
}

}  // namespace oitrack
