"""The fit's own evidence at the joint: what the posed designed sections leave unexplained there.

A workpiece's fit can settle on the wrong face end while its covariance, computed at that
optimum, stays small: a bevel face whose returns lie 0.7 mm off the posed model, outside the
refinement's gate, pulls on nothing, and the width comes out 0.7 mm off with a 0.02 mm sigma
(field family, butt bevel, DEV seed 1000). The points say so: near the joint, a run of returns
that neither posed workpiece (nor any other posed object) explains. ``unexplained_near_joint``
counts them; the perceived joint flags a profile with too many as UNTRUSTED
(``Doubt.UNEXPLAINED``, joint.perceive).

An edge break the design lacks (a round or chamfer of up to brackets.EDGE_BREAK_MM on a fill-side
corner) leaves its returns off the sharp model too, within that distance of the corner: those are
the edge's, not evidence against the fit, and are left out. Single stray returns (dust, multipath)
do not make a count of several.

Example::

    >>> import numpy as np
    >>> from bimadapt.joint.evidence import unexplained_near_joint
    >>> face = [np.array([[-20.0, 500.0], [-2.0, 500.0], [-2.0, 515.0]])]
    >>> pts = np.column_stack([np.linspace(-10, -3, 8), np.full(8, 500.0)])
    >>> int(unexplained_near_joint(pts, [face], np.array([[-2.0, 500.0]])))
    0
    >>> int(unexplained_near_joint(pts + [0.0, 0.5], [face], np.array([[-2.0, 500.0]])))
    8
"""

from __future__ import annotations

import math

import numpy as np

from ..match._jit import njit
from ..match.brackets import EDGE_BREAK_MM
from ..match.types import model_segments


_SEGMENTS: dict = {}


def segments_of(model: dict) -> dict:
    """Per object of an expected view's ``model`` (id -> list of (k, 2) polylines), its (m, 4)
    segments; cached for the model (a view and its model live as long as the perception)."""
    key = id(model)
    hit = _SEGMENTS.get(key)
    if hit is not None and hit[0] is model:
        return hit[1]
    if len(_SEGMENTS) > 256:
        _SEGMENTS.clear()
    segs = {o: model_segments([np.asarray(p, dtype=np.float64) for p in lines]) for o, lines in model.items()}
    _SEGMENTS[key] = (model, segs)
    return segs


def in_front_share(points, model: dict, margin_mm: float) -> float:
    """Share of a profile's points (n, 2) (x, z mm; z grows away from the sensor) lying nearer to the
    sensor than every designed face of the expected view's ``model`` at their x by more than
    ``margin_mm`` (the scene search's depth reach): returns from something between the sensor and
    the design, a board over the joint, that no fit within the search window explains. Points above
    no designed face do not count."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    segs = [s for s in segments_of(model).values() if len(s)]
    if not len(pts) or not segs:
        return 0.0
    ax, az, bx, bz = np.vstack(segs).T
    lo, hi = np.minimum(ax, bx), np.maximum(ax, bx)
    x = pts[:, :1]
    span = (x >= lo) & (x <= hi) & (hi - lo > 1e-9)
    t = (x - ax) / np.where(bx == ax, 1.0, bx - ax)
    face_z = np.where(span, az + t * (bz - az), np.inf).min(axis=1)
    return float(np.mean(np.isfinite(face_z) & (pts[:, 1] < face_z - margin_mm)))


def _segment_distances(points, segments) -> np.ndarray:
    """(n, m) distance (mm) of each of points (n, 2) to each of segments (m, 4)."""
    a, v = segments[:, :2], segments[:, 2:] - segments[:, :2]
    L = np.einsum("mi,mi->m", v, v)
    rel = points[:, None, :] - a[None]
    t = np.clip(np.einsum("nmi,mi->nm", rel, v) / np.where(L > 0, L, 1.0), 0.0, 1.0)
    d = rel - t[..., None] * v[None]
    return np.sqrt(np.einsum("nmi,nmi->nm", d, d))


def distance_to_segments(points, segments) -> np.ndarray:
    """(n,) distance (mm) of each of points (n, 2) to the nearest of segments (m, 4); inf without any."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    s = np.asarray(segments, dtype=np.float64).reshape(-1, 4)
    if not len(s):
        return np.full(len(p), np.inf)
    return np.min(_segment_distances(p, s), axis=1)


