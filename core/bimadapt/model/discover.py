"""Joint discovery: propose joints in a model that carries no bimadapt metadata yet (issue 9).

Most models arrive without joints. Discovery looks at the design geometry and proposes a joint
wherever two elements have planar faces that are anti-parallel, face each other across a gap in the
given range and overlap along a minimum length: a door lining in its reveal, panel against panel, a
slab edge against a wall. Each proposal carries its corners p1..p4, the joint frame (docs/architecture.md: origin
at the gap opening centre, z along the joint, y towards the fill side), the default fill plan and
tolerances; ``write_discovered`` adds them to a copy of the model (any schema, its own units, nothing
of the input changed) and writes a review list. The rules, the fill-side rule and the limitations are
in docs/discovery.md.

Steps (one function each, below):
1. tessellate every element's design Body (ifc.tessellate_elements: extrusions, mapped items, B-reps,
   tessellations, openings subtracted), in mm, world;
2. ``planar_faces``: group coplanar triangles into planar faces (normal and offset clustering);
3. ``candidate_pairs``: element pairs whose bounding boxes, grown by the largest gap, overlap
   (a sorted sweep along x, not all pairs);
4. ``face_pair_overlaps``: anti-parallel facing faces at a gap in range whose polygons, projected on
   the gap's mid-plane, overlap in a strip at least ``min_length_mm`` long and ``min_depth_mm`` deep;
   the joint runs along the strip's long side; the gap must be clear of other elements;
5. ``corner_stubs``: strips that only continue another's run past a workpiece's end are dropped;
6. the fill side: the long edge of the strip whose mouth is open (``ray_hits`` from the gap; the tool
   comes from the fill side, seed 4.3.5), then corners p1..p4 (Fig 4.5), the kind guess and the joint
   frame (the gap frame of eqs 4.29-4.36 at s = 0).

Example::

    from bimadapt.model.discover import discover_joints, write_discovered
    proposals = discover_joints("building.ifc", gap_mm=(2.0, 25.0))
    write_discovered("building.ifc", proposals, "building_joints.ifc", "building_joints.csv")
"""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..atomic import atomic_path, write_text
from ..errors import GeometryError, OutputError
from ..frames import frame_from_axes
from ..tolerance import TOL
from . import schema as S
from .ifc import NEVER_LOADED, ModelEditor, add_joint, deterministic_guid, open_ifc, tessellate_elements
from .metadata import check_joint
from .scene import FillSpec, Joint, Uncertainties, default_fill, default_tolerances

NAMESPACE = "discover"
# elements that never take part in a joint (movable leaves, voids, non-physical), but still obstruct
NEVER_PAIRED = ("IfcDoor", "IfcWindow", "IfcFurnishingElement", "IfcTransportElement")
# window and door frames: paired with the element whose opening they fill (their perimeter joint), never
# with anything else, whatever never_paired says
FRAMES = ("IfcWindow", "IfcDoor")
AXIS_LABEL_DEG = 0.01  # a fill direction this close to a world axis is labelled by it ('+Y')
RECTANGULAR = 0.98  # a strip filling less of its rectangle than this is flagged as irregular
_NO_GEOMETRY = ("IfcOpeningElement", "IfcVirtualElement", "IfcAnnotation", "IfcSpace", "IfcSpatialElement",
                "IfcFeatureElementSubtraction")


@dataclass(frozen=True)
class DiscoverOptions:
    """How discovery decides; every length in mm, angles in degrees.

    gap_mm: (min, max) gap between the faces, both inclusive (within ``plane_tol_mm``); a gap below
    min is a contact. angle_tol_deg: faces count as anti-parallel within this. plane_tol_mm: triangles
    within this of a plane (and within angle_tol_deg of its normal) belong to one planar face.
    min_length_mm / min_depth_mm: the overlap strip must be at least this long (along the joint) and
    deep (across it). A strip that only continues another one's run past the end of a workpiece
    (a corner stub beside a lining head's end) is never proposed, whatever its size (``corner_stubs``).
    cover_probe_mm: a gap mouth with another element within this of it is covered (a casing).
    access_probe_mm: how far the fill-side rule looks for free approach of the tool. min_clear: the
    fraction of rays across the gap that must not hit a third element (else the faces do not face
    each other). tie_mm: free approaches (and thicknesses against depths) closer than this are equal.
    chord_error_mm: tessellation of curved bodies (planar faces are exact anyway).
    never_paired: IFC classes (and subclasses) that obstruct but never take part in a joint.
    frames: classes that pair only with the element whose opening they fill (a window's perimeter
    joint against its reveal), filled from outside the building. never_loaded: classes left out
    altogether, neither paired nor obstructing (reinforcement, openings: ifc.NEVER_LOADED).
    fill: the fill plan every proposed joint gets (default: ``default_fill()``).
    """

    gap_mm: tuple[float, float] = (2.0, 25.0)
    angle_tol_deg: float = 1.0
    bevel_max_deg: float = 8.0
    plane_tol_mm: float = 0.05
    min_length_mm: float = 50.0
    min_depth_mm: float = 5.0
    cover_probe_mm: float = 10.0
    access_probe_mm: float = 300.0
    min_clear: float = 0.5
    tie_mm: float = 1.0
    chord_error_mm: float = 1.0
    never_paired: tuple[str, ...] = NEVER_PAIRED
    frames: tuple[str, ...] = FRAMES
    never_loaded: tuple[str, ...] = NEVER_LOADED
    fill: FillSpec = field(default_factory=default_fill)


