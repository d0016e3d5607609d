"""As-built generators: what the robot will really find, with exact ground truth.

The designed model says where a joint should be; an as-built says where the workpieces really are.
Each generator returns an :class:`AsBuilt`: closed triangle meshes by object id (the same ids as the
design model's, so a simulated scan can be matched against the design) and the ground truth of the
joint, both in the robot's frame ("world" as the robot believes it, docs/architecture.md).

Ground truth is what the sensor cuts: at station ``s`` (mm along the *designed* joint) the data
collection plan puts the scan plane through the designed gap frame at ``s``, normal to the designed
path tangent (seed 4.3.3). The true corners p1..p4 at ``s`` are where the true corner curves of the
workpieces cross that plane; the true gap frame is built from them with the seed's aggregated-level
equations (4.33-4.36, the path tangent being the exact derivative of the section midpoints along
``s``), and width and fill area from :func:`bimadapt.joint.profile.profile_geometry` (4.7, 4.14) in
that plane. For the CNC specimens of 4.4.3 the corner curves are the closed-form functions of eqs
4.42-4.51 (the meshes approximate them to a computed chord error); for every other generator the
lofted mesh *is* the as-built and its corner edges are the truth.

Generators: the five specimens (:func:`specimen`), the randomized virtual joint of 3.6.2.1
(:func:`virtual_joint`), a foam board broken in two (:func:`random_joint`), a door jamb and casing
(:func:`door_frame`), the arbitrary object of 3.6.1 (:func:`arbitrary_object`). Modifiers compose
with any of them: :func:`with_background`, :func:`with_cable`, :func:`with_occluder`,
:func:`with_believed_error`. :func:`asbuilt_from_spec` builds one from a small JSON spec.

Example::

    >>> import numpy as np
    >>> from bimadapt.sense.asbuilt import specimen
    >>> ab = specimen("narrow-wide", mount=None)
    >>> sorted(ab.meshes), ab.truth.width_mm.shape
    (['A', 'B'], (51,))
    >>> w = ab.truth_at(np.linspace(0.0, 100.0, 601)).width_mm
    >>> round(float(w.min()), 3), round(float(w.max()), 3)
    (2.0, 6.0)
"""

from __future__ import annotations

import inspect
import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ...errors import AsBuiltSpecError, GeometryError
from ...frames import check_pose, frame_from_axes, invert, make_pose, pose_from_xyzabc, pose_to_xyzabc, rot_y, rot_z, transform_points
from ...geometry.inplane import rot2_batch
from ...geometry.mesh import loft  # noqa: F401 (re-exported: sense.field and the tests loft through here)
from ...joint.profile import profile_geometry
from ...limits import LIMITS, check_count
from ...tolerance import TOL




# ----------------------------------------------------------------------------------------------
# Meshes


def _box(T_world_box, size) -> tuple[np.ndarray, np.ndarray]:
    """A closed box of ``size`` (3,) mm centred on the frame ``T_world_box`` (4, 4)."""
    hx, hy, hz = 0.5 * np.asarray(size, dtype=np.float64)
    ring = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
    secs = np.stack([np.column_stack([ring, np.full(4, z)]) for z in (-hz, hz)])
    v, f = loft(secs)
    return transform_points(T_world_box, v), f


# ----------------------------------------------------------------------------------------------
# Corner curves: the machinery that cuts the true workpieces with a plane


class _AnalyticCorners:
    """Four corner curves p1..p4(u) given in closed form in a local frame, u in [u0, u1] mm.

    point(u) : (n,) -> (n, 4, 3); deriv(u) : (n,) -> (n, 4, 3) d/du.
    """

    def __init__(self, point, deriv, domain):
        self.point, self.deriv, self.domain = point, deriv, domain

    def on_planes(self, origins, normals):
        """Corners (n, 4, 3), tangents d/du (n, 4, 3) and valid (n,) where the planes cut the curves."""
        n = len(origins)
        u = np.repeat(origins[:, 0:1], 4, axis=1)  # the local x of the plane origin: a close guess
        rows = np.arange(4)
        lo, hi = self.domain
        span = hi - lo
        converged = np.zeros((n, 4), dtype=bool)
        for _ in range(60):  # Newton on f(u) = (p(u) - origin) . normal
            p = self.point(u.ravel()).reshape(n, 4, 4, 3)[:, rows, rows]
            dp = self.deriv(u.ravel()).reshape(n, 4, 4, 3)[:, rows, rows]
            f = np.einsum("nkj,nj->nk", p - origins[:, None, :], normals)
            fp = np.einsum("nkj,nj->nk", dp, normals)
            with np.errstate(invalid="ignore", divide="ignore"):
                step = np.where(converged, 0.0, f / fp)
            # a plane (nearly) parallel to a curve, or a runaway iterate, never converges
            step = np.where(np.isfinite(step) & (np.abs(u) < 1e3 * (span + np.abs(lo) + np.abs(hi))), step, 0.0)
            u = u - step
            converged |= (np.abs(step) < 1e-12 * (1.0 + np.abs(u))) & (np.abs(f) < TOL.length_mm)
            if converged.all():
                break
        p = self.point(u.ravel()).reshape(n, 4, 4, 3)[:, rows, rows]
        dp = self.deriv(u.ravel()).reshape(n, 4, 4, 3)[:, rows, rows]
        valid = np.all(converged & (u >= lo - TOL.length_mm) & (u <= hi + TOL.length_mm), axis=1)
        return p, dp, valid


class _PolylineCorners:
    """Four corner polylines, points (m, 4, 3) mm: the corner edges of a lofted mesh."""

    def __init__(self, points):
        self.points = np.asarray(points, dtype=np.float64)

    def on_planes(self, origins, normals):
        n = len(origins)
        corners = np.full((n, 4, 3), np.nan)
        tangents = np.full((n, 4, 3), np.nan)
        valid = np.ones(n, dtype=bool)
        for k in range(4):
            P = self.points[:, k, :]  # (m, 3)
            d = np.einsum("nmj,nj->nm", P[None, :, :] - origins[:, None, :], normals)
            d = np.where(np.abs(d) <= TOL.length_mm, 0.0, d)  # a vertex on the plane is on it
            d0, d1 = d[:, :-1], d[:, 1:]
            cross = d0 * d1 <= 0
            with np.errstate(invalid="ignore", divide="ignore"):
                w = np.where(d1 != d0, d0 / (d0 - d1), 0.0)
            seg = P[1:] - P[:-1]  # (m-1, 3)
            cand = P[None, :-1, :] + w[..., None] * seg[None]
            dist = np.linalg.norm(cand - origins[:, None, :], axis=-1)
            dist = np.where(cross, dist, np.inf)
            j = np.argmin(dist, axis=1)  # on a vertex: the segment before it
            ok = np.isfinite(dist[np.arange(n), j])
            corners[ok, k] = cand[np.arange(n), j][ok]
            tangents[ok, k] = seg[j][ok]
            valid &= ok
        return corners, tangents, valid


class _MovedCorners:
    """Corner curves moved rigidly by ``T`` (4, 4): the curves of ``inner`` expressed in a new frame."""

    def __init__(self, inner, T):
        self.inner, self.T, self.Ti = inner, np.asarray(T, dtype=np.float64), invert(T)

    def on_planes(self, origins, normals):
        p, dp, valid = self.inner.on_planes(transform_points(self.Ti, origins), normals @ self.Ti[:3, :3].T)
        R = self.T[:3, :3]
        return transform_points(self.T, p.reshape(-1, 3)).reshape(p.shape), dp @ R.T, valid


# ----------------------------------------------------------------------------------------------
# Truth


