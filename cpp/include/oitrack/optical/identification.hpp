#pragma once
// Identification of unlabeled blobs (the Wiimote reports up to four points per
// camera with no identity): which blob is which marker, and the body pose.
// Used at start and after a loss, when no prediction is available.
//
//   1. Every blob is undistorted to a normalised ray (Camera::undistort_normalized).
//   2. Candidate 3D points: blob pairs of two cameras that satisfy the epipolar
//      constraint  ŷ_bᵀ E_ab ŷ_a = 0,  E_ab = [t_ab]× R_ab  (from the extrinsics (5)),
//      within `epipolar_px`, triangulated with the full camera model.
//   3. Hypotheses: injective maps marker → candidate (markers may be hidden)
//      whose pairwise distances match the rig's ‖Bm_i − Bm_j‖ (within
//      geometry_sigma in the Mahalanobis metric of the two triangulation
//      covariances, plus geometry_tol_m for the rig's own error), at least
//      three markers triangulated.
//   4. Each hypothesis: pose by Umeyama (fit_pose), Gauss–Newton on the
//      reprojection error of its blobs, then every blob is associated by nearest
//      projection within a gate (markers seen by one camera too) and the pose
//      refined again; the score is χ² plus a penalty per blob left unexplained
//      and per marker predicted in an image but not seen.
//   5. Priors remove labelings that the physics forbids: the LEDs must face
//      the cameras (`front_B`; the paper's sensor unit has the IMU "fixed to
//      the back"), and, when an accelerometer reading is given, R(q)·a_m must
//      point against the gravity G of the rig (a_m = R(q)ᵀ(v̇ − G) ≈ −R(q)ᵀG).
//      The best remaining labeling wins only if no conflicting one scores
//      within `ambiguity_margin`; otherwise ok = false: no label is better
//      than a wrong one.
//
// Symmetric marker layouts. The rig-file example's triangle is isosceles
// (|m0m1| = |m0m2|) and nearly equilateral (|m1m2| is 3 mm shorter): its
// mirror labeling (180° about the symmetry axis) places the markers exactly
// where the true one does, and the two 120° relabelings misplace them by only
// ≈ 1.5 mm. The facing prior removes the mirror; only a gravity hint (or a
// closer range) separates the rotated ones, so pass `accel_B` when the
// tracker has it.
//
// Pose perturbation (as the RIEKF's right-invariant error): q_true = exp(θ/2)∗q̂
// with θ a rotation vector in C (δ = θ/2), p_true = p̂ + δp; cov is that of
// [δp; θ].
//
// Fixed size, no heap.
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <optional>

#include "oitrack/model/camera.hpp"
#include "oitrack/model/geometry.hpp"
#include "oitrack/model/measurement.hpp"
#include "oitrack/model/rig.hpp"
#include "oitrack/optical/absolute_orientation.hpp"
#include "oitrack/optical/triangulation.hpp"

