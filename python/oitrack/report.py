"""Run the experiments (rail figures, bandwidth, occlusion, comparison, tuning); write OUTDIR/report.md.

``oitrack report OUTDIR [--quick] [--recording DIR [--tum FILE]]``

Without ``--recording`` every case is simulated. With it, the report evaluates
an existing run: ``DIR/stream.bin`` and ``DIR/rig.json`` (and, if present,
``DIR/truth.npz`` and a TUM file the real-time tracker wrote, ``--tum`` or
``DIR/live.tum``) instead of simulating.
"""
from __future__ import annotations

import argparse
import shlex
from pathlib import Path

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("outdir", type=Path, help="directory for report.md and its figures")
    parser.add_argument("--quick", action="store_true", help="shortened experiments (a smoke test, seconds)")
    parser.add_argument("--recording", type=Path, metavar="DIR",
                        help="report on an existing run (stream.bin, rig.json, truth.npz) instead of simulating")
    parser.add_argument("--tum", type=Path, metavar="FILE",
                        help="with --recording: a TUM file tracked live (default: DIR/live.tum if present)")
    parser.add_argument("--workers", type=int, default=2, help="processes for the tuning sweep (default 2)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars on stderr")


def _command_line(args: argparse.Namespace) -> str:
    parts = ["oitrack", "report", str(args.outdir)]
    if args.quick:
        parts.append("--quick")
    if args.recording is not None:
        parts += ["--recording", str(args.recording)]
    if args.tum is not None:
        parts += ["--tum", str(args.tum)]
    return " ".join(shlex.quote(p) for p in parts)


def run(args: argparse.Namespace) -> int:
    from oitrack.analysis.report import run_report

    if args.tum is not None and args.recording is None:
        raise ValueError("--tum needs --recording")
    if args.recording is not None and not args.recording.is_dir():
        raise OSError(f"{args.recording}: not a recording directory")
    if args.workers < 1:
        raise ValueError("--workers must be at least 1")
    path = run_report(
        args.outdir,
        quick=args.quick,
        recording=args.recording,
        live_tum=args.tum,
        workers=args.workers,
        progress=not args.no_progress,
        command=_command_line(args),
    )
    print(path)
    return 0