@dataclass(frozen=True, eq=False)
class JointTruth:
    """The true joint at stations along the designed joint, in the robot's frame, mm.

    stations_mm : (n,) float, mm along the designed joint (the scan planes of the collection plan).
    corners : (n, 4, 3) float, p1..p4 where the true workpieces cross the scan plane; NaN where
        ``valid`` is False (the plane misses a workpiece, e.g. beyond a specimen's end).
    T_world_gap : (n, 4, 4) float, the true gap frame (eqs 4.33-4.36, tangent = exact derivative of
        the section midpoint along s). width_mm : (n,) (eq 4.7). area_mm2 : (n,) flush fill area in
        the scan plane with ``depth_to_width`` (eqs 4.8-4.14). valid : (n,) bool.
    width_normal_mm, area_normal_mm2 : (n,) the same in the normal section: the plane through the
        true gap centre normal to the true path tangent g (what the tool, moving along the path,
        must fill: eq 4.41's A_fill). Equal to the scan-plane values where the joint runs as designed;
        NaN where the normal section leaves a workpiece (e.g. at an end of a yawing joint).
    """

    stations_mm: np.ndarray
    corners: np.ndarray
    T_world_gap: np.ndarray
    width_mm: np.ndarray
    area_mm2: np.ndarray
    valid: np.ndarray
    depth_to_width: float = 0.5
    width_normal_mm: np.ndarray | None = None
    area_normal_mm2: np.ndarray | None = None

    def to_json(self) -> dict:
        def rows(a):
            return [np.round(v, 9).tolist() if ok and np.all(np.isfinite(v)) else None for v, ok in zip(a, self.valid)]

        return {
            "depth_to_width": self.depth_to_width,
            "stations_mm": np.round(self.stations_mm, 9).tolist(),
            "valid": [bool(v) for v in self.valid],
            "corners": rows(self.corners),
            "T_world_gap": rows(self.T_world_gap),
            "width_mm": rows(self.width_mm),
            "area_mm2": rows(self.area_mm2),
            "width_normal_mm": rows(self.width_normal_mm),
            "area_normal_mm2": rows(self.area_normal_mm2),
        }


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _joint_truth(curves, T_world_joint, stations, depth_to_width, origins=None, normals=None) -> JointTruth:
    stations = np.asarray(stations, dtype=np.float64).reshape(-1)
    n = len(stations)
    g_design = T_world_joint[:3, 2]
    if origins is None:  # the scan planes of the collection plan: normal to the design at each station
        origins = T_world_joint[:3, 3][None, :] + stations[:, None] * g_design[None, :]
        normals = np.repeat(g_design[None, :], n, axis=0)
    corners, tangents, valid = curves.on_planes(origins, normals)
    corners = np.where(valid[:, None, None], corners, np.nan)
    frames = np.full((n, 4, 4), np.nan)
    width = np.full(n, np.nan)
    area = np.full(n, np.nan)
    width_n = np.full(n, np.nan)
    area_n = np.full(n, np.nan)
    if np.any(valid):
        c, tg, N = corners[valid], tangents[valid], normals[valid]
        dp_ds = tg / np.einsum("nkj,nj->nk", tg, N)[..., None]  # d corner / ds on the moving plane
        g = _unit(dp_ds[:, 0] + dp_ds[:, 2])  # tangent of the gap centre (p1 + p3) / 2
        t_hat = _unit(c[:, 2] - c[:, 0])  # 4.29, 4.2
        n_hat = _unit(np.cross(g, t_hat))  # 4.33
        third = np.cross(n_hat, g)  # 4.34
        F = np.zeros((len(c), 4, 4))
        F[:, :3, 0], F[:, :3, 1], F[:, :3, 2] = third, n_hat, g  # 4.35
        F[:, :3, 3] = 0.5 * (c[:, 0] + c[:, 2])  # 4.36, 4.6
        F[:, 3, 3] = 1.0
        frames[valid] = F
        geo = profile_geometry(c, sense_normal=N, depth_to_width=depth_to_width)
        width[valid] = geo.width_opening
        area[valid] = geo.area
        cn, _, ok = curves.on_planes(F[:, :3, 3], g)  # the normal section
        if np.any(ok):
            geo_n = profile_geometry(cn[ok], sense_normal=g[ok], depth_to_width=depth_to_width)
            idx = np.flatnonzero(valid)[ok]
            width_n[idx] = geo_n.width_opening
            area_n[idx] = geo_n.area
    return JointTruth(stations, corners, frames, width, area, valid, float(depth_to_width), width_n, area_n)


# ----------------------------------------------------------------------------------------------
# The as-built


ROLES = ("workpiece", "background", "unexpected")


@dataclass(frozen=True, eq=False)
class AsBuilt:
    """An as-built scene and its ground truth, in the robot's frame (mm).

    name : the as-built's name (NAME.truth.json). generator : the generator that made it; params :
        its JSON-serialisable parameters (with drawn defaults filled in).
    meshes : id -> (vertices (V, 3) float mm, faces (F, 3) int), closed and watertight.
    roles : id -> 'workpiece' | 'background' | 'unexpected' (not in the design model).
    T_world_joint : (4, 4) the *designed* gap frame at s = 0 (stations run along its +z), or None
        for a scene without a joint. length_mm, design_corners (4, 2) (x, y) in that frame.
    stations_mm : (n,) the default stations of the truth table (the seed's profile spacing).
    object_poses : id -> (4, 4) true T_world_object where an object has a meaningful pose (a
        specimen's mount, the arbitrary object). T_world_sensor : (4, 4) the sensor pose of a
        single-scan scene (the arbitrary object), else None. extra : JSON-serialisable details.
    """

    name: str
    generator: str
    params: dict
    meshes: dict
    roles: dict
    T_world_joint: np.ndarray | None
    length_mm: float
    design_corners: np.ndarray | None
    stations_mm: np.ndarray
    object_poses: dict = field(default_factory=dict)
    T_world_sensor: np.ndarray | None = None
    extra: dict = field(default_factory=dict)
    modifiers: tuple = ()
    depth_to_width: float = 0.5
    _curves: object = None

    @property
    def has_joint(self) -> bool:
        return self._curves is not None and self.T_world_joint is not None

    def truth_at(self, stations_mm, depth_to_width: float | None = None) -> JointTruth:
        """The true joint at ``stations_mm`` (n,) mm along the designed joint (see JointTruth)."""
        if not self.has_joint:
            raise GeometryError(f"as-built '{self.name}': has no joint, so no joint truth")
        s = np.asarray(stations_mm, dtype=np.float64)
        if s.ndim != 1 or not np.all(np.isfinite(s)):
            raise ValueError(f"stations_mm: expected a finite (n,) array, got shape {s.shape}")
        return _joint_truth(self._curves, self.T_world_joint, s, depth_to_width or self.depth_to_width)

    def truth_on_poses(self, poses, depth_to_width: float | None = None) -> JointTruth:
        """The true joint cut by the scan planes (sensor x-z planes) of ``poses`` (P, 4, 4)
        T_world_sensor: for a path that is not normal to the designed joint. Stations are the
        emitters' projections on the designed joint's axis."""
        if not self.has_joint:
            raise GeometryError(f"as-built '{self.name}': has no joint, so no joint truth")
        T = np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4)
        s = (T[:, :3, 3] - self.T_world_joint[:3, 3]) @ self.T_world_joint[:3, 2]
        return _joint_truth(self._curves, self.T_world_joint, s, depth_to_width or self.depth_to_width,
                            origins=T[:, :3, 3].copy(), normals=T[:, :3, 1].copy())

    @property
    def truth(self) -> JointTruth:
        """The true joint at the default stations."""
        return self.truth_at(self.stations_mm)

    def object_in_sensor_plane(self, object_id: str) -> dict:
        """In-plane pose (x, z mm, theta deg) of ``object_id`` in the sensor frame (docs/architecture.md).

        Also returns ``out_of_plane_deg``: how far the object's plane normal is from the sensor's +y
        (non-zero once a believed-pose error tilts the scene).
        """
        if self.T_world_sensor is None or object_id not in self.object_poses:
            raise GeometryError(f"as-built '{self.name}': no sensor pose or no pose of object '{object_id}'")
        T = invert(self.T_world_sensor) @ self.object_poses[object_id]
        x_axis = T[:3, 0]
        tilt = math.degrees(math.acos(float(np.clip(T[1, 1], -1.0, 1.0))))
        return {
            "x_mm": float(T[0, 3]),
            "z_mm": float(T[2, 3]),
            "theta_deg": math.degrees(math.atan2(x_axis[2], x_axis[0])),
            "out_of_plane_deg": tilt,
            "T_sensor_object": T.tolist(),
        }

    def trimesh(self, object_id: str):
        """The mesh of ``object_id`` as a trimesh.Trimesh (not re-processed)."""
        import trimesh

        v, f = self.meshes[object_id]
        return trimesh.Trimesh(vertices=v, faces=f, process=False)

    def to_json(self) -> dict:
        """The ground truth as a JSON-serialisable dict (NAME.truth.json)."""
        out = {
            "format": "bimadapt-truth",
            "version": 1,
            "units": "mm",
            "frame": "robot (the world as the robot believes it)",
            "name": self.name,
            "generator": self.generator,
            "params": self.params,
            "modifiers": list(self.modifiers),
            "objects": {
                k: {"role": self.roles[k], **({"T_world_object": self.object_poses[k].tolist()} if k in self.object_poses else {})}
                for k in sorted(self.meshes)
            },
            "extra": self.extra,
        }
        if self.T_world_joint is not None:
            out["design"] = {
                "T_world_joint": self.T_world_joint.tolist(),
                "length_mm": self.length_mm,
                "corners": None if self.design_corners is None else self.design_corners.tolist(),
            }
        if self.has_joint:
            out["joint"] = self.truth.to_json()
        if self.T_world_sensor is not None:
            out["T_world_sensor"] = self.T_world_sensor.tolist()
            out["object_in_sensor_plane"] = {k: self.object_in_sensor_plane(k) for k in sorted(self.object_poses)}
        return out

    def save(self, folder, name: str | None = None) -> tuple[Path, Path]:
        """Write NAME.truth.json and NAME.meshes.npz (vertices/<id>, faces/<id>) into ``folder``."""
        from ...atomic import atomic_path, write_text

        name = name or self.name
        folder = Path(folder)
        truth_path = folder / f"{name}.truth.json"
        mesh_path = folder / f"{name}.meshes.npz"
        arrays = {}
        for k, (v, f) in self.meshes.items():
            arrays[f"vertices/{k}"] = v
            arrays[f"faces/{k}"] = f
        arrays["meta"] = np.array(json.dumps({"format": "bimadapt-asbuilt-meshes", "version": 1, "units": "mm", "roles": self.roles}))
        with atomic_path(mesh_path) as tmp:
            with open(tmp, "wb") as fh:
                np.savez_compressed(fh, **arrays)
        write_text(truth_path, json.dumps(self.to_json(), indent=1) + "\n")
        return truth_path, mesh_path


