"""oitrack.replay: the API (types, shapes, inputs, errors), the CLI, robustness."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from oitrack.offline import (
    FILTERS,
    FLAG_COASTING,
    FLAG_JUST_INITIALISED,
    PoseStatus,
    StatusReason,
    Trajectory,
    replay,
    tracker_defaults,
)
from oitrack.sim import ScenarioConfig, simulate


@pytest.fixture(scope="module")
def short_rail() -> Any:
    return simulate(ScenarioConfig(kind="rail", duration=6.0, seed=41))


def test_returns_a_typed_trajectory(short_rail: Any) -> None:
    tr = replay(short_rail.rig, short_rail.stream)
    assert isinstance(tr, Trajectory)
    n = len(tr)
    assert n > 0.9 * len(short_rail.t)
    for name, shape in (("t", (n,)), ("p", (n, 3)), ("q", (n, 4)), ("v", (n, 3)), ("accel_bias", (n, 3)),
                        ("gyro_bias", (n, 3)), ("cov_diag", (n, 15)), ("flags", (n,)), ("w_body", (n, 3)),
                        ("accel", (n, 3))):
        a = getattr(tr, name)
        assert isinstance(a, np.ndarray), name
        assert a.shape == shape, name
        assert a.flags["C_CONTIGUOUS"], name
        assert np.isfinite(a).all(), name
    assert tr.t.dtype == np.float64 and tr.flags.dtype == np.uint32
    assert np.all(np.diff(tr.t) > 0)
    np.testing.assert_allclose(np.linalg.norm(tr.q, axis=1), 1.0, atol=1e-9)
    assert (tr.cov_diag > 0).all()
    assert tr.flags[0] & FLAG_JUST_INITIALISED
    assert tr.stats["filter"] == "riekf"
    assert tr.stats["tracker"]["poses"] == n
    assert tr.stats["decoder"]["frames"]["imu"] == len(short_rail.t)
    assert "summary" in tr.stats["tracker"] and "summary" in tr.stats["decoder"]
    assert len(tr.resolver_t) == len(short_rail.resolver_t)


def test_quaternion_is_scalar_last(short_rail: Any) -> None:
    tr = replay(short_rail.rig, short_rail.stream)
    idx = np.searchsorted(short_rail.t, tr.t - 1e-7)
    dots = np.abs(np.sum(tr.q * short_rail.q[idx], axis=1))
    assert np.median(dots) > 0.99999
    # The truth's attitude is far from the identity, so a scalar-first array would not match.
    assert np.abs(short_rail.q[:, 3]).max() < 0.9


def test_every_pose_is_an_imu_time_after_initialisation(short_rail: Any) -> None:
    tr = replay(short_rail.rig, short_rail.stream)
    idx = np.searchsorted(short_rail.t, tr.t - 1e-7)
    np.testing.assert_allclose(short_rail.t[idx], tr.t, atol=1e-6)
    # Contiguous from the first pose on: one row per IMU frame.
    assert len(tr) == len(short_rail.t) - idx[0]
    assert tr.t[0] >= tr.stats["tracker"]["init_time"]


@pytest.mark.parametrize("kind", ["path", "text", "dict"])
def test_rig_as_path_text_or_dict(short_rail: Any, tmp_path: Path, kind: str) -> None:
    rig: Any = short_rail.rig
    if kind == "path":
        rig = tmp_path / "rig.json"
        rig.write_text(json.dumps(short_rail.rig))
        rig = str(rig)
    elif kind == "text":
        rig = json.dumps(short_rail.rig)
    tr = replay(rig, short_rail.stream)
    ref = replay(short_rail.rig, short_rail.stream)
    np.testing.assert_array_equal(tr.p, ref.p)


@pytest.mark.parametrize("kind", ["path", "pathlib", "bytes", "bytearray", "memoryview", "numpy"])
def test_source_as_path_or_bytes(short_rail: Any, tmp_path: Path, kind: str) -> None:
    stream = short_rail.stream
    f = tmp_path / "stream.bin"
    f.write_bytes(stream)
    src: Any = {
        "path": str(f),
        "pathlib": f,
        "bytes": stream,
        "bytearray": bytearray(stream),
        "memoryview": memoryview(stream),
        "numpy": np.frombuffer(stream, dtype=np.uint8),
    }[kind]
    tr = replay(short_rail.rig, src)
    assert len(tr) == len(replay(short_rail.rig, stream))


@pytest.mark.parametrize("filt", FILTERS)
def test_every_filter_runs(short_rail: Any, filt: str) -> None:
    tr = replay(short_rail.rig, short_rail.stream, filt)
    assert len(tr) > 0.9 * len(short_rail.t)
    assert np.isfinite(tr.p).all() and np.isfinite(tr.q).all()
    assert tr.stats["filter"] == filt
    idx = np.searchsorted(short_rail.t, tr.t - 1e-7)
    err = np.linalg.norm(tr.p - short_rail.p[idx], axis=1)
    assert np.sqrt(np.mean(err[len(err) // 2:] ** 2)) < 0.02


def test_options_are_passed_and_checked(short_rail: Any) -> None:
    d = tracker_defaults()
    assert d["history_s"] == pytest.approx(0.15)
    assert d["filter"] == "riekf"
    tr = replay(short_rail.rig, short_rail.stream, coast_after_s=0.01)
    assert (tr.flags & FLAG_COASTING).any()
    with pytest.raises(ValueError, match="unknown tracker option 'no_such_option'"):
        replay(short_rail.rig, short_rail.stream, no_such_option=1.0)
    with pytest.raises(ValueError, match="gate_chi2"):
        replay(short_rail.rig, short_rail.stream, gate_chi2="big")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="unknown filter"):
        replay(short_rail.rig, short_rail.stream, "kalman")


def test_bad_inputs_raise_with_a_sentence(short_rail: Any, tmp_path: Path) -> None:
    bad = dict(short_rail.rig)
    bad["markers"] = bad["markers"][:2]
    with pytest.raises(ValueError, match="markers"):
        replay(bad, short_rail.stream)
    with pytest.raises(OSError):
        replay(short_rail.rig, tmp_path / "missing.bin")
    with pytest.raises(OSError):
        replay(str(tmp_path / "missing_rig.json"), short_rail.stream)


def test_damaged_and_empty_streams_never_crash(short_rail: Any) -> None:
    assert len(replay(short_rail.rig, b"")) == 0
    rng = np.random.default_rng(5)
    data = bytearray(short_rail.stream)
    flips = rng.integers(0, len(data), size=len(data) // 200)
    for i in flips:
        data[i] ^= 0xFF
    tr = replay(short_rail.rig, bytes(data))
    assert np.isfinite(tr.p).all() and np.isfinite(tr.q).all() and np.isfinite(tr.cov_diag).all()
    assert tr.stats["decoder"]["crc_errors"] > 0
    noise = rng.integers(0, 256, size=200_000, dtype=np.uint8)
    assert np.isfinite(replay(short_rail.rig, noise).p).all()


def test_records_associations(short_rail: Any) -> None:
    tr = replay(short_rail.rig, short_rail.stream, record_associations=True)
    a = tr.associations
    assert a is not None
    assert set(a) == {"t", "marker", "camera", "px", "source"}
    assert len(a["t"]) > 100 and a["px"].shape == (len(a["t"]), 2)
    assert replay(short_rail.rig, short_rail.stream).associations is None


def test_gravity_is_estimated_at_rest_when_the_rig_has_none() -> None:
    sc = simulate(ScenarioConfig(kind="rail", duration=5.0, seed=43, gravity_in_rig=False))
    assert "gravity" not in sc.rig
    tr = replay(sc.rig, sc.stream)
    st = tr.stats["tracker"]
    assert st["gravity_estimated"]
    assert tr.t[0] - sc.t[0] >= 1.0  # no pose before the rest is confirmed
    g = np.asarray(st["gravity"])
    assert abs(np.linalg.norm(g) - 9.81) < 0.8
    assert np.degrees(np.arccos(g @ sc.gravity / np.linalg.norm(g) / np.linalg.norm(sc.gravity))) < 5.0


def test_a_near_symmetric_tool_without_gravity_never_rests_on_a_coin_toss() -> None:
    # Three LEDs about 120° apart and one raised in the middle, 5 cm across at
    # 2 px, the rig without gravity: most frames are ambiguous. A lone unique
    # frame during the rest (the wrong labeling, 120° off) used to fix the
    # gravity estimate, and with it the track: 157 OK poses 120° off. Now the
    # rest needs its pose on four times as many frames as it left ambiguous;
    # no pose, and the warning says what is missing.
    from oitrack.sim import default_rig

    rig = default_rig()
    rig["markers"] = [[0.03, 0.0, 0.0], [-0.02, 0.025, 0.0], [-0.015, -0.03, 0.0], [0.0, 0.0, 0.012]]
    cfg = ScenarioConfig(kind="rail", duration=8.0, seed=4, gravity_in_rig=False, pixel_noise=2.0,
                         accel_bias=[0.0, 0.0, 0.0])
    cfg.rig = rig
    sc = simulate(cfg)
    tr = replay(sc.rig, sc.stream)
    ok = tr.status == 0
    if ok.any():
        assert _attitude_error_deg(sc, tr)[ok].max() < 5.0
    else:
        assert any("the rig has no gravity" in w for w in tr.warnings), tr.warnings
    assert not tr.stats["tracker"]["gravity_in_rig"]


def test_to_tum_and_cli(short_rail: Any, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from oitrack.cli import main

    rig = tmp_path / "rig.json"
    rig.write_text(json.dumps(short_rail.rig))
    stream = tmp_path / "stream.bin"
    stream.write_bytes(short_rail.stream)
    out = tmp_path / "traj.tum"
    assert main(["replay", "--rig", str(rig), "--input", str(stream), "--filter", "riekf", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "poses" in err and "frames: imu" in err
    lines = out.read_text().splitlines()
    body = [ln for ln in lines if not ln.startswith("#")]
    ref = replay(short_rail.rig, short_rail.stream)
    assert len(body) == len(ref)
    cols = np.loadtxt(out)
    assert cols.shape == (len(ref), 8)
    np.testing.assert_allclose(cols[:, 0], ref.t, atol=1e-6)
    np.testing.assert_allclose(cols[:, 1:4], ref.p, atol=1e-8)
    np.testing.assert_allclose(cols[:, 4:8], ref.q, atol=1e-8)
    assert all(len(ln.split()[0].split(".")[1]) >= 6 for ln in body[:10])
    # Options and error paths of the CLI.
    assert main(["replay", "--rig", str(rig), "--input", str(stream), "--out", str(out), "-O", "history_s=0.2",
                 "--quiet"]) == 0
    assert main(["replay", "--rig", str(tmp_path / "nope.json"), "--input", str(stream), "--out", str(out)]) == 2
    assert "nope.json" in capsys.readouterr().err


# --- pose status ---------------------------------------------------------------


def test_pose_status_is_a_typed_enum() -> None:
    import enum

    import oitrack

    assert issubclass(PoseStatus, enum.IntEnum) and oitrack.PoseStatus is PoseStatus
    assert [(s.name, int(s)) for s in PoseStatus] == [("OK", 0), ("COASTING", 1), ("INVALID", 2)]
    assert issubclass(StatusReason, enum.IntFlag)
    assert int(StatusReason.COASTING) == 1 and int(StatusReason.DEVICE_RESET) == 1 << 5
    assert int(StatusReason.INCONSISTENT) == 1 << 9 and int(StatusReason.MISCALIBRATED) == 1 << 12
    assert StatusReason.SATURATED | StatusReason.CLOCK_JUMP == (1 << 2) | (1 << 4)


def test_trajectory_has_a_status_and_reasons_per_pose(short_rail: Any) -> None:
    tr = replay(short_rail.rig, short_rail.stream)
    n = len(tr)
    assert n > 0
    assert isinstance(tr.status, np.ndarray) and tr.status.dtype == np.uint8 and tr.status.shape == (n,)
    assert isinstance(tr.reasons, np.ndarray) and tr.reasons.dtype == np.uint32 and tr.reasons.shape == (n,)
    assert set(np.unique(tr.status).tolist()) <= {int(s) for s in PoseStatus}
    known = 0
    for r in StatusReason:
        known |= int(r)
    assert not (tr.reasons & ~np.uint32(known)).any()  # only documented bits
    assert tr.status_of(0) in set(PoseStatus)
    for filt in FILTERS:  # every estimator carries it
        t2 = replay(short_rail.rig, short_rail.stream, filt)
        assert t2.status.shape == (len(t2),) and t2.reasons.shape == (len(t2),)
    empty = replay(short_rail.rig, b"")
    assert empty.status.shape == (0,) and empty.reasons.shape == (0,)


def test_a_camera_moved_since_its_calibration_makes_the_poses_miscalibrated() -> None:
    """The rig's stereo.R is 0.1° off about the vertical (a camera knocked
    after the calibration): the blobs stay on their epipolar lines and pass
    every NIS test, but the tool looks 0.5 % larger than the rig's layout, a
    depth error of ~5 mm. The poses are INVALID (miscalibrated), and a
    warning says what to recalibrate; with the rig as calibrated, OK. Turned
    about the baseline instead, the NIS tests see it; a baseline too long,
    the scale test."""
    sc = simulate(ScenarioConfig(kind="rail", duration=20.0, seed=3))
    rig = json.loads(json.dumps(sc.rig))
    a = np.radians(0.1)
    yaw = np.array([[np.cos(a), 0.0, np.sin(a)], [0.0, 1.0, 0.0], [-np.sin(a), 0.0, np.cos(a)]])
    rig["stereo"]["R"] = (yaw @ np.array(rig["stereo"]["R"])).tolist()
    good, knocked = replay(sc.rig, sc.stream), replay(rig, sc.stream)
    late = good.t - good.t[0] > 8.0
    assert np.mean(good.status[late] == PoseStatus.OK) > 0.98
    late_k = knocked.t - knocked.t[0] > 8.0
    assert not np.any(knocked.status[late_k] == PoseStatus.OK)
    assert np.mean((knocked.reasons[late_k] & StatusReason.MISCALIBRATED) != 0) > 0.9
    said = [w for w in knocked.warnings if "scale contradicts the rig" in w]
    assert len(said) == 1 and "larger than the rig's marker layout" in said[0]
    assert "Has a camera moved since the stereo calibration" in said[0]
    st, st0 = knocked.stats["tracker"], good.stats["tracker"]
    assert st["tool_scale"] > 0.003 and st["tool_scale"] > 10 * st["tool_scale_sigma"]
    assert st["tool_scale_depth"] > 0.003 and st["scale_mismatches"] >= 1
    assert "tool scale against the rig +0." in st["summary"]
    assert abs(st0["tool_scale"]) < 4 * st0["tool_scale_sigma"] and st0["scale_mismatches"] == 0
    assert not good.warnings
    # The test switched off: the knocked poses are OK again, millimetres off.
    off = replay(rig, sc.stream, scale_test_z=0.0)
    assert np.mean(off.status[off.t - off.t[0] > 8.0] == PoseStatus.OK) > 0.5
    # Knocked about the baseline instead, the blobs leave their epipolar lines:
    # the NIS tests see it (inconsistent), the scale test need not.
    a = np.radians(0.1)
    pitch = np.array([[1.0, 0.0, 0.0], [0.0, np.cos(a), -np.sin(a)], [0.0, np.sin(a), np.cos(a)]])
    rig["stereo"]["R"] = (pitch @ np.array(sc.rig["stereo"]["R"])).tolist()
    across = replay(rig, sc.stream)
    late_a = across.t - across.t[0] > 8.0
    assert not np.any(across.status[late_a] == PoseStatus.OK)
    assert np.mean((across.reasons[late_a] & StatusReason.INCONSISTENT) != 0) > 0.5
    # A baseline 1 % longer than the true one scales the whole scene: the scale test.
    rig["stereo"]["R"] = sc.rig["stereo"]["R"]
    rig["stereo"]["T"] = (1.01 * np.array(sc.rig["stereo"]["T"])).tolist()
    longer = replay(rig, sc.stream)
    late_l = longer.t - longer.t[0] > 8.0
    assert not np.any(longer.status[late_l] == PoseStatus.OK)
    assert np.mean((longer.reasons[late_l] & StatusReason.MISCALIBRATED) != 0) > 0.9


def _attitude_error_deg(sc: Any, tr: Trajectory) -> Any:
    from scipy.spatial.transform import Rotation

    sent = np.flatnonzero(np.asarray(sc.imu_sent))
    idx = sent[len(sent) - len(tr):]
    return np.degrees((Rotation.from_quat(tr.q) * Rotation.from_quat(np.asarray(sc.q)[idx]).inv()).magnitude())


def test_an_accelerometer_bias_outside_its_prior_makes_the_poses_inconsistent() -> None:
    """filter/bias_prior.hpp. The rig's markers turned 12° about the IMU (the
    IMU mounted tilted): the blobs fix the markers' attitude, 12° off the
    IMU's, and the filter holds the gravity it cannot explain, 2 m/s², as an
    accelerometer bias. Nothing else fails; the bias, 7σ out of its prior, is
    the tell, and the poses are INVALID (inconsistent) with a warning that
    says so. A unit whose accelerometer really is 1.5 m/s² off looks the same
    to the test until its rig says so (imu.accel_bias_sigma); then its poses
    are OK and right."""
    from scipy.spatial.transform import Rotation

    sc = simulate(ScenarioConfig(kind="rail", duration=20.0, seed=3))
    rig = json.loads(json.dumps(sc.rig))
    rig["markers"] = Rotation.from_rotvec([np.radians(12.0), 0.0, 0.0]).apply(np.asarray(rig["markers"])).tolist()
    tilted = replay(rig, sc.stream)
    late = tilted.t - tilted.t[0] > 8.0
    assert np.all(_attitude_error_deg(sc, tilted)[late] > 10.0)  # the blobs' attitude, wrong for the IMU
    assert not np.any(tilted.status == PoseStatus.OK)
    assert np.mean((tilted.reasons[late] & StatusReason.INCONSISTENT) != 0) > 0.9
    said = [w for w in tilted.warnings if "accelerometer bias estimate" in w]
    assert len(said) == 1 and "settled off in attitude" in said[0] and "imu.accel_bias_sigma" in said[0]

    cfg = ScenarioConfig(kind="rail", duration=20.0, seed=3)
    cfg.accel_bias = (0.3, -1.5, 0.2)
    poor = simulate(cfg)
    flagged = replay(poor.rig, poor.stream)
    late = flagged.t - flagged.t[0] > 8.0
    assert not np.any(flagged.status[late] == PoseStatus.OK)
    assert any("imu.accel_bias_sigma" in w for w in flagged.warnings)
    rig = json.loads(json.dumps(poor.rig))
    rig["imu"]["accel_bias_sigma"] = 1.0
    told = replay(rig, poor.stream)
    late = told.t - told.t[0] > 8.0
    assert np.mean(told.status[late] == PoseStatus.OK) > 0.98 and not told.warnings
    assert np.max(_attitude_error_deg(poor, told)[told.status == PoseStatus.OK]) < 1.0
    assert abs(told.accel_bias[-1, 1] + 1.5) < 0.05


def test_cli_status_file_mirrors_the_tum_time_column(short_rail: Any, tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    from oitrack.cli import main

    rig = tmp_path / "rig.json"
    rig.write_text(json.dumps(short_rail.rig))
    stream = tmp_path / "stream.bin"
    stream.write_bytes(short_rail.stream)
    out, status = tmp_path / "traj.tum", tmp_path / "traj.status"
    assert main(["replay", "--rig", str(rig), "--input", str(stream), "--out", str(out), "--status", str(status)]) == 0
    err = capsys.readouterr().err
    assert "status OK" in err and "INVALID" in err
    tum = [ln.split() for ln in out.read_text().splitlines() if not ln.startswith("#")]
    st = [ln.split(" ") for ln in status.read_text().splitlines()]
    ref = replay(short_rail.rig, short_rail.stream)
    assert len(st) == len(tum) == len(ref)
    assert all(len(x) == 2 for x in st)
    assert [x[0] for x in st] == [x[0] for x in tum]  # t printed exactly as on the pose line
    assert [x[1] for x in st] == [PoseStatus(int(v)).name for v in ref.status]
    assert status.read_text().endswith("\n")
    # Poses on standard output, status to a file: the same t strings.
    assert main(["replay", "--rig", str(rig), "--input", str(stream), "--status", str(status), "--quiet"]) == 0
    lines = [ln.split() for ln in capsys.readouterr().out.splitlines()]
    assert [x[0] for x in lines] == [ln.split(" ")[0] for ln in status.read_text().splitlines()]
    # Both on standard output is refused with a sentence.
    assert main(["replay", "--rig", str(rig), "--input", str(stream), "--status", "-"]) == 2
    assert "--status" in capsys.readouterr().err


def test_a_symmetric_tool_under_cameras_that_look_down_is_resolved_by_the_motion() -> None:
    """An equilateral triangle held flat under cameras that look down: gravity
    cannot pick one of its three poses, the hypothesis bank does once the tool
    turns; with the bank off there is no pose at all."""
    import math

    from oitrack.sim import default_rig

    rig = default_rig()
    rig["markers"] = [[0.05 * math.cos(2 * math.pi * k / 3), 0.05 * math.sin(2 * math.pi * k / 3), 0.02]
                      for k in range(3)]
    cfg = ScenarioConfig(kind="handheld", duration=8.0, seed=3, gravity=[0.0, 0.0, 9.81], rig=rig)
    cfg.handheld.angle_amplitude = math.radians(8.0)
    sc = simulate(cfg)
    tr = replay(sc.rig, sc.stream)
    st = tr.stats.tracker
    assert st.hypothesis_banks == 1 and st.hypothesis_decisions == 1
    assert 0.0 < st.hypothesis_decision_s < 4.0
    i = np.searchsorted(sc.t, tr.t - 1e-7)
    ok = tr.status == PoseStatus.OK
    angle = 2.0 * np.arccos(np.clip(np.abs(np.sum(tr.q * sc.q[i], axis=1)), 0.0, 1.0))
    assert ok.mean() > 0.9 and np.degrees(angle[ok]).max() < 2.0
    assert len(replay(sc.rig, sc.stream, max_hypotheses=0)) == 0
    assert "decided by the motion" in tr.stats.tracker.summary
