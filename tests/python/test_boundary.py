"""The C++/Python boundary: typed records declared once in C++ (options,
statistics, scenario configurations), the estimator kinds as an enum, and one
implementation per protocol (CRC, frame encoding, decoding, TUM)."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import oitrack
from oitrack import _core
from oitrack.offline import FILTERS, EstimatorKind, TrackerOptions, Trajectory, replay, tracker_defaults
from oitrack.sim import Occlusion, RailParams, ScenarioConfig, simulate


@pytest.fixture(scope="module")
def rail() -> object:
    return simulate(ScenarioConfig(kind="rail", duration=4.0, seed=5))


def test_tracker_options_are_one_typed_record() -> None:
    o = TrackerOptions(history_s=0.2, filter="mekf")
    assert o.history_s == 0.2 and o.filter is EstimatorKind.MEKF
    assert o.fields[0] == "filter" and set(o.fields) == set(tracker_defaults())
    assert o.to_dict()["filter"] == "mekf" and TrackerOptions.from_dict(o.to_dict()) == o
    assert o.replace(gate_chi2=9.0).gate_chi2 == 9.0 and o.gate_chi2 != 9.0  # a copy
    o.lost_after_s = 1
    assert o["lost_after_s"] == 1.0 and "lost_after_s" in o and "nope" not in o
    assert o.replace(calib_time_offset=0.0).calib_time_offset is False  # command lines pass numbers
    with pytest.raises(ValueError, match="unknown tracker option 'nope'"):
        TrackerOptions(nope=1)
    with pytest.raises(ValueError, match="tracker option 'gate_chi2' must be finite"):
        o.replace(gate_chi2=float("inf"))
    with pytest.raises(ValueError, match="tracker option 'max_nis_failures' must be an integer"):
        o.replace(max_nis_failures=2.5)
    with pytest.raises(ValueError, match="must be True or False"):
        o.replace(calib_imu_position=2)
    with pytest.raises(ValueError, match="unknown filter"):
        o.replace(filter="kalman")
    assert FILTERS == ("riekf", "mekf", "indirect", "optical")
    assert [_core.estimator_name(k) for k in EstimatorKind] == list(FILTERS)


def test_options_object_and_keywords_give_the_same_poses(rail) -> None:
    a = replay(rail.rig, rail.stream, "mekf", history_s=0.2, coast_after_s=0.05)
    b = replay(rail.rig, rail.stream, options=TrackerOptions(filter=EstimatorKind.MEKF, history_s=0.2,
                                                             coast_after_s=0.05))
    c = replay(rail.rig, rail.stream, options=TrackerOptions(history_s=0.2), filter="mekf", coast_after_s=0.05)
    for x in (b, c):
        assert x.filter == "mekf" and x.stats.filter == "mekf"
        for k in ("t", "p", "q", "v", "cov_diag", "flags", "status"):
            assert getattr(a, k).tobytes() == getattr(x, k).tobytes()
    with pytest.raises(ValueError, match="options must be a TrackerOptions"):
        replay(rail.rig, rail.stream, options={"history_s": 0.2})  # type: ignore[arg-type]


def test_statistics_are_typed_and_read_by_name_as_before(rail) -> None:
    tr = replay(rail.rig, rail.stream)
    st = tr.stats
    assert isinstance(st, oitrack.ReplayStats) and isinstance(st.tracker, oitrack.TrackerStats)
    assert st.tracker.poses == st["tracker"]["poses"] == len(tr)
    assert st.decoder.frames_by_type.imu == st["decoder"]["frames"]["imu"] == len(rail.t)
    assert st.decoder.summary.startswith("frames: imu") and "summary" in st.tracker
    d = st.tracker.to_dict()
    assert d["poses"] == len(tr) and isinstance(d["gravity"], list) and "mean_nis_per_dof" in d
    ref = _core.decode(rail.stream, 2)["stats"]
    assert isinstance(ref, _core.DecoderStats) and ref.to_dict() == st.decoder.to_dict()


def test_scenario_config_is_the_cpp_one(rail) -> None:
    cfg = ScenarioConfig(kind="rail", duration=4.0, seed=5)
    assert ScenarioConfig.from_dict(cfg.to_dict()) == cfg
    assert cfg.rail.half_length == pytest.approx(0.10) and cfg.gyro_noise is None and cfg.rig is None
    cfg.rail.half_length = 0.05  # in place
    assert cfg.rail.half_length == 0.05
    cfg.rail = RailParams(max_speed=0.2)
    assert cfg.rail.max_speed == 0.2 and cfg.rail.half_length == pytest.approx(0.10)
    occ = Occlusion(1.0, 2.0, markers=0b101)
    assert occ.markers == [0, 2] and occ.cameras is None
    cfg.occlusions = [occ, {"t0": 3.0, "t1": 3.5, "cameras": [1]}]
    assert [o.t0 for o in cfg.occlusions] == [1.0, 3.0]
    with pytest.raises(ValueError, match="ScenarioConfig.rail: unknown key 'speed'"):
        cfg.replace(rail={"speed": 1.0})
    with pytest.raises(ValueError, match="ScenarioConfig.slots must be an integer"):
        cfg.slots = "four"  # type: ignore[assignment]
    # the same recording from the typed config, its dict, and the keyword overrides
    again = simulate(ScenarioConfig(kind="rail", duration=4.0, seed=5))
    assert again.stream == rail.stream == simulate({"kind": "rail", "duration": 4.0, "seed": 5}).stream
    assert simulate(ScenarioConfig(kind="rail"), duration=4.0, seed=5).stream == rail.stream


def test_the_core_module_is_private_and_the_replay_names_do_not_clash() -> None:
    assert "_core" not in oitrack.__all__
    assert callable(oitrack.replay) and oitrack.replay is replay
    import oitrack.offline as offline

    assert offline.Trajectory is Trajectory and oitrack.Trajectory is Trajectory


def test_the_wire_protocol_has_one_implementation() -> None:
    from oitrack import emulate, record

    assert emulate.crc16(b"123456789") == _core.crc16(b"123456789") == 0x29B1
    f = emulate.encode_frame(1, 70000, 2**32 + 5, bytes(12))  # seq, t_us modulo the wire's ranges
    assert f == _core.encode_frame(1, 70000 & 0xFFFF, 5, bytes(12))
    fc = record.FrameCounter()
    for k in range(0, len(f) * 3, 5):
        fc.feed((f * 3)[k:k + 5])
    assert fc.frames["imu"] == 3 and fc.lost == 0 and fc.total == 3  # the same seq thrice: duplicates, not lost
    assert fc.stats.bytes == 3 * len(f)


def test_tum_lines_come_from_the_cpp_writer(rail, tmp_path) -> None:
    tr = replay(rail.rig, rail.stream)
    path = tr.to_tum(tmp_path / "a.tum")
    body = "".join(ln + "\n" for ln in path.read_text().splitlines() if not ln.startswith("#"))
    assert body == tr.tum_lines() == _core.format_tum(tr.t, tr.p, tr.q)
    paths = rail.write(tmp_path / "sim")
    truth = [ln for ln in paths["tum"].read_text().splitlines() if not ln.startswith("#")]
    assert len(truth) == len(rail.t) and truth[0] == _core.format_tum(rail.t[:1], rail.p[:1], rail.q[:1]).strip()
    np.testing.assert_allclose(np.loadtxt(paths["tum"])[:, 0], rail.t, atol=1e-6)


def test_broad_and_sim_do_not_import_each_other() -> None:
    code = ("import sys, oitrack.broad; assert 'oitrack.sim' not in sys.modules, sorted(sys.modules); "
            "import oitrack.sim")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
