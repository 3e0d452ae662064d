"""Run a recording (wire-protocol stream) through an estimator, offline.

``oitrack.replay(rig, source, filter="riekf", options=TrackerOptions(...))``
(or the options as keywords, ``history_s=0.2``) decodes the stream
and runs the tracker in one call into the C++ core — the same poses, one per
IMU frame after initialisation, that ``oitrack-rt`` prints for that input —
and returns a :class:`Trajectory` of numpy arrays. Quaternions are Hamilton,
**scalar last** (x, y, z, w), body → camera 0.

``oitrack replay --rig RIG --input STREAM --filter riekf --out traj.tum``
writes the trajectory in TUM format (``t tx ty tz qx qy qz qw``);
``--status FILE`` writes the pose status beside it, one ``t STATUS`` line per
pose with ``t`` exactly as on the TUM line (tracker-cli.md, "Pose status").
"""
from __future__ import annotations

import argparse
import json
import logging
import os
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Union

import numpy as np
from numpy.typing import NDArray

from oitrack import _core
from oitrack._core import (
    CorrectionSource,
    DecoderStats,
    EstimatorKind,
    FilterHealth,
    FrameOutcome,
    PoseStatus,
    ReplayStats,
    StatusReason,
    TrackerOptions,
    TrackerStats,
)

log = logging.getLogger(__name__)

__all__ = [
    "Trajectory",
    "TrackerOptions",
    "TrackerStats",
    "DecoderStats",
    "ReplayStats",
    "EstimatorKind",
    "PoseStatus",
    "StatusReason",
    "FilterHealth",
    "FrameOutcome",
    "CorrectionSource",
    "replay",
    "rig_json",
    "rig_or_attachment",
    "read_stream",
    "tracker_defaults",
    "tracker_options",
    "FILTERS",
    "FLAG_COASTING",
    "FLAG_JUST_INITIALISED",
    "FLAG_REINITIALISED",
    "FLAG_LOST",
    "FLAG_CORRECTED",
    "FLAG_LATE_CORRECTION",
    "FLAG_DIVERGED",
    "FLAG_BATCH_REJECTED",
    "add_arguments",
    "run",
]

# EstimatorKind: the estimators (an ``enum.Enum`` made by the C++ core); FILTERS: their names.
FILTERS: tuple[str, ...] = tuple(_core.estimator_name(k) for k in EstimatorKind)

# TrackerOptions: the tracker's options, a typed record made by the C++ core: each
# field is an attribute (``TrackerOptions(history_s=0.2).gate_chi2``), ``fields``
# lists them. ReplayStats, TrackerStats, DecoderStats: replay()'s statistics
# (read-only records; ``stats["tracker"]["poses"]`` reads them by name too).

FLAG_COASTING: int = int(_core.FLAG_COASTING)
FLAG_JUST_INITIALISED: int = int(_core.FLAG_JUST_INITIALISED)
FLAG_REINITIALISED: int = int(_core.FLAG_REINITIALISED)
FLAG_LOST: int = int(_core.FLAG_LOST)
FLAG_CORRECTED: int = int(_core.FLAG_CORRECTED)
FLAG_LATE_CORRECTION: int = int(_core.FLAG_LATE_CORRECTION)
FLAG_DIVERGED: int = int(_core.FLAG_DIVERGED)
FLAG_BATCH_REJECTED: int = int(_core.FLAG_BATCH_REJECTED)

# PoseStatus: an ``enum.IntEnum`` made by the C++ core (OK = 0, COASTING = 1,
# INVALID = 2); ``Trajectory.status`` holds these values, ``PoseStatus(v).name``
# is the word ``oitrack-rt --status`` writes. StatusReason: why a pose is not OK
# (an ``enum.IntFlag``), the bits of ``Trajectory.reasons``.

# The TUM time column's format: the status file prints t with it too.
_T_FMT = "%.6f"

