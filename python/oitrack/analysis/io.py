"""Loading what the analysis compares: recordings, trajectories, ground truth.

- a *recording* is a directory as ``oitrack simulate`` (``Scenario.write``) or
  ``oitrack record`` leaves it: ``stream.bin`` (the raw wire stream,
  wire-protocol.md), ``rig.json`` (rig-file.md), optionally ``truth.npz`` /
  ``truth.tum`` (simulator ground truth) and TUM files tracked live;
- a *trajectory* is anything with ``t`` (n,), ``p`` (n, 3) and ``q`` (n, 4,
  scalar last): a :class:`Poses`, a :class:`Truth`, or a
  ``oitrack.offline.Trajectory``;
- BROAD trials (``../shared/data/broad``) through :mod:`oitrack.broad`.

Quaternions are Hamilton, body → camera 0, **scalar last** (x, y, z, w), as in
TUM files and :class:`scipy.spatial.transform.Rotation`.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from oitrack import _core

__all__ = [
    "PoseLike",
    "Poses",
    "Truth",
    "Recording",
    "to_scipy_rotation",
    "from_scipy_rotation",
    "normalize_quat",
    "read_tum",
    "write_tum",
    "load_truth",
    "load_recording",
    "load_broad",
    "recording_from_scenario",
]

Array = NDArray[np.float64]


class PoseLike(Protocol):
    """A time-stamped pose sequence (scalar-last quaternions)."""

    @property
    def t(self) -> Array: ...
    @property
    def p(self) -> Array: ...
    @property
    def q(self) -> Array: ...


# --------------------------------------------------------------------------- rotations


def normalize_quat(q: ArrayLike) -> Array:
    """Unit quaternions (n, 4) scalar last, signed so that w >= 0.

    Rows that are not finite stay NaN (a motion-capture truth where the
    markers were lost); a zero quaternion is an error.
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    if q.shape[-1] != 4:
        raise ValueError(f"quaternions must have 4 components (x, y, z, w), got shape {q.shape}")
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    finite = np.isfinite(n)
    if np.any(finite & (n == 0)):
        raise ValueError("a quaternion is zero")
    q = np.where(finite, q / np.where(finite & (n > 0), n, 1.0), np.nan)
    return np.where(q[..., 3:4] < 0.0, -q, q)


def to_scipy_rotation(q: ArrayLike) -> Rotation:
    """``Rotation`` from Hamilton quaternions (n, 4) or (4,), scalar last (x, y, z, w)."""
    q = np.asarray(q, dtype=float)
    return Rotation.from_quat(q, scalar_first=False)


def from_scipy_rotation(r: Rotation) -> Array:
    """Quaternions (n, 4) — or (4,) for a single rotation — scalar last, w >= 0."""
    return r.as_quat(canonical=True, scalar_first=False)


# --------------------------------------------------------------------------- containers


@dataclass
class Poses:
    """Poses of the IMU body in camera 0's frame: X_C = R(q)·X_B + p."""

    t: Array
    p: Array
    q: Array
    name: str = ""

    def __post_init__(self) -> None:
        self.t = np.asarray(self.t, dtype=float).reshape(-1)
        self.p = np.asarray(self.p, dtype=float).reshape(-1, 3)
        self.q = np.asarray(self.q, dtype=float).reshape(-1, 4)
        if not (len(self.t) == len(self.p) == len(self.q)):
            raise ValueError(f"t, p, q lengths differ: {len(self.t)}, {len(self.p)}, {len(self.q)}")

    def __len__(self) -> int:
        return len(self.t)

    @classmethod
    def of(cls, traj: PoseLike, name: str = "") -> Poses:
        """The poses of any trajectory-like object (e.g. a replay ``Trajectory``)."""
        return cls(np.asarray(traj.t), np.asarray(traj.p), np.asarray(traj.q), name or getattr(traj, "name", ""))

    def rotation(self) -> Rotation:
        return to_scipy_rotation(self.q)


