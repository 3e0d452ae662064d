"""Hardware in the loop, simulated: the acquisition firmware in simavr against the simulator.

``oitrack hil --scenario rail --duration 20 --out DIR`` runs the chain a user with the
hardware would run, with every part but the chip simulated:

1. the project's simulator makes the scenario and a **sensor trace**: the IMU counts of
   every sample and the blobs of an exposure at every sample instant, noise included,
   as the ADIS16355 and the Wiimote sensors would hold them (the camera blobs rounded
   to the sensor's whole pixels, sizes to its 4 bits);
2. ``firmware/build/oitrack-hil`` loads the firmware's ELF into a simulated ATmega2560
   at 16 MHz whose SPI and I2C peripherals answer from the trace; the bytes the firmware
   sends on its UART go into a pseudo-terminal (and ``DIR/stream.bin``);
3. ``oitrack-rt`` reads the pseudo-terminal like a serial port and writes its poses;
4. the poses are compared with the truth, and with ``oitrack-rt`` on the same scenario
   streamed directly (every sample, the camera exposures the firmware read, encoded
   as ``oitrack simulate`` encodes them): once with the sensor values the trace holds
   (``direct-sensor.bin``: what the firmware itself costs) and once with the
   simulator's 1/16-pixel blobs (``direct.bin``: adds the cost of the sensor's whole
   pixels).

DIR gets what ``oitrack simulate`` leaves (``rig.json``, ``truth.tum`` on the
firmware's clock, ``stream.bin``: the firmware's bytes, replayable), plus ``trace.bin``,
``direct.bin``, the two pose files, the harness's ``hil-stats.json`` and ``hil.json``
(timing, CPU budget, accuracy).

The sensor trace file is read by the harness; its layout is in
``firmware/hil/oitrack_hil.c``.
"""
from __future__ import annotations

import argparse
import json
import os
import struct
import subprocess
import sys
import tty
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from oitrack.emulate import TYPE_CAMERA, TYPE_IMU, TYPE_TEXT, encode_frame, scan_frames
from oitrack.demo import find_rt  # the one search for oitrack-rt

TRACE_MAGIC = b"OITRACE1"
EMPTY = 0xFFFF
ADIS_MIN, ADIS_MAX = -8192, 8191  # 14-bit two's complement output registers
WII_W, WII_H = 1024, 768  # the sensor's coordinate range
REPO = Path(__file__).resolve().parents[2]

# The firmware builds (firmware/Makefile): IMU rate -> (ELF name, camera ratio, baud).
VARIANTS: dict[str, tuple[str, int, int, int]] = {
    "250": ("oitrack-fw.elf", 250, 10, 115200),
    "1k": ("oitrack-fw-1k.elf", 1000, 40, 500000),
    "slow": ("oitrack-fw-slow.elf", 250, 10, 57600),
    "wrap": ("oitrack-fw-wrap.elf", 250, 10, 115200),
}


def unwrap_us(t: np.ndarray) -> np.ndarray:
    """32-bit µs stamps of one epoch, unwrapped (a backwards step of more than 2^31 is a wrap)."""
    t = np.asarray(t, dtype=np.int64)
    if len(t) < 2:
        return t
    d = np.diff(t) % (1 << 32)
    d = np.where(d >= 1 << 31, d - (1 << 32), d)
    return np.concatenate(([t[0]], t[0] + np.cumsum(d)))


