// oitrack._core: the simulator (sim/*.hpp). Configurations are typed records
// (fields.hpp: ScenarioConfig, BroadConfig, ...; a dict of the same fields is
// taken too, strictly checked); results go out as dicts of bytes, JSON text and
// numpy arrays. Quaternions are scalar last (x, y, z, w) on the Python side.
#include <cstring>
#include <string>
#include <vector>

#include "bindings.hpp"
#include "byte_view.hpp"
#include "columns.hpp"
#include "fields.hpp"
#include "numpy_convert.hpp"
#include "oitrack/sim/broad.hpp"
#include "oitrack/sim/scenario.hpp"

namespace oitrack::py_bind {

namespace {

using namespace oitrack::sim;

// --- the configurations: typed records (fields.hpp) --------------------------------

/// Occlusion masks: None or "all" (every bit), an int bit mask, or a list of
/// indices in; None (all) or the list of indices out.
struct MaskCodec {
  static constexpr auto name =
      py::detail::io_name("list[int] | int | str | None", "list[int] | None");
  static std::uint32_t from(const py::handle& v, const Slot& s) {
    if (v.is_none()) return 0xFFFFFFFFu;
    if (py::isinstance<py::str>(v)) {
      if (v.cast<std::string>() == "all") return 0xFFFFFFFFu;
      throw Error(s.label + " must be \"all\", a bit mask or a list of indices.");
    }
    if (py::isinstance<py::bool_>(v)) throw Error(s.label + " must be a bit mask or a list of indices, not a bool.");
    if (py::isinstance<py::int_>(v)) {
      const long long m = v.cast<long long>();
      if (m < 0 || m > 0xFFFFFFFFll) throw Error(s.label + " must be a 32-bit mask.");
      return static_cast<std::uint32_t>(m);
    }
    if (!py::isinstance<py::sequence>(v)) throw Error(s.label + " must be \"all\", a bit mask or a list of indices.");
    std::uint32_t m = 0;
    for (auto idx : py::reinterpret_borrow<py::sequence>(v)) {
      if (py::isinstance<py::bool_>(idx) || !py::isinstance<py::int_>(idx))
        throw Error(s.label + " must list integer indices.");
      const long long k = idx.cast<long long>();
      if (k < 0 || k > 31) throw Error(s.label + ": index " + std::to_string(k) + " is outside 0..31.");
      m |= 1u << k;
    }
    return m;
  }
  static py::object to(std::uint32_t m) {
    if (m == 0xFFFFFFFFu) return py::none();
    py::list l;
    for (int k = 0; k < 32; ++k)
      if ((m >> k) & 1u) l.append(k);
    return std::move(l);
  }
};

/// The scenario kind by name: static, rail, sinusoid or handheld.
struct ScenarioKindCodec {
  static constexpr auto name = py::detail::const_name("str");
  static ScenarioKind from(const py::handle& v, const Slot& s) {
    return parse_scenario_kind(Codec<std::string>::from(v, s));
  }
  static py::object to(ScenarioKind k) { return py::str(to_string(k)); }
};

/// A rig file: its JSON text or a dict in, a dict out; None: the simulator's.
struct RigCodec {
  static constexpr auto name = py::detail::io_name("dict[str, typing.Any] | str | None", "dict[str, typing.Any] | None");
  static std::optional<Rig> from(const py::handle& v, const Slot& s) {
    if (v.is_none()) return std::nullopt;
    if (py::isinstance<py::str>(v)) return Rig::from_string(v.cast<std::string>(), s.label);
    if (py::isinstance<py::dict>(v))
      return Rig::from_string(py::module_::import("json").attr("dumps")(v).cast<std::string>(), s.label);
    throw Error(s.label + " must be the rig file's JSON text or a dict.");
  }
  static py::object to(const std::optional<Rig>& r) {
    if (!r) return py::none();
    return py::module_::import("json").attr("loads")(r->to_json().dump());
  }
};

using Count = IntCodec<int, 1, kMaxBlobs>;
using Device32 = IntCodec<std::uint32_t>;

void bind_configs(py::module_& m) {
  // Each field once; a new one is one line (then in the stub, from_dict and to_dict).
  Fields<Occlusion>(m, "Occlusion",
                    "Hide markers from cameras for t0 <= t < t1 (seconds since the start); masks: None for all, a list "
                    "of indices, or an int bit mask.",
                    Policy::keys("Occlusion"))
      .field("t0", &Occlusion::t0, "s since the start", Required{})
      .field("t1", &Occlusion::t1, "s since the start", Required{})
      .field<MaskCodec>("markers", &Occlusion::markers, "None: all")
      .field<MaskCodec>("cameras", &Occlusion::cameras, "None: all")
      .finish();
  Fields<StaticParams>(m, "StaticParams", "A tool held still.", Policy::keys("StaticParams"))
      .field("p", &StaticParams::p, "C, m")
      .field("q", &StaticParams::q, "body -> C, scalar last")
      .finish();
  Fields<RailParams>(m, "RailParams", "The paper's rail: min-jerk strokes with pauses, carriage wobble while moving.",
                     Policy::keys("RailParams"))
      .field("origin", &RailParams::origin, "rail centre in C, m")
      .field("direction", &RailParams::direction, "C (normalised)")
      .field("attitude", &RailParams::attitude, "carriage attitude body -> C, scalar last")
      .field("half_length", &RailParams::half_length, "m, carriage travel +-half_length")
      .field("min_stroke", &RailParams::min_stroke, "m")
      .field("min_speed", &RailParams::min_speed, "m/s, peak speeds of the strokes drawn in [min_speed, max_speed]")
      .field("max_speed", &RailParams::max_speed, "m/s")
      .field("max_accel", &RailParams::max_accel, "m/s2, caps short fast strokes")
      .field("min_pause", &RailParams::min_pause, "s")
      .field("max_pause", &RailParams::max_pause, "s")
      .field("rest_start", &RailParams::rest_start, "s at rest first")
      .field("wobble_position", &RailParams::wobble_position, "m at max speed")
      .field("wobble_angle", &RailParams::wobble_angle, "rad at max speed")
      .field("wobble_f_lo", &RailParams::wobble_f_lo, "Hz")
      .field("wobble_f_hi", &RailParams::wobble_f_hi, "Hz")
      .finish();
  Fields<SinusoidParams>(m, "SinusoidParams", "One translation axis (C) and optionally one rotation axis (B).",
                         Policy::keys("SinusoidParams"))
      .field("center", &SinusoidParams::center, "C, m")
      .field("attitude", &SinusoidParams::attitude, "scalar last")
      .field("axis", &SinusoidParams::axis, "translation direction in C")
      .field("frequency", &SinusoidParams::frequency, "Hz")
      .field("amplitude", &SinusoidParams::amplitude, "m")
      .field("rotation_axis", &SinusoidParams::rotation_axis, "B")
      .field("rotation_frequency", &SinusoidParams::rotation_frequency, "Hz")
      .field("rotation_amplitude", &SinusoidParams::rotation_amplitude, "rad; 0: no rotation")
      .field("phase", &SinusoidParams::phase, "rad, both")
      .field("rest_start", &SinusoidParams::rest_start, "s at rest, then a C2 fade-in")
      .field("ramp", &SinusoidParams::ramp, "s")
      .finish();
  Fields<HandheldParams>(m, "HandheldParams", "Sums of sinusoids in a band, a few cm and +-25 deg, after a rest.",
                         Policy::keys("HandheldParams"))
      .field("center", &HandheldParams::center, "C, m")
      .field("attitude", &HandheldParams::attitude, "scalar last")
      .field("position_amplitude", &HandheldParams::position_amplitude, "m bound per axis")
      .field("angle_amplitude", &HandheldParams::angle_amplitude, "rad bound per axis")
      .field("f_lo", &HandheldParams::f_lo, "Hz")
      .field("f_hi", &HandheldParams::f_hi, "Hz")
      .field<IntCodec<int, 0, 64>>("components", &HandheldParams::components, "sinusoids per axis")
      .field("exponent", &HandheldParams::exponent, "amplitude ~ f^-exponent")
      .field("rest_start", &HandheldParams::rest_start, "s")
      .field("ramp", &HandheldParams::ramp, "s")
      .finish();

  using C = ScenarioConfig;
  Fields<C>(m, "ScenarioConfig",
            "A simulated recording's configuration (sim/scenario.hpp). None: the engine's default (the rig's noise "
            "figures, random initial biases, ...). Times are seconds since the start.",
            Policy::keys("config"))
      .field<ScenarioKindCodec>("kind", &C::kind, "static, rail, sinusoid or handheld")
      .field("duration", &C::duration, "s")
      .field("seed", &C::seed, "")
      .field("imu_rate", &C::imu_rate, "Hz")
      .field("camera_rate", &C::camera_rate, "Hz, any ratio to the IMU rate")
      .field("camera_phase", &C::camera_phase, "s, first exposure after the start")
      .field("readout_delay", &C::readout_delay, "s, 0 ... 0.1")
      .field("gyro_noise", &C::gyro_noise, "rad/s/sqrt(Hz); None: the rig's")
      .field("accel_noise", &C::accel_noise, "m/s2/sqrt(Hz); None: the rig's")
      .field("gyro_bias_walk", &C::gyro_bias_walk, "rad/s2/sqrt(Hz); None: the rig's")
      .field("accel_bias_walk", &C::accel_bias_walk, "m/s3/sqrt(Hz); None: the rig's")
      .field("pixel_noise", &C::pixel_noise, "px; None: the rig's")
      .field("accel_bias", &C::accel_bias, "initial, B, m/s2; None: random")
      .field("gyro_bias", &C::gyro_bias, "initial, B, rad/s; None: random")
      .field<RecordListCodec<Occlusion>>("occlusions", &C::occlusions, "a list of Occlusion (a copy: assign it again)")
      .field("spurious_rate", &C::spurious_rate, "blobs per camera per frame")
      .field<Count>("slots", &C::slots, "blob records per camera")
      .field("resolver_rate", &C::resolver_rate, "Hz, rail only (0: none)")
      .field("gravity_in_rig", &C::gravity_in_rig, "False: the tracker must estimate gravity at rest")
      .field("gravity", &C::gravity, "G in C; None: the rig's, else [0, 9.81, 0]")
      .field("boot_banner", &C::boot_banner, "a TEXT frame first")
      .field<Device32>("t0_us", &C::t0_us, "device clock at the start (near 2**32 forces a wrap)")
      .field<IntCodec<int, 1, 32767>>("imu_count_limit", &C::imu_count_limit, "IMU saturation, counts")
      .field("device_reset_at", &C::device_reset_at, "fault: the device restarts (None: off)")
      .field("reset_gap", &C::reset_gap, "s without any frame while it reboots")
      .field<Device32>("reset_t0_us", &C::reset_t0_us, "device clock when it is back")
      .field("reset_banner", &C::reset_banner, "False: no boot banner after the reset")
      .field("clock_jump_at", &C::clock_jump_at, "fault: the device clock jumps forward ... (None: off)")
      .field("clock_jump_by", &C::clock_jump_by, "... by this many seconds (> 0, at most 86400)")
      .field("saturate_from", &C::saturate_from, "fault: IMU counts at +-imu_count_limit ... (None: off)")
      .field("saturate_duration", &C::saturate_duration, "... for this long, s")
      .field("blackout_from", &C::blackout_from, "fault: no blobs in any camera ... (None: off)")
      .field("blackout_duration", &C::blackout_duration, "... for this long, s")
      .field("camera_stamp_offset", &C::camera_stamp_offset, "s, CAMERA stamps - true exposure (|.| <= 0.05)")
      .field("rig_marker_offset", &C::rig_marker_offset, "m, B: the rig file's markers - the true ones")
      .field<RigCodec>("rig", &C::rig, "a rig file (dict or JSON text); None: the simulator's")
      .record("static", &C::static_pose, "kind static")
      .record("rail", &C::rail, "kind rail")
      .record("sinusoid", &C::sinusoid, "kind sinusoid")
      .record("handheld", &C::handheld, "kind handheld")
      .finish();

  using B = BroadConfig;
  auto imu = [](double ImuSpec::*pm) { return [pm](B& c) -> double& { return c.imu.*pm; }; };
  Fields<B>(m, "BroadConfig", "How a BROAD trial becomes a stream (sim/broad.hpp).", Policy::keys("config"))
      .field("name", &B::name, "")
      .field("seed", &B::seed, "")
      .field("camera_rate", &B::camera_rate, "Hz")
      .field("camera_phase", &B::camera_phase, "s after the first sample")
      .field("readout_delay", &B::readout_delay, "s")
      .field("pixel_noise", &B::pixel_noise, "px")
      .field<Count>("slots", &B::slots, "")
      .field("spurious_rate", &B::spurious_rate, "")
      .field<RecordListCodec<Occlusion>>("occlusions", &B::occlusions, "seconds since the first sample")
      .field("boot_banner", &B::boot_banner, "")
      .field<Device32>("t0_us", &B::t0_us, "")
      .field_at<void, double>("gyro_scale", imu(&ImuSpec::gyro_scale), "rad/s per count")
      .field_at<void, double>("accel_scale", imu(&ImuSpec::accel_scale), "m/s2 per count")
      .field_at<void, double>("gyro_noise", imu(&ImuSpec::gyro_noise), "")
      .field_at<void, double>("accel_noise", imu(&ImuSpec::accel_noise), "")
      .field_at<void, double>("gyro_bias_walk", imu(&ImuSpec::gyro_bias_walk), "")
      .field_at<void, double>("accel_bias_walk", imu(&ImuSpec::accel_bias_walk), "")
      .field("markers", &B::markers, "B, m; empty: the default rig's three markers")
      .field("baseline_ratio", &B::baseline_ratio, "stereo baseline / distance to the motion's centre")
      .field("margin", &B::margin, "image fraction kept free at each border")
      .field("min_distance", &B::min_distance, "m")
      .field("gravity", &B::gravity, "m/s2, along -Up")
      .finish();
}

BroadConfig broad_config_from(const py::handle& obj) {
  const BroadConfig c = Schema<BroadConfig>::get().from_py(obj, "config");
  if (!(c.imu.gyro_scale > 0.0) || !(c.imu.accel_scale > 0.0)) throw Error("config: the IMU scales must be positive.");
  if (c.imu.gyro_noise < 0.0 || c.imu.accel_noise < 0.0 || c.imu.gyro_bias_walk < 0.0 || c.imu.accel_bias_walk < 0.0)
    throw Error("config: IMU noise figures must not be negative.");
  return c;
}

// --- C++ → numpy ----------------------------------------------------------------

/// simulate()'s and broad_to_stream()'s result: the stream, its rig, and the
/// truth beside it (sim/scenario.hpp ScenarioOutput) as numpy columns.
struct ScenarioData {
  py::bytes stream;
  std::string rig, banner;
  double t_start = 0.0;
  py::array_t<double> t, p, v, q, accel_bias, gyro_bias;
  py::array_t<double> imu_clean_t, imu_clean_gyro, imu_clean_accel;
  py::array_t<double> camera_t, camera_p, camera_q;
  py::array_t<std::int32_t> obs_frame, obs_marker, obs_camera, obs_slot;
  py::array_t<double> obs_px_true, obs_px;
  py::array_t<double> resolver_t;
  py::array_t<std::int32_t> resolver_um;
  py::array_t<double> rail_origin, rail_direction, gravity, R_C_W, t_C_W;
  long saturated_samples = 0;
  py::array_t<double> t_device;
  py::array_t<std::uint8_t> device_epoch;
  py::array_t<bool> imu_sent, imu_saturated;
  py::array_t<double> camera_t_device;
  py::array_t<std::uint8_t> camera_epoch;
  py::array_t<bool> camera_sent;
  long reset_index = -1, camera_reset_index = -1, clock_jump_index = -1;
  double t_reset = 0.0, t_boot = 0.0;
};

ScenarioData scenario_data(const ScenarioOutput& o) {
  ScenarioData d;
  d.stream = py::bytes(reinterpret_cast<const char*>(o.stream.data()), o.stream.size());
  d.rig = o.rig.to_json().dump(2);
  d.banner = o.banner;
  d.t_start = o.t_start;
  d.t = to_array(o.t);
  d.p = vec3_rows(o.p);
  d.v = vec3_rows(o.v);
  d.q = quat_rows(o.q);
  d.accel_bias = vec3_rows(o.accel_bias);
  d.gyro_bias = vec3_rows(o.gyro_bias);
  std::vector<double> ct(o.imu_clean.size());
  std::vector<Vec3> cg(o.imu_clean.size()), ca(o.imu_clean.size());
  for (std::size_t i = 0; i < o.imu_clean.size(); ++i) {
    ct[i] = o.imu_clean[i].t;
    cg[i] = o.imu_clean[i].gyro;
    ca[i] = o.imu_clean[i].accel;
  }
  d.imu_clean_t = to_array(ct);
  d.imu_clean_gyro = vec3_rows(cg);
  d.imu_clean_accel = vec3_rows(ca);
  d.camera_t = to_array(o.camera_t);
  d.camera_p = vec3_rows(o.camera_p);
  d.camera_q = quat_rows(o.camera_q);
  const auto& ob = o.observations;
  d.obs_frame = array_of<std::int32_t>(ob.size(), [&](std::size_t i) { return ob[i].frame; });
  d.obs_marker = array_of<std::int32_t>(ob.size(), [&](std::size_t i) { return ob[i].marker; });
  d.obs_camera = array_of<std::int32_t>(ob.size(), [&](std::size_t i) { return ob[i].camera; });
  d.obs_slot = array_of<std::int32_t>(ob.size(), [&](std::size_t i) { return ob[i].slot; });
  d.obs_px_true = rows(ob.size(), 2, [&](std::size_t i, double* r) {
    r[0] = ob[i].px_true.x();
    r[1] = ob[i].px_true.y();
  });
  d.obs_px = rows(ob.size(), 2, [&](std::size_t i, double* r) {
    r[0] = ob[i].px_meas.x();
    r[1] = ob[i].px_meas.y();
  });
  d.resolver_t = to_array(o.resolver_t);
  d.resolver_um = array_of<std::int32_t>(o.resolver_um.size(), [&](std::size_t i) { return o.resolver_um[i]; });
  d.rail_origin = vec3_array(o.rail_origin);
  d.rail_direction = vec3_array(o.rail_direction);
  d.gravity = vec3_array(o.gravity);
  d.R_C_W = rows(3, 3, [&](std::size_t i, double* r) {
    for (int k = 0; k < 3; ++k) r[k] = o.R_C_W(static_cast<Eigen::Index>(i), k);
  });
  d.t_C_W = vec3_array(o.t_C_W);
  d.saturated_samples = o.saturated_samples;
  d.t_device = to_array(o.t_device);
  d.device_epoch = array_of<std::uint8_t>(o.device_epoch.size(), [&](std::size_t i) { return o.device_epoch[i]; });
  d.imu_sent = array_of<bool>(o.imu_sent.size(), [&](std::size_t i) { return o.imu_sent[i] != 0; });
  d.imu_saturated = array_of<bool>(o.imu_saturated.size(), [&](std::size_t i) { return o.imu_saturated[i] != 0; });
  d.camera_t_device = to_array(o.camera_t_device);
  d.camera_epoch = array_of<std::uint8_t>(o.camera_epoch.size(), [&](std::size_t i) { return o.camera_epoch[i]; });
  d.camera_sent = array_of<bool>(o.camera_sent.size(), [&](std::size_t i) { return o.camera_sent[i] != 0; });
  d.reset_index = o.reset_index;
  d.camera_reset_index = o.camera_reset_index;
  d.clock_jump_index = o.clock_jump_index;
  d.t_reset = o.t_reset;
  d.t_boot = o.t_boot;
  return d;
}

void bind_scenario_data(py::module_& m) {
  using D = ScenarioData;
  Columns<D>(m, "ScenarioData",
             "A simulated recording (simulate(), broad_to_stream()): the stream, its rig, and the truth beside it.")
      .col("stream", &D::stream, "the wire-protocol v1 byte stream")
      .col("rig", &D::rig, "the rig file's JSON text")
      .col("banner", &D::banner, "the boot banner's text")
      .col("t_start", &D::t_start, "s")
      .col("t", &D::t, "(n,) s, truth at every IMU sample")
      .col("p", &D::p, "(n, 3) m in camera 0's frame C")
      .col("v", &D::v, "(n, 3) m/s in C")
      .col("q", &D::q, "(n, 4) body -> C, scalar last")
      .col("accel_bias", &D::accel_bias, "(n, 3) m/s^2 in B")
      .col("gyro_bias", &D::gyro_bias, "(n, 3) rad/s in B")
      .col("imu_clean_t", &D::imu_clean_t, "(n,) the noiseless IMU, s")
      .col("imu_clean_gyro", &D::imu_clean_gyro, "(n, 3) rad/s")
      .col("imu_clean_accel", &D::imu_clean_accel, "(n, 3) m/s^2")
      .col("camera_t", &D::camera_t, "(m,) s")
      .col("camera_p", &D::camera_p, "(m, 3) the true pose per camera frame")
      .col("camera_q", &D::camera_q, "(m, 4)")
      .col("obs_frame", &D::obs_frame, "(k,) labelled blobs: camera frame")
      .col("obs_marker", &D::obs_marker, "(k,) marker, -1: spurious")
      .col("obs_camera", &D::obs_camera, "(k,) camera")
      .col("obs_slot", &D::obs_slot, "(k,) slot, -1: dropped by the slot limit")
      .col("obs_px_true", &D::obs_px_true, "(k, 2) noiseless, px")
      .col("obs_px", &D::obs_px, "(k, 2) as sent, px")
      .col("resolver_t", &D::resolver_t, "(r,) s (rail)")
      .col("resolver_um", &D::resolver_um, "(r,) int32 µm")
      .col("rail_origin", &D::rail_origin, "(3,) m")
      .col("rail_direction", &D::rail_direction, "(3,)")
      .col("gravity", &D::gravity, "(3,) m/s^2 in C")
      .col("R_C_W", &D::R_C_W, "(3, 3)")
      .col("t_C_W", &D::t_C_W, "(3,) m")
      .col("saturated_samples", &D::saturated_samples, "IMU samples at the count limit")
      .col("t_device", &D::t_device, "(n,) the device clock, s; NaN: not sent (rebooting)")
      .col("device_epoch", &D::device_epoch, "(n,) uint8, resets before the sample")
      .col("imu_sent", &D::imu_sent, "(n,) bool")
      .col("imu_saturated", &D::imu_saturated, "(n,) bool")
      .col("camera_t_device", &D::camera_t_device, "(m,) s")
      .col("camera_epoch", &D::camera_epoch, "(m,) uint8")
      .col("camera_sent", &D::camera_sent, "(m,) bool")
      .col("reset_index", &D::reset_index, "first IMU sample sent after the reset, -1: none")
      .col("camera_reset_index", &D::camera_reset_index, "first camera frame sent after the reset, -1: none")
      .col("clock_jump_index", &D::clock_jump_index, "first IMU sample on the jumped clock, -1: none")
      .col("t_reset", &D::t_reset, "s, NaN: none")
      .col("t_boot", &D::t_boot, "s, NaN: none")
      .finish();
}

}  // namespace

void wrap_sim(py::module_& m) {
  bind_configs(m);
  bind_scenario_data(m);
  m.def(
      "simulate",
      [](const Typed<RecordOrDict<ScenarioConfig>>& config) {
        const ScenarioConfig c = Schema<ScenarioConfig>::get().from_py(config.obj, "config");
        ScenarioOutput out;
        {
          py::gil_scoped_release release;
          out = run_scenario(c);
        }
        return scenario_data(out);
      },
      py::arg("config") = ScenarioConfig{},
      R"doc(Simulate a scenario (sim/scenario.hpp) and return a ScenarioData:

stream (bytes, wire protocol v1), rig (rig-file JSON text), banner, t_start;
truth at every IMU sample: t (n,), p, v (n,3) in camera 0's frame, q (n,4) body→C
**scalar last**, accel_bias, gyro_bias (n,3) in B; imu_clean_t/gyro/accel (noiseless
IMU, physical units); camera_t, camera_p, camera_q (true pose per camera frame);
labelled blobs obs_frame, obs_marker (-1: spurious), obs_camera, obs_slot (-1: dropped
by the slot limit), obs_px_true (noiseless), obs_px (as sent); resolver_t, resolver_um
(rail); rail_origin, rail_direction, gravity, R_C_W, t_C_W, saturated_samples.
The device clock (t and camera_t are one continuous physical timeline; the device's
own clock differs from it only with clock faults): t_device (n,) s, NaN for samples not
sent (device rebooting); device_epoch (n,) uint8, resets before the sample; imu_sent,
imu_saturated (n,) bool; camera_t_device, camera_epoch, camera_sent per camera frame;
reset_index (first IMU sample sent after the reset, -1: none), camera_reset_index,
clock_jump_index (first IMU sample on the jumped clock, -1: none), t_reset, t_boot (NaN:
none).

config keys (all optional): kind (static|rail|sinusoid|handheld), duration, seed,
imu_rate, camera_rate, camera_phase, readout_delay (s, <= 0.1), gyro_noise, accel_noise,
gyro_bias_walk, accel_bias_walk, pixel_noise, accel_bias, gyro_bias (initial, B),
occlusions ([{t0, t1, markers, cameras}], masks as index lists, int bit masks or "all"),
spurious_rate, slots, resolver_rate, gravity_in_rig, gravity, boot_banner, t0_us,
imu_count_limit, faults (seconds since the start; see sim/scenario.hpp): device_reset_at,
reset_gap (0.2), reset_t0_us (0), reset_banner (true), clock_jump_at, clock_jump_by,
saturate_from, saturate_duration, blackout_from, blackout_duration; an imperfect unit:
camera_stamp_offset (s, CAMERA stamps - exposure, |.| <= 0.05), rig_marker_offset ([x, y, z] m,
the rig's markers - the true ones); rig (JSON text or dict), and per-kind dicts static {p, q}, rail {...},
sinusoid {...}, handheld {...}. Unknown keys or bad values raise ValueError.)doc");

  m.def(
      "broad_to_stream",
      [](const py::object& gyro, const py::object& acc, const py::object& opt_pos, const py::object& opt_quat,
         double rate, const Typed<RecordOrDict<BroadConfig>>& config, const py::object& t, const py::object& movement) {
        BroadInput in;
        in.rate = rate;
        in.gyro = vec3_list(gyro, 0, "broad_to_stream: gyro");
        const std::size_t n = in.gyro.size();
        in.acc = vec3_list(acc, n, "broad_to_stream: acc");
        in.opt_pos = vec3_list(opt_pos, n, "broad_to_stream: opt_pos");
        {
          py::array_t<double, py::array::c_style | py::array::forcecast> a;
          try {
            a = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(opt_quat);
          } catch (const py::error_already_set&) {
          }
          if (!a || a.ndim() != 2 || a.shape(1) != 4 || static_cast<std::size_t>(a.shape(0)) != n)
            throw Error("broad_to_stream: opt_quat must be an (n, 4) array (x, y, z, w) with one row per sample.");
          auto q = a.unchecked<2>();
          for (py::ssize_t i = 0; i < a.shape(0); ++i) in.opt_quat.emplace_back(q(i, 3), q(i, 0), q(i, 1), q(i, 2));
        }
        if (!t.is_none()) {
          const auto a = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(t);
          if (!a || a.ndim() != 1 || static_cast<std::size_t>(a.shape(0)) != n)
            throw Error("broad_to_stream: t must be a 1-D array with one entry per sample.");
          in.t.assign(a.data(), a.data() + n);
        }
        if (!movement.is_none()) {
          const auto a = py::array_t<std::uint8_t, py::array::c_style | py::array::forcecast>::ensure(movement);
          if (!a || a.ndim() != 1 || static_cast<std::size_t>(a.shape(0)) != n)
            throw Error("broad_to_stream: movement must be a 1-D boolean array with one entry per sample.");
          in.movement.assign(a.data(), a.data() + n);
        }
        const BroadConfig cfg = broad_config_from(config.obj);
        ScenarioOutput out;
        {
          py::gil_scoped_release release;
          out = broad_to_stream(in, cfg);
        }
        return scenario_data(out);
      },
      py::arg("gyro"), py::arg("acc"), py::arg("opt_pos"), py::arg("opt_quat"), py::arg("rate"),
      py::arg("config") = BroadConfig{}, py::arg("t") = py::none(), py::arg("movement") = py::none(),
      R"doc(Turn a BROAD trial into a stream (sim/broad.hpp); returns a ScenarioData as simulate() does.

gyro (n,3) rad/s and acc (n,3) m/s² in the IMU body frame, opt_pos (n,3) ENU metres (NaN
rows: lost), opt_quat (n,4) body→ENU **scalar last (x, y, z, w)**, rate in Hz; optional t
(n,) seconds and movement (n,) bools (the rest before the movement gives the bias
estimates). config keys: name, seed, camera_rate, camera_phase, readout_delay,
pixel_noise, slots, spurious_rate, occlusions, boot_banner, t0_us, gyro_scale,
accel_scale, gyro_noise, accel_noise, gyro_bias_walk, accel_bias_walk, markers,
baseline_ratio, margin, min_distance, gravity.)doc");

  m.def(
      "sim_default_rig", [](double imu_rate, double camera_rate) { return default_rig(imu_rate, camera_rate).to_json().dump(2); },
      py::arg("imu_rate") = 250.0, py::arg("camera_rate") = 25.0,
      "The simulator's default rig (two Wiimote-like cameras, ADIS16355) as rig-file JSON text.");
}

}  // namespace oitrack::py_bind
