// Triangulation (optical/triangulation.hpp): DLT, then Gauss–Newton through
// the full camera model.
#include "oitrack/optical/triangulation.hpp"

#include "oitrack/model/projection.hpp"

namespace oitrack {

Vec3 triangulate_dlt(const Mat34* P, const Vec2* x, int n) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  if (n < 2 || n > kMaxCameras) return Vec3::Constant(nan);
  using MatA = Eigen::Matrix<double, Eigen::Dynamic, 4, Eigen::RowMajor, 2 * kMaxCameras, 4>;
  MatA A(2 * n, 4);
  for (int k = 0; k < n; ++k) {
    A.row(2 * k) = x[k].x() * P[k].row(2) - P[k].row(0);
    A.row(2 * k + 1) = x[k].y() * P[k].row(2) - P[k].row(1);
  }
  // The right singular vectors of A are those of R in A = QR: a 4×4 SVD
  // (the one triangulate() uses for two views) instead of a JacobiSVD of a
  // dynamic matrix with its QR preconditioners, which cost every file that
  // includes this header many seconds of compile time.
  const Eigen::Matrix4d R = Eigen::HouseholderQR<MatA>(A).matrixQR().topRows<4>().triangularView<Eigen::Upper>();
  Eigen::JacobiSVD<Eigen::Matrix4d> svd(R, Eigen::ComputeFullV);
  const Vec4 h = svd.matrixV().col(3);
  if (!(std::abs(h[3]) > 1e-300) || !h.allFinite()) return Vec3::Constant(nan);
  return h.head<3>() / h[3];
}

namespace {

/// Reprojection residuals r = y_m − ŷ of X (in C) in the given views and the
/// Jacobian dŷ/dX; false if X is at or behind a camera.
bool triangulation_residuals(const Rig& rig, const MarkerObs* obs, const int* use, int n, const Vec3& X,
                             Eigen::Matrix<double, Eigen::Dynamic, 1, 0, 2 * kMaxCameras, 1>* r,
                             Eigen::Matrix<double, Eigen::Dynamic, 3, 0, 2 * kMaxCameras, 3>* J) {
  r->resize(2 * n);
  if (J) J->resize(2 * n, 3);
  for (int k = 0; k < n; ++k) {
    const MarkerObs& o = obs[use[k]];
    const std::size_t c = static_cast<std::size_t>(o.camera);
    Vec2 px;
    Mat23 Jx;
    if (!project_point(rig.cameras[c], rig.extrinsics[c], X, &px, J ? &Jx : nullptr)) return false;
    r->segment<2>(2 * k) = o.px - px;
    if (J) J->middleRows<2>(2 * k) = Jx;
  }
  return true;
}

}  // namespace