def joint_evidence(points, posed_lines, corners, off_mm: float = 0.15, near_mm: float = 10.0,
                   break_off_mm: float = 0.06, break_mm: float = EDGE_BREAK_MM, seen_mm: float | None = None,
                   segments=None, use_numba: bool = True):
    """``unexplained_near_joint`` and ``edge_breaks`` of one profile at once, and (q,) how many points
    lie within ``seen_mm`` (default ``break_mm``) of each corner (none: the corner is not seen):
    (int, (q,) mm, (q,) int). ``segments`` : (m, 4) the posed edges as segments, instead of
    ``posed_lines``. One compiled pass per profile (``_evidence_kernel``); ``use_numba=False`` runs
    the vectorised numpy reference (the same counts and breaks)."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    c = np.asarray(corners, dtype=np.float64).reshape(-1, 2)
    if not len(p) or not len(c):
        return 0, np.zeros(len(c)), np.zeros(len(c), np.int64)
    if segments is not None:
        segs = np.asarray(segments, dtype=np.float64).reshape(-1, 4)
    else:
        segs = np.vstack([model_segments(lines) for lines in posed_lines]) if posed_lines else np.zeros((0, 4))
    seen_mm = break_mm if seen_mm is None else seen_mm
    if use_numba:
        count, breaks, seen = _evidence_kernel(np.ascontiguousarray(p), np.ascontiguousarray(c),
                                               np.ascontiguousarray(segs), float(off_mm), float(near_mm),
                                               float(break_off_mm), float(break_mm), float(seen_mm))
        return int(count), breaks, seen
    return _joint_evidence_numpy(p, c, segs, off_mm, near_mm, break_off_mm, break_mm, seen_mm)


def _joint_evidence_numpy(p, c, segs, off_mm, near_mm, break_off_mm, break_mm, seen_mm):
    """The vectorised reference of ``joint_evidence`` (points p (n, 2), corners c (q, 2), posed
    segments (m, 4))."""
    breaks = np.zeros(len(c))
    dc = np.linalg.norm(p[:, None, :] - c[None], axis=2)  # (n, q)
    seen = np.sum(dc <= seen_mm, axis=0)
    dmin = np.min(dc, axis=1)
    zone = dmin <= near_mm
    if not zone.any():
        return 0, breaks, seen
    if len(segs):  # only the edges that can be nearest to a point of the zone
        segs = segs[np.min(_segment_distances(c, segs), axis=0) <= near_mm + off_mm]
    pz, dz = p[zone], dc[zone]
    d = np.min(_segment_distances(pz, segs), axis=1) if len(segs) else np.full(len(pz), np.inf)
    count = int(np.sum((dmin[zone] > break_mm) & (d > off_mm)))
    off = d > break_off_mm
    for k in range(len(c)):
        hit = off & (dz[:, k] <= break_mm)
        if hit.any():
            breaks[k] = float(np.max(dz[hit, k]))
    return count, breaks, seen


@njit
def _segment_distance(px, pz, segs, j):
    """Distance (mm) of point (px, pz) to segment j of segs (m, 4): ``_segment_distances``' arithmetic."""
    ax, az = segs[j, 0], segs[j, 1]
    vx, vz = segs[j, 2] - ax, segs[j, 3] - az
    L = vx * vx + vz * vz
    rx, rz = px - ax, pz - az
    t = (rx * vx + rz * vz) / (L if L > 0.0 else 1.0)
    if t < 0.0:
        t = 0.0
    elif t > 1.0:
        t = 1.0
    dx, dz = rx - t * vx, rz - t * vz
    return math.sqrt(dx * dx + dz * dz)


@njit
def _evidence_kernel(p, c, segs, off_mm, near_mm, break_off_mm, break_mm, seen_mm):
    """``_joint_evidence_numpy`` in one pass over the points: (count, breaks (q,), seen (q,) int64)."""
    n, q, m = p.shape[0], c.shape[0], segs.shape[0]
    breaks = np.zeros(q)
    seen = np.zeros(q, dtype=np.int64)
    # only the edges that can be nearest to a point within near_mm of a corner
    keep = np.zeros(m, dtype=np.bool_)
    for j in range(m):
        for k in range(q):
            if _segment_distance(c[k, 0], c[k, 1], segs, j) <= near_mm + off_mm:
                keep[j] = True
                break
    dk = np.empty(q)
    count = 0
    for i in range(n):
        dmin = np.inf
        for k in range(q):
            dx, dz = p[i, 0] - c[k, 0], p[i, 1] - c[k, 1]
            dk[k] = math.sqrt(dx * dx + dz * dz)
            if dk[k] <= seen_mm:
                seen[k] += 1
            if dk[k] < dmin:
                dmin = dk[k]
        if not dmin <= near_mm:
            continue
        d = np.inf
        for j in range(m):
            if keep[j]:
                dj = _segment_distance(p[i, 0], p[i, 1], segs, j)
                if dj < d:
                    d = dj
        if dmin > break_mm and d > off_mm:
            count += 1
        if d > break_off_mm:
            for k in range(q):
                if dk[k] <= break_mm and dk[k] > breaks[k]:
                    breaks[k] = dk[k]
    return count, breaks, seen


def unexplained_near_joint(points, posed_lines, corners, off_mm: float = 0.15, near_mm: float = 10.0,
                           break_mm: float = EDGE_BREAK_MM) -> int:
    """How many of a profile's points near the joint no posed object explains.

    points : (n, 2) mm, the profile's points (scan plane). posed_lines : per object, a list of
    (k, 2) polylines, mm, its expected visible edges moved by its fit, in the same plane.
    corners : (q, 2) mm, the perceived fill-side corners (p1, p3). Counted: points within
    ``near_mm`` of a corner but farther than ``break_mm`` from every corner (an edge break's own
    returns), lying more than ``off_mm`` from every posed edge.
    """
    return joint_evidence(points, posed_lines, corners, off_mm=off_mm, near_mm=near_mm, break_mm=break_mm)[0]


def edge_breaks(points, posed_lines, corners, off_mm: float = 0.06, break_mm: float = EDGE_BREAK_MM) -> np.ndarray:
    """(q,) how far (mm) from each perceived fill-side corner its edge break's returns reach: the
    largest distance from the corner of the points within ``break_mm`` of it lying more than
    ``off_mm`` off every posed edge (a round or chamfer the design lacks); 0 where none.

    points, posed_lines, corners : as ``unexplained_near_joint``.
    """
    return joint_evidence(points, posed_lines, corners, near_mm=break_mm, break_off_mm=off_mm, break_mm=break_mm)[1]
