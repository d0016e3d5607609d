"""Edge brackets and occlusion: the kernels that hold a fitted object's face ends to the rays where
its returns stop (used by ``refine``'s kernel, seed 3.5.4.2 / 4.3.4's joint edges).

Edge bracketing (``silhouettes``): a flat face slides along itself, so the lateral position of a
workpiece rests on where its returns stop. The object's points, in bearing order, form runs of
returns, broken by holes (rays that returned nothing) and by two or more stray points (other
objects' hits, unexplained points, its own points outside the gate; a single one is a range
outlier, e.g. a 3-sigma excursion of a 3 mm scanner flagged unexpected, not a hole). At each end of
a run, with beam step d:
- the return boundary (the end of a returning face nearest in bearing) lies between the last return
  and the next ray, [last, last + d];
- at the outer ends, the occupancy boundary (the extreme vertex of all its edges, e.g. the foot of a
  grazing wall) lies between the ray before the next foreign hit and that hit, [next - d, next];
- when both are the same vertex (within TOL.ray_mm: the visibility cut leaves slivers of grazing
  walls) and the next hit is adjacent, it lies in [last, next];
- when the next hit is the object's own, off its model and within EDGE_BREAK_MM of the face's line
  (an edge break the design lacks: a round, a chamfer), the return boundary lies in [far, far + d]
  with far the last of those returns (the break's end, at the sharp edge's wall), and no occupancy
  boundary is known; with the designed wall known (a focus corner's leg), the point bracketed is
  the wall's at that return's depth (``_wall_point``).
Each is a uniform quantisation: the vertex is held to the bracket's mid ray with variance
(range x bracket width)^2 / 12. Range noise widens the return boundary: a last return more than
``edge_behind_sigmas`` behind its face may be a return of a surface beyond the edge that the model
lacks (the wall below it, turned into view by the as-built) passing for the face within the gate;
the bracket then reaches inside the last return by the bearing span of such returns,
gate_sigmas * sigma * sin(incidence) across the beam (``_inner_extension``). An end where the
profile stops is left out, one whose next hit lies in front of the bracketed vertex (an occluder or
its shadow) too, unless that hit lies several empty rays away, is explained by another object's
expected edges (``blockers``) and those edges do not cross the first empty ray in front of the vertex:
that ray returned nothing, so it reached the vertex's depth unobstructed (a tee's plate edge beside
the web, whose top is 100 mm nearer; ``_occluded``), and with ``focus`` points (the joint's corners) every end farther than
``focus_radius_mm`` from them (a far edge that is not as designed). Points past the end of a face
are returns for the brackets but pull on nothing: the model has no face there.
"""

from __future__ import annotations

import math

import numpy as np

from ..tolerance import TOL
from ._jit import njit

_SAME_VERTEX_MM = TOL.ray_mm
"""Occupancy and return boundaries closer than this are one vertex (a visibility cut can leave a
sliver of a grazing wall, a few 1e-4 mm long, at the edge)."""

SIGHT_FOV, SIGHT_CAMERA_ON, SIGHT_CAMERA_X, SIGHT_CAMERA_Z, SIGHT_CAMERA_MARGIN = 0, 6, 7, 8, 9
"""The layout of ``bracket_terms``' ``sight`` (N_SIGHT,): [SIGHT_FOV] 1 when the field of view is
known, then its (near_mm, far_mm, a_mm, b, radial) (RefineOptions.field_of_view); [SIGHT_CAMERA_ON]
1 when the camera's image in the scan plane, (x, z) mm at [SIGHT_CAMERA_X], [SIGHT_CAMERA_Z], is
known (refine.with_camera), and [SIGHT_CAMERA_MARGIN] the clearance (mm) its sight line must keep
from the other objects (RefineOptions.camera_margin_mm)."""
N_SIGHT = 10

FOV_MARGIN_MM = 2.0
"""The rays past a run's end lie inside the field of view only if they do by this much (the view's
reference plane and the profile's own differ by up to a millimetre, ExpectedViews' reuse cell)."""

