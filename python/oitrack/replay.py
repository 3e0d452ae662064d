"""Run a recording (wire-protocol stream) through an estimator, offline.

``oitrack.replay(rig, source, filter="riekf", **options)`` decodes the stream
and runs the tracker in one call into the C++ core — the same poses, one per
IMU frame after initialisation, that ``oitrack-rt`` prints for that input —
and returns a :class:`Trajectory` of numpy arrays. Quaternions are Hamilton,
**scalar last** (x, y, z, w), body → camera 0.

``oitrack replay --rig RIG --input STREAM --filter riekf --out traj.tum``
writes the trajectory in TUM format (``t tx ty tz qx qy qz qw``).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Union

import numpy as np
from numpy.typing import NDArray

from oitrack import _core

__all__ = [
    "Trajectory",
    "replay",
    "rig_json",
    "read_stream",
    "tracker_defaults",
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

FILTERS = ("riekf", "mekf", "indirect", "optical")

FLAG_COASTING: int = int(_core.FLAG_COASTING)
FLAG_JUST_INITIALISED: int = int(_core.FLAG_JUST_INITIALISED)
FLAG_REINITIALISED: int = int(_core.FLAG_REINITIALISED)
FLAG_LOST: int = int(_core.FLAG_LOST)
FLAG_CORRECTED: int = int(_core.FLAG_CORRECTED)
FLAG_LATE_CORRECTION: int = int(_core.FLAG_LATE_CORRECTION)
FLAG_DIVERGED: int = int(_core.FLAG_DIVERGED)
FLAG_BATCH_REJECTED: int = int(_core.FLAG_BATCH_REJECTED)

RigLike = Union[str, os.PathLike, Mapping, Any]
SourceLike = Union[str, os.PathLike, bytes, bytearray, memoryview, NDArray[np.uint8]]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Trajectory:
    """Estimates at the IMU samples after initialisation (n rows).

    ``q`` is scalar last (x, y, z, w). ``cov_diag`` is the diagonal of the
    estimator's 15×15 error covariance in its own error definition, ordered
    [p, v, attitude, accel bias, gyro bias]. ``flags`` are the FLAG_* bits.
    """

    t: Array                      # (n,) s, device clock
    p: Array                      # (n, 3) m, IMU origin in camera 0's frame C
    q: Array                      # (n, 4) x y z w, body → C
    v: Array                      # (n, 3) m/s in C
    accel_bias: Array             # (n, 3) m/s², body frame
    gyro_bias: Array              # (n, 3) rad/s, body frame
    cov_diag: Array               # (n, 15)
    flags: NDArray[np.uint32]     # (n,)
    stats: dict[str, Any]         # {"decoder": {...}, "tracker": {...}, "filter": str, "gravity": [..]}
    filter: str = "riekf"
    w_body: Array = field(default_factory=lambda: np.zeros((0, 3)))  # (n, 3) bias-corrected rate, B
    accel: Array = field(default_factory=lambda: np.zeros((0, 3)))   # (n, 3) acceleration in C
    resolver_t: Array = field(default_factory=lambda: np.zeros(0))    # rail resolver samples (truth)
    resolver_um: NDArray[np.int32] = field(default_factory=lambda: np.zeros(0, np.int32))
    associations: dict[str, NDArray[Any]] | None = None  # with record_associations=True
    final: dict[str, Any] | None = None  # the estimator after the last frame (late frames folded in)

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @property
    def coasting(self) -> NDArray[np.bool_]:
        return (self.flags & FLAG_COASTING) != 0

    def to_tum(self, path: str | os.PathLike) -> Path:
        """Write ``t tx ty tz qx qy qz qw`` lines (TUM; microsecond resolution)."""
        path = Path(path)
        data = np.column_stack([self.t, self.p, self.q])
        header = f"oitrack replay, filter {self.filter}: t tx ty tz qx qy qz qw"
        np.savetxt(path, data, fmt=["%.6f"] + ["%.9f"] * 7, header=header, comments="# ")
        return path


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


def read_stream(source: SourceLike) -> bytes | memoryview | NDArray[np.uint8]:
    """The stream's bytes from a path or a bytes-like object."""
    if isinstance(source, (bytes, bytearray, memoryview)):
        return source
    if isinstance(source, np.ndarray):
        return np.ascontiguousarray(source, dtype=np.uint8)
    if isinstance(source, (str, os.PathLike)):
        p = Path(source)
        if not p.exists():
            raise OSError(f"{source}: cannot open the input stream")
        return p.read_bytes()
    raise ValueError(f"source must be a path or bytes, not {type(source).__name__}")


