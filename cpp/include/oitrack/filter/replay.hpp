#pragma once
// Offline replay: a recorded wire-protocol stream through the decoder and the
// tracker, exactly as oitrack-rt runs it (one pose per IMU frame after the
// initialisation, in arrival order), into column arrays. The vectors are
// sized from the stream length up front (an IMU frame is 24 bytes, so there
// are at most n/24 poses): no heap per sample.
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "oitrack/filter/tracker.hpp"
#include "oitrack/io/wire_decoder.hpp"

namespace oitrack {

struct ReplayOptions {
  bool record_associations = false;  // fill ReplayResult::associations
  bool record_health = false;        // fill ReplayResult::health (filter_health.hpp)
  bool record_covariance = false;    // fill ReplayResult::P (the full covariance per pose)
  bool keep_resolver = true;         // fill resolver_t / resolver_um
};

struct ReplayResult {
  std::size_t n = 0;              // poses (rows)
  std::vector<double> t;          // n
  std::vector<double> p, v;       // n×3 row-major, C, m and m/s
  std::vector<double> q;          // n×4 row-major, x y z w (body → C)
  std::vector<double> ba, bw;     // n×3, B
  std::vector<double> w_body, a;  // n×3: bias-corrected rate (B), acceleration (C)
  std::vector<double> P_diag;     // n×15, the estimator's error definition
  std::vector<double> P;          // n×15×15 with record_covariance (Tracker::pose_covariance), else empty
  std::vector<std::uint32_t> flags;  // n
  std::vector<std::uint8_t> status;    // n, PoseStatus
  std::vector<std::uint32_t> reasons;  // n, status_reason bits
  std::vector<double> calib, calib_sigma;  // n×4 [t̂_d s, b̂ m] and σ (online calibration; empty when off)
  std::vector<double> resolver_t;
  std::vector<std::int32_t> resolver_um;
  std::vector<AssociationRecord> associations;
  FilterHealthLog health;  // with record_health
  // The estimator after the last frame (late CAMERA frames that arrived after
  // the last IMU frame folded in); valid when initialised.
  bool initialised = false;
  double final_t = 0.0;
  NavState final_state;
  Vec15 final_P_diag = Vec15::Zero();
  bool has_calibration = false;     // the online calibration ran
  CalibrationBlock final_calibration;
  DecoderStats decoder;
  TrackerStats tracker;
  std::vector<std::string> warnings;  // the tracker's one-line warnings, as oitrack-rt prints them
  EstimatorKind kind = EstimatorKind::RIEKF;
  Vec3 gravity = Vec3::Zero();
};

/// The stream's n bytes through a Decoder and a Tracker (cpp/src/filter/replay.cpp).
ReplayResult replay(const Rig& rig, const std::uint8_t* data, std::size_t n, const TrackerOptions& opt,
                    const ReplayOptions& ro = {});

}  // namespace oitrack
