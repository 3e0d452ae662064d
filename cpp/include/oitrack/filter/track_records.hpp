#pragma once
// What the tracker (tracker.hpp) keeps so that it can rewind: per IMU sample
// the input, the state, covariance and calibration after it and the track's
// status; per camera frame the blobs and how they were placed in time; the
// poses identified while the unit may be at rest. The rings that hold them
// are in state_history.hpp.
#include <array>
#include <cstdint>
#include <limits>

#include <Eigen/Core>

#include "oitrack/filter/attitude_drift.hpp"
#include "oitrack/filter/bias_prior.hpp"
#include "oitrack/filter/blob_noise.hpp"
#include "oitrack/filter/marker_scale.hpp"
#include "oitrack/filter/online_calibration.hpp"
#include "oitrack/filter/state.hpp"
#include "oitrack/model/geometry.hpp"
#include "oitrack/model/measurement.hpp"

namespace oitrack {
namespace track {

/// The innovations of the last kFrames tracking corrections, for the NIS test
/// over them together: a steady excess that each frame's own test misses once
/// the gates and the NIS removal have dropped its worst pairs (blobs noisier
/// than the rig's pixel_noise says, a camera knocked out of its calibration).
struct NisWindow {
  static constexpr int kFrames = 10;
  static constexpr int kMinFrames = 5;  // tested from this many on
  std::array<float, kFrames> nis{};
  std::array<std::uint16_t, kFrames> dof{};
  int n = 0, head = 0;
  bool excess = false;  // the last test failed
  void clear() {
    n = head = 0;
    excess = false;
  }
  /// Adds a frame and tests the window against χ²(Σdof) at p (quantile(k, p)).
  template <class Quantile>
  void push(double frame_nis, int frame_dof, double p, Quantile&& quantile) {
    if (frame_dof <= 0 || !(frame_nis >= 0.0)) return;
    nis[static_cast<std::size_t>(head)] = static_cast<float>(frame_nis);
    dof[static_cast<std::size_t>(head)] = static_cast<std::uint16_t>(frame_dof);
    head = head + 1 == kFrames ? 0 : head + 1;
    if (n < kFrames) ++n;
    const int k = sum_dof();
    excess = p > 0.0 && n >= kMinFrames && sum_nis() > quantile(k, p);
  }
  double sum_nis() const {
    double s = 0.0;
    for (int i = 0; i < n; ++i) s += nis[static_cast<std::size_t>(i)];
    return s;
  }
  int sum_dof() const {
    int k = 0;
    for (int i = 0; i < n; ++i) k += dof[static_cast<std::size_t>(i)];
    return k;
  }
  /// Σ NIS / Σ dof over the window (≈ 1 when the noise figures are right).
  double nis_per_dof() const { return sum_dof() > 0 ? sum_nis() / sum_dof() : 0.0; }
};

/// Status of the track that the re-propagation must roll back with the state.
struct Status {
  double last_corr_t = 0.0;    // exposure of the last accepted camera frame
  double last_accept_t = 0.0;  // when it arrived, on the IMU clock (≥ its exposure)
  double last_saturated_t = -std::numeric_limits<double>::infinity();
  double last_shock_t = -std::numeric_limits<double>::infinity();
  int nis_fail_run = 0;
  int verified = 0;  // corrections since the last (re-)initialisation
  std::uint32_t hold_reason = 0;  // status_reason bits; non-zero: the pose is held
  bool lost = false;
  bool diverged = false;
  bool converged = false;
  bool ambiguous = false;
  NisWindow nis_window;
  MarkerScale scale;  // the tool's scale seen by the tracking corrections
  BlobNoise noise;    // the blobs' noise they show
  AttitudeDrift drift;  // the attitude corrections' test
  BiasPrior bias;       // the accelerometer bias against its prior
  // The online calibration held since the (re-)initialisation, until the
  // track converged (its covariance then, calib_P, put back).
  bool calib_held = false;
  MatC calib_P = MatC::Zero();
};

/// One IMU sample: its input and the track after it.
struct Entry {
  double t = 0.0;
  ImuSample u;
  NavState x;
  Mat15 P = Mat15::Zero();
  CalibrationBlock cal;  // with the online calibration
  bool has_state = false;
  std::uint32_t flags = 0;
  Status st;
};
/// One camera frame in the time-sorted ring.
struct CamEvent {
  BlobSet b;
  double offset_used = 0.0;  // t̂_d with which b.t was placed
  bool applied = false;
  bool seen = false;  // processed at least once (stats are counted once)
  bool late = false;
  bool hindsight = false;  // a shock in hindsight was tried for it
  double arrival_t = 0.0;  // the newest IMU time when it arrived (its exposure if ahead of the IMU)
};
/// An identified pose (the rest detector compares them).
struct IdentRecord {
  double t = 0.0;
  Vec3 p = Vec3::Zero();
  Quat q = Quat::Identity();
  Eigen::Matrix<double, 6, 6> cov = Eigen::Matrix<double, 6, 6>::Identity();
};

}  // namespace track
}  // namespace oitrack
