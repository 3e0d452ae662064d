#pragma once
// What the tracker (tracker.hpp) keeps so that it can rewind: per IMU sample
// the input, the state, covariance and calibration after it and the track's
// status; per camera frame the blobs and how they were placed in time; the
// poses identified while the unit may be at rest. The rings that hold them
// are in state_history.hpp.
#include <cstdint>
#include <limits>

#include <Eigen/Core>

#include "oitrack/filter/online_calibration.hpp"
#include "oitrack/filter/state.hpp"
#include "oitrack/model/geometry.hpp"
#include "oitrack/model/measurement.hpp"

namespace oitrack {
namespace track {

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
