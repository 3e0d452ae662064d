"""The acquisition firmware (firmware/), run as its real ELF in simavr (firmware/hil/)
against sensor traces from the simulator: the frames decode bit for bit to the trace,
stamps, CPU budget, UART overflow, faults (a NACKing camera, a camera holding the bus,
the IMU's alarm and new-data bits, a watchdog reset the host resumes from), the clock's
2^32 µs wrap and the RIEKF's accuracy through the firmware.

Needs avr-gcc / avr-libc and libsimavr-dev (scripts/sysdeps.sh installs them); without
them the module is skipped with that reason. The 60 s runs the issue asks for are
measured by the tests at 250 Hz and by bench/bench_firmware.py at 1 kHz (the tests run
20 s there, to stay well under a minute).
"""
from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from oitrack import hil

if shutil.which("avr-gcc") is None or not Path("/usr/include/simavr/sim_avr.h").is_file():
    pytest.skip("avr-gcc or libsimavr-dev is not installed (scripts/sysdeps.sh installs them)",
                allow_module_level=True)


@dataclass
class Case:
    trace: hil.Trace
    run: hil.HilRun
    dec: hil.Decoded
    cam_every: int
    rate: int


@pytest.fixture(scope="module")
def build() -> Path:
    return hil.build_firmware()


@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("fw")


def _trace(work: Path, name: str, duration: float, rate: int, seed: int = 3) -> tuple[hil.Trace, Path]:
    _, tr = hil.simulate_trace("rail", duration, seed, rate)
    return tr, tr.write(work / f"{name}.trace")


def _case(work: Path, build: Path, name: str, trace: hil.Trace, tpath: Path, variant: str, **faults) -> Case:
    _, rate, every, _ = hil.VARIANTS[variant]
    r = hil.run_harness(tpath, work / f"{name}.bin", variant, build=build, cam_every=every, **faults)
    return Case(trace, r, hil.decode(r.stream, trace.cameras), every, rate)


@pytest.fixture(scope="module")
def trace250(work):
    return _trace(work, "rail250", 60.0, 250)


@pytest.fixture(scope="module")
def rail250(work, build, trace250) -> Case:
    return _case(work, build, "rail250", *trace250, "250")


@pytest.fixture(scope="module")
def rail1k(work, build) -> Case:
    tr, p = _trace(work, "rail1k", 20.0, 1000)
    return _case(work, build, "rail1k", tr, p, "1k")


@pytest.fixture(scope="module")
def trace8(work):
    return _trace(work, "short", 8.0, 250, seed=5)


def _check_bit_exact(c: Case, first: int = 0, last: int | None = None) -> np.ndarray:
    """IMU frames first..last carry exactly their trace samples; returns the sample indices."""
    timing, k = hil.imu_timing(c.dec, c.trace, first, last)
    last = len(c.dec.imu_t) if last is None else last
    np.testing.assert_array_equal(c.dec.imu[first:last], c.trace.imu[k])
    return k


def _camera_samples(c: Case, cam_t: np.ndarray, offset_us: float) -> np.ndarray:
    """Trace sample index of each CAMERA frame's exposure stamp (must be a sample instant)."""
    t = cam_t - round(offset_us)
    k = np.searchsorted(c.trace.imu_t_us.astype(np.int64), t)
    assert np.all(k < len(c.trace.imu_t_us))
    np.testing.assert_array_equal(c.trace.imu_t_us[k].astype(np.int64), t)
    return k


def _check_cameras_exact(c: Case, timing: hil.Timing, frames: np.ndarray | None = None, cams=(0, 1)) -> None:
    sel = np.arange(len(c.dec.cam_t)) if frames is None else frames
    # (stamps unwrapped against the first IMU frame's, for the clock-wrap build)
    cam_t = hil.unwrap_us(np.concatenate(([c.dec.imu_t[0]], c.dec.cam_t)))[1:]
    k = _camera_samples(c, cam_t[sel], timing.offset_us)
    assert np.all(np.diff(k) == c.cam_every), "a camera frame every cam_every-th sample"
    j = np.searchsorted(c.trace.cam_t_us, c.trace.imu_t_us[k])
    x, y, s = c.trace.wire_blobs(j)
    for cam in cams:
        np.testing.assert_array_equal(c.dec.cam["x"][sel, cam], x[:, cam])
        np.testing.assert_array_equal(c.dec.cam["y"][sel, cam], y[:, cam])
        np.testing.assert_array_equal(c.dec.cam["s"][sel, cam], s[:, cam])


