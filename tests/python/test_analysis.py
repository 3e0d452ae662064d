"""Tests of oitrack.analysis: metrics with known answers, rail fit, I/O, figures, quick report."""
from __future__ import annotations

import importlib.util
import json
import time
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from oitrack.analysis import io, metrics, rail

DT = 0.004  # 250 Hz


def _smooth_motion(t: np.ndarray, seed: int = 0) -> np.ndarray:
    """A smooth, non-periodic 3-D motion (sum of incommensurate sines), metres."""
    rng = np.random.default_rng(seed)
    f = rng.uniform(0.3, 3.0, size=(3, 4))
    a = rng.uniform(0.005, 0.05, size=(3, 4))
    ph = rng.uniform(0, 2 * np.pi, size=(3, 4))
    return np.stack([(a[k] * np.sin(2 * np.pi * f[k] * t[:, None] + ph[k])).sum(axis=1) for k in range(3)], axis=1)


def _rotations(t: np.ndarray) -> Rotation:
    return Rotation.from_rotvec(np.stack([0.3 * np.sin(1.1 * t), 0.2 * np.cos(0.7 * t), 0.1 * t], axis=1))


def _truth(t: np.ndarray) -> io.Poses:
    return io.Poses(t, _smooth_motion(t), io.from_scipy_rotation(_rotations(t)))


# --------------------------------------------------------------------------- rotations, I/O


def test_scipy_rotation_round_trip() -> None:
    r = Rotation.random(200, rng=np.random.default_rng(1))
    q = io.from_scipy_rotation(r)
    assert q.shape == (200, 4)
    assert np.all(q[:, 3] >= 0)  # canonical, scalar last
    back = io.to_scipy_rotation(q)
    assert np.allclose((back * r.inv()).magnitude(), 0.0, atol=1e-12)
    # scalar last: the identity is (0, 0, 0, 1)
    assert np.allclose(io.from_scipy_rotation(Rotation.identity()), [0, 0, 0, 1])
    assert np.allclose(io.to_scipy_rotation([0, 0, 0, 1]).as_matrix(), np.eye(3))
    # a 90° turn about z, scalar last
    s = np.sqrt(0.5)
    assert np.allclose(io.to_scipy_rotation([0, 0, s, s]).apply([1, 0, 0]), [0, 1, 0])


def test_tum_round_trip(tmp_path: Path) -> None:
    t = np.arange(0, 1, DT) + 1234.5
    poses = _truth(t)
    poses.q[::2] *= -1  # sign does not matter; the writer makes qw >= 0
    path = io.write_tum(tmp_path / "est.tum", poses, comment="test")
    text = path.read_text().splitlines()
    assert text[0].startswith("#")
    first = text[2].split()
    assert len(first) == 8 and first[0] == f"{t[0]:.6f}"
    back = io.read_tum(path)
    assert np.allclose(back.t, t, atol=1e-6)
    assert np.allclose(back.p, poses.p, atol=1e-9)
    assert np.allclose((back.rotation() * poses.rotation().inv()).magnitude(), 0, atol=1e-8)
    assert np.all(back.q[:, 3] >= 0)


def test_read_tum_rejects_short_lines(tmp_path: Path) -> None:
    p = tmp_path / "bad.tum"
    p.write_text("# t x y z qx qy qz qw\n0 1 2 3 0 0 0\n")
    with pytest.raises(ValueError, match="8 numbers"):
        io.read_tum(p)


