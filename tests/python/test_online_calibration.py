"""The tracker's online calibration from Python: `Trajectory.calibration`,
`oitrack calibrate online` writing the camera time offset and the IMU
position back into the rig (from a rig 29 mm and 6 ms off), and refusing a
recording that cannot determine them."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from oitrack import _core
from oitrack.cli import main
from oitrack.offline import Trajectory, replay
from oitrack.sim import ScenarioConfig, simulate

OFFSET = np.array([0.020, -0.015, 0.015])  # m: the rig's markers − the true ones (29.2 mm)
STAMP = 0.006  # s: CAMERA stamps after the exposure


@pytest.fixture(scope="module")
def imperfect_unit(tmp_path_factory: pytest.TempPathFactory) -> dict:
    tmp = tmp_path_factory.mktemp("online")
    sc = simulate(ScenarioConfig(kind="handheld", duration=40.0, seed=6, camera_stamp_offset=STAMP,
                                 rig_marker_offset=tuple(OFFSET)))
    (tmp / "rig.json").write_text(json.dumps(sc.rig))
    (tmp / "rec.bin").write_bytes(sc.stream)
    return {"tmp": tmp, "sc": sc}


def _pos_rmse(traj: Trajectory, sc, t_from: float) -> float:
    idx = np.searchsorted(sc.t, traj.t - 1e-7)
    keep = (traj.t - sc.t[0] >= t_from) & (idx < len(sc.t))
    return float(np.sqrt(np.mean(np.sum((traj.p[keep] - sc.p[idx[keep]]) ** 2, axis=1))))


def test_trajectory_carries_the_calibration(imperfect_unit: dict) -> None:
    sc = imperfect_unit["sc"]
    traj = replay(sc.rig, sc.stream, calib_imu_position=True)
    assert traj.calibration.shape == (len(traj), 4) and traj.calibration_sigma.shape == (len(traj), 4)
    # The time offset converges to the stamp offset, the marker offset to −OFFSET.
    assert traj.calibration[-1, 0] == pytest.approx(STAMP, abs=5e-4)
    np.testing.assert_allclose(traj.calibration[-1, 1:], -OFFSET, atol=2e-3)
    # Its σ shrinks from the prior as the tool moves and turns.
    assert traj.calibration_sigma[-1, 0] < 0.1 * traj.calibration_sigma[0, 0]
    assert traj.calibration_sigma[-1, 1:].max() < 0.1 * traj.calibration_sigma[0, 1:].min()
    tracker = traj.stats["tracker"]
    assert tracker["calib_time_offset"] and tracker["calib_imu_position"]
    assert "online calibration: camera time offset" in tracker["summary"]
    # Both off: no columns. The default estimates both.
    plain = replay(sc.rig, sc.stream, calib_time_offset=False, calib_imu_position=False)
    assert plain.calibration.shape == (0, 4)
    assert not plain.stats["tracker"]["calib_imu_position"]
    assert replay(sc.rig, sc.stream).stats["tracker"]["calib_imu_position"]


def test_the_calibration_waits_for_a_converged_track(imperfect_unit: dict) -> None:
    """Until the initialised track has converged (five corrections at least,
    before its first OK pose), the time offset and the IMU position are held
    at the rig's, with their prior σ; then they are estimated."""
    sc = imperfect_unit["sc"]
    traj = replay(sc.rig, sc.stream)
    first_ok = int(np.argmax(traj.status == 0))
    c = traj.calibration
    # Held: they move by µs and µm at most.
    released = int(np.argmax((np.abs(c[:, 0]) > 1e-5) | np.any(np.abs(c[:, 1:]) > 1e-5, axis=1)))
    assert 0 < released <= first_ok
    assert traj.t[released] - traj.t[0] >= 4 / 25.0  # not before five camera frames
    priors = np.tile([0.01, 0.02, 0.02, 0.02], (released, 1))
    np.testing.assert_allclose(traj.calibration_sigma[:released], priors, rtol=1e-3)
    # 29 mm off: it moves at once (the time offset once the tool moves fast enough to show it).
    assert np.abs(c[released:released + 250, 1:]).max() > 1e-3


