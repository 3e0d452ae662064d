"""Simulate a recording: wire-protocol stream, rig file and ground truth.

The engine is C++ (``oitrack._core.simulate``, sim/scenario.hpp); this module
gives it a typed configuration, a result type with numpy arrays, writers for
the usual files, and the ``oitrack simulate`` command.

Conventions: positions in camera 0's frame C (OpenCV axes, metres), attitude
``q`` body → C, **scalar last** (x, y, z, w); times are the device clock in
seconds as the decoder unwraps it (``t0_us / 1e6`` + seconds since the start).
Times *in the configuration* (occlusion windows, camera phase, durations, faults)
are seconds since the start.

Faults (all off by default) make real-looking faulty streams for tests of the
tracker's pose status: ``device_reset_at`` (the device restarts: ``reset_gap``
seconds of silence, then a boot banner, every seq from 0 and ``t_us`` from
``reset_t0_us``), ``clock_jump_at`` / ``clock_jump_by`` (the device clock jumps
forward), ``saturate_from`` / ``saturate_duration`` (every IMU count pinned at
±``imu_count_limit``), ``blackout_from`` / ``blackout_duration`` (no blob at all
in any camera, spurious ones included; CAMERA frames still sent). The truth (``t``,
``camera_t``) stays one continuous physical timeline; ``t_device`` /
``device_epoch`` (and ``camera_t_device`` / ``camera_epoch``) give the device's own
clock per sample, ``imu_sent`` / ``camera_sent`` whether its frame is in the stream.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Sequence

import numpy as np

Kind = Literal["static", "rail", "sinusoid", "handheld"]
KINDS: tuple[str, ...] = ("static", "rail", "sinusoid", "handheld")


@dataclass
class Occlusion:
    """Hide ``markers`` from ``cameras`` for ``t0 <= t < t1`` (seconds since the start).

    ``markers`` / ``cameras``: ``None`` for all, a list of indices, or an int bit mask
    (bit i: marker / camera i).
    """

    t0: float
    t1: float
    markers: list[int] | int | None = None
    cameras: list[int] | int | None = None

    def to_dict(self) -> dict[str, Any]:
        return {"t0": float(self.t0), "t1": float(self.t1), "markers": self.markers, "cameras": self.cameras}


@dataclass
class StaticParams:
    p: tuple[float, float, float] | None = None  # C, m (default: the scene centre, 0.9 m deep)
    q: tuple[float, float, float, float] | None = None  # body → C, scalar last (default: facing the cameras)


@dataclass
class RailParams:
    """The paper's rail: min-jerk strokes with pauses, carriage wobble while moving."""

    origin: tuple[float, float, float] | None = None  # rail centre in C (default (-0.05, 0, 0.9))
    direction: tuple[float, float, float] | None = None  # default mostly along camera y
    attitude: tuple[float, float, float, float] | None = None  # scalar last
    half_length: float | None = None  # m, default 0.10
    min_stroke: float | None = None
    min_speed: float | None = None  # peak speeds of the strokes, m/s (0.05 … 0.5)
    max_speed: float | None = None
    max_accel: float | None = None  # m/s², caps short fast strokes (default 3)
    min_pause: float | None = None  # s (0.2 … 1.5)
    max_pause: float | None = None
    rest_start: float | None = None  # s at rest first (default 2)
    wobble_position: float | None = None  # m at max speed (default 3e-4)
    wobble_angle: float | None = None  # rad at max speed (default 0.4°)
    wobble_f_lo: float | None = None
    wobble_f_hi: float | None = None


@dataclass
class SinusoidParams:
    """One translation axis (C) and optionally one rotation axis (B)."""

    center: tuple[float, float, float] | None = None
    attitude: tuple[float, float, float, float] | None = None
    axis: tuple[float, float, float] | None = None  # default x
    frequency: float | None = None  # Hz (default 1)
    amplitude: float | None = None  # m (default 0.02)
    rotation_axis: tuple[float, float, float] | None = None
    rotation_frequency: float | None = None
    rotation_amplitude: float | None = None  # rad (default 0: none)
    phase: float | None = None
    rest_start: float | None = None
    ramp: float | None = None


