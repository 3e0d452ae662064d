"""The ``oitrack`` command line itself: -v/-q, one-line errors, exit codes,
number-list options, missing optional packages, the option listing."""
from __future__ import annotations

import subprocess
import sys
import types

import numpy as np
import pytest

from oitrack import cli
from oitrack.offline import replay

CLI = [sys.executable, "-m", "oitrack.cli"]


@pytest.fixture()
def boom(monkeypatch):
    """A command ``boom`` whose run() raises what the test puts in ``exc``."""
    mod = types.ModuleType("oitrack_test_boom")
    state: dict[str, BaseException] = {}

    def add_arguments(p):
        p.add_argument("--value", type=float, default=0.0)

    def run(args):
        raise state["exc"]

    mod.add_arguments = add_arguments
    mod.run = run
    monkeypatch.setitem(sys.modules, mod.__name__, mod)
    monkeypatch.setattr(cli, "COMMANDS", [*cli.COMMANDS, ("boom", mod.__name__, "raise")])
    return state


def test_unexpected_error_is_one_line_and_exit_1(boom, capsys):
    boom["exc"] = RuntimeError("index 7 out of range")
    assert cli.main(["boom"]) == 1
    out, err = capsys.readouterr()
    assert out == ""
    assert err.splitlines() == ["oitrack: error: RuntimeError: index 7 out of range (run with -v for the traceback)"]


