"""The simulator through Python: configuration, round trip through the decoder,
strapdown integration of its own IMU output, files and the CLI."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from oitrack import _core
from oitrack import sim
from oitrack.sim import Occlusion, ScenarioConfig, simulate


def _rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """R(q)·v for unit quaternions q (…, 4) scalar last."""
    u, w = q[..., :3], q[..., 3:4]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def _qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product, scalar last."""
    av, aw = a[..., :3], a[..., 3:4]
    bv, bw = b[..., :3], b[..., 3:4]
    return np.concatenate([aw * bv + bw * av + np.cross(av, bv), aw * bw - np.sum(av * bv, -1, keepdims=True)], -1)


def _exp(phi: np.ndarray) -> np.ndarray:
    """Rotation vector → quaternion, scalar last."""
    ang = np.linalg.norm(phi)
    if ang < 1e-12:
        return np.array([*(0.5 * phi), 1.0])
    return np.array([*(np.sin(ang / 2) * phi / ang), np.cos(ang / 2)])


def test_default_rail_scenario_shapes(rail_scenario: sim.Scenario) -> None:
    sc = rail_scenario
    n = len(sc.t)
    assert n == 12 * 250 + 1
    assert sc.p.shape == (n, 3) and sc.v.shape == (n, 3) and sc.q.shape == (n, 4)
    assert sc.accel_bias.shape == (n, 3) and sc.gyro_bias.shape == (n, 3)
    assert np.allclose(np.linalg.norm(sc.q, axis=1), 1.0)
    assert sc.rig["format"] == "oitrack-rig/1" and len(sc.rig["cameras"]) == 2
    assert sc.rig["gravity"] == [0.0, 9.81, 0.0]
    assert len(sc.camera_t) == 12 * 25 + 1
    assert len(sc.resolver_t) == 12 * 50 + 1
    # Fig. 2-like initial biases.
    assert np.all((sc.accel_bias[0] >= -0.4) & (sc.accel_bias[0] <= 0.0))
    assert np.all((sc.gyro_bias[0] >= 0.0) & (sc.gyro_bias[0] <= np.radians(0.7)))
    # The motion runs along camera y, ±0.1 m at about 0.9 m depth.
    span = sc.p.max(axis=0) - sc.p.min(axis=0)
    assert span[1] > 0.05 and span[1] > 5 * span[0] and span[1] > 5 * span[2]
    assert 0.8 < sc.p[:, 2].mean() < 1.0
    # Quaternion order: scalar last. Facing the cameras = half turn about x.
    assert abs(abs(sc.q[0, 0]) - 1.0) < 0.01


def test_round_trip_through_the_decoder(rail_scenario: sim.Scenario) -> None:
    sc = rail_scenario
    d = _core.decode(sc.stream, 2)
    st = d["stats"]
    assert st["crc_errors"] == 0 and st["lost"] == 0 and st["late_dropped"] == 0
    assert st["frames_by_type"]["imu"] == len(sc.t)
    assert st["frames_by_type"]["camera"] == len(sc.camera_t)
    assert st["frames_by_type"]["resolver"] == len(sc.resolver_t)
    assert st["frames_by_type"]["text"] == 1 and d["text"][0][1] == sc.banner
    np.testing.assert_allclose(d["imu_t"], sc.t, atol=1e-9)
    np.testing.assert_allclose(d["camera_t"], sc.camera_t, atol=1e-9)
    np.testing.assert_array_equal(d["resolver_um"], sc.resolver_um)
    # IMU counts: truth + bias + noise, quantised.
    gs, as_ = sc.rig["imu"]["gyro_scale"], sc.rig["imu"]["accel_scale"]
    acc = np.asarray(d["imu_accel"], float) * as_
    gyr = np.asarray(d["imu_gyro"], float) * gs
    ea = acc - sc.imu_clean_accel - sc.accel_bias
    ew = gyr - sc.imu_clean_gyro - sc.gyro_bias
    sa = sc.rig["imu"]["accel_noise"] * np.sqrt(250.0)
    sw = sc.rig["imu"]["gyro_noise"] * np.sqrt(250.0)
    assert abs(ea.std() / np.hypot(sa, as_ / np.sqrt(12)) - 1) < 0.1
    assert abs(ew.std() / np.hypot(sw, gs / np.sqrt(12)) - 1) < 0.1
    # Blobs: every slotted labelled observation is in the decoded frame.
    blobs = np.asarray(d["camera_blobs"])
    sel = sc.obs_slot >= 0
    got = blobs[sc.obs_frame[sel], sc.obs_camera[sel], sc.obs_slot[sel], :2]
    np.testing.assert_array_equal(got, sc.obs_px[sel])
    # Noise: measured − noiseless ≈ 0.5 px per coordinate.
    err = sc.obs_px[sel] - sc.obs_px_true[sel]
    assert abs(err.std() - 0.5) < 0.05


