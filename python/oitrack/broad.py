"""BROAD trials (real IMU data with optical ground truth) as oitrack streams.

``load_trial(path)`` reads one HDF5 file of the Berlin Robust Orientation
Estimation Assessment Dataset (Laidig et al., Data 6(7), 2021; CC BY 4.0; see
``../shared/data/broad/README.md``). ``to_stream(trial)`` turns it into a
:class:`oitrack.sim.Scenario`: the real IMU samples become IMU frames, and a
virtual stereo rig looking at the motion turns the optical pose, sampled at
25 Hz, into CAMERA frames (sim/broad.hpp). Quaternions are converted to the
package's **scalar-last** order on loading (the file stores w, x, y, z).
"""
from __future__ import annotations

import builtins
import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from oitrack import _core
from oitrack._core import Occlusion
from oitrack.scenario import Scenario

# The rig figures sim/broad.hpp uses for the myon aktos-t (see its header).
MYON_GYRO_NOISE = 1.1e-4  # rad/s/√Hz, estimated from the trials' rest phase
MYON_ACCEL_NOISE = 3.3e-3  # m/s²/√Hz

# A scalene virtual marker triangle (≈ 25 cm, B frame, m) for the hybrid-real
# tracking case: the virtual cameras stand ≈ 3.5 m away to see the whole
# motion, where the simulator's nearly equilateral 10 cm triangle cannot be
# identified (identify_markers finds every labeling ambiguous).
TRACKING_MARKERS = np.array([[0.16, 0.0, 0.03], [-0.06, 0.10, 0.03], [-0.10, -0.12, 0.03]])


@dataclass
class BroadTrial:
    """One trial. Arrays have one row per sample at ``rate`` Hz.

    gyr (n,3) rad/s and acc (n,3) m/s² in the IMU body frame; mag (n,3) µT;
    opt_quat (n,4) body → ENU, **scalar last (x, y, z, w)**; opt_pos (n,3) ENU
    metres with NaN rows where the optical markers were lost; movement (n,)
    the samples of the movement phase.
    """

    name: str
    rate: float
    gyr: np.ndarray
    acc: np.ndarray
    mag: np.ndarray
    opt_quat: np.ndarray
    opt_pos: np.ndarray
    movement: np.ndarray
    info: str = ""
    path: str = ""

    def __len__(self) -> int:
        return int(self.gyr.shape[0])

    @property
    def t(self) -> np.ndarray:
        """Sample times, seconds from the first sample."""
        return np.arange(len(self)) / self.rate

    def slice(self, start: int, stop: int | None = None) -> "BroadTrial":
        s = np.s_[start:stop]
        return dataclasses.replace(
            self,
            gyr=self.gyr[s],
            acc=self.acc[s],
            mag=self.mag[s],
            opt_quat=self.opt_quat[s],
            opt_pos=self.opt_pos[s],
            movement=self.movement[s],
        )

    def head(self, seconds: float) -> "BroadTrial":
        """The first ``seconds`` of the trial."""
        return self.slice(0, max(2, int(round(seconds * self.rate)) + 1))

    def rest_slice(self, margin: float = 1.0) -> builtins.slice:
        """The samples at rest before the movement, less ``margin`` seconds."""
        first = int(np.argmax(self.movement)) if self.movement.any() else len(self)
        return slice(0, max(0, first - int(margin * self.rate)))

    def rest_noise(self) -> dict[str, float]:
        """White-noise densities from the rest phase: std of first differences / √2 / √rate,
        averaged over the axes (rad/s/√Hz and m/s²/√Hz)."""
        r = self.rest_slice()
        if r.stop - r.start < 10:
            raise ValueError(f"{self.name}: no rest phase before the movement to estimate the noise from")

        def dens(x: np.ndarray) -> float:
            return float(np.mean(np.diff(x[r], axis=0).std(axis=0) / np.sqrt(2.0)) / np.sqrt(self.rate))

        return {"gyro_noise": dens(self.gyr), "accel_noise": dens(self.acc)}

    def with_model_imu(
        self,
        *,
        seed: int = 1,
        knot_s: float = 0.05,
        gyro_noise: float = MYON_GYRO_NOISE,
        accel_noise: float = MYON_ACCEL_NOISE,
    ) -> "BroadTrial":
        """The same motion with an IMU that is exactly the filter's model: the
        floor a real IMU is measured against.

        The optical pose becomes a smooth one (least-squares quintic splines
        with knots ``knot_s`` apart through position and quaternion; gaps
        bridged linearly for the fit and left NaN in the pose), and the IMU
        reads that pose's exact body rate and specific force (ENU gravity
        9.81 m/s² down) at the optical body's origin on the optical clock,
        plus white noise of the given densities: no bias, scale error,
        misalignment, lever arm or clock offset.
        """
        from scipy.interpolate import make_lsq_spline
        from scipy.spatial.transform import Rotation

        ok = np.isfinite(self.opt_pos).all(axis=1) & np.isfinite(self.opt_quat).all(axis=1)
        t = self.t
        k = 5
        inner = np.arange(t[0] + knot_s, t[-1] - knot_s / 2, knot_s)
        if ok.sum() < 2 or len(inner) < 1 or knot_s * self.rate < k + 1:
            raise ValueError(f"{self.name}: too few optical samples for splines with knots {knot_s} s apart")
        knots = np.concatenate([[t[0]] * (k + 1), inner, [t[-1]] * (k + 1)])
        p = np.stack([np.interp(t, t[ok], self.opt_pos[ok, i]) for i in range(3)], axis=1)
        seen = self.opt_quat[ok]
        flips = np.concatenate([[False], np.einsum("ij,ij->i", seen[1:], seen[:-1]) < 0.0])
        seen = seen * np.where(np.cumsum(flips) % 2 == 1, -1.0, 1.0)[:, None]  # one hemisphere: a spline is valid
        q = np.stack([np.interp(t, t[ok], seen[:, i]) for i in range(4)], axis=1)
        sp, sq = make_lsq_spline(t, p, knots, k=k, axis=0), make_lsq_spline(t, q, knots, k=k, axis=0)
        p, accel = sp(t), sp(t, 2)
        qs, dq = sq(t), sq(t, 1)
        norm = np.linalg.norm(qs, axis=1, keepdims=True)
        qn = qs / norm
        dqn = (dq - qn * np.einsum("ij,ij->i", qn, dq)[:, None]) / norm  # derivative of the unit quaternion
        # ω_B = 2 vec(q̄ ⊗ q̇), scalar last.
        u, w0 = qn[:, :3], qn[:, 3:]
        du, dw0 = dqn[:, :3], dqn[:, 3:]
        omega = 2.0 * (w0 * du - dw0 * u - np.cross(u, du))
        f = Rotation.from_quat(qn).inv().apply(accel - np.array([0.0, 0.0, -9.81]))
        rng = np.random.default_rng(seed)
        return dataclasses.replace(
            self,
            name=f"{self.name} (model IMU)",
            gyr=omega + rng.normal(0.0, gyro_noise * np.sqrt(self.rate), omega.shape),
            acc=f + rng.normal(0.0, accel_noise * np.sqrt(self.rate), f.shape),
            opt_pos=np.where(ok[:, None], p, np.nan),
            opt_quat=np.where(ok[:, None], qn, np.nan),
        )


