"""Designed cross-sections: the 2D slice of the scene's meshes in a plane.

The robot models its workpieces one cross-section at a time (seed chapter 3: the virtual joint
is "composed of 83 cross-sectional slices"; §3.5.4.2: lookup tables "may only need to be built
once for construction features with uniformly designed cross sections"). This module cuts each
object's mesh with a plane (``trimesh.intersections.mesh_plane``), chains the cut segments into
polylines (ends closer than TOL.merge_mm are one point), drops collinear vertices (a box face
split into two triangles otherwise leaves a vertex on the diagonal), and expresses them in the
plane's 2D coordinates:

- at a joint station s: the plane through ``joint.frame_at(s)``'s origin with normal g, in the
  gap frame's (x, y) (seed eqs 4.29-4.36);
- in a sensor's scan plane: the plane through the emitter with normal sensor +y, in the
  sensor's (x, z) (a profile point's coordinates);
- in any plane frame: its x-y plane by default, or any two of its axes.

A closed polyline repeats its first point at its end and runs counter-clockwise in the section
coordinates; an open one starts at its lexicographically smaller end.

A plane lying exactly on a mesh face (a station at the end face of a box) gets trimesh's rule:
an edge on the plane counts only when its face lies on the plane's positive side, so a box is
cut at its start face but not at its end face.

Example::

    import trimesh
    from bimadapt.decompose.section import section_in_plane
    box = trimesh.creation.box(extents=[10, 20, 30])
    sec = section_in_plane({"box": (box.vertices, box.faces)}, np.eye(4))
    sec.polylines["box"][0]    # the 10 x 20 rectangle, (5, 2), closed
"""

from __future__ import annotations

import hashlib
import threading
from collections import OrderedDict
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from ..frames import check_pose, invert
from ..geometry.mesh import signed_area
from ..model.scene import Joint, Scene
from ..tolerance import TOL
from .raycast import mesh_arrays