def test_strapdown_integration_of_the_clean_imu_reproduces_the_trajectory() -> None:
    sc = simulate(ScenarioConfig(kind="handheld", duration=10.0, seed=4, imu_rate=500.0, camera_rate=5.0))
    g = sc.gravity
    p, v, q = sc.p[0].copy(), sc.v[0].copy(), sc.q[0].copy()
    w, f, t = sc.imu_clean_gyro, sc.imu_clean_accel, sc.imu_clean_t
    for k in range(len(t) - 1):
        dt = t[k + 1] - t[k]
        q1 = _qmul(q, _exp(0.5 * (w[k] + w[k + 1]) * dt))
        q1 /= np.linalg.norm(q1)
        a0 = _rotate(q, f[k]) + g
        a1 = _rotate(q1, f[k + 1]) + g
        p = p + v * dt + (a0 / 3 + a1 / 6) * dt * dt
        v = v + 0.5 * (a0 + a1) * dt
        q = q1
    assert np.linalg.norm(p - sc.p[-1]) < 0.01  # m after 10 s of open-loop integration
    assert np.linalg.norm(v - sc.v[-1]) < 0.005
    assert min(np.linalg.norm(q - sc.q[-1]), np.linalg.norm(q + sc.q[-1])) < 1e-3
    # The motion is not trivial.
    assert np.ptp(sc.p, axis=0).max() > 0.02


def test_at_rest_the_accelerometer_reads_gravity_up() -> None:
    sc = simulate(ScenarioConfig(kind="static", duration=1.0, accel_noise=0.0, gyro_noise=0.0,
                                 accel_bias=(0, 0, 0), gyro_bias=(0, 0, 0), accel_bias_walk=0.0,
                                 gyro_bias_walk=0.0))
    up_b = -_rotate(sc.q * np.array([-1, -1, -1, 1]), np.tile(sc.gravity, (len(sc.t), 1)))
    np.testing.assert_allclose(sc.imu_clean_accel, up_b, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(sc.imu_clean_accel, axis=1), 9.81)
    d = _core.decode(sc.stream, 2)
    np.testing.assert_allclose(np.asarray(d["imu_accel"]) * sc.rig["imu"]["accel_scale"], up_b,
                               atol=sc.rig["imu"]["accel_scale"])


def test_configuration_options_reach_the_stream() -> None:
    cfg = ScenarioConfig(
        kind="sinusoid", duration=3.0, seed=9, imu_rate=400.0, camera_rate=30.0, readout_delay=0.05,
        spurious_rate=0.5, occlusions=[Occlusion(1.0, 1.5)], gravity_in_rig=False, t0_us=2**32 - 1_500_000,
        sinusoid=sim.SinusoidParams(frequency=2.0, amplitude=0.01, rotation_amplitude=0.1),
    )
    sc = simulate(cfg)
    assert "gravity" not in sc.rig
    assert sc.rig["imu"]["rate_hz"] == 400.0 and sc.rig["camera"]["rate_hz"] == 30.0
    assert len(sc.t) == 1201 and len(sc.resolver_t) == 0
    rel = sc.camera_t - sc.t_start
    hidden = (rel > 1.0 - 1e-6) & (rel < 1.5 - 1e-6)
    frames_with_markers = np.unique(sc.obs_frame[sc.obs_marker >= 0])
    assert not np.isin(np.where(hidden)[0], frames_with_markers).any()
    assert (sc.obs_marker < 0).sum() > 0
    d = _core.decode(sc.stream, 2)
    assert d["stats"]["wraps"] == 1 and d["stats"]["late_dropped"] == 0
    np.testing.assert_allclose(d["imu_t"], sc.t, atol=1e-9)
    # A dict works as well as the dataclass, and gives the same recording.
    sc2 = simulate(cfg.to_dict())
    assert sc2.stream == sc.stream


def test_deterministic_for_a_seed() -> None:
    a = simulate(ScenarioConfig(kind="handheld", duration=1.0, seed=5))
    b = simulate(ScenarioConfig(kind="handheld", duration=1.0, seed=5))
    c = simulate(ScenarioConfig(kind="handheld", duration=1.0, seed=6))
    assert a.stream == b.stream and np.array_equal(a.p, b.p)
    assert a.stream != c.stream


