"""Ray casting against the scene's meshes: the one engine behind visibility and profile simulation.

The robot "uses ray casting to isolate the surfaces of the objects it expects to see in its data"
(seed section 4.3.4, after Lundeen et al. [67]). A RayCaster wraps Intel Embree 4 through
``embreex`` (a robust-traversal BVH scene; both faces of a triangle are hit, a ray runs from t = 0
to infinity): build it once for a set of named meshes, then cast any number of rays. embreex
imports in milliseconds; Open3D's ``RaycastingScene`` (the same Embree kernels, the engine before)
pulls its visualisation stack in at import (1.3 s) and stays the reference of the tests only.

Precision: Embree works in float32. To keep millimetre scenes far from the world origin (site
coordinates) accurate, vertices and ray origins are shifted by the scene's bounding-box centre
before the cast, and every hit distance is then recomputed in float64 against the exact plane
of the hit triangle, so ``t`` is exact to float64 rounding, not to float32.

Example::

    import numpy as np, trimesh
    from bimadapt.decompose.raycast import RayCaster
    box = trimesh.creation.box(extents=[100, 98, 15])
    caster = RayCaster({"A": (box.vertices, box.faces)})
    hits = caster.cast([[0, 0, 500]], [[0, 0, -1]])
    hits.t            # array([492.5])
    caster.ids[hits.index[0]]   # 'A'
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from ..errors import GeometryError
from ..model.scene import Workpiece
from ..tolerance import TOL

MISS = -1
"""Object index of a ray that hits nothing."""


def mesh_arrays(obj, name: str = "object") -> tuple[np.ndarray, np.ndarray]:
    """(vertices (V, 3) float64 mm, faces (F, 3) int64) of a Workpiece or a (vertices, faces) pair.

    Raises GeometryError naming ``name`` for an empty or ill-shaped mesh.
    """
    if isinstance(obj, Workpiece):
        v, f = obj.vertices, obj.faces
    else:
        try:
            v, f = obj
        except (TypeError, ValueError):
            raise ValueError(f"{name}: expected a Workpiece or a (vertices, faces) pair") from None
    v = np.asarray(v, dtype=np.float64)
    f = np.asarray(f)
    if v.ndim != 2 or v.shape[1] != 3 or len(v) < 3:
        raise GeometryError(f"{name}: vertices must be (V, 3) with V >= 3, got shape {v.shape}")
    if f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
        raise GeometryError(f"{name}: faces must be (F, 3) with F >= 1, got shape {f.shape}")
    if not np.all(np.isfinite(v)):
        raise GeometryError(f"{name}: vertices have non-finite coordinates")
    f = f.astype(np.int64)
    if f.min() < 0 or f.max() >= len(v):
        raise GeometryError(f"{name}: face indices out of range 0..{len(v) - 1}")
    return v, f


@dataclass(frozen=True, eq=False)
class RayHits:
    """The first hit of each ray.

    t : (n,) float64, mm along the unit ray direction; inf for a miss.
    index : (n,) int64, index into ``RayCaster.ids`` of the hit object; MISS (-1) for a miss.
    normal : (n, 3) float64, unit normal of the hit triangle (by its winding, outward for a
        consistently wound closed mesh), world; zeros for a miss.
    triangle : (n,) int64, the hit triangle's index within its object's faces; -1 for a miss.
    """

    t: np.ndarray
    index: np.ndarray
    normal: np.ndarray
    triangle: np.ndarray

    @property
    def hit(self) -> np.ndarray:
        """(n,) bool, True where the ray hit something."""
        return self.index != MISS


class RayCaster:
    """A ray-casting scene over named meshes (world frame, mm). Build once, cast often.

    objects : mapping id -> Workpiece or (vertices (V, 3) mm, faces (F, 3) int). The order of
    the mapping fixes ``ids``; hit ``index`` values index into it.
    """

    def __init__(self, objects: Mapping):
        from embreex import rtcore_scene
        from embreex.mesh_construction import TriangleMesh

        if not isinstance(objects, Mapping) or len(objects) == 0:
            raise ValueError("objects: expected a non-empty mapping id -> mesh")
        self.ids: tuple[str, ...] = tuple(str(k) for k in objects)
        self.meshes: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        for k in objects:
            self.meshes[str(k)] = mesh_arrays(objects[k], name=str(k))
        allv = np.vstack([v for v, _ in self.meshes.values()])
        self.centre = 0.5 * (allv.min(axis=0) + allv.max(axis=0))
        self._scene = rtcore_scene.EmbreeScene(robust=True)
        tri_v0, tri_n, offsets = [], [], [0]
        for v, f in self.meshes.values():
            # Embree numbers the geometries of a scene 0, 1, ... in the order they are attached
            TriangleMesh(self._scene, np.ascontiguousarray(v - self.centre, dtype=np.float32),
                         np.ascontiguousarray(f, dtype=np.int32))
            a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
            n = np.cross(b - a, c - a)
            ln = np.linalg.norm(n, axis=1, keepdims=True)
            n = np.divide(n, ln, out=np.zeros_like(n), where=ln > 0)
            tri_v0.append(a)
            tri_n.append(n)
            offsets.append(offsets[-1] + len(f))
        self._tri_v0 = np.vstack(tri_v0)
        self._tri_n = np.vstack(tri_n)
        self._tri_offset = np.asarray(offsets, dtype=np.int64)
        # embreex builds the BVH on the first cast: do it here, so threads casting at once (a batch
        # on threads) never race to commit one scene
        self._scene.run(np.zeros((1, 3), np.float32), np.array([[0.0, 0.0, 1.0]], np.float32))
        self._trimeshes = None

    @property
    def trimeshes(self) -> dict:
        """dict id -> trimesh.Trimesh of the same meshes (built on first use, then kept)."""
        if self._trimeshes is None:
            import trimesh

            self._trimeshes = {k: trimesh.Trimesh(vertices=v, faces=f, process=False) for k, (v, f) in self.meshes.items()}
        return self._trimeshes

    def __len__(self) -> int:
        return len(self.ids)

    def index_of(self, object_id: str) -> int:
        """Index of ``object_id`` in ``ids``; ValueError naming it when unknown."""
        try:
            return self.ids.index(object_id)
        except ValueError:
            raise ValueError(f"object_id: unknown object '{object_id}' (known: {', '.join(self.ids)})") from None

    def cast(self, origins, directions) -> RayHits:
        """First hits of rays from ``origins`` along ``directions``.

        origins : (n, 3) float, mm, world. directions : (n, 3) float, world, any non-zero length
        (normalised here; t is in mm). Returns RayHits with (n,) t, index, triangle, (n, 3) normal.
        """
        o = np.asarray(origins, dtype=np.float64)
        d = np.asarray(directions, dtype=np.float64)
        if o.ndim != 2 or o.shape[1] != 3:
            raise ValueError(f"origins: expected (n, 3), got shape {o.shape}")
        if d.shape != o.shape:
            raise ValueError(f"directions: expected shape {o.shape} like origins, got {d.shape}")
        n = len(o)
        if n == 0:
            return RayHits(np.zeros(0), np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros(0, np.int64))
        ln = np.linalg.norm(d, axis=1)
        if not np.all(ln > 0) or not np.all(np.isfinite(o)):
            raise ValueError("directions: every ray needs a finite origin and a non-zero direction")
        d = d / ln[:, None]
        ans = self._scene.run(np.ascontiguousarray(o - self.centre, dtype=np.float32),
                              np.ascontiguousarray(d, dtype=np.float32), output=1)
        gid = ans["geomID"].astype(np.int64)
        prim = ans["primID"].astype(np.int64)
        hit = gid >= 0  # embreex: -1 for a miss
        index = np.where(hit, gid, MISS)
        tri = np.where(hit, prim, -1)
        t = np.full(n, np.inf)
        normal = np.zeros((n, 3))
        if np.any(hit):
            g = self._tri_offset[index[hit]] + prim[hit]
            nn = self._tri_n[g]
            # exact float64 distance to the hit triangle's plane
            den = np.einsum("ij,ij->i", nn, d[hit])
            num = np.einsum("ij,ij->i", nn, self._tri_v0[g] - o[hit])
            t32 = ans["tfar"].astype(np.float64)[hit]
            ok = np.abs(den) > np.sin(np.radians(TOL.angle_deg))
            t_exact = np.where(ok, num / np.where(ok, den, 1.0), t32)
            t[hit] = t_exact
            normal[hit] = nn
        return RayHits(t=t, index=index, normal=normal, triangle=tri)

    def first_hit_distance_to(self, origins, targets) -> tuple[np.ndarray, np.ndarray]:
        """Distance to each target and the first-hit distance along the ray towards it.

        origins : (n, 3) or (3,) float, mm, world. targets : (n, 3) float, mm, world.
        Returns (dist (n,), t (n,)), both mm; the target is in sight when t >= dist - TOL.ray_mm.
        """
        p = np.asarray(targets, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 3:
            raise ValueError(f"targets: expected (n, 3), got shape {p.shape}")
        o = np.broadcast_to(np.asarray(origins, dtype=np.float64), p.shape)
        d = p - o
        dist = np.linalg.norm(d, axis=1)
        t = np.full(len(p), np.inf)
        ok = dist > TOL.length_mm
        if np.any(ok):
            t[ok] = self.cast(o[ok], d[ok]).t
        t[~ok] = 0.0  # a target at the origin itself is in sight
        dist[~ok] = 0.0
        return dist, t
