#!/usr/bin/env python3
"""End-to-end latency of oitrack-rt next to a minimal C reader, on the same path.

Path: the bench writes one wire-protocol frame into a pseudo-terminal master
(timestamp taken just before write(2)); the program under test reads the slave,
and the bench reads the program's line for that frame from its stdout pipe
(timestamp when read(2) returns it). The IMU frames of a simulated rail run are
written at their real-time instants (250 Hz or 1 kHz IMU, 25 Hz cameras); only
IMU frames are measured (CAMERA/RESOLVER/TEXT frames are written too).

Programs:
  oitrack-rt      --rig RIG --input /dev/pts/N        (one pose line per IMU frame)
  minimal_reader  /dev/pts/N                          (minimal_reader.c: finds frames,
                                                       prints one line per frame)

The two are measured in alternating runs within one invocation (A B, B A, …) so
that machine load affects both alike. The table gives p50/p90/p99/max of each and
the differences (oitrack-rt − minimal). Targets: +≤ 50 µs at p50, +≤ 150 µs at p90.
With --also-queue, `oitrack-rt --handoff queue` (every frame handed to the
estimator thread; the default hand-off runs the estimator in the reader thread
while it is idle) is measured in the same alternation as a further program;
with --also-busy, `oitrack-rt --busy-poll` (the reader polls without sleeping).

  python bench/latency/bench_latency.py [--rates 250 1000] [--seconds 8] [--rounds 4]
        [--realtime] [--fifo PRIO] [--also-queue] [--also-busy] [--json OUT.json]

Needs: a C compiler (cc), oitrack built (oitrack-rt via $OITRACK_RT, the venv, PATH
or build/), the Python package importable (oitrack.sim).
"""
from __future__ import annotations

import argparse
import json
import os
import select
import subprocess
import sys
import tempfile
import termios
import time
import tty
from pathlib import Path

import numpy as np

from oitrack.demo import find_rt  # $OITRACK_RT, else this environment's oitrack-rt

HERE = Path(__file__).resolve().parent


def build_minimal(out_dir: Path) -> str:
    exe = out_dir / "minimal_reader"
    cc = os.environ.get("CC", "cc")
    subprocess.run([cc, "-O2", "-o", str(exe), str(HERE / "minimal_reader.c")], check=True)
    return str(exe)


def make_stream(imu_rate: float, seconds: float, warmup: float, tmp: Path):
    from oitrack import _core, sim
    from oitrack.emulate import TYPE_IMU, scan_frames

    sc = sim.simulate(sim.ScenarioConfig(kind="rail", duration=warmup + seconds, seed=11, imu_rate=imu_rate))
    rig = tmp / f"rig_{int(imu_rate)}.json"
    rig.write_text(sc.rig_json)
    data = sc.stream
    t_imu = np.asarray(_core.decode(data, 2)["imu_t"])
    frames = []  # (due_s, bytes, tracker_key or None, minimal_key or None)
    k = 0
    t0 = None
    due = 0.0
    for f in scan_frames(data):
        b = data[f.start : f.end]
        if f.ftype == TYPE_IMU:
            t = t_imu[k]
            k += 1
            if t0 is None:
                t0 = t
            due = t - t0
            frames.append((due, b, f"{t:.6f} ".encode(), f"{f.t_us // 1000000}.{f.t_us % 1000000:06d} 1\n".encode()))
        else:
            frames.append((due, b, None, None))
    return rig, frames


class Pty:
    def __init__(self):
        self.master, slave = os.openpty()
        tty.setraw(slave, termios.TCSANOW)
        tty.setraw(self.master, termios.TCSANOW)
        self.path = os.ttyname(slave)
        os.close(slave)

    def reader_present(self) -> bool:
        p = select.poll()
        p.register(self.master, select.POLLOUT)
        return not any(ev & select.POLLHUP for _, ev in p.poll(0))

    def close(self):
        os.close(self.master)


def sleep_until(deadline: float) -> None:
    while True:
        left = deadline - time.perf_counter()
        if left <= 0:
            return
        if left > 0.0004:
            time.sleep(left - 0.0003)  # then spin the last 0.3 ms


