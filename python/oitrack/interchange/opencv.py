"""OpenCV FileStorage YAML: the files OpenCV's calibration samples write.

Two layouts, both as OpenCV writes them (``%YAML:1.0``, matrices as
``!!opencv-matrix`` {rows, cols, dt, data}):

- **stereo** (``samples/cpp/stereo_calib.cpp``'s ``intrinsics.yml`` and
  ``extrinsics.yml`` in one file): ``M1``, ``D1``, ``M2``, ``D2`` (camera
  matrix and distortion of camera 1 and 2), ``R`` (3×3), ``T`` (3×1) as
  ``cv::stereoCalibrate`` returns them: X₂ = R·X₁ + T, camera 1's points into
  camera 2. OpenCV's camera 1 is the rig's camera 0 (its ``imagePoints1``),
  so R and T are the rig's ``stereo.R`` / ``stereo.T`` unchanged. A rig with
  more cameras adds ``Mn``, ``Dn`` and ``R_1n``, ``T_1n`` (camera 1 into
  camera n) for n ≥ 3. Image sizes: ``image_width`` / ``image_height``,
  and ``image_widthN`` / ``image_heightN`` for a camera N whose size differs.
  Other keys (stereoRectify's R1 R2 P1 P2 Q, ``rms``, …) are ignored on
  reading.
- **mono** (``samples/cpp/calibration.cpp``): ``camera_matrix``,
  ``distortion_coefficients``, ``image_width``, ``image_height``.

Reading also takes ``K1``/``cameraMatrix1`` for ``M1`` and ``distCoeffs1``
for ``D1``.
"""
from __future__ import annotations

import os
from typing import Any, Mapping

import numpy as np
from numpy.typing import NDArray

from oitrack.interchange._model import Calibration, CameraModel, Extrinsic
from oitrack.interchange._yaml import fmt_float, integer, load, read_text

__all__ = ["read", "write", "dumps", "loads"]

_M = ("M{n}", "K{n}", "cameraMatrix{n}")
_D = ("D{n}", "distCoeffs{n}")


def _get(d: Mapping[str, Any], names: tuple[str, ...], n: int) -> Any:
    for pat in names:
        k = pat.format(n=n)
        if k in d:
            return d[k]
    return None


def _mat(v: Any, shape: tuple[int, int] | None, what: str, where: str) -> NDArray[np.float64]:
    if not isinstance(v, np.ndarray):
        raise ValueError(f"{where}: {what} must be an !!opencv-matrix, got {v!r}")
    if shape is not None and v.shape != shape:
        raise ValueError(f"{where}: {what} must be {shape[0]}x{shape[1]}, got {v.shape[0]}x{v.shape[1]}")
    return v


def _dist(v: Any, what: str, where: str) -> NDArray[np.float64]:
    a = _mat(v, None, what, where)
    if 1 not in a.shape:
        raise ValueError(f"{where}: {what} must be a 1xN or Nx1 matrix, got {a.shape[0]}x{a.shape[1]}")
    return a.reshape(-1)


def _size(d: Mapping[str, Any], n: int, size: tuple[int, int] | None, where: str) -> tuple[int, int]:
    for wk, hk in ((f"image_width{n}", f"image_height{n}"), ("image_width", "image_height")):
        if wk in d and hk in d:
            return integer(d[wk], f"{where}: {wk}"), integer(d[hk], f"{where}: {hk}")
    for key in ("image_size", "imageSize"):
        if key in d:
            v = d[key]
            if isinstance(v, np.ndarray):
                v = v.reshape(-1).tolist()
            if isinstance(v, list) and len(v) == 2:
                return integer(v[0], f"{where}: {key}[0]"), integer(v[1], f"{where}: {key}[1]")
            raise ValueError(f"{where}: {key} must be [width, height], got {v!r}")
    if size is not None:
        return size
    raise ValueError(f"{where}: no image size (image_width, image_height): give it as --size WxH")


