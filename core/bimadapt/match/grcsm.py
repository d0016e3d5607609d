"""Seed-faithful Generalized Resolution Correlative Scan Matching (seed 3.5.4.2), and MRCSM.

- levels L = ceil(ln(w / t) / ln(s)) per DOF (eqs 3.4-3.5), the maximum taken for all DOF;
- a level-1 table of c = s^L cells per DOF (eq 3.6), scale q = w / c (eq 3.7; w the full window),
  margins in multiples of s^(L-1); the model rasterised and blurred with a radial Gaussian of the
  sensor's sigma; level v max-pools s^(v-1) x s^(v-1) blocks (``lookup.build_seed_pyramid``);
- a best-first search over a score list keyed by (pose, level): the immediate window of level v is
  i = q c / s^(L - v) (eq 3.8), split into s intervals whose centres are the test points; the s^f
  combinations (f = 3 DOF; the text's "f^s" means s^f) of a popped entry are scored on the next finer
  table and added to the list; the search stops when the best entry is at level 1, and it may jump
  between levels in both directions. The same pose may be on the list at several levels.

The level-1 test poses are the centres of the c^3 level-1 cells, so ``grcsm_brute`` (every one of
them, scored on the level-1 table) is the exhaustive reference GRCSM approximates: it is not
admissible (a max-pooled block is aligned to the table, not to the region a test pose covers, and
rotation is not bounded), and ``agreement_rate`` measures how often it finds the same optimum.

MRCSM (``max_levels=2``): the same search restricted to two levels, with an equal number of tests
per level, s' = ceil(sqrt(s^L)), so that its finest cell matches GRCSM's (seed 3.6.1.1).

The search transforms the data into the model: u = R(phi) (d - c) + c + tau (``types``); the result
is the pose mapping the MODEL onto the DATA.
"""

from __future__ import annotations

import heapq
import itertools
import math

import numpy as np

from .lookup import SeedPyramid, build_seed_pyramid
from .options import GrcsmOptions
from .types import IDENTITY, FitResult, Pose2D, check_points, correction_to_pose, no_fit


def effective_settings(opts: GrcsmOptions) -> tuple[int, int | None]:
    """(tests per level, level cap) as searched: MRCSM raises s to keep GRCSM's finest cell."""
    if opts.max_levels is None:
        return opts.tests_per_level, None
    from .lookup import grcsm_levels

    w = opts.window
    L = max(grcsm_levels(w.x_mm, opts.tol_x_mm, opts.tests_per_level),
            grcsm_levels(w.z_mm, opts.tol_z_mm, opts.tests_per_level),
            grcsm_levels(w.theta_deg, opts.tol_theta_deg, opts.tests_per_level))
    if L <= opts.max_levels:
        return opts.tests_per_level, None
    c = opts.tests_per_level ** L
    s2 = int(math.ceil(c ** (1.0 / opts.max_levels) - 1e-9))
    return s2, opts.max_levels


def build_grcsm_tables(lines, opts: GrcsmOptions, pivot=None) -> SeedPyramid:
    """The seed's tables of one model (list of (k, 2) polylines, mm) for ``opts``."""
    s, cap = effective_settings(opts)
    return build_seed_pyramid(lines, opts.window, (opts.tol_x_mm, opts.tol_z_mm, opts.tol_theta_deg), s,
                              opts.sigma_mm, max_levels=cap, pivot=pivot)


def _score_poses(pyr: SeedPyramid, d: np.ndarray, v: int, poses: np.ndarray) -> np.ndarray:
    """Scores (k,) of poses (k, 3) [tau_x mm, tau_z mm, phi deg] on the level-v table; d (n, 2) mm."""
    tab = pyr.tables[v - 1]
    cell = pyr.grid.cell * pyr.s ** (v - 1)
    o = pyr.grid.origin
    c = pyr.pivot
    ph = np.radians(poses[:, 2])
    cs, sn = np.cos(ph)[:, None], np.sin(ph)[:, None]
    dx = (d[:, 0] - c[0])[None, :]
    dz = (d[:, 1] - c[1])[None, :]
    ux = cs * dx - sn * dz + c[0] + poses[:, 0:1]
    uz = sn * dx + cs * dz + c[1] + poses[:, 1:2]
    ix = np.floor((ux - o[0]) / cell[0]).astype(np.int64)
    iz = np.floor((uz - o[1]) / cell[1]).astype(np.int64)
    ok = (ix >= 0) & (ix < tab.shape[0]) & (iz >= 0) & (iz < tab.shape[1])
    vals = tab[np.where(ok, ix, 0), np.where(ok, iz, 0)]
    return np.where(ok, vals, 0.0).sum(axis=1, dtype=np.float64)


