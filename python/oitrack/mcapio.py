"""MCAP recordings (ROS 2 profile) that ROS 2 tools, Foxglove and the mcap library read.

:func:`write_mcap` turns a wire-protocol recording and its rig into one MCAP
file; every channel is ROS 2 CDR with its message definition embedded:

| topic | type | one message per |
|---|---|---|
| ``/oitrack/raw`` | ``oitrack_msgs/msg/RawChunk`` | wire frame, with the bytes before it (damage, garbage): the concatenated ``data`` is the recording byte for byte |
| ``/oitrack/imu`` | ``sensor_msgs/msg/Imu`` | IMU frame: rad/s and m/s² (counts × the rig's scales), frame ``imu`` |
| ``/oitrack/blobs`` | ``oitrack_msgs/msg/Blobs`` | CAMERA frame: each reported blob's camera, x, y (px) and size |
| ``/oitrack/pose`` | ``geometry_msgs/msg/PoseWithCovarianceStamped`` | pose of the replay: the IMU body in camera 0's frame ``camera0`` |
| ``/oitrack/pose_status`` | ``oitrack_msgs/msg/PoseStatus`` | pose: OK / COASTING / INVALID, reasons, flags |

Times: ``header.stamp`` and the log time are the device clock (s → ns) as
the tracker unwraps it, so the poses' stamps are the TUM times; the raw
chunks' log time is the newest device time seen so far (never decreasing,
so reading in log-time order keeps the byte order). The rig file is the
attachment ``rig.json`` (its bytes unchanged), and a metadata record
``oitrack`` names the filter. The pose covariance (x, y, z, rotation about
x, y, z of camera 0's frame) comes from the diagonal of the filter's error
covariance (:func:`pose_covariance`: each estimator's attitude error turned
into a rotation about C's axes), position-attitude cross terms 0; the IMU
covariances are the rig's noise densities squared × its rate (one sample's
variance), ``orientation_covariance[0] = -1`` (no orientation).
"""
from __future__ import annotations

import json
import os
import struct
from dataclasses import dataclass
from typing import IO, Any, Iterator

import numpy as np

from oitrack import _core
from oitrack._extras import require

__all__ = ["MAGIC", "TOPICS", "MSGDEFS", "RawChunk", "split_raw", "write_mcap", "read_raw", "read_rig",
           "is_mcap", "require_mcap", "pose_covariance"]

#: The first bytes of every MCAP file.
MAGIC = b"\x89MCAP0\r\n"

TOPICS = {"raw": "/oitrack/raw", "imu": "/oitrack/imu", "blobs": "/oitrack/blobs", "pose": "/oitrack/pose",
          "status": "/oitrack/pose_status"}
RIG_ATTACHMENT = "rig.json"
POSE_FRAME = "camera0"
IMU_FRAME = "imu"

_SEP = "\n" + "=" * 80 + "\n"
_TIME = "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec"
_HEADER = "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id"
_QUAT = "MSG: geometry_msgs/Quaternion\nfloat64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1"
_VEC3 = "MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z"
_POINT = "MSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z"