@dataclass(frozen=True, eq=False)
class ProposedJoint:
    """A joint discovery proposes between elements A and B.

    joint: the Joint to write (id = the joint element's GlobalId-to-be, corners (4, 2) mm in the joint
    frame, T_world_joint (4, 4) mm world, default fill and tolerances). fill_dir: (3,) unit vector,
    world, towards the fill side. confidence: 'high' (one gap mouth open), 'medium' (both open, the
    fill side chosen by free approach or by the up rule), 'low' (both mouths covered); notes say why.
    """

    joint: Joint
    key: str
    element_a: str
    element_b: str
    name_a: str
    name_b: str
    class_a: str
    class_b: str
    gap_mm: float
    length_mm: float
    depth_mm: float
    kind: str
    fill_dir: np.ndarray
    confidence: str
    notes: str

    @property
    def id(self) -> str:
        return self.joint.id

    @property
    def fill_side(self) -> str:
        """The fill direction as a world axis label ('+Y', '-Z', ...) or rounded vector."""
        d = self.fill_dir
        k = int(np.argmax(np.abs(d)))
        if abs(d[k]) >= math.cos(math.radians(AXIS_LABEL_DEG)):
            return ("+" if d[k] > 0 else "-") + "XYZ"[k]
        return "(" + ", ".join(f"{v:.3f}" for v in d) + ")"


# ---------------------------------------------------------------------------------------------
# planar faces
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class PlanarFace:
    """Coplanar triangles of one element. normal (3,) unit, offset mm (normal . x = offset),
    tris (k, 3, 3) mm world, area mm^2, lo/hi (3,) bounding box mm."""

    normal: np.ndarray
    offset: float
    tris: np.ndarray
    area: float
    lo: np.ndarray
    hi: np.ndarray
    facet: bool = False  # a facet of a tessellated curved surface (see mark_facets): never a bevel's face


def planar_faces(vertices, faces, angle_tol_deg: float = 1.0, plane_tol_mm: float = 0.05,
                 min_area_mm2: float = 0.0) -> list[PlanarFace]:
    """Group a mesh's triangles into planar faces (greedy normal + offset clustering, largest first).

    vertices : (V, 3) float, mm; faces : (F, 3) int. Triangles within ``angle_tol_deg`` of a seed
    triangle's normal and with all corners within ``plane_tol_mm`` of its plane join its face. Faces
    smaller than ``min_area_mm2`` are dropped.
    """
    v = np.asarray(vertices, dtype=np.float64)
    fc = np.asarray(faces, dtype=np.int64)
    if v.ndim != 2 or v.shape[1] != 3:
        raise ValueError(f"vertices: expected (V, 3), got {v.shape}")
    if fc.ndim != 2 or fc.shape[1] != 3:
        raise ValueError(f"faces: expected (F, 3), got {fc.shape}")
    if len(fc) == 0:
        return []
    T = v[fc]
    cr = np.cross(T[:, 1] - T[:, 0], T[:, 2] - T[:, 0])
    dbl = np.linalg.norm(cr, axis=1)
    keep = dbl > TOL.length_mm ** 2  # not degenerate
    T, cr, dbl = T[keep], cr[keep], dbl[keep]
    N = cr / dbl[:, None]
    area = 0.5 * dbl
    cos_tol = math.cos(math.radians(angle_tol_deg))
    free = np.ones(len(T), dtype=bool)
    out = []
    for i in np.argsort(-area, kind="stable"):
        if not free[i]:
            continue
        n0 = N[i]
        d0 = float(n0 @ T[i, 0])
        dist = np.abs(T @ n0 - d0).max(axis=1)
        m = free & (N @ n0 > cos_tol) & (dist <= plane_tol_mm)
        free &= ~m
        a = area[m]
        if a.sum() < min_area_mm2:
            continue
        n = (N[m] * a[:, None]).sum(axis=0)
        n /= np.linalg.norm(n)
        tris = T[m]
        off = float((tris.mean(axis=1) @ n * a).sum() / a.sum())
        pts = tris.reshape(-1, 3)
        out.append(PlanarFace(n, off, tris, float(a.sum()), pts.min(axis=0), pts.max(axis=0)))
    return out


def mark_facets(faces: list[PlanarFace], angle_tol_deg: float = 1.0, smooth_deg: float = 25.0) -> list[PlanarFace]:
    """``faces`` with ``facet`` set on those that meet another face of the element along an edge at
    less than ``smooth_deg`` (and more than ``angle_tol_deg``): the facets of a round column or a
    pipe, whose slight tilt to a neighbour's face would otherwise read as a bevel."""
    from dataclasses import replace

    lo_cos, hi_cos = math.cos(math.radians(smooth_deg)), math.cos(math.radians(angle_tol_deg))
    flag = [False] * len(faces)
    if len(faces) < 2:
        return list(faces)
    N = np.array([f.normal for f in faces])
    C = N @ N.T
    near = (C >= lo_cos) & (C < hi_cos)  # the pairs at a smooth angle: only their vertices are compared
    keys: dict = {}

    def key(i):  # the face's vertices rounded to 0.001 mm, rounded in one call per face
        if i not in keys:
            keys[i] = set(map(tuple, np.round(faces[i].tris.reshape(-1, 3), 3).tolist()))
        return keys[i]

    for i, j in zip(*np.nonzero(np.triu(near, 1))):
        if len(key(i) & key(j)) >= 2:
            flag[i] = flag[j] = True
    return [replace(f, facet=True) if k else f for f, k in zip(faces, flag)]


# ---------------------------------------------------------------------------------------------
# candidate element pairs
# ---------------------------------------------------------------------------------------------

def candidate_pairs(lo, hi, grow_mm: float) -> list[tuple[int, int]]:
    """Index pairs (i < j) of boxes that overlap once grown by ``grow_mm``: a sorted sweep along x.

    lo, hi : (n, 3) float, mm, box corners.
    """
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    if lo.shape != hi.shape or lo.ndim != 2 or lo.shape[1] != 3:
        raise ValueError(f"lo, hi: expected two (n, 3) arrays, got {lo.shape} and {hi.shape}")
    order = np.argsort(lo[:, 0], kind="stable")
    slo, shi = lo[order], hi[order]
    # the boxes after k in x order that start before k's end (grown): one vectorised test per box
    ends = np.searchsorted(slo[:, 0], shi[:, 0] + grow_mm, side="right")
    out = []
    for k in range(len(order)):
        if ends[k] <= k + 1:
            continue
        js = np.arange(k + 1, ends[k])
        ok = np.all(slo[js, 1:] <= shi[k, 1:] + grow_mm, axis=1) & np.all(slo[k, 1:] <= shi[js, 1:] + grow_mm, axis=1)
        i = int(order[k])
        out += [(min(i, int(j)), max(i, int(j))) for j in order[js[ok]]]
    return sorted(out)


