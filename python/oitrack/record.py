"""Record a serial port's raw wire-protocol stream to a file, with a live frame count.

``oitrack record --port DEV --baud N --out FILE [--duration S]`` opens the port with
pyserial (8N1, no flow control), writes every byte it receives to ``FILE`` unchanged —
a recording is the raw stream, byte for byte (wire-protocol.md) — and shows on
standard error how many frames of each type arrived and how many were damaged or lost
(an incremental frame counter; the bytes are never altered or dropped). It stops after
``--duration`` seconds, on Ctrl-C / SIGTERM, or when the port hangs up (the device
or emulator closed it, a USB adapter was unplugged: "hang-up", exit 0, the file holds
everything received), and prints a summary.

``--mcap`` writes ``FILE`` as MCAP instead (oitrack.mcapio): the raw bytes go to
``FILE.part`` while recording; at the end they become the MCAP's raw channel and,
with ``--rig``, IMU, blobs, the replay's poses and status and the rig attachment,
and ``FILE.part`` is removed (it is kept if the MCAP cannot be written).
"""
from __future__ import annotations

import argparse
import logging
import signal
import sys
import time

from oitrack import _core


class FrameCounter:
    """Counts frames in a byte stream fed in arbitrary pieces, with the C++ wire
    decoder (io/wire_decoder.hpp: the resynchronisation, CRC, length, sequence and
    lateness rules of ``_core.decode`` and oitrack-rt). ``n_cameras`` fixes how a
    CAMERA payload splits (the rig's; 2 for the sensor unit)."""

    def __init__(self, n_cameras: int = 2) -> None:
        self._dec = _core.StreamDecoder(n_cameras)

    def feed(self, data: bytes) -> None:
        self._dec.feed(data)

    @property
    def stats(self) -> _core.DecoderStats:
        return self._dec.stats

    @property
    def frames(self) -> dict[str, int]:
        c = self._dec.stats.frames_by_type
        return {"imu": c.imu, "camera": c.camera, "resolver": c.resolver, "text": c.text, "unknown": c.unknown}

    @property
    def crc_errors(self) -> int:
        return int(self._dec.stats.crc_errors)

    @property
    def malformed(self) -> int:
        return int(self._dec.stats.malformed)

    @property
    def lost(self) -> int:
        return int(self._dec.stats.lost)

    @property
    def garbage_bytes(self) -> int:
        return int(self._dec.stats.garbage_bytes)

    @property
    def bytes(self) -> int:
        return int(self._dec.stats.bytes)

    @property
    def total(self) -> int:
        return int(self._dec.stats.frames_by_type.total)

    def line(self) -> str:
        f = self.frames
        return (f"imu {f['imu']}, camera {f['camera']}, resolver {f['resolver']}, text {f['text']}"
                + (f", unknown {f['unknown']}" if f["unknown"] else "")
                + f"; crc errors {self.crc_errors}, lost {self.lost}, garbage {self.garbage_bytes} B")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--port", required=True, help="serial device (e.g. /dev/ttyUSB0, /dev/pts/3)")
    parser.add_argument("--baud", type=int, default=115200, help="baud rate (default 115200)")
    parser.add_argument("--out", required=True, help="recording file to write (raw bytes)")
    parser.add_argument("--duration", type=float, default=None, help="stop after this many seconds (default: run on)")
    parser.add_argument("--quiet", action="store_true", help="no live status line, only the summary")
    parser.add_argument("--mcap", action="store_true",
                        help="write --out as MCAP (raw frames; with --rig also IMU, blobs, poses, status, the rig)")
    parser.add_argument("--rig", default=None, help="with --mcap: the rig file, to decode and track the recording")


def run(args: argparse.Namespace) -> int:
    import serial  # pyserial

    if args.duration is not None and not args.duration > 0:
        raise ValueError(f"--duration must be positive, got {args.duration}")
    rig_text = None
    if args.rig is not None:
        if not args.mcap:
            raise ValueError("--rig is for --mcap (a raw recording is the stream alone)")
        from oitrack import _core
        from oitrack.offline import rig_json

        rig_text = rig_json(args.rig)
        _core.rig_validate(rig_text, args.rig)  # before recording, not after
    if args.mcap:
        from oitrack.mcapio import require_mcap

        require_mcap()  # the extra is there before recording
    raw_path = args.out + ".part" if args.mcap else args.out
    try:
        port = serial.Serial(args.port, baudrate=args.baud, bytesize=serial.EIGHTBITS, parity=serial.PARITY_NONE,
                             stopbits=serial.STOPBITS_ONE, xonxoff=False, rtscts=False, dsrdtr=False, timeout=0.1)
    except (serial.SerialException, ValueError) as exc:
        raise OSError(f"cannot open the port {args.port}: {exc}") from None
    counter = FrameCounter()
    stop = {"why": ""}

    def on_signal(signum, frame):  # noqa: ARG001
        stop["why"] = signal.Signals(signum).name

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    bar = None
    if not args.quiet and logging.getLogger("oitrack").isEnabledFor(logging.INFO):
        from tqdm import tqdm

        bar = tqdm(total=args.duration, unit="s", desc="recording", file=sys.stderr, dynamic_ncols=True,
                   bar_format="{desc} {n:.1f}/{total}s {postfix}" if args.duration else "{desc} {n:.1f}s {postfix}")
    t0 = time.monotonic()
    last_ui = t0
    try:
        with open(raw_path, "wb") as out:
            while not stop["why"]:
                now = time.monotonic()
                if args.duration is not None and now - t0 >= args.duration:
                    stop["why"] = "duration reached"
                    break
                try:
                    data = port.read(port.in_waiting or 1)
                except (serial.SerialException, OSError) as exc:
                    # The other end hung up (a pty's master closed, a USB adapter
                    # unplugged): everything read so far is in the file.
                    stop["why"] = f"hang-up: the port closed ({exc})"
                    break
                if data:
                    out.write(data)
                    counter.feed(data)
                if bar is not None and now - last_ui >= 0.2:
                    bar.n = min(now - t0, args.duration) if args.duration else now - t0
                    bar.set_postfix_str(f"{counter.bytes} B; " + counter.line(), refresh=True)
                    last_ui = now
            out.flush()
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        if bar is not None:
            bar.close()
        port.close()
    elapsed = time.monotonic() - t0
    if args.mcap:
        from pathlib import Path

        from oitrack.mcapio import write_mcap

        part = Path(raw_path)
        try:
            counts = write_mcap(args.out, part.read_bytes(), rig_text)
        except (ValueError, OSError) as exc:
            raise type(exc)(f"{exc} (the raw recording is kept in {part})") from None
        part.unlink()
        logging.getLogger(__name__).info("oitrack record: MCAP %s: %s", args.out,
                                         ", ".join(f"{k} {v}" for k, v in counts.items()))
    logging.getLogger(__name__).info("oitrack record: %s: %d B in %.1f s to %s; %s", stop["why"], counter.bytes,
                                     elapsed, args.out, counter.line())
    return 0


__all__ = ["FrameCounter", "add_arguments", "run"]