EDGE_BREAK_MM = 1.0
"""The largest edge break (a round's radius, a chamfer's leg) the design may lack: the object's own
returns past a face's end, off its model and within this of the face's line, are its edge's returns
(``_own_reach``)."""

WALL_CORNER_MM = 0.01
"""How near a face end must lie to a focus corner for that corner's designed wall to be its
(``_wall_point``; a visibility cut moves a vertex by about 1e-4 mm)."""

EDGE_BREAK_SLOPE = math.tan(math.radians(60.0))
"""The steepest an edge break's returns drop below the face per length along it: a round's at most
1 (45 deg down to its depth r), a chamfer's its angle (45 deg on a square corner, less on an obtuse
one); steeper returns are a wall's (``_own_reach``)."""


@njit
def _bracket_term(Hs, gs, vx, vz, b0, b1, cx, cz, floor_sd):
    """Add the uniform bracket [b0, b1] (bearings, rad) on vertex (vx, vz) to Hs (3, 3), gs (3,)."""
    mid = 0.5 * (b0 + b1)
    nx_ = math.cos(mid)
    nz_ = -math.sin(mid)
    r = nx_ * vx + nz_ * vz
    sd = math.sqrt(vx * vx + vz * vz) * abs(b1 - b0) / math.sqrt(12.0)
    if sd < floor_sd:
        sd = floor_sd
    w = 1.0 / (sd * sd)
    j0 = nx_
    j1 = nz_
    j2 = nx_ * (-(vz - cz)) + nz_ * (vx - cx)
    J = (j0, j1, j2)
    for a in range(3):
        gs[a] += J[a] * r * w
        for b in range(3):
            Hs[a, b] += J[a] * J[b] * w


@njit
def _behind_face(psegs, j, qx, qz):
    """Distance (mm) of point (qx, qz) behind the line of segment j as the sensor at the origin sees
    it (negative in front)."""
    ax, az = psegs[j, 0], psegs[j, 1]
    vx, vz = psegs[j, 2] - ax, psegs[j, 3] - az
    L = math.sqrt(vx * vx + vz * vz)
    if L <= 0.0:
        return 0.0
    s_pt = (vx * (qz - az) - vz * (qx - ax)) / L
    s_or = vx * (0.0 - az) - vz * (0.0 - ax)
    return -s_pt if s_or > 0.0 else s_pt


@njit
def _inner_extension(psegs, j, vx, vz, band):
    """Bearing span (rad) by which a return boundary at vertex (vx, vz) of segment j extends inside
    its last return: a return within ``band`` (the inlier gate) of the face, past its end (on a
    surface the model lacks, e.g. the wall below an edge that the as-built turns into view), passes
    for the face; it lies within band * sin(incidence) of the vertex across the beam. Negligible for
    a triangulation profiler (sigma 0.02 mm); for a 3 mm scanner a few degrees off its axis it is
    near a beam step."""
    ux = psegs[j, 2] - psegs[j, 0]
    uz = psegs[j, 3] - psegs[j, 1]
    L = math.sqrt(ux * ux + uz * uz)
    rv = math.sqrt(vx * vx + vz * vz)
    if L <= 0.0 or rv <= 0.0:
        return 0.0
    sin_inc = abs(ux * vx + uz * vz) / (L * rv)
    return band * sin_inc / rv


