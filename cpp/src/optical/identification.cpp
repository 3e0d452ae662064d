// The identification's implementation (optical/identification.hpp describes
// the method): the candidate search and the pose fits, compiled once.
#include "oitrack/optical/identification.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

#include "oitrack/optical/absolute_orientation.hpp"
#include "oitrack/optical/pose_profile.hpp"
#include "oitrack/optical/triangulation.hpp"

namespace oitrack {

PoseRefinement refine_pose(const Rig& rig, const MarkerObs* obs, int n, double pixel_noise, const Quat& q0,
                           const Vec3& p0, int max_iterations, bool with_cov) {
  PoseRefinement out;
  out.q = q0.normalized();
  out.p = p0;
  if (n < 3 || !(pixel_noise > 0.0)) return out;
  const double s2 = pixel_noise * pixel_noise;
  auto evaluate = [&](const Quat& q, const Vec3& p, Mat6* H, Vec6* g, double* cost) {
    return detail::reprojection_cost(rig, obs, n, q.toRotationMatrix(), p, cost, H, g);
  };
  Mat6 H;
  Vec6 g;
  double cost = 0.0;
  if (!evaluate(out.q, out.p, &H, &g, &cost)) return out;
  for (int it = 0; it < max_iterations; ++it) {
    const Eigen::LDLT<Mat6> ldlt(H);
    if (ldlt.info() != Eigen::Success) return out;
    Vec6 dx = ldlt.solve(g);
    if (!dx.allFinite()) return out;
    // Converged: the step moves nothing by more than 0.1 µm or 0.1 µrad.
    if (dx.lpNorm<Eigen::Infinity>() < 1e-7) break;
    bool accepted = false;
    for (int h = 0; h < 10 && !accepted; ++h) {
      const Quat q2 = (rotvec_to_quat(dx.tail<3>()) * out.q).normalized();  // q ← exp(θ/2)∗q
      const Vec3 p2 = out.p + dx.head<3>();
      double c2 = 0.0;
      if (evaluate(q2, p2, nullptr, nullptr, &c2) && c2 <= cost * (1.0 + 1e-12) + 1e-24) {
        out.q = q2;
        out.p = p2;
        accepted = true;
      } else {
        dx *= 0.5;
      }
    }
    if (!accepted) break;  // no decrease along the Gauss–Newton direction: at the minimum
    if (!evaluate(out.q, out.p, &H, &g, &cost)) return out;
  }
  out.chi2 = cost / s2;
  out.rms_px = std::sqrt(cost / (2.0 * n));
  // Observability: the normal matrix must be well conditioned.
  const Eigen::LDLT<Mat6> ldlt(H);
  const Vec6 d = ldlt.vectorD();
  if (ldlt.info() != Eigen::Success || !(d.minCoeff() > 1e-12 * d.maxCoeff()) || !(d.minCoeff() > 0.0)) return out;
  if (with_cov) out.cov = s2 * ldlt.solve(Mat6::Identity());
  out.ok = out.q.coeffs().allFinite() && out.p.allFinite();
  return out;
}

int associate_with_pose(const Rig& rig, const BlobSet& blobs, const Quat& q, const Vec3& p, double gate_px,
                        MarkerObs* out, int max_out, int* blob_index) {
  const Mat3 R = q.normalized().toRotationMatrix();
  const int nm = rig.n_markers(), nc = rig.n_cameras();
  struct Pair {
    double d2;
    int marker, blob;
  };
  std::array<Pair, kMaxMarkers * kMaxBlobs> pairs;
  int n_out = 0;
  for (int c = 0; c < nc; ++c) {
    Vec2 pred[kMaxMarkers];
    bool vis[kMaxMarkers];
    for (int m = 0; m < nm; ++m) vis[m] = detail::project_marker(rig, m, c, R, p, &pred[m]);
    int np = 0;
    for (int b = 0; b < blobs.n; ++b) {
      const Blob& bl = blobs.blobs[static_cast<std::size_t>(b)];
      if (bl.camera != c) continue;
      for (int m = 0; m < nm; ++m) {
        if (!vis[m]) continue;
        const double d2 = (bl.px - pred[m]).squaredNorm();
        if (d2 < gate_px * gate_px) pairs[static_cast<std::size_t>(np++)] = Pair{d2, m, b};
      }
    }
    std::sort(pairs.begin(), pairs.begin() + np, [](const Pair& a, const Pair& b) { return a.d2 < b.d2; });
    bool used_m[kMaxMarkers] = {false};
    std::array<bool, kMaxBlobs> used_b{};
    for (int k = 0; k < np && n_out < max_out; ++k) {
      const Pair& pr = pairs[static_cast<std::size_t>(k)];
      if (used_m[pr.marker] || used_b[static_cast<std::size_t>(pr.blob)]) continue;
      used_m[pr.marker] = true;
      used_b[static_cast<std::size_t>(pr.blob)] = true;
      out[n_out] = MarkerObs{pr.marker, c, blobs.blobs[static_cast<std::size_t>(pr.blob)].px};
      if (blob_index) blob_index[n_out] = pr.blob;
      ++n_out;
    }
  }
  return n_out;
}

namespace detail {

constexpr int kMaxIdCandidates = 64;

/// The range [lo, hi] of lengths D for which the sphere ‖δ'‖ = D comes within
/// k Mahalanobis units of δ ~ N(δ, Σ + (tol/k)² I). The nearest point is
/// δ'(μ) = (I + μΣ)⁻¹δ (Lagrange; μ ∈ (−1/λ_max, 0) for D > ‖δ‖, μ > 0 for
/// D < ‖δ‖); D and the cost are monotone in μ on each side, so each bound is a
/// one-dimensional root.
inline void distance_range(const Vec3& delta, const Mat3& cov, double tol, double k, double* lo, double* hi) {
  const Mat3 S = cov + (tol / k) * (tol / k) * Mat3::Identity();
  Eigen::SelfAdjointEigenSolver<Mat3> es;
  es.computeDirect(S);
  const Vec3 lam = es.eigenvalues().cwiseMax(1e-18);
  const Vec3 d = es.eigenvectors().transpose() * delta;
  auto cost = [&](double mu) {  // Mahalanobis² of δ − δ'(μ)
    double c = 0.0;
    for (int a = 0; a < 3; ++a) {
      const double f = mu * lam[a] / (1.0 + mu * lam[a]);
      c += d[a] * d[a] * f * f / lam[a];
    }
    return c;
  };
  auto length = [&](double mu) {
    double l = 0.0;
    for (int a = 0; a < 3; ++a) l += d[a] * d[a] / ((1.0 + mu * lam[a]) * (1.0 + mu * lam[a]));
    return std::sqrt(l);
  };
  const double k2 = k * k;
  // Upper bound: μ from 0 down towards −1/λ_max, where the cost grows without bound.
  {
    double a = 0.0, b = -1.0 / lam.maxCoeff();
    for (int it = 0; it < 30; ++it) {
      const double m = 0.5 * (a + b);
      (cost(m) > k2 ? b : a) = m;
    }
    *hi = length(a);
  }
  // Lower bound: μ from 0 up; the cost tends to δᵀΣ⁻¹δ (the two points could coincide).
  {
    double inf_cost = 0.0;
    for (int a = 0; a < 3; ++a) inf_cost += d[a] * d[a] / lam[a];
    if (inf_cost <= k2) {
      *lo = 0.0;
    } else {
      double a = 0.0, b = 1.0 / lam.minCoeff();
      while (cost(b) < k2) b *= 4.0;
      for (int it = 0; it < 30; ++it) {
        const double m = 0.5 * (a + b);
        (cost(m) > k2 ? b : a) = m;
      }
      *lo = length(a);
    }
  }
}

/// Standard normal quantile: Newton on Φ(z) = ½·erfc(−z/√2).
inline double normal_quantile(double p) {
  p = std::clamp(p, 1e-15, 1.0 - 1e-15);
  double z = 0.0;
  for (int it = 0; it < 60; ++it) {
    const double f = 0.5 * std::erfc(-z / std::sqrt(2.0)) - p;
    const double pdf = std::exp(-0.5 * z * z) / std::sqrt(2.0 * M_PI);
    const double step = std::clamp(f / std::max(pdf, 1e-300), -2.0, 2.0);
    z -= step;
    if (std::abs(step) < 1e-12) break;
  }
  return z;
}

/// χ²_k quantile by Wilson–Hilferty (k ≥ 1; within ≈ 3 % at p ≤ 0.99999,
/// conservative in the tail), exact for k = 2. A gate, not a statistic.
inline double chi2_gate(int k, double p) {
  if (k <= 0) return 0.0;
  if (k == 2) return -2.0 * std::log1p(-std::min(p, 1.0 - 1e-15));
  const double z = normal_quantile(p), h = 2.0 / (9.0 * k);
  const double w = std::max(1.0 - h + z * std::sqrt(h), 0.05);
  return k * w * w * w;
}

constexpr int kMaxIdHypotheses = 48;
constexpr int kIdObs = kMaxMarkers * kMaxCameras;

struct IdCandidate {
  Vec3 X;
  Mat3 cov;
  int blob_a, blob_b;
};

/// A labeling: blob index per (marker, camera), −1 when none.
struct IdLabeling {
  std::array<std::int8_t, kMaxMarkers * kMaxCameras> blob;
  void clear() { blob.fill(-1); }
  std::int8_t& at(int m, int c) { return blob[static_cast<std::size_t>(m * kMaxCameras + c)]; }
  std::int8_t at(int m, int c) const { return blob[static_cast<std::size_t>(m * kMaxCameras + c)]; }
};

struct IdHypothesis {
  IdLabeling lab;
  Quat q;
  Vec3 p;
  Mat6 cov;
  double score, chi2, chi2_px, rms;
  int n_obs, found, triangulated;
  bool acceptable;
};

struct IdSearch {
  const Rig* rig;
  const BlobSet* blobs;
  const IdentifyOptions* opt;
  double sigma;    // pixel noise
  double sigma_m;  // the rig's marker error, m
  int nm, nc, nblobs_valid;
  int ncand = 0;
  std::array<IdCandidate, kMaxIdCandidates> cand;
  // Range [lo, hi] of rig distances compatible with each candidate pair.
  std::array<float, kMaxIdCandidates * kMaxIdCandidates> dlo, dhi;
  std::array<double, kMaxMarkers * kMaxMarkers> D;  // rig marker distances
  int nhyp = 0;
  std::array<IdHypothesis, kMaxIdHypotheses> hyp;
  int seeds = 0;
  bool overflow = false;
  Vec3 front_B, centroid_B, cam_centre, accel_B, gravity_C;
  bool use_facing = false, use_gravity = false;
  std::array<double, kIdObs + 1> accept_chi2;  // by n_obs (< 0: not computed yet)
  double seed_chi2 = 0.0;
  double fmax = 0.0;