@dataclass
class Trace:
    """What the simulated sensors hold. ``imu_t_us`` / ``cam_t_us``: µs after the first
    IMU sample; ``imu`` (n, 6) int16 gx gy gz ax ay az counts; ``cam_x``, ``cam_y``
    (m, cameras, slots) sensor pixels or 0xFFFF (empty); ``cam_s`` sizes 0..15;
    ``cam_x16``, ``cam_y16``: the simulator's own 1/16-pixel values (full resolution)."""

    imu_t_us: np.ndarray
    imu: np.ndarray
    cam_t_us: np.ndarray
    cam_x: np.ndarray
    cam_y: np.ndarray
    cam_s: np.ndarray
    cam_x16: np.ndarray
    cam_y16: np.ndarray
    cam_s16: np.ndarray
    t0_us: int = 0  # the simulator's device clock at the first IMU sample
    clipped_counts: int = 0  # IMU counts outside the 14-bit range, clipped
    clipped_blobs: int = 0  # blobs outside the sensor's range, dropped

    @property
    def cameras(self) -> int:
        return int(self.cam_x.shape[1])

    @property
    def slots(self) -> int:
        return int(self.cam_x.shape[2])

    def write(self, path: str | Path) -> Path:
        path = Path(path)
        n, m = len(self.imu_t_us), len(self.cam_t_us)
        imu = np.zeros(n, dtype=[("t", "<u4"), ("v", "<i2", (6,))])
        imu["t"], imu["v"] = self.imu_t_us, self.imu
        blob = np.dtype([("x", "<u2"), ("y", "<u2"), ("s", "u1")])
        cam = np.zeros(m, dtype=[("t", "<u4"), ("b", blob, (self.cameras, self.slots))])
        cam["t"] = self.cam_t_us
        cam["b"]["x"], cam["b"]["y"], cam["b"]["s"] = self.cam_x, self.cam_y, self.cam_s
        with path.open("wb") as f:
            f.write(TRACE_MAGIC + struct.pack("<IIBBH", n, m, self.cameras, self.slots, 0))
            f.write(imu.tobytes())
            f.write(cam.tobytes())
        return path

    def wire_blobs(self, i: int | np.ndarray | slice) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Exposures ``i`` as the firmware must put them on the wire: x, y in 1/16 px
        (sensor pixel × 16; empty 0xFFFF) and size (0 for an empty slot)."""
        x, y, s = self.cam_x[i], self.cam_y[i], self.cam_s[i]
        empty = x == EMPTY
        return (np.where(empty, EMPTY, x.astype(np.int64) * 16).astype(np.uint16),
                np.where(empty, EMPTY, y.astype(np.int64) * 16).astype(np.uint16),
                np.where(empty, 0, s).astype(np.uint8))


def _payload_blobs(payload: bytes, cameras: int) -> np.ndarray:
    rec = np.frombuffer(payload, dtype=[("x", "<u2"), ("y", "<u2"), ("s", "u1")])
    return rec.reshape(cameras, -1)


def trace_from_stream(stream: bytes, cameras: int = 2) -> Trace:
    """The trace of a simulated stream whose camera exposures coincide with IMU
    samples: every IMU frame's counts, every CAMERA frame's blobs (device time)."""
    imu_t, imu_v, cam_t, cam_b = [], [], [], []
    for f in scan_frames(stream):
        if f.ftype == TYPE_IMU:
            imu_t.append(f.t_us)
            imu_v.append(struct.unpack("<6h", f.payload(stream)))
        elif f.ftype == TYPE_CAMERA:
            cam_t.append(f.t_us)
            cam_b.append(_payload_blobs(f.payload(stream), cameras))
    if not imu_t:
        raise ValueError("the stream holds no IMU frame")
    t_imu = np.asarray(imu_t, dtype=np.int64)
    if np.any(np.diff(t_imu) <= 0):
        raise ValueError("the trace needs one continuous device clock (no wrap, no reset)")
    t0 = int(t_imu[0])
    v = np.asarray(imu_v, dtype=np.int64).reshape(-1, 6)
    clipped = int(np.sum((v < ADIS_MIN) | (v > ADIS_MAX)))
    v = np.clip(v, ADIS_MIN, ADIS_MAX).astype(np.int16)
    b = np.asarray(cam_b)
    order = np.argsort(np.asarray(cam_t, dtype=np.int64), kind="stable")
    b = b[order]
    ct = np.asarray(cam_t, dtype=np.int64)[order] - t0
    keep = ct >= 0
    b, ct = b[keep], ct[keep]
    # Exposures are at sample instants; the simulator rounds both clocks to 1 µs on
    # its own, so snap to the sample (the harness and the tests look them up exactly).
    rel = t_imu - t0
    near = np.clip(np.searchsorted(rel, ct), 1, len(rel) - 1) if len(rel) > 1 else np.zeros(len(ct), int)
    if len(rel) > 1:
        near = np.where(np.abs(rel[near - 1] - ct) <= np.abs(rel[near] - ct), near - 1, near)
    snap = np.abs(rel[near] - ct) <= 2
    ct = np.where(snap, rel[near], ct)
    x16, y16, s16 = b["x"], b["y"], b["s"]
    empty = x16 == EMPTY
    # The sensor reports whole pixels of its 1024 × 768 grid and a 4-bit size.
    xp = np.floor(x16.astype(np.float64) / 16 + 0.5)
    yp = np.floor(y16.astype(np.float64) / 16 + 0.5)
    out = ~empty & ((xp < 0) | (xp >= WII_W) | (yp < 0) | (yp >= WII_H))
    empty = empty | out
    x = np.where(empty, EMPTY, xp).astype(np.uint16)
    y = np.where(empty, EMPTY, yp).astype(np.uint16)
    s = np.where(empty, 0, np.minimum(s16, 15)).astype(np.uint8)
    return Trace((t_imu - t0).astype(np.uint32), v, ct.astype(np.uint32), x, y, s, x16, y16, s16, t0,
                 clipped, int(out.sum()))


# --- the direct stream -----------------------------------------------------------------


def direct_stream(trace: Trace, cam_every: int, stamps_us: np.ndarray | None = None, *,
                  full_resolution: bool = True, banner: str = "oitrack hil: direct stream") -> bytes:
    """The same measurements streamed without the firmware: every IMU sample, the
    exposure of every ``cam_every``-th sample, the CAMERA frame right after its IMU
    frame. ``full_resolution``: the simulator's 1/16-pixel blobs (``oitrack simulate``'s
    stream); otherwise the sensor's whole pixels (what the trace's sensors report).
    ``stamps_us``: device times per sample (default: the trace's)."""
    t = trace.imu_t_us.astype(np.int64) if stamps_us is None else np.asarray(stamps_us, dtype=np.int64)
    cam_index = {int(ct): j for j, ct in enumerate(trace.cam_t_us)}
    out = bytearray(encode_frame(TYPE_TEXT, 0, int(t[0]), banner.encode()))
    seq_c = 0
    for k in range(len(t)):
        out += encode_frame(TYPE_IMU, k, int(t[k]), struct.pack("<6h", *trace.imu[k].tolist()))
        if k % cam_every == 0:
            j = cam_index.get(int(trace.imu_t_us[k]))
            if j is None:
                continue
            rec = np.zeros((trace.cameras, trace.slots), dtype=[("x", "<u2"), ("y", "<u2"), ("s", "u1")])
            if full_resolution:
                rec["x"], rec["y"], rec["s"] = trace.cam_x16[j], trace.cam_y16[j], trace.cam_s16[j]
            else:
                rec["x"], rec["y"], rec["s"] = trace.wire_blobs(j)
            out += encode_frame(TYPE_CAMERA, seq_c, int(t[k]), rec.tobytes())
            seq_c += 1
    return bytes(out)


# --- finding the tools -------------------------------------------------------------


def firmware_dir() -> Path:
    return Path(os.environ.get("OITRACK_FIRMWARE_DIR", REPO / "firmware"))


def build_firmware(fw_dir: Path | None = None, quiet: bool = True) -> Path:
    """``make -C firmware`` (firmware variants and the harness); returns the build folder.
    Raises OSError with the reason when avr-gcc or simavr is missing."""
    fw_dir = fw_dir or firmware_dir()
    if not (fw_dir / "Makefile").is_file():
        raise OSError(f"no firmware sources at {fw_dir} (set OITRACK_FIRMWARE_DIR)")
    p = subprocess.run(["make", "-s", "-C", str(fw_dir), "all"], capture_output=True, text=True)
    if p.returncode != 0:
        msg = (p.stderr.strip() or p.stdout.strip()).splitlines()
        ours = [m for m in msg if m.startswith("firmware: ")]   # the Makefile's check-tools
        raise OSError("firmware build failed: " + (ours[0] if ours else msg[-1] if msg else f"make exit {p.returncode}"))
    if not quiet and p.stdout.strip():
        print(p.stdout.strip(), file=sys.stderr)
    return fw_dir / "build"


# --- running the firmware ------------------------------------------------------------


@dataclass
class HilRun:
    stream: bytes
    stats: dict[str, Any]
    stderr: str
    rc: int


def run_harness(trace_path: Path, out_path: Path, variant: str = "250", *, nack: Sequence[str] = (),
                hold: Sequence[str] = (), alarm: str | None = None, stale: str | None = None,
                hang_at: float | None = None, start_ms: float = 400.0, tail_ms: float = 100.0, fd: int | None = None, build: Path | None = None,
                cam_every: int | None = None, realtime: bool = False, timeout: float = 600.0) -> HilRun:
    """The firmware ``variant`` in the harness on a trace file; the UART bytes go to
    ``out_path`` (and ``fd``). Fault options as the harness takes them."""
    build = build or build_firmware()
    elf = build / VARIANTS[variant][0]
    stats_path = out_path.with_name(out_path.stem + "-stats.json")
    cmd = [str(build / "oitrack-hil"), "--elf", str(elf), "--trace", str(trace_path), "--out", str(out_path),
           "--stats", str(stats_path), "--start-ms", str(start_ms), "--tail-ms", str(tail_ms),
           "--cam-every", str(cam_every or VARIANTS[variant][2])]
    for n in nack:
        cmd += ["--nack", n]
    for n in hold:
        cmd += ["--hold", n]
    if alarm:
        cmd += ["--alarm", alarm]
    if stale:
        cmd += ["--stale", stale]
    if hang_at is not None:
        cmd += ["--hang-at", str(hang_at)]
    if realtime:
        cmd.append("--realtime")
    pass_fds: tuple[int, ...] = ()
    if fd is not None:
        cmd += ["--fd", str(fd)]
        pass_fds = (fd,)
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, pass_fds=pass_fds)
    if p.returncode not in (0, 1) or not stats_path.is_file():
        raise OSError(f"oitrack-hil failed (exit {p.returncode}): {p.stderr.strip()}")
    stats = json.loads(stats_path.read_text())
    return HilRun(out_path.read_bytes(), stats, p.stderr, p.returncode)


