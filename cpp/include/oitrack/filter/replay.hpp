#pragma once
// Offline replay: a recorded wire-protocol stream through the decoder and the
// tracker, exactly as oitrack-rt runs it (one pose per IMU frame after the
// initialisation, in arrival order), into column arrays. The vectors are
// sized from the stream length up front (an IMU frame is 24 bytes, so there
// are at most n/24 poses): no heap per sample.
#include <cstddef>
#include <cstdint>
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
  EstimatorKind kind = EstimatorKind::RIEKF;
  Vec3 gravity = Vec3::Zero();
};

inline ReplayResult replay(const Rig& rig, const std::uint8_t* data, std::size_t n, const TrackerOptions& opt,
                           const ReplayOptions& ro = {}) {
  Tracker tracker(rig, opt);
  Decoder dec(rig.n_cameras());
  ReplayResult r;
  r.kind = opt.kind;
  const std::size_t cap = n / (kHeaderSize + 12 + kCrcSize) + 1;
  r.t.reserve(cap);
  for (auto* v : {&r.p, &r.v, &r.ba, &r.bw, &r.w_body, &r.a}) v->reserve(3 * cap);
  r.q.reserve(4 * cap);
  r.P_diag.reserve(15 * cap);
  r.flags.reserve(cap);
  r.status.reserve(cap);
  r.reasons.reserve(cap);
  const bool cal = tracker.calibration() != nullptr;
  if (cal) {
    r.calib.reserve(kCalDim * cap);
    r.calib_sigma.reserve(kCalDim * cap);
  }
  if (ro.record_associations) {
    r.associations.reserve(n / 50 * 8 + 16);
    tracker.set_association_log(&r.associations);
  }
  if (ro.record_health) {
    r.health.frames.reserve(n / 50 + 16);
    r.health.innovations.reserve(n / 50 * 8 + 16);
    tracker.set_health_log(&r.health);
  }
  if (ro.record_covariance) r.P.reserve(kErrDim * kErrDim * cap);
  Estimate e;
  auto on_frame = [&](const Frame& f) {
    if (f.type == FrameType::Resolver && ro.keep_resolver) {
      r.resolver_t.push_back(f.t);
      r.resolver_um.push_back(f.resolver_um);
    }
    if (!tracker.push(f, &e)) return;
    r.t.push_back(e.t);
    for (int k = 0; k < 3; ++k) {
      r.p.push_back(e.p[k]);
      r.v.push_back(e.v[k]);
      r.ba.push_back(e.ba[k]);
      r.bw.push_back(e.bw[k]);
      r.w_body.push_back(e.w_body[k]);
      r.a.push_back(e.a[k]);
    }
    const Quat q = positive_w(e.q);  // as oitrack-rt prints it
    r.q.push_back(q.x());
    r.q.push_back(q.y());
    r.q.push_back(q.z());
    r.q.push_back(q.w());
    for (int k = 0; k < 15; ++k) r.P_diag.push_back(e.P_diag[k]);
    if (ro.record_covariance) {
      const Mat15 P = tracker.pose_covariance();
      r.P.insert(r.P.end(), P.data(), P.data() + kErrDim * kErrDim);
    }
    r.flags.push_back(e.flags);
    r.status.push_back(static_cast<std::uint8_t>(e.status));
    r.reasons.push_back(e.reasons);
    if (cal)
      for (int k = 0; k < kCalDim; ++k) {
        r.calib.push_back(e.calib[k]);
        r.calib_sigma.push_back(e.calib_sigma[k]);
      }
  };
  dec.feed(data, n, on_frame);
  dec.finish(on_frame);
  r.n = r.t.size();
  r.initialised = tracker.initialized();
  r.final_t = tracker.estimator().time();
  r.final_state = tracker.estimator().state();
  r.final_P_diag = tracker.estimator().covariance().diagonal();
  if (const CalibrationBlock* c = tracker.calibration()) {
    r.has_calibration = true;
    r.final_calibration = *c;
  }
  r.decoder = dec.stats();
  r.tracker = tracker.stats();
  r.gravity = tracker.filter_config().gravity;
  return r;
}

}  // namespace oitrack
