#pragma once
// A point in the reference frame C into a camera's pixels: the extrinsic (5),
// then the camera model (camera.hpp), with ∂px/∂X. The estimators' H, the
// identification's pose fit and the optical-only baseline build their
// Jacobians on this one projection (∂X/∂pose is theirs).
#include "oitrack/model/camera.hpp"
#include "oitrack/model/geometry.hpp"
#include "oitrack/model/rig.hpp"

namespace oitrack {

/// Pixel of the point X (in C) in the camera with extrinsic ex, and
/// ∂px/∂X = J_proj R_ex if dpx_dX is given. False when X is behind the
/// camera (or the model cannot project it).
inline bool project_point(const Camera& cam, const Extrinsic& ex, const Vec3& X, Vec2* px, Mat23* dpx_dX = nullptr) {
  Mat23 J;
  if (!cam.project(ex.apply(X), px, dpx_dX ? &J : nullptr)) return false;
  if (dpx_dX) *dpx_dX = J * ex.R;
  return true;
}

}  // namespace oitrack
