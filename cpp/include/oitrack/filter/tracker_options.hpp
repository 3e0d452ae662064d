#pragma once
// The tracker's options (tracker.hpp; `oitrack replay --list-options` and
// oitrack-rt's -O print them with their defaults).
#include "oitrack/filter/estimator.hpp"
#include "oitrack/filter/hypothesis_bank.hpp"

namespace oitrack {

struct TrackerOptions {
  EstimatorKind kind = EstimatorKind::RIEKF;
  double history_s = 0.15;        // how late a CAMERA frame may be (≥ the protocol's 0.1 s)
  double max_imu_rate_hz = 0.0;   // sizes the history ring; 0: max(1000, 2 × rig rate)
  double max_camera_rate_hz = 0.0;  // sizes the camera ring; 0: max(200, 2 × rig rate)
  double gate_chi2 = 13.8155;     // per-pair gate, χ²(2) 99.9 %
  double ambiguity_margin = 8.0;  // Δd² below which two arrangements are ambiguous
  double batch_prob = 0.999;      // batch NIS test
  // NIS test over the last 10 tracking corrections together (a steady excess:
  // blobs noisier than the rig says); failed: INVALID (inconsistent). 0: off.
  double window_nis_prob = 0.9999;
  // The tool's scale test (marker_scale.hpp): poses are INVALID
  // (miscalibrated) while the blobs show the tool scaled against the rig by
  // a z-score of at least this and by a depth error (the scale × the tool's
  // distance) above ok_sigma_p. 0: off (the scale is still reported).
  double scale_test_z = 5.0;
  double scale_test_tau_s = 10.0;  // s: the test's long memory (frames weighed e^{−age/τ}); its short one τ/10
  // The blobs may be noisier than the rig's camera.pixel_noise ξy by up to
  // this factor: the tracker measures the factor from the innovations
  // (blob_noise.hpp, a memory of noise_tau_s) and runs the filter with it, so
  // the poses' σ say what the blobs allow. Beyond it the NIS test fails
  // (INVALID, inconsistent). 1: the rig's figure as it is.
  double noise_tolerance = 1.5;
  static constexpr double kMaxNoiseTolerance = 10.0;  // noise_tolerance's upper bound (the Tracker's and oitrack-rt's checks)
  double noise_tau_s = 10.0;  // s: the measured noise's memory (frames weighed e^{−age/τ})
  double coast_after_s = 0.1;     // no correction for this long → kCoasting
  double lost_after_s = 0.5;      // no correction for this long → identify again
  // After a plain loss of a converged track the gyro keeps the attitude: an
  // identified pose whose attitude contradicts it (χ²₃ beyond 0.9999) is
  // refused for this long, a wrong labeling of a near-symmetric tool in a
  // noisy frame being likelier than a gyro gone wrong; past it the blobs win
  // (a camera knocked, a gyro saturated). 0: off.
  double attitude_veto_s = 1.0;
  double max_track_sigma = 0.05;  // m: position σ (of the markers' origin) above which association is not trusted
  int max_nis_failures = 5;       // consecutive batch-NIS failures → divergence
  double diverge_sigma_p = 100.0;  // m
  double diverge_sigma_v = 50.0;   // m/s
  double rest_duration_s = 1.0;   // rest needed at the start when the rig has no gravity
  double rest_gyro_std = 0.0;     // rad/s per axis; 0: max(3 ξω √rate, 0.005)
  double rest_accel_std = 0.0;    // m/s² per axis; 0: max(3 ξa √rate, 0.05)
  double init_sigma_v = 0.5;      // m/s, prior on v at initialisation
  double pixel_noise = 0.0;       // px; 0: the rig's ξy
  // Pose status (tracker-cli.md "Pose status").
  double coast_limit_s = 0.5;     // IMU-only beyond this since the last accepted camera frame → INVALID
  double ok_sigma_p = 0.003;      // m: position σ (largest axis) above which a pose is not verified
  double ok_sigma_deg = 1.0;      // °: attitude σ above which a pose is not verified
  double max_imu_gap_s = 0.25;    // s: an IMU clock jump beyond this holds the pose and re-initialises
  // An IMU shock: the specific force changes between two samples faster than
  // this (m/s³). A hand-held tool's rigid motion stays below a few thousand
  // (BROAD's fast trials: 2,000–7,300 at most); an impact on the housing
  // rings the sensor at tens of thousands. The sample is doubted in the
  // filter (estimator.hpp) and poses are INVALID ("shock") until the next
  // accepted camera frame. 0: off.
  double shock_jerk = 2.0e4;
  // A shock in hindsight: when a camera frame's blobs fall outside every gate
  // (or fail the batch NIS test), the sample of the last max_nis_failures
  // camera periods whose specific force changed fastest, above this (m/s³),
  // is taken for the start of a shock after all (a tap below shock_jerk,
  // which fast motion reaches too): the state is rewound to before it,
  // re-propagated with it and the next 20 ms doubted, and the frames since
  // applied again. Once per frame. 0: off.
  double shock_hindsight_jerk = 5.0e3;
  // Online calibration by state augmentation (online_calibration.hpp; the
  // RIEKF and the MEKF): the camera time offset beyond the rig's
  // camera.time_offset, and the IMU's position relative to the markers
  // (observable only while the tool rotates; harmless while it does not,
  // since the pose is of the markers' frame by default).
  bool calib_time_offset = true;
  bool calib_imu_position = true;
  double calib_sigma_time_offset = 0.01;   // s, prior σ
  double calib_sigma_imu_position = 0.02;  // m, prior σ per axis
  // The frame the pose is of: true (default), the body frame B as the rig's
  // markers define it (where the rig says the IMU is: the tool as designed);
  // false, the IMU's own frame as the online calibration locates it. They
  // differ by the online marker offset b̂ only, so they are the same without
  // calib_imu_position. The IMU's own origin stays as uncertain as b̂ until
  // the tool turns, while the markers' frame is known from the first frames.
  bool pose_in_marker_frame = true;
  // A symmetric tool whose identification leaves k poses that neither gravity
  // nor the prediction separates (its symmetry axis near vertical): a bank of
  // k tracks runs on the same frames until one explains the blobs clearly
  // better (hypothesis_bank.hpp); no pose is OK before. Off for k beyond
  // max_hypotheses (0: off).
  int max_hypotheses = 4;
  double hypothesis_margin = HypothesisOptions{}.margin;      // χ² by which the selected one must beat every other
  double hypothesis_window_s = HypothesisOptions{}.window_s;  // s, forgetting time of their evidence
  // Noise overrides for the filter (0: the rig's figures).
  double accel_noise = 0.0, gyro_noise = 0.0, accel_bias_walk = 0.0, gyro_bias_walk = 0.0;
};

}  // namespace oitrack
