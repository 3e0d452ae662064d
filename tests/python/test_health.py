"""The filter-health export (issue: "filter health exported"): per camera frame the
outcome, the association's counts and the batch NIS; per kept pair the innovation
and S; the full covariance per pose; the report's NIS and innovation figure; and
NEES from the full covariance.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from oitrack import FilterHealth, FrameOutcome, replay
from oitrack.analysis import experiments as ex
from oitrack.analysis import figures, metrics
from oitrack.offline import CorrectionSource
from oitrack.sim import ScenarioConfig, simulate


@pytest.fixture(scope="module")
def rail() -> Any:
    return simulate(ScenarioConfig(kind="rail", duration=20.0, seed=41))


def test_the_log_is_typed_consistent_and_off_by_default(rail: Any) -> None:
    plain = replay(rail.rig, rail.stream)
    assert plain.health is None and plain.cov.shape == (0, 15, 15)
    tr = replay(rail.rig, rail.stream, record_health=True, record_covariance=True)
    h = tr.health
    assert isinstance(h, FilterHealth)
    f, m = len(h.t), len(h.innovation_frame)
    assert f > 400 and m > 6 * 0.9 * f  # 3 markers × 2 cameras per frame, nearly always
    for name in ("source", "outcome", "blobs", "predicted", "assigned", "kept", "ambiguous", "nis_removed",
                 "blobs_rejected", "nis", "dof", "nis_threshold"):
        assert getattr(h, name).shape == (f,), name
    assert h.innovation.shape == (m, 2) and h.innovation_cov.shape == (m, 2, 2) and h.innovation_d2.shape == (m,)
    assert {int(o) for o in np.unique(h.outcome)} <= {int(o) for o in FrameOutcome}
    applied = (h.outcome == FrameOutcome.APPLIED) & (h.source == CorrectionSource.TRACKING)
    assert applied.mean() > 0.95
    np.testing.assert_array_equal(h.dof[applied], 2 * h.kept[applied])
    assert np.all(h.nis[applied] <= h.nis_threshold[applied])
    # the pairs of each frame: as many as it kept, in the order of the frames
    np.testing.assert_array_equal(np.bincount(h.innovation_frame, minlength=f)[applied], h.kept[applied])
    assert np.all(np.diff(h.innovation_frame) >= 0)
    # ν, S and the association's own distance agree
    d2 = np.einsum("ni,ni->n", h.innovation, np.linalg.solve(h.innovation_cov, h.innovation[..., None])[..., 0])
    np.testing.assert_allclose(d2, h.innovation_d2, rtol=1e-9, atol=1e-12)
    # the full covariance: its diagonal is cov_diag, symmetric positive definite
    assert tr.cov.shape == (len(tr), 15, 15)
    np.testing.assert_array_equal(np.einsum("nii->ni", tr.cov), tr.cov_diag)
    np.testing.assert_allclose(tr.cov, np.swapaxes(tr.cov, 1, 2), rtol=0, atol=1e-15)
    assert np.all(np.linalg.eigvalsh(tr.cov[:: 50]) > 0)


def test_a_consistent_filter_looks_consistent_and_an_overconfident_one_does_not(rail: Any) -> None:
    tr = replay(rail.rig, rail.stream, record_health=True)
    assert tr.health is not None
    s = metrics.health_summary(tr.health, t_min=float(tr.t[0]) + ex.WARMUP_S)
    assert 0.7 < s.nis.normalised < 1.4
    assert np.all((s.whitened_std > 0.8) & (s.whitened_std < 1.25)), s.whitened_std
    assert np.all(np.abs(s.whitened_mean) < 0.2), s.whitened_mean
    assert s.outcomes["APPLIED"] > 0.95 * s.frames
    # The filter told the blobs are 5 times more precise than they are.
    noisy = simulate(ScenarioConfig(kind="rail", duration=12.0, seed=43, pixel_noise=1.0))
    bad = replay(noisy.rig, noisy.stream, record_health=True, pixel_noise=0.2)
    assert bad.health is not None
    b = metrics.health_summary(bad.health, t_min=float(bad.t[0]) + ex.WARMUP_S)
    assert b.nis.normalised > 2.0
    # (The pairs kept are those inside the gates: their spread understates the
    # blobs' 5 times; the NIS window makes that filter re-identify often.)
    assert np.all(b.whitened_std > 1.05) and b.whitened_std.max() > s.whitened_std.max() + 0.1, b.whitened_std
    assert b.nis.inside < 0.8 < s.nis.inside
    assert b.batch_rejected > 0.05 > s.batch_rejected
    # The blobs just outside the gates: near misses, which the NIS window counts.
    assert b.near_missed > 0.5 and s.near_missed < 0.01, (b.near_missed, s.near_missed)
    assert int(np.sum(bad.health.outcome == FrameOutcome.BATCH_REJECTED)) == bad.stats.tracker.batches_rejected


def test_whitened_innovations_of_a_known_covariance() -> None:
    rng = np.random.default_rng(3)
    A = rng.normal(size=(2000, 2, 2))
    S = A @ np.swapaxes(A, 1, 2) + 0.1 * np.eye(2)
    nu = np.einsum("nij,nj->ni", np.linalg.cholesky(S), rng.normal(size=(2000, 2)))
    w = metrics.whitened_innovations(nu, S)
    assert np.all(np.abs(w.std(axis=0) - 1) < 0.06)
    S[0] = [[1.0, 2.0], [2.0, 1.0]]  # not positive definite
    assert np.isnan(metrics.whitened_innovations(nu, S)[0]).all()
    with pytest.raises(ValueError, match="do not match"):
        metrics.whitened_innovations(nu, S[:, :1, :1])


def test_nees_from_the_full_covariance_differs_from_the_diagonal_and_is_consistent(rail: Any) -> None:
    from oitrack.analysis.io import recording_from_scenario

    rec = recording_from_scenario(rail)
    full = ex.run_filter(rec, "riekf", record_covariance=True)
    diag = ex.run_filter(rec, "riekf")
    assert rec.truth is not None
    row_full = ex.evaluate_run("rail", full, rec.truth)
    row_diag = ex.evaluate_run("rail", diag, rec.truth)
    assert row_full.nees_dof == row_diag.nees_dof == 15
    assert np.isfinite(row_full.nees) and np.isfinite(row_diag.nees)
    assert row_full.nees != row_diag.nees  # the correlations count
    assert 0.3 < row_full.nees < 3.0


def test_the_health_figure_and_report_section(rail: Any, tmp_path: Path) -> None:
    from oitrack.analysis.report import _health_section

    tr = replay(rail.rig, rail.stream, record_health=True)
    png = figures.health_plot(tr.health, tmp_path / "health.png", t_min=float(tr.t[0]) + 1.0)
    assert png.stat().st_size > 20_000
    data: dict[str, Any] = {}
    lines = _health_section({"riekf": tr}, tmp_path, data)
    assert "![filter health](health_riekf.png)" in lines
    assert (tmp_path / "health_riekf.png").exists()
    assert 0.7 < data["health"]["riekf"]["mean_nis_per_dof"] < 1.4
    assert _health_section({"riekf": replay(rail.rig, rail.stream)}, tmp_path, {}) == []  # no log, no section
