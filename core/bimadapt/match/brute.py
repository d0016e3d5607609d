"""Exhaustive reference search, numpy only: every rotation and every cell translation of ``bnb``'s
discretisation, scored with the same uint16 table. Slow by design; the tests compare fast paths
against it (the same optimum, not "close enough").
"""

from __future__ import annotations

import math

import numpy as np

from .bnb import base_indices, search_grid
from .lookup import SCORE_MAX, PrecomputedTable
from .options import BnbOptions
from .types import IDENTITY, FitResult, Pose2D, SearchWindow, check_points, correction_to_pose, no_fit


def brute_scores(table: PrecomputedTable, points, window: SearchWindow, angle_step_deg=None):
    """All scores: returns (scores (nrot, 2A+1, 2B+1) int64, angles (nrot,) deg, A, B).

    points : (n, 2) float, mm, already in the believed model's frame.
    """
    pts = check_points(points)
    angles, A, B, _ = search_grid(table, pts, window, angle_step_deg)
    T = table.values
    nx, nz = T.shape
    a = np.arange(-A, A + 1)
    b = np.arange(-B, B + 1)
    out = np.zeros((len(angles), len(a), len(b)), dtype=np.int64)
    ar = np.radians(angles)
    for j, (c, s) in enumerate(zip(np.cos(ar), np.sin(ar))):
        ix, iz = base_indices(pts, table.pivot, c, s, table.grid.origin, table.cell_mm)
        IX = ix[None, :] + a[:, None]  # (na, n)
        IZ = iz[None, :] + b[:, None]  # (nb, n)
        okx = (IX >= 0) & (IX < nx)
        okz = (IZ >= 0) & (IZ < nz)
        vals = T[np.clip(IX, 0, nx - 1)[:, None, :], np.clip(IZ, 0, nz - 1)[None, :, :]].astype(np.int64)
        vals *= okx[:, None, :] & okz[None, :, :]
        out[j] = vals.sum(axis=2)
    return out, angles, A, B


def brute_match(table: PrecomputedTable, points, window: SearchWindow | None = None,
                options: BnbOptions = BnbOptions(), initial: Pose2D = IDENTITY) -> FitResult:
    """The exhaustive optimum (first in (rotation, a, b) order on ties); same contract as ``bnb_match``."""
    pts = check_points(points)
    window = options.window if window is None else window
    if len(pts) == 0:
        return no_fit("brute", 0, "empty profile", initial)
    d = initial.inverse().apply(pts)
    scores, angles, A, B = brute_scores(table, d, window, options.angle_step_deg)
    flat = int(np.argmax(scores))
    j, ia, ib = np.unravel_index(flat, scores.shape)
    best = int(scores[j, ia, ib])
    if best < math.ceil(options.min_score_fraction * len(d) * SCORE_MAX):
        return no_fit("brute", len(d), f"no pose scores {options.min_score_fraction:.0%} of the points", initial,
                      scores.size)
    h = table.cell_mm
    pose = initial.compose(correction_to_pose(float(angles[j]), ((ia - A) * h, (ib - B) * h), table.pivot))
    return FitResult(pose=pose, score=best / SCORE_MAX, evaluations=int(scores.size), method="brute",
                     n_points=len(d))
