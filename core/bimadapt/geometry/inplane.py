"""In-plane poses (x, z, theta) of the scan plane: the one home of their rotation, composition,
batched application with first-order covariance, and the rigid fit of point pairs.

Convention (docs/architecture.md): an in-plane pose (x mm, z mm, theta deg) acts on model points of
the sensor's scan plane as p' = R(theta) p + (x, z), theta positive from +x towards +z (a rotation of
-theta about the sensor's +y). Degrees at the interface, radians only inside.

Example::

    from bimadapt.geometry.inplane import Pose2D, apply_poses
    p = Pose2D(1.0, 2.0, 30.0).apply([[1.0, 0.0]])           # (1, 2) mm
    img, cov = apply_poses([[1.0, 2.0, 30.0]], [[1.0, 0.0]], np.eye(3)[None])
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def rot2(theta_deg: float) -> np.ndarray:
    """(2, 2) rotation in the (x, z) plane, positive from +x towards +z."""
    a = math.radians(theta_deg)
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s], [s, c]])


@dataclass(frozen=True)
class Pose2D:
    """In-plane pose: x, z in mm, theta in degrees; acts on model points as p' = R p + (x, z)."""

    x: float = 0.0
    z: float = 0.0
    theta: float = 0.0

    @property
    def R(self) -> np.ndarray:
        return rot2(self.theta)

    @property
    def t(self) -> np.ndarray:
        return np.array([self.x, self.z])

    def apply(self, points) -> np.ndarray:
        """Transform (n, 2) points (mm); returns (n, 2)."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        return p @ self.R.T + self.t

    def compose(self, other: "Pose2D") -> "Pose2D":
        """self o other: apply ``other`` first, then ``self``."""
        t = self.R @ other.t + self.t
        return Pose2D(float(t[0]), float(t[1]), self.theta + other.theta)

    def inverse(self) -> "Pose2D":
        Ri = rot2(-self.theta)
        t = -Ri @ self.t
        return Pose2D(float(t[0]), float(t[1]), -self.theta)

    def as_array(self) -> np.ndarray:
        """(3,) [x mm, z mm, theta deg]."""
        return np.array([self.x, self.z, self.theta])

    def matrix3(self) -> np.ndarray:
        """(3, 3) homogeneous matrix in the (x, z) plane."""
        M = np.eye(3)
        M[:2, :2] = self.R
        M[:2, 2] = self.t
        return M

    def matrix4(self) -> np.ndarray:
        """(4, 4) pose in the sensor frame: rotation of -theta about +y, translation (x, 0, z)."""
        c, s = math.cos(math.radians(self.theta)), math.sin(math.radians(self.theta))
        T = np.eye(4)
        T[0, 0], T[0, 2], T[2, 0], T[2, 2] = c, -s, s, c
        T[0, 3], T[2, 3] = self.x, self.z
        return T


IDENTITY = Pose2D()


def rot2_batch(theta_deg) -> np.ndarray:
    """(..., 2, 2) rotations in the (x, z) plane, positive from +x towards +z; theta : (...) deg."""
    return rot2_batch_rad(np.radians(np.asarray(theta_deg, dtype=np.float64)))


def rot2_batch_rad(a) -> np.ndarray:
    """rot2_batch of angles ``a`` (...) in radians, for code that works in radians inside."""
    c, s = np.cos(a), np.sin(a)
    return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)


def posed_segments(segs, pose: Pose2D) -> np.ndarray:
    """(k, 4) segments (ax, az, bx, bz) mm moved by the in-plane pose ``pose``: both ends p' = R p + t
    (contiguous; (0, 4) for none)."""
    segs = np.asarray(segs, dtype=np.float64)
    if len(segs) == 0:
        return np.zeros((0, 4))
    return np.ascontiguousarray(np.hstack([pose.apply(segs[:, :2]), pose.apply(segs[:, 2:])]))


def point_covariance(pose: Pose2D, covariance, p) -> np.ndarray:
    """(2, 2) covariance (mm^2) of R p + t, the image of model point ``p`` (2,) mm under ``pose``
    whose (3, 3) covariance is over (x mm, z mm, theta deg): first-order propagation."""
    return apply_poses(pose.as_array(), p, covariance)[1]


def apply_poses(poses, points, covariances=None):
    """Images R p + t of model points under in-plane poses, batched, and (optionally) their
    first-order covariances.

    poses : (..., 3) (x mm, z mm, theta deg); points : (..., 2) mm (broadcast against poses);
    covariances : None or (..., 3, 3) over (x, z, theta deg). Returns (..., 2) images and, with
    covariances, (..., 2, 2) mm^2 (else None).
    """
    f = np.asarray(poses, dtype=np.float64)
    p = np.asarray(points, dtype=np.float64)
    th = np.radians(f[..., 2])
    c, s = np.cos(th), np.sin(th)
    rx = c * p[..., 0] - s * p[..., 1]
    rz = s * p[..., 0] + c * p[..., 1]
    img = np.stack([rx + f[..., 0], rz + f[..., 1]], axis=-1)
    if covariances is None:
        return img, None
    C = np.asarray(covariances, dtype=np.float64)
    J = np.zeros(rx.shape + (2, 3))
    J[..., 0, 0] = J[..., 1, 1] = 1.0
    J[..., 0, 2] = -rz * math.pi / 180.0
    J[..., 1, 2] = rx * math.pi / 180.0
    return img, np.einsum("...ij,...jk,...lk->...il", J, C, J)


def fit_rigid_2d(src, dst) -> np.ndarray:
    """Least-squares rigid pose (x, z, theta deg) mapping points ``src`` onto ``dst`` (Kabsch in 2D).

    src, dst : (k, 2) float, mm, k >= 2. Returns (3,) float: dst ~ R(theta) src + (x, z).
    """
    src, dst = np.asarray(src, dtype=np.float64), np.asarray(dst, dtype=np.float64)
    if src.shape != dst.shape or src.ndim != 2 or src.shape[1] != 2 or len(src) < 2:
        raise ValueError(f"src, dst: expected two (k, 2) arrays with k >= 2, got {src.shape} and {dst.shape}")
    cs, cd = src.mean(0), dst.mean(0)
    a, b = src - cs, dst - cd
    theta = np.arctan2(np.sum(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]), np.sum(a * b))
    c, s = np.cos(theta), np.sin(theta)
    t = cd - np.array([[c, -s], [s, c]]) @ cs
    return np.array([t[0], t[1], np.degrees(theta)])
