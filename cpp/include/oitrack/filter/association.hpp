#pragma once
// Association of unlabeled blobs with markers while tracking.
//
// The filter's outputs (14)–(17) predict where marker i appears in camera c:
// ŷ_ic with H_ic = ∂ŷ/∂δe (Estimator::predict_observation). A blob z is a
// candidate for (i, c) when its Mahalanobis distance in the innovation
// covariance S_ic = H_ic P H_icᵀ + ξy² I passes a χ²(2) gate. Per camera, the
// markers are assigned to distinct blobs by global nearest neighbour: the
// minimum-cost assignment (Hungarian / Kuhn–Munkres, O(n³) on at most
// kMaxMarkers + kMaxBlobs columns) where cost = d² for a gated pair, and
// "marker not seen" costs the gate itself, so a blob is taken only when it is
// closer than the gate and no better global arrangement exists. Blobs left over
// are spurious (reflections, other IR sources) and are rejected.
//
// Two safety nets keep a wrong association from corrupting the state:
//   * ambiguity: a pair whose assignment could be swapped with another gated
//     arrangement at a cost difference below `ambiguity_margin` is dropped
//     (both pairs), since the data cannot tell them apart;
//   * batch NIS: the stacked innovation ν (2n) must pass χ²(2n) at
//     `batch_prob`; if not, the observation with the largest individual d² is
//     removed and the test repeated (at most half of them), else the batch is
//     rejected (computed without the 2n×2n matrix: filter/batch_nis.hpp).
//
// With the online calibration (online_calibration.hpp) the predictions, gates
// and batch NIS use the augmented rows and the joint 19×19 covariance.
//
// The kept set's score for the tool's scale (marker_scale.hpp) comes with it:
// the tracker tests it over frames.
//
// Everything is fixed size: no heap per camera frame.
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

#include "oitrack/filter/estimator.hpp"
#include "oitrack/filter/marker_scale.hpp"
#include "oitrack/filter/state.hpp"
#include "oitrack/model/measurement.hpp"
#include "oitrack/model/rig.hpp"

namespace oitrack {

/// Regularised lower incomplete gamma P(a, x) (series for x < a + 1, else
/// Lentz's continued fraction for Q = 1 − P).
double gamma_p(double a, double x);

/// χ²_k quantile at probability p ∈ (0, 1): Wilson–Hilferty start, then
/// Newton on P(k/2, x/2) = p (relative accuracy ≈ 1e-10).
double chi2_quantile(int k, double p);

struct AssociationOptions {
  double gate_chi2 = 13.8155;     // χ²(2) at 99.9 %: per (marker, blob) pair
  double ambiguity_margin = 8.0;  // drop pairs an alternative arrangement explains within this Δd²
  double batch_prob = 0.999;      // batch NIS test probability
  double image_margin_px = 20.0;  // predictions further outside the image are not looked for
  // A near miss: a marker left without a blob while a free blob lies within
  // this d² of it (20σ): the tool's blob just outside the gate (blobs noisier
  // than the rig says), seldom a reflection (it must fall that close to a
  // hidden marker). The tracker's NIS window counts each at min(d², 2·gate).
  double near_chi2 = 400.0;
};

constexpr int kMaxAssociated = static_cast<int>(kMaxBlobs);

struct AssociationResult {
  int n = 0;                                    // observations kept
  std::array<MarkerObs, kMaxAssociated> obs{};  // kept (marker, camera, px)
  std::array<double, kMaxAssociated> d2{};      // their individual Mahalanobis distances
  int predicted = 0;        // (marker, camera) pairs predicted inside the image
  int blobs = 0;            // blobs in the frame
  int assigned = 0;         // pairs the assignment made (before ambiguity / NIS pruning)
  int ambiguous = 0;        // pairs dropped as ambiguous
  double ambiguous_d2 = 0.0;  // Σ of their individual distances (explained, if not uniquely: a bank's evidence)
  int nis_removed = 0;      // pairs removed by the batch NIS test
  double removed_d2 = 0.0;  // Σ of their individual distances (the tracker's NIS window counts them)
  int blobs_rejected = 0;   // blobs not used (spurious, out of gate, ambiguous, NIS-removed)
  int near_missed = 0;      // near misses (AssociationOptions::near_chi2)
  double near_d2 = 0.0;     // Σ of their d², each at most 2·gate_chi2
  double nis = 0.0;         // batch NIS of the kept set
  int dof = 0;              // 2·n
  ScaleScore scale;         // the kept set's score for the tool's scale (marker_scale.hpp)
  bool batch_rejected = false;  // there were pairs but no consistent subset
};

class Associator {
 public:
  explicit Associator(const AssociationOptions& opt = {}) : opt_(opt) { thr_.fill(-1.0); }
  const AssociationOptions& options() const { return opt_; }
  void set_options(const AssociationOptions& opt) {
    opt_ = opt;
    thr_.fill(-1.0);
  }

  /// χ²(2n) at batch_prob, cached per n.
  double batch_threshold(int n);

  /// Associates the blobs of one exposure with the estimator's predictions
  /// at its current time (the caller propagates to the exposure time first).
  AssociationResult associate(const Estimator& est, const Rig& rig, const BlobSet& blobs, double pixel_noise);

  /// The innovation ν = y_m − ŷ and S = H P Hᵀ + ξy² I of kept pair k of the
  /// last associate() call (res its result), for the health log.
  void innovation(const AssociationResult& res, int k, Vec2* nu, Mat2* S) const {
    const Pred& pr = pred_[static_cast<std::size_t>(obs_pred_[k])];
    *nu = res.obs[static_cast<std::size_t>(k)].px - pr.y;
    *S = pr.S_inv.inverse();
  }

 private:
  static constexpr double kInf = 1e12;
  static constexpr int kMaxCols = kMaxMarkers + static_cast<int>(kMaxBlobs);

  struct Pred {
    int marker = 0, camera = 0;
    Vec2 y = Vec2::Zero();
    Mat2x15 H = Mat2x15::Zero();
    Mat2x19 Ha = Mat2x19::Zero();  // with the online calibration
    Mat2 S_inv = Mat2::Identity();
  };

  static void unuse(const BlobSet& blobs, const MarkerObs& o, int* used_blob);
  /// The kept set's scale score (marker_scale.hpp), after the batch test.
  ScaleScore scale_score_of(const AssociationResult& res, const Estimator& est, const Rig& rig, double s2) const;

  /// Minimum-cost assignment of rows (n ≤ m) to distinct columns of cost_,
  /// Kuhn–Munkres with potentials (shortest augmenting paths), O(n²m).
  /// Result in assign_[row] (column index).
  void hungarian(int n, int m);

  AssociationOptions opt_;
  Mat19 Paug_ = Mat19::Zero();
  std::array<double, kMaxAssociated + 1> thr_{};
  std::array<Pred, kMaxMarkers * kMaxCameras> pred_{};
  int n_pred_ = 0;
  int obs_pred_[kMaxAssociated] = {};
  double cost_[kMaxMarkers][kMaxCols] = {};
  double d2_[kMaxMarkers][kMaxCols] = {};
  double u_[kMaxMarkers + 1] = {}, v_[kMaxCols + 1] = {}, minv_[kMaxCols + 1] = {};
  int p_[kMaxCols + 1] = {}, way_[kMaxCols + 1] = {};
  bool usedc_[kMaxCols + 1] = {};
  int assign_[kMaxMarkers] = {};
};

}  // namespace oitrack