RigLike = Union[str, os.PathLike, Mapping, Any]
SourceLike = Union[str, os.PathLike, bytes, bytearray, memoryview, NDArray[np.uint8]]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Trajectory:
    """Estimates at the IMU samples after initialisation (n rows).

    ``q`` is scalar last (x, y, z, w). ``cov_diag`` is the diagonal of the
    estimator's 15×15 error covariance in its own error definition, ordered
    [p, v, attitude, accel bias, gyro bias]. ``flags`` are the FLAG_* bits.
    ``status`` is each pose's :class:`PoseStatus` (as uint8), ``reasons`` its
    :class:`StatusReason` bits, decided causally by the tracker as oitrack-rt
    does (tracker-cli.md, "Pose status").
    """

    t: Array                      # (n,) s, device clock
    p: Array                      # (n, 3) m, IMU origin in camera 0's frame C
    q: Array                      # (n, 4) x y z w, body → C
    v: Array                      # (n, 3) m/s in C
    accel_bias: Array             # (n, 3) m/s², body frame
    gyro_bias: Array              # (n, 3) rad/s, body frame
    cov_diag: Array               # (n, 15)
    flags: NDArray[np.uint32]     # (n,)
    status: NDArray[np.uint8]     # (n,) PoseStatus values (0 OK, 1 COASTING, 2 INVALID)
    reasons: NDArray[np.uint32]   # (n,) StatusReason bits: why a pose is not OK
    stats: ReplayStats            # .decoder, .tracker, .filter, .gravity (also by name: stats["tracker"]["poses"])
    filter: str = "riekf"
    w_body: Array = field(default_factory=lambda: np.zeros((0, 3)))  # (n, 3) bias-corrected rate, B
    accel: Array = field(default_factory=lambda: np.zeros((0, 3)))   # (n, 3) acceleration in C
    resolver_t: Array = field(default_factory=lambda: np.zeros(0))    # rail resolver samples (truth)
    resolver_um: NDArray[np.int32] = field(default_factory=lambda: np.zeros(0, np.int32))
    # With record_associations=True: t (the exposure on the IMU's clock: the stamp less
    # camera.time_offset and the online time-offset estimate), marker, camera, px, source.
    associations: _core.AssociationColumns | None = None
    final: _core.FinalState | None = None  # the estimator after the last frame (late frames folded in)
    # Online calibration per pose ((0, 4) when off): [camera time offset beyond the
    # rig's (s), marker offset x y z in B (m)] and their σ.
    calibration: Array = field(default_factory=lambda: np.zeros((0, 4)))
    calibration_sigma: Array = field(default_factory=lambda: np.zeros((0, 4)))
    # With record_health=True: the filter-health log (per camera frame: its FrameOutcome,
    # the association's counts, the batch NIS and its chi-square threshold; per kept pair:
    # the innovation and its covariance S), else None.
    health: FilterHealth | None = None
    # With record_covariance=True: (n, 15, 15) full error covariance per pose (cov_diag's
    # matrix), else (0, 15, 15).
    cov: Array = field(default_factory=lambda: np.zeros((0, 15, 15)))
    # The tracker's one-line warnings, in order (no pose, no OK pose, and why),
    # as oitrack-rt prints them on stderr.
    warnings: list[str] = field(default_factory=list)

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @property
    def coasting(self) -> NDArray[np.bool_]:
        return (self.flags & FLAG_COASTING) != 0

    @property
    def in_marker_frame(self) -> bool:
        """Whether the poses are of the rig's marker frame (tracker option
        ``pose_in_marker_frame`` with ``calib_imu_position``) rather than of
        the IMU body frame."""
        return bool(self.stats["tracker"]["pose_in_marker_frame"])

    def _offset_in_c(self) -> Array:
        """(n, 3) the online marker offset b̂ turned into C, R(q)·b̂ (zeros without it)."""
        if self.calibration.shape[0] != len(self):
            return np.zeros_like(self.p)
        b = self.calibration[:, 1:]
        u, w = self.q[:, :3], self.q[:, 3:4]
        t = 2.0 * np.cross(u, b)
        return b + w * t + np.cross(u, t)

    def marker_origin(self) -> Array:
        """(n, 3) the origin of the rig's marker coordinates in C (markers sit
        at Bm + b̂ in the IMU frame, so it is at p_IMU + R(q)·b̂). This is the
        point an optical tracker of the same markers reports; ``p`` itself
        when the poses are in the marker frame."""
        return self.p if self.in_marker_frame else self.p + self._offset_in_c()

    def imu_origin(self) -> Array:
        """(n, 3) the IMU's origin in C: ``p`` unless the poses are in the marker frame."""
        return self.p - self._offset_in_c() if self.in_marker_frame else self.p

    def status_of(self, i: int) -> "PoseStatus":
        """The status of pose i as a :class:`PoseStatus`."""
        return PoseStatus(int(self.status[i]))

    def to_tum(self, path: str | os.PathLike) -> Path:
        """Write ``t tx ty tz qx qy qz qw`` lines (TUM; microsecond resolution)."""
        path = Path(path)
        _core.write_tum(path, self.t, self.p, self.q, f"oitrack replay, filter {self.filter}: t tx ty tz qx qy qz qw")
        return path

    def tum_lines(self) -> str:
        """The TUM lines (no header), exactly as :meth:`to_tum` and oitrack-rt write them."""
        return str(_core.format_tum(self.t, self.p, self.q))

    def status_lines(self) -> list[str]:
        """``t STATUS`` per pose, t formatted exactly as in the TUM output."""
        names = {int(s): s.name for s in PoseStatus}
        return [f"{_T_FMT % t} {names[int(s)]}" for t, s in zip(self.t.tolist(), self.status.tolist())]

    def write_status(self, dst: str | os.PathLike | Any) -> None:
        """Write :meth:`status_lines` to a path (or FIFO) or an open text stream."""
        text = "".join(line + "\n" for line in self.status_lines())
        if hasattr(dst, "write"):
            dst.write(text)
            return
        with open(dst, "w", encoding="ascii") as f:
            f.write(text)