  double accept_threshold(int n_obs) {
    double& t = accept_chi2[static_cast<std::size_t>(n_obs)];
    if (t < 0.0) t = chi2_gate(2 * n_obs - 6, opt->accept_prob);
    return t;
  }

  bool pair_ok(int mi, int ki, int mj, int kj) const {
    if (ki == kj) return false;
    const IdCandidate &a = cand[static_cast<std::size_t>(ki)], &b = cand[static_cast<std::size_t>(kj)];
    if (a.blob_a == b.blob_a || a.blob_a == b.blob_b || a.blob_b == b.blob_a || a.blob_b == b.blob_b) return false;
    const std::size_t ij = static_cast<std::size_t>(ki * kMaxIdCandidates + kj);
    const double Dm = D[static_cast<std::size_t>(mi * kMaxMarkers + mj)];
    return !(Dm < static_cast<double>(dlo[ij]) || Dm > static_cast<double>(dhi[ij]));
  }

  // σ_eff² of one observation at depth Z in a camera of focal length f.
  double var_eff(double f, double Z) const {
    const double s = f * sigma_m / std::max(Z, 1e-3);
    return sigma * sigma + s * s;
  }

  // The association gate for a pose: at the nearest marker depth.
  double gate_for(const Mat3& R, const Vec3& p) const {
    double zmin = std::numeric_limits<double>::infinity();
    for (int c = 0; c < nc; ++c) zmin = std::min(zmin, rig->extrinsics[static_cast<std::size_t>(c)].apply(p + R * centroid_B).z());
    const double g = std::sqrt(chi2_gate(2, opt->accept_prob) * var_eff(fmax, zmin));
    return std::max(opt->gate_px, g);
  }

