#pragma once
// Which way a sensor unit's markers face, in B. The rig file says so with
// `marker_front` (a direction, or "any": markers seen from every side, as
// retro-reflective spheres). Without it, the layout is read as the paper's
// unit is built, the IMU fixed to the back: the LEDs face from the IMU's
// origin towards the markers' centroid, when the markers lie in a plane, that
// direction is within 30° of its normal and the plane is at least
// kMinOffPlane from the IMU (less is within what a rig's IMU position may be
// off: the online calibration's prior allows 20 mm). Otherwise no facing is
// known.
// Identification and the tool-design check both use this.
#include <cmath>

#include <Eigen/Eigenvalues>

#include "oitrack/model/rig.hpp"

namespace oitrack {

constexpr double kMinOffPlane = 0.01;  // m

struct MarkerFacing {
  Vec3 front_B = Vec3::Zero();  // unit; zero: no facing known
  bool declared = false;        // the rig file said so (not guessed)
  bool planar = false;          // the markers lie in a plane (smallest principal variance < 10 % of the largest)
};

inline MarkerFacing marker_facing(const Rig& rig) {
  MarkerFacing f;
  const int n = rig.n_markers();
  if (n == 0) return f;
  const Vec3 centroid = rig.marker_centroid();
  Mat3 C = Mat3::Zero();
  for (const Vec3& m : rig.markers) C += (m - centroid) * (m - centroid).transpose();
  const Eigen::SelfAdjointEigenSolver<Mat3> es(C);
  f.planar = es.eigenvalues()[0] < 0.1 * es.eigenvalues()[2];
  if (rig.markers_any_side) {
    f.declared = true;
    return f;
  }
  if (rig.marker_front) {
    f.front_B = rig.marker_front->normalized();
    f.declared = true;
    return f;
  }
  const Vec3 normal = es.eigenvectors().col(0);
  const double size = std::sqrt(es.eigenvalues()[2] / n), off = centroid.norm();
  const double off_plane = std::abs(normal.dot(centroid));
  if (f.planar && off > 0.05 * size && off_plane >= kMinOffPlane && off_plane > std::cos(0.5236) * off)
    f.front_B = centroid / off;
  return f;
}

}  // namespace oitrack
