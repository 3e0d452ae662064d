// oitrack._core: the simulator (sim/*.hpp). Configurations come in as dicts
// with strictly checked keys; results go out as dicts of bytes, JSON text and
// numpy arrays. Quaternions are scalar last (x, y, z, w) on the Python side.
#include <cstring>
#include <set>
#include <string>
#include <vector>

#include "bindings.hpp"
#include "byte_view.hpp"
#include "oitrack/io/wire_encoder.hpp"
#include "oitrack/sim/broad.hpp"
#include "oitrack/sim/scenario.hpp"

namespace oitrack::py_bind {

namespace {

using namespace oitrack::sim;

// --- dict → C++ ---------------------------------------------------------------

class DictReader {
 public:
  DictReader(const py::handle& obj, std::string where) : where_(std::move(where)) {
    if (obj.is_none()) return;
    if (!py::isinstance<py::dict>(obj)) throw Error(where_ + ": must be a dict, got " + type_name(obj) + ".");
    d_ = py::reinterpret_borrow<py::dict>(obj);
    for (auto item : d_) {
      if (!py::isinstance<py::str>(item.first))
        throw Error(where_ + ": keys must be strings, got " + type_name(item.first) + ".");
    }
  }

  /// The value for key, or None; marks the key as known.
  py::object get(const char* key) {
    known_.insert(key);
    if (!d_ || !d_.contains(key)) return py::none();
    return d_[key];
  }
  bool has(const char* key) { return !get(key).is_none(); }

  void number(const char* key, double* out) {
    const py::object v = get(key);
    if (!v.is_none()) *out = to_double(v, key);
  }
  void number(const char* key, std::optional<double>* out) {
    const py::object v = get(key);
    if (!v.is_none()) *out = to_double(v, key);
  }
  /// An int (or an integer-like object such as numpy.int64), never a bool.
  py::object as_int(const py::object& v, const char* key) const {
    if (py::isinstance<py::bool_>(v) || py::isinstance<py::float_>(v) || !py::hasattr(v, "__index__"))
      throw Error(name(key) + " must be an integer, got " + type_name(v) + ".");
    return py::module_::import("operator").attr("index")(v);
  }
  template <class Int>
  void integer(const char* key, Int* out, long long lo, long long hi) {
    py::object v = get(key);
    if (v.is_none()) return;
    v = as_int(v, key);
    long long x;
    try {
      x = v.cast<long long>();
    } catch (const py::cast_error&) {
      throw Error(name(key) + " is out of range.");
    }
    if (x < lo || x > hi)
      throw Error(name(key) + " must be between " + std::to_string(lo) + " and " + std::to_string(hi) + ", got " +
                  std::to_string(x) + ".");
    *out = static_cast<Int>(x);
  }
  void seed(const char* key, std::uint64_t* out) {
    py::object v = get(key);
    if (v.is_none()) return;
    v = as_int(v, key);
    if (v.cast<py::int_>() < py::int_(0)) throw Error(name(key) + " must not be negative.");
    try {
      *out = v.cast<std::uint64_t>();
    } catch (const py::cast_error&) {
      throw Error(name(key) + " must fit in 64 bits.");
    }
  }
  void boolean(const char* key, bool* out) {
    const py::object v = get(key);
    if (v.is_none()) return;
    const bool numpy_bool = py::hasattr(v, "dtype") && py::str(v.attr("dtype").attr("kind")).cast<std::string>() == "b" &&
                            py::hasattr(v, "ndim") && v.attr("ndim").cast<int>() == 0;
    if (!py::isinstance<py::bool_>(v) && !numpy_bool)
      throw Error(name(key) + " must be true or false, got " + type_name(v) + ".");
    *out = v.attr("__bool__")().cast<bool>();
  }
  void string(const char* key, std::string* out) {
    const py::object v = get(key);
    if (v.is_none()) return;
    if (!py::isinstance<py::str>(v)) throw Error(name(key) + " must be a string, got " + type_name(v) + ".");
    *out = v.cast<std::string>();
  }
  Vec3 vec3_of(const py::handle& v, const std::string& key) {
    const std::vector<double> x = numbers(v, key);
    if (x.size() != 3) throw Error(key + " must have 3 numbers, got " + std::to_string(x.size()) + ".");
    return Vec3(x[0], x[1], x[2]);
  }
  void vec3(const char* key, Vec3* out) {
    const py::object v = get(key);
    if (!v.is_none()) *out = vec3_of(v, name(key));
  }
  void vec3(const char* key, std::optional<Vec3>* out) {
    const py::object v = get(key);
    if (!v.is_none()) *out = vec3_of(v, name(key));
  }
  /// Quaternion, scalar last (x, y, z, w).
  void quat(const char* key, Quat* out) {
    const py::object v = get(key);
    if (v.is_none()) return;
    const std::vector<double> x = numbers(v, name(key));
    if (x.size() != 4) throw Error(name(key) + " must be a quaternion (x, y, z, w), got " + std::to_string(x.size()) + " numbers.");
    const Quat q(x[3], x[0], x[1], x[2]);
    if (!(q.norm() > 1e-9)) throw Error(name(key) + " must not be the zero quaternion.");
    *out = q.normalized();
  }