@njit
def _next_beyond(idx, side, lab, bp, obo, oro):
    """Bearing and range of the nearest hit beyond return ``idx`` (bp sorted) on ``side``: another
    object's point (range >= 0) or this object's own next point (outside the gate, or its next
    return past a hole; range -2). (+-1e300, -1)
    when the profile ends there."""
    last = bp[idx]
    nxt = 1e300 if side > 0 else -1e300
    nr = -1.0
    k = np.searchsorted(obo, last)
    if side > 0:
        while k < obo.shape[0] and obo[k] <= last:
            k += 1
        if k < obo.shape[0]:
            nxt = obo[k]
            nr = oro[k]
        i = idx + 1
        while i < bp.shape[0] and bp[i] < nxt:
            if bp[i] > last:  # the object's own next point (outside the gate, or past a hole)
                nxt = bp[i]
                nr = -2.0
                break
            i += 1
    else:
        k -= 1
        while k >= 0 and obo[k] >= last:
            k -= 1
        if k >= 0:
            nxt = obo[k]
            nr = oro[k]
        i = idx - 1
        while i >= 0 and bp[i] > nxt:
            if bp[i] < last:
                nxt = bp[i]
                nr = -2.0
                break
            i -= 1
    return nxt, nr


@njit
def _own_reach(idx, side, lab, bp, obo, max_gap, px, pz, psegs, j, band):
    """Bearing of the farthest of the object's own points outside the gate (label -1) that follow
    return ``idx`` on ``side`` without a hole (``max_gap`` rad) or another object's point between,
    and lie within EDGE_BREAK_MM of the line of face ``j`` (a round or chamfer, or the face going
    on; deeper points are a wall turned into view, whose top is the face's end) and no steeper below
    it than EDGE_BREAK_SLOPE from the last return along the face (plus ``band`` mm of noise): a
    round's returns drop below the face no faster than they run along it, a chamfer's at its angle;
    a return nearly straight below the face's end is the wall's (a web's side rolled into view).
    Returns (bearing, index) of that point (``idx`` itself when none follows)."""
    last = bp[idx]
    kl = idx
    ux = psegs[j, 2] - psegs[j, 0]
    uz = psegs[j, 3] - psegs[j, 1]
    L = math.sqrt(ux * ux + uz * uz)
    if L > 0.0:
        ux /= L
        uz /= L
    i = idx + side
    while (0 <= i < bp.shape[0] and lab[i] == -1 and side * (bp[i] - last) <= max_gap
           and abs(_behind_face(psegs, j, px[i], pz[i])) <= EDGE_BREAK_MM):
        along = abs((px[i] - px[idx]) * ux + (pz[i] - pz[idx]) * uz)
        if abs(_behind_face(psegs, j, px[i], pz[i])) > EDGE_BREAK_SLOPE * along + band:
            break  # a wall below the face's end, not a break of the edge
        k = np.searchsorted(obo, min(last, bp[i]))
        if k < obo.shape[0] and obo[k] < max(last, bp[i]):
            break  # another object's hit between them
        last = bp[i]
        kl = i
        i += side
    return last, kl


@njit
def _wall_point(psegs, j, vx, vz, qx, qz, pfocus):
    """The point of the designed wall below face end (vx, vz) of segment ``j`` as far behind the
    face as the edge break's farthest return (qx, qz): where the sharp edge's wall lies at that
    return's depth. The wall is the designed leg at a focus corner (pfocus (k, 4) rows x, z, and
    the leg's unit direction, posed; a zero direction: none), matched to the vertex within
    WALL_CORNER_MM. A break ends on the wall, not straight below the face's end: a section rolled
    or cut obliquely tilts the wall against the beam, and the break's foot at depth h lies h x
    tan(tilt) across it (0.07 mm for a 0.5 mm chamfer on a wall tilted 8 deg). (vx, vz) itself
    without a matching corner or when the return is not behind the face."""
    if pfocus.shape[1] < 4:
        return vx, vz
    h = _behind_face(psegs, j, qx, qz)
    if h <= 0.0:
        return vx, vz
    for q in range(pfocus.shape[0]):
        wx, wz = pfocus[q, 2], pfocus[q, 3]
        if wx == 0.0 and wz == 0.0:
            continue
        if abs(pfocus[q, 0] - vx) > WALL_CORNER_MM or abs(pfocus[q, 1] - vz) > WALL_CORNER_MM:
            continue
        rate = _behind_face(psegs, j, vx + wx, vz + wz) - _behind_face(psegs, j, vx, vz)
        if rate < 0.2:
            return vx, vz  # a wall nearly along the face: no depth to follow
        s = h / rate
        return vx + s * wx, vz + s * wz
    return vx, vz