def _pose_param(mount, name: str) -> np.ndarray:
    """A pose given as (4, 4) or as (x, y, z, rx, ry, rz) mm / deg (fixed-axis XYZ)."""
    a = np.asarray(mount, dtype=np.float64)
    if a.shape == (6,):
        return pose_from_xyzabc(*a)
    if a.shape == (4, 4):
        return check_pose(a, name)
    raise ValueError(f"{name}: expected a (4, 4) pose or (x, y, z, rx, ry, rz), got shape {a.shape}")


def random_rigid_error(seed: int, position_mm: float, orientation_deg: float) -> np.ndarray:
    """A (4, 4) rigid error of exactly ``position_mm`` and ``orientation_deg``, seeded random directions."""
    rng = np.random.default_rng(seed)
    t = rng.normal(size=3)
    axis = rng.normal(size=3)
    t *= position_mm / np.linalg.norm(t)
    axis /= np.linalg.norm(axis)
    a = math.radians(orientation_deg)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    R = np.eye(3) + math.sin(a) * K + (1 - math.cos(a)) * K @ K
    return make_pose(R, t)


def _round_list(a, nd=9):
    return np.round(np.asarray(a, dtype=np.float64), nd).tolist()


# ----------------------------------------------------------------------------------------------
# The performance specimens of seed 4.4.3


SPECIMEN_LENGTH_MM = 100.0
SPECIMEN_DEPTH_MM = 15.0
SPECIMEN_OUTER_Y_MM = 100.0

# Each corner curve is a * f(x) + b with f(x) = 2 sin(pi x / 50) + sin(2 pi x / 50), in the
# specimen frame of Fig 4.19. Rows: y_A, z_A, y_B, z_B. Workpiece B = the seed's "wrkpc 1" (+y).
SPECIMENS: dict[str, tuple[tuple[float, float], ...]] = {
    "straight": ((0.0, -2.0), (0.0, 0.0), (0.0, 2.0), (0.0, 0.0)),  # 4.42, 4.43
    "left-right": ((1.4481, -2.0), (0.0, 0.0), (1.4481, 2.0), (0.0, 0.0)),  # 4.44, 4.45
    "up-down": ((0.0, -2.0), (0.7014, 0.0), (0.0, 2.0), (0.7014, 0.0)),  # 4.46, 4.47
    "roll": ((0.0, -2.0), (0.2802, 0.0), (0.0, 2.0), (-0.2802, 0.0)),  # 4.48, 4.49
    "narrow-wide": ((0.3849, -2.0), (0.0, 0.0), (-0.3849, 2.0), (0.0, 0.0)),  # 4.50, 4.51
}


def specimen_wave(x, order: int = 0) -> np.ndarray:
    """f(x) = 2 sin(pi x / 50) + sin(2 pi x / 50) of eqs 4.44-4.51 or its ``order``-th derivative (0-2).

    x : (n,) float, mm along the specimen frame's x.
    """
    w = math.pi / 50.0
    x = np.asarray(x, dtype=np.float64)
    if order == 0:
        return 2.0 * np.sin(w * x) + np.sin(2.0 * w * x)
    if order == 1:
        return 2.0 * w * (np.cos(w * x) + np.cos(2.0 * w * x))
    if order == 2:
        return -2.0 * w * w * (np.sin(w * x) + 2.0 * np.sin(2.0 * w * x))
    raise ValueError(f"order: expected 0, 1 or 2, got {order}")


def specimen_corners(name: str, x) -> np.ndarray:
    """The corners p1..p4 of specimen ``name`` at x (n,) mm, in the specimen frame: (n, 4, 3).

    p1, p3 are the upper butted corners of eqs 4.42-4.51 (A = -y block, B = +y block); p2, p4 lie
    15 mm straight below them (the inner walls are vertical through the corner curves).
    """
    coef = _specimen_coef(name)
    x = np.asarray(x, dtype=np.float64).reshape(-1)
    f = specimen_wave(x)
    (ay, by), (az, bz), (cy, dy), (cz, dz) = coef
    out = np.empty((len(x), 4, 3))
    out[:, :, 0] = x[:, None]
    out[:, 0, 1], out[:, 0, 2] = ay * f + by, az * f + bz
    out[:, 2, 1], out[:, 2, 2] = cy * f + dy, cz * f + dz
    out[:, 1] = out[:, 0] - [0.0, 0.0, SPECIMEN_DEPTH_MM]
    out[:, 3] = out[:, 2] - [0.0, 0.0, SPECIMEN_DEPTH_MM]
    return out


def _specimen_coef(name):
    try:
        return SPECIMENS[name]
    except KeyError:
        raise GeometryError(f"unknown specimen '{name}' (known: {', '.join(SPECIMENS)})") from None


def _specimen_deriv(name: str, x, order: int = 1) -> np.ndarray:
    coef = _specimen_coef(name)
    x = np.asarray(x, dtype=np.float64).reshape(-1)
    df = specimen_wave(x, order)
    (ay, _), (az, _), (cy, _), (cz, _) = coef
    out = np.zeros((len(x), 4, 3))
    out[:, :, 0] = 1.0 if order == 1 else 0.0
    out[:, 0, 1], out[:, 0, 2] = ay * df, az * df
    out[:, 2, 1], out[:, 2, 2] = cy * df, cz * df
    out[:, 1], out[:, 3] = out[:, 0], out[:, 2]
    return out


def specimen_step_mm(name: str, chord_tol_mm: float = 1e-3, max_step_mm: float = 0.25) -> tuple[float, float]:
    """Mesh spacing along x for specimen ``name`` and the chord error it gives (both mm).

    The chord error of a curve sampled every h is at most h^2 / 8 * max |c''| (c'' the curvature
    vector's bound (y'', z'')); the spacing is the largest 100 / N with that bound <= chord_tol_mm
    and h <= max_step_mm. The returned error is measured: the largest distance between the
    closed-form corner curves and the mesh's chords, sampled at every quarter segment.
    """
    x = np.linspace(0.0, SPECIMEN_LENGTH_MM, 20001)
    d2 = _specimen_deriv(name, x, order=2)
    kmax = float(np.max(np.linalg.norm(d2, axis=-1)))
    h = max_step_mm if kmax == 0 else min(max_step_mm, math.sqrt(8.0 * chord_tol_mm / kmax))
    n = int(math.ceil(SPECIMEN_LENGTH_MM / h - 1e-9))
    h = SPECIMEN_LENGTH_MM / n
    xs = np.linspace(0.0, SPECIMEN_LENGTH_MM, n + 1)
    nodes = specimen_corners(name, xs)
    err = 0.0
    for frac in (0.25, 0.5, 0.75):
        mid = specimen_corners(name, xs[:-1] + frac * h)
        chord = nodes[:-1] + frac * (nodes[1:] - nodes[:-1])
        err = max(err, float(np.max(np.linalg.norm(mid - chord, axis=-1))))
    return h, err


def specimen_mount(seed: int = 0, position_mm: float = 3.0, orientation_deg: float = 0.6) -> np.ndarray:
    """A seeded mount error T_world_specimen (4, 4): each translation ~ N(0, position_mm), each
    fixed-axis angle ~ N(0, orientation_deg), i.e. a few mm and about 1 deg in all, like placing a
    specimen on its frame "in the approximate vicinity" of the design (seed 4.4.3)."""
    rng = np.random.default_rng(seed)
    t = rng.normal(0.0, position_mm, size=3)
    a = rng.normal(0.0, orientation_deg, size=3)
    return pose_from_xyzabc(*t, *a)


def _specimen_design_frame() -> np.ndarray:
    # design gap frame at s: origin (s, 0, 0), x_joint = +y, y_joint = +z, z_joint = +x (world)
    return frame_from_axes([0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0])


def _square_design_corners(gap_mm, depth_mm):
    h = 0.5 * gap_mm
    return np.array([[-h, 0.0], [-h, -depth_mm], [h, 0.0], [h, -depth_mm]])