# ---------------------------------------------------------------------------------------------
# geometry helpers
# ---------------------------------------------------------------------------------------------

def _basis(n):
    """(u, v) completing unit ``n`` to a right-handed frame (u, v, n)."""
    a = np.eye(3)[int(np.argmin(np.abs(n)))]
    u = np.cross(a, n)
    u /= np.linalg.norm(u)
    return u, np.cross(n, u)


def _polygon(tris, u, v):
    import shapely

    p = np.stack([tris @ u, tris @ v], axis=-1)  # (k, 3, 2)
    return shapely.union_all(shapely.polygons(p))


def ray_hits(origins, dirs, tris, t_max: float, chunk: int = 20000) -> np.ndarray:
    """Distance along each ray to its first triangle hit within (0, t_max], else inf (Moller-Trumbore).

    origins, dirs : (R, 3) float, mm (dirs unit); tris : (T, 3, 3) float, mm. Triangles are taken
    ``chunk`` at a time, bounding memory on big meshes.
    """
    o, d = np.asarray(origins, dtype=np.float64), np.asarray(dirs, dtype=np.float64)
    tris = np.asarray(tris, dtype=np.float64)
    if o.ndim != 2 or o.shape[1] != 3 or d.shape != o.shape:
        raise ValueError(f"origins, dirs: expected two (R, 3) arrays, got {o.shape} and {d.shape}")
    if tris.ndim != 3 or tris.shape[1:] != (3, 3):
        raise ValueError(f"tris: expected (T, 3, 3), got {tris.shape}")
    out = np.full(len(o), np.inf)
    for k in range(0, len(tris), chunk):
        out = np.minimum(out, _ray_hits(o, d, tris[k:k + chunk], t_max))
    return out


def _ray_hits(o, d, tris, t_max):
    if len(o) == 0:
        return np.full(0, np.inf)
    v0 = tris[:, 0]
    e1, e2 = tris[:, 1] - v0, tris[:, 2] - v0
    p = np.cross(d[:, None, :], e2[None, :, :])  # (R, T, 3)
    det = np.einsum("tk,rtk->rt", e1, p)
    ok = np.abs(det) > 1e-12
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s = o[:, None, :] - v0[None, :, :]
    a = np.einsum("rtk,rtk->rt", s, p) * inv
    q = np.cross(s, e1[None, :, :])
    b = np.einsum("rk,rtk->rt", d, q) * inv
    t = np.einsum("tk,rtk->rt", e2, q) * inv
    eps = 1e-9
    hit = ok & (a >= -eps) & (b >= -eps) & (a + b <= 1.0 + eps) & (t > TOL.length_mm) & (t <= t_max)
    t = np.where(hit, t, np.inf)
    return t.min(axis=1)


@dataclass(eq=False)
class _Element:
    entity: object
    gid: str
    name: str
    ifc_class: str
    pairable: bool
    tris: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    faces: list
    host: str | None = None  # a frame's: the GlobalId of the element whose opening it fills


class _Obstacles:
    """Triangles of every element, fetched by box for ray probes."""

    def __init__(self, elements: list[_Element]):
        self.elements = elements
        self.lo = np.array([e.lo for e in elements]) if elements else np.zeros((0, 3))
        self.hi = np.array([e.hi for e in elements]) if elements else np.zeros((0, 3))

    def tris_in(self, lo, hi, skip=()):
        m = np.all(self.lo <= hi, axis=1) & np.all(self.hi >= lo, axis=1)
        parts = [self.elements[i].tris for i in np.flatnonzero(m) if self.elements[i].gid not in skip]
        return np.concatenate(parts) if parts else np.zeros((0, 3, 3))


# ---------------------------------------------------------------------------------------------
# face pairs -> proposals
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class _Overlap:
    """A facing strip between face fa (element A) and fb (element B): n from A to B (the faces'
    bisector), A's offset along n and the gap at the strip's centre, the strip's centre (3,) on the
    gap's mid-surface, long axis (3,), cross axis (3,), length, depth, both faces' polygons in strip
    coordinates (along, across), and the gap at the strip's +across and -across edges (equal for
    parallel faces; a bevel opens towards one of them)."""

    n: np.ndarray
    off_a: float
    gap: float
    centre: np.ndarray
    along: np.ndarray
    across: np.ndarray
    length: float
    depth: float
    poly_a: object
    poly_b: object
    irregular: bool
    gap_plus: float = math.nan
    gap_minus: float = math.nan
    angle_deg: float = 0.0

    def gap_at(self, side: float) -> float:
        """The gap at the strip's ``side`` (+1: +across) edge, mm."""
        g = self.gap_plus if side > 0 else self.gap_minus
        return self.gap if math.isnan(g) else g


def _looked_at_deg(opt: DiscoverOptions) -> float:
    """How far out of parallel facing faces are looked at: twice the bevel limit (up to 30 deg), so that
    the review list can say why a steeper pair is no bevel."""
    return max(opt.angle_tol_deg, min(30.0, 2.0 * opt.bevel_max_deg))