# --- bit for bit, timing, budget -------------------------------------------------------


@pytest.mark.parametrize("name", ["rail250", "rail1k"])
def test_frames_decode_bit_for_bit_to_the_trace(name, request):
    c: Case = request.getfixturevalue(name)
    st = c.run.stats
    assert not st["crashed"] and st["resets"] == 0
    assert c.dec.gaps == 0, "every byte the firmware sent belongs to a CRC-valid frame"
    assert c.dec.texts[0][0] == 0 and c.dec.texts[0][2].startswith("oitrack-fw "), "the boot banner comes first"
    assert f"nominal {c.rate} Hz" in c.dec.texts[0][2]
    assert len(c.dec.texts) == 1, f"no warning in a clean run: {c.dec.texts}"
    k = _check_bit_exact(c)
    assert k[0] == 0 and k[-1] == len(c.trace.imu_t_us) - 1, "from the first sample to the last"
    timing, _ = hil.imu_timing(c.dec, c.trace)
    _check_cameras_exact(c, timing)
    assert len(c.dec.cam_t) == (len(c.trace.imu_t_us) + c.cam_every - 1) // c.cam_every
    # The sensors were configured as the driver says (WiiBrew's sensitivity level 3, mode 3).
    for cam in st["cameras"]:
        assert cam["configured"] and cam["mode"] == 3
        assert cam["sens1"] == "020000710100aa0064" and cam["sens2"] == "6303"
    spi = st["spi"]
    assert spi["mode_errors"] == 0 and spi["above_1mhz"] == 0 and spi["stall_short"] == 0
    assert st["twi"]["scl_max_hz"] == 400000


@pytest.mark.parametrize("name", ["rail250", "rail1k"])
def test_stamps_no_missed_sample_no_overflow(name, request):
    c: Case = request.getfixturevalue(name)
    timing, _ = hil.imu_timing(c.dec, c.trace)
    assert timing.n == len(c.trace.imu_t_us) and timing.missed == 0 and timing.seq_gaps == 0
    # Input capture: the stamp is the data-ready edge to the 1 µs of the clock.
    assert timing.jitter_pp_us <= 1.0, timing
    assert np.all(np.diff(c.dec.cam_seq) == 1), "no CAMERA frame lost at this baud rate"
    assert not any("dropped" in t for _, _, t in c.dec.texts)
    # The data-ready → interrupt latency, the jitter a software stamp would have had.
    lat = c.run.stats["dr_to_isr_cycles"]
    assert lat["n"] == len(c.trace.imu_t_us) and lat["max"] < 16 * 50


def test_cpu_budget_has_headroom_at_1khz(rail1k, rail250):
    for c in (rail250, rail1k):
        st = c.run.stats
        imu, cam = st["imu_busy_cycles"], st["cam_busy_cycles"]
        assert imu["n"] == len(c.trace.imu_t_us) and cam["n"] == len(c.dec.cam_t)
        load = (imu["mean"] * c.rate + cam["mean"] * c.rate / c.cam_every) / st["f_cpu"]
        # IMU read (7 SPI transfers) + frame; camera read (2 × 18 bytes at 400 kHz).
        assert imu["max"] < 0.5 * st["f_cpu"] / c.rate, "an IMU sample is handled within half its period"
        assert load < (0.15 if c.rate == 250 else 0.4), f"CPU load {load:.3f} at {c.rate} Hz"


# --- faults -------------------------------------------------------------------------------