def specimen(
    name: str = "straight",
    mount="seeded",
    seed: int = 0,
    a_id: str = "A",
    b_id: str = "B",
    chord_tol_mm: float = 1e-3,
    max_step_mm: float = 0.25,
    step_mm: float = 2.0,
) -> AsBuilt:
    """One of the five performance specimens of seed 4.4.3, exactly per eqs 4.42-4.51.

    name : 'straight' | 'left-right' | 'up-down' | 'roll' | 'narrow-wide'.
    mount : T_world_specimen, (4, 4) or (x, y, z, rx, ry, rz) mm / deg; None = exactly as designed;
        'seeded' (default) = :func:`specimen_mount` (``seed``), a few mm and about 1 deg.
    The blocks (our completion of the equations, which give only the upper butted corners): each
    block's top face is level across the joint at its corner's height, so it undulates only along
    the joint; its inner wall is vertical through the corner curve, 15 mm deep, and its bottom
    follows 15 mm below the top; its outer edge is straight at y = +-100 mm (98 mm nominal block
    width, 200 mm outer width); x from 0 to 100 mm. Mesh spacing from :func:`specimen_step_mm`.
    step_mm : spacing of the default truth stations (the seed's 2 mm, 51 profiles).
    """
    _specimen_coef(name)
    if mount is None:
        T_mount = np.eye(4)
    elif isinstance(mount, str):
        if mount != "seeded":
            raise ValueError(f"mount: expected a pose, None or 'seeded', got {mount!r}")
        T_mount = specimen_mount(seed)
    else:
        T_mount = _pose_param(mount, "mount")
    h, chord_err = specimen_step_mm(name, chord_tol_mm, max_step_mm)
    xs = np.linspace(0.0, SPECIMEN_LENGTH_MM, int(round(SPECIMEN_LENGTH_MM / h)) + 1)
    c = specimen_corners(name, xs)
    zeros = np.zeros_like(xs)
    d = SPECIMEN_DEPTH_MM
    yo = SPECIMEN_OUTER_Y_MM

    def ring(points):
        return np.stack([np.column_stack([xs, p[0] + zeros, p[1]]) for p in points], axis=1)

    pa, pb = c[:, 0], c[:, 2]
    sec_a = ring([(pa[:, 1], pa[:, 2]), (-yo + zeros, pa[:, 2]), (-yo + zeros, pa[:, 2] - d), (pa[:, 1], pa[:, 2] - d)])
    sec_b = ring([(pb[:, 1], pb[:, 2]), (pb[:, 1], pb[:, 2] - d), (yo + zeros, pb[:, 2] - d), (yo + zeros, pb[:, 2])])
    meshes = {}
    for oid, sec in ((a_id, sec_a), (b_id, sec_b)):
        v, f = loft(sec)
        meshes[oid] = (transform_points(T_mount, v), f)
    curves = _MovedCorners(
        _AnalyticCorners(lambda u: specimen_corners(name, u), lambda u: _specimen_deriv(name, u), (0.0, SPECIMEN_LENGTH_MM)),
        T_mount,
    )
    n_st = int(round(SPECIMEN_LENGTH_MM / step_mm))
    return AsBuilt(
        name=name,
        generator=name,
        params={
            "mount": _round_list(T_mount),
            "seed": seed,
            "a_id": a_id,
            "b_id": b_id,
            "chord_tol_mm": chord_tol_mm,
            "max_step_mm": max_step_mm,
            "step_mm": step_mm,
        },
        meshes=meshes,
        roles={a_id: "workpiece", b_id: "workpiece"},
        T_world_joint=_specimen_design_frame(),
        length_mm=SPECIMEN_LENGTH_MM,
        design_corners=_square_design_corners(4.0, SPECIMEN_DEPTH_MM),
        stations_mm=np.linspace(0.0, SPECIMEN_LENGTH_MM, n_st + 1),
        object_poses={a_id: T_mount.copy(), b_id: T_mount.copy()},
        extra={
            "mount_xyzabc": _round_list(pose_to_xyzabc(T_mount)),
            "mesh_step_mm": h,
            "mesh_chord_error_mm": chord_err,
            "equations": "seed 4.42-4.51",
        },
        _curves=curves,
    )


# ----------------------------------------------------------------------------------------------
# The randomized virtual joint of seed 3.6.2.1


@dataclass(frozen=True)
class VirtualJointOptions:
    """The virtual square butt joint of seed 3.6.2.1; lengths mm, angles deg, sigmas 1-sigma.

    Designed: gap 25 (top corner to top corner), workpieces 25 thick and 200 wide, top faces at world
    z = height_mm, the joint along world +y; 83 slices 5 mm apart (at 2.5, 7.5, ... so the joint
    spans 0..415 mm); transition slices every 8 slices, 12 of them (nominal slice indices 0, 8, ...,
    88; those beyond the last slice only shape the interpolation). Deviations at each transition
    slice (seed's list): its slice index N(0, 1 slice) (rounded), the gap centre's lateral world-x
    N(0, 10) and vertical world-z N(0, 3) ("x-" and "y-position" in the slice plane), the b rotation
    about the joint axis N(0, 1), the gap width N(0, 25/3) (clipped at min_gap_mm: narrower gaps let
    the leaning inner walls of the two boards interpenetrate), the upper corner angle N(0, 3) (our
    reading: the opening line p1 -> p3 tilts about the gap centre relative to the workpieces, so
    one upper corner stands proud of the other), and per workpiece: the workpiece angle N(0, 1)
    (the workpiece tilts about its upper corner), the thickness N(0, 0.5) and the preparation
    angle N(0, 1) (the inner wall leans from square; positive leans away from the gap). The seed
    does not define these angles further; the readings are ours. Between transition slices every
    parameter is interpolated linearly over the slice index; the mesh is lofted through the slices.
    """

    gap_mm: float = 25.0
    thickness_mm: float = 25.0
    width_mm: float = 200.0
    height_mm: float = 50.0
    slice_spacing_mm: float = 5.0
    n_slices: int = 83
    transition_spacing: int = 8
    n_transitions: int = 12
    sigma_transition_slices: float = 1.0
    sigma_x_mm: float = 10.0
    sigma_z_mm: float = 3.0
    sigma_b_deg: float = 1.0
    sigma_gap_mm: float = 25.0 / 3.0
    sigma_corner_deg: float = 3.0
    sigma_workpiece_deg: float = 1.0
    sigma_thickness_mm: float = 0.5
    sigma_preparation_deg: float = 1.0
    min_gap_mm: float = 3.0

    @property
    def length_mm(self) -> float:
        return self.n_slices * self.slice_spacing_mm


def virtual_joint_deviations(seed: int = 0, options: VirtualJointOptions | None = None) -> dict:
    """The seeded deviations at the transition slices (seed 3.6.2.1), arrays of (n_transitions,).

    Keys: index (slice index, int), x_mm, z_mm, b_deg, gap_mm (absolute, clipped), corner_deg,
    workpiece_deg (n_transitions, 2) for A, B, thickness_mm (n_transitions, 2) absolute,
    preparation_deg (n_transitions, 2).
    """
    o = options or VirtualJointOptions()
    rng = np.random.default_rng(seed)
    m = o.n_transitions
    nominal = o.transition_spacing * np.arange(m)
    index = nominal + np.rint(rng.normal(0.0, o.sigma_transition_slices, m)).astype(int)
    index = np.maximum.accumulate(index)  # keep them ordered ...
    for i in range(1, m):  # ... and distinct
        index[i] = max(index[i], index[i - 1] + 1)
    return {
        "index": index,
        "x_mm": rng.normal(0.0, o.sigma_x_mm, m),
        "z_mm": rng.normal(0.0, o.sigma_z_mm, m),
        "b_deg": rng.normal(0.0, o.sigma_b_deg, m),
        "gap_mm": np.maximum(o.gap_mm + rng.normal(0.0, o.sigma_gap_mm, m), o.min_gap_mm),
        "corner_deg": rng.normal(0.0, o.sigma_corner_deg, m),
        "workpiece_deg": rng.normal(0.0, o.sigma_workpiece_deg, (m, 2)),
        "thickness_mm": o.thickness_mm + rng.normal(0.0, o.sigma_thickness_mm, (m, 2)),
        "preparation_deg": rng.normal(0.0, o.sigma_preparation_deg, (m, 2)),
    }