def face_pair_overlaps(fa: PlanarFace, fb: PlanarFace, opt: DiscoverOptions, why: list | None = None) -> list[_Overlap]:
    """The facing strips between face ``fa`` (of A) and ``fb`` (of B), or [] (see module docstring).

    Faces anti-parallel within ``angle_tol_deg`` face each other across a constant gap; faces up to
    ``bevel_max_deg`` out of parallel across a gap that changes across the strip's depth and not
    along its length (a bevel), every point of the overlap within the gap range. why: if given, a
    facing pair that is not a joint appends (reason, gap, length, depth) here: a contact, an overlap
    shorter or shallower than the minimum, a bevel whose gap leaves the range or twists along it.
    """
    import shapely
    from shapely import affinity

    gmin, gmax = opt.gap_mm
    tol = opt.plane_tol_mm
    cos = -float(fa.normal @ fb.normal)
    parallel = cos >= math.cos(math.radians(opt.angle_tol_deg))
    if not parallel and (cos < math.cos(math.radians(_looked_at_deg(opt))) or fa.facet or fb.facet):
        return []
    angle = math.degrees(math.acos(min(1.0, cos)))
    too_steep = not parallel and angle > opt.bevel_max_deg  # looked at, for the review list only
    n = fa.normal - fb.normal
    n /= np.linalg.norm(n)
    da, db = float(fa.normal @ fa.tris[0, 0]), float(fb.normal @ fb.tris[0, 0])

    def t_of(q3):
        """(t on A's plane, t on B's) along n from points q3 (k, 3) of the plane through 0 normal to n."""
        return (da - q3 @ fa.normal) / (fa.normal @ n), (db - q3 @ fb.normal) / (fb.normal @ n)

    if parallel:
        off_a = float((fa.tris.mean(axis=1) @ n).mean())  # the planes' offsets along n
        gap = float((fb.tris.mean(axis=1) @ n).mean()) - off_a
        if not (gmin - tol <= gap <= gmax + tol):  # B in front of A, at a gap in range
            if why is not None and tol < gap < gmin - tol:
                why.append((f"gap {gap:.1f} mm below the minimum {gmin:g} mm", gap, 0.0, 0.0))
            return []
    if np.any(fa.lo > fb.hi + gmax + tol) or np.any(fb.lo > fa.hi + gmax + tol):
        return []
    u, v = _basis(n)
    pa, pb = _polygon(fa.tris, u, v), _polygon(fb.tris, u, v)
    inter = shapely.intersection(pa, pb)
    out = []
    for part in getattr(inter, "geoms", [inter]):
        if part.geom_type != "Polygon" or part.area <= 0:
            continue
        rect = np.asarray(part.minimum_rotated_rectangle.exterior.coords)[:4]
        e0, e1 = rect[1] - rect[0], rect[2] - rect[1]
        l0, l1 = float(np.linalg.norm(e0)), float(np.linalg.norm(e1))
        if l0 < l1:
            e0, l0, l1 = e1, l1, l0
        length, depth = l0, l1
        a2 = e0 / np.linalg.norm(e0)
        c2 = rect.mean(axis=0)
        along = a2[0] * u + a2[1] * v
        across = np.cross(n, along)
        g_plus = g_minus = math.nan
        if parallel:
            mid = off_a + 0.5 * gap
        else:
            ta, tb = t_of(np.asarray(part.exterior.coords)[:, :1] * u + np.asarray(part.exterior.coords)[:, 1:2] * v)
            g = tb - ta
            c3 = (c2[0] * u + c2[1] * v)[None, :]
            ends = c3 + np.array([[0.5], [-0.5]]) * length * along[None, :]
            edges = c3 + np.array([[0.5], [-0.5]]) * depth * across[None, :]
            ta_e, tb_e = t_of(np.vstack([ends, edges, c3]))
            ge = tb_e - ta_e
            if not (gmin - tol <= g.min() and g.max() <= gmax + tol):
                if why is not None and g.max() > 0 and length >= opt.min_depth_mm:
                    why.append((f"faces {angle:.1f} deg out of parallel: the gap runs {max(0.0, g.min()):.1f}.."
                                f"{g.max():.1f} mm, out of range", float(np.median(g)), length, depth))
                continue
            if too_steep:
                if why is not None and length >= opt.min_length_mm:
                    why.append((f"faces {angle:.1f} deg out of parallel, more than the bevel limit {opt.bevel_max_deg:g} deg",
                                float(ge[4]), length, depth))
                continue
            if abs(ge[0] - ge[1]) > opt.tie_mm:
                if why is not None:
                    why.append((f"faces {angle:.1f} deg out of parallel: the gap changes by {abs(ge[0] - ge[1]):.1f} mm "
                                f"along the joint (twisted, not a bevel)", float(ge[4]), length, depth))
                continue
            g_plus, g_minus, gap = float(ge[2]), float(ge[3]), float(ge[4])
            off_a = float(ta_e[4])
            mid = float(0.5 * (ta_e[4] + tb_e[4]))
        if length < opt.min_length_mm or depth < opt.min_depth_mm:
            if why is not None and length >= opt.min_depth_mm:
                why.append((f"overlap {length:.0f} x {depth:.0f} mm below the minimum {opt.min_length_mm:g} x "
                            f"{opt.min_depth_mm:g} mm", gap, length, depth))
            continue
        # strip coordinates: (along, across) about the strip centre
        m = [a2[0], a2[1], -a2[1], a2[0], -(a2 @ c2), -(np.array([-a2[1], a2[0]]) @ c2)]
        centre = c2[0] * u + c2[1] * v + mid * n
        out.append(_Overlap(n, off_a, gap, centre, along, across, length, depth,
                            affinity.affine_transform(pa, m), affinity.affine_transform(pb, m),
                            part.area < RECTANGULAR * length * depth, g_plus, g_minus, 0.0 if parallel else angle))
    return out


def corner_stubs(strips, tol_mm: float, angle_tol_deg: float = 1.0) -> dict:
    """{index of a corner stub: index of the strip whose run it continues}.

    strips: [(gid A, gid B, overlap)]; tol_mm, angle_tol_deg: same plane, parallel. A stub shares an element and both gap planes with a host strip,
    touches the host's end, stays within the host's depth, and is shorter along the host's run than it
    is deep (alone it would be read across the channel): where a lining head's end face meets the
    reveal beside a jamb's joint, say.
    """
    out = {}
    cos_tol = math.cos(math.radians(angle_tol_deg))
    sharing: dict = {}  # element -> the strips it is a workpiece of: a host shares an element with its stub
    for h, (a2, b2, _) in enumerate(strips):
        for g in {a2, b2}:
            sharing.setdefault(g, []).append(h)
    for k, (a1, b1, s1) in enumerate(strips):
        for h in sorted(set(sharing.get(a1, ())) | set(sharing.get(b1, ()))):
            if h != k and stub_of(s1, strips[h][2], tol_mm, cos_tol):
                out[k] = h
                break
    return out


