#pragma once
// Tool-design check: can identify_markers (optical/identification.hpp) tell
// this marker layout's labelings apart at a working distance?
//
// The expected noise is that of a marker triangulated at the working distance
// on the cameras' common view direction: Σ = σ²(Σ_c J_cᵀJ_c)⁻¹ with J_c the
// projection Jacobians (1)–(5) at pixel_noise σ; σ_X = √(tr Σ / 3) per
// coordinate (depth dominates with a short baseline), σ_d of a marker distance
// along the tool's facing pose. A relabeling (marker permutation π) whose
// best proper rigid fit, min over rotations R and t of the rms of
// R·m_i + t − m_π(i), is below σ_X cannot be told from the truth by any image:
// it is ambiguous at that distance; below min(0.5 mm, σ_X) the layout maps
// onto itself by that rotation (a symmetry: k-fold → k poses).
// Within 3σ_X it is near-symmetric: identification needs a closer range, less
// noise, or a prior. A symmetry that turns the LEDs away (R·front·front < 0,
// e.g. the 180° flip about a planar layout's mirror line) is removed by the
// facing prior, and a gravity hint removes the rest when the tracker has one.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <functional>
#include <limits>
#include <string>
#include <vector>

#include <Eigen/Dense>

#include "oitrack/error.hpp"
#include "oitrack/model/geometry.hpp"
#include "oitrack/model/rig.hpp"
#include "oitrack/optical/identification.hpp"

namespace oitrack {

/// A relabeling of the markers (marker i is taken for marker perm[i]) that
/// fits the layout nearly as well as the truth.
struct ToolLabeling {
  std::vector<int> perm;
  double residual_m = 0.0;      // rms of the best proper rigid fit, m
  double residual_sigma = 0.0;  // residual_m / sigma_marker_m
  Vec3 axis = Vec3::UnitZ();    // rotation of that fit (body frame), unit axis
  double angle_rad = 0.0;
  bool symmetry = false;        // an exact symmetry: residual below min(0.5 mm, σ_X)
  bool ambiguous = false;       // residual below the noise σ_X: optically indistinguishable at the distance
  bool faces_away = false;      // the rotation turns the LEDs' front away: the facing prior removes it
};

struct ToolDesignReport {
  double distance_m = 0.0;   // working distance checked
  double pixel_noise = 0.0;  // σ, px
  int n_markers = 0;
  std::vector<std::array<int, 2>> pairs;  // (i, j), i < j
  std::vector<double> distances_m;        // ‖m_i − m_j‖ per pair
  double min_distance_diff_m = 0.0;       // smallest |d_a − d_b| over two pairs
  std::array<int, 2> min_diff_pairs{{-1, -1}};  // indices into pairs
  double sigma_distance_m = 0.0;          // expected σ of a triangulated distance at distance_m
  double distance_ratio = 0.0;            // min_distance_diff_m / sigma_distance_m
  double sigma_marker_m = 0.0;            // σ_X of a triangulated marker per coordinate
  double min_height_m = 0.0;              // smallest triangle height over marker triples (collinearity)
  double min_area_m2 = 0.0;               // smallest triangle area over marker triples
  std::array<int, 3> min_height_triple{{-1, -1, -1}};
  bool planar = false;
  Vec3 front_B = Vec3::Zero();            // facing direction used (zero: none)
  std::vector<ToolLabeling> labelings;    // relabelings within 3σ_X, best fit first
  int symmetry_order = 1;                 // 1 + exact symmetries the facing prior keeps (k-fold: k poses)
  bool ambiguous = false;                 // some relabeling the facing prior keeps fits below the noise σ_X
  bool near_symmetric = false;            // some relabeling the facing prior keeps fits within 3σ_X (not below σ_X)
  bool degenerate = false;                // all markers (nearly) collinear: no pose
  std::vector<std::string> warnings;      // human-readable, one line each
};

/// Where the optical axes of cameras 0 and 1 pass closest (toed-in cameras),
/// as a distance from camera 0, when that is 0.3–10 m in front of both; else 1.5 m.
inline double typical_working_distance(const Rig& rig) {
  if (rig.n_cameras() < 2) return 1.5;
  const Vec3 c0 = rig.extrinsics[0].centre(), c1 = rig.extrinsics[1].centre();
  const Vec3 d0 = rig.extrinsics[0].R.transpose() * Vec3::UnitZ(), d1 = rig.extrinsics[1].R.transpose() * Vec3::UnitZ();
  const Vec3 w = c0 - c1;
  const double a = d0.dot(d0), b = d0.dot(d1), c = d1.dot(d1), d = d0.dot(w), e = d1.dot(w);
  const double den = a * c - b * b;
  if (!(std::abs(den) > 1e-9)) return 1.5;  // parallel axes
  const double s = (b * e - c * d) / den, t = (a * e - b * d) / den;
  if (!(s > 0.3 && s < 10.0 && t > 0.3 && t < 10.0)) return 1.5;
  return s;
}

/// The most markers check_tool_design takes (its relabeling search is a
/// backtracking over permutations).
constexpr int kToolDesignMaxMarkers = 12;

/// The design report of the rig's markers at distance_m (≤ 0: typical_working_distance).
ToolDesignReport check_tool_design(const Rig& rig, double distance_m);

/// The layout's exact symmetries in a report (ToolLabeling::symmetry), as
/// identify_markers checks a unique pose against them. (A near-symmetry's
/// twin differs in the blobs; the search scores it on its own.)
std::vector<MarkerSymmetry> symmetries_of(const ToolDesignReport& report);

}  // namespace oitrack
