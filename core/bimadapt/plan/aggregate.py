"""Planning at the aggregated profile level (seed 4.3.5.2, eqs 4.29-4.36).

Each profile gives each workpiece a fitted in-plane pose. Along the joint these pose series are
cleaned of outliers (a Hampel identifier, ref 81: window 7, 3 sigma), smoothed (moving average,
central moving average or a quadratic Savitzky-Golay filter, ref 82, the seed's choice), and the
profile geometry is recomputed from the filtered poses (eqs 4.1-4.14 via joint/profile.py, 4.29).
A cubic not-a-knot spline through the gap centres (C2, ref 83) gives the path; its gradient g
(4.30-4.32, or the spline's exact derivative) and the gap tangent t give the aggregated gap frames:
n = g x t (4.33), third = n x g (4.34), R = [third, n, g] (4.35), T_gap = [R p; 0 1] (4.36).
Because the centre spline is C2 and t is interpolated by a C2 spline too, the frames are C1 in s.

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
from scipy.interpolate import CubicSpline
from scipy.signal import savgol_filter

from ..frames import geodesic_deg
from ..joint.profile import FLUSH, FillProfile, ProfileGeometry, profile_geometry
from ..tolerance import TOL
from .perceived import PerceivedProfiles, rot2_batch
from .profile3d import profile_gap_poses

SMOOTHERS = ("none", "moving", "central", "savgol")
TANGENTS = ("spline", "differences")
MAD_TO_SIGMA = 1.4826
"""Scale of the median absolute deviation to a normal sigma (Hampel identifier)."""


@dataclass(frozen=True)
class HampelOptions:
    """Hampel identifier (ref 81).

    window: samples in the central moving window (odd; 7 = 3 either side, the seed's).
    n_sigma: threshold in robust standard deviations (1.4826 MAD); 3 is the seed's.
    use_profile_sigma: the robust sigma is floored at each profile's own perception sigma, so that a
        nearly noise-free series (MAD ~ 0) does not flag its rounding noise.
    detrend: True (default, ours) measures each sample against a robust local line (Theil-Sen over
        the window, full windows also at the ends) instead of the window median, so that a joint that
        drifts or undulates (the left-right specimen moves ~0.7 mm per profile) is not read as
        outliers at its flanks and ends; False is the classic identifier of the seed.
    sigma_window: with ``detrend``, the robust sigma is pooled over this many samples around each
        one (default 21); a value below ``window`` keeps the window's own MAD.
    enabled: False skips outlier removal.
    """

    window: int = 7
    n_sigma: float = 3.0
    use_profile_sigma: bool = True
    detrend: bool = True
    sigma_window: int = 21
    enabled: bool = True

    def __post_init__(self):
        if self.window < 3 or self.window % 2 == 0:
            raise ValueError(f"hampel.window: expected an odd number >= 3, got {self.window}")
        if not self.n_sigma > 0:
            raise ValueError(f"hampel.n_sigma: expected > 0, got {self.n_sigma}")


@dataclass(frozen=True)
class SmoothingOptions:
    """Smoothing of each workpiece's pose series along the joint.

    method: 'savgol' (Savitzky-Golay, the seed's and the default), 'central' (central moving
        average, no phase shift), 'moving' (trailing moving average, causal: usable in real time
        but lags by (window - 1) / 2 samples), or 'none'.
    window: samples per window (odd for 'savgol' and 'central'); default 9 (16 mm at the seed's
        2 mm step: our choice, it keeps the specimens' 50 mm wave, see scripts/bench_plan.py).
    polyorder: Savitzky-Golay polynomial degree; 2 (quadratic) is the seed's.
    """

    method: str = "savgol"
    window: int = 9
    polyorder: int = 2

    def __post_init__(self):
        if self.method not in SMOOTHERS:
            raise ValueError(f"smoothing.method: expected one of {', '.join(SMOOTHERS)}, got {self.method!r}")
        if self.window < 1:
            raise ValueError(f"smoothing.window: expected >= 1, got {self.window}")
        if self.method in ("savgol", "central") and self.window % 2 == 0:
            raise ValueError(f"smoothing.window: '{self.method}' needs an odd window, got {self.window}")
        if self.polyorder < 0:
            raise ValueError(f"smoothing.polyorder: expected >= 0, got {self.polyorder}")


@dataclass(frozen=True)
class AggregateOptions:
    """Options of the aggregated level.

    hampel, smoothing: see their classes. fill: the upper fill profile and depth-to-width ratio
    (eqs 4.8-4.9). tangent: 'spline' (default) takes g from the centre spline's exact derivative,
    which makes the frames C1 in s; 'differences' applies eqs 4.30-4.32 to the spline's points at
    the stations, as the seed does.
    parallel_deg: largest angle between neighbouring scan planes for smoothing pose values.
    """

    hampel: HampelOptions = field(default_factory=HampelOptions)
    smoothing: SmoothingOptions = field(default_factory=SmoothingOptions)
    fill: FillProfile = FLUSH
    tangent: str = "spline"
    parallel_deg: float = 1.0

    def __post_init__(self):
        if self.tangent not in TANGENTS:
            raise ValueError(f"tangent: expected one of {', '.join(TANGENTS)}, got {self.tangent!r}")


# ---------------------------------------------------------------------------------------------
# Outliers and smoothing


def hampel(series, window: int = 7, n_sigma: float = 3.0, sigma_floor=None, valid=None):
    """Hampel identifier on each column of ``series`` (ref 81).

    series : (n,) or (n, k) float. valid : (n,) bool, samples that take part (default all); the
    statistics of each window use only valid samples. sigma_floor : scalar, (k,) or (n, k) lower bound
    of the robust sigma. A valid sample is an outlier when |x - median| > n_sigma * sigma, with
    sigma = max(1.4826 * MAD, sigma_floor) over the centred window of ``window`` samples.
    Returns (n,) or (n, k) bool outlier flags (False where not valid).
    """
    x = np.asarray(series, dtype=np.float64)
    one = x.ndim == 1
    x = x[:, None] if one else x
    if x.ndim != 2:
        raise ValueError(f"series: expected (n,) or (n, k), got shape {np.shape(series)}")
    n, k = x.shape
    valid = np.ones(n, bool) if valid is None else np.asarray(valid, dtype=bool)
    if valid.shape != (n,):
        raise ValueError(f"valid: expected ({n},), got shape {valid.shape}")
    floor = np.zeros((n, k)) if sigma_floor is None else np.broadcast_to(np.asarray(sigma_floor, float), (n, k))
    half = window // 2
    flags = np.zeros((n, k), bool)
    idx = np.flatnonzero(valid)
    xv, fv = x[idx], floor[idx]
    m = len(idx)
    if m < 3:
        return flags[:, 0] if one else flags
    med = np.empty((m, k))
    mad = np.empty((m, k))
    if m >= window:  # full windows at once, then the shrunken end windows
        win = np.lib.stride_tricks.sliding_window_view(xv, window, axis=0)  # (m - w + 1, k, w)
        wm = np.median(win, axis=-1)
        med[half:m - half] = wm
        mad[half:m - half] = np.median(np.abs(win - wm[..., None]), axis=-1)
        ends = list(range(half)) + list(range(m - half, m))
    else:
        ends = range(m)
    for j in ends:
        w = xv[max(0, j - half):min(m, j + half + 1)]
        med[j] = np.median(w, axis=0)
        mad[j] = np.median(np.abs(w - med[j]), axis=0)
    sigma = np.maximum(MAD_TO_SIGMA * mad, fv)
    flags[idx] = np.abs(xv - med) > n_sigma * sigma
    return flags[:, 0] if one else flags


def hampel_detrended(stations, series, window: int = 7, n_sigma: float = 3.0, sigma_floor=None, valid=None,
                     sigma_window: int = 21):
    """Hampel identifier against a robust local line (our variant of ref 81 for drifting series).

    For each valid sample, a window of ``window`` valid samples around it (kept full at the ends)
    gets a Theil-Sen line (median of the pairwise slopes, median intercept); the sample is an
    outlier when its residual exceeds n_sigma * max(sigma, sigma_floor). sigma is 1.4826 times the
    median absolute residual of the ``sigma_window`` samples around it (each against its own local
    line, fitted leaving the sample out): a 7-sample MAD alone is so noisy that 3 sigma flags several
    % of pure Gaussian samples. sigma_window < window uses the window's own residual MAD instead.
    stations : (n,) mm; series : (n,) or (n, k); as ``hampel`` otherwise.
    """
    x = np.asarray(series, dtype=np.float64)
    one = x.ndim == 1
    x = x[:, None] if one else x
    s = np.asarray(stations, dtype=np.float64)
    n, k = x.shape
    if s.shape != (n,):
        raise ValueError(f"stations: expected ({n},), got shape {s.shape}")
    valid = np.ones(n, bool) if valid is None else np.asarray(valid, dtype=bool)
    floor = np.zeros((n, k)) if sigma_floor is None else np.broadcast_to(np.asarray(sigma_floor, float), (n, k))
    flags = np.zeros((n, k), bool)
    idx = np.flatnonzero(valid)
    m = len(idx)
    if m < 4:
        return flags[:, 0] if one else flags
    w = min(window, m)
    j0 = np.clip(np.arange(m) - w // 2, 0, m - w)
    rows = j0[:, None] + np.arange(w)[None, :]  # (m, w) window members
    sw = s[idx][rows]  # (m, w)
    xw = np.moveaxis(x[idx][rows], -1, 1)  # (m, k, w)
    # leave-one-out: each sample's line is fitted to the other members of its window, so that an
    # outlier does not pull its own reference and a residual is never exactly 0 by construction
    me = np.arange(m) - j0  # own position in the window
    keep = np.arange(w)[None, :] != me[:, None]  # (m, w), w - 1 True per row
    cols = np.nonzero(keep)[1].reshape(m, w - 1)
    so = np.take_along_axis(sw, cols, axis=1)  # (m, w - 1)
    xo = np.take_along_axis(xw, cols[:, None, :], axis=2)  # (m, k, w - 1)
    a, b = np.triu_indices(w - 1, 1)
    slope = np.median((xo[..., b] - xo[..., a]) / (so[:, None, b] - so[:, None, a]), axis=-1)  # (m, k)
    icpt = np.median(xo - slope[..., None] * so[:, None, :], axis=-1)
    res = xo - icpt[..., None] - slope[..., None] * so[:, None, :]
    mad = np.median(np.abs(res - np.median(res, axis=-1, keepdims=True)), axis=-1)
    own = x[idx] - icpt - slope * s[idx][:, None]
    if sigma_window >= window and m >= 3:
        ws = min(sigma_window, m)
        r0 = np.clip(np.arange(m) - ws // 2, 0, m - ws)
        pooled = np.median(np.abs(own)[r0[:, None] + np.arange(ws)[None, :]], axis=1)  # (m, k)
        mad = pooled
    sigma = np.maximum(MAD_TO_SIGMA * mad, floor[idx])
    flags[idx] = np.abs(own) > n_sigma * sigma
    return flags[:, 0] if one else flags


def fill_by_interpolation(stations, series, keep) -> np.ndarray:
    """Replace the samples not in ``keep`` by linear interpolation along ``stations`` from the kept
    ones; beyond the first / last kept sample, linear extrapolation from the two nearest kept ones
    (constant with only one). stations : (n,) mm; series : (n, k); keep : (n,) bool with at least
    one True. Returns (n, k)."""
    s = np.asarray(stations, dtype=np.float64)
    x = np.array(series, dtype=np.float64)
    keep = np.asarray(keep, dtype=bool)
    if not keep.any():
        raise ValueError("keep: no sample to interpolate from")
    ks = np.flatnonzero(keep)
    for c in range(x.shape[1]):
        x[~keep, c] = np.interp(s[~keep], s[keep], x[keep, c])
        if len(ks) >= 2:
            for end, (i0, i1) in (("lo", ks[:2]), ("hi", ks[-2:])):
                out = ~keep & ((s < s[ks[0]]) if end == "lo" else (s > s[ks[-1]]))
                slope = (x[i1, c] - x[i0, c]) / (s[i1] - s[i0])
                x[out, c] = x[i0, c] + slope * (s[out] - s[i0])
    return x


def smooth(series, options: SmoothingOptions | None = None) -> np.ndarray:
    """Smooth each column of ``series`` (n,) or (n, k) along its first axis.

    Windows shrink at the ends ('moving': trailing window over the samples so far; 'central':
    symmetric window that shrinks to fit); 'savgol' fits the end windows' polynomial (scipy's
    mode 'interp') and falls back to the largest odd window that fits a short series.
    """
    o = options or SmoothingOptions()
    x = np.asarray(series, dtype=np.float64)
    one = x.ndim == 1
    x = x[:, None] if one else x
    n = len(x)
    if o.method == "none" or o.window == 1 or n < 2:
        out = x.copy()
    elif o.method == "savgol":
        w = min(o.window, n if n % 2 else n - 1)
        out = savgol_filter(x, w, o.polyorder, axis=0, mode="interp") if w > o.polyorder else x.copy()
    else:
        c = np.vstack([np.zeros((1, x.shape[1])), np.cumsum(x, axis=0)])
        i = np.arange(n)
        if o.method == "moving":
            lo, hi = np.maximum(0, i - o.window + 1), i + 1
        else:
            h = np.minimum(np.minimum(o.window // 2, i), n - 1 - i)
            lo, hi = i - h, i + h + 1
        out = (c[hi] - c[lo]) / (hi - lo)[:, None]
    return out[:, 0] if one else out


# ---------------------------------------------------------------------------------------------
# Path and frames


def gradients(points) -> np.ndarray:
    """Eqs 4.30-4.32: numerical gradients of points along a path.

    points : (N, d) float, N >= 2. Returns (N, d): (p[k+1] - p[k-1]) / 2 inside, p[1] - p[0] and
    p[N-1] - p[N-2] at the ends.
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or len(p) < 2:
        raise ValueError(f"points: expected (N, d) with N >= 2, got shape {p.shape}")
    g = np.empty_like(p)
    g[1:-1] = (p[2:] - p[:-2]) / 2.0  # 4.30
    g[0] = p[1] - p[0]  # 4.31
    g[-1] = p[-1] - p[-2]  # 4.32
    return g


def _unit(v):
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(n > TOL.length_mm * 1e-3, n, np.nan)


def aggregated_frames(centres, g, t) -> np.ndarray:
    """Eqs 4.33-4.36: gap frames from centres (N, 3) mm, path gradients g (N, 3) and gap tangents
    t (N, 3) (any length). n = g x t (4.33), third = n x g (4.34), R = [third, n, g] (4.35),
    T = [R p; 0 1] (4.36). Returns (N, 4, 4) float64 with orthonormal rotations."""
    p, g, t = (np.asarray(a, dtype=np.float64) for a in (centres, g, t))
    if not (p.shape == g.shape == t.shape and p.ndim == 2 and p.shape[1] == 3):
        raise ValueError(f"centres, g, t: expected three (N, 3) arrays, got {p.shape}, {g.shape}, {t.shape}")
    g_hat = _unit(g)
    n_hat = _unit(np.cross(g_hat, _unit(t)))  # 4.33, normalised as t is not exactly normal to g
    third = np.cross(n_hat, g_hat)  # 4.34
    T = np.zeros((len(p), 4, 4))
    T[:, :3, 0], T[:, :3, 1], T[:, :3, 2] = third, n_hat, g_hat  # 4.35
    T[:, :3, 3], T[:, 3, 3] = p, 1.0  # 4.36
    return T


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
    centre_spline, tangent_spline : scipy CubicSpline of the gap centres and of the gap tangent t
    over s. tangent: how g was taken. notes : what the aggregation had to say (non-parallel planes).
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
    centre_spline: CubicSpline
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


def aggregate(profiles: PerceivedProfiles, options: AggregateOptions | None = None) -> AggregatedJoint:
    """The aggregated joint of ``profiles`` (seed 4.3.5.2).

    Profiles that perception flagged (``profiles.ok`` False) and Hampel outliers get poses
    interpolated along s from their neighbours; whether that bridging is acceptable is the
    planner's decision (planner.py). Needs at least 2 usable profiles; raises ValueError otherwise.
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
    for w in range(2):
        # filter each workpiece's pose about its own designed corners' midpoint, not about the
        # sensor origin 500 mm away, so that position and angle noise stay apart
        ref = profiles.design_corners[:, 2 * w:2 * w + 2].mean(axis=1)  # (P, 2)
        series = np.column_stack([_moved(raw[:, w], ref), raw[:, w, 2]])
        if o.hampel.enabled:
            floor = profiles.sigmas[:, w] if o.hampel.use_profile_sigma else None
            if o.hampel.detrend:
                flags = hampel_detrended(s, np.nan_to_num(series), o.hampel.window, o.hampel.n_sigma, floor, ok,
                                         o.hampel.sigma_window)
            else:
                flags = hampel(np.nan_to_num(series), o.hampel.window, o.hampel.n_sigma, floor, ok)
            outliers[:, w] = flags.any(axis=1)
        keep = ok & ~outliers[:, w]
        f = smooth(fill_by_interpolation(s, np.nan_to_num(series), keep), o.smoothing)
        poses[:, w] = _unmoved(f[:, :2], f[:, 2], ref)
    filled = ~ok | outliers.any(axis=1)
    corners = profiles.corners_world(poses)
    geo = profile_geometry(corners, sense_normal=normals, profile=o.fill)  # 4.1-4.14, 4.29
    raw_corners = profiles.corners_world(np.nan_to_num(raw))
    T_ind = profile_gap_poses(profile_geometry(raw_corners, sense_normal=normals, profile=o.fill), normals)
    T_ind[~ok] = np.nan
    centres, t = geo.centre, geo.t_hat
    if not np.all(np.isfinite(centres)) or not np.all(np.isfinite(t)):
        raise ValueError("profiles: degenerate recomputed gap opening (zero width) in a usable profile")
    c_spl = CubicSpline(s, centres, bc_type="not-a-knot")
    t_spl = CubicSpline(s, t, bc_type="not-a-knot")
    g = c_spl(s, 1) if o.tangent == "spline" else gradients(c_spl(s))  # 4.30-4.32
    T = aggregated_frames(c_spl(s), g, t)
    return AggregatedJoint(s.copy(), raw.copy(), poses, outliers, filled, corners, geo, T_ind, T, c_spl, t_spl,
                           o.tangent, tuple(notes))


def orientation_steps_deg(T_world_gap) -> np.ndarray:
    """(N-1,) geodesic angles (deg) between consecutive frames of (N, 4, 4) poses."""
    T = np.asarray(T_world_gap, dtype=np.float64)
    return np.array([geodesic_deg(T[i, :3, :3], T[i + 1, :3, :3]) for i in range(len(T) - 1)])