def stub_of(s1, s2, tol_mm: float, cos_tol: float) -> bool:
    """Whether overlap s1 is a corner stub of overlap s2 (corner_stubs' test, the shared element
    aside): parallel (|n1 . n2| >= cos_tol) in the same gap planes, touching s2's end, within its
    depth, and shorter along s2's run than deep across it."""
    if abs(s1.n @ s2.n) < cos_tol:
        return False
    if abs(s1.gap - s2.gap) > tol_mm or abs((s1.centre - s2.centre) @ s2.n) > tol_mm:
        return False
    c = np.array([s1.centre + i * 0.5 * s1.length * s1.along + j * 0.5 * s1.depth * s1.across
                  for i in (-1, 1) for j in (-1, 1)]) - s2.centre
    along, across = c @ s2.along, c @ s2.across
    at_end = (abs(along.min() - 0.5 * s2.length) <= tol_mm) or (abs(along.max() + 0.5 * s2.length) <= tol_mm)
    inside = across.min() >= -0.5 * s2.depth - tol_mm and across.max() <= 0.5 * s2.depth + tol_mm
    return bool(at_end and inside and np.ptp(along) < np.ptp(across) and s2.length > np.ptp(along))


def _gap_is_clear(ov: _Overlap, obstacles: _Obstacles, skip, opt: DiscoverOptions) -> float:
    """Fraction of rays across the gap (A's plane to B's) that reach B unobstructed by a third element."""
    ts = np.linspace(-0.45, 0.45, 7) * ov.length
    cs = np.linspace(-0.4, 0.4, 3) * ov.depth
    A, C = np.meshgrid(ts, cs)
    base = ov.centre + A.reshape(-1, 1) * ov.along + C.reshape(-1, 1) * ov.across
    eps = min(0.01, 0.1 * ov.gap)
    origins = base - (0.5 * ov.gap - eps) * ov.n
    r = 0.5 * ov.length + ov.depth + ov.gap
    tris = obstacles.tris_in(ov.centre - r, ov.centre + r, skip)
    hit = ray_hits(origins, np.tile(ov.n, (len(origins), 1)), tris, ov.gap - 2 * eps)
    return float(np.mean(~np.isfinite(hit)))


def _mouths(ov: _Overlap, obstacles: _Obstacles, opt: DiscoverOptions):
    """For the strip's two long edges (+across, -across): (covered fraction, median free approach mm)."""
    res = {}
    ts = np.linspace(-0.4, 0.4, 5) * ov.length
    inset = min(1.0, 0.25 * ov.depth)
    reach = opt.access_probe_mm + inset
    r = 0.5 * ov.length + ov.depth + reach
    tris = obstacles.tris_in(ov.centre - r, ov.centre + r)
    for s in (1.0, -1.0):
        d = s * ov.across
        origins = ov.centre + ts[:, None] * ov.along + (s * (0.5 * ov.depth - inset)) * ov.across
        hit = ray_hits(origins, np.tile(d, (len(origins), 1)), tris, reach) - inset
        covered = float(np.mean(hit <= opt.cover_probe_mm))
        res[s] = (covered, float(np.median(np.minimum(hit, opt.access_probe_mm))))
    return res


def _fill_side(ov: _Overlap, obstacles: _Obstacles, opt: DiscoverOptions, outward=None):
    """(sign of across towards the fill side, confidence, note): the rule of docs/discovery.md.

    outward: for a frame's perimeter joint, (3,) a direction out of the building; the mouth facing it
    is the fill side when the strip runs through the wall (across within 60 deg of it).
    """
    if outward is not None and abs(ov.across @ outward) >= 0.5:
        s = 1.0 if ov.across @ outward > 0 else -1.0
        return s, "high", "a frame's perimeter joint: filled from outside the building"
    m = _mouths(ov, obstacles, opt)
    open_ = {s: m[s][0] < 0.5 for s in m}
    if open_[1.0] != open_[-1.0]:
        s = 1.0 if open_[1.0] else -1.0
        return s, "high", "the other mouth is covered"
    if open_[1.0]:
        free = {s: m[s][1] for s in m}
        if abs(free[1.0] - free[-1.0]) > opt.tie_mm:
            s = 1.0 if free[1.0] > free[-1.0] else -1.0
            return s, "medium", f"both mouths open; the other has {free[-s]:.0f} mm free approach"
        w = ov.across
        key = next((k for k in (2, 0, 1) if abs(w[k]) > TOL.length_mm), 2)
        s = 1.0 if w[key] > 0 else -1.0
        return s, "medium", f"both mouths open; chose the one facing {'+' if s * w[key] > 0 else '-'}{'XYZ'[key]}"
    free = {s: m[s][1] for s in m}
    s = 1.0 if free[1.0] >= free[-1.0] else -1.0
    return s, "low", "both mouths covered: check the fill side"


def _extent_past(poly, side: float, half_depth: float, half_length: float) -> float:
    """How far (mm) a face polygon (strip coordinates) runs past the strip's ``side`` edge."""
    import shapely

    band = shapely.box(-half_length, -1e9, half_length, 1e9)
    part = shapely.intersection(poly, band)
    if part.is_empty:
        return 0.0
    b = part.bounds  # minx, miny, maxx, maxy
    return max(0.0, (b[3] - half_depth) if side > 0 else (-half_depth - b[1]))


def _kind(ov: _Overlap, side: float, a: _Element, b: _Element, opt: DiscoverOptions) -> tuple[str, str]:
    """butt / tee / lap guess at the fill edge (docs/discovery.md), and a note."""
    h, L = 0.5 * ov.depth, 0.5 * ov.length
    run_a = _extent_past(ov.poly_a, side, h, L) > ov.gap
    run_b = _extent_past(ov.poly_b, side, h, L) > ov.gap
    if run_a == run_b:
        return "butt", "" if not run_a else "both faces run past the mouth"
    ending = b if run_a else a
    pts = ending.tris.reshape(-1, 3) @ ov.n
    thickness = float(pts.max() - pts.min())
    if thickness >= ov.depth - opt.tie_mm:
        return "tee", f"{ending.name} ends at the mouth against the other's face"
    return "lap", f"{ending.name} lies on the other with {ov.depth:.0f} mm overlap"