def loads(text: str, where: str = "OpenCV file", size: tuple[int, int] | None = None) -> Calibration:
    """A :class:`Calibration` from FileStorage YAML text (stereo or mono layout).

    ``size`` (width, height) is used when the file has no image size.
    """
    d = load(text, where)
    if not isinstance(d, dict):
        raise ValueError(f"{where}: not an OpenCV FileStorage file (no top-level mapping)")
    if "camera_matrix" in d:
        K = _mat(d["camera_matrix"], (3, 3), "camera_matrix", where)
        if "distortion_coefficients" not in d:
            raise ValueError(f"{where}: camera_matrix without distortion_coefficients")
        dist = _dist(d["distortion_coefficients"], "distortion_coefficients", where)
        w, h = _size(d, 1, size, where)
        return Calibration((_camera("", w, h, K, dist, where, "the camera"),))
    if _get(d, _M, 1) is None:
        raise ValueError(f"{where}: neither a stereo calibration (M1, D1, M2, D2, R, T) nor a mono one "
                         f"(camera_matrix, distortion_coefficients)")
    cams: list[CameraModel] = []
    n = 1
    while (m := _get(d, _M, n)) is not None:
        dv = _get(d, _D, n)
        if dv is None:
            raise ValueError(f"{where}: M{n} without D{n} (camera {n}'s distortion)")
        w, h = _size(d, n, size, where)
        cams.append(_camera("", w, h, _mat(m, (3, 3), f"M{n}", where), _dist(dv, f"D{n}", where), where,
                            f"camera {n}"))
        n += 1
    if len(cams) == 1:
        return Calibration(tuple(cams))
    ext: list[Extrinsic] = []
    for n in range(2, len(cams) + 1):
        rk, tk = ("R", "T") if n == 2 else (f"R_1{n}", f"T_1{n}")
        if rk not in d or tk not in d:
            raise ValueError(f"{where}: camera {n} has no {rk} and {tk} (its pose relative to camera 1)")
        R = _mat(d[rk], (3, 3), rk, where)
        T = _mat(d[tk], None, tk, where)
        if T.size != 3 or 1 not in T.shape:
            raise ValueError(f"{where}: {tk} must be 3x1, got {T.shape[0]}x{T.shape[1]}")
        ext.append(Extrinsic(R, T.reshape(3)))
    return Calibration(tuple(cams), tuple(ext))


def _camera(name: str, w: int, h: int, K: NDArray[np.float64], dist: NDArray[np.float64], where: str,
            what: str) -> CameraModel:
    try:
        return CameraModel(name, w, h, K, dist)
    except ValueError as exc:
        raise ValueError(f"{where}: {what}: {str(exc).split(': ', 1)[-1]}") from None


def read(path: str | os.PathLike[str], size: tuple[int, int] | None = None) -> Calibration:
    """Read an OpenCV FileStorage YAML file (see the module's layouts)."""
    return loads(read_text(path, "OpenCV YAML"), str(path), size)


def _matrix_text(name: str, a: NDArray[np.float64]) -> str:
    rows, cols = a.shape
    items = [fmt_float(x) for x in a.reshape(-1)]
    lines: list[str] = []
    cur = "   data: [ "
    for i, it in enumerate(items):
        piece = it + (", " if i + 1 < len(items) else " ]")
        if len(cur) + len(piece) > 78 and not cur.endswith("[ "):
            lines.append(cur.rstrip())
            cur = "       "
        cur += piece
    lines.append(cur)
    return f"{name}: !!opencv-matrix\n   rows: {rows}\n   cols: {cols}\n   dt: d\n" + "\n".join(lines) + "\n"


def _opencv_dist(c: CameraModel) -> NDArray[np.float64]:
    """A rig camera without distortion terms is written with OpenCV's five, all zero (the same model)."""
    return c.dist if c.dist.size else np.zeros(5)


def _scalar(v: Any) -> str | None:
    if isinstance(v, bool):
        return None
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return fmt_float(v)
    return None


def dumps(cal: Calibration, camera: int | None = None) -> str:
    """FileStorage YAML text: the stereo layout, or the mono layout of ``camera`` (or of a one-camera calibration).

    Scalars in ``cal.extra`` (numbers only, e.g. ``rms``) are written as top-level keys too.
    """
    out = ["%YAML:1.0", "---"]
    if camera is not None or len(cal.cameras) == 1:
        i = 0 if camera is None else camera
        if not 0 <= i < len(cal.cameras):
            raise ValueError(f"--camera {i}: the calibration has cameras 0..{len(cal.cameras) - 1}")
        c = cal.cameras[i]
        body = (f"image_width: {c.width}\nimage_height: {c.height}\n" + _matrix_text("camera_matrix", c.K)
                + _matrix_text("distortion_coefficients", _opencv_dist(c).reshape(-1, 1)))
    else:
        c0 = cal.cameras[0]
        body = f"image_width: {c0.width}\nimage_height: {c0.height}\n"
        for n, c in enumerate(cal.cameras, start=1):
            if (c.width, c.height) != (c0.width, c0.height):
                body += f"image_width{n}: {c.width}\nimage_height{n}: {c.height}\n"
        for n, c in enumerate(cal.cameras, start=1):
            body += _matrix_text(f"M{n}", c.K) + _matrix_text(f"D{n}", _opencv_dist(c).reshape(1, -1))
        for n, e in enumerate(cal.extrinsics, start=2):
            rk, tk = ("R", "T") if n == 2 else (f"R_1{n}", f"T_1{n}")
            body += _matrix_text(rk, e.R) + _matrix_text(tk, e.T.reshape(3, 1))
    for k, v in cal.extra.items():
        s = _scalar(v)
        if s is not None:
            body += f"{k}: {s}\n"
    return "\n".join(out) + "\n" + body
