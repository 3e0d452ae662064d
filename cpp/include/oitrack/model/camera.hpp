#pragma once
// OpenCV's pinhole camera with its full distortion model (k1 k2 p1 p2 k3 k4
// k5 k6 s1 s2 s3 s4 τx τy), in OpenCV axes: x right, y down, z forward. The
// paper's (4) is the distortion-free case with the optical axis on E1.
#include <array>
#include <cmath>
#include <string>

#include "oitrack/error.hpp"
#include "oitrack/model/geometry.hpp"

namespace oitrack {

using Dist = Eigen::Matrix<double, 14, 1>;

class Camera {
 public:
  std::string name = "camera";
  int width = 0;
  int height = 0;
  double fx = 1.0, fy = 1.0, cx = 0.0, cy = 0.0;
  Dist dist = Dist::Zero();  // zero-padded to 14; set through set_distortion()
  int n_dist = 0;            // how many coefficients the rig file gave (0,4,5,8,12,14)

  Camera() = default;
  Camera(double fx_, double fy_, double cx_, double cy_, int w = 0, int h = 0)
      : width(w), height(h), fx(fx_), fy(fy_), cx(cx_), cy(cy_) {
    update_tilt();
  }

  Mat3 K() const {
    Mat3 k;
    k << fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0;
    return k;
  }

  /// Sets the coefficients (n ∈ {0,4,5,8,12,14}) and recomputes the tilt.
  void set_distortion(const double* d, int n) {
    dist.setZero();
    for (int i = 0; i < n; ++i) dist[i] = d[i];
    n_dist = n;
    update_tilt();
  }
  bool has_distortion() const { return n_dist > 0 && dist.cwiseAbs().maxCoeff() > 0.0; }

  /// Normalised undistorted (x, y) → normalised distorted coordinates, and
  /// optionally the 2×2 Jacobian d(distorted)/d(undistorted).
  Vec2 distort(const Vec2& xy, Mat2* J = nullptr) const {
    if (n_dist == 0) {  // the paper's (4): no distortion, no tilt
      if (J) J->setIdentity();
      return xy;
    }
    const double x = xy.x(), y = xy.y();
    const double k1 = dist[0], k2 = dist[1], p1 = dist[2], p2 = dist[3], k3 = dist[4];
    const double k4 = dist[5], k5 = dist[6], k6 = dist[7];
    const double s1 = dist[8], s2 = dist[9], s3 = dist[10], s4 = dist[11];
    const double r2 = x * x + y * y, r4 = r2 * r2, r6 = r4 * r2;
    const double num = 1.0 + k1 * r2 + k2 * r4 + k3 * r6;
    const double den = 1.0 + k4 * r2 + k5 * r4 + k6 * r6;
    const double rad = num / den;
    const double a = x * rad + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x) + s1 * r2 + s2 * r4;
    const double b = y * rad + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y + s3 * r2 + s4 * r4;
    const Vec3 v = tilt_ * Vec3(a, b, 1.0);
    const Vec2 out(v.x() / v.z(), v.y() / v.z());
    if (J) {
      const double dnum = k1 + 2.0 * k2 * r2 + 3.0 * k3 * r4;
      const double dden = k4 + 2.0 * k5 * r2 + 3.0 * k6 * r4;
      const double drad = (dnum * den - num * dden) / (den * den);  // d rad / d r2
      Mat2 Jab;
      Jab(0, 0) = rad + 2.0 * x * x * drad + 2.0 * p1 * y + 6.0 * p2 * x + 2.0 * s1 * x + 4.0 * s2 * r2 * x;
      Jab(0, 1) = 2.0 * x * y * drad + 2.0 * p1 * x + 2.0 * p2 * y + 2.0 * s1 * y + 4.0 * s2 * r2 * y;
      Jab(1, 0) = 2.0 * x * y * drad + 2.0 * p1 * x + 2.0 * p2 * y + 2.0 * s3 * x + 4.0 * s4 * r2 * x;
      Jab(1, 1) = rad + 2.0 * y * y * drad + 6.0 * p1 * y + 2.0 * p2 * x + 2.0 * s3 * y + 4.0 * s4 * r2 * y;
      // Perspective division by the tilted z.
      Eigen::Matrix<double, 2, 3> Jt;
      const double iz = 1.0 / v.z();
      Jt << iz, 0.0, -v.x() * iz * iz, 0.0, iz, -v.y() * iz * iz;
      *J = (Jt * tilt_.leftCols<2>()) * Jab;
    }
    return out;
  }