@njit
def _returning(psegs, cos_max_inc):
    """(m,) bool: the segments the beam meets at less than grazing incidence (at their midpoints)."""
    m = psegs.shape[0]
    out = np.zeros(m, dtype=np.bool_)
    for j in range(m):
        ax, az, bx, bz = psegs[j, 0], psegs[j, 1], psegs[j, 2], psegs[j, 3]
        mx = 0.5 * (ax + bx)
        mz = 0.5 * (az + bz)
        vx = bx - ax
        vz = bz - az
        qn = math.sqrt(mx * mx + mz * mz) * math.sqrt(vx * vx + vz * vz)
        out[j] = cos_max_inc <= 0.0 or (qn > 0.0 and abs(-vz * mx + vx * mz) >= cos_max_inc * qn)
    return out


COINCIDE_MM = 1e-6
"""Model-frame tolerance of ``coinciding_ends``: far above the posed test's 1e-9 mm (a rigid pose
moves a difference's x and z by at most a factor sqrt(2), plus rounding)."""


def coinciding_ends(segs, tol_mm: float = COINCIDE_MM) -> tuple[np.ndarray, np.ndarray]:
    """For each end e of segment j of a model (m, 4) mm, the ends of the other segments within
    ``tol_mm`` in x and z, in the model's own frame: (off (2m + 1,), ids (k,)) int64, end 2j + e's
    candidates ids[off[2j + e]:off[2j + e + 1]] (each 2jj + ee). Made once per model, they let
    ``_shared_ends`` test only these pairs at every pose instead of all m^2."""
    segs = np.asarray(segs, dtype=np.float64).reshape(-1, 4)
    m = len(segs)
    ends = segs.reshape(2 * m, 2)  # row 2j + e: end e of segment j
    near = (np.abs(ends[:, None, 0] - ends[None, :, 0]) < tol_mm) & (np.abs(ends[:, None, 1] - ends[None, :, 1]) < tol_mm)
    seg = np.arange(2 * m) // 2
    near &= seg[:, None] != seg[None, :]
    off = np.zeros(2 * m + 1, dtype=np.int64)
    np.cumsum(near.sum(axis=1), out=off[1:])
    return off, np.ascontiguousarray(np.nonzero(near)[1].astype(np.int64))


@njit
def _shared_ends(psegs, ret, tol, eoff, eids):
    """(m, 2) bool: end e of returning segment j is also an end of another returning segment
    (within ``tol`` mm in x and z), where a returning face continues. eoff, eids : the model's
    ``coinciding_ends`` (the only pairs that can be within ``tol``; empty: test all pairs)."""
    m = psegs.shape[0]
    out = np.zeros((m, 2), dtype=np.bool_)
    for j in range(m):
        if not ret[j]:
            continue
        for e in range(2):
            px_ = psegs[j, 2 * e]
            pz_ = psegs[j, 2 * e + 1]
            if eoff.shape[0] > 0:
                for q in range(eoff[2 * j + e], eoff[2 * j + e + 1]):
                    jj = eids[q] // 2
                    ee = eids[q] - 2 * jj
                    if ret[jj] and abs(psegs[jj, 2 * ee] - px_) < tol and abs(psegs[jj, 2 * ee + 1] - pz_) < tol:
                        out[j, e] = True
                continue
            for jj in range(m):
                if jj == j or not ret[jj]:
                    continue
                for ee in range(2):
                    if abs(psegs[jj, 2 * ee] - px_) < tol and abs(psegs[jj, 2 * ee + 1] - pz_) < tol:
                        out[j, e] = True
    return out


@njit
def _vertex_bearings(psegs):
    """(m, 2) bearings (rad) of the posed segments' ends, atan2(x, z): once per pass, for every end."""
    m = psegs.shape[0]
    out = np.empty((m, 2))
    for j in range(m):
        out[j, 0] = math.atan2(psegs[j, 0], psegs[j, 1])
        out[j, 1] = math.atan2(psegs[j, 2], psegs[j, 3])
    return out


