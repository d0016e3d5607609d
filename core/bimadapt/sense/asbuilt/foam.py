"""A foam board broken in two (seed 4.4.1).

Part of :mod:`bimadapt.sense.asbuilt` (docs/architecture.md).
"""

from __future__ import annotations

import numpy as np

from ...frames import make_pose, rot_z, transform_points
from ...geometry.mesh import loft
from ...limits import LIMITS, check_count
from .base import AsBuilt, _pose_param, _round_list
from .corners import _MovedCorners, _PolylineCorners
from .specimens import _specimen_design_frame, _square_design_corners, specimen_mount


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
