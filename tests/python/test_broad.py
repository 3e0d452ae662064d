"""BROAD trials → streams: the conversion keeps the real IMU consistent with
the optical truth (as the BROAD README checks it) and the cameras see it."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from oitrack import _core

FAST = "15_undisturbed_fast_translation_A.hdf5"


def _rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    u, w = q[..., :3], q[..., 3:4]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def _smooth(x: np.ndarray, n: int) -> np.ndarray:
    k = np.ones(n) / n
    return np.stack([np.convolve(x[:, i], k, mode="same") for i in range(x.shape[1])], axis=1)


@pytest.fixture(scope="module")
def fast_trial(broad_dir: Path):
    pytest.importorskip("h5py", reason="h5py is needed to read BROAD trials")
    from oitrack import broad

    path = broad_dir / FAST
    if not path.is_file():
        pytest.skip(f"BROAD trial {path} is absent")
    return broad.load_trial(path)


@pytest.fixture(scope="module")
def fast_scenario(fast_trial):
    from oitrack import broad

    # 40 s: the rest phase and the first fast strokes.
    return broad.to_stream(fast_trial.head(60.0), seed=2)


def test_load_trial(fast_trial) -> None:
    tr = fast_trial
    assert abs(tr.rate - 285.714) < 0.01
    n = len(tr)
    assert tr.gyr.shape == (n, 3) and tr.acc.shape == (n, 3) and tr.opt_quat.shape == (n, 4)
    assert tr.movement.dtype == bool and tr.movement.any()
    ok = np.isfinite(tr.opt_quat).all(axis=1)
    np.testing.assert_allclose(np.linalg.norm(tr.opt_quat[ok], axis=1), 1.0, atol=1e-6)
    # At rest, z up: about +9.8 on the accelerometer's z.
    r = tr.rest_slice()
    assert 9.5 < tr.acc[r, 2].mean() < 10.1
    noise = tr.rest_noise()
    assert 0.5e-4 < noise["gyro_noise"] < 3e-4 and 1e-3 < noise["accel_noise"] < 6e-3


def test_the_optical_clock_offset_is_found_from_the_data(fast_trial) -> None:
    # The BROAD README: the optical clock is about one sample off the IMU's.
    # Delaying the optical poses by two more samples moves it by 2 / rate.
    import dataclasses

    from oitrack import broad

    dt = broad.optical_clock_offset(fast_trial)
    assert abs(dt) < 2.0 / fast_trial.rate
    nan = np.full((2, 4), np.nan)
    late = dataclasses.replace(fast_trial, opt_quat=np.concatenate([nan, fast_trial.opt_quat[:-2]]))
    assert broad.optical_clock_offset(late) - dt == pytest.approx(2.0 / fast_trial.rate, abs=0.2 / fast_trial.rate)
    empty = dataclasses.replace(fast_trial, opt_quat=np.full_like(fast_trial.opt_quat, np.nan))
    with pytest.raises(ValueError, match="no two consecutive optical samples"):
        broad.optical_clock_offset(empty)


def test_imu_agrees_with_the_optical_truth(fast_scenario, fast_trial) -> None:
    """R·acc + g against the second derivative of position, per axis, both
    smoothed over ~70 ms (the README's check), on the decoded stream."""
    sc = fast_scenario
    d = _core.decode(sc.stream, 2)
    assert d["stats"]["late_dropped"] == 0 and d["stats"]["crc_errors"] == 0
    assert len(d["imu_t"]) == len(sc.t)
    acc = np.asarray(d["imu_accel"], float) * sc.rig["imu"]["accel_scale"]
    q = sc.q
    ok = np.isfinite(q).all(axis=1) & np.isfinite(sc.p).all(axis=1)
    qq = np.where(ok[:, None], q, [0, 0, 0, 1])
    a_imu = _rotate(qq, acc) + sc.gravity
    fs = fast_trial.rate
    p = np.where(ok[:, None], sc.p, 0.0)
    d2 = np.zeros_like(p)
    d2[1:-1] = (p[2:] - 2 * p[1:-1] + p[:-2]) * fs * fs
    good = ok.copy()
    good[1:-1] &= ok[2:] & ok[:-2]
    good[[0, -1]] = False
    n = 21
    a_s, d_s = _smooth(a_imu, n), _smooth(np.where(good[:, None], d2, 0.0), n)
    near_bad = np.convolve((~good).astype(float), np.ones(n), mode="same") > 0
    sel = fast_trial.head(60.0).movement & ~near_bad
    assert sel.sum() > 5000
    for k in range(3):
        c = np.corrcoef(a_s[sel, k], d_s[sel, k])[0, 1]
        assert c >= 0.99, f"axis {k}: correlation {c:.4f}"
    # Fast enough to matter, and nothing saturated with the chosen scales.
    assert np.abs(a_imu[sel]).max() > 10.0
    assert sc.saturated_samples == 0
    assert sc.rig["gravity"] == pytest.approx([0.0, 9.81, 0.0])


def test_cameras_see_the_motion(fast_scenario) -> None:
    sc = fast_scenario
    d = _core.decode(sc.stream, 2)
    assert len(d["camera_t"]) == len(sc.camera_t)
    # 25 Hz against 285.714 Hz: camera times fall between IMU samples.
    assert abs(np.median(np.diff(sc.camera_t)) - 0.04) < 1e-6
    frac = np.modf((sc.camera_t - sc.t[0]) * 2000.0 / 7.0)[0]
    assert ((frac > 0.01) & (frac < 0.99)).mean() > 0.5
    ok = np.isfinite(sc.camera_p).all(axis=1)
    assert ok.mean() > 0.98
    # Every marker in both cameras whenever the optical pose is known.
    per_frame = np.bincount(sc.obs_frame[sc.obs_marker >= 0], minlength=len(sc.camera_t))
    assert (per_frame[ok] == 6).mean() > 0.99
    assert (per_frame[~ok] == 0).all()
    blobs = np.asarray(d["camera_blobs"])
    sel = sc.obs_slot >= 0
    np.testing.assert_array_equal(blobs[sc.obs_frame[sel], sc.obs_camera[sel], sc.obs_slot[sel], :2], sc.obs_px[sel])
    # Truth is the optical pose moved into C.
    tr_p = sc.p[np.isfinite(sc.p).all(axis=1)]
    assert tr_p[:, 2].min() > 0.5


def test_broad_cli(tmp_path: Path, broad_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("h5py", reason="h5py is needed to read BROAD trials")
    import argparse

    from oitrack import sim

    path = broad_dir / FAST
    if not path.is_file():
        pytest.skip(f"BROAD trial {path} is absent")
    parser = argparse.ArgumentParser()
    sim.add_arguments(parser)
    rc = sim.run(parser.parse_args(["--scenario", "broad", "--broad-trial", str(path), "--duration", "5",
                                    "--out", str(tmp_path)]))
    assert rc == 0
    assert "BROAD trial 15_undisturbed_fast_translation_A" in capsys.readouterr().out
    assert (tmp_path / "truth.tum").is_file()



@pytest.mark.parametrize("file", [FAST, "09_undisturbed_fast_rotation_with_breaks_B.hdf5"])
def test_a_model_imu_reads_the_smoothed_pose(broad_dir: Path, file: str) -> None:
    """BroadTrial.with_model_imu: integrating its noiseless gyro and
    accelerometer over 5 s of fast strokes reproduces its own pose (the
    model holds exactly), gaps stay gaps, and the noise it adds has the
    asked densities."""
    pytest.importorskip("h5py", reason="h5py is needed to read BROAD trials")
    from scipy.spatial.transform import Rotation

    from oitrack import broad

    if not (broad_dir / file).is_file():
        pytest.skip(f"BROAD trial {broad_dir / file} is absent")
    src = broad.load_trial(broad_dir / file).head(60.0)
    m = src.with_model_imu(gyro_noise=0.0, accel_noise=0.0)
    assert m.gyr.shape == src.gyr.shape and np.isfinite(m.gyr).all() and np.isfinite(m.acc).all()
    seen = np.isfinite(src.opt_pos).all(axis=1) & np.isfinite(src.opt_quat).all(axis=1)
    assert (np.isfinite(m.opt_pos).all(axis=1) == seen).all() and (np.isfinite(m.opt_quat).all(axis=1) == seen).all()
    assert np.sqrt(np.mean((m.opt_pos[seen] - src.opt_pos[seen]) ** 2)) < 3e-4  # the same motion, smoothed
    fast = (np.linalg.norm(src.gyr, axis=1) > 2.0) | (np.abs(np.linalg.norm(src.acc, axis=1) - 9.81) > 5.0)
    start = int(np.argmax(fast)) - int(0.5 * m.rate)  # the first fast stroke
    seg = slice(start, start + int(5.0 * m.rate))
    assert np.isfinite(m.opt_pos[seg]).all()
    # Fast enough to matter: 09 turns, 15 accelerates.
    assert max(np.abs(src.gyr[seg]).max() / 2.0, np.abs(src.acc[seg] - src.acc[seg].mean(axis=0)).max() / 5.0) > 1.0
    dt = 1.0 / m.rate
    r = Rotation.from_quat(m.opt_quat[seg])
    # Attitude: the trapezoidal rate between samples.
    att = [r[0]]
    for wk in 0.5 * (m.gyr[seg][:-1] + m.gyr[seg][1:]):
        att.append(att[-1] * Rotation.from_rotvec(wk * dt))
    drift = np.degrees((Rotation.concatenate(att) * r.inv()).magnitude())
    assert drift.max() < 0.1, f"attitude drift {drift.max():.3f} deg"
    # Position: a = R f + g, integrated twice (trapezoidal) over 0.5 s pieces.
    p, a = m.opt_pos[seg], r.apply(m.acc[seg]) + np.array([0.0, 0.0, -9.81])
    n = int(0.5 * m.rate)
    worst = 0.0
    for k0 in range(1, len(p) - n, n):
        v, x = (p[k0 + 1] - p[k0 - 1]) / (2 * dt), p[k0].copy()
        for k in range(k0, k0 + n):
            x = x + v * dt + (2.0 * a[k] + a[k + 1]) / 6.0 * dt * dt
            v = v + 0.5 * (a[k] + a[k + 1]) * dt
        worst = max(worst, float(np.linalg.norm(x - p[k0 + n])))
    assert worst < 5e-4, f"position after 0.5 s off by {worst * 1e3:.2f} mm"
    # The noise: the rest phase's densities are what was asked.
    noisy = src.with_model_imu(seed=3, gyro_noise=2e-4, accel_noise=4e-3).rest_noise()
    assert noisy["gyro_noise"] == pytest.approx(2e-4, rel=0.1)
    assert noisy["accel_noise"] == pytest.approx(4e-3, rel=0.1)
