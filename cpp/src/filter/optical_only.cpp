// The optical-only correction (filter/optical_only.hpp): triangulation,
// Umeyama's fit and the pose covariance, compiled here once.
#include "oitrack/filter/optical_only.hpp"

#include <Eigen/Cholesky>

#include "oitrack/optical/absolute_orientation.hpp"
#include "oitrack/optical/triangulation.hpp"

namespace oitrack {

CorrectionResult OpticalOnly::correct(const MarkerObs* obs, int n) {
  CorrectionResult res;
  if (n <= 0) return res;
  // Group the observations by marker: one triangulation per marker seen in ≥ 2 cameras.
  const int nm = rig_.n_markers();
  std::array<Vec3, kMaxMarkers> body{}, cam{};
  std::array<int, kMaxMarkers> which{};
  int m = 0;
  for (int i = 0; i < nm && i < kMaxMarkers; ++i) {
    std::array<MarkerObs, kMaxCameras> views{};
    int nv = 0;
    for (int k = 0; k < n && nv < kMaxCameras; ++k)
      if (obs[k].marker == i) views[static_cast<std::size_t>(nv++)] = obs[k];
    if (nv < 2) continue;
    const Triangulated tr = triangulate(rig_, views.data(), nv, cfg_.pixel_noise);
    if (!tr.ok) continue;
    body[static_cast<std::size_t>(m)] = rig_.markers[static_cast<std::size_t>(i)];
    cam[static_cast<std::size_t>(m)] = tr.X;
    which[static_cast<std::size_t>(m)] = i;
    ++m;
  }
  if (m < 3) {
    res.rejected = n;
    return res;
  }
  const PoseFit fit = fit_pose(body.data(), cam.data(), m, false);
  if (!fit.ok || !fit.p.allFinite() || !fit.q.coeffs().allFinite()) {
    res.rejected = n;
    return res;
  }
  NavState x = x_;
  x.p = fit.p;
  x.q = fit.q.normalized();
  const double dt = t_ - t_fit_;
  if (have_fit_ && dt > 1e-6) x.v = (fit.p - x_.p) / dt;

  // Covariance of the fitted pose from the observations used: σ²(ΣHᵀH)⁻¹.
  const NavState keep = x_;
  x_ = x;
  Eigen::Matrix<double, 6, 6> info = Eigen::Matrix<double, 6, 6>::Zero();
  double chi2 = 0.0;
  int used = 0;
  for (int k = 0; k < n; ++k) {
    bool in_fit = false;
    for (int a = 0; a < m; ++a) in_fit = in_fit || which[static_cast<std::size_t>(a)] == obs[k].marker;
    if (!in_fit) continue;
    Vec2 y;
    Mat2x15 H;
    if (!predict_observation(obs[k].marker, obs[k].camera, &y, &H)) continue;
    Eigen::Matrix<double, 2, 6> Hp;
    Hp << H.block<2, 3>(0, kP), H.block<2, 3>(0, kQ);
    info.noalias() += Hp.transpose() * Hp;
    chi2 += (obs[k].px - y).squaredNorm();
    ++used;
  }
  const double s2 = cfg_.pixel_noise * cfg_.pixel_noise;
  Eigen::LDLT<Eigen::Matrix<double, 6, 6>> ldlt(info);
  const Eigen::Matrix<double, 6, 6> cov = s2 * ldlt.solve(Eigen::Matrix<double, 6, 6>::Identity());
  if (ldlt.info() != Eigen::Success || !cov.allFinite() || !x_.finite()) {
    x_ = keep;
    res.rejected = n;
    return res;
  }
  const Mat15 P_old = P_;
  P_.setZero();
  P_.block<3, 3>(kP, kP) = cov.topLeftCorner<3, 3>();
  P_.block<3, 3>(kQ, kQ) = cov.bottomRightCorner<3, 3>();
  P_.block<3, 3>(kP, kQ) = cov.topRightCorner<3, 3>();
  P_.block<3, 3>(kQ, kP) = cov.bottomLeftCorner<3, 3>();
  P_.block<3, 3>(kV, kV) =
      (have_fit_ && dt > 1e-6) ? Mat3(2.0 * cov.topLeftCorner<3, 3>() / (dt * dt)) : P_old.block<3, 3>(kV, kV);
  P_.block<3, 3>(kBA, kBA) = P_old.block<3, 3>(kBA, kBA);
  P_.block<3, 3>(kBW, kBW) = P_old.block<3, 3>(kBW, kBW);
  t_fit_ = t_;
  have_fit_ = true;
  res.used = used;
  res.rejected = n - used;
  res.dof = 2 * used;
  res.nis = chi2 / s2;  // residual of the fit, χ²(2·used − 6) when the model holds
  res.applied = true;
  return res;
}

}  // namespace oitrack
