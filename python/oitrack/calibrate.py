"""Calibrate cameras and the stereo rig with OpenCV, from chessboard images or blob point lists.

Sub-commands::

    oitrack calibrate mono   --images 'DIR/left*.jpg' --board 9x6 --square 0.025 --out cam.json
    oitrack calibrate stereo --cam0 'DIR/right*.jpg' --cam1 'DIR/left*.jpg' --board 9x6 --square 0.025 --out rig.json
    oitrack calibrate points --csv views.csv --target target.csv --out cam.json [--camera ID]
    oitrack calibrate points --stereo --csv views.csv --target target.csv --out rig.json [--cam0 ID --cam1 ID]
    oitrack calibrate points --stereo --record target.bin --target target.csv --out rig.json [--save-csv views.csv]
    oitrack calibrate sensor-unit --rig rig.json --recording rotations.bin [--out rig.json]
    oitrack calibrate gravity --rig rig.json --recording rest.bin [--recording rest2.bin ...] [--start S --end S] [--out rig.json]

``mono`` writes ``{"camera": {name, width, height, K, dist}, "calibration": {...}}``.
``stereo`` and ``points --stereo`` write a rig file (``oitrack-rig/1``) whose
camera 0 is ``--cam0``, with ``stereo.R``/``stereo.T`` camera 0's pose in
camera 1 (X1 = R X0 + T, in the unit of ``--square`` / the target, metres).
An existing ``--out`` rig is updated: only ``cameras``, ``stereo`` and
``calibration`` are replaced, every other key is kept. A new rig gets the
defaults of rig-file.md's example for the keys calibration cannot know
(``markers``, ``imu``, ``camera``), listed under ``calibration.defaults``:
replace them with the real sensor unit's figures.

``sensor-unit`` (the paper's "more precise calibration of the sensor unit")
estimates where the markers are in the IMU body frame from a wire-stream
recording in which the unit is turned about varied axes in view of both
cameras; it writes them to the rig's ``markers`` and its figures (biases,
residuals) under ``calibration.sensor_unit``. ``gravity`` estimates the rig's
``gravity`` (camera 0's frame) from a recording with the unit at rest, and
keeps its figures under ``calibration.gravity``; rests in three or more
orientations give the accelerometer bias as well. Both update the rig in place
unless ``--out`` names another file, keeping every other key.

Point lists (the paper's Wiimote sensors report blob coordinates, not
images) are CSV ``view,camera,point,x,y`` (pixels), with a target file of the
planar target's points ``x,y[,z]`` in metres, one row per ``point`` index, or
inline ``'x,y;x,y;x,y;x,y'``; see calibration/point_list.hpp for the details.
``--record`` makes the point list from a recording of the target moved in
front of the cameras, labelling its blobs by the target's geometry
(target_views.py).
"""
from __future__ import annotations

import argparse
import glob
import json
import math
import os
import re
import sys
import tempfile
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from oitrack import _core, target_views

# Named switches for the common OpenCV calibrateCamera flags.
_FLAG_SWITCHES: list[tuple[str, str, str]] = [
    ("--fix-aspect-ratio", "FIX_ASPECT_RATIO", "keep fx/fy fixed (fx = fy for a new calibration)"),
    ("--fix-principal-point", "FIX_PRINCIPAL_POINT", "keep the principal point at the image centre"),
    ("--zero-tangent-dist", "ZERO_TANGENT_DIST", "p1 = p2 = 0"),
    ("--fix-k3", "FIX_K3", "k3 = 0"),
    ("--rational-model", "RATIONAL_MODEL", "8 coefficients (k4 k5 k6 too)"),
]


def _pair(text: str, what: str, example: str) -> tuple[int, int]:
    m = re.fullmatch(r"\s*(\d+)\s*[xX×,]\s*(\d+)\s*", text or "")
    if not m:
        raise ValueError(f"{what} must be two integers like {example}, got {text!r}")
    return int(m.group(1)), int(m.group(2))


def parse_board(text: str) -> tuple[int, int]:
    """'9x6' → (9, 6): inner corners, columns × rows."""
    return _pair(text, "--board (inner corners, columns x rows)", "9x6")


def parse_size(text: str, what: str = "--size") -> tuple[int, int]:
    """'1024x768' → (1024, 768) pixels."""
    return _pair(text, f"{what} (image width x height in pixels)", "1024x768")


def expand_images(patterns: Sequence[str], option: str) -> list[str]:
    """Each pattern is a glob or a path (a shell may have expanded the glob
    already); returns the sorted, de-duplicated matches."""
    out: list[str] = []
    for pat in patterns:
        if re.search(r"[*?[]", pat):
            hits = sorted(p for p in glob.glob(pat) if os.path.isfile(p))
            if not hits:
                raise ValueError(f"no images match {pat!r} ({option}): check the folder and the pattern")
            out.extend(hits)
        elif os.path.isfile(pat):
            out.append(pat)
        else:
            raise ValueError(f"{pat}: no such image ({option})")
    unique = list(dict.fromkeys(out))  # first occurrences, in order
    if not unique:
        raise ValueError(f"no images given ({option})")
    return unique


def calibration_flags(args: argparse.Namespace) -> int:
    table = _core.calibration_flags()
    flags = int(args.flags or 0)
    for switch, name, _ in _FLAG_SWITCHES:
        if getattr(args, switch.lstrip("-").replace("-", "_")):
            flags |= table[name]
    return flags


