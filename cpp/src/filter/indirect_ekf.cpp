// The indirect EKF's correction on triangulated markers
// (filter/indirect_ekf.hpp), compiled here once.
#include "oitrack/filter/indirect_ekf.hpp"

#include <array>

#include <Eigen/Cholesky>

#include "oitrack/optical/triangulation.hpp"

namespace oitrack {

IndirectEkf::IndirectEkf(const Rig& rig, const FilterConfig& cfg) : MarkerFilter(rig, cfg), rig_full_(rig) {
  OITRACK_CHECK(rig.n_cameras() >= 2, "IndirectEkf: the rig needs at least two cameras to triangulate.");
}

CorrectionResult IndirectEkf::correct(const MarkerObs* obs, int n) {
  CorrectionResult res;
  if (obs == nullptr || n <= 0) return res;
  // Group the observations by marker (first view per camera wins).
  std::array<std::array<MarkerObs, kMaxCameras>, kMaxMarkers> views;
  std::array<int, kMaxMarkers> nv{};
  std::array<unsigned, kMaxMarkers> cams{};
  for (int k = 0; k < n; ++k) {
    const MarkerObs& o = obs[k];
    if (o.marker < 0 || o.marker >= rig_.n_markers || o.camera < 0 || o.camera >= rig_.n_cameras ||
        !o.px.allFinite()) {
      ++res.rejected;
      continue;
    }
    const std::size_t i = static_cast<std::size_t>(o.marker);
    const unsigned bit = 1u << o.camera;
    if (cams[i] & bit) {
      ++res.rejected;
      continue;
    }
    cams[i] |= bit;
    views[i][static_cast<std::size_t>(nv[i]++)] = o;
  }
  const Mat3 R = x_.q.toRotationMatrix();
  kalman::ScalarBatch batch(cov());
  double nis = 0.0;
  bool ok = true;
  int n_points = 0;
  for (int i = 0; i < rig_.n_markers && ok; ++i) {
    const std::size_t si = static_cast<std::size_t>(i);
    if (nv[si] == 0) continue;
    if (nv[si] < 2) {
      res.rejected += nv[si];
      continue;
    }
    const Triangulated tr = triangulate(rig_full_, views[si].data(), nv[si], cfg_.pixel_noise);
    const Eigen::LLT<Mat3> llt(tr.cov);
    if (!tr.ok || !tr.X.allFinite() || llt.info() != Eigen::Success) {
      res.rejected += nv[si];
      continue;
    }
    const Vec3 mr = R * rig_.marker(i);
    const Vec3 E = tr.X - (x_.p + mr);  // innovation in C
    const auto L = llt.matrixL();
    const Vec3 Ew = L.solve(E);
    const Mat3 Hp = L.solve(Mat3::Identity());
    const Mat3 Hq = L.solve(riekf::Model::point_q_jacobian(R, rig_.marker(i)));
    for (int r = 0; r < 3 && ok; ++r) ok = batch.update(Hp.row(r), Hq.row(r), Ew[r], 1.0, &nis);
    res.used += nv[si];
    ++n_points;
  }
  stats_.rejected_observations += res.rejected;
  batch.finish(&spare());  // committed by flip()
  const Vec15 c = batch.correction();
  NavState xn = x_;
  if (ok && c.allFinite()) xn = riekf::Model::retract(x_, c);
  return commit(res, ok && c.allFinite(), xn, nis, 3 * n_points);
}

}  // namespace oitrack
