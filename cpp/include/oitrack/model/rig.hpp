#pragma once
// The rig file v1 (../shared/spec/rig-file.md): cameras, stereo geometry,
// sensor unit and noise figures. Loading validates everything and names the
// key at fault; saving keeps the keys this version does not know.
#include <cmath>
#include <fstream>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "oitrack/error.hpp"
#include "oitrack/model/camera.hpp"

namespace oitrack {

using json = nlohmann::json;

struct ImuSpec {
  double rate_hz = 250.0;
  double gyro_scale = 0.0012786;   // rad/s per count
  double accel_scale = 0.024732;   // m/s² per count
  double gyro_noise = 8.7e-4;      // ξω, rad/s/√Hz
  double accel_noise = 0.018;      // ξa, m/s²/√Hz
  double gyro_bias_walk = 1e-4;    // ξωb, rad/s²/√Hz
  double accel_bias_walk = 1e-3;   // ξab, m/s³/√Hz
  // Optional `imu.gyro_range` / `imu.accel_range`: the largest magnitude of a
  // raw count the sensor can report (int16: 32767; the ADIS16355's 14 bits:
  // 8191). A count at or beyond it is saturated.
  double gyro_range = 32767.0;
  double accel_range = 32767.0;
};

struct CameraSpec {
  double rate_hz = 25.0;
  double pixel_noise = 0.5;  // ξy, px
};

/// Extrinsic of camera i: X_i = R·X_0 + T (the paper's (5) for i = 1).
struct Extrinsic {
  Mat3 R = Mat3::Identity();
  Vec3 T = Vec3::Zero();
  Vec3 apply(const Vec3& x0) const { return R * x0 + T; }
  /// Camera centre in the reference frame.
  Vec3 centre() const { return -R.transpose() * T; }
};

class Rig {
 public:
  std::vector<Camera> cameras;        // camera 0 is the reference frame C
  std::vector<Extrinsic> extrinsics;  // one per camera; [0] is the identity
  std::vector<Vec3> markers;          // body frame B, metres
  ImuSpec imu;
  CameraSpec camera;
  std::optional<Vec3> gravity;  // in C; absent: estimated at rest
  json document = json::object();  // the file as read, to keep unknown keys

  int n_cameras() const { return static_cast<int>(cameras.size()); }
  int n_markers() const { return static_cast<int>(markers.size()); }

