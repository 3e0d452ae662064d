"""`oitrack view` (rerun): the saved .rrd, read back with rerun's own RrdReader,
holds the scene (cameras as pinholes from the rig, the pose, trail, markers,
per-camera blobs with their associations and the predicted projections) and
the time series on the device timeline; live from oitrack-rt's UDP poses."""
from __future__ import annotations

import collections
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import oitrack
from oitrack.cli import main
from oitrack.demo import find_rt
from oitrack.sim import ScenarioConfig, simulate
from oitrack.view import parse_datagram

rr_chunk = pytest.importorskip("rerun.chunk", reason="the view extra (rerun-sdk)")

CLI = [sys.executable, "-m", "oitrack.cli"]


def read_rrd(path: Path) -> dict[str, dict[str, Any]]:
    """Per entity: rows on the device timeline (static rows apart) and every component column's values."""
    out: dict[str, dict[str, Any]] = collections.defaultdict(lambda: {"rows": 0, "static": 0, "cols": {}})
    for c in rr_chunk.RrdReader(path).stream().to_chunks():
        e = out[c.entity_path.lstrip("/")]
        rb = c.to_record_batch()
        if c.is_static:
            e["static"] += c.num_rows
        else:
            assert "device" in c.timeline_names, c.entity_path
            e["rows"] += c.num_rows
            # the duration timeline in seconds (its nanoseconds; timedelta stops at µs)
            e.setdefault("device", []).extend((rb.column("device").cast("int64").to_numpy() * 1e-9).tolist())
        for name in rb.schema.names:
            if ":" in name:
                e["cols"].setdefault(name, []).extend(rb.column(name).to_pylist())
    return dict(out)


@pytest.fixture(scope="module")
def viewed(tmp_path_factory: pytest.TempPathFactory) -> tuple[Any, Any, dict[str, dict[str, Any]]]:
    # Reflections (spurious blobs) so that some blobs are rejected.
    sc = simulate(ScenarioConfig(kind="rail", duration=6.0, seed=3, spurious_rate=0.5))
    paths = sc.write(tmp_path_factory.mktemp("view"))
    rrd = paths["stream"].parent / "run.rrd"
    assert main(["view", "--rig", str(paths["rig"]), "--input", str(paths["stream"]), "--save", str(rrd)]) == 0
    traj = oitrack.replay(paths["rig"], paths["stream"], record_associations=True, record_health=True)
    return sc, traj, read_rrd(rrd)


def test_the_rrd_holds_the_scene(viewed: tuple[Any, Any, dict[str, dict[str, Any]]]) -> None:
    sc, traj, ents = viewed
    want = {"world", "world/body", "world/body/markers", "world/trail", "plots/status"}
    want |= {f"world/cameras/{i}{s}" for i in range(2) for s in ("", "/image", "/image/blobs", "/image/predicted")}
    want |= {f"plots/{k}/{a}" for k in ("position", "position_sigma", "accel_bias", "gyro_bias") for a in "xyz"}
    assert want <= set(ents), sorted(want - set(ents))
    # Cameras: pinholes with the rig's K and size; camera 1 placed at its centre -Rᵀ T in camera 0's frame.
    for i, cam in enumerate(sc.rig["cameras"]):
        pin = ents[f"world/cameras/{i}/image"]["cols"]
        k = np.array(pin["Pinhole:image_from_camera"][0]).reshape(3, 3).T  # stored column-major
        assert np.array_equal(k, np.array(cam["K"])) and pin["Pinhole:resolution"][0] == [[cam["width"], cam["height"]]]
    r, t = np.array(sc.rig["stereo"]["R"]), np.array(sc.rig["stereo"]["T"])
    (centre,) = ents["world/cameras/1"]["cols"]["Transform3D:translation"][0]  # one row of one instance
    assert np.allclose(centre, -r.T @ t, atol=1e-12)
    # The pose on the device timeline, pose by pose.
    body = ents["world/body"]
    assert body["rows"] == len(traj)
    device = np.array(body["device"])
    assert np.abs(device - traj.t).max() < 1e-6
    # rerun keeps transforms in float32.
    assert np.array_equal(np.array(body["cols"]["Transform3D:translation"]).reshape(-1, 3), traj.p.astype(np.float32))
    assert np.array_equal(np.array(body["cols"]["Transform3D:quaternion"]).reshape(-1, 4), traj.q.astype(np.float32))
    got_markers = np.array(ents["world/body/markers"]["cols"]["Points3D:positions"][0])
    assert np.array_equal(got_markers, np.array(sc.rig["markers"], dtype=np.float32))
    assert ents["world/trail"]["rows"] > 10


