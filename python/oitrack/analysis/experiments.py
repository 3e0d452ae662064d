"""The experiments of the report: bandwidth, occlusion, estimator comparison, tuning.

Every experiment simulates its scenarios with :mod:`oitrack.sim` and runs the
stream through the tracker with :func:`oitrack.replay` — the same code
path as ``oitrack-rt`` — for the estimators the paper compares:

- ``riekf``: the paper's direct right-invariant EKF;
- ``optical``: optical tracking alone (triangulation + Umeyama, held at the
  camera rate), the paper's comparison;
- ``mekf``: a multiplicative EKF on the same marker images;
- ``indirect``: an EKF fed triangulated 3-D markers (the "indirect" approach
  the paper argues against).

Experiments:

- :func:`bandwidth`: amplitude ratio and phase delay of the estimate against
  a sinusoidal motion, frequency by frequency (a sinusoid at the known
  frequency fitted by least squares to estimate and truth);
- :func:`occlusion`: error growth while markers are hidden (all of them, or
  all but one marker in one camera) and the recovery afterwards;
- :func:`compare`: RIEKF, MEKF, indirect EKF and optical tracking on the rail,
  hand-held and BROAD cases (position/orientation RMSE, delay, NEES, compute
  time per IMU sample);
- :func:`rail_run`: the paper's rail experiment (resolver comparison, Fig. 2/3);
- :func:`tune`: a sweep of the rig's noise figures over recordings in parallel
  processes, reporting the best settings.
"""
from __future__ import annotations

import concurrent.futures as cf
import copy
import multiprocessing
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from oitrack.analysis import metrics
from oitrack.analysis.io import Poses, Recording, Truth, recording_from_scenario
from oitrack.analysis.rail import RailEvaluation, evaluate_rail

__all__ = [
    "FILTERS",
    "Run",
    "SineFit",
    "fit_sinusoid",
    "BandwidthResult",
    "bandwidth",
    "OcclusionTrace",
    "OcclusionCase",
    "occlusion",
    "CompareRow",
    "evaluate_run",
    "compare",
    "RailRun",
    "rail_run",
    "TuneResult",
    "tune",
    "run_filter",
    "simulate",
]

Array = NDArray[np.float64]

FILTERS: tuple[str, ...] = ("riekf", "mekf", "indirect", "optical")
NOISE_KEYS: dict[str, tuple[str, str]] = {
    # tuning key → (rig section, key) of rig-file.md
    "accel_noise": ("imu", "accel_noise"),
    "gyro_noise": ("imu", "gyro_noise"),
    "accel_bias_walk": ("imu", "accel_bias_walk"),
    "gyro_bias_walk": ("imu", "gyro_bias_walk"),
    "pixel_noise": ("camera", "pixel_noise"),
}

Progress = Callable[[str], None]


def _noop(_: str) -> None:
    pass


# --------------------------------------------------------------------------- running


def simulate(kind: str, **fields: Any) -> Recording:
    """Simulate a scenario with :func:`oitrack.sim.simulate` and wrap it as a :class:`Recording`.

    ``fields`` are :class:`oitrack.sim.ScenarioConfig` fields.
    """
    from oitrack import sim

    cfg = sim.ScenarioConfig(kind=kind, **fields)
    return recording_from_scenario(sim.simulate(cfg))


@dataclass
class Run:
    """One estimator over one recording."""

    filter: str
    traj: Any  # oitrack.offline.Trajectory
    seconds: float  # wall-clock time of the replay
    n_imu: int  # IMU frames in the stream

    @property
    def us_per_imu(self) -> float:
        """Compute time per IMU sample (decoding + tracking), µs."""
        return 1e6 * self.seconds / max(self.n_imu, 1)

    @property
    def poses(self) -> Poses:
        return Poses(self.traj.t, self.traj.p, self.traj.q, self.filter)


def _n_imu(traj: Any) -> int:
    stats = getattr(traj, "stats", None) or {}
    try:
        return int(stats["tracker"]["imu"])
    except (KeyError, TypeError):
        return len(traj.t)


def run_filter(rec: Recording, filter: str, rig: dict[str, Any] | None = None, **options: Any) -> Run:
    """Replay a recording through one estimator (``oitrack.replay``), timed."""
    from oitrack.offline import replay as _replay

    start = time.perf_counter()
    traj = _replay(rig if rig is not None else rec.rig, rec.stream, filter=filter, **options)
    seconds = time.perf_counter() - start
    return Run(filter, traj, seconds, _n_imu(traj))