namespace oitrack {

using Mat6 = Eigen::Matrix<double, 6, 6>;
using Vec6 = Eigen::Matrix<double, 6, 1>;

/// Which way the LEDs may face.
enum class FacingPrior {
  None,   // no constraint
  Front,  // the sensor unit's front (front_B) faces the cameras (within about 95°)
};

struct IdentifyOptions {
  double epipolar_px = 3.0;       // gate on the distance to the epipolar line, px (at least 4σ is used)
  double geometry_tol_m = 0.004;  // error allowed in the rig's marker distances (noise-free data), m
  double geometry_sigma = 4.0;    // gate on the pairwise distances, in standard deviations
  double max_rms_px = 2.0;        // final reprojection RMS bound, px
  double gate_px = 4.0;           // association gate (blob to predicted marker), px (at least 4σ is used)
  double ambiguity_margin = 25.0; // χ² by which the best labeling must beat any conflicting one
  double unexplained_penalty = -1.0;  // χ² per blob left unexplained; < 0: (gate/σ)²
  double missing_penalty = 6.0;   // χ² per marker predicted inside an image but not seen
  int min_triangulated = 3;       // markers seen by two cameras needed for a pose (≥ 3)
  int max_iterations = 10;        // Gauss–Newton iterations per refinement
  FacingPrior facing = FacingPrior::Front;
  // The direction the LEDs face, in B. Zero: the direction from the IMU origin
  // to the markers' centroid, when that is close to the markers' plane normal
  // (within 30°; otherwise no facing prior is applied).
  Vec3 front_B = Vec3::Zero();
  double facing_min = -0.1;       // least cos(front, line of sight to the cameras) a labeling may have
  // Accelerometer reading (specific force, m/s², in B) at this frame, or zero
  // for none. With the rig's gravity it removes labelings whose attitude puts
  // gravity more than gravity_tol_rad away from −R(q)·a_m.
  Vec3 accel_B = Vec3::Zero();
  std::optional<Vec3> gravity_C;  // overrides rig.gravity for that test
  double gravity_tol_rad = 0.5;   // ≈ 29°: lets a hand-held unit accelerate by ≈ 5 m/s²
};

/// The result of identify_markers. obs[0 .. n_obs) are the associated blobs.
struct Identification {
  bool ok = false;
  Quat q = Quat::Identity();  // body → C
  Vec3 p = Vec3::Zero();      // IMU origin in C, m
  Mat6 cov = Mat6::Zero();    // of [δp; θ], q_true = exp(θ/2)∗q̂ (θ in C), m², rad²
  int n_obs = 0;
  std::array<MarkerObs, kMaxMarkers * kMaxCameras> obs{};
  double rms_px = 0.0;  // per coordinate
  int markers_found = 0;   // markers with at least one blob
  int markers_triangulated = 0;  // markers seen by at least two cameras
  int hypotheses = 0;      // labelings evaluated (diagnostics)
  bool ambiguous = false;  // ok = false because two labelings fit equally well
  double score_margin = 0.0;  // χ² gap to the best conflicting labeling (inf: none)
  double chi2 = 0.0;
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
  const Extrinsic& e = rig.extrinsics[static_cast<std::size_t>(c)];
  const Vec3 Rm = R * rig.markers[static_cast<std::size_t>(m)];
  const Vec3 X = e.apply(p + Rm);  // (14), (5)
  Mat23 Jp;
  if (!rig.cameras[static_cast<std::size_t>(c)].project(X, px, J ? &Jp : nullptr)) return false;
  if (J) {
    const Mat23 JR = Jp * e.R;
    J->leftCols<3>() = JR;
    J->rightCols<3>() = -JR * skew(Rm);  // d(R m)/dθ = −[R m]× for R ← exp(θ)R
  }
  return true;
}

}  // namespace detail

/// Refines (q, p) on the associated observations by Gauss–Newton with step
/// halving. ok = false when the pose is not observable (fewer than 3
/// observations or an ill-conditioned JᵀJ), a marker is behind a camera, or
/// the iteration fails.
inline PoseRefinement refine_pose(const Rig& rig, const MarkerObs* obs, int n, double pixel_noise, const Quat& q0,
                                  const Vec3& p0, int max_iterations = 10, bool with_cov = true) {
  PoseRefinement out;
  out.q = q0.normalized();
  out.p = p0;
  if (n < 3 || !(pixel_noise > 0.0)) return out;
  const double s2 = pixel_noise * pixel_noise;
  auto evaluate = [&](const Quat& q, const Vec3& p, Mat6* H, Vec6* g, double* cost) {
    const Mat3 R = q.toRotationMatrix();
    if (H) H->setZero();
    if (g) g->setZero();
    *cost = 0.0;
    for (int k = 0; k < n; ++k) {
      Vec2 px;
      Eigen::Matrix<double, 2, 6> J;
      if (!detail::project_marker(rig, obs[k].marker, obs[k].camera, R, p, &px, H ? &J : nullptr)) return false;
      const Vec2 r = obs[k].px - px;
      *cost += r.squaredNorm();
      if (H) {
        H->noalias() += J.transpose() * J;
        g->noalias() += J.transpose() * r;
      }
    }
    return std::isfinite(*cost);
  };
  Mat6 H;
  Vec6 g;
  double cost = 0.0;
  if (!evaluate(out.q, out.p, &H, &g, &cost)) return out;
  for (int it = 0; it < max_iterations; ++it) {
    const Eigen::LDLT<Mat6> ldlt(H);
    if (ldlt.info() != Eigen::Success) return out;
    Vec6 dx = ldlt.solve(g);
    if (!dx.allFinite()) return out;
    // Converged: the step moves nothing by more than 0.1 µm or 0.1 µrad.
    if (dx.lpNorm<Eigen::Infinity>() < 1e-7) break;
    bool accepted = false;
    for (int h = 0; h < 10 && !accepted; ++h) {
      const Quat q2 = (rotvec_to_quat(dx.tail<3>()) * out.q).normalized();  // q ← exp(θ/2)∗q
      const Vec3 p2 = out.p + dx.head<3>();
      double c2 = 0.0;
      if (evaluate(q2, p2, nullptr, nullptr, &c2) && c2 <= cost * (1.0 + 1e-12) + 1e-24) {
        out.q = q2;
        out.p = p2;
        accepted = true;
      } else {
        dx *= 0.5;
      }
    }
    if (!accepted) break;  // no decrease along the Gauss–Newton direction: at the minimum
    if (!evaluate(out.q, out.p, &H, &g, &cost)) return out;
  }
  out.chi2 = cost / s2;
  out.rms_px = std::sqrt(cost / (2.0 * n));
  // Observability: the normal matrix must be well conditioned.
  const Eigen::LDLT<Mat6> ldlt(H);
  const Vec6 d = ldlt.vectorD();
  if (ldlt.info() != Eigen::Success || !(d.minCoeff() > 1e-12 * d.maxCoeff()) || !(d.minCoeff() > 0.0)) return out;
  if (with_cov) out.cov = s2 * ldlt.solve(Mat6::Identity());
  out.ok = out.q.coeffs().allFinite() && out.p.allFinite();
  return out;
}