def test_forced_uart_overflow_drops_whole_frames_only(work, build, trace8):
    tr, p = trace8
    c = _case(work, build, "slow", tr, p, "slow")   # 250 Hz at 57600 baud: 7.3 kB/s into 5.2 kB/s
    assert c.dec.gaps == 0, "no torn frame: every byte is part of a CRC-valid frame"
    lost = int(np.sum((np.diff(c.dec.imu_seq) % 65536) - 1))
    assert lost > 0.2 * len(tr.imu_t_us), "the link is too slow: IMU frames must be dropped"
    # What arrives is exact; the seq numbers count the dropped frames.
    timing, k = hil.imu_timing(c.dec, c.trace)
    np.testing.assert_array_equal(c.dec.imu, tr.imu[k])
    np.testing.assert_array_equal(np.diff(k), np.diff(c.dec.imu_seq))
    # CAMERA frames and the warning go first.
    assert np.all(np.diff(c.dec.cam_seq) == 1) and len(c.dec.cam_t) == (len(tr.imu_t_us) + 9) // 10
    _check_cameras_exact(c, timing)
    assert any(re.search(r"UART: transmit buffer full, \d+ frames dropped", t) for _, _, t in c.dec.texts)


def test_nacking_camera_warns_sends_empty_slots_and_never_hangs(work, build, trace8):
    tr, p = trace8
    c = _case(work, build, "nack", tr, p, "250", nack=["1:2.0:4.0"])
    timing, k = hil.imu_timing(c.dec, c.trace)
    assert timing.missed == 0 and timing.seq_gaps == 0 and timing.n == len(tr.imu_t_us), "the IMU goes on"
    assert np.all(np.diff(c.dec.cam_seq) == 1) and len(c.dec.cam_t) == (len(tr.imu_t_us) + 9) // 10
    warn = [t for t in c.dec.texts if "camera 1" in t[2] and "NACK" in t[2]]
    assert len(warn) == 1 and "empty slots" in warn[0][2]
    back = [t for t in c.dec.texts if "camera 1: answering again" in t[2]]
    assert len(back) == 1
    t_cam = (c.dec.cam_t - timing.offset_us) / 1e6   # trace seconds
    empty1 = (c.dec.cam["x"][:, 1] == 0xFFFF).all(axis=1)
    during = (t_cam >= 2.0 + 0.04) & (t_cam < 4.0)
    assert empty1[during].all()
    # Warned within one camera period of the first NACK.
    assert 2.0 <= (warn[0][1] - timing.offset_us) / 1e6 < 2.0 + 0.045
    # Camera 0 is exact all along; camera 1 before the fault and after its re-initialisation.
    _check_cameras_exact(c, timing, cams=(0,))
    t_back = (back[0][1] - timing.offset_us) / 1e6
    assert 4.0 <= t_back < 5.1, "retried once a second"
    ok1 = np.flatnonzero((t_cam < 2.0) | (t_cam > t_back + 0.001))
    _check_cameras_exact(c, timing, ok1[t_cam[ok1] < 2.0], cams=(1,))
    _check_cameras_exact(c, timing, ok1[t_cam[ok1] > t_back], cams=(1,))
    assert c.run.stats["twi"]["nacks"] >= 2


def test_camera_holding_the_bus_times_out_and_never_hangs(work, build, trace8):
    tr, p = trace8
    c = _case(work, build, "hold", tr, p, "250", hold=["0:2.0:3.0"])
    timing, _ = hil.imu_timing(c.dec, c.trace)
    assert timing.missed == 0 and timing.seq_gaps == 0 and timing.n == len(tr.imu_t_us)
    assert np.all(np.diff(c.dec.cam_seq) == 1) and len(c.dec.cam_t) == (len(tr.imu_t_us) + 9) // 10
    assert c.run.stats["twi"]["held"] >= 1
    warn = [t for t in c.dec.texts if t[2].startswith("camera 0 (I2C switch channel 0): timeout")]
    assert len(warn) == 1 and 2.0 <= (warn[0][1] - timing.offset_us) / 1e6 < 2.045
    t_cam = (c.dec.cam_t - timing.offset_us) / 1e6
    during = (t_cam > 2.04) & (t_cam < 3.0)
    assert (c.dec.cam["x"][during, 0] == 0xFFFF).all()
    _check_cameras_exact(c, timing, cams=(1,))   # the other camera is untouched


