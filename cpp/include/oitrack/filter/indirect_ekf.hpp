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
#include "oitrack/filter/riekf.hpp"

namespace oitrack {

class IndirectEkf final : public kalman::MarkerFilter<riekf::Model> {
 public:
  /// Keeps a copy of the rig for the triangulation (allocated here, never per sample).
  /// Throws Error for a rig of fewer than two cameras, and where Riekf's constructor does.
  IndirectEkf(const Rig& rig, const FilterConfig& cfg);

  EstimatorKind kind() const override { return EstimatorKind::IndirectEKF; }
  /// A baseline of the paper's: its own correction has no augmentation.
  bool enable_calibration(const OnlineCalibrationOptions&) override { return false; }

  CorrectionResult correct(const MarkerObs* obs, int n) override;

 private:
  Rig rig_full_;
};

}  // namespace oitrack