def _virtual_sections(p: dict, o: VirtualJointOptions):
    """Per-slice polygons of A and B, (n, 4, 2) each, in the section plane (x_joint, y_joint)."""
    centre = np.column_stack([-p["x_mm"], p["z_mm"]])  # x_joint = -x world, y_joint = z world - height
    half = 0.5 * p["gap_mm"]
    opening = (rot2_batch(p["b_deg"] + p["corner_deg"]) @ np.array([1.0, 0.0]))
    p1 = centre - half[:, None] * opening
    p3 = centre + half[:, None] * opening
    polys = []
    for w, (corner, outward, lean) in enumerate(((p1, -1.0, -1.0), (p3, 1.0, 1.0))):
        R = rot2_batch(p["b_deg"] + p["workpiece_deg"][:, w])
        along = R @ np.array([outward, 0.0])  # top face, away from the gap
        down = R @ np.array([0.0, -1.0])
        wall = (R @ rot2_batch(lean * p["preparation_deg"][:, w])) @ np.array([0.0, -1.0])
        t = p["thickness_mm"][:, w]
        inner_bottom = corner + wall * (t / np.cos(np.radians(p["preparation_deg"][:, w])))[:, None]
        outer_top = corner + o.width_mm * along
        outer_bottom = outer_top + t[:, None] * down
        polys.append(np.stack([corner, inner_bottom, outer_bottom, outer_top], axis=1))
    return polys[0], polys[1]


