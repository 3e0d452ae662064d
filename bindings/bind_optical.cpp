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
#include "columns.hpp"
#include "fields.hpp"
#include "oitrack/calibration/gravity.hpp"
#include "oitrack/calibration/sensor_unit.hpp"
#include "oitrack/io/recording.hpp"
#include "oitrack/model/measurement.hpp"
#include "oitrack/optical/absolute_orientation.hpp"
#include "oitrack/optical/tool_design.hpp"
#include "oitrack/optical/triangulation.hpp"

namespace oitrack::py_bind {
namespace {

void bind_results(py::module_& m) {
  using L = ToolLabeling;
  Fields<L>(m, "ToolLabeling", "A relabeling of the markers that a proper rigid motion nearly maps onto the layout.",
            Policy::keys("ToolLabeling"))
      .readonly("perm", &L::perm, "marker i goes to perm[i]")
      .readonly("residual_m", &L::residual_m, "rms of the best proper rigid fit, m")
      .readonly("residual_sigma", &L::residual_sigma, "residual_m / sigma_marker_m")
      .readonly("axis", &L::axis, "rotation axis of that fit (body frame)")
      .readonly("angle_rad", &L::angle_rad, "its angle")
      .readonly("symmetry", &L::symmetry, "an exact symmetry: residual below min(0.5 mm, sigma_X)")
      .readonly("ambiguous", &L::ambiguous, "residual below the noise sigma_X: optically indistinguishable")
      .readonly("faces_away", &L::faces_away, "the rotation turns the LEDs' front away: the facing prior removes it")
      .finish();
  using T = ToolDesignReport;
  Fields<T>(m, "ToolDesignReport", "The tool-design check of a rig's markers (optical/tool_design.hpp).",
            Policy::keys("ToolDesignReport"))
      .readonly("distance_m", &T::distance_m, "working distance checked")
      .readonly("pixel_noise", &T::pixel_noise, "sigma, px")
      .readonly("n_markers", &T::n_markers, "")
      .readonly("pairs", &T::pairs, "marker pairs (i, j), i < j")
      .readonly("distances_m", &T::distances_m, "|m_i - m_j| per pair")
      .readonly("min_distance_diff_m", &T::min_distance_diff_m, "smallest |d_a - d_b| over two pairs")
      .readonly("min_diff_pairs", &T::min_diff_pairs, "the two pairs (indices into pairs)")
      .readonly("sigma_distance_m", &T::sigma_distance_m, "expected sigma of a triangulated distance")
      .readonly("distance_ratio", &T::distance_ratio, "min_distance_diff_m / sigma_distance_m")
      .readonly("sigma_marker_m", &T::sigma_marker_m, "sigma_X of a triangulated marker per coordinate")
      .readonly("min_height_m", &T::min_height_m, "smallest triangle height over marker triples (collinearity)")
      .readonly("min_area_m2", &T::min_area_m2, "smallest triangle area over marker triples")
      .readonly("min_height_triple", &T::min_height_triple, "its markers")
      .readonly("planar", &T::planar, "")
      .readonly("front_B", &T::front_B, "facing direction used (zero: none)")
      .readonly<RecordListCodec<L>>("labelings", &T::labelings, "relabelings within 3 sigma_X, best fit first")
      .readonly("symmetry_order", &T::symmetry_order, "1 + exact symmetries the facing prior keeps (k-fold: k poses)")
      .readonly("ambiguous", &T::ambiguous, "some relabeling the facing prior keeps fits below the noise sigma_X")
      .readonly("near_symmetric", &T::near_symmetric, "some relabeling fits within 3 sigma_X (not below sigma_X)")
      .readonly("degenerate", &T::degenerate, "all markers (nearly) collinear: no pose")
      .readonly("warnings", &T::warnings, "human-readable, one line each")
      .finish();

  using S = Similarity;
  Columns<S>(m, "Similarity", "Umeyama's least-squares similarity dst ~ c R src + t.")
      .col("c", &S::c, "scale")
      .col("R", &S::R, "(d, d) rotation")
      .col("t", &S::t, "(d,) translation")
      .col("eps2", &S::eps2, "Umeyama's epsilon^2: the mean squared residual")
      .finish();

  using U = SensorUnitCalibration;
  Fields<U>(m, "SensorUnitCalibration", "The sensor-unit calibration (calibration/sensor_unit.hpp).",
            Policy::keys("SensorUnitCalibration"))
      .readonly("markers_B", &U::markers_B, "the result: the markers in the IMU body frame, m")
      .readonly("markers_M", &U::markers_M, "the markers in their own frame M (aligned to the nominal ones), m")
      .readonly("q_MB", &U::q_MB, "rotation B -> M, x y z w")
      .readonly("imu_origin_M", &U::imu_origin_M, "the IMU origin in M, m")
      .readonly("imu_origin_sigma_M", &U::imu_origin_sigma_M, "its sigma per axis (optimistic: windows overlap), m")
      .readonly("gyro_bias", &U::gyro_bias_B, "rad/s")
      .readonly("accel_bias", &U::accel_bias_B, "m/s^2")
      .readonly("gravity", &U::gravity_C, "G in camera 0's frame, m/s^2")
      .readonly("reprojection_rms_px", &U::reprojection_rms_px, "of the marker model over all frames")
      .readonly("gyro_rms_rad", &U::gyro_rms_rad, "residual of the rotation increments")
      .readonly("accel_rms", &U::accel_rms, "residual of the divided differences, m/s")
      .readonly("rotation_spread_rad", &U::rotation_spread_rad, "rms increment about the principal axes")
      .readonly("frames", &U::frames, "camera frames in the recording")
      .readonly("frames_used", &U::frames_used, "identified and used")
      .readonly("rotation_pairs", &U::rotation_pairs, "")
      .readonly("accel_windows", &U::accel_windows, "")
      .readonly("message", &U::message, "a summary for the user")
      .finish();

  using G = GravityEstimate;
  Fields<G>(m, "GravityEstimate", "Gravity from a rest (calibration/gravity.hpp).", Policy::keys("GravityEstimate"))
      .readonly("gravity", &G::gravity_C, "G in camera 0's frame, m/s^2")
      .readonly("q", &G::q, "mean optical attitude, body -> C, x y z w")
      .readonly("p", &G::p, "mean optical position, m")
      .readonly("mean_accel", &G::mean_accel_B, "m/s^2")
      .readonly("mean_gyro", &G::mean_gyro_B, "at rest: the gyro bias, rad/s")
      .readonly("gyro_std", &G::gyro_std, "largest per-axis sample std")
      .readonly("accel_std", &G::accel_std, "largest per-axis sample std")
      .readonly("gyro_limit", &G::gyro_limit, "the threshold used")
      .readonly("accel_limit", &G::accel_limit, "the threshold used")
      .readonly("frames_used", &G::frames_used, "")
      .readonly("imu_used", &G::imu_used, "")
      .readonly("duration", &G::duration, "s")
      .finish();
}

}  // namespace

void wrap_optical(py::module_& m) {
  bind_results(m);
  m.def(
      "check_tool_design",
      [](const std::string& rig_json, double distance_m) {
        const Rig rig = Rig::from_string(rig_json, "rig");
        return check_tool_design(rig, distance_m);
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
        return s;
      },
      py::arg("src"), py::arg("dst"), py::arg("with_scale") = true,
      "Umeyama's least-squares similarity dst ~ c R src + t of the columns of src and dst (d x n, via Eigen::umeyama): "
      "a Similarity.");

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
          const RecordedMeasurements d = read_measurements(rig, stream.data, stream.size, t0, t1);
          c = calibrate_sensor_unit(rig, d.imu, d.frames, opt);
        }
        return c;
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
          const RecordedMeasurements d = read_measurements(rig, stream.data, stream.size, t0, t1);
          g = estimate_gravity_detailed(rig, d.imu, d.frames, opt);
        }
        return g;
      },
      py::arg("rig_json"), py::arg("data"), py::arg("t0") = std::nan(""), py::arg("t1") = std::nan(""),
      py::arg("accel_bias") = Vec3::Zero(),
      "Gravity in camera 0's frame from a recording of the sensor unit at rest (t0/t1 select the rest period, "
      "device s): a GravityEstimate. Raises ValueError when the unit was not at rest.");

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
          const RecordedMeasurements d = read_measurements(rig, s.data, s.size, t0, t1);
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
