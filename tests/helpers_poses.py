"""Seeded random rigid poses for tests (shared helper).

Import from a test with::

    from helpers_poses import random_pose, random_poses   # tests/conftest.py puts tests/ on sys.path
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """(3, 3) rotation drawn uniformly from SO(3) with ``rng``."""
    return Rotation.random(random_state=rng).as_matrix()


def random_pose(rng: np.random.Generator, max_translation_mm: float = 1000.0) -> np.ndarray:
    """(4, 4) rigid pose: uniform rotation, translation uniform in +-max_translation_mm per axis."""
    T = np.eye(4)
    T[:3, :3] = random_rotation(rng)
    T[:3, 3] = rng.uniform(-max_translation_mm, max_translation_mm, 3)
    return T


def random_poses(rng: np.random.Generator, n: int, max_translation_mm: float = 1000.0) -> np.ndarray:
    """(n, 4, 4) independent random rigid poses."""
    T = np.repeat(np.eye(4)[None], n, axis=0)
    T[:, :3, :3] = Rotation.random(n, random_state=rng).as_matrix()
    T[:, :3, 3] = rng.uniform(-max_translation_mm, max_translation_mm, (n, 3))
    return T