# --- what came out ---------------------------------------------------------------------


@dataclass
class Decoded:
    imu_seq: np.ndarray
    imu_t: np.ndarray
    imu: np.ndarray
    cam_seq: np.ndarray
    cam_t: np.ndarray
    cam: np.ndarray  # structured (n, cameras, slots) x y s
    texts: list[tuple[int, int, str]] = field(default_factory=list)  # (seq, t_us, text)
    gaps: int = 0  # bytes between frames that are no frame

    def epochs(self) -> list[int]:
        """Start indices (into the IMU arrays) of each device epoch: a device reset sets
        the clock back (by more than 100 ms and less than 2^31 µs, which would be a wrap)
        and restarts seq."""
        back = (self.imu_t[:-1] - self.imu_t[1:]) % (1 << 32)
        reset = (back > 100_000) & (back < 1 << 31) & (self.imu_seq[1:] < self.imu_seq[:-1])
        return [0] + [int(i) + 1 for i in np.flatnonzero(reset)]


def decode(stream: bytes, cameras: int = 2) -> Decoded:
    """The CRC-valid frames of a stream by type; ``gaps`` counts the bytes outside them."""
    imu_s, imu_t, imu_v, cam_s, cam_t, cam_b, texts = [], [], [], [], [], [], []
    pos, gaps = 0, 0
    for f in scan_frames(stream):
        gaps += f.start - pos
        pos = f.end
        if f.ftype == TYPE_IMU:
            imu_s.append(f.seq)
            imu_t.append(f.t_us)
            imu_v.append(struct.unpack("<6h", f.payload(stream)))
        elif f.ftype == TYPE_CAMERA:
            cam_s.append(f.seq)
            cam_t.append(f.t_us)
            cam_b.append(_payload_blobs(f.payload(stream), cameras))
        elif f.ftype == TYPE_TEXT:
            texts.append((f.seq, f.t_us, f.payload(stream).decode("utf-8", "replace")))
    gaps += len(stream) - pos
    blob = np.dtype([("x", "<u2"), ("y", "<u2"), ("s", "u1")])
    return Decoded(np.asarray(imu_s, np.int64), np.asarray(imu_t, np.int64),
                   np.asarray(imu_v, np.int16).reshape(-1, 6), np.asarray(cam_s, np.int64),
                   np.asarray(cam_t, np.int64),
                   np.asarray(cam_b, blob).reshape(-1, cameras, 4) if cam_b else np.zeros((0, cameras, 4), blob),
                   texts, gaps)