  static Rig from_json(const json& j, const std::string& where = "rig");
  static Rig from_string(const std::string& text, const std::string& where = "rig");
  static Rig load(const std::string& path);
  json to_json() const;
  void save(const std::string& path) const;
  /// Throws RigError if the in-memory rig breaks the schema.
  void validate(const std::string& where = "rig") const { (void)from_json(to_json(), where); }
};

namespace detail {

[[noreturn]] inline void rig_fail(const std::string& where, const std::string& key, const std::string& what) {
  throw RigError(where + ": key '" + key + "': " + what);
}

inline const json& rig_need(const json& j, const char* name, const std::string& where, const std::string& prefix) {
  if (!j.is_object()) rig_fail(where, prefix.empty() ? "(top level)" : prefix, "must be an object");
  auto it = j.find(name);
  const std::string key = prefix.empty() ? name : prefix + "." + name;
  if (it == j.end()) rig_fail(where, key, "missing");
  return *it;
}

inline double rig_number(const json& v, const std::string& where, const std::string& key) {
  if (!v.is_number()) rig_fail(where, key, "must be a number, got " + std::string(v.type_name()));
  const double x = v.get<double>();
  if (!std::isfinite(x)) rig_fail(where, key, "not finite");
  return x;
}

template <int R, int C>
Eigen::Matrix<double, R, C> rig_matrix(const json& v, const std::string& where, const std::string& key) {
  Eigen::Matrix<double, R, C> m;
  const std::string shape = std::to_string(R) + "x" + std::to_string(C);
  if (C == 1) {
    if (!v.is_array() || v.size() != static_cast<std::size_t>(R))
      rig_fail(where, key, "wrong shape: expected a list of " + std::to_string(R) + " numbers");
    for (int i = 0; i < R; ++i) m(i, 0) = rig_number(v[i], where, key + "[" + std::to_string(i) + "]");
    return m;
  }
  if (!v.is_array() || v.size() != static_cast<std::size_t>(R))
    rig_fail(where, key, "wrong shape: expected " + shape);
  for (int i = 0; i < R; ++i) {
    if (!v[i].is_array() || v[i].size() != static_cast<std::size_t>(C))
      rig_fail(where, key, "wrong shape: expected " + shape);
    for (int k = 0; k < C; ++k)
      m(i, k) = rig_number(v[i][k], where, key + "[" + std::to_string(i) + "][" + std::to_string(k) + "]");
  }
  return m;
}

inline double rig_nonneg(const json& obj, const char* name, const std::string& where, const std::string& prefix) {
  const double x = rig_number(rig_need(obj, name, where, prefix), where, prefix + "." + name);
  if (x < 0.0) rig_fail(where, prefix + "." + name, "negative (" + std::to_string(x) + ")");
  return x;
}

inline double rig_positive(const json& obj, const char* name, const std::string& where, const std::string& prefix) {
  const double x = rig_number(rig_need(obj, name, where, prefix), where, prefix + "." + name);
  if (!(x > 0.0)) rig_fail(where, prefix + "." + name, "must be positive (" + std::to_string(x) + ")");
  return x;
}

inline Extrinsic rig_extrinsic(const json& s, const std::string& where, const std::string& key) {
  Extrinsic e;
  e.R = rig_matrix<3, 3>(rig_need(s, "R", where, key), where, key + ".R");
  e.T = rig_matrix<3, 1>(rig_need(s, "T", where, key), where, key + ".T");
  const double orth = (e.R.transpose() * e.R - Mat3::Identity()).cwiseAbs().maxCoeff();
  if (orth > 1e-5 || e.R.determinant() < 0.0)
    rig_fail(where, key + ".R", "not a rotation (|RᵀR − I| = " + std::to_string(orth) +
                                   ", det = " + std::to_string(e.R.determinant()) + ")");
  // Re-orthonormalise what printing to JSON rounded.
  e.R = Quat(e.R).normalized().toRotationMatrix();
  return e;
}

inline json mat_to_json(const Mat3& m) {
  json a = json::array();
  for (int i = 0; i < 3; ++i) a.push_back({m(i, 0), m(i, 1), m(i, 2)});
  return a;
}
inline json vec_to_json(const Vec3& v) { return json::array({v.x(), v.y(), v.z()}); }

}  // namespace detail

inline Rig Rig::from_json(const json& j, const std::string& where) {
  using namespace detail;
  Rig rig;
  if (!j.is_object()) rig_fail(where, "(top level)", "must be a JSON object");
  const json& fmt = rig_need(j, "format", where, "");
  if (!fmt.is_string() || fmt.get<std::string>() != "oitrack-rig/1")
    rig_fail(where, "format", "must be \"oitrack-rig/1\", got " + fmt.dump());

  const json& cams = rig_need(j, "cameras", where, "");
  if (!cams.is_array()) rig_fail(where, "cameras", "must be a list");
  if (cams.size() < 2) rig_fail(where, "cameras", "needs at least 2 cameras, got " + std::to_string(cams.size()));
  if (cams.size() > 8) rig_fail(where, "cameras", "at most 8 cameras are supported");
  for (std::size_t i = 0; i < cams.size(); ++i) {
    const std::string key = "cameras[" + std::to_string(i) + "]";
    const json& c = cams[i];
    if (!c.is_object()) rig_fail(where, key, "must be an object");
    Camera cam;
    if (auto it = c.find("name"); it != c.end()) {
      if (!it->is_string()) rig_fail(where, key + ".name", "must be a string");
      cam.name = it->get<std::string>();
    } else {
      cam.name = "camera" + std::to_string(i);
    }
    for (const char* dim : {"width", "height"}) {
      const json& v = rig_need(c, dim, where, key);
      if (!v.is_number_integer() || v.get<long long>() <= 0)
        rig_fail(where, key + "." + dim, "must be a positive integer, got " + v.dump());
      (std::string(dim) == "width" ? cam.width : cam.height) = v.get<int>();
    }
    const Mat3 K = rig_matrix<3, 3>(rig_need(c, "K", where, key), where, key + ".K");
    if (K(1, 0) != 0.0 || K(2, 0) != 0.0 || K(2, 1) != 0.0 || K(2, 2) != 1.0)
      rig_fail(where, key + ".K", "must have the form [[fx,0,cx],[0,fy,cy],[0,0,1]]");
    if (K(0, 1) != 0.0) rig_fail(where, key + ".K", "skew must be 0");
    if (!(K(0, 0) > 0.0) || !(K(1, 1) > 0.0) || std::abs(K.determinant()) < 1e-12)
      rig_fail(where, key + ".K", "not invertible (fx and fy must be positive)");
    cam.fx = K(0, 0);
    cam.fy = K(1, 1);
    cam.cx = K(0, 2);
    cam.cy = K(1, 2);
    const json& d = rig_need(c, "dist", where, key);
    if (!d.is_array()) rig_fail(where, key + ".dist", "must be a list");
    const std::size_t nd = d.size();
    if (nd != 0 && nd != 4 && nd != 5 && nd != 8 && nd != 12 && nd != 14)
      rig_fail(where, key + ".dist", "needs 0, 4, 5, 8, 12 or 14 coefficients, got " + std::to_string(nd));
    double coeffs[14] = {0};
    for (std::size_t k = 0; k < nd; ++k)
      coeffs[k] = rig_number(d[k], where, key + ".dist[" + std::to_string(k) + "]");
    cam.set_distortion(coeffs, static_cast<int>(nd));
    rig.cameras.push_back(cam);
  }

  rig.extrinsics.emplace_back();
  const json& st = rig_need(j, "stereo", where, "");
  if (st.is_object()) {
    if (cams.size() != 2)
      rig_fail(where, "stereo", "must be a list of " + std::to_string(cams.size() - 1) + " entries for " +
                                    std::to_string(cams.size()) + " cameras");
    rig.extrinsics.push_back(rig_extrinsic(st, where, "stereo"));
  } else if (st.is_array()) {
    if (st.size() != cams.size() - 1)
      rig_fail(where, "stereo", "needs " + std::to_string(cams.size() - 1) + " entries (one per camera after camera 0), got " +
                                    std::to_string(st.size()));
    for (std::size_t i = 0; i < st.size(); ++i)
      rig.extrinsics.push_back(rig_extrinsic(st[i], where, "stereo[" + std::to_string(i) + "]"));
  } else {
    rig_fail(where, "stereo", "must be an object {R, T} (or a list of them for more than 2 cameras)");
  }
  for (std::size_t i = 1; i < rig.extrinsics.size(); ++i)
    if (rig.extrinsics[i].T.norm() < 1e-9)
      rig_fail(where, cams.size() == 2 ? "stereo.T" : "stereo[" + std::to_string(i - 1) + "].T",
               "zero baseline: the cameras must be apart to triangulate");

  const json& mk = rig_need(j, "markers", where, "");
  if (!mk.is_array()) rig_fail(where, "markers", "must be a list of [x, y, z]");
  if (mk.size() < 3) rig_fail(where, "markers", "needs at least 3 markers, got " + std::to_string(mk.size()));
  if (mk.size() > 16) rig_fail(where, "markers", "at most 16 markers are supported");
  for (std::size_t i = 0; i < mk.size(); ++i)
    rig.markers.push_back(rig_matrix<3, 1>(mk[i], where, "markers[" + std::to_string(i) + "]"));
  for (std::size_t a = 0; a < mk.size(); ++a)
    for (std::size_t b = a + 1; b < mk.size(); ++b)
      if ((rig.markers[a] - rig.markers[b]).norm() < 1e-4)
        rig_fail(where, "markers", "markers " + std::to_string(a) + " and " + std::to_string(b) + " coincide");
  {
    // Three or more markers on one line leave the rotation about it unobservable.
    Eigen::MatrixXd M(3, mk.size());
    for (std::size_t i = 0; i < mk.size(); ++i) M.col(i) = rig.markers[i];
    const Vec3 c = M.rowwise().mean();
    Eigen::JacobiSVD<Eigen::MatrixXd> svd(M.colwise() - c);
    if (svd.singularValues()(1) < 1e-4) rig_fail(where, "markers", "all markers lie on one line");
  }

  const json& imu = rig_need(j, "imu", where, "");
  rig.imu.rate_hz = rig_positive(imu, "rate_hz", where, "imu");
  rig.imu.gyro_scale = rig_positive(imu, "gyro_scale", where, "imu");
  rig.imu.accel_scale = rig_positive(imu, "accel_scale", where, "imu");
  rig.imu.gyro_noise = rig_nonneg(imu, "gyro_noise", where, "imu");
  rig.imu.accel_noise = rig_nonneg(imu, "accel_noise", where, "imu");
  rig.imu.gyro_bias_walk = rig_nonneg(imu, "gyro_bias_walk", where, "imu");
  rig.imu.accel_bias_walk = rig_nonneg(imu, "accel_bias_walk", where, "imu");

  const json& cam = rig_need(j, "camera", where, "");
  rig.camera.rate_hz = rig_positive(cam, "rate_hz", where, "camera");
  rig.camera.pixel_noise = rig_positive(cam, "pixel_noise", where, "camera");

  if (auto it = j.find("gravity"); it != j.end() && !it->is_null()) {
    const Vec3 g = rig_matrix<3, 1>(*it, where, "gravity");
    const double n = g.norm();
    if (n < 9.0 || n > 10.6)
      rig_fail(where, "gravity", "magnitude " + std::to_string(n) + " m/s² is not that of gravity (9.0–10.6)");
    rig.gravity = g;
  }
  rig.document = j;
  return rig;
}

inline Rig Rig::from_string(const std::string& text, const std::string& where) {
  json j;
  try {
    j = json::parse(text);
  } catch (const json::parse_error& e) {
    throw RigError(where + ": not valid JSON: " + e.what());
  }
  return from_json(j, where);
}

inline Rig Rig::load(const std::string& path) {
  std::ifstream f(path);
  if (!f) throw RigError(path + ": cannot open the rig file");
  std::stringstream ss;
  ss << f.rdbuf();
  return from_string(ss.str(), path);
}

inline json Rig::to_json() const {
  using namespace detail;
  json j = document.is_object() ? document : json::object();
  j["format"] = "oitrack-rig/1";
  // Nested unknown keys survive too: start from what the file had.
  auto old = [&](const char* key, std::size_t i) {
    const json& a = j.contains(key) ? j[key] : json();
    return (a.is_array() && i < a.size() && a[i].is_object()) ? a[i] : json::object();
  };
  auto old_obj = [&](const char* key) { return (j.contains(key) && j[key].is_object()) ? j[key] : json::object(); };
  json cams = json::array();
  for (std::size_t i = 0; i < cameras.size(); ++i) {
    const Camera& c = cameras[i];
    json cj = old("cameras", i);
    cj["name"] = c.name;
    cj["width"] = c.width;
    cj["height"] = c.height;
    cj["K"] = mat_to_json(c.K());
    json d = json::array();
    for (int k = 0; k < c.n_dist; ++k) d.push_back(c.dist[k]);
    cj["dist"] = d;
    cams.push_back(cj);
  }
  j["cameras"] = cams;
  auto ext = [](const Extrinsic& e) { return json{{"R", mat_to_json(e.R)}, {"T", vec_to_json(e.T)}}; };
  if (extrinsics.size() == 2) {
    j["stereo"] = ext(extrinsics[1]);
  } else {
    json st = json::array();
    for (std::size_t i = 1; i < extrinsics.size(); ++i) st.push_back(ext(extrinsics[i]));
    j["stereo"] = st;
  }
  json mk = json::array();
  for (const Vec3& m : markers) mk.push_back(vec_to_json(m));
  j["markers"] = mk;
  json ij = old_obj("imu");
  ij["rate_hz"] = imu.rate_hz;
  ij["gyro_scale"] = imu.gyro_scale;
  ij["accel_scale"] = imu.accel_scale;
  ij["gyro_noise"] = imu.gyro_noise;
  ij["accel_noise"] = imu.accel_noise;
  ij["gyro_bias_walk"] = imu.gyro_bias_walk;
  ij["accel_bias_walk"] = imu.accel_bias_walk;
  j["imu"] = ij;
  json kj = old_obj("camera");
  kj["rate_hz"] = camera.rate_hz;
  kj["pixel_noise"] = camera.pixel_noise;
  j["camera"] = kj;
  if (gravity)
    j["gravity"] = vec_to_json(*gravity);
  else
    j.erase("gravity");
  return j;
}

inline void Rig::save(const std::string& path) const {
  const std::string text = to_json().dump(2) + "\n";
  std::ofstream f(path);
  if (!f) throw IoError(path + ": cannot write the rig file");
  f << text;
  if (!f) throw IoError(path + ": write failed");
}

}  // namespace oitrack
