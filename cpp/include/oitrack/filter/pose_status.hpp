#pragma once
// Pose status (../shared/spec/tracker-cli.md, "Pose status"): whether a
// consumer may trust a pose, decided causally when the pose is produced. The
// tracker (tracker.hpp) decides it for every pose from the track's own state:
//   * INVALID: the pose is held (divergence, a forward jump of the IMU clock
//     beyond max_imu_gap_s, a device reset, a saturated IMU sample: a bound,
//     not a reading) until the next identified frame re-initialises; the
//     track is lost (identifying again); the IMU was saturated since the last
//     accepted camera frame; the last frame's innovations failed the NIS
//     test, or the corrections keep turning the attitude one way beyond their
//     covariance (filter/attitude_drift.hpp); the filter has not converged since its (re-)initialisation or
//     since the IMU alone carried it beyond coast_limit_s (fewer
//     than five corrections, or position σ > ok_sigma_p or attitude σ >
//     ok_sigma_deg); since then, while camera frames come, its pose σ is
//     above those bounds (uncertain: the blobs' noise at that distance does
//     not determine the pose so well); the blobs show the tool scaled
//     against the rig's marker layout, significantly and by a depth error
//     above ok_sigma_p (miscalibrated: a camera moved since the stereo
//     calibration, or the markers are not where the rig says;
//     filter/marker_scale.hpp); or the IMU alone has carried it for
//     longer than coast_limit_s.
//   * COASTING: otherwise, when no camera frame was accepted within two
//     camera periods (the rig's camera.rate_hz).
//   * OK: otherwise.
// A held pose is the last corrected state (never a blown-up one), v = 0,
// and is not propagated: a consumer that ignores the status still never
// sees a pose run away.
#include <cstdint>
#include <string>

namespace oitrack {

enum class PoseStatus : std::uint8_t {
  Ok = 0,        // verified: a camera frame accepted within two camera periods, consistent, IMU in range
  Coasting = 1,  // IMU only since the last accepted camera frame, within the coasting limit
  Invalid = 2,   // not to be trusted (the reasons say why)
};

/// Why a pose is not OK: bits, several may be set.
namespace status_reason {
constexpr std::uint32_t kCoasting = 1u << 0;       // no accepted camera frame for two camera periods
constexpr std::uint32_t kCoastLimit = 1u << 1;     // ... and for longer than the coasting limit
constexpr std::uint32_t kSaturated = 1u << 2;      // IMU counts at their range since the last verification
constexpr std::uint32_t kDiverged = 1u << 3;       // divergence detected: the last good pose is held
constexpr std::uint32_t kClockJump = 1u << 4;      // a forward jump of the IMU clock: pose held
constexpr std::uint32_t kDeviceReset = 1u << 5;    // the device restarted: pose held until re-identified
constexpr std::uint32_t kAmbiguous = 1u << 6;      // identification left several poses (symmetric tool)
constexpr std::uint32_t kInitialising = 1u << 7;   // (re-)initialised, the filter has not converged yet
constexpr std::uint32_t kLost = 1u << 8;           // track lost: identifying again
constexpr std::uint32_t kInconsistent = 1u << 9;   // the NIS tests failed (or the blobs' noise, or the attitude drift test)
constexpr std::uint32_t kShock = 1u << 10;         // an IMU shock (impact) since the last accepted camera frame
constexpr std::uint32_t kUncertain = 1u << 11;     // converged, but the pose σ is above the OK bounds (ok_sigma_p / ok_sigma_deg)
constexpr std::uint32_t kMiscalibrated = 1u << 12;  // the tool's scale in the images contradicts the rig (marker_scale.hpp)
constexpr int kCount = 13;  // the bits above
}  // namespace status_reason

inline const char* to_string(PoseStatus s) {
  switch (s) {
    case PoseStatus::Ok: return "OK";
    case PoseStatus::Coasting: return "COASTING";
    case PoseStatus::Invalid: return "INVALID";
  }
  return "INVALID";
}

/// Comma-separated names of the reason bits (for logs and the summary).
inline std::string reasons_to_string(std::uint32_t r) {
  static const char* const names[status_reason::kCount] = {
      "coasting", "coast-limit",  "saturated", "diverged",  "clock-jump", "device-reset", "ambiguous",
      "initialising", "lost", "inconsistent", "shock", "uncertain", "miscalibrated"};
  std::string s;
  for (int k = 0; k < status_reason::kCount; ++k)
    if (r & (1u << k)) {
      if (!s.empty()) s += ',';
      s += names[k];
    }
  return s;
}

}  // namespace oitrack
