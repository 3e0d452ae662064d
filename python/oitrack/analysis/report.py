"""Run the experiments and write ``OUTDIR/report.md`` with its figures and tables.

Two modes:

- **simulated** (default): the paper's rail experiment (Fig. 2, Fig. 3,
  resolver comparison, bias convergence), the bandwidth sweep, the occlusion
  cases, the comparison of RIEKF / MEKF / indirect EKF / optical tracking on
  the rail, hand-held and BROAD cases, and a noise-tuning sweep;
- **recording** (``recording=DIR``): the same evaluation of an existing run
  (``stream.bin``, ``rig.json``, optionally ``truth.npz`` and a TUM file
  tracked live) instead of simulating.

``quick=True`` shortens every experiment (a smoke test that runs in seconds).
Progress goes to stderr through tqdm.
"""
from __future__ import annotations

import datetime as _dt
import json
import os
import platform
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from oitrack.analysis import experiments as ex
from oitrack.analysis import figures, metrics
from oitrack.analysis.io import Recording, load_recording, write_tum

__all__ = ["ReportConfig", "run_report", "shared_data_dir"]


@dataclass
class ReportConfig:
    """Sizes of the experiments."""

    quick: bool = False
    rail_duration: float = 200.0  # s (the paper's Fig. 2 spans 200 s)
    handheld_duration: float = 30.0
    freqs: tuple[float, ...] = (0.5, 1.0, 2.0, 5.0, 10.0, 15.0, 20.0, 30.0, 40.0, 60.0)
    bandwidth_cycles: float = 20.0
    occlusion_length: float = 0.5
    occlusion_duration: float = 8.0  # s of hand-held motion per case
    occlusion_start: float = 4.0     # s into it when the markers go
    filters: tuple[str, ...] = ex.FILTERS
    broad_trials: tuple[str, ...] = ("15_undisturbed_fast_translation_A.hdf5",)
    broad_duration: float | None = None  # s of the trial used (None: all of it)
    tune_recordings: tuple[str, ...] = ("rail", "handheld")
    tune_keys: tuple[str, ...] = ("pixel_noise", "accel_bias_walk", "gyro_bias_walk", "accel_noise", "gyro_noise")
    tune_factors: tuple[float, ...] = (0.25, 0.5, 1.0, 2.0, 4.0)
    tune_duration: float = 30.0
    workers: int = 2
    seed: int = 1
    extra: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def make(cls, quick: bool) -> ReportConfig:
        if not quick:
            return cls()
        return cls(
            quick=True,
            rail_duration=20.0,
            handheld_duration=8.0,
            freqs=(1.0, 5.0, 10.0, 20.0, 40.0),
            bandwidth_cycles=10.0,
            occlusion_duration=5.0,
            occlusion_start=2.5,
            broad_duration=10.0,
            tune_recordings=("rail",),
            tune_keys=("pixel_noise", "accel_bias_walk"),
            tune_factors=(0.5, 1.0, 2.0),
            tune_duration=10.0,
        )


def shared_data_dir() -> Path:
    """``$OITRACK_SHARED_DATA``, else ``../shared/data`` beside the repository."""
    env = os.environ.get("OITRACK_SHARED_DATA")
    if env:
        return Path(env)
    here = Path(__file__).resolve()
    for parent in here.parents:
        cand = parent.parent / "shared" / "data"
        if (parent / "pyproject.toml").exists() and cand.exists():
            return cand
    return Path("../shared/data")


# --------------------------------------------------------------------------- markdown helpers


