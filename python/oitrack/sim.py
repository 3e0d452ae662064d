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
import json
from typing import Any, Literal, Sequence

from oitrack import _core
from oitrack._core import HandheldParams, Occlusion, RailParams, ScenarioConfig, SinusoidParams, StaticParams
from oitrack.scenario import Scenario

Kind = Literal["static", "rail", "sinusoid", "handheld"]
KINDS: tuple[str, ...] = ("static", "rail", "sinusoid", "handheld")

# The configuration is the C++ one (sim/scenario.hpp), bound as typed records:
# each field is declared once, in bindings/bind_sim.cpp; ``None`` means the
# engine's default (the rig's noise figures, random initial biases like the
# paper's Fig. 2, ...). ``ScenarioConfig(kind="rail", duration=5.0)``,
# ``cfg.rail.half_length = 0.2``, ``ScenarioConfig.fields``, ``cfg.to_dict()``,
# ``ScenarioConfig.from_dict(d)``, ``cfg.replace(seed=2)``. Occlusion(t0, t1,
# markers=None, cameras=None) hides markers from cameras for t0 <= t < t1
# (seconds since the start); masks None (all), index lists or int bit masks.


def simulate(config: ScenarioConfig | dict[str, Any] | None = None, **overrides: Any) -> Scenario:
    """Run a scenario. ``config``: a :class:`ScenarioConfig`, or a dict with the same keys
    (nested dicts for the per-kind parameters). Keyword overrides replace fields.
    Raises ``ValueError`` naming a bad key or value."""
    cfg: ScenarioConfig
    if config is None:
        cfg = ScenarioConfig()
    elif isinstance(config, dict):
        cfg = ScenarioConfig.from_dict(config)
    elif isinstance(config, ScenarioConfig):
        cfg = config
    else:
        raise ValueError(f"simulate: config must be a ScenarioConfig or a dict, not {type(config).__name__}")
    if overrides:
        cfg = cfg.replace(**overrides)
    return Scenario.from_core(_core.simulate(cfg), cfg.to_dict())


def default_rig(imu_rate: float = 250.0, camera_rate: float = 25.0) -> dict[str, Any]:
    """The simulator's default rig as a rig-file dict."""
    return dict(json.loads(_core.sim_default_rig(imu_rate, camera_rate)))


# --- CLI ----------------------------------------------------------------------


def _parse_occlusion(text: str) -> Any:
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
