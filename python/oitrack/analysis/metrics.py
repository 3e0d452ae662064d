"""Error metrics of an estimated trajectory against ground truth.

All functions are vectorised over samples. Trajectories are anything with
``t`` (n,), ``p`` (n, 3) and ``q`` (n, 4, scalar last); see
:mod:`oitrack.analysis.io`.

- :func:`associate` puts the estimate onto the truth's time stamps (linear
  interpolation of position, slerp of orientation) — the estimate is never
  extrapolated;
- :func:`pose_errors`, :func:`position_rmse`, :func:`orientation_rmse`;
- :func:`delay`: how far an estimate lags behind the truth, from the peak of
  their cross-correlation refined to a fraction of a sample by a parabola;
- :func:`nees` / :func:`nis` and :func:`consistency` (χ² bounds);
- :func:`state_errors`: the 15-dim error δe = [e_p, e_v, δ, e_a, e_ω] of an
  estimate against a full simulated truth, in the estimator's own error
  definition (the paper's right-invariant one, §III-B, for the RIEKF), for NEES;
- :func:`bias_summary`: final value, spread and settling time of bias estimates.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation, Slerp

from oitrack.analysis.io import PoseLike, normalize_quat, to_scipy_rotation

__all__ = [
    "Association",
    "PoseRmse",
    "Consistency",
    "BiasSummary",
    "interpolate_positions",
    "interpolate_rotations",
    "associate",
    "pose_errors",
    "position_rmse",
    "orientation_rmse",
    "pose_rmse",
    "delay",
    "nees",
    "nis",
    "consistency",
    "HealthSummary",
    "whitened_innovations",
    "health_rows",
    "health_summary",
    "state_errors",
    "bias_summary",
]

Array = NDArray[np.float64]


# --------------------------------------------------------------------------- association


def _increasing(t: ArrayLike, *values: ArrayLike) -> NDArray[np.intp]:
    """Indices of a strictly increasing subsequence of finite samples.

    Drops repeated or backward time stamps and the rows where ``t`` or any of
    ``values`` (arrays with one row per sample) is not finite — e.g. the NaN
    rows of a motion-capture truth where the markers were lost.
    """
    t = np.asarray(t, dtype=float)
    ok = np.isfinite(t)
    for v in values:
        a = np.asarray(v, dtype=float).reshape(len(t), -1)
        ok &= np.all(np.isfinite(a), axis=1)
    idx = np.flatnonzero(ok)
    tt = t[idx]
    keep = np.ones(len(tt), dtype=bool)
    if len(tt) > 1:
        keep[1:] = tt[1:] > np.maximum.accumulate(tt)[:-1]
    return idx[keep]


def _valid_queries(t: Array, tq: Array, max_gap: float | None) -> NDArray[np.bool_]:
    """Queries inside [t0, t_end], and (with max_gap) not inside a gap wider than max_gap."""
    ok = (tq >= t[0]) & (tq <= t[-1]) if len(t) else np.zeros(len(tq), dtype=bool)
    if max_gap is not None and len(t) > 1:
        i = np.clip(np.searchsorted(t, tq, side="right"), 1, len(t) - 1)
        ok &= (t[i] - t[i - 1]) <= max_gap
    return ok


def interpolate_positions(t: ArrayLike, x: ArrayLike, tq: ArrayLike) -> Array:
    """Linear interpolation of (n, d) samples at the query times (no extrapolation check)."""
    t, tq = np.asarray(t, float), np.asarray(tq, float)
    x = np.asarray(x, float)
    x2 = x.reshape(len(t), -1)
    out = np.empty((len(tq), x2.shape[1]))
    for j in range(x2.shape[1]):  # loop over the 3 axes, not over samples
        out[:, j] = np.interp(tq, t, x2[:, j])
    return out.reshape((len(tq),) + x.shape[1:])


def interpolate_rotations(t: ArrayLike, q: ArrayLike, tq: ArrayLike) -> Rotation:
    """Slerp of scalar-last quaternions at query times inside [t0, t_end]."""
    t, tq = np.asarray(t, float), np.asarray(tq, float)
    if len(t) == 1:
        return to_scipy_rotation(np.repeat(np.asarray(q, float).reshape(1, 4), len(tq), axis=0))
    return Slerp(t, to_scipy_rotation(q))(np.clip(tq, t[0], t[-1]))


@dataclass
class Association:
    """Estimate and truth at the same instants (the truth's time stamps)."""

    t: Array
    p_est: Array
    q_est: Array
    p_ref: Array
    q_ref: Array
    index: NDArray[np.intp]  # indices of these instants in the truth

    def __len__(self) -> int:
        return len(self.t)


def associate(
    est: PoseLike,
    truth: PoseLike,
    *,
    t_min: float | None = None,
    t_max: float | None = None,
    max_gap: float | None = None,
) -> Association:
    """Interpolate the estimate onto the truth's time stamps inside the estimate's span.

    ``t_min``/``t_max`` restrict the instants (e.g. to skip convergence);
    ``max_gap`` (s) drops instants that fall in a hole of the estimate longer
    than that (a tracker that was not running).
    """
    ie, ir = _increasing(est.t, est.p, est.q), _increasing(truth.t, truth.p, truth.q)
    te, tr = np.asarray(est.t, float)[ie], np.asarray(truth.t, float)[ir]
    ok = _valid_queries(te, tr, max_gap)
    if t_min is not None:
        ok &= tr >= t_min
    if t_max is not None:
        ok &= tr <= t_max
    tq = tr[ok]
    pe = np.asarray(est.p, float)[ie]
    qe = np.asarray(est.q, float)[ie]
    if len(tq) == 0:
        z3, z4 = np.empty((0, 3)), np.empty((0, 4))
        return Association(tq, z3, z4, z3, z4, np.flatnonzero(ok))
    p_est = interpolate_positions(te, pe, tq)
    q_est = interpolate_rotations(te, qe, tq).as_quat(canonical=True)
    return Association(
        tq,
        p_est,
        q_est,
        np.asarray(truth.p, float)[ir][ok],
        normalize_quat(np.asarray(truth.q, float)[ir][ok]),
        ir[ok],
    )


def pose_errors(a: Association) -> tuple[Array, Array]:
    """Position errors p̂ − p (n, 3) and rotation errors (n, 3): the rotation
    vector of R(q̂)·R(q)ᵀ, i.e. in camera 0's frame as the RIEKF's e_q = q̂ ∗ q⁻¹."""
    dp = a.p_est - a.p_ref
    if len(a) == 0:
        return dp, np.empty((0, 3))
    dr = (to_scipy_rotation(a.q_est) * to_scipy_rotation(a.q_ref).inv()).as_rotvec()
    return dp, dr


def _rms(x: Array) -> float:
    return float(np.sqrt(np.mean(np.sum(np.atleast_2d(x) ** 2, axis=-1)))) if len(x) else float("nan")


def position_rmse(est: PoseLike, truth: PoseLike, *, offset: bool = False, **assoc: float | None) -> float:
    """RMS of |p̂ − p| (m) after association; ``offset=True`` removes the mean error first."""
    a = associate(est, truth, **assoc)
    dp, _ = pose_errors(a)
    if offset and len(dp):
        dp = dp - dp.mean(axis=0)
    return _rms(dp)


def orientation_rmse(est: PoseLike, truth: PoseLike, *, degrees: bool = False, **assoc: float | None) -> float:
    """RMS of the rotation angle of q̂ ∗ q⁻¹ (rad, or degrees) after slerp association."""
    _, dr = pose_errors(associate(est, truth, **assoc))
    r = _rms(dr)
    return float(np.degrees(r)) if degrees else r


@dataclass
class PoseRmse:
    position: float  # m
    orientation: float  # rad
    n: int

    @property
    def orientation_deg(self) -> float:
        return float(np.degrees(self.orientation))


def pose_rmse(est: PoseLike, truth: PoseLike, **assoc: float | None) -> PoseRmse:
    """Position and orientation RMSE from one association."""
    a = associate(est, truth, **assoc)
    dp, dr = pose_errors(a)
    return PoseRmse(_rms(dp), _rms(dr), len(a))


# --------------------------------------------------------------------------- delay


def _detrend(x: Array) -> Array:
    """Remove the least-squares line from each column of x (n, d)."""
    n = len(x)
    A = np.column_stack([np.ones(n), np.linspace(-1.0, 1.0, n)])
    coef, *_ = np.linalg.lstsq(A, x, rcond=None)
    return x - A @ coef


def _gaussian_smooth(x: Array, sigma: float) -> Array:
    """Zero-phase Gaussian smoothing of each column of x (n, d), edges held."""
    radius = int(np.ceil(4.0 * sigma))
    if radius < 1:
        return x
    k = np.exp(-0.5 * (np.arange(-radius, radius + 1) / sigma) ** 2)
    k /= k.sum()
    xp = np.pad(x, ((radius, radius), (0, 0)), mode="edge")
    return np.column_stack([np.convolve(xp[:, j], k, mode="valid") for j in range(x.shape[1])])


def _correlate_valid(e: Array, r: Array) -> Array:
    """c[j] = Σ_m e[m + j]·r[m] for j = 0 … len(e) − len(r) (FFT)."""
    n, m = len(e), len(r)
    size = 1 << int(np.ceil(np.log2(n + m)))
    c = np.fft.irfft(np.fft.rfft(e, size) * np.conj(np.fft.rfft(r, size)), size)
    return c[: n - m + 1]


def delay(
    t_est: ArrayLike,
    x_est: ArrayLike,
    t_ref: ArrayLike,
    x_ref: ArrayLike,
    *,
    max_lag: float = 0.25,
    dt: float | None = None,
    derivative: bool = True,
    smooth: float | None = 0.01,
) -> float:
    """Delay (s) of an estimate behind the truth; positive when the estimate is late.

    Both signals ((n,) or (n, d); the correlations of the d axes are summed)
    are resampled on a common uniform grid of step ``dt`` (default: the finer
    median sample spacing). With ``derivative`` (default) their increments are
    correlated — velocities have a sharp correlation peak, positions a broad
    one that slow drift and the ends of the record bias. Both are first
    smoothed by the same zero-phase Gaussian of σ = ``smooth`` seconds
    (which shifts neither) so that white noise in the estimate does not
    swamp the increments. The correlation is
    taken over a fixed central window of the truth (the same samples at every
    lag), so the record's ends do not shift the peak; the peak within
    ±``max_lag`` is refined between samples by the vertex of the parabola
    through it and its two neighbours. NaN when the signals do not overlap
    enough or do not move.
    """
    te, tr = np.asarray(t_est, float), np.asarray(t_ref, float)
    ie, ir = _increasing(te, x_est), _increasing(tr, x_ref)
    te, tr = te[ie], tr[ir]
    xe = np.asarray(x_est, float)[ie].reshape(len(te), -1)
    xr = np.asarray(x_ref, float)[ir].reshape(len(tr), -1)
    if len(te) < 4 or len(tr) < 4:
        return float("nan")
    if dt is None:
        dt = float(min(np.median(np.diff(te)), np.median(np.diff(tr))))
    t0, t1 = max(te[0], tr[0]), min(te[-1], tr[-1])
    k_max = int(np.ceil(max_lag / dt))
    grid = np.arange(t0, t1, dt)
    if len(grid) < 4 * k_max + 8:
        return float("nan")
    e = interpolate_positions(te, xe, grid)
    r = interpolate_positions(tr, xr, grid)
    if smooth:
        e = _gaussian_smooth(e, smooth / dt)
        r = _gaussian_smooth(r, smooth / dt)
    if derivative:
        e, r = np.diff(e, axis=0), np.diff(r, axis=0)
    e = _detrend(e)
    r = _detrend(r)
    n = len(e)
    c = np.zeros(2 * k_max + 1)
    for j in range(e.shape[1]):  # over the d axes
        # c[k + K] = sum over the window i in [K, n-K) of e[i + k]·r[i]
        c += _correlate_valid(e[:, j], r[k_max : n - k_max, j])
    if not np.any(c > 0):
        return float("nan")
    i = int(np.argmax(c))
    frac = 0.0
    if 0 < i < len(c) - 1:
        y0, y1, y2 = c[i - 1], c[i], c[i + 1]
        den = y0 - 2.0 * y1 + y2
        if den < 0:
            frac = 0.5 * (y0 - y2) / den
    return float((i - k_max + frac) * dt)


# --------------------------------------------------------------------------- consistency


def nees(errors: ArrayLike, covariances: ArrayLike) -> Array:
    """Normalised estimation error squared eᵀ P⁻¹ e per sample.

    ``errors`` (n, k); ``covariances`` (n, k, k) or their diagonals (n, k)
    (then P is taken as diagonal).
    """
    e = np.asarray(errors, float)
    P = np.asarray(covariances, float)
    if e.ndim == 1:
        e = e[None, :]
        P = P[None, ...]
    if P.ndim == 2:
        if P.shape != e.shape:
            raise ValueError(f"covariance diagonals {P.shape} do not match errors {e.shape}")
        return np.sum(e * e / P, axis=1)
    if P.shape != e.shape + (e.shape[1],):
        raise ValueError(f"covariances {P.shape} do not match errors {e.shape}")
    return np.einsum("ni,ni->n", e, np.linalg.solve(P, e[..., None])[..., 0])


def nis(innovations: ArrayLike, innovation_covariances: ArrayLike) -> Array:
    """Normalised innovation squared Eᵀ S⁻¹ E per correction (same shapes as :func:`nees`)."""
    return nees(innovations, innovation_covariances)


@dataclass
class Consistency:
    """χ² test of a NEES or NIS sequence with ``dof`` degrees of freedom per sample."""

    mean: float  # average NEES/NIS (ANEES); ≈ dof for a consistent filter
    dof: float
    n: int
    lower: float  # two-sided bounds of the mean under consistency
    upper: float
    inside: float  # fraction of samples inside the per-sample two-sided interval

    @property
    def normalised(self) -> float:
        """mean / dof: ≈ 1 consistent, > 1 over-confident, < 1 pessimistic."""
        return self.mean / self.dof

    @property
    def consistent(self) -> bool:
        return self.lower <= self.mean <= self.upper


def consistency(values: ArrayLike, dof: float | ArrayLike, *, alpha: float = 0.05) -> Consistency:
    """Mean of NEES/NIS values and its χ² acceptance interval (level 1 − alpha).

    ``dof`` may vary per sample (a NIS of a correction with fewer markers).
    Samples are treated as independent, so the interval of the mean is that of
    χ²(Σ dof) / n.
    """
    from scipy import stats  # slow to import; only needed here

    v = np.asarray(values, float)
    d = np.broadcast_to(np.asarray(dof, float), v.shape)
    ok = np.isfinite(v) & (d > 0)
    v, d = v[ok], d[ok]
    n = len(v)
    if n == 0:
        return Consistency(float("nan"), float("nan"), 0, float("nan"), float("nan"), float("nan"))
    total = float(d.sum())
    lo, hi = stats.chi2.ppf([alpha / 2, 1 - alpha / 2], total) / n
    s_lo, s_hi = stats.chi2.ppf(alpha / 2, d), stats.chi2.ppf(1 - alpha / 2, d)
    inside = float(np.mean((v >= s_lo) & (v <= s_hi)))
    return Consistency(float(v.mean()), total / n, n, float(lo), float(hi), inside)


def whitened_innovations(innovations: ArrayLike, covariances: ArrayLike) -> Array:
    """L⁻¹ ν with S = L Lᵀ (Cholesky) per row: ~ N(0, I) for a consistent filter.

    ``innovations`` (m, k), ``covariances`` (m, k, k); rows whose S is not
    positive definite are NaN.
    """
    nu = np.asarray(innovations, float)
    S = np.asarray(covariances, float)
    if nu.ndim != 2 or S.shape != nu.shape + (nu.shape[1],):
        raise ValueError(f"covariances {S.shape} do not match innovations {nu.shape}")
    out = np.full_like(nu, np.nan)
    if len(nu) == 0:
        return out
    ok = np.all(np.isfinite(S), axis=(1, 2)) & np.all(np.isfinite(nu), axis=1)
    ok[ok] &= np.all(np.linalg.eigvalsh(S[ok]) > 0, axis=1)
    if ok.any():
        L = np.linalg.cholesky(S[ok])
        out[ok] = np.linalg.solve(L, nu[ok][..., None])[..., 0]
    return out


@dataclass
class HealthSummary:
    """The filter-health log of a replay (``Trajectory.health``) in figures."""

    frames: int                 # camera frames processed while initialised
    outcomes: dict[str, int]    # FrameOutcome name → frames
    nis: Consistency            # batch NIS of the tracking corrections (their kept pairs), against χ²(dof)
    batch_rejected: float       # fraction of the frames whose batch failed the tracker's NIS test
    pairs: int                  # kept pairs with an innovation
    whitened_std: Array         # (2,) standard deviation of L⁻¹ν per image axis (1: consistent)
    whitened_mean: Array        # (2,)
    near_missed: float = 0.0    # near misses per frame (a marker's blob just outside its gate)


def health_rows(health: Any, t_min: float | None = None) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """Which frames of a :class:`oitrack.FilterHealth` are at or after ``t_min`` (all
    without it), and which kept pairs belong to them."""
    t = np.asarray(health.t, float)
    keep = np.ones(len(t), bool) if t_min is None else t >= t_min
    frame_of = np.asarray(health.innovation_frame, int)
    return keep, (keep[frame_of] if len(frame_of) else np.zeros(0, bool))


def health_summary(health: Any, *, t_min: float | None = None) -> HealthSummary:
    """Outcome counts, the NIS test and the whitened innovations of a :class:`oitrack.FilterHealth`.

    ``t_min``: frames (and their pairs) before it are left out (the warm-up).
    """
    from oitrack.offline import FrameOutcome

    keep, pk = health_rows(health, t_min)
    outcome = np.asarray(health.outcome)[keep]
    outcomes = {o.name: int(np.sum(outcome == int(o))) for o in FrameOutcome}
    nis = np.asarray(health.nis, float)[keep]
    dof = np.asarray(health.dof, float)[keep]
    has = np.isfinite(nis) & (dof > 0)
    cons = consistency(nis[has], dof[has])
    rej = outcomes["BATCH_REJECTED"] / len(outcome) if len(outcome) else float("nan")
    w = whitened_innovations(np.asarray(health.innovation, float)[pk], np.asarray(health.innovation_cov, float)[pk])
    w = w[np.all(np.isfinite(w), axis=1)]
    nan2 = np.full(2, np.nan)
    near = float(np.asarray(health.near_missed)[keep].mean()) if len(outcome) else float("nan")
    return HealthSummary(int(keep.sum()), outcomes, cons, rej, len(w),
                         w.std(axis=0) if len(w) > 1 else nan2, w.mean(axis=0) if len(w) else nan2, near)


def state_errors(est: Any, truth: PoseLike, *, filter: str = "riekf") -> tuple[Array, NDArray[np.intp]]:
    """15-dim estimation errors δe = [e_p, e_v, e_q, e_a, e_ω] at the estimate's time stamps.

    ``est`` has ``t``, ``p``, ``q`` and, for the other blocks, ``v``,
    ``accel_bias``, ``gyro_bias`` (a replay ``Trajectory``). The error is the
    one the estimator's covariance describes, computed by the estimator's own
    definition in C++ (``_core.estimation_errors``; ``filter`` names it): for
    the RIEKF the paper's right-invariant error (§III-B), δe = [p̂ − p, v̂ − v,
    δ, R(q)(â_b − a_b), R(q)(ω̂_b − ω_b)] with e_q = q̂ ∗ q⁻¹ ≈ [1, δ] (camera
    frame, δ the vector part); for the MEKF the body-frame attitude error
    2·vec(q⁻¹ ∗ q̂) and body-frame bias errors. The truth is interpolated at
    the estimate's time stamps; blocks that the estimate or the truth lacks (a
    motion-capture truth without biases) are NaN. Returns (errors (m, 15),
    indices into the estimate of the instants inside the truth's span).
    """
    from oitrack import _core

    kinds = {_core.estimator_name(k): k for k in _core.EstimatorKind}
    if filter not in kinds:
        raise ValueError(f"unknown estimator '{filter}' (known: {', '.join(kinds)})")
    it = _increasing(truth.t, truth.p, truth.q)
    tt = np.asarray(truth.t, float)[it]
    te = np.asarray(est.t, float)
    idx = np.flatnonzero((te >= tt[0]) & (te <= tt[-1]))
    tq = te[idx]
    m = len(idx)
    truth_q = interpolate_rotations(tt, np.asarray(truth.q, float)[it], tq).as_quat()
    truth_p = interpolate_positions(tt, np.asarray(truth.p, float)[it], tq)
    # name → (the estimate's rows, the truth's); zeros where either lacks it, NaN afterwards
    blocks: dict[str, tuple[Array, Array]] = {}
    missing: list[slice] = []
    for cols, est_key, truth_key in ((slice(3, 6), "v", "v"), (slice(9, 12), "accel_bias", "accel_bias"),
                                     (slice(12, 15), "gyro_bias", "gyro_bias")):
        xe, xt = getattr(est, est_key, None), getattr(truth, truth_key, None)
        if xe is None or xt is None:
            blocks[est_key] = (np.zeros((m, 3)), np.zeros((m, 3)))
            missing.append(cols)
        else:
            blocks[est_key] = (np.asarray(xe, float)[idx],
                               interpolate_positions(tt, np.asarray(xt, float)[it], tq))
    err = np.asarray(_core.estimation_errors(
        kinds[filter], np.asarray(est.p, float)[idx], blocks["v"][0], np.asarray(est.q, float)[idx],
        blocks["accel_bias"][0], blocks["gyro_bias"][0],
        truth_p, blocks["v"][1], truth_q, blocks["accel_bias"][1], blocks["gyro_bias"][1]))
    for cols in missing:
        err[:, cols] = np.nan
    return err, idx


# --------------------------------------------------------------------------- biases


@dataclass
class BiasSummary:
    """Summary of a bias estimate (n, 3) over a run (units of the input)."""

    final: Array  # (3,) last value
    tail_mean: Array  # (3,) mean over the last ``tail`` fraction of the run
    tail_std: Array  # (3,) its standard deviation
    settle_time: Array  # (3,) time from the start after which it stays within tol of ``final``
    truth_final: Array | None  # (3,) the true bias at the end, when known
    error_final: Array | None  # (3,) tail_mean − truth over the tail

    @property
    def error_norm(self) -> float:
        return float(np.linalg.norm(self.error_final)) if self.error_final is not None else float("nan")


def bias_summary(
    t: ArrayLike,
    bias: ArrayLike,
    truth: ArrayLike | None = None,
    *,
    tail: float = 0.2,
    tol: float | None = None,
) -> BiasSummary:
    """Final value, tail statistics and settling time of a bias estimate.

    ``truth``: the true bias at the same instants (n, 3), optional. ``tol``:
    settling band around the final value (default: 10 % of each axis's range,
    at least 1e-9).
    """
    t = np.asarray(t, float)
    b = np.asarray(bias, float).reshape(len(t), -1)
    n_tail = max(1, int(np.ceil(tail * len(t))))
    tail_b = b[-n_tail:]
    final = b[-1]
    band = np.maximum(0.1 * np.ptp(b, axis=0), 1e-9) if tol is None else np.full(b.shape[1], float(tol))
    outside = np.abs(b - final) > band
    any_out = outside.any(axis=0)
    last_out = len(t) - 1 - np.argmax(outside[::-1], axis=0)
    settle_idx = np.where(any_out, np.minimum(last_out + 1, len(t) - 1), 0)
    settle = t[settle_idx] - t[0]
    tf = ef = None
    if truth is not None:
        tb = np.asarray(truth, float).reshape(b.shape)
        tf = tb[-1]
        ef = tail_b.mean(axis=0) - tb[-n_tail:].mean(axis=0)
    return BiasSummary(final, tail_b.mean(axis=0), tail_b.std(axis=0), settle, tf, ef)