# --------------------------------------------------------------------------- bandwidth


@dataclass
class SineFit:
    """x(t) ≈ amplitude·sin(ω t + phase) + c0 + c1 t."""

    amplitude: float
    phase: float  # rad
    residual_rms: float


def fit_sinusoid(t: ArrayLike, x: ArrayLike, freq: float) -> SineFit:
    """Least-squares sinusoid of known frequency (Hz) with an offset and a linear drift."""
    t = np.asarray(t, float)
    x = np.asarray(x, float)
    w = 2.0 * np.pi * freq
    tc = t - t.mean()
    A = np.column_stack([np.sin(w * t), np.cos(w * t), np.ones_like(t), tc])
    coef, *_ = np.linalg.lstsq(A, x, rcond=None)
    s, c = coef[0], coef[1]
    res = x - A @ coef
    return SineFit(float(np.hypot(s, c)), float(np.arctan2(c, s)), float(np.sqrt(np.mean(res**2))))


@dataclass
class BandwidthResult:
    """Frequency response of one estimator to sinusoidal translation."""

    filter: str
    freq: Array  # Hz
    amplitude: Array  # estimate / truth amplitude
    phase: Array  # rad, estimate − truth, wrapped to (−π, π] (see ``delay`` for the unwrapped lag)
    motion_amplitude: Array  # m

    @property
    def delay(self) -> Array:
        """Phase delay −Δφ/ω (s), positive when the estimate lags.

        The phase is only known modulo 2π; going up in frequency, each one is
        put on the branch closest to the previous frequency's delay (a delay
        that changes smoothly with frequency), starting from the wrapped value
        at the lowest frequency.
        """
        w = 2.0 * np.pi * self.freq
        order = np.argsort(self.freq)
        out = np.empty(len(w))
        prev = None
        for k in order:  # a handful of frequencies
            phi = -float(self.phase[k])  # lag, wrapped to [−π, π)
            if prev is not None:
                phi += 2.0 * np.pi * np.round((w[k] * prev - phi) / (2.0 * np.pi))
            out[k] = phi / w[k]
            prev = out[k]
        return out

    def bandwidth_3db(self) -> float:
        """Lowest swept frequency where the amplitude ratio is outside [1/√2, √2] (Hz; inf if none)."""
        out = np.flatnonzero((self.amplitude < 1 / np.sqrt(2)) | (self.amplitude > np.sqrt(2)))
        return float(self.freq[out[0]]) if len(out) else float("inf")


def sine_amplitude(freq: float, max_amplitude: float = 0.02, max_accel: float = 30.0) -> float:
    """Motion amplitude (m) at a frequency: ``max_amplitude``, or less so that the
    acceleration amplitude stays below ``max_accel`` (the IMU's ±10 g range)."""
    return float(min(max_amplitude, max_accel / (2.0 * np.pi * freq) ** 2))


def bandwidth(
    freqs: Sequence[float],
    filters: Sequence[str] = ("riekf", "optical"),
    *,
    cycles: float = 20.0,
    min_duration: float = 3.0,
    settle: float = 2.0,
    seed: int = 1,
    progress: Progress = _noop,
    sim_fields: dict[str, Any] | None = None,
) -> dict[str, BandwidthResult]:
    """Amplitude ratio and phase of each estimator against sinusoidal motion.

    For every frequency a sinusoid scenario is simulated (translation along
    camera x, amplitude :func:`sine_amplitude`), at rest for ``settle`` s and
    then ramped in over 1 s; ``cycles`` periods (at least ``min_duration``
    s) are fitted after the ramp. The estimate's and the truth's positions are
    projected on the motion axis and fitted at the known frequency.
    """
    out: dict[str, dict[str, list[float]]] = {f: {"a": [], "p": []} for f in filters}
    amps: list[float] = []
    for k, f in enumerate(freqs):
        amp = sine_amplitude(f)
        amps.append(amp)
        fit_len = max(cycles / f, min_duration)
        ramp = 1.0
        fields = dict(duration=settle + ramp + fit_len + 0.2, seed=seed + k)
        fields.update(sim_fields or {})
        from oitrack import sim

        motion = sim.SinusoidParams(frequency=f, amplitude=amp, axis=(1.0, 0.0, 0.0), rest_start=settle, ramp=ramp)
        rec = simulate("sinusoid", sinusoid=motion, **fields)
        tr = rec.truth
        assert tr is not None
        t_fit0 = tr.t[0] + settle + ramp + 0.1
        axis = np.array([1.0, 0.0, 0.0])
        sel_t = tr.t >= t_fit0
        ref = fit_sinusoid(tr.t[sel_t], tr.p[sel_t] @ axis, f)
        for name in filters:
            progress(f"bandwidth {f:g} Hz {name}")
            run = run_filter(rec, name)
            te = np.asarray(run.traj.t)
            sel = (te >= t_fit0) & (te <= tr.t[-1])
            est = fit_sinusoid(te[sel], np.asarray(run.traj.p)[sel] @ axis, f)
            out[name]["a"].append(est.amplitude / ref.amplitude)
            out[name]["p"].append(float(np.angle(np.exp(1j * (est.phase - ref.phase)))))
    fa = np.asarray(freqs, float)
    return {
        name: BandwidthResult(name, fa, np.asarray(v["a"]), np.asarray(v["p"]), np.asarray(amps))
        for name, v in out.items()
    }


