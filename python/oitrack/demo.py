"""The live demo: the paper's rail experiment, tracked in real time.

The simulator writes a rail run (stream, rig, truth); the device emulator plays
the stream into a pseudo-terminal at its own pace, exactly as the
microcontroller would; ``oitrack-rt`` tracks it from that port. The demo reads
the tracker's pose lines as they come, and prints the accuracy against the
truth, the end-to-end latency (frame written into the port → its pose line
read) and the comparison with optical-only tracking, then writes the report.
"""
from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["add_arguments", "run", "LiveRun", "track_live"]


def find_rt() -> str:
    """``$OITRACK_RT``, else the ``oitrack-rt`` of this environment (beside the Python
    executable), else PATH's."""
    env = os.environ.get("OITRACK_RT")
    if env:
        return env
    here = Path(sys.executable).parent / "oitrack-rt"
    if here.exists():
        return str(here)
    found = shutil.which("oitrack-rt")
    if not found:
        raise OSError("oitrack-rt not found: run `make setup` (it installs .venv/bin/oitrack-rt)")
    return found


@dataclass
class LiveRun:
    """What a live run gave: the poses as printed, when each arrived, and the summary."""

    t: np.ndarray
    p: np.ndarray
    q: np.ndarray
    latency: np.ndarray  # s, frame written into the port → its pose line read
    summary: str
    returncode: int
    late_writes: float  # s, the emulator's worst lateness against its schedule
    lines: list[str] = field(default_factory=list)


def track_live(stream: bytes, rig_path: Path, extra_args: list[str] | None = None) -> LiveRun:
    """Play ``stream`` into a pseudo-terminal in real time and track it with oitrack-rt."""
    from oitrack import _core
    from oitrack.emulate import PtyPort, _sleep_until, schedule

    chunks = schedule(stream)
    t_first = float(_core.decode(stream, 2).imu_t[0])
    port = PtyPort()
    proc = subprocess.Popen(
        [find_rt(), "--rig", str(rig_path), "--input", port.path, "--output", "-", *(extra_args or [])],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, bufsize=0,
    )
    written = np.full(len(chunks), np.nan)
    chunk_t = np.array([t_first + c.t for c in chunks])
    state = {"late": 0.0}

    def writer() -> None:
        try:
            if not port.wait_reader(lambda: proc.poll() is not None):
                return
            start = time.perf_counter() + 0.2
            for i, c in enumerate(chunks):
                due = start + c.t
                _sleep_until(due)
                now = time.perf_counter()
                state["late"] = max(state["late"], now - due)
                if not port.write(c.data):
                    break
                written[i] = now
            time.sleep(0.3)
        finally:
            port.close()  # the "device" goes away: oitrack-rt sees the hang-up and ends

    th = threading.Thread(target=writer, daemon=True)
    th.start()
    ts, ps, qs, arrival, lines = [], [], [], [], []
    assert proc.stdout is not None
    buf = b""
    while True:
        chunk = proc.stdout.read1(65536) if hasattr(proc.stdout, "read1") else os.read(proc.stdout.fileno(), 65536)
        if not chunk:
            break
        now = time.perf_counter()
        buf += chunk
        *complete, buf = buf.split(b"\n")
        for raw in complete:
            line = raw.decode()
            if not line or line.startswith("#"):
                continue
            v = [float(x) for x in line.split()]
            ts.append(v[0])
            ps.append(v[1:4])
            qs.append(v[4:8])
            arrival.append(now)
            lines.append(line)
    th.join(timeout=5)
    summary = proc.stderr.read().decode() if proc.stderr else ""
    rc = proc.wait(timeout=10)
    t = np.array(ts)
    # Each chunk starts with the IMU frame whose pose line it causes.
    idx = np.clip(np.searchsorted(chunk_t, t - 1e-7), 0, len(chunk_t) - 1)
    match = np.abs(chunk_t[idx] - t) < 1e-6
    lat = np.where(match, np.array(arrival) - written[idx], np.nan) if len(t) else np.empty(0)
    return LiveRun(t, np.array(ps).reshape(-1, 3), np.array(qs).reshape(-1, 4), lat, summary, rc, state["late"], lines)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--duration", type=float, default=20.0, help="seconds of rail experiment (default 20)")
    parser.add_argument("--seed", type=int, default=1, help="simulation seed (default 1)")
    parser.add_argument("--imu-rate", type=float, default=250.0, help="IMU rate, Hz (default 250)")
    parser.add_argument("--out", type=Path, default=Path("out/demo"), help="output folder (default out/demo)")
    parser.add_argument("--no-report", action="store_true",
                        help="skip the report at the end (the report needs matplotlib: pip install 'oitrack[report]')")