def _table(headers: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    def cell(x: Any) -> str:
        if isinstance(x, float):
            if not np.isfinite(x):
                return "–" if np.isnan(x) else ("∞" if x > 0 else "−∞")
            return f"{x:.3g}" if abs(x) < 1e3 else f"{x:.0f}"
        return str(x)

    lines = ["| " + " | ".join(headers) + " |", "|" + "|".join("---" for _ in headers) + "|"]
    lines += ["| " + " | ".join(cell(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def _compare_table(rows: Sequence[ex.CompareRow]) -> str:
    return f"Accuracy from {ex.WARMUP_S:g} s after each estimator's first pose on (the warm-up left out).\n\n" + _table(
        ["case", "estimator", "pos. RMSE (mm)", "orient. RMSE (°)", "delay (ms)", "NEES/dof", "dof",
         "µs / IMU sample", "poses"],
        [[r.case, r.filter, r.position_rmse * 1e3, float(np.degrees(r.orientation_rmse)), r.delay * 1e3,
          r.nees, r.nees_dof, r.us_per_imu, r.poses] for r in rows],
    )


def _nanmean(x: Any) -> float:
    """Mean of the finite values; NaN (without a warning) when there are none."""
    a = np.asarray(x, float)
    a = a[np.isfinite(a)]
    return float(a.mean()) if len(a) else float("nan")


def _row_dict(r: ex.CompareRow) -> dict[str, Any]:
    return dict(vars(r))


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return float(x) if np.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    return x


class _Progress:
    """A tqdm bar over the report's runs, on stderr."""

    def __init__(self, total: int, enabled: bool) -> None:
        self.bar = tqdm(total=total, desc="report", unit=" runs", file=sys.stderr, disable=not enabled,
                        dynamic_ncols=True, leave=True)

    def __call__(self, msg: str) -> None:
        self.bar.set_postfix_str(msg, refresh=False)
        self.bar.update(1)

    def close(self) -> None:
        self.bar.close()


# --------------------------------------------------------------------------- sections


def _rail_section(
    rr: ex.RailRun, out: Path, title: str, data: dict[str, Any], *, truth_table: bool = True
) -> list[str]:
    """The paper's rail evaluation: resolver table, Fig. 2, Fig. 3, bias summary."""
    ev = rr.evaluation
    riekf = rr.runs["riekf"].traj
    tr = rr.recording.truth
    bt = figures.BiasTrace(
        np.asarray(riekf.t), np.asarray(riekf.accel_bias), np.asarray(riekf.gyro_bias),
        None if tr is None or tr.accel_bias is None else tr.accel_bias,
        None if tr is None or tr.gyro_bias is None else tr.gyro_bias,
        None if tr is None else tr.t,
    )
    figures.fig2(ev, bt, out / "fig2.png")
    data["rail"] = {n: {"rmse_m": r.rmse, "max_abs_m": r.max_abs, "delay_s": r.delay, "offset_m": r.offset}
                    for n, r in ev.results.items()}
    if rr.rows:
        data.setdefault("compare", []).extend(_row_dict(r) for r in rr.rows)
    t0 = figures.pick_detail_window(ev)
    figures.fig3(ev, out / "fig3.png", t0=t0)
    L = [f"## {title}", ""]
    L.append(
        "The sensor unit moves back and forth on a linear rail; the resolver gives the carriage position. "
        "As in the paper, the rail line is fitted to the RIEKF positions (least squares), every estimate is "
        "projected onto it and compared with the RESOLVER frames interpolated at the estimate's time stamps, "
        "after removing a constant offset per estimate."
    )
    L.append("")
    d = ev.line.direction
    L.append(f"Fitted rail: point {np.array2string(ev.line.point, precision=4)} m, "
             f"direction {np.array2string(d, precision=4)}.")
    L.append("")
    L.append(_table(
        ["estimator", "rail RMSE (mm)", "max. error (mm)", "delay (ms)", "off-line RMS (mm)", "offset (mm)"],
        [[n, r.rmse * 1e3, r.max_abs * 1e3, r.delay * 1e3, r.perpendicular_rms * 1e3, r.offset * 1e3]
         for n, r in ev.results.items()],
    ))
    L += ["", "![Fig. 2](fig2.png)", "",
          "**Fig. 2** — top: Y position of the RIEKF, optical tracking and the resolver (mapped onto the fitted "
          "rail); middle: accelerometer bias estimates; bottom: gyroscope bias estimates (dotted: true biases, "
          "when simulated).", ""]
    L += ["![Fig. 3](fig3.png)", "",
          f"**Fig. 3** — a 0.2 s detail of Y from t = {t0:.2f} s (a stroke start, picked from the resolver): "
          "the RIEKF follows the motion at once, optical tracking late. Constant offsets compensated (as in "
          "the paper's caption).", ""]
    # biases
    tail = metrics.bias_summary(np.asarray(riekf.t), np.asarray(riekf.accel_bias),
                                None if bt.accel_truth is None else _truth_at(tr, riekf.t, "accel_bias"))
    gtail = metrics.bias_summary(np.asarray(riekf.t), np.asarray(riekf.gyro_bias),
                                 None if bt.gyro_truth is None else _truth_at(tr, riekf.t, "gyro_bias"))
    rows = []
    deg = float(np.degrees(1.0))
    for name, s, scale, unit in (("accelerometer", tail, 1.0, "m/s²"), ("gyroscope", gtail, deg, "°/s")):
        rows.append([f"{name} ({unit})",
                     np.array2string(s.tail_mean * scale, precision=3),
                     np.array2string(s.tail_std * scale, precision=3),
                     "–" if s.truth_final is None else np.array2string(s.truth_final * scale, precision=3),
                     "–" if s.error_final is None else np.array2string(s.error_final * scale, precision=3),
                     np.array2string(s.settle_time, precision=1)])
    L += ["RIEKF bias estimates (body frame; mean and spread over the last 20 % of the run):", "",
          _table(["bias", "estimate", "spread", "truth", "error", "settling time (s)"], rows), ""]
    if rr.rows and truth_table:
        L += ["Against the full ground truth:", "", _compare_table(rr.rows), ""]
    L += _health_section({n: r.traj for n, r in rr.runs.items()}, out, data)
    return L


def _truth_at(tr: Any, t: Any, key: str) -> np.ndarray:
    return metrics.interpolate_positions(tr.t, getattr(tr, key), np.clip(np.asarray(t), tr.t[0], tr.t[-1]))


def _bandwidth_section(bw: dict[str, ex.BandwidthResult], out: Path, data: dict[str, Any],
                       camera_rate: float = 25.0) -> list[str]:
    figures.bandwidth_plot(bw, out / "bandwidth.png", camera_rate=camera_rate)
    data["bandwidth"] = {n: {"freq_hz": r.freq.tolist(), "amplitude_ratio": r.amplitude.tolist(),
                             "delay_s": r.delay.tolist()} for n, r in bw.items()}
    names = list(bw)
    f = bw[names[0]].freq
    headers = ["f (Hz)", "amplitude (mm)"]
    for n in names:
        headers += [f"{n} ratio", f"{n} delay (ms)"]
    rows = []
    for k in range(len(f)):
        row: list[Any] = [float(f[k]), float(bw[names[0]].motion_amplitude[k] * 1e3)]
        for n in names:
            row += [float(bw[n].amplitude[k]), float(bw[n].delay[k] * 1e3)]
        rows.append(row)
    L = ["## Bandwidth", "",
         "Sinusoidal translation along camera x at each frequency (amplitude limited so that the acceleration "
         "stays within ±3 g); a sinusoid at the known frequency is fitted by least squares to the estimate and "
         "to the truth. Ratio: estimate / truth amplitude; delay: phase lag / ω (the 2π ambiguity resolved by "
         "continuity from the lower frequencies). "
         "Optical tracking samples at the camera rate and holds the pose, so it cannot follow motion above the "
         "camera's Nyquist frequency.", "",
         _table(headers, rows), "",
         "First frequency of the sweep where the amplitude ratio is off by more than 3 dB: " + ", ".join(
             f"{n} {bw[n].bandwidth_3db():g} Hz" if np.isfinite(bw[n].bandwidth_3db())
             else f"{n} none up to {f[-1]:g} Hz" for n in names) + ".", "",
         "![bandwidth](bandwidth.png)", ""]
    return L


def _occlusion_section(cases: list[ex.OcclusionCase], out: Path, data: dict[str, Any],
                       cfg: ReportConfig) -> list[str]:
    figures.occlusion_plot({c.name: c.traces for c in cases}, out / "occlusion.png")
    data["occlusion_run"] = {"duration_s": cfg.occlusion_duration, "start_s": cfg.occlusion_start,
                             "length_s": cfg.occlusion_length}
    data["occlusion"] = {c.name: {n: {"before_m": t.before_rms, "peak_m": t.peak, "at_end_m": t.at_end,
                                      "recovery_s": t.recovery} for n, t in c.traces.items()} for c in cases}
    rows = []
    for c in cases:
        for n, tr in c.traces.items():
            rows.append([c.name, n, tr.before_rms * 1e3, tr.peak * 1e3, tr.at_end * 1e3, tr.recovery,
                         tr.coasting_fraction])
    return ["## Occlusion", "",
            f"Markers hidden during {cfg.occlusion_duration:g} s of hand-held motion, from "
            f"{cfg.occlusion_start:g} s on: " + "; ".join(c.description for c in cases)
            + ". Error before (RMS over the second before), peak while hidden, at the end of the occlusion, and "
            "the time after it until the error's RMS over the next 0.2 s is back under max(1.5 × before, 1 mm); the "
            "fraction of the poses while hidden that the tracker flagged coasting or lost.", "",
            _table(["case", "estimator", "before (mm)", "peak (mm)", "at end (mm)", "recovery (s)",
                    "coasting/lost fraction"], rows), "",
            "![occlusion](occlusion.png)", ""]


def _tuning_section(tr: ex.TuneResult, data: dict[str, Any], workers: int = 2) -> list[str]:
    rows = []
    order = np.argsort(tr.scores)
    for i in order:
        s = tr.settings[i]
        changed = {k: v for k, v in s.items() if v != tr.baseline[k]}
        label = ", ".join(f"{k} = {v:.3g}" for k, v in changed.items()) or "baseline (rig)"
        rows.append([label, float(tr.scores[i]), _nanmean(tr.position_rmse[i]) * 1e3,
                     float(np.degrees(_nanmean(tr.orientation_rmse[i]))), _nanmean(tr.nees[i])])
    best = tr.best
    data["tuning"] = {"best": best, "baseline": tr.baseline, "best_score": float(tr.scores[tr.best_index]),
                      "beats_baseline": tr.beats_baseline}
    if tr.beats_baseline:
        changed = {k: v for k, v in best.items() if v != tr.baseline.get(k)}
        verdict = ("Best settings: " + ", ".join(f"`{k}` = {v:.3g}" for k, v in changed.items())
                   + f" (score {float(tr.scores[tr.best_index]):.3f}; the baseline 1 by definition).")
    else:
        verdict = (f"No setting scores more than {tr.min_gain:.0%} below the baseline: keep the rig's noise "
                   "figures.")
    L = ["## Tuning", "",
         f"One-at-a-time sweep of the rig's noise figures (RIEKF) over the recordings {', '.join(tr.recordings)} "
         f"(simulated for the sweep, so its RMSEs are not those of the tables above; {ex.WARMUP_S:g} s warm-up "
         "left out as there), "
         f"run in {workers} worker process{'es' if workers > 1 else ''}. Score: mean over recordings of "
         "(position RMSE / baseline + orientation RMSE / baseline) / 2; lower is better; ∞: the tracker gave "
         "no poses with that setting.", "",
         _table(["setting", "score", "pos. RMSE (mm)", "orient. RMSE (°)", "NEES/dof"], rows), "",
         verdict, ""]
    return L


# --------------------------------------------------------------------------- the two modes


def _after_warmup(traj: Any) -> float | None:
    return float(traj.t[0]) + ex.WARMUP_S if len(traj.t) else None


def _health_summary(traj: Any) -> metrics.HealthSummary | None:
    h = getattr(traj, "health", None)
    if h is None or len(h.t) == 0:
        return None
    return metrics.health_summary(h, t_min=_after_warmup(traj))


def _health_rows(s: metrics.HealthSummary) -> list[list[Any]]:
    """[measure, value, what a consistent filter gives] per row."""
    return [["mean NIS / dof", s.nis.normalised, "1"],
            ["frames with NIS inside the two-sided 95 % χ²(dof) interval", s.nis.inside, "0.95"],
            ["frames whose batch failed the tracker's NIS test", s.batch_rejected, "≈ 1 − batch_prob"],
            ["whitened innovation σ (x, y)", np.array2string(s.whitened_std, precision=3), "1, 1"],
            ["whitened innovation mean (x, y)", np.array2string(s.whitened_mean, precision=3), "0, 0"],
            ["kept pairs", s.pairs, ""],
            ["near misses per frame (a blob just outside its gate)", f"{s.near_missed:.4f}", "≈ 0.001 per marker predicted in an image"]]


def _health_section(trajs: dict[str, Any], out: Path, data: dict[str, Any]) -> list[str]:
    """The filters' health on their replays (the ``health`` logs): outcomes, NIS test, innovations;
    the RIEKF's in full with its figure, the other Kalman filters' beside it in one table."""
    summaries = {n: s for n, s in ((n, _health_summary(t)) for n, t in trajs.items()) if s is not None}
    for n, s in summaries.items():
        data.setdefault("health", {})[n] = {
            "frames": s.frames, "outcomes": s.outcomes, "mean_nis_per_dof": s.nis.normalised,
            "nis_inside_95": s.nis.inside, "batch_rejected": s.batch_rejected, "pairs": s.pairs,
            "whitened_std": s.whitened_std.tolist(), "whitened_mean": s.whitened_mean.tolist(),
            "near_missed_per_frame": s.near_missed}
    L: list[str] = []
    rs = summaries.get("riekf")
    if rs is not None:
        traj = trajs["riekf"]
        fig = "health_riekf.png"
        figures.health_plot(traj.health, out / fig, t_min=_after_warmup(traj))
        outcomes = ", ".join(f"{k.lower().replace('_', ' ')} {v}" for k, v in rs.outcomes.items() if v)
        L += [f"### Filter health ({figures.LABELS.get('riekf', 'riekf')})", "",
              f"Camera frames after the warm-up: {rs.frames} ({outcomes}). A consistent filter has each frame's "
              "batch NIS νᵀS⁻¹ν distributed as χ²(dof) and each whitened innovation L⁻¹ν (S = LLᵀ) as N(0, I); "
              "the association's gates cut the tails, so an over-confident filter shows as NIS above its dof, "
              "frames outside the band and rejected batches.", "",
              _table(["measure", "value", "consistent"], _health_rows(rs)), "",
              f"![filter health]({fig})", "",
              "**Filter health** — top: batch NIS per camera frame, its χ²(dof) 95 % band and the tracker's test "
              "threshold; middle: innovations of the kept pairs with ±2√S; bottom: whitened innovations against "
              "N(0, 1).", ""]
    others = [n for n in summaries if n != "riekf"]
    if others:
        cols = [_health_rows(summaries[n]) for n in others]
        rows = [[name] + [c[k][1] for c in cols] + [consistent]
                for k, (name, _, consistent) in enumerate(cols[0])]
        L += ["### Filter health of the other estimators", "",
              "The same measures on the same stream, after the warm-up:", "",
              _table(["measure", *(figures.LABELS.get(n, n) for n in others), "consistent"], rows), ""]
    return L


def _simulated(cfg: ReportConfig, out: Path, progress_enabled: bool, data: dict[str, Any]) -> list[str]:
    nf = len(cfg.filters)
    broad_paths = [shared_data_dir() / "broad" / n for n in cfg.broad_trials]
    broad_paths = [p for p in broad_paths if p.exists()]
    total = (len(cfg.freqs) * 2) + 2 * 2 + nf + nf * (1 + len(broad_paths))
    bar = _Progress(total, progress_enabled)
    L: list[str] = []
    try:
        rail_rec = ex.simulate("rail", duration=cfg.rail_duration, seed=cfg.seed)
        rr = ex.rail_run(rail_rec, cfg.filters, progress=bar)
        L += _rail_section(rr, out, "The paper's rail experiment (simulated)", data, truth_table=False)

        bw = ex.bandwidth(cfg.freqs, ("riekf", "optical"), cycles=cfg.bandwidth_cycles, seed=cfg.seed,
                          progress=bar)
        L += _bandwidth_section(bw, out, data, float(rail_rec.rig.get("camera", {}).get("rate_hz", 25.0)))

        occ = ex.occlusion(("riekf", "optical"), length=cfg.occlusion_length, duration=cfg.occlusion_duration,
                           start=cfg.occlusion_start, seed=cfg.seed + 2, progress=bar)
        L += _occlusion_section(occ, out, data, cfg)

        hand = ex.simulate("handheld", duration=cfg.handheld_duration, seed=cfg.seed + 1)
        cases: dict[str, Recording] = {"hand-held": hand}
        notes: list[str] = []
        for p in broad_paths:
            try:
                cases[f"BROAD {p.stem[:2]}"] = _broad_recording(p, cfg)
            except (ImportError, AttributeError, ValueError, OSError) as exc:
                notes.append(f"BROAD trial {p.name} skipped: {exc}")
                bar(f"broad skipped")
        more = ex.compare(cases, cfg.filters, progress=bar)
        data.setdefault("compare", []).extend(_row_dict(r) for r in more)
        rows = list(rr.rows) + more
        L += ["## Comparison of the estimators", "",
              "Position and orientation RMSE after associating the estimate with the truth (slerp), delay of the "
              "position behind the truth (cross-correlation of velocities, parabolic refinement), NEES per degree "
              "of freedom from the estimator's full covariance in its own error definition (1 = "
              "consistent; all 15 error states where the truth has them, position and attitude otherwise, pose "
              "only for optical tracking), and replay compute time per IMU sample (decoding + tracking). The "
              "first second after initialisation is left out.", "",
              _compare_table(rows), ""]
        L += [f"_{n}_" for n in notes] + ([""] if notes else [])
    finally:
        bar.close()

    tune_recs: dict[str, Recording] = {}
    for k, name in enumerate(cfg.tune_recordings):
        kind = "rail" if name == "rail" else "handheld"
        tune_recs[name] = ex.simulate(kind, duration=cfg.tune_duration, seed=cfg.seed + 10 + k)
    settings = ex.sweep_settings(
        {k: float(tune_recs[cfg.tune_recordings[0]].rig[s][kk]) for k, (s, kk) in ex.NOISE_KEYS.items()},
        cfg.tune_keys, cfg.tune_factors)
    with tqdm(total=len(settings) * len(tune_recs), desc="tuning", unit=" runs", file=sys.stderr,
              disable=not progress_enabled) as tbar:
        tr = ex.tune(tune_recs, settings=settings, workers=cfg.workers,
                     progress=lambda d, n: tbar.update(d - tbar.n))
    L += _tuning_section(tr, data, cfg.workers)
    return L


def _broad_recording(path: Path, cfg: ReportConfig) -> Recording:
    """A BROAD trial as a recording: all of it, or ``cfg.broad_duration`` s from 2 s before the movement."""
    from oitrack import broad
    from oitrack.analysis.io import recording_from_scenario

    trial = broad.load_trial(path)
    if cfg.broad_duration is not None:
        first = int(np.argmax(trial.movement)) if trial.movement.any() else 0
        start = max(0, first - int(2.0 * trial.rate))
        trial = trial.slice(start, start + int(cfg.broad_duration * trial.rate))
    # The tracking case of the tests (test_accuracy.py): identifiable virtual
    # markers; the rig's rest-phase noise figures and default sensitivity errors.
    sc = broad.to_stream(trial, seed=cfg.seed, markers=broad.TRACKING_MARKERS)
    return recording_from_scenario(sc, path)


def _recording_mode(rec: Recording, cfg: ReportConfig, out: Path, progress_enabled: bool,
                    data: dict[str, Any]) -> list[str]:
    L = [f"Recording: `{rec.path}` ({len(rec.stream)} bytes, {rec.n_cameras} cameras).", ""]
    res = rec.resolver()
    bar = _Progress(len(cfg.filters), progress_enabled)
    try:
        if res is not None:
            rr = ex.rail_run(rec, cfg.filters, progress=bar)
            runs = rr.runs
            L += _rail_section(rr, out, "Rail evaluation", data)
        else:
            runs = {}
            for f in cfg.filters:
                bar(f"replay {f}")
                runs[f] = ex.run_filter(rec, f, record_health=f in ex.HEALTH_FILTERS,
                                        record_covariance=rec.truth is not None)
    finally:
        bar.close()
    for f, r in runs.items():
        write_tum(out / f"{f}.tum", r.poses, comment=f"oitrack report: {f} replay of {rec.path}")
    if rec.truth is not None:
        write_tum(out / "truth.tum", rec.truth, comment="ground truth")
        if res is None:  # (the rail section has this table)
            rows = [ex.evaluate_run("recording", r, rec.truth) for r in runs.values()]
            data["compare"] = [_row_dict(r) for r in rows]
            L += ["## Against the ground truth", "", _compare_table(rows), ""]
        L += ["Position error of each estimate against the truth:", ""]
        errs = {}
        ts = {}
        for f, r in runs.items():
            a = metrics.associate(r.poses, rec.truth)
            errs[f] = np.linalg.norm(a.p_est - a.p_ref, axis=1) * 1e3
            ts[f] = a.t
        figures.error_plot(ts, errs, out / "errors.png")
        L += ["![errors](errors.png)", ""]
    if res is None:  # (the rail section has it)
        L += _health_section({n: r.traj for n, r in runs.items()}, out, data)
    if rec.live is not None:
        live = rec.live
        L += ["## The live track", ""]
        rows2 = []
        ref = runs.get("riekf")
        if ref is not None:
            a = metrics.associate(live, ref.poses)
            dp, dr = metrics.pose_errors(a)
            rows2.append(["live vs. offline RIEKF replay", len(live),
                          float(np.max(np.linalg.norm(dp, axis=1)) * 1e3) if len(dp) else float("nan"),
                          float(np.degrees(np.max(np.linalg.norm(dr, axis=1)))) if len(dr) else float("nan")])
        if rec.truth is not None:
            t_min = float(live.t[0]) + ex.WARMUP_S
            live_rmse = metrics.pose_rmse(live, rec.truth, t_min=t_min)
            on = np.asarray(live.t) >= t_min
            lag = metrics.delay(np.asarray(live.t)[on], np.asarray(live.p)[on], rec.truth.t, rec.truth.p)
            L += [f"Live track against the truth (from {ex.WARMUP_S:g} s after its first pose): position RMSE "
                  f"{live_rmse.position * 1e3:.3g} mm, orientation RMSE {live_rmse.orientation_deg:.3g}°, "
                  f"delay {lag * 1e3:.3g} ms.",
                  ""]
        if rows2:
            L += [_table(["comparison", "poses", "max. Δp (mm)", "max. Δθ (°)"], rows2), ""]
    L += ["The replayed trajectories are in `<estimator>.tum` beside this report "
          "(`evo_ape tum truth.tum riekf.tum`).", ""]
    return L


def run_report(
    outdir: str | Path,
    *,
    quick: bool = False,
    recording: str | Path | None = None,
    live_tum: str | Path | None = None,
    workers: int = 2,
    progress: bool = True,
    command: str | None = None,
) -> Path:
    """Run the experiments (or evaluate ``recording``) and write ``outdir/report.md``; returns its path."""
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    cfg = ReportConfig.make(quick)
    cfg.workers = workers
    from oitrack import __version__

    started = _dt.datetime.now()
    data: dict[str, Any] = {}
    head = ["# oitrack report", "",
            f"oitrack {__version__}, {started:%Y-%m-%d %H:%M}, Python {platform.python_version()}"
            + (f", `{command}`" if command else "") + ".", "",
            "Reproduces the comparison of Claasen, Martin & Picard (2011): a right-invariant EKF on the raw "
            "marker images of a stereo IR camera pair and a 250 Hz IMU against optical tracking (triangulation + "
            "absolute orientation) at the 25 Hz camera rate." + (" **Quick run**: every experiment shortened."
                                                                 if quick else ""), ""]
    if recording is not None:
        rec = load_recording(recording, live_tum)
        body = _recording_mode(rec, cfg, out, progress, data)
    else:
        body = _simulated(cfg, out, progress, data)
    elapsed = (_dt.datetime.now() - started).total_seconds()
    tail = ["---", f"Generated in {elapsed:.1f} s."]
    path = out / "report.md"
    path.write_text("\n".join(head + body + tail) + "\n", encoding="utf-8")
    data.update(quick=quick, recording=str(recording) if recording else None, seconds=elapsed)
    (out / "report.json").write_text(json.dumps(_jsonable(data), indent=1, allow_nan=True) + "\n", encoding="utf-8")
    return path
