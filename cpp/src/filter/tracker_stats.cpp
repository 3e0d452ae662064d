// The tracker's summary line (filter/tracker_stats.hpp).
#include "oitrack/filter/tracker_stats.hpp"

#include <cstdio>

namespace oitrack {

std::string TrackerStats::summary() const {
  auto u = [](std::uint64_t v) { return std::to_string(v); };
  std::string s;
  s.reserve(512);
  s += "tracker: imu " + u(imu) + ", camera " + u(camera) + ", resolver " + u(resolver) + ", text " + u(text);
  s += "; poses " + u(poses) + " (status OK " + u(status_ok) + ", COASTING " + u(status_coasting) + ", INVALID " +
       u(status_invalid) + ")";
  s += "; corrections " + u(corrections) + " with " + u(observations_used) + " observations";
  if (nis_dof > 0) {
    char b[32];
    std::snprintf(b, sizeof b, "%.2f", mean_nis_per_dof());
    s += " (NIS/dof " + std::string(b) + ")";
  }
  s += "; blobs rejected " + u(blobs_rejected) + ", ambiguous " + u(ambiguous) + ", NIS-removed " + u(nis_removed) +
       ", batches rejected " + u(batches_rejected);
  if (ambiguities_identified) s += " (frames all ambiguous, labelled by the identification " + u(ambiguities_identified) + ")";
  // A CAMERA frame read out after later IMU frames is normal (wire-protocol.md):
  // only the frames that could not be used are problems.
  s += "; camera frames applied at their exposure time " + u(camera_late + camera_pending);
  if (camera_too_old) s += ", too old for the history (dropped) " + u(camera_too_old);
  if (camera_overflow) s += ", dropped on a full camera ring " + u(camera_overflow);
  if (imu_out_of_order) s += "; imu out of order " + u(imu_out_of_order);
  if (imu_invalid) s += "; imu invalid " + u(imu_invalid);
  s += "; init attempts " + u(init_attempts) + ", re-initialisations " + u(reinitialisations);
  if (reinit_unexplained) s += " (" + u(reinit_unexplained) + " on blobs the prediction left unexplained)";
  s += ", re-acquisitions " + u(reacquisitions) + ", divergences " + u(divergences);
  if (attitude_vetoes) s += "; identified poses refused for contradicting the gyro's attitude " + u(attitude_vetoes);
  if (clock_jumps) s += "; IMU clock jumps " + u(clock_jumps);
  if (device_resets) s += "; device resets " + u(device_resets);
  if (imu_saturated) s += "; IMU saturated samples " + u(imu_saturated);
  if (imu_shocks) s += "; IMU shocks " + u(imu_shocks);
  if (shocks_in_hindsight) s += " (" + u(shocks_in_hindsight) + " in hindsight)";
  if (gravity_estimated) s += "; gravity estimated at rest";
  if (hypothesis_banks) {
    s += "; symmetric tool: " + u(hypothesis_banks) + " bank(s) of pose hypotheses, " + u(hypothesis_decisions) +
         " decided by the motion";
    if (std::isfinite(hypothesis_decision_s)) {
      char b[48];
      std::snprintf(b, sizeof b, " (the last after %.2f s)", hypothesis_decision_s);
      s += b;
    }
  }
  if (calib_time_offset || calib_imu_position) s += "; " + calibration_summary();
  if (std::isfinite(tool_scale)) {
    char b[160];
    std::snprintf(b, sizeof b, "; tool scale against the rig %+.3f ± %.3f %% (%.1f mm in depth)", 100.0 * tool_scale,
                  100.0 * tool_scale_sigma, 1e3 * tool_scale_depth);
    s += b;
    if (scale_mismatches) s += ", failed " + u(scale_mismatches) + " time(s)";
  }
  if (std::isfinite(blob_noise_px)) {
    char b[96];
    std::snprintf(b, sizeof b, "; blob noise %.2f px by the innovations (the filter's %.2f px)", blob_noise_px,
                  blob_noise_used_px);
    s += b;
  }
  if (poses == 0 && camera > 0) s += "; no pose: " + no_pose_cause(0.0);
  return s;
}

std::string TrackerStats::calibration_summary() const {
  char b[256];
  std::string s = "online calibration:";
  if (calib_time_offset) {
    std::snprintf(b, sizeof b, " camera time offset %+.2f ± %.2f ms (stamps − exposure, rig %+.2f ms)",
                  1e3 * (rig_time_offset + calib[kCalT]), 1e3 * calib_sigma[kCalT], 1e3 * rig_time_offset);
    s += b;
  }
  if (calib_imu_position) {
    std::snprintf(b, sizeof b, "%s marker offset [%+.2f, %+.2f, %+.2f] ± [%.2f, %.2f, %.2f] mm (IMU frame)",
                  calib_time_offset ? "," : "", 1e3 * calib[kCalB], 1e3 * calib[kCalB + 1], 1e3 * calib[kCalB + 2],
                  1e3 * calib_sigma[kCalB], 1e3 * calib_sigma[kCalB + 1], 1e3 * calib_sigma[kCalB + 2]);
    s += b;
  }
  return s;
}

std::string TrackerStats::no_pose_cause(double pixel_noise) const {
  const std::uint64_t c[] = {id_fail_cameras, id_fail_markers, id_fail_ambiguous, id_fail_geometry, id_fail_residual};
  int k = -1;
  for (int i = 0; i < 5; ++i)
    if (c[i] > 0 && (k < 0 || c[i] > c[k])) k = i;
  char px[48] = "";
  if (pixel_noise > 0.0) std::snprintf(px, sizeof px, " for pixel_noise %.3g px", pixel_noise);
  std::string why;
  switch (k) {
    case 0: why = "the markers were seen in fewer than two cameras"; break;
    case 1: why = "fewer than three markers were seen by two cameras (occluded, out of view, or too few LEDs lit)"; break;
    case 2:
      why = "ambiguous labelings: several poses of the tool fit the blobs equally well (a symmetric marker layout; "
            "see `oitrack rig check`)";
      if (hypothesis_banks > 0) why += "; a bank of pose hypotheses waits for a motion that tells them apart (a rotation not about the symmetry axis)";
      else if (!gravity_in_rig && !gravity_estimated)
        why += "; the rig has no gravity, so the accelerometer cannot pick one: give the rig its gravity "
               "(`oitrack calibrate gravity`), or rest the unit where its frames identify it";
      break;
    case 3: why = "no labeling of the blobs matches the rig's marker geometry (check `markers` and the stereo calibration)"; break;
    case 4: why = std::string("the best labeling's reprojection residuals are above the gate") + px; break;
    default:
      if (identifications > 0 && gravity_estimated == false && !std::isfinite(init_time))
        why = "waiting for the unit to rest (the rig has no gravity)";
      else
        why = "no CAMERA frame could be identified";
  }
  if (k >= 0) why += " (" + std::to_string(c[k]) + " of " + std::to_string(init_attempts) + " frames tried)";
  return why;
}

}  // namespace oitrack