  /// Projects a point given in this camera's frame to pixels (with
  /// distortion). Returns false for points at or behind the camera. J, if
  /// given, receives d(pixel)/d(point), 2×3.
  bool project(const Vec3& X, Vec2* px, Mat23* J = nullptr) const {
    if (!(X.z() > kMinDepth)) return false;
    const double iz = 1.0 / X.z();
    const Vec2 xy(X.x() * iz, X.y() * iz);
    Mat2 Jd;
    const Vec2 d = distort(xy, J ? &Jd : nullptr);
    *px = Vec2(fx * d.x() + cx, fy * d.y() + cy);
    if (J) {
      Mat23 Jn;
      Jn << iz, 0.0, -xy.x() * iz, 0.0, iz, -xy.y() * iz;
      *J = Eigen::DiagonalMatrix<double, 2>(fx, fy) * Jd * Jn;
    }
    return true;
  }

  /// Pixel → normalised undistorted coordinates (x/z, y/z): Gauss-Newton on
  /// distort(), started from the distorted point. Returns false when it does
  /// not converge (far outside the model's valid region).
  bool undistort_normalized(const Vec2& px, Vec2* xy) const {
    const Vec2 target((px.x() - cx) / fx, (px.y() - cy) / fy);
    if (!has_distortion()) {
      *xy = target;
      return true;
    }
    Vec2 u = target;
    for (int it = 0; it < 30; ++it) {
      Mat2 J;
      const Vec2 r = distort(u, &J) - target;
      if (r.squaredNorm() < 1e-26) break;
      const double det = J.determinant();
      if (!(std::abs(det) > 1e-12)) return false;
      u -= J.inverse() * r;
      if (!u.allFinite()) return false;
    }
    const Vec2 r = distort(u) - target;
    if (!(r.norm() < 1e-9)) return false;
    *xy = u;
    return true;
  }

  /// Pixel → undistorted pixel (the ideal pinhole image of the same ray).
  bool undistort_pixel(const Vec2& px, Vec2* out) const {
    Vec2 xy;
    if (!undistort_normalized(px, &xy)) return false;
    *out = Vec2(fx * xy.x() + cx, fy * xy.y() + cy);
    return true;
  }

  /// Unit-depth ray of a pixel, in this camera's frame.
  bool ray(const Vec2& px, Vec3* r) const {
    Vec2 xy;
    if (!undistort_normalized(px, &xy)) return false;
    *r = Vec3(xy.x(), xy.y(), 1.0);
    return true;
  }

  bool in_image(const Vec2& px) const {
    return px.x() >= -0.5 && px.y() >= -0.5 && px.x() <= width - 0.5 && px.y() <= height - 0.5;
  }

  static constexpr double kMinDepth = 1e-6;

 private:
  // OpenCV's tilted-sensor model (τx, τy); identity when both are zero.
  void update_tilt() {
    const double tx = dist[12], ty = dist[13];
    const double ctx = std::cos(tx), stx = std::sin(tx), cty = std::cos(ty), sty = std::sin(ty);
    Mat3 rx, ry;
    rx << 1, 0, 0, 0, ctx, stx, 0, -stx, ctx;
    ry << cty, 0, -sty, 0, 1, 0, sty, 0, cty;
    const Mat3 rxy = ry * rx;
    Mat3 pz;
    pz << rxy(2, 2), 0, -rxy(0, 2), 0, rxy(2, 2), -rxy(1, 2), 0, 0, 1;
    tilt_ = pz * rxy;
  }
  Mat3 tilt_ = Mat3::Identity();
};

}  // namespace oitrack
