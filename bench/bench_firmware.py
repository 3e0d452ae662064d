"""The firmware in simavr for 60 s of the rail scenario at 250 Hz and at 1 kHz: stamps
against the trace, missed samples, CPU budget, UART load, simulation speed.

    python bench/bench_firmware.py [--duration 60] [--json OUT.json]

(Not a test: the tests run 20 s / 10 s; this is the issue's 60 s measurement.)
"""
from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from oitrack import hil


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    build = hil.build_firmware()
    results = {}
    with tempfile.TemporaryDirectory(prefix="oitrack-fw-bench-") as d:
        for variant in ("250", "1k"):
            _, rate, every, baud = hil.VARIANTS[variant]
            t0 = time.perf_counter()
            _, tr = hil.simulate_trace("rail", args.duration, args.seed, rate)
            t_sim = time.perf_counter() - t0
            tp = tr.write(Path(d) / f"{variant}.trace")
            run = hil.run_harness(tp, Path(d) / f"{variant}.bin", variant, build=build)
            dec = hil.decode(run.stream, tr.cameras)
            timing, _ = hil.imu_timing(dec, tr)
            st = run.stats
            f = st["f_cpu"]
            imu, cam, lat = st["imu_busy_cycles"], st["cam_busy_cycles"], st["dr_to_isr_cycles"]
            load = (imu["mean"] * rate + cam["mean"] * rate / every) / f
            line_bps = baud / 10
            r = {
                "rate_hz": rate, "cam_every": every, "baud": baud, "samples": len(tr.imu_t_us),
                "imu_frames": len(dec.imu_t), "camera_frames": len(dec.cam_t), "missed": timing.missed,
                "seq_gaps": timing.seq_gaps, "jitter_rms_us": timing.jitter_rms_us,
                "jitter_pp_us": timing.jitter_pp_us, "dr_to_isr_cycles": lat,
                "imu_cycles": imu, "camera_cycles": cam, "cpu_load": load,
                "uart_load": st["uart_bytes"] / st["sim_s"] / line_bps,
                "warnings": [t for _, _, t in dec.texts[1:]],
                "sim_trace_s": t_sim, "harness_wall_s": st["wall_s"], "simulated_s": st["sim_s"],
            }
            results[variant] = r
            print(f"{rate} Hz IMU, camera every {every}, {baud} baud, {args.duration:g} s rail:")
            print(f"  {r['imu_frames']}/{r['samples']} IMU frames, {r['camera_frames']} CAMERA, missed {timing.missed}, "
                  f"seq gaps {timing.seq_gaps}, warnings {len(r['warnings'])}")
            print(f"  IMU stamp − trace instant: jitter rms {timing.jitter_rms_us:.3f} µs, peak-peak "
                  f"{timing.jitter_pp_us:.1f} µs; data-ready → ISR {lat['min']}…{lat['max']} cycles "
                  f"({lat['min'] / 16:.1f}…{lat['max'] / 16:.1f} µs)")
            print(f"  CPU: IMU sample {imu['mean']:.0f} cycles (max {imu['max']}) = {imu['mean'] / 16:.0f} µs; "
                  f"camera read {cam['mean']:.0f} cycles (max {cam['max']}) = {cam['mean'] / 16:.0f} µs; "
                  f"load {100 * load:.1f} %, headroom {100 * (1 - load):.1f} %")
            print(f"  UART {100 * r['uart_load']:.1f} % of the line; simavr {st['sim_s']:.1f} s simulated in "
                  f"{st['wall_s']:.1f} s ({st['sim_s'] / st['wall_s']:.1f}× real time); trace {t_sim:.1f} s")
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
