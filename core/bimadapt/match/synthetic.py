"""Seeded synthetic profiles for the matchers' tests and benchmark (not the product's simulator,
which is ``sense/simulate.py``): polygons ray-cast from the sensor origin, range noise along the beam.

The Gocator-like specimen: two blocks 100 mm wide and 15 mm thick with a 4 mm gap (seed 4.4.3: a
joint 4 mm wide, 15 mm deep, specimens 200 mm wide), top faces 500 mm from the sensor, a backing
plate closing the gap, beams at ~0.22 mm spacing on the top faces (the Gocator 2350 at 500 mm).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .types import Pose2D


def raycast(bearings_deg, polylines, max_range_mm: float = 1e9, max_incidence_deg: float = 90.0) -> np.ndarray:
    """First hits (m, 2) mm of rays from the origin at bearings (m,) deg (0 = +z, positive towards +x)
    on polylines (list of (k, 2) mm); NaN rows where a ray hits nothing or meets the surface more
    obliquely than ``max_incidence_deg`` from its normal (no return)."""
    b = np.radians(np.asarray(bearings_deg, dtype=np.float64))
    dx, dz = np.sin(b), np.cos(b)
    segs = np.vstack([np.hstack([p[:-1], p[1:]]) for p in polylines])
    ax, az, ex, ez = (segs[:, i][None, :] for i in range(4))
    sx, sz = ex - ax, ez - az
    den = dx[:, None] * sz - dz[:, None] * sx
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (ax * sz - az * sx) / den  # range along the ray
        u = (ax * dz[:, None] - az * dx[:, None]) / den  # position along the segment
    ok = (np.abs(den) > 1e-12) & (t > 0) & (u >= 0) & (u <= 1) & (t < max_range_mm)
    t = np.where(ok, t, np.inf)
    jmin = np.argmin(t, axis=1)
    tmin = t[np.arange(len(b)), jmin]
    hit = np.isfinite(tmin)
    L = np.hypot(sx[0, jmin], sz[0, jmin])
    cos_inc = np.abs(dx * sz[0, jmin] - dz * sx[0, jmin]) / np.where(L > 0, L, 1.0)
    hit &= cos_inc >= np.cos(np.radians(max_incidence_deg)) - 1e-12
    out = np.full((len(b), 2), np.nan)
    out[hit, 0] = tmin[hit] * dx[hit]
    out[hit, 1] = tmin[hit] * dz[hit]
    return out


@dataclass(frozen=True)
class SpecimenProfile:
    """One synthetic profile: points (n, 2) mm, the expected model (dict id -> polylines, design),
    the true poses (dict id -> Pose2D mapping the design onto the scan) and the true corners."""

    points: np.ndarray
    model: dict
    truth: dict
    gap_mm: float
    corners_true: dict


def specimen_design(gap_mm=4.0, width_mm=100.0, depth_mm=15.0, standoff_mm=500.0):
    """Designed outlines: closed rectangles of blocks 'A' (left) and 'B' (right) and the backing's line;
    and the expected visible edges (the decomposition's output) per object."""
    g = gap_mm / 2.0
    top, bot = standoff_mm, standoff_mm + depth_mm
    A = np.array([[-g - width_mm, top], [-g, top], [-g, bot], [-g - width_mm, bot], [-g - width_mm, top]])
    B = np.array([[g, bot], [g, top], [g + width_mm, top], [g + width_mm, bot], [g, bot]])
    backing = np.array([[-g - width_mm, bot + 0.0], [g + width_mm, bot]])
    visible = {"A": [A[:3].copy()], "B": [B[:3].copy()], "backing": [np.array([[-g, bot], [g, bot]])]}
    return {"A": A, "B": B, "backing": backing}, visible


def specimen_profile(rng: np.random.Generator, scene_error: Pose2D = Pose2D(), block_sigma_mm: float = 0.3,
                     block_sigma_deg: float = 0.3, sigma_mm: float = 0.02, spacing_mm: float = 0.22,
                     gap_mm: float = 4.0, standoff_mm: float = 500.0, half_width_mm: float = 115.0,
                     backing: bool = True, extra=None, max_incidence_deg: float = 80.0) -> SpecimenProfile:
    """A seeded Gocator-like profile of the two-block specimen.

    scene_error : pose of the whole as-built scene relative to the design (the robot's belief error).
    Each block additionally moves by N(0, block_sigma) about its gap corner. extra : further
    polylines (mm) in the scene that the model does not expect (e.g. a cable).
    """
    outlines, visible = specimen_design(gap_mm, standoff_mm=standoff_mm)
    truth, polys, corners = {}, [], {}
    for oid, corner in (("A", np.array([-gap_mm / 2, standoff_mm])), ("B", np.array([gap_mm / 2, standoff_mm]))):
        dth = rng.normal(0.0, block_sigma_deg)
        dt = rng.normal(0.0, block_sigma_mm, 2)
        local = Pose2D(*(corner + dt - Pose2D(0, 0, dth).R @ corner), dth)  # rotate about the corner, then shift
        truth[oid] = scene_error.compose(local)
        polys.append(truth[oid].apply(outlines[oid]))
        corners[oid] = truth[oid].apply(corner[None])[0]
    truth["backing"] = scene_error
    if backing:
        polys.append(scene_error.apply(outlines["backing"]))
    if extra:
        polys.extend(extra)
    xs = np.arange(-half_width_mm, half_width_mm, spacing_mm) + rng.uniform(0, spacing_mm)
    bearings = np.degrees(np.arctan2(xs, standoff_mm))
    hits = raycast(bearings, polys, max_incidence_deg=max_incidence_deg)
    hits = hits[np.all(np.isfinite(hits), axis=1)]
    r = np.hypot(hits[:, 0], hits[:, 1])
    noisy = hits * ((r + rng.normal(0.0, sigma_mm, len(r))) / r)[:, None]
    return SpecimenProfile(noisy, visible, truth, gap_mm, corners)


def sample_lines(lines, spacing_mm: float) -> np.ndarray:
    """Points (m, 2) mm along polylines (list of (k, 2) mm) at about ``spacing_mm``, ends excluded."""
    out = []
    for pl in lines:
        pl = np.asarray(pl, dtype=np.float64)
        for a, b in zip(pl[:-1], pl[1:]):
            n = int(np.hypot(*(b - a)) / spacing_mm) + 1
            u = np.linspace(0, 1, n, endpoint=False)
            out.append(a + u[:, None] * (b - a))
    return np.vstack(out)


def small_problem(rng: np.random.Generator, noise_mm: float = 0.2, spread: float = 4.0):
    """A seeded small matching problem: a notched profile (one object, list of one (6, 2) polyline,
    mm), a random true pose (|x|, |z| mm and |theta| deg below ``spread``) and noisy points of it."""
    lines = [np.array([[-20, 100], [0, 100], [0, 110], [5, 110], [5, 100], [25, 100]], float)
             + rng.normal(0, 0.5, (6, 2))]
    true = Pose2D(rng.uniform(-spread, spread), rng.uniform(-spread, spread), rng.uniform(-spread, spread))
    pts = sample_lines(lines, 0.7)
    pts = true.apply(pts) + rng.normal(0, noise_mm, pts.shape)
    return lines, true, pts
