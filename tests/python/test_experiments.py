"""Tests of oitrack.analysis.experiments: the sinusoid fit, and the bandwidth claim of the paper.

The RIEKF, which integrates the 250 Hz IMU between camera frames, follows a
10–20 Hz motion with an amplitude ratio near 1 and a small phase delay;
optical tracking (25 Hz, pose held until the next frame) clearly lags.
"""
from __future__ import annotations

import importlib.util

import numpy as np
import pytest

from oitrack.analysis import experiments as ex


def _have(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except ModuleNotFoundError:
        return False


def _can_simulate_and_replay() -> bool:
    """oitrack.sim and oitrack.offline, and a _core built with their bindings."""
    from oitrack import _core

    return _have("oitrack.sim") and _have("oitrack.offline") and all(
        hasattr(_core, f) for f in ("simulate", "replay", "broad_to_stream"))


needs_sim = pytest.mark.skipif(not _can_simulate_and_replay(),
                               reason="needs oitrack.sim and oitrack.offline")


def test_fit_sinusoid_recovers_amplitude_and_phase() -> None:
    rng = np.random.default_rng(0)
    t = np.arange(0, 2, 0.004)
    x = 0.003 * np.sin(2 * np.pi * 15 * t + 0.7) + 0.01 + 0.002 * t + rng.normal(scale=1e-4, size=len(t))
    fit = ex.fit_sinusoid(t, x, 15.0)
    assert fit.amplitude == pytest.approx(0.003, rel=0.01)
    assert fit.phase == pytest.approx(0.7, abs=0.01)
    assert fit.residual_rms == pytest.approx(1e-4, rel=0.1)


def test_phase_delay_and_bandwidth_of_a_result() -> None:
    f = np.array([1.0, 10.0, 20.0, 40.0])
    r = ex.BandwidthResult("optical", f, np.array([1.0, 0.9, 0.6, 0.2]), -2 * np.pi * f * 0.02, 0.01 / f)
    assert np.allclose(r.delay, 0.02)
    assert r.bandwidth_3db() == 20.0
    assert ex.sine_amplitude(60.0) == pytest.approx(30.0 / (2 * np.pi * 60) ** 2)
    assert ex.sine_amplitude(0.5) == 0.02


def test_sweep_settings_is_one_at_a_time() -> None:
    base = {"pixel_noise": 0.5, "accel_bias_walk": 1e-3}
    s = ex.sweep_settings(base, ["pixel_noise", "accel_bias_walk"], [0.5, 1.0, 2.0])
    assert s[0] == base and len(s) == 5
    assert {"pixel_noise": 0.25, "accel_bias_walk": 1e-3} in s


@needs_sim
def test_riekf_follows_10_to_20_hz_where_optical_lags() -> None:
    bw = ex.bandwidth([10.0, 20.0], ("riekf", "optical"), cycles=15, min_duration=1.0, settle=0.5)
    riekf, optical = bw["riekf"], bw["optical"]
    for k, f in enumerate(riekf.freq):
        assert 0.85 < riekf.amplitude[k] < 1.15, f"RIEKF amplitude ratio at {f} Hz: {riekf.amplitude[k]:.3f}"
        assert abs(riekf.delay[k]) < 0.004, f"RIEKF phase delay at {f} Hz: {riekf.delay[k] * 1e3:.1f} ms"
    # optical tracking: the pose held for a 40 ms frame (and read out 12 ms late) lags by more than half a
    # frame; at 20 Hz, beyond the camera's Nyquist frequency, it keeps a quarter of the motion
    assert optical.delay[0] > 0.02 and optical.amplitude[0] < 0.85
    assert optical.delay[1] > 0.02 and optical.amplitude[1] < 0.5
    assert np.all(optical.delay > riekf.delay + 0.015)


def _tune(scores: list[float]) -> ex.TuneResult:
    base = {"pixel_noise": 0.5}
    settings = [{"pixel_noise": 0.25}, dict(base), {"pixel_noise": 1.0}]
    z = np.zeros((3, 1))
    return ex.TuneResult(settings, np.array(scores), z, z, z, ["rail"], base)


def test_tuning_best_must_beat_the_baseline():
    tr = _tune([1.0, 1.0, 1.3])  # a tie with the baseline: keep the baseline
    assert tr.baseline_index == 1 and tr.best == {"pixel_noise": 0.5} and not tr.beats_baseline
    tr = _tune([0.995, 1.0, 1.3])  # within 1 %: still the baseline
    assert tr.best_index == 1 and not tr.beats_baseline
    tr = _tune([0.95, 1.0, 1.3])
    assert tr.best == {"pixel_noise": 0.25} and tr.beats_baseline
    tr = _tune([1.2, np.inf, 1.1])  # the baseline gave no poses: the best of the others
    assert tr.best == {"pixel_noise": 1.0}