def grcsm_match(pyr: SeedPyramid, points, opts: GrcsmOptions = GrcsmOptions(), initial: Pose2D = IDENTITY) -> FitResult:
    """Seed-faithful GRCSM (or MRCSM when the pyramid has two levels).

    pyr : the model's tables from ``build_grcsm_tables(lines, opts)``. points : (n, 2) float, mm,
    sensor plane. initial : believed pose of the model (identity = design); the window is around it.
    Returns a FitResult (pose: model onto data; score: the summed level-1 table values; levels = L;
    evaluations = poses scored; no covariance: the seed gives none).
    """
    pts = check_points(points)
    method = "mrcsm" if pyr.L == 2 and opts.max_levels == 2 else "grcsm"
    if len(pts) == 0:
        return no_fit(method, 0, "empty profile", initial)
    d = initial.inverse().apply(pts)
    s, L = pyr.s, pyr.L
    q = np.array([pyr.grid.cell[0], pyr.grid.cell[1], pyr.q_theta_deg])
    w = np.array([opts.window.x_mm, opts.window.z_mm, opts.window.theta_deg])
    ks = np.arange(s)
    heap: list = []
    counter = itertools.count()
    evaluations = 0

    def push_children(centre, v_new, window_v):
        nonlocal evaluations
        offs = (ks - (s - 1) / 2.0) * (window_v[:, None] / s)  # (3, s): interval centres
        grid = np.stack(np.meshgrid(offs[0], offs[1], offs[2], indexing="ij"), axis=-1).reshape(-1, 3)
        poses = centre[None, :] + grid
        sc = _score_poses(pyr, d, v_new, poses)
        evaluations += len(poses)
        for p, val in zip(poses, sc):
            heapq.heappush(heap, (-float(val), next(counter), v_new, p))

    # level L: the immediate window is the whole window (eq 3.8 with v = L): i = q c = 2 w
    push_children(np.zeros(3), L, 2.0 * w)
    while heap:
        neg, _, v, p = heapq.heappop(heap)
        if v == 1:
            pose = initial.compose(correction_to_pose(float(p[2]), p[:2], pyr.pivot))
            return FitResult(pose=pose, score=-neg, levels=L, evaluations=evaluations, method=method,
                             n_points=len(d))
        if evaluations > opts.max_entries:
            return no_fit(method, len(d), f"search exceeded {opts.max_entries} scored poses", initial, evaluations)
        # explore at level v - 1: immediate window i = q c / s^(L - (v - 1)) = q s^(v - 1)
        push_children(p, v - 1, q * float(s) ** (v - 1))
    return no_fit(method, len(d), "empty score list", initial, evaluations)


def grcsm_brute(pyr: SeedPyramid, points, opts: GrcsmOptions = GrcsmOptions(), initial: Pose2D = IDENTITY,
                max_poses: int = 50_000_000) -> FitResult:
    """Exhaustive reference: every level-1 test pose (the c^3 cell centres), scored on the level-1 table."""
    pts = check_points(points)
    if len(pts) == 0:
        return no_fit("grcsm-brute", 0, "empty profile", initial)
    d = initial.inverse().apply(pts)
    c = pyr.c
    if c ** 3 > max_poses:
        raise ValueError(f"opts: {c}^3 poses exceed max_poses={max_poses}; use a smaller problem")
    w = np.array([opts.window.x_mm, opts.window.z_mm, opts.window.theta_deg])
    q = np.array([pyr.grid.cell[0], pyr.grid.cell[1], pyr.q_theta_deg])
    centres = [-w[k] + (np.arange(c) + 0.5) * q[k] for k in range(3)]
    best, best_pose = -1.0, None
    txz = np.stack(np.meshgrid(centres[0], centres[1], indexing="ij"), axis=-1).reshape(-1, 2)
    for phi in centres[2]:
        poses = np.column_stack([txz, np.full(len(txz), phi)])
        sc = _score_poses(pyr, d, 1, poses)
        k = int(np.argmax(sc))
        if sc[k] > best:
            best, best_pose = float(sc[k]), poses[k]
    pose = initial.compose(correction_to_pose(float(best_pose[2]), best_pose[:2], pyr.pivot))
    return FitResult(pose=pose, score=best, levels=1, evaluations=c ** 3, method="grcsm-brute", n_points=len(d))


def agreement_rate(cases, opts: GrcsmOptions) -> tuple[float, list]:
    """Fraction of (lines, points) cases where GRCSM finds the exhaustive optimum of its own level-1
    grid (the same score), and the per-case (grcsm score, brute score)."""
    rows = []
    for lines, pts in cases:
        pyr = build_grcsm_tables(lines, opts)
        a = grcsm_match(pyr, pts, opts)
        b = grcsm_brute(pyr, pts, opts)
        rows.append((a.score, b.score))
    agree = [abs(a - b) <= 1e-9 * max(1.0, abs(b)) for a, b in rows]
    return float(np.mean(agree)) if rows else float("nan"), rows
