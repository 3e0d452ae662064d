"""A stereo pair out of its calibration: what the tracker makes of it.

A simulated 20 s run is replayed with a rig whose stereo extrinsic is off:
stereo.R turned by a small angle (camera 1 knocked after the calibration)
about camera 1's vertical axis (its blobs move along their epipolar lines:
the tool's scale test must see it) or about the baseline (they leave them:
the NIS tests must), or stereo.T longer by a small fraction (the whole scene
scaled: the scale test again). Per case: the OK share after 8 s, the OK
poses' RMSE and worst error, the tool's scale against the rig the summary
reports, and the first warning. Writes nothing; the question it answers: is
a pose off by a miscalibrated stereo pair ever OK? With --layout-jitter MM,
the other side: the stereo pair exact, the rig's markers each off by MM per
coordinate (eight random draws, as from a drawing), with the scale test on
and off.

    python bench/bench_stereo_errors.py [--kind rail] [--noise 0.5] [--seed 3] [--layout-jitter 0.3]
"""
from __future__ import annotations

import argparse
import copy

import numpy as np


def _rotation(axis: str, deg: float) -> np.ndarray:
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    if axis == "vertical":
        return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _errors(tr, sc) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each pose's position error (mm), the poses 8 s after the first, and those of them OK."""
    from oitrack import PoseStatus

    idx = np.minimum(np.searchsorted(sc.t, tr.t - 1e-7), len(sc.t) - 1)
    err = np.linalg.norm(tr.marker_origin() - np.asarray(sc.p)[idx], axis=1) * 1e3
    late = tr.t - tr.t[0] > 8.0
    return err, late, late & (tr.status == int(PoseStatus.OK))


def _ok_rmse(tr, sc) -> tuple[float, float]:
    """The OK share after 8 s (%) and the RMSE of those OK poses (mm; NaN without any)."""
    err, late, ok = _errors(tr, sc)
    return 100.0 * ok.sum() / max(late.sum(), 1), float(np.sqrt(np.mean(err[ok] ** 2))) if ok.any() else float("nan")


def _layout_jitter(sc, sigma: float) -> int:
    from oitrack.offline import replay

    print(f"the rig's markers off by {sigma * 1e3:.2f} mm per coordinate: OK after 8 s and RMSE of the OK poses, "
          "the scale test on / off; the tool scale")
    for draw in range(8):
        rig = copy.deepcopy(sc.rig)
        m = np.array(rig["markers"])
        rig["markers"] = (m + np.random.default_rng(draw).normal(0.0, sigma, m.shape)).tolist()
        on, off = replay(rig, sc.stream), replay(rig, sc.stream, scale_test_z=0.0)
        (a, ra), (b, rb) = _ok_rmse(on, sc), _ok_rmse(off, sc)
        st = on.stats["tracker"]
        print(f"draw {draw}: OK {a:5.1f} % ({ra:4.2f} mm) / {b:5.1f} % ({rb:4.2f} mm); scale "
              f"{100 * st['tool_scale']:+.3f} ± {100 * st['tool_scale_sigma']:.3f} %")
    return 0


def main(argv: list[str] | None = None) -> int:
    from oitrack.offline import replay
    from oitrack.sim import ScenarioConfig, simulate

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kind", default="rail", choices=["rail", "handheld", "sinusoid"])
    ap.add_argument("--noise", type=float, default=0.5, help="blob noise, px (the rig says the same)")
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--layout-jitter", type=float, default=0.0, metavar="MM",
                    help="instead: the rig's markers off by this much per coordinate, mm")
    args = ap.parse_args(argv)
    sc = simulate(ScenarioConfig(kind=args.kind, duration=20.0, seed=args.seed, pixel_noise=args.noise))
    if args.layout_jitter > 0.0:
        return _layout_jitter(sc, args.layout_jitter * 1e-3)
    print(f"{args.kind}, {args.noise} px; case: OK after 8 s, RMSE / worst of the OK poses, RMSE of all "
          "after 8 s, tool scale against the rig, first warning")
    cases = [(axis, deg, f"about the {axis} {deg:4.2f}°") for axis in ("vertical", "baseline")
             for deg in (0.0, 0.02, 0.05, 0.1, 0.2, 0.5)]
    cases += [("length", f, f"baseline longer {100 * f:.1f} %") for f in (0.002, 0.005, 0.01)]
    for axis, amount, name in cases:
        rig = copy.deepcopy(sc.rig)
        if axis == "length":
            rig["stereo"]["T"] = (np.array(rig["stereo"]["T"]) * (1.0 + amount)).tolist()
        else:
            rig["stereo"]["R"] = (_rotation(axis, amount) @ np.array(rig["stereo"]["R"])).tolist()
        tr = replay(rig, sc.stream)
        st = tr.stats["tracker"]
        if len(tr) == 0:
            print(f"{name:25s}: no pose; {tr.warnings[0][:110] if tr.warnings else ''}")
            continue
        err, late, ok = _errors(tr, sc)
        share, ok_rmse = _ok_rmse(tr, sc)
        fit = f"{ok_rmse:5.2f} / {err[ok].max():5.2f} mm" if ok.any() else "       -       "
        rmse = np.sqrt(np.mean(err[late] ** 2))
        print(f"{name:25s}: OK {share:5.1f} %, {fit}, all {rmse:5.2f} mm, "
              f"scale {100 * st['tool_scale']:+.3f} ± {100 * st['tool_scale_sigma']:.3f} %; "
              f"{tr.warnings[0][:100] if tr.warnings else '(nothing said)'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
