#pragma once
// The filter's health, as a log a user can look at (offline replay and
// tests; the tracker fills it only when given one: Tracker::set_health_log).
//
// Per CAMERA frame the tracker processed while initialised: how it was used
// (FrameOutcome), the association's counts and the batch NIS νᵀS⁻¹ν of the
// kept pairs with its χ²(dof) test threshold (association.hpp). Per kept
// (marker, camera) pair of a tracking correction: the innovation
// ν = y_m − ŷ and its covariance S = H P Hᵀ + ξy² I before the update, the
// quantities of the Kalman update (36)–(37). A consistent filter has
// NIS ~ χ²(dof) and each whitened innovation S^{-1/2} ν ~ N(0, I₂).
//
// A frame re-applied after a late frame rewound the history is logged once,
// as first processed (as TrackerStats counts it).
#include <cstdint>
#include <limits>
#include <vector>

#include "oitrack/model/geometry.hpp"

namespace oitrack {

/// What a camera frame did to the track (the tracker is initialised).
enum class FrameOutcome : std::uint8_t {
  Applied = 0,        // the correction was applied
  BatchRejected = 1,  // tracking: the kept pairs failed the batch NIS test
  NoAssociation = 2,  // tracking: no pair fell in a gate (or none was kept, or a lone pair after coasting)
  NotIdentified = 3,  // lost or held: the identification found no pose in two cameras
  Reinitialised = 4,  // lost or held: re-initialised on the identified pose
  Refused = 5,        // the estimator refused the update (non-finite or not positive definite)
};

/// How a frame's observations were found.
enum class CorrectionSource : std::uint8_t {
  Tracking = 0,        // gated global-nearest-neighbour association (association.hpp)
  Identification = 1,  // identify_markers: initialisation, re-acquisition, optical only
};

struct CorrectionRecord {
  double t = 0.0;  // exposure time on the IMU's clock, s
  CorrectionSource source = CorrectionSource::Tracking;
  FrameOutcome outcome = FrameOutcome::Applied;
  int blobs = 0;           // blobs in the frame
  int predicted = 0;       // tracking: (marker, camera) pairs predicted inside the image
  int assigned = 0;        // tracking: pairs the assignment made
  int kept = 0;            // observations in the correction
  int ambiguous = 0;       // tracking: pairs dropped as ambiguous
  int nis_removed = 0;     // tracking: pairs removed by the batch NIS test
  int blobs_rejected = 0;  // tracking: blobs not used
  int near_missed = 0;     // tracking: markers without a blob while one lies just outside the gate
  double nis = std::numeric_limits<double>::quiet_NaN();  // batch NIS of the kept pairs (tracking)
  int dof = 0;                                             // its degrees of freedom, 2 · kept
  double nis_threshold = std::numeric_limits<double>::quiet_NaN();  // χ²(dof) at batch_prob
};

/// One kept pair of a tracking correction.
struct InnovationRecord {
  int frame = 0;  // index into FilterHealthLog::frames
  int marker = 0, camera = 0;
  Vec2 innovation = Vec2::Zero();  // ν = y_m − ŷ, px
  Mat2 S = Mat2::Identity();       // H P Hᵀ + ξy² I, px²
  double d2 = 0.0;                 // νᵀ S⁻¹ ν
};

struct FilterHealthLog {
  std::vector<CorrectionRecord> frames;
  std::vector<InnovationRecord> innovations;
};

}  // namespace oitrack
