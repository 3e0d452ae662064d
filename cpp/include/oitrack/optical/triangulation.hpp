#pragma once
// Triangulation of one marker from two or more cameras: the optical-tracking
// baseline of the paper (§IV-A, "we used the same data to first find 3D marker
// positions by triangulating [7] the stereo marker image coordinates").
//
//   triangulate_dlt  linear DLT (Hartley & Zisserman, §12.2): for each view
//                    x × (P X) = 0 gives the rows x·P³ − P¹ and y·P³ − P²; X is
//                    the right singular vector of the smallest singular value.
//   triangulate      undistort → DLT on normalised coordinates with [R_c|T_c]
//                    → Gauss–Newton on the reprojection error through the full
//                    camera model (lens distortion included, the outputs (14)–(17)
//                    with camera c's extrinsic (5)) → covariance σ²(JᵀJ)⁻¹.
//
// No heap: the stacked systems have a fixed maximum size (kMaxCameras views).
#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <limits>

#include "oitrack/model/camera.hpp"
#include "oitrack/model/geometry.hpp"
#include "oitrack/model/measurement.hpp"
#include "oitrack/model/rig.hpp"

namespace oitrack {

using Mat34 = Eigen::Matrix<double, 3, 4>;

/// Linear (DLT) triangulation from n ≥ 2 projection matrices P[k] and image
/// points x[k] (in whatever coordinates P maps to: pixels for K[R|t],
/// normalised coordinates for [R|t]). Rows are not rescaled, so the result is
/// the algebraic least-squares solution of Hartley & Zisserman (and of
/// cv::triangulatePoints). Returns NaNs when n < 2, n > kMaxCameras or the
/// solution lies at infinity.
Vec3 triangulate_dlt(const Mat34* P, const Vec2* x, int n);

/// One marker triangulated from several cameras.
struct Triangulated {
  bool ok = false;
  Vec3 X = Vec3::Zero();     // in the reference frame C (camera 0), m
  Mat3 cov = Mat3::Zero();   // σ²(JᵀJ)⁻¹ at the solution, m²
  double rms_px = 0.0;       // RMS reprojection error per coordinate, px
  int n_views = 0;           // views used
};

/// Options of `triangulate`; the defaults suit the rig's working volume.
struct TriangulateOptions {
  int max_iterations = 10;
  double min_ray_angle_rad = 1e-3;  // below this the depth is not observable
  double max_rms_px = 1e6;          // reject solutions worse than this (identification tightens it)
};

/// Triangulates one marker seen in n ≥ 2 cameras: obs[k].px are distorted
/// pixels of camera obs[k].camera (obs[k].marker is ignored). pixel_noise σ
/// (px, per coordinate) scales the covariance. ok = false when fewer than two
/// views can be undistorted, the rays are (nearly) parallel, the point is
/// behind a camera, or Gauss–Newton does not converge.
Triangulated triangulate(const Rig& rig, const MarkerObs* obs, int n, double pixel_noise,
                         const TriangulateOptions& opt = {});

}  // namespace oitrack
