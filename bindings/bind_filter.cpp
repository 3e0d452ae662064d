// oitrack._core: the estimator side — offline replay of a wire stream through
// the tracker (one call, no Python per sample), the tracker's options.
#include <cstring>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include <pybind11/native_enum.h>

#include "bindings.hpp"
#include "byte_view.hpp"
#include "oitrack/filter/pose_status.hpp"
#include "oitrack/filter/replay.hpp"
#include "oitrack/filter/tracker.hpp"

namespace oitrack::py_bind {

namespace {

/// A numpy array that takes over a std::vector (no copy).
template <class T>
py::array_t<T> adopt(std::vector<T>&& v, std::vector<py::ssize_t> shape) {
  auto* holder = new std::vector<T>(std::move(v));
  py::capsule owner(holder, [](void* p) { delete static_cast<std::vector<T>*>(p); });
  std::vector<py::ssize_t> strides(shape.size());
  py::ssize_t s = sizeof(T);
  for (std::size_t k = shape.size(); k-- > 0;) {
    strides[k] = s;
    s *= shape[k];
  }
  return py::array_t<T>(shape, strides, holder->data(), owner);
}

using Setter = std::function<void(TrackerOptions&, const py::handle&)>;

template <class M>
Setter number(M TrackerOptions::*field) {
  return [field](TrackerOptions& o, const py::handle& v) {
    if (!py::isinstance<py::int_>(v) && !py::isinstance<py::float_>(v))
      throw Error("must be a number, got " + std::string(py::str(py::type::of(v).attr("__name__"))));
    if constexpr (std::is_same_v<M, int>) {
      o.*field = v.cast<int>();
    } else {
      const double x = v.cast<double>();
      if (!std::isfinite(x)) throw Error("must be finite");
      o.*field = x;
    }
  };
}

Setter flag(bool TrackerOptions::*field) {
  return [field](TrackerOptions& o, const py::handle& v) {
    // True/False, or 1/0 (the command lines pass numbers).
    if (py::isinstance<py::bool_>(v)) {
      o.*field = v.cast<bool>();
      return;
    }
    if (py::isinstance<py::int_>(v) || py::isinstance<py::float_>(v)) {
      const double x = v.cast<double>();
      if (x == 0.0 || x == 1.0) {
        o.*field = x == 1.0;
        return;
      }
    }
    throw Error("must be True or False (1 or 0), got " + std::string(py::str(v)));
  };
}

const std::map<std::string, Setter>& option_setters() {
  static const std::map<std::string, Setter> m = {
      {"history_s", number(&TrackerOptions::history_s)},
      {"max_imu_rate_hz", number(&TrackerOptions::max_imu_rate_hz)},
      {"max_camera_rate_hz", number(&TrackerOptions::max_camera_rate_hz)},
      {"gate_chi2", number(&TrackerOptions::gate_chi2)},
      {"ambiguity_margin", number(&TrackerOptions::ambiguity_margin)},
      {"batch_prob", number(&TrackerOptions::batch_prob)},
      {"coast_after_s", number(&TrackerOptions::coast_after_s)},
      {"lost_after_s", number(&TrackerOptions::lost_after_s)},
      {"coast_limit_s", number(&TrackerOptions::coast_limit_s)},
      {"ok_sigma_p", number(&TrackerOptions::ok_sigma_p)},
      {"ok_sigma_deg", number(&TrackerOptions::ok_sigma_deg)},
      {"max_imu_gap_s", number(&TrackerOptions::max_imu_gap_s)},
      {"max_track_sigma", number(&TrackerOptions::max_track_sigma)},
      {"max_nis_failures", number(&TrackerOptions::max_nis_failures)},
      {"diverge_sigma_p", number(&TrackerOptions::diverge_sigma_p)},
      {"diverge_sigma_v", number(&TrackerOptions::diverge_sigma_v)},
      {"rest_duration_s", number(&TrackerOptions::rest_duration_s)},
      {"rest_gyro_std", number(&TrackerOptions::rest_gyro_std)},
      {"rest_accel_std", number(&TrackerOptions::rest_accel_std)},
      {"init_sigma_v", number(&TrackerOptions::init_sigma_v)},
      {"init_sigma_ba", number(&TrackerOptions::init_sigma_ba)},
      {"init_sigma_bw", number(&TrackerOptions::init_sigma_bw)},
      {"pixel_noise", number(&TrackerOptions::pixel_noise)},
      {"accel_noise", number(&TrackerOptions::accel_noise)},
      {"gyro_noise", number(&TrackerOptions::gyro_noise)},
      {"accel_bias_walk", number(&TrackerOptions::accel_bias_walk)},
      {"gyro_bias_walk", number(&TrackerOptions::gyro_bias_walk)},
      {"calib_time_offset", flag(&TrackerOptions::calib_time_offset)},
      {"calib_imu_position", flag(&TrackerOptions::calib_imu_position)},
      {"pose_in_marker_frame", flag(&TrackerOptions::pose_in_marker_frame)},
      {"shock_jerk", number(&TrackerOptions::shock_jerk)},
      {"calib_sigma_time_offset", number(&TrackerOptions::calib_sigma_time_offset)},
      {"calib_sigma_imu_position", number(&TrackerOptions::calib_sigma_imu_position)},
  };
  return m;
}

TrackerOptions options_from(const std::string& filter, const py::dict& d) {
  TrackerOptions o;
  o.kind = parse_estimator_kind(filter);
  for (const auto& kv : d) {
    const std::string key = py::str(kv.first);
    if (key == "filter" || key == "kind") {
      o.kind = parse_estimator_kind(py::str(kv.second));
      continue;
    }
    const auto& setters = option_setters();
    const auto it = setters.find(key);
    if (it == setters.end()) {
      std::string known;
      for (const auto& s : setters) known += (known.empty() ? "" : ", ") + s.first;
      throw Error("unknown tracker option '" + key + "' (known: " + known + ").");
    }
    try {
      it->second(o, kv.second);
    } catch (const py::cast_error&) {
      throw Error("tracker option '" + key + "' has the wrong type.");
    } catch (const Error& e) {
      throw Error("tracker option '" + key + "' " + e.what() + ".");
    }
  }
  return o;
}

py::dict options_to_dict(const TrackerOptions& o) {
  py::dict d;
  d["filter"] = to_string(o.kind);
  d["history_s"] = o.history_s;
  d["max_imu_rate_hz"] = o.max_imu_rate_hz;
  d["max_camera_rate_hz"] = o.max_camera_rate_hz;
  d["gate_chi2"] = o.gate_chi2;
  d["ambiguity_margin"] = o.ambiguity_margin;
  d["batch_prob"] = o.batch_prob;
  d["coast_after_s"] = o.coast_after_s;
  d["lost_after_s"] = o.lost_after_s;
  d["coast_limit_s"] = o.coast_limit_s;
  d["ok_sigma_p"] = o.ok_sigma_p;
  d["ok_sigma_deg"] = o.ok_sigma_deg;
  d["max_imu_gap_s"] = o.max_imu_gap_s;
  d["max_track_sigma"] = o.max_track_sigma;
  d["max_nis_failures"] = o.max_nis_failures;
  d["diverge_sigma_p"] = o.diverge_sigma_p;
  d["diverge_sigma_v"] = o.diverge_sigma_v;
  d["rest_duration_s"] = o.rest_duration_s;
  d["rest_gyro_std"] = o.rest_gyro_std;
  d["rest_accel_std"] = o.rest_accel_std;
  d["init_sigma_v"] = o.init_sigma_v;
  d["init_sigma_ba"] = o.init_sigma_ba;
  d["init_sigma_bw"] = o.init_sigma_bw;
  d["pixel_noise"] = o.pixel_noise;
  d["calib_time_offset"] = o.calib_time_offset;
  d["calib_imu_position"] = o.calib_imu_position;
  d["pose_in_marker_frame"] = o.pose_in_marker_frame;
  d["shock_jerk"] = o.shock_jerk;
  d["calib_sigma_time_offset"] = o.calib_sigma_time_offset;
  d["calib_sigma_imu_position"] = o.calib_sigma_imu_position;
  d["accel_noise"] = o.accel_noise;
  d["gyro_noise"] = o.gyro_noise;
  d["accel_bias_walk"] = o.accel_bias_walk;
  d["gyro_bias_walk"] = o.gyro_bias_walk;
  return d;
}

py::dict decoder_stats(const DecoderStats& s) {
  auto counts = [](const FrameCounts& c) {
    py::dict d;
    d["imu"] = c.imu;
    d["camera"] = c.camera;
    d["resolver"] = c.resolver;
    d["text"] = c.text;
    d["unknown"] = c.unknown;
    return d;
  };
  py::dict d;
  d["bytes"] = s.bytes;
  d["frames"] = counts(s.frames_by_type);
  d["crc_errors"] = s.crc_errors;
  d["malformed"] = s.malformed;
  d["lost"] = s.lost;
  d["lost_by_type"] = counts(s.lost_by_type);
  d["late_dropped"] = s.late_dropped;
  d["wraps"] = s.wraps;
  d["garbage_bytes"] = s.garbage_bytes;
  d["truncated"] = s.truncated;
  d["device_resets"] = s.device_resets;
  d["summary"] = s.summary();
  return d;
}

py::dict tracker_stats(const TrackerStats& s) {
  py::dict d;
  d["imu"] = s.imu;
  d["camera"] = s.camera;
  d["resolver"] = s.resolver;
  d["text"] = s.text;
  d["imu_out_of_order"] = s.imu_out_of_order;
  d["imu_invalid"] = s.imu_invalid;
  d["poses"] = s.poses;
  d["corrections"] = s.corrections;
  d["observations_used"] = s.observations_used;
  d["blobs_rejected"] = s.blobs_rejected;
  d["ambiguous"] = s.ambiguous;
  d["nis_removed"] = s.nis_removed;
  d["batches_rejected"] = s.batches_rejected;
  d["camera_late"] = s.camera_late;
  d["camera_too_old"] = s.camera_too_old;
  d["camera_pending"] = s.camera_pending;
  d["camera_overflow"] = s.camera_overflow;
  d["camera_no_markers"] = s.camera_no_markers;
  d["camera_reapplied"] = s.camera_reapplied;
  d["identifications"] = s.identifications;
  d["init_attempts"] = s.init_attempts;
  d["reinitialisations"] = s.reinitialisations;
  d["reacquisitions"] = s.reacquisitions;
  d["divergences"] = s.divergences;
  d["imu_shocks"] = s.imu_shocks;
  d["coasting_samples"] = s.coasting_samples;
  d["lost_samples"] = s.lost_samples;
  d["rewinds"] = s.rewinds;
  d["repropagated_samples"] = s.repropagated_samples;
  d["init_time"] = s.init_time;
  d["gravity_estimated"] = s.gravity_estimated;
  d["gravity"] = std::vector<double>{s.gravity.x(), s.gravity.y(), s.gravity.z()};
  d["calib_time_offset"] = s.calib_time_offset;
  d["calib_imu_position"] = s.calib_imu_position;
  d["pose_in_marker_frame"] = s.pose_in_marker_frame;
  d["rig_time_offset"] = s.rig_time_offset;
  d["calibration"] = std::vector<double>(s.calib.data(), s.calib.data() + kCalDim);
  d["calibration_sigma"] = std::vector<double>(s.calib_sigma.data(), s.calib_sigma.data() + kCalDim);
  d["mean_nis_per_dof"] = s.nis_dof > 0 ? s.nis_sum / static_cast<double>(s.nis_dof) : std::nan("");
  d["summary"] = s.summary();
  return d;
}

/// status_reason's bits as a type, for a Python enum.IntFlag.
enum class StatusReason : std::uint32_t {
  Coasting = status_reason::kCoasting,
  CoastLimit = status_reason::kCoastLimit,
  Saturated = status_reason::kSaturated,
  Diverged = status_reason::kDiverged,
  ClockJump = status_reason::kClockJump,
  DeviceReset = status_reason::kDeviceReset,
  Ambiguous = status_reason::kAmbiguous,
  Initialising = status_reason::kInitialising,
  Lost = status_reason::kLost,
  Inconsistent = status_reason::kInconsistent,
  Shock = status_reason::kShock,
};

/// The replay's columns as typed attributes (numpy arrays, one row per pose).
struct ReplayColumns {
  py::array_t<double> t, p, q, v, accel_bias, gyro_bias, w_body, accel, cov_diag;
  py::array_t<std::uint32_t> flags;
  py::array_t<std::uint8_t> status;    // PoseStatus values
  py::array_t<std::uint32_t> reasons;  // StatusReason bits
  py::array_t<double> calibration, calibration_sigma;  // (n, 4) or (0, 4) when off
  py::array_t<double> resolver_t;
  py::array_t<std::int32_t> resolver_um;
  py::object associations = py::none();  // dict of arrays, or None
  py::object final_state = py::none();   // dict, or None
  py::dict stats;
};

}  // namespace

void wrap_filter(py::module_& m) {
  py::native_enum<PoseStatus>(m, "PoseStatus", "enum.IntEnum",
                              "Pose status (tracker-cli.md, Pose status): whether a consumer may trust a pose.")
      .value("OK", PoseStatus::Ok, "verified by a recent consistent camera frame, IMU in range")
      .value("COASTING", PoseStatus::Coasting, "IMU only since the last accepted camera frame, within the limit")
      .value("INVALID", PoseStatus::Invalid, "not to be trusted (the reasons say why)")
      .finalize();
  py::native_enum<StatusReason>(m, "StatusReason", "enum.IntFlag",
                                "Why a pose is not OK: the bits of the reasons column (filter/pose_status.hpp).")
      .value("COASTING", StatusReason::Coasting)
      .value("COAST_LIMIT", StatusReason::CoastLimit)
      .value("SATURATED", StatusReason::Saturated)
      .value("DIVERGED", StatusReason::Diverged)
      .value("CLOCK_JUMP", StatusReason::ClockJump)
      .value("DEVICE_RESET", StatusReason::DeviceReset)
      .value("AMBIGUOUS", StatusReason::Ambiguous)
      .value("INITIALISING", StatusReason::Initialising)
      .value("LOST", StatusReason::Lost)
      .value("INCONSISTENT", StatusReason::Inconsistent)
      .value("SHOCK", StatusReason::Shock)
      .finalize();

  py::class_<ReplayColumns>(m, "ReplayColumns",
                            "The result of replay(): numpy arrays with one row per pose, the final state and stats.")
      .def_readonly("t", &ReplayColumns::t)
      .def_readonly("p", &ReplayColumns::p)
      .def_readonly("q", &ReplayColumns::q)
      .def_readonly("v", &ReplayColumns::v)
      .def_readonly("accel_bias", &ReplayColumns::accel_bias)
      .def_readonly("gyro_bias", &ReplayColumns::gyro_bias)
      .def_readonly("w_body", &ReplayColumns::w_body)
      .def_readonly("accel", &ReplayColumns::accel)
      .def_readonly("cov_diag", &ReplayColumns::cov_diag)
      .def_readonly("flags", &ReplayColumns::flags)
      .def_readonly("status", &ReplayColumns::status, "(n,) uint8, PoseStatus values")
      .def_readonly("reasons", &ReplayColumns::reasons, "(n,) uint32, StatusReason bits")
      .def_readonly("calibration", &ReplayColumns::calibration,
                    "(n, 4) online calibration [time offset s, marker offset x y z m] per pose; (0, 4) when off")
      .def_readonly("calibration_sigma", &ReplayColumns::calibration_sigma, "(n, 4) their standard deviations")
      .def_readonly("resolver_t", &ReplayColumns::resolver_t)
      .def_readonly("resolver_um", &ReplayColumns::resolver_um)
      .def_readonly("associations", &ReplayColumns::associations)
      .def_readonly("final", &ReplayColumns::final_state)
      .def_readonly("stats", &ReplayColumns::stats);

  m.attr("FLAG_COASTING") = kCoasting;
  m.attr("FLAG_JUST_INITIALISED") = kJustInitialised;
  m.attr("FLAG_REINITIALISED") = kReinitialised;
  m.attr("FLAG_LOST") = kLost;
  m.attr("FLAG_CORRECTED") = kCorrected;
  m.attr("FLAG_LATE_CORRECTION") = kLateCorrection;
  m.attr("FLAG_DIVERGED") = kDiverged;
  m.attr("FLAG_BATCH_REJECTED") = kBatchRejected;

  m.def(
      "tracker_defaults", []() { return options_to_dict(TrackerOptions{}); },
      "The tracker's default options (TrackerOptions) as a dict; 0 means 'from the rig' where documented.");

  m.def(
      "replay",
      [](const std::string& rig_json, const py::object& data, const std::string& filter, const py::dict& options,
         bool record_associations) {
        const Rig rig = Rig::from_string(rig_json, "rig");
        const TrackerOptions opt = options_from(filter, options);
        const ByteView stream = byte_view(data, "replay: the stream");
        const std::uint8_t* bytes = stream.data;
        const std::size_t nbytes = stream.size;
        ReplayOptions ro;
        ro.record_associations = record_associations;
        ReplayResult r;
        {
          py::gil_scoped_release release;
          r = replay(rig, bytes, nbytes, opt, ro);
        }
        const auto n = static_cast<py::ssize_t>(r.n);
        ReplayColumns out;
        out.t = adopt(std::move(r.t), {n});
        out.p = adopt(std::move(r.p), {n, 3});
        out.q = adopt(std::move(r.q), {n, 4});
        out.v = adopt(std::move(r.v), {n, 3});
        out.accel_bias = adopt(std::move(r.ba), {n, 3});
        out.gyro_bias = adopt(std::move(r.bw), {n, 3});
        out.w_body = adopt(std::move(r.w_body), {n, 3});
        out.accel = adopt(std::move(r.a), {n, 3});
        out.cov_diag = adopt(std::move(r.P_diag), {n, 15});
        out.flags = adopt(std::move(r.flags), {n});
        out.status = adopt(std::move(r.status), {n});
        out.reasons = adopt(std::move(r.reasons), {n});
        const auto nc = static_cast<py::ssize_t>(r.calib.size() / kCalDim);
        out.calibration = adopt(std::move(r.calib), {nc, kCalDim});
        out.calibration_sigma = adopt(std::move(r.calib_sigma), {nc, kCalDim});
        const auto nr = static_cast<py::ssize_t>(r.resolver_t.size());
        out.resolver_t = adopt(std::move(r.resolver_t), {nr});
        out.resolver_um = adopt(std::move(r.resolver_um), {nr});
        if (record_associations) {
          const auto na = static_cast<py::ssize_t>(r.associations.size());
          std::vector<double> at(r.associations.size()), apx(2 * r.associations.size());
          std::vector<std::int32_t> am(r.associations.size()), ac(r.associations.size()), as(r.associations.size());
          for (std::size_t k = 0; k < r.associations.size(); ++k) {
            const AssociationRecord& a = r.associations[k];
            at[k] = a.t;
            am[k] = a.marker;
            ac[k] = a.camera;
            as[k] = a.source;
            apx[2 * k] = a.px.x();
            apx[2 * k + 1] = a.px.y();
          }
          py::dict ad;
          ad["t"] = adopt(std::move(at), {na});
          ad["marker"] = adopt(std::move(am), {na});
          ad["camera"] = adopt(std::move(ac), {na});
          ad["px"] = adopt(std::move(apx), {na, 2});
          ad["source"] = adopt(std::move(as), {na});
          out.associations = ad;
        }
        if (r.initialised) {
          const NavState& x = r.final_state;
          py::dict fin;
          fin["t"] = r.final_t;
          fin["p"] = std::vector<double>{x.p.x(), x.p.y(), x.p.z()};
          fin["q"] = std::vector<double>{x.q.x(), x.q.y(), x.q.z(), x.q.w()};
          fin["v"] = std::vector<double>{x.v.x(), x.v.y(), x.v.z()};
          fin["accel_bias"] = std::vector<double>{x.ba.x(), x.ba.y(), x.ba.z()};
          fin["gyro_bias"] = std::vector<double>{x.bw.x(), x.bw.y(), x.bw.z()};
          fin["cov_diag"] = std::vector<double>(r.final_P_diag.data(), r.final_P_diag.data() + 15);
          out.final_state = fin;
        }
        py::dict stats;
        stats["decoder"] = decoder_stats(r.decoder);
        stats["tracker"] = tracker_stats(r.tracker);
        stats["filter"] = to_string(r.kind);
        stats["gravity"] = std::vector<double>{r.gravity.x(), r.gravity.y(), r.gravity.z()};
        out.stats = stats;
        return out;
      },
      py::arg("rig_json"), py::arg("data"), py::arg("filter") = "riekf", py::arg("options") = py::dict(),
      py::arg("record_associations") = false,
      R"doc(Replay a wire-protocol stream (bytes-like) through the tracker.

rig_json: the rig file's JSON text. filter: riekf, mekf, indirect or optical.
options: TrackerOptions by name (see tracker_defaults()). Returns a
ReplayColumns whose attributes are numpy arrays, one row per IMU sample after initialisation (exactly the poses
oitrack-rt prints): t, p (n,3), q (n,4, x y z w, w >= 0), v, accel_bias, gyro_bias,
w_body, accel (n,3), cov_diag (n,15), flags (n,), status (n,) uint8 PoseStatus,
reasons (n,) uint32 StatusReason bits; resolver_t, resolver_um; with
record_associations the (marker, camera, px) pairs used in corrections; final:
the estimator after the last frame (late frames folded in) or None; and stats
(decoder, tracker). The GIL is released while it runs.)doc");
}

}  // namespace oitrack::py_bind
