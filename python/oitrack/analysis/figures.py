"""Figures of the report (matplotlib, Agg backend, PNG).

- :func:`fig2`: the paper's Fig. 2 — Y position of RIEKF, optical tracking and
  resolver over the run (top), accelerometer (middle) and gyroscope (bottom)
  bias estimates of the RIEKF;
- :func:`fig3`: the paper's Fig. 3 — a 0.2 s detail of Y where the RIEKF
  follows a motion at once and optical tracking late (constant offsets
  compensated, as the paper's caption says);
- :func:`bandwidth_plot`: amplitude ratio and phase delay against frequency;
- :func:`occlusion_plot`: position error while markers are hidden;
- :func:`health_plot`: the filter's health — batch NIS per camera frame in
  its χ² band, the innovations in their ±2σ envelope, and the whitened
  innovations against N(0, 1).

Each function writes one PNG and returns its path. The pyplot state machine
is not used (figures are created from :class:`matplotlib.figure.Figure`), so
nothing leaks between calls or threads.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from oitrack._extras import require

matplotlib = require("matplotlib", "report", "oitrack.analysis.figures (the report's figures)")
matplotlib.use("Agg")

import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from numpy.typing import ArrayLike, NDArray  # noqa: E402

from oitrack.analysis.rail import RailEvaluation  # noqa: E402

__all__ = ["BiasTrace", "fig2", "fig2_figure", "fig3", "pick_detail_window", "bandwidth_plot", "occlusion_plot",
           "error_plot", "error_figure", "health_plot", "health_figure"]

Array = NDArray[np.float64]

# one colour per estimator, everywhere in the report
COLORS: dict[str, str] = {
    "riekf": "tab:blue",
    "optical": "tab:orange",
    "mekf": "tab:green",
    "indirect": "tab:purple",
    "resolver": "black",
    "truth": "black",
}
LABELS: dict[str, str] = {
    "riekf": "direct RIEKF",
    "optical": "optical tracking",
    "mekf": "MEKF",
    "indirect": "indirect EKF",
    "resolver": "resolver",
    "truth": "truth",
}


def _label(name: str) -> str:
    return LABELS.get(name, name)


def _color(name: str) -> str | None:
    return COLORS.get(name)


def _save(fig: Figure, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, format="png")
    return path


@dataclass
class BiasTrace:
    """Bias estimates of one run (body frame): accel m/s², gyro rad/s, optional truth."""

    t: Array
    accel: Array
    gyro: Array
    accel_truth: Array | None = None
    gyro_truth: Array | None = None
    t_truth: Array | None = None


def _y_resolver(ev: RailEvaluation, t: Array) -> Array:
    return ev.resolver_points(t)[1][:, 1]


def fig2(
    ev: RailEvaluation, biases: BiasTrace, path: str | Path, *, names: Sequence[str] = ("riekf", "optical")
) -> Path:
    """The paper's Fig. 2: Y (mm) of the estimates and the resolver; RIEKF bias estimates."""
    return _save(fig2_figure(ev, biases, names=names), path)


def fig2_figure(ev: RailEvaluation, biases: BiasTrace, *, names: Sequence[str] = ("riekf", "optical")) -> Figure:
    """The figure :func:`fig2` writes. The RIEKF is drawn last, above optical
    tracking (which it would otherwise hide under); the biases are in the body frame."""
    fig = Figure(figsize=(8.0, 7.5), layout="constrained")
    ax_y, ax_a, ax_g = fig.subplots(3, 1, sharex=True)
    for name in names:
        if name not in ev.results:
            continue
        r = ev.results[name]
        top = name == "riekf"
        ax_y.plot(r.t, r.p[:, 1] * 1e3, color=_color(name), lw=0.8 if top else 1.6, alpha=1.0 if top else 0.6,
                  zorder=3 if top else 2, label=_label(name))
    tr = ev.resolver_t
    ax_y.plot(tr, _y_resolver(ev, tr) * 1e3, color="black", lw=0.8, ls="--", label="resolver", zorder=4)
    ax_y.set_ylabel("Y (mm)")
    ax_y.legend(loc="upper right", fontsize=8)
    axes = ("X", "Y", "Z")
    cols = ("tab:red", "tab:green", "tab:blue")
    for k in range(3):
        ax_a.plot(biases.t, biases.accel[:, k], color=cols[k], lw=0.9, label=f"accel {axes[k]}")
        ax_g.plot(biases.t, np.degrees(biases.gyro[:, k]), color=cols[k], lw=0.9, label=f"gyro {axes[k]}")
        tt = biases.t_truth if biases.t_truth is not None else biases.t
        if biases.accel_truth is not None:
            ax_a.plot(tt, biases.accel_truth[:, k], color=cols[k], lw=0.7, ls=":")
        if biases.gyro_truth is not None:
            ax_g.plot(tt, np.degrees(biases.gyro_truth[:, k]), color=cols[k], lw=0.7, ls=":")
    ax_a.set_ylabel("accelerometer bias,\nbody frame (m/s²)")
    ax_g.set_ylabel("gyroscope bias,\nbody frame (°/s)")
    ax_g.set_xlabel("t (s)")
    ax_a.legend(loc="upper right", fontsize=8, ncols=3)
    ax_g.legend(loc="upper right", fontsize=8, ncols=3)
    if biases.accel_truth is not None or biases.gyro_truth is not None:
        ax_a.set_title("dotted: true biases", fontsize=8, loc="left")
    return fig