@dataclass(frozen=True, eq=False)
class Section:
    """The cross-section of named objects in one plane.

    station_mm : float, the joint station (0 for a general plane).
    polylines : dict object id -> list of (k, 2) float64 arrays, mm, section coordinates
        (joint frame (x, y) for a joint section, sensor (x, z) for a scan-plane section).
    closed : dict object id -> list of bool, one per polyline; a closed one repeats its first point.
    T_world_plane : (4, 4) float, the plane's frame; axes : the two of its axes used as coordinates.
    Objects that the plane misses map to empty lists.
    """

    station_mm: float
    polylines: dict
    closed: dict
    T_world_plane: np.ndarray = field(default_factory=lambda: np.eye(4))
    axes: tuple = (0, 1)

    def to_world(self, points) -> np.ndarray:
        """(n, 3) world points, mm, of (n, 2) section coordinates ``points``."""
        p = np.asarray(points, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 2:
            raise ValueError(f"points: expected (n, 2), got shape {p.shape}")
        local = np.zeros((len(p), 3))
        local[:, self.axes[0]] = p[:, 0]
        local[:, self.axes[1]] = p[:, 1]
        T = self.T_world_plane
        return local @ T[:3, :3].T + T[:3, 3]

    def with_plane(self, station_mm: float, T_world_plane) -> "Section":
        """The same 2D polylines placed at another station / plane (a uniform joint)."""
        return Section(float(station_mm), self.polylines, self.closed, np.asarray(T_world_plane, float), self.axes)


def as_trimeshes(objects) -> dict:
    """dict id -> trimesh.Trimesh (unprocessed) for a Scene, a RayCaster's meshes or a mapping of
    Workpiece / (vertices, faces) / Trimesh. Build once and pass around to avoid rebuilding."""
    import trimesh

    if isinstance(objects, Scene):
        objects = objects.objects
    if not isinstance(objects, Mapping):
        raise ValueError("objects: expected a Scene or a mapping id -> mesh")
    out = {}
    for k, obj in objects.items():
        if isinstance(obj, trimesh.Trimesh):
            out[str(k)] = obj
        else:
            v, f = mesh_arrays(obj, name=str(k))
            out[str(k)] = trimesh.Trimesh(vertices=v, faces=f, process=False)
    return out


def chain_segments(segments, merge_mm: float = TOL.merge_mm) -> tuple[list[np.ndarray], list[bool]]:
    """Chain 2D segments into polylines.

    segments : (m, 2, 2) float, mm. Ends closer than ``merge_mm`` are one point (their mean).
    Returns (polylines, closed): a list of (k, 2) arrays and one bool per polyline; closed ones
    repeat their first point. Zero-length and duplicate segments are dropped. At a vertex shared
    by more than two segments the walk continues along any unused one.
    """
    from scipy.spatial import cKDTree

    seg = np.asarray(segments, dtype=np.float64)
    if seg.size == 0:
        return [], []
    if seg.ndim != 3 or seg.shape[1:] != (2, 2):
        raise ValueError(f"segments: expected (m, 2, 2), got shape {seg.shape}")
    pts = seg.reshape(-1, 2)
    # union-find over end points closer than merge_mm
    parent = np.arange(len(pts))

    def find(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for i, j in cKDTree(pts).query_pairs(merge_mm, output_type="ndarray"):
        ri, rj = find(i), find(j)
        if ri != rj:
            parent[max(ri, rj)] = min(ri, rj)
    roots = np.array([find(i) for i in range(len(pts))])
    uniq, node = np.unique(roots, return_inverse=True)
    coords = np.zeros((len(uniq), 2))
    np.add.at(coords, node, pts)
    coords /= np.bincount(node, minlength=len(uniq))[:, None]
    edges = node.reshape(-1, 2)
    edges = edges[edges[:, 0] != edges[:, 1]]
    if len(edges) == 0:
        return [], []
    edges = np.unique(np.sort(edges, axis=1), axis=0)
    adj: dict[int, list[int]] = {}
    for e, (a, b) in enumerate(edges):
        adj.setdefault(int(a), []).append(e)
        adj.setdefault(int(b), []).append(e)
    used = np.zeros(len(edges), dtype=bool)

    def walk(start):
        path = [start]
        cur = start
        while True:
            nxt = next((e for e in adj[cur] if not used[e]), None)
            if nxt is None:
                return path
            used[nxt] = True
            a, b = edges[nxt]
            cur = int(b) if int(a) == cur else int(a)
            path.append(cur)
            if cur == start:
                return path

    polylines, closed = [], []
    # open chains first (start at odd-degree nodes), then the remaining loops
    starts = [n for n in sorted(adj) if len(adj[n]) % 2 == 1] + sorted(adj)
    for s in starts:
        while any(not used[e] for e in adj[s]):
            path = walk(s)
            is_closed = len(path) > 3 and path[0] == path[-1]
            polylines.append(coords[path])
            closed.append(is_closed)
    return [_canonical(p, c) for p, c in zip(polylines, closed)], closed


def simplify_polyline(points, closed: bool, tol_mm: float = TOL.length_mm) -> np.ndarray:
    """Drop vertices lying on the straight line of their neighbours (within ``tol_mm``).

    points : (k, 2) float, mm; a closed polyline repeats its first point. Returns (k', 2).
    """
    p = np.asarray(points, dtype=np.float64)
    if closed:
        ring = p[:-1]
        changed = True
        while changed and len(ring) > 3:
            changed = False
            prev, nxt = np.roll(ring, 1, axis=0), np.roll(ring, -1, axis=0)
            dev = _point_line_distance(ring, prev, nxt)
            i = int(np.argmin(dev))
            if dev[i] < tol_mm:
                ring = np.delete(ring, i, axis=0)
                changed = True
        return _canonical(np.vstack([ring, ring[:1]]), True)
    keep = list(range(len(p)))
    changed = True
    while changed and len(keep) > 2:
        changed = False
        q = p[keep]
        dev = _point_line_distance(q[1:-1], q[:-2], q[2:])
        i = int(np.argmin(dev))
        if dev[i] < tol_mm:
            del keep[i + 1]
            changed = True
    return p[keep]


def section_in_plane(objects, T_world_plane, axes=(0, 1), station_mm: float = 0.0, simplify: bool = True) -> Section:
    """Cut every object with a plane and return its polylines in the plane's 2D coordinates.

    objects : Scene or mapping id -> Workpiece / (vertices (V, 3) mm, faces (F, 3)) / Trimesh.
    T_world_plane : (4, 4) pose; the plane passes through its origin, spanned by its two axes
        ``axes`` (e.g. (0, 1): its x-y plane; (0, 2): its x-z plane); the other axis is the normal.
    Returns a Section whose points are (T_plane components along axes[0], axes[1]), mm.
    """
    T = check_pose(T_world_plane, "T_world_plane")
    axes = tuple(int(a) for a in axes)
    if len(axes) != 2 or axes[0] == axes[1] or not all(a in (0, 1, 2) for a in axes):
        raise ValueError(f"axes: expected two distinct axes out of 0, 1, 2, got {axes}")
    normal_axis = 3 - axes[0] - axes[1]
    meshes = as_trimeshes(objects)
    polylines, closed = {}, {}
    for k, mesh in meshes.items():
        polylines[k], closed[k] = _cut(mesh, T, axes, normal_axis, simplify)
    return Section(float(station_mm), polylines, closed, T, axes)


CUT_MEMO_SIZE = 4096
"""Cuts kept (object mesh, plane, axes): the same object cut in the same plane again (a reference
pose's view and the as-perceived mesh at that profile; a warm core process's repeated adapt)."""
_CUTS: OrderedDict = OrderedDict()
_CUTS_LOCK = threading.Lock()


def _cut(mesh, T, axes, normal_axis, simplify) -> tuple[list, list]:
    """(polylines, closed) of one trimesh cut by the plane of pose T, memoised by content: the
    mesh's vertex and face bytes, T's bytes, the axes and ``simplify`` (so never stale). The arrays
    returned are shared, read-only."""
    v, f = np.ascontiguousarray(mesh.vertices, dtype=np.float64), np.ascontiguousarray(mesh.faces, dtype=np.int64)
    h = hashlib.blake2b(v.tobytes(), digest_size=16)
    h.update(f.tobytes())
    h.update(np.ascontiguousarray(T, dtype=np.float64).tobytes())
    key = (h.digest(), v.shape, f.shape, axes, bool(simplify))
    with _CUTS_LOCK:
        hit = _CUTS.get(key)
        if hit is not None:
            _CUTS.move_to_end(key)
    if hit is not None:
        return list(hit[0]), list(hit[1])
    import trimesh

    n, o = T[:3, normal_axis], T[:3, 3]
    d = (mesh.vertices - o) @ n
    pl, cl = [], []
    if not (d.min() > TOL.length_mm or d.max() < -TOL.length_mm):
        segs = trimesh.intersections.mesh_plane(mesh, n, o)
        if len(segs):
            Ti = invert(T)
            local = segs.reshape(-1, 3) @ Ti[:3, :3].T + Ti[:3, 3]
            seg2 = local[:, list(axes)].reshape(-1, 2, 2)
            pl, cl = chain_segments(seg2)
            if simplify:
                pl = [simplify_polyline(p, c) for p, c in zip(pl, cl)]
    for p in pl:
        p.setflags(write=False)
    with _CUTS_LOCK:
        _CUTS[key] = (tuple(pl), tuple(cl))
        while len(_CUTS) > CUT_MEMO_SIZE:
            _CUTS.popitem(last=False)
    return list(pl), list(cl)


def joint_section(objects, joint: Joint, s_mm: float, simplify: bool = True) -> Section:
    """The designed cross-section at station ``s_mm`` of ``joint``: the plane through
    ``joint.frame_at(s_mm)``'s origin with normal g, in gap-frame (x, y) mm (seed eqs 4.29-4.36)."""
    return section_in_plane(objects, joint.frame_at(s_mm), axes=(0, 1), station_mm=s_mm, simplify=simplify)


def scan_plane_section(objects, T_world_sensor, simplify: bool = True) -> Section:
    """The cross-section in a sensor's scan plane (its x-z plane), in sensor (x, z) mm."""
    return section_in_plane(objects, T_world_sensor, axes=(0, 2), simplify=simplify)


def section_distance(a: Section, b: Section) -> float:
    """How far two sections differ, mm, in their own 2D coordinates; inf if their structure differs.

    Structure: the same objects, the same number of polylines per object with the same closed
    flags and vertex counts (after collinear simplification). Distance: the largest distance of
    any vertex or segment midpoint of one section from the other's polylines, both ways.
    """
    if set(a.polylines) != set(b.polylines):
        return float("inf")
    worst = 0.0
    for k in a.polylines:
        pa = [simplify_polyline(p, c) for p, c in zip(a.polylines[k], a.closed[k])]
        pb = [simplify_polyline(p, c) for p, c in zip(b.polylines[k], b.closed[k])]
        sig_a = sorted((bool(c), len(p)) for p, c in zip(pa, a.closed[k]))
        sig_b = sorted((bool(c), len(p)) for p, c in zip(pb, b.closed[k]))
        if sig_a != sig_b:
            return float("inf")
        if not pa:
            continue
        worst = max(worst, _directed(pa, pb), _directed(pb, pa))
    return worst


class JointDecomposition:
    """The designed sections of a joint's scene, computed once when the joint is uniform.

    objects : Scene or mapping id -> mesh (all objects are sectioned: workpieces and background).
    joint : the Joint whose stations are asked for.
    n_check : how many stations test uniformity: the midpoints of ``n_check`` equal parts of the
        joint (so no check lands on an end face). The joint is uniform when every check section is
        within ``tol_mm`` (TOL.section_uniform_mm) of the first (``section_distance``). A change
        of section between two check stations is not detected.
    """

    def __init__(self, objects, joint: Joint, n_check: int = 5, tol_mm: float = TOL.section_uniform_mm):
        if not isinstance(joint, Joint):
            raise ValueError(f"joint: expected a bimadapt.model.scene.Joint, got {type(joint).__name__}")
        if n_check < 2:
            raise ValueError(f"n_check: need at least 2 check stations, got {n_check}")
        self.joint = joint
        self.meshes = as_trimeshes(objects)
        L = float(joint.length_mm)
        self.check_stations = tuple((np.arange(n_check) + 0.5) * L / n_check)
        checks = [joint_section(self.meshes, joint, s) for s in self.check_stations]
        self.deviation_mm = max(section_distance(checks[0], c) for c in checks[1:])
        self.uniform = bool(self.deviation_mm <= tol_mm)
        self._reference = checks[0] if self.uniform else None
        if self._reference is not None:
            for pl in self._reference.polylines.values():
                for p in pl:
                    p.setflags(write=False)
        self._cached = lru_cache(maxsize=256)(self._compute)

    def _compute(self, s_mm: float) -> Section:
        return joint_section(self.meshes, self.joint, s_mm)

    def section_at(self, s_mm: float) -> Section:
        """The designed Section at station ``s_mm``; the cached one (re-placed) for a uniform joint.

        The polylines of a uniform joint's sections are shared and read-only.
        """
        s = float(s_mm)
        if not np.isfinite(s):
            raise ValueError(f"s_mm: station must be finite, got {s_mm}")
        if self._reference is not None:
            return self._reference.with_plane(s, self.joint.frame_at(s))
        return self._cached(s)


def _point_line_distance(p, a, b) -> np.ndarray:
    ab = b - a
    L = np.linalg.norm(ab, axis=1)
    cross = ab[:, 0] * (p - a)[:, 1] - ab[:, 1] * (p - a)[:, 0]
    with np.errstate(invalid="ignore", divide="ignore"):
        dev = np.where(L > 0, np.abs(cross) / np.where(L > 0, L, 1.0), np.linalg.norm(p - a, axis=1))
    return dev


def _canonical(p: np.ndarray, closed: bool) -> np.ndarray:
    if closed:
        ring = p[:-1]
        if signed_area(ring) < 0:
            ring = ring[::-1]
        i = int(np.lexsort((ring[:, 1], ring[:, 0]))[0])
        ring = np.roll(ring, -i, axis=0)
        return np.vstack([ring, ring[:1]])
    if tuple(p[-1]) < tuple(p[0]):
        return p[::-1].copy()
    return p


def _segments_distance(points, polylines) -> np.ndarray:
    """(n,) distance of each point to the nearest segment of any polyline."""
    segs = np.vstack([np.stack([q[:-1], q[1:]], axis=1) for q in polylines if len(q) > 1])
    a, b = segs[:, 0], segs[:, 1]
    ab = b - a
    L2 = np.einsum("ij,ij->i", ab, ab)
    ap = points[:, None, :] - a[None]
    u = np.clip(np.einsum("nij,ij->ni", ap, ab) / np.where(L2 > 0, L2, 1.0), 0.0, 1.0)
    proj = a[None] + u[..., None] * ab[None]
    return np.min(np.linalg.norm(points[:, None, :] - proj, axis=2), axis=1)


def _directed(pa, pb) -> float:
    pts = np.vstack([np.vstack([q, 0.5 * (q[:-1] + q[1:])]) for q in pa])
    return float(np.max(_segments_distance(pts, pb)))
