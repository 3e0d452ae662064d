"""Look at a tracking run in rerun: post hoc from a recording + rig, or live from oitrack-rt's UDP poses.

``oitrack view --rig RIG --input STREAM|RUN.mcap --save RUN.rrd [--spawn] [--connect URL]``
replays the recording (with the association record) and logs the scene;
``oitrack view --rig RIG --udp [HOST:]PORT --save LIVE.rrd [--duration S]`` listens
for the datagrams of ``oitrack-rt --udp HOST:PORT`` (port 0: a free one, printed)
and logs each pose as it arrives, until --duration, Ctrl-C or SIGTERM. Entities
(the timeline ``device`` is the device clock, s):

- ``world``: camera 0's frame C (x right, y down, z forward: RDF);
- ``world/cameras/I``: camera I's pose in C, ``.../image`` its pinhole (K, size);
  ``.../image/blobs`` the measured blobs of each CAMERA frame, coloured by the
  marker they were associated to (labels ``mK``), grey and labelled
  ``rejected`` when none; ``.../image/predicted`` the markers projected from
  the estimated pose at that frame (labels ``pK``);
- ``world/body``: the IMU body's pose, ``world/body/markers`` the rig's markers
  in it, ``world/trail`` the last seconds of the path;
- ``plots/position/{x,y,z}`` (m), ``plots/position_sigma/{x,y,z}`` (m),
  ``plots/accel_bias/{x,y,z}``, ``plots/gyro_bias/{x,y,z}``, ``plots/status``
  (0 OK, 1 COASTING, 2 INVALID). Live: position and status (a datagram has no
  more).

Nothing is added to oitrack-rt: the live view reads the datagrams it already
sends. Needs the ``view`` extra (rerun-sdk).
"""
from __future__ import annotations

import argparse
import logging
import math
import os
import signal
import socket
import time
from dataclasses import dataclass, field
from types import ModuleType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from oitrack import _core
from oitrack._extras import require

__all__ = ["ENTITIES", "open_recording", "log_rig", "log_replay", "parse_datagram", "LivePose", "add_arguments",
           "run"]

log = logging.getLogger(__name__)

TIMELINE = "device"
#: The entity paths a post-hoc view writes (cameras and axes expanded).
ENTITIES = ("world", "world/cameras/{i}", "world/cameras/{i}/image", "world/cameras/{i}/image/blobs",
            "world/cameras/{i}/image/predicted", "world/body", "world/body/markers", "world/trail",
            "plots/position/{a}", "plots/position_sigma/{a}", "plots/accel_bias/{a}", "plots/gyro_bias/{a}",
            "plots/status")
_AXES = ("x", "y", "z")
_PALETTE = np.array([[230, 25, 75], [60, 180, 75], [255, 225, 25], [0, 130, 200], [245, 130, 48], [145, 30, 180],
                     [70, 240, 240], [240, 50, 230], [210, 245, 60], [250, 190, 212], [0, 128, 128], [220, 190, 255],
                     [170, 110, 40], [255, 250, 200], [128, 0, 0], [170, 255, 195]], dtype=np.uint8)
_REJECTED = np.array([128, 128, 128], dtype=np.uint8)
TRAIL_S = 3.0  # seconds of path in the trail
TRAIL_EVERY_S = 0.1  # how often the trail is logged


def _rr() -> ModuleType:
    return require("rerun", "view", "oitrack view")


def open_recording(save: str | None = None, spawn: bool = False, connect: str | None = None,
                   name: str = "oitrack") -> Any:
    """A rerun RecordingStream writing to an .rrd (``save``), a spawned viewer and/or a viewer at ``connect``."""
    rr = _rr()
    if not (save or spawn or connect):
        raise ValueError("nowhere to show the view: give --save FILE.rrd, --spawn or --connect URL")
    rec = rr.RecordingStream(f"oitrack_{name}")
    sinks: list[Any] = []
    if save:
        folder = os.path.dirname(os.path.abspath(save))
        if not os.path.isdir(folder):
            raise OSError(f"--save {save}: the folder {folder} does not exist")
        try:
            sinks.append(rr.FileSink(save))
        except RuntimeError as exc:  # rerun's own message, e.g. permission denied
            raise OSError(f"--save {save}: cannot write the file ({exc})") from None
    if spawn:
        rr.spawn(connect=False, recording=rec)
        sinks.append(rr.GrpcSink())
    if connect:
        sinks.append(rr.GrpcSink(connect))
    try:
        rr.set_sinks(*sinks, recording=rec)
    except RuntimeError as exc:  # rerun's message: a file that cannot be created, a bad URL
        raise OSError(f"cannot open the view's output ({exc})") from None
    return rec