# --------------------------------------------------------------------------- occlusion


@dataclass
class OcclusionTrace:
    """Position error of one estimator through an occlusion."""

    filter: str
    t: Array
    error: Array  # |p̂ − p|, m
    hidden: list[tuple[float, float]]  # device-time intervals with markers hidden
    before_rms: float  # m, over the second before the occlusion
    peak: float  # m, max error while hidden
    at_end: float  # m, error when the markers come back
    recovery: float  # s after the end until the error's 0.2 s RMS is back under max(1.5·before_rms, 1 mm)
    coasting_fraction: float  # of the poses while hidden flagged coasting or lost


@dataclass
class OcclusionCase:
    name: str
    description: str
    traces: dict[str, OcclusionTrace] = field(default_factory=dict)


def _occlusion_trace(name: str, run: Run, truth: Truth, t0: float, t1: float, window: float = 0.2) -> OcclusionTrace:
    a = metrics.associate(run.poses, truth)
    err = np.linalg.norm(a.p_est - a.p_ref, axis=1)
    t = a.t
    pre = (t >= t0 - 1.0) & (t < t0)
    during = (t >= t0) & (t < t1)
    before = float(np.sqrt(np.mean(err[pre] ** 2))) if pre.any() else float("nan")
    peak = float(err[during].max()) if during.any() else float("nan")
    i_end = int(np.searchsorted(t, t1))
    at_end = float(err[min(i_end, len(err) - 1)]) if len(err) else float("nan")
    # recovery: the first instant after the occlusion where the error's RMS over
    # the next `window` seconds is back under the threshold
    thr = max(1.5 * before, 1e-3) if np.isfinite(before) else 1e-3
    after = np.flatnonzero(t >= t1)
    recovery = float("nan")
    if len(after) > 1:
        dt = float(np.median(np.diff(t)))
        w = max(1, int(round(window / dt)))
        e2 = err[after] ** 2
        c = np.concatenate([[0.0], np.cumsum(e2)])
        n_win = len(e2) - w + 1
        if n_win > 0:
            rms = np.sqrt((c[w:] - c[:-w]) / w)
            ok = np.flatnonzero(rms <= thr)
            recovery = float(t[after[ok[0]]] - t1) if len(ok) else float("inf")
    flags = np.asarray(getattr(run.traj, "flags", np.zeros(len(run.traj.t))), dtype=np.int64)
    tt = np.asarray(run.traj.t)
    dur = (tt >= t0) & (tt < t1)
    mask = 0b1001  # FLAG_COASTING | FLAG_LOST
    coast = float(np.mean((flags[dur] & mask) != 0)) if dur.any() else float("nan")
    return OcclusionTrace(name, t, err, [(t0, t1)], before, peak, at_end, recovery, coast)


