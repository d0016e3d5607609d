"""The tool frame along the joint (seed eqs 4.37-4.39) and the nozzle-contact correction (seed 4.6).

Tool transformation: the joint's metadata gives the tool frame in the gap frame as a translation and
fixed-axis X, Y, Z angles, R = Rz Ry Rx (4.37), T_gap_tool = [R p; 0 1] (4.38); every tool frame
is T_tool = T_gap,agg T_gap_tool (4.39).

Nozzle contact (seed 4.6, Fig 4.58): the seed rolls the nozzle so that its flat face lies along the
gap opening tangent t (p1 -> p3), centred on the gap. When the gap is narrower than the nozzle, the
face reaches over both workpieces' top surfaces. Where a top surface rises above the extended
tangent (the acute angle between t and the top surface of Fig 4.58), the nozzle cannot reach the
corners: its own corner lands on that surface, the face stands off the other corner and caulk
seeps out sideways (the ridge on the roll specimen). The correction rolls the nozzle about g and
sets its height along the tool axis so that the face rests on the surfaces with no interference and
the least seepage opening: the contacts then lie on the workpiece corner on the obtuse side and on
the nozzle's corner on the acute side. All of this is worked in the gap frame's section plane
(x = third axis, y = n): each workpiece's top surface leaves its fill-side corner at right angles to
its inner leg (a square butt joint).

Clearance model (ours; the seed only names the effect): at a nozzle pose, ``interference`` is how far
the most penetrating surface point under the face lies above the face (> 0: the face cuts into a
workpiece); the seepage ``gap`` of a side is the smallest distance between the face and that
workpiece's top within the face's span (the narrowest point of the channel caulk must pass).

Example::

    from bimadapt.plan.tool import tool_to_gap, tool_frames, correct_nozzle_contact
    T_gap_tool = tool_to_gap([0, 0, 0], [0, 0, 0])            # 4.37-4.38
    T_tool = tool_frames(agg.T_world_gap, T_gap_tool)         # 4.39
    nc = correct_nozzle_contact(agg.T_world_gap, agg.corners_world, nozzle_width_mm=8.0)
    nc.seepage_before_mm, nc.seepage_after_mm                  # clearance along the joint
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..frames import euler_xyz_to_matrix, make_pose

_REACH = 50.0
"""Length of the modelled top surfaces, in nozzle widths (far beyond any face)."""


def tool_to_gap(translation_mm, rotation_deg) -> np.ndarray:
    """Eqs 4.37-4.38: T_gap_tool from a translation (3,) mm and fixed-axis angles (Rot_x, Rot_y,
    Rot_z) (3,) deg, R = Rz Ry Rx. Returns (4, 4) float64."""
    t = np.asarray(translation_mm, dtype=np.float64)
    a = np.asarray(rotation_deg, dtype=np.float64)
    if t.shape != (3,) or a.shape != (3,):
        raise ValueError(f"translation_mm, rotation_deg: expected (3,) each, got {t.shape} and {a.shape}")
    return make_pose(euler_xyz_to_matrix(*a), t)


def tool_frames(T_world_gap, T_gap_tool) -> np.ndarray:
    """Eq 4.39: T_tool = T_gap T_gap_tool. T_world_gap : (N, 4, 4); T_gap_tool : (4, 4). -> (N, 4, 4)."""
    Tg = np.asarray(T_world_gap, dtype=np.float64)
    Tt = np.asarray(T_gap_tool, dtype=np.float64)
    if Tg.ndim != 3 or Tg.shape[1:] != (4, 4) or Tt.shape != (4, 4):
        raise ValueError(f"T_world_gap, T_gap_tool: expected (N, 4, 4) and (4, 4), got {Tg.shape} and {Tt.shape}")
    return Tg @ Tt


def section_corners(T_world_gap, corners_world) -> np.ndarray:
    """(N, 4, 2) corners p1..p4 as (x, y) in each gap frame's section plane, mm.

    T_world_gap : (N, 4, 4); corners_world : (N, 4, 3) mm. The along-joint offset is dropped.
    """
    Tg = np.asarray(T_world_gap, dtype=np.float64)
    c = np.asarray(corners_world, dtype=np.float64)
    if Tg.ndim != 3 or c.shape != (len(Tg), 4, 3):
        raise ValueError(f"corners_world: expected ({len(Tg)}, 4, 3), got shape {c.shape}")
    local = np.einsum("nji,nkj->nki", Tg[:, :3, :3], c - Tg[:, None, :3, 3])  # R^T (c - p)
    return local[..., :2]


def _unit2(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def top_directions(sec) -> tuple[np.ndarray, np.ndarray]:
    """Directions (N, 2) in which the top surfaces of A and B leave p1 and p3, away from the gap:
    perpendicular to the inner legs p2 - p1 and p4 - p3. sec : (N, 4, 2) section corners."""
    p1, p2, p3, p4 = sec[:, 0], sec[:, 1], sec[:, 2], sec[:, 3]
    out = []
    for corner, inner, other in ((p1, p2, p3), (p3, p4, p1)):
        leg = inner - corner
        u = _unit2(np.stack([-leg[:, 1], leg[:, 0]], -1))
        u = np.where((np.einsum("ni,ni->n", u, other - corner) > 0)[:, None], -u, u)
        out.append(u)
    return out[0], out[1]


def rise_deg(sec) -> np.ndarray:
    """(N, 2) angle (deg) by which each top surface (A at p1, B at p3) rises above the extended gap
    tangent, towards the fill side. > 0 is the acute case of Fig 4.58 (the nozzle corner contacts)."""
    uA, uB = top_directions(sec)
    t = _unit2(sec[:, 2] - sec[:, 0])
    n = np.stack([-t[:, 1], t[:, 0]], -1)
    out = []
    for u, t_out in ((uA, -t), (uB, t)):
        out.append(np.degrees(np.arctan2(np.einsum("ni,ni->n", u, n), np.einsum("ni,ni->n", u, t_out))))
    return np.stack(out, -1)


@dataclass(frozen=True, eq=False)
class Clearance:
    """Nozzle-to-surface clearance at N nozzle poses, mm.

    interference : (N,) height of the most penetrating surface point above the face (> 0: collision).
    gap_a, gap_b : (N,) smallest face-to-top distance over workpiece A's / B's top within the face's
        span (NaN when that top is not under the face: the gap is wider than the nozzle).
    """

    interference: np.ndarray
    gap_a: np.ndarray
    gap_b: np.ndarray

    @property
    def seepage(self) -> np.ndarray:
        """(N,) the wider of the two seepage openings, mm."""
        return np.fmax(self.gap_a, self.gap_b)


def _side_heights(corner, u, cos, sin, half):
    """Heights above the face (at height 0) of the ends of a top surface's part within the face span.

    corner, u : (..., 2) the top's corner and direction; cos, sin : (...) of the face's roll (face
    direction e = (cos, sin), normal nu = (-sin, cos)); half : scalar. Returns (lo, hi, covered):
    min and max of nu . q over that part, covered = part non-empty.
    """
    cx, cy, ux, uy = corner[..., 0], corner[..., 1], u[..., 0], u[..., 1]
    xi0 = cos * cx + sin * cy
    dxi = cos * ux + sin * uy
    L = _REACH * 2 * half
    inside = np.abs(xi0) <= half
    with np.errstate(divide="ignore", invalid="ignore"):
        la = (-half - xi0) / dxi
        lb = (half - xi0) / dxi
    moving = np.abs(dxi) > 1e-12
    lmin = np.where(moving, np.minimum(la, lb), np.where(inside, 0.0, np.inf))
    lmax = np.where(moving, np.maximum(la, lb), np.where(inside, L, -np.inf))
    l0, l1 = np.maximum(lmin, 0.0), np.minimum(lmax, L)
    covered = l1 >= l0
    base = cos * cy - sin * cx  # nu . corner
    slope = cos * uy - sin * ux  # nu . u
    y0 = base + slope * np.where(covered, l0, 0.0)
    y1 = base + slope * np.where(covered, l1, 0.0)
    return np.minimum(y0, y1), np.maximum(y0, y1), covered


def nozzle_clearance(sec, nozzle_width_mm: float, roll_deg=0.0, height_mm=None) -> Clearance:
    """Clearance of a flat nozzle face over the workpieces' top surfaces.

    sec : (N, 4, 2) section corners in the gap frame (see ``section_corners``), mm.
    nozzle_width_mm : outer width of the nozzle face, mm.
    roll_deg : (N,) or scalar roll of the face about g from the gap frame's x axis (the seed's pose
        is 0: along t). height_mm : (N,) or scalar height of the face centre along the rolled tool
        axis above the gap centre; None = resting (lifted just clear of interference).
    The face's centre lies on the tool axis through the gap opening centre (origin).
    """
    sec = np.asarray(sec, dtype=np.float64)
    if sec.ndim != 3 or sec.shape[1:] != (4, 2):
        raise ValueError(f"sec: expected (N, 4, 2), got shape {sec.shape}")
    if not nozzle_width_mm > 0:
        raise ValueError(f"nozzle_width_mm: expected > 0, got {nozzle_width_mm}")
    phi = np.radians(np.broadcast_to(np.asarray(roll_deg, dtype=np.float64), sec.shape[:1]))
    return _clearance(sec, 0.5 * nozzle_width_mm, phi, height_mm)


def _surface_tops(sec, half, phi, tops=None):
    """Per face roll: (top, hiA, covA, hiB, covB), the highest surface point under the face and each
    side's highest point and coverage (``_side_heights``); phi (N,) or (N, G) rad."""
    grid = phi.ndim == 2
    cos, sin = np.cos(phi), np.sin(phi)
    uA, uB = tops if tops is not None else top_directions(sec)
    ex = (lambda a: a[:, None, :]) if grid else (lambda a: a)
    p1, p3, uA, uB = ex(sec[:, 0]), ex(sec[:, 2]), ex(uA), ex(uB)
    _, hiA, covA = _side_heights(p1, uA, cos, sin, half)
    _, hiB, covB = _side_heights(p3, uB, cos, sin, half)
    top = np.fmax(np.where(covA, hiA, -np.inf), np.where(covB, hiB, -np.inf))
    return top, hiA, covA, hiB, covB