def _cols(rr: ModuleType, t: NDArray[np.float64]) -> list[Any]:
    return [rr.TimeColumn(TIMELINE, duration=np.asarray(t, dtype=np.float64))]


def log_rig(rec: Any, rig: dict[str, Any]) -> None:
    """The static scene: C's axes, the cameras as pinholes, the markers in the body frame."""
    rr = _rr()
    rec.log("world", rr.ViewCoordinates.RDF, static=True)
    st = rig["stereo"] if isinstance(rig["stereo"], list) else [rig["stereo"]]
    poses = [(np.eye(3), np.zeros(3))] + [(np.array(e["R"], dtype=np.float64), np.array(e["T"], dtype=np.float64))
                                          for e in st]
    for i, (cam, (R, T)) in enumerate(zip(rig["cameras"], poses)):
        # X_i = R X_0 + T: camera i's centre in C is -Rᵀ T, its axes Rᵀ.
        rec.log(f"world/cameras/{i}", rr.Transform3D(translation=-R.T @ T, mat3x3=R.T), static=True)
        rec.log(f"world/cameras/{i}/image", rr.Pinhole(image_from_camera=np.array(cam["K"], dtype=np.float64),
                                                       resolution=[cam["width"], cam["height"]],
                                                       camera_xyz=rr.ViewCoordinates.RDF,
                                                       image_plane_distance=0.1), static=True)
    markers = np.array(rig["markers"], dtype=np.float64)
    rec.log("world/body/markers", rr.Points3D(markers, colors=_PALETTE[np.arange(len(markers)) % len(_PALETTE)],
                                              radii=0.004, labels=[f"m{k}" for k in range(len(markers))]), static=True)
    rec.log("world/body", rr.TransformAxes3D(0.05), static=True)


def _series(rec: Any, path: str, t: NDArray[np.float64], values: NDArray[np.float64]) -> None:
    rr = _rr()
    rec.send_columns(path, indexes=_cols(rr, t), columns=rr.Scalars.columns(scalars=np.asarray(values, np.float64)))


def _rotate(q: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float64]:
    """R(q)·v for scalar-last unit quaternions q (n, 4) and points v (m, 3): (n, m, 3)."""
    u, w = q[:, None, :3], q[:, None, 3:4]
    t = 2.0 * np.cross(u, v[None, :, :])
    return v[None, :, :] + w * t + np.cross(u, t)


def log_poses(rec: Any, t: NDArray[np.float64], p: NDArray[np.float64], q: NDArray[np.float64],
              status: NDArray[Any]) -> None:
    """The body's pose, the trail, position and status series (what a live datagram carries too)."""
    rr = _rr()
    if len(t) == 0:
        return
    rec.send_columns("world/body", indexes=_cols(rr, t),
                     columns=rr.Transform3D.columns(translation=p, quaternion=q))
    for k, a in enumerate(_AXES):
        _series(rec, f"plots/position/{a}", t, p[:, k])
    _series(rec, "plots/status", t, np.asarray(status, dtype=np.float64))


def log_trail(rec: Any, t: NDArray[np.float64], p: NDArray[np.float64], start: float | None = None) -> float:
    """The last TRAIL_S seconds of the path every TRAIL_EVERY_S from ``start``; returns the next time due."""
    rr = _rr()
    due = float(t[0]) if start is None else start
    while len(t) and due <= t[-1]:
        sel = (t > due - TRAIL_S) & (t <= due)
        if np.count_nonzero(sel) >= 2:
            rec.set_time(TIMELINE, duration=due)
            rec.log("world/trail", rr.LineStrips3D([p[sel]], colors=[[255, 255, 255]], radii=0.0015))
        due += TRAIL_EVERY_S
    return due


