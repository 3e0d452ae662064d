"""The ``oitrack`` command line: one sub-command per module, imported lazily.

``oitrack [-v | -q] COMMAND ...``. Messages go through :mod:`logging` (logger
``oitrack``) to standard error: ``-q`` keeps warnings and errors only, ``-v``
adds debug messages and the traceback of an unexpected error.

Exit status: 0 done; 1 an unexpected error (one line ``oitrack: error: …``;
the traceback with ``-v``); 2 bad usage, a bad input file or value, a file
that cannot be read or written, or a missing optional package (one line
``oitrack COMMAND: error: …``); 130 interrupted. Some commands document more
codes of their own (``oitrack rig check``).
"""
from __future__ import annotations

import argparse
import importlib
import logging
import re
import sys
import traceback
from typing import Sequence

from oitrack._extras import MissingExtra

# (name, module, help). Each module defines ``add_arguments(parser)`` and
# ``run(args) -> int``; it may list in ``NUMBER_LIST_OPTIONS`` the options
# whose value is a comma-separated list of numbers (see _join_number_lists).
COMMANDS: list[tuple[str, str, str]] = [
    ("demo", "oitrack.demo", "simulate the paper's rail experiment and track it"),
    ("simulate", "oitrack.sim", "write a simulated stream, rig and ground truth"),
    ("replay", "oitrack.offline", "run a recording through an estimator"),
    ("calibrate", "oitrack.calibrate", "calibrate cameras, stereo rig, sensor unit"),
    ("emulate", "oitrack.emulate", "play a stream into a pseudo-terminal in real time"),
    ("record", "oitrack.record", "record a serial port's raw stream"),
    ("view", "oitrack.view", "show a run in rerun: post hoc from a recording, or live from oitrack-rt --udp"),
    ("export", "oitrack.export", "export a recording and its replay as MCAP (ROS 2, Foxglove)"),
    ("report", "oitrack.report", "run the experiments and write a report"),
    ("rig", "oitrack.rig_check", "check a rig file (tool design); import and export calibrations (OpenCV, Kalibr, ROS)"),
    ("hil", "oitrack.hil", "run the acquisition firmware in simavr against a simulated scenario"),
]

log = logging.getLogger("oitrack")

# A value that argparse would take for an option: "-0.0086,0.01,0", "-1e-3", "-.5".
_NEGATIVE_NUMBERS = re.compile(r"^-(\d|\.\d)[0-9eE.,;:+\-]*$")


def _join_number_lists(argv: list[str], options: set[str]) -> list[str]:
    """``--opt -0.1,0,0`` → ``--opt=-0.1,0,0`` for the options in ``options``.

    argparse reads a token that starts with '-' and is not a plain negative
    number as an option, so ``--accel-bias -0.0086,0.01,0`` would fail with
    "expected one argument".
    """
    out: list[str] = []
    i = 0
    while i < len(argv):
        tok = argv[i]
        if tok in options and i + 1 < len(argv) and _NEGATIVE_NUMBERS.match(argv[i + 1]):
            out.append(f"{tok}={argv[i + 1]}")
            i += 2
            continue
        out.append(tok)
        i += 1
    return out


def _configure_logging(verbosity: int) -> None:
    level = logging.DEBUG if verbosity > 0 else logging.WARNING if verbosity < 0 else logging.INFO
    for h in list(log.handlers):
        if getattr(h, "_oitrack_cli", False):
            log.removeHandler(h)
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("%(message)s"))
    handler._oitrack_cli = True  # type: ignore[attr-defined]
    log.addHandler(handler)
    log.setLevel(level)
    log.propagate = False


def build_parser(number_list_options: set[str] | None = None) -> argparse.ArgumentParser:
    from oitrack import __version__

    parser = argparse.ArgumentParser(
        prog="oitrack",
        description="Optical-inertial tracking (RIEKF)",
        epilog="exit status: 0 done, 1 unexpected error (traceback with -v), 2 bad usage, input or file, "
        "or a missing optional package, 130 interrupted",
    )
    parser.add_argument("--version", action="version", version=f"oitrack {__version__}")
    g = parser.add_mutually_exclusive_group()
    g.add_argument("-v", "--verbose", action="store_const", const=1, default=0, dest="log_verbosity",
                   help="debug messages, and the traceback of an unexpected error")
    g.add_argument("-q", "--quiet", action="store_const", const=-1, dest="log_verbosity",
                   help="warnings and errors only")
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
        if number_list_options is not None:
            number_list_options.update(getattr(mod, "NUMBER_LIST_OPTIONS", ()))
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    number_lists: set[str] = set()
    parser = build_parser(number_lists)
    args = parser.parse_args(_join_number_lists(argv, number_lists))
    _configure_logging(args.log_verbosity)
    if not getattr(args, "_run", None):
        parser.print_help()
        return 2
    log.debug("oitrack %s: %s", args.command, {k: v for k, v in vars(args).items() if not k.startswith("_")})
    try:
        return int(args._run(args) or 0)
    except (ValueError, OSError, MissingExtra) as exc:
        log.error("oitrack %s: error: %s", args.command, exc)
        if args.log_verbosity > 0:
            log.debug("%s", "".join(traceback.format_exception(exc)).rstrip())
        return 2
    except KeyboardInterrupt:
        return 130
    except Exception as exc:  # noqa: BLE001 - the one-line report of a bug
        if args.log_verbosity > 0:
            log.error("%s", "".join(traceback.format_exception(exc)).rstrip())
        log.error("oitrack: error: %s: %s%s", type(exc).__name__, exc,
                  "" if args.log_verbosity > 0 else " (run with -v for the traceback)")
        return 1


if __name__ == "__main__":
    sys.exit(main())