#: ROS 2 message definitions (as ros2 bag embeds them: the type, then its dependencies).
MSGDEFS: dict[str, str] = {
    "oitrack_msgs/msg/RawChunk": _SEP.join([
        "# Bytes of the wire-protocol stream (wire-protocol.md), in order: one frame and what preceded it.\n"
        "builtin_interfaces/Time stamp\nuint8[] data", _TIME]),
    "sensor_msgs/msg/Imu": _SEP.join([
        "std_msgs/Header header\ngeometry_msgs/Quaternion orientation\nfloat64[9] orientation_covariance\n"
        "geometry_msgs/Vector3 angular_velocity\nfloat64[9] angular_velocity_covariance\n"
        "geometry_msgs/Vector3 linear_acceleration\nfloat64[9] linear_acceleration_covariance",
        _HEADER, _TIME, _QUAT, _VEC3]),
    "oitrack_msgs/msg/Blobs": _SEP.join([
        "# The blobs of one CAMERA frame (unlabeled; pixels, OpenCV's convention), one entry per reported blob.\n"
        "builtin_interfaces/Time stamp\nuint8[] camera\nfloat64[] x\nfloat64[] y\nuint8[] size", _TIME]),
    "geometry_msgs/msg/PoseWithCovarianceStamped": _SEP.join([
        "std_msgs/Header header\ngeometry_msgs/PoseWithCovariance pose", _HEADER, _TIME,
        "MSG: geometry_msgs/PoseWithCovariance\ngeometry_msgs/Pose pose\nfloat64[36] covariance",
        "MSG: geometry_msgs/Pose\ngeometry_msgs/Point position\ngeometry_msgs/Quaternion orientation",
        _POINT, _QUAT]),
    "oitrack_msgs/msg/PoseStatus": _SEP.join([
        "# tracker-cli.md's pose status of the pose with the same stamp.\n"
        "uint8 OK=0\nuint8 COASTING=1\nuint8 INVALID=2\n"
        "builtin_interfaces/Time stamp\nuint8 status\nstring name\nuint32 reasons\nuint32 flags", _TIME]),
}
_TYPES = {"raw": "oitrack_msgs/msg/RawChunk", "imu": "sensor_msgs/msg/Imu", "blobs": "oitrack_msgs/msg/Blobs",
          "pose": "geometry_msgs/msg/PoseWithCovarianceStamped", "status": "oitrack_msgs/msg/PoseStatus"}


def require_mcap() -> tuple[Any, Any]:
    """The mcap reader and mcap_ros2 writer modules, or MissingExtra naming the ``mcap`` extra."""
    what = "MCAP recordings"
    return require("mcap.reader", "mcap", what), require("mcap_ros2.writer", "mcap", what)


@dataclass(frozen=True)
class RawChunk:
    """Bytes [start, end) of a stream: one wire frame and the undecodable bytes before it."""

    start: int
    end: int
    t_ns: int  # the newest device time so far (ns), never decreasing; 0 before the first frame


def split_raw(data: bytes | memoryview) -> Iterator[RawChunk]:
    """Split a stream at its frames (the one scanner, emulate.scan_frames: sync,
    length, the C++ CRC), each chunk stamped with the newest device time so far."""
    from oitrack.emulate import scan_frames

    buf = bytes(data)
    chunk = newest = wraps = 0
    last_us: int | None = None
    for f in scan_frames(buf):
        if last_us is not None and f.t_us + (1 << 31) < last_us:
            wraps += 1
        last_us = f.t_us
        newest = max(newest, (f.t_us + (wraps << 32)) * 1000)
        yield RawChunk(chunk, f.end, newest)
        chunk = f.end
    if chunk < len(buf):
        yield RawChunk(chunk, len(buf), newest)


