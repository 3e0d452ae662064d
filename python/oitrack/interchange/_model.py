"""The calibration that travels between formats: cameras, their poses, IMU noise.

:class:`Calibration` holds what OpenCV, Kalibr and ROS files share with the
rig file (rig-file.md): per camera its size, K and OpenCV distortion
coefficients; per camera after camera 0 its pose relative to camera 0 in the
rig's convention (X_i = R·X_0 + T); and, optionally, the IMU's noise figures
(continuous-time densities, as the rig and Kalibr both keep them).
:func:`from_rig` reads it off a rig, :func:`to_rig` writes it into a rig,
keeping every other key of the rig it updates.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace
from typing import Any, Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from oitrack import _core

__all__ = ["CameraModel", "Extrinsic", "ImuNoise", "Calibration", "from_rig", "to_rig", "rig_defaults",
           "DIST_COUNTS"]

Array = NDArray[np.float64]

#: The distortion-coefficient counts a rig accepts (OpenCV's k1 k2 p1 p2 [k3 [k4 k5 k6 [s1..s4 [τx τy]]]]).
DIST_COUNTS = (0, 4, 5, 8, 12, 14)


def _finite(a: Array, what: str) -> Array:
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{what} has a number that is not finite")
    return a


@dataclass(frozen=True)
class CameraModel:
    """One pinhole camera: ``K`` 3×3 (pixels, skew 0), ``dist`` OpenCV's coefficients."""

    name: str
    width: int
    height: int
    K: Array
    dist: Array

    def __post_init__(self) -> None:
        K = np.asarray(self.K, dtype=np.float64)
        d = np.asarray(self.dist, dtype=np.float64).reshape(-1)
        if K.shape != (3, 3):
            raise ValueError(f"camera {self.name!r}: the camera matrix must be 3x3, got shape {K.shape}")
        if d.size not in DIST_COUNTS:
            raise ValueError(f"camera {self.name!r}: {d.size} distortion coefficients; a rig takes "
                             f"{', '.join(map(str, DIST_COUNTS))}")
        object.__setattr__(self, "K", _finite(K, f"camera {self.name!r}'s camera matrix"))
        object.__setattr__(self, "dist", _finite(d, f"camera {self.name!r}'s distortion"))
        for what in ("width", "height"):
            v = getattr(self, what)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or int(v) < 1:
                raise ValueError(f"camera {self.name!r}: {what} must be a positive integer, got {v!r}")
            object.__setattr__(self, what, int(v))

    @property
    def fx(self) -> float:
        return float(self.K[0, 0])

    @property
    def fy(self) -> float:
        return float(self.K[1, 1])

    @property
    def cx(self) -> float:
        return float(self.K[0, 2])

    @property
    def cy(self) -> float:
        return float(self.K[1, 2])

    def dist_padded(self, n: int) -> Array:
        """The coefficients padded with zeros to ``n`` (the same model: missing terms are 0)."""
        if self.dist.size > n:
            raise ValueError(f"camera {self.name!r} has {self.dist.size} distortion coefficients, more than {n}")
        return np.concatenate([self.dist, np.zeros(n - self.dist.size)])


@dataclass(frozen=True)
class Extrinsic:
    """X_b = R·X_a + T: maps points in frame a into frame b (metres)."""

    R: Array
    T: Array

    def __post_init__(self) -> None:
        R = np.asarray(self.R, dtype=np.float64)
        T = np.asarray(self.T, dtype=np.float64).reshape(-1)
        if R.shape != (3, 3) or T.shape != (3,):
            raise ValueError(f"an extrinsic needs R 3x3 and T 3, got shapes {R.shape} and {T.shape}")
        object.__setattr__(self, "R", _finite(R, "R"))
        object.__setattr__(self, "T", _finite(T, "T"))

    @staticmethod
    def identity() -> "Extrinsic":
        return Extrinsic(np.eye(3), np.zeros(3))

    def inverse(self) -> "Extrinsic":
        return Extrinsic(self.R.T, -self.R.T @ self.T)

    def then(self, other: "Extrinsic") -> "Extrinsic":
        """``other ∘ self``: a → b by self, then b → c by other."""
        return Extrinsic(other.R @ self.R, other.R @ self.T + other.T)

    def matrix(self) -> Array:
        """The 4×4 homogeneous transform."""
        m = np.eye(4)
        m[:3, :3] = self.R
        m[:3, 3] = self.T
        return m

    @staticmethod
    def from_matrix(m: Any, what: str = "transform") -> "Extrinsic":
        a = np.asarray(m, dtype=np.float64)
        if a.shape != (4, 4):
            raise ValueError(f"{what} must be a 4x4 matrix, got shape {a.shape}")
        if not np.allclose(a[3], [0.0, 0.0, 0.0, 1.0], rtol=0.0, atol=1e-12):
            raise ValueError(f"{what}'s last row must be [0, 0, 0, 1], got {a[3].tolist()}")
        return Extrinsic(a[:3, :3], a[:3, 3])