def tracker_defaults() -> dict[str, Any]:
    """The tracker's default options (0 means 'from the rig' where documented)."""
    return dict(_core.tracker_defaults())


def replay(
    rig: RigLike,
    source: SourceLike,
    filter: str = "riekf",  # noqa: A002 - the public name
    *,
    record_associations: bool = False,
    **options: float,
) -> Trajectory:
    """Replay a wire-protocol recording through an estimator.

    rig: a rig file path, its JSON text, or a dict. source: a recording path
    or the stream's bytes. filter: ``riekf`` (the paper's), ``mekf``,
    ``indirect`` or ``optical`` (triangulation + Umeyama per frame). options:
    tracker options by name (see :func:`tracker_defaults`), e.g.
    ``history_s=0.15``, ``lost_after_s=0.5``, ``gate_chi2=13.8``.
    """
    if filter not in FILTERS:
        raise ValueError(f"unknown filter {filter!r} (expected one of {', '.join(FILTERS)})")
    r = _core.replay(rig_json(rig), read_stream(source), filter, dict(options), record_associations)
    return Trajectory(
        t=r["t"],
        p=r["p"],
        q=r["q"],
        v=r["v"],
        accel_bias=r["accel_bias"],
        gyro_bias=r["gyro_bias"],
        cov_diag=r["cov_diag"],
        flags=r["flags"],
        stats=dict(r["stats"]),
        filter=filter,
        w_body=r["w_body"],
        accel=r["accel"],
        resolver_t=r["resolver_t"],
        resolver_um=r["resolver_um"],
        associations=dict(r["associations"]) if "associations" in r else None,
        final=None if r["final"] is None else {k: (np.asarray(v) if isinstance(v, list) else v)
                                                 for k, v in dict(r["final"]).items()},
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
    parser.add_argument("--rig", required=True, help="rig file (JSON, rig-file.md)")
    parser.add_argument("--input", required=True, help="recorded wire-protocol stream ('-' for stdin)")
    parser.add_argument("--filter", default="riekf", choices=FILTERS, help="estimator (default: riekf)")
    parser.add_argument("--out", default="-", help="TUM trajectory output (default: standard output)")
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
    parser.add_argument("--quiet", action="store_true", help="no summary on standard error")


def run(args: argparse.Namespace) -> int:
    if getattr(args, "list_options", False):
        for k, v in tracker_defaults().items():
            print(f"{k} = {v}")
        return 0
    source: SourceLike
    source = sys.stdin.buffer.read() if args.input == "-" else args.input
    traj = replay(args.rig, source, args.filter, **dict(args.option))
    if args.out == "-":
        data = np.column_stack([traj.t, traj.p, traj.q])
        np.savetxt(sys.stdout, data, fmt=["%.6f"] + ["%.9f"] * 7)
        sys.stdout.flush()
    else:
        traj.to_tum(args.out)
    if not args.quiet:
        st = traj.stats
        print(f"oitrack replay: {len(traj)} poses ({traj.filter})", file=sys.stderr)
        print(st["decoder"]["summary"], file=sys.stderr)
        print(st["tracker"]["summary"], file=sys.stderr)
    return 0