def occlusion(
    filters: Sequence[str] = ("riekf", "optical"),
    *,
    duration: float = 8.0,
    start: float = 4.0,
    length: float = 0.5,
    kind: str = "handheld",
    seed: int = 3,
    progress: Progress = _noop,
) -> list[OcclusionCase]:
    """Error growth while markers are hidden and recovery afterwards.

    Cases: every marker hidden in every camera; and all but marker 0 in camera
    0 hidden (one marker, one camera — the paper's direct filter still
    corrects with it, triangulation cannot). Times are seconds since the
    scenario start; the traces are in device time.
    """
    from oitrack import sim

    t0, t1 = start, start + length
    all_but_0 = 0xFFFFFFFF & ~1  # bit masks: every marker / camera but number 0
    cases = [
        ("all hidden", f"all markers hidden in both cameras for {length:g} s",
         [sim.Occlusion(t0, t1)]),
        ("one marker, one camera", f"only marker 0 in camera 0 visible for {length:g} s",
         [sim.Occlusion(t0, t1, markers=all_but_0), sim.Occlusion(t0, t1, markers=[0], cameras=all_but_0)]),
    ]
    out: list[OcclusionCase] = []
    for name, desc, occ in cases:
        rec = simulate(kind, duration=duration, seed=seed, occlusions=occ)
        tr = rec.truth
        assert tr is not None
        t_start = float(tr.t[0])
        case = OcclusionCase(name, desc)
        for f in filters:
            progress(f"occlusion '{name}' {f}")
            run = run_filter(rec, f)
            case.traces[f] = _occlusion_trace(f, run, tr, t_start + start, t_start + start + length)
        out.append(case)
    return out


# --------------------------------------------------------------------------- comparison


@dataclass
class CompareRow:
    case: str
    filter: str
    position_rmse: float  # m
    orientation_rmse: float  # rad
    delay: float  # s, of the position behind the truth
    nees: float  # average NEES / dof (1 = consistent)
    nees_dof: int
    us_per_imu: float
    poses: int
    init_time: float  # s from the first truth sample to the first pose


def _nees(run: Run, truth: Truth, t_min: float) -> tuple[float, int]:
    """Average NEES per degree of freedom of a run, eᵀ P⁻¹ e over the blocks the truth has.

    Uses the full covariance when the run recorded it (``record_covariance``),
    else its diagonal; the blocks the truth has (all 15 for a simulation;
    position and attitude for motion capture); the optical-only estimator is
    scored on its pose blocks (it estimates no biases).
    """
    tr = run.traj
    diag = np.asarray(getattr(tr, "cov_diag", np.empty((0, 15))), float)
    full = np.asarray(getattr(tr, "cov", np.empty((0, 15, 15))), float)
    n = len(tr.t)
    if n == 0 or diag.ndim != 2 or len(diag) != n:
        return float("nan"), 0
    err, idx = metrics.state_errors(tr, truth, filter=run.filter)
    keep = np.asarray(tr.t, float)[idx] >= t_min
    err = err[keep]
    if len(err) == 0:
        return float("nan"), 0
    # the blocks the truth has (finite on most rows); then the rows where they all are
    cols = np.flatnonzero(np.mean(np.isfinite(err), axis=0) > 0.5)
    if run.filter == "optical":
        cols = np.intersect1d(cols, np.r_[0:3, 6:9])
    if len(cols) == 0:
        return float("nan"), 0
    e = err[:, cols]
    d = diag[idx][keep][:, cols]
    ok = np.all(d > 0, axis=1) & np.all(np.isfinite(e), axis=1)
    if full.ndim == 3 and len(full) == n:
        P = full[idx][keep][:, cols][:, :, cols]
        ok &= np.all(np.isfinite(P), axis=(1, 2))
        if not ok.any():
            return float("nan"), len(cols)
        return float(np.mean(metrics.nees(e[ok], P[ok])) / len(cols)), len(cols)
    if not ok.any():
        return float("nan"), len(cols)
    return float(np.mean(metrics.nees(e[ok], d[ok])) / len(cols)), len(cols)


#: The warm-up left out of every accuracy figure (RMSE, delay, NEES): the
#: first second after the first pose, while the filter converges.
WARMUP_S = 1.0
# The estimators whose replays log their filter health (the Kalman filters:
# optical-only tracking has no innovations).
HEALTH_FILTERS: tuple[str, ...] = ("riekf", "mekf", "indirect")


