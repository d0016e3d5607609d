"""Sub-cell refinement: Gauss-Newton (lightly damped, Levenberg-Marquardt style) on point-to-model
distances, with an honest covariance from the Hessian.

The global search (``bnb``, ``grcsm``) is exact only to its cell. Starting from its pose, each
iteration pairs every data point with the closest point of the posed model's edges that the beam
does not meet at grazing incidence (the profiler returns nothing from those), drops points beyond a
gate that shrinks from ``gate_mm`` towards ``gate_sigmas`` * sigma, and solves the normal equations
for a small rotation about the model's centre and a translation.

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
  boundary is known.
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

Covariance: inv(H_points / s^2 + H_brackets + prior), s^2 = max(sigma^2, RSS / (n - 3)), over the
local (dx, dz, dtheta) and mapped to the pose's (x mm, z mm, theta deg). The whole loop is one
compiled kernel; ``use_numba=False`` runs the same code as Python (the reference path).
"""

from __future__ import annotations

import math

import numpy as np

from ..tolerance import TOL
from ._jit import njit
from .options import RefineOptions
from .types import FitResult, Pose2D, check_points, model_segments, no_fit

DEGENERATE = "pose not determined by the points (degenerate geometry)"
"""The message of a fit whose points leave a direction of the pose undetermined (a flat face only)."""

_SAME_VERTEX_MM = TOL.ray_mm
"""Occupancy and return boundaries closer than this are one vertex (a visibility cut can leave a
sliver of a grazing wall, a few 1e-4 mm long, at the edge)."""

EDGE_BREAK_MM = 1.0
"""The largest edge break (a round's radius, a chamfer's leg) the design may lack: the object's own
returns past a face's end, off its model and within this of the face's line, are its edge's returns
(``_own_reach``)."""



@njit
def _normal_equations(px, pz, segs, cx, cz, gate, cos_max_inc, beyond_free=False, beyond_max=0.0):
    """Point-to-segment normal equations. segs (m, 4) posed; returns H (3, 3), g (3,), rss, n_in, labels.

    J_i = -[n_x, n_z, n . perp(q_i - c)] with q_i the closest point of the segments the beam meets
    at less than grazing incidence (|cos| >= cos_max_inc; the sensor returns nothing from the others),
    n the unit normal towards the data point, r_i = |d_i - q_i|; points with r_i > gate get label -1.
    beyond_free : a point past the end of a face (its closest point is the face's end, it lies farther
    along the face than beside it, within the gate beside it and within ``beyond_max`` along it)
    gets label -3 and stays out of H and g: it is a return of the object where the model has no
    face, which the edge brackets use, not a distance to pull on.
    """
    H = np.zeros((3, 3))
    g = np.zeros(3)
    rss = 0.0
    n_in = 0
    m = segs.shape[0]
    lab = np.full(px.shape[0], -1, dtype=np.int64)
    for i in range(px.shape[0]):
        best = 1e300
        bqx = 0.0
        bqz = 0.0
        bj = -1
        bu = 0.0
        for j in range(m):
            ax = segs[j, 0]
            az = segs[j, 1]
            vx = segs[j, 2] - ax
            vz = segs[j, 3] - az
            L2 = vx * vx + vz * vz
            u = ((px[i] - ax) * vx + (pz[i] - az) * vz) / L2
            u_raw = u
            if u < 0.0:
                u = 0.0
            elif u > 1.0:
                u = 1.0
            qx = ax + u * vx
            qz = az + u * vz
            d2 = (px[i] - qx) ** 2 + (pz[i] - qz) ** 2
            if d2 >= best:
                continue
            if cos_max_inc > 0.0:
                qn = math.sqrt((qx * qx + qz * qz) * L2)
                if qn > 0.0 and abs(-vz * qx + vx * qz) < cos_max_inc * qn:
                    continue  # grazing: the sensor returns nothing from this face here
            if d2 < best:
                best = d2
                bqx = qx
                bqz = qz
                bj = j
                bu = u_raw
        r = math.sqrt(best)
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
def _own_reach(idx, side, lab, bp, obo, max_gap, px, pz, psegs, j):
    """Bearing of the farthest of the object's own points outside the gate (label -1) that follow
    return ``idx`` on ``side`` without a hole (``max_gap`` rad) or another object's point between,
    and lie within EDGE_BREAK_MM of the line of face ``j`` (a round or chamfer, or the face going
    on; deeper points are a wall turned into view, whose top is the face's end)."""
    last = bp[idx]
    i = idx + side
    while (0 <= i < bp.shape[0] and lab[i] == -1 and side * (bp[i] - last) <= max_gap
           and abs(_behind_face(psegs, j, px[i], pz[i])) <= EDGE_BREAK_MM):
        k = np.searchsorted(obo, min(last, bp[i]))
        if k < obo.shape[0] and obo[k] < max(last, bp[i]):
            break  # another object's hit between them
        last = bp[i]
        i += side
    return last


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


