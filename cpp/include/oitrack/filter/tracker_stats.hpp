#pragma once
// The tracker's counters and its one-line summary (tracker.hpp;
// cpp/src/filter/tracker_stats.cpp). oitrack-rt prints the summary at the
// end of a run, and the Python replay result carries every field.
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>

#include "oitrack/filter/online_calibration.hpp"
#include "oitrack/model/geometry.hpp"

namespace oitrack {

struct TrackerStats {
  std::uint64_t imu = 0, camera = 0, resolver = 0, text = 0, other = 0;
  std::uint64_t imu_out_of_order = 0;   // IMU frames not newer than the last one: dropped
  std::uint64_t imu_invalid = 0;        // non-finite IMU values: dropped
  std::uint64_t poses = 0;              // estimates output
  std::uint64_t corrections = 0;        // camera corrections applied
  std::uint64_t observations_used = 0;  // (marker, camera) observations in them
  std::uint64_t blobs_rejected = 0;     // blobs not associated while tracking (spurious, gated, ambiguous)
  std::uint64_t ambiguous = 0;          // pairs dropped as ambiguous
  std::uint64_t nis_removed = 0;        // pairs removed by the batch NIS test
  std::uint64_t ambiguities_identified = 0;  // frames whose pairs were all ambiguous, labelled by the identification
  std::uint64_t batches_rejected = 0;   // camera frames whose batch failed the NIS test
  std::uint64_t camera_late = 0;        // arrived after a newer IMU frame: rewound and re-propagated
  std::uint64_t camera_too_old = 0;     // older than the history (or the last initialisation): dropped
  std::uint64_t camera_pending = 0;     // ahead of the IMU: waited for it
  std::uint64_t camera_overflow = 0;    // dropped because the camera ring was full
  std::uint64_t camera_no_markers = 0;  // frames that gave no correction while initialised
  std::uint64_t camera_reapplied = 0;   // frames re-applied during a re-propagation
  std::uint64_t identifications = 0;    // identify_markers calls that succeeded
  std::uint64_t init_attempts = 0;      // frames tried for the initialisation
  std::uint64_t reinitialisations = 0;
  std::uint64_t reinit_unexplained = 0;  // ... of them at once: no blob in a gate, but the tool identified elsewhere
  std::uint64_t reacquisitions = 0;     // lost track regained by a correction (no re-init)
  std::uint64_t attitude_vetoes = 0;    // identified poses refused after a loss: attitude contradicts the gyro's
  std::uint64_t divergences = 0;
  std::uint64_t status_ok = 0, status_coasting = 0, status_invalid = 0;  // poses by PoseStatus
  std::uint64_t clock_jumps = 0;        // forward IMU clock jumps beyond max_imu_gap_s: pose held
  std::uint64_t device_resets = 0;      // device resets seen (Frame::device_epoch)
  std::uint64_t imu_saturated = 0;      // IMU samples with a count at the sensor's range
  std::uint64_t imu_shocks = 0;         // IMU samples flagged as a shock (TrackerOptions::shock_jerk)
  std::uint64_t shocks_in_hindsight = 0;  // of them, flagged when a frame was unexplained (shock_hindsight_jerk)
  // Why identification failed before the first pose (for "never a silent zero").
  std::uint64_t id_fail_cameras = 0;    // markers in fewer than two cameras
  std::uint64_t id_fail_markers = 0;    // fewer than three markers seen by two cameras
  std::uint64_t id_fail_ambiguous = 0;  // several labelings fit equally well
  std::uint64_t id_fail_geometry = 0;   // no labeling matched the rig's markers
  std::uint64_t id_fail_residual = 0;   // the best labeling's residuals exceeded the gate
  // Symmetric tools (TrackerOptions::max_hypotheses).
  std::uint64_t hypothesis_banks = 0;      // banks of pose hypotheses started
  std::uint64_t hypothesis_decisions = 0;  // ... decided by the innovations
  double hypothesis_decision_s = std::nan("");  // the last decision's time after its bank started, s
  std::uint64_t coasting_samples = 0;   // poses output with kCoasting
  std::uint64_t lost_samples = 0;       // poses output with kLost
  std::uint64_t rewinds = 0;            // history rewinds
  std::uint64_t repropagated_samples = 0;
  double init_time = std::nan("");      // device time of the (first) initialisation
  bool gravity_estimated = false;
  bool gravity_in_rig = false;          // the rig gives G (else it is estimated at rest)
  Vec3 gravity = Vec3::Zero();          // G in C used by the filter
  // Online calibration (tracker options calib_*): the newest estimate.
  bool calib_time_offset = false, calib_imu_position = false;
  bool pose_in_marker_frame = false;  // poses are of the rig's marker frame (p + R b̂)
  double rig_time_offset = 0.0;         // the rig's camera.time_offset, s
  VecC calib = VecC::Zero(), calib_sigma = VecC::Zero();
  // The tool's scale in the images against the rig (marker_scale.hpp), as
  // at the last tracking correction: λ̂ (a fraction), its σ, and the depth
  // error it means at the tool's distance then, m (NaN before the test ran).
  double tool_scale = std::nan(""), tool_scale_sigma = std::nan(""), tool_scale_depth = std::nan("");
  // The blobs' noise the converged tracking frames show (blob_noise.hpp), px,
  // and the figure the filter ran with last (the rig's ξy up to
  // noise_tolerance × it); NaN before such a frame.
  double blob_noise_px = std::nan(""), blob_noise_used_px = std::nan("");
  std::uint64_t scale_mismatches = 0;   // times the scale test started to fail
  double nis_sum = 0.0;                 // Σ batch NIS of the applied corrections
  std::uint64_t nis_dof = 0;            // Σ their degrees of freedom

  /// Σ NIS / Σ dof of the applied corrections; NaN without any.
  double mean_nis_per_dof() const {
    return nis_dof > 0 ? nis_sum / static_cast<double>(nis_dof) : std::numeric_limits<double>::quiet_NaN();
  }

  /// One line: the counts, the NIS, the online calibration, why there is no pose.
  std::string summary() const;

  /// "online calibration: …" with the estimates and their σ.
  std::string calibration_summary() const;

  /// The most frequent reason why the markers could not be identified.
  std::string no_pose_cause(double pixel_noise) const;
};

}  // namespace oitrack
