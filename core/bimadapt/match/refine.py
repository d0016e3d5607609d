"""Sub-cell refinement: Gauss-Newton (lightly damped, Levenberg-Marquardt style) on point-to-model
distances, with an honest covariance from the Hessian.

The global search (``bnb``, ``grcsm``) is exact only to its cell. Starting from its pose, each
iteration pairs every data point with the closest point of the posed model's edges that the beam
does not meet at grazing incidence (the profiler returns nothing from those), drops points beyond a
gate that shrinks from ``gate_mm`` towards ``gate_sigmas`` * sigma, and solves the normal equations
for a small rotation about the model's centre and a translation.

Edge bracketing (``silhouettes``): the lateral position of a flat face rests on where its returns
stop; the bracket terms at the ends of its runs of returns, and when a nearer hit occludes an end,
are the kernels of ``brackets``.

Covariance: inv(H_points / s^2 + H_brackets + prior), s^2 = max(sigma^2, RSS / (n - 3)), over the
local (dx, dz, dtheta) and mapped to the pose's (x mm, z mm, theta deg). The whole loop is one
compiled kernel; ``use_numba=False`` runs the same code as Python (the reference path).
"""

from __future__ import annotations

import math

import numpy as np

from ..tolerance import TOL
from ._jit import njit
from .brackets import (N_SIGHT, SIGHT_CAMERA_MARGIN, SIGHT_CAMERA_ON, SIGHT_CAMERA_X, SIGHT_CAMERA_Z, SIGHT_FOV,
                       bracket_terms, coinciding_ends)
from .options import RefineOptions
from .types import FitResult, Pose2D, check_points, model_segments, no_fit

DEGENERATE = "pose not determined by the points (degenerate geometry)"
"""The message of a fit whose points leave a direction of the pose undetermined (a flat face only)."""

# The refinement kernel's parameter vector fp (N_PARAMS,), one named slot each: per call (model
# centre, start pose, beam step, model radius; refine_arrays) and per options (static_params).
FP_CM_X, FP_CM_Z = 0, 1  # the model's box centre (mm), the rotation centre
FP_X0, FP_Z0, FP_TH0 = 2, 3, 4  # the start pose (mm, mm, rad)
FP_SIGMA2 = 5  # sensor sigma^2 (mm^2)
FP_GATE0, FP_GATE_SHRINK, FP_GATE_FLOOR = 6, 7, 8  # the inlier gate: start (mm), factor, floor (mm)
FP_MAX_ITERATIONS, FP_STEP_TOL = 9, 10  # iteration cap; convergence step (mm, deg)
FP_COS_MAX_INCIDENCE = 11  # cos of the grazing limit (0: none)
FP_BRACKETS = 12  # 1: edge brackets on (RefineOptions.silhouettes)
FP_BEAM_STEP = 13  # the profile's bearing step (rad)
FP_HOLE_STEPS, FP_OCCLUSION_MM = 14, 15  # a run breaks past this many steps; occluder margin (mm)
FP_LAMBDA = 16  # damping
FP_MIN_INLIERS = 17
FP_RV_MAX = 18  # the model's radius about its centre (mm): scales a rotation step
FP_FLOOR_SD = 19  # a bracket's smallest sigma (mm)
FP_FOCUS_RADIUS = 20  # brackets act on face ends within this of the focus points (mm)
FP_EDGE_BEHIND_SIGMAS = 21  # a last return this many sigmas behind its face widens its bracket
FP_SIGHT = 22  # the profiler's field of view and camera image (brackets.SIGHT_*), N_SIGHT slots
FP_GATE_JUMP = FP_SIGHT + N_SIGHT  # a step below this fraction of the gate: the gate drops to its floor
N_PARAMS = FP_GATE_JUMP + 1


@njit
def _project(px, pz, segs, j):
    """Point (px, pz)'s closest point on segment j (mm, sensor plane): (d2 its squared distance,
    qx, qz, u the unclamped parameter along the segment, vx, vz the segment's vector, L2 its
    squared length). The one projection that the scan, the upper bound and the index share."""
    ax = segs[j, 0]
    az = segs[j, 1]
    vx = segs[j, 2] - ax
    vz = segs[j, 3] - az
    L2 = vx * vx + vz * vz
    u_raw = ((px - ax) * vx + (pz - az) * vz) / L2
    u = u_raw
    if u < 0.0:
        u = 0.0
    elif u > 1.0:
        u = 1.0
    qx = ax + u * vx
    qz = az + u * vz
    d2 = (px - qx) ** 2 + (pz - qz) ** 2
    return d2, qx, qz, u_raw, vx, vz, L2