def test_truth_npz_and_recording(tmp_path: Path) -> None:
    t = np.arange(0, 2, DT)
    tr = _truth(t)
    n = len(t)
    np.savez(
        tmp_path / "truth.npz", t=t, p=tr.p, q=tr.q, v=np.zeros((n, 3)),
        accel_bias=np.full((n, 3), 0.1), gyro_bias=np.zeros((n, 3)),
        resolver_t=t[::5], resolver_um=tr.p[::5, 1] * 1e6,
    )
    (tmp_path / "stream.bin").write_bytes(b"\xa5\x5a")
    (tmp_path / "rig.json").write_text('{"format": "oitrack-rig/1", "cameras": [{}, {}]}')
    rec = io.load_recording(tmp_path)
    assert rec.n_cameras == 2 and rec.stream == b"\xa5\x5a"
    assert rec.truth is not None and rec.truth.accel_bias is not None
    assert np.allclose(rec.truth.resolver_m, tr.p[::5, 1])
    assert rec.live is None
    with pytest.raises(OSError, match="lacks"):
        io.load_recording(tmp_path / "nothing")


# --------------------------------------------------------------------------- RMSE, association


def test_rmse_of_known_offset() -> None:
    t = np.arange(0, 10, DT)
    truth = _truth(t)
    off = np.array([0.003, -0.004, 0.0])  # 5 mm
    rot_err = Rotation.from_rotvec([0.0, 0.0, np.radians(2.0)])
    est = io.Poses(t, truth.p + off, io.from_scipy_rotation(rot_err * truth.rotation()))
    assert metrics.position_rmse(est, truth) == pytest.approx(0.005, rel=1e-9)
    assert metrics.position_rmse(est, truth, offset=True) == pytest.approx(0.0, abs=1e-12)
    assert metrics.orientation_rmse(est, truth, degrees=True) == pytest.approx(2.0, rel=1e-9)
    r = metrics.pose_rmse(est, truth)
    assert r.n == len(t) and r.orientation_deg == pytest.approx(2.0, rel=1e-9)


def test_association_interpolates_with_slerp() -> None:
    # estimate at 100 Hz, truth at 250 Hz, same smooth motion: interpolation error only
    tt = np.arange(0, 5, DT)
    te = np.arange(0.005, 4.9, 0.01)
    truth = _truth(tt)
    est = _truth(te)
    a = metrics.associate(est, truth)
    assert a.t[0] >= te[0] and a.t[-1] <= te[-1]  # never extrapolated
    assert metrics.position_rmse(est, truth) < 3e-4
    assert metrics.orientation_rmse(est, truth, degrees=True) < 0.01
    # a gap in the estimate drops the instants inside it
    keep = (te < 2.0) | (te > 3.0)
    gapped = io.Poses(te[keep], est.p[keep], est.q[keep])
    a2 = metrics.associate(gapped, truth, max_gap=0.1)
    assert not np.any((a2.t > 2.0) & (a2.t < 3.0))
    a3 = metrics.associate(est, truth, t_min=1.0)
    assert a3.t[0] >= 1.0


# --------------------------------------------------------------------------- delay


@pytest.mark.parametrize("lag", [0.0013, 0.0237, -0.011, 0.04])
def test_delay_of_a_delayed_copy(lag: float) -> None:
    t = np.arange(0, 20, DT)
    x = _smooth_motion(t, seed=3)
    xd = _smooth_motion(t - lag, seed=3)
    d = metrics.delay(t, xd, t, x)
    assert abs(d - lag) < 0.1 * DT  # a tenth of a sample


def test_delay_of_a_noisy_delayed_copy_on_other_time_stamps() -> None:
    rng = np.random.default_rng(5)
    t = np.arange(0, 30, DT)
    te = np.sort(rng.uniform(0, 30, size=len(t)))
    x = _smooth_motion(t, seed=4)
    xd = _smooth_motion(te - 0.017, seed=4) + rng.normal(scale=2e-4, size=(len(te), 3))
    assert metrics.delay(te, xd, t, x) == pytest.approx(0.017, abs=0.25 * DT)


def test_delay_of_a_held_signal_is_half_the_hold_period_plus_latency() -> None:
    # optical tracking at 25 Hz, held until the next frame, 10 ms late
    t = np.arange(0, 20, DT)
    x = _smooth_motion(t, seed=6)
    frame_t = np.arange(0, 20, 0.04)
    idx = np.searchsorted(frame_t, t - 0.010, side="right") - 1
    held = _smooth_motion(frame_t[np.clip(idx, 0, None)], seed=6)
    assert metrics.delay(t, held, t, x) == pytest.approx(0.010 + 0.020, abs=0.003)