def _clearance_at(surf, h):
    """Clearance of the face at height h (broadcast to the rolls) over ``_surface_tops`` ``surf``."""
    top, hiA, covA, hiB, covB = surf
    return Clearance(top - h, np.where(covA, h - hiA, np.nan), np.where(covB, h - hiB, np.nan))


def _clearance(sec, half, phi, height_mm, tops=None):
    # phi : (N,) rad, or (N, G) for a grid of rolls per waypoint; tops: top_directions(sec) if known
    surf = _surface_tops(sec, half, phi, tops)
    if height_mm is None:
        h = np.maximum(surf[0], 0.0)
    else:
        h = np.broadcast_to(np.asarray(height_mm, dtype=np.float64), phi.shape)
    return _clearance_at(surf, h)


@dataclass(frozen=True, eq=False)
class NozzleContact:
    """The nozzle-contact correction along a joint (N waypoints).

    roll_deg : (N,) roll about g applied to the gap frame. height_mm : (N,) face height along the
    rolled tool axis above the gap centre. T_world_gap : (N, 4, 4) corrected gap frames (tool
    frames follow with eq 4.39). rise_deg : (N, 2) rise of A's and B's top above the extended
    tangent (> 0: acute, nozzle-corner contact). seepage_before_mm / seepage_after_mm : (N,) the
    widest seepage opening at the seed's pose (face along t, lifted to rest) and after correction.
    interference_before_mm : (N,) how far the seed's commanded pose (face through the corners)
    cuts into a workpiece. covered : (N,) bool, the nozzle spans the gap (False: gap wider than it).
    """

    roll_deg: np.ndarray
    height_mm: np.ndarray
    T_world_gap: np.ndarray
    rise_deg: np.ndarray
    seepage_before_mm: np.ndarray
    seepage_after_mm: np.ndarray
    interference_before_mm: np.ndarray
    covered: np.ndarray


