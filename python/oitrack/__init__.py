"""oitrack: optical-inertial tracking with the right-invariant EKF of
Claasen, Martin & Picard (2011), a C++/Eigen engine with a thin Python layer.

Quaternions are Hamilton, **scalar last** (x, y, z, w) everywhere in Python,
as in TUM files and ``scipy.spatial.transform.Rotation``.
"""
from __future__ import annotations

from oitrack import _core
from oitrack._core import __version__

__all__ = ["__version__", "_core"]
