// Reading, validating and writing the rig file (model/rig.hpp; the format and
// its plausible ranges are documented there).
#include "oitrack/model/rig.hpp"

#include <Eigen/SVD>

#include <sys/stat.h>
#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <utility>

#include <Eigen/Eigenvalues>

namespace oitrack {

namespace detail {

/// The shortest decimal that reads back as x (so a bound and a value just
/// past it never print alike).
std::string rig_num(double x) {
  char buf[32];
  for (int prec = 6; prec <= 17; ++prec) {
    std::snprintf(buf, sizeof buf, "%.*g", prec, x);
    if (std::strtod(buf, nullptr) == x) break;
  }
  return buf;
}

/// One line of valid UTF-8, bounded: a hostile key or value must not make the
/// message multi-line, megabytes long or undecodable (Python turns it into a
/// str).
std::string rig_one_line(const std::string& in, std::size_t max = 400) {
  const std::string s = in.size() > max ? in.substr(0, max) : in;
  std::string out;
  out.reserve(s.size() + 3);
  for (std::size_t i = 0; i < s.size();) {
    const auto b = [&](std::size_t k) { return i + k < s.size() ? static_cast<unsigned char>(s[i + k]) : 0u; };
    const unsigned c = b(0);
    if (c < 0x80) {
      out += (c < 0x20 || c == 0x7f) ? ' ' : static_cast<char>(c);
      ++i;
      continue;
    }
    // Well-formed sequences only (RFC 3629: no overlongs, surrogates or > U+10FFFF).
    const std::size_t n = (c >= 0xc2 && c <= 0xdf) ? 2 : (c >= 0xe0 && c <= 0xef) ? 3 : (c >= 0xf0 && c <= 0xf4) ? 4 : 0;
    bool ok = n != 0;
    for (std::size_t k = 1; ok && k < n; ++k) ok = (b(k) & 0xc0) == 0x80;
    if (ok && n >= 3) {
      const unsigned c1 = b(1);
      ok = !(c == 0xe0 && c1 < 0xa0) && !(c == 0xed && c1 > 0x9f) && !(c == 0xf0 && c1 < 0x90) && !(c == 0xf4 && c1 > 0x8f);
    }
    if (ok) {
      out.append(s, i, n);
      i += n;
    } else {
      out += '?';
      ++i;
    }
  }
  if (in.size() > max) out += "…";
  return out;
}

/// A JSON value for a message, cut short.
std::string rig_show(const json& v) {
  std::string s = v.dump(-1, ' ', false, json::error_handler_t::replace);
  return s.size() > 60 ? s.substr(0, 60) + "…" : s;
}

[[noreturn]] void rig_fail(const std::string& where, const std::string& key, const std::string& what) {
  throw RigError(rig_one_line(where + ": key '" + key + "': " + what));
}

std::string rig_range_text(double lo, double hi, const char* unit, bool lo_open = false) {
  return std::string(lo_open ? "(" : "[") + rig_num(lo) + ", " + rig_num(hi) + "]" + (*unit ? " " : "") + unit;
}

/// x must lie in [lo, hi] (lo > 0: a positive figure; `why_positive` says
/// what a zero would break); `label` names the value inside the key ("fx ").
double rig_check_range(double x, const std::string& where, const std::string& key, double lo, double hi,
                       const char* unit, const char* why_positive = "", const char* label = "") {
  if (x >= lo && x <= hi) return x;
  const std::string range = rig_range_text(lo, hi, unit);
  if (lo > 0.0 && x < 0.0)
    rig_fail(where, key, label + std::string("negative value ") + rig_num(x) + ": must be positive, in " + range);
  if (lo > 0.0 && x == 0.0)
    rig_fail(where, key, label + std::string("zero: must be positive, in ") + range + (*why_positive ? "; " : "") +
                             why_positive);
  rig_fail(where, key, label + rig_num(x) + " is outside the plausible range " + range);
}

const json& rig_need(const json& j, const char* name, const std::string& where, const std::string& prefix) {
  if (!j.is_object()) rig_fail(where, prefix.empty() ? "(top level)" : prefix, "must be an object");
  auto it = j.find(name);
  const std::string key = prefix.empty() ? name : prefix + "." + name;
  if (it == j.end()) rig_fail(where, key, "missing");
  return *it;
}

double rig_number(const json& v, const std::string& where, const std::string& key) {
  if (!v.is_number()) rig_fail(where, key, "must be a number, got " + std::string(v.type_name()));
  const double x = v.get<double>();
  if (!std::isfinite(x)) rig_fail(where, key, "not finite");
  return x;
}

double rig_ranged(const json& obj, const char* name, const std::string& where, const std::string& prefix,
                  double lo, double hi, const char* unit, const char* why_positive = "") {
  const std::string key = prefix + "." + name;
  return rig_check_range(rig_number(rig_need(obj, name, where, prefix), where, key), where, key, lo, hi, unit,
                         why_positive);
}

/// An integer-valued number in [lo, hi] (8191 and 8191.0 alike).
double rig_integral(const json& v, const std::string& where, const std::string& key, double lo, double hi,
                    const char* unit) {
  const double x = rig_number(v, where, key);
  if (x != std::floor(x)) rig_fail(where, key, "must be an integer, got " + rig_num(x));
  return rig_check_range(x, where, key, lo, hi, unit);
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

Extrinsic rig_extrinsic(const json& s, const std::string& where, const std::string& key) {
  Extrinsic e;
  e.R = rig_matrix<3, 3>(rig_need(s, "R", where, key), where, key + ".R");
  e.T = rig_matrix<3, 1>(rig_need(s, "T", where, key), where, key + ".T");
  // Up to 1e-3 (a rotation printed with 4 or 5 decimals, ≈ 0.06°) is
  // rounding, re-orthonormalised below; beyond, not a rotation.
  const double orth = (e.R.transpose() * e.R - Mat3::Identity()).cwiseAbs().maxCoeff();
  if (!(orth <= RigLimits::rotation_tol) || e.R.determinant() < 0.0)
    rig_fail(where, key + ".R", "not a rotation (|RᵀR − I| = " + rig_num(orth) + ", det = " +
                                   rig_num(e.R.determinant()) + "; at most " + rig_num(RigLimits::rotation_tol) +
                                   " is taken as rounding)");
  // The nearest rotation (polar decomposition): R = U Vᵀ.
  const Eigen::JacobiSVD<Mat3> svd(e.R, Eigen::ComputeFullU | Eigen::ComputeFullV);
  e.R = svd.matrixU() * svd.matrixV().transpose();
  const double b = e.T.norm();
  if (b < RigLimits::min_baseline) rig_fail(where, key + ".T", "zero baseline: the cameras must be apart to triangulate");
  if (b > RigLimits::max_baseline)
    rig_fail(where, key + ".T", "baseline |T| = " + rig_num(b) + " m is outside the plausible range " +
                                   rig_range_text(RigLimits::min_baseline, RigLimits::max_baseline, "m", true));
  return e;
}

/// Linear scan of JSON text outside strings: the key path (rig_fail's style,
/// "cameras[0].K[1][1]") at byte `stop`, or — with stop = npos — a RigError
/// for nesting deeper than RigLimits::max_depth or a number beyond double
/// range, with line:column and key. It does not validate the syntax (nlohmann
/// does that next); it only has to be safe and linear on any bytes.
std::string rig_scan(const std::string& text, const std::string& where, std::size_t stop = std::string::npos) {
  struct Level {
    bool object;
    bool expect_key;
    long index;
    std::string key;
  };
  std::vector<Level> stack;
  auto path = [&] {
    std::string p;
    for (const Level& l : stack) {
      if (l.object) {
        if (l.expect_key) break;
        p += (p.empty() ? "" : ".") + l.key;
      } else {
        p += "[" + std::to_string(l.index) + "]";
      }
    }
    if (p.size() > 80) p = p.substr(0, 80) + "…";
    return p.empty() ? std::string("(top level)") : p;
  };
  auto line_col = [&](std::size_t pos) {
    std::size_t line = 1, col = 1;
    for (std::size_t i = 0; i < pos && i < text.size(); ++i) {
      if (text[i] == '\n') {
        ++line;
        col = 1;
      } else {
        ++col;
      }
    }
    return std::to_string(line) + ":" + std::to_string(col);
  };
  const std::size_t n = std::min(stop, text.size());
  for (std::size_t i = 0; i < n; ++i) {
    const char c = text[i];
    if (c == '"') {
      const std::size_t s = ++i;
      while (i < n && text[i] != '"') i += text[i] == '\\' ? 2 : 1;
      if (!stack.empty() && stack.back().object && stack.back().expect_key) {
        stack.back().key = rig_one_line(text.substr(s, std::min(i, n) - s), 64);
        stack.back().expect_key = false;
      }
    } else if (c == '{' || c == '[') {
      if (stack.size() >= static_cast<std::size_t>(RigLimits::max_depth))
        throw RigError(rig_one_line(where + ":" + line_col(i) + ": key '" + path() + "': nested deeper than " +
                                    std::to_string(RigLimits::max_depth) + " levels"));
      stack.push_back({c == '{', c == '{', 0, {}});
    } else if (c == '}' || c == ']') {
      if (!stack.empty()) stack.pop_back();
    } else if (c == ',') {
      if (!stack.empty()) {
        if (stack.back().object)
          stack.back().expect_key = true;
        else
          ++stack.back().index;
      }
    } else if (c == '-' || (c >= '0' && c <= '9')) {
      const std::size_t s = i;
      while (i + 1 < n && std::strchr("0123456789+-.eE", text[i + 1]) && text[i + 1] != '\0') ++i;
      if (stop == std::string::npos) {
        const std::string tok = text.substr(s, i + 1 - s);
        const double x = std::strtod(tok.c_str(), nullptr);
        if (!std::isfinite(x))
          throw RigError(rig_one_line(where + ":" + line_col(s) + ": key '" + path() + "': number " +
                                      rig_one_line(tok, 40) + " is beyond the range of a double"));
      }
    }
  }
  return path();
}

/// Depth of an in-memory document, without recursion (from_json may get a
/// json built by code rather than parsed).
bool rig_too_deep(const json& j) {
  std::vector<std::pair<const json*, int>> todo{{&j, 1}};
  while (!todo.empty()) {
    const auto [v, d] = todo.back();
    todo.pop_back();
    if (!v->is_structured()) continue;
    if (d > RigLimits::max_depth) return true;
    for (const json& c : *v) todo.emplace_back(&c, d + 1);
  }
  return false;
}

json mat_to_json(const Mat3& m) {
  json a = json::array();
  for (int i = 0; i < 3; ++i) a.push_back({m(i, 0), m(i, 1), m(i, 2)});
  return a;
}
json vec_to_json(const Vec3& v) { return json::array({v.x(), v.y(), v.z()}); }

/// A count range as the file had it: an integer when it is one.
json count_to_json(double x) {
  if (std::isfinite(x) && x == std::floor(x) && std::abs(x) < 1e15) return static_cast<long long>(x);
  return x;
}

}  // namespace detail

Rig Rig::from_json(const json& j, const std::string& where) {
  using namespace detail;
  using L = RigLimits;
  if (rig_too_deep(j))
    throw RigError(rig_one_line(where + ": the JSON is nested deeper than " + std::to_string(L::max_depth) + " levels"));
  Rig rig;
  if (!j.is_object()) rig_fail(where, "(top level)", "must be a JSON object");
  const json& fmt = rig_need(j, "format", where, "");
  if (!fmt.is_string() || fmt.get<std::string>() != "oitrack-rig/1")
    rig_fail(where, "format", "must be \"oitrack-rig/1\", got " + rig_show(fmt));

  const json& cams = rig_need(j, "cameras", where, "");
  if (!cams.is_array()) rig_fail(where, "cameras", "must be a list");
  if (cams.size() < static_cast<std::size_t>(L::min_cameras))
    rig_fail(where, "cameras", "needs at least 2 cameras, got " + std::to_string(cams.size()));
  if (cams.size() > static_cast<std::size_t>(L::max_cameras))
    rig_fail(where, "cameras", "at most 8 cameras are supported, got " + std::to_string(cams.size()));
  for (std::size_t i = 0; i < cams.size(); ++i) {
    const std::string key = "cameras[" + std::to_string(i) + "]";
    const json& c = cams[i];
    if (!c.is_object()) rig_fail(where, key, "must be an object");
    Camera cam;
    if (auto it = c.find("name"); it != c.end()) {
      if (!it->is_string()) rig_fail(where, key + ".name", "must be a string");
      cam.name = it->get<std::string>();
      if (cam.name.size() > L::max_name_bytes)
        rig_fail(where, key + ".name", "longer than " + std::to_string(L::max_name_bytes) + " bytes");
    } else {
      cam.name = "camera" + std::to_string(i);
    }
    for (const char* dim : {"width", "height"}) {
      const json& v = rig_need(c, dim, where, key);
      const std::string k = key + "." + dim;
      // 1024.0 is an integer too (tools that write every number as a float).
      const double x = v.is_number() ? v.get<double>() : 0.0;
      const bool integral = v.is_number_integer() || (v.is_number_float() && std::isfinite(x) && x == std::floor(x));
      if (!integral || x < 1.0) rig_fail(where, k, "must be a positive integer, got " + rig_show(v));
      rig_check_range(x, where, k, 1.0, L::max_image_size, "px");
      (std::string(dim) == "width" ? cam.width : cam.height) = static_cast<int>(x);
    }
    const Mat3 K = rig_matrix<3, 3>(rig_need(c, "K", where, key), where, key + ".K");
    if (K(1, 0) != 0.0 || K(2, 0) != 0.0 || K(2, 1) != 0.0 || K(2, 2) != 1.0)
      rig_fail(where, key + ".K", "must have the form [[fx,0,cx],[0,fy,cy],[0,0,1]]");
    if (K(0, 1) != 0.0) rig_fail(where, key + ".K", "skew must be 0");
    if (!(K(0, 0) > 0.0) || !(K(1, 1) > 0.0))
      rig_fail(where, key + ".K", "not invertible (fx and fy must be positive)");
    cam.fx = rig_check_range(K(0, 0), where, key + ".K[0][0]", L::min_focal, L::max_focal, "px", "", "fx ");
    cam.fy = rig_check_range(K(1, 1), where, key + ".K[1][1]", L::min_focal, L::max_focal, "px", "", "fy ");
    // The principal point may lie off the image (a cropped sensor) but not absurdly far.
    const double rw = L::max_principal_ratio * cam.width, rh = L::max_principal_ratio * cam.height;
    cam.cx = rig_check_range(K(0, 2), where, key + ".K[0][2]", -rw, rw, "px", "", "cx ");
    cam.cy = rig_check_range(K(1, 2), where, key + ".K[1][2]", -rh, rh, "px", "", "cy ");
    const json& d = rig_need(c, "dist", where, key);
    if (!d.is_array()) rig_fail(where, key + ".dist", "must be a list");
    const std::size_t nd = d.size();
    if (nd != 0 && nd != 4 && nd != 5 && nd != 8 && nd != 12 && nd != 14)
      rig_fail(where, key + ".dist", "needs 0, 4, 5, 8, 12 or 14 coefficients, got " + std::to_string(nd));
    static const char* const kDistName[14] = {"k1", "k2", "p1", "p2", "k3", "k4", "k5",
                                              "k6", "s1", "s2", "s3", "s4", "τx", "τy"};
    double coeffs[14] = {0};
    for (std::size_t k = 0; k < nd; ++k) {
      const std::string dk = key + ".dist[" + std::to_string(k) + "]";
      const double bound = (k == 0 || k == 1 || (k >= 4 && k <= 7)) ? L::max_dist_k
                           : k >= 12                                  ? L::max_dist_tau
                                                                      : L::max_dist_ps;
      const std::string label = std::string(kDistName[k]) + " ";
      coeffs[k] = rig_check_range(rig_number(d[k], where, dk), where, dk, -bound, bound, k >= 12 ? "rad" : "", "",
                                  label.c_str());
    }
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

  const json& mk = rig_need(j, "markers", where, "");
  if (!mk.is_array()) rig_fail(where, "markers", "must be a list of [x, y, z]");
  if (mk.size() < static_cast<std::size_t>(L::min_markers))
    rig_fail(where, "markers", "needs at least 3 markers, got " + std::to_string(mk.size()));
  if (mk.size() > static_cast<std::size_t>(L::max_markers))
    rig_fail(where, "markers", "at most 16 markers are supported, got " + std::to_string(mk.size()));
  for (std::size_t i = 0; i < mk.size(); ++i) {
    const std::string key = "markers[" + std::to_string(i) + "]";
    rig.markers.push_back(rig_matrix<3, 1>(mk[i], where, key));
    const double r = rig.markers.back().norm();
    if (r > L::max_marker_radius)
      rig_fail(where, key, "|m| = " + rig_num(r) + " m is outside the plausible range [0, " +
                               rig_num(L::max_marker_radius) + "] m from the IMU");
  }
  for (std::size_t a = 0; a < mk.size(); ++a)
    for (std::size_t b = a + 1; b < mk.size(); ++b)
      if ((rig.markers[a] - rig.markers[b]).norm() < L::min_marker_separation)
        rig_fail(where, "markers", "markers " + std::to_string(a) + " and " + std::to_string(b) + " coincide");
  {
    // Three or more markers on one line leave the rotation about it unobservable:
    // the second singular value of the centred markers, the square root of the
    // middle eigenvalue of their 3×3 scatter matrix (closed form: a JacobiSVD
    // of a dynamic matrix here cost every file that includes the rig seconds
    // of compile time).
    const Vec3 c = rig.marker_centroid();
    Mat3 S = Mat3::Zero();
    for (const Vec3& m : rig.markers) S += (m - c) * (m - c).transpose();
    Eigen::SelfAdjointEigenSolver<Mat3> es;
    es.computeDirect(S, Eigen::EigenvaluesOnly);
    if (std::sqrt(std::max(es.eigenvalues()(1), 0.0)) < 1e-4) rig_fail(where, "markers", "all markers lie on one line");
  }

  static const char kZeroNoise[] = "a zero noise figure makes the filter's covariance singular";
  const json& imu = rig_need(j, "imu", where, "");
  rig.imu.rate_hz = rig_ranged(imu, "rate_hz", where, "imu", L::min_imu_rate, L::max_imu_rate, "Hz");
  rig.imu.gyro_scale = rig_ranged(imu, "gyro_scale", where, "imu", L::min_scale, L::max_gyro_scale, "rad/s per count");
  rig.imu.accel_scale = rig_ranged(imu, "accel_scale", where, "imu", L::min_scale, L::max_accel_scale, "m/s² per count");
  for (const char* name : {"gyro_range", "accel_range"}) {
    auto it = imu.find(name);
    if (it == imu.end()) continue;  // optional: the int16 default
    const double x = rig_integral(*it, where, std::string("imu.") + name, L::min_count_range, L::max_count_range, "counts");
    (std::string(name) == "gyro_range" ? rig.imu.gyro_range : rig.imu.accel_range) = x;
  }
  rig.imu.gyro_noise =
      rig_ranged(imu, "gyro_noise", where, "imu", L::min_noise, L::max_gyro_noise, "rad/s/√Hz", kZeroNoise);
  rig.imu.accel_noise =
      rig_ranged(imu, "accel_noise", where, "imu", L::min_noise, L::max_accel_noise, "m/s²/√Hz", kZeroNoise);
  rig.imu.gyro_bias_walk =
      rig_ranged(imu, "gyro_bias_walk", where, "imu", L::min_noise, L::max_gyro_bias_walk, "rad/s²/√Hz", kZeroNoise);
  rig.imu.accel_bias_walk =
      rig_ranged(imu, "accel_bias_walk", where, "imu", L::min_noise, L::max_accel_bias_walk, "m/s³/√Hz", kZeroNoise);
  if (imu.contains("gyro_sensitivity_error"))
    rig.imu.gyro_sensitivity_error =
        rig_ranged(imu, "gyro_sensitivity_error", where, "imu", 0.0, L::max_sensitivity_error, "(a fraction)");
  if (imu.contains("accel_sensitivity_error"))
    rig.imu.accel_sensitivity_error =
        rig_ranged(imu, "accel_sensitivity_error", where, "imu", 0.0, L::max_sensitivity_error, "(a fraction)");
  if (imu.contains("accel_bias_sigma"))
    rig.imu.accel_bias_sigma = rig_ranged(imu, "accel_bias_sigma", where, "imu", L::min_bias_sigma,
                                          L::max_accel_bias_sigma, "m/s²", "a zero prior would fix the bias at 0");
  if (imu.contains("gyro_bias_sigma"))
    rig.imu.gyro_bias_sigma = rig_ranged(imu, "gyro_bias_sigma", where, "imu", L::min_bias_sigma,
                                         L::max_gyro_bias_sigma, "rad/s", "a zero prior would fix the bias at 0");

  const json& cam = rig_need(j, "camera", where, "");
  rig.camera.rate_hz = rig_ranged(cam, "rate_hz", where, "camera", L::min_camera_rate, L::max_camera_rate, "Hz");
  rig.camera.pixel_noise = rig_ranged(cam, "pixel_noise", where, "camera", L::min_pixel_noise, L::max_pixel_noise,
                                      "px", "a zero pixel noise makes the camera update singular");
  if (auto it = cam.find("time_offset"); it != cam.end())
    rig.camera.time_offset =
        rig_ranged(cam, "time_offset", where, "camera", -L::max_time_offset, L::max_time_offset, "s");

  if (auto it = j.find("gravity"); it != j.end() && !it->is_null()) {
    const Vec3 g = rig_matrix<3, 1>(*it, where, "gravity");
    const double n = g.norm();
    if (n < L::min_gravity || n > L::max_gravity)
      rig_fail(where, "gravity", "magnitude " + rig_num(n) + " m/s² is not that of gravity (9.0–10.6)");
    rig.gravity = g;
  }
  if (auto it = j.find("marker_front"); it != j.end() && !it->is_null()) {
    if (it->is_string()) {
      if (it->get<std::string>() != "any")
        rig_fail(where, "marker_front", "must be a direction [x, y, z] in B, or \"any\" (seen from every side)");
      rig.markers_any_side = true;
    } else {
      const Vec3 f = rig_matrix<3, 1>(*it, where, "marker_front");
      if (!(f.norm() > 1e-9)) rig_fail(where, "marker_front", "is a zero vector: it gives no direction");
      rig.marker_front = f.normalized();
    }
  }
  rig.document = j;
  return rig;
}

Rig Rig::from_string(const std::string& text, const std::string& where) {
  using namespace detail;
  if (text.size() > RigLimits::max_file_bytes)
    throw RigError(rig_one_line(where + ": " + std::to_string(text.size()) + " bytes, larger than the " +
                                std::to_string(RigLimits::max_file_bytes >> 20) + " MiB a rig file may have"));
  if (text.find_first_not_of(" \t\r\n") == std::string::npos)
    throw RigError(rig_one_line(where + ": empty rig file"));
  (void)rig_scan(text, where);  // depth and number range, before nlohmann builds anything
  json j;
  try {
    j = json::parse(text);
  } catch (const json::parse_error& e) {
    // nlohmann's byte is 1-based and points at the last character read.
    const std::size_t at = e.byte > 0 ? static_cast<std::size_t>(e.byte - 1) : 0;
    std::size_t line = 1, col = 1;
    for (std::size_t i = 0; i < at && i < text.size(); ++i) {
      if (text[i] == '\n') {
        ++line;
        col = 1;
      } else {
        ++col;
      }
    }
    std::string what = e.what();
    if (const std::size_t p = what.find("column "); p != std::string::npos)
      if (const std::size_t q = what.find(": ", p); q != std::string::npos) what = what.substr(q + 2);
    throw RigError(rig_one_line(where + ":" + std::to_string(line) + ":" + std::to_string(col) +
                                ": not valid JSON (near key '" + rig_scan(text, where, at) + "'): " + what));
  } catch (const json::exception& e) {
    throw RigError(rig_one_line(where + ": not valid JSON: " + e.what()));
  }
  try {
    return from_json(j, where);
  } catch (const RigError&) {
    throw;
  } catch (const json::exception& e) {  // a type the checks above should have caught; still the file's fault
    throw RigError(rig_one_line(where + ": " + e.what()));
  }
}

Rig Rig::load(const std::string& path) {
  using namespace detail;
  const std::size_t limit = RigLimits::max_file_bytes;
  auto fail = [&](const std::string& what) -> void { throw RigError(rig_one_line(path + ": " + what)); };
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) fail(std::string("cannot open the rig file (") + std::strerror(errno) + ")");
  if (S_ISDIR(st.st_mode)) fail("is a directory, not a rig file");
  if (S_ISREG(st.st_mode) && static_cast<unsigned long long>(st.st_size) > limit)
    fail(std::to_string(st.st_size) + " bytes, larger than the " + std::to_string(limit >> 20) +
         " MiB a rig file may have");
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) fail(std::string("cannot open the rig file (") + std::strerror(errno) + ")");
  // Read at most limit + 1 bytes: a FIFO or device has no size to check first.
  std::string text;
  char buf[65536];
  int err = 0;
  while (text.size() <= limit) {
    const ssize_t got = ::read(fd, buf, sizeof buf);
    if (got < 0) {
      if (errno == EINTR) continue;
      err = errno;
      break;
    }
    if (got == 0) break;
    text.append(buf, static_cast<std::size_t>(got));
  }
  ::close(fd);
  if (err != 0) fail(std::string("cannot read the rig file (") + std::strerror(err) + ")");
  if (text.size() > limit)
    fail("larger than the " + std::to_string(limit >> 20) + " MiB a rig file may have");
  return from_string(text, path);
}

json Rig::to_json() const {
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
  // The count ranges are optional: written when not the int16 default, or
  // when the file had them (so a changed value never leaves a stale one).
  const ImuSpec defaults;
  if (imu.gyro_range != defaults.gyro_range || ij.contains("gyro_range")) ij["gyro_range"] = count_to_json(imu.gyro_range);
  if (imu.accel_range != defaults.accel_range || ij.contains("accel_range"))
    ij["accel_range"] = count_to_json(imu.accel_range);
  if (imu.gyro_sensitivity_error != defaults.gyro_sensitivity_error || ij.contains("gyro_sensitivity_error"))
    ij["gyro_sensitivity_error"] = imu.gyro_sensitivity_error;
  if (imu.accel_sensitivity_error != defaults.accel_sensitivity_error || ij.contains("accel_sensitivity_error"))
    ij["accel_sensitivity_error"] = imu.accel_sensitivity_error;
  if (imu.accel_bias_sigma != defaults.accel_bias_sigma || ij.contains("accel_bias_sigma"))
    ij["accel_bias_sigma"] = imu.accel_bias_sigma;
  if (imu.gyro_bias_sigma != defaults.gyro_bias_sigma || ij.contains("gyro_bias_sigma"))
    ij["gyro_bias_sigma"] = imu.gyro_bias_sigma;
  j["imu"] = ij;
  json kj = old_obj("camera");
  kj["rate_hz"] = camera.rate_hz;
  kj["pixel_noise"] = camera.pixel_noise;
  if (camera.time_offset != 0.0 || kj.contains("time_offset")) kj["time_offset"] = camera.time_offset;
  j["camera"] = kj;
  if (gravity)
    j["gravity"] = vec_to_json(*gravity);
  else
    j.erase("gravity");
  if (markers_any_side)
    j["marker_front"] = "any";
  else if (marker_front)
    j["marker_front"] = vec_to_json(*marker_front);
  else
    j.erase("marker_front");
  return j;
}

void Rig::save(const std::string& path) const {
  const std::string text = to_json().dump(2) + "\n";
  std::ofstream f(path);
  if (!f) throw IoError(path + ": cannot write the rig file");
  f << text;
  if (!f) throw IoError(path + ": write failed");
}


}  // namespace oitrack