def correct_nozzle_contact(T_world_gap, corners_world, nozzle_width_mm: float, max_roll_deg: float = 30.0,
                           resolution_deg: float = 0.01) -> NozzleContact:
    """Roll and raise the nozzle so that its face rests on both workpieces with the least seepage.

    T_world_gap : (N, 4, 4) aggregated gap frames; corners_world : (N, 4, 3) mm, p1..p4.
    nozzle_width_mm : outer width of the nozzle face (FillSpec.dispenser.nozzle_outer_width_mm).
    max_roll_deg : largest roll correction searched, deg. resolution_deg : roll resolution, deg.
    Where the gap is wider than the nozzle, or no roll improves on the seed's pose, the roll stays 0.
    """
    Tg = np.asarray(T_world_gap, dtype=np.float64)
    sec = section_corners(Tg, corners_world)
    half = 0.5 * float(nozzle_width_mm)
    if not half > 0:
        raise ValueError(f"nozzle_width_mm: expected > 0, got {nozzle_width_mm}")
    N = len(sec)
    tops = top_directions(sec)
    # the seed's pose (roll 0): resting (before) and through the corners (commanded), one surface pass
    surf0 = _surface_tops(sec, half, np.zeros(N), tops)
    before = _clearance_at(surf0, np.maximum(surf0[0], 0.0))
    commanded = _clearance_at(surf0, np.zeros(N))
    covered = np.isfinite(before.gap_a) & np.isfinite(before.gap_b)

    # only a waypoint that seeps at the seed's pose can improve (seepage >= 0): search those alone
    todo = np.flatnonzero(covered & (np.nan_to_num(before.seepage) > 1e-9))
    sub, sub_tops = sec[todo], (tops[0][todo], tops[1][todo])

    def search(centre, span, step):
        grid = centre[:, None] + np.arange(-span, span + step / 2, step)[None, :]
        grid = np.clip(grid, -max_roll_deg, max_roll_deg)
        c = _clearance(sub, half, np.radians(grid), None, sub_tops)
        seep = np.where(np.isfinite(c.seepage), c.seepage, np.inf)
        # least seepage, then the smallest roll among equals
        score = np.round(seep / 1e-9) * 1e-9 + 1e-12 * np.abs(grid)
        return grid[np.arange(len(todo)), np.argmin(score, axis=1)]

    phi = np.zeros(N)
    if len(todo):
        p = search(np.zeros(len(todo)), max_roll_deg, 0.5)
        p = search(p, 0.5, 0.02)
        phi[todo] = search(p, 0.02, resolution_deg)
    searched = phi
    surf = _surface_tops(sec, half, np.radians(phi), tops)
    after = _clearance_at(surf, np.maximum(surf[0], 0.0))
    improves = covered & (after.seepage < before.seepage - 1e-9)
    phi = np.where(improves, phi, 0.0)
    if not np.array_equal(phi, searched):  # a roll fell back to 0: its surfaces change
        surf = _surface_tops(sec, half, np.radians(phi), tops)
        after = _clearance_at(surf, np.maximum(surf[0], 0.0))
    # the resting height (_rest_height): the interference of the face at height 0, floored at 0
    h = np.where(covered, np.maximum(surf[0] - np.zeros(N), 0.0), 0.0)
    # T_gap Rz(phi) Trans(0, h, 0): roll about g, then lift along the rolled tool axis
    c, s = np.cos(np.radians(phi)), np.sin(np.radians(phi))
    M = np.zeros((N, 4, 4))
    M[:, 0, 0], M[:, 0, 1], M[:, 1, 0], M[:, 1, 1] = c, -s, s, c
    M[:, 2, 2] = M[:, 3, 3] = 1.0
    M[:, 0, 3], M[:, 1, 3] = -s * h, c * h
    Tc = Tg @ M
    return NozzleContact(phi, h, Tc, rise_deg(sec), before.seepage, after.seepage,
                         np.maximum(commanded.interference, 0.0), covered)


def _rest_height(sec, half, phi, tops=None):
    """(N,) face height at which a face of roll ``phi`` rests on the surfaces (>= 0)."""
    c = _clearance(sec, half, phi, np.zeros(len(sec)), tops)
    return np.maximum(c.interference, 0.0)