  void occlusions(const char* key, std::vector<Occlusion>* out) {
    const py::object v = get(key);
    if (v.is_none()) return;
    if (!py::isinstance<py::sequence>(v) || py::isinstance<py::str>(v))
      throw Error(name(key) + " must be a list of {t0, t1, markers, cameras} dicts.");
    out->clear();
    std::size_t i = 0;
    for (auto item : v.cast<py::sequence>()) {
      DictReader r(item, name(key) + "[" + std::to_string(i++) + "]");
      Occlusion o;
      if (!r.has("t0") || !r.has("t1")) throw Error(r.where_ + ": needs t0 and t1 (seconds since the start).");
      r.number("t0", &o.t0);
      r.number("t1", &o.t1);
      o.markers = r.mask("markers");
      o.cameras = r.mask("cameras");
      r.finish();
      out->push_back(o);
    }
  }

  /// None or "all": every bit; an int: a bit mask; a list: indices.
  std::uint32_t mask(const char* key) {
    const py::object v = get(key);
    if (v.is_none()) return 0xFFFFFFFFu;
    if (py::isinstance<py::str>(v)) {
      if (v.cast<std::string>() == "all") return 0xFFFFFFFFu;
      throw Error(name(key) + " must be \"all\", a bit mask or a list of indices.");
    }
    if (py::isinstance<py::bool_>(v)) throw Error(name(key) + " must be a bit mask or a list of indices, not a bool.");
    if (py::isinstance<py::int_>(v)) {
      const long long m = v.cast<long long>();
      if (m < 0 || m > 0xFFFFFFFFll) throw Error(name(key) + " must be a 32-bit mask.");
      return static_cast<std::uint32_t>(m);
    }
    if (!py::isinstance<py::sequence>(v)) throw Error(name(key) + " must be \"all\", a bit mask or a list of indices.");
    std::uint32_t m = 0;
    for (auto idx : v.cast<py::sequence>()) {
      if (py::isinstance<py::bool_>(idx) || !py::isinstance<py::int_>(idx))
        throw Error(name(key) + " must list integer indices.");
      const long long k = idx.cast<long long>();
      if (k < 0 || k > 31) throw Error(name(key) + ": index " + std::to_string(k) + " is outside 0..31.");
      m |= 1u << k;
    }
    return m;
  }

  DictReader sub(const char* key) { return DictReader(get(key), name(key)); }

  /// Rejects the keys nobody asked for.
  void finish() const {
    if (!d_) return;
    for (auto item : d_) {
      const std::string k = item.first.cast<std::string>();
      if (!known_.count(k)) {
        std::string list;
        for (const std::string& s : known_) list += (list.empty() ? "" : ", ") + s;
        throw Error(where_ + ": unknown key '" + k + "' (known keys: " + list + ").");
      }
    }
  }