def optical_clock_offset(trial: BroadTrial, max_lag: int = 5) -> float:
    """The optical truth's clock minus the IMU's, s, from the data alone: the
    lag (up to ``max_lag`` samples either way) that best aligns the gyro's
    rate with the rate of the optical attitude (cross-correlation of |ω|,
    refined by a parabola). The optical pose at t + offset matches the IMU
    at t; in fast rotation a few ms of it are degrees of attitude."""
    from scipy.spatial.transform import Rotation

    q = trial.opt_quat
    ok = np.isfinite(q).all(axis=1)
    R = Rotation.from_quat(np.where(ok[:, None], q, [0.0, 0.0, 0.0, 1.0]))
    w_opt = np.linalg.norm((R[:-1].inv() * R[1:]).as_rotvec(), axis=1) * trial.rate
    w_imu = np.linalg.norm(0.5 * (trial.gyr[:-1] + trial.gyr[1:]), axis=1)
    good = ok[:-1] & ok[1:]
    if not good.any():
        raise ValueError(f"{trial.name}: no two consecutive optical samples to align the clocks with")
    a, b = np.where(good, w_opt - w_opt[good].mean(), 0.0), np.where(good, w_imu - w_imu[good].mean(), 0.0)
    lags = list(range(-max_lag, max_lag + 1))
    c = np.array([np.dot(a[max(k, 0):len(a) + min(k, 0)], b[max(-k, 0):len(b) - max(k, 0)]) for k in lags])
    m = int(np.argmax(c))
    den = c[m - 1] - 2.0 * c[m] + c[m + 1] if 0 < m < len(c) - 1 else 0.0
    frac = 0.5 * (c[m - 1] - c[m + 1]) / den if den < 0.0 else 0.0
    return float((lags[m] + frac) / trial.rate)


