#pragma once
// What the tracker writes per IMU frame: the pose, its state, covariance
// diagonal, flags and status (tracker.hpp).
#include <cstdint>

#include "oitrack/filter/online_calibration.hpp"
#include "oitrack/filter/pose_status.hpp"
#include "oitrack/filter/state.hpp"
#include "oitrack/model/geometry.hpp"

namespace oitrack {

struct Estimate {
  // Flag bits.
  static constexpr std::uint32_t kCoasting = 1u << 0;          // no correction for coast_after_s
  static constexpr std::uint32_t kJustInitialised = 1u << 1;   // first pose after the initialisation
  static constexpr std::uint32_t kReinitialised = 1u << 2;     // first pose after a re-initialisation
  static constexpr std::uint32_t kLost = 1u << 3;              // track lost: identifying again
  static constexpr std::uint32_t kCorrected = 1u << 4;         // a camera correction since the last pose
  static constexpr std::uint32_t kLateCorrection = 1u << 5;    // a late frame folded in since the last pose
  static constexpr std::uint32_t kDiverged = 1u << 6;          // divergence detected, pose held
  static constexpr std::uint32_t kBatchRejected = 1u << 7;     // a batch failed the NIS test since the last pose

  double t = 0.0;
  Vec3 p = Vec3::Zero(), v = Vec3::Zero();
  Quat q = Quat::Identity();
  Vec3 ba = Vec3::Zero(), bw = Vec3::Zero();
  Vec3 w_body = Vec3::Zero();  // ω_m − ω̂_b, B, rad/s
  Vec3 a = Vec3::Zero();       // G + R(q̂)(a_m − â_b): acceleration in C, m/s²
  Vec15 P_diag = Vec15::Zero();  // in the estimator's error definition (position: of the reported point)
  // Online calibration (zero when off): [t̂_d (s), b̂ (m, B)] and their σ.
  VecC calib = VecC::Zero(), calib_sigma = VecC::Zero();
  std::uint32_t flags = 0;
  PoseStatus status = PoseStatus::Invalid;
  std::uint32_t reasons = 0;  // status_reason bits: why it is not OK
};

constexpr std::uint32_t kCoasting = Estimate::kCoasting;
constexpr std::uint32_t kJustInitialised = Estimate::kJustInitialised;
constexpr std::uint32_t kReinitialised = Estimate::kReinitialised;
constexpr std::uint32_t kLost = Estimate::kLost;
constexpr std::uint32_t kCorrected = Estimate::kCorrected;
constexpr std::uint32_t kLateCorrection = Estimate::kLateCorrection;
constexpr std::uint32_t kDiverged = Estimate::kDiverged;
constexpr std::uint32_t kBatchRejected = Estimate::kBatchRejected;

}  // namespace oitrack