# --------------------------------------------------------------------------- NEES, NIS, biases


def test_nees_of_known_gaussian_errors() -> None:
    rng = np.random.default_rng(7)
    n, k = 20000, 6
    A = rng.normal(size=(n, k, k)) * 0.1
    P = A @ np.swapaxes(A, 1, 2) + 0.01 * np.eye(k)
    e = (np.linalg.cholesky(P) @ rng.normal(size=(n, k, 1)))[..., 0]
    v = metrics.nees(e, P)
    assert v.shape == (n,)
    c = metrics.consistency(v, k)
    assert c.mean == pytest.approx(k, rel=0.03)
    assert c.consistent and 0.93 < c.inside < 0.97
    # over-confident: covariance 4× too small → NEES 4× too large
    c4 = metrics.consistency(metrics.nees(e, P / 4), k)
    assert c4.normalised == pytest.approx(4.0, rel=0.05) and not c4.consistent
    # diagonal covariances
    d = rng.uniform(0.5, 2.0, size=(n, 3))
    e3 = rng.normal(size=(n, 3)) * np.sqrt(d)
    assert metrics.nees(e3, d).mean() == pytest.approx(3.0, rel=0.03)
    assert np.allclose(metrics.nees(e3, d), metrics.nees(e3, d[:, :, None] * np.eye(3)))
    # NIS with a varying number of observations
    s = rng.normal(size=(n, 4))
    assert metrics.consistency(metrics.nis(s, np.ones((n, 4))), 4).consistent
    with pytest.raises(ValueError, match="do not match"):
        metrics.nees(e3, np.ones((n, 4)))


def test_state_errors_in_each_estimators_convention() -> None:
    t = np.arange(0, 2, DT)
    n = len(t)
    truth = io.Truth(t, _smooth_motion(t), io.from_scipy_rotation(_rotations(t)), v=np.zeros((n, 3)),
                     accel_bias=np.zeros((n, 3)), gyro_bias=np.zeros((n, 3)))
    R = _rotations(t)
    small = Rotation.from_rotvec([0.0, 0.02, 0.0])

    class Est:
        def __init__(self, q: np.ndarray) -> None:
            self.t, self.p, self.q, self.v = t, truth.p + 0.001, q, np.zeros((n, 3))
            self.accel_bias, self.gyro_bias = np.tile([0.1, 0.0, 0.0], (n, 1)), np.zeros((n, 3))

    err, idx = metrics.state_errors(Est(io.from_scipy_rotation(small * R)), truth, filter="riekf")
    assert err.shape == (n, 15) and len(idx) == n
    assert np.allclose(err[:, 0:3], 0.001)
    assert np.allclose(err[:, 6:9], [0.0, np.sin(0.01), 0.0], atol=1e-6)  # half angle, camera frame
    assert np.allclose(err[:, 9:12], R.apply([0.1, 0.0, 0.0]), atol=1e-9)  # e_a = R(q)(â_b − a_b)
    # MEKF: q̂ = q ∗ [√(1 − |δθ/2|²), δθ/2] in the body frame (mekf.hpp's inject and error:
    # δθ = 2 vec(q⁻¹ ∗ q̂) = 2 sin(θ/2) for a rotation θ), biases in B
    err_m, _ = metrics.state_errors(Est(io.from_scipy_rotation(R * small)), truth, filter="mekf")
    assert np.allclose(err_m[:, 6:9], [0.0, 2.0 * np.sin(0.01), 0.0], atol=1e-9)
    assert np.allclose(err_m[:, 9:12], [0.1, 0.0, 0.0])
    # the indirect EKF's error is the RIEKF's; optical only: the full rotation vector in C
    err_i, _ = metrics.state_errors(Est(io.from_scipy_rotation(small * R)), truth, filter="indirect")
    assert np.array_equal(err_i, err)
    err_o, _ = metrics.state_errors(Est(io.from_scipy_rotation(small * R)), truth, filter="optical")
    assert np.allclose(err_o[:, 6:9], [0.0, 0.02, 0.0], atol=1e-9)
    with pytest.raises(ValueError, match="unknown estimator 'ukf'"):
        metrics.state_errors(Est(truth.q), truth, filter="ukf")
    # a truth without velocity or biases leaves those blocks NaN
    poses_only = io.Truth(t, truth.p, truth.q)
    e2, _ = metrics.state_errors(Est(truth.q), poses_only)
    assert np.all(np.isnan(e2[:, 3:6])) and np.all(np.isfinite(e2[:, 0:3]))