def _stamp(t_ns: int) -> dict[str, int]:
    return {"sec": int(t_ns // 1_000_000_000), "nanosec": int(t_ns % 1_000_000_000)}


def _ns(t: float) -> int:
    return max(0, int(round(float(t) * 1e9)))


def write_mcap(out: str | os.PathLike[str] | IO[bytes], stream: bytes, rig_text: str | None = None, *,
               filter: str = "riekf", options: dict[str, float] | None = None) -> dict[str, int]:  # noqa: A002
    """Write the MCAP of a recording: the raw channel always; with the rig, also IMU, blobs,
    the replay's poses and status, and the rig attachment. Returns the message count per topic."""
    _, ros2w = require_mcap()
    counts = dict.fromkeys(TOPICS, 0)
    rig: dict[str, Any] | None = json.loads(rig_text) if rig_text is not None else None
    traj = decoded = None
    if rig_text is not None:
        from oitrack.offline import replay, tracker_options

        _core.rig_validate(rig_text, "rig")
        assert rig is not None
        traj = replay(rig_text, stream, filter, options=tracker_options(None, None, **(options or {})))
        decoded = _core.decode(stream, len(rig["cameras"]))
    f: IO[bytes]
    own = not hasattr(out, "write")
    f = open(out, "wb") if own else out  # type: ignore[arg-type,assignment]
    try:
        w = ros2w.Writer(f)
        schemas = {k: w.register_msgdef(_TYPES[k], MSGDEFS[_TYPES[k]]) for k in (TOPICS if rig else ("raw",))}
        for seq, c in enumerate(split_raw(stream)):
            w.write_message(TOPICS["raw"], schemas["raw"], {"stamp": _stamp(c.t_ns), "data": stream[c.start:c.end]},
                            log_time=c.t_ns, publish_time=c.t_ns, sequence=seq)
            counts["raw"] += 1
        if rig is not None and traj is not None and decoded is not None:
            _write_decoded(w, schemas, rig, decoded, counts)
            _write_poses(w, schemas, traj, counts)
            data = rig_text.encode("utf-8") if rig_text is not None else b""
            t0 = _ns(traj.t[0]) if len(traj) else 0
            w.add_attachment(create_time=0, log_time=t0, name=RIG_ATTACHMENT, media_type="application/json", data=data)
            from oitrack import __version__

            w.add_metadata("oitrack", {"format": "oitrack-mcap/1", "filter": filter, "version": str(__version__),
                                       "raw_topic": TOPICS["raw"]})
        w.finish()
    finally:
        if own:
            f.close()
    return counts


def _write_decoded(w: Any, schemas: dict[str, Any], rig: dict[str, Any], d: _core.DecodedStream,
                   counts: dict[str, int]) -> None:
    imu = rig["imu"]
    gs, as_ = float(imu["gyro_scale"]), float(imu["accel_scale"])
    rate = float(imu["rate_hz"])
    gvar, avar = float(imu["gyro_noise"]) ** 2 * rate, float(imu["accel_noise"]) ** 2 * rate
    gcov = [gvar, 0.0, 0.0, 0.0, gvar, 0.0, 0.0, 0.0, gvar]
    acov = [avar, 0.0, 0.0, 0.0, avar, 0.0, 0.0, 0.0, avar]
    no_orientation = [-1.0] + [0.0] * 8
    gyro = np.asarray(d.imu_gyro, dtype=np.float64) * gs
    acc = np.asarray(d.imu_accel, dtype=np.float64) * as_
    for i, t in enumerate(np.asarray(d.imu_t).tolist()):
        ns = _ns(t)
        g, a = gyro[i].tolist(), acc[i].tolist()
        w.write_message(TOPICS["imu"], schemas["imu"], {
            "header": {"stamp": _stamp(ns), "frame_id": IMU_FRAME},
            "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}, "orientation_covariance": no_orientation,
            "angular_velocity": {"x": g[0], "y": g[1], "z": g[2]}, "angular_velocity_covariance": gcov,
            "linear_acceleration": {"x": a[0], "y": a[1], "z": a[2]}, "linear_acceleration_covariance": acov,
        }, log_time=ns, publish_time=ns, sequence=i)
        counts["imu"] += 1
    blobs = np.asarray(d.camera_blobs, dtype=np.float64)
    for i, t in enumerate(np.asarray(d.camera_t).tolist()):
        ns = _ns(t)
        cam, slot = np.nonzero(np.isfinite(blobs[i, :, :, 0]))
        b = blobs[i, cam, slot]
        w.write_message(TOPICS["blobs"], schemas["blobs"], {
            "stamp": _stamp(ns), "camera": bytes(cam.astype(np.uint8).tolist()), "x": b[:, 0].tolist(),
            "y": b[:, 1].tolist(), "size": bytes(np.nan_to_num(b[:, 2]).astype(np.uint8).tolist()),
        }, log_time=ns, publish_time=ns, sequence=i)
        counts["blobs"] += 1


def pose_covariance(traj: Any) -> np.ndarray:
    """(n, 6, 6) ROS pose covariances (x, y, z, then rotation about camera 0's x, y, z axes, rad²)
    from a Trajectory's covariance diagonal, in each estimator's error definition:
    riekf and indirect keep δ, half the rotation vector in C (variance × 4); optical φ, the
    rotation vector in C; mekf θ, the rotation vector in the body frame (turned into C:
    R diag(σ²) Rᵀ). Position errors are p̂ − p for all; the cross terms are not in the diagonal (0)."""
    n = len(traj)
    cov = np.zeros((n, 6, 6))
    idx = np.arange(3)
    cov[:, idx, idx] = traj.cov_diag[:, 0:3]
    att = traj.cov_diag[:, 6:9]
    if traj.filter in ("riekf", "indirect"):
        cov[:, idx + 3, idx + 3] = 4.0 * att
    elif traj.filter == "mekf":
        from scipy.spatial.transform import Rotation

        R = Rotation.from_quat(traj.q).as_matrix() if n else np.zeros((0, 3, 3))
        cov[:, 3:, 3:] = np.einsum("nij,nj,nkj->nik", R, att, R)
    else:
        cov[:, idx + 3, idx + 3] = att
    return cov


def _write_poses(w: Any, schemas: dict[str, Any], traj: Any, counts: dict[str, int]) -> None:
    from oitrack.offline import PoseStatus

    names = {int(s): s.name for s in PoseStatus}
    cov = pose_covariance(traj)
    for i in range(len(traj)):
        ns = _ns(traj.t[i])
        p, q = traj.p[i].tolist(), traj.q[i].tolist()
        w.write_message(TOPICS["pose"], schemas["pose"], {
            "header": {"stamp": _stamp(ns), "frame_id": POSE_FRAME},
            "pose": {"pose": {"position": {"x": p[0], "y": p[1], "z": p[2]},
                              "orientation": {"x": q[0], "y": q[1], "z": q[2], "w": q[3]}},
                     "covariance": cov[i].reshape(-1).tolist()},
        }, log_time=ns, publish_time=ns, sequence=i)
        s = int(traj.status[i])
        w.write_message(TOPICS["status"], schemas["status"], {
            "stamp": _stamp(ns), "status": s, "name": names[s], "reasons": int(traj.reasons[i]),
            "flags": int(traj.flags[i]),
        }, log_time=ns, publish_time=ns, sequence=i)
        counts["pose"] += 1
        counts["status"] += 1


def is_mcap(source: Any) -> bool:
    """Whether a path or bytes-like object starts with the MCAP magic."""
    if isinstance(source, (bytes, bytearray, memoryview)):
        return bytes(source[: len(MAGIC)]) == MAGIC
    if isinstance(source, (str, os.PathLike)):
        try:
            with open(source, "rb") as f:
                return f.read(len(MAGIC)) == MAGIC
        except OSError:
            return False
    return False


def _read_errors() -> tuple[type[BaseException], ...]:
    from mcap.exceptions import McapError

    return (McapError, struct.error, EOFError, ValueError, KeyError, IndexError, UnicodeDecodeError, OSError)


def _open(source: str | os.PathLike[str] | bytes) -> IO[bytes]:
    import io

    if isinstance(source, (bytes, bytearray, memoryview)):
        return io.BytesIO(bytes(source))
    return open(source, "rb")


def read_raw(source: str | os.PathLike[str] | bytes) -> bytes:
    """The wire-protocol stream of an MCAP file: its ``/oitrack/raw`` chunks concatenated in sequence order."""
    reader_mod, _ = require_mcap()
    from mcap_ros2.decoder import DecoderFactory

    _READ_ERRORS = _read_errors()
    where = "the MCAP input" if isinstance(source, (bytes, bytearray, memoryview)) else str(source)
    with _open(source) as f:
        try:
            reader = reader_mod.make_reader(f, decoder_factories=[DecoderFactory()])
            parts = [(m.sequence, i, bytes(msg.data)) for i, (_, _, m, msg) in enumerate(
                reader.iter_decoded_messages(topics=[TOPICS["raw"]], log_time_order=False))]
        except _READ_ERRORS as exc:
            raise ValueError(f"{where}: cannot read the MCAP file ({type(exc).__name__}: {exc})") from None
    if not parts:
        raise ValueError(f"{where}: the MCAP file has no {TOPICS['raw']} channel (not written by oitrack?)")
    parts.sort(key=lambda x: (x[0], x[1]))
    return b"".join(p for _, _, p in parts)


def read_rig(source: str | os.PathLike[str] | bytes) -> str | None:
    """The text of the ``rig.json`` attachment of an MCAP file, or None."""
    reader_mod, _ = require_mcap()
    _READ_ERRORS = _read_errors()
    with _open(source) as f:
        try:
            for a in reader_mod.make_reader(f).iter_attachments():
                if a.name == RIG_ATTACHMENT:
                    return bytes(a.data).decode("utf-8")
        except _READ_ERRORS as exc:
            raise ValueError(f"{source!s:.200}: cannot read the MCAP file ({type(exc).__name__}: {exc})") from None
    return None