def match_imu(dec: Decoded, trace: Trace, first: int = 0) -> np.ndarray:
    """Trace sample index of each decoded IMU frame from ``first`` on, found by the
    stamps (the device clock runs at a constant offset to the trace within an epoch)."""
    t = unwrap_us(dec.imu_t[first:])
    # The first frame of the epoch: its counts identify the sample (unique with noise).
    match = np.flatnonzero((trace.imu == dec.imu[first]).all(axis=1))
    if len(match) == 0:
        raise AssertionError("the first IMU frame matches no trace sample")
    k0 = int(match[0])
    off = int(t[0]) - int(trace.imu_t_us[k0])
    idx = np.searchsorted(trace.imu_t_us.astype(np.int64), t - off - 2, side="left")
    return np.clip(idx, 0, len(trace.imu_t_us) - 1)


@dataclass
class Timing:
    n: int
    offset_us: float  # device clock − trace time
    jitter_rms_us: float
    jitter_pp_us: float
    missed: int  # trace samples inside the run that no frame carries
    seq_gaps: int


def imu_timing(dec: Decoded, trace: Trace, first: int = 0, last: int | None = None) -> tuple[Timing, np.ndarray]:
    """IMU stamps against the trace's sample instants over decoded frames first..last."""
    last = len(dec.imu_t) if last is None else last
    sub = Decoded(dec.imu_seq[first:last], dec.imu_t[first:last], dec.imu[first:last], dec.cam_seq, dec.cam_t,
                  dec.cam)
    k = match_imu(sub, trace)
    d = unwrap_us(sub.imu_t) - trace.imu_t_us[k].astype(np.int64)
    off = float(np.median(d))
    dev = d - off
    missed = int(k[-1] - k[0] + 1 - len(np.unique(k)))
    gaps = int(np.sum(np.diff(sub.imu_seq) % 65536 != 1))
    return Timing(len(k), off, float(np.sqrt(np.mean(dev**2))), float(dev.max() - dev.min()), missed, gaps), k


