"""Throughput of oitrack.replay: IMU samples per second through decoder + tracker.

Simulates the paper's rail experiment for 200 s (250 Hz IMU, 25 Hz cameras),
replays it 5 times per filter and reports the median; writes
build/bench_replay.json (relative to the repository root, or --out).

    python bench/bench_replay.py [--duration 200] [--repeat 5] [--filters riekf,optical]
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
TARGET = 300_000.0  # IMU samples/s the issue asks for


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    ap.add_argument("--duration", type=float, default=200.0, help="simulated seconds (default 200)")
    ap.add_argument("--repeat", type=int, default=5, help="replays per filter (default 5)")
    ap.add_argument("--filters", default="riekf,mekf,indirect,optical", help="comma-separated filters")
    ap.add_argument("--out", default=str(REPO / "build" / "bench_replay.json"), help="JSON output")
    args = ap.parse_args(argv)

    from oitrack.offline import replay
    from oitrack.sim import ScenarioConfig, simulate

    sc = simulate(ScenarioConfig(kind="rail", duration=args.duration, seed=1))
    n_imu = len(sc.t)
    results = {}
    for filt in [f.strip() for f in args.filters.split(",") if f.strip()]:
        replay(sc.rig, sc.stream[: 24 * 2000], filt)  # warm-up
        times = []
        cpu = []
        poses = 0
        for _ in range(args.repeat):
            t0, c0 = time.perf_counter(), time.process_time()
            tr = replay(sc.rig, sc.stream, filt)
            times.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
            poses = len(tr)
        med = statistics.median(times)
        med_cpu = statistics.median(cpu)
        results[filt] = {
            "median_s": med,
            "times_s": times,
            "median_cpu_s": med_cpu,
            "imu_samples": n_imu,
            "poses": poses,
            "imu_samples_per_s": n_imu / med,
            "imu_samples_per_cpu_s": n_imu / med_cpu,
            "realtime_factor": args.duration / med,
        }
        print(f"{filt:9s} {n_imu / med:12,.0f} IMU samples/s wall, {n_imu / med_cpu:12,.0f} per CPU second "
              f"(median of {args.repeat}: {med * 1e3:.1f} ms for {n_imu} samples, {args.duration / med:.0f}x real time)")
    report = {
        "benchmark": "oitrack.replay",
        "scenario": {"kind": "rail", "duration_s": args.duration, "imu_rate_hz": 250.0, "camera_rate_hz": 25.0,
                     "bytes": len(sc.stream)},
        "target_imu_samples_per_s": TARGET,
        "python": sys.version.split()[0],
        "machine": platform.machine(),
        "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
        "results": results,
    }
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(report, indent=2) + "\n")
    print(f"wrote {out}")
    for k, r in results.items():
        if r["imu_samples_per_s"] < TARGET:
            print(f"note: {k} is below the target of {TARGET:,.0f} IMU samples/s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
