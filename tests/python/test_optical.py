"""The optical pipeline's Python bindings: DLT triangulation and Umeyama's fit,
on the same published cases as the C++ tests."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from oitrack import _core


def test_triangulation_of_opencvs_simple_case() -> None:
    P1 = np.array([[250.0, 0, 200, 0], [0, 250, 150, 0], [0, 0, 1, 0]])
    P2 = P1.copy()
    P2[0, 3] = -250.0
    X = _core.triangulate_dlt([P1, P2], [np.array([200.0, 0.0]), np.array([170.0, 1.0])])
    np.testing.assert_allclose(X, [0.0, -5.0, 25.0 / 3.0], atol=0.1)


def test_triangulation_needs_two_views() -> None:
    P = np.eye(3, 4)
    with pytest.raises(ValueError, match="at least two"):
        _core.triangulate_dlt([P], [np.zeros(2)])


def test_umeyamas_own_example() -> None:
    x = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 2.0]])
    y = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, 2.0]])
    r = _core.umeyama(x, y, True)
    assert r["c"] == pytest.approx(0.7211103, abs=1e-6)
    np.testing.assert_allclose(r["R"], [[0.83205, 0.55470], [-0.55470, 0.83205]], atol=1e-5)
    np.testing.assert_allclose(r["t"], [-0.8, 0.4], atol=1e-6)
    assert r["eps2"] == pytest.approx(0.53333, abs=1e-5)


def test_umeyama_recovers_a_rigid_transform() -> None:
    rng = np.random.default_rng(3)
    src = rng.normal(size=(3, 6))
    R = Rotation.from_rotvec([0.3, -1.1, 0.4]).as_matrix()
    t = np.array([0.1, -0.2, 1.5])
    r = _core.umeyama(src, R @ src + t[:, None], False)
    np.testing.assert_allclose(r["R"], R, atol=1e-12)
    np.testing.assert_allclose(r["t"], t, atol=1e-12)
    assert r["c"] == 1.0


def test_umeyama_refuses_collinear_points() -> None:
    src = np.array([[0.0, 1.0, 2.0], [0.0, 1.0, 2.0], [0.0, 1.0, 2.0]])
    with pytest.raises(ValueError, match="collinear"):
        _core.umeyama(src, src, True)