def test_imu_without_new_data_is_not_sent(work, build, trace8):
    tr, p = trace8
    c = _case(work, build, "stale", tr, p, "250", stale="4.0:4.2")
    assert c.run.stats["stale_edges"] == 50
    timing, k = hil.imu_timing(c.dec, c.trace)
    np.testing.assert_array_equal(c.dec.imu, tr.imu[k])
    skipped = (tr.imu_t_us >= 4_000_000) & (tr.imu_t_us < 4_200_000)
    assert set(np.flatnonzero(~np.isin(np.arange(len(tr.imu_t_us)), k))) == set(np.flatnonzero(skipped))
    n = sum(int(re.search(r"IMU: (\d+) samples without new data", t[2]).group(1))
            for t in c.dec.texts if "without new data" in t[2])
    assert n == 50


def test_imu_alarm_bit_is_reported(work, build, trace8):
    tr, p = trace8
    c = _case(work, build, "alarm", tr, p, "250", alarm="3.0:3.5")
    timing, k = hil.imu_timing(c.dec, c.trace)
    np.testing.assert_array_equal(c.dec.imu, tr.imu[k])
    assert timing.missed == 0
    alarms = [t for t in c.dec.texts if t[2].startswith("IMU alarm: STATUS 0x0100")]
    assert alarms, c.dec.texts
    # At once (the first alarmed sample), then summarised once a second.
    assert 3.0 <= (alarms[0][1] - timing.offset_us) / 1e6 < 3.0 + 0.01
    n = sum(int(re.search(r"in (\d+) samples", t[2]).group(1)) for t in alarms)
    assert n == int(np.sum((tr.imu_t_us >= 3_000_000) & (tr.imu_t_us < 3_500_000)))