@njit
def _boundary_vertex(psegs, ret, side, beta, tol):
    """The end vertex of a returning face nearest in bearing to ``beta`` where that face stops on
    ``side`` (its other end lies on the other side and no returning face continues from it).
    Returns (found, x, z, segment index)."""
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
            qx_ = psegs[j, 2 - 2 * e]
            qz_ = psegs[j, 3 - 2 * e]
            bp_ = math.atan2(px_, pz_)
            if side * (bp_ - math.atan2(qx_, qz_)) <= 0.0:
                continue
            shared = False
            for jj in range(m):
                if jj == j or not ret[jj]:
                    continue
                for ee in range(2):
                    if abs(psegs[jj, 2 * ee] - px_) < tol and abs(psegs[jj, 2 * ee + 1] - pz_) < tol:
                        shared = True
            if shared:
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
def _occluded(bsegs, last, side, step, nxt, nr, orng, tol):
    """Whether a next hit (bearing ``nxt`` rad, range ``nr`` mm) nearer than the bracketed vertex
    (range ``orng``) occludes the end at return ``last`` (bearing, rad) on ``side``.

    On the adjacent ray (within 1.5 beam steps), or when it is not a return of a modelled object
    (``bsegs`` (k, 4), posed, within ``tol`` of none of them: an unexpected occluder whose silent
    grazing faces are unknown), it does. Otherwise the first ray past the end, last + side * step,
    returned nothing: it met no face at less than grazing incidence. It was blocked before the
    vertex's depth only if the other objects' expected geometry crosses it nearer than the vertex;
    if not, it reached the vertex's depth unobstructed and the end is the object's own edge.
    """
    if abs(nxt - last) <= 1.5 * step or bsegs.shape[0] == 0:
        return True
    nx_ = nr * math.sin(nxt)
    nz_ = nr * math.cos(nxt)
    if not _explained(bsegs, nx_, nz_, tol):
        return True
    return _ray_blocked(bsegs, last + side * step, orng - tol)


