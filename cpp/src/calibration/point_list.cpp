// Calibration from 2D point lists (calibration/point_list.hpp): parsing, the
// target's plane and OpenCV's fits, compiled here once.
#include "oitrack/calibration/point_list.hpp"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <tuple>

#include <Eigen/Eigenvalues>
#include <Eigen/SVD>

namespace oitrack {

namespace detail {

std::string pl_trim(const std::string& s) {
  std::size_t a = 0, b = s.size();
  while (a < b && std::isspace(static_cast<unsigned char>(s[a]))) ++a;
  while (b > a && std::isspace(static_cast<unsigned char>(s[b - 1]))) --b;
  return s.substr(a, b - a);
}

std::vector<std::string> pl_split(const std::string& line) {
  std::vector<std::string> out;
  std::string cell;
  std::istringstream ss(line);
  while (std::getline(ss, cell, ',')) out.push_back(pl_trim(cell));
  if (!line.empty() && line.back() == ',') out.emplace_back();
  return out;
}

bool pl_number(const std::string& s, double* v) {
  if (s.empty()) return false;
  char* end = nullptr;
  *v = std::strtod(s.c_str(), &end);
  return end == s.c_str() + s.size() && std::isfinite(*v);
}

bool pl_index(const std::string& s, int* v) {
  if (s.empty() || s.size() > 9) return false;
  for (char c : s)
    if (!std::isdigit(static_cast<unsigned char>(c))) return false;
  *v = std::atoi(s.c_str());
  return true;
}

std::string pl_lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

std::vector<std::pair<int, std::string>> pl_lines(const std::string& text) {
  std::vector<std::pair<int, std::string>> out;
  std::istringstream ss(text);
  std::string line;
  int n = 0;
  while (std::getline(ss, line)) {
    ++n;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (n == 1 && line.size() >= 3 && line.compare(0, 3, "\xEF\xBB\xBF") == 0) line.erase(0, 3);  // BOM
    const std::string t = pl_trim(line);
    if (t.empty() || t[0] == '#') continue;
    out.emplace_back(n, t);
  }
  return out;
}

std::string pl_read_file(const std::string& path, const char* what) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw IoError(path + ": cannot open the " + std::string(what));
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

}  // namespace detail

PointList parse_point_csv(const std::string& text, const std::string& where) {
  using namespace detail;
  PointList pl;
  pl.where = where;
  const auto lines = pl_lines(text);
  if (lines.empty()) throw Error(where + ": empty point list: expected a header 'view,camera,point,x,y' and rows");
  int iv = 0, ic = 1, ip = 2, ix = 3, iy = 4;
  std::size_t first = 0;
  {
    const std::vector<std::string> h = pl_split(lines[0].second);
    const bool header = std::any_of(h.begin(), h.end(), [](const std::string& c) {
      const std::string l = pl_lower(c);
      return l == "view" || l == "camera" || l == "point" || l == "x" || l == "y";
    });
    if (header) {
      std::map<std::string, int> col;
      for (std::size_t i = 0; i < h.size(); ++i) col[pl_lower(h[i])] = static_cast<int>(i);
      for (const char* need : {"view", "camera", "point", "x", "y"})
        if (!col.count(need))
          throw Error(where + ": line " + std::to_string(lines[0].first) + ": header lacks the column '" + need +
                      "' (expected view,camera,point,x,y)");
      iv = col["view"];
      ic = col["camera"];
      ip = col["point"];
      ix = col["x"];
      iy = col["y"];
      first = 1;
    } else if (h.size() < 5) {
      throw Error(where + ": line " + std::to_string(lines[0].first) +
                  ": expected the header 'view,camera,point,x,y' (or 5 columns), got " + std::to_string(h.size()) +
                  " columns");
    }
  }
  const std::size_t need = static_cast<std::size_t>(std::max({iv, ic, ip, ix, iy}) + 1);
  std::set<std::tuple<std::string, std::string, int>> seen;
  for (std::size_t k = first; k < lines.size(); ++k) {
    const auto& [n, line] = lines[k];
    const std::string at = where + ": line " + std::to_string(n) + ": ";
    const std::vector<std::string> c = pl_split(line);
    if (c.size() < need)
      throw Error(at + "expected " + std::to_string(need) + " columns (view,camera,point,x,y), got " +
                  std::to_string(c.size()));
    PointObservation o;
    o.line = n;
    o.view = c[static_cast<std::size_t>(iv)];
    o.camera = c[static_cast<std::size_t>(ic)];
    if (o.view.empty()) throw Error(at + "empty view id");
    if (o.camera.empty()) throw Error(at + "empty camera id");
    if (!pl_index(c[static_cast<std::size_t>(ip)], &o.point))
      throw Error(at + "point must be a 0-based target point index, got '" + c[static_cast<std::size_t>(ip)] + "'");
    if (!pl_number(c[static_cast<std::size_t>(ix)], &o.x) || !pl_number(c[static_cast<std::size_t>(iy)], &o.y))
      throw Error(at + "x and y must be finite numbers (pixels), got '" + c[static_cast<std::size_t>(ix)] + "', '" +
                  c[static_cast<std::size_t>(iy)] + "'");
    if (!seen.emplace(o.view, o.camera, o.point).second)
      throw Error(at + "point " + std::to_string(o.point) + " of view " + o.view + " in camera " + o.camera +
                  " is listed twice");
    pl.rows.push_back(std::move(o));
  }
  if (pl.rows.empty()) throw Error(where + ": the point list has a header but no rows");
  return pl;
}

PointList read_point_csv(const std::string& path) {
  return parse_point_csv(detail::pl_read_file(path, "point list"), path);
}

std::vector<Vec3> parse_target(const std::string& text, const std::string& where) {
  using namespace detail;
  const auto lines = pl_lines(text);
  if (lines.empty()) throw Error(where + ": empty target: give the planar target's points, one 'x,y[,z]' per line");
  int ix = 0, iy = 1, iz = -1, ipt = -1;
  std::size_t first = 0;
  const std::vector<std::string> h = pl_split(lines[0].second);
  double dummy;
  if (!h.empty() && !pl_number(h[0], &dummy)) {
    std::map<std::string, int> col;
    for (std::size_t i = 0; i < h.size(); ++i) col[pl_lower(h[i])] = static_cast<int>(i);
    if (!col.count("x") || !col.count("y"))
      throw Error(where + ": line " + std::to_string(lines[0].first) + ": header needs columns 'x' and 'y' (and optionally 'z', 'point')");
    ix = col["x"];
    iy = col["y"];
    if (col.count("z")) iz = col["z"];
    if (col.count("point")) ipt = col["point"];
    first = 1;
  } else if (h.size() == 3) {
    iz = 2;
  } else if (h.size() != 2) {
    throw Error(where + ": line " + std::to_string(lines[0].first) + ": expected 'x,y' or 'x,y,z' (metres), got " +
                std::to_string(h.size()) + " columns");
  }
  const std::size_t need = static_cast<std::size_t>(std::max({ix, iy, iz, ipt}) + 1);
  std::map<int, Vec3> by_index;
  std::vector<Vec3> ordered;
  for (std::size_t k = first; k < lines.size(); ++k) {
    const auto& [n, line] = lines[k];
    const std::string at = where + ": line " + std::to_string(n) + ": ";
    const std::vector<std::string> c = pl_split(line);
    if (c.size() < need) throw Error(at + "expected " + std::to_string(need) + " columns, got " + std::to_string(c.size()));
    Vec3 p(0.0, 0.0, 0.0);
    for (int d = 0; d < 3; ++d) {
      const int i = d == 0 ? ix : d == 1 ? iy : iz;
      if (i < 0) continue;
      if (!pl_number(c[static_cast<std::size_t>(i)], &p[d]))
        throw Error(at + "coordinates must be finite numbers (metres), got '" + c[static_cast<std::size_t>(i)] + "'");
    }
    if (ipt >= 0) {
      int idx;
      if (!pl_index(c[static_cast<std::size_t>(ipt)], &idx))
        throw Error(at + "point must be a 0-based index, got '" + c[static_cast<std::size_t>(ipt)] + "'");
      if (!by_index.emplace(idx, p).second) throw Error(at + "point " + std::to_string(idx) + " is given twice");
    } else {
      ordered.push_back(p);
    }
  }
  if (ipt >= 0) {
    int expect = 0;
    for (const auto& [idx, p] : by_index) {
      if (idx != expect)
        throw Error(where + ": point indices must run 0.." + std::to_string(by_index.size() - 1) + " without gaps; " +
                    std::to_string(expect) + " is missing");
      ordered.push_back(p);
      ++expect;
    }
  }
  return ordered;
}

std::vector<Vec3> read_target(const std::string& path_or_inline) {
  if (detail::file_exists(path_or_inline)) return parse_target(detail::pl_read_file(path_or_inline, "target file"), path_or_inline);
  if (path_or_inline.find(';') != std::string::npos) {
    std::string t = path_or_inline;
    std::replace(t.begin(), t.end(), ';', '\n');
    return parse_target(t, "target '" + path_or_inline + "'");
  }
  throw IoError(path_or_inline + ": cannot open the target file (or give the points inline as 'x,y;x,y;x,y;x,y')");
}

namespace detail {

bool pl_collinear3(const Vec2& a, const Vec2& b, const Vec2& c) {
  const Vec2 u = b - a, v = c - a;
  const double s = std::max({u.squaredNorm(), v.squaredNorm(), (c - b).squaredNorm()});
  return !(s > 0.0) || std::abs(u.x() * v.y() - u.y() * v.x()) < 1e-3 * s;
}

std::string pl_degenerate(const std::vector<Vec2>& p) {
  if (p.size() < 4) return "fewer than 4 points";
  Vec2 c = Vec2::Zero();
  for (const Vec2& x : p) c += x;
  c /= static_cast<double>(p.size());
  Mat2 S = Mat2::Zero();
  for (const Vec2& x : p) S += (x - c) * (x - c).transpose();
  Eigen::SelfAdjointEigenSolver<Mat2> es(S);
  const double l0 = es.eigenvalues()(0), l1 = es.eigenvalues()(1);
  if (!(l1 > 0.0) || std::sqrt(std::max(l0, 0.0) / l1) < 1e-3) return "points on one line";
  if (p.size() == 4)
    for (int i = 0; i < 4; ++i)
      for (int j = i + 1; j < 4; ++j)
        for (int k = j + 1; k < 4; ++k)
          if (pl_collinear3(p[i], p[j], p[k]))
            return "three of the four points (" + std::to_string(i) + ", " + std::to_string(j) + ", " +
                   std::to_string(k) + ") on one line";
  return "";
}

}  // namespace detail

PlanarTarget make_planar_target(const std::vector<Vec3>& pts, const std::string& where) {
  const std::size_t n = pts.size();
  if (n < 4)
    throw Error(where + ": a planar target needs at least 4 points (a homography per view), got " + std::to_string(n));
  PlanarTarget t;
  t.points = pts;
  for (std::size_t a = 0; a < n; ++a)
    for (std::size_t b = a + 1; b < n; ++b) t.extent = std::max(t.extent, (pts[a] - pts[b]).norm());
  if (!(t.extent > 0.0)) throw Error(where + ": all target points coincide");
  for (std::size_t a = 0; a < n; ++a)
    for (std::size_t b = a + 1; b < n; ++b)
      if ((pts[a] - pts[b]).norm() < 1e-6 * t.extent)
        throw Error(where + ": target points " + std::to_string(a) + " and " + std::to_string(b) + " coincide");
  Vec3 c = Vec3::Zero();
  for (const Vec3& p : pts) c += p;
  c /= static_cast<double>(n);
  Eigen::MatrixXd M(3, n);
  for (std::size_t i = 0; i < n; ++i) M.col(static_cast<Eigen::Index>(i)) = pts[i] - c;
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(M, Eigen::ComputeFullU);
  const Vec3 sv = svd.singularValues();
  if (sv(1) < 1e-3 * sv(0)) throw Error(where + ": all target points lie on one line: a planar target must span a plane");
  const Vec3 normal = svd.matrixU().col(2);
  double off = 0.0;
  for (const Vec3& p : pts) off = std::max(off, std::abs(normal.dot(p - c)));
  if (off > 1e-3 * t.extent)
    throw Error(where + ": the target is not planar (a point lies " + std::to_string(off) +
                " m off the best-fitting plane, more than 1e-3 of its size): point-list calibration needs a planar target");
  bool on_z0 = true;
  for (const Vec3& p : pts) on_z0 = on_z0 && std::abs(p.z()) <= 1e-3 * t.extent;
  Mat3 Rw = Mat3::Identity();  // rows: plane axes in the target frame
  Vec3 origin = Vec3::Zero();
  if (!on_z0) {
    origin = pts[0];
    Vec3 e1 = pts[1] - pts[0];
    e1 -= normal.dot(e1) * normal;
    e1.normalize();
    const Vec3 e2 = normal.cross(e1);
    Rw.row(0) = e1.transpose();
    Rw.row(1) = e2.transpose();
    Rw.row(2) = normal.transpose();
  }
  std::vector<Vec2> flat;
  for (const Vec3& p : pts) {
    const Vec3 q = Rw * (p - origin);
    t.plane.emplace_back(static_cast<float>(q.x()), static_cast<float>(q.y()), 0.0f);
    flat.emplace_back(q.x(), q.y());
  }
  if (n == 4) {
    const std::string why = detail::pl_degenerate(flat);
    if (!why.empty()) throw Error(where + ": degenerate 4-point target: " + why + "; place the LEDs at the corners of a quadrilateral");
  }
  return t;
}

namespace detail {

std::vector<PointView> pl_views(const PointList& pl, const std::string& camera, const PlanarTarget& t,
                                cv::Size size) {
  std::vector<PointView> out;
  std::map<std::string, std::size_t> index;
  for (const PointObservation& o : pl.rows) {
    if (o.camera != camera) continue;
    const std::string at = pl.where + ": line " + std::to_string(o.line) + ": ";
    if (o.point >= static_cast<int>(t.plane.size()))
      throw Error(at + "point " + std::to_string(o.point) + " but the target has " + std::to_string(t.plane.size()) +
                  " points (0.." + std::to_string(t.plane.size() - 1) + ")");
    if (o.x < -0.5 || o.y < -0.5 || o.x > size.width - 0.5 || o.y > size.height - 0.5)
      throw Error(at + "(" + std::to_string(o.x) + ", " + std::to_string(o.y) + ") lies outside the " +
                  std::to_string(size.width) + "x" + std::to_string(size.height) +
                  " image: give the sensor's size (--size WxH)");
    auto [it, fresh] = index.emplace(o.view, out.size());
    if (fresh) out.push_back({o.view, {}});
    out[it->second].px[o.point] = Vec2(o.x, o.y);
  }
  return out;
}

std::string pl_view_problem(const PlanarTarget& t, const std::vector<int>& ids,
                            const std::vector<std::vector<Vec2>>& images) {
  if (ids.size() < 4)
    return "only " + std::to_string(ids.size()) + " of the " + std::to_string(t.plane.size()) +
           " target points; a view needs at least 4";
  std::vector<Vec2> tp;
  for (int i : ids) tp.emplace_back(t.plane[static_cast<std::size_t>(i)].x, t.plane[static_cast<std::size_t>(i)].y);
  if (const std::string w = pl_degenerate(tp); !w.empty()) return "the target points seen are degenerate (" + w + ")";
  for (const auto& im : images)
    if (const std::string w = pl_degenerate(im); !w.empty())
      return "the image points are degenerate (" + w + "; target seen edge-on or blobs merged)";
  return "";
}

std::string pl_camera_list(const std::vector<std::string>& cams) {
  std::string s;
  for (std::size_t i = 0; i < cams.size(); ++i) s += (i ? ", " : "") + cams[i];
  return s;
}

void pl_require_camera(const PointList& pl, const std::string& camera) {
  const auto cams = pl.cameras();
  if (std::find(cams.begin(), cams.end(), camera) == cams.end())
    throw Error(pl.where + ": no rows for camera '" + camera + "' (the list has cameras " + pl_camera_list(cams) + ")");
}

}  // namespace detail

MonoCalibration calibrate_points_mono(const PlanarTarget& target, const PointList& pl, std::string camera,
                                      cv::Size size, const CalibrationOptions& opt) {
  using namespace detail;
  if (camera.empty()) {
    const auto cams = pl.cameras();
    if (cams.size() != 1)
      throw Error(pl.where + ": the list has cameras " + pl_camera_list(cams) + ": choose one (--camera)");
    camera = cams.front();
  }
  pl_require_camera(pl, camera);
  if (size.width <= 0 || size.height <= 0) throw Error("image size must be positive (--size WxH)");
  std::vector<std::vector<cv::Point3f>> obj;
  std::vector<std::vector<cv::Point2f>> img;
  std::vector<std::string> labels;
  std::vector<Rejection> rejected;
  for (const PointView& v : pl_views(pl, camera, target, size)) {
    std::vector<int> ids;
    std::vector<Vec2> px;
    for (const auto& [i, p] : v.px) {
      ids.push_back(i);
      px.push_back(p);
    }
    if (const std::string why = pl_view_problem(target, ids, {px}); !why.empty()) {
      rejected.push_back({v.id, why});
      continue;
    }
    std::vector<cv::Point3f> o;
    std::vector<cv::Point2f> q;
    for (std::size_t k = 0; k < ids.size(); ++k) {
      o.push_back(target.plane[static_cast<std::size_t>(ids[k])]);
      q.emplace_back(static_cast<float>(px[k].x()), static_cast<float>(px[k].y()));
    }
    obj.push_back(std::move(o));
    img.push_back(std::move(q));
    labels.push_back(v.id);
  }
  if (static_cast<int>(img.size()) < kMinCalibrationViews)
    throw Error(pl.where + ": camera " + camera + " has " + std::to_string(img.size()) + " usable views; need at least " +
                std::to_string(kMinCalibrationViews) + ": record more placements of the target at varied angles" +
                (rejected.empty() ? std::string() : " (left out: " + calib_join_rejections(rejected) + ")"));
  MonoCalibration out = calibrate_camera_views(obj, img, labels, size, opt);
  out.rejected = std::move(rejected);
  out.view_key = "view";
  return out;
}

StereoCalibration calibrate_points_stereo(const PlanarTarget& target, const PointList& pl,
                                          const std::string& cam0, const std::string& cam1, cv::Size size0,
                                          cv::Size size1, const StereoOptions& opt) {
  using namespace detail;
  if (cam0 == cam1) throw Error("stereo: camera 0 and camera 1 must be different cameras of the list, both are '" + cam0 + "'");
  pl_require_camera(pl, cam0);
  pl_require_camera(pl, cam1);
  CalibrationOptions mo = opt.mono;
  mo.name = opt.name0;
  MonoCalibration m0, m1;
  try {
    m0 = calibrate_points_mono(target, pl, cam0, size0, mo);
  } catch (const IoError&) {
    throw;
  } catch (const Error& e) {
    throw Error(std::string("camera 0: ") + e.what());
  }
  mo.name = opt.name1;
  try {
    m1 = calibrate_points_mono(target, pl, cam1, size1, mo);
  } catch (const IoError&) {
    throw;
  } catch (const Error& e) {
    throw Error(std::string("camera 1: ") + e.what());
  }
  const std::vector<PointView> v0 = pl_views(pl, cam0, target, size0);
  const std::vector<PointView> v1 = pl_views(pl, cam1, target, size1);
  std::map<std::string, const PointView*> by1;
  for (const PointView& v : v1) by1[v.id] = &v;
  std::vector<std::vector<cv::Point3f>> obj;
  std::vector<std::vector<cv::Point2f>> i0, i1;
  std::vector<std::string> labels;
  std::vector<Rejection> rejected;
  for (const PointView& a : v0) {
    auto it = by1.find(a.id);
    if (it == by1.end()) {
      rejected.push_back({a.id, "seen by camera " + cam0 + " only"});
      continue;
    }
    const PointView& b = *it->second;
    std::vector<int> ids;
    std::vector<Vec2> p0, p1;
    for (const auto& [i, p] : a.px)
      if (auto jt = b.px.find(i); jt != b.px.end()) {
        ids.push_back(i);
        p0.push_back(p);
        p1.push_back(jt->second);
      }
    if (const std::string why = pl_view_problem(target, ids, {p0, p1}); !why.empty()) {
      rejected.push_back({a.id, "in both cameras: " + why});
      continue;
    }
    std::vector<cv::Point3f> o;
    std::vector<cv::Point2f> q0, q1;
    for (std::size_t k = 0; k < ids.size(); ++k) {
      o.push_back(target.plane[static_cast<std::size_t>(ids[k])]);
      q0.emplace_back(static_cast<float>(p0[k].x()), static_cast<float>(p0[k].y()));
      q1.emplace_back(static_cast<float>(p1[k].x()), static_cast<float>(p1[k].y()));
    }
    obj.push_back(std::move(o));
    i0.push_back(std::move(q0));
    i1.push_back(std::move(q1));
    labels.push_back(a.id);
  }
  for (const PointView& b : v1)
    if (std::none_of(v0.begin(), v0.end(), [&](const PointView& a) { return a.id == b.id; }))
      rejected.push_back({b.id, "seen by camera " + cam1 + " only"});
  if (static_cast<int>(obj.size()) < kMinCalibrationViews)
    throw Error(pl.where + ": only " + std::to_string(obj.size()) + " views usable in both cameras " + cam0 + " and " +
                cam1 + "; need at least " + std::to_string(kMinCalibrationViews) +
                ": record placements where both cameras see at least 4 target points" +
                (rejected.empty() ? std::string() : " (left out: " + calib_join_rejections(rejected) + ")"));
  StereoCalibration out = calibrate_stereo_views(obj, i0, i1, labels, labels, m0, m1, opt);
  out.rejected = std::move(rejected);
  out.view_key = "view";
  return out;
}

}  // namespace oitrack
