"""Trust sweep: random imperfect sensor units, each replayed with the defaults.

Every run draws (seeded by its index) a scenario kind (rail, hand-held,
sinusoid; 20 s), a marker layout (the default triangle, a scalene or an
equilateral triangle, random 4- and 5-marker sets, a flat mirror-symmetric
trapezoid), the blob noise (the rig right about it), reflections, the
read-out delay, a CAMERA stamp offset, the IMU a few mm from where the rig
says, occlusions and a device reset. It reports, per blob-noise level, the
worst OK pose of a run (mm, and as a multiple of the position σ that pose
reports), OK poses more than 5° off, runs without any pose and runs below
80 % OK, and the tool's scale test failing (every rig is exact about the
layout and the cameras: a false alarm); writes build/bench_trust_sweep.json
(relative to the repository root, or --out). The question it answers: does
the tracker ever write a wrong pose as OK?

With --broad DIR the units carry a real IMU instead: every run draws one of
the BROAD trials in DIR (real IMU, optical truth; the IMU where the recording
has it, mm to cm from the markers' origin, and its clock a few ms off), a
layout (the module's 25 cm triangle instead of the default one; the others
at their size or doubled, the virtual cameras standing 2–3.5 m away), the
blob noise, reflections, the read-out delay, the camera phase and an
occlusion; the truth is compared on the IMU's clock
(oitrack.broad.optical_clock_offset). Its JSON goes to
build/bench_trust_sweep_broad.json.

With --rig-noise LO,HI the rig's camera.pixel_noise is off: the blobs' noise
divided by a factor drawn per run from [LO, HI] (a guess too low above 1),
the rest of the unit as without it. With --no-gravity the rigs have no
`gravity`: the tracker estimates it while the unit rests at the start (the
sinusoid never rests: its runs have no pose, and say why).

    python bench/bench_trust_sweep.py [--runs 60] [--start 0] [--jobs 2] [--broad DIR] [--rig-noise LO,HI] [--no-gravity]
"""
from __future__ import annotations

import argparse
import json
import math
import random
import sys
from collections import defaultdict
from dataclasses import asdict, dataclass, field
from functools import partial
from multiprocessing import Pool
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
WRONG_DEG = 5.0  # an OK pose this far off in attitude is a wrong pose (a symmetric tool's other pose)


@dataclass
class Run:
    index: int
    kind: str
    layout: str
    pixel_noise: float
    reflections: float
    readout_s: float
    stamp_offset_s: float
    imu_off_m: float
    occlusions: int
    reset: bool
    poses: int = 0
    ok_share: float = 0.0           # OK poses among those 3 s after the first
    worst_ok_mm: float | None = None
    worst_ok_sigmas: float | None = None  # its error over the position σ it reports
    worst_ok_deg: float | None = None
    wrong_ok: int = 0               # OK poses more than WRONG_DEG off
    divergences: int = 0
    warnings: list[str] = field(default_factory=list)
    scale_failures: int = 0         # times the tool's scale test failed (the rig is exact: false alarms)
    longest_not_ok_s: float = 0.0   # the longest stretch of poses none of them OK
    rig_noise_factor: float = 1.0   # the blobs' noise over the rig's camera.pixel_noise (--rig-noise)
    said: bool = False              # the tracker warned (Trajectory.warnings)


def _layout(rng: random.Random) -> tuple[str, list[list[float]] | None]:
    kind = rng.choice(["default", "scalene", "equilateral", "four", "five", "trapezoid"])
    if kind == "default":
        return kind, None
    r = rng.uniform(0.03, 0.08)
    if kind == "equilateral":
        return kind, [[r * math.cos(2 * math.pi * i / 3), r * math.sin(2 * math.pi * i / 3), 0.0] for i in range(3)]
    if kind == "scalene":
        angles = [0.0, rng.uniform(1.6, 2.4), rng.uniform(3.6, 4.6)]
        return kind, [[r * math.cos(a), r * math.sin(a), 0.0] for a in angles]
    if kind in ("four", "five"):
        n = 4 if kind == "four" else 5
        return kind, [[rng.uniform(-r, r), rng.uniform(-r, r), rng.uniform(-0.01, 0.02)] for _ in range(n)]
    w2, h = rng.uniform(0.5, 0.8) * r, rng.uniform(0.6, 1.2) * r  # mirror-symmetric about the y axis
    return kind, [[-r, 0.0, 0.0], [r, 0.0, 0.0], [w2, h, 0.0], [-w2, h, 0.0]]


