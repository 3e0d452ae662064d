#pragma once
// The rig file v1 (../shared/spec/rig-file.md): cameras, stereo geometry,
// sensor unit and noise figures. Loading validates everything and names the
// file and the key at fault; saving keeps the keys this version does not know.
//
// A rig file is input from outside, so the reader is hardened (issue 14): the
// text is at most 16 MiB and nested at most 64 deep (checked by a linear
// pre-scan before nlohmann builds anything, so a 10⁶-deep file cannot exhaust
// the stack), a number beyond double range is reported with line:column and
// key, and every number must lie in a plausible range. An implausible number
// is refused rather than clamped: it is a broken calibration or a typo, and
// downstream it would mean overflow, absurd allocations (the tracker sizes its
// rings from the rates) or a singular filter.
//
// Plausible ranges (RigLimits below; the message names the key, the value and
// the range):
//
// | key                                  | allowed                                       |
// |--------------------------------------|-----------------------------------------------|
// | (the file)                           | 1 byte … 16 MiB, JSON nested ≤ 64 deep        |
// | `cameras`                            | 2 … 8 entries                                 |
// | `cameras[i].name`                    | optional string, ≤ 256 bytes                  |
// | `cameras[i].width`, `height`         | integers in [1, 65536] px                     |
// | `cameras[i].K`                       | [[fx,0,cx],[0,fy,cy],[0,0,1]]                 |
// |   fx, fy                             | [1, 1e6] px                                   |
// |   cx, cy                             | \|cx\| ≤ 10·width, \|cy\| ≤ 10·height         |
// | `cameras[i].dist` k1 k2 k3 k4 k5 k6  | \|k\| ≤ 1e4 (wide-angle rational fits reach tens to hundreds) |
// |   p1 p2, s1 s2 s3 s4                 | \|p\|, \|s\| ≤ 100                            |
// |   τx τy                              | \|τ\| ≤ 1 rad                                 |
// | `stereo.R`                           | a rotation: \|RᵀR − I\| ≤ 1e-5, det > 0        |
// | `stereo.T`                           | \|T\| in (1e-9, 100] m                        |
// | `markers`                            | 3 … 16, each \|m\| ≤ 10 m, ≥ 0.1 mm apart, not on one line |
// | `imu.rate_hz`                        | [1, 10000] Hz                                 |
// | `imu.gyro_scale`                     | [1e-9, 1] rad/s per count                     |
// | `imu.accel_scale`                    | [1e-9, 1] m/s² per count                      |
// | `imu.gyro_range`, `accel_range`      | optional integers in [1, 32767] counts (default 32767) |
// | `imu.gyro_noise`                     | [1e-12, 1] rad/s/√Hz                          |
// | `imu.accel_noise`                    | [1e-12, 10] m/s²/√Hz                          |
// | `imu.gyro_bias_walk`                 | [1e-12, 1] rad/s²/√Hz                         |
// | `imu.accel_bias_walk`                | [1e-12, 10] m/s³/√Hz                          |
// | `imu.gyro_sensitivity_error`, `accel_sensitivity_error` | optional, [0, 0.2] (default 0.01 and 0.01) |
// | `camera.rate_hz`                     | [0.1, 10000] Hz                               |
// | `camera.pixel_noise`                 | [1e-6, 100] px                                |
// | `camera.time_offset`                 | optional, [-0.1, 0.1] s (default 0)           |
// | `gravity`                            | optional, \|g\| in [9.0, 10.6] m/s²           |
//
// Noise figures must be positive: a zero figure makes the filter's process
// (or measurement) noise singular; 1e-12 keeps its square a normal double.
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "oitrack/error.hpp"
#include "oitrack/model/camera.hpp"

