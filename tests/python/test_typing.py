"""The typed boundary: the committed stub of oitrack._core matches the built
module (pybind11-stubgen), and mypy is clean on python/oitrack against it."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def _have(module: str) -> bool:
    import importlib.util

    return importlib.util.find_spec(module) is not None


@pytest.mark.skipif(not _have("pybind11_stubgen"), reason="pybind11-stubgen is not installed (make setup installs it)")
def test_the_committed_stub_is_up_to_date() -> None:
    r = subprocess.run([sys.executable, str(REPO / "scripts" / "make_stub.py"), "--check"], capture_output=True,
                       text=True, cwd=REPO, timeout=300)
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-2000:]


@pytest.mark.skipif(not _have("mypy"), reason="mypy is not installed (make setup installs it)")
def test_mypy_is_clean_on_the_package(tmp_path: Path) -> None:
    r = subprocess.run([sys.executable, "-m", "mypy", "--cache-dir", str(tmp_path / "cache"), "--no-incremental"],
                       capture_output=True, text=True, cwd=REPO, timeout=600)
    assert r.returncode == 0, r.stdout[-6000:] + r.stderr[-2000:]


def test_the_core_module_is_private() -> None:
    import oitrack

    assert "_core" not in oitrack.__all__
    assert (REPO / "python" / "oitrack" / "py.typed").exists()