def test_the_time_offset_learns_nothing_at_rest() -> None:
    """The rail rests for its first 2 s: the time offset stays at its prior
    (σ 10 ms) there, however long the track has converged, and is found once
    the carriage moves (stamps 5 ms late)."""
    sc = simulate(ScenarioConfig(kind="rail", duration=8.0, seed=321, camera_stamp_offset=0.005))
    traj = replay(sc.rig, sc.stream)
    idx = np.minimum(np.searchsorted(sc.t, traj.t - 1e-7), len(sc.t) - 1)
    speed = np.linalg.norm(np.asarray(sc.v)[idx], axis=1)
    rest = np.flatnonzero(np.cumsum(speed > 1e-3) == 0)  # before the first motion
    assert len(rest) > 250 and np.all(traj.status[rest[-100:]] == 0)
    np.testing.assert_allclose(traj.calibration[rest, 0], 0.0, atol=1e-6)
    np.testing.assert_allclose(traj.calibration_sigma[rest, 0], 0.01, rtol=1e-3)
    assert traj.calibration[-1, 0] == pytest.approx(0.005, abs=1.5e-3)
    assert traj.calibration_sigma[-1, 0] < 2e-3


def test_calibrate_online_writes_the_rig_back(imperfect_unit: dict, capsys: pytest.CaptureFixture[str]) -> None:
    tmp, sc = imperfect_unit["tmp"], imperfect_unit["sc"]
    out = tmp / "calibrated.json"
    rc = main(["calibrate", "online", "--rig", str(tmp / "rig.json"), "--recording", str(tmp / "rec.bin"),
               "--out", str(out)])
    text = capsys.readouterr().out
    assert rc == 0, text
    assert "camera time offset" in text and "markers moved by" in text
    rig = json.loads(out.read_text())
    _core.rig_validate(out.read_text(), str(out))
    assert rig["camera"]["time_offset"] == pytest.approx(STAMP, abs=5e-4)
    true_markers = np.array(sc.rig["markers"]) - OFFSET
    err = np.linalg.norm(np.array(rig["markers"]) - true_markers, axis=1)
    assert err.max() < 2e-3, err
    assert rig["calibration"]["online"]["method"] == "online"
    # The calibrated rig tracks without the online calibration as well as the
    # nominal one with it, and far better than the nominal one without.
    plain_nominal = replay(sc.rig, sc.stream, calib_time_offset=False)
    plain_calibrated = replay(rig, sc.stream, calib_time_offset=False)
    e_nom, e_cal = _pos_rmse(plain_nominal, sc, 5.0), _pos_rmse(plain_calibrated, sc, 5.0)
    print(f"hand-held, rig 29.2 mm / 6 ms off, online calibration off: RMSE {e_nom * 1e3:.2f} mm with the nominal rig, "
          f"{e_cal * 1e3:.2f} mm with the rig `calibrate online` wrote")
    assert e_cal < 2e-3 and e_nom > 10e-3


def test_calibrate_online_raises_a_pixel_noise_the_blobs_exceed(tmp_path: Path,
                                                                 capsys: pytest.CaptureFixture[str]) -> None:
    # Blobs of 0.7 px, the rig saying 0.5: the rig written back says what the
    # blobs showed; as the rig says (0.5 px blobs), it is kept; the flag leaves it.
    for blobs, expect in ((0.5, 0.5), (0.7, 0.7)):
        sc = simulate(ScenarioConfig(kind="handheld", duration=20.0, seed=3, pixel_noise=blobs))
        rig = dict(sc.rig, camera=dict(sc.rig["camera"], pixel_noise=0.5))
        (tmp_path / "rig.json").write_text(json.dumps(rig))
        (tmp_path / "rec.bin").write_bytes(sc.stream)
        out = tmp_path / f"out{blobs}.json"
        rc = main(["calibrate", "online", "--rig", str(tmp_path / "rig.json"), "--recording",
                   str(tmp_path / "rec.bin"), "--out", str(out), "--no-time-offset", "--no-imu-position"])
        text = capsys.readouterr().out
        assert rc == 0, text
        written = json.loads(out.read_text())
        assert written["camera"]["pixel_noise"] == pytest.approx(expect, abs=0.04), text
        assert ("as the blobs showed it" in text) == (blobs > 0.5), text
        if blobs > 0.5:
            assert written["calibration"]["online"]["nominal_pixel_noise"] == 0.5
            # Tracked with the written figure, the blobs' noise needs no widening.
            again = replay(written, sc.stream)
            assert again.stats["tracker"]["blob_noise_used_px"] == written["camera"]["pixel_noise"]
    rc = main(["calibrate", "online", "--rig", str(tmp_path / "rig.json"), "--recording", str(tmp_path / "rec.bin"),
               "--out", str(tmp_path / "kept.json"), "--no-imu-position", "--no-pixel-noise"])
    assert rc == 0, capsys.readouterr().err  # the 0.7 px recording, the time offset alone
    assert json.loads((tmp_path / "kept.json").read_text())["camera"]["pixel_noise"] == 0.5


