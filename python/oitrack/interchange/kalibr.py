"""Kalibr's ``camchain.yaml`` and ``imu.yaml``.

camchain: one entry ``camN`` per camera, N = 0, 1, …::

    cam1:
      T_cn_cnm1:                 # 4x4: camera N-1's points into camera N
      - [r11, r12, r13, t1]
      - ...
      camera_model: pinhole
      intrinsics: [fu, fv, pu, pv]
      distortion_model: radtan
      distortion_coeffs: [k1, k2, r1, r2]
      resolution: [width, height]
      rostopic: /cam1/image_raw

``T_cn_cnm1`` chains the cameras: X_N = T_cn_cnm1 · X_{N-1}. The rig keeps
each camera's pose relative to camera 0 (X_i = R·X_0 + T), so a rig camera
i is the product of the chain's links 1 … i; with two cameras T_c1_c0 is
[R T] itself. Kalibr's radtan [k1, k2, r1, r2] are OpenCV's k1 k2 p1 p2:
a rig camera with a non-zero k3 or more terms has no Kalibr radtan
equivalent and is refused; one without distortion terms is written as
radtan zeros. Only ``pinhole`` with ``radtan`` or ``none`` is read
(``equidistant``, ``fov`` and the omni models are not pinhole-OpenCV
models). ``T_cam_imu`` (camchain-imucam.yaml) and ``timeshift_cam_imu`` are
ignored: the rig has no fixed camera-IMU transform (that is the tracked
pose). The camera's rig name travels in ``rostopic`` (``/NAME/image_raw``).

imu.yaml (flat, as Kalibr's input; Kalibr's results nest it under ``imu0``,
which is read too)::

    accelerometer_noise_density: 0.018   # m/s^2/sqrt(Hz)  = rig imu.accel_noise
    accelerometer_random_walk: 0.001     # m/s^3/sqrt(Hz)  = rig imu.accel_bias_walk
    gyroscope_noise_density: 0.00087     # rad/s/sqrt(Hz)  = rig imu.gyro_noise
    gyroscope_random_walk: 0.0001        # rad/s^2/sqrt(Hz) = rig imu.gyro_bias_walk
    update_rate: 250.0                   # Hz              = rig imu.rate_hz

Both Kalibr and the rig keep continuous-time densities, so the figures map
one to one (Kalibr discretises with update_rate: σ_d = density·√rate for the
white noise, density/√rate for a bias's step).
"""
from __future__ import annotations

import os
import re
from typing import Any

import numpy as np

from oitrack.interchange._model import Calibration, CameraModel, Extrinsic, ImuNoise
from oitrack.interchange._yaml import dump_plain, fmt_float, integer, load, matrix, number, read_text

__all__ = ["read_camchain", "write_camchain", "camchain_loads", "camchain_dumps", "read_imu", "imu_loads",
           "imu_dumps", "IMU_KEYS"]

_CAM = re.compile(r"^cam(\d+)$")
_TOPIC = re.compile(r"^/([^/]+)/image_raw$")

#: Kalibr imu.yaml key → ImuNoise field (the rig's imu.* key of the same name).
IMU_KEYS: dict[str, str] = {
    "accelerometer_noise_density": "accel_noise",
    "accelerometer_random_walk": "accel_bias_walk",
    "gyroscope_noise_density": "gyro_noise",
    "gyroscope_random_walk": "gyro_bias_walk",
    "update_rate": "rate_hz",
}


def camchain_loads(text: str, where: str = "camchain.yaml") -> Calibration:
    d = load(text, where)
    if not isinstance(d, dict):
        raise ValueError(f"{where}: not a Kalibr camchain (no top-level mapping)")
    found = sorted((int(m.group(1)), k) for k in d if isinstance(k, str) and (m := _CAM.match(k)))
    if not found:
        raise ValueError(f"{where}: not a Kalibr camchain: no cam0, cam1, … entries")
    idx = [n for n, _ in found]
    if idx != list(range(len(idx))):
        raise ValueError(f"{where}: the cameras must be cam0 … cam{len(idx) - 1} without gaps, got "
                         f"{', '.join(k for _, k in found)}")
    cams: list[CameraModel] = []
    chain: list[Extrinsic] = []
    for n, key in found:
        c = d[key]
        w = f"{where}: {key}"
        if not isinstance(c, dict):
            raise ValueError(f"{w}: must be a mapping")
        model = c.get("camera_model", "pinhole")
        if model != "pinhole":
            raise ValueError(f"{w}: camera_model {model!r} is not supported (only pinhole)")
        for k in ("intrinsics", "resolution"):
            if k not in c:
                raise ValueError(f"{w}: {k} is missing")
        fu, fv, pu, pv = matrix(c["intrinsics"], (4,), f"{w}: intrinsics")
        res = c["resolution"]
        if not isinstance(res, list) or len(res) != 2:
            raise ValueError(f"{w}: resolution must be [width, height], got {res!r}")
        width, height = integer(res[0], f"{w}: resolution[0]"), integer(res[1], f"{w}: resolution[1]")
        dm = c.get("distortion_model", "none")
        if dm == "radtan":
            dist = matrix(c.get("distortion_coeffs"), (4,), f"{w}: distortion_coeffs (radtan: k1 k2 r1 r2)")
        elif dm == "none":
            dist = np.zeros(0)
        else:
            raise ValueError(f"{w}: distortion_model {dm!r} is not supported (radtan or none; "
                             f"{dm} is not an OpenCV pinhole model)")
        topic = c.get("rostopic")
        m = _TOPIC.match(topic) if isinstance(topic, str) else None
        K = np.array([[fu, 0.0, pu], [0.0, fv, pv], [0.0, 0.0, 1.0]])
        try:
            cams.append(CameraModel(m.group(1) if m else "", width, height, K, dist))
        except ValueError as exc:
            raise ValueError(f"{w}: {str(exc).split(': ', 1)[-1]}") from None
        if n >= 1:
            if "T_cn_cnm1" not in c:
                raise ValueError(f"{w}: T_cn_cnm1 is missing (cam{n - 1}'s points into {key})")
            chain.append(Extrinsic.from_matrix(matrix(c["T_cn_cnm1"], (4, 4), f"{w}: T_cn_cnm1"),
                                               f"{w}: T_cn_cnm1"))
    return Calibration.from_relative(cams, chain)