def _names(text: str) -> tuple[str, str]:
    parts = [p.strip() for p in (text or "").split(",")]
    if len(parts) != 2 or not all(parts):
        raise ValueError(f"--names must be two camera names like right,left, got {text!r}")
    return parts[0], parts[1]


def _is_scalar(x: Any) -> bool:
    return x is None or isinstance(x, (bool, int, float, str))


def dumps(obj: Any, indent: int = 0) -> str:
    """JSON with two-space indents and lists of numbers on one line, so that
    K, R, T and the markers read as matrices."""
    pad, inner = " " * indent, " " * (indent + 2)
    if isinstance(obj, dict):
        if not obj:
            return "{}"
        items = [f"{inner}{json.dumps(str(k))}: {dumps(v, indent + 2)}" for k, v in obj.items()]
        return "{\n" + ",\n".join(items) + "\n" + pad + "}"
    if isinstance(obj, (list, tuple)):
        if all(_is_scalar(x) for x in obj):
            return "[" + ", ".join(json.dumps(x) for x in obj) + "]"
        return "[\n" + ",\n".join(inner + dumps(x, indent + 2) for x in obj) + "\n" + pad + "]"
    return json.dumps(obj)


def write_json(path: str | os.PathLike[str], obj: Any) -> None:
    """Writes atomically (a temporary file renamed over the target)."""
    write_text(path, dumps(obj) + "\n")


def write_text(path: str | os.PathLike[str], text: str) -> None:
    """Writes ``text`` atomically (a temporary file renamed over the target)."""
    target = Path(path)
    if target.parent and not target.parent.exists():
        raise OSError(f"{target}: the folder {target.parent} does not exist")
    fd, tmp = tempfile.mkstemp(prefix=target.name + ".", suffix=".tmp", dir=str(target.parent or "."))
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        os.replace(tmp, target)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _existing_rig(path: str) -> str:
    """The text of the rig to update, '' for a new one."""
    p = Path(path)
    if not p.exists():
        return ""
    try:
        return p.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{p}: the existing rig file is not UTF-8 text (fix it or write to a new --out)") from exc


_RIG_ORDER = ["format", "cameras", "stereo", "markers", "imu", "camera", "gravity"]
_CAMERA_ORDER = ["name", "width", "height", "K", "dist"]
_CALIBRATION_ORDER = ["method", "rms", "n_views", "baseline", "flags", "flag_names", "refine", "board", "square",
                      "images", "csv", "target", "point_camera", "point_cameras", "defaults", "per_view", "rejected"]


def _ordered(d: dict[str, Any], first: Sequence[str], last: Sequence[str] = ()) -> dict[str, Any]:
    """`d` with the keys `first` leading and `last` trailing (the C++ side
    writes keys alphabetically); the other keys keep their order."""
    head = [k for k in first if k in d]
    tail = [k for k in last if k in d and k not in head]
    mid = [k for k in d if k not in head and k not in tail]
    return {k: d[k] for k in head + mid + tail}


def _tidy_report(report: dict[str, Any]) -> dict[str, Any]:
    report["camera"] = _ordered(report["camera"], _CAMERA_ORDER)
    report["calibration"] = _ordered(report["calibration"], _CALIBRATION_ORDER)
    return _ordered(report, ["camera", "calibration"])


def _finish_rig(text: str, out: str, base_text: str, extra: dict[str, Any], fmt: str = "rig") -> dict[str, Any]:
    rig = json.loads(text)
    rig["calibration"].update(extra)
    rig["calibration"] = _ordered(rig["calibration"], _CALIBRATION_ORDER)
    rig["cameras"] = [_ordered(c, _CAMERA_ORDER) for c in rig["cameras"]]
    # Keep the order of the file being updated; calibration goes last.
    base_keys = list(json.loads(base_text)) if base_text else []
    rig = _ordered(rig, _RIG_ORDER + [k for k in base_keys if k not in _RIG_ORDER], ["calibration"])
    _core.rig_validate(json.dumps(rig), out)  # raises ValueError naming the key
    _write_result(out, rig, fmt)
    return rig


#: --format of mono, stereo and points: the rig file (or mono report), or another tool's calibration file.
OUTPUT_FORMATS = ("rig", "opencv", "kalibr", "ros")


def _write_result(out: str, result: dict[str, Any], fmt: str) -> None:
    """Write a rig (stereo) or a {camera, calibration} report (mono) as ``fmt``."""
    if fmt == "rig":
        write_json(out, result)
        return
    from oitrack import interchange

    rms = {"rms": float(result["calibration"]["rms"])} if "rms" in result.get("calibration", {}) else {}
    if "cameras" in result:
        cal = interchange.from_rig(result, out)
        cal = interchange.Calibration(cal.cameras, cal.extrinsics, None, rms)
        if fmt == "ros":
            raise ValueError("--format ros: a ROS camera_info holds one camera and no stereo pose; write the rig and "
                             "export each camera with: oitrack rig export RIG --format ros --camera INDEX --out FILE")
        interchange.write(fmt, cal, out)
        return
    c = result["camera"]
    cam = interchange.CameraModel(str(c.get("name", "")), int(c["width"]), int(c["height"]), np.array(c["K"]),
                                  np.array(c["dist"]))
    interchange.write(fmt, interchange.Calibration((cam,), (), None, rms), out)


