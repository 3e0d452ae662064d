"""`oitrack calibrate sensor-unit` and `oitrack calibrate gravity` on simulated
recordings: the markers come back within 1 mm of the true sensor unit, gravity
within its noise, and bad recordings get one line that says what to record."""
from __future__ import annotations

import copy
import json
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from oitrack import _core
from oitrack.cli import main
from oitrack.sim import HandheldParams, ScenarioConfig, StaticParams, default_rig, simulate


def true_sensor_unit() -> dict:
    """The real unit: the IMU a few mm and ≈ 4° away from where the nominal rig
    puts it, and each marker off by up to 2 mm besides."""
    rig = default_rig()
    R = Rotation.from_rotvec([0.03, -0.04, 0.05])
    extra = np.array([[0.0015, -0.001, 0.0005], [-0.001, 0.0012, -0.0015], [0.0005, 0.0015, 0.001]])
    m = R.apply(np.array(rig["markers"])) + np.array([0.004, -0.003, 0.005]) + extra
    rig["markers"] = m.tolist()
    return rig


# A calibration recording: a minute of turning the unit by up to ±34° about
# every axis (the hand-held default is ±25°), as a user would record it.
SEEDS = [1, 5, 9]


@pytest.fixture(scope="module", params=SEEDS)
def rotations(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> dict:
    tmp = tmp_path_factory.mktemp("sensor_unit")
    true = true_sensor_unit()
    sc = simulate(ScenarioConfig(kind="handheld", duration=60.0, seed=request.param, rig=true,
                                 handheld=HandheldParams(angle_amplitude=0.6)))
    nominal = copy.deepcopy(sc.rig)
    nominal["markers"] = default_rig()["markers"]
    nominal["extra_key"] = {"kept": True}
    (tmp / "rig.json").write_text(json.dumps(nominal))
    (tmp / "rec.bin").write_bytes(sc.stream)
    return {"tmp": tmp, "sc": sc, "true": np.array(sc.rig["markers"]), "nominal": np.array(nominal["markers"])}


def test_sensor_unit_recovers_the_markers_within_a_millimetre(rotations: dict,
                                                              capsys: pytest.CaptureFixture[str]) -> None:
    tmp, sc = rotations["tmp"], rotations["sc"]
    out = tmp / "calibrated.json"
    rc = main(["calibrate", "sensor-unit", "--rig", str(tmp / "rig.json"), "--recording", str(tmp / "rec.bin"),
               "--out", str(out)])
    text = capsys.readouterr().out
    assert rc == 0, text
    rig = json.loads(out.read_text())
    _core.rig_validate(out.read_text(), str(out))
    err = np.linalg.norm(np.array(rig["markers"]) - rotations["true"], axis=1)
    before = np.linalg.norm(rotations["nominal"] - rotations["true"], axis=1)
    print(f"\n[sensor unit] marker errors {np.round(err * 1e3, 3)} mm (nominal rig off by {np.round(before * 1e3, 2)} mm)")
    assert (before > 4e-3).all()
    assert (err < 1e-3).all()
    fig = rig["calibration"]["sensor_unit"]
    assert np.linalg.norm(np.array(fig["accel_bias"]) - sc.accel_bias[0]) < 0.05
    assert np.linalg.norm(np.array(fig["gyro_bias"]) - sc.gyro_bias[0]) < 2e-3
    assert fig["frames_used"] > 0.9 * fig["frames"]
    assert rig["extra_key"] == {"kept": True}  # every other key kept
    assert "marker 2" in text and f"wrote {out}" in text
    # The layout is fitted with these cameras: the tracker's scale test agrees with it.
    from oitrack import replay

    st = replay(rig, sc.stream).stats["tracker"]
    print(f"[sensor unit] tool scale against the calibrated rig {100 * st['tool_scale']:+.3f} ± "
          f"{100 * st['tool_scale_sigma']:.3f} %")
    assert st["scale_mismatches"] == 0 and abs(st["tool_scale"]) < 4.0 * st["tool_scale_sigma"]


def _calibration_recording(true_rig: dict, seed: int, tmp: Path) -> Any:
    sc = simulate(ScenarioConfig(kind="handheld", duration=60.0, seed=seed, rig=true_rig,
                                 handheld=HandheldParams(angle_amplitude=0.6)))
    (tmp / "rec.bin").write_bytes(sc.stream)
    return sc


def test_sensor_unit_from_a_rig_3_cm_off(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Issue 13, item 7: the IMU 3 cm and ≈ 4° from where the nominal rig puts
    it, each marker up to 2 mm off besides. The frames are identified by the
    rigid fit on the unlabeled blobs, so the calibration starts from the
    nominal rig as it is; the result is within a millimetre and fits the
    recording better than the rig (the tracker's NIS per dof)."""
    true = true_sensor_unit()
    d = np.array([0.6, -0.5, 0.62])
    true["markers"] = (np.array(true["markers"]) + (0.03 / np.linalg.norm(d)) * d - [0.004, -0.003, 0.005]).tolist()
    sc = _calibration_recording(true, 1, tmp_path)
    nominal = copy.deepcopy(sc.rig)
    nominal["markers"] = default_rig()["markers"]
    (tmp_path / "rig.json").write_text(json.dumps(nominal))
    rc = main(["calibrate", "sensor-unit", "--rig", str(tmp_path / "rig.json"), "--recording",
               str(tmp_path / "rec.bin"), "--out", str(tmp_path / "out.json")])
    text = capsys.readouterr().out
    assert rc == 0, text
    got = np.array(json.loads((tmp_path / "out.json").read_text())["markers"])
    err = np.linalg.norm(got - np.array(sc.rig["markers"]), axis=1)
    before = np.linalg.norm(np.array(nominal["markers"]) - np.array(sc.rig["markers"]), axis=1)
    fit = re.search(r"freedom on the recording: ([0-9.]+) with the rig, ([0-9.]+) with the result", text)
    assert fit, text
    print(f"\n[sensor unit, 3 cm off] marker errors {np.round(err * 1e3, 3)} mm (nominal off by "
          f"{np.round(before * 1e3, 1)} mm); NIS/dof {fit.group(1)} → {fit.group(2)}")
    assert (before > 0.025).all()
    assert (err < 1e-3).all()
    assert float(fit.group(2)) < float(fit.group(1))


def test_sensor_unit_refuses_a_result_no_better_than_the_rig(tmp_path: Path,
                                                            capsys: pytest.CaptureFixture[str]) -> None:
    """A rig that is already the true sensor unit: the calibration cannot make
    it fit better, so nothing is written and the message says why."""
    sc = _calibration_recording(true_sensor_unit(), 5, tmp_path)
    (tmp_path / "rig.json").write_text(json.dumps(sc.rig))
    before = (tmp_path / "rig.json").read_text()
    rc = main(["calibrate", "sensor-unit", "--rig", str(tmp_path / "rig.json"), "--recording",
               str(tmp_path / "rec.bin")])
    err = capsys.readouterr().err
    assert rc == 2
    assert "no better than the rig's" in err and len(err.strip().splitlines()) == 1
    assert (tmp_path / "rig.json").read_text() == before


def test_sensor_unit_refuses_a_recording_without_rotation(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    sc = simulate(ScenarioConfig(kind="rail", duration=12.0, seed=3))
    (tmp_path / "rig.json").write_text(json.dumps(sc.rig))
    (tmp_path / "rail.bin").write_bytes(sc.stream)
    before = (tmp_path / "rig.json").read_text()
    rc = main(["calibrate", "sensor-unit", "--rig", str(tmp_path / "rig.json"), "--recording", str(tmp_path / "rail.bin")])
    err = capsys.readouterr().err
    assert rc == 2
    assert "too little rotation" in err and len(err.strip().splitlines()) == 1
    assert (tmp_path / "rig.json").read_text() == before  # left untouched


def test_gravity_at_rest(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    g_true = np.array([0.8, 9.7, -1.2]) / np.linalg.norm([0.8, 9.7, -1.2]) * 9.81
    sc = simulate(ScenarioConfig(kind="static", duration=3.0, seed=6, gravity=tuple(g_true), gravity_in_rig=False))
    assert "gravity" not in sc.rig
    (tmp_path / "rig.json").write_text(json.dumps(sc.rig))
    (tmp_path / "rest.bin").write_bytes(sc.stream)
    bias = ",".join(repr(float(x)) for x in sc.accel_bias[0])
    rc = main(["calibrate", "gravity", "--rig", str(tmp_path / "rig.json"), "--recording", str(tmp_path / "rest.bin"),
               f"--accel-bias={bias}"])
    assert rc == 0, capsys.readouterr().err
    rig = json.loads((tmp_path / "rig.json").read_text())
    assert np.linalg.norm(np.array(rig["gravity"]) - g_true) < 0.05
    assert rig["calibration"]["gravity"]["frames_used"] > 50
    # The tracker now takes gravity from the rig instead of waiting for rest.
    from oitrack import replay

    tr = replay(rig, sc.stream)
    assert not tr.stats["tracker"]["gravity_estimated"]


def _rests_in_poses(tilts: list[tuple[str, float]], bias: np.ndarray, g_true: np.ndarray,
                    duration: float = 3.0) -> tuple[dict, list[bytes]]:
    """One static recording per pose, each pose the default one turned about a body axis, with one bias."""
    base = StaticParams()
    q0 = Rotation.from_quat(list(base.q))
    rig: dict = {}
    streams = []
    for k, (axis, deg) in enumerate(tilts):
        q = q0 * Rotation.from_euler(axis, deg, degrees=True)
        sc = simulate(ScenarioConfig(kind="static", duration=duration, seed=20 + k, gravity=tuple(g_true),
                                     gravity_in_rig=False, accel_bias=tuple(bias), accel_bias_walk=0.0,
                                     static=StaticParams(p=base.p, q=tuple(q.as_quat()))))
        rig = sc.rig
        streams.append(sc.stream)
    return rig, streams


G_TRUE = np.array([0.8, 9.7, -1.2]) / np.linalg.norm([0.8, 9.7, -1.2]) * 9.81
BIAS_TRUE = np.array([0.06, -0.09, 0.04])


def test_gravity_and_accel_bias_from_rests_in_three_poses(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # 10 s per rest: the ADIS16355-like accelerometer scatters by 0.29 m/s² per sample.
    rig, streams = _rests_in_poses([("x", 0.0), ("x", 60.0), ("y", 60.0)], BIAS_TRUE, G_TRUE, duration=10.0)
    (tmp_path / "rig.json").write_text(json.dumps(rig))
    args = ["calibrate", "gravity", "--rig", str(tmp_path / "rig.json")]
    for k, s in enumerate(streams):
        (tmp_path / f"rest{k}.bin").write_bytes(s)
        args += ["--recording", str(tmp_path / f"rest{k}.bin")]
    assert main(args) == 0, capsys.readouterr().err
    printed = capsys.readouterr().out
    assert "from 3 rest poses" in printed and "accelerometer bias" in printed
    out = json.loads((tmp_path / "rig.json").read_text())
    fig = out["calibration"]["gravity"]
    bias, sigma = np.array(fig["accel_bias"]), np.array(fig["accel_bias_sigma"])
    print(f"3 rests of 10 s (0, 60 deg about x, 60 deg about y): bias error {np.abs(bias - BIAS_TRUE).max():.4f} m/s^2 "
          f"(sigma {sigma.max():.4f}), gravity error {np.linalg.norm(np.array(out['gravity']) - G_TRUE):.4f} m/s^2")
    assert np.all(np.abs(bias - BIAS_TRUE) < 4.0 * sigma + 1e-3)
    assert np.abs(bias - BIAS_TRUE).max() < 0.04 and sigma.max() < 0.03
    assert np.linalg.norm(np.array(out["gravity"]) - G_TRUE) < 0.06
    assert fig["poses"] == 3 and not fig["accel_bias_absorbed"]
    # The same three rests from one pose each absorb the bias: each gravity is off by about |bias|.
    single = _core.estimate_gravity(json.dumps(rig), streams[1])
    assert np.linalg.norm(np.array(single["gravity"]) - G_TRUE) > 0.05


def test_two_rest_poses_do_not_determine_the_bias(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rig, streams = _rests_in_poses([("x", 0.0), ("x", 40.0)], BIAS_TRUE, G_TRUE)
    with pytest.raises(ValueError, match="2 poses .*need 3"):
        _core.estimate_gravity_and_bias(json.dumps(rig), streams)
    # Three rests tilted about one axis leave one direction of the bias open.
    rig, streams = _rests_in_poses([("x", 0.0), ("x", 30.0), ("x", -30.0)], BIAS_TRUE, G_TRUE)
    with pytest.raises(ValueError, match="another axis|two different axes"):
        _core.estimate_gravity_and_bias(json.dumps(rig), streams)
    # One pose: only the counts, and the CLI falls back to gravity with the bias absorbed.
    one = _core.estimate_gravity_and_bias(json.dumps(rig), streams[:1])
    assert one.poses == 1 and one.windows >= 2
    # Two recordings of one pose: the CLI says what several recordings are for.
    rig, streams = _rests_in_poses([("x", 0.0), ("x", 0.0)], BIAS_TRUE, G_TRUE)
    (tmp_path / "rig.json").write_text(json.dumps(rig))
    args = ["calibrate", "gravity", "--rig", str(tmp_path / "rig.json")]
    for k, s in enumerate(streams):
        (tmp_path / f"same{k}.bin").write_bytes(s)
        args += ["--recording", str(tmp_path / f"same{k}.bin")]
    assert main(args) == 2
    assert "the 2 recordings rest in one pose" in capsys.readouterr().err


@pytest.mark.parametrize("case", ["moving", "no rig", "empty recording", "bad bias"])
def test_gravity_bad_input_is_one_line_and_status_2(case: str, tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    sc = simulate(ScenarioConfig(kind="handheld", duration=4.0, seed=7, gravity_in_rig=False,
                                 handheld=HandheldParams(rest_start=0.0)))
    (tmp_path / "rig.json").write_text(json.dumps(sc.rig))
    (tmp_path / "rec.bin").write_bytes(sc.stream)
    (tmp_path / "empty.bin").write_bytes(b"")
    args = {"moving": ["--rig", "rig.json", "--recording", "rec.bin"],
            "no rig": ["--rig", "none.json", "--recording", "rec.bin"],
            "empty recording": ["--rig", "rig.json", "--recording", "empty.bin"],
            "bad bias": ["--rig", "rig.json", "--recording", "rec.bin", "--accel-bias", "1,2"]}[case]
    needle = {"moving": "not at rest", "no rig": "no such rig file", "empty recording": "empty",
              "bad bias": "--accel-bias"}[case]
    args = [str(tmp_path / a) if a.endswith((".json", ".bin")) else a for a in args]
    rc = main(["calibrate", "gravity", *args])
    err = capsys.readouterr().err
    assert rc == 2
    assert needle in err and len(err.strip().splitlines()) == 1, err