@njit
def _grazing(qx, qz, vx, vz, L2, cos_max_inc):
    """Whether the beam to (qx, qz) meets the segment (vx, vz) at grazing incidence (|cos| below
    cos_max_inc; 0: no limit), where the sensor returns nothing from it."""
    if cos_max_inc > 0.0:
        qn = math.sqrt((qx * qx + qz * qz) * L2)
        if qn > 0.0 and abs(-vz * qx + vx * qz) < cos_max_inc * qn:
            return True
    return False


@njit
def _pair(px, pz, segs, j, cos_max_inc):
    """(squared distance of point (px, pz) to segment j, whether the beam meets j there at less than
    grazing incidence): the same arithmetic as ``_normal_equations``."""
    d2, qx, qz, _, vx, vz, L2 = _project(px, pz, segs, j)
    return d2, not _grazing(qx, qz, vx, vz, L2, cos_max_inc)


@njit
def _nearer(px_, pz_, segs, j, cos_max_inc, best, bj):
    """Segment j's pairing with point (px_, pz_) when it beats (best, bj), the lexicographic
    (squared distance, index) minimum so far, and the beam meets it at less than grazing
    incidence: (True, d2, qx, qz, u unclamped), else (False, ...). The same arithmetic as the scan."""
    d2, qx, qz, u_raw, vx, vz, L2 = _project(px_, pz_, segs, j)
    if d2 > best or (d2 == best and j >= bj):
        return False, d2, qx, qz, u_raw
    if _grazing(qx, qz, vx, vz, L2, cos_max_inc):
        return False, d2, qx, qz, u_raw
    return True, d2, qx, qz, u_raw