def _out_base(args: argparse.Namespace) -> str:
    """The existing rig to update: --out in the rig format, none when --out is another tool's file."""
    if args.format == "ros":  # checked before the calibration's work
        raise ValueError("--format ros: a ROS camera_info holds one camera and no stereo pose; write the rig and "
                         "export each camera with: oitrack rig export RIG --format ros --camera INDEX --out FILE")
    return _existing_rig(args.out) if args.format == "rig" else ""


def _fmt_camera(cam: dict[str, Any]) -> str:
    k = cam["K"]
    return (f"'{cam['name']}' {cam['width']}x{cam['height']}: fx {k[0][0]:.3f} fy {k[1][1]:.3f} "
            f"cx {k[0][2]:.3f} cy {k[1][2]:.3f} dist [{', '.join(f'{d:.5g}' for d in cam['dist'])}]")


def _print_rejected(rejected: list[dict[str, Any]], key: str) -> None:
    for r in rejected:
        print(f"  left out {r.get(key, '?')}: {r['reason']}")


def _report_rig(rig: dict[str, Any], out: str, what: str) -> None:
    cal = rig["calibration"]
    cams = rig["cameras"]
    t = rig["stereo"]["T"]
    # Camera 1's centre in camera 0's frame: −Rᵀ T.
    r = rig["stereo"]["R"]
    c = [-(r[0][i] * t[0] + r[1][i] * t[1] + r[2][i] * t[2]) for i in range(3)]
    print(f"{what}: {cal['n_views']} views, RMS {cal['rms']:.4f} px, baseline {cal['baseline']:.6g} "
          f"(camera 1 at [{c[0]:.4g}, {c[1]:.4g}, {c[2]:.4g}] in camera 0)")
    for i, (cam, mono) in enumerate(zip(cams, cal["mono"])):
        print(f"  camera {i} {_fmt_camera(cam)}; alone RMS {mono['rms']:.4f} px over {mono['n_views']} views")
    key = "image" if what == "stereo" else "view"
    _print_rejected(cal["rejected"], key)
    if cal.get("defaults"):
        print(f"  new rig: defaults for {', '.join(cal['defaults'])} (replace them with the sensor unit's figures)")
    print(f"wrote {out}")


# --- sub-commands ----------------------------------------------------------


def run_mono(args: argparse.Namespace) -> int:
    board = parse_board(args.board)
    images = expand_images(args.images, "--images")
    report = json.loads(_core.calibrate_mono_images(images, board, args.square, calibration_flags(args), args.name))
    cal = report["calibration"]
    cal.update({"method": "chessboard", "board": list(board), "square": args.square, "images": images})
    report = _tidy_report(report)
    _write_result(args.out, report, args.format)
    print(f"mono: {cal['n_views']} of {len(images)} images, RMS {cal['rms']:.4f} px")
    print(f"  camera {_fmt_camera(report['camera'])}")
    _print_rejected(cal["rejected"], "image")
    print(f"wrote {args.out}")
    return 0


def run_stereo(args: argparse.Namespace) -> int:
    board = parse_board(args.board)
    cam0 = expand_images(args.cam0, "--cam0")
    cam1 = expand_images(args.cam1, "--cam1")
    base = _out_base(args)
    text = _core.calibrate_stereo_images(cam0, cam1, board, args.square, calibration_flags(args), args.refine,
                                         _names(args.names), base, args.out)
    rig = _finish_rig(text, args.out, base, {"method": "chessboard", "board": list(board), "square": args.square,
                                       "images": {"cam0": cam0, "cam1": cam1}, "refine": bool(args.refine)},
                     args.format)
    _report_rig(rig, args.out, "stereo")
    return 0


def points_flags(args: argparse.Namespace) -> tuple[int, list[str]]:
    """The flags of a point-list calibration and the distortion terms it fits beyond k1, k2.

    A few LEDs per view (the Wiimote target has 4) cannot pin down k3 or the
    tangential terms: they are fixed at 0 unless --fit-k3 / --fit-tangent-dist.
    """
    table = _core.calibration_flags()
    flags = calibration_flags(args)
    extra: list[str] = []
    if args.fit_k3 and not args.fix_k3:
        extra.append("k3")
    else:
        flags |= table["FIX_K3"]
    if args.fit_tangent_dist and not args.zero_tangent_dist:
        extra.append("p1, p2")
    else:
        flags |= table["ZERO_TANGENT_DIST"]
    if args.rational_model:
        extra.append("k4, k5, k6")
    return flags, extra


# Below this many target points per view, distortion terms beyond k1, k2 are
# poorly determined (the Wiimote target has 4).
FEW_POINTS_PER_VIEW = 8


def _warn_points_conditioning(extra: list[str], csv: str, dists: list[list[float]]) -> None:
    if not extra:
        return
    n_points = _points_per_view(csv)
    if n_points == 0 or n_points >= FEW_POINTS_PER_VIEW:
        return
    shown = "; ".join("dist [" + ", ".join(f"{d:.4g}" for d in dist) + "]" for dist in dists)
    print(f"  warning: {', '.join(extra)} fitted from {n_points} points per view: a poorly conditioned fit "
          f"({shown}); unless the views fill the image out to its corners, leave them fixed (without "
          f"--fit-k3 / --fit-tangent-dist / --rational-model)", file=sys.stderr)