@dataclass
class Truth(Poses):
    """Simulator (or motion-capture) ground truth; optional fields may be None."""

    v: Array | None = None
    accel_bias: Array | None = None  # body frame, m/s²
    gyro_bias: Array | None = None  # body frame, rad/s
    resolver_t: Array | None = None
    resolver_um: Array | None = None
    extra: dict[str, Array] = field(default_factory=dict)

    @property
    def resolver_m(self) -> Array | None:
        """Resolver readings in metres (None without a resolver)."""
        return None if self.resolver_um is None else np.asarray(self.resolver_um, dtype=float) * 1e-6


@dataclass
class Recording:
    """A recorded (or simulated) run: the wire stream, its rig, and what else is beside it."""

    path: Path | None
    stream: bytes
    rig: dict[str, Any]
    truth: Truth | None = None
    live: Poses | None = None  # a TUM file the real-time tracker wrote

    @property
    def n_cameras(self) -> int:
        return len(self.rig["cameras"])

    @property
    def rig_json(self) -> str:
        return json.dumps(self.rig)

    def decode(self) -> _core.DecodedStream:
        """The stream decoded by the C++ reader (``oitrack._core.decode``)."""
        return _core.decode(self.stream, self.n_cameras)

    def resolver(self) -> tuple[Array, Array] | None:
        """(t, µm) of the RESOLVER frames of the stream, else of the truth; None without any."""
        d = self.decode()
        rt = np.asarray(d.resolver_t, dtype=float)
        if rt.size:
            return rt, np.asarray(d.resolver_um, dtype=float)
        if self.truth is not None and self.truth.resolver_t is not None and len(self.truth.resolver_t):
            return np.asarray(self.truth.resolver_t, float), np.asarray(self.truth.resolver_um, float)
        return None


# --------------------------------------------------------------------------- TUM


def read_tum(path: str | Path, name: str = "") -> Poses:
    """Read a TUM trajectory (``t tx ty tz qx qy qz qw`` per line, ``#`` comments)."""
    path = Path(path)
    rows = []
    with path.open("r", encoding="utf-8") as fh:
        for lineno, line in enumerate(fh, 1):
            s = line.strip()
            if not s or s.startswith("#"):
                continue
            parts = s.replace(",", " ").split()
            if len(parts) != 8:
                raise ValueError(f"{path}:{lineno}: a TUM line has 8 numbers, this one has {len(parts)}")
            rows.append(parts)
    a = np.asarray(rows, dtype=float).reshape(-1, 8)
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{path}: a TUM line holds a value that is not finite")
    q = normalize_quat(a[:, 4:8]) if len(a) else a[:, 4:8]
    return Poses(a[:, 0], a[:, 1:4], q, name or path.stem)