def run_one(index: int, rig_noise: tuple[float, float] | None = None, no_gravity: bool = False) -> Run:
    from scipy.spatial.transform import Rotation

    from oitrack.offline import replay
    from oitrack.sim import Occlusion, ScenarioConfig, default_rig, simulate

    rng = random.Random(1000 + index)
    kind = rng.choice(["rail", "handheld", "sinusoid"])
    cfg = ScenarioConfig(kind=kind, duration=20.0, seed=index + 1)
    layout, markers = _layout(rng)
    if markers is not None:
        rig = default_rig()
        rig["markers"] = markers
        cfg.rig = rig
    cfg.pixel_noise = rng.choice([0.3, 0.5, 0.5, 1.0, 1.5, 2.0])
    cfg.spurious_rate = rng.choice([0.0, 0.0, 0.5, 2.0])
    cfg.readout_delay = rng.uniform(0.0, 0.09)
    cfg.camera_stamp_offset = rng.choice([0.0, rng.uniform(-0.01, 0.012)])
    d = np.array([rng.uniform(-1, 1) for _ in range(3)])
    off = rng.choice([0.0, 0.005, 0.015]) * d / np.linalg.norm(d)
    cfg.rig_marker_offset = tuple(off)
    occ = []
    if rng.random() < 0.5:
        t0 = rng.uniform(4, 15)
        occ.append(Occlusion(t0=t0, t1=t0 + rng.uniform(0.1, 2.0), markers=0xFFFFFFFF, cameras=0xFFFFFFFF))
    if rng.random() < 0.3:
        t0 = rng.uniform(4, 15)
        occ.append(Occlusion(t0=t0, t1=t0 + rng.uniform(0.5, 3.0), markers=1, cameras=0xFFFFFFFF))
    cfg.occlusions = occ
    reset = rng.random() < 0.2
    if reset:
        cfg.device_reset_at = rng.uniform(6, 14)
    run = Run(index, kind, layout, cfg.pixel_noise, cfg.spurious_rate, cfg.readout_delay, cfg.camera_stamp_offset,
              float(np.linalg.norm(off)), len(occ), reset)

    cfg.gravity_in_rig = not no_gravity
    sc = simulate(cfg)
    rig = sc.rig
    if rig_noise is not None:  # its own draw: the unit is the same as without it
        run.rig_noise_factor = random.Random(777 + index).uniform(*rig_noise)
        rig = dict(rig, camera=dict(rig["camera"], pixel_noise=rig["camera"]["pixel_noise"] / run.rig_noise_factor))
    tr = replay(rig, sc.stream)
    st = tr.stats["tracker"]
    run.poses, run.divergences = len(tr), int(st["divergences"])
    run.scale_failures = int(st["scale_mismatches"])
    run.said = bool(tr.warnings)
    run.warnings += tr.warnings
    if st["summary"].find("no pose:") >= 0:
        run.warnings.append(st["summary"][st["summary"].find("no pose:"):])
    if len(tr) == 0:
        return run
    # Truth for each pose: after the first one, every IMU frame sent gives a
    # pose (held ones too), so the poses are the last len(tr) frames sent. The
    # output's time keeps increasing across a device reset, so it cannot be
    # matched to the restarted device clock; before any reset it must equal
    # the device time, which checks the mapping.
    sent = np.flatnonzero(np.asarray(sc.imu_sent))
    idx = sent[len(sent) - len(tr):] if len(sent) >= len(tr) else np.full(len(tr), -1)
    before = (idx >= 0) & (np.asarray(sc.device_epoch)[np.maximum(idx, 0)] == 0)
    if np.any(np.abs(np.asarray(sc.t_device)[idx[before]] - tr.t[before]) > 1e-5):
        idx[:] = -1  # no pose per IMU frame: not evaluated
        run.warnings.append("poses do not map one-to-one onto the IMU frames sent")
    have = idx >= 0
    p_true, q_true = np.asarray(sc.p)[idx[have]], np.asarray(sc.q)[idx[have]]
    # The poses are of the markers' frame: its origin sits at the IMU's less the rig's marker error.
    origin = p_true - Rotation.from_quat(q_true).apply(off)
    return _score(run, tr, have, origin, Rotation.from_quat(q_true))