def _proposal(ov: _Overlap, a: _Element, b: _Element, obstacles: _Obstacles, opt: DiscoverOptions, key: str,
              notes: list[str], outward=None) -> ProposedJoint:
    side, confidence, note = _fill_side(ov, obstacles, opt, outward)
    notes = notes + [note]
    kind, knote = _kind(ov, side, a, b, opt)
    if knote:
        notes.append(knote)
    y = side * ov.across
    x = ov.n
    z = np.cross(x, y)  # g: then g x (p3 - p1) = g x x = y, the fill side
    s_start = -0.5 * ov.length if z @ ov.along > 0 else 0.5 * ov.length
    origin = ov.centre + s_start * ov.along + (0.5 * ov.depth) * y
    mouth, root, d = ov.gap_at(side), ov.gap_at(-side), ov.depth  # a bevel opens towards its mouth (or away)
    corners = np.array([[-0.5 * mouth, 0.0], [-0.5 * root, -d], [0.5 * mouth, 0.0], [0.5 * root, -d]])
    T = frame_from_axes(x, y, z, origin)
    process, construction = default_tolerances(mouth)
    gid = deterministic_guid(NAMESPACE, f"joint:{key}")
    bevel = ov.angle_deg > 0.0
    if bevel:
        notes.append(f"a bevel: the faces are {ov.angle_deg:.1f} deg out of parallel, the gap {root:.1f} mm at the root, "
                     f"{mouth:.1f} mm at the mouth")
    joint = Joint(
        id=gid, name=f"Joint {a.name} | {b.name}", kind=kind, preparation="bevel" if bevel else "square",
        workpiece_a=a.gid, workpiece_b=b.gid, gap_width_mm=float(mouth), gap_depth_mm=float(d),
        corners=corners, length_mm=float(ov.length), T_world_joint=T, fill=opt.fill, process=process,
        construction=construction, uncertainty=Uncertainties(), fill_side="+Y",
    )
    check_joint(joint, f"proposed joint {a.gid} | {b.gid}")
    return ProposedJoint(
        joint=joint, key=key, element_a=a.gid, element_b=b.gid, name_a=a.name, name_b=b.name,
        class_a=a.ifc_class, class_b=b.ifc_class, gap_mm=float(mouth), length_mm=float(ov.length),
        depth_mm=float(d), kind=kind, fill_dir=y.copy(), confidence=confidence, notes="; ".join(n for n in notes if n),
    )


# ---------------------------------------------------------------------------------------------
# the model
# ---------------------------------------------------------------------------------------------

def _has_body(e) -> bool:
    rep = e.Representation
    return rep is not None and any(r.RepresentationIdentifier in ("Body", None) for r in rep.Representations)


def _existing_joint_pairs(f) -> set:
    from .ifc import psets_of

    pairs = set()
    for rel in f.by_type("IfcRelConnectsWithRealizingElements"):
        if any(S.PREFIX + "Joint" in psets_of(r) for r in rel.RealizingElements or ()):
            pairs.add(frozenset((rel.RelatingElement.GlobalId, rel.RelatedElement.GlobalId)))
    return pairs


def _aggregated(a, b) -> bool:
    import ifcopenshell.util.element as ue

    return ue.get_aggregate(a) == b or ue.get_aggregate(b) == a