def test_bias_summary_converging_estimate() -> None:
    t = np.arange(0, 100, 0.1)
    true_b = np.array([-0.3, 0.1, 0.0])
    b = true_b * (1 - np.exp(-t / 5.0))[:, None]
    s = metrics.bias_summary(t, b, np.tile(true_b, (len(t), 1)))
    assert np.allclose(s.final, true_b, atol=1e-6)
    assert np.all(s.settle_time[:2] > 5) and np.all(s.settle_time[:2] < 20)
    assert s.error_norm < 1e-3


# --------------------------------------------------------------------------- rail


def test_rail_fit_recovers_a_known_line() -> None:
    rng = np.random.default_rng(8)
    t = np.arange(0, 60, DT)
    point = np.array([0.05, -0.04, 0.8])
    d = np.array([0.2, 0.95, 0.1])
    d /= np.linalg.norm(d)
    s_true = 0.1 * np.sin(2 * np.pi * 0.2 * t) + 0.03 * np.sin(2 * np.pi * 0.9 * t)
    p = point + np.outer(s_true, d) + rng.normal(scale=3e-4, size=(len(t), 3))
    line = rail.fit_line(p)
    assert abs(abs(line.direction @ d) - 1) < 1e-6
    assert line.distance(point[None])[0] < 1e-4  # the known point is on the fitted line
    # resolver: carriage position with its own zero, µm, at 100 Hz
    rt = np.arange(0, 60, 0.01)
    r_um = (0.1 * np.sin(2 * np.pi * 0.2 * rt) + 0.03 * np.sin(2 * np.pi * 0.9 * rt) + 0.25) * 1e6
    late = point + np.outer(np.interp(t - 0.03, t, s_true), -d)  # 30 ms late, and the line reversed
    ev = rail.evaluate_rail({"riekf": io.Poses(t, p, np.tile([0, 0, 0, 1.0], (len(t), 1))),
                             "optical": io.Poses(t, late, np.tile([0, 0, 0, 1.0], (len(t), 1)))}, rt, r_um)
    r = ev.results["riekf"]
    assert r.rmse < 5e-4 and abs(r.delay) < 0.002
    assert r.offset == pytest.approx(-0.25, abs=1e-3)  # resolver zero removed
    # the line is fitted to the RIEKF; an estimate moving the other way correlates negatively
    assert ev.results["optical"].rmse > 0.1
    good = rail.evaluate_rail({"riekf": io.Poses(t, p, np.tile([0, 0, 0, 1.0], (len(t), 1))),
                               "optical": io.Poses(t, point + np.outer(np.interp(t - 0.03, t, s_true), d),
                                                   np.tile([0, 0, 0, 1.0], (len(t), 1)))}, rt, r_um)
    assert good.results["optical"].delay == pytest.approx(0.03, abs=0.001)
    assert good.results["optical"].perpendicular_rms < 1e-4
    _, pts = good.resolver_points(t[:10])
    assert np.allclose(pts, p[:10], atol=2e-3)


# --------------------------------------------------------------------------- figures


