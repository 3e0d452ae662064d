// The offline replay (filter/replay.hpp), compiled once with the library.
#include "oitrack/filter/replay.hpp"

namespace oitrack {

ReplayResult replay(const Rig& rig, const std::uint8_t* data, std::size_t n, const TrackerOptions& opt,
                    const ReplayOptions& ro) {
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
    const bool pose = tracker.push(f, &e);
    for (std::string w; tracker.take_warning(&w);) r.warnings.push_back(w);
    if (!pose) return;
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
