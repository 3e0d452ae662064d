#pragma once
// Identification of unlabeled blobs (the Wiimote reports up to four points per
// camera with no identity): which blob is which marker, and the body pose.
// Used at start and after a loss, when no prediction is available.
//
//   1. Every blob is undistorted to a normalised ray (Camera::undistort_normalized).
//   2. Candidate 3D points: blob pairs of two cameras that satisfy the epipolar
//      constraint  ŷ_bᵀ E_ab ŷ_a = 0,  E_ab = [t_ab]× R_ab  (from the extrinsics (5)),
//      within `epipolar_px` (at least 4σ), triangulated with the full camera model.
//   3. Seeds: three markers on three blob-disjoint candidates. Distances only
//      prune: a candidate pair may stand for markers i, j when the sphere
//      ‖δ‖ = ‖Bm_i − Bm_j‖ comes within geometry_sigma of the pair's separation
//      in the Mahalanobis metric of the two triangulation covariances (which
//      scale with σ² and grow with the depth) plus the rig's own marker error.
//   4. Every seed is identified by the proper rigid fit: Umeyama (its SVD sign
//      correction makes it a rotation, never a reflection), Gauss–Newton on
//      the reprojection of its six blobs (outputs (14)–(17)), then every blob
//      is associated by nearest projection within a gate (markers seen by one
//      camera too) and the pose refined on them. A labeling is acceptable when
//      its χ² = Σ r²/σ_eff² passes the chi-square test (dof 2·n_obs − 6) at
//      `accept_prob`; σ_eff² = σ² + (f·σ_m/Z)² adds the rig's marker error
//      σ_m = geometry_tol_m/geometry_sigma seen at depth Z.
//   5. Priors remove labelings that the physics forbids: the LEDs must face
//      the cameras (`front_B`; the paper's sensor unit has the IMU "fixed to
//      the back"), and, when an accelerometer reading is given, R(q)·a_m must
//      point against the gravity G of the rig (a_m = R(q)ᵀ(v̇ − G) ≈ −R(q)ᵀG).
//      A facing guessed from the layout (no `front_B`) may be wrong for a
//      unit: when it leaves no acceptable labeling, the search runs again
//      without it (a declared `front_B` stands).
//      Far away and noisy, the tilt of a flat layout is barely seen and the
//      refinement can settle in the mirrored tilt: a labeling that fits the
//      blobs, with an attitude uncertain by degrees, and fails only the
//      gravity test is refined once more from its attitude turned onto gravity.
//   6. Labelings that give the same pose are one pose: no blob taken for two
//      different markers, and the poses within their covariances or three
//      markers triangulated on the same blobs (a marker hidden, a spurious
//      blob in a marker's place in one camera). The poses are
//      ranked by score = Σ r²/σ² + a penalty per blob left unexplained and per
//      marker predicted in an image but not seen. The best is the result
//      (ok) when no other acceptable pose scores within `ambiguity_margin`;
//      otherwise ok = false, ambiguous = true and `candidates` lists the
//      poses that fit equally well, best first: no label is better than a
//      wrong one, and the caller may decide with other knowledge.
//
// Symmetric marker layouts. A k-fold rotational symmetry of the marker set
// (the equilateral triangle: 120°) gives k poses that no image separates:
// ambiguous with k candidates, unless the gravity hint picks one. A planar
// layout's mirror symmetry is a proper rotation too (180° about the mirror
// line), which turns the LEDs away: the facing prior removes it. A non-planar
// mirror-symmetric layout is unique: a rotation cannot reflect. The rig-file
// example's triangle is isosceles and nearly equilateral (|m1m2| is 3 mm
// shorter): its 120° relabelings misplace the markers by only ≈ 1.5 mm, so
// beyond ≈ 0.7 m only a gravity hint separates them; pass `accel_B` when the
// tracker has it. optical/tool_design.hpp checks a layout for all this.
//
// Pose perturbation (as the RIEKF's right-invariant error): q_true = exp(θ/2)∗q̂
// with θ a rotation vector in C (δ = θ/2), p_true = p̂ + δp; cov is that of
// [δp; θ]. A unique result's cov is the profile's (optical/pose_profile.hpp):
// as wide as the reprojection cost leaves the attitude, where that is wider
// than the linearisation says; an ambiguous result's candidates keep the
// linearised one (a bank tells them apart by their innovations).
//
// Fixed size, no heap; the search is bounded (`max_seeds`), and a search cut
// short never claims a unique pose.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <optional>