@dataclass
class HandheldParams:
    """Sums of sinusoids in a band, a few cm and ±25° (defaults), after a rest."""

    center: tuple[float, float, float] | None = None
    attitude: tuple[float, float, float, float] | None = None
    position_amplitude: float | None = None  # m bound per axis (0.04)
    angle_amplitude: float | None = None  # rad bound per axis (25°)
    f_lo: float | None = None  # Hz (0.1)
    f_hi: float | None = None  # Hz (3)
    components: int | None = None  # per axis (6)
    exponent: float | None = None  # amplitude ∝ f^-exponent (0.5)
    rest_start: float | None = None  # s (1)
    ramp: float | None = None  # s (1)


def _clean(obj: Any) -> Any:
    """Dataclass → dict without the ``None`` entries (the engine's defaults)."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        if hasattr(obj, "to_dict"):
            return obj.to_dict()
        return {k: _clean(v) for k, v in dataclasses.asdict(obj).items() if v is not None}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    return obj


@dataclass
class ScenarioConfig:
    """Mirror of ``oitrack::sim::ScenarioConfig``. ``None``: the engine's default
    (the rig's noise figures, random initial biases like the paper's Fig. 2, …)."""

    kind: Kind = "rail"
    duration: float = 10.0  # s
    seed: int = 1
    imu_rate: float = 250.0  # Hz
    camera_rate: float = 25.0  # Hz, any ratio to the IMU rate
    camera_phase: float = 0.0  # s, first exposure after the start
    readout_delay: float = 0.012  # s, 0 … 0.1
    gyro_noise: float | None = None  # rad/s/√Hz (default ADIS16355: 8.73e-4)
    accel_noise: float | None = None  # m/s²/√Hz (default 0.0181)
    gyro_bias_walk: float | None = None  # rad/s²/√Hz (default 1e-4)
    accel_bias_walk: float | None = None  # m/s³/√Hz (default 1e-3)
    pixel_noise: float | None = None  # px (default 0.5)
    accel_bias: tuple[float, float, float] | None = None  # initial, B, m/s²
    gyro_bias: tuple[float, float, float] | None = None  # initial, B, rad/s
    occlusions: list[Occlusion] = field(default_factory=list)
    spurious_rate: float = 0.0  # blobs per camera per frame
    slots: int = 4
    resolver_rate: float = 50.0  # Hz, rail only (0: none)
    gravity_in_rig: bool = True
    gravity: tuple[float, float, float] | None = None  # C (default [0, 9.81, 0])
    boot_banner: bool = True
    t0_us: int = 0  # device clock at the start (near 2**32 forces a wrap)
    imu_count_limit: int = 32767
    # Faults (seconds since the start; None: off). See the module docstring.
    device_reset_at: float | None = None  # the device restarts
    reset_gap: float = 0.2  # s without any frame while it reboots
    reset_t0_us: int = 0  # device clock when it is back
    reset_banner: bool = True  # False: no boot banner after the reset (seen by the clock alone)
    clock_jump_at: float | None = None  # the device clock jumps forward ...
    clock_jump_by: float = 0.0  # ... by this many seconds (> 0, at most 86400)
    saturate_from: float | None = None  # IMU counts at ±imu_count_limit on all axes ...
    saturate_duration: float = 0.0  # ... for this long
    blackout_from: float | None = None  # no blobs in any camera ...
    blackout_duration: float = 0.0  # ... for this long
    # An imperfect sensor unit (for the online calibration).
    camera_stamp_offset: float = 0.0  # s, CAMERA stamps − true exposure (|·| ≤ 0.05)
    rig_marker_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)  # m, B: the rig file's markers − the true ones
    rig: dict[str, Any] | str | None = None  # a rig file (dict or JSON text); default: the simulator's
    static: StaticParams = field(default_factory=StaticParams)
    rail: RailParams = field(default_factory=RailParams)
    sinusoid: SinusoidParams = field(default_factory=SinusoidParams)
    handheld: HandheldParams = field(default_factory=HandheldParams)

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if v is None:
                continue
            if f.name == "rig":
                d[f.name] = v
                continue
            d[f.name] = _clean(v)
        return d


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
    def from_core(cls, d: dict[str, Any], config: dict[str, Any] | None = None) -> "Scenario":
        names = {f.name for f in dataclasses.fields(cls)} - {"rig", "config"}
        kw = {k: d[k] for k in names if k in d}
        kw["stream"] = bytes(d["stream"])
        return cls(rig=json.loads(d["rig"]), config=dict(config or {}), **kw)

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
        with paths["tum"].open("w") as f:
            f.write("# oitrack simulated ground truth: t tx ty tz qx qy qz qw (IMU body in camera 0's frame)\n")
            for ti, pi, qi in zip(self.t[ok], self.p[ok], self.q[ok]):
                f.write(
                    f"{ti:.6f} {pi[0]:.9f} {pi[1]:.9f} {pi[2]:.9f} {qi[0]:.9f} {qi[1]:.9f} {qi[2]:.9f} {qi[3]:.9f}\n"
                )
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


def _core():
    from oitrack import _core

    return _core


def simulate(config: ScenarioConfig | dict[str, Any] | None = None, **overrides: Any) -> Scenario:
    """Run a scenario. ``config``: a :class:`ScenarioConfig`, or a dict with the same keys
    (nested dicts for the per-kind parameters). Keyword overrides replace fields.
    Raises ``ValueError`` naming a bad key or value."""
    if config is None:
        config = ScenarioConfig()
    if isinstance(config, ScenarioConfig):
        if overrides:
            config = dataclasses.replace(config, **overrides)
        d = config.to_dict()
    elif isinstance(config, dict):
        d = {**config, **overrides}
    else:
        raise ValueError(f"simulate: config must be a ScenarioConfig or a dict, not {type(config).__name__}")
    return Scenario.from_core(_core().simulate(d), d)


def default_rig(imu_rate: float = 250.0, camera_rate: float = 25.0) -> dict[str, Any]:
    """The simulator's default rig as a rig-file dict."""
    return json.loads(_core().sim_default_rig(imu_rate, camera_rate))