@njit
def _brackets(Hs, gs, lab, bp, obo, oro, psegs, cos_max_inc, cx, cz, step, hole_steps, occl, gate, floor_sd, pfocus,
              focus_r, band, px, pz, behind, bsegs):
    """Bracket terms at every end of the object's runs of returns (see the module docstring).

    bp : (n,) bearings of the object's points, sorted; a run breaks where consecutive inliers are more
    than ``hole_steps`` beam steps apart, or two or more stray points lie between them (other
    objects' hits, unexplained points, its own points outside the gate; a single one is a range
    outlier, not a hole in the face). An inner run end only constrains a face end within
    max(2 gate, 5 steps) of it.
    bsegs : (k, 4) the other objects' expected visible edges, posed (mm), or (0, 4): a nearer next hit
    that they explain, several empty rays beyond the end, does not occlude when the first empty ray
    meets none of them before the bracketed vertex (see ``_occluded``).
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
    added = 0
    for e in range(ne):
        idx = ends_i[e]
        side = ends_s[e]
        outer = e == 0 or e == ne - 1
        last = bp[idx]
        nxt, nr = _next_beyond(idx, side, lab, bp, obo, oro)
        if abs(nxt) > 1e299:
            continue  # the profile ends here: nothing known beyond
        gap = abs(nxt - last)
        found, rvx, rvz, jv = _boundary_vertex(psegs, ret, side, last, 1e-9)
        if not found:
            continue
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
            far = _own_reach(idx, side, lab, bp, obo, hole_steps * step, px, pz, psegs, jv)
            _bracket_term(Hs, gs, rvx, rvz, far, far + side * step, cx, cz, floor_sd)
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
                    bb = side * math.atan2(px_, pz_)
                    if bb > bo_best:
                        bo_best = bb
                        ovx = px_
                        ovz = pz_
        same = abs(ovx - rvx) <= _SAME_VERTEX_MM and abs(ovz - rvz) <= _SAME_VERTEX_MM
        only_return = gap > hole_steps * step or (same and gap > 1.5 * step)
        # the vertex the next hit is compared with: the return boundary when only it is bracketed
        orng = math.sqrt(rvx * rvx + rvz * rvz) if only_return else math.sqrt(ovx * ovx + ovz * ovz)
        if nr >= 0.0 and nr < orng - max(gate, occl):
            if _occluded(bsegs, last, side, step, nxt, nr, orng, max(gate, occl)):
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


@njit
def _refine_kernel(px, pz, bp, obo, oro, segs, P, fp, focus, bsegs):
    """The whole refinement. fp = [cm x, cm z, x0, z0, th0 rad, sigma^2, gate0, shrink, gate floor,
    max iterations, step tol, cos max incidence, brackets 0/1, beam step rad, hole steps, occlusion mm,
    lambda, min inliers, rv max, floor sd, focus radius, edge behind sigmas]; focus (k, 2) model points;
    bsegs (k, 4) the other objects' posed expected edges (see ``_occluded``). Returns (x, z, th rad, cov_local (3, 3), cx, cz, n_in,
    rss, iterations, status) with status 0 ok, 1 too few inliers, 2 singular, 3 undetermined."""
    cmx, cmz, x0, z0, th0, sig2, gate0, shrink, gate_floor = fp[0], fp[1], fp[2], fp[3], fp[4], fp[5], fp[6], fp[7], fp[8]
    max_it, step_tol, cos_max_inc, use_sil, beam_step = int(fp[9]), fp[10], fp[11], fp[12] > 0.5, fp[13]
    hole_steps, occl, lam, min_inl, rv_max, floor_sd = fp[14], fp[15], fp[16], int(fp[17]), fp[18], fp[19]
    focus_r = fp[20]
    behind = fp[21] * math.sqrt(sig2)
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
        H, g, rss, n_in, lab = _normal_equations(px, pz, psegs, cx, cz, gate, cos_max_inc, use_sil, gate0)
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
            _brackets(Hs, gs, lab, bp, obo, oro, psegs, cos_max_inc, cx, cz, beam_step, hole_steps, occl, gate,
                      floor_sd, pfocus, focus_r, gate_floor, px, pz, behind, bsegs)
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
            ng = gate * shrink
            rs = 3.0 * math.sqrt(rss / max(n_in, 1))
            if rs > ng:
                ng = rs
            if ng < gate_floor:
                ng = gate_floor
            gate = ng


def normal_equations(points, segs, centre, gate, max_incidence_deg=None, use_numba=True):
    """(H (3, 3), g (3,), rss mm^2, n_in, labels (n,)) of points (n, 2) against posed segs (m, 4).

    labels : index of the paired segment, -1 for a point beyond ``gate`` mm. Segments the beam meets
    beyond ``max_incidence_deg`` from their normal are not paired with.
    """
    f = _normal_equations if use_numba else _normal_equations.py
    p = np.ascontiguousarray(points, dtype=np.float64)
    cm = 0.0 if max_incidence_deg is None else math.cos(math.radians(max_incidence_deg))
    return f(p[:, 0].copy(), p[:, 1].copy(), np.ascontiguousarray(segs, dtype=np.float64), float(centre[0]),
             float(centre[1]), float(gate), cm)


class PreparedModel:
    """A model's segments (m, 4) mm, box centre (2,) and radius, made once and reused per profile."""

    __slots__ = ("segs", "cm", "rv_max")

    def __init__(self, lines):
        segs = model_segments([np.asarray(l, dtype=np.float64) for l in lines])
        if len(segs) == 0:
            raise ValueError("lines: no segment of non-zero length")
        verts = np.vstack([segs[:, :2], segs[:, 2:]])
        self.segs = np.ascontiguousarray(segs)
        self.cm = 0.5 * (verts.min(axis=0) + verts.max(axis=0))
        self.rv_max = max(float(np.max(np.hypot(verts[:, 0] - self.cm[0], verts[:, 1] - self.cm[1]))), 1.0)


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
           others_sorted: bool = False, focus=None, focus_radius_mm: float = 10.0, blockers=None) -> FitResult:
    """Refine the pose mapping a model onto data.

    lines : list of (k, 2) float polylines, mm, the model's expected visible edges (design frame), or
        a PreparedModel of them. points : (n, 2) float, mm, sensor plane, the points of this model.
    initial : Pose2D, the start. others : (k, 2) float, mm, the profile's remaining points (for the
        edge brackets) or None; ``others_sorted`` says they are already in bearing order.
    prior_sigma : None, or (3,) sigmas (mm, mm, deg) of a Gaussian prior at ``initial`` (e.g. the
        search's cell): directions the points do not determine then stay at the search's pose, and the
        covariance says how well they are known.
    beam_step : the profile's bearing step (rad); None = the median step of ``points``.
    focus : None, or (k, 2) model points (mm, design frame; e.g. the joint's corners): the edge
        brackets then act only on face ends within ``focus_radius_mm`` of them, so that a workpiece
        whose far edge is not as designed (a block of another width) cannot drag the joint's edge.
    blockers : None, or list of (k, 2) float polylines, mm, sensor plane: the other objects' expected
        visible edges at the scene pose. A nearer hit that they explain, lying several empty rays
        beyond an end, then occludes that end only if the first empty ray meets them in front of the
        bracketed vertex; None = every nearer next hit occludes.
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
    foc = np.zeros((0, 2)) if focus is None else np.ascontiguousarray(np.asarray(focus, dtype=np.float64).reshape(-1, 2))
    bl = np.zeros((0, 4)) if blockers is None else np.ascontiguousarray(
        model_segments([np.asarray(l, dtype=np.float64) for l in blockers]))
    return refine_arrays(prep, px, pz, bp, obo, oro, beam_step, initial, static_params(options, focus_radius_mm), P,
                         foc, method, use_numba, bl)


def prior_matrix(prior_sigma) -> np.ndarray:
    """(3, 3) information matrix of a prior with sigmas (mm, mm, deg) over the local (dx, dz, dtheta rad)."""
    if prior_sigma is None:
        return _ZERO33
    sig = np.array([prior_sigma[0], prior_sigma[1], math.radians(prior_sigma[2])])
    return np.diag(1.0 / np.maximum(sig, 1e-12) ** 2)


def static_params(options: RefineOptions, focus_radius_mm: float = 10.0) -> np.ndarray:
    """The kernel's parameter vector (22,) with the per-call slots (model centre, start pose, beam
    step, model radius) left at 0; made once per options and reused."""
    cos_max = 0.0 if options.max_incidence_deg is None else math.cos(math.radians(options.max_incidence_deg))
    return np.array([0.0, 0.0, 0.0, 0.0, 0.0, options.sigma_mm ** 2, options.gate_mm, options.gate_shrink,
                     options.gate_sigmas * options.sigma_mm, options.max_iterations, options.step_tol, cos_max,
                     1.0 if options.silhouettes else 0.0, 0.0, options.hole_steps, options.occlusion_mm,
                     options.lambda0, options.min_inliers, 0.0, TOL.length_mm, focus_radius_mm,
                     options.edge_behind_sigmas])


def refine_arrays(prep: PreparedModel, px, pz, bp, obo, oro, beam_step: float, initial: Pose2D, fp_static,
                  P, focus, method: str = "refine", use_numba: bool = True, blockers=None) -> FitResult:
    """``refine`` on prepared arrays, for callers that run it per profile (no checks, no copies).

    px, pz, bp : (n,) contiguous float64 x, z (mm) and bearings (rad) of the object's points in
    bearing order; obo, oro : (k,) bearings (rad, sorted) and ranges (mm) of the profile's other points;
    fp_static : ``static_params(options)``; P : ``prior_matrix``; focus : (q, 2) model points;
    blockers : None or (k, 4) contiguous float64 segments, mm, the other objects' posed expected edges.
    """
    n = px.shape[0]
    min_inl = int(fp_static[17])
    if n < min_inl:
        return no_fit(method, n, f"{n} points, fewer than {min_inl}", initial)
    fp = fp_static.copy()
    fp[0], fp[1], fp[2], fp[3], fp[4] = prep.cm[0], prep.cm[1], initial.x, initial.z, math.radians(initial.theta)
    fp[13], fp[18] = beam_step, prep.rv_max
    kern = _refine_kernel if use_numba else _refine_kernel.py
    bl = _NO_SEGS if blockers is None else blockers
    x, z, th, cov_local, cx, cz, n_in, rss, it, status = kern(px, pz, bp, obo, oro, prep.segs, P, fp, focus, bl)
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