@njit
def _boundary_vertex(psegs, ret, side, beta, shared_ends, vb):
    """The end vertex of a returning face nearest in bearing to ``beta`` where that face stops on
    ``side`` (its other end lies on the other side and no returning face continues from it:
    ``shared_ends``, see ``_shared_ends``); vb : ``_vertex_bearings(psegs)``. Returns (found, x, z,
    segment index)."""
    m = psegs.shape[0]
    best = 1e300
    bj = -1
    bx_ = 0.0
    bz_ = 0.0
    found = False
    for j in range(m):
        if not ret[j]:
            continue
        for e in range(2):
            px_ = psegs[j, 2 * e]
            pz_ = psegs[j, 2 * e + 1]
            bp_ = vb[j, e]
            if side * (bp_ - vb[j, 1 - e]) <= 0.0:
                continue
            if shared_ends[j, e]:
                continue
            d = abs(bp_ - beta)
            if d < best:
                best = d
                bx_ = px_
                bz_ = pz_
                bj = j
                found = True
    return found, bx_, bz_, bj


@njit
def _ray_blocked(bsegs, beta, rng):
    """True when the ray at bearing ``beta`` (rad) meets a segment of ``bsegs`` (k, 4), mm, nearer
    than ``rng`` mm."""
    dx = math.sin(beta)
    dz = math.cos(beta)
    for j in range(bsegs.shape[0]):
        ax, az = bsegs[j, 0], bsegs[j, 1]
        vx, vz = bsegs[j, 2] - ax, bsegs[j, 3] - az
        den = dx * vz - dz * vx
        if abs(den) < 1e-15:
            continue  # parallel to the ray
        t = (ax * vz - az * vx) / den  # range along the ray
        u = (ax * dz - az * dx) / den  # position along the segment
        if 0.0 <= u <= 1.0 and 0.0 < t < rng:
            return True
    return False


@njit
def _explained(bsegs, qx, qz, tol):
    """True when point (qx, qz) lies within ``tol`` mm of a segment of ``bsegs`` (k, 4)."""
    for j in range(bsegs.shape[0]):
        ax, az = bsegs[j, 0], bsegs[j, 1]
        vx, vz = bsegs[j, 2] - ax, bsegs[j, 3] - az
        L2 = vx * vx + vz * vz
        if L2 <= 0.0:
            continue
        u = ((qx - ax) * vx + (qz - az) * vz) / L2
        u = min(max(u, 0.0), 1.0)
        if (qx - ax - u * vx) ** 2 + (qz - az - u * vz) ** 2 <= tol * tol:
            return True
    return False


@njit
def _segment_blocked(bsegs, ax, az, bx, bz):
    """True when the segment from (ax, az) to (bx, bz), mm, crosses a segment of ``bsegs`` (k, 4)
    strictly between its ends."""
    dx, dz = bx - ax, bz - az
    for j in range(bsegs.shape[0]):
        qx, qz = bsegs[j, 0], bsegs[j, 1]
        vx, vz = bsegs[j, 2] - qx, bsegs[j, 3] - qz
        den = dx * vz - dz * vx
        if abs(den) < 1e-15:
            continue  # parallel
        t = ((qx - ax) * vz - (qz - az) * vx) / den  # along the tested segment
        u = ((qx - ax) * dz - (qz - az) * dx) / den  # along the blocker
        if 0.0 <= u <= 1.0 and 0.0 < t < 1.0:
            return True
    return False


@njit
def _point_segment_d2(px_, pz_, ax, az, bx, bz):
    vx, vz = bx - ax, bz - az
    L2 = vx * vx + vz * vz
    u = 0.0 if L2 <= 0.0 else min(max(((px_ - ax) * vx + (pz_ - az) * vz) / L2, 0.0), 1.0)
    return (px_ - ax - u * vx) ** 2 + (pz_ - az - u * vz) ** 2