def check_gap_range(gap_mm) -> tuple[float, float]:
    """(min, max) mm from ``gap_mm``; ValueError naming it unless 0 <= min <= max, both finite."""
    try:
        lo, hi = (float(g) for g in gap_mm)
    except (TypeError, ValueError):
        raise ValueError(f"gap_mm: expected (min, max) in mm, got {gap_mm!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 <= lo <= hi):
        raise ValueError(f"gap_mm: expected 0 <= min <= max, finite, got ({lo:g}, {hi:g})")
    return lo, hi


def parse_gap_range(text: str) -> tuple[float, float]:
    """'2..25' -> (2.0, 25.0) mm, for the CLI's --gap; ValueError on anything else."""
    parts = str(text).split("..")
    if len(parts) != 2:
        raise ValueError(f"--gap: expected MIN..MAX in mm (e.g. 2..25), got {text!r}")
    return check_gap_range(parts)


@dataclass(frozen=True)
class Dropped:
    """A candidate discovery looked at and did not propose, and why (a row of the review list)."""

    element_a: str
    name_a: str
    class_a: str
    element_b: str
    name_b: str
    class_b: str
    gap_mm: float
    length_mm: float
    depth_mm: float
    reason: str


def _filled_host(e) -> str | None:
    """GlobalId of the element whose opening ``e`` fills (IfcRelFillsElement -> IfcRelVoidsElement)."""
    for rel in getattr(e, "FillsVoids", None) or ():
        for v in getattr(rel.RelatingOpeningElement, "VoidsElements", None) or ():
            return v.RelatingBuildingElement.GlobalId
    return None


def _inside(items: list[_Element]):
    """A function point (3,) -> a point inside the building near it: the centre of the nearest slab's
    box (a floor is inside), else the centre of every element's box."""
    slabs = [it for it in items if it.entity.is_a("IfcSlab")]
    if not slabs:
        lo = np.min([it.lo for it in items], axis=0)
        hi = np.max([it.hi for it in items], axis=0)
        return lambda p: 0.5 * (lo + hi)
    lo, hi = np.array([it.lo for it in slabs]), np.array([it.hi for it in slabs])

    def near(p):
        d = np.linalg.norm(np.maximum(0.0, np.maximum(lo - p, p - hi)), axis=1)
        k = int(np.argmin(d))
        return 0.5 * (lo[k] + hi[k])

    return near


def _drop(a: _Element, b: _Element, reason: str, gap=0.0, length=0.0, depth=0.0) -> Dropped:
    return Dropped(a.gid, a.name, a.ifc_class, b.gid, b.name, b.ifc_class, float(gap), float(length), float(depth), reason)


def discover_joints(path, gap_mm=(2.0, 25.0), options: DiscoverOptions | None = None,
                    review: list | None = None) -> list[ProposedJoint]:
    """Propose joints between the elements of the IFC model ``path`` (module docstring, docs/discovery.md).

    gap_mm : (min, max) mm, inclusive; overrides ``options.gap_mm``. Returns the proposals sorted by
    (element A, element B, position). review: if given, every candidate looked at and dropped is
    appended as a Dropped (with its reason). Raises ModelFileError for a missing / non-IFC / broken
    file and GeometryError for a model without any element with a Body.
    """
    from dataclasses import replace

    opt = replace(options or DiscoverOptions(), gap_mm=check_gap_range(gap_mm))
    f = open_ifc(path)
    joint_pset = S.PREFIX + "Joint"
    from .ifc import psets_of

    skip = _NO_GEOMETRY + tuple(opt.never_loaded)
    elements = [
        e for e in f.by_type("IfcElement")
        if _has_body(e) and not any(e.is_a(c) for c in skip) and joint_pset not in psets_of(e)
    ]
    if not elements:
        raise GeometryError(f"{path}: no element with a Body representation to discover joints between")
    meshes = tessellate_elements(f, elements, opt.chord_error_mm)
    gmax = opt.gap_mm[1]
    cos_bevel = math.cos(math.radians(_looked_at_deg(opt)))
    min_area = opt.min_length_mm * opt.min_depth_mm
    items: list[_Element] = []
    for e in elements:
        if e.GlobalId not in meshes:
            continue
        v, tri = meshes[e.GlobalId]
        if len(tri) == 0:
            continue
        never = any(e.is_a(c) for c in opt.never_paired)
        # a never-paired frame still pairs with the element whose opening it fills (its perimeter joint)
        host = _filled_host(e) if never and any(e.is_a(c) for c in opt.frames) else None
        pairable = not never or host is not None
        # never-paired elements get faces too: the review list says why their gaps are not joints
        faces = mark_facets(planar_faces(v, tri, opt.angle_tol_deg, opt.plane_tol_mm, min_area), opt.angle_tol_deg)
        items.append(_Element(e, e.GlobalId, e.Name or e.GlobalId, e.is_a(), pairable, v[tri],
                              v.min(axis=0), v.max(axis=0), faces, host))
    if not items:
        raise GeometryError(f"{path}: no element has usable Body geometry to discover joints between")
    items.sort(key=lambda it: it.gid)
    obstacles = _Obstacles(items)
    inside = _inside(items)
    existing = _existing_joint_pairs(f)
    dropped: list[Dropped] = []
    withfaces = [i for i, it in enumerate(items) if it.faces]
    lo = np.array([items[i].lo for i in withfaces]).reshape(-1, 3)
    hi = np.array([items[i].hi for i in withfaces]).reshape(-1, 3)
    strips = []
    for i, j in candidate_pairs(lo, hi, gmax + opt.plane_tol_mm):
        p, q = items[withfaces[i]], items[withfaces[j]]
        # A is the host: the larger bounding box (then the smaller GlobalId)
        vol = lambda it: float(np.prod(it.hi - it.lo))  # noqa: E731
        a, b = (p, q) if (vol(p), q.gid) >= (vol(q), p.gid) else (q, p)
        if frozenset((p.gid, q.gid)) in existing or _aggregated(p.entity, q.entity):
            pair_reason = "already a bimadapt joint's workpieces" if frozenset((p.gid, q.gid)) in existing \
                else "an element and its own aggregate"
        elif (p.host or q.host) and not (p.host == q.gid or q.host == p.gid):
            framed = p if p.host else q
            pair_reason = f"{framed.ifc_class} pairs only with the element whose opening it fills"
        elif not (p.pairable and q.pairable):
            never = p if not p.pairable else q
            pair_reason = f"{never.ifc_class} never takes part in a joint (never_paired)"
        else:
            pair_reason = ""
        found, why = [], []
        na = np.array([fa.normal for fa in a.faces])
        nb = np.array([fb.normal for fb in b.faces])
        for ia, ib in zip(*np.nonzero(na @ nb.T <= -cos_bevel)):  # (nearly) anti-parallel face pairs only
            fa, fb = a.faces[ia], b.faces[ib]
            if np.any(fa.lo > fb.hi + gmax + opt.plane_tol_mm) or np.any(fb.lo > fa.hi + gmax + opt.plane_tol_mm):
                continue
            for ov in face_pair_overlaps(fa, fb, opt, why):
                if pair_reason:
                    why.append((pair_reason, ov.gap, ov.length, ov.depth))
                    continue
                clear = _gap_is_clear(ov, obstacles, (a.gid, b.gid), opt)
                if clear < opt.min_clear:
                    why.append((f"gap {100 * (1 - clear):.0f} % obstructed by another element (more than "
                                f"{100 * (1 - opt.min_clear):.0f} %)", ov.gap, ov.length, ov.depth))
                    continue
                notes = [] if clear == 1.0 else [f"gap {100 * (1 - clear):.0f} % obstructed by another element"]
                if ov.irregular:
                    notes.append("the overlap is not a rectangle: length and depth are its bounding strip")
                found.append((ov, notes))
        found.sort(key=lambda t: tuple(np.round(t[0].centre, 3)))
        strips += [(a, b, ov, notes) for ov, notes in found]
        for reason, gap, length, depth in sorted(set(why), key=lambda w: (w[0], round(w[1], 3), round(w[2], 3))):
            dropped.append(_drop(a, b, reason, gap, length, depth))
    stubs = corner_stubs([(a.gid, b.gid, ov) for a, b, ov, _ in strips], opt.plane_tol_mm, opt.angle_tol_deg)
    for k in sorted(stubs):
        host = stubs[k]
        strips[host][3].append(f"the gap runs on {strips[k][2].length:.0f} mm x {strips[k][2].depth:.0f} mm "
                               f"beside {strips[k][1].name if strips[k][0] is strips[host][0] else strips[k][0].name}")
        a, b, ov, _ = strips[k]
        dropped.append(_drop(a, b, f"a corner stub continuing the joint {strips[host][0].name} | {strips[host][1].name}",
                             ov.gap, ov.length, ov.depth))
    proposals, count = [], {}
    for k, (a, b, ov, notes) in enumerate(strips):
        if k in stubs:
            continue
        n = count[(a.gid, b.gid)] = count.get((a.gid, b.gid), -1) + 1
        outward = None
        if a.host == b.gid or b.host == a.gid:
            d = ov.centre - inside(ov.centre)
            outward = d / max(np.linalg.norm(d), TOL.length_mm)
        proposals.append(_proposal(ov, a, b, obstacles, opt, f"{a.gid}:{b.gid}:{n}", notes, outward))
    proposals.sort(key=lambda pj: (pj.element_a, pj.element_b, pj.key))
    if review is not None:
        review.extend(sorted(dropped, key=lambda d: (d.element_a, d.element_b, d.reason, round(d.gap_mm, 3))))
    return proposals


# ---------------------------------------------------------------------------------------------
# writing
# ---------------------------------------------------------------------------------------------

def summary_lines(path, proposals: list[ProposedJoint], out_ifc=None, review_path=None) -> list[str]:
    """What the CLI prints: a headline, then one line per proposal (id, elements, gap, length, kind, fill side)."""
    lines = [f"{path}: {len(proposals)} joint(s) proposed" + (f" -> {out_ifc}" if out_ifc else "")
             + (f", review list {review_path}" if review_path else "")]
    for p in proposals:
        lines.append(f"  {p.id}  {p.name_a} ({p.class_a}) | {p.name_b} ({p.class_b})  gap {p.gap_mm:.1f} mm, "
                     f"{p.length_mm:.0f} mm long, {p.kind}, fill {p.fill_side}, {p.confidence}")
    return lines


REVIEW_COLUMNS = ("joint_id", "name", "element_a", "name_a", "class_a", "element_b", "name_b", "class_b",
                  "gap_mm", "length_mm", "depth_mm", "kind", "preparation", "fill_side", "confidence", "decision",
                  "reason", "notes")


def review_rows(proposals: list[ProposedJoint], dropped=()) -> list[dict]:
    """One dict per proposal (decision 'proposed', reason: why it was kept), then one per dropped
    candidate (decision 'dropped', reason: why not); keys REVIEW_COLUMNS, mm rounded to 0.01."""
    rows = [
        {"joint_id": p.id, "name": p.joint.name, "element_a": p.element_a, "name_a": p.name_a, "class_a": p.class_a,
         "element_b": p.element_b, "name_b": p.name_b, "class_b": p.class_b, "gap_mm": round(p.gap_mm, 2),
         "length_mm": round(p.length_mm, 2), "depth_mm": round(p.depth_mm, 2), "kind": p.kind,
         "preparation": p.joint.preparation, "fill_side": p.fill_side, "confidence": p.confidence,
         "decision": "proposed",
         "reason": f"facing faces {p.gap_mm:.1f} mm apart over {p.length_mm:.0f} x {p.depth_mm:.0f} mm, the gap clear",
         "notes": p.notes}
        for p in proposals
    ]
    rows += [
        {"joint_id": "", "name": "", "element_a": d.element_a, "name_a": d.name_a, "class_a": d.class_a,
         "element_b": d.element_b, "name_b": d.name_b, "class_b": d.class_b, "gap_mm": round(d.gap_mm, 2),
         "length_mm": round(d.length_mm, 2), "depth_mm": round(d.depth_mm, 2), "kind": "", "preparation": "",
         "fill_side": "", "confidence": "", "decision": "dropped", "reason": d.reason, "notes": ""}
        for d in dropped
    ]
    return rows


def write_review(review_path, proposals: list[ProposedJoint], dropped=()) -> Path:
    """The review list: JSON (a list of rows) for a .json path, else CSV; written atomically."""
    rows = review_rows(proposals, dropped)
    if str(review_path).lower().endswith(".json"):
        text = json.dumps(rows, indent=2) + "\n"
    else:
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=REVIEW_COLUMNS, lineterminator="\n")
        w.writeheader()
        w.writerows(rows)
        text = buf.getvalue()
    return write_text(review_path, text)


