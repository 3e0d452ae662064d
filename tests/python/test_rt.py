"""oitrack-rt, the real binary, against tracker-cli.md: replay, stdin, FIFO, pseudo-terminal
(through ``oitrack emulate``), damaged and odd streams, signals, errors, UDP and OpenIGTLink.

The binary is found through $OITRACK_RT, the virtual environment's scripts folder, the
PATH, or the build folder. Every run has a timeout: a hang is a failure, never a stuck
suite.
"""
from __future__ import annotations

import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import sysconfig
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from oitrack import sim
from oitrack.emulate import TYPE_CAMERA, TYPE_IMU, scan_frames

REPO = Path(__file__).resolve().parents[2]


def _find_rt() -> str | None:
    env = os.environ.get("OITRACK_RT")
    if env:
        return env
    for c in (
        Path(sysconfig.get_path("scripts")) / "oitrack-rt",
        Path(sys.prefix) / "bin" / "oitrack-rt",
        REPO / ".venv" / "bin" / "oitrack-rt",
    ):
        if c.is_file() and os.access(c, os.X_OK):
            return str(c)
    w = shutil.which("oitrack-rt")
    if w:
        return w
    for c in sorted(REPO.glob("build*/**/oitrack-rt")):
        if c.is_file() and os.access(c, os.X_OK):
            return str(c)
    return None


RT = _find_rt()
pytestmark = pytest.mark.skipif(RT is None, reason="oitrack-rt is not built (set OITRACK_RT)")

EMULATE = [sys.executable, "-m", "oitrack.cli", "emulate"]


# --- helpers -------------------------------------------------------------------


@dataclass
class Run:
    rc: int
    stdout: str
    stderr: str

    @property
    def poses(self) -> np.ndarray:
        return parse_poses(self.stdout)


def parse_poses(text: str) -> np.ndarray:
    """The pose lines as an (n, 8) array; every non-comment line must be 8 finite numbers."""
    rows = []
    for line in text.splitlines():
        if not line or line.startswith("#"):
            continue
        fields = line.split(" ")
        assert len(fields) == 8, f"not a TUM line: {line!r}"
        vals = [float(x) for x in fields]
        assert all(np.isfinite(vals)), f"non-finite pose: {line!r}"
        rows.append(vals)
    a = np.array(rows, dtype=float).reshape(-1, 8)
    if len(a):
        assert np.allclose(np.linalg.norm(a[:, 4:8], axis=1), 1.0, atol=1e-6)
    return a


def run_rt(*args: str, stdin: bytes | None = None, timeout: float = 120) -> Run:
    p = subprocess.run([RT, *args], input=stdin, capture_output=True, timeout=timeout)
    return Run(p.returncode, p.stdout.decode(), p.stderr.decode())


def summary_number(stderr: str, pattern: str) -> int:
    m = re.search(pattern, stderr)
    assert m, f"{pattern!r} not in the summary:\n{stderr}"
    return int(m.group(1))