def write_tum(path: str | Path, traj: PoseLike, comment: str | None = None) -> Path:
    """Write a TUM file that evo reads (``evo_ape tum truth.tum est.tum``), by the
    writer oitrack-rt uses (``io/tum.hpp``): time with microsecond resolution,
    positions and quaternions with 9 decimals, quaternions normalised with qw >= 0;
    non-finite rows are skipped.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    t = np.asarray(traj.t, dtype=float).reshape(-1)
    p = np.asarray(traj.p, dtype=float).reshape(-1, 3)
    q = np.asarray(traj.q, dtype=float).reshape(-1, 4)
    ok = np.isfinite(t) & np.all(np.isfinite(p), axis=1) & np.all(np.isfinite(q), axis=1)
    ok &= np.linalg.norm(np.where(np.isfinite(q), q, 0.0), axis=1) > 0
    _core.write_tum(path, t[ok], p[ok], q[ok], "" if comment is None else comment)
    return path


# --------------------------------------------------------------------------- truth, recordings


def _opt(z: Any, key: str) -> Array | None:
    return np.asarray(z[key], dtype=float) if key in z and np.size(z[key]) else None


def load_truth(path: str | Path) -> Truth:
    """Ground truth from ``truth.npz`` (all fields) or a ``.tum`` file (poses only).

    A directory loads its ``truth.npz``, else its ``truth.tum``.
    """
    path = Path(path)
    if path.is_dir():
        path = path / "truth.npz" if (path / "truth.npz").exists() else path / "truth.tum"
    if path.suffix == ".tum" or path.suffix == ".txt":
        poses = read_tum(path, "truth")
        return Truth(poses.t, poses.p, poses.q, "truth")
    if not path.exists():
        raise OSError(f"{path}: no such ground-truth file")
    with np.load(path, allow_pickle=False) as z:
        for key in ("t", "p", "q"):
            if key not in z:
                raise ValueError(f"{path}: ground truth lacks the array '{key}'")
        known = {"t", "p", "q", "v", "accel_bias", "gyro_bias", "resolver_t", "resolver_um"}
        return Truth(
            np.asarray(z["t"], float),
            np.asarray(z["p"], float),
            normalize_quat(z["q"]),
            "truth",
            v=_opt(z, "v"),
            accel_bias=_opt(z, "accel_bias"),
            gyro_bias=_opt(z, "gyro_bias"),
            resolver_t=_opt(z, "resolver_t"),
            resolver_um=_opt(z, "resolver_um"),
            extra={k: np.asarray(z[k]) for k in z.files if k not in known},
        )


def load_recording(path: str | Path, live_tum: str | Path | None = None) -> Recording:
    """A recording directory: ``stream.bin`` + ``rig.json`` (+ ``truth.npz``/``truth.tum``).

    ``live_tum``: a TUM file tracked live (``oitrack-rt --output``); when None,
    ``live.tum`` or ``est.tum`` in the directory is used if present.
    """
    path = Path(path)
    stream_path, rig_path = path / "stream.bin", path / "rig.json"
    for p in (stream_path, rig_path):
        if not p.exists():
            raise OSError(f"{p}: the recording lacks this file")
    rig = json.loads(rig_path.read_text(encoding="utf-8"))
    truth = None
    if (path / "truth.npz").exists() or (path / "truth.tum").exists():
        truth = load_truth(path)
    if live_tum is None:
        live_tum = next((path / n for n in ("live.tum", "est.tum") if (path / n).exists()), None)
    live = read_tum(live_tum, "live") if live_tum is not None else None
    return Recording(path, stream_path.read_bytes(), rig, truth, live)


def load_broad(path: str | Path, **to_stream_options: Any) -> tuple[Any, Recording]:
    """A BROAD trial (HDF5) and the recording made of it by :func:`oitrack.broad.to_stream`.

    Returns ``(trial, recording)``; the recording's stream, rig and truth are
    whatever ``to_stream`` produced (a ``Scenario``-like object or a dict).
    """
    from oitrack import broad

    trial = broad.load_trial(path)
    made = broad.to_stream(trial, **to_stream_options)
    return trial, recording_from_scenario(made, Path(path))


def recording_from_scenario(sc: Any, path: Path | None = None) -> Recording:
    """A :class:`Recording` from a simulated ``Scenario`` (or a dict with the same fields)."""
    get = sc.get if isinstance(sc, dict) else (lambda k, d=None: getattr(sc, k, d))
    tr = get("truth")
    src = tr if tr is not None else sc
    gsrc = src.get if isinstance(src, dict) else (lambda k, d=None: getattr(src, k, d))

    def arr(key: str) -> Array | None:
        v = gsrc(key)
        return None if v is None else np.asarray(v, dtype=float)

    truth = None
    t, p, q = arr("t"), arr("p"), arr("q")
    if t is not None and p is not None and q is not None:
        truth = Truth(
            t, p, normalize_quat(q), "truth",
            v=arr("v"), accel_bias=arr("accel_bias"), gyro_bias=arr("gyro_bias"),
            resolver_t=arr("resolver_t"), resolver_um=arr("resolver_um"),
        )
    rig = get("rig")
    if isinstance(rig, str):
        rig = json.loads(rig)
    return Recording(path, bytes(get("stream")), dict(rig), truth)  # type: ignore[arg-type]
