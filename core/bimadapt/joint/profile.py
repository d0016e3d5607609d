"""Per-profile joint geometry: the fill plan of one joint cross-section (seed eqs 4.1-4.14).

Given the four workpiece corners of a square butt joint in one profile (Fig 4.5): p1 (workpiece A)
and p3 (workpiece B) on the fill side, p2 and p4 the inner corners below them, this computes the gap
opening (tangent, normal, centre, width) and the trapezoid of fill material that a flush fill with
a given depth-to-width ratio occupies. It works in the sensor plane (2D points) or on 3D points
with the sensing plane's normal, and vectorised over many profiles.

Example::

    >>> import numpy as np
    >>> from bimadapt.joint.profile import profile_geometry
    >>> g = profile_geometry(np.array([[-2, 0], [-2, -15], [2, 0], [2, -15]], float))
    >>> float(g.width_opening), float(g.d_fill), float(g.area)
    (4.0, 2.0, 8.0)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import MetadataError
from ..tolerance import TOL

FILL_PROFILES = ("flush", "concave", "convex", "recessed")
"""Named upper fill profiles (seed 4.3.5.1, refs 77-78); flush is the seed's."""


@dataclass(frozen=True)
class FillProfile:
    """The shape of the fill material's upper surface.

    name: 'flush' (seed eq 4.8, the default), 'recessed', 'concave' or 'convex'.
    depth_to_width: R_depth,width of eq 4.9; 0.5 is the caulking guideline of ref 77.
    recess_mm: for 'recessed', how far below the gap opening the (flat) fill surface lies,
        measured along the gap normal. The fill is then the flush trapezoid of the narrower or wider
        gap at that depth: our model, the seed only names the profile.
    sag_to_width: for 'concave' / 'convex', the sagitta of the circular-arc upper surface as a
        fraction of the upper fill width; the area is the flush trapezoid minus (concave) or plus
        (convex) the circular segment. Our model; 0.1 is our default.
    """

    name: str = "flush"
    depth_to_width: float = 0.5
    recess_mm: float = 0.0
    sag_to_width: float = 0.1

    def __post_init__(self):
        if self.name not in FILL_PROFILES:
            raise MetadataError(f"fill profile '{self.name}' is not one of {', '.join(FILL_PROFILES)}")
        if not (np.isfinite(self.depth_to_width) and self.depth_to_width > 0):
            raise MetadataError(f"fill profile depth_to_width must be > 0, got {self.depth_to_width}")
        if not (np.isfinite(self.recess_mm) and self.recess_mm >= 0):
            raise MetadataError(f"fill profile recess_mm must be >= 0, got {self.recess_mm}")
        if not (np.isfinite(self.sag_to_width) and 0 <= self.sag_to_width <= 0.5):
            raise MetadataError(f"fill profile sag_to_width must be in [0, 0.5], got {self.sag_to_width}")


FLUSH = FillProfile()


@dataclass(frozen=True, eq=False)
class ProfileGeometry:
    """The per-profile geometry of eqs 4.1-4.14. Shapes: ``(...)`` is the batch shape of the input
    (empty for one profile), ``d`` = 2 (sensor plane) or 3 (e.g. world), all in mm.

    t : (..., d) gap opening tangent p3 - p1 (4.1); t_hat : (..., d) its unit vector (4.3).
    n_hat : (..., d) gap opening normal, towards the fill side (4.4 in 2D, 4.5 in 3D).
    centre : (..., d) gap opening centre (4.6). width_opening : (...) (4.7).
    w_fill_upper : (...) width across the fill's upper edge (4.8). d_fill : (...) fill depth (4.9),
        measured along n_hat from the fill's upper edge.
    v_leg_l, v_leg_r : (..., d) inner leg vectors p2 - p1, p4 - p3 (4.10).
    v_leg_l_depth, v_leg_r_depth : (..., d) legs scaled to reach the fill depth (4.11).
    v_fill_lower : (..., d) the fill's lower edge vector (4.12); w_fill_lower : (...) its length (4.13).
    upper_l, upper_r, lower_l, lower_r : (..., d) the fill trapezoid's corners (upper_l = p1 for a
        flush fill).
    area : (...) mm^2, the fill's cross-sectional area (4.14, corrected for a contoured profile).
    Degenerate profiles (zero opening width, a leg parallel to the opening) give NaN.
    """

    t: np.ndarray
    t_hat: np.ndarray
    n_hat: np.ndarray
    centre: np.ndarray
    width_opening: np.ndarray
    w_fill_upper: np.ndarray
    d_fill: np.ndarray
    v_leg_l: np.ndarray
    v_leg_r: np.ndarray
    v_leg_l_depth: np.ndarray
    v_leg_r_depth: np.ndarray
    v_fill_lower: np.ndarray
    w_fill_lower: np.ndarray
    upper_l: np.ndarray
    upper_r: np.ndarray
    lower_l: np.ndarray
    lower_r: np.ndarray
    area: np.ndarray
    profile: FillProfile = FLUSH


def _unit(v):
    """Eq 4.2 along the last axis; a zero vector gives NaN."""
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(norm > TOL.length_mm, v / np.where(norm > 0, norm, 1.0), np.nan)


def _dot(a, b):
    return np.sum(a * b, axis=-1)


def _leg_to_depth(v_leg_hat, n_hat, depth):
    """Eq 4.11: the leg direction scaled so that its component along -n is ``depth`` (..., d)."""
    cos = _dot(n_hat, v_leg_hat)
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = np.where(np.abs(cos) > np.sin(np.radians(TOL.angle_deg)), -depth / cos, np.nan)
    return v_leg_hat * scale[..., None]