def _moving_mean(x: Array, w: int) -> Array:
    c = np.concatenate([[0.0], np.cumsum(x)])
    return (c[w:] - c[:-w]) / w


def pick_detail_window(ev: RailEvaluation, *, width: float = 0.2, fast: str = "riekf", slow: str = "optical",
                       lead: float = 0.03) -> float:
    """Start of a ``width``-second window for the paper's Fig. 3: a motion onset.

    The carriage's stroke starts are found from the resolver (speed rising
    above 2 % of its maximum after a rest); the one covering the most distance
    in the window is chosen and the window starts ``lead`` s before it — the
    RIEKF follows such a start at once, optical tracking late. Without a
    stroke start inside the estimates' span: the window where the ``slow``
    estimate's rail error exceeds the ``fast`` one's the most.
    """
    rf = ev.results[fast]
    t_lo, t_hi = (float(rf.t[0]), float(rf.t[-1]) - width) if len(rf.t) else (0.0, 0.0)
    rt, rm = ev.resolver_t, ev.resolver_m
    if len(rt) > 4:
        v = np.abs(np.gradient(rm, rt))
        moving = v > 0.02 * v.max() if v.max() > 0 else np.zeros(len(v), dtype=bool)
        starts = np.flatnonzero(moving[1:] & ~moving[:-1]) + 1
        t_on = rt[starts]
        ok = (t_on - lead >= t_lo) & (t_on - lead <= t_hi)
        if ok.any():
            t_on = t_on[ok]
            covered = np.abs(np.interp(t_on + width - lead, rt, rm) - np.interp(t_on, rt, rm))
            return float(t_on[int(np.argmax(covered))] - lead)
    if slow not in ev.results or len(rf.t) < 4:
        return t_lo
    rs = ev.results[slow]
    t = rf.t
    es = np.interp(t, rs.t, rs.error) if len(rs.t) else np.zeros_like(t)
    score = es**2 - rf.error**2
    dt = float(np.median(np.diff(t)))
    w = max(2, min(len(t) - 1, int(round(width / dt))))
    return float(t[int(np.argmax(_moving_mean(score, w)))])


def fig3(
    ev: RailEvaluation,
    path: str | Path,
    *,
    t0: float | None = None,
    width: float = 0.2,
    names: Sequence[str] = ("riekf", "optical"),
) -> Path:
    """The paper's Fig. 3: a ``width``-second detail of Y (mm).

    Each estimate's constant offset to the resolver is removed (the paper
    compensates the RIEKF–optical offset); ``t0`` defaults to
    :func:`pick_detail_window`.
    """
    if t0 is None:
        t0 = pick_detail_window(ev, width=width)
    t1 = t0 + width
    fig = Figure(figsize=(6.5, 4.2), layout="constrained")
    ax = fig.subplots()
    tr = np.linspace(t0, t1, 400)
    ax.plot(tr, _y_resolver(ev, tr) * 1e3, color="0.55", lw=2.4, label="resolver", zorder=1)
    for name in names:
        if name not in ev.results or len(ev.results[name].t) == 0:
            continue
        r = ev.results[name]
        sel = (r.t >= t0) & (r.t <= t1)
        # Y of the estimate less its constant offset to the resolver over the run
        y_off = float(np.mean(r.p[:, 1] - _y_resolver(ev, r.t)))
        y = (r.p[sel, 1] - y_off) * 1e3
        style: dict[str, Any] = {"drawstyle": "steps-post"} if name == "optical" else {}
        ax.plot(r.t[sel], y, color=_color(name), lw=1.2, label=_label(name), **style)
    ax.set_xlim(t0, t1)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("Y (mm)")
    ax.set_title("detail (constant offsets compensated)", fontsize=9)
    ax.legend(fontsize=8)
    return _save(fig, path)


