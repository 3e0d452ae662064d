"""``oitrack emulate`` (a sensor unit on a pseudo-terminal) and ``oitrack record``
(a port's raw stream to a file): framing helpers, timing, faults, links, recording."""
from __future__ import annotations

import argparse
import os
import select
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from oitrack import sim
from oitrack.emulate import (
    TYPE_CAMERA,
    TYPE_IMU,
    TYPE_TEXT,
    Faults,
    crc16,
    device_reset,
    encode_frame,
    scan_frames,
    schedule,
)
from oitrack.record import FrameCounter

CLI = [sys.executable, "-m", "oitrack.cli"]


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    sc = sim.simulate(sim.ScenarioConfig(kind="rail", duration=4.0, seed=2))
    paths = sc.write(tmp_path_factory.mktemp("emu"))
    return sc, paths["stream"], paths["rig"]


def read_pty(path: str, until_eof: float = 30.0) -> tuple[bytes, list[tuple[float, int]]]:
    """Everything a reader gets from the slave until the emulator hangs up, with arrival times."""
    import termios
    import tty

    fd = os.open(path, os.O_RDONLY | os.O_NOCTTY)
    tty.setraw(fd, termios.TCSANOW)  # TCSAFLUSH would discard what is already there
    data = bytearray()
    arrivals = []
    deadline = time.monotonic() + until_eof
    try:
        while time.monotonic() < deadline:
            r, _, _ = select.select([fd], [], [], 0.5)
            if not r:
                continue
            try:
                chunk = os.read(fd, 65536)
            except OSError:  # EIO: the master was closed
                break
            if not chunk:
                break
            arrivals.append((time.monotonic(), len(chunk)))
            data += chunk
    finally:
        os.close(fd)
    return bytes(data), arrivals


