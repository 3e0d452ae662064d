"""ROS ``camera_info`` YAML (camera_calibration_parsers' format, ROS 1 and 2).

One camera per file::

    image_width: 640
    image_height: 480
    camera_name: cam0
    camera_matrix: {rows: 3, cols: 3, data: [fx, 0, cx, 0, fy, cy, 0, 0, 1]}
    distortion_model: plumb_bob            # k1 k2 t1 t2 k3 (rational_polynomial: + k4 k5 k6)
    distortion_coefficients: {rows: 1, cols: 5, data: [...]}
    rectification_matrix: {rows: 3, cols: 3, data: [identity]}
    projection_matrix: {rows: 3, cols: 4, data: [K | 0]}

A camera_info describes one camera; the pose between cameras is not in it
(a stereo pair's rectification_matrix and projection_matrix belong to a
rectification). Writing gives the unrectified camera: R = I, P = [K | 0].
Reading takes the size, camera matrix and distortion; R and P are ignored.
``plumb_bob`` holds rig cameras with 0, 4 or 5 terms (written as 5),
``rational_polynomial`` those with 8; ``equidistant`` (fisheye) is refused.
"""
from __future__ import annotations

import os
from typing import Any

import numpy as np

from oitrack.interchange._model import Calibration, CameraModel
from oitrack.interchange._yaml import dump_plain, integer, load, matrix, opencv_matrix, read_text

__all__ = ["read", "loads", "dumps", "MODELS"]

#: distortion_model → the coefficient counts it takes.
MODELS: dict[str, tuple[int, ...]] = {"plumb_bob": (4, 5), "rational_polynomial": (8,)}


def _rc(d: Any, key: str, shape: tuple[int, int], where: str) -> np.ndarray:
    if key not in d:
        raise ValueError(f"{where}: {key} is missing")
    v = d[key]
    if isinstance(v, dict):
        a = opencv_matrix({"dt": "d", **v}, f"{where}: {key}")
    else:
        a = matrix(v, (-1,), f"{where}: {key}")
    if shape[0] > 0 and a.size != shape[0] * shape[1]:
        raise ValueError(f"{where}: {key} must be {shape[0]}x{shape[1]}, got {a.size} numbers")
    return a.reshape(-1)


def loads(text: str, where: str = "camera_info") -> Calibration:
    d = load(text, where)
    if not isinstance(d, dict) or "camera_matrix" not in d:
        raise ValueError(f"{where}: not a ROS camera_info YAML (no camera_matrix)")
    for k in ("image_width", "image_height"):
        if k not in d:
            raise ValueError(f"{where}: {k} is missing")
    w, h = integer(d["image_width"], f"{where}: image_width"), integer(d["image_height"], f"{where}: image_height")
    K = _rc(d, "camera_matrix", (3, 3), where).reshape(3, 3)
    model = d.get("distortion_model", "plumb_bob")
    if model not in MODELS:
        raise ValueError(f"{where}: distortion_model {model!r} is not supported ({', '.join(MODELS)})")
    dist = _rc(d, "distortion_coefficients", (0, 0), where)
    if dist.size not in MODELS[model]:
        raise ValueError(f"{where}: {model} takes {' or '.join(map(str, MODELS[model]))} distortion coefficients, "
                         f"got {dist.size}")
    name = d.get("camera_name", "")
    try:
        cam = CameraModel(str(name) if name is not None else "", w, h, K, dist)
    except ValueError as exc:
        raise ValueError(f"{where}: {str(exc).split(': ', 1)[-1]}") from None
    return Calibration((cam,))


def read(path: str | os.PathLike[str]) -> Calibration:
    return loads(read_text(path, "ROS camera_info"), str(path))


def _block(rows: int, cols: int, data: Any) -> dict[str, Any]:
    return {"rows": rows, "cols": cols, "data": [float(x) for x in np.asarray(data, dtype=np.float64).reshape(-1)]}


def dumps(cal: Calibration, camera: int = 0) -> str:
    if not 0 <= camera < len(cal.cameras):
        raise ValueError(f"--camera {camera}: the calibration has cameras 0..{len(cal.cameras) - 1}")
    c = cal.cameras[camera]
    d = c.dist
    if d.size in (0, 4, 5):
        model, coeffs = "plumb_bob", c.dist_padded(5)
    elif d.size == 8:
        model, coeffs = "rational_polynomial", d
    elif not np.any(d[8:] != 0.0):
        model, coeffs = "rational_polynomial", d[:8]
    else:
        raise ValueError(f"camera {camera} ({c.name}) has thin-prism or tilt terms (s1..s4, tau): "
                         f"a ROS camera_info cannot hold them (export to OpenCV instead)")
    P = np.hstack([c.K, np.zeros((3, 1))])
    out = {"image_width": c.width, "image_height": c.height, "camera_name": c.name or f"cam{camera}",
           "camera_matrix": _block(3, 3, c.K), "distortion_model": model,
           "distortion_coefficients": _block(1, int(coeffs.size), coeffs),
           "rectification_matrix": _block(3, 3, np.eye(3)), "projection_matrix": _block(3, 4, P)}
    return dump_plain(out)