def rig_json(rig: RigLike) -> str:
    """The rig's JSON text from a path, JSON text, a dict or an object with ``to_json()``."""
    if isinstance(rig, Mapping):
        return json.dumps(dict(rig))
    if hasattr(rig, "to_json") and not isinstance(rig, (str, bytes, os.PathLike)):
        j = rig.to_json()
        return j if isinstance(j, str) else json.dumps(j)
    if isinstance(rig, os.PathLike):
        return Path(rig).read_text(encoding="utf-8")
    if isinstance(rig, str):
        if rig.lstrip().startswith("{"):
            return rig
        p = Path(rig)
        if not p.exists():
            raise OSError(f"{rig}: cannot open the rig file")
        return p.read_text(encoding="utf-8")
    raise ValueError(f"rig must be a path, JSON text or a dict, not {type(rig).__name__}")


def rig_or_attachment(rig: RigLike | None, source: str | os.PathLike[str] | bytes) -> RigLike:
    """The rig given (--rig), or else the rig attachment of an MCAP input (oitrack export / record --mcap)."""
    if rig is not None:
        return rig
    from oitrack import mcapio

    text = mcapio.read_rig(source) if mcapio.is_mcap(source) else None
    if text is None:
        raise ValueError("--rig is required (the input is not an MCAP file with a rig.json attachment)")
    return text


def read_stream(source: SourceLike) -> bytes | bytearray | memoryview | NDArray[np.uint8]:
    """The stream's bytes from a path or a bytes-like object; an MCAP file (oitrack
    export / record --mcap) gives the bytes of its raw channel."""
    from oitrack import mcapio

    if isinstance(source, (bytes, bytearray, memoryview)):
        if mcapio.is_mcap(source):
            return mcapio.read_raw(bytes(source))
        return source
    if isinstance(source, np.ndarray):
        return np.ascontiguousarray(source, dtype=np.uint8)
    if isinstance(source, (str, os.PathLike)):
        p = Path(source)
        if not p.exists():
            raise OSError(f"{source}: cannot open the input stream")
        if mcapio.is_mcap(p):
            return mcapio.read_raw(p)
        return p.read_bytes()
    raise ValueError(f"source must be a path or bytes, not {type(source).__name__}")


#: Options whose default 0 means "derived from the rig" (TrackerOptions).
FROM_RIG: dict[str, str] = {
    "max_imu_rate_hz": "max(1000, 2 x the rig's IMU rate)",
    "max_camera_rate_hz": "max(200, 2 x the rig's camera rate)",
    "rest_gyro_std": "max(3 gyro_noise sqrt(rate), 0.005)",
    "rest_accel_std": "max(3 accel_noise sqrt(rate), 0.05)",
    "pixel_noise": "the rig's camera.pixel_noise",
    "accel_noise": "the rig's imu.accel_noise",
    "gyro_noise": "the rig's imu.gyro_noise",
    "accel_bias_walk": "the rig's imu.accel_bias_walk",
    "gyro_bias_walk": "the rig's imu.gyro_bias_walk",
}


def tracker_defaults() -> dict[str, Any]:
    """The tracker's default options as plain values (0 means 'from the rig' where documented)."""
    return TrackerOptions().to_dict()


def tracker_options(
    options: TrackerOptions | None = None, filter: str | EstimatorKind | None = None, **overrides: Any  # noqa: A002
) -> TrackerOptions:
    """A :class:`TrackerOptions` from ``options`` (default: the defaults), the
    estimator ``filter`` and options by name; an unknown name or a bad value
    raises ``ValueError`` naming it."""
    if options is not None and not isinstance(options, TrackerOptions):
        raise ValueError(f"options must be a TrackerOptions, not {type(options).__name__}")
    base = TrackerOptions() if options is None else options
    if filter is not None:
        overrides = {"filter": filter, **overrides}
    return base.replace(**overrides) if overrides else base