@pytest.mark.parametrize(
    ("config", "message"),
    [
        ({"duration": -1.0}, "duration"),
        ({"durration": 1.0}, "unknown key 'durration'"),
        ({"kind": "circle"}, "unknown scenario kind"),
        ({"readout_delay": 0.5}, "readout_delay"),
        ({"slots": "four"}, "slots must be an integer"),
        ({"rail": {"speed": 1.0}}, "config.rail: unknown key 'speed'"),
        ({"occlusions": [{"t0": 1.0}]}, "t0 and t1"),
        ({"accel_bias": [1, 2]}, "3 numbers"),
        ({"rig": "{}"}, "format"),
    ],
)
def test_bad_configurations_raise_value_error(config: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        _core.simulate(config)


def test_numpy_scalars_are_accepted() -> None:
    d = _core.simulate({"kind": "static", "duration": np.float64(0.5), "seed": np.int64(3), "slots": np.int32(4),
                        "gravity_in_rig": np.bool_(False), "accel_bias": np.zeros(3)})
    assert len(d["t"]) == 126 and "gravity" not in json.loads(d["rig"])
    np.testing.assert_array_equal(d["accel_bias"][0], 0.0)
    with pytest.raises(ValueError, match="seed must be an integer"):
        _core.simulate({"seed": 1.5})
    with pytest.raises(ValueError, match="gravity_in_rig must be true or false"):
        _core.simulate({"gravity_in_rig": 1})


def test_write_files(tmp_path: Path, rail_scenario: sim.Scenario) -> None:
    paths = rail_scenario.write(tmp_path / "out")
    assert paths["stream"].read_bytes() == rail_scenario.stream
    rig = json.loads(paths["rig"].read_text())
    assert _core.rig_validate(json.dumps(rig))
    lines = [ln for ln in paths["tum"].read_text().splitlines() if not ln.startswith("#")]
    assert len(lines) == len(rail_scenario.t)
    first = np.array(lines[0].split(), float)
    np.testing.assert_allclose(first[:4], [rail_scenario.t[0], *rail_scenario.p[0]], atol=1e-6)
    np.testing.assert_allclose(first[4:], rail_scenario.q[0], atol=1e-8)
    z = np.load(paths["npz"])
    for key in ("t", "p", "q", "v", "accel_bias", "gyro_bias", "resolver_t", "resolver_um"):
        assert key in z.files
    np.testing.assert_array_equal(z["resolver_um"], rail_scenario.resolver_um)


def _cli(argv: list[str]) -> int:
    """``oitrack simulate ARGV`` through this module's own parser and runner."""
    import argparse

    parser = argparse.ArgumentParser(prog="oitrack simulate")
    sim.add_arguments(parser)
    return sim.run(parser.parse_args(argv))


def test_cli_is_registered() -> None:
    from oitrack import cli

    assert ("simulate", "oitrack.sim") in [(name, mod) for name, mod, _ in cli.COMMANDS]


def test_cli_simulate(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc = _cli(["--scenario", "handheld", "--duration", "2", "--seed", "3", "--out", str(tmp_path),
               "--imu-rate", "200", "--camera-rate", "20", "--readout-delay-ms", "30", "--spurious", "0.2",
               "--occlude", "0.5:1.0:0,1:0"])
    assert rc == 0
    out = capsys.readouterr().out
    assert "handheld" in out and "401 IMU samples" in out
    assert (tmp_path / "stream.bin").stat().st_size > 0
    rig = json.loads((tmp_path / "rig.json").read_text())
    assert rig["imu"]["rate_hz"] == 200.0 and rig["camera"]["rate_hz"] == 20.0
    with pytest.raises(ValueError, match="duration"):
        _cli(["--scenario", "rail", "--duration", "-1", "--out", str(tmp_path / "bad")])
    with pytest.raises(ValueError, match="broad-trial"):
        _cli(["--scenario", "broad", "--out", str(tmp_path / "bad")])


# --- faults ------------------------------------------------------------------------


def test_fault_config_through_python_reaches_the_stream() -> None:
    sc = simulate(ScenarioConfig(kind="static", duration=3.0, seed=4, t0_us=10_000_000, device_reset_at=1.0,
                                 reset_gap=0.1, reset_t0_us=250, clock_jump_at=2.0, clock_jump_by=30.0,
                                 saturate_from=0.4, saturate_duration=0.2, blackout_from=2.4, blackout_duration=0.2))
    n = len(sc.t)
    for name, dtype in (("t_device", np.float64), ("device_epoch", np.uint8), ("imu_sent", np.bool_),
                        ("imu_saturated", np.bool_)):
        a = getattr(sc, name)
        assert a.shape == (n,) and a.dtype == dtype, name
    rel = sc.t - sc.t_start
    np.testing.assert_allclose(np.diff(sc.t), 0.004, atol=1e-9)  # one physical timeline
    np.testing.assert_array_equal(sc.device_epoch, (rel >= 1.0 - 1e-9).astype(np.uint8))
    gap = (rel >= 1.0 - 1e-9) & (rel < 1.1 - 1e-9)
    np.testing.assert_array_equal(sc.imu_sent, ~gap)
    assert np.isnan(sc.t_device[gap]).all()
    before, after = rel < 1.0 - 1e-9, rel >= 1.1 - 1e-9
    np.testing.assert_allclose(sc.t_device[before], sc.t[before], atol=1e-9)
    jumped = rel >= 2.0 - 1e-9
    np.testing.assert_allclose(sc.t_device[after], 250e-6 + (sc.t[after] - sc.t_boot) + 30.0 * jumped[after],
                               atol=1e-9)
    assert sc.reset_index == int(np.argmax(after)) and abs(sc.t_boot - sc.t_start - 1.1) < 1e-12
    assert sc.clock_jump_index == int(np.argmax(jumped))
    np.testing.assert_array_equal(sc.imu_saturated, (rel >= 0.4 - 1e-9) & (rel < 0.6 - 1e-9))
    assert sc.saturated_samples == 50
    # The stream frame by frame (whatever a decoder's time base makes of it): the
    # sent samples, their wire clock and counts, two banners with seq 0.
    import struct

    from oitrack.emulate import TYPE_IMU, TYPE_TEXT, scan_frames

    frames = list(scan_frames(sc.stream))
    imu = [f for f in frames if f.ftype == TYPE_IMU]
    assert [f.seq for f in frames if f.ftype == TYPE_TEXT] == [0, 0]
    assert len(imu) == int(sc.imu_sent.sum())
    wire = (np.round(sc.t_device[sc.imu_sent] * 1e6).astype(np.int64) & 0xFFFFFFFF).tolist()
    assert [f.t_us for f in imu] == wire
    counts = np.abs(np.array([struct.unpack("<6h", f.payload(sc.stream)) for f in imu]))
    sent_sat = sc.imu_saturated[sc.imu_sent]
    assert (counts[sent_sat] == 32767).all() and (counts[~sent_sat] < 32767).all()
    assert _core.decode(sc.stream, 2)["stats"]["crc_errors"] == 0
    # Blackout: the camera frames in it carry no blob.
    assert sc.camera_sent.dtype == np.bool_ and sc.camera_t_device.shape == sc.camera_t.shape
    dark = ((sc.camera_t - sc.t_start) >= 2.4 - 1e-9) & ((sc.camera_t - sc.t_start) < 2.6 - 1e-9)
    assert dark.sum() == 5
    seen_frames = set(sc.obs_frame[sc.obs_slot >= 0].tolist())
    assert not seen_frames & set(np.flatnonzero(dark).tolist())
    assert "device reset at 1.000 s" in sc.summary() and "clock jump at 2.000 s by 30" in sc.summary()


@pytest.mark.parametrize(
    ("config", "message"),
    [
        ({"device_reset_at": -1.0}, "device_reset_at"),
        ({"clock_jump_at": 1.0}, "clock_jump_by"),
        ({"clock_jump_at": 1.0, "clock_jump_by": 1e6}, "clock_jump_by"),
        ({"saturate_from": 1.0, "saturate_duration": -1.0}, "saturate_duration"),
        ({"blackout_from": "1"}, "blackout_from must be a number"),
        ({"reset_t0_us": -1}, "reset_t0_us"),
    ],
)
def test_bad_fault_settings_raise_value_error(config: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        _core.simulate({"kind": "static", "duration": 1.0, **config})


def test_cli_simulate_faults(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc = _cli(["--scenario", "static", "--duration", "3", "--out", str(tmp_path), "--reset-at", "1",
               "--reset-gap", "0.5", "--reset-t0-us", "99", "--clock-jump", "2:3600", "--saturate", "0.2:0.1",
               "--blackout", "2.5:0.2"])
    assert rc == 0
    out = capsys.readouterr().out
    assert "device reset at 1.000 s, back at 1.500 s (125 IMU samples not sent)" in out
    assert "clock jump at 2.000 s by 3600" in out and "saturated IMU samples 25" in out
    z = np.load(tmp_path / "truth.npz")
    assert z["imu_sent"].sum() == len(z["t"]) - 125 and int(z["reset_index"]) == 375
    assert abs(z["t_device"][int(z["clock_jump_index"])] - z["t"][int(z["clock_jump_index"])] - (3600 - 1.5 + 99e-6)) < 1e-6
    with pytest.raises(ValueError, match="--clock-jump"):
        _cli(["--scenario", "static", "--out", str(tmp_path / "bad"), "--clock-jump", "2"])
