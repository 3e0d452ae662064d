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