def read_camchain(path: str | os.PathLike[str]) -> Calibration:
    """Read a Kalibr camchain.yaml (or camchain-imucam.yaml)."""
    return camchain_loads(read_text(path, "Kalibr camchain"), str(path))


def _radtan(c: CameraModel, n: int) -> list[float]:
    d = c.dist
    if d.size > 4 and np.any(d[4:] != 0.0):
        names = ["k3", "k4", "k5", "k6", "s1", "s2", "s3", "s4", "tau_x", "tau_y"]
        bad = [f"{names[i - 4]} = {d[i]:.6g}" for i in range(4, d.size) if d[i] != 0.0]
        raise ValueError(f"camera {n} ({c.name}) has {', '.join(bad)}: Kalibr's radtan model has only k1 k2 p1 p2 "
                         f"(export to OpenCV instead, or calibrate with k3 fixed at 0)")
    return [float(x) for x in c.dist_padded(max(4, d.size))[:4]]


def camchain_dumps(cal: Calibration) -> str:
    if len(cal.cameras) < 1:
        raise ValueError("no cameras to write")
    out: dict[str, Any] = {}
    chain = cal.relative() if len(cal.cameras) > 1 else []
    for n, c in enumerate(cal.cameras):
        entry: dict[str, Any] = {}
        if n >= 1:
            entry["T_cn_cnm1"] = [[float(x) for x in row] for row in chain[n - 1].matrix()]
        entry["camera_model"] = "pinhole"
        entry["intrinsics"] = [c.fx, c.fy, c.cx, c.cy]
        entry["distortion_model"] = "radtan"
        entry["distortion_coeffs"] = _radtan(c, n)
        entry["resolution"] = [c.width, c.height]
        entry["rostopic"] = f"/{c.name or f'cam{n}'}/image_raw"
        if len(cal.cameras) > 1:
            entry["cam_overlaps"] = [m for m in range(len(cal.cameras)) if m != n]
        out[f"cam{n}"] = entry
    return dump_plain(out)


def write_camchain(cal: Calibration, path: str | os.PathLike[str]) -> None:
    from oitrack.calibrate import write_text

    write_text(path, camchain_dumps(cal))


def imu_loads(text: str, where: str = "imu.yaml") -> ImuNoise:
    d = load(text, where)
    if isinstance(d, dict) and "imu0" in d and isinstance(d["imu0"], dict):
        d = d["imu0"]
    if not isinstance(d, dict):
        raise ValueError(f"{where}: not a Kalibr imu.yaml (no top-level mapping)")
    missing = [k for k in IMU_KEYS if k not in d]
    if missing:
        raise ValueError(f"{where}: not a Kalibr imu.yaml: {', '.join(missing)} missing")
    vals = {field: number(d[k], f"{where}: {k}") for k, field in IMU_KEYS.items()}
    for k, field in IMU_KEYS.items():
        if not vals[field] > 0.0:
            raise ValueError(f"{where}: {k} must be positive, got {d[k]!r}")
    return ImuNoise(**vals)


def read_imu(path: str | os.PathLike[str]) -> ImuNoise:
    """Read a Kalibr imu.yaml (the noise model Kalibr takes as input)."""
    return imu_loads(read_text(path, "Kalibr imu.yaml"), str(path))


def imu_dumps(imu: ImuNoise, rostopic: str = "/imu0") -> str:
    lines = ["# Kalibr IMU noise model, continuous-time densities (written by oitrack from the rig's imu)"]
    units = {"accelerometer_noise_density": "m/s^2/sqrt(Hz)", "accelerometer_random_walk": "m/s^3/sqrt(Hz)",
             "gyroscope_noise_density": "rad/s/sqrt(Hz)", "gyroscope_random_walk": "rad/s^2/sqrt(Hz)",
             "update_rate": "Hz"}
    for k, field in IMU_KEYS.items():
        lines.append(f"{k}: {fmt_float(getattr(imu, field))}  # {units[k]}, rig imu.{field}")
    lines.append(f"rostopic: {rostopic}")
    return "\n".join(lines) + "\n"