Triangulated triangulate(const Rig& rig, const MarkerObs* obs, int n, double pixel_noise,
                         const TriangulateOptions& opt) {
  Triangulated out;
  if (n < 2 || n > kMaxCameras) return out;
  // Undistorted normalised coordinates and the [R_c|T_c] of each usable view.
  Mat34 P[kMaxCameras];
  Vec2 xn[kMaxCameras];
  int use[kMaxCameras];
  int m = 0;
  for (int k = 0; k < n; ++k) {
    const int c = obs[k].camera;
    if (c < 0 || c >= rig.n_cameras() || !obs[k].px.allFinite()) continue;
    Vec2 xy;
    if (!rig.cameras[static_cast<std::size_t>(c)].undistort_normalized(obs[k].px, &xy)) continue;
    const Extrinsic& e = rig.extrinsics[static_cast<std::size_t>(c)];
    P[m].leftCols<3>() = e.R;
    P[m].col(3) = e.T;
    xn[m] = xy;
    use[m] = k;
    ++m;
  }
  if (m < 2) return out;

  Vec3 X;
  if (m == 2) {
    // The common stereo case on a fixed 4×4 system (same algebra as triangulate_dlt).
    Eigen::Matrix4d A;
    for (int k = 0; k < 2; ++k) {
      A.row(2 * k) = xn[k].x() * P[k].row(2) - P[k].row(0);
      A.row(2 * k + 1) = xn[k].y() * P[k].row(2) - P[k].row(1);
    }
    Eigen::JacobiSVD<Eigen::Matrix4d> svd(A, Eigen::ComputeFullV);
    const Vec4 h = svd.matrixV().col(3);
    if (!(std::abs(h[3]) > 1e-300)) return out;
    X = h.head<3>() / h[3];
  } else {
    X = triangulate_dlt(P, xn, m);
  }
  if (!X.allFinite()) return out;

  // The largest angle between two rays bounds how well the depth is seen.
  {
    double best = 0.0;
    for (int a = 0; a < m; ++a)
      for (int b = a + 1; b < m; ++b) {
        const Vec3 ra = X - rig.extrinsics[static_cast<std::size_t>(obs[use[a]].camera)].centre();
        const Vec3 rb = X - rig.extrinsics[static_cast<std::size_t>(obs[use[b]].camera)].centre();
        const double s = ra.cross(rb).norm(), c = ra.dot(rb);
        best = std::max(best, std::atan2(s, c));
      }
    if (!(best > opt.min_ray_angle_rad)) return out;
  }

  // Gauss–Newton on Σ‖y_m − ŷ(X)‖² with the full camera model.
  using VecR = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, 2 * kMaxCameras, 1>;
  using MatJ = Eigen::Matrix<double, Eigen::Dynamic, 3, 0, 2 * kMaxCameras, 3>;
  VecR r;
  MatJ J;
  if (!triangulation_residuals(rig, obs, use, m, X, &r, &J)) return out;
  double cost = r.squaredNorm();
  bool converged = false;
  for (int it = 0; it < opt.max_iterations; ++it) {
    const Mat3 H = J.transpose() * J;
    const Vec3 g = J.transpose() * r;
    const Eigen::LDLT<Mat3> ldlt(H);
    if (ldlt.info() != Eigen::Success) return out;
    Vec3 dx = ldlt.solve(g);
    if (!dx.allFinite()) return out;
    // Step halving keeps the cost from increasing far from the solution.
    bool accepted = false;
    for (int h = 0; h < 8; ++h) {
      VecR r2;
      MatJ J2;
      const Vec3 X2 = X + dx;
      if (triangulation_residuals(rig, obs, use, m, X2, &r2, &J2)) {
        const double c2 = r2.squaredNorm();
        if (c2 <= cost * (1.0 + 1e-12) + 1e-24) {
          X = X2;
          r = r2;
          J = J2;
          cost = c2;
          accepted = true;
          break;
        }
      }
      dx *= 0.5;
    }
    if (!accepted || dx.norm() <= 1e-12 * (1.0 + X.norm())) {
      converged = true;  // no further decrease possible: a minimum to working precision
      break;
    }
  }
  if (!converged) {
    // Accept when the last gradient step is negligible.
    const Mat3 H = J.transpose() * J;
    const Vec3 dx = H.ldlt().solve(J.transpose() * r);
    converged = dx.allFinite() && dx.norm() < 1e-9 * (1.0 + X.norm());
  }
  if (!converged) return out;

  const Mat3 H = J.transpose() * J;
  Eigen::SelfAdjointEigenSolver<Mat3> es;
  es.computeDirect(H, Eigen::EigenvaluesOnly);
  const Vec3 ev = es.eigenvalues();
  if (!(ev[0] > 1e-12 * ev[2]) || !(ev[0] > 0.0)) return out;
  out.X = X;
  out.cov = pixel_noise * pixel_noise * H.inverse();
  out.rms_px = std::sqrt(cost / (2.0 * m));
  out.n_views = m;
  out.ok = X.allFinite() && out.rms_px <= opt.max_rms_px;
  return out;
}

}  // namespace oitrack
