// The rigid fit of optical/absolute_orientation.hpp (Eigen's umeyama).
#include "oitrack/optical/absolute_orientation.hpp"

namespace oitrack {

PoseFit fit_pose(const Vec3* body, const Vec3* cam, int n, bool with_scale) {
  PoseFit out;
  if (n < 3) return out;
  auto solve = [&](auto& B, auto& Cm) {
    for (int i = 0; i < n; ++i) {
      B.col(i) = body[i];
      Cm.col(i) = cam[i];
    }
    if (!B.allFinite() || !Cm.allFinite()) return;
    const Vec3 mean = B.rowwise().mean();
    if (!detail::umeyama_well_posed_3d((B.colwise() - mean).eval())) return;
    const Eigen::Matrix4d T = Eigen::umeyama(B, Cm, with_scale);
    const Mat3 sR = T.topLeftCorner<3, 3>();
    const double s = with_scale ? std::cbrt(sR.determinant()) : 1.0;
    if (!(s > 0.0)) return;
    const Mat3 R = sR / s;
    out.q = Quat(R).normalized();
    out.p = T.topRightCorner<3, 1>();
    out.scale = s;
    out.rms = std::sqrt(((sR * B).colwise() + out.p - Cm).colwise().squaredNorm().sum() / n);
    out.ok = out.q.coeffs().allFinite() && out.p.allFinite();
  };
  if (n <= kMaxMarkers) {
    Eigen::Matrix<double, 3, Eigen::Dynamic, 0, 3, kMaxMarkers> B(3, n), Cm(3, n);
    solve(B, Cm);
  } else {
    Eigen::Matrix<double, 3, Eigen::Dynamic> B(3, n), Cm(3, n);
    solve(B, Cm);
  }
  return out;
}

}  // namespace oitrack
