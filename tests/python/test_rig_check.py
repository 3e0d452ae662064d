"""``oitrack rig check``: the tool-design report of a rig file's markers."""
from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from oitrack import cli, rig_check

EXAMPLE = {
    "format": "oitrack-rig/1",
    "cameras": [
        {"name": "right", "width": 1024, "height": 768,
         "K": [[1334.0, 0.0, 511.5], [0.0, 1334.0, 383.5], [0.0, 0.0, 1.0]], "dist": [0.0, 0.0, 0.0, 0.0, 0.0]},
        {"name": "left", "width": 1024, "height": 768,
         "K": [[1334.0, 0.0, 511.5], [0.0, 1334.0, 383.5], [0.0, 0.0, 1.0]], "dist": [0.0, 0.0, 0.0, 0.0, 0.0]},
    ],
    "stereo": {"R": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "T": [0.25, 0.0, 0.0]},
    "markers": [[0.06, 0.0, 0.02], [-0.03, 0.05, 0.02], [-0.03, -0.05, 0.02]],
    "imu": {"rate_hz": 250.0, "gyro_scale": 0.0012786, "accel_scale": 0.024732,
            "gyro_noise": 8.7e-4, "accel_noise": 0.018, "gyro_bias_walk": 1e-4, "accel_bias_walk": 1e-3},
    "camera": {"rate_hz": 25.0, "pixel_noise": 0.5},
    "gravity": [0.0, 9.81, 0.0],
}


def write_rig(tmp_path: Path, markers: list[list[float]]) -> Path:
    rig = dict(EXAMPLE, markers=markers)
    p = tmp_path / "rig.json"
    p.write_text(json.dumps(rig))
    return p


def equilateral() -> list[list[float]]:
    return [[0.06 * math.cos(2 * math.pi * k / 3), 0.06 * math.sin(2 * math.pi * k / 3), 0.02] for k in range(3)]


def test_equilateral_triangle_is_three_fold(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rig = write_rig(tmp_path, equilateral())
    r = rig_check.check(rig, 1.5)
    assert r["symmetry_order"] == 3 and r["ambiguous"]
    assert sum(1 for lab in r["labelings"] if lab["symmetry"] and not lab["faces_away"]) == 2
    assert cli.main(["rig", "check", str(rig), "--distance", "1.5"]) == 1
    out = capsys.readouterr().out
    assert "3-fold symmetric" in out
    assert "symmetry: 3-fold" in out


def test_example_triangle_names_the_close_labelings(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rig = write_rig(tmp_path, EXAMPLE["markers"])
    r = rig_check.check(rig, 0.8)
    assert r["near_symmetric"] and not r["ambiguous"]
    close = {tuple(lab["perm"]) for lab in r["labelings"] if not lab["faces_away"]}
    assert close == {(1, 2, 0), (2, 0, 1)}
    assert cli.main(["rig", "check", str(rig), "--distance", "0.8"]) == 0  # warnings only
    out = capsys.readouterr().out
    assert "near-symmetric: the relabeling 0→1, 1→2, 2→0" in out
    # Further away the same relabelings are below the noise: ambiguous, exit 1.
    assert cli.main(["rig", "check", str(rig), "--distance", "1.5"]) == 1
    out = capsys.readouterr().out
    assert "ambiguous (below the noise)" in out and "ambiguous: the relabeling 0→1, 1→2, 2→0" in out
    # Parallel cameras: no crossing axes, so the default distance is 1.5 m.
    assert rig_check.check(rig)["distance_m"] == pytest.approx(1.5)


def test_scalene_triangle_is_fine(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rig = write_rig(tmp_path, [[0.08, 0.0, 0.02], [-0.03, 0.05, 0.02], [-0.05, -0.06, 0.02]])
    assert cli.main(["rig", "check", str(rig), "--distance", "1.0"]) == 0
    out = capsys.readouterr().out
    assert "no warnings" in out and "warning:" not in out
    assert "|m0m1| = 120.8 mm" in out


def test_collinear_markers_warn(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rig = write_rig(tmp_path, [[0.0, 0.0, 0.02], [0.05, 0.0, 0.02], [0.12, 0.001, 0.02]])
    assert cli.main(["rig", "check", str(rig)]) == 1
    assert "collinear" in capsys.readouterr().out


def test_bad_input_is_an_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rig = write_rig(tmp_path, EXAMPLE["markers"])
    assert cli.main(["rig", "check", str(rig), "--distance", "-1"]) == 2
    assert "--distance" in capsys.readouterr().err
    assert cli.main(["rig", "check", str(tmp_path / "missing.json")]) == 2
