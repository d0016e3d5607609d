"""Search windows and fit results of the model-fitting stage (the in-plane pose itself, ``Pose2D``,
is bimadapt/geometry/inplane.py, re-exported here).

Pose convention (docs/architecture.md): an in-plane pose (x, z, theta) acts on MODEL points of the sensor's scan
plane as p' = R(theta) p + (x, z), theta in degrees, positive from +x towards +z (a rotation of
-theta about the sensor's +y). A fit is the pose that maps the MODEL (the designed, believed
geometry) onto the DATA (the profile).

Searches are parametrised by a data-to-model correction (phi, tau) about a pivot c (mm, sensor
plane): a data point d is looked up in the model's table at u = R(phi) (d - c) + c + tau. The search
window bounds |tau_x| <= x_mm, |tau_z| <= z_mm, |phi| <= theta_deg. ``correction_to_pose`` turns a
correction into the model-to-data pose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..geometry.inplane import IDENTITY, Pose2D, apply_poses, point_covariance, rot2  # noqa: F401 (re-exported)
from ..tolerance import TOL




def correction_to_pose(phi_deg: float, tau, pivot) -> Pose2D:
    """Model-to-data pose of the data-to-model correction u = R(phi) (d - c) + c + tau.

    Inverting gives d = R(-phi) (u - c - tau) + c, i.e. theta = -phi, t = c - R(-phi) (c + tau).
    """
    c = np.asarray(pivot, dtype=np.float64)
    Ri = rot2(-phi_deg)
    t = c - Ri @ (c + np.asarray(tau, dtype=np.float64))
    return Pose2D(float(t[0]), float(t[1]), -float(phi_deg))


@dataclass(frozen=True)
class SearchWindow:
    """Half-widths of a search: |tau_x| <= x_mm, |tau_z| <= z_mm, |phi| <= theta_deg."""

    x_mm: float
    z_mm: float
    theta_deg: float

    def __post_init__(self):
        for name in ("x_mm", "z_mm", "theta_deg"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"window.{name}: must be finite and >= 0, got {v}")

    def scaled(self, f: float) -> "SearchWindow":
        return SearchWindow(self.x_mm * f, self.z_mm * f, self.theta_deg * f)


def _nan33() -> np.ndarray:
    return np.full((3, 3), np.nan)


@dataclass(frozen=True)
class FitResult:
    """One model fit.

    pose : model-to-data pose (x, z mm, theta deg) in the sensor plane.
    score : the method's score (table sum for GRCSM/BnB, negative RMS for ICP).
    covariance : (3, 3) over (x mm, z mm, theta deg) of ``pose``; NaN when the method gives none.
    levels : resolution levels searched; evaluations : poses (or bounds) scored.
    status : 'ok' or 'no fit'; message says why when 'no fit'.
    n_points : points given; inliers : points that support the fit; rms_mm : their RMS distance.
    """

    pose: Pose2D
    score: float
    covariance: np.ndarray = field(default_factory=_nan33)
    levels: int = 0
    evaluations: int = 0
    status: str = "ok"
    method: str = ""
    n_points: int = 0
    inliers: int = 0
    rms_mm: float = float("nan")
    message: str = ""

    @property
    def x(self) -> float:
        return self.pose.x

    @property
    def z(self) -> float:
        return self.pose.z

    @property
    def theta(self) -> float:
        return self.pose.theta

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def point_covariance(self, p) -> np.ndarray:
        """(2, 2) covariance (mm^2) of the image R p + t of model point ``p`` (2,) mm."""
        return point_covariance(self.pose, self.covariance, p)


def no_fit(method: str, n_points: int, message: str, initial: Pose2D = IDENTITY, evaluations: int = 0) -> FitResult:
    """A 'no fit' verdict that keeps the believed pose for reference."""
    return FitResult(pose=initial, score=float("nan"), status="no fit", method=method, n_points=n_points,
                     evaluations=evaluations, message=message)


def check_points(points, name: str = "points") -> np.ndarray:
    """(n, 2) float64 finite points, or ValueError naming ``name``."""
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"{name}: expected an (n, 2) array of (x, z) mm, got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError(f"{name}: contains non-finite values")
    return p


def check_model(model, name: str = "model") -> dict:
    """dict object_id -> list of (k, 2) float64 polylines (k >= 2), or ValueError naming ``name``."""
    if not isinstance(model, dict) or not model:
        raise ValueError(f"{name}: expected a non-empty dict object_id -> list of (k, 2) polylines")
    out = {}
    for oid, lines in model.items():
        if isinstance(lines, np.ndarray):
            lines = [lines]
        good = []
        for j, pl in enumerate(lines):
            a = np.asarray(pl, dtype=np.float64)
            if a.ndim != 2 or a.shape[1] != 2 or a.shape[0] < 2:
                raise ValueError(f"{name}[{oid!r}][{j}]: expected a (k >= 2, 2) polyline, got shape {a.shape}")
            if not np.all(np.isfinite(a)):
                raise ValueError(f"{name}[{oid!r}][{j}]: contains non-finite values")
            good.append(a)
        out[oid] = good
    return out


def model_segments(lines) -> np.ndarray:
    """(m, 4) segments [ax, az, bx, bz] of a list of (k, 2) polylines; zero-length ones dropped."""
    segs = [np.hstack([pl[:-1], pl[1:]]) for pl in lines if len(pl) >= 2]
    if not segs:
        return np.zeros((0, 4))
    s = np.vstack(segs)
    keep = np.hypot(s[:, 2] - s[:, 0], s[:, 3] - s[:, 1]) > TOL.length_mm
    return s[keep]