def test_unexpected_error_with_v_shows_the_traceback(boom, capsys):
    boom["exc"] = RuntimeError("index 7 out of range")
    assert cli.main(["-v", "boom"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("oitrack boom: {")  # the debug line with the arguments
    assert "Traceback (most recent call last):" in err
    assert 'raise state["exc"]' in err
    assert err.rstrip().splitlines()[-1] == "oitrack: error: RuntimeError: index 7 out of range"


def test_known_error_is_one_line_and_exit_2(boom, capsys):
    boom["exc"] = OSError("run/rig.json: cannot open the rig file")
    assert cli.main(["boom"]) == 2
    assert capsys.readouterr().err == "oitrack boom: error: run/rig.json: cannot open the rig file\n"
    boom["exc"] = KeyboardInterrupt()
    assert cli.main(["boom"]) == 130


def test_q_keeps_errors_and_drops_info(boom, capsys):
    boom["exc"] = ValueError("bad value")
    assert cli.main(["-q", "boom"]) == 2
    assert capsys.readouterr().err == "oitrack boom: error: bad value\n"
    with pytest.raises(SystemExit):
        cli.main(["-q", "-v", "boom"])  # one or the other
    assert "not allowed with argument" in capsys.readouterr().err


def test_error_through_the_real_entry_point_is_one_line(tmp_path):
    # A rig file that is JSON but a list: whatever the code raises, the user
    # sees one line and a non-zero exit, and no traceback without -v.
    rig = tmp_path / "rig.json"
    rig.write_text("[1, 2, 3]")
    stream = tmp_path / "s.bin"
    stream.write_bytes(b"")
    p = subprocess.run([*CLI, "replay", "--rig", str(rig), "--input", str(stream), "--out", str(tmp_path / "o.tum")],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode != 0
    lines = p.stderr.splitlines()
    assert len(lines) == 1 and "error:" in lines[0] and lines[0].startswith("oitrack"), p.stderr
    assert "Traceback" not in p.stderr


def test_replay_summary_follows_q(rail_scenario, tmp_path, capsys):
    paths = rail_scenario.write(tmp_path / "run")
    args = ["replay", "--rig", str(paths["rig"]), "--input", str(paths["stream"]), "--out", str(tmp_path / "o.tum")]
    assert cli.main(args) == 0
    err = capsys.readouterr().err
    assert "oitrack replay: " in err and " poses (riekf); status OK " in err
    assert cli.main(["-q", *args]) == 0
    assert capsys.readouterr().err == ""


def test_replay_says_why_no_pose_is_ok_even_with_q(tmp_path, capsys):
    # Blobs of 1 px against a rig of 0.5 px: no pose is OK, and the tracker's
    # warning (Trajectory.warnings) reaches stderr once, with -q too; a clean
    # replay says nothing.
    import json

    from oitrack.sim import ScenarioConfig, simulate

    sc = simulate(ScenarioConfig(kind="rail", duration=10.0, seed=5, pixel_noise=1.0))
    paths = sc.write(tmp_path / "run")
    rig = json.loads(paths["rig"].read_text())
    rig["camera"]["pixel_noise"] = 0.5
    paths["rig"].write_text(json.dumps(rig))
    args = ["-q", "replay", "--rig", str(paths["rig"]), "--input", str(paths["stream"]), "--out", str(tmp_path / "o.tum")]
    assert cli.main(args) == 0
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith("oitrack replay: warning: no OK pose for 5 s"), err
    assert "pixel_noise = 0.50 px" in err[0]
    traj = replay(rig, paths["stream"])
    assert len(traj.warnings) == 1 and (traj.status == 0).sum() == 0
    clean = simulate(ScenarioConfig(kind="rail", duration=10.0, seed=5))
    assert replay(clean.rig, clean.stream).warnings == []


def test_join_number_lists():
    j = cli._join_number_lists
    opts = {"--accel-bias"}
    assert j(["--accel-bias", "-0.0086,0.01,0"], opts) == ["--accel-bias=-0.0086,0.01,0"]
    assert j(["--accel-bias", "-1e-3,2,3", "--x"], opts) == ["--accel-bias=-1e-3,2,3", "--x"]
    assert j(["--accel-bias", "-.5,0,0"], opts) == ["--accel-bias=-.5,0,0"]
    # Not a number: left to argparse (which says the option needs a value).
    assert j(["--accel-bias", "--out", "x"], opts) == ["--accel-bias", "--out", "x"]
    assert j(["--other", "-0.1,0,0"], opts) == ["--other", "-0.1,0,0"]
    assert j(["--accel-bias=-0.1,0,0"], opts) == ["--accel-bias=-0.1,0,0"]


@pytest.mark.parametrize("form", [["--accel-bias", "-0.0086,0.012,0"], ["--accel-bias=-0.0086,0.012,0"],
                                  ["--accel-bias", "-0.0086, 0.012, 0"]])
def test_accel_bias_natural_forms_parse(form):
    from oitrack.calibrate import _vec3

    numbers: set[str] = set()
    parser = cli.build_parser(numbers)
    assert "--accel-bias" in numbers
    args = parser.parse_args(cli._join_number_lists(
        ["calibrate", "gravity", "--rig", "r.json", "--recording", "x.bin", *form], numbers))
    assert _vec3("--accel-bias", args.accel_bias) == [-0.0086, 0.012, 0.0]


def test_gravity_takes_a_negative_accel_bias_without_equals(tmp_path, capsys):
    import json

    from oitrack.sim import ScenarioConfig, simulate

    sc = simulate(ScenarioConfig(kind="static", duration=3.0, seed=6, gravity_in_rig=False))
    (tmp_path / "rig.json").write_text(json.dumps(sc.rig))
    (tmp_path / "rest.bin").write_bytes(sc.stream)
    rc = cli.main(["calibrate", "gravity", "--rig", str(tmp_path / "rig.json"), "--recording",
                   str(tmp_path / "rest.bin"), "--accel-bias", "-0.0086,0.012,0", "--out", str(tmp_path / "g.json")])
    out = capsys.readouterr().out
    assert rc == 0
    rig = json.loads((tmp_path / "g.json").read_text())
    assert rig["calibration"]["gravity"]["accel_bias"] == [-0.0086, 0.012, 0.0]
    assert rig["calibration"]["gravity"]["accel_bias_absorbed"] is False
    assert "gravity" not in json.loads((tmp_path / "rig.json").read_text())  # --out: --rig untouched
    n = float(np.linalg.norm(rig["gravity"]))
    assert f"|G| - 9.80665 (standard gravity; local values are 9.78-9.83) = {n - 9.80665:+.4f} m/s^2" in out
    assert "absorbed" not in out
    # Without the bias: said, and recorded in the rig's calibration report.
    assert cli.main(["calibrate", "gravity", "--rig", str(tmp_path / "rig.json"), "--recording",
                     str(tmp_path / "rest.bin")]) == 0
    out = capsys.readouterr().out
    assert "no --accel-bias: the accelerometer bias is absorbed into this gravity" in out
    assert json.loads((tmp_path / "rig.json").read_text())["calibration"]["gravity"]["accel_bias_absorbed"] is True


def test_accel_bias_needs_three_numbers(capsys):
    rc = cli.main(["calibrate", "gravity", "--rig", "r.json", "--recording", "x.bin", "--accel-bias", "-0.1,0"])
    assert rc == 2
    assert capsys.readouterr().err.splitlines() == [
        "oitrack calibrate: error: --accel-bias: expected three numbers x,y,z in m/s^2, got '-0.1,0'"]


def test_calibration_help_says_rig_is_overwritten_unless_out(capsys):
    for what in ("sensor-unit", "gravity"):
        with pytest.raises(SystemExit):
            cli.main(["calibrate", what, "--help"])
        text = " ".join(capsys.readouterr().out.split())
        assert "--rig file in place, or into --out if given" in text, what
        assert "without it the --rig file is overwritten in place" in text, what


def test_list_options_marks_the_values_from_the_rig(capsys):
    from oitrack.offline import FROM_RIG, tracker_defaults

    defaults = tracker_defaults()
    assert set(FROM_RIG) <= set(defaults)
    assert cli.main(["replay", "--rig", "x", "--input", "y", "--list-options"]) == 0
    lines = dict(line.split(" = ", 1) for line in capsys.readouterr().out.splitlines() if not line.startswith("#"))
    assert set(lines) == set(defaults)
    assert lines["pixel_noise"] == "0.0  (rig) 0: the rig's camera.pixel_noise"
    assert lines["gyro_bias_walk"].startswith("0.0  (rig)")
    assert "(rig)" not in lines["history_s"]


def test_missing_extra_is_named(tmp_path):
    # matplotlib made unimportable: the report says which extra provides it.
    code = ("import sys; sys.modules['matplotlib'] = None\n"
            "from oitrack.cli import main\n"
            f"sys.exit(main(['report', {str(tmp_path / 'r')!r}, '--quick', '--no-progress']))\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert p.returncode == 2, p.stderr
    assert p.stderr == ("oitrack report: error: oitrack.analysis.figures (the report's figures) needs matplotlib, "
                        "which is not installed: pip install 'oitrack[report]'\n")
    code = ("import sys; sys.modules['matplotlib'] = None\n"
            "from oitrack.cli import main\n"
            f"sys.exit(main(['demo', '--out', {str(tmp_path / 'd')!r}]))\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "pip install 'oitrack[report]'" in p.stderr and "--no-report" in p.stderr, p.stderr
    assert not (tmp_path / "d").exists()  # failed before simulating anything
    code = ("import sys; sys.modules['h5py'] = None\n"
            "from oitrack.broad import load_trial\n"
            f"load_trial({str(tmp_path / 'x.h5')!r})\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert p.returncode == 1 and "oitrack._extras.MissingExtra: reading BROAD trials needs h5py" in p.stderr
    assert "pip install 'oitrack[broad]'" in p.stderr