def log_health(rec: Any, health: Any) -> None:
    """The batch NIS per camera frame with its two-sided 95 % χ²(dof) band and the
    tracker's test threshold (a replay's ``Trajectory.health``; nothing without it)."""
    if health is None:
        return
    from scipy import stats

    nis, dof = np.asarray(health.nis, np.float64), np.asarray(health.dof, np.float64)
    ok = np.isfinite(nis) & (dof > 0)
    if not ok.any():
        return
    t = np.asarray(health.t, np.float64)[ok]
    _series(rec, "plots/nis/batch", t, nis[ok])
    _series(rec, "plots/nis/chi2_lower", t, stats.chi2.ppf(0.025, dof[ok]))
    _series(rec, "plots/nis/chi2_upper", t, stats.chi2.ppf(0.975, dof[ok]))
    _series(rec, "plots/nis/test", t, np.asarray(health.nis_threshold, np.float64)[ok])


def log_replay(rec: Any, rig: dict[str, Any], rig_text: str, stream: bytes, traj: Any) -> dict[str, int]:
    """Everything of a post-hoc view; returns counts of what was logged."""

    rr = _rr()
    log_rig(rec, rig)
    log_poses(rec, traj.t, traj.p, traj.q, traj.status)
    log_trail(rec, traj.t, traj.p)
    sig = np.sqrt(np.maximum(traj.cov_diag[:, 0:3], 0.0))
    for k, a in enumerate(_AXES):
        _series(rec, f"plots/position_sigma/{a}", traj.t, sig[:, k])
        _series(rec, f"plots/accel_bias/{a}", traj.t, traj.accel_bias[:, k])
        _series(rec, f"plots/gyro_bias/{a}", traj.t, traj.gyro_bias[:, k])
    log_health(rec, traj.health)
    d = _core.decode(stream, len(rig["cameras"]))
    cam_t = np.asarray(d.camera_t, dtype=np.float64)
    blobs = np.asarray(d.camera_blobs, dtype=np.float64)
    labels = _associate(cam_t, blobs, traj.associations, 0.5 * float(rig["camera"]["rate_hz"]) ** -1)
    markers = np.array(rig["markers"], dtype=np.float64)
    n_frames = n_pred = 0
    for f, tc in enumerate(cam_t.tolist()):
        rec.set_time(TIMELINE, duration=tc)
        # The pose at the exposure: the last one at or before it.
        j = int(np.searchsorted(traj.t, tc, side="right")) - 1
        x0 = None
        if 0 <= j < len(traj):
            x0 = _rotate(traj.q[j:j + 1], markers)[0] + traj.p[j]
        for c in range(blobs.shape[1]):
            seen = np.isfinite(blobs[f, c, :, 0])
            lab = labels[f, c][seen]
            colors = np.where((lab >= 0)[:, None], _PALETTE[np.maximum(lab, 0) % len(_PALETTE)], _REJECTED)
            rec.log(f"world/cameras/{c}/image/blobs",
                    rr.Points2D(blobs[f, c, seen, :2], colors=colors, radii=4.0,
                                labels=[f"m{k}" if k >= 0 else "rejected" for k in lab.tolist()]))
            if x0 is not None:
                px = np.asarray(_core.camera_project(rig_text, c, x0), dtype=np.float64)
                ok = np.all(np.isfinite(px), axis=1)
                rec.log(f"world/cameras/{c}/image/predicted",
                        rr.Points2D(px[ok], colors=_PALETTE[np.nonzero(ok)[0] % len(_PALETTE)], radii=1.5,
                                    labels=[f"p{k}" for k in np.nonzero(ok)[0].tolist()]))
                n_pred += 1
        n_frames += 1
    return {"poses": len(traj), "camera_frames": n_frames, "predictions": n_pred}


def _associate(cam_t: NDArray[np.float64], blobs: NDArray[np.float64], assoc: _core.AssociationColumns | None,
               tol: float) -> NDArray[np.int32]:
    """(frames, cameras, slots) marker index of each blob the tracker associated, -1 otherwise."""
    labels = np.full(blobs.shape[:3], -1, dtype=np.int32)
    if assoc is None or len(cam_t) == 0 or len(assoc.t) == 0:
        return labels
    at = np.asarray(assoc.t, dtype=np.float64)
    # The association's t is the exposure on the IMU clock (the stamp less the time offsets): nearest frame.
    idx = np.clip(np.searchsorted(cam_t, at), 1, len(cam_t) - 1) if len(cam_t) > 1 else np.zeros(len(at), int)
    if len(cam_t) > 1:
        idx = np.where(np.abs(cam_t[idx - 1] - at) <= np.abs(cam_t[idx] - at), idx - 1, idx)
    for f, c, m, px, ta in zip(idx.tolist(), np.asarray(assoc.camera).tolist(), np.asarray(assoc.marker).tolist(),
                               np.asarray(assoc.px, dtype=np.float64), at.tolist()):
        if abs(cam_t[f] - ta) > tol or not 0 <= c < blobs.shape[1]:
            continue
        hit = np.nonzero(np.all(blobs[f, c, :, :2] == px, axis=1))[0]
        if len(hit):
            labels[f, c, hit[0]] = m
    return labels


