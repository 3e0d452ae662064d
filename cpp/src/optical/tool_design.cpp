// The tool-design check (optical/tool_design.hpp).
#include "oitrack/optical/tool_design.hpp"

#include <Eigen/SVD>

#include "oitrack/model/marker_facing.hpp"
#include "oitrack/model/projection.hpp"

namespace oitrack {

namespace {

/// rms residual and rotation of the best proper rigid fit of a onto b (Kabsch with the det sign).
double proper_fit(const std::vector<Vec3>& a, const std::vector<Vec3>& b, Mat3* R_out) {
  const int n = static_cast<int>(a.size());
  Vec3 ca = Vec3::Zero(), cb = Vec3::Zero();
  for (int i = 0; i < n; ++i) {
    ca += a[static_cast<std::size_t>(i)];
    cb += b[static_cast<std::size_t>(i)];
  }
  ca /= n;
  cb /= n;
  Mat3 H = Mat3::Zero();
  for (int i = 0; i < n; ++i) H += (a[static_cast<std::size_t>(i)] - ca) * (b[static_cast<std::size_t>(i)] - cb).transpose();
  const Eigen::JacobiSVD<Mat3> svd(H, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Mat3 D = Mat3::Identity();
  if ((svd.matrixV() * svd.matrixU().transpose()).determinant() < 0.0) D(2, 2) = -1.0;  // never a reflection
  const Mat3 R = svd.matrixV() * D * svd.matrixU().transpose();
  double s = 0.0;
  for (int i = 0; i < n; ++i) s += (R * (a[static_cast<std::size_t>(i)] - ca) - (b[static_cast<std::size_t>(i)] - cb)).squaredNorm();
  if (R_out) *R_out = R;
  return std::sqrt(s / n);
}

std::string mm(double m) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.1f mm", m * 1e3);
  return buf;
}

std::string perm_text(const std::vector<int>& perm) {
  std::string s;
  for (std::size_t i = 0; i < perm.size(); ++i) {
    if (perm[i] == static_cast<int>(i)) continue;
    if (!s.empty()) s += ", ";
    s += std::to_string(i) + "→" + std::to_string(perm[i]);
  }
  return s;
}

}  // namespace

ToolDesignReport check_tool_design(const Rig& rig, double distance_m) {
  ToolDesignReport r;
  const int n = rig.n_markers();
  if (n < 3) throw RigError("check_tool_design: the rig has " + std::to_string(n) + " markers; a pose needs at least 3.");
  if (n > kToolDesignMaxMarkers)
    throw RigError("check_tool_design: " + std::to_string(n) + " markers; the check handles at most " +
                   std::to_string(kToolDesignMaxMarkers) + ".");
  if (rig.n_cameras() < 2) throw RigError("check_tool_design: the rig needs two cameras to triangulate.");
  if (!(distance_m > 0.0)) distance_m = typical_working_distance(rig);
  if (!std::isfinite(distance_m)) throw Error("check_tool_design: the working distance must be a positive number.");
  r.distance_m = distance_m;
  r.pixel_noise = rig.camera.pixel_noise > 0.0 ? rig.camera.pixel_noise : 0.5;
  r.n_markers = n;
  const std::vector<Vec3>& M = rig.markers;

  // Pairwise distances and their smallest difference.
  for (int i = 0; i < n; ++i)
    for (int j = i + 1; j < n; ++j) {
      r.pairs.push_back({{i, j}});
      r.distances_m.push_back((M[static_cast<std::size_t>(i)] - M[static_cast<std::size_t>(j)]).norm());
    }
  r.min_distance_diff_m = std::numeric_limits<double>::infinity();
  for (std::size_t a = 0; a < r.distances_m.size(); ++a)
    for (std::size_t b = a + 1; b < r.distances_m.size(); ++b) {
      const double d = std::abs(r.distances_m[a] - r.distances_m[b]);
      if (d < r.min_distance_diff_m) {
        r.min_distance_diff_m = d;
        r.min_diff_pairs = {{static_cast<int>(a), static_cast<int>(b)}};
      }
    }

  // Expected triangulation noise at the working distance: the tool centred on
  // the mean view direction, facing the cameras (180° about x: B's +z towards them).
  Vec3 centre = Vec3::Zero(), dir = Vec3::Zero();
  for (const Extrinsic& e : rig.extrinsics) {
    centre += e.centre();
    dir += e.R.transpose() * Vec3::UnitZ();
  }
  centre /= rig.n_cameras();
  dir.normalize();
  const Vec3 P = centre + distance_m * dir;
  Mat3 H = Mat3::Zero();
  int views = 0;
  for (int c = 0; c < rig.n_cameras(); ++c) {
    Vec2 px;
    Mat23 JR;
    if (!project_point(rig.cameras[static_cast<std::size_t>(c)], rig.extrinsics[static_cast<std::size_t>(c)], P, &px,
                       &JR))
      continue;
    H += JR.transpose() * JR;
    ++views;
  }
  if (views < 2 || !(H.determinant() > 0.0))
    throw Error("check_tool_design: a point " + std::to_string(distance_m) + " m in front of the cameras is not seen by two of them.");
  const Mat3 S = r.pixel_noise * r.pixel_noise * H.inverse();
  r.sigma_marker_m = std::sqrt(S.trace() / 3.0);
  const Mat3 R0 = Quat(0.0, 1.0, 0.0, 0.0).toRotationMatrix();
  double s2 = 0.0;
  for (std::size_t k = 0; k < r.pairs.size(); ++k) {
    const Vec3 u = R0 * (M[static_cast<std::size_t>(r.pairs[k][0])] - M[static_cast<std::size_t>(r.pairs[k][1])]).normalized();
    s2 = std::max(s2, 2.0 * u.dot(S * u));  // two independent markers
  }
  r.sigma_distance_m = std::sqrt(s2);
  r.distance_ratio = r.min_distance_diff_m / r.sigma_distance_m;

  // Collinearity: the smallest triangle height.
  r.min_height_m = std::numeric_limits<double>::infinity();
  double max_height = 0.0;
  for (int i = 0; i < n; ++i)
    for (int j = i + 1; j < n; ++j)
      for (int k = j + 1; k < n; ++k) {
        const Vec3 a = M[static_cast<std::size_t>(i)], b = M[static_cast<std::size_t>(j)], c = M[static_cast<std::size_t>(k)];
        const double area = 0.5 * (b - a).cross(c - a).norm();
        const double longest = std::max({(b - a).norm(), (c - a).norm(), (c - b).norm()});
        const double h = longest > 0.0 ? 2.0 * area / longest : 0.0;
        max_height = std::max(max_height, h);
        if (h < r.min_height_m) {
          r.min_height_m = h;
          r.min_area_m2 = area;
          r.min_height_triple = {{i, j, k}};
        }
      }
  const double collinear_tol = std::max(0.005, 3.0 * r.sigma_marker_m);
  r.degenerate = max_height < collinear_tol;

  // Facing direction as identify_markers takes it (model/marker_facing.hpp).
  const MarkerFacing facing = marker_facing(rig);
  r.planar = facing.planar;
  r.front_B = facing.front_B;

  // Relabelings within 3σ_X: backtracking over permutations, pruned by the
  // distances (a fit of rms r moves no marker by more than r·√n, so a
  // distance changes by at most 2r·√n).
  const double limit = 3.0 * r.sigma_marker_m;
  const double prune = 2.0 * limit * std::sqrt(static_cast<double>(n)) + 1e-12;
  std::vector<int> perm(static_cast<std::size_t>(n), -1);
  std::vector<bool> used(static_cast<std::size_t>(n), false);
  std::vector<Vec3> target(static_cast<std::size_t>(n));
  auto dist = [&](int i, int j) { return (M[static_cast<std::size_t>(i)] - M[static_cast<std::size_t>(j)]).norm(); };
  long nodes = 0;
  std::function<void(int)> rec = [&](int i) {
    if (++nodes > 2000000) return;
    if (i == n) {
      bool identity = true;
      for (int k = 0; k < n; ++k) identity = identity && perm[static_cast<std::size_t>(k)] == k;
      if (identity) return;
      for (int k = 0; k < n; ++k) target[static_cast<std::size_t>(k)] = M[static_cast<std::size_t>(perm[static_cast<std::size_t>(k)])];
      Mat3 R;
      const double res = proper_fit(M, target, &R);
      if (!(res < limit)) return;
      ToolLabeling l;
      l.perm = perm;
      l.residual_m = res;
      l.residual_sigma = res / r.sigma_marker_m;
      const Eigen::AngleAxisd aa(R);
      l.axis = aa.axis();
      l.angle_rad = aa.angle();
      l.symmetry = res < std::min(0.0005, r.sigma_marker_m);
      l.ambiguous = res < r.sigma_marker_m;
      l.faces_away = r.front_B.norm() > 0.0 && (R * r.front_B).dot(r.front_B) < 0.0;
      r.labelings.push_back(l);
      return;
    }
    for (int c = 0; c < n; ++c) {
      if (used[static_cast<std::size_t>(c)]) continue;
      bool ok = true;
      for (int j = 0; j < i && ok; ++j) ok = std::abs(dist(i, j) - dist(c, perm[static_cast<std::size_t>(j)])) <= prune;
      if (!ok) continue;
      used[static_cast<std::size_t>(c)] = true;
      perm[static_cast<std::size_t>(i)] = c;
      rec(i + 1);
      used[static_cast<std::size_t>(c)] = false;
      perm[static_cast<std::size_t>(i)] = -1;
    }
  };
  rec(0);
  std::sort(r.labelings.begin(), r.labelings.end(),
            [](const ToolLabeling& a, const ToolLabeling& b) { return a.residual_m < b.residual_m; });

  // Warnings.
  char buf[512];
  const double D = distance_m;
  if (r.degenerate) {
    std::snprintf(buf, sizeof buf,
                  "markers are collinear (no triangle higher than %s): the rotation about their line is not observable; "
                  "move one marker off the line",
                  mm(max_height).c_str());
    r.warnings.push_back(buf);
  } else if (r.min_height_m < collinear_tol) {
    std::snprintf(buf, sizeof buf,
                  "markers %d, %d, %d are nearly collinear (triangle height %s, area %.1f cm²): with the other markers "
                  "hidden the pose about their line is weak",
                  r.min_height_triple[0], r.min_height_triple[1], r.min_height_triple[2],
                  mm(r.min_height_m).c_str(), r.min_area_m2 * 1e4);
    r.warnings.push_back(buf);
  }
  int kept_sym = 0, removed_sym = 0;
  for (const ToolLabeling& l : r.labelings) {
    if (!l.symmetry) continue;
    (l.faces_away ? removed_sym : kept_sym) += 1;
  }
  r.symmetry_order = 1 + kept_sym;
  for (const ToolLabeling& l : r.labelings) r.ambiguous = r.ambiguous || (l.ambiguous && !l.faces_away);
  if (kept_sym > 0) {
    std::snprintf(buf, sizeof buf,
                  "the markers are %d-fold symmetric at %.2f m (%d rotation%s map%s them onto themselves within the noise "
                  "σ = %s): %d poses are optically indistinguishable; the tracker picks one by the gravity direction when "
                  "the symmetry axis is not vertical, else by the motion (a bank of pose hypotheses; no pose "
                  "before it decides); make the layout asymmetric",
                  r.symmetry_order, D, kept_sym, kept_sym > 1 ? "s" : "", kept_sym > 1 ? "" : "s",
                  mm(r.sigma_marker_m).c_str(), r.symmetry_order);
    r.warnings.push_back(buf);
  }
  if (removed_sym > 0) {
    std::snprintf(buf, sizeof buf,
                  "%d symmetr%s of the layout turn%s the LEDs away from the cameras (mirror flip): only the facing prior "
                  "removes %s",
                  removed_sym, removed_sym > 1 ? "ies" : "y", removed_sym > 1 ? "" : "s", removed_sym > 1 ? "them" : "it");
    r.warnings.push_back(buf);
  }
  for (const ToolLabeling& l : r.labelings) {
    if (l.symmetry || l.faces_away || !l.ambiguous) continue;
    std::snprintf(buf, sizeof buf,
                  "ambiguous: the relabeling %s (rotation %.0f°) fits the layout within %s, below the noise σ = %s at "
                  "%.2f m: no image tells it from the truth; identify closer, with less noise or a gravity hint",
                  perm_text(l.perm).c_str(), l.angle_rad * 180.0 / M_PI, mm(l.residual_m).c_str(),
                  mm(r.sigma_marker_m).c_str(), D);
    r.warnings.push_back(buf);
  }
  for (const ToolLabeling& l : r.labelings) {
    if (l.ambiguous || l.faces_away) continue;
    r.near_symmetric = true;
    std::snprintf(buf, sizeof buf,
                  "near-symmetric: the relabeling %s (rotation %.0f°) fits the layout within %s = %.1f σ of the noise at "
                  "%.2f m: identification needs a closer range, less noise or a gravity hint to tell it apart",
                  perm_text(l.perm).c_str(), l.angle_rad * 180.0 / M_PI, mm(l.residual_m).c_str(),
                  l.residual_sigma, D);
    r.warnings.push_back(buf);
  }
  if (r.distance_ratio < 3.0 && r.min_diff_pairs[0] >= 0) {
    const auto& a = r.pairs[static_cast<std::size_t>(r.min_diff_pairs[0])];
    const auto& b = r.pairs[static_cast<std::size_t>(r.min_diff_pairs[1])];
    std::snprintf(buf, sizeof buf,
                  "distances |m%d m%d| and |m%d m%d| differ by %s, %.1f σ of a distance triangulated at %.2f m (σ_d = %s): "
                  "distances alone cannot tell these pairs apart",
                  a[0], a[1], b[0], b[1], mm(r.min_distance_diff_m).c_str(), r.distance_ratio, D,
                  mm(r.sigma_distance_m).c_str());
    r.warnings.push_back(buf);
  }
  return r;
}

std::vector<MarkerSymmetry> symmetries_of(const ToolDesignReport& report) {
  std::vector<MarkerSymmetry> out;
  for (const ToolLabeling& l : report.labelings) {
    if (!l.symmetry || l.perm.size() > static_cast<std::size_t>(kMaxMarkers)) continue;
    MarkerSymmetry s;
    std::copy(l.perm.begin(), l.perm.end(), s.perm.begin());
    s.R = Eigen::AngleAxisd(l.angle_rad, l.axis).toRotationMatrix();
    out.push_back(s);
  }
  return out;
}

}  // namespace oitrack