@njit
def _normal_equations(px, pz, segs, cx, cz, gate, cos_max_inc, beyond_free, beyond_max, ioff, iids, ifp,
                      pc, ps, ptx, ptz):
    """Point-to-segment normal equations. segs (m, 4) posed; returns H (3, 3), g (3,), rss, n_in, labels.

    J_i = -[n_x, n_z, n . perp(q_i - c)] with q_i the closest point of the segments the beam meets
    at less than grazing incidence (|cos| >= cos_max_inc; the sensor returns nothing from the others),
    n the unit normal towards the data point, r_i = |d_i - q_i|; points with r_i > gate get label -1.
    beyond_free : a point past the end of a face (its closest point is the face's end, it lies farther
    along the face than beside it, within the gate beside it and within ``beyond_max`` along it)
    gets label -3 and stays out of H and g: it is a return of the object where the model has no
    face, which the edge brackets use, not a distance to pull on.
    ioff, iids, ifp : the model's SegmentIndex arrays (model frame; empty: none) and pc, ps, ptx, ptz
    the pose (cos, sin, x, z) that posed ``segs``: a point's candidates are then the segments of the
    index cells within the upper bound of its model-frame position, instead of all of them (the
    same pairing: every segment as near as the bound is a candidate, ties go to the lowest index).
    """
    H = np.zeros((3, 3))
    g = np.zeros(3)
    rss = 0.0
    n_in = 0
    m = segs.shape[0]
    lab = np.full(px.shape[0], -1, dtype=np.int64)
    # each segment's bounding box: a segment whose box lies farther than the previous point's
    # segment (an upper bound of the nearest distance) cannot be the nearest and is not projected;
    # every other one is, in index order, so the pairing is the exhaustive one (first index on ties)
    x0 = np.empty(m)
    x1 = np.empty(m)
    z0 = np.empty(m)
    z1 = np.empty(m)
    for j in range(m):
        x0[j] = min(segs[j, 0], segs[j, 2])
        x1[j] = max(segs[j, 0], segs[j, 2])
        z0[j] = min(segs[j, 1], segs[j, 3])
        z1[j] = max(segs[j, 1], segs[j, 3])
    nidx = ioff.shape[0]
    iox, ioz, ih = 0.0, 0.0, 1.0
    inx, inz = 0, 0
    if nidx > 0:
        iox, ioz, ih, inx, inz = ifp[0], ifp[1], ifp[2], int(ifp[3]), int(ifp[4])
    jp = -1
    for i in range(px.shape[0]):
        best = 1e300
        bqx = 0.0
        bqz = 0.0
        bj = -1
        bu = 0.0
        upper = 1e300
        if jp >= 0 and m > 2:  # (two segments or one: scanned at once, no bound needed)
            d2p, okp = _pair(px[i], pz[i], segs, jp, cos_max_inc)
            if okp:
                upper = d2p
        # the index cells within the upper bound of the point's model-frame position (the bound
        # grown far beyond rounding), when the index exists and they are fewer than the segments
        c0i, c1i, r0i, r1i = 0, -1, 0, -1
        if nidx > 0 and upper < 1e299:
            rad = math.sqrt(upper) * (1.0 + 1e-7) + 1e-9
            dxp = px[i] - ptx
            dzp = pz[i] - ptz
            mx_ = pc * dxp + ps * dzp
            mz_ = -ps * dxp + pc * dzp
            c0i = max(int(math.floor((mx_ - rad - iox) / ih)), 0)
            c1i = min(int(math.floor((mx_ + rad - iox) / ih)), inx - 1)
            r0i = max(int(math.floor((mz_ - rad - ioz) / ih)), 0)
            r1i = min(int(math.floor((mz_ + rad - ioz) / ih)), inz - 1)
        if c1i >= c0i and r1i >= r0i and (c1i - c0i + 1) * (r1i - r0i + 1) * 4 <= m:
            for ci in range(c0i, c1i + 1):
                for ri in range(r0i, r1i + 1):
                    cell = ci * inz + ri
                    for q_ in range(ioff[cell], ioff[cell + 1]):
                        j = iids[q_]
                        better, d2, qx, qz, u_raw = _nearer(px[i], pz[i], segs, j, cos_max_inc, best, bj)
                        if better:
                            best = d2
                            bqx = qx
                            bqz = qz
                            bj = j
                            bu = u_raw
        else:
            for j in range(m):
                ex = x0[j] - px[i]
                if ex < 0.0:
                    ex = px[i] - x1[j]
                    if ex < 0.0:
                        ex = 0.0
                ez = z0[j] - pz[i]
                if ez < 0.0:
                    ez = pz[i] - z1[j]
                    if ez < 0.0:
                        ez = 0.0
                if ex * ex + ez * ez > upper * (1.0 + 1e-9):
                    continue  # no point of this segment is as near as the upper bound
                better, d2, qx, qz, u_raw = _nearer(px[i], pz[i], segs, j, cos_max_inc, best, bj)
                if better:  # grazing ones are not: the sensor returns nothing from that face there
                    best = d2
                    bqx = qx
                    bqz = qz
                    bj = j
                    bu = u_raw
        r = math.sqrt(best)
        if bj >= 0:
            jp = bj
        if beyond_free and bj >= 0 and (bu < 0.0 or bu > 1.0):
            vx = segs[bj, 2] - segs[bj, 0]
            vz = segs[bj, 3] - segs[bj, 1]
            L = math.sqrt(vx * vx + vz * vz)
            along = (-bu if bu < 0.0 else bu - 1.0) * L
            perp = abs((px[i] - segs[bj, 0]) * vz - (pz[i] - segs[bj, 1]) * vx) / L
            if along > perp and perp <= gate and along <= beyond_max:
                lab[i] = -3
                continue
        if r > gate:
            continue
        if r > 1e-12:
            nx_ = (px[i] - bqx) / r
            nz_ = (pz[i] - bqz) / r
        else:  # on the model: the segment's normal
            vx = segs[bj, 2] - segs[bj, 0]
            vz = segs[bj, 3] - segs[bj, 1]
            L = math.sqrt(vx * vx + vz * vz)
            nx_ = -vz / L
            nz_ = vx / L
        j0 = -nx_
        j1 = -nz_
        j2 = -(nx_ * (-(bqz - cz)) + nz_ * (bqx - cx))
        H[0, 0] += j0 * j0
        H[0, 1] += j0 * j1
        H[0, 2] += j0 * j2
        H[1, 1] += j1 * j1
        H[1, 2] += j1 * j2
        H[2, 2] += j2 * j2
        g[0] += j0 * r
        g[1] += j1 * r
        g[2] += j2 * r
        rss += r * r
        n_in += 1
        lab[i] = bj
    H[1, 0] = H[0, 1]
    H[2, 0] = H[0, 2]
    H[2, 1] = H[1, 2]
    return H, g, rss, n_in, lab