def _score(run: Run, tr, have: np.ndarray, origin: np.ndarray, rot) -> Run:
    """The run's figures from its trajectory and the truth (the markers'
    origin and the attitude) at the poses where `have`."""
    from oitrack import PoseStatus
    from scipy.spatial.transform import Rotation

    err = np.full(len(tr), np.nan)
    deg = np.full(len(tr), np.nan)
    err[have] = np.linalg.norm(tr.marker_origin()[have] - origin, axis=1)
    deg[have] = np.degrees((Rotation.from_quat(tr.q[have]) * rot.inv()).magnitude())
    sigma = np.sqrt(np.maximum(tr.cov_diag[:, 0:3], 0.0).sum(axis=1))
    ok = (tr.status == int(PoseStatus.OK)) & have
    late = (tr.t - tr.t[0] > 3.0) & have
    run.ok_share = float(np.mean(ok[late])) if late.any() else 0.0
    # Never silent: the longest stretch without an OK pose (a warning is due after 5 s).
    okt = np.concatenate([[tr.t[0]], tr.t[tr.status == int(PoseStatus.OK)], [tr.t[-1]]])
    run.longest_not_ok_s = float(np.max(np.diff(okt)))
    if ok.any():
        w = int(np.nanargmax(np.where(ok, err, -1.0)))
        run.worst_ok_mm = float(err[w] * 1e3)
        run.worst_ok_sigmas = float(err[w] / sigma[w]) if sigma[w] > 0 else math.inf
        run.worst_ok_deg = float(np.nanmax(deg[ok]))
        run.wrong_ok = int(np.sum(deg[ok] > WRONG_DEG))
    return run


def run_broad(index: int, trials: list[str]) -> Run:
    """Unit `index` with a real IMU: a BROAD trial of `trials` (file paths)."""
    from oitrack.broad import TRACKING_MARKERS, load_trial, optical_clock_offset, to_stream
    from oitrack.offline import replay
    from oitrack.sim import Occlusion
    from scipy.spatial.transform import Rotation, Slerp

    rng = random.Random(5000 + index)
    path = rng.choice(trials)
    layout, markers = _layout(rng)
    size = rng.choice([1.0, 1.0, 2.0])
    m = TRACKING_MARKERS if markers is None else size * np.asarray(markers)
    px = rng.choice([0.3, 0.5, 0.5, 1.0, 1.5, 2.0])
    spurious = rng.choice([0.0, 0.0, 0.5, 2.0])
    readout = rng.uniform(0.0, 0.09)
    trial = load_trial(path)
    occ = []
    if rng.random() < 0.5:
        t0 = rng.uniform(20.0, 0.8 * (trial.t[-1] - trial.t[0]))
        occ.append(Occlusion(t0=t0, t1=t0 + rng.uniform(0.1, 2.0), markers=0xFFFFFFFF, cameras=0xFFFFFFFF))
    sc = to_stream(trial, markers=m, pixel_noise=px, spurious_rate=spurious, readout_delay=readout, occlusions=occ,
                   seed=index + 1, camera_phase=rng.uniform(0.0, 0.04))
    run = Run(index, Path(path).name[:2], layout if markers is not None else "tracking", px, spurious, readout, 0.0,
              math.nan, len(occ), False)
    tr = replay(sc.rig, sc.stream)
    st = tr.stats["tracker"]
    run.poses, run.divergences = len(tr), int(st["divergences"])
    run.scale_failures = int(st["scale_mismatches"])
    run.said = bool(tr.warnings)
    run.warnings += tr.warnings
    if len(tr) == 0:
        return run
    # The truth on the IMU's clock, where it is (the optical lost the markers now and then).
    dt = optical_clock_offset(trial)
    fin = np.isfinite(sc.p).all(axis=1) & np.isfinite(sc.q).all(axis=1)
    t_true, p_true = np.asarray(sc.t)[fin], np.asarray(sc.p)[fin]
    t = tr.t + dt
    j = np.clip(np.searchsorted(t_true, t), 1, len(t_true) - 1)
    have = (t > t_true[0]) & (t < t_true[-1]) & (t_true[j] - t_true[j - 1] < 0.01)
    tc = np.clip(t, t_true[0], t_true[-1])
    origin = np.stack([np.interp(tc, t_true, p_true[:, k]) for k in range(3)], axis=1)[have]
    rot = Slerp(t_true, Rotation.from_quat(np.asarray(sc.q)[fin]))(tc[have])
    return _score(run, tr, have, origin, rot)


