"""The one tolerance object for geometric epsilons. No magic numbers elsewhere."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Tolerance:
    """Geometric epsilons, in mm and degrees unless named otherwise."""

    length_mm: float = 1e-6
    """Two points closer than this are the same point."""
    merge_mm: float = 1e-4
    """Section segment ends closer than this are chained into one polyline."""
    angle_deg: float = 1e-6
    """Two directions closer than this are parallel."""
    rigid: float = 1e-6
    """Largest |R^T R - I| entry and |det R - 1| of a pose accepted as rigid."""
    ray_mm: float = 1e-3
    """A ray hit closer than this to a target point sees that point."""
    section_uniform_mm: float = 1e-3
    """Sections that differ by less than this along a joint count as uniform."""


TOL = Tolerance()
