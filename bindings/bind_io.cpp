// Python access to the wire protocol and TUM files: offline decoding of
// recordings into numpy arrays, a streaming decoder, the frame encoder, the
// CRC, the decoder statistics (typed records, fields.hpp) and TUM read/write.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

#include "bindings.hpp"
#include "oitrack/io/crc16.hpp"
#include "oitrack/io/frame_scan.hpp"
#include "oitrack/io/tum.hpp"
#include "oitrack/io/wire_decoder.hpp"
#include "oitrack/io/wire_encoder.hpp"
#include "byte_view.hpp"
#include "columns.hpp"
#include "fields.hpp"
#include "numpy_convert.hpp"

namespace oitrack::py_bind {
namespace {

std::string path_arg(const py::object& path) {
  return py::module_::import("os").attr("fspath")(path).cast<std::string>();
}

void bind_decoder_stats(py::module_& m) {
  Fields<FrameCounts>(m, "FrameCounts", "Frames by type (io/wire_decoder.hpp FrameCounts), read-only.",
                      Policy::keys("FrameCounts"))
      .readonly("imu", &FrameCounts::imu, "")
      .readonly("camera", &FrameCounts::camera, "")
      .readonly("resolver", &FrameCounts::resolver, "")
      .readonly("text", &FrameCounts::text, "")
      .readonly("unknown", &FrameCounts::unknown, "all types a v1 reader does not know")
      .computed("total", [](const FrameCounts& c) { return c.total(); }, "all of them")
      .finish();
  // A new DecoderStats counter is one line here.
  using S = DecoderStats;
  Fields<S>(m, "DecoderStats", "The wire decoder's counters (io/wire_decoder.hpp DecoderStats), read-only.",
            Policy::keys("DecoderStats"))
      .readonly("bytes", &S::bytes, "bytes fed")
      .readonly<RecordCodec<FrameCounts>>("frames_by_type", &S::frames_by_type, "frames emitted, by type")
      .readonly("crc_errors", &S::crc_errors, "")
      .readonly("malformed", &S::malformed, "CRC fine, length wrong for the type")
      .readonly("lost", &S::lost, "sequence gaps: frames that never arrived intact")
      .readonly<RecordCodec<FrameCounts>>("lost_by_type", &S::lost_by_type, "")
      .readonly("late_dropped", &S::late_dropped, "frames more than 100 ms late: dropped")
      .readonly("time_outliers", &S::time_outliers, "frames stamped far ahead that their type did not follow: dropped")
      .readonly("wraps", &S::wraps, "device clock wrap-arounds seen")
      .readonly("garbage_bytes", &S::garbage_bytes, "skipped while searching for sync")
      .readonly("truncated", &S::truncated, "partial frame at the end of the input")
      .readonly("device_resets", &S::device_resets, "device resets recognised")
      .computed("summary", [](const S& s) { return s.summary(); }, "one line for a log")
      .alias<RecordCodec<FrameCounts>>("frames", &S::frames_by_type, "frames_by_type")
      .finish();
}

/// decode()'s result: the frames of a recording as columns, by type.
struct DecodedStream {
  py::array_t<double> imu_t;
  py::array_t<std::uint16_t> imu_seq;
  py::array_t<std::int16_t> imu_gyro, imu_accel;  // (n, 3) raw counts
  py::array_t<double> camera_t;
  py::array_t<std::uint16_t> camera_seq;
  py::array_t<double> camera_blobs;  // (f, cameras, slots, 3): x, y px and size; NaN for an empty slot
  py::array_t<double> resolver_t;
  py::array_t<std::uint16_t> resolver_seq;
  py::array_t<std::int32_t> resolver_um;
  std::vector<std::tuple<double, std::string>> text;  // (t, text) of the TEXT frames
  DecoderStats stats;
};

DecodedStream decode(const py::object& data, int n_cameras) {
  if (n_cameras < 1 || static_cast<std::size_t>(n_cameras) > kMaxBlobs)
    throw py::value_error("n_cameras must be between 1 and " + std::to_string(kMaxBlobs) + ", not " +
                          std::to_string(n_cameras) + ".");
  const ByteView in = byte_view(data, "data");

  std::vector<double> imu_t, cam_t, res_t;
  std::vector<std::uint16_t> imu_seq, cam_seq, res_seq;
  std::vector<std::int16_t> gyro, accel;
  std::vector<std::int32_t> res_um;
  std::vector<std::uint8_t> cam_slots;
  std::vector<RawBlob> blobs;  // cameras × slots per frame, concatenated
  std::vector<std::pair<double, std::string>> texts;
  std::size_t max_slots = 0;
  DecoderStats stats;
  {
    // Pure C++ from here on: let other Python threads run on long recordings.
    py::gil_scoped_release nogil;
    Decoder dec(n_cameras);
    auto on_frame = [&](const Frame& f) {
      switch (f.type) {
        case FrameType::Imu:
          imu_t.push_back(f.t);
          imu_seq.push_back(f.seq);
          gyro.insert(gyro.end(), f.imu.gyro.begin(), f.imu.gyro.end());
          accel.insert(accel.end(), f.imu.accel.begin(), f.imu.accel.end());
          break;
        case FrameType::Camera: {
          cam_t.push_back(f.t);
          cam_seq.push_back(f.seq);
          cam_slots.push_back(f.camera.slots);
          max_slots = std::max<std::size_t>(max_slots, f.camera.slots);
          const std::size_t n = static_cast<std::size_t>(f.camera.cameras) * f.camera.slots;
          blobs.insert(blobs.end(), f.camera.blobs.begin(), f.camera.blobs.begin() + static_cast<std::ptrdiff_t>(n));
          break;
        }
        case FrameType::Resolver:
          res_t.push_back(f.t);
          res_seq.push_back(f.seq);
          res_um.push_back(f.resolver_um);
          break;
        case FrameType::Text: texts.emplace_back(f.t, std::string(f.text.bytes.data(), f.text.length)); break;
      }
    };
    dec.feed(in.data, in.size, on_frame);
    dec.finish(on_frame);
    stats = dec.stats();
  }

  const auto ni = static_cast<py::ssize_t>(imu_t.size());
  const auto nc = static_cast<py::ssize_t>(cam_t.size());
  const auto nr = static_cast<py::ssize_t>(res_t.size());
  DecodedStream out;
  out.imu_t = to_array(imu_t, {ni});
  out.imu_seq = to_array(imu_seq, {ni});
  out.imu_gyro = to_array(gyro, {ni, 3});
  out.imu_accel = to_array(accel, {ni, 3});
  out.camera_t = to_array(cam_t, {nc});
  out.camera_seq = to_array(cam_seq, {nc});

  // Frames may differ in slot count; pad to the widest with NaN, the same
  // marker an empty slot gets.
  const auto ns = static_cast<py::ssize_t>(max_slots);
  py::array_t<double> cam({nc, static_cast<py::ssize_t>(n_cameras), ns, py::ssize_t{3}});
  {
    double* p = cam.mutable_data();
    const std::size_t total = static_cast<std::size_t>(nc) * static_cast<std::size_t>(n_cameras) * max_slots * 3;
    std::fill(p, p + total, std::numeric_limits<double>::quiet_NaN());
    std::size_t k = 0;
    for (std::size_t i = 0; i < cam_slots.size(); ++i)
      for (int c = 0; c < n_cameras; ++c)
        for (std::size_t s = 0; s < cam_slots[i]; ++s, ++k) {
          const RawBlob& b = blobs[k];
          if (b.empty()) continue;
          double* q = p + ((i * static_cast<std::size_t>(n_cameras) + static_cast<std::size_t>(c)) * max_slots + s) * 3;
          q[0] = b.x_px();
          q[1] = b.y_px();
          q[2] = b.size;
        }
  }
  out.camera_blobs = cam;
  out.resolver_t = to_array(res_t, {nr});
  out.resolver_seq = to_array(res_seq, {nr});
  out.resolver_um = to_array(res_um, {nr});

  for (const auto& [t, s] : texts) {
    // Firmware text is not guaranteed to be valid UTF-8.
    PyObject* u = PyUnicode_DecodeUTF8(s.data(), static_cast<Py_ssize_t>(s.size()), "replace");
    if (u == nullptr) throw py::error_already_set();
    out.text.emplace_back(t, py::reinterpret_steal<py::str>(u).cast<std::string>());
  }
  out.stats = stats;
  return out;
}

py::tuple read_tum_py(const py::object& path) {
  const std::vector<TumPose> poses = read_tum(path_arg(path));
  const std::size_t n = poses.size();
  return py::make_tuple(array_of<double>(n, [&](std::size_t i) { return poses[i].t; }),
                        rows(n, 3, [&](std::size_t i, double* r) {
                          for (int k = 0; k < 3; ++k) r[k] = poses[i].p[k];
                        }),
                        rows(n, 4, [&](std::size_t i, double* r) {
                          for (int k = 0; k < 4; ++k) r[k] = poses[i].q.coeffs()[k];  // x y z w
                        }));
}

/// The poses as TUM rows (t, p, q), each checked first so a bad one never
/// leaves half an output; row(i, &t, &p, &q) fills pose i.
struct TumRows {
  DArray t, p, q;
  py::ssize_t n = 0;
  TumRows(const py::object& t_obj, const py::object& p_obj, const py::object& q_obj)
      : t(numbers_array(t_obj, "t")), p(numbers_array(p_obj, "p")), q(numbers_array(q_obj, "q")) {
    if (t.ndim() != 1) throw py::value_error("t must be a 1-D array of times in seconds.");
    n = t.shape(0);
    if (p.ndim() != 2 || p.shape(0) != n || p.shape(1) != 3)
      throw py::value_error("p must have shape (" + std::to_string(n) + ", 3) to match t.");
    if (q.ndim() != 2 || q.shape(0) != n || q.shape(1) != 4)
      throw py::value_error("q must have shape (" + std::to_string(n) + ", 4), scalar last, to match t.");
    char buf[TumWriter::kLineCap];
    for (py::ssize_t i = 0; i < n; ++i)
      if (line(i, buf) < 0)
        throw py::value_error("Pose " + std::to_string(i) +
                              " cannot be written: a value is not finite, out of range, or its quaternion is zero.");
  }
  void row(py::ssize_t i, double* t_i, Vec3* p_i, Quat* q_i) const {
    const auto tt = t.unchecked<1>();
    const auto pp = p.unchecked<2>();
    const auto qq = q.unchecked<2>();
    *t_i = tt(i);
    *p_i = Vec3(pp(i, 0), pp(i, 1), pp(i, 2));
    *q_i = Quat(qq(i, 3), qq(i, 0), qq(i, 1), qq(i, 2));
  }
  int line(py::ssize_t i, char* buf) const {
    double ti;
    Vec3 pi;
    Quat qi;
    row(i, &ti, &pi, &qi);
    return format_tum_line(buf, TumWriter::kLineCap, ti, pi, qi);
  }
};

void write_tum_py(const py::object& path, const py::object& t_obj, const py::object& p_obj, const py::object& q_obj,
                  const std::string& comment) {
  const TumRows rows(t_obj, p_obj, q_obj);
  TumWriter w(path_arg(path), false, comment);
  for (py::ssize_t i = 0; i < rows.n; ++i) {
    double ti;
    Vec3 pi;
    Quat qi;
    rows.row(i, &ti, &pi, &qi);
    w.write(ti, pi, qi);
  }
  w.close();
}

std::string format_tum_py(const py::object& t_obj, const py::object& p_obj, const py::object& q_obj) {
  const TumRows rows(t_obj, p_obj, q_obj);
  std::string out;
  out.reserve(static_cast<std::size_t>(rows.n) * 100);
  char buf[TumWriter::kLineCap];
  for (py::ssize_t i = 0; i < rows.n; ++i) out.append(buf, static_cast<std::size_t>(rows.line(i, buf)));
  return out;
}

}  // namespace

void wrap_io(py::module_& m) {
  bind_decoder_stats(m);

  py::class_<Decoder>(m, "StreamDecoder",
                      "The wire decoder (io/wire_decoder.hpp) fed in pieces of any size, e.g. from a serial port: "
                      "the same resynchronisation, CRC, length, sequence and lateness rules as decode() and oitrack-rt.")
      .def(py::init<int>(), py::arg("n_cameras") = 2, "n_cameras: the rig's (it fixes a CAMERA payload's layout).")
      .def(
          "feed",
          [](Decoder& d, const py::object& data) {
            const ByteView v = byte_view(data, "data");
            std::uint64_t frames = 0;
            d.feed(v.data, v.size, [&](const Frame&) { ++frames; });
            return frames;
          },
          py::arg("data"), "Feed bytes; returns the number of frames they completed.")
      .def(
          "finish",
          [](Decoder& d) {
            std::uint64_t frames = 0;
            d.finish([&](const Frame&) { ++frames; });
            return frames;
          },
          "End of input: frames behind a partial one are still counted; returns their number.")
      .def_property_readonly("stats", [](const Decoder& d) { return d.stats(); }, "a copy of the counters")
      .def_property_readonly("n_cameras", &Decoder::n_cameras);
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
      "scan_frames",
      [](const py::object& data) {
        const ByteView v = byte_view(data, "scan_frames: data");
        std::vector<std::tuple<std::size_t, std::size_t, int, int, std::uint32_t>> spans;
        scan_frames(v.data, v.size, [&](const FrameSpan& f) { spans.emplace_back(f.start, f.end, f.type, f.seq, f.t_us); });
        return spans;
      },
      py::arg("data"),
      "The CRC-valid frames of a whole byte stream, in order, whatever their type or payload (io/frame_scan.hpp, "
      "the decoder's framing): a list of (start, end, type, seq, t_us), data[start:end] being the frame.");
  using D = DecodedStream;
  Columns<D>(m, "DecodedStream", "decode()'s result: the frames of a recording as numpy columns, by type.")
      .col("imu_t", &D::imu_t, "(n,) s")
      .col("imu_seq", &D::imu_seq, "(n,) uint16")
      .col("imu_gyro", &D::imu_gyro, "(n, 3) int16 counts")
      .col("imu_accel", &D::imu_accel, "(n, 3) int16 counts")
      .col("camera_t", &D::camera_t, "(m,) s")
      .col("camera_seq", &D::camera_seq, "(m,) uint16")
      .col("camera_blobs", &D::camera_blobs,
           "(m, cameras, slots, 3) float64: x_px, y_px, size; NaN for an empty slot (frames padded to the widest)")
      .col("resolver_t", &D::resolver_t, "(r,) s")
      .col("resolver_seq", &D::resolver_seq, "(r,) uint16")
      .col("resolver_um", &D::resolver_um, "(r,) int32 µm")
      .col("text", &D::text, "the TEXT frames: a list of (t, text)")
      .col("stats", &D::stats, "the decoder's counters")
      .finish();
  m.def("decode", &decode, py::arg("data"), py::arg("n_cameras"),
        "Decode a wire-protocol byte stream (wire-protocol.md) for a rig with n_cameras cameras into a "
        "DecodedStream.");
  m.def(
      "crc16",
      [](const py::object& data, long crc) {
        if (crc < 0 || crc > 0xFFFF) throw py::value_error("crc must be between 0 and 0xFFFF.");
        const ByteView v = byte_view(data, "data");
        return crc16_ccitt(v.data, v.size, static_cast<std::uint16_t>(crc));
      },
      py::arg("data"), py::arg("crc") = 0xFFFF,
      "CRC-16/CCITT-FALSE of data; pass a previous result as crc to continue. crc16(b'123456789') == 0x29B1.");
  m.def("read_tum", &read_tum_py, py::arg("path"),
        "Read a TUM trajectory file. Returns (t (n,), p (n, 3), q (n, 4) unit quaternions, scalar last). "
        "Raises OSError naming the file and line on a malformed line.");
  m.def("write_tum", &write_tum_py, py::arg("path"), py::arg("t"), py::arg("p"), py::arg("q"),
        py::arg("comment") = "",
        "Write a TUM trajectory file: t (n,) s, p (n, 3) m, q (n, 4) scalar last (normalised, written with "
        "qw >= 0). comment goes into the '#' header.");
  m.def("format_tum", &format_tum_py, py::arg("t"), py::arg("p"), py::arg("q"),
        "The TUM lines (no header) write_tum and oitrack-rt write for these poses, as one string.");
}

}  // namespace oitrack::py_bind
