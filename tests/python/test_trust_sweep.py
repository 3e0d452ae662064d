"""The trust sweep (bench/bench_trust_sweep.py) on a slice of its random
imperfect sensor units, and on the units where it once found an OK pose on
a wrong attitude: no OK pose may be more than 5° off.
"""
from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import pytest

BENCH = Path(__file__).resolve().parents[2] / "bench" / "bench_trust_sweep.py"


@pytest.fixture(scope="module")
def sweep() -> ModuleType:
    spec = importlib.util.spec_from_file_location("bench_trust_sweep", BENCH)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # its dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


# 839: a flat mirror-symmetric trapezoid at 1.5 px; a noisy frame found one of
# its two poses within the χ² gate on seven of its eight blobs and called it
# unique (1081 OK poses 180° off). 677: five small markers at 2 px; after an
# occlusion a wrong labeling 15° off the gyro-kept attitude re-initialised the
# track (140 OK poses up to 7.3° off). 431, 725, 876: small layouts at 1.5–2
# px whose first pose was 14–16° off; the IMU-position calibration soaked up
# the tilt and the track grew sure of both (8–141 OK poses 5.2–7.6° off);
# 774 the same with the time offset and a heading (3 poses 5.5° off).
# 866, 1340, 2486, 2646: small layouts at 1.5–2 px (four, equilateral, five,
# five) that settled 5–8° off with an attitude σ below 1° (17–742 OK poses;
# 866 started 52° off with a σ of 5°, refine_pose's linearisation). The
# identification's covariance is now the profile's (optical/pose_profile.hpp);
# 866, which still settled 6° off with a σ of 0.5°, is caught by the
# attitude drift test (filter/attitude_drift.hpp). 913: a 5 cm four-marker
# tool at 2 px, a sinusoid among reflections; its attitude swung 12° off while
# its σ fell to 0.5°, and the accelerometer bias took the gravity (1.7 m/s²,
# 299 OK poses 5–5.6° off): the bias test (filter/bias_prior.hpp).
@pytest.mark.parametrize("index", [839, 677, 431, 725, 876, 774, 866, 1340, 2486, 2646, 913])
def test_a_unit_that_once_got_a_wrong_ok_pose(sweep: ModuleType, index: int) -> None:
    r = sweep.run_one(index)
    assert r.wrong_ok == 0, r


# The same with the rig's pixel_noise too low (--rig-noise 0.6,1.8): 134, 724,
# 799 (94–268 OK poses 5–8° off) and 2486 (752). 2037: a 5 cm four-marker tool
# whose device reset re-initialised it 39° off (the frame's σ 12°); it settled
# 13° off with a σ of 1.3°, and the bias test held it until the bias shrank
# (21 OK poses 5.9° off): since a test's onset widens the attitude and bias σ
# (Tracker::widen_attitude), the filter converges again.
@pytest.mark.parametrize("index", [134, 724, 799, 2486, 2037])
def test_a_unit_with_a_low_pixel_noise_that_once_got_a_wrong_ok_pose(sweep: ModuleType, index: int) -> None:
    r = sweep.run_one(index, (0.6, 1.8))
    assert r.rig_noise_factor > 0.6 and r.wrong_ok == 0, r


def test_a_track_that_settled_off_after_a_device_reset_converges_again(sweep: ModuleType) -> None:
    # 406: five markers on the rail at 2 px; after its device reset the track
    # settled off with too small an attitude σ, and the drift test held it
    # INVALID to the end (24 % OK). The test's onset gives the attitude and the
    # accelerometer bias their σ back, and the blobs pull the track home.
    r = sweep.run_one(406)
    assert r.reset and r.wrong_ok == 0, r
    assert r.ok_share > 0.8, r


def test_a_long_occlusion_is_reacquired_without_divergence(sweep: ModuleType) -> None:
    # 120: a mirror-symmetric trapezoid on the sinusoid, all markers hidden
    # 1.7 s; the coasted prediction was 12 cm off in depth, and one correction
    # linearised there left 16 mm of it with a σ of 1 mm: the next frames fell
    # outside the gates and the track diverged. The correction after a coast
    # beyond the coast limit is iterated.
    r = sweep.run_one(120)
    assert r.occlusions == 1 and r.divergences == 0 and r.wrong_ok == 0, r
    assert r.ok_share > 0.85, r


def test_a_slice_of_random_units_has_no_wrong_ok_pose(sweep: ModuleType) -> None:
    runs = [sweep.run_one(i) for i in range(200)]
    wrong = [(r.index, r.layout, r.pixel_noise, r.wrong_ok) for r in runs if r.wrong_ok > 0]
    assert not wrong
    # Most are tracked; the runs without a pose say why, and so do those with
    # poses but a stretch of 6 s or more without an OK one.
    assert sum(r.poses > 0 for r in runs) >= 170
    assert all(r.warnings for r in runs if r.poses == 0)
    # The layouts and cameras are exact: the tool's scale test never fails.
    assert not [r.index for r in runs if r.scale_failures > 0]
    long_not_ok = [r for r in runs if r.poses > 0 and r.longest_not_ok_s >= 6.0]
    assert long_not_ok and all(r.said for r in long_not_ok), [(r.index, r.longest_not_ok_s) for r in long_not_ok]


def test_units_with_a_real_imu_have_no_wrong_ok_pose(sweep: ModuleType, broad_dir: Path) -> None:
    # The sweep's --broad units: BROAD's real IMU as built, random layouts,
    # blob noise, reflections, read-out and occlusions; truth on the IMU's clock.
    trials = sorted(str(p) for p in broad_dir.glob("*.hdf5"))
    assert trials
    runs = [sweep.run_broad(i, trials) for i in range(8)]
    assert len({r.kind for r in runs}) >= 3  # several trials drawn
    assert not [(r.index, r.kind, r.layout, r.wrong_ok) for r in runs if r.wrong_ok > 0]
    assert all(r.poses > 0 for r in runs)
    assert all(r.said for r in runs if r.longest_not_ok_s >= 6.0)
    # Where the blobs are as precise as the rig says (0.3–0.5 px), most poses are OK.
    sharp = [r for r in runs if r.pixel_noise <= 0.5]
    assert sharp and all(r.ok_share > 0.8 for r in sharp), [(r.index, r.ok_share) for r in sharp]
