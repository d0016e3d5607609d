"""Calibration artefacts: objects of known geometry that the profiler scans to calibrate the cell.

A precision sphere is the primary artefact: its surface is the same from every direction, so any
flange pose that puts the laser line across it gives a usable profile, and only its centre (3
numbers) is unknown besides the hand-eye transform. Precision spheres (grade G10 and better, ISO
3290) are round to a micrometre, far below the profiler's noise. A matte finish (sandblasted
ceramic or steel, or a painted ball) is needed for a laser triangulation sensor.

Two alternatives for a cell without a sphere: a **step block** (two parallel faces ``h`` apart
joined by a riser; ground blocks are flat to a micrometre) and a **plate with a hole** (a flat plate
of thickness ``t`` with a bored through hole of diameter ``d``). Each is described by its section, a
polyline in (u, z) of its artefact frame (z up out of the top face): the step block is that
section extruded along x (u = y; the block's ends are not scanned, so a shift along x is not
observable), the plate is it revolved about z (u = the distance from the hole's axis; a turn about
z is not observable). Besides the hand-eye transform the calibration estimates the artefact's pose
(3 numbers for the sphere, 5 for the others: ``free_axes``).

Spec strings (CLI and scan metadata): ``sphere:d=50`` (diameter in mm), ``step:h=20`` (step
height), ``plate:d=30,t=10`` (hole diameter, plate thickness).

Example::

    from bimadapt.sense.artefact import parse_artefact
    sphere = parse_artefact("sphere:d=50")
    sphere.radius_mm                      # 25.0
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import BimAdaptError
from ..frames import rotvec_matrix
from .profiler import ProfilerSpec


class ArtefactSpecError(BimAdaptError):
    """An artefact spec (``sphere:d=50``) that is malformed or names an unknown artefact."""


@dataclass(frozen=True)
class Sphere:
    """A precision sphere. diameter_mm : its nominal diameter, mm."""

    diameter_mm: float

    def __post_init__(self):
        if not (math.isfinite(self.diameter_mm) and self.diameter_mm > 0):
            raise ValueError(f"diameter_mm: expected a positive finite diameter, got {self.diameter_mm}")

    @property
    def radius_mm(self) -> float:
        return 0.5 * self.diameter_mm

    @property
    def scale_mm(self) -> float:
        return self.radius_mm

    @property
    def spec(self) -> str:
        """The spec string that parse_artefact reads back."""
        return f"sphere:d={self.diameter_mm:g}"

    def signed_distance(self, points, centre) -> np.ndarray:
        """(n,) mm: distance of points (n, 3) mm from the surface of the sphere at ``centre`` (3,)."""
        return np.linalg.norm(np.asarray(points, float) - np.asarray(centre, float), axis=-1) - self.radius_mm

    def intersect(self, origins, directions, centre):
        """First hits of rays (n, 3) origins and unit directions on the sphere at ``centre`` (3,).

        Returns (t (n,) mm, nan for a miss; normals (n, 3) outward unit normals at the hits).
        """
        o = np.asarray(origins, float) - np.asarray(centre, float)
        d = np.asarray(directions, float)
        b = np.einsum("ij,ij->i", o, d)
        c = np.einsum("ij,ij->i", o, o) - self.radius_mm**2
        disc = b * b - c
        with np.errstate(invalid="ignore"):
            t = -b - np.sqrt(disc)
        t = np.where((disc > 0) & (t > 0), t, np.nan)
        hit = o + t[:, None] * d
        n = hit / self.radius_mm
        return t, n

    def intersect_local(self, o, d):
        """First hits of rays in the artefact frame (the sphere's centre at the origin)."""
        return self.intersect(o, d, np.zeros(3))

    # the shared artefact interface (bimadapt.sense.handeye): the sphere's frame is its centre
    free_axes = (True, True, True, False, False, False)
    """Which of the artefact pose's (tx, ty, tz, wx, wy, wz) the calibration estimates."""

    size_name = "diameter"

    @property
    def size_mm(self) -> float:
        """The dimension checked against the nominal one (the diameter)."""
        return self.diameter_mm

    def local_distance(self, q, size=None):
        """(signed distance (n,) mm, gradient (n, 3)) of points q (n, 3) in the artefact frame."""
        r = 0.5 * (self.diameter_mm if size is None else size)
        d = np.linalg.norm(q, axis=1)
        return d - r, q / np.where(d > 0, d, 1.0)[:, None]

    def edge_distance(self, q):
        """(n,) mm: distance of points q (n, 3) from the artefact's edges (a sphere has none: inf)."""
        return np.full(len(q), np.inf)


_FAR = 1e6


def _section_distance(u, z, poly):
    """Signed distance (n,) and its gradient (n, 2) in (u, z) of points from the polyline ``poly``
    (m, 2), the material on its right-hand side (positive outside the material)."""
    best = np.full(len(u), np.inf)
    sd = np.zeros(len(u))
    g = np.zeros((len(u), 2))
    P = np.column_stack([u, z])
    for a, b in zip(poly[:-1], poly[1:]):
        ab = b - a
        L2 = float(ab @ ab)
        s = np.clip(((P - a) @ ab) / L2, 0.0, 1.0)
        c = a + s[:, None] * ab
        dv = P - c
        dist = np.linalg.norm(dv, axis=1)
        left = np.array([-ab[1], ab[0]]) / math.sqrt(L2)  # outward normal
        side = np.where(dv @ left >= 0, 1.0, -1.0)
        gi = np.where((dist > 1e-9)[:, None] & ((s <= 0) | (s >= 1))[:, None],
                      dv / np.where(dist > 1e-9, dist, 1.0)[:, None] * side[:, None], left)
        nearer = dist < best
        best = np.where(nearer, dist, best)
        sd = np.where(nearer, side * dist, sd)
        g = np.where(nearer[:, None], gi, g)
    return sd, g


@dataclass(frozen=True)
class StepBlock:
    """A step block. height_mm : the step between its two parallel faces, mm.

    Artefact frame: z up; the lower face z = 0 for y < 0, the upper face z = h for y > 0, the
    riser y = 0 facing -y; the step's edge along x.
    """

    height_mm: float
    free_axes = (False, True, True, True, True, True)
    size_name = "step height"

    def __post_init__(self):
        if not (math.isfinite(self.height_mm) and self.height_mm > 0):
            raise ValueError(f"height_mm: expected a positive finite step height, got {self.height_mm}")

    @property
    def size_mm(self) -> float:
        return self.height_mm

    @property
    def scale_mm(self) -> float:
        """The feature's size that the pose plan spreads its views over."""
        return self.height_mm

    @property
    def spec(self) -> str:
        return f"step:h={self.height_mm:g}"

    def local_distance(self, q, size=None):
        h = self.height_mm if size is None else size
        poly = np.array([[-_FAR, 0.0], [0.0, 0.0], [0.0, h], [_FAR, h]])
        sd, g = _section_distance(q[:, 1], q[:, 2], poly)
        return sd, np.column_stack([np.zeros(len(q)), g[:, 0], g[:, 1]])

    def edge_distance(self, q):
        """(n,) mm: distance of points q (n, 3) from the step's two edges (the riser's top and foot)."""
        return np.hypot(q[:, 1], np.minimum(np.abs(q[:, 2]), np.abs(q[:, 2] - self.height_mm)))

    def intersect_local(self, o, d):
        """First hits (t (n,), nan for a miss; outward normals (n, 3)) of rays in the artefact frame."""
        h = self.height_mm
        with np.errstate(divide="ignore", invalid="ignore"):
            t0 = -o[:, 2] / d[:, 2]
            t1 = (h - o[:, 2]) / d[:, 2]
            tr = -o[:, 1] / d[:, 1]
        y0, y1 = o[:, 1] + t0 * d[:, 1], o[:, 1] + t1 * d[:, 1]
        zr = o[:, 2] + tr * d[:, 2]
        cand = np.column_stack([np.where(y0 < 0, t0, np.nan), np.where(y1 > 0, t1, np.nan),
                                np.where((zr > 0) & (zr < h) & (d[:, 1] > 0), tr, np.nan)])
        cand = np.where(cand > 1e-9, cand, np.nan)
        normals = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
        return _first(cand, normals)


@dataclass(frozen=True)
class PlateWithHole:
    """A plate with a bored through hole. hole_diameter_mm, thickness_mm : mm.

    Artefact frame: z up, the top face z = 0, the hole's axis along z through the origin.
    """

    hole_diameter_mm: float
    thickness_mm: float
    free_axes = (True, True, True, True, True, False)
    size_name = "hole diameter"

    def __post_init__(self):
        for k in ("hole_diameter_mm", "thickness_mm"):
            v = getattr(self, k)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{k}: expected a positive finite size, got {v}")

    @property
    def size_mm(self) -> float:
        return self.hole_diameter_mm

    @property
    def scale_mm(self) -> float:
        return 0.5 * self.hole_diameter_mm

    @property
    def spec(self) -> str:
        return f"plate:d={self.hole_diameter_mm:g},t={self.thickness_mm:g}"

    def local_distance(self, q, size=None):
        R = 0.5 * (self.hole_diameter_mm if size is None else size)
        poly = np.array([[R, -self.thickness_mm], [R, 0.0], [_FAR, 0.0]])
        rho = np.hypot(q[:, 0], q[:, 1])
        sd, g = _section_distance(rho, q[:, 2], poly)
        c = np.where(rho > 0, q[:, 0] / np.where(rho > 0, rho, 1.0), 1.0)
        s = np.where(rho > 0, q[:, 1] / np.where(rho > 0, rho, 1.0), 0.0)
        return sd, np.column_stack([g[:, 0] * c, g[:, 0] * s, g[:, 1]])

    def edge_distance(self, q):
        """(n,) mm: distance of points q (n, 3) from the hole's rims (top and bottom)."""
        R = 0.5 * self.hole_diameter_mm
        rho = np.hypot(q[:, 0], q[:, 1])
        return np.hypot(rho - R, np.minimum(np.abs(q[:, 2]), np.abs(q[:, 2] + self.thickness_mm)))

    def intersect_local(self, o, d):
        R, T = 0.5 * self.hole_diameter_mm, self.thickness_mm
        with np.errstate(divide="ignore", invalid="ignore"):
            t0 = -o[:, 2] / d[:, 2]
            a = d[:, 0] ** 2 + d[:, 1] ** 2
            b = o[:, 0] * d[:, 0] + o[:, 1] * d[:, 1]
            c = o[:, 0] ** 2 + o[:, 1] ** 2 - R * R
            tw = (-b + np.sqrt(b * b - a * c)) / a  # leaving the bore: the wall seen from inside
        h0 = o[:, :2] + t0[:, None] * d[:, :2]
        zw = o[:, 2] + tw * d[:, 2]
        hw = o[:, :2] + tw[:, None] * d[:, :2]
        # the wall is hit only by a ray that came in through the hole's mouth
        entered = np.hypot(h0[:, 0], h0[:, 1]) < R
        cand = np.column_stack([np.where(np.hypot(h0[:, 0], h0[:, 1]) > R, t0, np.nan),
                                np.where(entered & (zw < 0) & (zw > -T), tw, np.nan)])
        cand = np.where(cand > 1e-9, cand, np.nan)
        t, k = _first_index(cand)
        n = np.zeros((len(o), 3))
        n[k == 0] = (0.0, 0.0, 1.0)
        w = k == 1
        n[w, :2] = -hw[w] / R
        return t, n


def _first_index(cand):
    """(t (n,), k (n,) the column of the smallest candidate, -1 for none) of candidates (n, m)."""
    ok = np.isfinite(cand).any(axis=1)
    k = np.where(ok, np.nanargmin(np.where(ok[:, None], cand, 0.0), axis=1), -1)
    t = np.where(ok, cand[np.arange(len(cand)), np.maximum(k, 0)], np.nan)
    return t, k


def _first(cand, normals):
    t, k = _first_index(cand)
    return t, np.where((k >= 0)[:, None], normals[np.maximum(k, 0)], 0.0)


ARTEFACTS = ("sphere", "step", "plate")
_PARAMS = {"sphere": ("d",), "step": ("h",), "plate": ("d", "t")}
_USAGE = {"sphere": "sphere:d=DIAMETER_MM", "step": "step:h=HEIGHT_MM", "plate": "plate:d=HOLE_DIAMETER_MM,t=THICKNESS_MM"}


def parse_artefact(text: str):
    """The artefact (Sphere, StepBlock, PlateWithHole) of a spec string ``sphere:d=50``,
    ``step:h=20``, ``plate:d=30,t=10``; ArtefactSpecError naming the spec otherwise."""
    if isinstance(text, (Sphere, StepBlock, PlateWithHole)):
        return text
    kind, _, params = str(text).partition(":")
    kind = kind.strip().lower()
    if kind not in ARTEFACTS:
        raise ArtefactSpecError(f"--artefact {text!r}: unknown artefact '{kind}' (known: {', '.join(ARTEFACTS)})")
    values = {}
    for item in filter(None, (p.strip() for p in params.split(","))):
        key, eq, val = item.partition("=")
        try:
            values[key.strip()] = float(val) if eq else float("nan")
        except ValueError:
            raise ArtefactSpecError(f"--artefact {text!r}: '{item}' is not KEY=NUMBER") from None
    unknown = set(values) - set(_PARAMS[kind])
    if unknown:
        raise ArtefactSpecError(f"--artefact {text!r}: unknown parameter(s) {', '.join(sorted(unknown))} "
                                f"({_USAGE[kind]})")
    for key in _PARAMS[kind]:
        v = values.get(key)
        if v is None or not (math.isfinite(v) and 0 < v <= 1000):
            raise ArtefactSpecError(f"--artefact {text!r}: {key} must be a number in (0, 1000] mm ({_USAGE[kind]})")
    if kind == "sphere":
        return Sphere(values["d"])
    if kind == "step":
        return StepBlock(values["h"])
    return PlateWithHole(values["d"], values["t"])


def artefact_profiles(artefact, T_base_artefact, T_base_sensor, spec: ProfilerSpec, rng=None,
                      noise_scale: float = 1.0):
    """Profiles of an artefact (bimadapt.sense.artefact) at T_base_artefact (4, 4) seen from true
    sensor poses (P, 4, 4): a list of P arrays (n_i, 2) x, z mm. A point counts when it is in the
    field of view, within the incidence limit and seen by the camera (facing it, and for an
    artefact that is not convex, nothing of it in the way)."""
    T_base_sensor = np.asarray(T_base_sensor, float)
    Ta = np.asarray(T_base_artefact, float)
    Ra, ta = Ta[:3, :3], Ta[:3, 3]
    convex = isinstance(artefact, Sphere)
    h = math.radians(spec.half_angle_deg)
    step = spec.x_spacing_at(spec.default_standoff_mm) / spec.default_standoff_mm
    th = np.arange(-h, h + 1e-12, step)
    dirs_s = np.column_stack([np.sin(th), np.zeros_like(th), np.cos(th)])
    cos_max = math.cos(math.radians(spec.max_incidence_deg))
    out = []
    for T in T_base_sensor:
        o = np.broadcast_to(T[:3, 3], (len(th), 3))
        d = dirs_s @ T[:3, :3].T
        t, n = artefact.intersect_local((o - ta) @ Ra, d @ Ra)
        n = n @ Ra.T
        ok = np.isfinite(t)
        x, z = np.where(ok, t, 0) * np.sin(th), np.where(ok, t, 0) * np.cos(th)
        ok &= spec.in_view(x, z)
        with np.errstate(invalid="ignore"):
            ok &= np.abs(np.einsum("ij,ij->i", n, d)) >= cos_max
            if spec.kind == "triangulation" and spec.baseline_mm > 0:
                axis = 0 if spec.baseline_axis == "x" else 1
                cam = T[:3, 3] + spec.baseline_mm * T[:3, axis]
                p = o + np.where(ok, t, 0)[:, None] * d
                ok &= np.einsum("ij,ij->i", cam - p, n) > 0
                if not convex and ok.any():
                    v = cam - p[ok]
                    dist = np.linalg.norm(v, axis=1)
                    tc, _ = artefact.intersect_local((p[ok] + 1e-6 * n[ok] - ta) @ Ra, (v / dist[:, None]) @ Ra)
                    seen = ~(np.isfinite(tc) & (tc < dist))
                    ok[np.flatnonzero(ok)[~seen]] = False
        r = t[ok]
        if rng is not None:
            r = r + rng.normal(scale=spec.sigma_range_mm * noise_scale, size=len(r))
        out.append(np.column_stack([r * np.sin(th[ok]), r * np.cos(th[ok])]))
    return out


def sphere_profiles(sphere: Sphere, centre, T_base_sensor, spec: ProfilerSpec, rng=None, noise_scale: float = 1.0):
    """Profiles of a sphere seen from true sensor poses (P, 4, 4): a list of P arrays (n_i, 2) x, z mm."""
    Ta = np.eye(4)
    Ta[:3, 3] = np.asarray(centre, float).reshape(3)
    return artefact_profiles(sphere, Ta, T_base_sensor, spec, rng, noise_scale)


def artefact_pose(at) -> np.ndarray:
    """T_base_artefact (4, 4) of ``at``: a position (3,) mm (the artefact level, its axes the
    base's), a position and a turn about the vertical (4,) mm, deg, or a pose (4, 4)."""
    a = np.asarray(at, float)
    if a.shape == (4, 4):
        return a
    T = np.eye(4)
    if a.shape == (4,):
        T[:3, :3] = rotvec_matrix([0.0, 0.0, math.radians(a[3])])
        a = a[:3]
    T[:3, 3] = a.reshape(3)
    return T