def _fake_rail(t: np.ndarray) -> rail.RailEvaluation:
    point, d = np.array([0.0, 0.0, 0.8]), np.array([0.0, 1.0, 0.0])
    s = 0.1 * np.sin(2 * np.pi * 0.5 * t)
    q = np.tile([0, 0, 0, 1.0], (len(t), 1))
    frames = np.floor((t - 0.01) / 0.04) * 0.04
    est = {"riekf": io.Poses(t, point + np.outer(s, d), q),
           "optical": io.Poses(t, point + np.outer(0.1 * np.sin(2 * np.pi * 0.5 * frames), d) + 0.002, q)}
    return rail.evaluate_rail(est, t, s * 1e6)


def test_figures_are_written(tmp_path: Path) -> None:
    from oitrack.analysis import figures

    t = np.arange(0, 10, DT)
    ev = _fake_rail(t)
    accel_bias = -0.4 * (1 - np.exp(-t[:, None] / 2)) * np.ones((1, 3))
    b = figures.BiasTrace(t, accel_bias, np.radians(0.7) * np.ones((len(t), 3)))
    paths = [
        figures.fig2(ev, b, tmp_path / "fig2.png"),
        figures.fig3(ev, tmp_path / "fig3.png"),
    ]

    class BW:
        def __init__(self, f: np.ndarray, a: np.ndarray, d: np.ndarray) -> None:
            self.freq, self.amplitude, self.delay = f, a, d

    f = np.array([0.5, 2, 10, 20, 60])
    paths.append(figures.bandwidth_plot({"riekf": BW(f, np.ones(5), np.zeros(5)),
                                         "optical": BW(f, 1 - f / 100, 0.02 + 0 * f)}, tmp_path / "bw.png"))

    class Occ:
        def __init__(self) -> None:
            self.t, self.error, self.hidden = t, np.abs(np.sin(t)) * 1e-3, [(2.0, 3.0)]

    paths.append(figures.occlusion_plot({"all markers hidden": {"riekf": Occ()}, "one left": {"riekf": Occ()}},
                                        tmp_path / "occ.png"))
    for p in paths:
        assert p.exists() and p.stat().st_size > 5000
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # the detail window picked is where optical tracking lags most: on a steep part of the motion
    t0 = figures.pick_detail_window(ev)
    assert 0.0 <= t0 <= 10.0


def test_figure_panels_labels_and_layers() -> None:
    from oitrack.analysis import figures

    t = np.arange(0, 10, DT)
    ev = _fake_rail(t)
    b = figures.BiasTrace(t, np.zeros((len(t), 3)), np.zeros((len(t), 3)))
    fig = figures.fig2_figure(ev, b)
    ax_y, ax_a, ax_g = fig.axes[:3]
    # One naming for both bias panels, both in the body frame.
    assert [x.get_text() for x in ax_a.get_legend().get_texts()] == ["accel X", "accel Y", "accel Z"]
    assert [x.get_text() for x in ax_g.get_legend().get_texts()] == ["gyro X", "gyro Y", "gyro Z"]
    assert "body frame" in ax_a.get_ylabel() and "body frame" in ax_g.get_ylabel()
    # The RIEKF above optical tracking, not hidden under it.
    z = {ln.get_label(): ln.get_zorder() for ln in ax_y.get_lines()}
    assert z[figures._label("riekf")] > z[figures._label("optical")]
    # errors.png: one panel per estimator on shared axes, so close curves do not hide each other.
    errs = {"riekf": np.full(len(t), 1.0), "mekf": np.full(len(t), 1.01), "indirect": np.full(len(t), 0.99)}
    fig = figures.error_figure(t, errs)
    assert len(fig.axes) == 3
    assert [ax.get_title(loc="left") for ax in fig.axes] == [figures._label(n) for n in errs]
    assert all(len(ax.get_lines()) == 1 for ax in fig.axes)
    assert len({ax.get_ylim() for ax in fig.axes}) == 1  # shared y axis


