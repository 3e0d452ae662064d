"""The ``oitrack`` command line: one sub-command per module, imported lazily."""
from __future__ import annotations

import argparse
import importlib
import sys
from typing import Sequence

# (name, module, help). Each module defines ``add_arguments(parser)`` and
# ``run(args) -> int``.
COMMANDS: list[tuple[str, str, str]] = [
    ("demo", "oitrack.demo", "simulate the paper's rail experiment and track it"),
    ("simulate", "oitrack.sim", "write a simulated stream, rig and ground truth"),
    ("replay", "oitrack.replay", "run a recording through an estimator"),
    ("calibrate", "oitrack.calibrate", "calibrate cameras, stereo rig, sensor unit"),
    ("emulate", "oitrack.emulate", "play a stream into a pseudo-terminal in real time"),
    ("record", "oitrack.record", "record a serial port's raw stream"),
    ("report", "oitrack.report", "run the experiments and write a report"),
    ("rig", "oitrack.rig_check", "check a rig file: marker layout (tool design)"),
    ("hil", "oitrack.hil", "run the acquisition firmware in simavr against a simulated scenario"),
]


def build_parser() -> argparse.ArgumentParser:
    from oitrack import __version__

    parser = argparse.ArgumentParser(prog="oitrack", description="Optical-inertial tracking (RIEKF)")
    parser.add_argument("--version", action="version", version=f"oitrack {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, module, help_text in COMMANDS:
        try:
            mod = importlib.import_module(module)
        except ModuleNotFoundError as exc:  # a command not built into this version
            if exc.name == module:
                continue
            raise
        p = sub.add_parser(name, help=help_text, description=(mod.__doc__ or help_text).strip().splitlines()[0])
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "_run", None):
        parser.print_help()
        return 2
    try:
        return int(args._run(args) or 0)
    except (ValueError, OSError) as exc:
        print(f"oitrack {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