def test_time_series(viewed: tuple[Any, Any, dict[str, dict[str, Any]]]) -> None:
    _, traj, ents = viewed
    for k, a in enumerate("xyz"):
        assert np.array_equal(np.ravel(ents[f"plots/position/{a}"]["cols"]["Scalars:scalars"]), traj.p[:, k])
        assert np.array_equal(np.ravel(ents[f"plots/gyro_bias/{a}"]["cols"]["Scalars:scalars"]), traj.gyro_bias[:, k])
        assert np.array_equal(np.ravel(ents[f"plots/accel_bias/{a}"]["cols"]["Scalars:scalars"]),
                              traj.accel_bias[:, k])
        sig = np.ravel(ents[f"plots/position_sigma/{a}"]["cols"]["Scalars:scalars"])
        assert np.array_equal(sig, np.sqrt(traj.cov_diag[:, k]))
    assert np.array_equal(np.ravel(ents["plots/status"]["cols"]["Scalars:scalars"]), traj.status.astype(float))
    # The filter's health: batch NIS per camera frame inside its χ² band, on the device timeline.
    h = traj.health
    ok = np.isfinite(h.nis) & (h.dof > 0)
    assert ok.sum() > 50
    nis = ents["plots/nis/batch"]
    assert np.array_equal(np.ravel(nis["cols"]["Scalars:scalars"]), h.nis[ok])
    assert np.abs(np.array(nis["device"]) - h.t[ok]).max() < 1e-6
    lo = np.ravel(ents["plots/nis/chi2_lower"]["cols"]["Scalars:scalars"])
    hi = np.ravel(ents["plots/nis/chi2_upper"]["cols"]["Scalars:scalars"])
    assert np.all(lo < h.dof[ok]) and np.all(h.dof[ok] < hi)
    assert np.array_equal(np.ravel(ents["plots/nis/test"]["cols"]["Scalars:scalars"]), h.nis_threshold[ok])


def test_blobs_associations_and_predictions(viewed: tuple[Any, Any, dict[str, dict[str, Any]]]) -> None:
    sc, traj, ents = viewed
    n_frames = len(oitrack._core.decode(sc.stream, 2)["camera_t"])
    for c in range(2):
        blobs = ents[f"world/cameras/{c}/image/blobs"]
        pred = ents[f"world/cameras/{c}/image/predicted"]
        assert blobs["rows"] == n_frames and pred["rows"] >= n_frames - 1
        labels = [x for row in blobs["cols"]["Points2D:labels"] for x in (row or [])]
        counts = collections.Counter(labels)
        assert counts["rejected"] > 0 and {"m0", "m1", "m2"} <= set(counts)  # the reflections stay unassociated
        assert sum(v for k, v in counts.items() if k != "rejected") == int(np.sum(traj.associations["camera"] == c))
        # Late in the run (the last frame the tracker applied) each associated blob lies within a few
        # pixels of its marker's prediction.
        rows = [i for i, lab in enumerate(blobs["cols"]["Points2D:labels"]) if sum(x != "rejected" for x in lab) == 3]
        last = rows[-1]
        assert last > 0.9 * n_frames
        pos_b, lab_b = blobs["cols"]["Points2D:positions"][last], blobs["cols"]["Points2D:labels"][last]
        k = pred["device"].index(blobs["device"][last])  # the prediction at the same exposure
        pos_p, lab_p = pred["cols"]["Points2D:positions"][k], pred["cols"]["Points2D:labels"][k]
        predicted = {lab[1:]: np.array(p) for lab, p in zip(lab_p, pos_p)}
        matched = [(np.array(p), predicted[lab[1:]]) for lab, p in zip(lab_b, pos_b) if lab != "rejected"]
        assert len(matched) == 3
        assert max(float(np.linalg.norm(a - b)) for a, b in matched) < 3.0


