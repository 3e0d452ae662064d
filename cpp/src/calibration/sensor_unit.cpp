// The sensor-unit calibration (calibration/sensor_unit.hpp).
#include "oitrack/calibration/sensor_unit.hpp"

#include "oitrack/model/projection.hpp"

namespace oitrack {

SensorUnitCalibration calibrate_sensor_unit(const Rig& rig, const std::vector<ImuSample>& imu,
                                            const std::vector<BlobSet>& frames,
                                            const SensorUnitOptions& opt) {
  using detail::fmt3;
  SensorUnitCalibration out;
  out.frames = static_cast<int>(frames.size());
  const int nm = rig.n_markers();
  const double sigma = opt.pixel_noise > 0.0 ? opt.pixel_noise : rig.camera.pixel_noise;
  OITRACK_CHECK(imu.size() >= 10, "calibrate_sensor_unit: the recording has no IMU samples.");
  OITRACK_CHECK(!frames.empty(), "calibrate_sensor_unit: the recording has no camera frames.");
  for (std::size_t i = 1; i < imu.size(); ++i)
    OITRACK_CHECK(imu[i].t > imu[i - 1].t, "calibrate_sensor_unit: IMU timestamps must increase (sample " +
                                               std::to_string(i) + ").");
  for (std::size_t i = 1; i < frames.size(); ++i)
    OITRACK_CHECK(frames[i].t > frames[i - 1].t, "calibrate_sensor_unit: camera frame timestamps must increase (frame " +
                                                     std::to_string(i) + ").");

  // --- 1. Identification and the marker geometry --------------------------
  struct FrameData {
    double t;
    std::vector<MarkerObs> obs;
    Quat q;  // M → C
    Vec3 p;  // M origin in C
    Mat6 cov = Mat6::Identity();  // of [δp; θ] (θ: left perturbation in C)
  };
  std::vector<FrameData> fd;
  fd.reserve(frames.size());
  for (const BlobSet& f : frames) {
    if (f.t < imu.front().t || f.t > imu.back().t) continue;
    IdentifyOptions io = opt.identify;
    if (opt.use_gravity_hint && rig.gravity) io.accel_B = detail::accel_at(imu, f.t);
    const Identification id = identify_markers(rig, f, sigma, io);
    if (!id.ok) continue;
    fd.push_back(FrameData{f.t, std::vector<MarkerObs>(id.obs.begin(), id.obs.begin() + id.n_obs), id.q, id.p, id.cov});
  }
  out.frames_used = static_cast<int>(fd.size());
  if (out.frames_used < opt.min_frames)
    throw Error("calibrate_sensor_unit: only " + std::to_string(out.frames_used) + " of " +
                std::to_string(frames.size()) + " camera frames could be identified (need " +
                std::to_string(opt.min_frames) +
                "); record longer with all markers in view of both cameras (and check the rig's marker geometry).");

  Rig rm = rig;  // the rig with the markers in M
  const std::vector<Vec3> nominal = rig.markers;
  for (int it = 0; it <= opt.iterations; ++it) {
    // Resection: every frame's pose on the current marker model.
    for (FrameData& f : fd) {
      const bool last = it == opt.iterations;
      const PoseRefinement r = refine_pose(rm, f.obs.data(), static_cast<int>(f.obs.size()), sigma, f.q, f.p, 10, last);
      if (r.ok) {
        f.q = r.q;
        f.p = r.p;
        if (last) f.cov = r.cov;
      }
    }
    if (it == opt.iterations) break;
    // Intersection: every marker over all frames (two Gauss–Newton steps).
    for (int gn = 0; gn < 2; ++gn) {
      std::vector<Mat3> H(static_cast<std::size_t>(nm), Mat3::Zero());
      std::vector<Vec3> g(static_cast<std::size_t>(nm), Vec3::Zero());
      for (const FrameData& f : fd) {
        const Mat3 R = f.q.toRotationMatrix();
        for (const MarkerObs& o : f.obs) {
          const std::size_t c = static_cast<std::size_t>(o.camera);
          Vec2 px;
          Mat23 JX;
          if (!project_point(rm.cameras[c], rm.extrinsics[c], f.p + R * rm.markers[static_cast<std::size_t>(o.marker)],
                             &px, &JX))
            continue;
          const Mat23 J = JX * R;
          H[static_cast<std::size_t>(o.marker)] += J.transpose() * J;
          g[static_cast<std::size_t>(o.marker)] += J.transpose() * (o.px - px);
        }
      }
      for (int i = 0; i < nm; ++i) {
        const Eigen::LDLT<Mat3> l(H[static_cast<std::size_t>(i)]);
        const Vec3 d = l.solve(g[static_cast<std::size_t>(i)]);
        if (l.info() == Eigen::Success && d.allFinite()) rm.markers[static_cast<std::size_t>(i)] += d;
      }
    }
    // Gauge: M stays aligned with the nominal geometry.
    const PoseFit gauge = fit_pose(rm.markers.data(), nominal.data(), nm);
    if (gauge.ok)
      for (Vec3& m : rm.markers) m = gauge.q * m + gauge.p;
  }
  {
    double ss = 0.0;
    int n = 0;
    for (const FrameData& f : fd) {
      const Mat3 R = f.q.toRotationMatrix();
      for (const MarkerObs& o : f.obs) {
        Vec2 px;
        if (detail::project_marker(rm, o.marker, o.camera, R, f.p, &px)) {
          ss += (o.px - px).squaredNorm();
          n += 2;
        }
      }
    }
    out.reprojection_rms_px = std::sqrt(ss / std::max(n, 1));
  }
  out.markers_M = rm.markers;

  // --- 2. Gyro hand-eye: R_MB and the gyro bias ----------------------------
  // Frame pairs at several lags (the optical attitude noise does not grow
  // with the lag, the rotation does).
  const double cam_dt = (fd.back().t - fd.front().t) / std::max<double>(1.0, static_cast<double>(fd.size()) - 1.0);
  struct RotPair {
    std::size_t a, b;
    Vec3 phi_M;
    Mat3 W;  // information of the C-frame residual: (Σθ_a + Σθ_b)⁻¹
  };
  std::vector<RotPair> pairs;
  for (const double lag : {0.5 * opt.rotation_lag_s, opt.rotation_lag_s, 2.0 * opt.rotation_lag_s, 4.0 * opt.rotation_lag_s})
    for (std::size_t a = 0; a < fd.size(); ++a) {
      const double target = fd[a].t + lag;
      auto it = std::lower_bound(fd.begin() + static_cast<std::ptrdiff_t>(a), fd.end(), target,
                                 [](const FrameData& f, double t) { return f.t < t; });
      if (it == fd.end()) break;
      const std::size_t b = static_cast<std::size_t>(it - fd.begin());
      if (std::abs(fd[b].t - target) > 0.6 * cam_dt + 1e-9) continue;
      const Mat3 S = fd[a].cov.bottomRightCorner<3, 3>() + fd[b].cov.bottomRightCorner<3, 3>() + 1e-10 * Mat3::Identity();
      pairs.push_back(RotPair{a, b, quat_to_rotvec(fd[a].q.conjugate() * fd[b].q), S.inverse()});
    }
  out.rotation_pairs = static_cast<int>(pairs.size());
  {
    Mat3 S = Mat3::Zero();
    int n = 0;
    for (const RotPair& p : pairs) {
      if (std::abs(fd[p.b].t - fd[p.a].t - opt.rotation_lag_s) > cam_dt) continue;
      S += p.phi_M * p.phi_M.transpose();
      ++n;
    }
    S /= std::max(1, n);
    Eigen::SelfAdjointEigenSolver<Mat3> es(S);
    out.rotation_spread_rad = es.eigenvalues().reverse().cwiseMax(0.0).cwiseSqrt();
    if (n < 20 || out.rotation_spread_rad[1] < opt.min_rotation_rad)
      throw Error("calibrate_sensor_unit: too little rotation: over " + fmt3(opt.rotation_lag_s) +
                  " s the sensor unit turns by " + fmt3(out.rotation_spread_rad[0]) + " rad (rms) about its main axis but only " +
                  fmt3(out.rotation_spread_rad[1]) + " rad about a second one (need " + fmt3(opt.min_rotation_rad) +
                  "); record a motion that rotates the unit about at least two different axes (tilt it back and forth and side to side).");
  }
  Mat3 R_MB = Mat3::Identity();
  Vec3 bw = Vec3::Zero();
  std::vector<Quat> dB(pairs.size());
  auto integrate_pairs = [&] {
    for (std::size_t i = 0; i < pairs.size(); ++i)
      dB[i] = detail::integrate_gyro(imu, fd[pairs[i].a].t, fd[pairs[i].b].t, bw);
  };
  // Start: Wahba/Kabsch on φ_M = R_MB·φ_B, then the bias by least squares, alternated.
  for (int it = 0; it < 4; ++it) {
    integrate_pairs();
    Mat3 Hm = Mat3::Zero();
    for (std::size_t i = 0; i < pairs.size(); ++i) Hm += pairs[i].phi_M * quat_to_rotvec(dB[i]).transpose();
    Eigen::JacobiSVD<Mat3> svd(Hm, Eigen::ComputeFullU | Eigen::ComputeFullV);
    Mat3 D = Mat3::Identity();
    D(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0.0 ? -1.0 : 1.0;
    R_MB = svd.matrixU() * D * svd.matrixV().transpose();
    Vec3 num = Vec3::Zero();
    double den = 0.0;
    for (std::size_t i = 0; i < pairs.size(); ++i) {
      const double dt = fd[pairs[i].b].t - fd[pairs[i].a].t;
      num += dt * (quat_to_rotvec(dB[i]) - R_MB.transpose() * pairs[i].phi_M);
      den += dt * dt;
    }
    bw += num / den;
  }
  // Then Gauss–Newton on the C-frame residuals r = log(R_b·(R_a R_MB ΔR_B R_MBᵀ)ᵀ), weighted by
  // the optical attitude covariances (the rotation about a camera's axis is
  // far better seen than the tilts). R_MB ← exp(δx)·R_MB, ω_b ← ω_b + δb.
  auto residual = [&](std::size_t i, const Mat3& X, Mat3* pred) {
    const Mat3 Rb_hat = fd[pairs[i].a].q.toRotationMatrix() * X * dB[i].toRotationMatrix() * X.transpose();
    if (pred) *pred = Rb_hat;
    return quat_to_rotvec(fd[pairs[i].b].q * Quat(Rb_hat).conjugate());
  };
  for (int it = 0; it < 5; ++it) {
    integrate_pairs();
    Eigen::Matrix<double, 6, 6> H = Eigen::Matrix<double, 6, 6>::Zero();
    Eigen::Matrix<double, 6, 1> g = Eigen::Matrix<double, 6, 1>::Zero();
    for (std::size_t i = 0; i < pairs.size(); ++i) {
      Mat3 Rb_hat;
      const Vec3 r = residual(i, R_MB, &Rb_hat);
      const Mat3 Ra = fd[pairs[i].a].q.toRotationMatrix();
      const Mat3 Y = R_MB * dB[i].toRotationMatrix() * R_MB.transpose();
      const double dt = fd[pairs[i].b].t - fd[pairs[i].a].t;
      Eigen::Matrix<double, 3, 6> J;  // ∂r/∂(δx, δb)
      J.leftCols<3>() = -Ra * (Mat3::Identity() - Y);
      J.rightCols<3>() = dt * Rb_hat * R_MB;
      H += J.transpose() * pairs[i].W * J;
      g += J.transpose() * pairs[i].W * r;
    }
    const Eigen::Matrix<double, 6, 1> d = -H.ldlt().solve(g);
    if (!d.allFinite()) break;
    R_MB = rotvec_to_quat(d.head<3>()).toRotationMatrix() * R_MB;
    bw += d.tail<3>();
    if (d.norm() < 1e-9) break;
  }
  integrate_pairs();
  {
    double ss = 0.0;
    for (std::size_t i = 0; i < pairs.size(); ++i) ss += residual(i, R_MB, nullptr).squaredNorm();
    out.gyro_rms_rad = std::sqrt(ss / (3.0 * static_cast<double>(pairs.size())));
  }
  out.q_MB = Quat(R_MB).normalized();
  out.gyro_bias_B = bw;

  // --- 3. Accelerometer: lever arm r', accelerometer bias, gravity ---------
  // Gyro attitude G(t) from the first frame (bias removed), at every IMU
  // sample and every frame, by one forward integration.
  const double t_begin = fd.front().t;
  std::vector<double> gt;  // times: IMU samples in the span, and the frames
  gt.reserve(imu.size() + fd.size());
  for (const ImuSample& s : imu)
    if (s.t >= t_begin && s.t <= fd.back().t) gt.push_back(s.t);
  for (const FrameData& f : fd) gt.push_back(f.t);
  std::sort(gt.begin(), gt.end());
  gt.erase(std::unique(gt.begin(), gt.end()), gt.end());
  std::vector<Quat> gq(gt.size());
  gq[0] = Quat::Identity();
  for (std::size_t i = 1; i < gt.size(); ++i) gq[i] = (gq[i - 1] * detail::integrate_gyro(imu, gt[i - 1], gt[i], bw)).normalized();
  auto gyro_att = [&](double t) {
    const std::size_t i = static_cast<std::size_t>(std::lower_bound(gt.begin(), gt.end(), t) - gt.begin());
    if (i < gt.size() && gt[i] == t) return gq[i];
    const std::size_t j = i == 0 ? 0 : i - 1;
    return Quat((gq[j] * detail::integrate_gyro(imu, gt[j], t, bw)).normalized());
  };
  // Alignment A_k = R_CB(t_k)·G(t_k)ᵀ, R_CB = R_M·R_MB, averaged over a window.
  const Quat qMB = out.q_MB;
  std::vector<Quat> A(fd.size());
  std::vector<Quat> frame_g(fd.size());
  for (std::size_t k = 0; k < fd.size(); ++k) {
    frame_g[k] = gyro_att(fd[k].t);
    A[k] = (fd[k].q * qMB * frame_g[k].conjugate()).normalized();
  }
  // Blocks of frames share one alignment A_b: its information-weighted mean
  // (left perturbations in C, as the frames' covariances). Its residual error
  // δ_b (the optical tilt noise, which gravity turns into a fake acceleration
  // δ_b × ∫K R a_m common to the whole block) is estimated with the lever arm,
  // with the alignment's covariance as its prior.
  std::vector<int> block(fd.size());
  std::vector<Quat> A_b;
  std::vector<Mat3> A_cov;
  {
    std::vector<Mat3> Wf(fd.size());
    for (std::size_t k = 0; k < fd.size(); ++k)
      Wf[k] = (fd[k].cov.bottomRightCorner<3, 3>() + 1e-10 * Mat3::Identity()).inverse();
    std::size_t lo = 0;
    while (lo < fd.size()) {
      std::size_t hi = lo;
      while (hi + 1 < fd.size() && fd[hi + 1].t < fd[lo].t + 2.0 * opt.attitude_window_s) ++hi;
      Quat m = detail::mean_attitude(std::vector<Quat>(A.begin() + static_cast<std::ptrdiff_t>(lo),
                                                       A.begin() + static_cast<std::ptrdiff_t>(hi) + 1));
      Mat3 Wsum = Mat3::Zero();
      for (int it = 0; it < 3; ++it) {
        Wsum.setZero();
        Vec3 acc = Vec3::Zero();
        for (std::size_t j = lo; j <= hi; ++j) {
          Wsum += Wf[j];
          acc += Wf[j] * quat_to_rotvec(A[j] * m.conjugate());
        }
        m = (rotvec_to_quat(Wsum.ldlt().solve(acc)) * m).normalized();
      }
      for (std::size_t j = lo; j <= hi; ++j) block[j] = static_cast<int>(A_b.size());
      A_b.push_back(m);
      A_cov.push_back(Wsum.inverse());
      lo = hi + 1;
    }
  }
  Vec3 cM = Vec3::Zero();
  for (const Vec3& m : rm.markers) cM += m;
  cM /= nm;
  Eigen::Matrix<double, 9, 9> N = Eigen::Matrix<double, 9, 9>::Zero(), N_plain = N;
  Eigen::Matrix<double, 9, 1> bvec = Eigen::Matrix<double, 9, 1>::Zero();
  struct Row {
    Eigen::Matrix<double, 3, 9> J;
    Vec3 y;
    Mat3 W, V;
    int block;
  };
  std::vector<Row> rows;
  for (std::size_t k = 0; k < fd.size(); ++k) {
    // Neighbours at ±window_s (within a frame period).
    auto find = [&](double target) -> long {
      auto it = std::lower_bound(fd.begin(), fd.end(), target, [](const FrameData& f, double t) { return f.t < t; });
      long best = -1;
      double bd = 1e300;
      for (auto j : {it - fd.begin() - 1, it - fd.begin()}) {
        if (j < 0 || j >= static_cast<long>(fd.size())) continue;
        const double d = std::abs(fd[static_cast<std::size_t>(j)].t - target);
        if (d < bd) {
          bd = d;
          best = j;
        }
      }
      return bd <= 0.6 * cam_dt + 1e-9 ? best : -1;
    };
    const long km = find(fd[k].t - opt.window_s), kp = find(fd[k].t + opt.window_s);
    if (km < 0 || kp < 0 || km >= static_cast<long>(k) || kp <= static_cast<long>(k)) continue;
    const FrameData &f0 = fd[k], &fm = fd[static_cast<std::size_t>(km)], &fp = fd[static_cast<std::size_t>(kp)];
    const double h1 = f0.t - fm.t, h2 = fp.t - f0.t;
    // One attitude alignment for the whole window: R_CB(s) = A·G(s).
    const Quat Ak = A_b[static_cast<std::size_t>(block[k])];
    auto R_M_at = [&](std::size_t j) { return Mat3((Ak * frame_g[j] * qMB.conjugate()).toRotationMatrix()); };
    auto centroid = [&](const FrameData& f) { return Vec3(f.p + f.q * cM); };
    const Vec3 DDc = (centroid(fp) - centroid(f0)) / h2 - (centroid(f0) - centroid(fm)) / h1;
    const Mat3 DDR = (R_M_at(static_cast<std::size_t>(kp)) - R_M_at(k)) / h2 - (R_M_at(k) - R_M_at(static_cast<std::size_t>(km))) / h1;
    // ∫K R a_m ds and ∫K R ds: trapezoid on the IMU samples and the three frame times.
    Vec3 IRa = Vec3::Zero();
    Mat3 IR = Mat3::Zero();
    double grid[512];
    int ng = 0;
    grid[ng++] = fm.t;
    for (auto it = std::upper_bound(imu.begin(), imu.end(), fm.t, [](double x, const ImuSample& s) { return x < s.t; });
         it != imu.end() && it->t < fp.t && ng < 510; ++it)
      if (it->t != f0.t) grid[ng++] = it->t;
    grid[ng++] = f0.t;
    grid[ng++] = fp.t;
    std::sort(grid, grid + ng);
    auto kernel = [&](double s) { return s <= f0.t ? (s - fm.t) / h1 : (fp.t - s) / h2; };
    double prev_t = 0.0, prev_K = 0.0;
    Mat3 prev_R;
    Vec3 prev_a;
    for (int gi = 0; gi < ng; ++gi) {
      const double t = grid[gi];
      const Mat3 R = (Ak * gyro_att(t)).toRotationMatrix();
      const Vec3 a = detail::accel_at(imu, t);
      const double K = kernel(t);
      if (gi > 0) {
        const double dt = t - prev_t;
        IRa += 0.5 * dt * (prev_K * prev_R * prev_a + K * R * a);
        IR += 0.5 * dt * (prev_K * prev_R + K * R);
      }
      prev_t = t;
      prev_R = R;
      prev_a = a;
      prev_K = K;
    }
    const double IK = 0.5 * (h1 + h2);
    Row row;
    row.J.leftCols<3>() = DDR;
    row.J.middleCols<3>(3) = IR;
    row.J.rightCols<3>() = -IK * Mat3::Identity();
    row.y = IRa - DDc;
    // Noise of the row: the three centroids (from the pose covariances) and
    // the accelerometer's white noise (ξa²·∫K² ds).
    Mat3 C = Mat3::Zero();
    const std::pair<const FrameData*, double> terms[3] = {{&fm, 1.0 / h1}, {&f0, -(1.0 / h1 + 1.0 / h2)}, {&fp, 1.0 / h2}};
    for (const auto& tw : terms) {
      Eigen::Matrix<double, 3, 6> T;
      T.leftCols<3>().setIdentity();
      T.rightCols<3>() = -skew(tw.first->q * cM);
      C += tw.second * tw.second * (T * tw.first->cov * T.transpose());
    }
    row.V = skew(IRa);  // ∂y/∂δ_b: R ← exp(δ_b)R turns ∫K R a_m into ∫K R a_m − [∫K R a_m]× δ_b
    row.block = block[k];
    C += (rig.imu.accel_noise * rig.imu.accel_noise * (h1 + h2) / 3.0 + 1e-8) * Mat3::Identity();
    row.W = C.inverse();
    N += row.J.transpose() * row.W * row.J;
    N_plain += row.J.transpose() * row.J;
    bvec += row.J.transpose() * row.W * row.y;
    rows.push_back(row);
  }
  out.accel_windows = static_cast<int>(rows.size());
  if (rows.size() < 30)
    throw Error("calibrate_sensor_unit: only " + std::to_string(rows.size()) +
                " windows of consecutive identified frames; record without gaps (all markers in view) for longer.");
  // Observability of the lever arm: the Schur complement of (a_b, G).
  {
    const Mat3 Nrr = N_plain.topLeftCorner<3, 3>();
    const Eigen::Matrix<double, 6, 6> Noo = N_plain.bottomRightCorner<6, 6>();
    const Eigen::Matrix<double, 3, 6> Nro = N_plain.topRightCorner<3, 6>();
    const Mat3 Sr = Nrr - Nro * Noo.ldlt().solve(Nro.transpose());
    Eigen::SelfAdjointEigenSolver<Mat3> es(Sr);
    const double per_window = std::sqrt(std::max(es.eigenvalues()[0], 0.0) / static_cast<double>(rows.size()));
    // per_window: rms of DD[R_M] (1/s) along the worst direction, after removing what bias and gravity explain.
    if (!(per_window > 0.05))
      throw Error("calibrate_sensor_unit: too little angular motion to locate the IMU: the rotation's acceleration "
                  "leaves the lever arm unobservable along one direction (" + fmt3(per_window) +
                  " 1/s); turn the unit faster and about all three axes.");
  }
  // Eliminate the block nuisances δ_b (Schur complement), solve for x, then back-substitute.
  const std::size_t nb = A_b.size();
  std::vector<Mat3> Nbb(nb);
  std::vector<Eigen::Matrix<double, 9, 3>> Nxb(nb, Eigen::Matrix<double, 9, 3>::Zero());
  std::vector<Vec3> gb(nb, Vec3::Zero());
  for (std::size_t b = 0; b < nb; ++b) Nbb[b] = (A_cov[b] + 1e-12 * Mat3::Identity()).inverse();
  for (const Row& r : rows) {
    const std::size_t b = static_cast<std::size_t>(r.block);
    Nbb[b] += r.V.transpose() * r.W * r.V;
    Nxb[b] += r.J.transpose() * r.W * r.V;
    gb[b] += r.V.transpose() * r.W * r.y;
  }
  Eigen::Matrix<double, 9, 9> Nred = N;
  Eigen::Matrix<double, 9, 1> gred = bvec;
  for (std::size_t b = 0; b < nb; ++b) {
    const Eigen::LDLT<Mat3> l(Nbb[b]);
    Nred -= Nxb[b] * l.solve(Nxb[b].transpose());
    gred -= Nxb[b] * l.solve(gb[b]);
  }
  const Eigen::Matrix<double, 9, 1> x = Nred.ldlt().solve(gred);
  out.imu_origin_sigma_M = Nred.inverse().diagonal().head<3>().cwiseMax(0.0).cwiseSqrt();
  std::vector<Vec3> delta(nb);
  for (std::size_t b = 0; b < nb; ++b) delta[b] = Nbb[b].ldlt().solve(gb[b] - Nxb[b].transpose() * x);
  const Vec3 r_rel = x.head<3>();
  out.accel_bias_B = x.segment<3>(3);
  out.gravity_C = x.tail<3>();
  {
    double ss = 0.0;
    for (const Row& r : rows)
      ss += (r.J * x + r.V * delta[static_cast<std::size_t>(r.block)] - r.y).squaredNorm();  // unweighted, m/s
    out.accel_rms = std::sqrt(ss / (3.0 * static_cast<double>(rows.size())));
  }
  out.imu_origin_M = cM + r_rel;
  out.markers_B.resize(static_cast<std::size_t>(nm));
  for (int i = 0; i < nm; ++i)
    out.markers_B[static_cast<std::size_t>(i)] = R_MB.transpose() * (rm.markers[static_cast<std::size_t>(i)] - out.imu_origin_M);
  const double gn = out.gravity_C.norm();
  out.message = "sensor unit calibrated from " + std::to_string(out.frames_used) + " of " + std::to_string(out.frames) +
                " frames: reprojection " + fmt3(out.reprojection_rms_px) + " px, gyro residual " +
                fmt3(out.gyro_rms_rad) + " rad, accelerometer residual " + fmt3(out.accel_rms) + " m/s, |G| = " +
                fmt3(gn) + " m/s²";
  if (gn < 9.0 || gn > 10.6)
    out.message += "; WARNING: |G| is not that of gravity: check imu.accel_scale and the clock synchronisation";
  return out;
}

}  // namespace oitrack