/// Associates blobs with markers by nearest projection of the pose (q, p):
/// per camera, (marker, blob) pairs closer than gate_px are taken greedily
/// from the closest, each marker and blob at most once. Writes up to max_out
/// observations to out (and the blob indices to blob_index if given); returns
/// their number.
inline int associate_with_pose(const Rig& rig, const BlobSet& blobs, const Quat& q, const Vec3& p, double gate_px,
                               MarkerObs* out, int max_out, int* blob_index = nullptr) {
  const Mat3 R = q.normalized().toRotationMatrix();
  const int nm = rig.n_markers(), nc = rig.n_cameras();
  struct Pair {
    double d2;
    int marker, blob;
  };
  std::array<Pair, kMaxMarkers * kMaxBlobs> pairs;
  int n_out = 0;
  for (int c = 0; c < nc; ++c) {
    Vec2 pred[kMaxMarkers];
    bool vis[kMaxMarkers];
    for (int m = 0; m < nm; ++m) vis[m] = detail::project_marker(rig, m, c, R, p, &pred[m]);
    int np = 0;
    for (int b = 0; b < blobs.n; ++b) {
      const Blob& bl = blobs.blobs[static_cast<std::size_t>(b)];
      if (bl.camera != c) continue;
      for (int m = 0; m < nm; ++m) {
        if (!vis[m]) continue;
        const double d2 = (bl.px - pred[m]).squaredNorm();
        if (d2 < gate_px * gate_px) pairs[static_cast<std::size_t>(np++)] = Pair{d2, m, b};
      }
    }
    std::sort(pairs.begin(), pairs.begin() + np, [](const Pair& a, const Pair& b) { return a.d2 < b.d2; });
    bool used_m[kMaxMarkers] = {false};
    std::array<bool, kMaxBlobs> used_b{};
    for (int k = 0; k < np && n_out < max_out; ++k) {
      const Pair& pr = pairs[static_cast<std::size_t>(k)];
      if (used_m[pr.marker] || used_b[static_cast<std::size_t>(pr.blob)]) continue;
      used_m[pr.marker] = true;
      used_b[static_cast<std::size_t>(pr.blob)] = true;
      out[n_out] = MarkerObs{pr.marker, c, blobs.blobs[static_cast<std::size_t>(pr.blob)].px};
      if (blob_index) blob_index[n_out] = pr.blob;
      ++n_out;
    }
  }
  return n_out;
}

