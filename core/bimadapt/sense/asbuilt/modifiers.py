"""Modifiers: background, unexpected objects, the robot's believed-pose error.

Part of :mod:`bimadapt.sense.asbuilt` (docs/architecture.md).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from ...errors import GeometryError
from ...frames import frame_from_axes, invert, make_pose, transform_points
from .base import AsBuilt, _pose_param, _round_list, random_rigid_error
from .corners import _MovedCorners
from .mesh import _box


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
