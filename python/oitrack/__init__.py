"""oitrack: optical-inertial tracking with the right-invariant EKF of
Claasen, Martin & Picard (2011), a C++/Eigen engine with a thin Python layer.

Quaternions are Hamilton, **scalar last** (x, y, z, w) everywhere in Python,
as in TUM files and ``scipy.spatial.transform.Rotation``.

- :func:`replay` runs a recording through an estimator (one call into C++;
  :mod:`oitrack.offline` holds it with :class:`Trajectory` and
  :class:`TrackerOptions`);
- :mod:`oitrack.sim` simulates streams, rigs and ground truth;
- :mod:`oitrack.broad` turns BROAD trials into streams;
- :mod:`oitrack.analysis` holds the metrics, the paper's rail evaluation,
  figures, experiments and the report.
"""
from __future__ import annotations

from oitrack._core import __version__
from oitrack.offline import (
    EstimatorKind,
    FilterHealth,
    FrameOutcome,
    PoseStatus,
    ReplayStats,
    StatusReason,
    TrackerOptions,
    TrackerStats,
    Trajectory,
    replay,
)

# oitrack._core (the C++ module) is private: the modules of this package wrap it.
__all__ = [
    "__version__",
    "EstimatorKind",
    "FilterHealth",
    "FrameOutcome",
    "PoseStatus",
    "ReplayStats",
    "StatusReason",
    "TrackerOptions",
    "TrackerStats",
    "Trajectory",
    "replay",
]
