// The association's implementation (filter/association.hpp describes it).
#include "oitrack/filter/association.hpp"

#include "oitrack/filter/batch_nis.hpp"

namespace oitrack {

double gamma_p(double a, double x) {
  if (!(x > 0.0)) return 0.0;
  const double lg = a * std::log(x) - x - std::lgamma(a);
  if (x < a + 1.0) {
    double ap = a, term = 1.0 / a, sum = term;
    for (int n = 0; n < 500; ++n) {
      ap += 1.0;
      term *= x / ap;
      sum += term;
      if (std::abs(term) < std::abs(sum) * 1e-15) break;
    }
    return sum * std::exp(lg);
  }
  const double tiny = 1e-300;
  double b = x + 1.0 - a, c = 1.0 / tiny, d = 1.0 / b, h = d;
  for (int i = 1; i < 500; ++i) {
    const double an = -i * (i - a);
    b += 2.0;
    d = an * d + b;
    if (std::abs(d) < tiny) d = tiny;
    c = b + an / c;
    if (std::abs(c) < tiny) c = tiny;
    d = 1.0 / d;
    const double del = d * c;
    h *= del;
    if (std::abs(del - 1.0) < 1e-15) break;
  }
  return 1.0 - std::exp(lg) * h;
}

double chi2_quantile(int k, double p) {
  if (k <= 0) return 0.0;
  if (k == 2) return -2.0 * std::log1p(-p);
  // Normal quantile by Acklam's rational approximation (|ε| < 1.2e-9).
  auto norm_q = [](double pp) {
    static const double a[] = {-3.969683028665376e+01, 2.209460984245205e+02, -2.759285104469687e+02,
                               1.383577518672690e+02,  -3.066479806614716e+01, 2.506628277459239e+00};
    static const double b[] = {-5.447609879822406e+01, 1.615858368580409e+02, -1.556989798598866e+02,
                               6.680131188771972e+01,  -1.328068155288572e+01};
    static const double c[] = {-7.784894002430293e-03, -3.223964580411365e-01, -2.400758277161838e+00,
                               -2.549732539343734e+00, 4.374664141464968e+00,  2.938163982698783e+00};
    static const double d[] = {7.784695709041462e-03, 3.224671290700398e-01, 2.445134137142996e+00,
                               3.754408661907416e+00};
    const double plow = 0.02425;
    if (pp < plow) {
      const double q = std::sqrt(-2.0 * std::log(pp));
      return (((((c[0] * q + c[1]) * q + c[2]) * q + c[3]) * q + c[4]) * q + c[5]) /
             ((((d[0] * q + d[1]) * q + d[2]) * q + d[3]) * q + 1.0);
    }
    if (pp > 1.0 - plow) {
      const double q = std::sqrt(-2.0 * std::log1p(-pp));
      return -(((((c[0] * q + c[1]) * q + c[2]) * q + c[3]) * q + c[4]) * q + c[5]) /
             ((((d[0] * q + d[1]) * q + d[2]) * q + d[3]) * q + 1.0);
    }
    const double q = pp - 0.5, r = q * q;
    return (((((a[0] * r + a[1]) * r + a[2]) * r + a[3]) * r + a[4]) * r + a[5]) * q /
           (((((b[0] * r + b[1]) * r + b[2]) * r + b[3]) * r + b[4]) * r + 1.0);
  };
  const double z = norm_q(p);
  const double h = 2.0 / (9.0 * k);
  const double w = std::max(1.0 - h + z * std::sqrt(h), 0.05);
  double x = k * w * w * w;
  const double a = 0.5 * k;
  for (int it = 0; it < 30; ++it) {
    const double f = gamma_p(a, 0.5 * x) - p;
    // density of χ²_k at x
    const double pdf = std::exp((a - 1.0) * std::log(0.5 * x) - 0.5 * x - std::lgamma(a)) * 0.5;
    if (!(pdf > 0.0)) break;
    double step = f / pdf;
    if (step > 0.5 * x) step = 0.5 * x;  // stay positive
    x -= step;
    if (std::abs(step) < 1e-12 * x) break;
  }
  return x;
}

double Associator::batch_threshold(int n) {
  if (n <= 0) return 0.0;
  if (n > kMaxAssociated) return chi2_quantile(2 * n, opt_.batch_prob);
  double& t = thr_[static_cast<std::size_t>(n)];
  if (t < 0.0) t = chi2_quantile(2 * n, opt_.batch_prob);
  return t;
}

AssociationResult Associator::associate(const Estimator& est, const Rig& rig, const BlobSet& blobs, double pixel_noise) {
  AssociationResult res;
  res.blobs = blobs.n;
  const Mat15& P = est.covariance();
  const CalibrationBlock* cal = est.calibration();
  if (cal) Paug_ = cal->joint(P);
  const double s2 = pixel_noise * pixel_noise;
  const int nm = std::min(rig.n_markers(), kMaxMarkers);
  const int nc = std::min(rig.n_cameras(), kMaxCameras);
  int used_blob[kMaxBlobs];
  for (int b = 0; b < blobs.n; ++b) used_blob[b] = 0;

  n_pred_ = 0;
  for (int c = 0; c < nc; ++c) {
    // Predictions for this camera.
    int rows = 0;
    int row_pred[kMaxMarkers];
    for (int i = 0; i < nm; ++i) {
      Pred& pr = pred_[n_pred_];
      if (cal) {
        if (!est.predict_observation_aug(i, c, &pr.y, &pr.Ha)) continue;
        pr.H = pr.Ha.leftCols<kErrDim>();
      } else if (!est.predict_observation(i, c, &pr.y, &pr.H)) {
        continue;
      }
      if (!pr.y.allFinite() || !pr.H.allFinite() || (cal && !pr.Ha.allFinite())) continue;
      const Camera& cam = rig.cameras[static_cast<std::size_t>(c)];
      const double m = opt_.image_margin_px;
      if (pr.y.x() < -m || pr.y.y() < -m || pr.y.x() > cam.width + m || pr.y.y() > cam.height + m) continue;
      Mat2 S = cal ? innovation_covariance(pr.Ha, Paug_) : innovation_covariance(pr.H, P);
      S(0, 0) += s2;
      S(1, 1) += s2;
      const double det = S.determinant();
      if (!(det > 0.0) || !std::isfinite(det)) continue;
      pr.S_inv = S.inverse();
      pr.marker = i;
      pr.camera = c;
      row_pred[rows++] = n_pred_++;
    }
    res.predicted += rows;
    // Blobs of this camera.
    int cols = 0;
    int col_blob[kMaxBlobs];
    for (int b = 0; b < blobs.n; ++b)
      if (blobs.blobs[static_cast<std::size_t>(b)].camera == c && blobs.blobs[static_cast<std::size_t>(b)].px.allFinite())
        col_blob[cols++] = b;
    if (rows == 0 || cols == 0) continue;

    // Cost matrix: rows = markers, cols = blobs then one "miss" column per marker.
    const int ncols = cols + rows;
    for (int r = 0; r < rows; ++r) {
      const Pred& pr = pred_[row_pred[r]];
      for (int k = 0; k < cols; ++k) {
        const Vec2 nu = blobs.blobs[static_cast<std::size_t>(col_blob[k])].px - pr.y;
        const double d2 = nu.dot(pr.S_inv * nu);
        d2_[r][k] = d2;
        cost_[r][k] = (d2 < opt_.gate_chi2) ? d2 : kInf;
      }
      for (int k = cols; k < ncols; ++k) cost_[r][k] = opt_.gate_chi2;
    }
    hungarian(rows, ncols);

    // Assigned gated pairs, then the ambiguity test.
    int na = 0;
    int a_row[kMaxMarkers], a_col[kMaxMarkers];
    bool drop[kMaxMarkers];
    int col_owner[kMaxBlobs];
    for (int k = 0; k < cols; ++k) col_owner[k] = -1;
    for (int r = 0; r < rows; ++r) {
      const int k = assign_[r];
      if (k >= 0 && k < cols && d2_[r][k] < opt_.gate_chi2) {
        a_row[na] = r;
        a_col[na] = k;
        drop[na] = false;
        col_owner[k] = na;
        ++na;
      }
    }
    res.assigned += na;
    const double g = opt_.gate_chi2, mg = opt_.ambiguity_margin;
    auto gated = [&](int r, int k) { return d2_[r][k] < g; };
    auto row_assigned = [&](int r) {
      for (int a = 0; a < na; ++a)
        if (a_row[a] == r) return a;
      return -1;
    };
    for (int a = 0; a < na; ++a) {
      const int r = a_row[a], k = a_col[a];
      // (i) this marker could take another blob instead.
      for (int k2 = 0; k2 < cols; ++k2) {
        if (k2 == k || !gated(r, k2)) continue;
        const int o = col_owner[k2];
        if (o < 0) {
          if (d2_[r][k2] - d2_[r][k] < mg) drop[a] = true;  // a free blob explains it as well
        } else {
          const int r2 = a_row[o];
          if (gated(r2, k) && (d2_[r][k2] + d2_[r2][k]) - (d2_[r][k] + d2_[r2][k2]) < mg) drop[a] = drop[o] = true;
        }
      }
      // (ii) a marker the assignment left unseen could own this blob.
      for (int r2 = 0; r2 < rows; ++r2) {
        if (r2 == r || !gated(r2, k) || row_assigned(r2) >= 0) continue;
        if (d2_[r2][k] - d2_[r][k] < mg) drop[a] = true;
      }
    }
    for (int r = 0; r < rows; ++r) {
      if (row_assigned(r) >= 0) continue;
      double nearest = opt_.near_chi2;
      for (int k = 0; k < cols; ++k)
        if (col_owner[k] < 0) nearest = std::min(nearest, d2_[r][k]);
      if (nearest >= opt_.near_chi2) continue;
      ++res.near_missed;
      res.near_d2 += std::min(nearest, 2.0 * g);
    }
    for (int a = 0; a < na; ++a) {
      if (drop[a]) {
        ++res.ambiguous;
        res.ambiguous_d2 += d2_[a_row[a]][a_col[a]];
        continue;
      }
      if (res.n >= kMaxAssociated) break;
      const Pred& pr = pred_[row_pred[a_row[a]]];
      const int b = col_blob[a_col[a]];
      MarkerObs& o = res.obs[static_cast<std::size_t>(res.n)];
      o.marker = pr.marker;
      o.camera = pr.camera;
      o.px = blobs.blobs[static_cast<std::size_t>(b)].px;
      res.d2[static_cast<std::size_t>(res.n)] = d2_[a_row[a]][a_col[a]];
      obs_pred_[res.n] = row_pred[a_row[a]];
      used_blob[b] = 1;
      ++res.n;
    }
  }

  // Batch NIS over the kept set, removing the worst pair while it fails.
  if (res.n > 0) {
    const int max_remove = res.n / 2;
    for (;;) {
      res.dof = 2 * res.n;
      if (cal) {
        res.nis = batch_nis_augmented(Paug_, s2, res.n, [&](int k, Mat2x19* H, Vec2* nu) {
          const Pred& pr = pred_[obs_pred_[k]];
          *H = pr.Ha;
          *nu = res.obs[static_cast<std::size_t>(k)].px - pr.y;
        });
      } else {
        res.nis = batch_nis(P, s2, res.n, [&](int k, Mat2x15* H, Vec2* nu) {
          const Pred& pr = pred_[obs_pred_[k]];
          *H = pr.H;
          *nu = res.obs[static_cast<std::size_t>(k)].px - pr.y;
        });
      }
      if (std::isfinite(res.nis) && res.nis <= batch_threshold(res.n)) break;
      if (res.nis_removed >= max_remove || res.n <= 1) {
        res.batch_rejected = true;
        res.nis_removed += res.n;
        for (int k = 0; k < res.n; ++k) unuse(blobs, res.obs[static_cast<std::size_t>(k)], used_blob);
        res.n = 0;
        res.dof = 0;
        break;
      }
      int worst = 0;
      for (int k = 1; k < res.n; ++k)
        if (res.d2[static_cast<std::size_t>(k)] > res.d2[static_cast<std::size_t>(worst)]) worst = k;
      unuse(blobs, res.obs[static_cast<std::size_t>(worst)], used_blob);
      res.removed_d2 += res.d2[static_cast<std::size_t>(worst)];
      for (int k = worst; k + 1 < res.n; ++k) {
        res.obs[static_cast<std::size_t>(k)] = res.obs[static_cast<std::size_t>(k + 1)];
        res.d2[static_cast<std::size_t>(k)] = res.d2[static_cast<std::size_t>(k + 1)];
        obs_pred_[k] = obs_pred_[k + 1];
      }
      --res.n;
      ++res.nis_removed;
    }
  }
  int used = 0;
  for (int b = 0; b < blobs.n; ++b) used += used_blob[b];
  res.blobs_rejected = blobs.n - used;
  if (res.n >= 2) res.scale = scale_score_of(res, est, rig, s2);
  return res;
}

ScaleScore Associator::scale_score_of(const AssociationResult& res, const Estimator& est, const Rig& rig,
                                      double s2) const {
  // h = ∂ŷ/∂λ: the image motion of the markers scaled about their centroid,
  // J R (B_i − B̄), J = ∂ŷ/∂m at the predicted marker: the prediction's own
  // position columns (∂m̂/∂e_p = I in every estimator's error definition).
  const Mat3 R = est.state().q.toRotationMatrix();
  const CalibrationBlock* cal = est.calibration();
  const Vec3 centroid = rig.marker_centroid();
  Vec2 h[kMaxAssociated];
  for (int k = 0; k < res.n; ++k) {
    const Vec3& B = rig.markers[static_cast<std::size_t>(res.obs[static_cast<std::size_t>(k)].marker)];
    h[k] = pred_[obs_pred_[k]].H.middleCols<3>(kP) * (R * (B - centroid));
  }
  auto nu = [&](int k) { return Vec2(res.obs[static_cast<std::size_t>(k)].px - pred_[obs_pred_[k]].y); };
  // Rows on the position and attitude (and calibration) columns alone, as
  // every marker model's are: S needs only that block of P (a quarter of
  // the work on the augmented state).
  bool pose_only = true;
  for (int k = 0; k < res.n && pose_only; ++k) pose_only = pose_rows_only(pred_[obs_pred_[k]].H);
  auto reduced = [&](const auto& P, const auto& cols, auto full_row) {
    constexpr int K = static_cast<int>(sizeof cols / sizeof cols[0]);
    Eigen::Matrix<double, K, K> Ps;
    for (int j = 0; j < K; ++j)
      for (int i = 0; i < K; ++i) Ps(i, j) = P(cols[i], cols[j]);
    return scale_score<K>(covariance_sqrt<K>(Ps), s2, res.n, [&](int k, Eigen::Matrix<double, 2, K>* Hs, Vec2* v, Vec2* hk) {
      const auto& H = full_row(k);
      for (int j = 0; j < K; ++j) Hs->col(j) = H.col(cols[j]);
      *v = nu(k);
      *hk = h[k];
    });
  };
  if (cal) {
    auto row = [&](int k) -> const Mat2x19& { return pred_[obs_pred_[k]].Ha; };
    if (pose_only) return reduced(Paug_, kPoseCalCols, row);
    return scale_score<kAugDim>(covariance_sqrt(Paug_), s2, res.n, [&](int k, Mat2x19* H, Vec2* v, Vec2* hk) {
      *H = row(k);
      *v = nu(k);
      *hk = h[k];
    });
  }
  auto row = [&](int k) -> const Mat2x15& { return pred_[obs_pred_[k]].H; };
  if (pose_only) return reduced(est.covariance(), kPoseCols, row);
  return scale_score<kErrDim>(covariance_sqrt(est.covariance()), s2, res.n, [&](int k, Mat2x15* H, Vec2* v, Vec2* hk) {
    *H = row(k);
    *v = nu(k);
    *hk = h[k];
  });
}

void Associator::unuse(const BlobSet& blobs, const MarkerObs& o, int* used_blob) {
  for (int b = 0; b < blobs.n; ++b) {
    const Blob& bl = blobs.blobs[static_cast<std::size_t>(b)];
    if (bl.camera == o.camera && bl.px == o.px) {
      used_blob[b] = 0;
      return;
    }
  }
}

void Associator::hungarian(int n, int m) {
  // 1-based arrays as in the classical formulation; p[j]: row matched to column j.
  for (int j = 0; j <= m; ++j) {
    v_[j] = 0.0;
    p_[j] = 0;
    way_[j] = 0;
  }
  for (int i = 0; i <= n; ++i) u_[i] = 0.0;
  for (int i = 1; i <= n; ++i) {
    p_[0] = i;
    int j0 = 0;
    for (int j = 0; j <= m; ++j) {
      minv_[j] = std::numeric_limits<double>::infinity();
      usedc_[j] = false;
    }
    do {
      usedc_[j0] = true;
      const int i0 = p_[j0];
      double delta = std::numeric_limits<double>::infinity();
      int j1 = 0;
      for (int j = 1; j <= m; ++j) {
        if (usedc_[j]) continue;
        const double cur = cost_[i0 - 1][j - 1] - u_[i0] - v_[j];
        if (cur < minv_[j]) {
          minv_[j] = cur;
          way_[j] = j0;
        }
        if (minv_[j] < delta) {
          delta = minv_[j];
          j1 = j;
        }
      }
      for (int j = 0; j <= m; ++j) {
        if (usedc_[j]) {
          u_[p_[j]] += delta;
          v_[j] -= delta;
        } else {
          minv_[j] -= delta;
        }
      }
      j0 = j1;
    } while (p_[j0] != 0);
    do {
      const int j1 = way_[j0];
      p_[j0] = p_[j1];
      j0 = j1;
    } while (j0 != 0);
  }
  for (int i = 0; i < n; ++i) assign_[i] = -1;
  for (int j = 1; j <= m; ++j)
    if (p_[j] > 0) assign_[p_[j] - 1] = j - 1;
}

}  // namespace oitrack
