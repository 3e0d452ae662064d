"""Calibration interchange: OpenCV FileStorage YAML, Kalibr camchain/imu YAML, ROS camera_info.

Every format goes through one typed model, :class:`Calibration` (cameras,
their poses relative to camera 0 in the rig's convention X_i = R·X_0 + T,
optional IMU noise densities). One module per format:

- :mod:`oitrack.interchange.opencv`: ``stereoCalibrate``'s M1 D1 M2 D2 R T
  (camera 1 = the rig's camera 0, so R, T are the rig's stereo unchanged), or
  a mono camera_matrix / distortion_coefficients file;
- :mod:`oitrack.interchange.kalibr`: camchain.yaml (T_cn_cnm1 maps camera
  n−1's points into camera n) and imu.yaml (densities = the rig's figures);
- :mod:`oitrack.interchange.ros`: one camera's camera_info YAML.

:func:`read` / :func:`dumps` / :func:`write` by format name, and
:func:`import_into_rig` / :func:`export_rig` for rig files. The YAML needs
the ``interchange`` extra (PyYAML).
"""
from __future__ import annotations

import json
import os
from typing import Any, Literal, Mapping

from oitrack.interchange import kalibr, opencv, ros
from oitrack.interchange._model import (Calibration, CameraModel, Extrinsic, ImuNoise, from_rig, rig_defaults,
                                        to_rig)

__all__ = ["Calibration", "CameraModel", "Extrinsic", "ImuNoise", "Format", "FORMATS", "from_rig", "to_rig",
           "rig_defaults", "read", "dumps", "write", "import_into_rig", "export_rig", "opencv", "kalibr", "ros"]

Format = Literal["opencv", "kalibr", "kalibr-imu", "ros"]
#: The format names (CLI ``--format``): what each file holds.
FORMATS: dict[str, str] = {
    "opencv": "OpenCV FileStorage YAML: stereo M1 D1 M2 D2 R T, or mono camera_matrix distortion_coefficients",
    "kalibr": "Kalibr camchain.yaml: cam0, cam1, ... with T_cn_cnm1",
    "kalibr-imu": "Kalibr imu.yaml: noise densities, random walks, update_rate",
    "ros": "ROS camera_info YAML: one camera",
}


def _check(fmt: str) -> None:
    if fmt not in FORMATS:
        raise ValueError(f"unknown calibration format {fmt!r} (expected one of {', '.join(FORMATS)})")


def read(fmt: Format | str, path: str | os.PathLike[str], *, size: tuple[int, int] | None = None) -> Calibration:
    """Read a camera calibration file (``opencv``, ``kalibr``, ``ros``; an imu.yaml: :func:`kalibr.read_imu`).

    ``size`` (width, height) stands in for an OpenCV file without an image size."""
    _check(fmt)
    if fmt == "opencv":
        return opencv.read(path, size)
    if fmt == "kalibr":
        return kalibr.read_camchain(path)
    if fmt == "ros":
        return ros.read(path)
    raise ValueError("kalibr-imu holds no cameras: read it with oitrack.interchange.kalibr.read_imu")


def dumps(fmt: Format | str, cal: Calibration, *, camera: int | None = None) -> str:
    """The text of ``cal`` in a format (``camera``: the one camera of a mono OpenCV or ROS file)."""
    _check(fmt)
    if fmt == "opencv":
        return opencv.dumps(cal, camera)
    if fmt == "kalibr":
        if camera is not None:
            return kalibr.camchain_dumps(Calibration((_pick(cal, camera),)))
        return kalibr.camchain_dumps(cal)
    if fmt == "ros":
        if camera is None and len(cal.cameras) > 1:
            raise ValueError("a ROS camera_info holds one camera: choose it with --camera INDEX")
        return ros.dumps(cal, camera or 0)
    if cal.imu is None:
        raise ValueError("the calibration has no IMU noise figures to write")
    return kalibr.imu_dumps(cal.imu)


def _pick(cal: Calibration, camera: int) -> CameraModel:
    if not 0 <= camera < len(cal.cameras):
        raise ValueError(f"--camera {camera}: the calibration has cameras 0..{len(cal.cameras) - 1}")
    return cal.cameras[camera]


def write(fmt: Format | str, cal: Calibration, path: str | os.PathLike[str], *, camera: int | None = None) -> None:
    """Write ``cal`` to ``path`` in a format (atomically)."""
    from oitrack.calibrate import write_text

    write_text(path, dumps(fmt, cal, camera=camera))


def import_into_rig(fmt: Format | str, path: str | os.PathLike[str], base: Mapping[str, Any] | None = None, *,
                    camera: int | None = None, size: tuple[int, int] | None = None,
                    imu: str | os.PathLike[str] | None = None, where: str = "rig") -> dict[str, Any]:
    """A rig dict: ``base`` (None: a new rig) with the calibration in ``path`` written into it.

    ``camera`` replaces one camera's intrinsics with a one-camera file (mono
    OpenCV, ROS); ``imu`` a Kalibr imu.yaml whose figures go into ``imu``.
    """
    _check(fmt)
    if fmt == "kalibr-imu":
        if camera is not None or imu is not None:
            raise ValueError("--camera and --imu do not apply to a kalibr-imu file")
        noise = kalibr.read_imu(path)
        if base is None:
            raise ValueError("an IMU noise file alone cannot make a rig: import it into an existing rig (--rig)")
        return _imu_only(base, noise, str(path), where)
    cal = read(fmt, path, size=size)
    if imu is not None:
        cal = cal.with_imu(kalibr.read_imu(imu))
    if camera is None and len(cal.cameras) == 1:
        raise ValueError(f"{path} holds one camera: name the rig camera it replaces with --camera INDEX")
    if camera is not None and base is None:
        raise ValueError("--camera replaces a camera of an existing rig: give it with --rig")
    src = f"{fmt}: {os.fspath(path)}" + (f", kalibr-imu: {os.fspath(imu)}" if imu is not None else "")
    return to_rig(cal, base, camera=camera, source=src, where=where)


def _imu_only(base: Mapping[str, Any], noise: ImuNoise, src: str, where: str) -> dict[str, Any]:
    rig = dict(base)
    imu = dict(rig["imu"]) if isinstance(rig.get("imu"), dict) else dict(rig_defaults()["imu"])
    imu.update({"rate_hz": noise.rate_hz, "gyro_noise": noise.gyro_noise, "accel_noise": noise.accel_noise,
                "gyro_bias_walk": noise.gyro_bias_walk, "accel_bias_walk": noise.accel_bias_walk})
    rig["imu"] = imu
    cal = dict(rig["calibration"]) if isinstance(rig.get("calibration"), dict) else {}
    cal["import"] = f"kalibr-imu: {src}"
    rig["calibration"] = cal
    from oitrack import _core

    _core.rig_validate(json.dumps(rig), where)
    return rig


def export_rig(fmt: Format | str, rig: Any, path: str | os.PathLike[str], *, camera: int | None = None,
               where: str = "rig") -> None:
    """Write a rig's calibration (a path, JSON text or a dict) to ``path`` in a format."""
    write(fmt, from_rig(rig, where), path, camera=camera)
