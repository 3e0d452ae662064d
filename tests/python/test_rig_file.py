"""Hostile rig files through the Python layer (issue 14 item 4): the C++ reader
behind `_core.rig_validate` refuses them with a ValueError whose one-line,
decodable message names the file and the key; `imu.gyro_range` /
`imu.accel_range` survive normalisation."""
from __future__ import annotations

import copy
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from oitrack import _core

RIG = {
    "format": "oitrack-rig/1",
    "cameras": [
        {"name": n, "width": 1024, "height": 768,
         "K": [[1334.0, 0.0, 511.5], [0.0, 1334.0, 383.5], [0.0, 0.0, 1.0]], "dist": [0.0] * 5}
        for n in ("right", "left")
    ],
    "stereo": {"R": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "T": [0.25, 0.0, 0.0]},
    "markers": [[0.06, 0.0, 0.02], [-0.03, 0.05, 0.02], [-0.03, -0.05, 0.02]],
    "imu": {"rate_hz": 250.0, "gyro_scale": 0.0012786, "accel_scale": 0.024732, "gyro_noise": 8.7e-4,
            "accel_noise": 0.018, "gyro_bias_walk": 1e-4, "accel_bias_walk": 1e-3},
    "camera": {"rate_hz": 25.0, "pixel_noise": 0.5},
    "gravity": [0.0, 9.81, 0.0],
}


def refused(text: str | bytes) -> str:
    with pytest.raises(ValueError) as e:
        _core.rig_validate(text, "bad.json")
    msg = str(e.value)
    assert msg.startswith("bad.json") and "\n" not in msg, msg
    return msg


def test_a_million_deep_nesting_is_refused_not_a_crash() -> None:
    text = json.dumps(RIG)[:-1] + ', "extra": ' + "[" * 1_000_000 + "]" * 1_000_000 + "}"
    msg = refused(text)
    assert "nested deeper than 64" in msg and "'extra" in msg


def test_out_of_range_numbers_name_the_key_value_and_range() -> None:
    msg = refused(json.dumps(RIG).replace('"rate_hz": 250.0', '"rate_hz": 1e400'))
    assert "'imu.rate_hz'" in msg and "1e400" in msg and "bad.json:1:" in msg
    for key, value, fragment in [("rate_hz", 1e8, "[1, 10000] Hz"), ("gyro_noise", 0.0, "zero: must be positive")]:
        rig = copy.deepcopy(RIG)
        rig["imu"][key] = value
        msg = refused(json.dumps(rig))
        assert f"'imu.{key}'" in msg and fragment in msg, msg
    rig = copy.deepcopy(RIG)
    rig["cameras"][0]["width"] = 2**32
    assert "4294967296 is outside the plausible range [1, 65536] px" in refused(json.dumps(rig))


def test_undecodable_bytes_still_give_a_decodable_message() -> None:
    raw = json.dumps(RIG).encode()[:-1] + b', "\xff\xfe": 1e999}'
    msg = refused(raw)
    assert "beyond the range of a double" in msg


def test_count_ranges_survive_normalisation() -> None:
    rig = copy.deepcopy(RIG)
    rig["imu"]["gyro_range"] = 8191
    rig["imu"]["accel_range"] = 8191
    out = json.loads(_core.rig_validate(json.dumps(rig)))
    assert out["imu"]["gyro_range"] == 8191 and out["imu"]["accel_range"] == 8191
    assert "gyro_range" not in json.loads(_core.rig_validate(json.dumps(RIG)))["imu"]
    rig["imu"]["accel_range"] = 40000
    assert "'imu.accel_range'" in refused(json.dumps(rig))


def test_oitrack_rt_names_a_hostile_rig_path_in_one_line(tmp_path) -> None:
    venv_rt = Path(sys.prefix) / "bin" / "oitrack-rt"
    rt = os.environ.get("OITRACK_RT") or (str(venv_rt) if venv_rt.exists() else shutil.which("oitrack-rt"))
    if rt is None:
        pytest.skip("oitrack-rt is not built (set OITRACK_RT)")
    stream = tmp_path / "stream.bin"
    stream.write_bytes(b"")
    deep = tmp_path / "deep.json"
    deep.write_text(json.dumps(RIG)[:-1] + ', "x": ' + "[" * 1_000_000 + "}")
    for rig, needle in [(tmp_path, "is a directory"), (deep, "nested deeper than 64")]:
        r = subprocess.run([rt, "--rig", str(rig), "--input", str(stream)], capture_output=True, text=True, timeout=60)
        assert r.returncode == 2 and r.stdout == "", r.stderr
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and str(rig) in lines[0] and needle in lines[0], r.stderr
