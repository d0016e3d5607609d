"""Planning at the aggregated profile level (seed 4.3.5.2, eqs 4.29-4.36).

Each profile gives each workpiece a fitted in-plane pose. Along the joint these pose series are
cleaned of outliers (a Hampel identifier, ref 81: window 7, 3 sigma), smoothed (moving average,
central moving average or a quadratic Savitzky-Golay filter, ref 82, the seed's choice), and the
profile geometry is recomputed from the filtered poses (eqs 4.1-4.14 via joint/profile.py, 4.29).
The seed passes a cubic not-a-knot spline through the gap centres (C2, ref 83) and takes its
gradient g (4.30-4.32); by default we take g from a local polynomial fit of the centres instead
(TangentFitOptions: the window follows from the centres' noise and the station spacing, and the end
stations get end-anchored fits chosen by their predicted error, not a spline's end extrapolation),
and the path is the C2 quintic Hermite curve through that fit's values with its first and second
derivatives. g and the gap tangent t give the aggregated gap frames: n = g x t (4.33),
third = n x g (4.34), R = [third, n, g] (4.35), T_gap = [R p; 0 1] (4.36). The path is C2 and t
is interpolated by a C2 spline, so the frames are C1 in s.

Outlier removal and smoothing run on each workpiece's pose values, as in the seed, expressed as the
position of the midpoint of its designed corners and its angle (a pose about the sensor origin
would couple a 0.1 deg angle error into ~0.9 mm of position at a 500 mm standoff). This assumes the
scan planes of neighbouring profiles are parallel (one collection plan), which ``aggregate``
checks and reports.

Example::

    from bimadapt.plan.aggregate import AggregateOptions, aggregate
    agg = aggregate(profiles)            # profiles: bimadapt.plan.perceived.PerceivedProfiles
    agg.T_world_gap.shape                # (P, 4, 4), the aggregated gap frames at the stations
    agg.frames_at([1.0, 1.5])            # frames anywhere along the joint, C1 in s
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import CubicSpline, PPoly

from ..joint.profile import FLUSH, FillProfile, ProfileGeometry, profile_geometry
from ..tolerance import TOL
from .gap_frames import (TANGENTS, TangentFitOptions, aggregated_frames, centre_sigma_mm, gradients,  # noqa: F401
                         local_fit_derivatives, orientation_steps_deg, path_noise_mm, quintic_hermite, refit_ends,
                         tangent_window)
from .outliers import (MAD_TO_SIGMA, HampelOptions, OutlierOptions, consistency_outliers,  # noqa: F401
                       fill_by_interpolation, hampel, hampel_detrended)
from .perceived import PerceivedProfiles, rot2_batch
from .profile3d import profile_gap_poses
from .smoothing import SMOOTHERS, SmoothingOptions, penalized_spline, smooth

__all__ = ["AggregateOptions", "AggregatedJoint", "HampelOptions", "MAD_TO_SIGMA", "OutlierOptions", "SMOOTHERS",
           "SmoothingOptions", "TangentFitOptions", "aggregate", "aggregated_frames", "consistency_outliers",
           "fill_by_interpolation", "gradients", "hampel", "hampel_detrended", "local_fit_derivatives",
           "orientation_steps_deg", "path_noise_mm", "penalized_spline", "pose_sigmas", "quintic_hermite",
           "refit_ends", "smooth", "tangent_window"]
@dataclass(frozen=True)
class AggregateOptions:
    """Options of the aggregated level.

    outliers: which rule flags a workpiece pose (plan/outliers.py; default the consistency rule);
    hampel: the Hampel identifier's parameters (outliers 'hampel'). smoothing: plan/smoothing.py
    (default the weighted penalized spline, lam by GCV). ``AggregateOptions.savgol()`` is the
    seed's route (seed 4.3.5.2: Hampel identifier, quadratic Savitzky-Golay, the tangent 'fit').
    fill: the upper fill profile and depth-to-width ratio (eqs 4.8-4.9). tangent: how g is taken
    at the stations. 'spline' (default): the exact derivative of the C2 cubic not-a-knot spline
    through the smoothed centres (eq 4.29 ff., the seed's spline; C1 frames); with the penalized
    spline the centres are already smooth, so its derivative follows the joint without a window
    or a wavelength assumed. 'fit' (ours, the savgol route's): the slope of a local polynomial
    fit of the centres (``tangent_fit``, TangentFitOptions: its window from the noise, bounded by a
    50 mm shortest wave); the path is then the C2 quintic Hermite curve through the fit's values
    with its first and second derivatives (one fit for the gap centre, g and the curvature), so the
    frames are C1 in s; it fits the cleaned, unsmoothed centres (the smoothed ones with the
    penalized spline). A spline through Savitzky-Golay-smoothed centres amplifies the noise that
    filter leaves, and its not-a-knot ends extrapolate (up to 3-4 deg at the ends of the left-right
    specimen). 'differences': eqs 4.30-4.32 on that spline's points, as the seed does. Widths,
    areas and t come from the smoothed poses in every case.
    parallel_deg: largest angle between neighbouring scan planes for smoothing pose values.
    """

    hampel: HampelOptions = field(default_factory=HampelOptions)
    smoothing: SmoothingOptions = field(default_factory=SmoothingOptions)
    fill: FillProfile = FLUSH
    tangent: str = "spline"
    parallel_deg: float = 1.0
    tangent_fit: TangentFitOptions = field(default_factory=TangentFitOptions)
    outliers: OutlierOptions = field(default_factory=OutlierOptions)

    @classmethod
    def savgol(cls, window: int = 9, **kwargs) -> "AggregateOptions":
        """The seed's route (seed 4.3.5.2): the Hampel identifier (ref 81) and a quadratic
        Savitzky-Golay filter (ref 82) of ``window`` samples on each workpiece's pose series."""
        kwargs.setdefault("tangent", "fit")
        return cls(outliers=OutlierOptions("hampel"), smoothing=SmoothingOptions("savgol", window, 2), **kwargs)

    def __post_init__(self):
        if self.tangent not in TANGENTS:
            raise ValueError(f"tangent: expected one of {', '.join(TANGENTS)}, got {self.tangent!r}")


@dataclass(frozen=True, eq=False)
class AggregatedJoint:
    """The aggregated joint of one run of profiles (P profiles).

    stations_mm : (P,) mm. poses_raw, poses : (P, 2, 3) (x mm, z mm, theta deg) of A and B before
    and after outlier removal and smoothing. outliers : (P, 2) bool, Hampel flags per workpiece.
    filled : (P,) bool, profiles whose poses were interpolated (perception flag or outlier).
    corners_world : (P, 4, 3) mm, p1..p4 recomputed from the filtered poses.
    geometry : ProfileGeometry of those corners (eqs 4.1-4.14, 4.29), world.
    T_gap_ind : (P, 4, 4) per-profile gap poses from the raw fits (eqs 4.17-4.18).
    T_world_gap : (P, 4, 4) aggregated gap frames (eqs 4.33-4.36) at the stations.
    centre_spline : the path through the gap centres over s: a C2 quintic Hermite PPoly (tangent
    'fit') or a cubic not-a-knot CubicSpline. tangent_spline : CubicSpline of the gap tangent t.
    tangent: how g was taken. notes : what the aggregation had to say (non-parallel planes).
    """

    stations_mm: np.ndarray
    poses_raw: np.ndarray
    poses: np.ndarray
    outliers: np.ndarray
    filled: np.ndarray
    corners_world: np.ndarray
    geometry: ProfileGeometry
    T_gap_ind: np.ndarray
    T_world_gap: np.ndarray
    centre_spline: CubicSpline | PPoly
    tangent_spline: CubicSpline
    tangent: str = "spline"
    notes: tuple[str, ...] = ()

    @property
    def n(self) -> int:
        return len(self.stations_mm)

    def frames_at(self, s_mm) -> np.ndarray:
        """(n, 4, 4) aggregated gap frames at stations ``s_mm`` (n,) from the splines (C1 in s)."""
        s = np.atleast_1d(np.asarray(s_mm, dtype=np.float64))
        return aggregated_frames(self.centre_spline(s), self.centre_spline(s, 1), self.tangent_spline(s))

    def path_length_mm(self, samples_per_step: int = 8) -> float:
        """Arc length of the centre spline over the stations, mm (dense chord sum)."""
        s = self.stations_mm
        if len(s) < 2:
            return 0.0
        u = np.linspace(s[0], s[-1], (len(s) - 1) * samples_per_step + 1)
        return float(np.sum(np.linalg.norm(np.diff(self.centre_spline(u), axis=0), axis=1)))


def _moved(poses, ref):
    """(P, 2) where each pose (P, 3) puts the reference point ref (P, 2): R(theta) ref + t."""
    R = rot2_batch(poses[:, 2])
    return np.einsum("pij,pj->pi", R, ref) + poses[:, :2]


def _unmoved(q, theta, ref):
    """(P, 3) poses that put ref (P, 2) at q (P, 2) with angles theta (P,) deg."""
    R = rot2_batch(theta)
    return np.column_stack([q - np.einsum("pij,pj->pi", R, ref), theta])


def pose_sigmas(profiles: PerceivedProfiles, sensor: bool = True, angle_floor: bool = True) -> np.ndarray:
    """(P, 6) stated 1-sigma of the pose series (x, z mm and theta deg of A's, then B's reference
    point): the fit's own sigma and the sensor pose's (which moves both workpieces of a profile), and
    for the angle at least the angle that moves the designed corners by their position sigma (a
    0.03 deg step is no outlier for a workpiece whose corners lie 7.5 mm from its reference point).
    sensor False: the fits' own share only. angle_floor False: the angle's own fitted sigma, without
    that floor (the smoother's weights and noise bound: the floor is far above the angle's real noise
    on a long workpiece face, and a discrepancy bound at it smooths a real roll away)."""
    sig = profiles.sigmas.copy()  # (P, 2, 3)
    if sensor:
        sig[:, :, :2] = np.hypot(sig[:, :, :2], profiles.sensor_sigmas[:, None, :])
    d = profiles.design_corners
    lever = 0.5 * np.linalg.norm(np.stack([d[:, 1] - d[:, 0], d[:, 3] - d[:, 2]], 1), axis=2)  # (P, 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        ang = np.degrees(np.hypot(sig[:, :, 0], sig[:, :, 1]) / lever)
    if angle_floor:
        sig[:, :, 2] = np.fmax(sig[:, :, 2], np.where(lever > TOL.length_mm, ang, 0.0))
    return sig.reshape(len(sig), 6)


def aggregate(profiles: PerceivedProfiles, options: AggregateOptions | None = None) -> AggregatedJoint:
    """The aggregated joint of ``profiles`` (seed 4.3.5.2).

    Profiles that perception flagged (``profiles.ok`` False) and outliers get poses from the
    smoother through their neighbours (the moving filters: interpolated along s first); whether
    that bridging is acceptable is the planner's decision (planner.py). Needs at least 2 usable
    profiles; raises ValueError otherwise.
    """
    o = options or AggregateOptions()
    if not isinstance(profiles, PerceivedProfiles):
        raise ValueError("profiles: expected a PerceivedProfiles")
    P, s, ok = profiles.n, profiles.stations_mm, profiles.ok
    if ok.sum() < 2:
        raise ValueError(f"profiles: need at least 2 usable profiles, got {int(ok.sum())}")
    notes = []
    normals = profiles.sense_normals
    if P > 1:
        turn = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", normals[1:], normals[:-1]), -1, 1)))
        if np.max(turn) > o.parallel_deg:
            notes.append(f"scan planes turn by up to {np.max(turn):.2f} deg between profiles; pose smoothing assumes parallel planes")
    raw = profiles.poses
    outliers = np.zeros((P, 2), bool)
    poses = np.array(raw)
    cleaned = np.array(raw)  # outliers and flagged profiles replaced, not smoothed (for the tangent fit)
    # filter each workpiece's pose about its own designed corners' midpoint, not about the sensor
    # origin 500 mm away, so that position and angle noise stay apart; both workpieces at once
    refs = [profiles.design_corners[:, 2 * w:2 * w + 2].mean(axis=1) for w in range(2)]  # (P, 2) each
    series = np.nan_to_num(np.hstack([np.column_stack([_moved(raw[:, w], refs[w]), raw[:, w, 2]]) for w in range(2)]))
    sig = pose_sigmas(profiles)  # (P, 6), what each profile's pose may scatter by
    own = pose_sigmas(profiles, sensor=False, angle_floor=False)  # its fits' share: the smoother's weights and noise bound
    sm = o.smoothing
    fits = None
    if o.outliers.method == "consistency":
        flags, fits = consistency_outliers(s, series, sig, ok, o.outliers.n_sigma, sm.order,
                                           o.outliers.robust_iterations, sm.lam, fit_sigma=own, absolute=sm.absolute,
                                           curvature=o.outliers.curvatures())
        outliers = flags.reshape(P, 2, 3).any(axis=2)
    elif o.outliers.method == "hampel" and o.hampel.enabled:
        floor = sig if o.hampel.use_profile_sigma else None
        if o.hampel.detrend:
            flags = hampel_detrended(s, series, o.hampel.window, o.hampel.n_sigma, floor, ok, o.hampel.sigma_window)
        else:
            flags = hampel(series, o.hampel.window, o.hampel.n_sigma, floor, ok)
        outliers = flags.reshape(P, 2, 3).any(axis=2)
    if sm.method == "spline" and sm.mean_difference:  # the mean pose and the opening, each by its own noise
        keep = ok & ~outliers.any(axis=1)
        so = np.hypot(own[:, :3], own[:, 3:])
        mean, diff = 0.5 * (series[:, :3] + series[:, 3:]), series[:, 3:] - series[:, :3]
        fm, fd = (np.column_stack([penalized_spline(s, v[:, j], sd[:, j], keep, sm.order, sm.lam, ab).values
                                   for j in range(3)]) for v, sd, ab in ((mean, 0.5 * so, sm.absolute_mean), (diff, so, sm.absolute)))
        paired = (fm - 0.5 * fd, fm + 0.5 * fd)
    for w in range(2):
        keep = ok & ~outliers[:, w]
        cols = range(3 * w, 3 * w + 3)
        c = fill_by_interpolation(s, series[:, 3 * w:3 * w + 3], keep)
        if sm.method == "spline" and sm.mean_difference:
            f = paired[w]
        elif sm.method == "spline":  # weighted by each profile's stated sigma; the rule's fits when they match
            f = np.column_stack([
                fits[j].values if fits is not None and np.array_equal(fits[j].used, keep)
                else penalized_spline(s, series[:, j], own[:, j], keep, sm.order, sm.lam, sm.absolute).values
                for j in cols])
        else:
            f = smooth(c, sm)
        poses[:, w] = _unmoved(f[:, :2], f[:, 2], refs[w])
        cleaned[:, w] = _unmoved(c[:, :2], c[:, 2], refs[w])
    filled = ~ok | outliers.any(axis=1)
    corners = profiles.corners_world(poses)
    geo = profile_geometry(corners, sense_normal=normals, profile=o.fill)  # 4.1-4.14, 4.29
    raw_corners = profiles.corners_world(np.nan_to_num(raw))
    T_ind = profile_gap_poses(profile_geometry(raw_corners, sense_normal=normals, profile=o.fill), normals)
    T_ind[~ok] = np.nan
    centres, t = geo.centre, geo.t_hat
    if not np.all(np.isfinite(centres)) or not np.all(np.isfinite(t)):
        raise ValueError("profiles: degenerate recomputed gap opening (zero width) in a usable profile")
    t_spl = CubicSpline(s, t, bc_type="not-a-knot")
    if o.tangent == "fit" and P >= 3:
        if sm.method == "spline":  # the smoothed centres: the fit only takes their derivatives
            fit_centres = centres
            sigma = path_noise_mm(centres[ok])
        else:  # the cleaned centres: the fit is the tangent's only smoother
            cc = profiles.corners_world(cleaned)
            fit_centres = 0.5 * (cc[:, 0] + cc[:, 2])  # 4.6
            # the larger of the noise perception reports and the noise the centres show
            sigma = max(centre_sigma_mm(profiles), path_noise_mm(fit_centres[ok]))
        W = tangent_window(s, sigma, o.tangent_fit)
        fit = local_fit_derivatives(s, fit_centres, W, o.tangent_fit.polyorder)
        if o.tangent_fit.refit_ends:
            fit = refit_ends(s, fit_centres, fit, W, sigma, o.tangent_fit)
        centres, d1, d2 = fit
        c_spl = quintic_hermite(s, centres, d1, d2)
        g = d1
    else:
        c_spl = CubicSpline(s, centres, bc_type="not-a-knot")
        g = gradients(c_spl(s)) if o.tangent == "differences" else c_spl(s, 1)  # 4.30-4.32
    T = aggregated_frames(centres, g, t)
    return AggregatedJoint(s.copy(), raw.copy(), poses, outliers, filled, corners, geo, T_ind, T, c_spl, t_spl,
                           o.tangent, tuple(notes))