@njit
def _segment_near(bsegs, ax, az, bx, bz, margin):
    """True when the segment (ax, az) -> (bx, bz), mm, crosses a segment of ``bsegs`` (k, 4) or passes
    within ``margin`` mm of one (the ends of the tested segment themselves excepted from the margin
    only at b: its last ``margin`` is not tested)."""
    L = math.sqrt((bx - ax) ** 2 + (bz - az) ** 2)
    if L <= margin:
        return False
    # stop short of b by the margin: the point tested lies on the object itself
    ex = bx - (bx - ax) * margin / L
    ez = bz - (bz - az) * margin / L
    if _segment_blocked(bsegs, ax, az, ex, ez):
        return True
    m2 = margin * margin
    for j in range(bsegs.shape[0]):
        qx, qz, rx, rz = bsegs[j, 0], bsegs[j, 1], bsegs[j, 2], bsegs[j, 3]
        if (_point_segment_d2(qx, qz, ax, az, ex, ez) < m2 or _point_segment_d2(rx, rz, ax, az, ex, ez) < m2):
            return True
    return False


@njit
def _in_view(sight, x, z, margin):
    """Whether (x, z) mm lies inside the field of view of ``sight`` by ``margin`` mm (see SIGHT_FOV)."""
    near, far, a, b, radial = sight[1], sight[2], sight[3], sight[4], sight[5]
    d = math.sqrt(x * x + z * z) if radial > 0.5 else z
    return near + margin <= d <= far - margin and abs(x) <= a + b * z - margin


@njit
def _occluded(bsegs, last, side, step, nxt, nr, orng, tol, sight):
    """Whether a next hit (bearing ``nxt`` rad, range ``nr`` mm) nearer than the bracketed vertex
    (range ``orng``) occludes the end at return ``last`` (bearing, rad) on ``side``.

    On the adjacent ray (within 1.5 beam steps), or when it is not a return of a modelled object
    (``bsegs`` (k, 4), posed, within ``tol`` of none of them: an unexpected occluder whose silent
    grazing faces are unknown), it does. Otherwise the first ray past the end, last + side * step,
    returned nothing: it met no face at less than grazing incidence. It was blocked before the
    vertex's depth only if the other objects' expected geometry crosses it nearer than the vertex;
    if not, it reached the vertex's depth unobstructed and the end is the object's own edge. Pass
    the other objects' whole outlines (their solids): a face seen at grazing incidence returns
    nothing and is no visible edge, yet blocks. A triangulation profiler's camera must see that
    depth too (``sight``'s camera image c', see refine.with_camera): the segment from c' to the first
    empty ray's point at the vertex's range must clear the other objects by the camera margin as
    well, else the end may be the camera's shadow (a tall web beside a plate). The margin stands for
    what the plane cannot know: the camera's sight line meets the occluder off the scan plane
    (30 mm along the joint for a 100 mm web, a 150 mm baseline at 500 mm), where the as-built
    occluder may stand otherwise than in the plane (its roll and wander along the joint).
    """
    if abs(nxt - last) <= 1.5 * step or bsegs.shape[0] == 0:
        return True
    nx_ = nr * math.sin(nxt)
    nz_ = nr * math.cos(nxt)
    if not _explained(bsegs, nx_, nz_, tol):
        return True
    b1 = last + side * step
    if _ray_blocked(bsegs, b1, orng - tol):
        return True
    if sight[SIGHT_CAMERA_ON] > 0.5:
        r = orng - tol
        return _segment_near(bsegs, sight[SIGHT_CAMERA_X], sight[SIGHT_CAMERA_Z], r * math.sin(b1), r * math.cos(b1),
                             sight[SIGHT_CAMERA_MARGIN])
    return False


