#pragma once
// The stereo IR cameras (Wiimote-like): every marker Bm_i is placed in C by
// the true pose, m_i = p + R(q)·Bm_i (14), moved into camera c by the rig's
// extrinsics (5) and projected with the rig's camera model (Camera::project,
// distortion included); then Gaussian pixel noise ξy, 1/16-pixel
// quantisation, the field of view (behind the camera or outside the image:
// gone), occlusion windows, spurious blobs, at most `slots` blobs per camera
// (the rest dropped) in a shuffled, unlabeled slot order (wire-protocol.md).
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include "oitrack/error.hpp"
#include "oitrack/io/frame.hpp"
#include "oitrack/model/rig.hpp"
#include "oitrack/sim/random.hpp"

namespace oitrack::sim {

/// Hides the markers in `markers` (bit i: marker i) from the cameras in
/// `cameras` (bit c: camera c) for scenario times t0 <= t < t1 (seconds since
/// the start).
struct Occlusion {
  double t0 = 0.0, t1 = 0.0;
  std::uint32_t markers = 0xFFFFFFFFu;
  std::uint32_t cameras = 0xFFFFFFFFu;
  bool hides(double t, int marker, int camera) const {
    return t >= t0 && t < t1 && ((markers >> marker) & 1u) && ((cameras >> camera) & 1u);
  }
};

struct CameraSimParams {
  double pixel_noise = 0.5;    // ξy, px per coordinate
  int slots = 4;               // blob records per camera (Wiimote: 4)
  double spurious_rate = 0.0;  // mean spurious blobs per camera per frame (Poisson)
  std::vector<Occlusion> occlusions;
  bool shuffle = true;         // unlabeled: random slot order every frame
};

/// One imaged blob with its identity (marker −1: a spurious blob). slot is
/// where it went in the frame, −1 when the slot limit dropped it.
struct LabelledObs {
  int frame = 0;
  int marker = -1;
  int camera = 0;
  Vec2 px_true = Vec2::Zero();  // noiseless (distorted) projection
  Vec2 px_meas = Vec2::Zero();  // as sent: noise + 1/16-px quantisation
  int slot = -1;
};

struct CameraShot {
  CameraPayload payload;
  std::vector<LabelledObs> obs;
};

/// Noiseless pixel of body point Bm in camera c for the pose (p, q); false
/// when it is behind the camera or outside the image.
inline bool marker_pixel(const Rig& rig, int c, const Vec3& p, const Quat& q, const Vec3& Bm, Vec2* px,
                         double* depth = nullptr) {
  const Vec3 m = p + q * Bm;                                                 // (14)
  const Vec3 X = rig.extrinsics[static_cast<std::size_t>(c)].apply(m);       // (5)
  const Camera& cam = rig.cameras[static_cast<std::size_t>(c)];
  if (depth) *depth = X.z();
  return cam.project(X, px) && cam.in_image(*px);
}

/// The sensor's blob size (0–15) for a marker at depth z: about 3 at 0.9 m.
inline std::uint8_t blob_size_at(double z) {
  const long s = std::lround(2.7 / std::max(z, 0.05));
  return static_cast<std::uint8_t>(std::clamp<long>(s, 1, 15));
}

/// Pixel → 1/16-pixel code; false when it cannot be sent (negative, or the
/// empty-slot code 0xFFFF and above).
inline bool encode_px(double v, std::uint16_t* code) {
  const double c = std::round(v * 16.0);
  if (!(c >= 0.0 && c < 65535.0)) return false;
  *code = static_cast<std::uint16_t>(c);
  return true;
}

class CameraSimulator {
 public:
  CameraSimulator(const Rig& rig, const CameraSimParams& prm, std::uint64_t seed)
      : rig_(rig), prm_(prm), noise_(seed, Stream::Camera), spur_(seed, Stream::Spurious), order_(seed, Stream::Shuffle) {
    OITRACK_CHECK(rig.n_cameras() >= 1 && rig.n_cameras() <= kMaxCameras, "camera simulator: bad number of cameras.");
    OITRACK_CHECK(static_cast<int>(rig.extrinsics.size()) == rig.n_cameras(),
                  "camera simulator: the rig needs one extrinsic per camera.");
    OITRACK_CHECK(prm.slots >= 1, "camera simulator: slots must be at least 1.");
    OITRACK_CHECK(static_cast<std::size_t>(prm.slots * rig.n_cameras()) <= kMaxBlobs,
                  "camera simulator: cameras × slots = " + std::to_string(prm.slots * rig.n_cameras()) +
                      " blob records do not fit in one CAMERA frame (at most " + std::to_string(kMaxBlobs) + ").");
    OITRACK_CHECK(prm.pixel_noise >= 0.0, "camera simulator: pixel_noise must not be negative.");
    OITRACK_CHECK(prm.spurious_rate >= 0.0, "camera simulator: spurious_rate must not be negative.");
    OITRACK_CHECK(rig.n_markers() <= 32, "camera simulator: at most 32 markers.");
  }

