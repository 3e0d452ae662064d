// The profile widening of a pose's covariance (optical/pose_profile.hpp).
#include "oitrack/optical/pose_profile.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>

#include "oitrack/model/geometry.hpp"

namespace oitrack {

namespace {

using Mat65 = Eigen::Matrix<double, 6, 5>;
using Mat5 = Eigen::Matrix<double, 5, 5>;
using Vec5 = Eigen::Matrix<double, 5, 1>;

// SO(3)'s left Jacobian: exp(θ + dθ) ≈ exp(J_l(θ)·dθ)·exp(θ), so that the
// chart θ ↦ exp(θ)·q̂ gets exact Gauss–Newton steps far from q̂.
Mat3 left_jacobian(const Vec3& th) {
  const double a = th.norm();
  const Mat3 K = skew(th);
  if (a < 1e-6) return Mat3::Identity() + 0.5 * K;
  return Mat3::Identity() + (1.0 - std::cos(a)) / (a * a) * K + (a - std::sin(a)) / (a * a * a) * K * K;
}

// The reprojection cost Σ‖r‖² at the chart point z = [δp; θ] (the pose
// (exp(θ)·q̂, p̂ + δp)), with JᵀJ and Jᵀr in z if H is given.
struct ChartCost {
  const Rig& rig;
  const MarkerObs* obs;
  int n;
  Quat q0;
  Vec3 p0;

  bool operator()(const Vec6& z, double* cost, Mat6* H = nullptr, Vec6* g = nullptr) const {
    const Mat3 R = (rotvec_to_quat(z.tail<3>()) * q0).normalized().toRotationMatrix();
    if (!detail::reprojection_cost(rig, obs, n, R, p0 + z.head<3>(), cost, H, g)) return false;
    if (H) {  // from the left perturbation at R to the chart: J_z = J·diag(I, J_l(θ))
      Mat6 T = Mat6::Identity();
      T.bottomRightCorner<3, 3>() = left_jacobian(z.tail<3>());
      *H = (T.transpose() * *H * T).eval();
      *g = (T.transpose() * *g).eval();
    }
    return true;
  }
};

// The least cost with eᵀz = t (z = t·e + N·y), from y by Gauss–Newton with
// step halving; y holds the minimiser on return.
bool profile_cost(const ChartCost& f, const Vec6& e, const Mat65& N, double t, int iterations, Vec5* y, double* cost) {
  auto at = [&](const Vec5& yy) { return Vec6(t * e + N * yy); };
  Mat6 H;
  Vec6 g;
  if (!f(at(*y), cost, &H, &g)) return false;
  for (int it = 0; it < iterations; ++it) {
    const Mat5 Hy = N.transpose() * H * N;
    const Eigen::LDLT<Mat5> ldlt(Hy);
    if (ldlt.info() != Eigen::Success) return true;
    Vec5 dy = ldlt.solve(N.transpose() * g);
    if (!dy.allFinite() || dy.lpNorm<Eigen::Infinity>() < 1e-7) return true;
    bool accepted = false;
    for (int h = 0; h < 8 && !accepted; ++h) {
      double c2 = 0.0;
      if (f(at(*y + dy), &c2) && c2 <= *cost) {
        *y += dy;
        accepted = true;
      } else {
        dy *= 0.5;
      }
    }
    if (!accepted || !f(at(*y), cost, &H, &g)) return true;
  }
  return true;
}

}  // namespace

Mat6 widen_to_profile(const Rig& rig, const MarkerObs* obs, int n, double pixel_noise, const Quat& q, const Vec3& p,
                      const Mat6& cov, const ProfileOptions& opt) {
  if (n < 3 || !(pixel_noise > 0.0) || !cov.allFinite() || !(opt.k > 0.0)) return cov;
  const ChartCost f{rig, obs, n, q.normalized(), p};
  double c_min = 0.0;
  if (!f(Vec6::Zero(), &c_min)) return cov;
  const double s2 = pixel_noise * pixel_noise, k2 = opt.k * opt.k;
  const Eigen::SelfAdjointEigenSolver<Mat3> es(Mat3(cov.bottomRightCorner<3, 3>()));
  if (es.info() != Eigen::Success) return cov;
  Mat3 stretch = Mat3::Identity();
  for (int i = 0; i < 3; ++i) {
    const double sigma = std::sqrt(std::max(es.eigenvalues()(i), 0.0));
    if (!(sigma > 0.0) || opt.k * sigma >= opt.max_angle) continue;
    Vec6 e = Vec6::Zero();
    e.tail<3>() = es.eigenvectors().col(i);
    Mat65 N = Mat65::Zero();  // the other five coordinates
    N.topLeftCorner<3, 3>().setIdentity();
    N.bottomRightCorner<3, 2>() << es.eigenvectors().col((i + 1) % 3), es.eigenvectors().col((i + 2) % 3);
    // The linearisation's conditional mean of the others given eᵀz = 1.
    const Vec5 slope = N.transpose() * cov * e / (sigma * sigma);
    double widest = sigma;
    for (double sign : {-1.0, 1.0}) {
      double t = opt.k * sigma, t_prev = 0.0, d_prev = 0.0;
      Vec5 y = sign * t * slope;
      for (;;) {
        double c = 0.0;
        if (!profile_cost(f, e, N, sign * t, opt.max_iterations, &y, &c)) break;
        const double d = std::max((c - c_min) / s2, 0.0);
        if (d < d_prev) {  // past a ridge: another minimum (a symmetric twin, the mirrored tilt) is not this pose's spread
          widest = std::max(widest, t_prev / opt.k);
          break;
        }
        if (d >= k2) {  // the k² crossing, with √Δχ² linear in t in between (exact for a quadratic)
          const double a = std::sqrt(d_prev), b = std::sqrt(d);
          widest = std::max(widest, (t_prev + (opt.k - a) * (t - t_prev) / (b - a)) / opt.k);
          break;
        }
        if (t >= opt.max_angle) {
          widest = std::max(widest, opt.max_angle / opt.k);
          break;
        }
        t_prev = t;
        d_prev = d;
        const double t_next = std::min(2.0 * t, opt.max_angle);
        y *= t_next / t;
        t = t_next;
      }
    }
    const Vec3 u = es.eigenvectors().col(i);
    stretch += (widest / sigma - 1.0) * u * u.transpose();
  }
  // θ' = Sθ, and the position keeps its regression on the attitude
  // (p = Bθ + r, B = C_pθ C_θθ⁻¹: the IMU origin moves with the tilt about
  // the markers): p' = p + B(S − I)θ, r as it was.
  const Eigen::LDLT<Mat3> ldlt(Mat3(cov.bottomRightCorner<3, 3>()));
  if (ldlt.info() != Eigen::Success) return cov;
  const Mat3 B = ldlt.solve(Mat3(cov.bottomLeftCorner<3, 3>())).transpose();
  Mat6 T = Mat6::Identity();
  T.topRightCorner<3, 3>() = B * (stretch - Mat3::Identity());
  T.bottomRightCorner<3, 3>() = stretch;
  const Mat6 out = T * cov * T.transpose();
  return out.allFinite() ? out : cov;
}

}  // namespace oitrack