def test_live_from_oitrack_rt_udp(tmp_path: Path) -> None:
    sc = simulate(ScenarioConfig(kind="rail", duration=4.0, seed=2))
    paths = sc.write(tmp_path / "run")
    rrd = tmp_path / "live.rrd"
    view = subprocess.Popen([*CLI, "view", "--udp", "127.0.0.1:0", "--rig", str(paths["rig"]), "--save", str(rrd),
                             "--duration", "60"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = view.stdout.readline() if view.stdout else ""
        assert line.startswith("listening on 127.0.0.1:"), line + (view.stderr.read() if view.stderr else "")
        port = line.split()[2].rpartition(":")[2]
        tum = tmp_path / "rt.tum"
        rt = subprocess.run([find_rt(), "--rig", str(paths["rig"]), "--input", str(paths["stream"]),
                             "--udp", f"127.0.0.1:{port}", "--output", str(tum)], capture_output=True, timeout=60)
        assert rt.returncode == 0, rt.stderr
    finally:
        view.send_signal(signal.SIGINT)
        _, err = view.communicate(timeout=60)
    assert view.returncode == 0, err
    ref = np.loadtxt(tum)
    ents = read_rrd(rrd)
    assert f"poses {len(ref)}," in err
    assert ents["world/body"]["rows"] == len(ref)
    got = np.array(ents["world/body"]["cols"]["Transform3D:translation"]).reshape(-1, 3)
    assert np.array_equal(got, ref[:, 1:4].astype(np.float32))  # rerun's float32 of the datagrams' numbers
    assert ents["world/cameras/1/image"]["static"] == 1  # the rig's cameras
    assert len(ents["plots/status"]["cols"]["Scalars:scalars"]) == len(ref)
    # The arrival delay beyond the quickest pose so far: one per pose, ≥ 0, the first 0.
    lag = np.ravel(ents["plots/latency/arrival_ms"]["cols"]["Scalars:scalars"])
    assert len(lag) == len(ref) and lag[0] == 0.0 and np.all(np.isfinite(lag) & (lag >= 0.0))


def test_datagram_and_bad_use(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    p = parse_datagram(b"12.345678 0.100000000 -0.200000000 1.300000000 0.0 0.0 0.0 1.0 COASTING\n")
    assert (p.t, p.p, p.q, p.status) == (12.345678, (0.1, -0.2, 1.3), (0.0, 0.0, 0.0, 1.0), 1)
    with pytest.raises(ValueError, match="not an oitrack-rt pose datagram"):
        parse_datagram(b"hello")
    for args, want in ((["--udp", "127.0.0.1:99999", "--save", "x.rrd"], "port in 0..65535"),
                       (["--udp", "127.0.0.1:0"], "nowhere to show the view"),
                       (["--udp", "127.0.0.1:0", "--save", str(tmp_path / "no" / "x.rrd")], "does not exist"),
                       (["--input", str(tmp_path / "none.bin"), "--rig", str(tmp_path / "r.json"), "--save", "x.rrd"],
                        "cannot open")):
        assert main(["view", *args]) == 2, args
        err = capsys.readouterr().err
        assert len(err.splitlines()) == 1 and want in err, err
    assert not (tmp_path / "x.rrd").exists()


def test_view_of_an_mcap_takes_its_rig_attachment(tmp_path: Path) -> None:
    pytest.importorskip("mcap_ros2.writer", reason="the mcap extra")
    sc = simulate(ScenarioConfig(kind="static", duration=2.0, seed=4))
    paths = sc.write(tmp_path / "run")
    mcap = tmp_path / "run.mcap"
    assert main(["export", "--mcap", str(mcap), "--rig", str(paths["rig"]), "--input", str(paths["stream"])]) == 0
    rrd = tmp_path / "run.rrd"
    assert main(["view", "--input", str(mcap), "--save", str(rrd)]) == 0
    ents = read_rrd(rrd)
    traj = oitrack.replay(paths["rig"], paths["stream"])
    assert ents["world/body"]["rows"] == len(traj) > 0
    assert ents["world/cameras/0/image"]["static"] == 1
