"""The paper's rail evaluation (Claasen, Martin & Picard 2011, §IV).

The sensor unit rides back and forth on a linear rail whose resolver gives the
carriage position: a 1-D ground truth. As in the paper:

1. the rail line (a point and a unit direction) is fitted to the **RIEKF**
   positions by least squares (principal axis of the centred positions);
2. every estimate (RIEKF, optical tracking, baselines) is projected onto that
   line, giving an along-rail coordinate s(t);
3. the RESOLVER frames of the recording are interpolated at the estimate's
   time stamps and compared with s(t), after removing a constant offset per
   estimate (the resolver's zero is arbitrary, and the paper's Fig. 3 note
   compensates the constant offset between RIEKF and optical tracking, which
   it attributes to calibration).

The direction's sign is chosen so that s grows with the resolver reading.
For plotting the paper's Fig. 2/3 (Y coordinate in camera 0's frame), the
resolver is mapped back into 3-D on the fitted line (:meth:`RailLine.point_at`).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from oitrack.analysis.io import PoseLike
from oitrack.analysis.metrics import _increasing, delay

__all__ = ["RailLine", "RailResult", "RailEvaluation", "fit_line", "evaluate_rail"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class RailLine:
    """The line point + s·direction (camera 0's frame, metres; |direction| = 1)."""

    point: Array
    direction: Array

    def project(self, p: ArrayLike) -> Array:
        """Along-line coordinate s (m) of points (n, 3)."""
        return (np.asarray(p, float).reshape(-1, 3) - self.point) @ self.direction

    def distance(self, p: ArrayLike) -> Array:
        """Perpendicular distance (m) of points (n, 3) from the line."""
        d = np.asarray(p, float).reshape(-1, 3) - self.point
        return np.linalg.norm(d - np.outer(d @ self.direction, self.direction), axis=1)

    def point_at(self, s: ArrayLike) -> Array:
        """Points (n, 3) on the line at coordinates s."""
        return self.point + np.outer(np.asarray(s, float).reshape(-1), self.direction)

    def flipped(self) -> RailLine:
        return RailLine(self.point, -self.direction)


def fit_line(p: ArrayLike) -> RailLine:
    """Least-squares line through points (n, 3): centroid and principal axis (SVD).

    Minimises the sum of squared perpendicular distances. Non-finite rows are
    ignored. The direction is signed so that its largest component is positive.
    """
    p = np.asarray(p, float).reshape(-1, 3)
    p = p[np.all(np.isfinite(p), axis=1)]
    if len(p) < 2:
        raise ValueError("a rail line needs at least two finite positions")
    c = p.mean(axis=0)
    _, sv, vt = np.linalg.svd(p - c, full_matrices=False)
    if not sv[0] > 0:
        raise ValueError("the positions do not move: no rail direction can be fitted")
    d = vt[0] / np.linalg.norm(vt[0])
    if d[np.argmax(np.abs(d))] < 0:
        d = -d
    return RailLine(c, d)


@dataclass
class RailResult:
    """One estimate compared with the resolver along the fitted rail."""

    name: str
    t: Array  # estimate time stamps inside the resolver's span
    s: Array  # along-rail coordinate of the estimate, offset-compensated (m)
    resolver: Array  # resolver interpolated at t (m)
    offset: float  # constant removed from s (m)
    perpendicular_rms: float  # RMS distance of the estimate from the line (m)
    delay: float  # delay of s behind the resolver (s)
    p: Array  # the estimate's positions at t (n, 3)

    @property
    def error(self) -> Array:
        return self.s - self.resolver

    @property
    def rmse(self) -> float:
        return float(np.sqrt(np.mean(self.error**2))) if len(self.t) else float("nan")

    @property
    def max_abs(self) -> float:
        return float(np.max(np.abs(self.error))) if len(self.t) else float("nan")


@dataclass
class RailEvaluation:
    """The fitted line, the resolver and the comparison of each estimate."""

    line: RailLine
    reference: str
    resolver_t: Array
    resolver_m: Array
    resolver_offset: float  # s of the reference estimate at resolver reading 0 (m)
    results: dict[str, RailResult] = field(default_factory=dict)

    def resolver_points(self, t: ArrayLike | None = None) -> tuple[Array, Array]:
        """(t, points (n, 3)) of the resolver on the line, aligned to the reference estimate."""
        tq = self.resolver_t if t is None else np.asarray(t, float)
        r = np.interp(tq, self.resolver_t, self.resolver_m)
        return tq, self.line.point_at(r + self.resolver_offset)


def _compare(
    name: str, line: RailLine, traj: PoseLike, rt: Array, rm: Array, t_min: float | None, max_lag: float
) -> RailResult:
    idx = _increasing(traj.t)
    t = np.asarray(traj.t, float)[idx]
    p = np.asarray(traj.p, float)[idx]
    ok = (t >= rt[0]) & (t <= rt[-1]) & np.all(np.isfinite(p), axis=1)
    if t_min is not None:
        ok &= t >= t_min
    t, p = t[ok], p[ok]
    s_raw = line.project(p)
    r = np.interp(t, rt, rm)
    off = float(np.mean(s_raw - r)) if len(t) else 0.0
    s = s_raw - off
    lag = delay(t, s, rt, rm, max_lag=max_lag) if len(t) > 8 else float("nan")
    perp = float(np.sqrt(np.mean(line.distance(p) ** 2))) if len(t) else float("nan")
    return RailResult(name, t, s, r, off, perp, lag, p)


def evaluate_rail(
    estimates: dict[str, PoseLike],
    resolver_t: ArrayLike,
    resolver_um: ArrayLike,
    *,
    reference: str = "riekf",
    t_min: float | None = None,
    max_lag: float = 0.25,
) -> RailEvaluation:
    """Fit the rail to ``estimates[reference]`` and compare every estimate with the resolver.

    ``resolver_t``/``resolver_um``: the RESOLVER frames (s, µm). ``t_min``
    skips the start (initialisation) in the fit and the comparison.
    """
    if reference not in estimates:
        raise ValueError(f"the rail is fitted to the '{reference}' estimate, which is not given")
    ir = _increasing(resolver_t)
    rt = np.asarray(resolver_t, float)[ir]
    rm = np.asarray(resolver_um, float)[ir] * 1e-6
    if len(rt) < 2:
        raise ValueError("the recording has fewer than two RESOLVER frames")
    ref = estimates[reference]
    tr = np.asarray(ref.t, float)
    sel = (tr >= rt[0]) & (tr <= rt[-1])
    if t_min is not None:
        sel &= tr >= t_min
    line = fit_line(np.asarray(ref.p, float)[sel])
    # sign: s must grow with the resolver
    s_ref = line.project(np.asarray(ref.p, float)[sel])
    r_ref = np.interp(tr[sel], rt, rm)
    if np.cov(s_ref, r_ref)[0, 1] < 0:
        line = line.flipped()
    results = {name: _compare(name, line, traj, rt, rm, t_min, max_lag) for name, traj in estimates.items()}
    return RailEvaluation(line, reference, rt, rm, results[reference].offset, results)
