"""Door jamb and casing (seed 4.4.2).

Part of :mod:`bimadapt.sense.asbuilt` (docs/architecture.md).
"""

from __future__ import annotations

import math

import numpy as np

from ...errors import GeometryError
from ...frames import check_pose, transform_points
from ...geometry.mesh import loft
from ...limits import LIMITS, check_count
from ...tolerance import TOL
from .base import AsBuilt, _pose_param, _round_list
from .corners import _PolylineCorners
from .specimens import specimen_mount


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