  // χ² of obs for the pose: pixel (σ) and effective (σ_eff); false when a marker is behind a camera.
  bool chi2_of(const Mat3& R, const Vec3& p, const MarkerObs* obs, int n, double* chi2_px, double* chi2_eff) const {
    *chi2_px = *chi2_eff = 0.0;
    for (int k = 0; k < n; ++k) {
      Vec2 px;
      if (!detail::project_marker(*rig, obs[k].marker, obs[k].camera, R, p, &px)) return false;
      const Extrinsic& e = rig->extrinsics[static_cast<std::size_t>(obs[k].camera)];
      const double Z = e.apply(p + R * rig->markers[static_cast<std::size_t>(obs[k].marker)]).z();
      const double e2 = (px - obs[k].px).squaredNorm();
      *chi2_px += e2 / (sigma * sigma);
      *chi2_eff += e2 / var_eff(rig->cameras[static_cast<std::size_t>(obs[k].camera)].fx, Z);
    }
    return true;
  }

  // The priors: false when the pose (q, p) is impossible. slack loosens them
  // for the coarse Umeyama pose.
  bool plausible(const Mat3& R, const Vec3& p, double slack) const {
    if (use_facing) {
      const Vec3 f = R * front_B;
      const Vec3 los = cam_centre - (p + R * centroid_B);
      const double facing = f.dot(los) / (f.norm() * los.norm());
      if (facing < opt->facing_min - slack) return false;
    }
    if (use_gravity) {
      const Vec3 up = R * accel_B;  // ≈ −G when the unit does not accelerate
      const double c = -up.dot(gravity_C) / (up.norm() * gravity_C.norm());
      if (std::acos(std::clamp(c, -1.0, 1.0)) > opt->gravity_tol_rad + slack) return false;
    }
    return true;
  }

  // A seed whose three (marker, blob) pairs an evaluated labeling already
  // contains converges to that labeling: skip it.
  bool covered(const int* m, const int* k) const {
    for (int i = 0; i < nhyp; ++i) {
      const IdLabeling& l = hyp[static_cast<std::size_t>(i)].lab;
      bool all = true;
      for (int s = 0; s < 3 && all; ++s) {
        const IdCandidate& c = cand[static_cast<std::size_t>(k[s])];
        all = l.at(m[s], blobs->blobs[static_cast<std::size_t>(c.blob_a)].camera) == c.blob_a &&
              l.at(m[s], blobs->blobs[static_cast<std::size_t>(c.blob_b)].camera) == c.blob_b;
      }
      if (all) return true;
    }
    return false;
  }