def _points_per_view(csv: str) -> int:
    """The largest number of points of one (view, camera) in the point list."""
    counts: dict[tuple[str, str], int] = {}
    columns: tuple[int, int] | None = None
    with open(csv, encoding="utf-8") as f:
        for line in f:
            if not line.strip() or line.lstrip().startswith("#"):
                continue
            cells = [c.strip() for c in line.split(",")]
            if columns is None:
                if "view" not in cells or "camera" not in cells:
                    return 0
                columns = (cells.index("view"), cells.index("camera"))
                continue
            if len(cells) > max(columns):
                key = (cells[columns[0]], cells[columns[1]])
                counts[key] = counts.get(key, 0) + 1
    return max(counts.values(), default=0)


def _points_from_recording(args: argparse.Namespace) -> str:
    """Writes the point list of --record (target_views.py) and returns its path."""
    target = np.asarray(_core.read_target(args.target))
    cameras = None
    if not args.stereo and args.camera is not None:
        try:
            cameras = [int(args.camera)]
        except ValueError:
            raise ValueError(f"--camera {args.camera!r}: with --record, cameras are numbered 0..{args.cameras - 1}")
    if args.max_views < 1:
        raise ValueError(f"--max-views {args.max_views}: must be at least 1")
    views = target_views.views_from_recording(_read_recording(args.record), target, args.cameras, cameras,
                                              max_views=args.max_views)
    path = args.save_csv or str(Path(args.out).with_suffix(".points.csv"))
    target_views.write_point_list(path, views, args.record)
    print(f"points: {views.summary()}; wrote {path}")
    if views.views == 0:
        raise ValueError(f"{args.record}: no view of the target could be labelled ({views.summary()}); move the "
                         "whole target through the view of the cameras, all its LEDs visible")
    return path


def run_points(args: argparse.Namespace) -> int:
    size0 = parse_size(args.size)
    flags, extra = points_flags(args)
    if args.record is not None:
        args.csv = _points_from_recording(args)
    elif (args.save_csv is not None or args.max_views != target_views.DEFAULT_MAX_VIEWS
          or args.cameras != target_views.DEFAULT_CAMERAS):
        raise ValueError("--save-csv, --max-views and --cameras are for --record")
    if args.stereo:
        if args.camera is not None:
            raise ValueError("--camera selects the camera of a mono calibration; with --stereo use --cam0/--cam1")
        size1 = parse_size(args.size1, "--size1") if args.size1 else size0
        base = _out_base(args)
        cam0, cam1 = args.cam0 or "0", args.cam1 or "1"
        text = _core.calibrate_points_stereo(args.csv, args.target, cam0, cam1, size0, size1, flags,
                                             args.refine, _names(args.names or "cam0,cam1"), base, args.out)
        rig = _finish_rig(text, args.out, base, {"method": "point-list", "csv": args.csv, "target": args.target,
                                           "point_cameras": [cam0, cam1], "refine": bool(args.refine)},
                         args.format)
        _report_rig(rig, args.out, "points --stereo")
        _warn_points_conditioning(extra, args.csv, [c["dist"] for c in rig["cameras"][:2]])
        return 0
    if args.size1 or args.refine or args.names or args.cam0 or args.cam1:
        raise ValueError("--cam0, --cam1, --size1, --refine and --names are for --stereo; "
                         "a mono calibration takes --camera, --size and --name")
    report = json.loads(_core.calibrate_points(args.csv, args.target, args.camera or "", size0, flags, args.name))
    cal = report["calibration"]
    cal.update({"method": "point-list", "csv": args.csv, "target": args.target, "point_camera": args.camera})
    report = _tidy_report(report)
    _write_result(args.out, report, args.format)
    print(f"points: {cal['n_views']} views, RMS {cal['rms']:.4f} px")
    print(f"  camera {_fmt_camera(report['camera'])}")
    _print_rejected(cal["rejected"], "view")
    print(f"wrote {args.out}")
    _warn_points_conditioning(extra, args.csv, [report["camera"]["dist"]])
    return 0


def _read_recording(path: str) -> bytes:
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise OSError(f"{path}: cannot read the recording ({exc.strerror})") from exc
    if not data:
        raise ValueError(f"{path}: the recording is empty")
    return data


def _read_rig(path: str) -> tuple[str, dict[str, Any]]:
    text = _existing_rig(path)
    if not text:
        raise ValueError(f"{path}: no such rig file (calibrate the cameras first: oitrack calibrate stereo)")
    _core.rig_validate(text, path)  # raises ValueError naming the key
    return text, json.loads(text)


def _time(x: float | None) -> float:
    return float("nan") if x is None else float(x)


def _update_rig(rig: dict[str, Any], out: str, key: str, figures: dict[str, Any]) -> None:
    cal = rig.get("calibration")
    if not isinstance(cal, dict):
        cal = {}
    cal[key] = figures
    rig["calibration"] = cal
    rig = _ordered(rig, _RIG_ORDER, ["calibration"])
    _core.rig_validate(json.dumps(rig), out)
    write_json(out, rig)


def _round(v: Any, digits: int = 6) -> Any:
    if isinstance(v, float):
        return round(v, digits)
    if isinstance(v, (list, tuple)):
        return [_round(x, digits) for x in v]
    return v


_BETTER = 0.95  # a calibration must lower the tracker's NIS per dof by at least 5 %