namespace detail {

constexpr int kMaxIdCandidates = 64;

/// The range [lo, hi] of lengths D for which the sphere ‖δ'‖ = D comes within
/// k Mahalanobis units of δ ~ N(δ, Σ + (tol/k)² I). The nearest point is
/// δ'(μ) = (I + μΣ)⁻¹δ (Lagrange; μ ∈ (−1/λ_max, 0) for D > ‖δ‖, μ > 0 for
/// D < ‖δ‖); D and the cost are monotone in μ on each side, so each bound is a
/// one-dimensional root.
inline void distance_range(const Vec3& delta, const Mat3& cov, double tol, double k, double* lo, double* hi) {
  const Mat3 S = cov + (tol / k) * (tol / k) * Mat3::Identity();
  Eigen::SelfAdjointEigenSolver<Mat3> es;
  es.computeDirect(S);
  const Vec3 lam = es.eigenvalues().cwiseMax(1e-18);
  const Vec3 d = es.eigenvectors().transpose() * delta;
  auto cost = [&](double mu) {  // Mahalanobis² of δ − δ'(μ)
    double c = 0.0;
    for (int a = 0; a < 3; ++a) {
      const double f = mu * lam[a] / (1.0 + mu * lam[a]);
      c += d[a] * d[a] * f * f / lam[a];
    }
    return c;
  };
  auto length = [&](double mu) {
    double l = 0.0;
    for (int a = 0; a < 3; ++a) l += d[a] * d[a] / ((1.0 + mu * lam[a]) * (1.0 + mu * lam[a]));
    return std::sqrt(l);
  };
  const double k2 = k * k;
  // Upper bound: μ from 0 down towards −1/λ_max, where the cost grows without bound.
  {
    double a = 0.0, b = -1.0 / lam.maxCoeff();
    for (int it = 0; it < 30; ++it) {
      const double m = 0.5 * (a + b);
      (cost(m) > k2 ? b : a) = m;
    }
    *hi = length(a);
  }
  // Lower bound: μ from 0 up; the cost tends to δᵀΣ⁻¹δ (the two points could coincide).
  {
    double inf_cost = 0.0;
    for (int a = 0; a < 3; ++a) inf_cost += d[a] * d[a] / lam[a];
    if (inf_cost <= k2) {
      *lo = 0.0;
    } else {
      double a = 0.0, b = 1.0 / lam.minCoeff();
      while (cost(b) < k2) b *= 4.0;
      for (int it = 0; it < 30; ++it) {
        const double m = 0.5 * (a + b);
        (cost(m) > k2 ? b : a) = m;
      }
      *lo = length(a);
    }
  }
}
constexpr int kMaxIdHypotheses = 48;

struct IdCandidate {
  Vec3 X;
  Mat3 cov;
  int blob_a, blob_b;
};

/// A labeling: blob index per (marker, camera), −1 when none.
struct IdLabeling {
  std::array<std::int8_t, kMaxMarkers * kMaxCameras> blob;
  void clear() { blob.fill(-1); }
  std::int8_t& at(int m, int c) { return blob[static_cast<std::size_t>(m * kMaxCameras + c)]; }
  std::int8_t at(int m, int c) const { return blob[static_cast<std::size_t>(m * kMaxCameras + c)]; }
};

/// True when two labelings disagree somewhere both define (a blob given to
/// different markers, or a marker given different blobs in one camera).
inline bool labelings_conflict(const IdLabeling& a, const IdLabeling& b, int nm, int nc) {
  for (int m = 0; m < nm; ++m)
    for (int c = 0; c < nc; ++c) {
      const int x = a.at(m, c), y = b.at(m, c);
      if (x < 0 || y < 0) continue;
      if (x != y) return true;
    }
  // A blob that a labels as m and b labels as m' ≠ m.
  for (int m = 0; m < nm; ++m)
    for (int c = 0; c < nc; ++c) {
      const int x = a.at(m, c);
      if (x < 0) continue;
      for (int m2 = 0; m2 < nm; ++m2)
        if (m2 != m && b.at(m2, c) == x) return true;
    }
  return false;
}

struct IdHypothesis {
  IdLabeling lab;
  Quat q;
  Vec3 p;
  double score, chi2, rms;
  int n_obs, found, triangulated;
  double facing;  // cos of the angle between the front and the direction to the cameras
};

struct IdSearch {
  const Rig* rig;
  const BlobSet* blobs;
  const IdentifyOptions* opt;
  double sigma, gate;
  int nm, nc, nblobs_valid;
  int ncand;
  std::array<IdCandidate, kMaxIdCandidates> cand;
  // Candidate-pair distances and their standard deviations.
  // Range [lo, hi] of rig distances compatible with each candidate pair.
  std::array<float, kMaxIdCandidates * kMaxIdCandidates> dlo, dhi;
  std::array<double, kMaxMarkers * kMaxMarkers> D;  // rig marker distances
  std::array<int, kMaxMarkers> assign;
  int nhyp = 0;
  std::array<IdHypothesis, kMaxIdHypotheses> hyp;
  long nodes = 0;
  bool overflow = false;
  Vec3 front_B, centroid_B, cam_centre, accel_B, gravity_C;
  bool use_facing = false, use_gravity = false;

  bool compatible(int m, int k) const {
    const IdCandidate& ck = cand[static_cast<std::size_t>(k)];
    for (int j = 0; j < m; ++j) {
      const int kj = assign[static_cast<std::size_t>(j)];
      if (kj < 0) continue;
      if (kj == k) return false;
      const IdCandidate& cj = cand[static_cast<std::size_t>(kj)];
      if (cj.blob_a == ck.blob_a || cj.blob_a == ck.blob_b || cj.blob_b == ck.blob_a || cj.blob_b == ck.blob_b)
        return false;
      const std::size_t ij = static_cast<std::size_t>(k * kMaxIdCandidates + kj);
      const double Dmj = D[static_cast<std::size_t>(m * kMaxMarkers + j)];
      if (Dmj < static_cast<double>(dlo[ij]) || Dmj > static_cast<double>(dhi[ij])) return false;
    }
    return true;
  }

