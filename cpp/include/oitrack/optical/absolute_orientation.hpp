#pragma once
// Absolute orientation: the body pose from triangulated markers, as the paper's
// optical tracking does it ("then calculated the pose of the IMU center
// following [9]", S. Umeyama, PAMI 13(4), 1991). The solver is Eigen::umeyama;
// this header adds the degeneracy checks, the residual and the quaternion.
#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <cmath>

#include "oitrack/model/geometry.hpp"
#include "oitrack/model/measurement.hpp"

namespace oitrack {

/// cam ≈ scale·R(q)·body + p, q body → C.
struct PoseFit {
  bool ok = false;
  Quat q = Quat::Identity();
  Vec3 p = Vec3::Zero();
  double scale = 1.0;
  double rms = 0.0;  // sqrt of the mean squared 3D residual (Umeyama's ε), m
};

/// A similarity in any dimension d: dst ≈ c·R·src + t (Umeyama (40)–(42)).
struct Similarity {
  bool ok = false;
  double c = 1.0;
  Eigen::MatrixXd R;
  Eigen::VectorXd t;
  double eps2 = 0.0;  // Umeyama's ε² = (1/n) Σ ‖y_i − (cRx_i + t)‖²  (his (1), (33))
};

namespace detail {

/// The rotation is unique when the cross-covariance has rank ≥ d − 1
/// (Umeyama's condition); we test the spread of the source points instead,
/// which is what a user can fix (points not collinear / not all equal).
template <typename M>
bool umeyama_well_posed(const M& src_demeaned) {
  const Eigen::Index d = src_demeaned.rows();
  Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 8, 8> C = src_demeaned * src_demeaned.transpose();
  Eigen::SelfAdjointEigenSolver<decltype(C)> es(C, Eigen::EigenvaluesOnly);
  const auto ev = es.eigenvalues();  // ascending
  const double top = ev[d - 1];
  if (!(top > 0.0)) return false;
  return d < 2 || ev[d - 2] > 1e-10 * top;
}

/// The same test for 3D points, on their 3×3 scatter matrix in closed form
/// (no iterative eigensolver of a dynamic matrix in every file that tracks).
template <typename M>
bool umeyama_well_posed_3d(const M& src_demeaned) {
  const Mat3 C = src_demeaned * src_demeaned.transpose();
  Eigen::SelfAdjointEigenSolver<Mat3> es;
  es.computeDirect(C, Eigen::EigenvaluesOnly);
  const Vec3 ev = es.eigenvalues();  // ascending
  return ev[2] > 0.0 && ev[1] > 1e-10 * ev[2];
}

}  // namespace detail

/// General-dimension Umeyama fit of the columns of src (d×n) to dst (d×n),
/// for the paper's 2D example and for tests. d ≤ 8. (A template so that only
/// the files that call it compile its dynamic-size SVD and eigensolver.)
template <typename MatrixXd = Eigen::MatrixXd>
Similarity umeyama_fit(const MatrixXd& src, const MatrixXd& dst, bool with_scale = true) {
  Similarity out;
  const Eigen::Index d = src.rows(), n = src.cols();
  if (d < 1 || d > 8 || dst.rows() != d || dst.cols() != n || n < 2 || !src.allFinite() || !dst.allFinite())
    return out;
  const MatrixXd demeaned = src.colwise() - src.rowwise().mean();
  if (!detail::umeyama_well_posed(demeaned)) return out;
  const MatrixXd T = Eigen::umeyama(src, dst, with_scale);
  const MatrixXd cR = T.topLeftCorner(d, d);
  out.c = with_scale ? std::pow(std::abs(cR.determinant()), 1.0 / static_cast<double>(d)) : 1.0;
  out.R = cR / out.c;
  out.t = T.topRightCorner(d, 1);
  out.eps2 = ((cR * src).colwise() + out.t - dst).colwise().squaredNorm().sum() / static_cast<double>(n);
  out.ok = out.R.allFinite() && out.t.allFinite() && out.c > 0.0;
  return out;
}

/// Pose of the body from n ≥ 3 non-collinear point pairs: cam ≈ s·R(q)·body + p
/// (s = 1 unless with_scale). No heap for n ≤ kMaxMarkers.
PoseFit fit_pose(const Vec3* body, const Vec3* cam, int n, bool with_scale = false);

}  // namespace oitrack