def _tracker_fit(rig_text: str, data: Any) -> float:
    """How well a rig explains a recording: the RIEKF's mean NIS per degree of
    freedom over its corrections (1 for a consistent rig; infinite when it
    tracks nothing). Wrong marker positions or a wrong IMU origin raise it."""
    from .offline import replay

    nis = replay(rig_text, data, "riekf").stats["tracker"]["mean_nis_per_dof"]
    return float(nis) if math.isfinite(nis) else float("inf")


def run_sensor_unit(args: argparse.Namespace) -> int:
    text, rig = _read_rig(args.rig)
    data = _read_recording(args.recording)
    r = _core.calibrate_sensor_unit(text, data, _time(args.start), _time(args.end),
                                    args.min_rotation or 0.0, args.min_frames or 0)
    old = rig["markers"]
    rig["markers"] = _round(r.markers_B, 7)
    fit_old, fit_new = _tracker_fit(text, data), _tracker_fit(json.dumps(rig), data)
    if not fit_new < _BETTER * fit_old:
        raise ValueError(f"not written: the calibrated markers fit {args.recording} no better than the rig's "
                         f"(the tracker's NIS per degree of freedom {fit_old:.3g} with the rig, {fit_new:.3g} with "
                         "the result): either the rig is already as good as this recording can tell, or the "
                         "recording is too short or too little varied to improve it")
    if args.write_gravity:
        rig["gravity"] = _round(r.gravity, 5)
    figures = {k: _round(r[k]) for k in ("accel_bias", "gyro_bias", "gravity", "q_MB", "imu_origin_M",
                                          "reprojection_rms_px", "gyro_rms_rad", "accel_rms",
                                          "rotation_spread_rad", "frames", "frames_used")}
    figures.update({"method": "sensor-unit", "recording": args.recording, "nominal_markers": old})
    out = args.out or args.rig
    _update_rig(rig, out, "sensor_unit", figures)
    print(r.message)
    print(f"  tracker's NIS per degree of freedom on the recording: {fit_old:.3g} with the rig, {fit_new:.3g} with "
          "the result")
    for i, (a, b) in enumerate(zip(old, r.markers_B)):
        moved = sum((x - y) ** 2 for x, y in zip(a, b)) ** 0.5
        print(f"  marker {i}: [{', '.join(f'{x:.5f}' for x in b)}] m (moved {moved * 1e3:.2f} mm)")
    print(f"wrote {out}")
    return 0


STANDARD_GRAVITY = 9.80665  # m/s^2


def _print_norm(n: float) -> None:
    print(f"  |G| - 9.80665 (standard gravity; local values are 9.78-9.83) = {n - STANDARD_GRAVITY:+.4f} m/s^2")


def _print_absorbed_note() -> None:
    print("  no --accel-bias: the accelerometer bias is absorbed into this gravity (along G it changes |G|, "
          "across G it tilts G); rest the unit in three orientations (e.g. flat, on one side, on one end; "
          "one recording or several --recording) to estimate both, or pass the accel_bias of "
          "`oitrack calibrate sensor-unit` as --accel-bias X,Y,Z")


def run_gravity(args: argparse.Namespace) -> int:
    recordings = list(args.recording)
    bias = _vec3("--accel-bias", args.accel_bias) if args.accel_bias is not None else [0.0, 0.0, 0.0]
    text, rig = _read_rig(args.rig)
    datas = [_read_recording(r) for r in recordings]
    out = args.out or args.rig
    if args.accel_bias is None:
        # Rests in several poses separate gravity and the accelerometer bias.
        gb = _core.estimate_gravity_and_bias(text, datas, _time(args.start), _time(args.end))
        if gb.poses > 1:
            g_vec, bias = list(gb.gravity), list(gb.accel_bias)
            n = sum(x * x for x in g_vec) ** 0.5
            rig["gravity"] = _round(g_vec, 5)
            figures = {"method": "rest poses", "recording": recordings if len(recordings) > 1 else recordings[0],
                       "accel_bias": _round(bias), "accel_bias_sigma": _round(list(gb.accel_bias_sigma)),
                       "gravity_sigma": _round(list(gb.gravity_sigma)), "poses": gb.poses, "windows": gb.windows,
                       "max_tilt_deg": _round(gb.max_tilt * 180.0 / math.pi, 2),
                       "rms_residual": _round(gb.rms_residual), "chi2_dof": _round(gb.chi2_dof, 3), "norm": _round(n),
                       "accel_bias_absorbed": False}
            _update_rig(rig, out, "gravity", figures)
            sg, sb = max(gb.gravity_sigma), max(gb.accel_bias_sigma)
            print(f"gravity: [{', '.join(f'{x:.4f}' for x in g_vec)}] m/s^2 (|G| {n:.4f}, sigma <= {sg:.4f}) and "
                  f"accelerometer bias [{', '.join(f'{x:+.4f}' for x in bias)}] m/s^2 (sigma <= {sb:.4f}) from "
                  f"{gb.poses} rest poses ({gb.windows} still 1 s windows; largest tilt between them "
                  f"{math.degrees(gb.max_tilt):.0f} deg; residual {gb.rms_residual:.4f} m/s^2 rms)")
            _print_norm(n)
            print(f"wrote {out}")
            return 0
    if len(recordings) > 1:
        if args.accel_bias is not None:
            raise ValueError("--accel-bias: give one --recording (several are for rests in several poses, which "
                             "estimate the bias)")
        raise ValueError(f"--recording: the {len(recordings)} recordings rest in one pose; several recordings are "
                         "for rests in several poses (tilted about two axes)")
    g = _core.estimate_gravity(text, datas[0], _time(args.start), _time(args.end), bias)
    rig["gravity"] = _round(g.gravity, 5)
    figures = {k: _round(g[k]) for k in ("mean_accel", "mean_gyro", "gyro_std", "accel_std", "frames_used",
                                         "imu_used", "duration")}
    n = sum(x * x for x in g.gravity) ** 0.5
    absorbed = args.accel_bias is None
    figures.update({"method": "rest", "recording": recordings[0], "accel_bias": bias, "norm": _round(n),
                    "accel_bias_absorbed": absorbed})
    _update_rig(rig, out, "gravity", figures)
    print(f"gravity: [{', '.join(f'{x:.4f}' for x in g.gravity)}] m/s^2 (|G| {n:.4f}) from "
          f"{g.frames_used} camera frames and {g.imu_used} IMU samples over {g.duration:.2f} s at rest")
    _print_norm(n)
    if absorbed:
        _print_absorbed_note()
    print(f"wrote {out}")
    return 0