# --- the command -------------------------------------------------------------------------


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", choices=["static", "rail", "sinusoid", "handheld"], default="rail")
    parser.add_argument("--duration", type=float, default=20.0, help="seconds (default 20)")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--imu-rate", type=int, choices=[250, 1000], default=250,
                        help="250 (115200 baud) or 1000 (500000 baud) Hz; cameras at 25 Hz")
    parser.add_argument("--file", action="store_true",
                        help="hand the firmware's bytes to oitrack-rt as a file after the run, not through a "
                             "pseudo-terminal while it runs")
    parser.add_argument("--realtime", action="store_true",
                        help="pace the simulation to the wall clock (default: as fast as simavr runs)")
    parser.add_argument("--nack", action="append", default=[], metavar="CAM:T0:T1",
                        help="camera CAM does not answer on I2C from T0 to T1 s (repeatable)")
    parser.add_argument("--hold", action="append", default=[], metavar="CAM:T0:T1",
                        help="camera CAM holds the I2C clock low once addressed, from T0 to T1 s (repeatable)")
    parser.add_argument("--alarm", metavar="T0:T1", help="the IMU's alarm flag from T0 to T1 s")
    parser.add_argument("--stale", metavar="T0:T1", help="the IMU's data-ready pulses without new data from T0 to T1 s")
    parser.add_argument("--hang-at", type=float, metavar="T", help="the firmware locks up at T s (watchdog reset)")


def simulate_trace(kind: str, duration: float, seed: int, imu_rate: float):
    """(scenario, trace): a scenario whose cameras expose at every IMU sample, so a
    firmware that reads any sample's exposure gets it (the Wiimote sensor has no
    trigger input; the HIL assumes its exposures are synchronised with the IMU)."""
    from oitrack import sim

    sc = sim.simulate(sim.ScenarioConfig(kind=kind, duration=duration, seed=seed, imu_rate=imu_rate,
                                         camera_rate=imu_rate, readout_delay=0.0, resolver_rate=0.0))
    return sc, trace_from_stream(sc.stream, len(sc.rig["cameras"]))


def hil_rig(sc: Any, variant: str = "250") -> dict[str, Any]:
    """The scenario's rig with the camera rate the firmware reads at (the trace's
    scenario exposes at every IMU sample; the firmware reads every cam_every-th)."""
    _, imu_rate, cam_every, _ = VARIANTS[variant]
    rig = json.loads(json.dumps(sc.rig))
    rig["camera"] = {**rig.get("camera", {}), "rate_hz": imu_rate / cam_every}
    return rig