@njit
def bracket_terms(Hs, gs, lab, bp, obo, oro, psegs, cos_max_inc, cx, cz, step, hole_steps, occl, gate, floor_sd,
                  pfocus, focus_r, band, px, pz, behind, bsegs, eoff, eids, sight):
    """Bracket terms at every end of the object's runs of returns (see the module docstring).

    bp : (n,) bearings of the object's points, sorted; a run breaks where consecutive inliers are more
    than ``hole_steps`` beam steps apart, or two or more stray points lie between them (other
    objects' hits, unexplained points, its own points outside the gate; a single one is a range
    outlier, not a hole in the face). An inner run end only constrains a face end within
    max(2 gate, 5 steps) of it.
    bsegs : (k, 4) the other objects' outlines (or expected visible edges), posed (mm), or (0, 4): a nearer next hit
    that they explain, several empty rays beyond the end, does not occlude when the first empty ray
    meets none of them before the bracketed vertex (see ``_occluded``).
    eoff, eids : the model's ``coinciding_ends`` (empty: every pair of ends is tested).
    sight : (N_SIGHT,) the field of view and the camera's image (SIGHT_*): an end with no return
    beyond it whose next rays lie inside the field of view is an end where they returned nothing.
    """
    n = bp.shape[0]
    if step <= 0.0:
        return 0
    ret = _returning(psegs, cos_max_inc)
    # run ends: (index, side)
    ends_i = np.empty(2 * n + 2, dtype=np.int64)
    ends_s = np.empty(2 * n + 2, dtype=np.int64)
    ne = 0
    prev = -1
    cnt = 0
    kp = 0
    for i in range(n):
        if lab[i] < 0 and lab[i] != -3:
            continue
        cnt += 1
        if prev < 0:
            ends_i[ne] = i
            ends_s[ne] = -1
            ne += 1
        else:
            brk = bp[i] - bp[prev] > hole_steps * step
            if not brk:
                # stray points between two returns: own points outside the gate and other hits
                # (another object's, or points no object explains). One alone is noise (a range
                # outlier flagged unexpected); two or more are a stretch where the face is not seen
                stray = i - prev - 1
                while kp < obo.shape[0] and obo[kp] <= bp[prev]:
                    kp += 1  # bp and obo are sorted: one pointer for the whole pass
                k = kp
                while k < obo.shape[0] and obo[k] < bp[i] and stray < 2:
                    stray += 1
                    k += 1
                brk = stray >= 2
            if brk:
                ends_i[ne] = prev
                ends_s[ne] = 1
                ends_i[ne + 1] = i
                ends_s[ne + 1] = -1
                ne += 2
        prev = i
    if cnt < 3:
        return 0
    ends_i[ne] = prev
    ends_s[ne] = 1
    ne += 1
    m = psegs.shape[0]
    shared = _shared_ends(psegs, ret, 1e-9, eoff, eids)  # once per call, for every end
    vb = _vertex_bearings(psegs)
    added = 0
    for e in range(ne):
        idx = ends_i[e]
        side = ends_s[e]
        outer = e == 0 or e == ne - 1
        last = bp[idx]
        nxt, nr = _next_beyond(idx, side, lab, bp, obo, oro)
        profile_end = abs(nxt) > 1e299
        if profile_end and sight[SIGHT_FOV] < 0.5:
            continue  # the profile ends here: nothing known beyond
        found, rvx, rvz, jv = _boundary_vertex(psegs, ret, side, last, shared, vb)
        if not found:
            continue
        if profile_end:
            # no return beyond: where the rays past the end lay inside the field of view (at the
            # vertex's range, a few steps on) they returned nothing; else it is the profile's end
            rr_ = math.sqrt(rvx * rvx + rvz * rvz)
            nxt = last + side * (hole_steps + 1.0) * step
            if not _in_view(sight, rr_ * math.sin(nxt), rr_ * math.cos(nxt), FOV_MARGIN_MM):
                continue
            # and only a face end already near it, as an inner run end: the data may stop for a
            # reason the view lacks (a plane cutting a workpiece's end face at the joint's end)
            if abs(math.atan2(rvx, rvz) - last) * rr_ > max(2.0 * gate, 5.0 * step * rr_):
                continue
            nr = -1.0
        gap = abs(nxt - last)
        # a last return behind its face (by more than ``behind`` mm) may lie on a surface beyond the
        # edge: the return boundary then lies in [last - ext, last + step] (see _inner_extension)
        lo = last
        if _behind_face(psegs, jv, px[idx], pz[idx]) > behind:
            lo = last - side * _inner_extension(psegs, jv, rvx, rvz, band)
        if pfocus.shape[0] > 0:
            near = False
            for q in range(pfocus.shape[0]):
                if (rvx - pfocus[q, 0]) ** 2 + (rvz - pfocus[q, 1]) ** 2 <= focus_r * focus_r:
                    near = True
            if not near:
                continue  # a face end away from the features that matter (e.g. a block's outer edge)
        if not outer:
            # an inner run end constrains only a face end that is already near it
            rr_ = math.sqrt(rvx * rvx + rvz * rvz)
            if abs(math.atan2(rvx, rvz) - last) * rr_ > max(2.0 * gate, 5.0 * step * rr_):
                continue
        if nr == -2.0 and gap <= hole_steps * step and gate < EDGE_BREAK_MM:
            # (with a gate wider than an edge break, as a 3 mm scanner's, a break is not seen)
            # the object's own returns go on past the run's end, off its model: an edge break the
            # design lacks (a round or a chamfer, seen down to the grazing limit, which lies within
            # r (1 - sin(max incidence)) of the wall on a round, at a chamfer's foot on it) or the
            # face going on. The sharp edge's face end lies across the beam where they stop: the
            # farthest of them is the last return; nothing is known of the occupancy boundary
            far, kf = _own_reach(idx, side, lab, bp, obo, hole_steps * step, px, pz, psegs, jv, band)
            # the wall at the farthest return's depth lies across the beam where they stop
            wvx, wvz = _wall_point(psegs, jv, rvx, rvz, px[kf], pz[kf], pfocus)
            _bracket_term(Hs, gs, wvx, wvz, far, far + side * step, cx, cz, floor_sd)
            added += 1
            continue
        # the occupancy boundary (outer ends only): the extreme vertex of all edges
        ovx, ovz = rvx, rvz
        if outer:
            bo_best = -1e300
            for j in range(m):
                for k2 in range(2):
                    px_ = psegs[j, 2 * k2]
                    pz_ = psegs[j, 2 * k2 + 1]
                    bb = side * vb[j, k2]
                    if bb > bo_best:
                        bo_best = bb
                        ovx = px_
                        ovz = pz_
        same = abs(ovx - rvx) <= _SAME_VERTEX_MM and abs(ovz - rvz) <= _SAME_VERTEX_MM
        only_return = gap > hole_steps * step or (same and gap > 1.5 * step)
        # the vertex the next hit is compared with: the return boundary when only it is bracketed
        orng = math.sqrt(rvx * rvx + rvz * rvz) if only_return else math.sqrt(ovx * ovx + ovz * ovz)
        if nr >= 0.0 and nr < orng - max(gate, occl):
            if _occluded(bsegs, last, side, step, nxt, nr, orng, max(gate, occl), sight):
                continue  # the next hit lies in front: an occlusion (or its shadow), not this object's edge
        if only_return:
            # rays beyond returned nothing: only the return boundary is known
            _bracket_term(Hs, gs, rvx, rvz, lo, last + side * step, cx, cz, floor_sd)
            added += 1
        elif same:
            _bracket_term(Hs, gs, rvx, rvz, lo, nxt, cx, cz, floor_sd)
            added += 1
        else:
            d = min(step, gap)
            _bracket_term(Hs, gs, rvx, rvz, lo, last + side * d, cx, cz, floor_sd)
            _bracket_term(Hs, gs, ovx, ovz, nxt - side * d, nxt, cx, cz, floor_sd)
            added += 2
    return added