# The online calibration is written back only when it is this well determined.
_ONLINE_MAX_SIGMA_TIME = 0.5e-3  # s
_ONLINE_MAX_SIGMA_POSITION = 2.0e-3  # m, per axis
# camera.pixel_noise is raised to the blobs' measured noise when that is this much above it
# (the measurement's own spread over the tracker's 10 s memory is a few per cent).
_ONLINE_PIXEL_NOISE_MARGIN = 1.05


def run_online(args: argparse.Namespace) -> int:
    from .offline import replay  # the tracker with its online calibration

    text, rig = _read_rig(args.rig)
    data = _read_recording(args.recording)
    want_t, want_b, want_px = not args.no_time_offset, not args.no_imu_position, not args.no_pixel_noise
    if not (want_t or want_b or want_px):
        raise ValueError("nothing to calibrate: --no-time-offset, --no-imu-position and --no-pixel-noise together")
    traj = replay(text, data, "riekf", calib_time_offset=want_t, calib_imu_position=want_b)
    if len(traj) == 0 or ((want_t or want_b) and traj.calibration.shape[0] == 0):
        raise ValueError(f"{args.recording}: the tracker wrote no pose, so there is nothing to calibrate from "
                         f"({traj.stats['tracker']['summary'].split('; ')[-1]})")
    c, sd = (traj.calibration[-1], traj.calibration_sigma[-1]) if want_t or want_b else (np.zeros(4), np.zeros(4))
    problems = []
    if want_t and sd[0] > _ONLINE_MAX_SIGMA_TIME:
        problems.append(f"the time offset is still uncertain (σ {sd[0] * 1e3:.2f} ms > "
                        f"{_ONLINE_MAX_SIGMA_TIME * 1e3:.1f} ms): record the tool moving")
    if want_b and sd[1:].max() > _ONLINE_MAX_SIGMA_POSITION:
        problems.append(f"the IMU position is still uncertain (σ up to {sd[1:].max() * 1e3:.2f} mm > "
                        f"{_ONLINE_MAX_SIGMA_POSITION * 1e3:.1f} mm): record the tool turning about several axes")
    if problems:
        raise ValueError("not written: " + "; ".join(problems))
    camera = dict(rig.get("camera", {}))
    old_offset = float(camera.get("time_offset", 0.0))
    figures: dict[str, Any] = {"method": "online", "recording": args.recording, "poses": len(traj)}
    if want_t:
        camera["time_offset"] = round(old_offset + float(c[0]), 7)
        rig["camera"] = camera
        figures.update({"time_offset_change": _round(float(c[0]), 7), "time_offset_sigma": _round(float(sd[0]), 7),
                        "nominal_time_offset": old_offset})
    # The blobs' noise the tracking innovations showed (filter/blob_noise.hpp): only ever raised,
    # since the rig's figure is the floor the tracker keeps.
    old_px = float(camera.get("pixel_noise", 0.0))
    blob_px = float(traj.stats["tracker"]["blob_noise_px"])
    raise_px = want_px and math.isfinite(blob_px) and blob_px > _ONLINE_PIXEL_NOISE_MARGIN * old_px
    if raise_px:
        camera["pixel_noise"] = round(blob_px, 3)
        rig["camera"] = camera
        figures.update({"pixel_noise_measured": _round(blob_px, 4), "nominal_pixel_noise": old_px})
    old_markers = rig["markers"]
    if want_b:
        rig["markers"] = [_round([float(x) + float(d) for x, d in zip(m, c[1:])], 7) for m in old_markers]
        figures.update({"marker_offset": _round([float(x) for x in c[1:]], 7),
                        "marker_offset_sigma": _round([float(x) for x in sd[1:]], 7),
                        "nominal_markers": old_markers})
    out = args.out or args.rig
    _update_rig(rig, out, "online", figures)
    if want_t:
        print(f"camera time offset: {camera['time_offset'] * 1e3:+.3f} ms (was {old_offset * 1e3:+.3f} ms; "
              f"σ {sd[0] * 1e3:.3f} ms)")
    if want_b:
        print(f"markers moved by [{', '.join(f'{x * 1e3:+.2f}' for x in c[1:])}] mm in the IMU frame "
              f"(σ [{', '.join(f'{x * 1e3:.2f}' for x in sd[1:])}] mm)")
    if raise_px:
        print(f"camera pixel noise: {camera['pixel_noise']:.3f} px, as the blobs showed it (was {old_px:.3f} px)")
    elif want_px and math.isfinite(blob_px):
        print(f"camera pixel noise: kept at {old_px:.3f} px (the blobs showed {blob_px:.3f} px)")
    print(f"wrote {out}")
    return 0