def test_watchdog_reset_and_the_host_resumes(work, build, trace8):
    from oitrack.analysis.io import read_tum

    tr, p = trace8
    c = _case(work, build, "hang", tr, p, "250", hang_at=4.0)
    st = c.run.stats
    assert st["hang_injected"] and st["resets"] == 1
    assert 4.4 < st["reset_s"][0] < 4.7, "the 500 ms watchdog fires ~0.5 s after the lock-up"
    banners = [t for t in c.dec.texts if t[2].startswith("oitrack-fw ")]
    assert [b[0] for b in banners] == [0, 0] and banners[1][2].endswith("reset: watchdog")
    ep = c.dec.epochs()
    assert len(ep) == 2
    # Each epoch is exact against the trace and complete from its first sample on.
    for a, b in ((ep[0], ep[1]), (ep[1], len(c.dec.imu_t))):
        k = _check_bit_exact(c, a, b)
        assert np.all(np.diff(k) == 1)
    # After the reset: clock and seq near 0 again.
    assert c.dec.imu_seq[ep[1]] == 0 and c.dec.imu_t[ep[1]] < 1_000_000
    # CAMERA frames of both epochs are exact against the exposures of their stamps.
    cam_ep = int(np.flatnonzero(np.diff(c.dec.cam_seq) < 0)[0]) + 1
    assert c.dec.cam_seq[cam_ep] == 0
    for (a, b), (ca, cb) in (((ep[0], ep[1]), (0, cam_ep)), ((ep[1], len(c.dec.imu_t)), (cam_ep, len(c.dec.cam_t)))):
        timing, _ = hil.imu_timing(c.dec, c.trace, a, b)
        _check_cameras_exact(c, timing, np.arange(ca, cb))
    # The host: oitrack-rt counts one device reset and tracks on after it.
    rig = work / "hang-rig.json"
    sc8 = hil.simulate_trace("rail", 8.0, 5, 250)[0]
    rig.write_text(json.dumps(hil.hil_rig(sc8)))
    tum = work / "hang.tum"
    r = subprocess.run([hil.find_rt(), "--rig", str(rig), "--input", str(work / "hang.bin"), "--output", str(tum)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert re.search(r"device resets 1\b", r.stderr), r.stderr
    poses = read_tum(tum)
    t_reset_host = (c.dec.imu_t[ep[1] - 1]) / 1e6
    after = poses.t > t_reset_host
    assert after.sum() > 0.5 * (len(c.dec.imu_t) - ep[1]), "poses go on after the reset"
    assert np.all(np.diff(poses.t) > 0), "host time never repeats or goes back"
    # Accurate again once re-initialised: match the poses after the reset to the truth by
    # sample (the host's time there is the device's plus an offset chosen at the reset).
    _, k2 = hil.imu_timing(c.dec, c.trace, ep[1])
    t_dev = poses.t[after]
    t_dev = t_dev - t_dev[-1] + c.dec.imu_t[-1] / 1e6   # the last pose is the last IMU frame
    kk = k2[np.searchsorted(c.dec.imu_t[ep[1]:] / 1e6, t_dev - 1e-7)]
    err = np.linalg.norm(poses.p[after] - sc8.p[kk], axis=1)
    print(f"after the watchdog reset: median position error {np.median(err[len(err) // 2:]) * 1e3:.3f} mm")
    assert np.median(err[len(err) // 2:]) < 0.005, np.median(err)


# --- end to end ---------------------------------------------------------------------------


def test_oitrack_hil_end_to_end_accuracy(tmp_path):
    out = tmp_path / "hil"
    p = subprocess.run([sys.executable, "-m", "oitrack.cli", "hil", "--scenario", "rail", "--duration", "20",
                        "--out", str(out)], capture_output=True, text=True, timeout=600,
                       env={**os.environ, "PYTHONWARNINGS": "error"})
    assert p.returncode == 0, p.stderr + p.stdout
    for name in ("rig.json", "truth.tum", "stream.bin", "hil.tum", "direct.tum", "direct-sensor.tum", "hil.json"):
        assert (out / name).is_file(), name
    res = json.loads((out / "hil.json").read_text())
    assert res["imu_timing"]["missed"] == 0 and res["imu_timing"]["seq_gaps"] == 0
    assert res["hil"]["n"] > 0.8 * 20 * 250
    assert res["hil"]["position_rmse_m"] < 0.01
    # The firmware itself: the same sensor values streamed directly give the same poses.
    assert res["position_ratio"] <= 1.1, res
    assert abs(res["position_ratio"] - 1.0) < 1e-6
    # Against the simulator's 1/16-px blobs the sensor's whole pixels cost ~15 %.
    assert res["position_ratio_full_resolution"] <= 1.3, res
    # stream.bin is the firmware's bytes: replayable to the same poses.
    from oitrack.analysis.io import read_tum

    tum = tmp_path / "replay.tum"
    r = subprocess.run([hil.find_rt(), "--rig", str(out / "rig.json"), "--input", str(out / "stream.bin"),
                        "--output", str(tum)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    a, b = read_tum(tum), read_tum(out / "hil.tum")
    assert len(a) == len(b) and np.allclose(a.p, b.p, atol=1e-9)


def test_device_clock_wraps_at_2_to_32_us(work, build, trace8):
    """A build whose clock starts 3.3 s before 2^32 µs: the stamps wrap in the run,
    stay exact, and oitrack-rt tracks straight through."""
    tr, p = trace8
    c = _case(work, build, "wrap", tr, p, "wrap")
    assert np.any(np.diff(c.dec.imu_t) < 0), "the clock wrapped during the run"
    assert c.dec.imu_t[0] > (1 << 32) - 4_000_000
    timing, k = hil.imu_timing(c.dec, c.trace)
    assert timing.missed == 0 and timing.jitter_pp_us <= 1.0 and timing.n == len(tr.imu_t_us)
    np.testing.assert_array_equal(c.dec.imu, tr.imu[k])
    _check_cameras_exact(c, timing)
    rig = work / "wrap-rig.json"
    rig.write_text(json.dumps(hil.hil_rig(hil.simulate_trace("rail", 1.0, 5, 250)[0])))
    tum = work / "wrap.tum"
    r = subprocess.run([hil.find_rt(), "--rig", str(rig), "--input", str(work / "wrap.bin"), "--output", str(tum)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    from oitrack.analysis.io import read_tum

    poses = read_tum(tum)
    assert np.all(np.diff(poses.t) > 0) and poses.t[-1] > 4294.967296, "unwrapped, continuous"
    assert len(poses) > 0.7 * len(tr.imu_t_us)
