#pragma once
// A Tracker run over a simulated stream, for the tests that judge whole runs
// (test_tracker.cpp, test_online_calibration.cpp): every estimate it wrote,
// the truth sample at its time, and the tracker's statistics.
#include <algorithm>
#include <cstddef>
#include <string>
#include <vector>

#include "oitrack/filter/tracker.hpp"
#include "oitrack/io/frame.hpp"
#include "oitrack/io/wire_decoder.hpp"
#include "oitrack/sim/scenario.hpp"

namespace oitrack::fixtures {

struct TrackRun {
  std::vector<Estimate> est;
  std::vector<std::size_t> idx;  // truth index of each estimate
  TrackerStats stats;
  std::vector<AssociationRecord> assoc;  // with log = true
  NavState final_state;
  Mat15 final_P = Mat15::Zero();
  std::vector<std::string> warnings;  // Tracker::take_warning, in order
};

/// The first truth sample at or after t (1e-7 s slack for the stamps' rounding).
inline std::size_t truth_index(const sim::ScenarioOutput& sc, double t) {
  auto it = std::lower_bound(sc.t.begin(), sc.t.end(), t - 1e-7);
  return static_cast<std::size_t>(it - sc.t.begin());
}

inline std::vector<Frame> frames_of(const sim::ScenarioOutput& sc) {
  return decode_all(sc.stream.data(), sc.stream.size(), sc.rig.n_cameras());
}

inline TrackRun run_frames(const sim::ScenarioOutput& sc, const std::vector<Frame>& frames,
                           const TrackerOptions& opt, bool log = false) {
  TrackRun r;
  Tracker tr(sc.rig, opt);
  if (log) tr.set_association_log(&r.assoc);
  Estimate e;
  std::string w;
  for (const Frame& f : frames) {
    if (tr.push(f, &e)) {
      r.est.push_back(e);
      r.idx.push_back(truth_index(sc, e.t));
    }
    while (tr.take_warning(&w)) r.warnings.push_back(w);
  }
  r.stats = tr.stats();
  r.final_state = tr.estimator().state();
  r.final_P = tr.estimator().covariance();
  return r;
}

inline TrackRun run(const sim::ScenarioOutput& sc, const TrackerOptions& opt = {}, bool log = false) {
  return run_frames(sc, frames_of(sc), opt, log);
}

}  // namespace oitrack::fixtures