# --- argument parsing ------------------------------------------------------

# Options whose value is a list of numbers that may start with '-': the
# command line joins "--accel-bias -0.1,0,0" into "--accel-bias=-0.1,0,0".
NUMBER_LIST_OPTIONS = ("--accel-bias",)


def _vec3(option: str, text: str) -> list[float]:
    """'x,y,z' (commas, optional spaces) → three finite floats; ValueError naming the option."""
    parts = [p for p in text.replace(" ", ",").split(",") if p]
    try:
        v = [float(p) for p in parts]
    except ValueError:
        v = []
    if len(v) != 3 or not all(x == x and abs(x) != float("inf") for x in v):
        raise ValueError(f"{option}: expected three numbers x,y,z in m/s^2, got {text!r}")
    return v


def _add_flag_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("calibration model (OpenCV calibrateCamera flags)")
    g.add_argument("--flags", type=int, default=0, metavar="INT",
                   help="raw cv::CALIB_* bit mask, or-ed with the switches below (default 0: fx fy cx cy k1 k2 p1 p2 k3)")
    for switch, _, help_text in _FLAG_SWITCHES:
        g.add_argument(switch, action="store_true", help=help_text)


def _add_format_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--format", default="rig", choices=OUTPUT_FORMATS,
                   help="what --out is: rig (default; the rig file, or mono's JSON report), opencv (FileStorage "
                        "YAML as stereoCalibrate / the calibration sample write it), kalibr (camchain.yaml), "
                        "ros (camera_info YAML, mono only); "
                        "other formats carry the cameras and the RMS only, and --out is replaced, not updated")