# --------------------------------------------------------------------------- quick report end to end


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


@pytest.mark.skipif(not _can_simulate_and_replay(), reason="needs oitrack.sim and oitrack.offline")
def test_quick_report_end_to_end(tmp_path: Path) -> None:
    from oitrack import cli

    start = time.perf_counter()
    rc = cli.main(["report", str(tmp_path / "out"), "--quick"])
    elapsed = time.perf_counter() - start
    assert rc == 0
    md = (tmp_path / "out" / "report.md").read_text()
    assert "Fig. 2" in md and "Fig. 3" in md and "| riekf" in md.lower()
    for png in ("fig2.png", "fig3.png", "bandwidth.png", "occlusion.png", "health_riekf.png"):
        assert (tmp_path / "out" / png).stat().st_size > 5000
    assert "### Filter health (direct RIEKF)" in md and "![filter health](health_riekf.png)" in md
    assert elapsed < 45
    # Every experiment shortened, the occlusion runs too (8 s in the full report).
    from oitrack.analysis.report import ReportConfig

    run = json.loads((tmp_path / "out" / "report.json").read_text())["occlusion_run"]
    assert run["duration_s"] == 5.0 < ReportConfig().occlusion_duration
    assert "Markers hidden during 5 s of hand-held motion, from 2.5 s on" in md


@pytest.mark.skipif(not _can_simulate_and_replay(), reason="needs oitrack.sim and oitrack.offline")
def test_report_on_an_existing_recording(tmp_path: Path) -> None:
    from oitrack import cli, replay, sim

    sc = sim.simulate(sim.ScenarioConfig(kind="rail", duration=8.0, seed=4))
    rec = tmp_path / "rec"
    sc.write(rec)
    live = replay(sc.rig, sc.stream, "riekf")  # stands in for a TUM file oitrack-rt wrote
    io.write_tum(rec / "live.tum", live)
    assert cli.main(["report", str(tmp_path / "out"), "--recording", str(rec), "--no-progress"]) == 0
    out = tmp_path / "out"
    md = (out / "report.md").read_text()
    assert "Rail evaluation" in md and "live vs. offline RIEKF replay" in md
    est = io.read_tum(out / "riekf.tum")  # evo-readable export, same poses as the replay
    assert len(est) == len(live) and np.allclose(est.p, live.p, atol=1e-8)
    assert (out / "fig2.png").stat().st_size > 5000
    assert "### Filter health (direct RIEKF)" in md and (out / "health_riekf.png").stat().st_size > 5000
    health = json.loads((out / "report.json").read_text())["health"]["riekf"]
    assert 0.5 < health["mean_nis_per_dof"] < 2.0 and health["frames"] > 100
    # The other Kalman filters' health beside it (optical-only tracking has no innovations).
    healths = json.loads((out / "report.json").read_text())["health"]
    assert set(healths) == {"riekf", "mekf", "indirect"}
    assert all(0.5 < h["mean_nis_per_dof"] < 2.0 and h["frames"] > 100 for h in healths.values())
    assert "### Filter health of the other estimators" in md
    ev = io.load_recording(rec)
    assert ev.live is not None and ev.truth is not None and ev.truth.resolver_um is not None
    # One RMSE definition (warm-up left out): the live poses are the offline
    # RIEKF's here, so the live line and the table's riekf row agree.
    import re

    m = re.search(r"Live track against the truth \(from 1 s after its first pose\): position RMSE ([0-9.]+) mm, "
                  r"orientation RMSE ([0-9.]+)°", md)
    assert m, md
    row = next(r for r in json.loads((out / "report.json").read_text())["compare"] if r["filter"] == "riekf")
    assert float(m.group(1)) == float(f"{row['position_rmse'] * 1e3:.3g}")
    assert float(m.group(2)) == float(f"{np.degrees(row['orientation_rmse']):.3g}")
    assert "Accuracy from 1 s after each estimator's first pose on" in md
