#pragma once
// A bank of pose hypotheses, decided by their innovations.
//
// A marker layout with a k-fold symmetry (the equilateral triangle: k = 3)
// leaves identify_markers k poses that no image separates. The gravity
// direction separates them when the symmetry axis is not vertical
// (identification.hpp); when it is (a tool held under cameras that look
// down), only the motion can: the k poses differ by a rotation S about the
// body's symmetry axis, and a hypothesis maps the gyro and accelerometer
// through that wrong S. Its predicted markers then move as R·exp([Sω]Δt),
// not R·exp([ω]Δt), and its position drifts by the mis-rotated kinematic
// acceleration: the innovations (the ν of the update (36)–(37)) grow with
// the motion, while those of the right hypothesis stay χ²-distributed.
//
// The tracker runs one full track per hypothesis on the same frames and, per
// camera frame, charges each with the cost of explaining the blobs:
//
//   cost = NIS of its kept pairs + gate χ² per blob it leaves unexplained,
//
// the negative log-likelihood up to terms common to all hypotheses (the same
// blobs, the same occlusions). The costs are summed with exponential
// forgetting over `window_s`, so that evidence from a stretch of motion is
// not drowned by a long rest and a random walk of noise-only differences
// cannot add up to a decision. A hypothesis is selected when it is alive,
// has converged, its own innovations are consistent (windowed NIS per dof
// within its χ² band) and every other alive hypothesis costs at least
// `margin` more (a likelihood ratio of e^{margin/2}); a hypothesis that
// loses its track or diverges is out. Without motion the costs stay equal
// and no decision is made: the tracker keeps saying why (ambiguous).
#include <algorithm>
#include <cmath>
#include <limits>

namespace oitrack {

struct HypothesisOptions {
  double margin = 30.0;    // χ² by which the selected hypothesis must beat every other
  double window_s = 2.0;   // forgetting time of the evidence, s
  int min_frames = 5;      // camera frames of evidence before a decision
  double nis_sigmas = 4.0; // consistency: windowed NIS/dof ≤ 1 + nis_sigmas·√(2/dof)
};

/// One hypothesis' windowed evidence.
struct HypothesisEvidence {
  double cost = 0.0;  // Σ λ-weighted frame costs
  double nis = 0.0;   // Σ λ-weighted NIS of the kept pairs
  double dof = 0.0;   // Σ λ-weighted degrees of freedom
  int frames = 0;
  double t = -std::numeric_limits<double>::infinity();  // last frame's time

  /// One camera frame at t_frame: its NIS over dof kept degrees of freedom and
  /// `unexplained` blobs charged `penalty` each.
  void add(double t_frame, double frame_nis, int frame_dof, int unexplained, double penalty, double window_s) {
    const double lam = std::isfinite(t) && t_frame > t ? std::exp(-(t_frame - t) / window_s) : 1.0;
    cost = lam * cost + frame_nis + penalty * unexplained;
    nis = lam * nis + frame_nis;
    dof = lam * dof + frame_dof;
    ++frames;
    t = std::max(t, t_frame);
  }

  bool consistent(double nis_sigmas) const {
    return dof > 0.0 && nis / dof <= 1.0 + nis_sigmas * std::sqrt(2.0 / dof);
  }
};

/// The hypothesis the evidence selects among the alive ones (alive[i],
/// converged[i]), or −1 while none is clearly best.
inline int select_hypothesis(const HypothesisEvidence* ev, const bool* alive, const bool* converged, int k,
                             const HypothesisOptions& opt) {
  int best = -1;
  for (int i = 0; i < k; ++i)
    if (alive[i] && (best < 0 || ev[i].cost < ev[best].cost)) best = i;
  if (best < 0 || !converged[best] || ev[best].frames < opt.min_frames || !ev[best].consistent(opt.nis_sigmas))
    return -1;
  for (int i = 0; i < k; ++i)
    if (i != best && alive[i] && !(ev[i].cost - ev[best].cost >= opt.margin)) return -1;
  return best;
}

}  // namespace oitrack