namespace oitrack {

using json = nlohmann::json;

struct ImuSpec {
  double rate_hz = 250.0;
  double gyro_scale = 0.0012786;   // rad/s per count
  double accel_scale = 0.024732;   // m/s² per count
  double gyro_noise = 8.7e-4;      // ξω, rad/s/√Hz
  double accel_noise = 0.018;      // ξa, m/s²/√Hz
  double gyro_bias_walk = 1e-4;    // ξωb, rad/s²/√Hz
  double accel_bias_walk = 1e-3;   // ξab, m/s³/√Hz
  // Optional `imu.gyro_range` / `imu.accel_range`: the largest magnitude of a
  // raw count the sensor can report (int16: 32767; the ADIS16355's 14 bits:
  // 8191). A count at or beyond it is saturated.
  double gyro_range = 32767.0;
  double accel_range = 32767.0;
  // Optional `imu.gyro_sensitivity_error` / `imu.accel_sensitivity_error`:
  // the RMS relative error of a reading in motion (scale factor, axis
  // misalignment and cross-axis sensitivity together, as datasheets give
  // them), e.g. 0.01 for 1 %. The rest-phase noise densities leave these out;
  // at 20 rad/s a 1 % error is 0.2 rad/s, a thousand times the noise. The
  // filter turns them into motion-dependent process noise (estimator.hpp).
  // The defaults are a consumer MEMS IMU's.
  static constexpr double kDefaultSensitivityError = 0.01;
  double gyro_sensitivity_error = kDefaultSensitivityError;
  double accel_sensitivity_error = kDefaultSensitivityError;
  // Optional `imu.accel_bias_sigma` (m/s²) / `imu.gyro_bias_sigma` (rad/s):
  // the spread of the biases at switch-on, per axis (a datasheet's initial
  // bias tolerance, or a unit's measured run-to-run spread), the filter's
  // prior on them. The tracker also judges its accelerometer bias estimate
  // against it (filter/bias_prior.hpp). The defaults are a consumer MEMS
  // IMU's: 0.3 m/s² (30 mg) and 1 °/s.
  double accel_bias_sigma = 0.3;
  double gyro_bias_sigma = 0.0175;
};

struct CameraSpec {
  double rate_hz = 25.0;
  double pixel_noise = 0.5;  // ξy, px
  // Optional `camera.time_offset`: how much later than the true exposure
  // instant the CAMERA frames are stamped (an unmodelled read-out or trigger
  // delay), s. The tracker applies a frame at t_us − time_offset; its online
  // calibration estimates what remains.
  double time_offset = 0.0;
};

/// The plausible ranges of the table above, in one place for the reader and
/// its tests.
struct RigLimits {
  static constexpr std::size_t max_file_bytes = 16u << 20;
  static constexpr int max_depth = 64;
  static constexpr std::size_t max_name_bytes = 256;
  static constexpr int min_cameras = 2, max_cameras = 8;
  static constexpr int min_markers = 3, max_markers = 16;
  static constexpr double max_image_size = 65536.0;  // px
  static constexpr double min_focal = 1.0, max_focal = 1e6;  // px
  static constexpr double max_principal_ratio = 10.0;  // |c| ≤ ratio × image size
  static constexpr double max_dist_k = 1e4;     // radial k1…k6
  static constexpr double max_dist_ps = 100.0;  // tangential p1 p2, thin prism s1…s4
  static constexpr double max_dist_tau = 1.0;   // tilt τx τy, rad
  static constexpr double min_baseline = 1e-9, max_baseline = 100.0;  // m
  static constexpr double rotation_tol = 1e-3;  // max |RᵀR − I| of stereo.R taken as rounding
  static constexpr double max_marker_radius = 10.0;                  // m
  static constexpr double min_marker_separation = 1e-4;              // m
  static constexpr double min_imu_rate = 1.0, max_imu_rate = 1e4;    // Hz
  static constexpr double min_camera_rate = 0.1, max_camera_rate = 1e4;  // Hz
  static constexpr double min_scale = 1e-9, max_gyro_scale = 1.0, max_accel_scale = 1.0;
  static constexpr double min_count_range = 1.0, max_count_range = 32767.0;
  static constexpr double min_noise = 1e-12;
  static constexpr double max_gyro_noise = 1.0, max_accel_noise = 10.0;
  static constexpr double max_gyro_bias_walk = 1.0, max_accel_bias_walk = 10.0;
  static constexpr double max_sensitivity_error = 0.2;
  static constexpr double min_bias_sigma = 1e-6;  // m/s² or rad/s: a prior of zero would fix the bias
  static constexpr double max_accel_bias_sigma = 5.0, max_gyro_bias_sigma = 0.5;  // m/s², rad/s
  static constexpr double min_pixel_noise = 1e-6, max_pixel_noise = 100.0;
  static constexpr double max_time_offset = 0.1;  // s, the protocol's lateness window
  static constexpr double min_gravity = 9.0, max_gravity = 10.6;  // m/s²
};

/// Extrinsic of camera i: X_i = R·X_0 + T (the paper's (5) for i = 1).
struct Extrinsic {
  Mat3 R = Mat3::Identity();
  Vec3 T = Vec3::Zero();
  Vec3 apply(const Vec3& x0) const { return R * x0 + T; }
  /// Camera centre in the reference frame.
  Vec3 centre() const { return -R.transpose() * T; }
};

class Rig {
 public:
  std::vector<Camera> cameras;        // camera 0 is the reference frame C
  std::vector<Extrinsic> extrinsics;  // one per camera; [0] is the identity
  std::vector<Vec3> markers;          // body frame B, metres
  ImuSpec imu;
  CameraSpec camera;
  std::optional<Vec3> gravity;  // in C; absent: estimated at rest
  // `marker_front` (model/marker_facing.hpp): the direction the markers face
  // in B (unit), or markers_any_side for "any"; neither: read from the layout.
  std::optional<Vec3> marker_front;
  bool markers_any_side = false;
  json document = json::object();  // the file as read, to keep unknown keys

  int n_cameras() const { return static_cast<int>(cameras.size()); }
  int n_markers() const { return static_cast<int>(markers.size()); }
  /// The markers' centroid in B (zero without markers).
  Vec3 marker_centroid() const {
    Vec3 c = Vec3::Zero();
    for (const Vec3& m : markers) c += m;
    return markers.empty() ? c : Vec3(c / static_cast<double>(markers.size()));
  }

  /// Each throws RigError (and only RigError) for a file that breaks the
  /// schema or the plausible ranges; `where` (the path) starts the message.
  static Rig from_json(const json& j, const std::string& where = "rig");
  static Rig from_string(const std::string& text, const std::string& where = "rig");
  static Rig load(const std::string& path);
  json to_json() const;
  void save(const std::string& path) const;
  /// Throws RigError if the in-memory rig breaks the schema.
  void validate(const std::string& where = "rig") const { (void)from_json(to_json(), where); }
};

namespace detail {
/// The JSON forms the rig file uses for a 3×3 matrix and a 3-vector (rows).
json mat_to_json(const Mat3& m);
json vec_to_json(const Vec3& v);
}  // namespace detail

}  // namespace oitrack
