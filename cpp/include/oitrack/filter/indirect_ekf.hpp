#pragma once
// The indirect optical-inertial filter of the paper's refs [5] (Tobergte et
// al. 2009) and [6] (Hartmann et al. 2010): the camera images are first
// triangulated into 3D marker positions in C, and these positions — not the
// pixels — are the filter's measurements.
//
// Error state: the RIEKF's (riekf.hpp): δe = [p̂ − p, v̂ − v, δ, e_a, e_ω] with
// e_q = q̂ ∗ q⁻¹ ≈ [1, δ] and camera-frame bias errors; prediction, covariance
// propagation, error() and the group actions (29)–(33) are the RIEKF's, only
// the measurement differs. predict_observation() is the RIEKF's pixel model
// (for gating by a caller).
//
// Measurement, per marker i seen in ≥ 2 cameras of the batch:
//   z_i = triangulate(rig, views of i, ξ_y)   (optical/triangulation.hpp:
//         undistortion, DLT, Gauss–Newton through the full camera model)
//   ẑ_i = p̂ + R(q̂) Bm_i,   ∂ẑ/∂δe = [I, 0, −2[R(q̂)Bm_i]×, 0, 0]  (38)
//   noise covariance R_i = ξ_y² (JᵀJ)⁻¹, the triangulation's first-order
//   covariance (markers are independent: they come from different pixels).
// Each 3-vector is whitened with the Cholesky factor of R_i (L⁻¹E, L⁻¹H) and
// processed as three unit-variance scalar rows (kalman::ScalarBatch).
//
// CorrectionResult: `used` counts the 2D observations that went into applied
// triangulations, `dof` = 3 per triangulated marker; observations of markers
// seen in only one camera, duplicates (same marker and camera twice) and
// failed triangulations are `rejected` — the indirect filter cannot use them,
// which is the direct filter's advantage (model.md).
#include <Eigen/Cholesky>

#include "oitrack/filter/riekf.hpp"
#include "oitrack/optical/triangulation.hpp"

namespace oitrack {

class IndirectEkf final : public kalman::MarkerFilter<riekf::Model> {
 public:
  /// Keeps a copy of the rig for the triangulation (allocated here, never per sample).
  IndirectEkf(const Rig& rig, const FilterConfig& cfg) : MarkerFilter(rig, cfg), rig_full_(rig) {
    OITRACK_CHECK(rig.n_cameras() >= 2, "IndirectEkf: the rig needs at least two cameras to triangulate.");
  }

  EstimatorKind kind() const override { return EstimatorKind::IndirectEKF; }
  /// A baseline of the paper's: its own correction has no augmentation.
  bool enable_calibration(const OnlineCalibrationOptions&) override { return false; }

  CorrectionResult correct(const MarkerObs* obs, int n) override {
    CorrectionResult res;
    if (obs == nullptr || n <= 0) return res;
    // Group the observations by marker (first view per camera wins).
    std::array<std::array<MarkerObs, kMaxCameras>, kMaxMarkers> views;
    std::array<int, kMaxMarkers> nv{};
    std::array<unsigned, kMaxMarkers> cams{};
    for (int k = 0; k < n; ++k) {
      const MarkerObs& o = obs[k];
      if (o.marker < 0 || o.marker >= rig_.n_markers || o.camera < 0 || o.camera >= rig_.n_cameras ||
          !o.px.allFinite()) {
        ++res.rejected;
        continue;
      }
      const std::size_t i = static_cast<std::size_t>(o.marker);
      const unsigned bit = 1u << o.camera;
      if (cams[i] & bit) {
        ++res.rejected;
        continue;
      }
      cams[i] |= bit;
      views[i][static_cast<std::size_t>(nv[i]++)] = o;
    }
    const Mat3 R = x_.q.toRotationMatrix();
    kalman::ScalarBatch batch(cov());
    double nis = 0.0;
    bool ok = true;
    int n_points = 0;
    for (int i = 0; i < rig_.n_markers && ok; ++i) {
      const std::size_t si = static_cast<std::size_t>(i);
      if (nv[si] == 0) continue;
      if (nv[si] < 2) {
        res.rejected += nv[si];
        continue;
      }
      const Triangulated tr = triangulate(rig_full_, views[si].data(), nv[si], cfg_.pixel_noise);
      const Eigen::LLT<Mat3> llt(tr.cov);
      if (!tr.ok || !tr.X.allFinite() || llt.info() != Eigen::Success) {
        res.rejected += nv[si];
        continue;
      }
      const Vec3 mr = R * rig_.marker(i);
      const Vec3 E = tr.X - (x_.p + mr);  // innovation in C
      const auto L = llt.matrixL();
      const Vec3 Ew = L.solve(E);
      const Mat3 Hp = L.solve(Mat3::Identity());
      const Mat3 Hq = L.solve(riekf::Model::point_q_jacobian(R, rig_.marker(i)));
      for (int r = 0; r < 3 && ok; ++r) ok = batch.update(Hp.row(r), Hq.row(r), Ew[r], 1.0, &nis);
      res.used += nv[si];
      ++n_points;
    }
    stats_.rejected_observations += res.rejected;
    batch.finish(&spare());  // committed by flip()
    const Vec15 c = batch.correction();
    NavState xn = x_;
    if (ok && c.allFinite()) xn = riekf::Model::retract(x_, c);
    return commit(res, ok && c.allFinite(), xn, nis, 3 * n_points);
  }

 private:
  Rig rig_full_;
};

}  // namespace oitrack