def one_run(cmd: list[str], key_index: int, frames, warmup: float, realtime: bool) -> np.ndarray:
    """Latencies (ns) of the IMU frames after the warm-up."""
    pty = Pty()
    full = [c if c != "{PTY}" else pty.path for c in cmd]
    proc = subprocess.Popen(full, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, bufsize=0)
    out = proc.stdout.fileno()
    try:
        t_open = time.monotonic()
        while not pty.reader_present():
            if time.monotonic() - t_open > 10:
                raise RuntimeError(f"{cmd[0]} did not open the device")
            time.sleep(0.002)
        time.sleep(0.05)
        pending = b""
        lat = []
        missing = 0
        start = time.perf_counter() + 0.05
        for due, b, *keys in frames:
            key = keys[key_index]
            measure = key is not None and due >= warmup
            sleep_until(start + due)
            t_w = time.perf_counter_ns()
            os.write(pty.master, b)
            if not measure:
                # Drain whatever is there without waiting.
                while select.select([out], [], [], 0)[0]:
                    pending = (pending + os.read(out, 65536))[-4096:]
                continue
            deadline = time.perf_counter() + 0.2
            t_r = t_w
            while True:
                pos = pending.find(key)
                if pos >= 0 and (pos == 0 or pending[pos - 1 : pos] == b"\n"):
                    lat.append(t_r - t_w)
                    pending = pending[pos + len(key) :]
                    break
                left = deadline - time.perf_counter()
                if left <= 0 or not select.select([out], [], [], left)[0]:
                    missing += 1
                    break
                chunk = os.read(out, 65536)
                t_r = time.perf_counter_ns()
                if not chunk:
                    missing += 1
                    break
                pending += chunk
        if missing:
            print(f"  ({missing} lines missing from {Path(cmd[0]).name})", file=sys.stderr)
        return np.array(lat, dtype=np.int64)
    finally:
        pty.close()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def stats_us(ns: np.ndarray) -> dict[str, float]:
    us = ns / 1000.0
    return {"n": int(len(us)), "p50": float(np.percentile(us, 50)), "p90": float(np.percentile(us, 90)),
            "p99": float(np.percentile(us, 99)), "max": float(us.max())}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rates", type=float, nargs="+", default=[250.0, 1000.0], help="IMU rates, Hz")
    ap.add_argument("--seconds", type=float, default=8.0, help="measured seconds per run")
    ap.add_argument("--warmup", type=float, default=3.0, help="seconds before measuring (initialisation)")
    ap.add_argument("--rounds", type=int, default=4, help="runs of each program per rate (alternating)")
    ap.add_argument("--realtime", action="store_true", help="run oitrack-rt with --realtime")
    ap.add_argument("--fifo", type=int, default=0, metavar="PRIO",
                    help="run the bench and (inherited) both programs under SCHED_FIFO at PRIO: takes "
                         "scheduling noise from other load out of both alike (needs root or CAP_SYS_NICE)")
    ap.add_argument("--also-queue", action="store_true",
                    help="also measure oitrack-rt --handoff queue in the same alternation")
    ap.add_argument("--also-busy", action="store_true",
                    help="also measure oitrack-rt --busy-poll in the same alternation")
    ap.add_argument("--json", help="write the figures here")
    args = ap.parse_args(argv)

    rt = find_rt()
    if args.fifo:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(args.fifo))
    results = {}
    with tempfile.TemporaryDirectory(prefix="oitrack-latency-") as td:
        tmp = Path(td)
        minimal = build_minimal(tmp)
        for rate in args.rates:
            rig, frames = make_stream(rate, args.seconds, args.warmup, tmp)
            rt_cmd = [rt, "--rig", str(rig), "--input", "{PTY}"] + (["--realtime"] if args.realtime else [])
            progs = {
                "oitrack-rt": (rt_cmd, 0),
                "minimal": ([minimal, "{PTY}"], 1),
            }
            if args.also_queue:
                progs["rt queue"] = (rt_cmd + ["--handoff", "queue"], 0)
            if args.also_busy:
                progs["rt busy"] = (rt_cmd + ["--busy-poll"], 0)
            acc = {name: [] for name in progs}
            for r in range(args.rounds):
                order = list(progs) if r % 2 == 0 else list(progs)[::-1]
                for name in order:
                    cmd, ki = progs[name]
                    lat = one_run(cmd, ki, frames, args.warmup, args.realtime)
                    acc[name].append(lat)
                    print(f"  {rate:.0f} Hz round {r + 1} {name}: n {len(lat)}, p50 {np.median(lat) / 1e3:.1f} us",
                          file=sys.stderr)
            results[f"{rate:.0f}"] = {name: stats_us(np.concatenate(v)) for name, v in acc.items()}

    print()
    print("End-to-end latency, pty write -> line on stdout (microseconds)")
    print(f"{'IMU rate':>9} {'program':>11} {'n':>7} {'p50':>8} {'p90':>8} {'p99':>8} {'max':>9}")
    for rate, res in results.items():
        b = res["minimal"]
        rts = [n for n in ("oitrack-rt", "rt queue", "rt busy") if n in res]
        for name in rts + ["minimal"]:
            s = res[name]
            print(f"{rate + ' Hz':>9} {name:>11} {s['n']:>7} {s['p50']:>8.1f} {s['p90']:>8.1f} {s['p99']:>8.1f} "
                  f"{s['max']:>9.1f}")
        diffs = {}
        for name in rts:
            a = res[name]
            d = {k: a[k] - b[k] for k in ("p50", "p90", "p99", "max")}
            diffs[name] = d
            label = {"oitrack-rt": "difference", "rt queue": "diff queue", "rt busy": "diff busy"}[name]
            print(f"{'':>9} {label:>11} {'':>7} {d['p50']:>+8.1f} {d['p90']:>+8.1f} {d['p99']:>+8.1f} "
                  f"{d['max']:>+9.1f}   (target p50 <= +50, p90 <= +150: "
                  f"{'met' if d['p50'] <= 50 and d['p90'] <= 150 else 'NOT met'})")
        res["difference"] = diffs["oitrack-rt"]
        if "rt queue" in diffs:
            res["difference_queue"] = diffs["rt queue"]
        if "rt busy" in diffs:
            res["difference_busy"] = diffs["rt busy"]
    print(f"(scheduling: {'SCHED_FIFO ' + str(args.fifo) if args.fifo else 'normal'}"
          f"{', oitrack-rt --realtime' if args.realtime else ''}; load average {os.getloadavg()[0]:.1f})")
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