@dataclass
class Case:
    dir: Path
    stream: Path
    rig: Path
    scenario: sim.Scenario

    def truth_at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Truth p, q at pose times (poses are at IMU sample times)."""
        idx = np.searchsorted(self.scenario.t, t - 1e-7)
        idx = np.clip(idx, 0, len(self.scenario.t) - 1)
        assert np.allclose(self.scenario.t[idx], t, atol=2e-6), "pose times are not IMU sample times"
        return self.scenario.p[idx], self.scenario.q[idx]


def make_case(tmp: Path, name: str, **cfg) -> Case:
    sc = sim.simulate(sim.ScenarioConfig(**cfg))
    d = tmp / name
    paths = sc.write(d)
    return Case(d, paths["stream"], paths["rig"], sc)


def imu_times(stream: bytes) -> np.ndarray:
    from oitrack import _core

    return np.asarray(_core.decode(stream, 2)["imu_t"])


def position_error(case: Case, poses: np.ndarray) -> np.ndarray:
    p, _ = case.truth_at(poses[:, 0])
    return np.linalg.norm(poses[:, 1:4] - p, axis=1)


@pytest.fixture(scope="module")
def tmp_module(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("rt")


@pytest.fixture(scope="module")
def rail(tmp_module) -> Case:
    return make_case(tmp_module, "rail", kind="rail", duration=12.0, seed=3)


@pytest.fixture(scope="module")
def rail_run(rail) -> Run:
    r = run_rt("--rig", str(rail.rig), "--input", str(rail.stream))
    assert r.rc == 0, r.stderr
    return r


def write_stream(path: Path, frames: list[bytes]) -> Path:
    path.write_bytes(b"".join(frames))
    return path


def split_frames(data: bytes) -> list[tuple[int, int, bytes]]:
    """(type, t_us, bytes) of every frame."""
    return [(f.ftype, f.t_us, data[f.start : f.end]) for f in scan_frames(data)]


# --- the command line -------------------------------------------------------------


def test_help_and_version():
    r = run_rt("--help")
    assert r.rc == 0 and "--input" in r.stdout and "--igtl" in r.stdout
    for opt in ("--status", "--coast-limit", "--ok-sigma", "--igtl-device", "--igtl-valid-only"):
        assert opt in r.stdout, opt
    # Every exit status is documented.
    exits = r.stdout[r.stdout.index("Exit status"):]
    for code in ("  0  ", "  1  ", "  2  "):
        assert code in exits, code
    r = run_rt("--version")
    assert r.rc == 0 and r.stdout.startswith("oitrack-rt ")


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--input", "x"], "--rig"),
        (["--rig", "r.json"], "--input"),
        (["--rig", "r", "--input", "x", "--filter", "ukf"], "ukf"),
        (["--rig", "r", "--input", "x", "--frobnicate"], "--frobnicate"),
        (["--rig", "r", "--input", "x", "--handoff", "fast"], "fast"),
        (["--rig", "r", "--input", "x", "--coast-limit", "0"], "--coast-limit"),
        (["--rig", "r", "--input", "x", "--coast-limit", "-2"], "--coast-limit"),
        (["--rig", "r", "--input", "x", "--coast-limit", "nan"], "--coast-limit"),
        (["--rig", "r", "--input", "x", "--coast-limit", "inf"], "--coast-limit"),
        (["--rig", "r", "--input", "x", "--coast-limit", "4000"], "--coast-limit"),
        (["--rig", "r", "--input", "x", "--coast-limit=half"], "--coast-limit"),
        (["--rig", "r", "--input", "x", "--stats", "1e300"], "--stats"),
        (["--rig", "r", "--input", "x", "--status", "-"], "--status"),
        (["--rig", "r", "--input", "x", "--ok-sigma", "3"], "--ok-sigma"),
        (["--rig", "r", "--input", "x", "--ok-sigma", "0,1"], "--ok-sigma"),
        (["--rig", "r", "--input", "x", "--ok-sigma", "3,-1"], "--ok-sigma"),
        (["--rig", "r", "--input", "x", "--ok-sigma", "3,1,2"], "--ok-sigma"),
        (["--rig", "r", "--input", "x", "--ok-sigma", "nan,1"], "--ok-sigma"),
        (["--rig", "r", "--input", "x", "--ok-sigma", "2000,1"], "--ok-sigma"),
        (["--rig", "r", "--input", "x", "--igtl-valid-only"], "--igtl-valid-only"),
        (["--rig", "r", "--input", "x", "--igtl", "0", "--igtl-device", "a-name-longer-than-20"], "--igtl-device"),
    ],
)
def test_bad_usage_is_one_line_and_exit_2(args, needle):
    r = run_rt(*args)
    assert r.rc == 2
    assert r.stdout == ""
    assert len(r.stderr.strip().splitlines()) == 1 and needle in r.stderr


def test_bad_rig_is_one_line_exit_2_no_output(tmp_path, rail):
    bad = json.loads(rail.rig.read_text())
    del bad["markers"]
    cases = {
        "missing.json": None,
        "notjson.json": "{ this is not json",
        "schema.json": json.dumps(bad),
    }
    for name, text in cases.items():
        path = tmp_path / name
        if text is not None:
            path.write_text(text)
        r = run_rt("--rig", str(path), "--input", str(rail.stream))
        assert r.rc == 2, (name, r.stderr)
        assert r.stdout == "", name
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1, (name, r.stderr)
        assert name in lines[0]
    assert "markers" in run_rt("--rig", str(tmp_path / "schema.json"), "--input", str(rail.stream)).stderr


def test_a_rig_the_tool_design_check_cannot_judge_still_runs(tmp_path, rail):
    # Camera 1 beside camera 0 looking the other way: the check finds no point
    # ahead of both cameras; the tracker says so once and runs to the end.
    rig = json.loads(rail.rig.read_text())
    rig["stereo"] = {"R": [[-1, 0, 0], [0, 1, 0], [0, 0, -1]], "T": [0.25, 0.0, 0.0]}
    path = tmp_path / "back_to_back.json"
    path.write_text(json.dumps(rig))
    r = run_rt("--rig", str(path), "--input", str(rail.stream))
    assert r.rc == 0, r.stderr
    assert r.stderr.count("note: tool-design check skipped: ") == 1, r.stderr
    assert "not seen by two of them" in r.stderr
    assert "summary: end of input" in r.stderr


def test_input_that_cannot_be_opened_is_exit_2(tmp_path, rail):
    for inp in (str(tmp_path / "nope.bin"), str(tmp_path)):
        r = run_rt("--rig", str(rail.rig), "--input", inp)
        assert r.rc == 2 and r.stdout == ""
        assert len(r.stderr.strip().splitlines()) == 1 and inp in r.stderr
    r = run_rt("--rig", str(rail.rig), "--input", str(rail.stream), "--output", str(tmp_path / "no" / "dir.tum"))
    assert r.rc == 2 and "dir.tum" in r.stderr


def test_closed_standard_input_is_exit_2_not_a_hang(rail):
    # Started with fd 0 closed, the next descriptor opened takes its number:
    # `--input -` must not read that one (it was the signalfd: a hang).
    p = subprocess.run([RT, "--rig", str(rail.rig), "--input", "-"], capture_output=True, text=True, timeout=20,
                       stdin=None, preexec_fn=lambda: os.close(0))
    assert p.returncode == 2 and p.stdout == ""
    assert "standard input is closed" in p.stderr and len(p.stderr.strip().splitlines()) == 1
    # A file input does not need standard input.
    p = subprocess.run([RT, "--rig", str(rail.rig), "--input", str(rail.stream), "--output", os.devnull],
                       capture_output=True, text=True, timeout=120, preexec_fn=lambda: os.close(0))
    assert p.returncode == 0, p.stderr


# --- replay ----------------------------------------------------------------------


def test_replay_one_pose_per_imu_frame_in_order(rail, rail_run):
    poses = rail_run.poses
    t_imu = imu_times(rail.stream.read_bytes())
    # After initialisation: every IMU frame, in arrival order, at its own time.
    assert len(poses) > 0.9 * len(t_imu)
    first = np.searchsorted(t_imu, poses[0, 0] - 1e-7)
    np.testing.assert_allclose(poses[:, 0], t_imu[first:], atol=1e-6)
    assert np.all(np.diff(poses[:, 0]) > 0)
    err = position_error(rail, poses)
    assert np.median(err) < 0.01, np.median(err)
    s = rail_run.stderr
    for key in ("frames: imu", "crc errors", "lost", "late dropped", "processing per frame", "p90", "poses"):
        assert key in s, key
    assert summary_number(s, r"poses written (\d+) ") == len(poses)
    assert summary_number(s, r"poses not written: (\d+)") == 0
    by_status = [summary_number(s, rf"{w} (\d+)") for w in ("status: OK", "COASTING", "INVALID")]
    assert sum(by_status) == len(poses)
    assert "end of input" in s
    assert "poses written by the writer thread" in s  # a recording: the estimator only estimates


def test_replay_and_rt_agree_row_by_row_with_one_sign_convention(rail, rail_run, tmp_path):
    # One quaternion convention (qw >= 0, each row on its own) for oitrack-rt,
    # oitrack.replay() and `oitrack replay`: the same rows, the same signs.
    import oitrack
    from oitrack.cli import main

    rt = rail_run.poses
    traj = oitrack.replay(rail.rig, rail.stream)
    assert len(traj) == len(rt) > 1000
    np.testing.assert_array_equal(np.round(traj.t, 6), rt[:, 0])
    np.testing.assert_allclose(traj.p, rt[:, 1:4], rtol=0, atol=1e-9)
    assert np.all(traj.q[:, 3] >= 0) and np.all(rt[:, 7] >= 0)
    np.testing.assert_allclose(traj.q, rt[:, 4:8], rtol=0, atol=1e-9)
    out = tmp_path / "replay.tum"
    assert main(["-q", "replay", "--rig", str(rail.rig), "--input", str(rail.stream), "--out", str(out)]) == 0
    cli = np.loadtxt(out)
    np.testing.assert_allclose(cli, rt, rtol=0, atol=1.5e-9)


def test_pose_reader_that_goes_away_ends_a_replay(rail):
    # `oitrack-rt … | head -n 5`: the replay stops at the closed pipe, exit 0.
    p = subprocess.Popen([RT, "--rig", str(rail.rig), "--input", str(rail.stream)], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE)
    head = [p.stdout.readline() for _ in range(5)]
    p.stdout.close()
    _, err = p.communicate(timeout=60)
    assert all(len(line.split()) == 8 for line in head), head
    assert p.returncode == 0, err
    assert b"output closed by its reader: standard output: Broken pipe" in err, err


def test_stdin_fifo_and_output_file_give_the_same_poses(tmp_path, rail, rail_run):
    data = rail.stream.read_bytes()
    r = run_rt("--rig", str(rail.rig), "--input", "-", stdin=data)
    assert r.rc == 0 and r.stdout == rail_run.stdout

    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    p = subprocess.Popen([RT, "--rig", str(rail.rig), "--input", str(fifo)], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE)
    time.sleep(0.2)  # oitrack-rt waits for a writer
    with open(fifo, "wb") as w:
        for i in range(0, len(data), 4096):
            w.write(data[i : i + 4096])
    out, err = p.communicate(timeout=60)
    assert p.returncode == 0, err
    assert out.decode() == rail_run.stdout

    out_file = tmp_path / "poses.tum"
    r = run_rt("--rig", str(rail.rig), "--input", str(rail.stream), "--output", str(out_file))
    assert r.rc == 0 and r.stdout == ""
    assert out_file.read_text() == rail_run.stdout


def test_every_filter_runs(rail):
    for f in ("riekf", "mekf", "indirect", "optical"):
        r = run_rt("--rig", str(rail.rig), "--input", str(rail.stream), "--filter", f)
        assert r.rc == 0, (f, r.stderr)
        assert len(r.poses) > 1000, f
        assert f in r.stderr


def test_predict_moves_time_and_pose_ahead(rail, rail_run):
    r = run_rt("--rig", str(rail.rig), "--input", str(rail.stream), "--predict", "20")
    assert r.rc == 0
    base, pred = rail_run.poses, r.poses
    assert len(pred) == len(base)
    np.testing.assert_allclose(pred[:, 0], base[:, 0] + 0.020, atol=1e-6)
    # The prediction is closer to the truth 20 ms later than the unpredicted pose is.
    sel = slice(len(base) // 4, None)
    later = np.searchsorted(base[:, 0], pred[sel, 0] - 1e-7)
    ok = later < len(base)
    truth_p, _ = rail.truth_at(base[later[ok], 0])
    e_pred = np.linalg.norm(pred[sel][ok, 1:4] - truth_p, axis=1)
    e_hold = np.linalg.norm(base[sel][ok, 1:4] - truth_p, axis=1)
    assert np.sqrt(np.mean(e_pred**2)) < np.sqrt(np.mean(e_hold**2))


# --- damaged and odd streams --------------------------------------------------------


def damaged(data: bytes, seed: int, flips=0, drops=0.0, garbage=0, false_syncs=0) -> bytes:
    rng = np.random.default_rng(seed)
    frames = split_frames(data)
    out = bytearray()
    for ftype, _, b in frames:
        if drops and rng.random() < drops:
            continue
        if garbage and rng.random() < garbage:
            out += rng.integers(0, 256, size=int(rng.integers(8, 200)), dtype=np.uint8).tobytes()
        if false_syncs and rng.random() < false_syncs:
            out += b"\xa5\x5a" + bytes([int(rng.integers(1, 5)), int(rng.integers(0, 256))])
            out += rng.integers(0, 256, size=int(rng.integers(0, 20)), dtype=np.uint8).tobytes()
        out += b
    buf = np.frombuffer(bytes(out), dtype=np.uint8).copy()
    if flips:
        at = rng.integers(0, len(buf), size=flips)
        buf[at] ^= (1 << rng.integers(0, 8, size=flips)).astype(np.uint8)
    return buf.tobytes()


@pytest.mark.parametrize(
    "name, kw, counter",
    [
        ("corrupt", dict(flips=300), r"crc errors (\d+)"),
        ("dropped", dict(drops=0.03), r"; lost (\d+)"),
        ("garbage", dict(garbage=0.02), r"garbage (\d+) B"),
        ("falsesync", dict(false_syncs=0.05), r"garbage (\d+) B"),
    ],
)
def test_damaged_stream_is_never_fatal(tmp_path, rail, rail_run, name, kw, counter):
    data = damaged(rail.stream.read_bytes(), seed=5, **kw)
    path = tmp_path / f"{name}.bin"
    path.write_bytes(data)
    r = run_rt("--rig", str(rail.rig), "--input", str(path))
    assert r.rc == 0, r.stderr
    assert summary_number(r.stderr, counter) > 0
    poses = r.poses  # finite, well-formed
    assert len(poses) > 0.8 * len(rail_run.poses)
    assert np.all(np.diff(poses[:, 0]) > 0)
    err = position_error(rail, poses[len(poses) // 5 :])
    assert np.median(err) < 0.02, np.median(err)


def test_truncated_file(tmp_path, rail, rail_run):
    data = rail.stream.read_bytes()
    frames = list(scan_frames(data))
    cut = frames[len(frames) // 2].start + 7  # inside a frame
    path = tmp_path / "cut.bin"
    path.write_bytes(data[:cut])
    r = run_rt("--rig", str(rail.rig), "--input", str(path))
    assert r.rc == 0
    assert summary_number(r.stderr, r"truncated (\d+)") == 1
    n = len(r.poses)
    assert 0 < n < len(rail_run.poses)
    assert r.stdout == "".join(rail_run.stdout.splitlines(keepends=True)[:n])  # a causal prefix


def test_timestamp_wraparound(tmp_path):
    case = make_case(tmp_path, "wrap", kind="rail", duration=8.0, seed=4, t0_us=2**32 - 3_000_000)
    r = run_rt("--rig", str(case.rig), "--input", str(case.stream))
    assert r.rc == 0, r.stderr
    t = r.poses[:, 0]
    assert t[0] < 4294.967296 < t[-1]
    assert np.all(np.diff(t) > 0) and np.max(np.diff(t)) < 0.0041
    assert summary_number(r.stderr, r"clock wraps (\d+)") == 1
    assert np.median(position_error(case, r.poses)) < 0.01


def test_late_and_out_of_order_frames(tmp_path, rail, rail_run):
    frames = split_frames(rail.stream.read_bytes())
    cams = [i for i, f in enumerate(frames) if f[0] == TYPE_CAMERA]
    out = list(frames)
    # (a) a CAMERA frame 150 ms late: beyond the protocol's window, dropped by the decoder.
    late = cams[len(cams) // 2]
    moved = out.pop(late)
    out.insert(late + 45, moved)  # ~ 37 IMU frames (4 ms each) and others later
    # (b) two IMU frames swapped: the second one is out of order.
    imus = [i for i, f in enumerate(out) if f[0] == TYPE_IMU]
    a = imus[len(imus) // 3]
    b = imus[len(imus) // 3 + 1]
    out[a], out[b] = out[b], out[a]
    path = write_stream(tmp_path / "late.bin", [f[2] for f in out])
    r = run_rt("--rig", str(rail.rig), "--input", str(path))
    assert r.rc == 0, r.stderr
    assert summary_number(r.stderr, r"late dropped (\d+)") >= 1
    assert summary_number(r.stderr, r"imu out of order (\d+)") == 1
    assert np.all(np.diff(r.poses[:, 0]) > 0)
    assert abs(len(r.poses) - len(rail_run.poses)) <= 2

    # CAMERA frames read out 90 ms after exposure (inside the window): used, late.
    case = make_case(tmp_path, "readout", kind="rail", duration=8.0, seed=6, readout_delay=0.09)
    r = run_rt("--rig", str(case.rig), "--input", str(case.stream))
    assert r.rc == 0
    # Normal: not reported as a problem but as what it is.
    assert summary_number(r.stderr, r"camera frames applied late \(normal readout delay\): (\d+)") > 50
    assert np.median(position_error(case, r.poses)) < 0.01


def test_markers_hidden_for_seconds_then_reacquired(tmp_path):
    case = make_case(tmp_path, "occl", kind="rail", duration=14.0, seed=7,
                     occlusions=[sim.Occlusion(5.0, 8.0)])
    r = run_rt("--rig", str(case.rig), "--input", str(case.stream))
    assert r.rc == 0, r.stderr
    poses = r.poses
    t_rel = poses[:, 0] - case.scenario.t[0]
    hidden = (t_rel > 5.1) & (t_rel < 8.0)
    assert hidden.sum() > 0.95 * 2.9 * 250  # a pose for every IMU frame while coasting
    # IMU only: COASTING up to the coast limit (0.5 s), INVALID beyond it.
    assert summary_number(r.stderr, r"COASTING (\d+)") > 50
    assert summary_number(r.stderr, r"INVALID (\d+)") > 500
    err = position_error(case, poses)
    assert np.median(err[(t_rel > 9.0)]) < 0.01  # re-acquired


def test_spurious_blobs(tmp_path):
    case = make_case(tmp_path, "spur", kind="rail", duration=10.0, seed=8, spurious_rate=1.0)
    r = run_rt("--rig", str(case.rig), "--input", str(case.stream))
    assert r.rc == 0
    assert summary_number(r.stderr, r"blobs rejected (\d+)") > 0
    assert np.median(position_error(case, r.poses)) < 0.01


def test_random_bytes_are_harmless(tmp_path, rail):
    rng = np.random.default_rng(1)
    path = tmp_path / "noise.bin"
    noise = rng.integers(0, 256, 200_000, dtype=np.uint8)
    noise[::97] = 0xA5
    noise[1::97] = 0x5A
    path.write_bytes(noise.tobytes())
    r = run_rt("--rig", str(rail.rig), "--input", str(path))
    assert r.rc == 0 and r.stdout.strip() == ""


# --- live inputs -------------------------------------------------------------------


class Emulator:
    def __init__(self, *args: str):
        self.p = subprocess.Popen([*EMULATE, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        line = self.p.stdout.readline().strip()
        assert line.startswith("/dev/"), line + self.p.stderr.read()
        self.path = line

    def wait(self, timeout=60) -> str:
        out, err = self.p.communicate(timeout=timeout)
        assert self.p.returncode == 0, err
        return err


@pytest.mark.parametrize("handoff", ["inline", "queue", "busy-poll"])
def test_pty_emulator_real_time_equals_replay(rail, rail_run, handoff):
    emu = Emulator("--stream", str(rail.stream), "--rig", str(rail.rig), "--rate-scale", "2")
    mode = ["--handoff", "inline", "--busy-poll"] if handoff == "busy-poll" else ["--handoff", handoff]
    r = run_rt("--rig", str(rail.rig), "--input", emu.path, *mode, timeout=60)
    emu.wait()
    assert r.rc == 0, r.stderr
    assert "serial device" in r.stderr
    assert r.stdout == rail_run.stdout  # same frames, same order: the same poses
    assert summary_number(r.stderr, r"overflow \(live input, dropped\) (\d+)") == 0
    n_inline = summary_number(r.stderr, r"processed inline by the reader (\d+)")
    n_frames = summary_number(r.stderr, r"queue: frames (\d+)")
    if handoff == "queue":
        assert n_inline == 0
    else:
        # Paced at twice real time the estimator is idle for most frames.
        assert n_inline > n_frames
    empty_polls = summary_number(r.stderr, r"empty polls (\d+)")
    assert (empty_polls > 0) == (handoff == "busy-poll")
    assert "writer thread" not in r.stderr  # a live input: no writer thread


def test_pty_that_disappears_mid_run(rail):
    emu = Emulator("--stream", str(rail.stream), "--rig", str(rail.rig), "--rate-scale", "2",
                   "--fault", "disconnect:4")
    t0 = time.monotonic()
    r = run_rt("--rig", str(rail.rig), "--input", emu.path, timeout=30)
    err = emu.wait()
    assert "disconnected" in err
    assert r.rc == 0, r.stderr
    assert time.monotonic() - t0 < 15
    assert "hang-up" in r.stderr and "end of input" not in r.stderr
    n = len(r.poses)
    assert 0 < n < 5 * 250  # what came before the disconnect (4 s of stream)


def test_emulator_faults_into_the_tracker(rail):
    emu = Emulator("--stream", str(rail.stream), "--rig", str(rail.rig), "--rate-scale", "3",
                   "--fault", "corrupt:0.0005", "--fault", "garbage:2", "--fault", "sync:2", "--fault", "drop:0.01")
    r = run_rt("--rig", str(rail.rig), "--input", emu.path, timeout=60)
    emu.wait()
    assert r.rc == 0, r.stderr
    assert summary_number(r.stderr, r"crc errors (\d+)") > 0
    assert summary_number(r.stderr, r"; lost (\d+)") > 0
    assert len(r.poses) > 1000


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_finishes_flushes_and_exits_0(tmp_path, rail, sig):
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    p = subprocess.Popen([RT, "--rig", str(rail.rig), "--input", str(fifo)], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE)
    data = rail.stream.read_bytes()
    w = open(fifo, "wb")
    try:
        w.write(data[: len(data) // 2])
        w.flush()
        time.sleep(1.0)  # processed; the writer stays open: the input does not end
        p.send_signal(sig)
        out, err = p.communicate(timeout=20)
    finally:
        w.close()
    assert p.returncode == 0, err
    text = out.decode()
    assert text.endswith("\n")
    assert len(parse_poses(text)) > 100
    assert "stopped by signal" in err.decode() and ("SIGINT" if sig == signal.SIGINT else "SIGTERM") in err.decode()
    assert "processing per frame" in err.decode()


def test_periodic_stats_on_stderr(tmp_path, rail):
    emu = Emulator("--stream", str(rail.stream), "--rig", str(rail.rig), "--rate-scale", "4")
    r = run_rt("--rig", str(rail.rig), "--input", emu.path, "--stats", "0.5", timeout=60)
    emu.wait()
    assert r.rc == 0
    lines = [ln for ln in r.stderr.splitlines() if "stats" in ln and "processing" in ln]
    assert len(lines) >= 3
    assert "p99" in lines[-1]


def test_realtime_flag_runs(rail, rail_run):
    r = run_rt("--rig", str(rail.rig), "--input", str(rail.stream), "--realtime")
    assert r.rc == 0
    assert r.stdout == rail_run.stdout
    if os.geteuid() != 0:
        assert "warning" in r.stderr


# --- UDP and OpenIGTLink ------------------------------------------------------------


def test_udp_datagrams_are_the_tum_lines_with_the_status(tmp_path, rail, rail_run):
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 8 << 20)
    rx.bind(("127.0.0.1", 0))
    rx.settimeout(0.5)
    port = rx.getsockname()[1]
    got: list[bytes] = []
    done = threading.Event()

    def receive():
        while not done.is_set():
            try:
                got.append(rx.recv(2048))
            except socket.timeout:
                pass

    th = threading.Thread(target=receive)
    th.start()
    emu = Emulator("--stream", str(rail.stream), "--rig", str(rail.rig), "--rate-scale", "4")
    status_file = tmp_path / "status.txt"
    r = run_rt("--rig", str(rail.rig), "--input", emu.path, "--udp", f"127.0.0.1:{port}",
               "--status", str(status_file), timeout=60)
    emu.wait()
    time.sleep(0.3)
    done.set()
    th.join()
    rx.close()
    assert r.rc == 0, r.stderr
    lines = r.stdout.splitlines(keepends=True)
    statuses = [ln.split()[1] for ln in status_file.read_text().splitlines()]
    assert len(statuses) == len(lines)
    # Each datagram: the TUM line's 8 fields, a space, the pose's status word, '\n'.
    assert [g.decode() for g in got] == [ln[:-1] + " " + st + "\n" for ln, st in zip(lines, statuses)]
    assert all(len(g.decode().split()) == 9 and g.decode().split()[:8] == ln.split()
               for g, ln in zip(got, lines))
    assert set(statuses) <= {"OK", "COASTING", "INVALID"}
    assert summary_number(r.stderr, r"sent (\d+)") == len(lines)


def test_udp_bad_target_is_exit_2(rail):
    r = run_rt("--rig", str(rail.rig), "--input", str(rail.stream), "--udp", "localhost")
    assert r.rc == 2 and "--udp" in r.stderr and r.stdout == ""


def igtl_port(p: subprocess.Popen) -> tuple[int, str]:
    """The port oitrack-rt's OpenIGTLink server announces on stderr, and the
    stderr read up to it (start-up lines such as tool-design warnings may come
    first)."""
    head = ""
    for _ in range(50):
        line = p.stderr.readline()
        head += line
        m = re.search(r"OpenIGTLink server on 127\.0\.0\.1:(\d+)", line)
        if m:
            return int(m.group(1)), head
        if not line:
            break
    raise AssertionError(f"no OpenIGTLink server line on stderr:\n{head}")


def _igtl_available() -> bool:
    try:
        import pyigtl  # noqa: F401
    except ImportError:
        return False
    return "--igtl" in subprocess.run([RT, "--help"], capture_output=True, text=True).stdout


@pytest.mark.skipif(RT is None or not _igtl_available(), reason="pyigtl or --igtl missing")
def test_openigtlink_transforms_equal_the_tum_poses(tmp_path, rail):
    import pyigtl
    from scipy.spatial.transform import Rotation

    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    p = subprocess.Popen([RT, "--rig", str(rail.rig), "--input", str(fifo), "--igtl", "127.0.0.1:0"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        client = pyigtl.OpenIGTLinkClient("127.0.0.1", igtl_port(p)[0])
        received = []
        done = threading.Event()

        def poll():
            while not done.is_set():
                msg = client.wait_for_message("ToolToReference", timeout=0.05)
                if msg is not None:
                    received.append((msg.timestamp, np.array(msg.matrix, dtype=float)))

        th = threading.Thread(target=poll)
        th.start()
        for _ in range(200):
            if client.is_connected():
                break
            time.sleep(0.01)
        time.sleep(0.2)
        data = rail.stream.read_bytes()
        frames = list(scan_frames(data))
        with open(fifo, "wb") as w:
            # About 4× real time, 40 frames (~ 0.1 s of stream) at a time: pyigtl keeps
            # only the newest message, so the client samples the stream.
            step = 40
            for i in range(0, len(frames), step):
                chunk = frames[i : i + step]
                w.write(data[chunk[0].start : chunk[-1].end])
                w.flush()
                time.sleep(0.025)
        out, err = p.communicate(timeout=60)
        time.sleep(0.3)
        done.set()
        th.join()
        client.stop()
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 0, err
    poses = parse_poses(out)
    by_t = {round(row[0], 6): row for row in poses}
    assert len(received) > 15  # pyigtl samples (it keeps the newest message only)
    for ts, mat in received:
        row = by_t.get(round(ts, 6))
        assert row is not None, ts
        np.testing.assert_allclose(mat[:3, 3], row[1:4] * 1000.0, atol=0.01)  # millimetres
        R = Rotation.from_quat(row[4:8]).as_matrix()
        np.testing.assert_allclose(mat[:3, :3], R, atol=1e-5)
        np.testing.assert_allclose(mat[3], [0, 0, 0, 1])
    assert "igtl" in err and summary_number(err, r"clients (\d+)") >= 1
    assert summary_number(err, r"messages (\d+)") == len(poses)  # one TRANSFORM per pose


def test_igtl_busy_port_is_exit_2(rail):
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen(1)
    try:
        r = run_rt("--rig", str(rail.rig), "--input", str(rail.stream), "--igtl", f"127.0.0.1:{s.getsockname()[1]}")
    finally:
        s.close()
    assert r.rc == 2 and "--igtl" in r.stderr and r.stdout == ""


# --- pose status -------------------------------------------------------------------


def read_first_line(f, timeout: float = 20) -> tuple[bytes, bytes]:
    """(first line, bytes read after it) from a pipe, unbuffered: Popen.communicate() reads
    the descriptor itself, so nothing may stay in a Python buffer."""
    import select

    fd, buf = f.fileno(), b""
    deadline = time.monotonic() + timeout
    while b"\n" not in buf:
        ready, _, _ = select.select([fd], [], [], max(0.0, deadline - time.monotonic()))
        assert ready, "no line within the timeout"
        chunk = os.read(fd, 65536)
        assert chunk, "end of stream before a line"
        buf += chunk
    i = buf.index(b"\n") + 1
    return buf[:i], buf[i:]


def read_status(path: Path) -> list[tuple[str, str]]:
    """(t as printed, STATUS) of every line of a --status file; every line must be whole."""
    text = path.read_text()
    assert text == "" or text.endswith("\n"), "partial last line"
    rows = []
    for line in text.splitlines():
        fields = line.split(" ")
        assert len(fields) == 2 and fields[1] in ("OK", "COASTING", "INVALID"), line
        rows.append((fields[0], fields[1]))
    return rows


def test_status_stream_one_line_per_pose_line_same_t(tmp_path, rail, rail_run):
    out, st = tmp_path / "poses.tum", tmp_path / "status.txt"
    r = run_rt("--rig", str(rail.rig), "--input", str(rail.stream), "--output", str(out), "--status", str(st))
    assert r.rc == 0, r.stderr
    assert out.read_text() == rail_run.stdout  # the TUM stream itself is unchanged
    pose_lines = out.read_text().splitlines()
    rows = read_status(st)
    assert len(rows) == len(pose_lines) > 1000
    assert [t for t, _ in rows] == [ln.split(" ")[0] for ln in pose_lines]  # t exactly as on the pose line
    counts = {w: sum(1 for _, s in rows if s == w) for w in ("OK", "COASTING", "INVALID")}
    assert summary_number(r.stderr, r"status: OK (\d+)") == counts["OK"]
    assert summary_number(r.stderr, r"COASTING (\d+)") == counts["COASTING"]
    assert summary_number(r.stderr, r"INVALID (\d+)") == counts["INVALID"]
    assert summary_number(r.stderr, r"status lines written (\d+)") == len(rows)


def test_status_to_a_fifo_is_flushed_per_line(tmp_path, rail):
    # Live input, status into a FIFO: every status line is readable as soon as its pose
    # line is (the two streams advance together, not in 64 KiB blocks).
    fifo_in, fifo_st = tmp_path / "in", tmp_path / "st"
    os.mkfifo(fifo_in)
    os.mkfifo(fifo_st)
    p = subprocess.Popen([RT, "--rig", str(rail.rig), "--input", str(fifo_in), "--status", str(fifo_st)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    st = open(fifo_st, "rb")  # oitrack-rt waits for this reader before it starts
    w = open(fifo_in, "wb")
    data = rail.stream.read_bytes()
    try:
        w.write(data[: len(data) // 2])
        w.flush()
        first_pose, more_poses = read_first_line(p.stdout)
        first_status = st.readline()  # a plain file object: its buffer is read below
        assert first_status.split()[0] == first_pose.split()[0]
        rest: list[bytes] = []
        th = threading.Thread(target=lambda: rest.append(st.read()))  # both pipes drained at once
        th.start()
        w.write(data[len(data) // 2 :])
    finally:
        w.close()
    out, err = p.communicate(timeout=60)
    th.join(10)
    st.close()
    rest_status = rest[0]
    assert p.returncode == 0, err
    poses = (first_pose + more_poses + out).decode().splitlines(keepends=True)
    status = (first_status + rest_status).decode().splitlines(keepends=True)
    assert len(status) == len(poses) > 1000
    assert all(s.split()[0] == ln.split()[0] for s, ln in zip(status, poses))


def test_ok_sigma_bounds_what_is_ok_and_says_so(tmp_path, rail):
    # The rail's poses are well within the default bounds (3 mm, 1°). Bounds
    # below the filter's σ leave no pose OK, for their uncertainty alone, and
    # a warning says so once, with the σ and the bounds; wide bounds change
    # nothing on the rail.
    st = {}
    for arg in ("3,1", "0.05,1", "50,10"):
        path = tmp_path / f"status-{arg}.txt"
        r = run_rt("--rig", str(rail.rig), "--input", str(rail.stream), "--status", str(path), "--ok-sigma", arg)
        assert r.rc == 0, r.stderr
        st[arg] = ([s for _, s in read_status(path)], r.stderr)
    ok = {k: sum(s == "OK" for s in v[0]) / len(v[0]) for k, v in st.items()}
    assert ok["3,1"] > 0.9 and ok["50,10"] == pytest.approx(ok["3,1"], abs=0.01)
    assert ok["0.05,1"] == 0.0
    warn = [ln for ln in st["0.05,1"][1].splitlines() if "warning" in ln and "OK bounds" in ln]
    assert len(warn) == 1, st["0.05,1"][1]
    assert "no OK pose for 5 s" in warn[0] and "OK bounds of 0.05 mm and 1°" in warn[0] and "--ok-sigma" in warn[0]
    assert "OK bounds" not in st["3,1"][1] and "no OK pose" not in st["3,1"][1]


def test_a_knocked_camera_is_miscalibrated_and_said_once(tmp_path, rail):
    # The rig's stereo.R 0.1° off about the vertical (a camera moved since the
    # stereo calibration): no pose OK after the start, one warning naming the
    # tool's scale and what to recalibrate, the scale in the summary;
    # --no-scale-test leaves the verdict to the NIS tests, which pass it.
    rig = json.loads(rail.rig.read_text())
    a = np.radians(0.1)
    yaw = np.array([[np.cos(a), 0.0, np.sin(a)], [0.0, 1.0, 0.0], [-np.sin(a), 0.0, np.cos(a)]])
    rig["stereo"]["R"] = (yaw @ np.array(rig["stereo"]["R"])).tolist()
    knocked = tmp_path / "knocked.json"
    knocked.write_text(json.dumps(rig))
    st = {}
    for extra in ((), ("--no-scale-test",)):
        path = tmp_path / f"status{len(extra)}.txt"
        r = run_rt("--rig", str(knocked), "--input", str(rail.stream), "--status", str(path), *extra)
        assert r.rc == 0, r.stderr
        st[extra] = ([s for _, s in read_status(path)], r.stderr)
    status, err = st[()]
    assert status.count("OK") == 0
    warn = [ln for ln in err.splitlines() if "warning" in ln and "scale" in ln]
    assert len(warn) == 1 and "Has a camera moved since the stereo calibration" in warn[0], err
    assert "tool scale against the rig +0." in err and "failed 1 time(s)" in err
    status_off, err_off = st[("--no-scale-test",)]
    assert status_off.count("OK") > 0.5 * len(status_off)
    assert "scale contradicts" not in err_off and "tool scale against the rig +0." in err_off
    r = run_rt("--rig", str(knocked), "--input", str(rail.stream), "--no-scale-test=yes")
    assert r.rc == 2 and "--no-scale-test takes no value" in r.stderr and r.stdout == ""


def test_blobs_noisier_than_the_rig_says_are_measured(tmp_path):
    # Blobs of 0.7 px, the rig saying 0.5: the poses are OK with the noise
    # the innovations show, one warning says the rig is low and by how much,
    # the summary gives the measured figure; --noise-tolerance 1 runs on the
    # rig's figure as it is, and the poses fail the NIS test.
    case = make_case(tmp_path, "noisy", kind="handheld", duration=12.0, seed=4, pixel_noise=0.7)
    rig = json.loads(case.rig.read_text())
    rig["camera"]["pixel_noise"] = 0.5
    low = tmp_path / "low.json"
    low.write_text(json.dumps(rig))
    runs = {}
    for extra in ((), ("--noise-tolerance", "1")):
        path = tmp_path / f"status{len(extra)}.txt"
        r = run_rt("--rig", str(low), "--input", str(case.stream), "--status", str(path), *extra)
        assert r.rc == 0, r.stderr
        runs[extra] = ([s for _, s in read_status(path)], r.stderr, r.poses)
    status, err, poses = runs[()]
    late = status[len(status) // 3:]
    assert late.count("OK") >= 0.95 * len(late)
    ok = np.array([s == "OK" for s in status])
    assert position_error(case, poses)[ok].max() < 0.005
    warn = [ln for ln in err.splitlines() if "warning" in ln and "noisier than camera.pixel_noise = 0.50 px" in ln]
    assert len(warn) == 1, err
    m = re.search(r"blob noise ([0-9.]+) px by the innovations", err)
    assert m and abs(float(m.group(1)) - 0.7) < 0.05, err
    status1, err1, _ = runs[("--noise-tolerance", "1")]
    assert status1[len(status1) // 3:].count("OK") < 0.3 * len(late)
    assert "inconsistent" in err1
    r = run_rt("--rig", str(low), "--input", str(case.stream), "--noise-tolerance", "0.5")
    assert r.rc == 2 and "--noise-tolerance: '0.5' is not a number from 1 to 10" in r.stderr and r.stdout == ""


def test_status_through_an_occlusion_and_the_coast_limit(tmp_path):
    # Markers hidden 5 s … 8 s: OK while tracked, COASTING for the first part of the
    # occlusion, INVALID beyond --coast-limit, OK again after re-acquisition.
    case = make_case(tmp_path, "occl", kind="rail", duration=11.0, seed=7, occlusions=[sim.Occlusion(5.0, 8.0)])
    runs = {}
    for limit in ("0.5", "2"):
        st = tmp_path / f"status-{limit}.txt"
        r = run_rt("--rig", str(case.rig), "--input", str(case.stream), "--status", str(st), "--coast-limit", limit)
        assert r.rc == 0, r.stderr
        rows = read_status(st)
        assert len(rows) == len(r.poses)
        runs[limit] = (np.array([float(t) for t, _ in rows]) - case.scenario.t[0], np.array([s for _, s in rows]))
    t, s = runs["0.5"]
    assert np.any(s == "OK")
    assert np.mean(s[(t > 2.0) & (t < 4.9)] == "OK") > 0.95
    assert np.all(s[(t > 5.2) & (t < 5.45)] == "COASTING")
    assert np.all(s[(t > 5.6) & (t < 8.0)] == "INVALID")
    assert np.mean(s[t > 9.0] == "OK") > 0.95
    t2, s2 = runs["2"]
    assert np.all(s2[(t2 > 5.2) & (t2 < 6.9)] == "COASTING")  # a longer limit coasts longer
    assert np.all(s2[(t2 > 7.1) & (t2 < 8.0)] == "INVALID")


# --- a consumer that stops reading, a full disk, a hung-up pty ---------------------------


class StalledReader:
    """Opens a FIFO for reading, reads `lines` lines, then stops reading (keeps it open)."""

    def __init__(self, path: Path, lines: int):
        self.path, self.lines, self.got = path, lines, []
        self.ready = threading.Event()
        self.th = threading.Thread(target=self._run, daemon=True)
        self.th.start()

    def _run(self):
        self.f = open(self.path, "rb")
        for _ in range(self.lines):
            self.got.append(self.f.readline())
        self.ready.set()

    def close(self):
        self.th.join(5)
        self.f.close()


@pytest.mark.parametrize("source", ["fifo", "file"])
def test_sigterm_with_a_stalled_pose_consumer_exits_0_at_once(tmp_path, rail, source):
    out = tmp_path / "poses"
    os.mkfifo(out)
    reader = StalledReader(out, 20)
    w = None
    if source == "fifo":
        inp = tmp_path / "in"
        os.mkfifo(inp)
    else:
        inp = rail.stream  # a replay: the writer thread is the one that blocks
    p = subprocess.Popen([RT, "--rig", str(rail.rig), "--input", str(inp), "--output", str(out)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        if source == "fifo":
            w = open(inp, "wb")
            w.write(rail.stream.read_bytes())  # ~12 s of stream at once; the writer stays open
            w.flush()
        assert reader.ready.wait(30)
        time.sleep(0.5)  # the pose pipe fills up; oitrack-rt blocks writing
        assert p.poll() is None
        t0 = time.monotonic()
        p.send_signal(signal.SIGTERM)
        _, err = p.communicate(timeout=10)
        dt = time.monotonic() - t0
    finally:
        if p.poll() is None:
            p.kill()
        if w is not None:
            w.close()
        reader.close()
    err = err.decode()
    assert dt < 1.0, dt
    assert p.returncode == 0, err
    assert "stopped by signal (SIGTERM)" in err
    assert "processing per frame" in err  # the whole summary
    assert summary_number(err, r"poses not written: (\d+)") >= 1
    assert summary_number(err, r"output errors (\d+)") == 0
    assert "second signal" not in err


def test_sigterm_while_waiting_for_the_output_fifos_reader(tmp_path, rail):
    out = tmp_path / "poses"
    os.mkfifo(out)  # nobody ever opens it for reading
    p = subprocess.Popen([RT, "--rig", str(rail.rig), "--input", str(rail.stream), "--output", str(out)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(0.5)
    t0 = time.monotonic()
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=10)
    assert time.monotonic() - t0 < 1.0
    assert p.returncode == 0, err
    assert "SIGTERM" in err and "waiting for a reader" in err


def assert_whole_tum_file(path: Path) -> int:
    text = path.read_text()
    assert text == "" or text.endswith("\n"), "the file ends with a partial line"
    return len(parse_poses(text))  # every line is 8 finite numbers


def test_dev_full_is_exit_1_with_one_error_line(rail):
    r = run_rt("--rig", str(rail.rig), "--input", str(rail.stream), "--output", "/dev/full")
    assert r.rc == 1, r.stderr
    assert r.stderr.count("output error:") == 1  # reported once
    assert r.stderr.count("No space left on device") == 1
    assert summary_number(r.stderr, r"poses written (\d+) ") == 0
    assert summary_number(r.stderr, r"poses not written: (\d+)") >= 1


def _limit_file_size(nbytes: int):
    import resource

    def pre():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (nbytes, nbytes))

    return pre


def _small_tmpfs(tmp_path: Path) -> Path | None:
    mnt = tmp_path / "tiny"
    mnt.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(mnt)], capture_output=True)
    return mnt if r.returncode == 0 else None


@pytest.mark.parametrize("how, name", [("rlimit", "poses"), ("tmpfs", "poses"), ("tmpfs", "status")])
def test_full_disk_leaves_whole_lines_and_counts_them(tmp_path, rail, how, name):
    # rlimit: RLIMIT_FSIZE (the write that crosses it is short, the next one EFBIG; the
    # pose file, five times the status file, reaches it first). tmpfs: a 64 KiB file
    # system (ENOSPC) holding only the stream under test.
    pre = None
    mnt = None
    out, st = tmp_path / "poses.tum", tmp_path / "status.txt"
    if how == "rlimit":
        pre = _limit_file_size(100_037)
    else:
        mnt = _small_tmpfs(tmp_path)
        if mnt is None:
            pytest.skip("cannot mount a tmpfs here (needs CAP_SYS_ADMIN)")
        if name == "poses":
            out = mnt / "poses.tum"
        else:
            st = mnt / "status.txt"
            (mnt / "filler").write_bytes(b"x" * (44 * 1024))  # ~20 KiB left: a third of the status lines
    try:
        p = subprocess.run([RT, "--rig", str(rail.rig), "--input", str(rail.stream), "--output", str(out),
                            "--status", str(st)], capture_output=True, text=True, timeout=60, preexec_fn=pre)
        assert p.returncode == 1, p.stderr
        assert p.stderr.count("output error:") == 1
        failed = out if name == "poses" else st
        assert f"writing {failed} failed" in p.stderr, p.stderr
        n_poses = assert_whole_tum_file(out)
        assert summary_number(p.stderr, r"poses written (\d+) ") == n_poses
        n_status = len(read_status(st))
        assert summary_number(p.stderr, r"status lines written (\d+)") == n_status
        if name == "poses":
            assert n_status == n_poses  # still one status line per pose line that reached the file
        else:
            assert n_status < n_poses
        assert 0 < min(n_poses, n_status) < len(imu_times(rail.stream.read_bytes())) - 100
        if name == "poses":
            assert summary_number(p.stderr, r"poses not written: (\d+)") >= 1
    finally:
        if mnt is not None:
            subprocess.run(["umount", str(mnt)], capture_output=True)


def test_pty_hang_up_is_reported_as_hang_up(rail):
    import tty

    master, slave = os.openpty()
    tty.setraw(slave)  # raw before oitrack-rt opens it: the bytes written now stay bytes
    path = os.ttyname(slave)
    p = subprocess.Popen([RT, "--rig", str(rail.rig), "--input", path], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE)
    data = rail.stream.read_bytes()[:200_000]  # a few seconds of stream

    def feed():
        try:
            for i in range(0, len(data), 4096):
                os.write(master, data[i : i + 4096])
        except OSError:
            pass

    th = threading.Thread(target=feed, daemon=True)
    th.start()
    try:
        first, more = read_first_line(p.stdout)  # oitrack-rt is reading and tracking
        assert len(first.split()) == 8
        th.join(20)
        os.close(slave)
        time.sleep(0.3)
        os.close(master)  # the device goes away
        out, err = p.communicate(timeout=10)
    finally:
        if p.poll() is None:
            p.kill()
    err = err.decode()
    assert p.returncode == 0, err
    assert "hang-up" in err and "end of input" not in err
    assert len(parse_poses((first + more + out).decode())) > 10


# --- device resets and clock jumps through the real binary ---------------------------------


def _poses_against_truth(case: Case, r: Run, status_path: Path):
    """Each pose's physical time (poses are one per IMU frame sent, the last ones), error, status."""
    sc = case.scenario
    sent = np.flatnonzero(sc.imu_sent)
    poses = r.poses
    rows = read_status(status_path)
    assert len(rows) == len(poses)
    idx = sent[len(sent) - len(poses):]
    err = np.linalg.norm(poses[:, 1:4] - sc.p[idx], axis=1)
    return sc.t[idx] - sc.t[0], err, np.array([s for _, s in rows])


