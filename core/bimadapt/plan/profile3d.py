"""The 3D transformation of one profile's gap opening (seed eqs 4.15-4.28).

Each profile's 2D geometry (joint/profile.py, eqs 4.1-4.14) gives the gap opening's tangent t,
normal n and centre. With the sensing plane's normal (the third orthonormal vector, along the
joint) they form the gap opening's rotation (4.16 in the sensor plane, 4.17 in 3D) and pose (4.18);
its fixed-axis X, Y, Z angles (4.19-4.27) and the 6-DOF pose vector (4.28) are what a robot takes.

Eq 4.25 of the seed has a sign error: at Rot_y = -90 deg the correct branch is
Rot_x = atan2(-r12, r22); bimadapt.frames.matrix_to_euler_xyz implements both branches.

Example::

    >>> import numpy as np
    >>> from bimadapt.plan.profile3d import rotation_3d, gap_pose, pose_vector
    >>> R = rotation_3d([0, 1, 0], [0, 0, 1], [1, 0, 0])   # specimen design: t = +y, n = +z, g = +x
    >>> (np.round(pose_vector(gap_pose(R, [10, 0, 0])), 6) + 0.0).tolist()
    [10.0, 0.0, 0.0, 90.0, 0.0, 90.0]
"""

from __future__ import annotations

import numpy as np

from ..frames import matrix_to_euler_xyz
from ..tolerance import TOL


def _as_batch(v, d, name):
    a = np.asarray(v, dtype=np.float64)
    if a.shape[-1:] != (d,) or a.ndim > 2:
        raise ValueError(f"{name}: expected ({d},) or (n, {d}), got shape {a.shape}")
    return a


def rotation_2d(t_hat, n_hat) -> np.ndarray:
    """Eq 4.16: the gap opening's rotation from 2D sensor-plane vectors, [[t n 0], [0 0 1]].

    t_hat, n_hat : (2,) or (n, 2) unit tangent and normal in the sensor plane.
    Returns (3, 3) or (n, 3, 3): columns t, n (lifted with a 0 third row) and the plane normal.
    """
    t, n = _as_batch(t_hat, 2, "t_hat"), _as_batch(n_hat, 2, "n_hat")
    t, n = np.broadcast_arrays(t, n)
    R = np.zeros(t.shape[:-1] + (3, 3))
    R[..., :2, 0], R[..., :2, 1], R[..., 2, 2] = t, n, 1.0
    return R


def rotation_3d(t_hat, n_hat, n_sense) -> np.ndarray:
    """Eq 4.17: [t n n_sense], the gap opening's rotation from 3D unit vectors.

    t_hat, n_hat, n_sense : (3,) or (n, 3), orthonormal (n = n_sense x t, eq 4.5).
    Returns (3, 3) or (n, 3, 3).
    """
    t, n, s = (_as_batch(v, 3, k) for v, k in ((t_hat, "t_hat"), (n_hat, "n_hat"), (n_sense, "n_sense")))
    return np.stack(np.broadcast_arrays(t, n, s), axis=-1)


def gap_pose(R, centre) -> np.ndarray:
    """Eq 4.18 (and 4.36): the homogeneous gap pose [[R p], [0 0 0 1]].

    R : (3, 3) or (n, 3, 3); centre : (3,) or (n, 3) mm. Returns (4, 4) or (n, 4, 4) float64.
    """
    R = np.asarray(R, dtype=np.float64)
    p = np.asarray(centre, dtype=np.float64)
    if R.shape[-2:] != (3, 3) or p.shape[-1:] != (3,):
        raise ValueError(f"R, centre: expected (..., 3, 3) and (..., 3), got {R.shape} and {p.shape}")
    shape = np.broadcast_shapes(R.shape[:-2], p.shape[:-1])
    T = np.zeros(shape + (4, 4))
    T[..., :3, :3], T[..., :3, 3], T[..., 3, 3] = R, p, 1.0
    return T


def euler_xyz(R, singular_deg: float = TOL.angle_deg) -> np.ndarray:
    """Eqs 4.19-4.27: fixed-axis (Rot_x, Rot_y, Rot_z) in degrees of (3, 3) or (n, 3, 3) rotations.

    Within ``singular_deg`` of Rot_y = +-90 deg, Rot_z = 0 and Rot_x = atan2(+-r12, r22) (4.22,
    and the corrected 4.25). Returns (3,) or (n, 3).
    """
    R = np.asarray(R, dtype=np.float64)
    if R.shape[-2:] != (3, 3):
        raise ValueError(f"R: expected (3, 3) or (n, 3, 3), got shape {R.shape}")
    flat = R.reshape(-1, 3, 3)
    out = np.array([matrix_to_euler_xyz(r, singular_deg) for r in flat])
    return out.reshape(R.shape[:-2] + (3,))


def pose_vector(T) -> np.ndarray:
    """Eq 4.28: X = [x, y, z, Rot_x, Rot_y, Rot_z] (mm, deg) of (4, 4) or (n, 4, 4) poses."""
    T = np.asarray(T, dtype=np.float64)
    if T.shape[-2:] != (4, 4):
        raise ValueError(f"T: expected (4, 4) or (n, 4, 4), got shape {T.shape}")
    return np.concatenate([T[..., :3, 3], euler_xyz(T[..., :3, :3])], axis=-1)


def profile_gap_poses(geometry, n_sense) -> np.ndarray:
    """Per-profile gap poses (4.17, 4.18) of 3D profile geometries.

    geometry : bimadapt.joint.profile.ProfileGeometry computed on (n, 4, 3) world corners.
    n_sense : (n, 3) or (3,) sensing-plane unit normals. Returns (n, 4, 4) float64, NaN where the
    geometry is degenerate.
    """
    if geometry.t_hat.shape[-1] != 3:
        raise ValueError("geometry: expected a ProfileGeometry of 3D corners")
    return gap_pose(rotation_3d(geometry.t_hat, geometry.n_hat, n_sense), geometry.centre)
