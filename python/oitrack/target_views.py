"""Point lists from a recording of the planar LED target (``oitrack calibrate points --record``).

The paper calibrated each Wiimote sensor with a planar target of four LEDs
(§IV-A), whose blobs the sensor reports unlabeled. Four points in a plane
have no projective invariant, so one view alone cannot be labelled in
general. This labels them camera by camera in two ways:

- tracking: at 25 Hz the blobs move a few pixels between frames, against
  the LEDs' spacing of tens to hundreds of pixels, so each blob takes the
  label of the nearest blob of the previous frame when that assignment is
  clearly the best one;
- (re)starting: where the target is seen nearly face on, its image is close
  to an affine map of its plane, and the labelling is the permutation whose
  affine fit is good and clearly better than the next one's.

A frame is kept as a view when its blobs moved since the last kept view,
so a slowly moving target does not give hundreds of near-copies of one
placement; of many views, a spread-out subset is kept (farthest-point
sampling of the blob positions): OpenCV's calibration time grows with the
views, its accuracy hardly beyond a few dozen.

The result is the point list of calibration/point_list.hpp
(``view,camera,point,x,y``), which ``calibrate points`` reads.
"""
from __future__ import annotations

import itertools
import warnings
from dataclasses import dataclass, field

import numpy as np

from . import _core

MAX_TARGET_POINTS = 6  # 6! labellings per view and camera
DEFAULT_CAMERAS = 2     # the paper's stereo pair
DEFAULT_MAX_VIEWS = 40  # OpenCV's calibration time grows with the views, its accuracy hardly beyond this


@dataclass
class TargetViews:
    """The labelled views of a recording, and why the other frames gave none."""

    rows: list[str] = field(default_factory=list)  # CSV rows view,camera,point,x,y
    views: int = 0            # camera frames kept (a view per frame)
    frames: int = 0           # camera frames in the recording
    not_all_points: int = 0   # (frame, camera) pairs with other than one blob per target point
    ambiguous: int = 0        # pairs whose best labelling was not clearly the best, or fitted badly
    unmoved: int = 0          # frames left out as near-copies of the previous view
    thinned: int = 0          # views left out beyond max_views

    def summary(self) -> str:
        return (f"{self.views} views from {self.frames} camera frames (left out: {self.unmoved} near-copies of the "
                f"previous view, {self.thinned} beyond the most spread-out ones; per camera "
                f"{self.not_all_points} without exactly the target's points, {self.ambiguous} not clearly labelled)")


def target_plane(target: np.ndarray) -> np.ndarray:
    """The target's points as 2-D coordinates in their own plane (n, 2)."""
    pts = np.asarray(target, dtype=float)
    if pts.ndim != 2 or pts.shape[1] not in (2, 3):
        raise ValueError("the target must be n points of x,y or x,y,z")
    if pts.shape[1] == 2:
        return pts - pts.mean(axis=0)
    c = pts - pts.mean(axis=0)
    _, _, vt = np.linalg.svd(c, full_matrices=False)
    return c @ vt[:2].T


def _residual_operator(plane: np.ndarray) -> np.ndarray:
    """I − H, H the hat matrix of the affine fit from the target plane: ‖(I − H)u‖ is u's affine-fit residual."""
    x = np.hstack([plane, np.ones((len(plane), 1))])
    return np.eye(len(plane)) - x @ np.linalg.pinv(x)


def _labellings(n: int) -> np.ndarray:
    return np.array(list(itertools.permutations(range(n))), dtype=np.intp)


def _fits(op: np.ndarray, perms: np.ndarray, blobs: np.ndarray) -> np.ndarray:
    """Sum of squared affine-fit residuals of every labelling (perm[i] = the blob of target point i)."""
    u = blobs[perms]  # (p, n, 2)
    r = np.einsum("ij,pjk->pik", op, u)
    return np.einsum("pik,pik->p", r, r)