  void search(int m, int count) {
    if (++nodes > 200000) {
      overflow = true;
      return;
    }
    if (count + (nm - m) < opt->min_triangulated) return;
    if (m == nm) {
      // Only maximal assignments: a skipped marker with a compatible
      // candidate left is explored on the branch that takes it.
      for (int j = 0; j < nm; ++j) {
        if (assign[static_cast<std::size_t>(j)] >= 0) continue;
        for (int k = 0; k < ncand; ++k) {
          bool ok = true;
          // compatible() checks only markers before j; check all assigned ones here.
          const IdCandidate& ck = cand[static_cast<std::size_t>(k)];
          for (int i = 0; i < nm && ok; ++i) {
            const int ki = assign[static_cast<std::size_t>(i)];
            if (ki < 0) continue;
            if (ki == k) ok = false;
            const IdCandidate& ci = cand[static_cast<std::size_t>(ki)];
            if (ci.blob_a == ck.blob_a || ci.blob_a == ck.blob_b || ci.blob_b == ck.blob_a ||
                ci.blob_b == ck.blob_b)
              ok = false;
            if (!ok) break;
            const std::size_t ij = static_cast<std::size_t>(k * kMaxIdCandidates + ki);
            const double Dij = D[static_cast<std::size_t>(i * kMaxMarkers + j)];
            if (Dij < static_cast<double>(dlo[ij]) || Dij > static_cast<double>(dhi[ij])) ok = false;
          }
          if (ok) return;  // not maximal
        }
      }
      evaluate();
      return;
    }
    for (int k = 0; k < ncand && !overflow; ++k) {
      if (!compatible(m, k)) continue;
      assign[static_cast<std::size_t>(m)] = k;
      search(m + 1, count + 1);
    }
    assign[static_cast<std::size_t>(m)] = -1;
    search(m + 1, count);
  }

  // The priors: false when the pose (q, p) is impossible. slack loosens them
  // for the coarse Umeyama pose.
  bool plausible(const Mat3& R, const Vec3& p, double slack, double* facing) const {
    *facing = 0.0;
    if (use_facing) {
      const Vec3 f = R * front_B;
      const Vec3 los = cam_centre - (p + R * centroid_B);
      *facing = f.dot(los) / (f.norm() * los.norm());
      if (*facing < opt->facing_min - slack) return false;
    }
    if (use_gravity) {
      const Vec3 up = R * accel_B;  // ≈ −G when the unit does not accelerate
      const double c = -up.dot(gravity_C) / (up.norm() * gravity_C.norm());
      if (std::acos(std::clamp(c, -1.0, 1.0)) > opt->gravity_tol_rad + slack) return false;
    }
    return true;
  }