  /// One exposure at scenario time t (for the occlusion windows) of the pose
  /// (p, q). A non-finite pose (lost optical truth) gives no marker blobs.
  CameraShot shoot(const Vec3& p, const Quat& q, double t, int frame_index) {
    CameraShot shot;
    CameraPayload& pl = shot.payload;
    const int nc = rig_.n_cameras();
    pl.cameras = static_cast<std::uint8_t>(nc);
    pl.slots = static_cast<std::uint8_t>(prm_.slots);
    const bool pose_ok = p.allFinite() && q.coeffs().allFinite();
    struct Cand {
      LabelledObs o;
      RawBlob raw;
    };
    std::vector<Cand> cand;
    for (int c = 0; c < nc; ++c) {
      cand.clear();
      const Camera& cam = rig_.cameras[static_cast<std::size_t>(c)];
      for (int i = 0; pose_ok && i < rig_.n_markers(); ++i) {
        Vec2 px;
        double z = 0.0;
        // Noise is drawn for every marker and camera, seen or not, so that an
        // occlusion does not shift the other markers' noise.
        const double nx = noise_.normal(prm_.pixel_noise), ny = noise_.normal(prm_.pixel_noise);
        if (!marker_pixel(rig_, c, p, q, rig_.markers[static_cast<std::size_t>(i)], &px, &z)) continue;
        bool hidden = false;
        for (const Occlusion& oc : prm_.occlusions) hidden = hidden || oc.hides(t, i, c);
        if (hidden) continue;
        Cand k;
        const Vec2 noisy(px.x() + nx, px.y() + ny);
        if (!cam.in_image(noisy) || !encode_px(noisy.x(), &k.raw.x) || !encode_px(noisy.y(), &k.raw.y)) continue;
        k.raw.size = blob_size_at(z);
        k.o = LabelledObs{frame_index, i, c, px, Vec2(k.raw.x / 16.0, k.raw.y / 16.0), -1};
        cand.push_back(k);
      }
      const int n_spur = spur_.poisson(prm_.spurious_rate);
      for (int s = 0; s < n_spur; ++s) {
        Cand k;
        // Two statements: a constructor's arguments are evaluated in an
        // unspecified order, and the seed must give the same blobs with every compiler.
        const double sx = spur_.uniform(0.0, cam.width - 1.0);
        const double sy = spur_.uniform(0.0, cam.height - 1.0);
        const Vec2 px(sx, sy);
        encode_px(px.x(), &k.raw.x);
        encode_px(px.y(), &k.raw.y);
        k.raw.size = static_cast<std::uint8_t>(1 + spur_.below(3));
        const Vec2 meas(k.raw.x / 16.0, k.raw.y / 16.0);
        k.o = LabelledObs{frame_index, -1, c, meas, meas, -1};
        cand.push_back(k);
      }
      if (prm_.shuffle && !cand.empty()) order_.shuffle(cand.data(), cand.size());
      for (std::size_t j = 0; j < cand.size(); ++j) {
        if (static_cast<int>(j) < prm_.slots) {
          cand[j].o.slot = static_cast<int>(j);
          pl.blob(c, static_cast<int>(j)) = cand[j].raw;
        }
        shot.obs.push_back(cand[j].o);
      }
    }
    return shot;
  }

  const Rig& rig() const { return rig_; }
  const CameraSimParams& params() const { return prm_; }

 private:
  Rig rig_;
  CameraSimParams prm_;
  Rng noise_, spur_, order_;
};

}  // namespace oitrack::sim