@dataclass(frozen=True)
class ImuNoise:
    """The IMU's noise figures as continuous-time densities (rig-file.md's ξ).

    gyro_noise rad/s/√Hz, accel_noise m/s²/√Hz (white noise densities);
    gyro_bias_walk rad/s²/√Hz, accel_bias_walk m/s³/√Hz (bias random walks);
    rate_hz the IMU rate. The discrete σ of one sample is density·√rate_hz
    (white noise) and density/√rate_hz (a bias's step per sample).
    """

    gyro_noise: float
    accel_noise: float
    gyro_bias_walk: float
    accel_bias_walk: float
    rate_hz: float

    def __post_init__(self) -> None:
        for k in ("gyro_noise", "accel_noise", "gyro_bias_walk", "accel_bias_walk", "rate_hz"):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)):
                raise ValueError(f"IMU {k} must be a number, got {v!r}")
            if not (math.isfinite(float(v)) and float(v) > 0.0):
                raise ValueError(f"IMU {k} must be a positive number, got {v!r}")
            object.__setattr__(self, k, float(v))


@dataclass(frozen=True)
class Calibration:
    """Cameras (camera 0 the reference) and the pose of each later camera in the rig's convention.

    ``extrinsics[i - 1]`` maps camera 0's points into camera i: X_i = R·X_0 + T.
    """

    cameras: tuple[CameraModel, ...]
    extrinsics: tuple[Extrinsic, ...] = ()
    imu: ImuNoise | None = None
    #: Free-form figures a format carries beside the model (e.g. OpenCV's RMS), not written to the rig.
    extra: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "cameras", tuple(self.cameras))
        object.__setattr__(self, "extrinsics", tuple(self.extrinsics))
        if not self.cameras:
            raise ValueError("a calibration needs at least one camera")
        if self.extrinsics and len(self.extrinsics) != len(self.cameras) - 1:
            raise ValueError(f"{len(self.cameras)} cameras need {len(self.cameras) - 1} extrinsics, "
                             f"got {len(self.extrinsics)}")

    def relative(self) -> list[Extrinsic]:
        """Per camera n ≥ 1 the transform from camera n−1 into camera n (Kalibr's T_cn_cnm1)."""
        poses = [Extrinsic.identity(), *self.extrinsics]
        return [poses[n - 1].inverse().then(poses[n]) for n in range(1, len(poses))]

    @staticmethod
    def from_relative(cameras: Sequence[CameraModel], chain: Sequence[Extrinsic],
                      imu: ImuNoise | None = None, extra: Mapping[str, Any] | None = None) -> "Calibration":
        """From the transforms camera n−1 → camera n (n ≥ 1)."""
        poses: list[Extrinsic] = []
        cur = Extrinsic.identity()
        for rel in chain:
            cur = cur.then(rel)
            poses.append(cur)
        return Calibration(tuple(cameras), tuple(poses), imu, dict(extra or {}))

    def with_imu(self, imu: ImuNoise | None) -> "Calibration":
        return replace(self, imu=imu)


# --- the rig file -------------------------------------------------------------


def _rig_dict(rig: Any) -> dict[str, Any]:
    from oitrack.offline import rig_json

    return json.loads(rig_json(rig))


def from_rig(rig: Any, where: str = "rig") -> Calibration:
    """The calibration of a rig (a path, JSON text or a dict), validated by the C++ reader first."""
    d = _rig_dict(rig)
    _core.rig_validate(json.dumps(d), where)
    cams = tuple(CameraModel(str(c.get("name", f"camera{i}")), int(c["width"]), int(c["height"]),
                             np.array(c["K"], dtype=np.float64), np.array(c["dist"], dtype=np.float64))
                 for i, c in enumerate(d["cameras"]))
    st = d["stereo"]
    entries = st if isinstance(st, list) else [st]
    ext = tuple(Extrinsic(np.array(e["R"], dtype=np.float64), np.array(e["T"], dtype=np.float64)) for e in entries)
    i = d["imu"]
    imu = ImuNoise(i["gyro_noise"], i["accel_noise"], i["gyro_bias_walk"], i["accel_bias_walk"], i["rate_hz"])
    return Calibration(cams, ext, imu)


def rig_defaults() -> dict[str, Any]:
    """What a new rig gets for the keys a camera calibration cannot know (rig-file.md's
    example sensor unit and noise figures, as ``oitrack calibrate stereo`` fills them)."""
    return {
        "markers": [[0.06, 0.0, 0.02], [-0.03, 0.05, 0.02], [-0.03, -0.05, 0.02]],
        "imu": {"rate_hz": 250.0, "gyro_scale": 0.0012786, "accel_scale": 0.024732, "gyro_noise": 8.7e-4,
                "accel_noise": 0.018, "gyro_bias_walk": 1e-4, "accel_bias_walk": 1e-3},
        "camera": {"rate_hz": 25.0, "pixel_noise": 0.5},
    }


