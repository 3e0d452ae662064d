// oitrack._core: the optical pipeline for Python — DLT triangulation, the
// Umeyama fit, and the calibrations that need a recording rather than images:
// the sensor unit (markers in the IMU frame) and gravity at rest.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "bindings.hpp"
#include "byte_view.hpp"
#include "fields.hpp"
#include "oitrack/calibration/gravity.hpp"
#include "oitrack/calibration/sensor_unit.hpp"
#include "oitrack/io/frame_measurements.hpp"
#include "oitrack/io/wire_decoder.hpp"
#include "oitrack/model/measurement.hpp"
#include "oitrack/optical/absolute_orientation.hpp"
#include "oitrack/optical/tool_design.hpp"
#include "oitrack/optical/triangulation.hpp"

namespace oitrack::py_bind {
namespace {

/// The IMU samples and camera frames of a wire stream in time order, within
/// [t0, t1] (device seconds; NaN: open). Frames the decoder drops stay dropped.
struct Decoded {
  std::vector<ImuSample> imu;
  std::vector<BlobSet> frames;
};

Decoded decode_stream(const Rig& rig, const ByteView& data, double t0, double t1) {
  const std::uint8_t* bytes = data.data;
  const std::size_t n = data.size;
  Decoded d;
  d.imu.reserve(n / 24 + 1);
  Decoder dec(rig.n_cameras());
  const auto in_window = [&](double t) { return !(t < t0) && !(t > t1); };
  auto on_frame = [&](const Frame& f) {
    if (!in_window(f.t)) return;
    if (f.type == FrameType::Imu) {
      // Late or repeated IMU frames would break the calibrations' time order.
      if (d.imu.empty() || f.t > d.imu.back().t) d.imu.push_back(to_imu_sample(f, rig.imu));
    } else if (f.type == FrameType::Camera) {
      d.frames.push_back(to_blob_set(f));
    }
  };
  dec.feed(bytes, n, on_frame);
  dec.finish(on_frame);
  // CAMERA frames arrive after later IMU frames: sort them by exposure time,
  // dropping exact repeats.
  std::stable_sort(d.frames.begin(), d.frames.end(), [](const BlobSet& a, const BlobSet& b) { return a.t < b.t; });
  d.frames.erase(std::unique(d.frames.begin(), d.frames.end(), [](const BlobSet& a, const BlobSet& b) { return a.t == b.t; }),
                 d.frames.end());
  return d;
}

py::list vec3_list(const std::vector<Vec3>& v) {
  py::list l;
  for (const Vec3& x : v) l.append(std::vector<double>{x.x(), x.y(), x.z()});
  return l;
}

std::vector<double> v3(const Vec3& x) { return {x.x(), x.y(), x.z()}; }
std::vector<double> q4(const Quat& q) { return {q.x(), q.y(), q.z(), q.w()}; }

}  // namespace

void wrap_optical(py::module_& m) {
  m.def(
      "check_tool_design",
      [](const std::string& rig_json, double distance_m) {
        const Rig rig = Rig::from_string(rig_json, "rig");
        const ToolDesignReport r = check_tool_design(rig, distance_m);
        py::dict out;
        out["distance_m"] = r.distance_m;
        out["pixel_noise"] = r.pixel_noise;
        out["n_markers"] = r.n_markers;
        out["pairs"] = r.pairs;
        out["distances_m"] = r.distances_m;
        out["min_distance_diff_m"] = r.min_distance_diff_m;
        out["min_diff_pairs"] = r.min_diff_pairs;
        out["sigma_distance_m"] = r.sigma_distance_m;
        out["distance_ratio"] = r.distance_ratio;
        out["sigma_marker_m"] = r.sigma_marker_m;
        out["min_height_m"] = r.min_height_m;
        out["min_area_m2"] = r.min_area_m2;
        out["min_height_triple"] = r.min_height_triple;
        out["planar"] = r.planar;
        out["front_B"] = v3(r.front_B);
        py::list labs;
        for (const ToolLabeling& l : r.labelings) {
          py::dict d;
          d["perm"] = l.perm;
          d["residual_m"] = l.residual_m;
          d["residual_sigma"] = l.residual_sigma;
          d["axis"] = v3(l.axis);
          d["angle_rad"] = l.angle_rad;
          d["symmetry"] = l.symmetry;
          d["ambiguous"] = l.ambiguous;
          d["faces_away"] = l.faces_away;
          labs.append(d);
        }
        out["labelings"] = labs;
        out["symmetry_order"] = r.symmetry_order;
        out["ambiguous"] = r.ambiguous;
        out["near_symmetric"] = r.near_symmetric;
        out["degenerate"] = r.degenerate;
        out["warnings"] = r.warnings;
        return out;
      },
      py::arg("rig_json"), py::arg("distance_m") = 0.0,
      "Tool-design check of the rig's markers at distance_m (<= 0: where the camera axes cross, else 1.5 m): "
      "distances, collinearity, symmetries and near-symmetric relabelings against the triangulation noise, and "
      "warnings (optical/tool_design.hpp).");
  m.def(
      "typical_working_distance",
      [](const std::string& rig_json) { return typical_working_distance(Rig::from_string(rig_json, "rig")); },
      py::arg("rig_json"), "Where the optical axes of cameras 0 and 1 pass closest (0.3-10 m), else 1.5 m.");

  m.def(
      "triangulate_dlt",
      [](const std::vector<Mat34>& P, const std::vector<Vec2>& x) {
        if (P.size() != x.size() || P.size() < 2)
          throw Error("triangulate_dlt: give one 3x4 projection matrix per image point, at least two.");
        return triangulate_dlt(P.data(), x.data(), static_cast<int>(P.size()));
      },
      py::arg("P"), py::arg("x"),
      "Linear (DLT) triangulation of one point from projection matrices P (list of 3x4) and its image points x "
      "(list of 2): the 3D point (NaN when the geometry is degenerate).");

  m.def(
      "umeyama",
      [](const Eigen::MatrixXd& src, const Eigen::MatrixXd& dst, bool with_scale) {
        const Similarity s = umeyama_fit(src, dst, with_scale);
        if (!s.ok)
          throw Error("umeyama: src and dst must both be d x n (d <= 8, n >= 2), finite, and src not collinear.");
        py::dict out;
        out["c"] = s.c;
        out["R"] = s.R;
        out["t"] = s.t;
        out["eps2"] = s.eps2;
        return out;
      },
      py::arg("src"), py::arg("dst"), py::arg("with_scale") = true,
      "Umeyama's least-squares similarity dst ~ c R src + t of the columns of src and dst (d x n, via Eigen::umeyama): "
      "{c, R, t, eps2}.");

  m.def(
      "calibrate_sensor_unit",
      [](const std::string& rig_json, const py::object& data, double t0, double t1, double min_rotation_rad,
         int min_frames) {
        const Rig rig = Rig::from_string(rig_json, "rig");
        const ByteView stream = byte_view(data, "calibrate_sensor_unit: the recording");
        SensorUnitOptions opt;
        if (min_rotation_rad > 0.0) opt.min_rotation_rad = min_rotation_rad;
        if (min_frames > 0) opt.min_frames = min_frames;
        SensorUnitCalibration c;
        {
          py::gil_scoped_release release;
          const Decoded d = decode_stream(rig, stream, t0, t1);
          c = calibrate_sensor_unit(rig, d.imu, d.frames, opt);
        }
        py::dict out;
        out["markers_B"] = vec3_list(c.markers_B);
        out["markers_M"] = vec3_list(c.markers_M);
        out["q_MB"] = q4(c.q_MB);
        out["imu_origin_M"] = v3(c.imu_origin_M);
        out["imu_origin_sigma_M"] = v3(c.imu_origin_sigma_M);
        out["gyro_bias"] = v3(c.gyro_bias_B);
        out["accel_bias"] = v3(c.accel_bias_B);
        out["gravity"] = v3(c.gravity_C);
        out["reprojection_rms_px"] = c.reprojection_rms_px;
        out["gyro_rms_rad"] = c.gyro_rms_rad;
        out["accel_rms"] = c.accel_rms;
        out["rotation_spread_rad"] = v3(c.rotation_spread_rad);
        out["frames"] = c.frames;
        out["frames_used"] = c.frames_used;
        out["rotation_pairs"] = c.rotation_pairs;
        out["accel_windows"] = c.accel_windows;
        out["message"] = c.message;
        return out;
      },
      py::arg("rig_json"), py::arg("data"), py::arg("t0") = std::nan(""), py::arg("t1") = std::nan(""),
      py::arg("min_rotation_rad") = 0.0, py::arg("min_frames") = 0,
      "Sensor-unit calibration from a wire-stream recording with varied rotations: the markers in the IMU body "
      "frame (markers_B), the biases and gravity, and the residuals. t0/t1 limit the recording (device s). "
      "Raises ValueError with what to record instead when the motion does not determine them.");

  m.def(
      "estimate_gravity",
      [](const std::string& rig_json, const py::object& data, double t0, double t1, const Vec3& accel_bias) {
        const Rig rig = Rig::from_string(rig_json, "rig");
        const ByteView stream = byte_view(data, "estimate_gravity: the recording");
        GravityOptions opt;
        opt.accel_bias_B = accel_bias;
        GravityEstimate g;
        {
          py::gil_scoped_release release;
          const Decoded d = decode_stream(rig, stream, t0, t1);
          g = estimate_gravity_detailed(rig, d.imu, d.frames, opt);
        }
        py::dict out;
        out["gravity"] = v3(g.gravity_C);
        out["q"] = q4(g.q);
        out["p"] = v3(g.p);
        out["mean_accel"] = v3(g.mean_accel_B);
        out["mean_gyro"] = v3(g.mean_gyro_B);
        out["gyro_std"] = g.gyro_std;
        out["accel_std"] = g.accel_std;
        out["gyro_limit"] = g.gyro_limit;
        out["accel_limit"] = g.accel_limit;
        out["frames_used"] = g.frames_used;
        out["imu_used"] = g.imu_used;
        out["duration"] = g.duration;
        return out;
      },
      py::arg("rig_json"), py::arg("data"), py::arg("t0") = std::nan(""), py::arg("t1") = std::nan(""),
      py::arg("accel_bias") = Vec3::Zero(),
      "Gravity in camera 0's frame from a recording of the sensor unit at rest (t0/t1 select the rest period, "
      "device s): {gravity, q, p, mean_accel, mean_gyro, ...}. Raises ValueError when the unit was not at rest.");

  using GB = GravityBiasEstimate;
  Fields<GB>(m, "GravityBias", "Gravity and the accelerometer bias from rests in several poses.",
             Policy::keys("GravityBias"))
      .readonly("gravity", &GB::gravity_C, "G in camera 0's frame, m/s^2")
      .readonly("accel_bias", &GB::accel_bias_B, "accelerometer bias in the IMU frame, m/s^2")
      .readonly("gravity_sigma", &GB::gravity_sigma_C, "1 sigma per axis, m/s^2")
      .readonly("accel_bias_sigma", &GB::accel_bias_sigma_B, "1 sigma per axis, m/s^2")
      .readonly("windows", &GB::windows, "still windows used")
      .readonly("poses", &GB::poses, "distinct attitudes among them")
      .readonly("max_tilt", &GB::max_tilt_rad, "largest angle between two poses' gravity directions in B, rad")
      .readonly("rms_residual", &GB::rms_residual, "of the mean specific forces against the fit, m/s^2")
      .readonly("chi2_dof", &GB::chi2_dof, "the residual against the IMU and attitude noise (about 1 when it fits)")
      .finish();

  m.def(
      "estimate_gravity_and_bias",
      [](const std::string& rig_json, const std::vector<py::object>& recordings, double t0, double t1) {
        const Rig rig = Rig::from_string(rig_json, "rig");
        std::vector<ByteView> streams;
        for (const py::object& r : recordings) streams.push_back(byte_view(r, "estimate_gravity_and_bias: a recording"));
        OITRACK_CHECK(!streams.empty(), "estimate_gravity_and_bias: no recording given.");
        py::gil_scoped_release release;
        const GravityBiasOptions opt;
        std::vector<GravityEstimate> windows;
        for (const ByteView& s : streams) {
          const Decoded d = decode_stream(rig, s, t0, t1);
          const std::vector<GravityEstimate> w = rest_windows(rig, d.imu, d.frames, opt);
          windows.insert(windows.end(), w.begin(), w.end());
        }
        const std::vector<RestPose> poses = rest_poses(windows, opt);
        if (poses.size() <= 1) {  // one pose: nothing to separate
          GB out;
          out.windows = static_cast<int>(windows.size());
          out.poses = static_cast<int>(poses.size());
          return out;
        }
        return estimate_gravity_and_bias(rig, poses, static_cast<int>(windows.size()), opt);
      },
      py::arg("rig_json"), py::arg("recordings"), py::arg("t0") = std::nan(""), py::arg("t1") = std::nan(""),
      "Gravity in camera 0's frame and the accelerometer bias from rests at several attitudes, in one or more "
      "recordings (each cut into 1 s windows; the still ones are the rests). With rests in one pose only, returns "
      "just the counts (poses <= 1: the bias cannot be separated); raises ValueError when several poses do not "
      "determine the bias, saying which to add.");
}

}  // namespace oitrack::py_bind