def test_device_reset_thirty_seconds_in_resumes_tracking(tmp_path):
    case = make_case(tmp_path, "reset", kind="rail", duration=40.0, seed=5, device_reset_at=30.0)
    st = tmp_path / "status.txt"
    r = run_rt("--rig", str(case.rig), "--input", str(case.stream), "--status", str(st))
    assert r.rc == 0, r.stderr
    assert np.all(np.diff(r.poses[:, 0]) > 0), "output time must keep increasing across the reset"
    t, err, s = _poses_against_truth(case, r, st)
    after = t > 32.0
    before = (t > 20.0) & (t < 30.0)
    assert np.mean(s[after] == "OK") >= 0.98
    rmse_after = float(np.sqrt(np.mean(err[after] ** 2)))
    rmse_before = float(np.sqrt(np.mean(err[before] ** 2)))
    assert rmse_after < max(1.5 * rmse_before, 1.2e-3), (rmse_after, rmse_before)
    assert np.all(err[s == "OK"] < 5e-3)
    assert "device resets 1" in r.stderr
    assert summary_number(r.stderr, r"lost (\d+)") == 0


@pytest.mark.parametrize("jump", [10.0, 3600.0])
def test_forward_clock_jump_holds_then_tracks_again(tmp_path, jump):
    # 10 s: a gap in the IMU clock; an hour (> 2^31 µs): indistinguishable from a
    # backwards jump on the wire, taken as a device reset. Either way: no pose
    # metres off, INVALID across it, OK again after.
    case = make_case(tmp_path, f"jump{int(jump)}", kind="rail", duration=14.0, seed=9, clock_jump_at=6.0,
                     clock_jump_by=jump)
    st = tmp_path / "status.txt"
    r = run_rt("--rig", str(case.rig), "--input", str(case.stream), "--status", str(st))
    assert r.rc == 0, r.stderr
    assert np.all(np.diff(r.poses[:, 0]) > 0)
    t, err, s = _poses_against_truth(case, r, st)
    assert err.max() < 0.1, f"a pose {err.max():.3f} m off"
    assert np.all(err[s == "OK"] < 5e-3)
    assert np.any(s[(t > 6.0) & (t < 6.2)] == "INVALID")
    assert np.mean(s[t > 8.0] == "OK") >= 0.98