# --- CLI ----------------------------------------------------------------------


def _parse_occlusion(text: str) -> Occlusion:
    """``T0:T1[:MARKERS[:CAMERAS]]``, index lists comma-separated or ``all``."""
    parts = text.split(":")
    if not 2 <= len(parts) <= 4:
        raise argparse.ArgumentTypeError(f"bad --occlude {text!r}: expected T0:T1[:MARKERS[:CAMERAS]]")

    def idx(s: str) -> list[int] | None:
        s = s.strip()
        if s in ("", "all", "*"):
            return None
        try:
            return [int(x) for x in s.split(",")]
        except ValueError:
            raise argparse.ArgumentTypeError(f"bad index list {s!r} in --occlude {text!r}") from None

    try:
        t0, t1 = float(parts[0]), float(parts[1])
    except ValueError:
        raise argparse.ArgumentTypeError(f"bad times in --occlude {text!r}") from None
    return Occlusion(t0, t1, idx(parts[2]) if len(parts) > 2 else None, idx(parts[3]) if len(parts) > 3 else None)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", choices=[*KINDS, "broad"], default="rail", help="motion (default: rail)")
    parser.add_argument("--duration", type=float, default=None, help="seconds (default 30; broad: the whole trial)")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--out", required=True, help="output folder (stream.bin, rig.json, truth.tum, truth.npz)")
    parser.add_argument("--imu-rate", type=float, default=250.0, help="Hz (default 250)")
    parser.add_argument("--camera-rate", type=float, default=25.0, help="Hz (default 25)")
    parser.add_argument("--camera-phase", type=float, default=0.0, help="s, first exposure after the start")
    parser.add_argument("--readout-delay-ms", type=float, default=12.0, help="camera read-out delay, ms (0–100)")
    parser.add_argument("--spurious", type=float, default=0.0, help="spurious blobs per camera per frame")
    parser.add_argument("--pixel-noise", type=float, default=None, help="px (default 0.5)")
    parser.add_argument(
        "--occlude",
        type=_parse_occlusion,
        action="append",
        default=[],
        metavar="T0:T1[:MARKERS[:CAMERAS]]",
        help="hide markers (comma-separated indices, default all) from cameras for T0 <= t < T1; repeatable",
    )
    parser.add_argument("--no-gravity", action="store_true", help="leave gravity out of the rig (estimated at rest)")
    parser.add_argument("--t0-us", type=int, default=0, help="device clock at the start, µs")
    parser.add_argument("--broad-trial", default=None, help="BROAD HDF5 file (--scenario broad)")
    faults = parser.add_argument_group("faults (seconds since the start; synthetic scenarios only)")
    faults.add_argument("--reset-at", type=float, default=None, metavar="T",
                        help="the device restarts at T: silence, boot banner, seq and t_us start again")
    faults.add_argument("--reset-gap", type=float, default=0.2, metavar="S", help="reboot silence, s (default 0.2)")
    faults.add_argument("--reset-t0-us", type=int, default=0, metavar="US", help="device clock after the reset (default 0)")
    faults.add_argument("--no-reset-banner", action="store_true", help="no boot banner after the reset")
    faults.add_argument("--clock-jump", default=None, metavar="T:BY",
                        help="the device clock jumps forward by BY seconds at T")
    faults.add_argument("--saturate", default=None, metavar="T:D",
                        help="IMU counts pinned at their limit on all axes for D seconds from T")
    faults.add_argument("--blackout", default=None, metavar="T:D", help="no blobs in any camera for D seconds from T")
    faults.add_argument("--imu-count-limit", type=int, default=32767, help="IMU count range (default 32767)")


