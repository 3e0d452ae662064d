"""Check a rig file's marker layout (tool design) for identification.

``oitrack rig check RIG.json [--distance M]`` prints the marker distances,
the smallest difference between two of them against the triangulation error
of a distance at the working distance, collinearity, the symmetries (rotations
that map the markers onto themselves within the noise: k-fold symmetric means
k poses no image separates), the near-symmetric relabelings, and warnings.
The working distance defaults to where the cameras' optical axes cross
(0.3-10 m), else 1.5 m. Exit status: 0 when the layout is fine or has only
warnings (near-symmetric, nearly collinear, a mirror flip only the facing
prior removes); 1 when it is ambiguous (a symmetry the facing prior keeps) or
degenerate (collinear); 2 on a bad rig file.
"""
from __future__ import annotations

import argparse
import math
from pathlib import Path
from collections.abc import Sequence
from typing import Any

from oitrack import _core

__all__ = ["check", "format_report", "add_arguments", "run"]


def check(rig: str | Path | dict[str, Any], distance: float | None = None) -> _core.ToolDesignReport:
    """The tool-design report of a rig (a path, a JSON string or a dict)."""
    import json

    if isinstance(rig, dict):
        text = json.dumps(rig)
    elif isinstance(rig, Path) or (isinstance(rig, str) and not rig.lstrip().startswith("{")):
        text = Path(rig).read_text()
    else:
        text = rig
    return _core.check_tool_design(text, float(distance) if distance else 0.0)


def _perm_text(perm: Sequence[int]) -> str:
    moved = [f"{i}→{p}" for i, p in enumerate(perm) if p != i]
    return ", ".join(moved)


def format_report(r: _core.ToolDesignReport) -> str:
    mm = lambda m: f"{m * 1e3:.1f} mm"  # noqa: E731
    lines = [f"markers: {r.n_markers}, "
             f"checked at {r.distance_m:.2f} m with pixel noise {r.pixel_noise:.2f} px"]
    lines.append("distances: " + ", ".join(f"|m{a}m{b}| = {mm(d)}" for (a, b), d in zip(r.pairs, r.distances_m)))
    if len(r.pairs) > 1:
        a, b = r.min_diff_pairs
        pa, pb = r.pairs[a], r.pairs[b]
        lines.append(f"smallest difference: |m{pa[0]}m{pa[1]}| vs |m{pb[0]}m{pb[1]}|: {mm(r.min_distance_diff_m)} "
                     f"= {r.distance_ratio:.1f} x sigma_d ({mm(r.sigma_distance_m)} at {r.distance_m:.2f} m)")
    t = r.min_height_triple
    lines.append(f"collinearity: smallest triangle m{t[0]} m{t[1]} m{t[2]}: height {mm(r.min_height_m)}, "
                 f"area {r.min_area_m2 * 1e4:.1f} cm^2")
    lines.append(f"marker noise at {r.distance_m:.2f} m: sigma = {mm(r.sigma_marker_m)} per coordinate"
                 + (", planar layout" if r.planar else ", not planar"))
    lines.append(f"symmetry: {r.symmetry_order}-fold (poses indistinguishable optically)")
    for lab in r.labelings:
        kind = "symmetry" if lab.symmetry else ("ambiguous (below the noise)" if lab.ambiguous else "near-symmetric")
        note = ", turns the LEDs away (facing prior removes it)" if lab.faces_away else ""
        lines.append(f"  relabeling {_perm_text(lab.perm)}: {kind}, proper-fit residual {mm(lab.residual_m)} "
                     f"= {lab.residual_sigma:.1f} sigma, rotation {math.degrees(lab.angle_rad):.0f} deg{note}")
    if r.warnings:
        lines += ["warning: " + w for w in r.warnings]
    else:
        lines.append("no warnings: the layout identifies uniquely at this distance")
    return "\n".join(lines)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="rig_command", metavar="SUBCOMMAND", required=True)
    p = sub.add_parser("check", help="check the marker layout (tool design) for identification",
                       description=__doc__.strip().splitlines()[0])
    p.add_argument("rig", help="rig file (oitrack-rig/1)")
    p.add_argument("--distance", type=float, default=None, metavar="M",
                   help="working distance, m (default: where the camera axes cross, else 1.5)")
    from oitrack.interchange.cli import add_commands

    add_commands(sub)


def run(args: argparse.Namespace) -> int:
    other = getattr(args, "_rig_run", None)
    if other is not None:  # rig import / rig export
        return int(other(args))
    if args.distance is not None and not (args.distance > 0 and math.isfinite(args.distance)):
        raise ValueError(f"--distance must be a positive number of metres, got {args.distance}")
    r = check(Path(args.rig), args.distance)
    print(format_report(r))
    return 1 if (r.ambiguous or r.degenerate) else 0
