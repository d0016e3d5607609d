"""The performance specimens of seed 4.4.3 (eqs 4.42-4.51).

Part of :mod:`bimadapt.sense.asbuilt` (docs/architecture.md).
"""

from __future__ import annotations

import math

import numpy as np

from ...errors import GeometryError
from ...frames import frame_from_axes, pose_from_xyzabc, pose_to_xyzabc, transform_points
from ...geometry.mesh import loft
from .base import AsBuilt, _pose_param, _round_list
from .corners import _AnalyticCorners, _MovedCorners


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