  std::string name(const char* key) const { return where_ + "." + key; }

 private:
  static std::string type_name(const py::handle& h) { return py::str(py::type::handle_of(h).attr("__name__")); }
  double to_double(const py::handle& v, const char* key) const {
    if (py::isinstance<py::bool_>(v) || !(py::isinstance<py::float_>(v) || py::isinstance<py::int_>(v))) {
      // numpy scalars
      if (py::hasattr(v, "__float__") && !py::isinstance<py::str>(v) && !py::isinstance<py::bool_>(v) &&
          !py::isinstance<py::sequence>(v))
        return v.attr("__float__")().cast<double>();
      throw Error(name(key) + " must be a number, got " + type_name(v) + ".");
    }
    return v.cast<double>();
  }
  std::vector<double> numbers(const py::handle& v, const std::string& key) const {
    if (py::isinstance<py::str>(v)) throw Error(key + " must be a list of numbers.");
    std::vector<double> out;
    try {
      const py::array_t<double, py::array::c_style | py::array::forcecast> a = py::array_t<double>::ensure(v);
      if (!a || a.ndim() != 1) throw Error(key + " must be a flat list of numbers.");
      for (py::ssize_t i = 0; i < a.size(); ++i) out.push_back(a.at(i));
    } catch (const py::error_already_set&) {
      throw Error(key + " must be a list of numbers.");
    }
    for (double x : out)
      if (!std::isfinite(x)) throw Error(key + " must hold finite numbers.");
    return out;
  }

