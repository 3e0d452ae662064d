"""``oitrack rig import`` / ``oitrack rig export``: a rig file from and to OpenCV, Kalibr and ROS files."""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from oitrack.interchange import FORMATS, export_rig, import_into_rig

__all__ = ["add_commands", "run_import", "run_export"]


def _formats_help() -> str:
    return "; ".join(f"{k}: {v}" for k, v in FORMATS.items())


def add_commands(sub: "argparse._SubParsersAction[argparse.ArgumentParser]") -> None:
    p = sub.add_parser("import", help="write a calibration from OpenCV, Kalibr or ROS into a rig file",
                       description="Write the cameras (and IMU noise) of an OpenCV, Kalibr or ROS calibration "
                                   "file into a rig file. --out is updated if it exists (only the imported keys "
                                   "change); a new rig gets the defaults of rig-file.md for the sensor unit, "
                                   "listed under calibration.defaults. Formats: " + _formats_help())
    p.add_argument("file", help="the calibration file to read")
    p.add_argument("--format", required=True, choices=list(FORMATS), help="the file's format")
    p.add_argument("--out", required=True, help="the rig file to write, or to update if it exists")
    p.add_argument("--camera", type=int, default=None, metavar="INDEX",
                   help="a one-camera file (mono OpenCV, ROS camera_info) replaces this rig camera's intrinsics")
    p.add_argument("--size", default=None, metavar="WxH",
                   help="image size for an OpenCV file that has none (image_width, image_height)")
    p.add_argument("--imu", default=None, metavar="IMU_YAML",
                   help="also a Kalibr imu.yaml: its noise densities, random walks and rate go into the rig's imu")
    p.set_defaults(_rig_run=run_import)

    p = sub.add_parser("export", help="write a rig file's calibration as OpenCV, Kalibr or ROS",
                       description="Write a rig file's cameras (or IMU noise) in another tool's format. "
                                   "Formats: " + _formats_help())
    p.add_argument("rig", help="rig file (oitrack-rig/1)")
    p.add_argument("--format", required=True, choices=list(FORMATS), help="the format to write")
    p.add_argument("--out", required=True, help="the file to write")
    p.add_argument("--camera", type=int, default=None, metavar="INDEX",
                   help="one camera only (OpenCV mono layout, ROS camera_info; ros needs it for a rig)")
    p.set_defaults(_rig_run=run_export)


def run_import(args: argparse.Namespace) -> int:
    from oitrack.calibrate import _existing_rig, parse_size, write_json

    size = parse_size(args.size) if args.size else None
    base_text = _existing_rig(args.out)
    base = None
    if base_text:
        try:
            base = json.loads(base_text)
        except json.JSONDecodeError as exc:
            raise ValueError(f"{args.out}: the existing rig is not JSON ({exc.msg} at line {exc.lineno}): "
                             f"fix it or write to a new --out") from None
        if not isinstance(base, dict):
            raise ValueError(f"{args.out}: the existing rig is not a JSON object: fix it or write to a new --out")
    rig = import_into_rig(args.format, args.file, base, camera=args.camera, size=size, imu=args.imu, where=args.out)
    write_json(args.out, rig)
    cams = rig["cameras"]
    what = (f"camera {args.camera}" if args.camera is not None
            else "the IMU noise" if args.format == "kalibr-imu" else f"{len(cams)} cameras")
    print(f"imported {what} from {args.file} ({args.format}) into {args.out}: "
          + ", ".join(f"{c['name']} {c['width']}x{c['height']}" for c in cams))
    defaults = rig.get("calibration", {}).get("defaults") if base is None else None
    if defaults:
        print(f"  new rig: defaults for {', '.join(defaults)} (replace them with the sensor unit's figures)")
    return 0


def run_export(args: argparse.Namespace) -> int:
    if not Path(args.rig).is_file():
        raise OSError(f"{args.rig}: no such rig file")
    export_rig(args.format, Path(args.rig), args.out, camera=args.camera, where=args.rig)
    print(f"wrote {args.out} ({args.format})")
    return 0