@njit
def _refine_kernel(px, pz, bp, obo, oro, segs, P, fp, focus, bsegs, ioff, iids, ifp, eoff, eids):
    """The whole refinement. fp (N_PARAMS,) : the parameters, slots FP_*; focus (k, 2) model points;
    bsegs (k, 4) the other objects' posed expected edges (see ``_occluded``); ioff, iids, ifp : the
    model's SegmentIndex arrays (empty: none); eoff, eids : its brackets.coinciding_ends. Returns (x, z, th rad, cov_local (3, 3), cx, cz, n_in,
    rss, iterations, status) with status 0 ok, 1 too few inliers, 2 singular, 3 undetermined."""
    cmx, cmz, x0, z0, th0 = fp[FP_CM_X], fp[FP_CM_Z], fp[FP_X0], fp[FP_Z0], fp[FP_TH0]
    sig2, gate0, shrink, gate_floor = fp[FP_SIGMA2], fp[FP_GATE0], fp[FP_GATE_SHRINK], fp[FP_GATE_FLOOR]
    max_it, step_tol, cos_max_inc = int(fp[FP_MAX_ITERATIONS]), fp[FP_STEP_TOL], fp[FP_COS_MAX_INCIDENCE]
    use_sil, beam_step = fp[FP_BRACKETS] > 0.5, fp[FP_BEAM_STEP]
    hole_steps, occl, lam, min_inl = fp[FP_HOLE_STEPS], fp[FP_OCCLUSION_MM], fp[FP_LAMBDA], int(fp[FP_MIN_INLIERS])
    rv_max, floor_sd, focus_r = fp[FP_RV_MAX], fp[FP_FLOOR_SD], fp[FP_FOCUS_RADIUS]
    behind = fp[FP_EDGE_BEHIND_SIGMAS] * math.sqrt(sig2)
    pfocus = np.empty_like(focus)
    x = x0
    z = z0
    th = th0
    m = segs.shape[0]
    psegs = np.empty((m, 4))
    gate = gate0
    it = 0
    cov = np.full((3, 3), np.nan)
    cx = 0.0
    cz = 0.0
    n_in = 0
    rss = 0.0
    final = False
    while True:
        c = math.cos(th)
        s = math.sin(th)
        for j in range(m):
            psegs[j, 0] = c * segs[j, 0] - s * segs[j, 1] + x
            psegs[j, 1] = s * segs[j, 0] + c * segs[j, 1] + z
            psegs[j, 2] = c * segs[j, 2] - s * segs[j, 3] + x
            psegs[j, 3] = s * segs[j, 2] + c * segs[j, 3] + z
        cx = c * cmx - s * cmz + x
        cz = s * cmx + c * cmz + z
        H, g, rss, n_in, lab = _normal_equations(px, pz, psegs, cx, cz, gate, cos_max_inc, use_sil, gate0, ioff, iids,
                                                 ifp, c, s, x, z)
        if n_in < min_inl:
            return x, z, th, cov, cx, cz, n_in, rss, it, 1
        s2 = rss / max(n_in - 3, 1)
        if s2 < sig2:
            s2 = sig2
        Hs = np.zeros((3, 3))
        gs = np.zeros(3)
        if use_sil:
            for q in range(focus.shape[0]):
                pfocus[q, 0] = c * focus[q, 0] - s * focus[q, 1] + x
                pfocus[q, 1] = s * focus[q, 0] + c * focus[q, 1] + z
                if focus.shape[1] >= 4:  # the corner's designed wall direction, turned
                    pfocus[q, 2] = c * focus[q, 2] - s * focus[q, 3]
                    pfocus[q, 3] = s * focus[q, 2] + c * focus[q, 3]
            bracket_terms(Hs, gs, lab, bp, obo, oro, psegs, cos_max_inc, cx, cz, beam_step, hole_steps, occl, gate,
                      floor_sd, pfocus, focus_r, gate_floor, px, pz, behind, bsegs, eoff, eids,
                      fp[FP_SIGHT:FP_SIGHT + N_SIGHT])
        # prior at the start pose: its offset in local coordinates about the centre
        c0 = math.cos(th0)
        s0 = math.sin(th0)
        qx = c0 * (cx - x0) + s0 * (cz - z0)
        qz = -s0 * (cx - x0) + c0 * (cz - z0)
        off = np.array([c * qx - s * qz + x - cx, s * qx + c * qz + z - cz, th - th0])
        A = H / s2 + Hs + P
        b = g / s2 + gs + P @ off
        if final:
            ev = np.linalg.eigvalsh(A)
            if ev[0] <= 0.0 or ev[2] / ev[0] > 1e14:
                return x, z, th, cov, cx, cz, n_in, rss, it, 3
            cov = np.linalg.inv(A)
            return x, z, th, cov, cx, cz, n_in, rss, it, 0
        it += 1
        Ad = A.copy()
        for a in range(3):
            Ad[a, a] += lam * A[a, a]
        if abs(np.linalg.det(Ad)) < 1e-300:
            return x, z, th, cov, cx, cz, n_in, rss, it, 2
        delta = -np.linalg.solve(Ad, b)
        sc = max(abs(delta[0]), abs(delta[1]), abs(delta[2]) * rv_max) / gate
        settled = sc < fp[FP_GATE_JUMP]  # converged at this gate: no point in halving it step by step
        if sc > 1.0:
            delta = delta / sc
        # rotate by delta[2] about the centre, then translate
        cd = math.cos(delta[2])
        sd = math.sin(delta[2])
        tx = x - cx
        tz = z - cz
        x = cd * tx - sd * tz + cx + delta[0]
        z = sd * tx + cd * tz + cz + delta[1]
        th = th + delta[2]
        small = abs(delta[0]) < step_tol and abs(delta[1]) < step_tol and abs(delta[2]) * 57.29577951308232 < step_tol
        if (gate <= gate_floor * (1.0 + 1e-12) and small) or it >= max_it:
            final = True
        else:
            ng = gate_floor if settled else gate * shrink
            rs = 3.0 * math.sqrt(rss / max(n_in, 1))
            if rs > ng:
                ng = rs
            if ng < gate_floor:
                ng = gate_floor
            gate = ng