def bandwidth_plot(results: Mapping[str, Any], path: str | Path, *, camera_rate: float | None = None) -> Path:
    """Amplitude ratio and phase delay against frequency, one line per estimator.

    ``results[name]`` has arrays ``freq`` (Hz), ``amplitude`` (ratio) and
    ``delay`` (s), e.g. :class:`oitrack.analysis.experiments.BandwidthResult`.
    ``camera_rate``: marks the camera's Nyquist frequency.
    """
    fig = Figure(figsize=(7.0, 6.0), layout="constrained")
    ax_a, ax_d = fig.subplots(2, 1, sharex=True)
    for name, r in results.items():
        f = np.asarray(r.freq, float)
        ax_a.semilogx(f, np.asarray(r.amplitude, float), "o-", ms=3, color=_color(name), label=_label(name))
        ax_d.semilogx(f, np.asarray(r.delay, float) * 1e3, "o-", ms=3, color=_color(name), label=_label(name))
    if camera_rate:
        for ax in (ax_a, ax_d):
            ax.axvline(camera_rate / 2, color="grey", lw=0.8, ls="--")
        ax_a.text(camera_rate / 2, 0.02, " camera Nyquist", transform=ax_a.get_xaxis_transform(), fontsize=7,
                  color="grey")
    ax_a.axhline(1.0, color="grey", lw=0.6)
    ax_a.axhline(1 / np.sqrt(2), color="grey", lw=0.6, ls=":")
    ax_d.axhline(0.0, color="grey", lw=0.6)
    ax_a.set_ylabel("amplitude ratio")
    ax_d.set_ylabel("phase delay (ms)")
    ax_d.set_xlabel("frequency (Hz)")
    ax_a.legend(fontsize=8)
    ax_a.set_title("sinusoidal motion: estimate / truth", fontsize=9)
    return _save(fig, path)


def occlusion_plot(cases: Mapping[str, Mapping[str, Any]], path: str | Path) -> Path:
    """Position error (mm) against time, one panel per occlusion case.

    ``cases[case][name]`` has ``t``, ``error`` (m) and ``hidden`` ((start, end)
    intervals), e.g. :class:`oitrack.analysis.experiments.OcclusionTrace`.
    """
    n = max(1, len(cases))
    fig = Figure(figsize=(8.0, 2.6 * n), layout="constrained")
    axes = np.atleast_1d(fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0])
    for ax, (case, traces) in zip(axes, cases.items()):
        shaded = False
        for name, tr in traces.items():
            err_mm = np.maximum(np.asarray(tr.error, float), 1e-6) * 1e3
            ax.semilogy(tr.t, err_mm, color=_color(name), lw=0.9, label=_label(name))
            if not shaded:
                for a, b in tr.hidden:
                    ax.axvspan(a, b, color="grey", alpha=0.25, lw=0)
                shaded = True
        ax.set_ylabel("|p̂ − p| (mm)")
        ax.set_title(case, fontsize=9, loc="left")
        ax.legend(fontsize=8, loc="upper right")
    axes[-1].set_xlabel("t (s)")
    return _save(fig, path)


def error_plot(
    t: ArrayLike | Mapping[str, ArrayLike],
    errors: Mapping[str, ArrayLike],
    path: str | Path,
    *,
    ylabel: str = "|p̂ − p| (mm)",
) -> Path:
    """Error norms (already in display units) against time: one panel per
    estimator, on shared axes (one plot would hide the close ones under each other).

    ``t``: common time stamps, or one array per estimator (same keys as ``errors``).
    """
    return _save(error_figure(t, errors, ylabel=ylabel), path)


def error_figure(
    t: ArrayLike | Mapping[str, ArrayLike],
    errors: Mapping[str, ArrayLike],
    *,
    ylabel: str = "|p̂ − p| (mm)",
) -> Figure:
    """The figure :func:`error_plot` writes; each panel is titled with its estimator."""
    n = max(len(errors), 1)
    fig = Figure(figsize=(8.0, 1.2 + 1.4 * n), layout="constrained")
    axs = np.atleast_1d(fig.subplots(n, 1, sharex=True, sharey=True, squeeze=False)[:, 0])
    for ax, (name, e) in zip(axs, errors.items()):
        tt = t[name] if isinstance(t, Mapping) else t
        ax.plot(tt, np.asarray(e, float), color=_color(name), lw=0.8)
        ax.set_title(_label(name), fontsize=8, loc="left")
        ax.set_ylabel(ylabel, fontsize=8)
    axs[-1].set_xlabel("t (s)")
    return fig


