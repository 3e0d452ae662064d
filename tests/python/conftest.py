"""Shared pytest fixtures.

* ``DATA`` / ``data_dir``: the shared data folder (``OITRACK_SHARED_DATA`` or
  ``<repo>/../shared/data``); ``data_dir`` skips the test when it is absent.
* ``broad_dir``: its ``broad/`` sub-folder (skips when absent).
* ``rail_scenario``: a small simulated rail experiment (12 s, seed 3, the
  default rig), built once per session. Treat it as read-only.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import pytest

REPO = Path(__file__).resolve().parents[2]
DATA = Path(os.environ.get("OITRACK_SHARED_DATA", str(REPO.parent / "shared" / "data"))).resolve()
BROAD_DIR = DATA / "broad"


@pytest.fixture(scope="session")
def data_dir() -> Path:
    if not DATA.is_dir():
        pytest.skip(f"the shared data folder {DATA} is absent")
    return DATA


@pytest.fixture(scope="session")
def broad_dir() -> Path:
    if not BROAD_DIR.is_dir():
        pytest.skip(f"the BROAD data folder {BROAD_DIR} is absent")
    return BROAD_DIR


@pytest.fixture(scope="session")
def rail_scenario() -> Any:
    """``oitrack.sim.Scenario`` of the paper's rail experiment, 12 s."""
    from oitrack.sim import ScenarioConfig, simulate

    return simulate(ScenarioConfig(kind="rail", duration=12.0, seed=3))