  // Labeling, pose and score of the current assignment.
  void evaluate() {
    const Rig& r = *rig;
    Vec3 body[kMaxMarkers], cam[kMaxMarkers];
    MarkerObs obs[kMaxMarkers * kMaxCameras];
    int bidx[kMaxMarkers * kMaxCameras];
    int nb = 0, no = 0;
    for (int m = 0; m < nm; ++m) {
      const int k = assign[static_cast<std::size_t>(m)];
      if (k < 0) continue;
      const IdCandidate& c = cand[static_cast<std::size_t>(k)];
      body[nb] = r.markers[static_cast<std::size_t>(m)];
      cam[nb] = c.X;
      ++nb;
      for (int b : {c.blob_a, c.blob_b}) {
        const Blob& bl = blobs->blobs[static_cast<std::size_t>(b)];
        bidx[no] = b;
        obs[no++] = MarkerObs{m, bl.camera, bl.px};
      }
    }
    const PoseFit fit = fit_pose(body, cam, nb);
    if (!fit.ok) return;
    double facing = 0.0;
    if (!plausible(fit.q.toRotationMatrix(), fit.p, 0.2, &facing)) return;
    PoseRefinement ref = refine_pose(r, obs, no, sigma, fit.q, fit.p, opt->max_iterations, false);
    if (!ref.ok) return;
    // The hypothesis' own blobs must fit.
    Mat3 R = ref.q.toRotationMatrix();
    for (int k = 0; k < no; ++k) {
      Vec2 px;
      if (!detail::project_marker(r, obs[k].marker, obs[k].camera, R, ref.p, &px)) return;
      if ((px - obs[k].px).squaredNorm() > gate * gate) return;
    }
    // Associate every blob by the refined pose and refine again, until the
    // association no longer changes.
    for (int round = 0; round < 3; ++round) {
      MarkerObs obs2[kMaxMarkers * kMaxCameras];
      int bidx2[kMaxMarkers * kMaxCameras];
      const int no2 = associate_with_pose(r, *blobs, ref.q, ref.p, gate, obs2, kMaxMarkers * kMaxCameras, bidx2);
      bool same = no2 == no;
      for (int k = 0; k < no2 && same; ++k) {
        bool found = false;
        for (int j = 0; j < no && !found; ++j) found = bidx[j] == bidx2[k] && obs[j].marker == obs2[k].marker;
        same = found;
      }
      if (same && round > 0) break;
      no = no2;
      std::copy(obs2, obs2 + no2, obs);
      std::copy(bidx2, bidx2 + no2, bidx);
      if (same) break;  // the hypothesis' blobs are all there is: already refined on them
      const PoseRefinement r2 = refine_pose(r, obs, no, sigma, ref.q, ref.p, opt->max_iterations, false);
      if (!r2.ok) return;
      ref = r2;
    }
    R = ref.q.toRotationMatrix();
    if (!plausible(R, ref.p, 0.0, &facing)) return;
    // Final labeling, checks and score.
    IdHypothesis h;
    h.lab.clear();
    int per_marker[kMaxMarkers] = {0};
    double chi2 = 0.0;
    int kept = 0;
    for (int k = 0; k < no; ++k) {
      Vec2 px;
      if (!detail::project_marker(r, obs[k].marker, obs[k].camera, R, ref.p, &px)) return;
      const double e2 = (px - obs[k].px).squaredNorm();
      if (e2 > gate * gate) continue;  // drifted out of the gate in the last refinement
      chi2 += e2 / (sigma * sigma);
      h.lab.at(obs[k].marker, obs[k].camera) = static_cast<std::int8_t>(bidx[k]);
      ++per_marker[obs[k].marker];
      ++kept;
    }
    int found = 0, tri = 0, missing = 0;
    for (int m = 0; m < nm; ++m) {
      found += per_marker[m] > 0;
      tri += per_marker[m] >= 2;
      for (int c = 0; c < nc; ++c) {
        if (h.lab.at(m, c) >= 0) continue;
        Vec2 px;
        if (detail::project_marker(r, m, c, R, ref.p, &px) && r.cameras[static_cast<std::size_t>(c)].in_image(px))
          ++missing;
      }
    }
    if (tri < opt->min_triangulated) return;
    h.q = ref.q;
    h.p = ref.p;
    h.chi2 = chi2;
    h.rms = std::sqrt(chi2 * sigma * sigma / (2.0 * std::max(kept, 1)));
    h.n_obs = kept;
    h.found = found;
    h.triangulated = tri;
    const double lambda = opt->unexplained_penalty >= 0.0 ? opt->unexplained_penalty : (gate * gate) / (sigma * sigma);
    h.score = chi2 + lambda * (nblobs_valid - kept) + opt->missing_penalty * missing;
    h.facing = facing;
    // Same labeling as one seen before: keep the better score.
    for (int i = 0; i < nhyp; ++i) {
      if (hyp[static_cast<std::size_t>(i)].lab.blob == h.lab.blob) {
        if (h.score < hyp[static_cast<std::size_t>(i)].score) hyp[static_cast<std::size_t>(i)] = h;
        return;
      }
    }
    if (nhyp < kMaxIdHypotheses)
      hyp[static_cast<std::size_t>(nhyp++)] = h;
    else
      overflow = true;
  }
};

}  // namespace detail