def health_plot(health: Any, path: str | Path, *, t_min: float | None = None, alpha: float = 0.05) -> Path:
    """The filter-health figure of a replay's ``Trajectory.health`` (see :func:`health_figure`)."""
    return _save(health_figure(health, t_min=t_min, alpha=alpha), path)


def health_figure(health: Any, *, t_min: float | None = None, alpha: float = 0.05) -> Figure:
    """Top: batch NIS per camera frame with its two-sided 1 − alpha χ²(dof) band and the
    tracker's own test threshold; middle: the innovations ν (px) of the kept pairs with
    ±2√S; bottom: histogram of the whitened innovations L⁻¹ν against N(0, 1)."""
    from scipy import stats

    from oitrack.analysis.metrics import health_rows, whitened_innovations

    t = np.asarray(health.t, float)
    keep, pk = health_rows(health, t_min)
    nis, dof = np.asarray(health.nis, float), np.asarray(health.dof, float)
    has = keep & np.isfinite(nis) & (dof > 0)
    fig = Figure(figsize=(8.0, 7.5), layout="constrained")
    ax0, ax1, ax2 = fig.subplots(3, 1)
    if has.any():
        th, d = t[has], dof[has]
        ax0.plot(th, nis[has], ".", ms=2, color="tab:blue", label="batch NIS")
        ax0.fill_between(th, stats.chi2.ppf(alpha / 2, d), stats.chi2.ppf(1 - alpha / 2, d), step="mid",
                         color="tab:green", alpha=0.25, lw=0, label=f"χ²(dof) {100 * (1 - alpha):.0f} %")
        ax0.step(th, np.asarray(health.nis_threshold, float)[has], where="mid", color="tab:red", lw=0.7,
                 label="the tracker's test")
        ax0.set_yscale("log")
        ax0.legend(fontsize=8, loc="upper right")
    ax0.set_ylabel("NIS")
    ax0.set_title("batch NIS per camera frame (tracking corrections)", fontsize=9, loc="left")
    frame_of = np.asarray(health.innovation_frame, int)
    nu = np.asarray(health.innovation, float)[pk]
    S = np.asarray(health.innovation_cov, float)[pk]
    tp = t[frame_of[pk]]
    for k, (axis, color) in enumerate((("x", "tab:blue"), ("y", "tab:orange"))):
        if len(nu):
            ax1.plot(tp, nu[:, k], ".", ms=1.5, color=color, label=f"ν_{axis}")
            order = np.argsort(tp, kind="stable")
            ax1.plot(tp[order], 2 * np.sqrt(np.maximum(S[order, k, k], 0)), lw=0.5, color=color, alpha=0.6)
            ax1.plot(tp[order], -2 * np.sqrt(np.maximum(S[order, k, k], 0)), lw=0.5, color=color, alpha=0.6)
    if len(nu):
        ax1.legend(fontsize=8, loc="upper right", markerscale=4)
    ax1.set_ylabel("innovation (px)")
    ax1.set_xlabel("t (s)")
    ax1.set_title("innovations of the kept pairs, with ±2√S", fontsize=9, loc="left")
    w = whitened_innovations(nu, S) if len(nu) else np.zeros((0, 2))
    w = w[np.all(np.isfinite(w), axis=1)]
    if len(w):
        bins = np.linspace(-5, 5, 51)
        for k, (axis, color) in enumerate((("x", "tab:blue"), ("y", "tab:orange"))):
            ax2.hist(np.clip(w[:, k], -5, 5), bins=bins, density=True, histtype="step", color=color,
                     label=f"(L⁻¹ν)_{axis}, σ = {w[:, k].std():.2f}")
        xs = np.linspace(-5, 5, 201)
        ax2.plot(xs, stats.norm.pdf(xs), color="black", lw=0.8, label="N(0, 1)")
        ax2.legend(fontsize=8, loc="upper right")
    ax2.set_xlabel("whitened innovation")
    ax2.set_title("whitened innovations (consistent: N(0, 1))", fontsize=9, loc="left")
    return fig