def summarise(runs: list[Run]) -> list[dict]:
    by_noise: dict[float, list[Run]] = defaultdict(list)
    for r in runs:
        by_noise[r.pixel_noise].append(r)
    rows = []
    for px in sorted(by_noise):
        rs = by_noise[px]
        tracked = [r for r in rs if r.worst_ok_mm is not None]
        rows.append({
            "pixel_noise": px,
            "runs": len(rs),
            "worst_ok_mm": max((r.worst_ok_mm for r in tracked), default=None),
            "worst_ok_sigmas": max((r.worst_ok_sigmas for r in tracked), default=None),
            "wrong_ok_poses": sum(r.wrong_ok for r in rs),
            "runs_without_pose": sum(r.poses == 0 for r in rs),
            "runs_below_80pct_ok": sum(r.ok_share < 0.8 for r in rs),
            "divergences": sum(r.divergences for r in rs),
            "scale_failures": sum(r.scale_failures for r in rs),
            # Poses, but 6 s or more without an OK one, and no warning said why.
            "silent_runs": sum(r.poses > 0 and r.longest_not_ok_s >= 6.0 and not r.said for r in rs),
        })
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    ap.add_argument("--runs", type=int, default=60, help="number of random units (default 60)")
    ap.add_argument("--start", type=int, default=0, help="index of the first (default 0)")
    ap.add_argument("--jobs", type=int, default=2, help="parallel processes (default 2)")
    ap.add_argument("--broad", metavar="DIR", help="units with a real IMU: the BROAD trials (*.hdf5) in DIR")
    ap.add_argument("--rig-noise", metavar="LO,HI",
                    help="the rig's pixel_noise off: the blobs' divided by a factor drawn from [LO, HI] per run")
    ap.add_argument("--no-gravity", action="store_true",
                    help="rigs without gravity: the tracker estimates it while the unit rests at the start")
    ap.add_argument("--out", help="JSON output (default build/bench_trust_sweep.json, or …_broad.json)")
    args = ap.parse_args(argv)
    if args.runs < 1 or args.jobs < 1:
        ap.error("--runs and --jobs must be at least 1")
    rig_noise = None
    if args.rig_noise:
        try:
            lo, hi = (float(x) for x in args.rig_noise.split(","))
        except ValueError:
            ap.error(f"--rig-noise: '{args.rig_noise}' is not LO,HI")
        if not 0.0 < lo <= hi:
            ap.error(f"--rig-noise: '{args.rig_noise}' needs 0 < LO <= HI")
        rig_noise = (lo, hi)
    if args.broad and (args.rig_noise or args.no_gravity):
        ap.error("--rig-noise and --no-gravity are for the synthetic units, not with --broad")
    work = partial(run_one, rig_noise=rig_noise, no_gravity=args.no_gravity)
    if args.broad:
        trials = sorted(str(p) for p in Path(args.broad).glob("*.hdf5"))
        if not trials:
            ap.error(f"--broad: no BROAD trial (*.hdf5) in {args.broad}")
        work = partial(run_broad, trials=trials)
    out = Path(args.out or REPO / "build" / ("bench_trust_sweep_broad.json" if args.broad else "bench_trust_sweep.json"))

    indices = range(args.start, args.start + args.runs)
    runs: list[Run] = []
    with Pool(args.jobs) as pool:
        for r in pool.imap(work, indices):
            runs.append(r)
            worst = "no OK pose" if r.worst_ok_mm is None else f"worst OK {r.worst_ok_mm:5.2f} mm ({r.worst_ok_sigmas:.1f} σ)"
            print(f"{r.index:4d} {r.kind:8s} {r.layout:11s} {r.pixel_noise:3.1f} px: {r.poses:5d} poses, "
                  f"OK {100 * r.ok_share:5.1f} %, {worst}, {r.wrong_ok} wrong", flush=True)
    rows = summarise(runs)
    print("\npx   runs  worst OK mm  (σ)   wrong OK  no pose  <80 % OK  divergences  silent  scale fails")
    for row in rows:
        w = "-" if row["worst_ok_mm"] is None else f"{row['worst_ok_mm']:6.2f}  ({row['worst_ok_sigmas']:.1f})"
        print(f"{row['pixel_noise']:3.1f}  {row['runs']:4d}  {w:>16s}  {row['wrong_ok_poses']:6d}  "
              f"{row['runs_without_pose']:7d}  {row['runs_below_80pct_ok']:8d}  {row['divergences']:11d}  "
              f"{row['silent_runs']:6d}  {row['scale_failures']:11d}")
    for r in runs:
        if r.poses == 0 and r.warnings:
            print(f"run {r.index} ({r.layout}, {r.kind}): {r.warnings[0]}")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"benchmark": "trust sweep", "wrong_deg": WRONG_DEG, "summary": rows,
                               "runs": [asdict(r) for r in runs]}, indent=2) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