def virtual_joint(seed: int = 0, options: VirtualJointOptions | None = None, a_id: str = "A", b_id: str = "B") -> AsBuilt:
    """The randomized virtual square butt joint of seed 3.6.2.1 (see VirtualJointOptions).

    Workpiece A is the block at world x > 0 (x_joint < 0, since x_joint = n x g = -x world).
    Truth stations: the 83 slices. The corner edges of the mesh are the truth (exact).
    """
    o = options or VirtualJointOptions()
    dev = virtual_joint_deviations(seed, o)
    idx = np.arange(o.n_slices, dtype=np.float64)
    ti = dev["index"].astype(np.float64)
    per_slice = {}
    for k, v in dev.items():
        if k == "index":
            continue
        if v.ndim == 1:
            per_slice[k] = np.interp(idx, ti, v)
        else:
            per_slice[k] = np.column_stack([np.interp(idx, ti, v[:, j]) for j in range(v.shape[1])])
    stations = (idx + 0.5) * o.slice_spacing_mm
    # the end sections repeat the first and last slice so the mesh spans 0..length
    ext = np.concatenate([[0], np.arange(o.n_slices), [o.n_slices - 1]])
    ys = np.concatenate([[0.0], stations, [o.length_mm]])
    sec_a, sec_b = _virtual_sections({k: v[ext] for k, v in per_slice.items()}, o)

    def world(sec):  # (m, k, 2) section coords -> (m, k, 3) world
        return np.stack([-sec[..., 0], np.broadcast_to(ys[:, None], sec.shape[:2]), o.height_mm + sec[..., 1]], axis=-1)

    wa, wb = world(sec_a), world(sec_b)
    # the inner walls must not cross (x_joint = -x world: A's inner edge must stay left of B's)
    if np.any(-wa[:, :2, 0] >= -wb[:, :2, 0]):
        raise GeometryError(f"virtual joint seed {seed}: the workpieces interpenetrate; raise min_gap_mm or pick another seed")
    meshes = {a_id: loft(wa), b_id: loft(wb)}
    corners = np.stack([wa[:, 0], wa[:, 1], wb[:, 0], wb[:, 1]], axis=1)
    T_joint = frame_from_axes([-1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [0.0, 0.0, o.height_mm])
    return AsBuilt(
        name="virtual-joint",
        generator="virtual-joint",
        params={"seed": seed, "a_id": a_id, "b_id": b_id, "options": {k: getattr(o, k) for k in o.__dataclass_fields__}},
        meshes=meshes,
        roles={a_id: "workpiece", b_id: "workpiece"},
        T_world_joint=T_joint,
        length_mm=o.length_mm,
        design_corners=_square_design_corners(o.gap_mm, o.thickness_mm),
        stations_mm=stations,
        extra={"transition_slices": {k: np.asarray(v).tolist() for k, v in dev.items()}},
        _curves=_PolylineCorners(corners),
    )


# ----------------------------------------------------------------------------------------------
# A foam board broken in two (seed 4.4.1)


def _random_walk(rng, n, sigma_step):
    w = np.cumsum(rng.normal(0.0, sigma_step, n))
    x = np.arange(n, dtype=np.float64)
    A = np.column_stack([np.ones(n), x])
    coef, *_ = np.linalg.lstsq(A, w, rcond=None)
    return w - A @ coef  # zero mean, no trend: the gap stays about its nominal width


def random_joint(
    seed: int = 0,
    length_mm: float = 330.0,
    gap_mm: float = 4.0,
    thickness_mm: float = 25.0,
    half_width_mm: float = 150.0,
    step_mm: float = 1.0,
    edge_sigma_mm: float = 0.12,
    through_sigma_mm: float = 0.04,
    relative_yaw_sigma_deg: float = 0.15,
    mount="seeded",
    a_id: str = "A",
    b_id: str = "B",
    n_profiles: int = 66,
    overhang_mm: float = 5.0,
) -> AsBuilt:
    """A random joint: a foam board broken in half, the halves laid ~4 mm apart (seed 4.4.1).

    Designed: a straight 4 mm gap along world +x from 0 to ``length_mm``, A at y < 0, B at y > 0,
    top faces at z = 0, ``thickness_mm`` thick (the specimen frame convention). As built: the break
    line across the top is a seeded random walk (steps N(0, edge_sigma_mm) every ``step_mm``,
    detrended), the break surface leans through the thickness by a second random walk
    (through_sigma_mm), both halves share that fracture; B is laid ``gap_mm`` across and turned by
    a small yaw N(0, relative_yaw_sigma_deg) about the joint's middle, so the gap width wanders.
    mount : as in :func:`specimen` ('seeded' = :func:`specimen_mount` (seed + 1)).
    The board runs ``overhang_mm`` past both ends of the designed joint, so that B's small yaw
    does not leave the end stations without a workpiece.
    Truth stations: ``n_profiles`` evenly over the length (the seed's 66 profiles).
    """
    if length_mm <= 0 or step_mm <= 0 or gap_mm <= 0 or thickness_mm <= 0:
        raise ValueError("length_mm, step_mm, gap_mm, thickness_mm: must be > 0")
    rng = np.random.default_rng(seed)
    check_count((length_mm + 2 * overhang_mm) / step_mm + 1, LIMITS.profiles,
                f"random joint: the sections of length_mm {length_mm:g} at step_mm {step_mm:g}", "use a larger step")
    n = int(round((length_mm + 2 * overhang_mm) / step_mm)) + 1
    check_count(n_profiles, LIMITS.profiles, "random joint: n_profiles")
    xs = np.linspace(-overhang_mm, length_mm + overhang_mm, n)
    top = _random_walk(rng, n, edge_sigma_mm)
    bottom = top + _random_walk(rng, n, through_sigma_mm) + rng.normal(0.0, 0.3)
    yaw = rng.normal(0.0, relative_yaw_sigma_deg)
    if mount is None:
        T_mount = np.eye(4)
    elif isinstance(mount, str):
        T_mount = specimen_mount(seed + 1)
    else:
        T_mount = _pose_param(mount, "mount")
    z0 = np.zeros(n)
    zb = z0 - thickness_mm
    hw = half_width_mm
    edge_a = np.stack([np.column_stack([xs, top, z0]), np.column_stack([xs, bottom, zb])], axis=1)
    sec_a = np.concatenate(
        [edge_a[:, :1], np.column_stack([xs, z0 - hw, z0])[:, None], np.column_stack([xs, z0 - hw, zb])[:, None], edge_a[:, 1:]], axis=1
    )
    sec_b = np.concatenate([edge_a, np.column_stack([xs, z0 + hw, zb])[:, None], np.column_stack([xs, z0 + hw, z0])[:, None]], axis=1)
    mid = np.array([0.5 * length_mm, 0.0, 0.0])
    T_b = make_pose(t=mid) @ make_pose(rot_z(yaw)) @ make_pose(t=-mid + [0.0, gap_mm, 0.0])
    sec_b = transform_points(T_b, sec_b.reshape(-1, 3)).reshape(sec_b.shape)
    corners = np.stack([sec_a[:, 0], sec_a[:, 3], sec_b[:, 0], sec_b[:, 1]], axis=1)
    meshes = {}
    for oid, sec in ((a_id, sec_a), (b_id, sec_b)):
        v, f = loft(sec)
        meshes[oid] = (transform_points(T_mount, v), f)
    return AsBuilt(
        name="random-joint",
        generator="random-joint",
        params={
            "seed": seed,
            "length_mm": length_mm,
            "gap_mm": gap_mm,
            "thickness_mm": thickness_mm,
            "half_width_mm": half_width_mm,
            "step_mm": step_mm,
            "edge_sigma_mm": edge_sigma_mm,
            "through_sigma_mm": through_sigma_mm,
            "relative_yaw_sigma_deg": relative_yaw_sigma_deg,
            "mount": _round_list(T_mount),
            "a_id": a_id,
            "b_id": b_id,
            "n_profiles": n_profiles,
            "overhang_mm": overhang_mm,
        },
        meshes=meshes,
        roles={a_id: "workpiece", b_id: "workpiece"},
        T_world_joint=_specimen_design_frame(),
        length_mm=length_mm,
        design_corners=_square_design_corners(gap_mm, thickness_mm),
        stations_mm=np.linspace(0.0, length_mm, n_profiles),
        object_poses={a_id: T_mount.copy(), b_id: (T_mount @ T_b)},
        extra={"relative_yaw_deg": float(yaw)},
        _curves=_MovedCorners(_PolylineCorners(corners), T_mount),
    )


# ----------------------------------------------------------------------------------------------
# Door jamb and casing (seed 4.4.2)


def _corner_vertex(poly, point, what):
    """(poly, i): the index of ``point`` among the closed polyline's vertices. A corner that lies on
    an edge (a tee's or a lap's corner on a workpiece's face) is inserted there as a vertex."""
    d = np.linalg.norm(poly - point, axis=1)
    i = int(np.argmin(d))
    if d[i] <= TOL.merge_mm:
        return poly, i
    a, b = poly, np.roll(poly, -1, axis=0)
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", point - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300), 0.0, 1.0)
    off = np.linalg.norm(a + t[:, None] * ab - point, axis=1)
    k = int(np.argmin(off))
    if off[k] > TOL.merge_mm:
        raise GeometryError(f"{what}: designed corner {np.round(point, 4).tolist()} is not on the section's boundary "
                            f"(nearest {off[k]:.4g} mm away)")
    return np.insert(poly, k + 1, point, axis=0), k + 1


def door_frame(
    sections: dict,
    T_world_joint,
    design_corners,
    a_id: str,
    b_id: str,
    length_mm: float = 450.0,
    step_mm: float = 5.0,
    b_shift_mm=(1.0, -1.5),
    b_lift_mm=(0.0, 0.5),
    b_bow_mm: float = 0.6,
    mount="seeded",
    seed: int = 0,
    n_profiles: int = 103,
    kind: str = "butt",
) -> AsBuilt:
    """A door jamb (A) and casing (B) lofted along ``length_mm`` with a deviated gap (seed 4.4.2).

    sections : {a_id: (k, 2), b_id: (j, 2)} closed polylines (no repeated end vertex), mm, the
        designed cross-sections in the joint frame's section plane (x_joint, y_joint); other ids
        are lofted too, undeviated (e.g. a wall behind), role 'background'.
    T_world_joint : (4, 4) designed gap frame at s = 0; the loft runs along its +z.
    design_corners : (4, 2) designed p1..p4 in the same plane; p1, p2 must be vertices of A's
        section and p3, p4 vertices of B's.
    Deviation: B moves in the section plane by a lateral shift along x_joint (linear from
    b_shift_mm[0] at s = 0 to [1] at the end, plus a half-sine bow of b_bow_mm) and a lift along
    y_joint (linear, b_lift_mm), so the gap narrows or widens along the joint; then everything is
    mounted with ``mount`` (as in :func:`specimen`; 'seeded' = :func:`specimen_mount` (seed + 2)).
    The mesh has a section every ``step_mm``; its corner edges are the truth (a ``kind`` 'lap': p1
    and p2 from the seam, sense.field.lap_seam_truth).
    """
    T_joint = check_pose(T_world_joint, "T_world_joint")
    dc = np.asarray(design_corners, dtype=np.float64)
    if dc.shape != (4, 2):
        raise ValueError(f"design_corners: expected (4, 2), got {dc.shape}")
    if a_id not in sections or b_id not in sections:
        raise GeometryError(f"door frame: sections must hold the workpieces '{a_id}' and '{b_id}' (got {', '.join(sections)})")
    polys = {}
    for k, p in sections.items():
        p = np.asarray(p, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 2 or len(p) < 3:
            raise ValueError(f"sections[{k!r}]: expected a closed (k >= 3, 2) polyline, got shape {p.shape}")
        if np.linalg.norm(p[0] - p[-1]) <= TOL.merge_mm:
            p = p[:-1]
        polys[k] = p
    for wid, corners in ((a_id, (0, 1)), (b_id, (2, 3))):
        for i in corners:  # insert first, then index: an insertion shifts the later vertices
            polys[wid], _ = _corner_vertex(polys[wid], dc[i], f"section '{wid}' p{i + 1}")
    ia = [_corner_vertex(polys[a_id], dc[i], f"section '{a_id}' p{i + 1}")[1] for i in (0, 1)]
    ib = [_corner_vertex(polys[b_id], dc[i], f"section '{b_id}' p{i + 1}")[1] for i in (2, 3)]
    if mount is None:
        T_mount = np.eye(4)
    elif isinstance(mount, str):
        T_mount = specimen_mount(seed + 2)
    else:
        T_mount = _pose_param(mount, "mount")
    check_count(length_mm / step_mm + 1, LIMITS.profiles,
                f"door frame: the sections of length_mm {length_mm:g} at step_mm {step_mm:g}", "use a larger step")
    n = int(math.ceil(length_mm / step_mm - 1e-9)) + 1
    check_count(n * sum(len(q) for q in polys.values()), LIMITS.points, "door frame: the mesh vertices")
    s = np.linspace(0.0, length_mm, n)
    f = s / length_mm
    shift = b_shift_mm[0] + f * (b_shift_mm[1] - b_shift_mm[0]) + b_bow_mm * np.sin(np.pi * f)
    lift = b_lift_mm[0] + f * (b_lift_mm[1] - b_lift_mm[0])
    T = T_mount @ T_joint
    meshes, roles, world = {}, {}, {}
    for k, p in polys.items():
        dx = shift if k == b_id else np.zeros(n)
        dy = lift if k == b_id else np.zeros(n)
        local = np.stack([p[None, :, 0] + dx[:, None], p[None, :, 1] + dy[:, None], np.broadcast_to(s[:, None], (n, len(p)))], axis=-1)
        w = transform_points(T, local.reshape(-1, 3)).reshape(local.shape)
        world[k] = w
        meshes[k] = loft(w)
        roles[k] = "workpiece" if k in (a_id, b_id) else "background"
    corners = np.stack([world[a_id][:, ia[0]], world[a_id][:, ia[1]], world[b_id][:, ib[0]], world[b_id][:, ib[1]]], axis=1)
    if kind == "lap":
        from ..field import lap_seam_truth

        corners = lap_seam_truth(corners)
    return AsBuilt(
        name="door-frame",
        generator="door-frame",
        params={
            "sections": {k: _round_list(p) for k, p in polys.items()},
            "T_world_joint": _round_list(T_joint),
            "design_corners": _round_list(dc),
            "a_id": a_id,
            "b_id": b_id,
            "length_mm": length_mm,
            "step_mm": step_mm,
            "b_shift_mm": list(b_shift_mm),
            "b_lift_mm": list(b_lift_mm),
            "b_bow_mm": b_bow_mm,
            "mount": _round_list(T_mount),
            "seed": seed,
            "n_profiles": n_profiles,
            "kind": kind,
        },
        meshes=meshes,
        roles=roles,
        T_world_joint=T_joint,
        length_mm=length_mm,
        design_corners=dc,
        stations_mm=np.linspace(0.0, length_mm, n_profiles),
        object_poses={a_id: T_mount.copy()},
        _curves=_PolylineCorners(corners),
    )


# ----------------------------------------------------------------------------------------------
# The arbitrary object of seed 3.6.1


def _arc(centre, radius, a0_deg, a1_deg, chord_tol_mm):
    """Points on a circular arc from angle a0 to a1 (deg, CCW if a1 > a0), end points excluded."""
    sweep = abs(math.radians(a1_deg - a0_deg))
    dmax = 2.0 * math.acos(max(-1.0, 1.0 - chord_tol_mm / radius))
    n = max(2, int(math.ceil(sweep / dmax)))
    a = np.radians(np.linspace(a0_deg, a1_deg, n + 1)[1:-1])
    return np.column_stack([centre[0] + radius * np.cos(a), centre[1] + radius * np.sin(a)])


def arbitrary_object_profile(chord_tol_mm: float = 0.05) -> np.ndarray:
    """The cross-section of the arbitrary object, (k, 2) mm, CCW, in the object's (x, z) plane.

    Fig 3.9 is not in the text; this is an equivalent: 300 x 200 mm bounding rectangle, centred on
    the origin, with a V notch in the bottom edge (convex-concave corners), a semicircular R40
    bulge on the right side (convex curve), a R60 semicircular bite out of the top edge (concave
    curve) and a 40 x 60 mm rectangular step cut from the left side. Nothing is symmetric, so the
    object's pose is unique. Arcs are sampled to ``chord_tol_mm``.
    """
    pts = [[-150.0, -100.0], [-40.0, -100.0], [0.0, -60.0], [40.0, -100.0], [150.0, -100.0], [150.0, 0.0]]
    pts += _arc((150.0, 40.0), 40.0, -90.0, 90.0, chord_tol_mm).tolist()  # bulge outwards (+x)
    pts += [[150.0, 80.0], [150.0, 100.0], [60.0, 100.0]]
    pts += _arc((0.0, 100.0), 60.0, 0.0, -180.0, chord_tol_mm).tolist()  # bite into the top (clockwise)
    pts += [[-60.0, 100.0], [-150.0, 100.0], [-150.0, 40.0], [-110.0, 40.0], [-110.0, -20.0], [-150.0, -20.0]]
    return np.array(pts)


ARBITRARY_OBJECT_POSES = ((0.0, 700.0, 0.0), (-150.0, 750.0, 30.0), (120.0, 620.0, -50.0), (40.0, 850.0, 110.0))
"""Four in-plane poses (x mm, z mm, theta deg) of the arbitrary object in the sensor frame: all
inside a Hokuyo's +-45 deg window and in front of the background board (our choice)."""


def arbitrary_object(
    pose=0,
    T_world_sensor=None,
    thickness_mm: float = 25.0,
    board_distance_mm: float = 1100.0,
    object_id: str = "object",
    background_id: str = "background",
    table_id: str = "table",
) -> AsBuilt:
    """The arbitrary single object of seed 3.6.1 at one of four poses (or any pose).

    pose : index into ARBITRARY_OBJECT_POSES or (x, z, theta) mm / deg in the sensor's scan plane.
    T_world_sensor : (4, 4) default: the sensor on the table at world z = thickness / 2, beam along
        world +y, laser line along world +x (so the scan plane is horizontal, mid-thickness).
    The object (25 mm foam board cut to :func:`arbitrary_object_profile`) lies flat on a table
    (top at world z = 0); a 19 mm wooden board stands behind it, its front face
    ``board_distance_mm`` from the sensor. Truth: the object's pose (T_world_object and the
    in-plane x, z, theta); there is no joint.
    """
    if isinstance(pose, (int, np.integer)):
        if not 0 <= pose < len(ARBITRARY_OBJECT_POSES):
            raise ValueError(f"pose: index must be 0..{len(ARBITRARY_OBJECT_POSES) - 1}, got {pose}")
        pose = ARBITRARY_OBJECT_POSES[pose]
    x, z, theta = (float(v) for v in pose)
    if T_world_sensor is None:
        T_ws = frame_from_axes([1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.5 * thickness_mm])
    else:
        T_ws = check_pose(T_world_sensor, "T_world_sensor")
    T_so = make_pose(rot_y(-theta), [x, 0.0, z])
    T_wo = T_ws @ T_so
    prof = arbitrary_object_profile()
    h = 0.5 * thickness_mm
    secs = np.stack([np.column_stack([prof[:, 0], np.full(len(prof), y), prof[:, 1]]) for y in (-h, h)])
    v, f = loft(secs)
    meshes = {object_id: (transform_points(T_wo, v), f)}
    # the background board: 19 mm thick, 1600 wide, 300 high standing on the table (sensor +y is
    # down, the table top at y = +h), its front face at sensor z = board_distance_mm
    T_board = T_ws @ make_pose(t=[0.0, h - 150.0, board_distance_mm + 9.5])
    meshes[background_id] = _box(T_board, [1600.0, 300.0, 19.0])
    # the table under the object: in the sensor frame +y is down, the table top is at y = +h
    T_table = T_ws @ make_pose(t=[0.0, h + 15.0, 0.5 * board_distance_mm])
    meshes[table_id] = _box(T_table, [1800.0, 30.0, board_distance_mm + 400.0])
    return AsBuilt(
        name="arbitrary-object",
        generator="arbitrary-object",
        params={
            "pose": [x, z, theta],
            "T_world_sensor": _round_list(T_ws),
            "thickness_mm": thickness_mm,
            "board_distance_mm": board_distance_mm,
            "object_id": object_id,
            "background_id": background_id,
            "table_id": table_id,
        },
        meshes=meshes,
        roles={object_id: "workpiece", background_id: "background", table_id: "background"},
        T_world_joint=None,
        length_mm=0.0,
        design_corners=None,
        stations_mm=np.zeros(0),
        object_poses={object_id: T_wo},
        T_world_sensor=T_ws,
    )


# ----------------------------------------------------------------------------------------------
# Modifiers: background, unexpected objects, the robot's believed-pose error


def _joint_extent(ab: AsBuilt):
    """Bounds of the workpieces in the design joint frame: (3,) min and (3,) max, mm."""
    if ab.T_world_joint is None:
        raise GeometryError(f"as-built '{ab.name}': has no designed joint to place objects by")
    Ti = invert(ab.T_world_joint)
    pts = np.concatenate([transform_points(Ti, v) for k, (v, _) in ab.meshes.items() if ab.roles[k] == "workpiece"])
    return pts.min(axis=0), pts.max(axis=0)


def _with_mesh(ab: AsBuilt, oid: str, mesh, role: str, modifier: dict) -> AsBuilt:
    if oid in ab.meshes:
        raise GeometryError(f"as-built '{ab.name}': object id '{oid}' already exists")
    meshes = dict(ab.meshes)
    meshes[oid] = mesh
    roles = dict(ab.roles)
    roles[oid] = role
    return replace(ab, meshes=meshes, roles=roles, modifiers=ab.modifiers + (modifier,))


def with_background(ab: AsBuilt, distance_mm: float = 51.0, object_id: str = "background", thickness_mm: float = 19.0, margin_mm: float = 150.0) -> AsBuilt:
    """Add a background board behind the workpieces (away from the fill side, along -n of the
    design), its front face ``distance_mm`` beyond the workpieces' deepest point (seed 3.6.2.3 kept
    51 mm to the nearest background object), extending ``margin_mm`` past them on every side."""
    lo, hi = _joint_extent(ab)
    size = [hi[0] - lo[0] + 2 * margin_mm, thickness_mm, hi[2] - lo[2] + 2 * margin_mm]
    centre = [0.5 * (lo[0] + hi[0]), lo[1] - distance_mm - 0.5 * thickness_mm, 0.5 * (lo[2] + hi[2])]
    mesh = _box(ab.T_world_joint @ make_pose(t=centre), size)
    mod = {"type": "background", "distance_mm": distance_mm, "object_id": object_id, "thickness_mm": thickness_mm, "margin_mm": margin_mm}
    return _with_mesh(ab, object_id, mesh, "background", mod)


def with_cable(
    ab: AsBuilt, station_mm: float | None = None, diameter_mm: float = 8.0, length_mm: float = 250.0, yaw_deg: float = 20.0, object_id: str = "cable"
) -> AsBuilt:
    """Add an unexpected cable (a straight cylinder) lying across the joint at ``station_mm``
    (default: mid-length), turned ``yaw_deg`` from square across the gap, resting on the higher of
    the two true upper corners there."""
    if not ab.has_joint:
        raise GeometryError(f"as-built '{ab.name}': has no joint to lay a cable across")
    s = 0.5 * ab.length_mm if station_mm is None else float(station_mm)
    tr = ab.truth_at([s])
    if not tr.valid[0]:
        raise GeometryError(f"as-built '{ab.name}': station {s} mm misses the workpieces")
    Tj = ab.T_world_joint
    o = Tj[:3, 3] + s * Tj[:3, 2]
    n = Tj[:3, 1]
    top = max(float((tr.corners[0, 0] - o) @ n), float((tr.corners[0, 2] - o) @ n))
    centre = tr.T_world_gap[0, :3, 3]
    centre = centre + (top + 0.5 * diameter_mm - float((centre - o) @ n)) * n
    a = math.radians(yaw_deg)
    axis = math.cos(a) * Tj[:3, 0] + math.sin(a) * Tj[:3, 2]
    import trimesh

    z = axis / np.linalg.norm(axis)
    x = np.cross(n, z)
    T = frame_from_axes(x / np.linalg.norm(x), np.cross(z, x / np.linalg.norm(x)), z, centre)
    cyl = trimesh.creation.cylinder(radius=0.5 * diameter_mm, height=length_mm, sections=48, transform=T)
    mod = {"type": "cable", "station_mm": s, "diameter_mm": diameter_mm, "length_mm": length_mm, "yaw_deg": yaw_deg, "object_id": object_id}
    return _with_mesh(ab, object_id, (np.asarray(cyl.vertices, dtype=np.float64), np.asarray(cyl.faces, dtype=np.int64)), "unexpected", mod)


def with_occluder(
    ab: AsBuilt,
    from_mm: float | None = None,
    to_mm: float | None = None,
    height_mm: float = 80.0,
    lateral_mm: float = 0.0,
    width_mm: float = 40.0,
    thickness_mm: float = 10.0,
    object_id: str = "occluder",
) -> AsBuilt:
    """Add an unexpected object partly occluding the joint: a ``width_mm`` x ``thickness_mm`` bar
    floating ``height_mm`` above the designed gap opening (along n), offset ``lateral_mm`` along
    x_joint, spanning stations ``from_mm``..``to_mm`` (default: the middle fifth of the joint)."""
    if ab.T_world_joint is None:
        raise GeometryError(f"as-built '{ab.name}': has no designed joint to occlude")
    L = ab.length_mm
    s0 = 0.4 * L if from_mm is None else float(from_mm)
    s1 = 0.6 * L if to_mm is None else float(to_mm)
    if not s1 > s0:
        raise ValueError(f"to_mm: must exceed from_mm ({s0})")
    centre = [lateral_mm, height_mm + 0.5 * thickness_mm, 0.5 * (s0 + s1)]
    mesh = _box(ab.T_world_joint @ make_pose(t=centre), [width_mm, thickness_mm, s1 - s0])
    mod = {"type": "occluder", "from_mm": s0, "to_mm": s1, "height_mm": height_mm, "lateral_mm": lateral_mm, "width_mm": width_mm,
           "thickness_mm": thickness_mm, "object_id": object_id}
    return _with_mesh(ab, object_id, mesh, "unexpected", mod)


def with_believed_error(ab: AsBuilt, T_believed_true=None, seed: int = 0, position_mm: float = 20.0, orientation_deg: float = 1.0) -> AsBuilt:
    """Express the whole as-built in the frame the robot believes it is in (seed 4.3.1).

    T_believed_true : (4, 4) or (x, y, z, rx, ry, rz): the true site frame in the robot's believed
        frame; default a seeded :func:`random_rigid_error` of exactly ``position_mm`` (a couple of
        cm) and ``orientation_deg`` (one degree), the localization quality of indoor robots.
    Meshes, object poses and the truth move with it; the design (and so the stations, the scan
    planes and the sensor pose) stays where the robot believes it is.
    """
    T = random_rigid_error(seed, position_mm, orientation_deg) if T_believed_true is None else _pose_param(T_believed_true, "T_believed_true")
    mod = {"type": "believed-error", "T_believed_true": _round_list(T)}
    return replace(moved(ab, T, design=False), modifiers=ab.modifiers + (mod,))


def moved(ab: AsBuilt, T, design: bool = True) -> AsBuilt:
    """``ab`` moved rigidly by ``T`` (4, 4): meshes, object poses and truth; with ``design`` also the
    designed joint frame and the sensor pose (the whole scene moves), without it they stay put (the
    robot's belief of where things are)."""
    T = np.asarray(T, dtype=np.float64)
    meshes = {k: (transform_points(T, v), f) for k, (v, f) in ab.meshes.items()}
    poses = {k: T @ P for k, P in ab.object_poses.items()}
    curves = None if ab._curves is None else _MovedCorners(ab._curves, T)
    out = replace(ab, meshes=meshes, object_poses=poses, _curves=curves)
    if design:
        out = replace(out, T_world_joint=None if ab.T_world_joint is None else T @ ab.T_world_joint,
                      T_world_sensor=None if ab.T_world_sensor is None else T @ ab.T_world_sensor)
    return out


# ----------------------------------------------------------------------------------------------
# Registry and the JSON spec


def _field_joint(sections: dict, T_world_joint, design_corners, a_id: str, b_id: str, length_mm: float,
                 kind: str = "butt", seed: int = 1000, step_mm: float = 1.0, n_profiles: int = 101,
                 artifacts: bool = True) -> AsBuilt:
    """The field family (bimadapt.sense.field.field_joint): every deviation at once."""
    from ..field import field_joint

    return field_joint(sections, T_world_joint, design_corners, a_id, b_id, length_mm, kind=kind, seed=seed,
                       step_mm=step_mm, n_profiles=n_profiles, artifacts=artifacts)


def _specimen_factory(name):
    def make(**params):
        return specimen(name, **params)

    make.__signature__ = inspect.signature(specimen).replace(parameters=list(inspect.signature(specimen).parameters.values())[1:])
    return make


GENERATORS = {
    **{name: _specimen_factory(name) for name in SPECIMENS},
    "virtual-joint": virtual_joint,
    "random-joint": random_joint,
    "door-frame": door_frame,
    "arbitrary-object": arbitrary_object,
    "field": _field_joint,
}
"""Generator names (the CLI's names) -> functions taking keyword parameters."""

MODIFIERS = {"background": with_background, "cable": with_cable, "occluder": with_occluder, "believed-error": with_believed_error}


def generate(name: str, **params) -> AsBuilt:
    """The as-built called ``name`` (a key of GENERATORS) with keyword ``params``."""
    try:
        fn = GENERATORS[name]
    except KeyError:
        raise AsBuiltSpecError(f"unknown as-built generator '{name}' (known: {', '.join(GENERATORS)})") from None
    params = _call(fn, params, f"as-built '{name}'")
    missing = [p.name for p in inspect.signature(fn).parameters.values() if p.default is p.empty and p.name not in params]
    if missing:
        raise AsBuiltSpecError(f"as-built '{name}': needs parameter(s) {', '.join(missing)} (give them in a SPEC.json)")
    return fn(**params)


def build(name_or_spec, **params) -> AsBuilt:
    """What the CLI calls: a SPEC.json path (or a dict) goes to :func:`asbuilt_from_spec`, a
    generator name to :func:`generate` with ``params`` (None values are dropped, so optional CLI
    flags fall back to the generator's defaults)."""
    params = {k: v for k, v in params.items() if v is not None}
    if isinstance(name_or_spec, dict) or str(name_or_spec).endswith(".json") or Path(str(name_or_spec)).is_file():
        if params:
            raise AsBuiltSpecError(f"{name_or_spec}: give parameters inside the spec, not as options ({', '.join(params)})")
        return asbuilt_from_spec(name_or_spec)
    return generate(str(name_or_spec), **params)


def _call(fn, params: dict, where: str):
    sig = inspect.signature(fn)
    names = [p for p in sig.parameters if p != "ab"]
    unknown = sorted(set(params) - set(names))
    if unknown:
        raise AsBuiltSpecError(f"{where}: unknown parameter(s) {', '.join(unknown)} (known: {', '.join(names)})")
    if "options" in params and isinstance(params["options"], dict):
        params = dict(params)
        try:
            params["options"] = VirtualJointOptions(**params["options"])
        except TypeError as exc:
            raise AsBuiltSpecError(f"{where}: options: {exc}") from None
    return params


def read_spec(path) -> dict:
    """The JSON object of a SPEC.json file; AsBuiltSpecError naming the file otherwise."""
    from ...jsonio import read_json

    return read_json(path, AsBuiltSpecError, missing="{path}: no such file",
                     unreadable="{path}: not a readable JSON spec ({exc})", not_object="{path}: the spec must be a JSON object")


def asbuilt_from_spec(spec) -> AsBuilt:
    """Build an as-built from a spec: a path to SPEC.json or the dict itself.

    Format: ``{"generator": NAME, "name": optional, "params": {...}, "modifiers": [{"type":
    "background" | "cable" | "occluder" | "believed-error", ...params}]}``; lengths mm, angles
    deg, poses as (4, 4) lists or [x, y, z, rx, ry, rz]. Errors name the file and the key.
    """
    where = str(spec) if isinstance(spec, (str, Path)) else "spec"
    if isinstance(spec, (str, Path)):
        spec = read_spec(spec)
    if not isinstance(spec, dict):
        raise AsBuiltSpecError(f"{where}: the spec must be a JSON object")
    unknown = sorted(set(spec) - {"generator", "name", "params", "modifiers", "format", "version"})
    if unknown:
        raise AsBuiltSpecError(f"{where}: unknown key(s) {', '.join(unknown)}")
    gen = spec.get("generator")
    if gen not in GENERATORS:
        raise AsBuiltSpecError(f"{where}: generator: '{gen}' is not one of {', '.join(GENERATORS)}")
    params = spec.get("params", {})
    if not isinstance(params, dict):
        raise AsBuiltSpecError(f"{where}: params must be an object")
    params = _call(GENERATORS[gen], params, f"{where}: params")
    try:
        ab = GENERATORS[gen](**params)
        for i, mod in enumerate(spec.get("modifiers", [])):
            mwhere = f"{where}: modifiers[{i}]"
            if not isinstance(mod, dict) or mod.get("type") not in MODIFIERS:
                raise AsBuiltSpecError(f"{mwhere}: type must be one of {', '.join(MODIFIERS)}")
            mp = {k: v for k, v in mod.items() if k != "type"}
            fn = MODIFIERS[mod["type"]]
            ab = fn(ab, **_call(fn, mp, mwhere))
    except (ValueError, TypeError) as exc:
        raise AsBuiltSpecError(f"{where}: {exc}") from None
    if spec.get("name"):
        ab = replace(ab, name=str(spec["name"]))
    return ab