def _pct(x: np.ndarray) -> str:
    x = x[np.isfinite(x)] * 1e6
    if not len(x):
        return "n/a"
    p50, p90, p99 = np.percentile(x, [50, 90, 99])
    return f"p50 {p50:.0f} µs, p90 {p90:.0f} µs, p99 {p99:.0f} µs, max {x.max():.0f} µs ({len(x)} poses)"


def run(args: argparse.Namespace) -> int:
    from oitrack.analysis import Poses, Truth, delay, pose_rmse
    from oitrack.analysis.experiments import WARMUP_S
    from oitrack.offline import replay
    from oitrack.sim import ScenarioConfig, simulate

    if not args.no_report:  # fail before the run, not after it
        from oitrack._extras import require

        require("matplotlib", "report", "the demo's report (or run it with --no-report)")
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    print(f"oitrack demo: simulating {args.duration:.0f} s of the paper's rail experiment "
          f"(IMU {args.imu_rate:.0f} Hz, cameras 25 Hz) …", flush=True)
    sc = simulate(ScenarioConfig(kind="rail", duration=args.duration, seed=args.seed, imu_rate=args.imu_rate))
    paths = sc.write(out)
    print(sc.summary())
    print(f"  wrote {paths['stream']}, {paths['rig']}, {paths['tum']}, {paths['npz']}")

    print(f"oitrack demo: emulating the device on a pseudo-terminal; oitrack-rt tracks it live for "
          f"{sc.duration:.0f} s …", flush=True)
    live = track_live(sc.stream, paths["rig"], ["--stats", "5"])
    (out / "live.tum").write_text("\n".join(live.lines) + "\n")
    sys.stderr.write(live.summary)
    if live.returncode != 0 or len(live.t) == 0:
        print(f"oitrack demo: oitrack-rt failed (exit {live.returncode}, {len(live.t)} poses)", file=sys.stderr)
        return 1
    if not (np.isfinite(live.p).all() and np.isfinite(live.q).all()):
        print("oitrack demo: non-finite pose printed", file=sys.stderr)
        return 1

    truth = Truth(sc.t, sc.p, sc.q, "truth")
    est = Poses(live.t, live.p, live.q, "riekf (live)")
    # The report's definition: from WARMUP_S after each estimate's first pose.
    on = live.t >= live.t[0] + WARMUP_S
    acc = pose_rmse(est, truth, t_min=float(live.t[0]) + WARMUP_S)
    d = delay(live.t[on], live.p[on], sc.t, sc.p)
    opt = replay(sc.rig, sc.stream, filter="optical")
    on_opt = opt.t >= opt.t[0] + WARMUP_S
    acc_opt = pose_rmse(Poses.of(opt), truth, t_min=float(opt.t[0]) + WARMUP_S)
    d_opt = delay(opt.t[on_opt], opt.p[on_opt], sc.t, sc.p)
    print()
    print(f"Live tracking, {len(live.t)} poses at {args.imu_rate:.0f} Hz (written to {out / 'live.tum'}); "
          f"accuracy from {WARMUP_S:g} s after the first pose:")
    print(f"  RIEKF        position RMSE {acc.position * 1e3:6.3f} mm, orientation RMSE {acc.orientation_deg:5.3f}°,"
          f" delay {d * 1e3:6.2f} ms")
    print(f"  optical only position RMSE {acc_opt.position * 1e3:6.3f} mm, orientation RMSE "
          f"{acc_opt.orientation_deg:5.3f}°, delay {d_opt * 1e3:6.2f} ms (same stream, replayed)")
    print(f"  end-to-end latency (frame written into the pty → pose line read): {_pct(live.latency)}")
    print(f"  emulator's worst write lateness against its schedule: {live.late_writes * 1e3:.2f} ms")
    if not args.no_report:
        from oitrack.analysis.report import run_report

        path = run_report(out / "report", recording=out, live_tum=out / "live.tum", quick=True,
                          progress=sys.stderr.isatty(), command="oitrack demo")
        print(f"\nReport: {path}")
    return 0