def evaluate_run(case: str, run: Run, truth: Truth, *, settle: float = WARMUP_S) -> CompareRow:
    """Metrics of one run against the truth, skipping ``settle`` s after the first pose."""
    te = np.asarray(run.traj.t, float)
    if len(te) == 0:
        nan = float("nan")
        return CompareRow(case, run.filter, nan, nan, nan, nan, 0, run.us_per_imu, 0, nan)
    t_min = float(te[0]) + settle
    r = metrics.pose_rmse(run.poses, truth, t_min=t_min)
    a_t = te >= t_min
    lag = metrics.delay(te[a_t], np.asarray(run.traj.p)[a_t], truth.t, truth.p, max_lag=0.2)
    nees, dof = _nees(run, truth, t_min)
    return CompareRow(case, run.filter, r.position, r.orientation, lag, nees, dof, run.us_per_imu, len(te),
                      float(te[0] - truth.t[0]))


def compare(
    cases: dict[str, Recording],
    filters: Sequence[str] = FILTERS,
    *,
    progress: Progress = _noop,
) -> list[CompareRow]:
    """Every estimator on every case (recordings with a truth)."""
    rows: list[CompareRow] = []
    for case, rec in cases.items():
        if rec.truth is None:
            raise ValueError(f"case '{case}' has no ground truth to compare with")
        for f in filters:
            progress(f"compare {case} {f}")
            rows.append(evaluate_run(case, run_filter(rec, f, record_covariance=True), rec.truth))
    return rows


# --------------------------------------------------------------------------- rail


@dataclass
class RailRun:
    """The paper's rail experiment: runs, resolver comparison, truth metrics."""

    recording: Recording
    runs: dict[str, Run]
    evaluation: RailEvaluation
    rows: list[CompareRow]


def rail_run(
    rec: Recording,
    filters: Sequence[str] = ("riekf", "optical"),
    *,
    settle: float = WARMUP_S,
    progress: Progress = _noop,
) -> RailRun:
    """Replay a rail recording and compare every estimate with its RESOLVER frames.

    The rail line is fitted to the RIEKF positions (the paper's procedure);
    ``settle`` s after the RIEKF's first pose are left out.
    """
    runs: dict[str, Run] = {}
    for f in dict.fromkeys(("riekf", *filters)):
        progress(f"rail {f}")
        runs[f] = run_filter(rec, f, record_health=f in HEALTH_FILTERS, record_covariance=rec.truth is not None)
    res = rec.resolver()
    if res is None:
        raise ValueError("the recording has no RESOLVER frames: not a rail run")
    t_min = float(runs["riekf"].traj.t[0]) + settle if len(runs["riekf"].traj.t) else None
    ev = evaluate_rail({f: r.poses for f, r in runs.items()}, res[0], res[1], reference="riekf", t_min=t_min)
    rows = [evaluate_run("rail", r, rec.truth, settle=settle) for r in runs.values()] if rec.truth is not None else []
    return RailRun(rec, runs, ev, rows)


# --------------------------------------------------------------------------- tuning


@dataclass
class TuneResult:
    """Scores of noise settings over recordings (lower is better)."""

    settings: list[dict[str, float]]
    scores: Array  # (n_settings,) mean over recordings of RMSE relative to the baseline
    position_rmse: Array  # (n_settings, n_recordings), m
    orientation_rmse: Array  # (n_settings, n_recordings), rad
    nees: Array  # (n_settings, n_recordings), ANEES / dof
    recordings: list[str]
    baseline: dict[str, float]

    #: A setting must score this fraction below the baseline to replace it:
    #: a tie (or a difference within the runs' noise) keeps the rig's figures.
    min_gain: float = 0.01

    @property
    def baseline_index(self) -> int:
        """Index of the setting equal to the baseline, -1 if the sweep has none."""
        for i, s in enumerate(self.settings):
            if all(s.get(k) == v for k, v in self.baseline.items()):
                return i
        return -1

    @property
    def best_index(self) -> int:
        i = int(np.nanargmin(self.scores))
        b = self.baseline_index
        if b >= 0 and np.isfinite(self.scores[b]) and not self.scores[i] < self.scores[b] * (1.0 - self.min_gain):
            return b
        return i

    @property
    def best(self) -> dict[str, float]:
        return self.settings[self.best_index]

    @property
    def beats_baseline(self) -> bool:
        return self.best_index != self.baseline_index


def _with_noise(rig: dict[str, Any], setting: dict[str, float]) -> dict[str, Any]:
    rig = copy.deepcopy(rig)
    for key, value in setting.items():
        sec, k = NOISE_KEYS[key]
        rig.setdefault(sec, {})[k] = float(value)
    return rig


