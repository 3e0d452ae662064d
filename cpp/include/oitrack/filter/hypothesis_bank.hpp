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
//   cost = NIS of its kept pairs + Σ d² of the pairs it dropped (ambiguous,
//          or by the batch test) + gate χ² per blob no marker took,
//
// the negative log-likelihood up to terms common to all hypotheses (the same
// blobs, the same occlusions). The costs are summed with exponential
// forgetting over `window_s`, so that evidence from a stretch of motion is
// not drowned by a long rest and a random walk of noise-only differences
// cannot add up to a decision. The costs compare only when every hypothesis
// has taken the same frames. A hypothesis is selected when it is alive,
// has converged, its own innovations are consistent (windowed NIS per dof
// within its χ² band) and every other alive hypothesis costs at least
// `margin` more (a likelihood ratio of e^{margin/2}) and explains the blobs
// worse on its own terms (its NIS per dof beyond its χ² band, or clearly more
// blobs left unexplained, by `loser_sigmas`): a rival that explains the blobs
// as well as the best one is not told apart, whatever small differences
// between the two tracks add up to. A hypothesis that diverges, loses its
// track or holds is out: evidence against it when it explains the blobs
// worse than the best by the same test, otherwise none, and the bank ends
// undecided. Nor is anything decided before the tool has turned its symmetry
// axis or moved across it (min_tilt_rad, min_shift_m): what the poses'
// innovations differ by before that is the tracks' own small differences,
// not the motion. Without motion
// the costs stay equal and no decision is made: the tracker keeps saying why
// (ambiguous).
#include <algorithm>
#include <cmath>
#include <limits>

namespace oitrack {

struct HypothesisOptions {
  double margin = 30.0;    // χ² by which the selected hypothesis must beat every other
  double window_s = 2.0;   // forgetting time of the evidence, s
  int min_frames = 5;      // camera frames of evidence before a decision
  double nis_sigmas = 4.0; // consistency: windowed NIS/dof ≤ 1 + nis_sigmas·√(2/dof)
  double loser_sigmas = 3.0;  // a rival loses only if it explains the blobs worse on its own (worse_than)
  // The motion that can tell the poses apart: they differ by a rotation about
  // the symmetry axis u, so only a turn of u (min_tilt_rad) or a shift across
  // it (min_shift_m) since the tracks converged separates them. Before either,
  // no decision, whatever the costs.
  double min_tilt_rad = 3.0 * 0.017453292519943295;
  double min_shift_m = 0.015;
};

/// One hypothesis' windowed evidence.
struct HypothesisEvidence {
  double cost = 0.0;  // Σ λ-weighted frame costs
  double nis = 0.0;   // Σ λ-weighted NIS of the kept pairs
  double dof = 0.0;   // Σ λ-weighted degrees of freedom
  double unexplained = 0.0;  // Σ λ-weighted blobs left unexplained
  int frames = 0;
  double t = -std::numeric_limits<double>::infinity();  // last frame's time

  /// One camera frame at t_frame: its NIS over frame_dof degrees of freedom
  /// and `unexplained_blobs` blobs charged `penalty` each.
  void add(double t_frame, double frame_nis, int frame_dof, int unexplained_blobs, double penalty, double window_s) {
    const double lam = std::isfinite(t) && t_frame > t ? std::exp(-(t_frame - t) / window_s) : 1.0;
    cost = lam * cost + frame_nis + penalty * unexplained_blobs;
    nis = lam * nis + frame_nis;
    dof = lam * dof + frame_dof;
    unexplained = lam * unexplained + unexplained_blobs;
    ++frames;
    t = std::max(t, t_frame);
  }

  bool consistent(double nis_sigmas) const {
    return dof > 0.0 && nis / dof <= 1.0 + nis_sigmas * std::sqrt(2.0 / dof);
  }

  /// This hypothesis explains the blobs worse than `best` on its own terms:
  /// its NIS per dof beyond its χ² band by `sigmas`, or more blobs left
  /// unexplained than best's by `sigmas` of their count's Poisson spread
  /// (reflections are unexplained for every hypothesis alike).
  bool worse_than(const HypothesisEvidence& best, double sigmas) const {
    return !consistent(sigmas) ||
           unexplained - best.unexplained > sigmas * std::sqrt(std::max(best.unexplained, 1.0));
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
  // Only costs of the same frames compare: a hypothesis whose time-offset
  // estimate puts a frame before the newest IMU sample has it already, the
  // others once the next sample arrives.
  for (int i = 0; i < k; ++i)
    if (alive[i] && ev[i].frames != ev[best].frames) return -1;
  for (int i = 0; i < k; ++i)
    if (i != best && alive[i] &&
        !(ev[i].cost - ev[best].cost >= opt.margin && ev[i].worse_than(ev[best], opt.loser_sigmas)))
      return -1;
  return best;
}

}  // namespace oitrack