# --- live: oitrack-rt --udp ----------------------------------------------------------


@dataclass(frozen=True)
class LivePose:
    t: float
    p: tuple[float, float, float]
    q: tuple[float, float, float, float]
    status: int


_STATUS = {"OK": 0, "COASTING": 1, "INVALID": 2}


def parse_datagram(data: bytes) -> LivePose:
    """One oitrack-rt --udp datagram: 8 TUM fields, the status word (README, oitrack-rt)."""
    parts = data.decode("ascii", errors="replace").split()
    if len(parts) < 8:
        raise ValueError(f"not an oitrack-rt pose datagram: {data[:60]!r}")
    try:
        v = [float(x) for x in parts[:8]]
    except ValueError:
        raise ValueError(f"not an oitrack-rt pose datagram: {data[:60]!r}") from None
    if not all(math.isfinite(x) for x in v):
        raise ValueError(f"a pose datagram with a non-finite number: {data[:60]!r}")
    status = _STATUS.get(parts[8], 2) if len(parts) > 8 else 0
    return LivePose(v[0], (v[1], v[2], v[3]), (v[4], v[5], v[6], v[7]), status)


@dataclass
class _LiveBuffer:
    t: list[float] = field(default_factory=list)
    p: list[tuple[float, float, float]] = field(default_factory=list)
    q: list[tuple[float, float, float, float]] = field(default_factory=list)
    s: list[int] = field(default_factory=list)
    lag: list[float] = field(default_factory=list)  # arrival delay beyond the smallest so far, ms
    trail_t: list[float] = field(default_factory=list)
    trail_p: list[tuple[float, float, float]] = field(default_factory=list)
    trail_due: float | None = None
    min_lag: float = math.inf  # smallest (receive time − pose time) so far, s

    def take(self, pose: LivePose, received: float) -> None:
        """One datagram, received at host time ``received`` (s, monotonic)."""
        self.t.append(pose.t)
        self.p.append(pose.p)
        self.q.append(pose.q)
        self.s.append(pose.status)
        # The host and device clocks differ by an unknown offset: what can be
        # seen is how much later than the quickest pose so far one arrives.
        self.min_lag = min(self.min_lag, received - pose.t)
        self.lag.append(1e3 * (received - pose.t - self.min_lag))


def _flush(rec: Any, buf: _LiveBuffer) -> None:
    if not buf.t:
        return
    t = np.array(buf.t)
    p = np.array(buf.p)
    log_poses(rec, t, p, np.array(buf.q), np.array(buf.s))
    _series(rec, "plots/latency/arrival_ms", t, np.array(buf.lag))
    buf.trail_t += buf.t
    buf.trail_p += buf.p
    tt, pp = np.array(buf.trail_t), np.array(buf.trail_p)
    buf.trail_due = log_trail(rec, tt, pp, buf.trail_due)
    keep = tt > tt[-1] - TRAIL_S - TRAIL_EVERY_S
    buf.trail_t, buf.trail_p = tt[keep].tolist(), [tuple(x) for x in pp[keep].tolist()]
    buf.t, buf.p, buf.q, buf.s, buf.lag = [], [], [], [], []


