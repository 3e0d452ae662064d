"""Play a wire-protocol stream into a pseudo-terminal in real time, like the sensor unit.

``oitrack emulate`` opens a pseudo-terminal pair, puts it in raw mode (8N1, no flow
control, no echo), prints the slave path (``/dev/pts/N``) as the **first line on
standard output**, waits until a reader opens the slave (``--no-wait``: start at
once; a real device does not wait) and then writes the stream into the master at the
pace of its timestamps: each IMU frame at its ``t_us`` (scaled by ``--rate-scale``), every other
byte (CAMERA, RESOLVER, TEXT frames, damage) right after the IMU frame it follows in
the stream — so a CAMERA frame arrives "late", after the IMU frames sent before it,
exactly as the recording has it. ``oitrack-rt --input /dev/pts/N`` then runs as
against the microcontroller.

The stream is a recording (``--stream FILE`` with its ``--rig``) or simulated on the
fly (``--scenario KIND --duration S``; the rig is written to ``--rig PATH`` if given,
else next to a temporary file, and its path is reported on standard error).

Faults (``--fault``, repeatable, reproducible with ``--seed``):

``corrupt:P``      flip one bit in each byte with probability P
``drop:P``         drop each frame with probability P
``garbage:R``      insert bursts of 8–200 random bytes, R bursts per second
``sync:R``         insert false sync sequences (A5 5A + plausible header + junk), R per second
``disconnect:T``   close the master T seconds into the stream: the port disappears
``stall:T:D``      from T seconds into the stream send nothing for D seconds (a hiccup; the
                   backlog follows at once)

Fault times are stream time (seconds after the first IMU frame, before --rate-scale).

``--reset-at T`` (repeatable) makes the emulated device restart T seconds into the
stream as wire-protocol.md's "Device reset" says: it sends nothing for ``--reset-gap``
seconds (default 0.2; what was due then is lost, and so is a CAMERA frame exposed
before the restart), then its boot banner (TEXT, seq 0) first; from there every
per-type seq starts again at 0 and t_us at ``--reset-t0-us`` (default 0) plus the time
since it came back. The frames are re-encoded with the C++ encoder.

The emulator stops within a few milliseconds when its reader goes away (it closes
the slave: the master polls POLLHUP; with ``--output`` a FIFO or pipe whose reader
closes: EPIPE), says ``reader gone`` on standard error and exits 0, like a device
whose host hung up. ``--output PATH`` writes into an existing FIFO (opened when a
reader is there) or, with ``-``, into standard output (a pipe) instead of a
pseudo-terminal; the device path line is then not printed.

At the end the emulator waits until the reader has taken everything (``--linger``
seconds at most), closes the master — the reader sees a hang-up — and prints what it
sent and what it damaged on standard error.
"""
from __future__ import annotations

import argparse
import array
import errno
import fcntl
import logging
import os
import random
import select
import signal
import stat
import sys
import tempfile
import termios
import time
import tty
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterator, Sequence

from oitrack import _core

log = logging.getLogger(__name__)

SYNC = b"\xa5\x5a"
HEADER = 10
TYPE_IMU, TYPE_CAMERA, TYPE_RESOLVER, TYPE_TEXT = 1, 2, 3, 4

# --- wire protocol helpers (wire-protocol.md): the C++ implementation --------------


