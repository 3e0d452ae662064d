#!/usr/bin/env python3
"""oitrack-rt over an hour of data: resident memory stays flat; replay throughput.

Simulates one hour of the rail experiment (250 Hz IMU, 25 Hz cameras, 50 Hz
resolver; generated once into a cache folder), replays it through oitrack-rt
as fast as it goes and samples VmRSS from /proc/PID/status every few
milliseconds. Prints RSS at the start, after 10 % of the run, the maximum, the
growth from 10 % to the end, and the IMU frames per second of the replay
(target ≥ 300,000/s), for the pose stream going to a file, to /dev/null and to
a pipe (drained by a thread of this script as fast as it comes). Each output is
replayed --repeat times (default 3) in turn (file, /dev/null, pipe, file, …);
the throughput is the median, the RSS figures are those of the first replay.

  python bench/bench_memory.py [--minutes 60] [--repeat 3] [--cache DIR] [--json OUT.json]
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import statistics
import tempfile
import threading
import time
from pathlib import Path

from oitrack.demo import find_rt  # $OITRACK_RT, else this environment's oitrack-rt


def rss_kib(pid: int) -> int | None:
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
    except OSError:
        return None
    return None


def generate(minutes: float, cache: Path) -> tuple[Path, Path, int]:
    cache.mkdir(parents=True, exist_ok=True)
    stream, rig, meta = cache / "stream.bin", cache / "rig.json", cache / "meta.json"
    if meta.is_file() and json.loads(meta.read_text()).get("minutes") == minutes and stream.is_file():
        return stream, rig, json.loads(meta.read_text())["imu"]
    from oitrack import _core, sim

    t0 = time.monotonic()
    sc = sim.simulate(sim.ScenarioConfig(kind="rail", duration=minutes * 60.0, seed=21))
    stream.write_bytes(sc.stream)
    rig.write_text(sc.rig_json)
    n_imu = int(len(_core.decode(sc.stream, 2)["imu_t"]))
    meta.write_text(json.dumps({"minutes": minutes, "imu": n_imu}))
    print(f"generated {minutes:g} min: {len(sc.stream) / 1e6:.1f} MB, {n_imu} IMU frames "
          f"in {time.monotonic() - t0:.1f} s", file=sys.stderr)
    return stream, rig, n_imu


def replay(rt: str, stream: Path, rig: Path, out: str) -> dict:
    stdout = subprocess.PIPE if out == "pipe" else subprocess.DEVNULL
    args = [rt, "--rig", str(rig), "--input", str(stream)]
    if out not in ("pipe", "stdout-devnull"):
        args += ["--output", out]
    t0 = time.perf_counter()
    p = subprocess.Popen(args, stdout=stdout, stderr=subprocess.PIPE, text=False)
    samples = []
    lines = [0]
    drain = None
    if out == "pipe":
        def read_all() -> None:
            fd = p.stdout.fileno()
            while b := os.read(fd, 1 << 20):
                lines[0] += b.count(b"\n")
        drain = threading.Thread(target=read_all)
        drain.start()
    while p.poll() is None:
        r = rss_kib(p.pid)
        if r is not None:
            samples.append((time.perf_counter() - t0, r))
        time.sleep(0.003)
    wall = time.perf_counter() - t0
    err = p.stderr.read().decode()
    if drain is not None:
        drain.join()
    if p.returncode != 0:
        raise RuntimeError(f"oitrack-rt failed ({p.returncode}): {err}")
    return {"wall_s": wall, "samples": samples, "stderr": err, "lines": lines[0]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=60.0)
    ap.add_argument("--cache", default=os.path.join(tempfile.gettempdir(), "oitrack-bench-hour"))
    ap.add_argument("--repeat", type=int, default=3, help="replays per output (the median is reported)")
    ap.add_argument("--json")
    args = ap.parse_args(argv)
    rt = find_rt()
    stream, rig, n_imu = generate(args.minutes, Path(args.cache))
    results = {"minutes": args.minutes, "imu_frames": n_imu, "runs": {}}
    with tempfile.TemporaryDirectory() as td:
        outs = (os.path.join(td, "poses.tum"), "/dev/null", "pipe")
        runs = {out: [] for out in outs}
        for _ in range(max(1, args.repeat)):
            for out in outs:
                runs[out].append(replay(rt, stream, rig, out))
        for out in outs:
            label = "file" if out.endswith(".tum") else out
            r = runs[out][0]
            walls = [x["wall_s"] for x in runs[out]]
            if out == "pipe" and any(x["lines"] < n_imu - 10 for x in runs[out]):
                raise RuntimeError(f"pipe: lines missing ({[x['lines'] for x in runs[out]]} for {n_imu} IMU frames)")
            s = r["samples"]
            rss = [v for _, v in s]
            if not rss:
                raise RuntimeError("no RSS samples")
            i10 = max(1, len(rss) // 10)
            fps = n_imu / statistics.median(walls)
            res = {
                "wall_s": round(statistics.median(walls), 3),
                "walls_s": [round(w, 3) for w in walls],
                "imu_frames_per_s": round(fps),
                "rss_first_kib": rss[0],
                "rss_at_10pct_kib": rss[i10],
                "rss_max_kib": max(rss),
                "rss_last_kib": rss[-1],
                "growth_10pct_to_end_kib": rss[-1] - rss[i10],
                "samples": len(rss),
            }
            results["runs"][label] = res
            print(f"{label:>9}: {res['wall_s']:.2f} s (median of {len(walls)}: "
                  f"{', '.join(f'{w:.2f}' for w in walls)}) for {n_imu} IMU frames = {fps:,.0f} IMU frames/s; "
                  f"RSS first {rss[0] / 1024:.1f} MiB, at 10 % {rss[i10] / 1024:.1f} MiB, max {max(rss) / 1024:.1f} "
                  f"MiB, last {rss[-1] / 1024:.1f} MiB (growth after 10 %: {res['growth_10pct_to_end_kib']} KiB, "
                  f"{len(rss)} samples)")
            if label == "file":
                # RSS over the run, ten points.
                pts = [s[min(len(s) - 1, k * len(s) // 10)] for k in range(10)] + [s[-1]]
                print("           RSS over the run (s: MiB): " + ", ".join(f"{t:.2f}: {v / 1024:.1f}" for t, v in pts))
                summary = [ln for ln in r["stderr"].splitlines() if "processing" in ln or "poses" in ln]
                for ln in summary:
                    print("           " + ln)
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