def _drain(slave: int, linger: float = 5.0) -> None:
    """Wait until the pseudo-terminal's reader has taken every byte (quiet for 0.1 s)."""
    import array
    import fcntl
    import termios
    import time

    deadline = time.monotonic() + linger
    quiet = 0
    while time.monotonic() < deadline and quiet < 5:
        buf = array.array("i", [0])
        fcntl.ioctl(slave, termios.FIONREAD, buf, True)
        quiet = quiet + 1 if buf[0] == 0 else 0
        time.sleep(0.02)


def _rt_file(rt: str, rig: Path, stream: Path, tum: Path) -> subprocess.CompletedProcess:
    return subprocess.run([rt, "--rig", str(rig), "--input", str(stream), "--output", str(tum)],
                          capture_output=True, text=True, timeout=600)


def run(args: argparse.Namespace) -> int:
    from oitrack.analysis.io import Poses, read_tum
    from oitrack.analysis.metrics import pose_rmse

    variant = "250" if args.imu_rate == 250 else "1k"
    _, imu_rate, cam_every, baud = VARIANTS[variant]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    build = build_firmware()
    rt = find_rt()
    sc, trace = simulate_trace(args.scenario, args.duration, args.seed, imu_rate)
    trace_path = trace.write(out / "trace.bin")
    rig = hil_rig(sc, variant)
    rig_path = out / "rig.json"
    rig_path.write_text(json.dumps(rig, indent=2) + "\n")
    stream_path = out / "stream.bin"
    hil_tum = out / "hil.tum"
    kw = dict(nack=args.nack, hold=args.hold, alarm=args.alarm, stale=args.stale, hang_at=args.hang_at, build=build,
              realtime=args.realtime)
    if args.file:
        h = run_harness(trace_path, stream_path, variant, **kw)
        rt_p = _rt_file(rt, rig_path, stream_path, hil_tum)
        rt_err = rt_p.stderr
    else:
        master, slave = os.openpty()
        tty.setraw(slave)
        slave_path = os.ttyname(slave)
        with open(out / "rt.err", "w") as err:
            rt_proc = subprocess.Popen([rt, "--rig", str(rig_path), "--input", slave_path, "--baud", str(baud),
                                        "--output", str(hil_tum)], stderr=err)
            try:
                h = run_harness(trace_path, stream_path, variant, fd=master, **kw)
                _drain(slave)   # closing the master would drop what the reader has not taken
            finally:
                os.close(master)
                os.close(slave)
            try:
                rt_proc.wait(timeout=120)
            except subprocess.TimeoutExpired:
                rt_proc.terminate()
                rt_proc.wait(timeout=10)
        rt_err = (out / "rt.err").read_text()
    dec = decode(h.stream, trace.cameras)
    if len(sc.t) != len(trace.imu_t_us):
        raise ValueError("the scenario and its trace differ in IMU samples")
    timing, k = imu_timing(dec, trace)
    # Truth on the firmware's clock: a constant offset to the trace within one epoch.
    t_fw = (trace.imu_t_us.astype(np.int64) + round(timing.offset_us)) / 1e6
    ok = np.isfinite(sc.p).all(axis=1) & np.isfinite(sc.q).all(axis=1)
    truth = Poses(t_fw[ok], sc.p[ok], sc.q[ok], "truth")
    with (out / "truth.tum").open("w") as f:
        f.write("# oitrack hil ground truth on the firmware's clock: t tx ty tz qx qy qz qw\n")
        for ti, pi, qi in zip(truth.t, truth.p, truth.q):
            f.write(f"{ti:.6f} {pi[0]:.9f} {pi[1]:.9f} {pi[2]:.9f} {qi[0]:.9f} {qi[1]:.9f} {qi[2]:.9f} {qi[3]:.9f}\n")
    stamps = trace.imu_t_us.astype(np.int64) + round(timing.offset_us)
    (out / "direct.bin").write_bytes(direct_stream(trace, cam_every, stamps))
    (out / "direct-sensor.bin").write_bytes(direct_stream(trace, cam_every, stamps, full_resolution=False))
    d_p = _rt_file(rt, rig_path, out / "direct.bin", out / "direct.tum")
    s_p = _rt_file(rt, rig_path, out / "direct-sensor.bin", out / "direct-sensor.tum")
    settle = float(truth.t[0]) + 2.0
    res: dict[str, Any] = {"scenario": args.scenario, "duration": args.duration, "imu_rate": imu_rate,
                           "cam_every": cam_every, "baud": baud, "harness": h.stats,
                           "imu_timing": timing.__dict__, "frames": {"imu": len(dec.imu_t), "camera": len(dec.cam_t),
                                                                      "text": len(dec.texts)},
                           "texts": [t for _, _, t in dec.texts]}
    runs = (("hil", hil_tum, rt_err), ("direct", out / "direct.tum", d_p.stderr),
            ("direct_sensor", out / "direct-sensor.tum", s_p.stderr))
    for name, path, err in runs:
        try:
            est = read_tum(path)
            r = pose_rmse(est, truth, t_min=settle)
            res[name] = {"position_rmse_m": r.position, "orientation_rmse_deg": r.orientation_deg, "n": r.n}
        except (OSError, ValueError) as exc:
            res[name] = {"error": str(exc), "rt_stderr": err[-2000:]}
    if all("position_rmse_m" in res[n] for n, _, _ in runs):
        # Against the same sensor values streamed directly (the firmware's own cost) and
        # against the simulator's full-resolution stream (adds the sensor's whole pixels).
        res["position_ratio"] = res["hil"]["position_rmse_m"] / res["direct_sensor"]["position_rmse_m"]
        res["position_ratio_full_resolution"] = res["hil"]["position_rmse_m"] / res["direct"]["position_rmse_m"]
    (out / "hil.json").write_text(json.dumps(res, indent=2) + "\n")
    st = h.stats
    cyc = 1e6 / st["f_cpu"]
    print(f"oitrack hil: {args.scenario} {args.duration:g} s, IMU {imu_rate} Hz, camera every {cam_every}, "
          f"{baud} baud; simulated {st['sim_s']:.2f} s in {st['wall_s']:.1f} s wall")
    print(f"  frames: {len(dec.imu_t)} IMU, {len(dec.cam_t)} CAMERA, {len(dec.texts)} TEXT; "
          f"IMU seq gaps {timing.seq_gaps}, samples missed {timing.missed}")
    print(f"  IMU stamps vs trace: offset {timing.offset_us:.1f} µs, jitter rms {timing.jitter_rms_us:.2f} µs, "
          f"peak-peak {timing.jitter_pp_us:.1f} µs")
    ib, cb = st["imu_busy_cycles"], st["cam_busy_cycles"]
    print(f"  CPU: IMU sample {ib['mean']:.0f} cycles (max {ib['max']}, {ib['mean'] * cyc:.0f} µs, "
          f"{100 * ib['mean'] * imu_rate / st['f_cpu']:.1f} % at {imu_rate} Hz); camera read {cb['mean']:.0f} cycles "
          f"(max {cb['max']}, {cb['mean'] * cyc:.0f} µs)")
    labels = {"hil": "through the firmware", "direct_sensor": "direct, sensor pixels",
              "direct": "direct, 1/16 px (simulate)"}
    for name, _, _ in runs:
        r = res[name]
        if "position_rmse_m" in r:
            print(f"  {labels[name]:27s}: position RMSE {r['position_rmse_m'] * 1e3:.3f} mm, orientation "
                  f"{r['orientation_rmse_deg']:.3f}° ({r['n']} poses)")
        else:
            print(f"  {labels[name]:27s}: {r['error']}")
    if "position_ratio" in res:
        print(f"  position RMSE ratio: firmware / direct {res['position_ratio']:.3f} (same sensor values), "
              f"{res['position_ratio_full_resolution']:.3f} (against 1/16 px)")
    print(f"  wrote {out}/rig.json, truth.tum, stream.bin, hil.tum, direct.tum, direct-sensor.tum, hil.json")
    return 0


__all__ = ["Trace", "trace_from_stream", "direct_stream", "build_firmware", "find_rt", "run_harness", "decode",
           "imu_timing", "unwrap_us", "simulate_trace", "hil_rig", "VARIANTS", "add_arguments", "run"]