def crc16(data: bytes, crc: int = 0xFFFF) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection), io/crc16.hpp:
    ``crc16(b"123456789") == 0x29B1``."""
    return int(_core.crc16(data, crc))


def encode_frame(ftype: int, seq: int, t_us: int, payload: bytes) -> bytes:
    """One frame: sync, type, length, seq, t_us, payload, CRC (little-endian), by the
    C++ encoder (io/wire_encoder.hpp, the firmware's); seq and t_us are taken modulo
    2**16 and 2**32 as on the wire. A payload over 255 bytes raises ValueError."""
    return bytes(_core.encode_frame(int(ftype), int(seq) & 0xFFFF, int(t_us) & 0xFFFFFFFF, payload))


@dataclass
class WireFrame:
    """A frame found in a byte stream: ``data[start:end]`` is the whole frame."""

    start: int
    end: int
    ftype: int
    seq: int
    t_us: int

    def payload(self, data: bytes) -> bytes:
        return data[self.start + HEADER : self.end - 2]


def scan_frames(data: bytes) -> Iterator[WireFrame]:
    """CRC-valid frames of a complete byte stream, in order, by the C++ decoder's framing
    (damaged bytes are skipped as it does: resume after the first sync byte of a bad candidate)."""
    for start, end, ftype, seq, t_us in _core.scan_frames(data):
        yield WireFrame(start, end, ftype, seq, t_us)


@dataclass
class Chunk:
    """Bytes to send at ``t`` seconds after the start of the stream."""

    t: float  # wall seconds after the start (stream time / rate_scale)
    data: bytes
    frames: int = 0
    stream_t: float = 0.0  # stream seconds after the first IMU frame
    ext_us: int = 0  # the chunk's IMU frame's t_us, unwrapped (device µs of the original stream)


def schedule(data: bytes, rate_scale: float = 1.0) -> list[Chunk]:
    """Split a stream into timed chunks: a chunk starts at each IMU frame (sent at its
    unwrapped ``t_us`` relative to the first one, divided by ``rate_scale``) and carries
    every byte up to the next IMU frame; bytes before the first IMU frame go at 0."""
    if not rate_scale > 0:
        raise ValueError(f"--rate-scale must be positive, got {rate_scale}")
    chunks: list[Chunk] = []
    t0_us: int | None = None
    last_raw = 0
    ext = 0  # unwrapped µs of the newest IMU frame
    cur_ext = 0
    seen_imu = False
    cut = 0  # start of the current chunk
    cur_t = 0.0
    in_chunk = 0
    for f in scan_frames(data):
        if f.ftype == TYPE_IMU:
            if t0_us is None:
                t0_us = last_raw = ext = f.t_us
            else:
                d = (f.t_us - last_raw) & 0xFFFFFFFF
                if d >= 1 << 31:
                    d -= 1 << 32
                if d > 0:  # an out-of-order IMU frame goes with its neighbours
                    ext += d
                    last_raw = f.t_us
            if f.start > cut or in_chunk:
                # (bytes before the first IMU frame go with it: its clock)
                chunks.append(Chunk(cur_t / rate_scale, data[cut : f.start], in_chunk, cur_t,
                                    cur_ext if seen_imu else ext))
            seen_imu = True
            cut, in_chunk = f.start, 0
            cur_t = (ext - t0_us) / 1e6
            cur_ext = ext
        in_chunk += 1
    if cut < len(data):
        chunks.append(Chunk(cur_t / rate_scale, data[cut:], in_chunk, cur_t, cur_ext))
    return chunks


DEFAULT_BANNER = "oitrack emulate: device restarted"


@dataclass
class ResetReport:
    at: float  # stream s
    gap: float
    lost_frames: int = 0  # not sent: due while rebooting, or exposed before the restart


def device_reset(chunks: list[Chunk], at: float, gap: float = 0.2, t0_us: int = 0,
                 banner: str = DEFAULT_BANNER) -> tuple[list[Chunk], ResetReport]:
    """The chunks as a device that restarts ``at`` stream seconds would send them
    (wire-protocol.md, "Device reset"): nothing for ``gap`` seconds, then the boot
    banner (TEXT, seq 0) first; every frame from then on re-encoded with its type's seq
    counting again from 0 and t_us = ``t0_us`` + (its time − the moment it came back).
    A frame sampled before that moment (a CAMERA frame read out late) is lost with the
    reset. Bytes that are no frame (damage in a recording) pass unchanged. Chunks keep
    their schedule."""
    if not (at >= 0 and gap >= 0):
        raise ValueError(f"--reset-at {at} / --reset-gap {gap}: times must not be negative")
    if not 0 <= t0_us <= 0xFFFFFFFF:
        raise ValueError(f"--reset-t0-us {t0_us}: must be 0 .. 2**32-1")
    rep = ResetReport(at, gap)
    if not chunks:
        return chunks, rep
    first_ext = chunks[0].ext_us - round(chunks[0].stream_t * 1e6)
    boot_ext = first_ext + round((at + gap) * 1e6)
    seq: dict[int, int] = {}
    out: list[Chunk] = []
    banner_sent = False
    for c in chunks:
        if c.stream_t < at - 1e-9:
            out.append(c)
            continue
        if c.stream_t < at + gap - 1e-9:  # rebooting: silence
            rep.lost_frames += c.frames
            continue
        data = c.data
        buf = bytearray()
        if not banner_sent:
            buf += encode_frame(TYPE_TEXT, 0, t0_us, banner.encode("utf-8")[:255])
            seq[TYPE_TEXT] = 1
            banner_sent = True
        pos = 0
        frames = 1 if buf else 0  # the banner
        # The others are placed on the clock against the chunk's IMU frame.
        anchor = next((f.t_us for f in scan_frames(data) if f.ftype == TYPE_IMU), None)
        for f in scan_frames(data):
            buf += data[pos : f.start]
            pos = f.end
            d = 0
            if anchor is not None:
                d = (f.t_us - anchor) & 0xFFFFFFFF
                if d >= 1 << 31:
                    d -= 1 << 32
            ext = c.ext_us + d
            if ext < boot_ext:
                rep.lost_frames += 1
                continue
            n = seq.get(f.ftype, 0)
            seq[f.ftype] = n + 1
            buf += encode_frame(f.ftype, n, t0_us + ext - boot_ext, f.payload(data))
            frames += 1
        buf += data[pos:]
        out.append(Chunk(c.t, bytes(buf), frames, c.stream_t, c.ext_us))
    return out, rep


# --- faults ------------------------------------------------------------------


@dataclass
class Faults:
    corrupt: float = 0.0
    drop: float = 0.0
    garbage: float = 0.0
    sync: float = 0.0
    disconnect: float | None = None
    stalls: list[tuple[float, float]] = field(default_factory=list)
    # What was done (reported at the end).
    flipped_bytes: int = 0
    dropped_frames: int = 0
    garbage_bursts: int = 0
    garbage_bytes: int = 0
    false_syncs: int = 0

    @classmethod
    def parse(cls, specs: Sequence[str]) -> "Faults":
        f = cls()
        for spec in specs:
            kind, _, rest = spec.partition(":")
            vals = rest.split(":") if rest else []
            try:
                nums = [float(v) for v in vals]
            except ValueError:
                raise ValueError(f"--fault {spec!r}: {rest!r} is not a number") from None
            need = {"corrupt": 1, "drop": 1, "garbage": 1, "sync": 1, "disconnect": 1, "stall": 2}
            if kind not in need:
                raise ValueError(f"--fault {spec!r}: unknown fault {kind!r} (use {', '.join(need)})")
            if len(nums) != need[kind] or any(v < 0 for v in nums):
                raise ValueError(f"--fault {spec!r}: {kind} needs {need[kind]} non-negative number(s)")
            if kind in ("corrupt", "drop") and nums[0] > 1:
                raise ValueError(f"--fault {spec!r}: a probability is at most 1")
            if kind == "stall":
                f.stalls.append((nums[0], nums[1]))
            elif kind == "disconnect":
                f.disconnect = nums[0]
            else:
                setattr(f, kind, nums[0])
        return f

    @property
    def any_damage(self) -> bool:
        return bool(self.corrupt or self.drop or self.garbage or self.sync)

    def apply(self, chunks: list[Chunk], rng: random.Random) -> list[Chunk]:
        """Damage the chunks in place of the stream (their timing stays)."""
        if not self.any_damage:
            return chunks
        out = []
        last_t = 0.0
        for c in chunks:
            data = c.data
            if self.drop:
                kept = bytearray()
                pos = 0
                for fr in scan_frames(data):
                    if rng.random() < self.drop:
                        kept += data[pos : fr.start]
                        pos = fr.end
                        self.dropped_frames += 1
                kept += data[pos:]
                data = bytes(kept)
            if self.corrupt and data:
                buf = bytearray(data)
                # Geometric skipping: O(number of flips), not O(bytes).
                i = int(rng.expovariate(self.corrupt)) if self.corrupt < 1 else 0
                while i < len(buf):
                    buf[i] ^= 1 << rng.randrange(8)
                    self.flipped_bytes += 1
                    i += 1 + (int(rng.expovariate(self.corrupt)) if self.corrupt < 1 else 0)
                data = bytes(buf)
            dt = max(c.t - last_t, 0.0)
            last_t = c.t
            extra = b""
            if self.garbage and rng.random() < self.garbage * dt:
                n = rng.randint(8, 200)
                extra += bytes(rng.getrandbits(8) for _ in range(n))
                self.garbage_bursts += 1
                self.garbage_bytes += n
            if self.sync and rng.random() < self.sync * dt:
                ftype = rng.choice((TYPE_IMU, TYPE_CAMERA, TYPE_RESOLVER, TYPE_TEXT))
                length = rng.randrange(256)
                junk = bytes(rng.getrandbits(8) for _ in range(rng.randint(0, 30)))
                extra += SYNC + bytes((ftype, length)) + junk
                self.false_syncs += 1
            out.append(Chunk(c.t, extra + data if rng.random() < 0.5 else data + extra, c.frames, c.stream_t))
        return out

    def report(self) -> str:
        return (
            f"flipped bytes {self.flipped_bytes}, dropped frames {self.dropped_frames}, "
            f"garbage bursts {self.garbage_bursts} ({self.garbage_bytes} B), false syncs {self.false_syncs}"
        )


# --- the pseudo-terminal -----------------------------------------------------


def _write_nonblocking(fd: int, data: bytes, stop: Callable[[], bool], patience: float,
                       reader_present: Callable[[], bool]) -> tuple[bool, bool]:
    """Writes all of ``data`` to a non-blocking fd: (all written, reader gone). It gives up
    when nobody took bytes for ``patience`` seconds (a device does not wait for its host:
    the rest is lost), when ``stop()``, or when the port failed; the reader is gone when
    ``reader_present()`` says so or the write hit EPIPE/EIO (BrokenPipeError: it closed its end)."""
    view = memoryview(data)
    waited = 0.0
    while view:
        try:
            n = os.write(fd, view)
        except BlockingIOError:
            if not reader_present():
                return False, True
            if stop() or waited >= patience:
                return False, False
            select.select([], [fd], [], 0.05)
            waited += 0.05
            continue
        except OSError as exc:
            return False, exc.errno in (errno.EIO, errno.EPIPE)
        view = view[n:]
        waited = 0.0
    return True, False


class PtyPort:
    """A raw pseudo-terminal pair; the slave is the "device" a reader opens.

    The emulator keeps only the master open, so it can tell whether a reader has
    the slave open: the master polls POLLHUP while nobody does."""

    def __init__(self, link: str | None = None):
        self.master, slave = os.openpty()
        try:
            for fd in (self.master, slave):
                tty.setraw(fd, termios.TCSANOW)
                attrs = termios.tcgetattr(fd)
                attrs[2] &= ~(termios.CSTOPB | termios.PARENB | getattr(termios, "CRTSCTS", 0))
                attrs[2] |= termios.CS8 | termios.CLOCAL | termios.CREAD
                attrs[0] &= ~(termios.IXON | termios.IXOFF | termios.IXANY)
                termios.tcsetattr(fd, termios.TCSANOW, attrs)
            self.path = os.ttyname(slave)
        finally:
            os.close(slave)
        os.set_blocking(self.master, False)
        self._probe: int | None = None
        self.hung_up = False
        self.link = None
        if link:
            p = Path(link)
            if p.is_symlink() or p.exists():
                if not p.is_symlink():
                    raise OSError(f"--link {link}: exists and is not a symbolic link")
                p.unlink()
            p.symlink_to(self.path)
            self.link = p

    def reader_present(self) -> bool:
        """A reader has the slave open (the master polls POLLHUP while nobody does)."""
        if self.master is None:
            return False
        p = select.poll()
        p.register(self.master, select.POLLOUT)
        return not any(ev & (select.POLLHUP | select.POLLERR | select.POLLNVAL) for _, ev in p.poll(0))

    def wait_reader(self, stop: Callable[[], bool]) -> bool:
        """Block until a reader has the slave open (False if stopped first)."""
        while not self.reader_present():
            if stop():
                return False
            time.sleep(0.005)
        return True

    def unread(self) -> int:
        """Bytes written but not yet read by the other side. The slave is opened for the
        query and closed again at once: held open, it would hide the reader's hang-up."""
        try:
            probe = os.open(self.path, os.O_RDONLY | os.O_NOCTTY | os.O_NONBLOCK)
        except OSError:
            return 0
        buf = array.array("i", [0])
        try:
            fcntl.ioctl(probe, termios.FIONREAD, buf, True)
        except OSError:
            return 0
        finally:
            os.close(probe)
        return int(buf[0])

    def write(self, data: bytes, stop: Callable[[], bool] = lambda: False, patience: float = 1.0) -> bool:
        """Writes all of ``data``; False when some could not go out: nobody took bytes
        for ``patience`` seconds (a device does not wait for its host: the rest is lost),
        the reader went away (``self.hung_up``), or the port failed."""
        ok, gone = _write_nonblocking(self.master, data, stop, patience, self.reader_present)
        self.hung_up = self.hung_up or gone
        return ok

    def close(self) -> None:
        for name in ("master", "_probe"):
            fd = getattr(self, name)
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
                setattr(self, name, None)
        if self.link is not None:
            try:
                self.link.unlink()
            except OSError:
                pass
            self.link = None


class FdPort:
    """A FIFO (``--output PATH``) or standard output (``--output -``): a pipe whose
    reader leaving shows as EPIPE / POLLERR. Same interface as :class:`PtyPort`."""

    link = None

    def __init__(self, output: str, wait: bool = True):
        self.hung_up = False
        self._owned = output != "-"
        if output == "-":
            self.path = "<stdout>"
            self.fd = sys.stdout.fileno()
        else:
            self.path = output
            try:
                st = os.stat(output)
            except OSError:
                raise OSError(f"--output {output}: no such FIFO (make it with mkfifo, or use '-')") from None
            if not stat.S_ISFIFO(st.st_mode):
                raise OSError(f"--output {output}: not a FIFO (use a FIFO or '-')")
            self.fd = -1
            self._wait = wait
        self._blocking_before: bool | None = None

    def _open(self, stop: Callable[[], bool]) -> bool:
        if self.fd >= 0:
            return True
        while True:
            try:
                self.fd = os.open(self.path, os.O_WRONLY | os.O_NONBLOCK)  # ENXIO until a reader is there
                return True
            except OSError as exc:
                if exc.errno != errno.ENXIO:
                    raise OSError(f"--output {self.path}: {exc.strerror}") from None
            if stop():
                return False
            time.sleep(0.005)

    def reader_present(self) -> bool:
        if self.fd < 0:
            return False
        p = select.poll()
        p.register(self.fd, select.POLLOUT)
        return not any(ev & (select.POLLERR | select.POLLHUP | select.POLLNVAL) for _, ev in p.poll(0))

    def wait_reader(self, stop: Callable[[], bool]) -> bool:
        return self._open(stop)

    def unread(self) -> int:
        if self.fd < 0:
            return 0
        buf = array.array("i", [0])
        try:
            fcntl.ioctl(self.fd, termios.FIONREAD, buf, True)
        except OSError:
            return 0
        return int(buf[0])

    def write(self, data: bytes, stop: Callable[[], bool] = lambda: False, patience: float = 1.0) -> bool:
        if self.fd < 0 and not self._open(lambda: True):
            return False  # --no-wait and nobody reading yet: lost, like on a serial line
        if self._blocking_before is None:
            self._blocking_before = os.get_blocking(self.fd)
            os.set_blocking(self.fd, False)
        ok, gone = _write_nonblocking(self.fd, data, stop, patience, lambda: True)
        self.hung_up = self.hung_up or gone
        return ok

    def close(self) -> None:
        if self.fd >= 0:
            if self._owned:
                os.close(self.fd)
            elif self._blocking_before is not None:
                try:
                    os.set_blocking(self.fd, self._blocking_before)
                except OSError:
                    pass
        self.fd = -1


def _sleep_until(deadline: float) -> None:
    """Sleep to ``deadline`` (perf_counter seconds): coarse sleep, then a short spin."""
    while True:
        left = deadline - time.perf_counter()
        if left <= 0:
            return
        if left > 0.002:
            time.sleep(left - 0.0015)
        elif left > 0.0002:
            time.sleep(0)
        # else: spin the last 0.2 ms


@dataclass
class PlayResult:
    chunks: int = 0
    bytes: int = 0
    frames: int = 0
    disconnected: bool = False
    interrupted: bool = False
    reader_gone: bool = False  # the reader closed the device: stopped
    late_max: float = 0.0  # s, worst lateness of a write against its schedule
    write_errors: int = 0


def play(port: "PtyPort | FdPort", chunks: list[Chunk], faults: Faults, start_delay: float = 0.0,
         wait_reader: bool = True) -> PlayResult:
    """Write the chunks at their times (perf_counter based), once a reader is there
    (``wait_reader``) and ``start_delay`` seconds later. Stops as soon as a reader that
    was there has gone (``reader_gone``): checked before every write and every 50 ms
    while waiting."""
    res = PlayResult()
    stalls = sorted(faults.stalls)
    stop = {"flag": False}

    def on_signal(signum, frame):  # noqa: ARG001
        stop["flag"] = True

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        if wait_reader and not port.wait_reader(lambda: stop["flag"]):
            res.interrupted = True
            return res
        seen = {"reader": port.reader_present()}

        def gone() -> bool:
            if port.hung_up:
                return True
            here = port.reader_present()
            if here:
                seen["reader"] = True
            return seen["reader"] and not here

        def wait_until(deadline: float) -> bool:
            """Sleeps to the deadline; False when stopped or the reader went meanwhile."""
            while deadline - time.perf_counter() > 0.05:
                time.sleep(0.05)
                if stop["flag"] or gone():
                    return False
            _sleep_until(deadline)
            return True

        t_start = time.perf_counter() + start_delay
        for c in chunks:
            if stop["flag"]:
                res.interrupted = True
                break
            if gone():
                res.reader_gone = True
                break
            if faults.disconnect is not None and c.stream_t >= faults.disconnect:
                res.disconnected = True
                break
            due = t_start + c.t
            for t0, d in stalls:
                # Nothing goes out for d (wall) seconds from stream time t0; what was
                # due meanwhile follows at once.
                if c.stream_t >= t0:
                    t0_wall = t0 * c.t / c.stream_t if c.stream_t > 0 else 0.0
                    if due < t_start + t0_wall + d:
                        due = t_start + t0_wall + d
            if not wait_until(due):
                res.interrupted = stop["flag"]
                res.reader_gone = not stop["flag"]
                break
            res.late_max = max(res.late_max, time.perf_counter() - due)
            if not port.write(c.data, lambda: stop["flag"]):
                if port.hung_up or gone():
                    res.reader_gone = True
                    break
                res.write_errors += 1
            res.chunks += 1
            res.bytes += len(c.data)
            res.frames += c.frames
    finally:
        for s, h in old.items():
            signal.signal(s, h)
    return res


def _load_stream(args: argparse.Namespace) -> tuple[bytes, str]:
    """(stream bytes, rig path)."""
    if args.stream:
        if args.scenario:
            raise ValueError("give either --stream FILE or --scenario KIND, not both")
        if not args.rig:
            raise ValueError("--stream needs the recording's --rig RIG.json (oitrack-rt needs it too)")
        stream = Path(args.stream).read_bytes()
        if not Path(args.rig).is_file():
            raise OSError(f"--rig {args.rig}: no such file")
        return stream, args.rig
    if not args.scenario:
        raise ValueError("give --stream FILE (with --rig) or --scenario KIND --duration S")
    from oitrack import sim

    cfg = sim.ScenarioConfig(kind=args.scenario, duration=args.duration, seed=args.seed, imu_rate=args.imu_rate)
    sc = sim.simulate(cfg)
    rig_path = args.rig
    if not rig_path:
        rig_path = os.path.join(tempfile.mkdtemp(prefix="oitrack-emulate-"), "rig.json")
    Path(rig_path).write_text(sc.rig_json)
    return sc.stream, rig_path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    src = parser.add_argument_group("stream (one of)")
    src.add_argument("--stream", help="a recording (raw wire-protocol bytes) to play")
    src.add_argument("--scenario", choices=["static", "rail", "sinusoid", "handheld"], help="simulate one instead")
    parser.add_argument("--rig", help="with --stream: its rig file; with --scenario: where to write the rig")
    parser.add_argument("--duration", type=float, default=30.0, help="--scenario: seconds (default 30)")
    parser.add_argument("--imu-rate", type=float, default=250.0, help="--scenario: IMU rate, Hz (default 250)")
    parser.add_argument("--rate-scale", type=float, default=1.0, help="play faster (>1) or slower (<1) than real time")
    parser.add_argument("--link", help="also make a symbolic link PATH -> the slave device (removed at the end)")
    parser.add_argument("--fault", action="append", default=[], metavar="KIND:ARGS",
                        help="corrupt:P, drop:P, garbage:R, sync:R, disconnect:T, stall:T:D (repeatable)")
    parser.add_argument("--seed", type=int, default=1, help="for the faults and --scenario (default 1)")
    parser.add_argument("--start-delay", type=float, default=0.2,
                        help="seconds from a reader opening the device to the first byte (default 0.2)")
    parser.add_argument("--no-wait", action="store_true",
                        help="start at once (after --start-delay) instead of waiting for a reader to open the device")
    parser.add_argument("--linger", type=float, default=2.0,
                        help="at the end, wait at most this long for the reader to take everything (default 2)")
    parser.add_argument("--reset-at", type=float, action="append", default=[], metavar="SECONDS",
                        help="the device restarts SECONDS into the stream: silence, boot banner, seq and t_us "
                             "start again (repeatable)")
    parser.add_argument("--reset-gap", type=float, default=0.2, metavar="SECONDS",
                        help="--reset-at: nothing is sent while the device reboots (default 0.2)")
    parser.add_argument("--reset-t0-us", type=int, default=0, metavar="US",
                        help="--reset-at: the device clock when it is back (default 0)")
    parser.add_argument("--output", default=None, metavar="FIFO|-",
                        help="write into this FIFO, or '-' for standard output, instead of a pseudo-terminal")


def run(args: argparse.Namespace) -> int:
    faults = Faults.parse(args.fault)
    stream, rig_path = _load_stream(args)
    chunks = schedule(stream, args.rate_scale)
    if not chunks:
        raise ValueError("the stream holds no wire-protocol frames")
    resets = []
    for at in sorted(args.reset_at):
        chunks, rep = device_reset(chunks, at, args.reset_gap, args.reset_t0_us)
        resets.append(rep)
    chunks = faults.apply(chunks, random.Random(args.seed))
    port: PtyPort | FdPort
    if args.output is not None:
        if args.link:
            raise ValueError("--link goes with the pseudo-terminal, not with --output")
        port = FdPort(args.output)
    else:
        port = PtyPort(args.link)
    left = 0
    try:
        if args.output is None:
            sys.stdout.write(port.path + "\n")
            sys.stdout.flush()
        log.info("%s", f"oitrack emulate: device {port.path}" + (f" (link {port.link})" if port.link else "")
                 + f", rig {rig_path}, {len(stream)} B over {chunks[-1].t:.1f} s"
                 + "".join(f"; device reset at {r.at:g} s ({r.gap:g} s reboot)" for r in resets))
        res = play(port, chunks, faults, args.start_delay, wait_reader=not args.no_wait)
        if not (res.disconnected or res.reader_gone or res.interrupted):
            # Bytes written to the master reach the slave's buffer a little later
            # (the kernel's flip buffer), so "nothing unread" must hold for a while.
            deadline = time.monotonic() + max(args.linger, 0.0)
            quiet = 0
            while time.monotonic() < deadline and quiet < 5:
                if not port.reader_present():
                    res.reader_gone = True
                    break
                time.sleep(0.02)
                quiet = quiet + 1 if port.unread() == 0 else 0
        left = 0 if res.reader_gone else port.unread()
    finally:
        port.close()
    how = ("disconnected" if res.disconnected else "interrupted" if res.interrupted
           else "reader gone" if res.reader_gone else "done")
    lost = sum(r.lost_frames for r in resets)
    log.info("%s", f"oitrack emulate: {how}: sent {res.bytes} B in {res.chunks} writes ({res.frames} frames), "
             f"{res.write_errors} writes not taken, {left} B unread at close, worst lateness {res.late_max * 1e3:.2f} ms; "
             f"faults: {faults.report()}" + (f"; {len(resets)} device reset(s), {lost} frames lost to them" if resets else ""))
    return 0


__all__ = ["crc16", "encode_frame", "scan_frames", "schedule", "device_reset", "ResetReport", "Faults", "PtyPort",
           "FdPort", "play", "add_arguments", "run"]