def _tune_job(job: tuple[int, int, dict[str, Any], bytes, Truth, str]) -> tuple[int, int, float, float, float]:
    """Worker: one setting on one recording (module level so that it pickles)."""
    i, j, rig, stream, truth, filter = job
    rec = Recording(None, stream, rig, truth)
    run = run_filter(rec, filter)
    row = evaluate_run("tune", run, truth)
    return i, j, row.position_rmse, row.orientation_rmse, row.nees


def sweep_settings(baseline: dict[str, float], keys: Sequence[str], factors: Sequence[float]) -> list[dict[str, float]]:
    """One-at-a-time sweep: the baseline, then each key scaled by each factor ≠ 1."""
    out = [dict(baseline)]
    for k in keys:
        for f in factors:
            if f == 1.0:
                continue
            s = dict(baseline)
            s[k] = baseline[k] * f
            out.append(s)
    return out


def tune(
    recordings: dict[str, Recording],
    *,
    keys: Sequence[str] = ("pixel_noise", "accel_bias_walk", "gyro_bias_walk"),
    factors: Sequence[float] = (0.25, 0.5, 1.0, 2.0, 4.0),
    settings: list[dict[str, float]] | None = None,
    filter: str = "riekf",
    workers: int = 2,
    progress: Callable[[int, int], None] | None = None,
) -> TuneResult:
    """Sweep the rig's noise figures over recordings (with truth) in ``workers`` processes.

    The baseline is the first recording's rig. Each setting is scored by the
    mean over recordings of (position RMSE / baseline's + orientation RMSE /
    baseline's) / 2. ``settings`` overrides the one-at-a-time sweep of
    ``keys`` × ``factors``; ``progress(done, total)`` is called as jobs finish.
    """
    names = list(recordings)
    if not names:
        raise ValueError("tuning needs at least one recording")
    first = recordings[names[0]].rig
    baseline = {k: float(first[NOISE_KEYS[k][0]][NOISE_KEYS[k][1]]) for k in NOISE_KEYS}
    if settings is None:
        settings = sweep_settings(baseline, keys, factors)
    jobs = []
    for i, s in enumerate(settings):
        for j, n in enumerate(names):
            rec = recordings[n]
            if rec.truth is None:
                raise ValueError(f"recording '{n}' has no ground truth to tune against")
            jobs.append((i, j, _with_noise(rec.rig, s), rec.stream, rec.truth, filter))
    shape = (len(settings), len(names))
    pos, ori, nees = np.full(shape, np.nan), np.full(shape, np.nan), np.full(shape, np.nan)
    done = 0
    if workers <= 1:
        results: Iterable[tuple[int, int, float, float, float]] = map(_tune_job, jobs)
        for i, j, p, o, e in results:
            pos[i, j], ori[i, j], nees[i, j] = p, o, e
            done += 1
            if progress:
                progress(done, len(jobs))
    else:
        ctx = multiprocessing.get_context("spawn")
        with cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as ex:
            futures = [ex.submit(_tune_job, job) for job in jobs]
            for fut in cf.as_completed(futures):
                i, j, p, o, e = fut.result()
                pos[i, j], ori[i, j], nees[i, j] = p, o, e
                done += 1
                if progress:
                    progress(done, len(jobs))
    base_idx = next((i for i, s in enumerate(settings) if s == baseline), 0)
    rel = 0.5 * (pos / pos[base_idx] + ori / ori[base_idx])
    scores = np.nanmean(np.where(np.isfinite(rel), rel, np.inf), axis=1)
    return TuneResult(settings, scores, pos, ori, nees, names, baseline)


def save_recording(rec: Recording, directory: str | Path) -> Path:
    """Write a recording directory (stream.bin, rig.json, truth.npz) for later reports."""
    import json

    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    (d / "stream.bin").write_bytes(rec.stream)
    (d / "rig.json").write_text(json.dumps(rec.rig, indent=2))
    if rec.truth is not None:
        tr = rec.truth
        arrays = {k: v for k in ("t", "p", "q", "v", "accel_bias", "gyro_bias", "resolver_t", "resolver_um")
                  if (v := getattr(tr, k)) is not None}
        np.savez(d / "truth.npz", **arrays)
    return d