def normal_equations(points, segs, centre, gate, max_incidence_deg=None, use_numba=True, indexed=False):
    """(H (3, 3), g (3,), rss mm^2, n_in, labels (n,)) of points (n, 2) against posed segs (m, 4).

    labels : index of the paired segment, -1 for a point beyond ``gate`` mm. Segments the beam meets
    beyond ``max_incidence_deg`` from their normal are not paired with. indexed : pair through a
    SegmentIndex of ``segs`` (the same result).
    """
    f = _normal_equations if use_numba else _normal_equations.py
    p = np.ascontiguousarray(points, dtype=np.float64)
    cm = 0.0 if max_incidence_deg is None else math.cos(math.radians(max_incidence_deg))
    s = np.ascontiguousarray(segs, dtype=np.float64)
    ix = SegmentIndex(s) if indexed else NO_INDEX
    return f(p[:, 0].copy(), p[:, 1].copy(), s, float(centre[0]), float(centre[1]), float(gate), cm, False, 0.0,
             ix.off, ix.ids, ix.fp, 1.0, 0.0, 0.0, 0.0)


INDEX_MIN_SEGMENTS = 8
"""A model of fewer segments pairs each point by a scan of all of them (cheaper than an index)."""


class SegmentIndex:
    """A uniform grid over a model's segments (m, 4) mm, in the model's own frame: each cell lists
    the segments whose box overlaps it. Distances do not change under the pose, so a posed point's
    nearest segment is found among the cells around its position mapped back into the model frame;
    the index is made once per model and serves every iteration and every profile.

    off : (nx * nz + 1,) int64, cell c's segments are ids[off[c]:off[c + 1]] (ascending);
    fp : (5,) [origin x, origin z, cell, nx, nz]. Empty arrays: no index (fewer than
    INDEX_MIN_SEGMENTS segments, or ``segs`` empty).
    """

    __slots__ = ("off", "ids", "fp")

    def __init__(self, segs, min_segments: int = INDEX_MIN_SEGMENTS):
        segs = np.asarray(segs, dtype=np.float64).reshape(-1, 4)
        m = len(segs)
        if m < max(min_segments, 1):
            self.off, self.ids, self.fp = NO_INDEX.off, NO_INDEX.ids, NO_INDEX.fp
            return
        lo = np.minimum(segs[:, :2], segs[:, 2:])
        hi = np.maximum(segs[:, :2], segs[:, 2:])
        o = lo.min(axis=0)
        ext = np.maximum(hi.max(axis=0) - o, 1e-6)
        # about two cells per segment, no finer than 1/256 of the model's extent
        h = max(math.sqrt(ext[0] * ext[1] / (2.0 * m)), float(ext.max()) / 256.0, 1e-3)
        nx, nz = int(ext[0] // h) + 1, int(ext[1] // h) + 1
        i0 = np.floor((lo - o) / h).astype(np.int64)
        i1 = np.minimum(np.floor((hi - o) / h).astype(np.int64), [nx - 1, nz - 1])
        cells, ids = [], []
        for j in range(m):
            cx, cz = np.meshgrid(np.arange(i0[j, 0], i1[j, 0] + 1), np.arange(i0[j, 1], i1[j, 1] + 1), indexing="ij")
            c = (cx * nz + cz).ravel()
            cells.append(c)
            ids.append(np.full(len(c), j, dtype=np.int64))
        cells, ids = np.concatenate(cells), np.concatenate(ids)
        order = np.lexsort((ids, cells))
        self.ids = np.ascontiguousarray(ids[order])
        self.off = np.zeros(nx * nz + 1, dtype=np.int64)
        np.cumsum(np.bincount(cells, minlength=nx * nz), out=self.off[1:])
        self.fp = np.array([o[0], o[1], h, nx, nz], dtype=np.float64)


class _NoIndex:
    off = np.zeros(0, dtype=np.int64)
    ids = np.zeros(0, dtype=np.int64)
    fp = np.zeros(5)


NO_INDEX = _NoIndex()


class PreparedModel:
    """A model's segments (m, 4) mm, box centre (2,) and radius, its SegmentIndex and coinciding ends
    (brackets.coinciding_ends), made once and reused per profile."""

    __slots__ = ("segs", "cm", "rv_max", "index", "ends_off", "ends_ids")

    def __init__(self, lines):
        segs = model_segments([np.asarray(l, dtype=np.float64) for l in lines])
        if len(segs) == 0:
            raise ValueError("lines: no segment of non-zero length")
        verts = np.vstack([segs[:, :2], segs[:, 2:]])
        self.segs = np.ascontiguousarray(segs)
        self.cm = 0.5 * (verts.min(axis=0) + verts.max(axis=0))
        self.rv_max = max(float(np.max(np.hypot(verts[:, 0] - self.cm[0], verts[:, 1] - self.cm[1]))), 1.0)
        self.index = SegmentIndex(self.segs)
        self.ends_off, self.ends_ids = coinciding_ends(self.segs)


def beam_step_of(bearings, presorted: bool = False) -> float:
    """Median step (rad) between consecutive bearings (n,) of a profile (``presorted``: already in
    order)."""
    b = np.asarray(bearings, dtype=np.float64)
    if len(b) <= 2:
        return 0.0
    d = np.diff(b if presorted else np.sort(b))
    k = len(d) // 2
    if len(d) % 2:
        return float(np.partition(d, k)[k])
    lo, hi = np.partition(d, (k - 1, k))[k - 1:k + 1]
    return float(0.5 * (lo + hi))  # as np.median: the mean of the two middle steps


def refine(lines, points, initial: Pose2D, options: RefineOptions = RefineOptions(), others=None,
           use_numba: bool = True, method: str = "refine", prior_sigma=None, beam_step: float | None = None,
           others_sorted: bool = False, focus=None, focus_radius_mm: float = 10.0, blockers=None,
           camera=None) -> FitResult:
    """Refine the pose mapping a model onto data.

    lines : list of (k, 2) float polylines, mm, the model's expected visible edges (design frame), or
        a PreparedModel of them. points : (n, 2) float, mm, sensor plane, the points of this model.
    initial : Pose2D, the start. others : (k, 2) float, mm, the profile's remaining points (for the
        edge brackets) or None; ``others_sorted`` says they are already in bearing order.
    prior_sigma : None, or (3,) sigmas (mm, mm, deg) of a Gaussian prior at ``initial`` (e.g. the
        search's cell): directions the points do not determine then stay at the search's pose, and the
        covariance says how well they are known.
    beam_step : the profile's bearing step (rad); None = the median step of ``points``.
    focus : None, or (k, 2) model points (mm, design frame; e.g. the joint's corners), or (k, 4)
        with each corner's designed wall direction (``focus_array``): the edge
        brackets then act only on face ends within ``focus_radius_mm`` of them, so that a workpiece
        whose far edge is not as designed (a block of another width) cannot drag the joint's edge.
    blockers : None, or list of (k, 2) float polylines, mm, sensor plane: the other objects' expected
        visible edges at the scene pose. A nearer hit that they explain, lying several empty rays
        beyond an end, then occludes that end only if the first empty ray meets them in front of the
        bracketed vertex; None = every nearer next hit occludes. Pass the other objects' whole
        outlines in the scan plane (their solids: a face seen at grazing incidence returns nothing
        but still blocks) where they are known.
    camera : None, or (2,) the camera's image in the scan plane (``with_camera``): the end must also
        be unoccluded from there.
    Returns a FitResult with covariance (3, 3) over (x mm, z mm, theta deg); status 'no fit' when
    fewer than ``min_inliers`` points lie within the gate or the pose is not determined.
    """
    prep = lines if isinstance(lines, PreparedModel) else PreparedModel(lines)
    pts = check_points(points)
    if len(pts) < options.min_inliers:
        return no_fit(method, len(pts), f"{len(pts)} points, fewer than {options.min_inliers}", initial)
    oth = np.zeros((0, 2)) if others is None else check_points(others, "others")
    px, pz = np.ascontiguousarray(pts[:, 0]), np.ascontiguousarray(pts[:, 1])
    bp = np.arctan2(px, pz)
    if len(bp) > 1 and np.any(bp[1:] < bp[:-1]):
        o_ = np.argsort(bp, kind="stable")
        px, pz, bp = px[o_], pz[o_], bp[o_]
    ob = np.arctan2(oth[:, 0], oth[:, 1])
    if others_sorted:
        obo, oro = ob, np.hypot(oth[:, 0], oth[:, 1])
    else:
        order = np.argsort(ob)
        obo, oro = ob[order], np.hypot(oth[order, 0], oth[order, 1])
    if beam_step is None:
        beam_step = beam_step_of(bp)
    P = prior_matrix(prior_sigma)
    foc = np.zeros((0, 2)) if focus is None else np.ascontiguousarray(focus_array(focus))
    bl = np.zeros((0, 4)) if blockers is None else np.ascontiguousarray(
        model_segments([np.asarray(l, dtype=np.float64) for l in blockers]))
    fp = with_camera(static_params(options, focus_radius_mm), camera)
    return refine_arrays(prep, px, pz, bp, obo, oro, beam_step, initial, fp, P, foc, method, use_numba, bl)


def focus_array(focus) -> np.ndarray:
    """Focus points as the kernel takes them: (k, 2) mm model points, or (k, 4) with each corner's
    designed wall (its leg's unit direction, model frame; zeros: none), which an edge break's
    bracket follows to the break's depth (brackets._wall_point)."""
    f = np.asarray(focus, dtype=np.float64)
    if f.ndim == 2 and f.shape[1] == 4:
        return f
    return f.reshape(-1, 2)


def prior_matrix(prior_sigma) -> np.ndarray:
    """(3, 3) information matrix of a prior with sigmas (mm, mm, deg) over the local (dx, dz, dtheta rad)."""
    if prior_sigma is None:
        return _ZERO33
    sig = np.array([prior_sigma[0], prior_sigma[1], math.radians(prior_sigma[2])])
    return np.diag(1.0 / np.maximum(sig, 1e-12) ** 2)


def static_params(options: RefineOptions, focus_radius_mm: float = 10.0) -> np.ndarray:
    """The kernel's parameter vector (N_PARAMS,) with the per-call slots (model centre, start pose,
    beam step, model radius) left at 0; made once per options and reused."""
    fp = np.zeros(N_PARAMS)
    fp[FP_SIGMA2] = options.sigma_mm ** 2
    fp[FP_GATE0], fp[FP_GATE_SHRINK] = options.gate_mm, options.gate_shrink
    fp[FP_GATE_FLOOR] = options.gate_sigmas * options.sigma_mm
    fp[FP_MAX_ITERATIONS], fp[FP_STEP_TOL] = options.max_iterations, options.step_tol
    fp[FP_COS_MAX_INCIDENCE] = 0.0 if options.max_incidence_deg is None else math.cos(math.radians(options.max_incidence_deg))
    fp[FP_BRACKETS] = 1.0 if options.silhouettes else 0.0
    fp[FP_HOLE_STEPS], fp[FP_OCCLUSION_MM] = options.hole_steps, options.occlusion_mm
    fp[FP_LAMBDA], fp[FP_MIN_INLIERS] = options.lambda0, options.min_inliers
    fp[FP_FLOOR_SD], fp[FP_FOCUS_RADIUS] = TOL.length_mm, focus_radius_mm
    fp[FP_EDGE_BEHIND_SIGMAS] = options.edge_behind_sigmas
    fp[FP_GATE_JUMP] = options.gate_jump
    fp[FP_SIGHT + SIGHT_CAMERA_MARGIN] = options.camera_margin_mm
    if options.field_of_view is not None:
        fp[FP_SIGHT + SIGHT_FOV] = 1.0
        fp[FP_SIGHT + SIGHT_FOV + 1:FP_SIGHT + SIGHT_FOV + 6] = [float(v) for v in options.field_of_view]
    return fp


def with_camera(fp, camera) -> np.ndarray:
    """``fp`` (N_PARAMS,) with the camera's image in the scan plane, (2,) mm sensor (x, z), or None
    (an emitter-only line of sight; a copy either way).

    A triangulation profiler measures a point only where its camera sees it too. Its camera, off
    the scan plane along the extrusion of a uniform scene (the joint's direction g), sees a point q
    of the plane past an object exactly when the segment from the camera's image c' (the camera
    moved along g into the plane; ``visibility.camera_in_scan_plane``) to q misses the object's
    section: an occlusion test in the plane."""
    out = np.array(fp, dtype=np.float64, copy=True)
    if camera is not None:
        c = np.asarray(camera, dtype=np.float64).reshape(2)
        out[FP_SIGHT + SIGHT_CAMERA_ON] = 1.0
        out[FP_SIGHT + SIGHT_CAMERA_X], out[FP_SIGHT + SIGHT_CAMERA_Z] = c
    return out


def refine_arrays(prep: PreparedModel, px, pz, bp, obo, oro, beam_step: float, initial: Pose2D, fp_static,
                  P, focus, method: str = "refine", use_numba: bool = True, blockers=None) -> FitResult:
    """``refine`` on prepared arrays, for callers that run it per profile (no checks, no copies).

    px, pz, bp : (n,) contiguous float64 x, z (mm) and bearings (rad) of the object's points in
    bearing order; obo, oro : (k,) bearings (rad, sorted) and ranges (mm) of the profile's other points;
    fp_static : ``static_params(options)``; P : ``prior_matrix``; focus : (q, 2) model points;
    blockers : None or (k, 4) contiguous float64 segments, mm, the other objects' posed expected edges.
    """
    n = px.shape[0]
    min_inl = int(fp_static[FP_MIN_INLIERS])
    if n < min_inl:
        return no_fit(method, n, f"{n} points, fewer than {min_inl}", initial)
    fp = fp_static.copy()
    fp[FP_CM_X], fp[FP_CM_Z] = prep.cm[0], prep.cm[1]
    fp[FP_X0], fp[FP_Z0], fp[FP_TH0] = initial.x, initial.z, math.radians(initial.theta)
    fp[FP_BEAM_STEP], fp[FP_RV_MAX] = beam_step, prep.rv_max
    kern = _refine_kernel if use_numba else _refine_kernel.py
    bl = _NO_SEGS if blockers is None else blockers
    ix = prep.index
    x, z, th, cov_local, cx, cz, n_in, rss, it, status = kern(px, pz, bp, obo, oro, prep.segs, P, fp, focus, bl, ix.off,
                                                              ix.ids, ix.fp, prep.ends_off, prep.ends_ids)
    if status == 1:
        return no_fit(method, n, f"{n_in} inliers within the gate, fewer than {min_inl}", initial)
    if status == 2:
        return no_fit(method, n, "singular normal equations (degenerate profile)", initial)
    if status == 3:
        return no_fit(method, n, DEGENERATE, initial)
    pose = Pose2D(float(x), float(z), math.degrees(th))
    tcx, tcz = pose.x - cx, pose.z - cz
    G = np.array([[1.0, 0.0, -tcz], [0.0, 1.0, tcx], [0.0, 0.0, 180.0 / math.pi]])
    cov = G @ cov_local @ G.T
    return FitResult(pose=pose, score=float(n_in), covariance=cov, levels=0, evaluations=int(it), method=method,
                     n_points=n, inliers=int(n_in), rms_mm=math.sqrt(rss / max(n_in, 1)))


_ZERO33 = np.zeros((3, 3))
_NO_SEGS = np.zeros((0, 4))


def normal_equations_numpy(points, segs, centre, gate, max_incidence_deg=None):
    """Vectorised numpy reference of ``normal_equations`` (same pairing rule); same returns."""
    p = np.asarray(points, dtype=np.float64)
    a, v = segs[:, :2], segs[:, 2:] - segs[:, :2]
    L2 = np.sum(v * v, axis=1)
    u = np.clip(((p[:, None, :] - a[None]) * v[None]).sum(-1) / L2[None], 0.0, 1.0)
    q = a[None] + u[..., None] * v[None]  # (n, m, 2)
    d2 = np.sum((p[:, None, :] - q) ** 2, axis=-1)
    if max_incidence_deg is not None:
        cm = math.cos(math.radians(max_incidence_deg))
        qn = np.hypot(q[..., 0], q[..., 1]) * np.sqrt(L2)[None]
        graze = (qn > 0) & (np.abs(-v[None, :, 1] * q[..., 0] + v[None, :, 0] * q[..., 1]) < cm * qn)
        d2 = np.where(graze, np.inf, d2)
    j = np.argmin(d2, axis=1)
    r = np.sqrt(d2[np.arange(len(p)), j])
    inl = r <= gate
    qq = q[np.arange(len(p)), j]
    with np.errstate(invalid="ignore", divide="ignore"):
        n = (p - qq) / r[:, None]
    tiny = r <= 1e-12
    if np.any(tiny):
        vv = v[j[tiny]]
        n[tiny] = np.column_stack([-vv[:, 1], vv[:, 0]]) / np.hypot(vv[:, 0], vv[:, 1])[:, None]
    J = -np.column_stack([n[:, 0], n[:, 1], n[:, 0] * (-(qq[:, 1] - centre[1])) + n[:, 1] * (qq[:, 0] - centre[0])])
    J, rr = J[inl], r[inl]
    lab = np.where(inl, j, -1)
    return J.T @ J, J.T @ rr, float(rr @ rr), int(inl.sum()), lab