def labeller(target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The affine-residual operator of the target's plane and its labellings (permutations).

    Refuses targets whose views cannot be labelled (too many points, or an affine symmetry)."""
    plane = target_plane(target)
    n = len(plane)
    if not 4 <= n <= MAX_TARGET_POINTS:
        raise ValueError(f"--record labels targets of 4 to {MAX_TARGET_POINTS} points; this one has {n}")
    op, perms = _residual_operator(plane), _labellings(n)
    fits = _fits(op, perms, plane)
    scale = float(np.sum(plane**2))
    symmetric = [p for p, f in zip(perms, fits) if f < 1e-4 * scale and not np.array_equal(p, np.arange(n))]
    if symmetric:
        raise ValueError("the target's points are symmetric under an affine map (as a square or a parallelogram "
                         f"is; e.g. point order {list(symmetric[0])}), so its unlabeled blobs cannot be told apart: "
                         "use a target with no such symmetry, e.g. a trapezoid with one point off its axis")
    return op, perms


def views_from_recording(data: bytes, target: np.ndarray, n_cameras: int = DEFAULT_CAMERAS,
                         cameras: list[int] | None = None, min_motion_px: float = 20.0, max_fit: float = 0.03,
                         clear_ratio: float = 0.3, track_ratio: float = 0.5,
                         max_views: int = DEFAULT_MAX_VIEWS) -> TargetViews:
    """The labelled views of the target in a wire-protocol recording (see the top of this file).

    max_fit: a (re)start's RMS affine residual, as a fraction of the blobs' RMS spread;
    clear_ratio: its residual against the next labelling's (RMS);
    track_ratio: a tracked labelling's displacement against the next one's, and against the blobs' spread;
    min_motion_px: a frame is a new view when some camera's blobs moved this far (RMS) since the last view;
    max_views: at most this many views, the most spread out (views every camera saw first).
    """
    op, perms = labeller(target)
    n = perms.shape[1]
    d = _core.decode(data, n_cameras)
    blobs_all = d.camera_blobs  # (frames, cameras, slots, 3)
    cams = list(range(n_cameras)) if cameras is None else cameras
    for c in cams:
        if not 0 <= c < n_cameras:
            raise ValueError(f"--camera {c}: the recording is read with {n_cameras} cameras (--cameras)")
    out = TargetViews(frames=int(blobs_all.shape[0]))
    kept: dict[int, np.ndarray] = {}      # each camera's labelled blobs in the last kept view
    views: list[tuple[str, dict[int, np.ndarray]]] = []
    previous: dict[int, np.ndarray] = {}  # each camera's labelled blobs in the previous frame
    for k in range(blobs_all.shape[0]):
        labelled: dict[int, np.ndarray] = {}
        for c in cams:
            b = blobs_all[k, c, :, :2]
            b = b[np.all(np.isfinite(b), axis=1)]
            prev = previous.pop(c, None)
            if len(b) != n:
                out.not_all_points += 1
                continue
            spread = float(np.sum((b - b.mean(axis=0)) ** 2))
            p = None
            if prev is not None:
                moves = np.sum((b[perms] - prev[None]) ** 2, axis=(1, 2))
                order = np.argsort(moves)
                if moves[order[0]] <= track_ratio**2 * min(moves[order[1]], spread):
                    p = perms[order[0]]
            if p is None:
                fits = _fits(op, perms, b)
                order = np.argsort(fits)
                if fits[order[0]] <= max_fit**2 * spread and fits[order[0]] <= clear_ratio**2 * fits[order[1]]:
                    p = perms[order[0]]
            if p is None:
                out.ambiguous += 1
                continue
            labelled[c] = previous[c] = b[p]
        if not labelled:
            continue
        moved = [np.sqrt(np.mean(np.sum((p - kept[c]) ** 2, axis=1))) if c in kept else np.inf
                 for c, p in labelled.items()]
        if max(moved) < min_motion_px:
            out.unmoved += 1
            continue
        kept.update(labelled)
        views.append((f"f{k}", labelled))
    chosen = _spread_out(views, cams, max_views)
    out.thinned = len(views) - len(chosen)
    for view, labelled in (views[i] for i in chosen):
        for c, p in labelled.items():
            out.rows += [f"{view},{c},{i},{x:.4f},{y:.4f}" for i, (x, y) in enumerate(p)]
    out.views = len(chosen)
    return out


def _spread_out(views: list[tuple[str, dict[int, np.ndarray]]], cams: list[int], limit: int) -> list[int]:
    """Indices of at most `limit` views, in time order, chosen by farthest-point sampling of their blobs."""
    if len(views) <= limit:
        return list(range(len(views)))
    complete = [i for i, (_, lab) in enumerate(views) if all(c in lab for c in cams)]
    pool = complete if len(complete) >= limit else list(range(len(views)))
    size = next(iter(views[0][1].values())).size  # 2 × the target's points
    feats = np.full((len(pool), len(cams), size), np.nan)
    for j, i in enumerate(pool):
        for m, c in enumerate(cams):
            if c in views[i][1]:
                feats[j, m] = views[i][1][c].ravel()
    chosen = [0]
    dist = np.full(len(pool), np.inf)
    for _ in range(limit - 1):
        with warnings.catch_warnings():  # views that share no camera: no distance (NaN), not a warning
            warnings.simplefilter("ignore", RuntimeWarning)
            d = np.nanmean((feats - feats[chosen[-1]]) ** 2, axis=(1, 2))
        dist = np.minimum(dist, np.where(np.isfinite(d), d, np.inf))
        dist[chosen] = -1.0
        chosen.append(int(np.argmax(dist)))
    return sorted(pool[j] for j in chosen)


def write_point_list(path: str, views: TargetViews, source: str) -> None:
    with open(path, "w", encoding="utf-8") as f:
        f.write(f"# point list from {source}: {views.summary()}\n")
        f.write("view,camera,point,x,y\n")
        f.write("".join(r + "\n" for r in views.rows))
