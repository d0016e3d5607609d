"""The expected views along a joint: per profile pose, the designed scene's visible edges in its scan
plane (seed 4.3.4's "what the robot expects to see"), ray cast with the profiler's line of sight and
shared between poses whose views agree (a uniform joint's symmetry along g).

Example::

    from bimadapt.decompose.expected import ExpectedViews
    views = ExpectedViews(scene, joint, spec, reuse_mm=1.0, reuse_deg=0.1)
    view = views.view_at(scan.poses[i])        # ExpectedView: view.model, view.to_reference
    pts = view.points_in_reference(scan.profile(i))
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ..frames import invert
from ..geometry.inplane import Pose2D
from ..model.scene import Joint, Scene


def station_of(joint: Joint, T_world_sensor) -> float:
    """Station (mm) of a scan plane along the designed joint: where the emitter projects on its axis."""
    T = np.asarray(T_world_sensor)
    return float((T[:3, 3] - joint.T_world_joint[:3, 3]) @ joint.direction)


@dataclass(frozen=True, eq=False)
class ExpectedView:
    """The expected visible edges for one profile: a (possibly shared) view and how to use it.

    key : the cache key of the view (profiles with one key share the view and its lookup tables).
    model : dict object id -> list of (k, 2) visible polylines, mm, in the REFERENCE pose's scan plane.
    T_world_reference : (4, 4) the sensor pose the view was ray cast from.
    to_reference : None (the profile's own pose), or the Pose2D that maps the profile's (x, z) points
        into the reference scan plane (an in-plane rigid motion; the joint's uniformity along g
        makes it exact up to occlusion changes, see ExpectedViews).
    """

    key: object
    model: dict
    T_world_reference: np.ndarray
    to_reference: object = None

    def points_in_reference(self, points) -> np.ndarray:
        """(n, 2) the profile's points mapped into the reference scan plane."""
        return points if self.to_reference is None else self.to_reference.apply(points)

    def fit_in_profile(self, fit):
        """A FitResult against the reference view -> the same fit in the profile's own scan plane.

        With M = to_reference and F the fit (model -> data, reference plane), the profile's fit is
        M^-1 o F o M; its covariance is carried by the Jacobian of that map (x, z mm, theta deg).
        """
        M = self.to_reference
        if M is None or fit is None:
            return fit
        F = fit.pose
        # scalar arithmetic (a profile's hot path): own = (Rm^T Rf Rm, Rm^T (Rf tm + tf - tm))
        am, af = math.radians(M.theta), math.radians(F.theta)
        cm, sm, cf, sf = math.cos(am), math.sin(am), math.cos(af), math.sin(af)
        ux = cf * M.x - sf * M.z + F.x - M.x
        uz = sf * M.x + cf * M.z + F.z - M.z
        own = Pose2D(cm * ux + sm * uz, -sm * ux + cm * uz, -M.theta + F.theta + M.theta)
        cov = np.asarray(fit.covariance, dtype=np.float64)
        if np.all(np.isfinite(cov)):
            # d own.t / d theta_f (per degree) = Rm^T dRf/dtheta tm
            k = math.pi / 180.0
            dx, dz = (-sf * M.x - cf * M.z) * k, (cf * M.x - sf * M.z) * k
            J = np.array([[cm, sm, cm * dx + sm * dz], [-sm, cm, -sm * dx + cm * dz], [0.0, 0.0, 1.0]])
            cov = J @ cov @ J.T
        return replace(fit, pose=own, covariance=cov)


class ExpectedViews:
    """The expected visible edges per profile pose, shared between poses whose views agree.

    On a uniform joint the designed scene is invariant under a shift along the joint (g), so a
    sensor pose sees what a pose shifted along g sees. A profile's pose is shifted along g into the
    scan plane of a cached reference pose; what remains is the in-plane rigid motion M between the
    two scan planes (x, z, theta) and an out-of-plane tilt. The profile then uses the reference's
    view with its points mapped by M (exact for the surfaces; the visible pieces' ends at occlusions
    and at the field of view move by about |M| x depth / range, 0.03 mm for 1 mm at 500 mm). A pose
    reuses a view when its in-plane offset from the reference is within ``reuse_mm``, its in-plane
    angle within ``reuse_deg`` and its tilt within ``reuse_deg``: the key is the pose relative to the
    joint quantized to those cells (a dict, no search). A non-uniform joint casts each profile's
    view from its own pose.
    """

    def __init__(self, scene: Scene, joint: Joint, spec, reuse_mm: float = 1.0, reuse_deg: float = 0.1):
        from .raycast import RayCaster
        from .section import JointDecomposition
        from .visibility import default_line_of_sight

        self.scene, self.joint, self.spec = scene, joint, spec
        self.reuse_mm, self.reuse_deg = float(reuse_mm), float(reuse_deg)
        self.caster = RayCaster(scene.objects)
        self.los = default_line_of_sight(spec)
        self.uniform = JointDecomposition(scene, joint).uniform
        self._cache: dict = {}
        self._R0 = None
        self._T_joint_world = None
        self.casts = 0

    def cast(self, T_world_sensor) -> dict:
        """dict object id -> list of (k, 2) visible polylines, sensor (x, z) mm, ray cast at the pose."""
        from .visibility import VisibilityOptions, visible_surfaces

        self.casts += 1
        # what the profiler returns: the seen surfaces less those met beyond its grazing limit
        vis = visible_surfaces(None, T_world_sensor, self.spec, self.los, caster=self.caster,
                               options=VisibilityOptions(max_incidence_deg=self.spec.max_incidence_deg))
        return {k: v for k, v in vis.polylines.items() if v}

    def _relative(self, T_world_sensor):
        """The pose relative to the designed joint frame, shifted along g so its emitter lies on the
        joint frame's x-y plane through s = 0 (a uniform joint's symmetry), (4, 4)."""
        return self._relative_many(np.asarray(T_world_sensor, dtype=np.float64)[None])[0]

    def _relative_many(self, T):
        """``_relative`` of poses T (P, 4, 4) at once, (P, 4, 4)."""
        if self._T_joint_world is None:
            self._T_joint_world = invert(self.joint.T_world_joint)
        s = (T[:, :3, 3] - self.joint.T_world_joint[:3, 3]) @ self.joint.direction  # station_of
        # frame_at(s)^-1 = translation(-s along the joint frame's z) @ T_joint_world
        rel = np.matmul(self._T_joint_world, T)
        rel[:, 2, 3] -= s
        return rel

    def _key(self, rel):
        return self._keys(rel[None])[0]

    def _keys(self, rel):
        """Cache keys of relative poses rel (P, 4, 4): a list of P tuples."""
        # orientation: the small rotation from the first pose's (vee of its skew part), in reuse_deg
        # cells; position: the emitter in the joint's x-y plane (g removed by the shift), reuse_mm cells
        if self._R0 is None:
            self._R0 = rel[0, :3, :3].copy()
        A = np.matmul(self._R0.T, rel[:, :3, :3])
        w = 0.5 * np.stack([A[:, 2, 1] - A[:, 1, 2], A[:, 0, 2] - A[:, 2, 0], A[:, 1, 0] - A[:, 0, 1]], axis=1)
        q_mm, q_rad = self.reuse_mm, np.radians(self.reuse_deg)
        k = np.column_stack([np.floor(w / q_rad), np.floor(rel[:, 0, 3] / q_mm), np.floor(rel[:, 1, 3] / q_mm)])
        return [tuple(int(v) for v in row) for row in k.astype(np.int64)]

    def prepare(self, poses) -> None:
        """Compute the per-pose part of ``view_at`` for poses (P, 4, 4) at once (vectorised: a scan's
        profiles), for ``view_of(i)`` to use; the views themselves are cast when first asked for."""
        T = np.ascontiguousarray(poses, dtype=np.float64).reshape(-1, 4, 4)
        self._batch = {"T": T, "maps": {}}
        if self.uniform:
            rel = self._relative_many(T)
            keys = self._keys(rel)
            groups: dict = {}
            for i, k in enumerate(keys):
                groups.setdefault(k, []).append(i)
            self._batch.update(rel=rel, keys=keys, groups={k: np.asarray(v) for k, v in groups.items()})

    def view_of(self, i: int) -> ExpectedView:
        """The ExpectedView of pose ``i`` of the last ``prepare`` (the same view as ``view_at``)."""
        b = self._batch
        if not self.uniform:
            return ExpectedView(None, self.cast(b["T"][i]), b["T"][i])
        key = b["keys"][i]
        view = self._reference(key, b["rel"][i])
        maps = b["maps"]
        if i not in maps:  # the in-plane maps of every pose of this key at once
            idx = b["groups"][key]
            for j, m in zip(idx.tolist(), self._to_reference(key, b["rel"][idx])):
                maps[j] = m
        return ExpectedView(view.key, view.model, view.T_world_reference, maps[i])

    def _reference(self, key, rel) -> ExpectedView:
        """The cached view of ``key``, cast from ``rel`` (4, 4) shifted to the joint's middle when new."""
        hit = self._cache.get(key)
        if hit is None:
            # cast from the pose shifted to the joint's middle: a plane that is not normal to the
            # joint cuts the workpieces' end faces near the ends, which the other poses of the cell
            # would not see
            T_ref = self.joint.frame_at(0.5 * self.joint.length_mm) @ rel
            hit = self._cache[key] = (rel, ExpectedView(key, self.cast(T_ref), T_ref), invert(rel))
        return hit[1]

    def _to_reference(self, key, rel) -> list:
        """Pose2D per relative pose rel (n, 4, 4) of ``key``'s cell: the map of its scan plane's
        points into the reference's."""
        rel_ref, _, ref_rel = self._cache[key]
        # shift along g (the joint frame's z) so that the pose lies in the reference's scan plane
        y_ref = rel_ref[:3, 1]
        a = -((rel[:, :3, 3] - rel_ref[:3, 3]) @ y_ref) / float(y_ref[2])
        t = rel[:, :3, 3].copy()
        t[:, 2] += a
        # T_reference_profile = ref_rel @ shifted (profile points -> reference plane): the rows of
        # its x and z only
        Rr = ref_rel[(0, 2), :3]
        txz = t @ Rr.T + ref_rel[(0, 2), 3]
        cs = rel[:, :3, 0] @ Rr.T
        th = np.degrees(np.arctan2(cs[:, 1], cs[:, 0]))
        return [Pose2D(float(x), float(z), float(h)) for (x, z), h in zip(txz, th)]

    def view_at(self, T_world_sensor) -> ExpectedView:
        """The ExpectedView of a profile recorded at ``T_world_sensor`` (4, 4)."""
        T = np.asarray(T_world_sensor, dtype=np.float64)
        if not self.uniform:
            return ExpectedView(None, self.cast(T), T)
        rel = self._relative(T)
        key = self._key(rel)
        view = self._reference(key, rel)
        return ExpectedView(view.key, view.model, view.T_world_reference, self._to_reference(key, rel[None])[0])

    def model_at(self, T_world_sensor) -> dict:
        """dict object id -> list of (k, 2) visible polylines, sensor (x, z) mm, at the pose (the
        reference view mapped into the pose's own scan plane)."""
        v = self.view_at(T_world_sensor)
        if v.to_reference is None:
            return v.model
        back = v.to_reference.inverse()
        return {k: [back.apply(p) for p in pl] for k, pl in v.model.items()}