/// Identifies the markers among unlabeled blobs (see the top of this file).
/// pixel_noise σ scales the covariance and the χ² score. ok = false when no
/// pose with at least `min_triangulated` markers triangulated is found, when
/// the best labeling fits worse than max_rms_px, or when it is ambiguous.
inline Identification identify_markers(const Rig& rig, const BlobSet& blobs, double pixel_noise,
                                       const IdentifyOptions& opt = {}) {
  Identification out;
  const int nc = rig.n_cameras(), nm = rig.n_markers();
  if (nc < 2 || nc > kMaxCameras || nm < 3 || nm > kMaxMarkers || !(pixel_noise > 0.0)) return out;
  detail::IdSearch S;
  S.rig = &rig;
  S.blobs = &blobs;
  S.opt = &opt;
  S.sigma = pixel_noise;
  S.gate = std::max(opt.gate_px, 4.0 * pixel_noise);
  S.nm = nm;
  S.nc = nc;
  const double epi_gate = std::max(opt.epipolar_px, 4.0 * pixel_noise);

  // 1. Undistorted rays.
  std::array<Vec2, kMaxBlobs> xn;
  std::array<bool, kMaxBlobs> valid{};
  S.nblobs_valid = 0;
  for (int b = 0; b < blobs.n; ++b) {
    const Blob& bl = blobs.blobs[static_cast<std::size_t>(b)];
    valid[static_cast<std::size_t>(b)] = bl.camera >= 0 && bl.camera < nc && bl.px.allFinite() &&
                                         rig.cameras[static_cast<std::size_t>(bl.camera)].undistort_normalized(
                                             bl.px, &xn[static_cast<std::size_t>(b)]);
    S.nblobs_valid += valid[static_cast<std::size_t>(b)];
  }

  // 2. Candidates from epipolar-consistent pairs.
  S.ncand = 0;
  TriangulateOptions topt;
  topt.max_rms_px = std::max(opt.max_rms_px, 2.0 * pixel_noise) * 2.0;
  for (int ca = 0; ca < nc; ++ca)
    for (int cb = ca + 1; cb < nc; ++cb) {
      const Extrinsic& ea = rig.extrinsics[static_cast<std::size_t>(ca)];
      const Extrinsic& eb = rig.extrinsics[static_cast<std::size_t>(cb)];
      const Mat3 Rab = eb.R * ea.R.transpose();
      const Vec3 tab = eb.T - Rab * ea.T;
      const Mat3 E = skew(tab) * Rab;  // x_bᵀ E x_a = 0
      const double fa = rig.cameras[static_cast<std::size_t>(ca)].fx;
      const double fb = rig.cameras[static_cast<std::size_t>(cb)].fx;
      for (int a = 0; a < blobs.n; ++a) {
        if (!valid[static_cast<std::size_t>(a)] || blobs.blobs[static_cast<std::size_t>(a)].camera != ca) continue;
        const Vec3 ya = xn[static_cast<std::size_t>(a)].homogeneous();
        const Vec3 la = E * ya;  // epipolar line in b
        for (int b = 0; b < blobs.n; ++b) {
          if (!valid[static_cast<std::size_t>(b)] || blobs.blobs[static_cast<std::size_t>(b)].camera != cb) continue;
          const Vec3 yb = xn[static_cast<std::size_t>(b)].homogeneous();
          const Vec3 lb = E.transpose() * yb;  // epipolar line in a
          const double alg = yb.dot(la);
          const double db = std::abs(alg) / std::max(la.head<2>().norm(), 1e-300) * fb;
          const double da = std::abs(alg) / std::max(lb.head<2>().norm(), 1e-300) * fa;
          if (std::max(da, db) > epi_gate) continue;
          const MarkerObs pair[2] = {MarkerObs{0, ca, blobs.blobs[static_cast<std::size_t>(a)].px},
                                     MarkerObs{0, cb, blobs.blobs[static_cast<std::size_t>(b)].px}};
          const Triangulated t = triangulate(rig, pair, 2, pixel_noise, topt);
          if (!t.ok) continue;
          if (S.ncand >= detail::kMaxIdCandidates) {
            S.overflow = true;
            continue;
          }
          S.cand[static_cast<std::size_t>(S.ncand++)] = detail::IdCandidate{t.X, t.cov, a, b};
        }
      }
    }
  if (S.ncand < opt.min_triangulated) return out;

  // Which rig distances each candidate pair can have: D is compatible when
  // the nearest (X_i', X_j') with ‖X_i' − X_j'‖ = D is within geometry_sigma
  // in the Mahalanobis metric of Σ_i + Σ_j (+ (geometry_tol_m/geometry_sigma)² I
  // for the rig's own calibration error). Depth errors of several mm at 1.5 m
  // tilt the separation far from linear, so the constraint is solved exactly.
  for (int i = 0; i < S.ncand; ++i)
    for (int j = 0; j < i; ++j) {
      const detail::IdCandidate &ci = S.cand[static_cast<std::size_t>(i)], &cj = S.cand[static_cast<std::size_t>(j)];
      double lo = 0.0, hi = 0.0;
      detail::distance_range(ci.X - cj.X, ci.cov + cj.cov, opt.geometry_tol_m, opt.geometry_sigma, &lo, &hi);
      const std::size_t ij = static_cast<std::size_t>(i * detail::kMaxIdCandidates + j);
      const std::size_t ji = static_cast<std::size_t>(j * detail::kMaxIdCandidates + i);
      S.dlo[ij] = S.dlo[ji] = static_cast<float>(lo);
      S.dhi[ij] = S.dhi[ji] = static_cast<float>(hi);
    }
  for (int i = 0; i < nm; ++i)
    for (int j = 0; j < nm; ++j)
      S.D[static_cast<std::size_t>(i * kMaxMarkers + j)] =
          (rig.markers[static_cast<std::size_t>(i)] - rig.markers[static_cast<std::size_t>(j)]).norm();

  // Priors.
  S.centroid_B = Vec3::Zero();
  for (const Vec3& m : rig.markers) S.centroid_B += m;
  S.centroid_B /= nm;
  S.use_facing = false;
  if (opt.facing == FacingPrior::Front) {
    if (opt.front_B.norm() > 0.0) {
      S.front_B = opt.front_B;
      S.use_facing = true;
    } else {
      // The markers' plane normal: the least-variance principal axis.
      Mat3 C = Mat3::Zero();
      for (const Vec3& m : rig.markers) C += (m - S.centroid_B) * (m - S.centroid_B).transpose();
      const Eigen::SelfAdjointEigenSolver<Mat3> es(C);
      const Vec3 normal = es.eigenvectors().col(0);
      const double planar = es.eigenvalues()[0] / es.eigenvalues()[2];
      const double size = std::sqrt(es.eigenvalues()[2] / nm);
      const double off = S.centroid_B.norm();
      S.front_B = S.centroid_B;
      S.use_facing = planar < 0.1 && off > 0.05 * size && std::abs(normal.dot(S.centroid_B)) > std::cos(0.5236) * off;
    }
  }
  S.cam_centre = Vec3::Zero();
  for (const Extrinsic& e : rig.extrinsics) S.cam_centre += e.centre();
  S.cam_centre /= nc;
  S.accel_B = opt.accel_B;
  S.gravity_C = opt.gravity_C ? *opt.gravity_C : (rig.gravity ? *rig.gravity : Vec3::Zero());
  S.use_gravity = S.accel_B.norm() > 1.0 && S.gravity_C.norm() > 1.0;

  // 3.–4. Hypotheses.
  S.assign.fill(-1);
  S.search(0, 0);
  out.hypotheses = S.nhyp;
  if (S.nhyp == 0) return out;

#ifdef OITRACK_ID_DEBUG
  OITRACK_ID_DEBUG(S);
#endif
  // 5. The best labeling, unless a conflicting one is nearly as good.
  int best = 0;
  for (int i = 1; i < S.nhyp; ++i)
    if (S.hyp[static_cast<std::size_t>(i)].score < S.hyp[static_cast<std::size_t>(best)].score) best = i;
  out.score_margin = std::numeric_limits<double>::infinity();
  for (int i = 0; i < S.nhyp; ++i) {
    if (i == best) continue;
    const detail::IdHypothesis& h = S.hyp[static_cast<std::size_t>(i)];
    if (!detail::labelings_conflict(S.hyp[static_cast<std::size_t>(best)].lab, h.lab, nm, nc)) continue;
    out.score_margin = std::min(out.score_margin, h.score - S.hyp[static_cast<std::size_t>(best)].score);
  }
  if (out.score_margin < opt.ambiguity_margin) {
    out.ambiguous = true;
    return out;
  }
  const int chosen = best;
  const detail::IdHypothesis& h = S.hyp[static_cast<std::size_t>(chosen)];
  if (!(h.rms <= opt.max_rms_px)) return out;
  out.q = h.q;
  out.p = h.p;
  out.rms_px = h.rms;
  out.chi2 = h.chi2;
  out.markers_found = h.found;
  out.markers_triangulated = h.triangulated;
  out.n_obs = 0;
  for (int m = 0; m < nm; ++m)
    for (int c = 0; c < nc; ++c) {
      const int b = h.lab.at(m, c);
      if (b < 0) continue;
      out.obs[static_cast<std::size_t>(out.n_obs++)] = MarkerObs{m, c, blobs.blobs[static_cast<std::size_t>(b)].px};
    }
  // Final pose and covariance on exactly the blobs reported.
  const PoseRefinement fin = refine_pose(rig, out.obs.data(), out.n_obs, pixel_noise, h.q, h.p, opt.max_iterations, true);
  if (!fin.ok || !(fin.rms_px <= opt.max_rms_px)) return out;
  out.q = fin.q;
  out.p = fin.p;
  out.cov = fin.cov;
  out.rms_px = fin.rms_px;
  out.chi2 = fin.chi2;
  out.ok = true;
  return out;
}

}  // namespace oitrack