  std::string where_;
  py::dict d_;
  std::set<std::string> known_;
};

Rig rig_from_py(const py::object& v, const std::string& where) {
  if (py::isinstance<py::str>(v)) return Rig::from_string(v.cast<std::string>(), where);
  if (py::isinstance<py::dict>(v)) {
    const std::string text = py::module_::import("json").attr("dumps")(v).cast<std::string>();
    return Rig::from_string(text, where);
  }
  throw Error(where + " must be the rig file's JSON text or a dict.");
}

ScenarioConfig config_from_dict(const py::handle& obj) {
  ScenarioConfig c;
  DictReader r(obj, "config");
  std::string kind = "rail";
  r.string("kind", &kind);
  c.kind = parse_scenario_kind(kind);
  r.number("duration", &c.duration);
  r.seed("seed", &c.seed);
  r.number("imu_rate", &c.imu_rate);
  r.number("camera_rate", &c.camera_rate);
  r.number("camera_phase", &c.camera_phase);
  r.number("readout_delay", &c.readout_delay);
  r.number("gyro_noise", &c.gyro_noise);
  r.number("accel_noise", &c.accel_noise);
  r.number("gyro_bias_walk", &c.gyro_bias_walk);
  r.number("accel_bias_walk", &c.accel_bias_walk);
  r.number("pixel_noise", &c.pixel_noise);
  r.vec3("accel_bias", &c.accel_bias);
  r.vec3("gyro_bias", &c.gyro_bias);
  r.occlusions("occlusions", &c.occlusions);
  r.number("spurious_rate", &c.spurious_rate);
  r.integer("slots", &c.slots, 1, static_cast<long long>(kMaxBlobs));
  r.number("resolver_rate", &c.resolver_rate);
  r.boolean("gravity_in_rig", &c.gravity_in_rig);
  r.vec3("gravity", &c.gravity);
  r.boolean("boot_banner", &c.boot_banner);
  r.integer("t0_us", &c.t0_us, 0, 0xFFFFFFFFll);
  r.integer("imu_count_limit", &c.imu_count_limit, 1, 32767);
  r.number("device_reset_at", &c.device_reset_at);
  r.number("reset_gap", &c.reset_gap);
  r.integer("reset_t0_us", &c.reset_t0_us, 0, 0xFFFFFFFFll);
  r.boolean("reset_banner", &c.reset_banner);
  r.number("clock_jump_at", &c.clock_jump_at);
  r.number("clock_jump_by", &c.clock_jump_by);
  r.number("saturate_from", &c.saturate_from);
  r.number("saturate_duration", &c.saturate_duration);
  r.number("blackout_from", &c.blackout_from);
  r.number("blackout_duration", &c.blackout_duration);
  r.number("camera_stamp_offset", &c.camera_stamp_offset);
  r.vec3("rig_marker_offset", &c.rig_marker_offset);
  if (r.has("rig")) c.rig = rig_from_py(r.get("rig"), "config.rig");
  {
    DictReader s = r.sub("static");
    s.vec3("p", &c.static_pose.p);
    s.quat("q", &c.static_pose.q);
    s.finish();
  }
  {
    DictReader s = r.sub("rail");
    RailParams& p = c.rail;
    s.vec3("origin", &p.origin);
    s.vec3("direction", &p.direction);
    s.quat("attitude", &p.attitude);
    s.number("half_length", &p.half_length);
    s.number("min_stroke", &p.min_stroke);
    s.number("min_speed", &p.min_speed);
    s.number("max_speed", &p.max_speed);
    s.number("max_accel", &p.max_accel);
    s.number("min_pause", &p.min_pause);
    s.number("max_pause", &p.max_pause);
    s.number("rest_start", &p.rest_start);
    s.number("wobble_position", &p.wobble_position);
    s.number("wobble_angle", &p.wobble_angle);
    s.number("wobble_f_lo", &p.wobble_f_lo);
    s.number("wobble_f_hi", &p.wobble_f_hi);
    s.finish();
  }
  {
    DictReader s = r.sub("sinusoid");
    SinusoidParams& p = c.sinusoid;
    s.vec3("center", &p.center);
    s.quat("attitude", &p.attitude);
    s.vec3("axis", &p.axis);
    s.number("frequency", &p.frequency);
    s.number("amplitude", &p.amplitude);
    s.vec3("rotation_axis", &p.rotation_axis);
    s.number("rotation_frequency", &p.rotation_frequency);
    s.number("rotation_amplitude", &p.rotation_amplitude);
    s.number("phase", &p.phase);
    s.number("rest_start", &p.rest_start);
    s.number("ramp", &p.ramp);
    s.finish();
  }
  {
    DictReader s = r.sub("handheld");
    HandheldParams& p = c.handheld;
    s.vec3("center", &p.center);
    s.quat("attitude", &p.attitude);
    s.number("position_amplitude", &p.position_amplitude);
    s.number("angle_amplitude", &p.angle_amplitude);
    s.number("f_lo", &p.f_lo);
    s.number("f_hi", &p.f_hi);
    s.integer("components", &p.components, 0, 64);
    s.number("exponent", &p.exponent);
    s.number("rest_start", &p.rest_start);
    s.number("ramp", &p.ramp);
    s.finish();
  }
  r.finish();
  return c;
}

BroadConfig broad_config_from_dict(const py::handle& obj) {
  BroadConfig c;
  DictReader r(obj, "config");
  r.string("name", &c.name);
  r.seed("seed", &c.seed);
  r.number("camera_rate", &c.camera_rate);
  r.number("camera_phase", &c.camera_phase);
  r.number("readout_delay", &c.readout_delay);
  r.number("pixel_noise", &c.pixel_noise);
  r.integer("slots", &c.slots, 1, static_cast<long long>(kMaxBlobs));
  r.number("spurious_rate", &c.spurious_rate);
  r.occlusions("occlusions", &c.occlusions);
  r.boolean("boot_banner", &c.boot_banner);
  r.integer("t0_us", &c.t0_us, 0, 0xFFFFFFFFll);
  r.number("gyro_scale", &c.imu.gyro_scale);
  r.number("accel_scale", &c.imu.accel_scale);
  r.number("gyro_noise", &c.imu.gyro_noise);
  r.number("accel_noise", &c.imu.accel_noise);
  r.number("gyro_bias_walk", &c.imu.gyro_bias_walk);
  r.number("accel_bias_walk", &c.imu.accel_bias_walk);
  r.number("baseline_ratio", &c.baseline_ratio);
  r.number("margin", &c.margin);
  r.number("min_distance", &c.min_distance);
  r.number("gravity", &c.gravity);
  {
    const py::object m = r.get("markers");
    if (!m.is_none()) {
      if (!py::isinstance<py::sequence>(m) || py::isinstance<py::str>(m))
        throw Error("config.markers must be a list of [x, y, z].");
      std::size_t i = 0;
      for (auto row : m.cast<py::sequence>())
        c.markers.push_back(r.vec3_of(row, "config.markers[" + std::to_string(i++) + "]"));
    }
  }
  r.finish();
  if (!(c.imu.gyro_scale > 0.0) || !(c.imu.accel_scale > 0.0)) throw Error("config: the IMU scales must be positive.");
  if (c.imu.gyro_noise < 0.0 || c.imu.accel_noise < 0.0 || c.imu.gyro_bias_walk < 0.0 || c.imu.accel_bias_walk < 0.0)
    throw Error("config: IMU noise figures must not be negative.");
  return c;
}

// --- C++ → numpy ----------------------------------------------------------------

py::array_t<double> vec_array(const std::vector<double>& v) {
  py::array_t<double> a(static_cast<py::ssize_t>(v.size()));
  if (!v.empty()) std::memcpy(a.mutable_data(), v.data(), v.size() * sizeof(double));
  return a;
}

template <class F>
py::array_t<double> rows(std::size_t n, int cols, F&& fill) {
  py::array_t<double> a({static_cast<py::ssize_t>(n), static_cast<py::ssize_t>(cols)});
  auto m = a.mutable_unchecked<2>();
  for (std::size_t i = 0; i < n; ++i) fill(i, &m(static_cast<py::ssize_t>(i), 0));
  return a;
}

py::array_t<double> vec3_rows(const std::vector<Vec3>& v) {
  return rows(v.size(), 3, [&](std::size_t i, double* r) {
    for (int k = 0; k < 3; ++k) r[k] = v[i][k];
  });
}

/// Scalar last (x, y, z, w), as TUM files and scipy.
py::array_t<double> quat_rows(const std::vector<Quat>& v) {
  return rows(v.size(), 4, [&](std::size_t i, double* r) {
    for (int k = 0; k < 4; ++k) r[k] = v[i].coeffs()[k];
  });
}

template <class T, class F>
py::array_t<T> int_array(std::size_t n, F&& get) {
  py::array_t<T> a(static_cast<py::ssize_t>(n));
  T* p = a.mutable_data();
  for (std::size_t i = 0; i < n; ++i) p[i] = get(i);
  return a;
}

py::array_t<double> vec3_np(const Vec3& v) { return vec3_rows({v}).attr("reshape")(3).cast<py::array_t<double>>(); }

py::dict output_to_dict(const ScenarioOutput& o) {
  py::dict d;
  d["stream"] = py::bytes(reinterpret_cast<const char*>(o.stream.data()), o.stream.size());
  d["rig"] = o.rig.to_json().dump(2);
  d["banner"] = o.banner;
  d["t_start"] = o.t_start;
  d["t"] = vec_array(o.t);
  d["p"] = vec3_rows(o.p);
  d["v"] = vec3_rows(o.v);
  d["q"] = quat_rows(o.q);
  d["accel_bias"] = vec3_rows(o.accel_bias);
  d["gyro_bias"] = vec3_rows(o.gyro_bias);
  std::vector<double> ct(o.imu_clean.size());
  std::vector<Vec3> cg(o.imu_clean.size()), ca(o.imu_clean.size());
  for (std::size_t i = 0; i < o.imu_clean.size(); ++i) {
    ct[i] = o.imu_clean[i].t;
    cg[i] = o.imu_clean[i].gyro;
    ca[i] = o.imu_clean[i].accel;
  }
  d["imu_clean_t"] = vec_array(ct);
  d["imu_clean_gyro"] = vec3_rows(cg);
  d["imu_clean_accel"] = vec3_rows(ca);
  d["camera_t"] = vec_array(o.camera_t);
  d["camera_p"] = vec3_rows(o.camera_p);
  d["camera_q"] = quat_rows(o.camera_q);
  const auto& ob = o.observations;
  d["obs_frame"] = int_array<std::int32_t>(ob.size(), [&](std::size_t i) { return ob[i].frame; });
  d["obs_marker"] = int_array<std::int32_t>(ob.size(), [&](std::size_t i) { return ob[i].marker; });
  d["obs_camera"] = int_array<std::int32_t>(ob.size(), [&](std::size_t i) { return ob[i].camera; });
  d["obs_slot"] = int_array<std::int32_t>(ob.size(), [&](std::size_t i) { return ob[i].slot; });
  d["obs_px_true"] = rows(ob.size(), 2, [&](std::size_t i, double* r) {
    r[0] = ob[i].px_true.x();
    r[1] = ob[i].px_true.y();
  });
  d["obs_px"] = rows(ob.size(), 2, [&](std::size_t i, double* r) {
    r[0] = ob[i].px_meas.x();
    r[1] = ob[i].px_meas.y();
  });
  d["resolver_t"] = vec_array(o.resolver_t);
  d["resolver_um"] = int_array<std::int32_t>(o.resolver_um.size(), [&](std::size_t i) { return o.resolver_um[i]; });
  d["rail_origin"] = vec3_np(o.rail_origin);
  d["rail_direction"] = vec3_np(o.rail_direction);
  d["gravity"] = vec3_np(o.gravity);
  d["R_C_W"] = rows(3, 3, [&](std::size_t i, double* r) {
    for (int k = 0; k < 3; ++k) r[k] = o.R_C_W(static_cast<Eigen::Index>(i), k);
  });
  d["t_C_W"] = vec3_np(o.t_C_W);
  d["saturated_samples"] = o.saturated_samples;
  d["t_device"] = vec_array(o.t_device);
  d["device_epoch"] = int_array<std::uint8_t>(o.device_epoch.size(), [&](std::size_t i) { return o.device_epoch[i]; });
  d["imu_sent"] = int_array<bool>(o.imu_sent.size(), [&](std::size_t i) { return o.imu_sent[i] != 0; });
  d["imu_saturated"] = int_array<bool>(o.imu_saturated.size(), [&](std::size_t i) { return o.imu_saturated[i] != 0; });
  d["camera_t_device"] = vec_array(o.camera_t_device);
  d["camera_epoch"] = int_array<std::uint8_t>(o.camera_epoch.size(), [&](std::size_t i) { return o.camera_epoch[i]; });
  d["camera_sent"] = int_array<bool>(o.camera_sent.size(), [&](std::size_t i) { return o.camera_sent[i] != 0; });
  d["reset_index"] = o.reset_index;
  d["camera_reset_index"] = o.camera_reset_index;
  d["clock_jump_index"] = o.clock_jump_index;
  d["t_reset"] = o.t_reset;
  d["t_boot"] = o.t_boot;
  return d;
}

std::vector<Vec3> vec3_list(const py::handle& obj, const char* name, std::size_t n_expect) {
  py::array_t<double, py::array::c_style | py::array::forcecast> a;
  try {
    a = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(obj);
  } catch (const py::error_already_set&) {
  }
  if (!a || a.ndim() != 2 || a.shape(1) != 3) throw Error(std::string("broad_to_stream: ") + name + " must be an (n, 3) array.");
  if (n_expect != 0 && static_cast<std::size_t>(a.shape(0)) != n_expect)
    throw Error(std::string("broad_to_stream: ") + name + " has " + std::to_string(a.shape(0)) + " rows, expected " +
                std::to_string(n_expect) + ".");
  std::vector<Vec3> v(static_cast<std::size_t>(a.shape(0)));
  auto m = a.unchecked<2>();
  for (py::ssize_t i = 0; i < a.shape(0); ++i) v[static_cast<std::size_t>(i)] = Vec3(m(i, 0), m(i, 1), m(i, 2));
  return v;
}

}  // namespace

void wrap_sim(py::module_& m) {
  m.def(
      "simulate",
      [](const py::object& config) {
        const ScenarioConfig c = config_from_dict(config);
        ScenarioOutput out;
        {
          py::gil_scoped_release release;
          out = run_scenario(c);
        }
        return output_to_dict(out);
      },
      py::arg("config") = py::dict(),
      R"doc(Simulate a scenario (sim/scenario.hpp) and return a dict:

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
         double rate, const py::object& config, const py::object& t, const py::object& movement) {
        BroadInput in;
        in.rate = rate;
        in.gyro = vec3_list(gyro, "gyro", 0);
        const std::size_t n = in.gyro.size();
        in.acc = vec3_list(acc, "acc", n);
        in.opt_pos = vec3_list(opt_pos, "opt_pos", n);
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
        const BroadConfig cfg = broad_config_from_dict(config);
        ScenarioOutput out;
        {
          py::gil_scoped_release release;
          out = broad_to_stream(in, cfg);
        }
        return output_to_dict(out);
      },
      py::arg("gyro"), py::arg("acc"), py::arg("opt_pos"), py::arg("opt_quat"), py::arg("rate"),
      py::arg("config") = py::dict(), py::arg("t") = py::none(), py::arg("movement") = py::none(),
      R"doc(Turn a BROAD trial into a stream (sim/broad.hpp); returns the same dict as simulate().

gyro (n,3) rad/s and acc (n,3) m/s² in the IMU body frame, opt_pos (n,3) ENU metres (NaN
rows: lost), opt_quat (n,4) body→ENU **scalar last (x, y, z, w)**, rate in Hz; optional t
(n,) seconds and movement (n,) bools (the rest before the movement gives the bias
estimates). config keys: name, seed, camera_rate, camera_phase, readout_delay,
pixel_noise, slots, spurious_rate, occlusions, boot_banner, t0_us, gyro_scale,
accel_scale, gyro_noise, accel_noise, gyro_bias_walk, accel_bias_walk, markers,
baseline_ratio, margin, min_distance, gravity.)doc");

