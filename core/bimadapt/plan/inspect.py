"""Post-fill inspection: the deposited cross-section from scans before and after filling.

A rescan after filling sees the fill's upper surface where the first scan saw the surface the fill
rests on (the backer, or the gap bottom). Per profile, the deposited cross-sectional area is the
area between the two surfaces, integrated across the gap opening and ``margin_mm`` beyond it on
either side (so that caulk spread over the workpiece tops, an over-fill, counts). Both scans are
taken into the gap frame's section plane (x across, y = n towards the fill side) of the plan.

Surfaces seen by a profiler are depth maps: y as a function of x. The walls of a square gap are
vertical and invisible from above, so each scan's surface is interpolated separately on the three
stretches [left margin, gap, right margin] split at the gap opening corners, and held constant to
each stretch's ends; interpolating across a wall would lean it over one point spacing and bias the
area by about half the spacing times the depth per wall.

What a rescan cannot see is what lies under the fill's surface: a void below a bridged fill, or the
narrow slits beside a rod that nearly fills a gap (the seed's validation: a 4.05 mm square rod in a
4.10 mm gap, whose 2 x 0.025 mm side slits count as filled, a bias of 0.05 x 4.05 = 0.20 mm^2).

``caulk_section`` simulates a deposited fill as a section polygon (flush, under-filled or
over-filled with a bead) for simulated rescans (bimadapt.sense.simulate over lofted meshes).

Example::

    from bimadapt.plan.inspect import inspect_fill
    ins = inspect_fill(scan_before, scan_after, plan)        # scans: bimadapt.sense.scanfile.Scan
    ins.area_mm2, ins.area_error_mm2, ins.volume_error_pct
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..frames import invert


@dataclass(frozen=True)
class InspectOptions:
    """How the deposit is measured (all our choices; the seed gives no method).

    margin_mm: how far beyond each gap opening corner the deposit is integrated (over-fill on the
        workpiece tops); default 3 mm, beyond the seed's 8 mm nozzle's reach over a 4 mm gap.
    wall_guard_mm: points within this distance of a gap opening corner are ignored on both sides
        of it, so that a point of a top that the robot's repeatability (0.01 deg at 500 mm is
        0.09 mm) shifts into the gap does not lean the wall; default 0.3 mm.
    reference_mm: width of the strip beyond each margin, on the unchanged workpiece tops, on which
        the rescan is levelled to the first scan (the median height offset is removed); 0 = none.
        Default 5 mm.
    """

    margin_mm: float = 3.0
    wall_guard_mm: float = 0.3
    reference_mm: float = 5.0

    def __post_init__(self):
        for k in ("margin_mm", "wall_guard_mm", "reference_mm"):
            if not getattr(self, k) >= 0:
                raise ValueError(f"{k}: expected >= 0, got {getattr(self, k)}")


def to_section(points_xz, T_world_sensor, T_world_gap) -> np.ndarray:
    """Profile points (n, 2) (x, z) mm of a scan plane as (n, 2) (x, y) in a gap frame's section
    plane (the along-joint coordinate dropped). T_world_sensor, T_world_gap : (4, 4)."""
    p = np.asarray(points_xz, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"points_xz: expected (n, 2), got shape {p.shape}")
    T = invert(T_world_gap) @ np.asarray(T_world_sensor, dtype=np.float64)
    return p[:, :1] * T[:2, 0] + p[:, 1:] * T[:2, 2] + T[:2, 3]


def _stretch_integral(pts, a, b):
    """Integral over [a, b] of the piecewise-linear surface through the points of ``pts`` (n, 2) that
    fall in [a, b], held constant beyond the extreme ones; NaN when none falls there."""
    if b <= a:
        return 0.0
    sel = pts[(pts[:, 0] >= a) & (pts[:, 0] <= b)]
    if len(sel) == 0:
        return np.nan
    sel = sel[np.argsort(sel[:, 0], kind="stable")]
    x = np.concatenate([[a], sel[:, 0], [b]])
    y = np.concatenate([[sel[0, 1]], sel[:, 1], [sel[-1, 1]]])
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(x)))


def _level_offset(before, after, lo, hi, width):
    """Median height of ``after`` minus ``before`` on the reference strips [lo - width, lo] and
    [hi, hi + width]; 0 when a scan has no point there."""
    def strip(p):
        return p[((p[:, 0] >= lo - width) & (p[:, 0] <= lo)) | ((p[:, 0] >= hi) & (p[:, 0] <= hi + width)), 1]

    sb, sa = strip(before), strip(after)
    return float(np.median(sa) - np.median(sb)) if len(sa) and len(sb) else 0.0


def deposited_area(before, after, x_left: float, x_right: float, margin_mm: float = 3.0,
                   wall_guard_mm: float = 0.3, reference_mm: float = 0.0) -> float:
    """Area (mm^2) between the surfaces ``after`` and ``before``, each (n, 2) (x, y) section points
    (y towards the fill side), over [x_left - margin, x_right + margin], split at the gap opening
    corners x_left < x_right; points within ``wall_guard_mm`` of a corner are ignored; with
    ``reference_mm`` > 0 the rescan is first levelled on the strips of that width beyond the margins.
    NaN when a scan has no point on a stretch (nothing to compare)."""
    b, a = np.asarray(before, dtype=np.float64), np.asarray(after, dtype=np.float64)
    for name, v in (("before", b), ("after", a)):
        if v.ndim != 2 or v.shape[1] != 2:
            raise ValueError(f"{name}: expected (n, 2), got shape {v.shape}")
    if not x_right > x_left:
        raise ValueError(f"x_left, x_right: need x_left < x_right, got {x_left}, {x_right}")
    lo, hi = x_left - margin_mm, x_right + margin_mm
    if reference_mm > 0:
        a = a - [0.0, _level_offset(b, a, lo, hi, reference_mm)]
    if wall_guard_mm > 0:
        def guarded(p):
            return p[(np.abs(p[:, 0] - x_left) > wall_guard_mm) & (np.abs(p[:, 0] - x_right) > wall_guard_mm)]
        a, b = guarded(a), guarded(b)
    edges = (lo, x_left, x_right, hi)
    total = 0.0
    for e0, e1 in zip(edges[:-1], edges[1:]):
        total += _stretch_integral(a, e0, e1) - _stretch_integral(b, e0, e1)
    return total


@dataclass(frozen=True, eq=False)
class Inspection:
    """Deposited fill against the plan.

    area_mm2 : (N,) deposited cross-section normal to the path per profile (NaN: not measurable).
    planned_area_mm2 : (N,) the plan's section area. area_error_mm2 : (N,) deposited - planned.
    volume_mm3, planned_volume_mm3: along the plan's segments (trapezoid over the path steps);
    volume_error_pct: 100 (deposited - planned) / planned.
    """

    area_mm2: np.ndarray
    planned_area_mm2: np.ndarray
    area_error_mm2: np.ndarray
    volume_mm3: float
    planned_volume_mm3: float
    volume_error_pct: float


def inspect_fill(scan_before, scan_after, plan, options: InspectOptions | None = None) -> Inspection:
    """Deposited area per profile and the volume error of a filled joint.

    scan_before, scan_after : bimadapt.sense.scanfile.Scan (or anything with ``poses`` (N, 4, 4) and
    ``profile(i)`` (n, 2)) with one profile per plan waypoint, before and after filling.
    plan : FillPlan (planner.py); its gap frames, widths, section areas and segments are used.
    """
    o = options or InspectOptions()
    N = plan.n
    for name, sc in (("scan_before", scan_before), ("scan_after", scan_after)):
        if len(sc.poses) != N:
            raise ValueError(f"{name}: expected {N} profiles (one per waypoint), got {len(sc.poses)}")
    area = np.full(N, np.nan)
    for i in range(N):
        Tg = plan.T_world_gap[i]
        if not np.all(np.isfinite(Tg)):
            continue
        half = 0.5 * plan.width_mm[i]
        b = to_section(scan_before.profile(i), scan_before.poses[i], Tg)
        a = to_section(scan_after.profile(i), scan_after.poses[i], Tg)
        if len(a) and len(b):
            area[i] = deposited_area(b, a, -half, half, o.margin_mm, o.wall_guard_mm, o.reference_mm)
    planned = np.asarray(plan.section_area_mm2, dtype=np.float64)
    vol = pvol = 0.0
    for s0, s1 in plan.segments:
        c = plan.T_world_gap[s0:s1, :3, 3]
        steps = np.linalg.norm(np.diff(c, axis=0), axis=1)
        ar, pl = area[s0:s1], planned[s0:s1]
        good = np.isfinite(ar[:-1]) & np.isfinite(ar[1:])
        vol += float(np.sum((steps * 0.5 * (ar[:-1] + ar[1:]))[good]))
        pvol += float(np.sum((steps * 0.5 * (pl[:-1] + pl[1:]))[good]))
    err = 100.0 * (vol - pvol) / pvol if pvol > 0 else np.nan
    return Inspection(area, planned, area - planned, vol, pvol, err)


def caulk_section(width_mm: float, area_mm2: float, backer_depth_mm: float, spread_mm: float = 1.0,
                  points: int = 33) -> np.ndarray:
    """Section polygon (k, 2) (x, y) mm of deposited caulk in a square gap, gap frame (opening centre
    at the origin, y towards the fill side), resting on a backer ``backer_depth_mm`` below the opening.

    area_mm2 below the flush amount (width x backer depth): under-fill, a level surface below the
    opening. Above it: over-fill, the flush fill plus a parabolic bead over the opening that spreads
    ``spread_mm`` onto each workpiece top and holds the extra area. Counter-clockwise vertices.
    """
    w, d = float(width_mm), float(backer_depth_mm)
    if not (w > 0 and d > 0 and area_mm2 > 0):
        raise ValueError("width_mm, area_mm2, backer_depth_mm: expected > 0")
    h = 0.5 * w
    flush = w * d
    if area_mm2 <= flush:
        top = -d + area_mm2 / w
        return np.array([[-h, -d], [h, -d], [h, top], [-h, top]])
    span = h + spread_mm
    bead_h = 1.5 * (area_mm2 - flush) / (2.0 * span)  # parabola area = 2/3 * base * height
    xs = np.linspace(span, -span, points)
    shape = 1.0 - (xs / span) ** 2
    bead_h *= (2.0 / 3.0 * 2.0 * span) / float(np.sum(0.5 * (shape[1:] + shape[:-1]) * -np.diff(xs)))  # exact polygon area
    bead = np.column_stack([xs, bead_h * shape])
    ring = [np.array([[-h, -d], [h, -d], [h, 0.0]])]
    if spread_mm > 0:
        ring.append(np.array([[span, 0.0]]))
    ring.append(bead[1:-1])
    if spread_mm > 0:
        ring.append(np.array([[-span, 0.0]]))
    ring.append(np.array([[-h, 0.0]]))
    return np.vstack(ring)