def replay(
    rig: RigLike,
    source: SourceLike,
    filter: str | EstimatorKind | None = None,  # noqa: A002 - the public name
    *,
    options: TrackerOptions | None = None,
    record_associations: bool = False,
    record_health: bool = False,
    record_covariance: bool = False,
    **overrides: Any,
) -> Trajectory:
    """Replay a wire-protocol recording through an estimator.

    rig: a rig file path, its JSON text, or a dict. source: a recording path
    or the stream's bytes. filter: ``riekf`` (the paper's, the default),
    ``mekf``, ``indirect`` or ``optical`` (triangulation + Umeyama per frame),
    or an :class:`EstimatorKind`; it overrides ``options.filter``. options: a
    :class:`TrackerOptions`; overrides: its fields by name, e.g.
    ``history_s=0.15``, ``lost_after_s=0.5``, ``gate_chi2=13.8``.
    record_associations, record_health and record_covariance fill
    ``Trajectory.associations``, ``.health`` (a :class:`FilterHealth`) and
    ``.cov`` (they cost memory, not the tracker's time when off).
    """
    opt = tracker_options(options, filter, **overrides)
    r = _core.replay(rig_json(rig), read_stream(source), opt, record_associations, record_health, record_covariance)
    return Trajectory(
        t=r.t,
        p=r.p,
        q=r.q,
        v=r.v,
        accel_bias=r.accel_bias,
        gyro_bias=r.gyro_bias,
        cov_diag=r.cov_diag,
        flags=r.flags,
        status=r.status,
        reasons=r.reasons,
        stats=r.stats,
        filter=_core.estimator_name(opt.filter),
        w_body=r.w_body,
        accel=r.accel,
        resolver_t=r.resolver_t,
        resolver_um=r.resolver_um,
        associations=r.associations,
        calibration=r.calibration,
        calibration_sigma=r.calibration_sigma,
        health=r.health,
        cov=r.cov,
        final=r.final,
        warnings=list(r.warnings),
    )


# --------------------------------------------------------------------------- CLI


def _option(text: str) -> tuple[str, float]:
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    try:
        return key.strip(), float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{key}: {value!r} is not a number") from None


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--rig", default=None,
                        help="rig file (JSON, rig-file.md); optional for an MCAP input with a rig attachment")
    parser.add_argument("--input", required=True,
                        help="recorded wire-protocol stream ('-' for stdin), or an MCAP file of oitrack export / "
                             "record --mcap (its raw channel)")
    parser.add_argument("--filter", default="riekf", choices=FILTERS, help="estimator (default: riekf)")
    parser.add_argument("--out", default="-", help="TUM trajectory output (default: standard output)")
    parser.add_argument("--status", default=None, metavar="FILE",
                        help="also write one 't STATUS' line per pose (OK, COASTING, INVALID), t as in the TUM output")
    parser.add_argument(
        "-O",
        "--option",
        action="append",
        type=_option,
        default=[],
        metavar="KEY=VALUE",
        help="tracker option, repeatable (e.g. -O history_s=0.2); see --list-options",
    )
    parser.add_argument("--list-options", action="store_true", help="print the tracker options and exit")
    parser.add_argument("--quiet", action="store_true", help="no summary on standard error (as oitrack -q)")


def run(args: argparse.Namespace) -> int:
    if getattr(args, "list_options", False):
        print("# KEY = DEFAULT; (rig) = 0 means derived from the rig file, as noted")
        for k, v in tracker_defaults().items():
            note = f"  (rig) 0: {FROM_RIG[k]}" if k in FROM_RIG and v == 0 else ""
            print(f"{k} = {v}{note}")
        return 0
    if args.status == "-" and args.out == "-":
        raise ValueError("--status - and --out - cannot both be standard output")
    source: SourceLike
    source = sys.stdin.buffer.read() if args.input == "-" else args.input
    traj = replay(rig_or_attachment(args.rig, source), source, args.filter, options=tracker_options(None, None, **dict(args.option)))
    if args.out == "-":
        sys.stdout.write(traj.tum_lines())
        sys.stdout.flush()
    else:
        traj.to_tum(args.out)
    if args.status:
        traj.write_status(sys.stdout if args.status == "-" else args.status)
    for w in traj.warnings:  # never silent, even with --quiet
        log.warning("oitrack replay: warning: %s", w)
    if not args.quiet:
        st = traj.stats
        counts = np.bincount(traj.status, minlength=len(PoseStatus)) if len(traj) else np.zeros(len(PoseStatus), int)
        log.info("oitrack replay: %d poses (%s); status %s", len(traj), traj.filter,
                 ", ".join(f"{s.name} {int(counts[int(s)])}" for s in PoseStatus))
        log.info("%s", st.decoder.summary)
        log.info("%s", st.tracker.summary)
    return 0
