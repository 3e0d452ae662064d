#pragma once
// The cameras, extrinsics and markers of a Rig in fixed-size arrays, so that
// the per-sample code of the estimators touches no std::vector (and no heap).
#include <array>
#include <string>

#include "oitrack/error.hpp"
#include "oitrack/model/camera.hpp"
#include "oitrack/model/measurement.hpp"
#include "oitrack/model/rig.hpp"

namespace oitrack {
namespace kalman {

struct RigArrays {
  int n_cameras = 0;
  int n_markers = 0;
  std::array<Camera, kMaxCameras> cameras{};
  std::array<Extrinsic, kMaxCameras> extrinsics{};
  std::array<Vec3, kMaxMarkers> markers{};

  RigArrays() = default;
  explicit RigArrays(const Rig& rig, const char* who) {
    OITRACK_CHECK(rig.n_cameras() >= 1, std::string(who) + ": the rig has no camera.");
    OITRACK_CHECK(rig.n_cameras() <= kMaxCameras, std::string(who) + ": the rig has " +
                                                      std::to_string(rig.n_cameras()) + " cameras; at most " +
                                                      std::to_string(kMaxCameras) + " are supported.");
    OITRACK_CHECK(rig.extrinsics.size() == rig.cameras.size(),
                  std::string(who) + ": the rig needs one extrinsic per camera (got " +
                      std::to_string(rig.extrinsics.size()) + " for " + std::to_string(rig.n_cameras()) +
                      " cameras).");
    OITRACK_CHECK(rig.n_markers() >= 1, std::string(who) + ": the rig has no marker.");
    OITRACK_CHECK(rig.n_markers() <= kMaxMarkers, std::string(who) + ": the rig has " +
                                                      std::to_string(rig.n_markers()) + " markers; at most " +
                                                      std::to_string(kMaxMarkers) + " are supported.");
    n_cameras = rig.n_cameras();
    n_markers = rig.n_markers();
    for (int c = 0; c < n_cameras; ++c) {
      cameras[static_cast<std::size_t>(c)] = rig.cameras[static_cast<std::size_t>(c)];
      extrinsics[static_cast<std::size_t>(c)] = rig.extrinsics[static_cast<std::size_t>(c)];
      OITRACK_CHECK(extrinsics[static_cast<std::size_t>(c)].R.allFinite() &&
                        extrinsics[static_cast<std::size_t>(c)].T.allFinite(),
                    std::string(who) + ": extrinsic of camera " + std::to_string(c) + " is not finite.");
    }
    for (int i = 0; i < n_markers; ++i) {
      markers[static_cast<std::size_t>(i)] = rig.markers[static_cast<std::size_t>(i)];
      OITRACK_CHECK(markers[static_cast<std::size_t>(i)].allFinite(),
                    std::string(who) + ": marker " + std::to_string(i) + " is not finite.");
    }
  }
  const Camera& camera(int c) const { return cameras[static_cast<std::size_t>(c)]; }
  const Extrinsic& extrinsic(int c) const { return extrinsics[static_cast<std::size_t>(c)]; }
  const Vec3& marker(int i) const { return markers[static_cast<std::size_t>(i)]; }
};

}  // namespace kalman
}  // namespace oitrack