def _add_board_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--board", required=True, metavar="COLSxROWS",
                   help="chessboard inner corners, columns x rows (e.g. 9x6 for a 10x7-square board)")
    p.add_argument("--square", type=float, required=True, metavar="M",
                   help="side of a chessboard square in metres (sets the unit of stereo.T)")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="calibrate_command", metavar="WHAT")
    parser.set_defaults(_calibrate_help=parser.format_help)

    p = sub.add_parser("mono", help="one camera from chessboard images",
                       description="Calibrate one camera from chessboard images (cv::calibrateCamera).")
    p.add_argument("--images", nargs="+", required=True, metavar="GLOB",
                   help="the images (quoted glob(s) or paths), e.g. 'DIR/left*.jpg'")
    _add_board_options(p)
    p.add_argument("--name", default="camera", help="camera name written to the file (default: camera)")
    p.add_argument("--out", required=True, help="output JSON {camera, calibration}")
    _add_format_option(p)
    _add_flag_options(p)
    p.set_defaults(_calibrate=run_mono)

    p = sub.add_parser("stereo", help="a stereo rig from chessboard image pairs",
                       description="Calibrate a stereo rig from chessboard image pairs; writes or updates a rig file "
                                   "whose camera 0 is --cam0.")
    p.add_argument("--cam0", nargs="+", required=True, metavar="GLOB",
                   help="camera 0's images (the reference camera, the paper's right camera)")
    p.add_argument("--cam1", nargs="+", required=True, metavar="GLOB", help="camera 1's images")
    _add_board_options(p)
    p.add_argument("--names", default="cam0,cam1", metavar="NAME0,NAME1",
                   help="camera names written to the rig (default: cam0,cam1)")
    p.add_argument("--refine", action="store_true",
                   help="let stereoCalibrate refine the intrinsics too (default: CALIB_FIX_INTRINSIC)")
    p.add_argument("--out", required=True, help="the rig file to write, or to update if it exists")
    _add_format_option(p)
    _add_flag_options(p)
    p.set_defaults(_calibrate=run_stereo)

    p = sub.add_parser("points", help="a camera or stereo rig from blob point lists of a planar target",
                       description="Calibrate from point lists (CSV view,camera,point,x,y) of a planar target, "
                                   "as the paper did for its Wiimote sensors with four LEDs.")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--csv", help="point list: CSV with header view,camera,point,x,y (pixels)")
    src.add_argument("--record", metavar="RECORDING",
                     help="make the point list from a wire-protocol recording of the target moved in front of the "
                          "cameras (oitrack record): its unlabeled blobs are labelled by the target's geometry, and "
                          "the list is written to --save-csv")
    p.add_argument("--save-csv", default=None, metavar="PATH",
                   help="--record: where to write the point list (default: --out with the suffix .points.csv)")
    p.add_argument("--cameras", type=int, default=target_views.DEFAULT_CAMERAS, metavar="N",
                   help="--record: cameras in the recording's CAMERA frames (default %(default)s)")
    p.add_argument("--max-views", type=int, default=target_views.DEFAULT_MAX_VIEWS, metavar="N",
                   help="--record: keep at most this many views, the most spread out (default %(default)s)")
    p.add_argument("--target", required=True,
                   help="planar target: CSV x,y[,z] in metres, one row per point index, or inline 'x,y;x,y;...'")
    p.add_argument("--out", required=True, help="output JSON (mono) or rig file (--stereo; updated if it exists)")
    p.add_argument("--size", default="1024x768", metavar="WxH",
                   help="sensor size in pixels (default 1024x768, the Wiimote's)")
    p.add_argument("--stereo", action="store_true", help="calibrate cameras --cam0 and --cam1 of the list as a rig")
    p.add_argument("--camera", default=None, metavar="ID", help="mono: which camera of the list (default: its only one)")
    p.add_argument("--name", default="camera", help="mono: camera name written to the file")
    p.add_argument("--cam0", default=None, metavar="ID", help="--stereo: the list's camera 0, the reference (default 0)")
    p.add_argument("--cam1", default=None, metavar="ID", help="--stereo: the list's camera 1 (default 1)")
    p.add_argument("--size1", default=None, metavar="WxH", help="--stereo: camera 1's size if not --size")
    p.add_argument("--names", default=None, metavar="NAME0,NAME1", help="--stereo: camera names (default cam0,cam1)")
    p.add_argument("--refine", action="store_true", help="--stereo: refine the intrinsics in the stereo step")
    _add_format_option(p)
    _add_flag_options(p)
    p.add_argument("--fit-k3", action="store_true",
                   help="fit k3 too (default for point lists: k3 = 0; a few points per view cannot determine it)")
    p.add_argument("--fit-tangent-dist", action="store_true",
                   help="fit p1, p2 too (default for point lists: p1 = p2 = 0)")
    p.set_defaults(_calibrate=run_points)

    def recording_options(p: argparse.ArgumentParser, several: bool = False) -> None:
        p.add_argument("--rig", required=True, help="the rig file (cameras calibrated)")
        if several:
            p.add_argument("--recording", required=True, action="append",
                           help="a wire-protocol recording (oitrack record); repeat it for rests in several poses")
        else:
            p.add_argument("--recording", required=True, help="a wire-protocol recording (oitrack record)")
        p.add_argument("--out", default=None,
                       help="the rig file to write; without it the --rig file is overwritten in place")
        p.add_argument("--start", type=float, default=None, metavar="S", help="use frames from this device time, s")
        p.add_argument("--end", type=float, default=None, metavar="S", help="use frames up to this device time, s")

    p = sub.add_parser("sensor-unit", help="the markers in the IMU frame, from a recording with varied rotations",
                       description="Sensor-unit calibration: estimate the marker positions in the IMU body frame "
                                   "(bundle adjustment of the markers, gyro hand-eye rotation, accelerometer lever "
                                   "arm) from a recording in which the unit is turned about at least two axes in "
                                   "view of both cameras. Writes the markers into the --rig file in place, "
                                   "or into --out if given.")
    recording_options(p)
    p.add_argument("--write-gravity", action="store_true", help="also write the gravity it estimates to the rig")
    p.add_argument("--min-rotation", type=float, default=None, metavar="RAD",
                   help="rms rotation needed about the second axis (default 0.08 rad)")
    p.add_argument("--min-frames", type=int, default=None, help="identified camera frames needed (default 100)")
    p.set_defaults(_calibrate=run_sensor_unit)

    p = sub.add_parser("gravity", help="the rig's gravity, from a recording at rest",
                       description="Estimate gravity in camera 0's frame from a recording of the sensor unit at "
                                   "rest in view of both cameras, and write it to the rig's \"gravity\" in "
                                   "the --rig file in place, or into --out if given. When the unit rests in "
                                   "three or more orientations (in one recording, or one --recording per "
                                   "rest), the accelerometer bias is estimated with it (kept under "
                                   "calibration.gravity); from one orientation the bias is absorbed into "
                                   "gravity unless --accel-bias gives it.")
    recording_options(p, several=True)
    p.add_argument("--accel-bias", default=None, metavar="X,Y,Z",
                   help="known accelerometer bias in m/s^2, body frame (e.g. from sensor-unit), subtracted; "
                        "e.g. --accel-bias -0.0086,0.012,0")
    p.set_defaults(_calibrate=run_gravity)

    p = sub.add_parser("online", help="the camera time offset, the IMU position and the blobs' noise, from a "
                                      "recording in motion",
                       description="Replay a recording with the tracker's online calibration (the RIEKF with its "
                                   "state augmented by the camera time offset and the IMU's position relative to "
                                   "the markers) and write the converged values back: camera.time_offset and the "
                                   "markers; and camera.pixel_noise, raised to the blobs' noise the innovations "
                                   "showed when that is more than 5 %% above it. Refuses a result that is not well "
                                   "determined (move the tool for the time offset, turn it about several axes for "
                                   "the IMU position).")
    recording_options(p)
    p.add_argument("--no-time-offset", action="store_true", help="leave camera.time_offset alone")
    p.add_argument("--no-imu-position", action="store_true", help="leave the markers alone")
    p.add_argument("--no-pixel-noise", action="store_true", help="leave camera.pixel_noise alone")
    p.set_defaults(_calibrate=run_online)


def run(args: argparse.Namespace) -> int:
    fn: Callable[[argparse.Namespace], int] | None = getattr(args, "_calibrate", None)
    if fn is None:
        print(args._calibrate_help(), file=sys.stderr)
        return 2
    return fn(args)