  m.def(
      "encode_frame",
      [](int type, long long seq, long long t_us, const py::object& payload) {
        if (type < 0 || type > 255) throw py::value_error("encode_frame: type must be 0..255, got " + std::to_string(type) + ".");
        if (seq < 0 || seq > 0xFFFF) throw py::value_error("encode_frame: seq must be 0..65535, got " + std::to_string(seq) + ".");
        if (t_us < 0 || t_us > 0xFFFFFFFFll)
          throw py::value_error("encode_frame: t_us must be 0..2^32-1, got " + std::to_string(t_us) + ".");
        const ByteView v = byte_view(payload, "encode_frame: the payload");
        if (v.size > kMaxPayload)
          throw py::value_error("encode_frame: a payload of " + std::to_string(v.size) +
                                " bytes does not fit one frame (at most 255).");
        std::array<std::uint8_t, kMaxFrameSize> buf;
        const std::size_t n = encode_frame(static_cast<std::uint8_t>(type), static_cast<std::uint16_t>(seq),
                                           static_cast<std::uint32_t>(t_us), v.data, v.size, buf.data());
        return py::bytes(reinterpret_cast<const char*>(buf.data()), n);
      },
      py::arg("type"), py::arg("seq"), py::arg("t_us"), py::arg("payload"),
      "One wire-protocol frame (io/wire_encoder.hpp, the firmware's encoder): sync, type, length, seq, t_us, "
      "payload, CRC-16/CCITT-FALSE. Used by the device emulator.");

  m.def(
      "sim_default_rig", [](double imu_rate, double camera_rate) { return default_rig(imu_rate, camera_rate).to_json().dump(2); },
      py::arg("imu_rate") = 250.0, py::arg("camera_rate") = 25.0,
      "The simulator's default rig (two Wiimote-like cameras, ADIS16355) as rig-file JSON text.");
}

}  // namespace oitrack::py_bind