#include "oitrack/model/camera.hpp"
#include "oitrack/model/geometry.hpp"
#include "oitrack/model/marker_facing.hpp"
#include "oitrack/model/measurement.hpp"
#include "oitrack/model/projection.hpp"
#include "oitrack/model/rig.hpp"

namespace oitrack {

using Mat6 = Eigen::Matrix<double, 6, 6>;
using Vec6 = Eigen::Matrix<double, 6, 1>;

/// Which way the LEDs may face.
enum class FacingPrior {
  None,   // no constraint
  Front,  // the sensor unit's front (front_B) faces the cameras (within about 95°)
};

/// A relabeling under which the layout maps onto itself, or nearly: marker i,
/// turned by R and moved by t (B; t the fit's, from the markers at hand),
/// lands where marker perm[i] is. For a pose (R̂, p̂) the twin is
/// (R̂Rᵀ, p̂ − R̂Rᵀt), which takes the blob of marker i for marker perm[i].
/// optical/tool_design.hpp finds them (ToolLabeling, symmetries_of).
struct MarkerSymmetry {
  std::array<int, kMaxMarkers> perm{};
  Mat3 R = Mat3::Identity();
};

struct IdentifyOptions {
  double epipolar_px = 3.0;       // gate on the distance to the epipolar line, px (at least 4σ is used)
  // The rig's own marker error: geometry_tol_m bounds it at geometry_sigma
  // standard deviations (σ_m = geometry_tol_m / geometry_sigma per coordinate).
  // It widens the distance pruning and enters σ_eff of the χ² test.
  double geometry_tol_m = 0.001;
  double geometry_sigma = 5.0;    // gate on the pairwise distances, in standard deviations
  double accept_prob = 0.9999;    // chi-square test of a labeling: χ² ≤ χ²_{2n−6}(accept_prob)
  double max_rms_px = 0.0;        // > 0: also bound the final reprojection RMS, px (0: the χ² test decides)
  double gate_px = 4.0;           // least association gate (blob to predicted marker), px; ≥ √χ²₂(accept_prob)·σ_eff
  // χ² (score) by which the best pose must beat any other acceptable one: a
  // likelihood ratio of e^8. At 3 m, 3 px and four spurious blobs near the
  // markers, the runner-up is nearly always a labeling that leaves one true
  // blob unexplained and 16–25 behind; a wider margin called those ambiguous
  // without making a wrong answer rarer (the few wrong ones win by more).
  double ambiguity_margin = 16.0;
  double unexplained_penalty = -1.0;  // score per blob left unexplained; < 0: (gate/σ)²
  double missing_penalty = 6.0;   // χ² per marker predicted inside an image but not seen
  int min_triangulated = 3;       // markers seen by two cameras needed for a pose (≥ 3)
  int max_iterations = 10;        // Gauss–Newton iterations per refinement
  int max_seeds = 6000;           // seeds evaluated at most (beyond: overflow, never a unique pose)
  FacingPrior facing = FacingPrior::Front;
  // The direction the LEDs face, in B. Zero: the direction from the IMU origin
  // to the markers' centroid, when that is close to the markers' plane normal
  // (within 30°; otherwise no facing prior is applied).
  Vec3 front_B = Vec3::Zero();
  // The unit's facing, when `rig` is a copy whose markers the online
  // calibration moved: a facing guessed from the rig file must not appear
  // (or flip) as the calibration moves the IMU nearer or farther from the
  // markers' plane. Unset: marker_facing(rig).
  std::optional<MarkerFacing> unit_facing;
  double facing_min = -0.1;       // least cos(front, line of sight to the cameras) a labeling may have
  // Accelerometer reading (specific force, m/s², in B) at this frame, or zero
  // for none. With the rig's gravity it removes labelings whose attitude puts
  // gravity more than gravity_tol_rad away from −R(q)·a_m.
  Vec3 accel_B = Vec3::Zero();
  std::optional<Vec3> gravity_C;  // overrides rig.gravity for that test
  double gravity_tol_rad = 0.5;   // ≈ 29°: lets a hand-held unit accelerate by ≈ 5 m/s²
  // The layout's (near-)symmetries (MarkerSymmetry, above; the caller keeps
  // them). A unique pose is checked against its twin under each: the search
  // need not have reached the twin's labeling (it explores the blob subsets
  // in its own order), yet the twin explains the same blobs as well.
  const MarkerSymmetry* symmetries = nullptr;
  int n_symmetries = 0;
};

constexpr int kMaxPoseCandidates = 8;

/// One pose that explains the blobs: an acceptable labeling (see the top of this file).
struct PoseCandidate {
  Quat q = Quat::Identity();  // body → C
  Vec3 p = Vec3::Zero();      // IMU origin in C, m
  Mat6 cov = Mat6::Zero();    // of [δp; θ], as Identification::cov
  double chi2 = 0.0;          // Σ r²/σ_eff² over obs (dof 2·n_obs − 6)
  double score = 0.0;         // Σ r²/σ² + penalties (lower is better)
  double rms_px = 0.0;        // per coordinate
  int markers_found = 0;
  int markers_triangulated = 0;
  int n_obs = 0;
  std::array<MarkerObs, kMaxMarkers * kMaxCameras> obs{};
};

/// The result of identify_markers. obs[0 .. n_obs) are the associated blobs.
struct Identification {
  bool ok = false;            // a unique pose: the fields below and candidates[0]
  Quat q = Quat::Identity();  // body → C
  Vec3 p = Vec3::Zero();      // IMU origin in C, m
  Mat6 cov = Mat6::Zero();    // of [δp; θ], q_true = exp(θ/2)∗q̂ (θ in C), m², rad²
  int n_obs = 0;
  std::array<MarkerObs, kMaxMarkers * kMaxCameras> obs{};
  double rms_px = 0.0;  // per coordinate
  int markers_found = 0;   // markers with at least one blob
  int markers_triangulated = 0;  // markers seen by at least two cameras
  int hypotheses = 0;      // seeds evaluated (diagnostics)
  bool ambiguous = false;  // ok = false because several distinct poses fit equally well (see candidates)
  double score_margin = 0.0;  // score gap from the best to the next distinct acceptable pose (inf: none)
  double chi2 = 0.0;          // Σ r²/σ_eff² of the result
  bool overflow = false;      // the search was cut short (max_seeds or a table full): ok = false
  // ok = false: a distinct labeling the χ² test rejects scores within
  // ambiguity_margin of the one it accepts (or better). n_candidates is 1.
  bool contested = false;
  // Two blob-disjoint epipolar pairs triangulate as far apart as two of the
  // markers (within the pruning's tolerance): the tool is likely in view,
  // if only partly, whether or not a pose was found.
  bool marker_pair = false;
  // ok: n_candidates = 1 and candidates[0] is the pose above. ambiguous: the
  // distinct acceptable poses within ambiguity_margin of the best, best first
  // (at most kMaxPoseCandidates). Otherwise 0.
  int n_candidates = 0;
  std::array<PoseCandidate, kMaxPoseCandidates> candidates{};
};

/// Gauss–Newton pose refinement on the reprojection error.
struct PoseRefinement {
  bool ok = false;
  Quat q = Quat::Identity();
  Vec3 p = Vec3::Zero();
  Mat6 cov = Mat6::Zero();  // σ²(JᵀJ)⁻¹ of [δp; θ]
  double chi2 = 0.0;        // Σ r²/σ²
  double rms_px = 0.0;
};

namespace detail {

/// Reprojection of marker `m` in camera `c` for the pose (q, p), with the
/// Jacobian with respect to [δp; θ] if J is given.
inline bool project_marker(const Rig& rig, int m, int c, const Mat3& R, const Vec3& p, Vec2* px,
                           Eigen::Matrix<double, 2, 6>* J = nullptr) {
  const Vec3 Rm = R * rig.markers[static_cast<std::size_t>(m)];
  Mat23 JR;
  if (!project_point(rig.cameras[static_cast<std::size_t>(c)], rig.extrinsics[static_cast<std::size_t>(c)], p + Rm,
                     px, J ? &JR : nullptr))  // (14), (5)
    return false;
  if (J) {
    J->leftCols<3>() = JR;
    J->rightCols<3>() = -JR * skew(Rm);  // d(R m)/dθ = −[R m]× for R ← exp(θ)R
  }
  return true;
}

/// The reprojection cost Σ‖y − ŷ‖² of obs[0 .. n) at the pose (R, p), with the
/// Gauss–Newton normal equations JᵀJ and Jᵀr in [δp; θ] if H and g are given.
/// false when a marker is behind a camera or the cost is not finite.
inline bool reprojection_cost(const Rig& rig, const MarkerObs* obs, int n, const Mat3& R, const Vec3& p, double* cost,
                              Mat6* H = nullptr, Vec6* g = nullptr) {
  if (H) {
    H->setZero();
    g->setZero();
  }
  *cost = 0.0;
  for (int k = 0; k < n; ++k) {
    Vec2 px;
    Eigen::Matrix<double, 2, 6> J;
    if (!project_marker(rig, obs[k].marker, obs[k].camera, R, p, &px, H ? &J : nullptr)) return false;
    const Vec2 r = obs[k].px - px;
    *cost += r.squaredNorm();
    if (H) {
      H->noalias() += J.transpose() * J;
      g->noalias() += J.transpose() * r;
    }
  }
  return std::isfinite(*cost);
}

}  // namespace detail

/// Refines (q, p) on the associated observations by Gauss–Newton with step
/// halving. ok = false when the pose is not observable (fewer than 3
/// observations or an ill-conditioned JᵀJ), a marker is behind a camera, or
/// the iteration fails.
PoseRefinement refine_pose(const Rig& rig, const MarkerObs* obs, int n, double pixel_noise, const Quat& q0,
                           const Vec3& p0, int max_iterations = 10, bool with_cov = true);

/// Associates blobs with markers by nearest projection of the pose (q, p):
/// per camera, (marker, blob) pairs closer than gate_px are taken greedily
/// from the closest, each marker and blob at most once. Writes up to max_out
/// observations to out (and the blob indices to blob_index if given); returns
/// their number.
int associate_with_pose(const Rig& rig, const BlobSet& blobs, const Quat& q, const Vec3& p, double gate_px,
                        MarkerObs* out, int max_out, int* blob_index = nullptr);

/// Identifies the markers among unlabeled blobs (see the top of this file).
/// pixel_noise σ scales the covariance and the χ² test. ok = false when no
/// acceptable pose with at least `min_triangulated` markers triangulated is
/// found, when several distinct poses fit equally well (ambiguous, with the
/// candidates), or when the search was cut short (overflow).
Identification identify_markers(const Rig& rig, const BlobSet& blobs, double pixel_noise,
                                const IdentifyOptions& opt = {});

/// Candidate i of an ambiguous identification as a unique result, for a
/// caller that decided among them by other knowledge (the tracker's
/// prediction, or a bank of hypotheses: filter/hypothesis_bank.hpp).
inline Identification candidate_identification(const Identification& id, int i) {
  const PoseCandidate& c = id.candidates[static_cast<std::size_t>(i)];
  Identification r;
  r.ok = true;
  r.q = c.q;
  r.p = c.p;
  r.cov = c.cov;
  r.n_obs = c.n_obs;
  r.obs = c.obs;
  r.rms_px = c.rms_px;
  r.markers_found = c.markers_found;
  r.markers_triangulated = c.markers_triangulated;
  r.hypotheses = id.hypotheses;
  r.chi2 = c.chi2;
  r.score_margin = 0.0;
  r.n_candidates = 1;
  r.candidates[0] = c;
  return r;
}

}  // namespace oitrack