def test_calibrate_online_refuses_what_the_recording_cannot_tell(tmp_path: Path,
                                                                 capsys: pytest.CaptureFixture[str]) -> None:
    # At rest nothing is observable: nothing is written, and the message says what to record.
    sc = simulate(ScenarioConfig(kind="static", duration=6.0, seed=2))
    rig_path = tmp_path / "rig.json"
    before = json.dumps(sc.rig)
    rig_path.write_text(before)
    (tmp_path / "rest.bin").write_bytes(sc.stream)
    rc = main(["calibrate", "online", "--rig", str(rig_path), "--recording", str(tmp_path / "rest.bin")])
    err = capsys.readouterr().err
    assert rc != 0
    assert "not written" in err and "record the tool moving" in err and "turning about several axes" in err
    assert rig_path.read_text() == before


def test_poses_in_the_marker_frame_are_ok_before_the_imu_position_is_known(imperfect_unit: dict) -> None:
    """With `pose_in_marker_frame` (the default) the pose is of the frame the rig's
    markers define, which the cameras fix from the first frames, while the IMU's own
    origin stays as uncertain as its prior until the tool has turned: so the
    IMU-frame poses of the first seconds are not OK, the marker-frame ones are
    (and both are right where they are OK)."""
    from scipy.spatial.transform import Rotation

    sc = imperfect_unit["sc"]
    imu = replay(sc.rig, sc.stream, pose_in_marker_frame=False)
    mk = replay(sc.rig, sc.stream)
    assert mk.in_marker_frame and not imu.in_marker_frame
    for tr, frame in ((imu, "IMU"), (mk, "marker")):
        j = np.minimum(np.searchsorted(sc.t, tr.t - 1e-7), len(sc.t) - 1)
        # The rig's marker origin is where the IMU frame has −OFFSET.
        origin = sc.p[j] - Rotation.from_quat(sc.q[j]).apply(OFFSET)
        e_origin = np.linalg.norm(tr.marker_origin() - origin, axis=1)
        e_imu = np.linalg.norm(tr.imu_origin() - sc.p[j], axis=1)
        t = tr.t - sc.t[0]
        first, rest = t < 2.0, t >= 2.0
        ok = tr.status == 0
        print(f"\n[{frame} frame] OK {100 * ok[first].mean():.1f} % in the first 2 s, {100 * ok[rest].mean():.1f} % "
              f"after; marker-origin RMSE after 2 s {np.sqrt(np.mean(e_origin[rest] ** 2)) * 1e3:.2f} mm, IMU-origin "
              f"RMSE after 20 s {np.sqrt(np.mean(e_imu[t >= 20] ** 2)) * 1e3:.2f} mm")
        assert np.sqrt(np.mean(e_origin[rest] ** 2)) < 1.5e-3
        assert np.sqrt(np.mean(e_imu[t >= 20] ** 2)) < 3e-3
        # OK vouches for σ ≤ 3 mm per axis (ok_sigma_p): the IMU origin, still
        # settling, within 3σ; the marker origin within the 5 mm of the issue.
        worst = (e_origin if frame == "marker" else e_imu)[ok]
        assert worst.max() < (5e-3 if frame == "marker" else 9e-3)
    assert (imu.status[(imu.t - sc.t[0]) < 1.0] != 0).all()
    assert (mk.status[(mk.t - sc.t[0]) >= 2.0] == 0).mean() >= 0.99
    assert np.allclose(mk.p, mk.marker_origin()) and not np.allclose(imu.p, imu.marker_origin())


@pytest.mark.parametrize("jump", [10.0, 3600.0])
def test_the_calibration_survives_a_clock_jump_and_a_device_reset(jump: float) -> None:
    """A clock jump (10 s) or a device reset (an hour: taken as one) holds the
    pose and re-initialises with the learned calibration, whose time offset
    and IMU position are correlated by then: the joint covariance must stay
    positive definite (a cross-covariance with the IMU position alone made it
    indefinite, and the re-initialisation failed), and the track OK again."""
    sc = simulate(ScenarioConfig(kind="rail", duration=14.0, seed=9, clock_jump_at=6.0, clock_jump_by=jump))
    traj = replay(sc.rig, sc.stream)
    # From 2 s after the jump (output time jumps with the IMU clock).
    k = int(np.argmax(np.diff(traj.t) > 1.0)) + 1 if jump < 1000 else int(np.argmax(traj.t - traj.t[0] > 6.0))
    after = traj.t > traj.t[k] + 2.0
    assert after.sum() > 1000
    assert (traj.status[after] == 0).mean() >= 0.98
    sd = traj.calibration_sigma[-1]
    assert np.isfinite(sd).all() and (sd > 0).all()
    assert abs(traj.calibration[-1, 0]) < 3 * sd[0] + 1e-3  # no time offset in this unit