  // 3. Seeds: every marker triple on every compatible candidate triple.
  void search() {
    for (int a = 0; a < nm; ++a)
      for (int b = a + 1; b < nm; ++b)
        for (int c = b + 1; c < nm; ++c)
          for (int ka = 0; ka < ncand; ++ka)
            for (int kb = 0; kb < ncand; ++kb) {
              if (!pair_ok(a, ka, b, kb)) continue;
              for (int kc = 0; kc < ncand; ++kc) {
                if (!pair_ok(a, ka, c, kc) || !pair_ok(b, kb, c, kc)) continue;
                const int m[3] = {a, b, c}, k[3] = {ka, kb, kc};
                if (covered(m, k)) continue;
                if (seeds >= opt->max_seeds) {
                  overflow = true;
                  return;
                }
                ++seeds;
                evaluate(m, k);
              }
            }
  }

  static constexpr double kUncertainTilt = 0.05;  // rad (3°) of attitude σ: the mirrored tilt is possible

  // 4. The proper rigid fit of a seed, extended to every blob it explains.
  void evaluate(const int* m, const int* k) {
    const Rig& r = *rig;
    Vec3 body[3], cam[3];
    MarkerObs obs[kIdObs];
    int bidx[kIdObs];
    int no = 0;
    for (int s = 0; s < 3; ++s) {
      const IdCandidate& c = cand[static_cast<std::size_t>(k[s])];
      body[s] = r.markers[static_cast<std::size_t>(m[s])];
      cam[s] = c.X;
      for (int b : {c.blob_a, c.blob_b}) {
        const Blob& bl = blobs->blobs[static_cast<std::size_t>(b)];
        bidx[no] = b;
        obs[no++] = MarkerObs{m[s], bl.camera, bl.px};
      }
    }
    const PoseFit fit = fit_pose(body, cam, 3);  // Umeyama: a rotation, never a reflection
    if (!fit.ok) return;
    // No prior on the Umeyama pose: at a few metres its tilt can be tens of degrees off.
    PoseRefinement ref = refine_pose(r, obs, no, sigma, fit.q, fit.p, opt->max_iterations, false);
    if (!ref.ok) return;
    Mat3 R = ref.q.toRotationMatrix();
    double c_px = 0.0, c_eff = 0.0;
    if (!chi2_of(R, ref.p, obs, no, &c_px, &c_eff) || !(c_eff <= seed_chi2)) return;
    // Associate every blob by the refined pose and refine again, until the
    // association no longer changes.
    for (int round = 0; round < 3; ++round) {
      MarkerObs obs2[kIdObs];
      int bidx2[kIdObs];
      const int no2 = associate_with_pose(r, *blobs, ref.q, ref.p, gate_for(R, ref.p), obs2, kIdObs, bidx2);
      bool same = no2 == no;
      for (int i = 0; i < no2 && same; ++i) {
        bool found = false;
        for (int j = 0; j < no && !found; ++j) found = bidx[j] == bidx2[i] && obs[j].marker == obs2[i].marker;
        same = found;
      }
      if (same && round > 0) break;
      no = no2;
      std::copy(obs2, obs2 + no2, obs);
      std::copy(bidx2, bidx2 + no2, bidx);
      if (same) break;  // the seed's blobs are all there is: already refined on them
      const PoseRefinement r2 = refine_pose(r, obs, no, sigma, ref.q, ref.p, opt->max_iterations, false);
      if (!r2.ok) return;
      ref = r2;
      R = ref.q.toRotationMatrix();
    }
    IdHypothesis h;
    h.lab.clear();
    int per_marker[kMaxMarkers] = {0};
    for (int i = 0; i < no; ++i) {
      h.lab.at(obs[i].marker, obs[i].camera) = static_cast<std::int8_t>(bidx[i]);
      ++per_marker[obs[i].marker];
    }
    int found = 0, tri = 0, missing = 0;
    for (int mm = 0; mm < nm; ++mm) {
      found += per_marker[mm] > 0;
      tri += per_marker[mm] >= 2;
      for (int c = 0; c < nc; ++c) {
        if (h.lab.at(mm, c) >= 0) continue;
        Vec2 px;
        if (detail::project_marker(r, mm, c, R, ref.p, &px) && r.cameras[static_cast<std::size_t>(c)].in_image(px))
          ++missing;
      }
    }
    if (tri < opt->min_triangulated || no < 3) return;
    // Same labeling as one seen before: the same pose.
    for (int i = 0; i < nhyp; ++i)
      if (hyp[static_cast<std::size_t>(i)].lab.blob == h.lab.blob) return;
    // The χ² of the pose ref, its covariance and attitude σ; the priors are
    // loosened by 3σ of the attitude (far away it is uncertain by degrees).
    PoseRefinement fin;
    double att_sigma = 0.0;
    auto assess = [&] {
      R = ref.q.toRotationMatrix();
      if (!chi2_of(R, ref.p, obs, no, &c_px, &c_eff)) return false;
      fin = refine_pose(r, obs, no, sigma, ref.q, ref.p, 2, true);  // the covariance
      if (!fin.ok) return false;
      att_sigma = std::sqrt(std::max(fin.cov.bottomRightCorner<3, 3>().trace(), 0.0));
      return true;
    };
    auto priors_hold = [&] { return plausible(R, ref.p, std::min(3.0 * att_sigma, 0.5)); };
    if (!assess()) return;
    if (!priors_hold()) {
      // Far away and noisy, the tilt of a flat layout is barely seen: the
      // refinement may have settled in the mirrored tilt. With gravity known,
      // start again from the attitude turned onto it; the blobs decide. (Only
      // for a pose that fits them with an attitude they leave uncertain by
      // degrees: otherwise the layout, not the tilt, is wrong.)
      if (!use_gravity || !(c_eff <= accept_threshold(no)) || !(att_sigma > kUncertainTilt)) return;
      const Quat turn = Quat::FromTwoVectors(R * accel_B, -gravity_C);
      const Quat q0 = (turn * ref.q).normalized();
      const Vec3 p0 = ref.p + R * centroid_B - q0 * centroid_B;
      const PoseRefinement again = refine_pose(r, obs, no, sigma, q0, p0, opt->max_iterations, false);
      if (!again.ok) return;
      ref = again;
      if (!assess() || !priors_hold()) return;
    }
    h.q = ref.q;
    h.p = ref.p;
    h.cov = fin.cov;
    h.chi2 = c_eff;
    h.chi2_px = c_px;
    h.rms = std::sqrt(c_px * sigma * sigma / (2.0 * no));
    h.n_obs = no;
    h.found = found;
    h.triangulated = tri;
    h.acceptable = c_eff <= accept_threshold(no) && (!(opt->max_rms_px > 0.0) || h.rms <= opt->max_rms_px);
    // The ranking is the likelihood of the rig as given (pixel χ²): the
    // marker error σ_m widens what is acceptable, not what is distinct.
    const double gate = gate_for(R, ref.p);
    const double lambda = opt->unexplained_penalty >= 0.0 ? opt->unexplained_penalty : gate * gate / (sigma * sigma);
    h.score = c_px + lambda * (nblobs_valid - no) + opt->missing_penalty * missing;
    if (nhyp < kMaxIdHypotheses) {
      hyp[static_cast<std::size_t>(nhyp++)] = h;
      return;
    }
    // Table full: replace an unacceptable labeling, else the worst one.
    int worst = -1;
    for (int i = 0; i < nhyp; ++i) {
      const IdHypothesis& o = hyp[static_cast<std::size_t>(i)];
      if (worst < 0 || (!o.acceptable && hyp[static_cast<std::size_t>(worst)].acceptable) ||
          (o.acceptable == hyp[static_cast<std::size_t>(worst)].acceptable && o.score > hyp[static_cast<std::size_t>(worst)].score))
        worst = i;
    }
    IdHypothesis& w = hyp[static_cast<std::size_t>(worst)];
    if (w.acceptable) overflow = true;  // an acceptable pose is lost
    if (!w.acceptable || (h.acceptable && h.score < w.score)) w = h;
  }
};

/// Fills a PoseCandidate from a hypothesis.
inline void fill_candidate(const IdHypothesis& h, const BlobSet& blobs, int nm, int nc, PoseCandidate* out) {
  out->q = h.q;
  out->p = h.p;
  out->cov = h.cov;
  out->chi2 = h.chi2;
  out->score = h.score;
  out->rms_px = h.rms;
  out->markers_found = h.found;
  out->markers_triangulated = h.triangulated;
  out->n_obs = 0;
  for (int m = 0; m < nm; ++m)
    for (int c = 0; c < nc; ++c) {
      const int b = h.lab.at(m, c);
      if (b < 0) continue;
      out->obs[static_cast<std::size_t>(out->n_obs++)] = MarkerObs{m, c, blobs.blobs[static_cast<std::size_t>(b)].px};
    }
}

/// True when two labelings give the same pose: no blob is taken for two
/// different markers, and the poses agree within their covariances (6-dof
/// Mahalanobis below gate) or share three markers triangulated on the same
/// blobs (which fix the pose). A marker hidden in one, or a spurious blob
/// taking a marker's place in one camera, is the same pose; a relabeling is not.
inline bool same_pose(const IdHypothesis& a, const IdHypothesis& b, int nm, int nc, double gate) {
  int shared = 0;
  for (int m = 0; m < nm; ++m) {
    int same_blobs = 0;
    for (int c = 0; c < nc; ++c) {
      const int x = a.lab.at(m, c);
      if (x < 0) continue;
      if (b.lab.at(m, c) == x) ++same_blobs;
      for (int m2 = 0; m2 < nm; ++m2)
        if (m2 != m && b.lab.at(m2, c) == x) return false;  // blob x is m in a, m2 in b
    }
    shared += same_blobs >= 2;
  }
  if (shared >= 3) return true;
  Vec6 d;
  d.head<3>() = a.p - b.p;
  d.tail<3>() = quat_to_rotvec(a.q * b.q.conjugate());
  const Eigen::LDLT<Mat6> ldlt(a.cov + b.cov);
  if (ldlt.info() != Eigen::Success) return false;
  const double d2 = d.dot(ldlt.solve(d));
  return std::isfinite(d2) && d2 < gate;
}

/// A twin closer than this to the pose is that pose.
constexpr double kSamePoseRad = 0.035;

/// The twin of candidate c (refined to fin) under symmetry sym: the same
/// blobs taken for the relabeled markers, refined from the pose that maps
/// them there (exact for an exact symmetry). False when that fails.
inline bool twin_of(const Rig& rig, const MarkerSymmetry& sym, const PoseCandidate& c, const PoseRefinement& fin,
                    double pixel_noise, int iterations, PoseCandidate* tw) {
  const int nm = static_cast<int>(rig.markers.size());
  Vec3 t = Vec3::Zero();
  for (int i = 0; i < nm; ++i)
    t += rig.markers[static_cast<std::size_t>(sym.perm[static_cast<std::size_t>(i)])] -
         sym.R * rig.markers[static_cast<std::size_t>(i)];
  t /= nm;
  const Mat3 R2 = fin.q.toRotationMatrix() * sym.R.transpose();
  *tw = c;
  for (int k = 0; k < c.n_obs; ++k) {
    MarkerObs& o = tw->obs[static_cast<std::size_t>(k)];
    if (o.marker < 0 || o.marker >= nm) return false;
    o.marker = sym.perm[static_cast<std::size_t>(o.marker)];
  }
  const PoseRefinement r = refine_pose(rig, tw->obs.data(), tw->n_obs, pixel_noise, Quat(R2).normalized(),
                                       fin.p - R2 * t, iterations, true);
  if (!r.ok) return false;
  tw->q = r.q;
  tw->p = r.p;
  tw->cov = r.cov;
  tw->rms_px = r.rms_px;
  // The same blobs, unexplained and missing alike: the fits differ by χ² alone.
  tw->chi2 = c.chi2 + (r.chi2 - fin.chi2);
  tw->score = c.score + (r.chi2 - fin.chi2);
  return true;
}

}  // namespace detail

Identification identify_markers(const Rig& rig, const BlobSet& blobs, double pixel_noise,
                                const IdentifyOptions& opt) {
  Identification out;
  const int nc = rig.n_cameras(), nm = rig.n_markers();
  if (nc < 2 || nc > kMaxCameras || nm < 3 || nm > kMaxMarkers || !(pixel_noise > 0.0) ||
      !(opt.accept_prob > 0.0 && opt.accept_prob < 1.0))
    return out;
  detail::IdSearch S;
  S.rig = &rig;
  S.blobs = &blobs;
  S.opt = &opt;
  S.sigma = pixel_noise;
  S.sigma_m = opt.geometry_sigma > 0.0 ? std::max(opt.geometry_tol_m, 0.0) / opt.geometry_sigma : 0.0;
  S.nm = nm;
  S.nc = nc;
  S.accept_chi2.fill(-1.0);
  // A seed's six blobs, refined on themselves (dof 6): ten times looser than the final test.
  S.seed_chi2 = detail::chi2_gate(6, 1.0 - 0.1 * (1.0 - opt.accept_prob));
  S.fmax = 0.0;
  for (const Camera& c : rig.cameras) S.fmax = std::max(S.fmax, c.fx);
  const double epi_gate = std::max(opt.epipolar_px, 4.0 * pixel_noise);

  // 1. Undistorted rays.
  std::array<Vec2, kMaxBlobs> xn;
  std::array<bool, kMaxBlobs> valid{};
  S.nblobs_valid = 0;
  for (int b = 0; b < blobs.n; ++b) {
    const Blob& bl = blobs.blobs[static_cast<std::size_t>(b)];
    valid[static_cast<std::size_t>(b)] = bl.camera >= 0 && bl.camera < nc && bl.px.allFinite() &&
                                         rig.cameras[static_cast<std::size_t>(bl.camera)].undistort_normalized(
                                             bl.px, &xn[static_cast<std::size_t>(b)]);
    S.nblobs_valid += valid[static_cast<std::size_t>(b)];
  }

  // 2. Candidates from epipolar-consistent pairs.
  TriangulateOptions topt;
  topt.max_rms_px = epi_gate;  // the rms of two views is at most about half the epipolar distance
  for (int ca = 0; ca < nc; ++ca)
    for (int cb = ca + 1; cb < nc; ++cb) {
      const Extrinsic& ea = rig.extrinsics[static_cast<std::size_t>(ca)];
      const Extrinsic& eb = rig.extrinsics[static_cast<std::size_t>(cb)];
      const Mat3 Rab = eb.R * ea.R.transpose();
      const Vec3 tab = eb.T - Rab * ea.T;
      const Mat3 E = skew(tab) * Rab;  // x_bᵀ E x_a = 0
      const double fa = rig.cameras[static_cast<std::size_t>(ca)].fx;
      const double fb = rig.cameras[static_cast<std::size_t>(cb)].fx;
      for (int a = 0; a < blobs.n; ++a) {
        if (!valid[static_cast<std::size_t>(a)] || blobs.blobs[static_cast<std::size_t>(a)].camera != ca) continue;
        const Vec3 ya = xn[static_cast<std::size_t>(a)].homogeneous();
        const Vec3 la = E * ya;  // epipolar line in b
        for (int b = 0; b < blobs.n; ++b) {
          if (!valid[static_cast<std::size_t>(b)] || blobs.blobs[static_cast<std::size_t>(b)].camera != cb) continue;
          const Vec3 yb = xn[static_cast<std::size_t>(b)].homogeneous();
          const Vec3 lb = E.transpose() * yb;  // epipolar line in a
          const double alg = yb.dot(la);
          const double db = std::abs(alg) / std::max(la.head<2>().norm(), 1e-300) * fb;
          const double da = std::abs(alg) / std::max(lb.head<2>().norm(), 1e-300) * fa;
          if (std::max(da, db) > epi_gate) continue;
          const MarkerObs pair[2] = {MarkerObs{0, ca, blobs.blobs[static_cast<std::size_t>(a)].px},
                                     MarkerObs{0, cb, blobs.blobs[static_cast<std::size_t>(b)].px}};
          const Triangulated t = triangulate(rig, pair, 2, pixel_noise, topt);
          if (!t.ok) continue;
          if (S.ncand >= detail::kMaxIdCandidates) {
            S.overflow = true;
            continue;
          }
          S.cand[static_cast<std::size_t>(S.ncand++)] = detail::IdCandidate{t.X, t.cov, a, b};
        }
      }
    }
  out.overflow = S.overflow;
  if (S.ncand < 2) return out;

  // Which rig distances each candidate pair can have: D is compatible when
  // the nearest (X_i', X_j') with ‖X_i' − X_j'‖ = D is within geometry_sigma
  // in the Mahalanobis metric of Σ_i + Σ_j (+ 2σ_m² I for the rig's own
  // marker error). Depth errors of several mm (cm at 3 m) tilt the separation
  // far from linear, so the constraint is solved exactly.
  for (int i = 0; i < S.ncand; ++i)
    for (int j = 0; j < i; ++j) {
      const detail::IdCandidate &ci = S.cand[static_cast<std::size_t>(i)], &cj = S.cand[static_cast<std::size_t>(j)];
      double lo = 0.0, hi = 0.0;
      const double k = std::max(opt.geometry_sigma, 1.0);
      detail::distance_range(ci.X - cj.X, ci.cov + cj.cov, std::sqrt(2.0) * S.sigma_m * k, k, &lo, &hi);
      const std::size_t ij = static_cast<std::size_t>(i * detail::kMaxIdCandidates + j);
      const std::size_t ji = static_cast<std::size_t>(j * detail::kMaxIdCandidates + i);
      S.dlo[ij] = S.dlo[ji] = static_cast<float>(lo * (1.0 - 1e-6));
      S.dhi[ij] = S.dhi[ji] = static_cast<float>(hi * (1.0 + 1e-6));
    }
  for (int i = 0; i < nm; ++i)
    for (int j = 0; j < nm; ++j)
      S.D[static_cast<std::size_t>(i * kMaxMarkers + j)] =
          (rig.markers[static_cast<std::size_t>(i)] - rig.markers[static_cast<std::size_t>(j)]).norm();
  // Two blob-disjoint candidates as far apart as two markers: the tool, at
  // least partly, whatever the labeling (too few markers for a pose maybe).
  for (int a = 0; a < S.ncand && !out.marker_pair; ++a)
    for (int b = 0; b < a && !out.marker_pair; ++b)
      for (int i = 0; i < nm && !out.marker_pair; ++i)
        for (int j = 0; j < i && !out.marker_pair; ++j) out.marker_pair = S.pair_ok(i, a, j, b);
  if (S.ncand < opt.min_triangulated) return out;

  // Priors.
  S.centroid_B = rig.marker_centroid();
  S.use_facing = false;
  bool facing_declared = false;
  if (opt.facing == FacingPrior::Front) {
    const MarkerFacing mf = opt.unit_facing ? *opt.unit_facing : marker_facing(rig);
    facing_declared = opt.front_B.norm() > 0.0 || mf.declared;
    S.front_B = opt.front_B.norm() > 0.0 ? opt.front_B : mf.front_B;
    S.use_facing = S.front_B.norm() > 0.0;
  }
  S.cam_centre = Vec3::Zero();
  for (const Extrinsic& e : rig.extrinsics) S.cam_centre += e.centre();
  S.cam_centre /= nc;
  S.accel_B = opt.accel_B;
  S.gravity_C = opt.gravity_C ? *opt.gravity_C : (rig.gravity ? *rig.gravity : Vec3::Zero());
  S.use_gravity = S.accel_B.norm() > 1.0 && S.gravity_C.norm() > 1.0;

  // 3.–6. Seeds, their labelings, and the distinct acceptable poses, best
  // first. A facing guessed from the layout (the LEDs face away from the IMU)
  // may be wrong for a unit built the other way round, which would then
  // never be identified: when it leaves no acceptable labeling, the search
  // runs again without it and the blobs decide alone. A declared facing
  // (front_B, the rig's marker_front) stands.
  const bool candidates_overflow = S.overflow;
  const double same_gate = detail::chi2_gate(6, opt.accept_prob);
  std::array<int, detail::kMaxIdHypotheses> order, distinct;
  int nd = 0;
  for (;;) {
    S.search();
    out.hypotheses = S.seeds;
    out.overflow = S.overflow;
#ifdef OITRACK_ID_DEBUG
    OITRACK_ID_DEBUG(S);
#endif
    int na = 0;
    for (int i = 0; i < S.nhyp; ++i)
      if (S.hyp[static_cast<std::size_t>(i)].acceptable) order[static_cast<std::size_t>(na++)] = i;
    std::sort(order.begin(), order.begin() + na, [&](int a, int b) {
      return S.hyp[static_cast<std::size_t>(a)].score < S.hyp[static_cast<std::size_t>(b)].score;
    });
    nd = 0;
    for (int i = 0; i < na; ++i) {
      const detail::IdHypothesis& h = S.hyp[static_cast<std::size_t>(order[static_cast<std::size_t>(i)])];
      bool dup = false;
      for (int j = 0; j < nd && !dup; ++j)
        dup = detail::same_pose(S.hyp[static_cast<std::size_t>(distinct[static_cast<std::size_t>(j)])], h, nm, nc,
                                same_gate);
      if (!dup) distinct[static_cast<std::size_t>(nd++)] = order[static_cast<std::size_t>(i)];
    }
    if (nd > 0 || !S.use_facing || facing_declared) break;
    S.use_facing = false;
    S.nhyp = 0;
    S.seeds = 0;
    S.overflow = candidates_overflow;
  }
  if (nd == 0) return out;
  const detail::IdHypothesis& best = S.hyp[static_cast<std::size_t>(distinct[0])];
  out.score_margin = nd > 1 ? S.hyp[static_cast<std::size_t>(distinct[1])].score - best.score
                            : std::numeric_limits<double>::infinity();
  out.chi2 = best.chi2;
  for (int i = 0; i < nd && out.n_candidates < kMaxPoseCandidates; ++i) {
    const detail::IdHypothesis& h = S.hyp[static_cast<std::size_t>(distinct[static_cast<std::size_t>(i)])];
    if (h.score > best.score + opt.ambiguity_margin) break;
    detail::fill_candidate(h, blobs, nm, nc, &out.candidates[static_cast<std::size_t>(out.n_candidates++)]);
  }
  if (out.n_candidates > 1) {
    out.ambiguous = true;
    return out;
  }
  if (out.overflow) return out;  // a pose the search did not reach might fit as well
  // A distinct labeling that the χ² test rejects but whose score (the
  // likelihood) is about as good, or better: a noisy frame in which the search
  // found one twin of a symmetric tool within the gate and not the other (it
  // explored different blob subsets for them). Not unique.
  for (int i = 0; i < S.nhyp; ++i) {
    const detail::IdHypothesis& h = S.hyp[static_cast<std::size_t>(i)];
    if (h.acceptable || h.score > best.score + opt.ambiguity_margin) continue;
    if (!detail::same_pose(best, h, nm, nc, same_gate)) {
      out.contested = true;
      return out;
    }
  }
  // Final pose and covariance on exactly the blobs reported.
  PoseCandidate& c0 = out.candidates[0];
  const PoseRefinement fin = refine_pose(rig, c0.obs.data(), c0.n_obs, pixel_noise, c0.q, c0.p, opt.max_iterations, true);
  if (!fin.ok) return out;
  c0.q = fin.q;
  c0.p = fin.p;
  c0.rms_px = fin.rms_px;
  // Its twins under the layout's symmetries, which the search may not have
  // reached: where one explains the blobs as well (within the ambiguity
  // margin) and the priors allow it, the frame is ambiguous; the candidates
  // keep the linearised covariance (as above).
  for (int s = 0; s < opt.n_symmetries && out.n_candidates < kMaxPoseCandidates; ++s) {
    PoseCandidate tw;
    if (!detail::twin_of(rig, opt.symmetries[s], c0, fin, pixel_noise, opt.max_iterations, &tw) ||
        !(tw.score <= c0.score + opt.ambiguity_margin) || quat_angle(tw.q * fin.q.conjugate()) < detail::kSamePoseRad)
      continue;
    const double att_sigma = std::sqrt(std::max(tw.cov.bottomRightCorner<3, 3>().trace(), 0.0));
    if (S.plausible(tw.q.toRotationMatrix(), tw.p, std::min(3.0 * att_sigma, 0.5)))
      out.candidates[static_cast<std::size_t>(out.n_candidates++)] = tw;
  }
  if (out.n_candidates > 1) {
    c0.cov = fin.cov;
    out.ambiguous = true;
    return out;
  }
  c0.cov = widen_to_profile(rig, c0.obs.data(), c0.n_obs, pixel_noise, fin.q, fin.p, fin.cov);
  out.q = fin.q;
  out.p = fin.p;
  out.cov = c0.cov;
  out.rms_px = fin.rms_px;
  out.markers_found = c0.markers_found;
  out.markers_triangulated = c0.markers_triangulated;
  out.n_obs = c0.n_obs;
  std::copy(c0.obs.begin(), c0.obs.begin() + c0.n_obs, out.obs.begin());
  out.ok = true;
  return out;
}

}  // namespace oitrack