def _segment_area(chord, sag):
    """Area of a circular segment with chord ``chord`` and sagitta ``sag`` (arrays, mm)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        radius = (chord**2 / 4.0 + sag**2) / (2.0 * sag)
        angle = 2.0 * np.arcsin(np.clip(chord / (2.0 * radius), -1.0, 1.0))
        area = 0.5 * radius**2 * (angle - np.sin(angle))
    return np.where(sag > 0, area, 0.0)


def profile_geometry(corners, sense_normal=None, profile: FillProfile | None = None, depth_to_width=None):
    """The fill geometry of one or many joint profiles (seed eqs 4.1-4.14).

    corners : (4, d) or (n, 4, d) float, mm, rows p1, p2, p3, p4; d = 2 for points in the sensing
        plane (the normal is then eq 4.4, a +90 deg rotation of the tangent), d = 3 for points in
        any 3D frame (eq 4.5, which needs ``sense_normal``).
    sense_normal : (3,) or (n, 3) float, the sensing plane's unit normal (out of the plane of
        Fig 4.5, i.e. along the joint's length), required for d = 3, refused for d = 2.
    profile : FillProfile, default flush with depth_to_width 0.5.
    depth_to_width : float, shorthand that overrides ``profile.depth_to_width``.
    Returns a ProfileGeometry whose arrays carry the batch shape of ``corners``.
    """
    c = np.asarray(corners, dtype=np.float64)
    if c.ndim not in (2, 3) or c.shape[-2] != 4 or c.shape[-1] not in (2, 3):
        raise ValueError(f"corners: expected (4, 2|3) or (n, 4, 2|3), got shape {c.shape}")
    if not np.all(np.isfinite(c)):
        raise ValueError("corners: non-finite corner coordinates")
    profile = profile or FLUSH
    if depth_to_width is not None:
        profile = FillProfile(profile.name, float(depth_to_width), profile.recess_mm, profile.sag_to_width)
    dim = c.shape[-1]
    p1, p2, p3, p4 = c[..., 0, :], c[..., 1, :], c[..., 2, :], c[..., 3, :]

    t = p3 - p1  # 4.1
    t_hat = _unit(t)  # 4.3
    if dim == 2:
        if sense_normal is not None:
            raise ValueError("sense_normal: only for 3D corners; 2D corners lie in the sensing plane")
        n_hat = np.stack([-t_hat[..., 1], t_hat[..., 0]], axis=-1)  # 4.4
    else:
        if sense_normal is None:
            raise ValueError("sense_normal: required for 3D corners (eq 4.5)")
        ns = np.asarray(sense_normal, dtype=np.float64)
        if ns.shape not in ((3,), p1.shape):
            raise ValueError(f"sense_normal: expected (3,) or {p1.shape}, got {ns.shape}")
        ns = _unit(np.broadcast_to(ns, p1.shape))
        # 4.5; normalised (4.2) so that corners slightly off the plane still give a unit normal
        n_hat = _unit(np.cross(ns, t_hat))
    centre = p1 + t / 2.0  # 4.6
    width_opening = np.linalg.norm(t, axis=-1)  # 4.7
    width_opening = np.where(width_opening > TOL.length_mm, width_opening, np.nan)

    v_leg_l = p2 - p1  # 4.10
    v_leg_r = p4 - p3
    vl_hat, vr_hat = _unit(v_leg_l), _unit(v_leg_r)

    if profile.name == "recessed" and profile.recess_mm > 0:
        upper_l = p1 + _leg_to_depth(vl_hat, n_hat, profile.recess_mm)
        upper_r = p3 + _leg_to_depth(vr_hat, n_hat, profile.recess_mm)
        w_fill_upper = np.linalg.norm(upper_r - upper_l, axis=-1)
    else:
        upper_l, upper_r = p1, p3
        w_fill_upper = width_opening  # 4.8
    d_fill = w_fill_upper * profile.depth_to_width  # 4.9
    v_leg_l_depth = _leg_to_depth(vl_hat, n_hat, d_fill)  # 4.11
    v_leg_r_depth = _leg_to_depth(vr_hat, n_hat, d_fill)
    v_fill_lower = -v_leg_l_depth + (upper_r - upper_l) + v_leg_r_depth  # 4.12
    w_fill_lower = np.linalg.norm(v_fill_lower, axis=-1)  # 4.13
    area = d_fill * (w_fill_upper + w_fill_lower) / 2.0  # 4.14
    if profile.name in ("concave", "convex"):
        seg = _segment_area(w_fill_upper, profile.sag_to_width * w_fill_upper)
        area = area - seg if profile.name == "concave" else area + seg
    return ProfileGeometry(
        t=t,
        t_hat=t_hat,
        n_hat=n_hat,
        centre=centre,
        width_opening=width_opening,
        w_fill_upper=w_fill_upper,
        d_fill=d_fill,
        v_leg_l=v_leg_l,
        v_leg_r=v_leg_r,
        v_leg_l_depth=v_leg_l_depth,
        v_leg_r_depth=v_leg_r_depth,
        v_fill_lower=v_fill_lower,
        w_fill_lower=w_fill_lower,
        upper_l=upper_l,
        upper_r=upper_r,
        lower_l=upper_l + v_leg_l_depth,
        lower_r=upper_r + v_leg_r_depth,
        area=area,
        profile=profile,
    )