def _address(text: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep:
        host, port = "127.0.0.1", text
    try:
        n = int(port)
    except ValueError:
        n = -1
    if not 0 <= n <= 65535:
        raise ValueError(f"--udp: expected [HOST:]PORT with a port in 0..65535, got {text!r}")
    return host or "127.0.0.1", n


def run_live(rec: Any, address: str, duration: float | None) -> dict[str, int]:
    host, port = _address(address)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 8 << 20)
        try:
            sock.bind((host, port))
        except OSError as exc:
            raise OSError(f"--udp {address}: cannot listen there ({exc.strerror})") from None
        sock.settimeout(0.05)
        bound = sock.getsockname()
        print(f"listening on {bound[0]}:{bound[1]} (oitrack-rt --udp {bound[0]}:{bound[1]})", flush=True)
        stop = {"why": ""}

        def on_signal(signum: int, frame: Any) -> None:  # noqa: ARG001
            stop["why"] = signal.Signals(signum).name

        old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
        buf = _LiveBuffer()
        counts = {"poses": 0, "bad_datagrams": 0}
        t0 = time.monotonic()
        last_flush = t0
        try:
            while not stop["why"]:
                now = time.monotonic()
                if duration is not None and now - t0 >= duration:
                    break
                try:
                    data = sock.recv(2048)
                except socket.timeout:
                    data = b""
                if data:
                    try:
                        pose = parse_datagram(data)
                    except ValueError:
                        counts["bad_datagrams"] += 1
                    else:
                        buf.take(pose, time.monotonic())
                        counts["poses"] += 1
                if now - last_flush >= 0.1:
                    _flush(rec, buf)
                    last_flush = now
            # What is still queued in the socket, then the last batch.
            sock.setblocking(False)
            while True:
                try:
                    data = sock.recv(2048)
                except (BlockingIOError, socket.timeout):
                    break
                try:
                    pose = parse_datagram(data)
                except ValueError:
                    counts["bad_datagrams"] += 1
                    continue
                buf.take(pose, time.monotonic())
                counts["poses"] += 1
            _flush(rec, buf)
        finally:
            for s, h in old.items():
                signal.signal(s, h)
        return counts
    finally:
        sock.close()


# --- CLI -------------------------------------------------------------------------------


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from oitrack.offline import FILTERS, _option

    parser.add_argument("--rig", default=None,
                        help="rig file (rig-file.md); optional for an MCAP input with a rig attachment")
    src = parser.add_mutually_exclusive_group(required=True)
    src.add_argument("--input", default=None, help="post hoc: a recording (raw stream or oitrack's MCAP)")
    src.add_argument("--udp", default=None, metavar="[HOST:]PORT",
                     help="live: listen for oitrack-rt --udp HOST:PORT datagrams (port 0: a free one, printed)")
    parser.add_argument("--save", default=None, metavar="FILE.rrd", help="write the view to an .rrd file")
    parser.add_argument("--spawn", action="store_true", help="open a rerun viewer")
    parser.add_argument("--connect", default=None, metavar="URL",
                        help="send to a running rerun viewer (e.g. rerun+http://127.0.0.1:9876/proxy)")
    parser.add_argument("--filter", default="riekf", choices=FILTERS, help="post hoc: estimator (default riekf)")
    parser.add_argument("-O", "--option", action="append", type=_option, default=[], metavar="KEY=VALUE",
                        help="post hoc: tracker option, repeatable")
    parser.add_argument("--duration", type=float, default=None, metavar="S", help="live: stop after S seconds")


def run(args: argparse.Namespace) -> int:
    import json

    if args.duration is not None and not args.duration > 0:
        raise ValueError(f"--duration must be positive, got {args.duration}")
    _rr()  # the extra, before any work
    if args.udp is not None:
        _address(args.udp)
        rig = None
        if args.rig is not None:
            from oitrack.offline import rig_json

            text = rig_json(args.rig)
            _core.rig_validate(text, args.rig)
            rig = json.loads(text)
        rec = open_recording(args.save, args.spawn, args.connect, "live")
        if rig is not None:
            log_rig(rec, rig)
        counts = run_live(rec, args.udp, args.duration)
    else:
        from oitrack.export import rig_and_stream
        from oitrack.offline import replay

        rig_text, stream = rig_and_stream(args.rig, args.input)
        if not (args.save or args.spawn or args.connect):
            open_recording()  # the message: nowhere to show it
        traj = replay(rig_text, stream, args.filter, record_associations=True, record_health=True,
                      **dict(args.option))
        rec = open_recording(args.save, args.spawn, args.connect, "replay")
        counts = log_replay(rec, json.loads(rig_text), rig_text, stream, traj)
    rec.flush()
    _rr().disconnect(recording=rec)
    log.info("oitrack view: %s%s", ", ".join(f"{k} {v}" for k, v in counts.items()),
             f"; wrote {args.save}" if args.save else "")
    return 0