def _camera_json(c: CameraModel, old: Mapping[str, Any] | None, index: int) -> dict[str, Any]:
    """A rig camera; a model without a name (the format has none) keeps the old one, else cam<index>."""
    out = dict(old or {})
    name = c.name or str(out.get("name", f"cam{index}"))
    out.update({"name": name, "width": c.width, "height": c.height,
                "K": [[float(x) for x in row] for row in c.K], "dist": [float(x) for x in c.dist]})
    order = ["name", "width", "height", "K", "dist"]
    return {k: out[k] for k in order + [k for k in out if k not in order]}


def _ext_json(e: Extrinsic) -> dict[str, Any]:
    return {"R": [[float(x) for x in row] for row in e.R], "T": [float(x) for x in e.T]}


def to_rig(cal: Calibration, base: Mapping[str, Any] | None = None, *, camera: int | None = None,
           source: str = "", where: str = "rig") -> dict[str, Any]:
    """A rig dict with ``cal`` written into ``base`` (a rig dict, or None for a new rig).

    All cameras and stereo entries are replaced, unless ``camera`` is given:
    then ``cal``'s single camera replaces that camera's intrinsics only.
    ``cal.imu`` (when present) replaces the IMU's noise figures and rate and
    keeps its scales and ranges. Every other key of ``base`` is kept; a new
    rig gets :func:`rig_defaults` for the keys calibration cannot know, listed
    under ``calibration.defaults``. ``calibration.import`` records ``source``.
    The result is validated (ValueError naming the key).
    """
    rig: dict[str, Any] = dict(base) if base else {"format": "oitrack-rig/1"}
    rig.setdefault("format", "oitrack-rig/1")
    if camera is not None:
        cams = rig.get("cameras")
        if not isinstance(cams, list):
            raise ValueError(f"{where}: the rig has no cameras to update (import a multi-camera calibration first)")
        if len(cal.cameras) != 1:
            raise ValueError(f"--camera replaces one camera, but the file has {len(cal.cameras)}")
        if not 0 <= camera < len(cams):
            raise ValueError(f"--camera {camera}: the rig has cameras 0..{len(cams) - 1}")
        cams = list(cams)
        old = cams[camera] if isinstance(cams[camera], dict) else {}
        cams[camera] = _camera_json(cal.cameras[0], old, camera)
        rig["cameras"] = cams
    elif len(cal.cameras) > 1:
        got = rig.get("cameras")
        old_cams: list[Any] = got if isinstance(got, list) else []
        rig["cameras"] = [_camera_json(c, old_cams[i] if i < len(old_cams) and isinstance(old_cams[i], dict) else None, i)
                          for i, c in enumerate(cal.cameras)]
        if len(cal.extrinsics) != len(cal.cameras) - 1:
            raise ValueError("the file has cameras but not their poses relative to each other")
        ext = [_ext_json(e) for e in cal.extrinsics]
        rig["stereo"] = ext[0] if len(ext) == 1 else ext
    elif cal.imu is None:
        raise ValueError("a single camera cannot make a rig: name the rig camera it replaces (--camera INDEX)")
    scales_filled = []
    if cal.imu is not None:
        if not isinstance(rig.get("imu"), dict):
            scales_filled = ["imu.gyro_scale", "imu.accel_scale"]  # the noise file has no count scales
        imu = dict(rig["imu"]) if isinstance(rig.get("imu"), dict) else dict(rig_defaults()["imu"])
        imu.update({"rate_hz": cal.imu.rate_hz, "gyro_noise": cal.imu.gyro_noise, "accel_noise": cal.imu.accel_noise,
                    "gyro_bias_walk": cal.imu.gyro_bias_walk, "accel_bias_walk": cal.imu.accel_bias_walk})
        rig["imu"] = imu
    filled = [k for k in rig_defaults() if k not in rig]
    for k in filled:
        rig[k] = rig_defaults()[k]
    filled += scales_filled
    if filled or source:
        calib = dict(rig["calibration"]) if isinstance(rig.get("calibration"), dict) else {}
        if source:
            calib["import"] = source
        if filled:
            calib["defaults"] = list(dict.fromkeys([*calib.get("defaults", []), *filled]))
        rig["calibration"] = calib
    order = ["format", "cameras", "stereo", "markers", "imu", "camera", "gravity"]
    rig = {k: rig[k] for k in order if k in rig} | {k: v for k, v in rig.items() if k not in order and k != "calibration"} \
        | ({"calibration": rig["calibration"]} if "calibration" in rig else {})
    _core.rig_validate(json.dumps(rig), where)
    return rig
