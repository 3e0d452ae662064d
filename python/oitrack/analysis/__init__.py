"""Analysis of oitrack runs: metrics, the paper's rail evaluation, experiments, report.

Modules (import the heavy ones — figures, experiments, report — explicitly):

- :mod:`~oitrack.analysis.io`: recordings, TUM trajectories, ground truth,
  BROAD trials; scipy ``Rotation`` conversion (quaternions scalar last);
- :mod:`~oitrack.analysis.metrics`: RMSE after slerp association, delay by
  cross-correlation, NEES/NIS, bias summaries;
- :mod:`~oitrack.analysis.rail`: the paper's rail evaluation (§IV);
- :mod:`~oitrack.analysis.figures`: the paper's Fig. 2 and 3, bandwidth and
  occlusion plots (matplotlib, Agg, PNG);
- :mod:`~oitrack.analysis.experiments`: bandwidth, occlusion, comparison of
  estimators, noise tuning;
- :mod:`~oitrack.analysis.report`: runs the experiments, writes ``report.md``.
"""
from __future__ import annotations

from oitrack.analysis.io import (
    Poses,
    Recording,
    Truth,
    from_scipy_rotation,
    load_recording,
    load_truth,
    read_tum,
    to_scipy_rotation,
    write_tum,
)
from oitrack.analysis.metrics import (
    associate,
    bias_summary,
    consistency,
    delay,
    nees,
    nis,
    orientation_rmse,
    pose_rmse,
    position_rmse,
)
from oitrack.analysis.rail import RailLine, evaluate_rail, fit_line

__all__ = [
    "Poses",
    "Recording",
    "Truth",
    "from_scipy_rotation",
    "load_recording",
    "load_truth",
    "read_tum",
    "to_scipy_rotation",
    "write_tum",
    "associate",
    "bias_summary",
    "consistency",
    "delay",
    "nees",
    "nis",
    "orientation_rmse",
    "pose_rmse",
    "position_rmse",
    "RailLine",
    "evaluate_rail",
    "fit_line",
]
