"""Export a recording (raw wire stream + rig) as an MCAP file for ROS 2 and Foxglove.

``oitrack export --mcap OUT.mcap --rig RIG.json --input STREAM [--filter F] [-O KEY=VALUE]``
replays the recording (as ``oitrack replay`` does) and writes the raw frames,
IMU (``sensor_msgs/msg/Imu``), blobs, poses
(``geometry_msgs/msg/PoseWithCovarianceStamped``), pose status and the rig
as an attachment (oitrack.mcapio lists the channels). An MCAP input is read
back through its raw channel, and its rig attachment stands in for --rig.
"""
from __future__ import annotations

import argparse
import logging

from oitrack.offline import FILTERS, _option

__all__ = ["add_arguments", "run", "rig_and_stream"]

log = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--mcap", required=True, metavar="OUT.mcap", help="the MCAP file to write")
    parser.add_argument("--rig", default=None,
                        help="rig file (JSON, rig-file.md); optional for an MCAP input with a rig attachment")
    parser.add_argument("--input", required=True, help="the recording: a raw wire-protocol stream or an MCAP file")
    parser.add_argument("--filter", default="riekf", choices=FILTERS, help="estimator for the poses (default: riekf)")
    parser.add_argument("-O", "--option", action="append", type=_option, default=[], metavar="KEY=VALUE",
                        help="tracker option, repeatable (see oitrack replay --list-options)")


def rig_and_stream(rig: str | None, source: str) -> tuple[str, bytes]:
    """The rig's text (--rig, else an MCAP input's attachment) and the stream's bytes."""
    from oitrack.offline import read_stream, rig_json, rig_or_attachment

    stream = bytes(read_stream(source))
    return rig_json(rig_or_attachment(rig, source)), stream


def run(args: argparse.Namespace) -> int:
    from oitrack import mcapio

    rig_text, stream = rig_and_stream(args.rig, args.input)
    if not stream:
        raise ValueError(f"{args.input}: the recording is empty")
    try:
        counts = mcapio.write_mcap(args.mcap, stream, rig_text, filter=args.filter, options=dict(args.option))
    except FileNotFoundError:
        raise OSError(f"{args.mcap}: cannot write the MCAP file (does its folder exist?)") from None
    log.info("oitrack export: wrote %s: %s", args.mcap, ", ".join(f"{mcapio.TOPICS[k]} {v}" for k, v in counts.items()))
    return 0