def write_discovered(path, proposals: list[ProposedJoint], out_ifc, review_path=None, dropped=()) -> Path:
    """Write the model ``path`` plus the proposed joints to ``out_ifc`` (and the review list, with the
    ``dropped`` candidates and their reasons).

    The output is the input model (its schema, units, header, every entity unchanged) plus, per
    proposal, the joint element, its property sets, the IfcRelConnectsWithRealizingElements, the
    IfcTask and its assignment (ifc.add_joint, as docs/metadata.md asks), contained where workpiece A
    is. The input file is never written; outputs are written atomically. Returns ``out_ifc``.
    """
    import ifcopenshell.util.element as ue

    src, out = Path(path), Path(out_ifc)
    for target in (out, Path(review_path) if review_path else None):
        if target is not None and target.resolve() == src.resolve():
            raise OutputError(f"{target}: refusing to overwrite the input model; write to another path")
    f = open_ifc(src)
    editor = ModelEditor(f, NAMESPACE)  # one for every joint: making one reads the whole model
    containers: dict = {}
    owner = next(iter(f.by_type("IfcOwnerHistory")), None)
    fallback = next(iter(f.by_type("IfcBuildingStorey") or f.by_type("IfcBuilding") or f.by_type("IfcSite")), None)
    for p in proposals:
        try:
            a, b = f.by_guid(p.element_a), f.by_guid(p.element_b)
        except RuntimeError:
            raise OutputError(f"{src}: proposal {p.id} names elements that are not in this model") from None
        joint_el, _task = add_joint(f, p.joint, a, b, key=p.key, namespace=NAMESPACE, editor=editor)
        if joint_el.GlobalId != p.id:
            raise OutputError(f"{src}: proposal {p.id} was not made by discover_joints (key {p.key})")
        container = ue.get_container(a) or fallback
        if container is not None:
            containers.setdefault(container.id(), (container, []))[1].append(joint_el)
    for cid, (container, els) in sorted(containers.items()):
        f.createIfcRelContainedInSpatialStructure(
            deterministic_guid(NAMESPACE, f"contained:{container.GlobalId}:{els[0].GlobalId}"), owner,
            "discovered joints", None, els, container)
    with atomic_path(out) as tmp:
        f.write(str(tmp))
    if review_path:
        write_review(review_path, proposals, dropped)
    return out