def load_trial(path: str | Path) -> BroadTrial:
    """Read a BROAD HDF5 file (needs h5py)."""
    from oitrack._extras import require

    h5py = require("h5py", "broad", "reading BROAD trials")
    p = Path(path)
    if not p.is_file():
        raise OSError(f"{p}: no such BROAD trial file")
    with h5py.File(p, "r") as f:
        need = ("imu_gyr", "imu_acc", "opt_quat", "opt_pos")
        missing = [k for k in need if k not in f]
        if missing:
            raise ValueError(f"{p}: not a BROAD trial (missing {', '.join(missing)})")
        rate = float(f.attrs.get("sampling_rate", 2000.0 / 7.0))
        gyr = np.asarray(f["imu_gyr"][:], dtype=float)
        acc = np.asarray(f["imu_acc"][:], dtype=float)
        n = gyr.shape[0]
        mag = np.asarray(f["imu_mag"][:], dtype=float) if "imu_mag" in f else np.full((n, 3), np.nan)
        quat_wxyz = np.asarray(f["opt_quat"][:], dtype=float)
        pos = np.asarray(f["opt_pos"][:], dtype=float)
        movement = np.asarray(f["movement"][:], dtype=bool) if "movement" in f else np.ones(n, dtype=bool)
        info = f.attrs.get("info", "")
        if isinstance(info, bytes):
            info = info.decode("utf-8", "replace")
    for name, a, cols in (("imu_acc", acc, 3), ("opt_quat", quat_wxyz, 4), ("opt_pos", pos, 3)):
        if a.shape != (n, cols):
            raise ValueError(f"{p}: {name} has shape {a.shape}, expected ({n}, {cols})")
    return BroadTrial(
        name=p.stem,
        rate=rate,
        gyr=gyr,
        acc=acc,
        mag=mag,
        opt_quat=quat_wxyz[:, [1, 2, 3, 0]],
        opt_pos=pos,
        movement=movement,
        info=str(info),
        path=str(p),
    )


def to_stream(
    trial: BroadTrial,
    *,
    seed: int = 1,
    camera_rate: float = 25.0,
    camera_phase: float = 0.0,
    readout_delay: float = 0.012,
    pixel_noise: float = 0.5,
    slots: int = 4,
    spurious_rate: float = 0.0,
    occlusions: Iterable[Occlusion | dict[str, Any]] = (),
    t0_us: int = 0,
    noise_from_rest: bool = False,
    markers: np.ndarray | None = None,
    **config: Any,
) -> Scenario:
    """The trial as a stream with a virtual stereo rig (sim/broad.hpp).

    Truth (``p, v, q``) is the optical pose in the virtual camera frame at
    every IMU sample (NaN where it was lost; ``v`` by finite differences);
    ``accel_bias`` / ``gyro_bias`` are estimates from the rest before the
    movement; ``imu_clean_*`` are the real IMU samples (there is no noiseless
    version). ``noise_from_rest`` writes this trial's own rest-phase noise
    densities to the rig instead of the myon aktos-t defaults. Further keyword
    arguments go to the engine's config (gyro_scale, accel_scale, gyro_noise,
    accel_noise, gyro_bias_walk, accel_bias_walk, baseline_ratio, margin,
    min_distance, gravity, boot_banner).
    """
    cfg: dict[str, Any] = {
        "name": trial.name,
        "seed": int(seed),
        "camera_rate": float(camera_rate),
        "camera_phase": float(camera_phase),
        "readout_delay": float(readout_delay),
        "pixel_noise": float(pixel_noise),
        "slots": int(slots),
        "spurious_rate": float(spurious_rate),
        "occlusions": [o.to_dict() if isinstance(o, Occlusion) else dict(o) for o in occlusions],
        "t0_us": int(t0_us),
    }
    if noise_from_rest:
        cfg.update(trial.rest_noise())
    if markers is not None:
        cfg["markers"] = np.asarray(markers, dtype=float).tolist()
    cfg.update(config)
    d = _core.broad_to_stream(
        trial.gyr, trial.acc, trial.opt_pos, trial.opt_quat, trial.rate, cfg, movement=trial.movement
    )
    return Scenario.from_core(d, {"broad_trial": trial.path or trial.name, **cfg})


__all__ = ["BroadTrial", "load_trial", "to_stream", "MYON_GYRO_NOISE", "MYON_ACCEL_NOISE", "TRACKING_MARKERS"]
