"""A simulated (or converted) recording: the stream, its rig and the ground truth.

:func:`oitrack.sim.simulate` and :func:`oitrack.broad.to_stream` both return a
:class:`Scenario`; it lives here so that neither of them imports the other.
Arrays: ``t (n,)``, ``p, v (n,3)`` in camera 0's frame C, ``q (n,4)`` body → C
**scalar last**, at the IMU samples.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from oitrack import _core

__all__ = ["Scenario"]


@dataclass
class Scenario:
    """A simulated recording. Arrays: ``t (n,)``, ``p, v (n,3)`` in C, ``q (n,4)`` body → C
    scalar last, ``accel_bias, gyro_bias (n,3)`` in B, all at the IMU samples."""

    stream: bytes
    rig: dict[str, Any]
    t: np.ndarray
    p: np.ndarray
    v: np.ndarray
    q: np.ndarray
    accel_bias: np.ndarray
    gyro_bias: np.ndarray
    imu_clean_t: np.ndarray
    imu_clean_gyro: np.ndarray
    imu_clean_accel: np.ndarray
    camera_t: np.ndarray
    camera_p: np.ndarray
    camera_q: np.ndarray
    obs_frame: np.ndarray
    obs_marker: np.ndarray
    obs_camera: np.ndarray
    obs_slot: np.ndarray
    obs_px_true: np.ndarray
    obs_px: np.ndarray
    resolver_t: np.ndarray
    resolver_um: np.ndarray
    rail_origin: np.ndarray
    rail_direction: np.ndarray
    gravity: np.ndarray
    R_C_W: np.ndarray
    t_C_W: np.ndarray
    banner: str = ""
    t_start: float = 0.0
    saturated_samples: int = 0
    # The device clock per IMU sample (s; NaN: not sent, the device was rebooting);
    # equal to t without clock faults. On the wire t_us = round(t_device·1e6) mod 2**32.
    t_device: np.ndarray = field(default_factory=lambda: np.zeros(0))
    device_epoch: np.ndarray = field(default_factory=lambda: np.zeros(0, np.uint8))  # resets before the sample
    imu_sent: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))  # its IMU frame is in the stream
    imu_saturated: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))  # counts at the limit
    camera_t_device: np.ndarray = field(default_factory=lambda: np.zeros(0))
    camera_epoch: np.ndarray = field(default_factory=lambda: np.zeros(0, np.uint8))
    camera_sent: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    reset_index: int = -1  # first IMU sample (index into t) sent after the reset; -1: none
    camera_reset_index: int = -1  # first camera frame sent after the reset
    clock_jump_index: int = -1  # first IMU sample on the jumped clock; -1: none
    t_reset: float = float("nan")  # the device stops (output time base)
    t_boot: float = float("nan")  # it is back: its banner (output time base)
    config: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def from_core(cls, d: _core.ScenarioData, config: dict[str, Any] | None = None) -> "Scenario":
        names = {f.name for f in fields(cls)} - {"rig", "config"}
        kw = {k: getattr(d, k) for k in names if k in d.fields}
        kw["stream"] = bytes(d.stream)
        return cls(rig=json.loads(d.rig), config=dict(config or {}), **kw)

    @property
    def rig_json(self) -> str:
        return json.dumps(self.rig, indent=2) + "\n"

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0]) if len(self.t) else 0.0

    def write(self, outdir: str | Path) -> dict[str, Path]:
        """Write ``stream.bin``, ``rig.json``, ``truth.tum`` (``t tx ty tz qx qy qz qw``,
        on the physical timeline ``t``) and ``truth.npz`` (with the device clock per
        sample, ``t_device`` etc.); returns the paths."""
        out = Path(outdir)
        out.mkdir(parents=True, exist_ok=True)
        paths = {
            "stream": out / "stream.bin",
            "rig": out / "rig.json",
            "tum": out / "truth.tum",
            "npz": out / "truth.npz",
        }
        paths["stream"].write_bytes(self.stream)
        paths["rig"].write_text(self.rig_json)
        ok = np.isfinite(self.p).all(axis=1) & np.isfinite(self.q).all(axis=1)
        _core.write_tum(paths["tum"], self.t[ok], self.p[ok], self.q[ok],
                        "oitrack simulated ground truth: t tx ty tz qx qy qz qw (IMU body in camera 0's frame)")
        np.savez(
            paths["npz"],
            t=self.t,
            p=self.p,
            q=self.q,
            v=self.v,
            accel_bias=self.accel_bias,
            gyro_bias=self.gyro_bias,
            resolver_t=self.resolver_t,
            resolver_um=self.resolver_um,
            camera_t=self.camera_t,
            rail_origin=self.rail_origin,
            rail_direction=self.rail_direction,
            gravity=self.gravity,
            t_device=self.t_device,
            device_epoch=self.device_epoch,
            imu_sent=self.imu_sent,
            imu_saturated=self.imu_saturated,
            camera_t_device=self.camera_t_device,
            camera_epoch=self.camera_epoch,
            camera_sent=self.camera_sent,
            reset_index=self.reset_index,
            clock_jump_index=self.clock_jump_index,
        )
        return paths

    def summary(self) -> str:
        seen = self.obs_slot >= 0
        n_cam = max(len(self.camera_t), 1)
        lines = [
            self.banner,
            f"  {len(self.t)} IMU samples over {self.duration:.3f} s, {len(self.camera_t)} camera frames, "
            f"{len(self.resolver_t)} resolver samples, {len(self.stream)} bytes",
            f"  blobs sent {int(seen.sum())} ({seen.sum() / n_cam:.2f} per frame), "
            f"spurious {int(((self.obs_marker < 0) & seen).sum())}, "
            f"dropped by the slot limit {int((~seen).sum())}, saturated IMU samples {self.saturated_samples}",
        ]
        if self.reset_index >= 0 or np.isfinite(self.t_reset):
            lines.append(f"  device reset at {self.t_reset - self.t_start:.3f} s, back at {self.t_boot - self.t_start:.3f} s "
                         f"({int((~self.imu_sent).sum())} IMU samples not sent)")
        if self.clock_jump_index >= 0:
            j = self.clock_jump_index
            by = float(self.config.get("clock_jump_by", float("nan")))
            lines.append(f"  device clock jump at {self.t[j] - self.t_start:.3f} s by {by:g} s")
        if len(self.p):
            ok = np.isfinite(self.p).all(axis=1)
            if ok.any():
                lo, hi = np.nanmin(self.p[ok], axis=0), np.nanmax(self.p[ok], axis=0)
                lines.append(f"  position range (m) x {lo[0]:+.3f}…{hi[0]:+.3f}  y {lo[1]:+.3f}…{hi[1]:+.3f}  "
                             f"z {lo[2]:+.3f}…{hi[2]:+.3f}")
        return "\n".join(lines)