def _pair(text: str | None, flag: str) -> tuple[float, float] | tuple[None, float]:
    if text is None:
        return None, 0.0
    a, sep, b = text.partition(":")
    try:
        if not sep:
            raise ValueError
        return float(a), float(b)
    except ValueError:
        raise ValueError(f"{flag} {text!r}: expected two numbers T:X") from None


def run(args: argparse.Namespace) -> int:
    jump_at, jump_by = _pair(args.clock_jump, "--clock-jump")
    sat_from, sat_dur = _pair(args.saturate, "--saturate")
    black_from, black_dur = _pair(args.blackout, "--blackout")
    if args.scenario == "broad":
        if any(v is not None for v in (args.reset_at, jump_at, sat_from, black_from)):
            raise ValueError("the fault options go with the synthetic scenarios, not --scenario broad")
        if not args.broad_trial:
            raise ValueError("--scenario broad needs --broad-trial PATH (a BROAD .hdf5 file)")
        from oitrack import broad

        trial = broad.load_trial(args.broad_trial)
        if args.duration is not None:
            trial = trial.head(args.duration)
        sc = broad.to_stream(
            trial,
            seed=args.seed,
            camera_rate=args.camera_rate,
            camera_phase=args.camera_phase,
            readout_delay=args.readout_delay_ms / 1e3,
            spurious_rate=args.spurious,
            pixel_noise=0.5 if args.pixel_noise is None else args.pixel_noise,
            occlusions=args.occlude,
            t0_us=args.t0_us,
        )
    else:
        if args.broad_trial:
            raise ValueError("--broad-trial only goes with --scenario broad")
        cfg = ScenarioConfig(
            kind=args.scenario,
            duration=30.0 if args.duration is None else args.duration,
            seed=args.seed,
            imu_rate=args.imu_rate,
            camera_rate=args.camera_rate,
            camera_phase=args.camera_phase,
            readout_delay=args.readout_delay_ms / 1e3,
            spurious_rate=args.spurious,
            pixel_noise=args.pixel_noise,
            occlusions=list(args.occlude),
            gravity_in_rig=not args.no_gravity,
            t0_us=args.t0_us,
            imu_count_limit=args.imu_count_limit,
            device_reset_at=args.reset_at,
            reset_gap=args.reset_gap,
            reset_t0_us=args.reset_t0_us,
            reset_banner=not args.no_reset_banner,
            clock_jump_at=jump_at,
            clock_jump_by=jump_by,
            saturate_from=sat_from,
            saturate_duration=sat_dur,
            blackout_from=black_from,
            blackout_duration=black_dur,
        )
        sc = simulate(cfg)
    paths = sc.write(args.out)
    print(sc.summary())
    print("  wrote " + ", ".join(str(p) for p in paths.values()))
    return 0


__all__: Sequence[str] = [
    "Occlusion",
    "StaticParams",
    "RailParams",
    "SinusoidParams",
    "HandheldParams",
    "ScenarioConfig",
    "Scenario",
    "simulate",
    "default_rig",
    "add_arguments",
    "run",
]