def start_emulator(*args: str) -> tuple[subprocess.Popen, str]:
    p = subprocess.Popen([*CLI, "emulate", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line = p.stdout.readline().strip()
    assert line.startswith("/dev/"), line + p.stderr.read()
    return p, line


# --- helpers ---------------------------------------------------------------------


def test_crc_and_frames_round_trip():
    assert crc16(b"123456789") == 0x29B1
    f = encode_frame(TYPE_IMU, 7, 123456, bytes(12))
    assert len(f) == 24 and f[:2] == b"\xa5\x5a"
    junk = b"\x00\xa5\x5a\x01\xff" + f + b"\xa5" + encode_frame(TYPE_CAMERA, 1, 9, bytes(40)) + b"\xa5\x5a"
    found = list(scan_frames(junk))
    assert [(x.ftype, x.seq, x.t_us) for x in found] == [(1, 7, 123456), (2, 1, 9)]
    with pytest.raises(ValueError):
        encode_frame(TYPE_IMU, 0, 0, bytes(256))


def test_schedule_keeps_every_byte_and_times_by_imu(case):
    sc, stream, _ = case
    data = stream.read_bytes()
    ch = schedule(data)
    assert b"".join(c.data for c in ch) == data
    assert ch[0].t == 0.0
    assert abs(ch[-1].t - (sc.t[-1] - sc.t[0])) < 1e-6
    assert all(b.t >= a.t for a, b in zip(ch, ch[1:]))
    fast = schedule(data, rate_scale=4.0)
    assert abs(fast[-1].t - ch[-1].t / 4) < 1e-9
    # Across a wrap of the device clock too.
    wrap = sim.simulate(sim.ScenarioConfig(kind="static", duration=3.0, t0_us=2**32 - 1_000_000)).stream
    w = schedule(wrap)
    assert abs(w[-1].t - 3.0) < 0.01
    with pytest.raises(ValueError):
        schedule(data, rate_scale=0)


def test_fault_specs():
    f = Faults.parse(["corrupt:0.01", "drop:0.1", "garbage:2", "sync:1", "disconnect:3", "stall:1:0.5"])
    assert (f.corrupt, f.drop, f.garbage, f.sync, f.disconnect, f.stalls) == (0.01, 0.1, 2, 1, 3, [(1, 0.5)])
    for bad in ("corrupt", "corrupt:2", "drop:x", "melt:1", "stall:1", "garbage:-1"):
        with pytest.raises(ValueError):
            Faults.parse([bad])


def test_faults_damage_as_asked(case):
    import random

    _, stream, _ = case
    data = stream.read_bytes()
    n_frames = len(list(scan_frames(data)))
    f = Faults.parse(["drop:0.1"])
    out = b"".join(c.data for c in f.apply(schedule(data), random.Random(1)))
    assert len(list(scan_frames(out))) == n_frames - f.dropped_frames > 0
    f = Faults.parse(["corrupt:0.001", "garbage:5", "sync:5"])
    out = b"".join(c.data for c in f.apply(schedule(data), random.Random(2)))
    assert f.flipped_bytes > 0 and f.garbage_bursts > 0 and f.false_syncs > 0
    fc = FrameCounter()
    fc.feed(out)
    assert fc.crc_errors > 0 and fc.garbage_bytes > 0


def test_frame_counter_matches_the_native_decoder(case):
    from oitrack import _core

    _, stream, _ = case
    rng = np.random.default_rng(4)
    buf = np.frombuffer(stream.read_bytes(), dtype=np.uint8).copy()
    buf[rng.integers(0, len(buf), 50)] ^= 0x10
    data = buf.tobytes()
    fc = FrameCounter()
    pos = 0
    while pos < len(data):  # odd pieces
        k = int(rng.integers(1, 300))
        fc.feed(data[pos : pos + k])
        pos += k
    ref = _core.decode(data, 2)["stats"]
    assert fc.frames["imu"] == ref["frames_by_type"]["imu"]
    assert fc.frames["camera"] == ref["frames_by_type"]["camera"]
    assert fc.crc_errors == ref["crc_errors"]
    assert fc.lost == ref["lost"]


# --- the emulator on a pseudo-terminal --------------------------------------------------


def test_emulator_plays_the_stream_in_real_time(case, tmp_path):
    sc, stream, rig = case
    link = tmp_path / "ttyOITRACK"
    t0 = time.monotonic()
    p, path = start_emulator("--stream", str(stream), "--rig", str(rig), "--link", str(link), "--start-delay", "0.2")
    assert os.path.realpath(link) == path
    got, arrivals = read_pty(str(link))
    _, err = p.communicate(timeout=30)
    assert p.returncode == 0, err
    assert got == stream.read_bytes()  # byte for byte, nothing lost or added
    span = arrivals[-1][0] - arrivals[0][0]
    duration = sc.t[-1] - sc.t[0]
    assert duration * 0.9 < span < duration * 1.3 + 0.3, (span, duration)
    assert not link.exists()  # removed at the end
    assert "done" in err and time.monotonic() - t0 < duration + 10


def test_emulator_rate_scale_and_scenario(tmp_path):
    rig = tmp_path / "rig.json"
    t0 = time.monotonic()
    p, path = start_emulator("--scenario", "static", "--duration", "2", "--rig", str(rig), "--rate-scale", "4",
                             "--start-delay", "0.1")
    got, arrivals = read_pty(path)
    _, err = p.communicate(timeout=30)
    assert p.returncode == 0, err
    assert rig.is_file() and '"oitrack-rig/1"' in rig.read_text()
    frames = list(scan_frames(got))
    assert sum(f.ftype == TYPE_IMU for f in frames) == 501
    assert arrivals[-1][0] - arrivals[0][0] < 1.2  # 2 s at 4× ≈ 0.5 s
    assert time.monotonic() - t0 < 10


def test_emulator_disconnect_fault_closes_the_port(case):
    _, stream, rig = case
    p, path = start_emulator("--stream", str(stream), "--rig", str(rig), "--fault", "disconnect:1",
                             "--start-delay", "0.1")
    t0 = time.monotonic()
    got, _ = read_pty(path)
    _, err = p.communicate(timeout=30)
    assert p.returncode == 0 and "disconnected" in err
    assert time.monotonic() - t0 < 5
    n_imu = sum(f.ftype == TYPE_IMU for f in scan_frames(got))
    assert 200 <= n_imu <= 300  # about one second at 250 Hz


def test_emulator_bad_arguments(tmp_path, case):
    _, stream, rig = case
    for args in (["--stream", str(stream)], [], ["--stream", str(stream), "--rig", str(rig), "--fault", "melt:1"],
                 ["--stream", str(tmp_path / "none.bin"), "--rig", str(rig)]):
        r = subprocess.run([*CLI, "emulate", *args], capture_output=True, text=True, timeout=30)
        assert r.returncode == 2, args
        assert "error" in r.stderr and r.stdout == ""


# --- the recorder ------------------------------------------------------------------


def test_record_from_the_emulator_is_byte_exact(case, tmp_path):
    _, stream, rig = case
    out = tmp_path / "rec.bin"
    p, path = start_emulator("--stream", str(stream), "--rig", str(rig), "--rate-scale", "2", "--start-delay", "0.3")
    r = subprocess.run([*CLI, "record", "--port", path, "--baud", "460800", "--out", str(out), "--duration", "20"],
                       capture_output=True, text=True, timeout=60)
    _, err = p.communicate(timeout=30)
    assert p.returncode == 0, err
    assert r.returncode == 0, r.stderr
    assert out.read_bytes() == stream.read_bytes()
    assert "hang-up" in r.stderr  # it stopped when the emulator hung up
    n_imu = sum(f.ftype == TYPE_IMU for f in scan_frames(stream.read_bytes()))
    assert f"imu {n_imu}," in r.stderr and "crc errors 0" in r.stderr


def test_record_duration_and_bad_port(case, tmp_path):
    _, stream, rig = case
    out = tmp_path / "rec.bin"
    p, path = start_emulator("--stream", str(stream), "--rig", str(rig), "--start-delay", "0")
    t0 = time.monotonic()
    r = subprocess.run([*CLI, "record", "--port", path, "--out", str(out), "--duration", "1", "--quiet"],
                       capture_output=True, text=True, timeout=30)
    assert r.returncode == 0 and "duration reached" in r.stderr
    assert time.monotonic() - t0 < 5
    p.terminate()
    p.communicate(timeout=30)
    assert 0 < len(out.read_bytes()) < len(stream.read_bytes())
    r = subprocess.run([*CLI, "record", "--port", str(tmp_path / "ttyNONE"), "--out", str(out)],
                       capture_output=True, text=True, timeout=30)
    assert r.returncode == 2 and "ttyNONE" in r.stderr


# --- the reader going away ----------------------------------------------------------


def _long_emulator(tmp_path, *extra: str) -> tuple[subprocess.Popen, str]:
    return start_emulator("--scenario", "static", "--duration", "60", "--rig", str(tmp_path / "rig.json"),
                          "--start-delay", "0", *extra)


def test_emulator_stops_within_a_second_when_its_reader_closes_the_pty(tmp_path):
    import termios
    import tty

    p, path = _long_emulator(tmp_path)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOCTTY)
        tty.setraw(fd, termios.TCSANOW)
        got = b""
        t_end = time.monotonic() + 0.6
        while time.monotonic() < t_end:
            if select.select([fd], [], [], 0.1)[0]:
                got += os.read(fd, 65536)
        os.close(fd)
        t_closed = time.monotonic()
        _, err = p.communicate(timeout=20)
        elapsed = time.monotonic() - t_closed
    finally:
        if p.poll() is None:
            p.kill()
            p.communicate()
    assert p.returncode == 0, err
    assert elapsed < 2.0, (elapsed, err)
    assert "reader gone" in err
    assert sum(f.ftype == TYPE_IMU for f in scan_frames(got)) > 50  # it was playing


def test_emulator_stops_when_its_fifo_or_pipe_reader_leaves(tmp_path):
    fifo = tmp_path / "stream.fifo"
    os.mkfifo(fifo)
    p = subprocess.Popen([*CLI, "emulate", "--scenario", "static", "--duration", "60", "--rig",
                          str(tmp_path / "rig.json"), "--start-delay", "0", "--output", str(fifo)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        with open(fifo, "rb", buffering=0) as f:  # blocks until the emulator opens its end
            got = b""
            t_end = time.monotonic() + 0.6
            while time.monotonic() < t_end:
                got += f.read(4096)
        t_closed = time.monotonic()
        out, err = p.communicate(timeout=20)
        elapsed = time.monotonic() - t_closed
    finally:
        if p.poll() is None:
            p.kill()
            p.communicate()
    assert p.returncode == 0 and elapsed < 2.0, (elapsed, err)
    assert "reader gone" in err and out == ""  # no device path line with --output
    assert sum(f.ftype == TYPE_IMU for f in scan_frames(got)) > 50
    # Standard output into a pipe: the same when the pipe's reader closes it.
    p = subprocess.Popen([*CLI, "emulate", "--scenario", "static", "--duration", "60", "--rig",
                          str(tmp_path / "rig.json"), "--start-delay", "0", "--output", "-"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        first = p.stdout.read(2000)
        p.stdout.close()
        t_closed = time.monotonic()
        p.wait(timeout=20)
        elapsed = time.monotonic() - t_closed
        err = p.stderr.read().decode()
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
        p.stderr.close()
    assert first[:2] == b"\xa5\x5a"  # the stream itself, from its first byte
    assert p.returncode == 0 and elapsed < 2.0, (elapsed, err)
    assert "reader gone" in err


# --- the emulated device reset -------------------------------------------------------


def _check_reset(data: bytes, t0_us: int, orig: bytes) -> None:
    frames = list(scan_frames(data))
    texts = [i for i, f in enumerate(frames) if f.ftype == TYPE_TEXT]
    assert len(texts) == 2 and texts[0] == 0  # the simulator's banner and the restart's
    b = texts[1]
    assert frames[b].seq == 0 and frames[b].t_us == t0_us
    before, after = frames[1:b], frames[b + 1 :]
    # Before: the original stream, byte for byte.
    assert data[: frames[b].start] == orig[: frames[b].start]
    # After: every type counts from 0 again, without a gap, on the restarted clock.
    for part in (before, after):
        for ftype in (TYPE_IMU, TYPE_CAMERA):
            seqs = [f.seq for f in part if f.ftype == ftype]
            assert seqs == list(range(seqs[0], seqs[0] + len(seqs))) and len(seqs) > 5
    assert [f.seq for f in after if f.ftype == TYPE_IMU][0] == 0
    assert [f.seq for f in after if f.ftype == TYPE_CAMERA][0] == 0
    imu_after = [f.t_us for f in after if f.ftype == TYPE_IMU]
    imu_before = [f.t_us for f in before if f.ftype == TYPE_IMU]
    assert imu_after[0] == t0_us  # the first sample at the reboot's end (on a 4 ms grid)
    assert np.all(np.diff(imu_after) == 4000)
    assert imu_after[0] < imu_before[-1] - 1_000_000  # the clock went back
    assert all(f.t_us >= t0_us for f in after)
    # The native decoder finds the frames intact.
    from oitrack import _core

    st = _core.decode(data, 2)["stats"]
    assert st["crc_errors"] == 0 and st["garbage_bytes"] == 0


def test_device_reset_restarts_seq_and_clock_after_a_banner(case):
    _, stream, _ = case
    orig = stream.read_bytes()
    ch = schedule(orig)
    out, rep = device_reset(ch, at=1.5, gap=0.2, t0_us=7000)
    data = b"".join(c.data for c in out)
    _check_reset(data, 7000, orig)
    # The reboot is silent: 0.2 s of frames are lost (IMU 250 Hz, camera 25 Hz sent
    # 12 ms after exposure, resolver 50 Hz), the rest is all there.
    n_orig, n_out = len(list(scan_frames(orig))), len(list(scan_frames(data)))
    assert rep.lost_frames == 50 + 5 + 10
    assert n_out == n_orig - rep.lost_frames + 1  # + the banner
    assert sum(f.ftype == TYPE_IMU for f in scan_frames(data)) == sum(f.ftype == TYPE_IMU for f in scan_frames(orig)) - 50
    # The schedule stays: nothing is sent in [1.5, 1.7) s.
    assert not any(1.5 <= c.stream_t < 1.7 - 1e-9 and c.data for c in out)
    with pytest.raises(ValueError):
        device_reset(ch, at=-1)


def test_emulator_reset_option_plays_a_restarting_device(case):
    _, stream, rig = case
    p, path = start_emulator("--stream", str(stream), "--rig", str(rig), "--rate-scale", "4", "--start-delay", "0.1",
                             "--reset-at", "2", "--reset-t0-us", "123")
    got, _ = read_pty(path)
    _, err = p.communicate(timeout=30)
    assert p.returncode == 0, err
    assert "device reset" in err
    _check_reset(got, 123, stream.read_bytes())


def test_cli_modules_register():
    from oitrack import emulate, record

    for mod in (emulate, record):
        parser = argparse.ArgumentParser()
        mod.add_arguments(parser)
        assert callable(mod.run)
    r = subprocess.run([*CLI, "emulate", "--help"], capture_output=True, text=True, timeout=30)
    assert r.returncode == 0 and "--fault" in r.stdout
    assert Path(emulate.__file__).name == "emulate.py"
