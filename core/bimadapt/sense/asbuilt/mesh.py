"""Meshes: boxes (triangulating and lofting are geometry.mesh's).

Part of :mod:`bimadapt.sense.asbuilt` (docs/architecture.md).
"""

from __future__ import annotations

import numpy as np

from ...frames import transform_points
from ...geometry.mesh import loft


def _box(T_world_box, size) -> tuple[np.ndarray, np.ndarray]:
    """A closed box of ``size`` (3,) mm centred on the frame ``T_world_box`` (4, 4)."""
    hx, hy, hz = 0.5 * np.asarray(size, dtype=np.float64)
    ring = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
    secs = np.stack([np.column_stack([ring, np.full(4, z)]) for z in (-hz, hz)])
    v, f = loft(secs)
    return transform_points(T_world_box, v), f
