"""`oitrack calibrate` end to end: OpenCV's stereo chessboard set against
OpenCV's reference figures (../shared/data/opencv-stereo/README.md), point
lists of a synthetic 4-LED target against the camera that made them, and the
one-line messages bad input gets (exit status 2)."""
from __future__ import annotations

import json
import math
import os
import re
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import oitrack
from oitrack import _core
from oitrack.cli import main

# The shared data folder (never copied into the repo): OITRACK_SHARED_DATA, else ../shared/data.
DATA = Path(os.environ.get("OITRACK_SHARED_DATA", Path(__file__).parents[2] / ".." / "shared" / "data")) / "opencv-stereo"

# OpenCV's modules/python/test/test_calibration.py, flags 0, square 1.0.
REF_RMS = 0.196334638034
REF_K = (532.80992189, 532.93346422, 342.4952186, 233.8879292)
REF_DIST = (-0.281325576, 0.0291130406, 0.0012123433, -0.000140825372, 0.154865844)

LEDS = np.array([[0.0, 0.0, 0.0], [0.20, 0.0, 0.0], [0.17, 0.13, 0.0], [0.02, 0.15, 0.0]])


def run_cli(args: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    rc = main(["calibrate", *args])
    out, err = capsys.readouterr()
    return rc, out, err


def k_of(cam: dict) -> tuple[float, float, float, float]:
    k = cam["K"]
    return k[0][0], k[1][1], k[0][2], k[1][2]


def centre_of_camera1(rig: dict) -> np.ndarray:
    """Camera 1's centre in camera 0's frame: X1 = R X0 + T  ⇒  c = −Rᵀ T."""
    r = np.array(rig["stereo"]["R"])
    t = np.array(rig["stereo"]["T"])
    return -r.T @ t


# --- chessboard images: once per session --------------------------------------


@pytest.fixture(scope="session")
def mono_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[int, dict]:
    out = tmp_path_factory.mktemp("mono") / "cam.json"
    rc = main(["calibrate", "mono", "--images", str(DATA / "left*.jpg"), "--board", "9x6", "--square", "1.0",
               "--name", "left", "--out", str(out)])
    return rc, json.loads(out.read_text())


@pytest.fixture(scope="session")
def stereo_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[int, Path]:
    out = tmp_path_factory.mktemp("stereo") / "rig.json"
    rc = main(["calibrate", "stereo", "--cam0", str(DATA / "right*.jpg"), "--cam1", str(DATA / "left*.jpg"),
               "--board", "9x6", "--square", "1.0", "--names", "right,left", "--out", str(out)])
    return rc, out


def test_mono_reproduces_opencvs_reference(mono_run: tuple[int, dict]) -> None:
    rc, report = mono_run
    assert rc == 0
    cam, cal = report["camera"], report["calibration"]
    assert cal["rms"] == pytest.approx(REF_RMS, abs=0.01)
    assert sum(abs(a - b) for a, b in zip(k_of(cam), REF_K)) <= 10.0
    assert len(cam["dist"]) == 5
    assert sum(abs(a - b) for a, b in zip(cam["dist"], REF_DIST)) <= 0.05
    assert (cam["name"], cam["width"], cam["height"]) == ("left", 640, 480)
    assert cam["K"][2] == [0.0, 0.0, 1.0] and cam["K"][0][1] == 0.0
    assert len(cal["per_view"]) == 13 and all(v["rms"] < 0.5 for v in cal["per_view"])
    assert cal["rejected"] == []
    assert cal["flags"] == 0 and cal["board"] == [9, 6] and cal["square"] == 1.0
    assert len(cal["images"]) == 13 and all(Path(p).name.startswith("left") for p in cal["images"])


def test_stereo_writes_a_rig_the_validator_loads(stereo_run: tuple[int, Path]) -> None:
    rc, out = stereo_run
    assert rc == 0
    text = out.read_text()
    normalised = json.loads(_core.rig_validate(text, str(out)))
    rig = json.loads(text)
    assert [c["name"] for c in rig["cameras"]] == ["right", "left"]
    assert normalised["cameras"][0]["K"] == rig["cameras"][0]["K"]
    cal = rig["calibration"]
    assert cal["rms"] < 0.5
    assert cal["n_views"] == 13 and cal["rejected"] == []
    baseline = float(np.linalg.norm(rig["stereo"]["T"]))
    assert baseline == pytest.approx(3.34, abs=0.05)
    assert cal["baseline"] == pytest.approx(baseline)
    # The left camera sits at negative x in the right camera's (camera 0's) frame.
    c = centre_of_camera1(rig)
    assert c[0] < 0 and abs(c[0]) > 0.9 * baseline
    assert cal["flag_names"] == ["FIX_INTRINSIC"]
    # Keys calibration cannot know got documented defaults, and say so.
    assert cal["defaults"] == ["markers", "imu", "camera"]
    assert len(rig["markers"]) == 3 and rig["imu"]["rate_hz"] == 250.0 and rig["camera"]["pixel_noise"] == 0.5
    assert [Path(p).name for p in cal["images"]["cam0"]][:2] == ["right01.jpg", "right02.jpg"]
    # Camera 1 alone is the left set's mono calibration.
    assert cal["mono"][1]["rms"] == pytest.approx(REF_RMS, abs=0.01)


def test_find_chessboard_binding() -> None:
    d = _core.find_chessboard(str(DATA / "left01.jpg"), (9, 6))
    assert d["found"] and d["corners"].shape == (54, 2) and (d["width"], d["height"]) == (640, 480)
    pairs, rejected, by_number = _core.pair_images(["a/right01.jpg", "a/right03.jpg"], ["b/left01.jpg"])
    assert by_number and pairs == [("a/right01.jpg", "b/left01.jpg")]
    assert rejected[0]["image"] == "a/right03.jpg"


# --- point lists: a synthetic 4-LED target ---------------------------------------


def rotation(ax: float, ay: float, az: float) -> np.ndarray:
    cx, sx, cy, sy, cz, sz = math.cos(ax), math.sin(ax), math.cos(ay), math.sin(ay), math.cos(az), math.sin(az)
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return rz @ ry @ rx


def truth_rig(k0: tuple, dist0: list, k1: tuple, dist1: list, r: np.ndarray, t: list) -> dict:
    def cam(name: str, k: tuple, dist: list) -> dict:
        fx, fy, cx, cy = k
        return {"name": name, "width": 1024, "height": 768, "K": [[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]],
                "dist": dist}

    return {"format": "oitrack-rig/1", "cameras": [cam("right", k0, dist0), cam("left", k1, dist1)],
            "stereo": {"R": r.tolist(), "T": t},
            "markers": [[0.06, 0.0, 0.02], [-0.03, 0.05, 0.02], [-0.03, -0.05, 0.02]],
            "imu": {"rate_hz": 250.0, "gyro_scale": 0.0012786, "accel_scale": 0.024732, "gyro_noise": 8.7e-4,
                    "accel_noise": 0.018, "gyro_bias_walk": 1e-4, "accel_bias_walk": 1e-3},
            "camera": {"rate_hz": 25.0, "pixel_noise": 0.5}}


def synthesise(rig: dict, n_views: int, cameras: tuple[int, ...], seed: int) -> list[str]:
    """CSV rows (view,camera,point,x,y) of n_views placements of the LED target
    that every camera in `cameras` sees whole, projected by oitrack's Camera."""
    text = json.dumps(rig)
    k = rig["cameras"][0]["K"]
    rng = np.random.default_rng(seed)
    rows: list[str] = []
    view = 0
    while view < n_views:
        r = rotation(rng.uniform(-0.7, 0.7), rng.uniform(-0.7, 0.7), rng.uniform(-1.5, 1.5))
        u, v, z = rng.uniform(150, 874), rng.uniform(120, 648), rng.uniform(0.7, 1.5)
        t = z * np.array([(u - k[0][2]) / k[0][0], (v - k[1][2]) / k[1][1], 1.0]) - r @ LEDS.mean(axis=0)
        x0 = LEDS @ r.T + t
        px = [_core.camera_project(text, c, x0) for c in cameras]
        if not all(np.all(np.isfinite(p)) and np.all(p >= 0) and np.all(p[:, 0] <= 1023) and np.all(p[:, 1] <= 767)
                   for p in px):
            continue
        for c, p in zip(cameras, px):
            rows += [f"f{view},{c},{i},{x:.10g},{y:.10g}" for i, (x, y) in enumerate(p)]
        view += 1
    return rows


def write_target(path: Path, points: np.ndarray) -> Path:
    path.write_text("# LED target, metres\nx,y,z\n" + "".join(f"{x},{y},{z}\n" for x, y, z in points))
    return path


def test_points_mono_recovers_the_camera(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    k_true = (1334.0, 1329.0, 515.3, 380.7)
    rig = truth_rig(k_true, [-0.06, 0.03, 0.0, 0.0, 0.0], k_true, [], np.eye(3), [-0.2, 0.0, 0.0])
    rows = synthesise(rig, 20, (0,), seed=5)
    rows += ["partial,0,0,500,400", "partial,0,1,600,400", "partial,0,3,520,500"]  # an LED hidden
    csv = tmp_path / "views.csv"
    csv.write_text("view,camera,point,x,y\n" + "\n".join(rows) + "\n")
    out = tmp_path / "wii.json"
    rc, stdout, err = run_cli(["points", "--csv", str(csv), "--target", str(write_target(tmp_path / "t.csv", LEDS)),
                               "--out", str(out)], capsys)
    assert rc == 0, err
    report = json.loads(out.read_text())
    for got, want in zip(k_of(report["camera"]), k_true):
        assert got == pytest.approx(want, abs=0.05)
    assert report["camera"]["dist"][0] == pytest.approx(-0.06, abs=1e-3)
    cal = report["calibration"]
    assert cal["rms"] < 1e-3 and cal["n_views"] == 20 and cal["method"] == "point-list"
    assert cal["rejected"] == [{"view": "partial", "reason": "only 3 of the 4 target points; a view needs at least 4"}]
    assert "left out partial" in stdout


def test_points_fix_k3_and_tangential_terms_unless_asked(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # Pixel noise on 4 LEDs per view: free k3 / p1 p2 would soak it up.
    k_true = (1334.0, 1329.0, 515.3, 380.7)
    rig = truth_rig(k_true, [-0.06, 0.03, 0.0, 0.0, 0.0], k_true, [], np.eye(3), [-0.2, 0.0, 0.0])
    rng = np.random.default_rng(11)
    rows = []
    for row in synthesise(rig, 12, (0,), seed=6):
        v, c, i, x, y = row.split(",")
        rows.append(f"{v},{c},{i},{float(x) + rng.normal(0, 0.3):.6f},{float(y) + rng.normal(0, 0.3):.6f}")
    csv = tmp_path / "views.csv"
    csv.write_text("# four LEDs\nview,camera,point,x,y\n" + "\n".join(rows) + "\n")
    target = str(write_target(tmp_path / "t.csv", LEDS))
    rc, _, err = run_cli(["points", "--csv", str(csv), "--target", target, "--out", str(tmp_path / "a.json")], capsys)
    assert rc == 0, err
    dist = json.loads((tmp_path / "a.json").read_text())["camera"]["dist"]
    assert dist[2] == 0.0 and dist[3] == 0.0 and dist[4] == 0.0  # p1, p2, k3 fixed
    assert dist[0] != 0.0 and "warning" not in err
    rc, _, err = run_cli(["points", "--csv", str(csv), "--target", target, "--out", str(tmp_path / "b.json"),
                          "--fit-k3", "--fit-tangent-dist"], capsys)
    assert rc == 0
    dist = json.loads((tmp_path / "b.json").read_text())["camera"]["dist"]
    assert dist[4] != 0.0 and dist[2] != 0.0
    assert err.startswith("  warning: k3, p1, p2 fitted from 4 points per view: a poorly conditioned fit"), err
    assert len(err.splitlines()) == 1


def test_points_stereo_updates_a_rig_and_keeps_its_keys(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    r_true = rotation(0.01, 0.12, -0.02)
    t_true = [-0.25, 0.01, 0.03]
    truth = truth_rig((1334.0, 1334.0, 511.5, 383.5), [-0.04, 0.0, 0.0, 0.0, 0.0],
                      (1310.0, 1312.0, 505.0, 390.0), [-0.03, 0.01, 0.0, 0.0, 0.0], r_true, t_true)
    csv = tmp_path / "views.csv"
    csv.write_text("view,camera,point,x,y\n" + "\n".join(synthesise(truth, 20, (0, 1), seed=9)) + "\n")
    # The rig being updated: its own sensor unit, gravity and an extra section.
    base = truth_rig((1000.0, 1000.0, 500.0, 400.0), [], (1000.0, 1000.0, 500.0, 400.0), [], np.eye(3), [0.3, 0, 0])
    base["markers"] = [[0.1, 0.0, 0.0], [0.0, 0.1, 0.0], [0.0, 0.0, 0.1], [0.05, 0.05, 0.05]]
    base["gravity"] = [0.0, 9.81, 0.0]
    base["imu"]["gyro_noise"] = 1e-3
    base["notes"] = {"operator": "kept"}
    out = tmp_path / "rig.json"
    out.write_text(json.dumps(base))
    inline_target = ";".join(f"{x},{y}" for x, y, _ in LEDS)
    rc, stdout, err = run_cli(["points", "--stereo", "--csv", str(csv), "--target", inline_target,
                               "--names", "right,left", "--out", str(out)], capsys)
    assert rc == 0, err
    rig = json.loads(out.read_text())
    _core.rig_validate(json.dumps(rig))
    for key in ("markers", "gravity", "imu", "notes", "camera"):
        assert rig[key] == base[key], key
    assert rig["calibration"]["defaults"] == []
    assert np.allclose(rig["stereo"]["T"], t_true, atol=1e-4)
    assert np.allclose(rig["stereo"]["R"], r_true, atol=1e-4)
    assert k_of(rig["cameras"][1]) == pytest.approx((1310.0, 1312.0, 505.0, 390.0), abs=0.05)
    assert rig["calibration"]["per_view"][0]["view"] == "f0"
    assert "wrote" in stdout


def _camera_frame(seq: int, per_camera: list[np.ndarray], slots: int = 4) -> bytes:
    """One CAMERA frame (wire-protocol.md) with these blobs per camera, in the given slot order."""
    payload = bytearray()
    for blobs in per_camera:
        for k in range(slots):
            if k < len(blobs):
                x, y = blobs[k]
                payload += struct.pack("<HHB", round(x * 16), round(y * 16), 3)
            else:
                payload += struct.pack("<HHB", 0xFFFF, 0xFFFF, 0)
    return _core.encode_frame(2, seq, 40_000 * seq, bytes(payload))


def _moving_target(rig: dict, placements: int, seed: int, steps: int = 10) -> tuple[bytes, list[dict[int, np.ndarray]]]:
    """A recording of the LED target moved smoothly through random placements that both cameras see
    whole (`steps` frames at 25 Hz from one to the next), its blobs in a new random slot order each frame,
    with each frame's true blob positions per camera."""
    from scipy.spatial.transform import Rotation, Slerp

    text = json.dumps(rig)
    k = rig["cameras"][0]["K"]
    rng = np.random.default_rng(seed)

    def project(r: np.ndarray, t: np.ndarray) -> list[np.ndarray] | None:
        x0 = LEDS @ r.T + t
        px = [np.asarray(_core.camera_project(text, c, x0)) for c in (0, 1)]
        ok = all(np.all(np.isfinite(p)) and np.all(p >= 0) and np.all(p[:, 0] <= 1023) and np.all(p[:, 1] <= 767)
                 for p in px)
        return px if ok else None

    def placement() -> tuple[np.ndarray, np.ndarray]:
        r = rotation(rng.uniform(-0.7, 0.7), rng.uniform(-0.7, 0.7), rng.uniform(-1.5, 1.5))
        u, v, z = rng.uniform(150, 874), rng.uniform(120, 648), rng.uniform(0.7, 1.5)
        return r, z * np.array([(u - k[0][2]) / k[0][0], (v - k[1][2]) / k[1][1], 1.0]) - r @ LEDS.mean(axis=0)

    frames: list[dict[int, np.ndarray]] = []
    r0, t0 = placement()
    while project(r0, t0) is None:
        r0, t0 = placement()
    while len(frames) < placements * steps:
        r1, t1 = placement()
        slerp = Slerp([0.0, 1.0], Rotation.from_matrix([r0, r1]))
        path = [project(slerp(s).as_matrix(), (1 - s) * t0 + s * t1) for s in np.arange(1, steps + 1) / steps]
        if any(p is None for p in path):
            continue
        frames += [{0: p[0], 1: p[1]} for p in path if p is not None]
        r0, t0 = r1, t1
    stream = b""
    for seq, f in enumerate(frames):
        stream += _camera_frame(seq, [f[c][rng.permutation(4)] for c in (0, 1)])
    # The last placement again with a stray blob (a reflection) in camera 0: five blobs there.
    stream += _camera_frame(len(frames), [np.vstack([frames[-1][0], [[900.0, 700.0]]]), frames[-1][1]], slots=5)
    return stream, frames


def test_points_record_labels_the_blobs_and_calibrates(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    r_true = rotation(0.01, 0.12, -0.02)
    t_true = [-0.25, 0.01, 0.03]
    k0, k1 = (1334.0, 1334.0, 511.5, 383.5), (1310.0, 1312.0, 505.0, 390.0)
    truth = truth_rig(k0, [-0.04, 0.0, 0.0, 0.0, 0.0], k1, [-0.03, 0.01, 0.0, 0.0, 0.0], r_true, t_true)
    stream, frames = _moving_target(truth, 20, seed=3)
    rec = tmp_path / "target.bin"
    rec.write_bytes(stream)
    out = tmp_path / "rig.json"
    rc, stdout, err = run_cli(["points", "--stereo", "--record", str(rec), "--target",
                               str(write_target(tmp_path / "t.csv", LEDS)), "--out", str(out)], capsys)
    assert rc == 0, err
    summary = re.search(r"points: (\d+) views from (\d+) camera frames \(left out: (\d+) near-copies of the previous "
                        r"view, (\d+) beyond the most spread-out ones; per camera (\d+) without exactly the target's "
                        r"points, (\d+) not clearly labelled\)", stdout)
    assert summary, stdout
    views, n_frames, unmoved, thinned, not_all, unclear = (int(x) for x in summary.groups())
    print(f"points --record: {summary.group(0)}")
    # The stray blob's frame: one camera without exactly four blobs; a few frames that neither the tracking
    # nor a face-on view labels (they count once per camera); 40 views kept of those labelled.
    assert n_frames == len(frames) + 1 and not_all == 1 and unclear <= 0.1 * 2 * n_frames
    assert views == 40 and unmoved >= 1 and views + thinned + unmoved >= 0.8 * n_frames
    # Every listed blob carries its true label (to the wire's 1/16 px).
    listed = (tmp_path / "rig.points.csv").read_text().splitlines()
    assert listed[1] == "view,camera,point,x,y" and len(listed) >= 2 + views * 4
    for row in listed[2:]:
        v, c, i, x, y = row.split(",")
        want = frames[int(v[1:])][int(c)][int(i)]
        assert np.abs(np.array([float(x), float(y)]) - want).max() < 1.0 / 32 + 1e-9, row
    rig = json.loads(out.read_text())
    # 40 views of four LEDs, blobs to 1/16 px: the intrinsics within 0.2 %.
    assert k_of(rig["cameras"][0]) == pytest.approx(k0, abs=2.5)
    assert k_of(rig["cameras"][1]) == pytest.approx(k1, abs=2.5)
    assert np.allclose(rig["stereo"]["T"], t_true, atol=2e-3)


def test_points_record_refuses_a_symmetric_target(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rec = tmp_path / "target.bin"
    rec.write_bytes(_camera_frame(0, [np.array([[100.0, 100], [200, 100], [200, 200], [100, 200]])] * 2))
    square = "0,0;0.1,0;0.1,0.1;0,0.1"
    rc, _, err = run_cli(["points", "--record", str(rec), "--target", square, "--camera", "0",
                          "--out", str(tmp_path / "c.json")], capsys)
    assert rc == 2 and "symmetric under an affine map" in err and len(err.strip().splitlines()) == 1
    # A target it can label, but a recording without a whole view of it.
    rc, _, err = run_cli(["points", "--record", str(rec), "--target", str(write_target(tmp_path / "t.csv", LEDS)),
                          "--camera", "0", "--out", str(tmp_path / "c.json")], capsys)
    assert rc == 2 and "no view of the target could be labelled" in err


# --- bad input: one line, exit status 2 ----------------------------------------


def pgm(path: Path, w: int, h: int, value: int = 128) -> str:
    path.write_bytes(f"P5\n{w} {h}\n255\n".encode() + bytes([value]) * (w * h))
    return str(path)


def bad_cases(tmp: Path) -> dict[str, tuple[list[str], str]]:
    left = [str(DATA / f"left0{i}.jpg") for i in (1, 2, 3)]
    board = ["--board", "9x6", "--square", "0.025"]
    junk = tmp / "junk.jpg"
    junk.write_text("not a jpeg")
    (tmp / "broken.json").write_text("{ not json")
    collinear = write_target(tmp / "line.csv", np.array([[0, 0, 0], [0.1, 0, 0], [0.2, 0, 0], [0.3, 0, 0]]))
    bent = write_target(tmp / "bent.csv", np.array([[0, 0, 0], [0.2, 0, 0], [0, 0.2, 0], [0.2, 0.2, 0.05]]))
    three = write_target(tmp / "three.csv", LEDS[:3])
    target = str(write_target(tmp / "target.csv", LEDS))
    views = tmp / "views.csv"
    views.write_text("view,camera,point,x,y\n" + "".join(
        f"{v},0,{i},{100 + 200 * (i % 2) + 10 * v},{100 + 150 * (i // 2) + 7 * v * i}\n" for v in range(2) for i in range(4)))
    out = ["--out", str(tmp / "out.json")]
    return {
        "no match": (["mono", "--images", str(tmp / "nothing*.jpg"), *board, *out], "no images match"),
        "too few views": (["mono", "--images", *left[:2], *board, *out], "need at least 3"),
        "board nowhere": (["mono", "--images", *left, "--board", "7x4", "--square", "1", *out],
                          "no chessboard 7x4 (inner corners) found in any of the 3 images"),
        "mixed sizes": (["mono", "--images", *left, pgm(tmp / "small.pgm", 320, 240), *board, *out], "same size"),
        "unreadable": (["mono", "--images", *left, str(junk), *board, *out], "cannot decode"),
        "bad board": (["mono", "--images", *left, "--board", "nine", "--square", "1", *out], "--board"),
        "bad square": (["mono", "--images", *left, "--board", "9x6", "--square", "-1", *out], "square"),
        "stereo unpaired": (["stereo", "--cam0", *left[:2], "--cam1", str(DATA / "right01.jpg"), *board, *out],
                            "camera 0 (--cam0)"),
        "broken rig": (["stereo", "--cam0", str(DATA / "right*.jpg"), "--cam1", str(DATA / "left*.jpg"), *board,
                        "--out", str(tmp / "broken.json")], "not valid JSON"),
        "collinear target": (["points", "--csv", str(views), "--target", str(collinear), *out], "one line"),
        "non-planar target": (["points", "--csv", str(views), "--target", str(bent), *out], "not planar"),
        "three points": (["points", "--csv", str(views), "--target", str(three), *out], "at least 4 points"),
        "few point views": (["points", "--csv", str(views), "--target", target, *out], "need at least 3"),
        "no target": (["points", "--csv", str(views), "--target", str(tmp / "none.csv"), *out], "target file"),
        "bad size": (["points", "--csv", str(views), "--target", target, "--size", "big", *out], "--size"),
    }


@pytest.mark.parametrize("case", ["no match", "too few views", "board nowhere", "mixed sizes", "unreadable",
                                  "bad board", "bad square", "stereo unpaired", "broken rig", "collinear target",
                                  "non-planar target", "three points", "few point views", "no target", "bad size"])
def test_bad_input_gets_one_line_and_status_2(case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    args, needle = bad_cases(tmp_path)[case]
    rc, _, err = run_cli(args, capsys)
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("oitrack calibrate: error: ")
    assert needle in lines[0]
    assert not (tmp_path / "out.json").exists()


def test_broken_rig_is_left_untouched(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    broken = tmp_path / "rig.json"
    broken.write_text('{"format": "oitrack-rig/1", "cameras": [{}, {}, {}]}')
    csv = tmp_path / "v.csv"
    k = (1334.0, 1334.0, 511.5, 383.5)
    truth = truth_rig(k, [], k, [], rotation(0, 0.1, 0), [-0.25, 0, 0])
    csv.write_text("view,camera,point,x,y\n" + "\n".join(synthesise(truth, 6, (0, 1), seed=1)) + "\n")
    rc, _, err = run_cli(["points", "--stereo", "--csv", str(csv), "--target", "0,0;0.2,0;0.17,0.13;0.02,0.15",
                          "--out", str(broken)], capsys)
    assert rc == 2 and "3 cameras" in err
    assert json.loads(broken.read_text())["cameras"] == [{}, {}, {}]


def test_the_command_line_exits_2_in_a_subprocess(tmp_path: Path) -> None:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(Path(oitrack.__file__).parents[1]), env.get("PYTHONPATH", "")])
    p = subprocess.run([sys.executable, "-m", "oitrack.cli", "calibrate", "mono", "--images", str(tmp_path / "x*.png"),
                        "--board", "9x6", "--square", "0.025", "--out", str(tmp_path / "c.json")],
                       capture_output=True, text=True, env=env, timeout=120, check=False)
    assert p.returncode == 2
    assert p.stderr.strip().splitlines() == [f"oitrack calibrate: error: no images match '{tmp_path / 'x*.png'}' "
                                             "(--images): check the folder and the pattern"]


def test_without_a_sub_command_it_prints_help(capsys: pytest.CaptureFixture[str]) -> None:
    rc, _, err = run_cli([], capsys)
    assert rc == 2 and "mono" in err and "stereo" in err and "points" in err
