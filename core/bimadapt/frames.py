"""Poses and rotations: 4x4 float64 matrices, ``T_a_b`` is frame b expressed in frame a.

Angles cross interfaces in degrees; radians stay inside functions. Euler angles are fixed-axis
X, then Y, then Z (seed eqs 4.19-4.27), i.e. R = Rz(c) @ Ry(b) @ Rx(a), equal to KUKA's A (about
Z), B (about Y), C (about X).
"""

from __future__ import annotations

import numpy as np

from .tolerance import TOL


def check_pose(T, name: str = "pose") -> np.ndarray:
    """Return ``T`` as a (4, 4) float64 array, or raise ValueError naming ``name``.

    T : (4, 4) float, mm; rotation block orthonormal with det +1, last row [0, 0, 0, 1].
    """
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4):
        raise ValueError(f"{name}: expected a (4, 4) pose, got shape {T.shape}")
    if not np.all(np.isfinite(T)):
        raise ValueError(f"{name}: pose has non-finite entries")
    if not is_rigid(T):
        raise ValueError(f"{name}: not a rigid transform (rotation not orthonormal or last row not [0 0 0 1])")
    return T


def is_rigid(T, tol: float = TOL.rigid) -> bool:
    """True when ``T`` (4, 4) is a proper rigid transform within ``tol``."""
    T = np.asarray(T, dtype=np.float64)
    R = T[:3, :3]
    if not (np.all(np.abs(R.T @ R - np.eye(3)) < tol) and np.all(np.abs(T[3] - [0.0, 0.0, 0.0, 1.0]) < tol)):
        return False
    (a, b, c), (d, e, f), (g, h, i) = R.tolist()  # the determinant with floats (numpy's costs more than the rest)
    return abs(a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g) - 1.0) < tol


def make_pose(R=None, t=None) -> np.ndarray:
    """Compose a (4, 4) pose from a (3, 3) rotation and a (3,) translation in mm."""
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    if t is not None:
        T[:3, 3] = t
    return T


def invert(T) -> np.ndarray:
    """Inverse of a rigid (4, 4) pose."""
    T = np.asarray(T, dtype=np.float64)
    Ti = np.eye(4)
    Ti[:3, :3] = T[:3, :3].T
    Ti[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return Ti


def rot_x(deg: float) -> np.ndarray:
    a = np.radians(deg)
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(deg: float) -> np.ndarray:
    a = np.radians(deg)
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(deg: float) -> np.ndarray:
    a = np.radians(deg)
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rotvec_matrix(w) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of rotation vectors ``w`` (..., 3), radians (the exponential
    map, scipy's Rotation.from_rotvec)."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_rotvec(w).as_matrix()


def small_pose(rot_rad, trans_mm) -> np.ndarray:
    """(4, 4) [Exp(w) | t]: the rigid motion of rotation vector ``rot_rad`` (3,) rad and translation
    ``trans_mm`` (3,) mm (a small pose error, a jitter)."""
    T = np.eye(4)
    T[:3, :3] = rotvec_matrix(rot_rad)
    T[:3, 3] = trans_mm
    return T


def euler_xyz_to_matrix(rx: float, ry: float, rz: float) -> np.ndarray:
    """Fixed-axis X, Y, Z rotation in degrees: R = Rz @ Ry @ Rx (seed eq 4.37)."""
    return rot_z(rz) @ rot_y(ry) @ rot_x(rx)


def matrix_to_euler_xyz(R, singular_deg: float = 1e-6) -> tuple[float, float, float]:
    """Fixed-axis X, Y, Z angles (deg) of a (3, 3) rotation (seed eqs 4.19-4.27).

    Near Rot_y = +90 deg: Rot_x = atan2(r12, r22), Rot_z = 0 (eqs 4.22-4.24). Near -90 deg the
    seed's eq 4.25 has a sign error; the correct branch is Rot_x = atan2(-r12, r22).
    """
    R = np.asarray(R, dtype=np.float64)
    cy = np.hypot(R[0, 0], R[1, 0])
    if cy > np.sin(np.radians(singular_deg)):
        rx = np.arctan2(R[2, 1], R[2, 2])
        ry = np.arctan2(-R[2, 0], cy)
        rz = np.arctan2(R[1, 0], R[0, 0])
    elif R[2, 0] < 0:  # Rot_y = +90
        rx, ry, rz = np.arctan2(R[0, 1], R[1, 1]), np.pi / 2, 0.0
    else:  # Rot_y = -90
        rx, ry, rz = np.arctan2(-R[0, 1], R[1, 1]), -np.pi / 2, 0.0
    return float(np.degrees(rx)), float(np.degrees(ry)), float(np.degrees(rz))


def pose_from_xyzabc(x, y, z, rx, ry, rz) -> np.ndarray:
    """(4, 4) pose from a translation (mm) and fixed-axis XYZ angles (deg)."""
    return make_pose(euler_xyz_to_matrix(rx, ry, rz), [x, y, z])


def pose_to_xyzabc(T) -> tuple[float, float, float, float, float, float]:
    """Translation (mm) and fixed-axis XYZ angles (deg) of a (4, 4) pose."""
    T = np.asarray(T, dtype=np.float64)
    return (float(T[0, 3]), float(T[1, 3]), float(T[2, 3]), *matrix_to_euler_xyz(T[:3, :3]))


def frame_from_axes(x, y, z, origin) -> np.ndarray:
    """(4, 4) pose whose columns are the unit axes x, y, z (each (3,)) at ``origin`` (3,) mm."""
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, origin
    return T


def transform_points(T, points) -> np.ndarray:
    """Apply a (4, 4) pose to (n, 3) points; returns (n, 3)."""
    points = np.asarray(points, dtype=np.float64)
    return points @ np.asarray(T)[:3, :3].T + np.asarray(T)[:3, 3]


def geodesic_deg(Ra, Rb) -> float:
    """Angle (deg) of the rotation taking Ra to Rb, both (3, 3)."""
    c = (np.trace(np.asarray(Ra).T @ np.asarray(Rb)) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))
