"""Outliers among the profiles of one joint: which profiles' workpiece poses do not belong.

Two rules, one question: is a profile's pose consistent with its neighbours?

- ``consistency_outliers`` (ours, the default): a sample is an outlier when it is inconsistent with
  its neighbours GIVEN THE STATED UNCERTAINTIES: its leave-one-out prediction error from the
  weighted penalized spline of plan/smoothing.py, y_i - f_(-i)(s_i), over that prediction's
  standard deviation (its own sigma_i and the neighbours' carried through the smoother,
  SplineFit.loo_sd) exceeds ``n_sigma`` s. The prediction from the neighbours carries the
  shape's own unpredictability, because GCV chose the smoothing from the data; so a sharp but
  real wave, which the neighbours follow, is no outlier, and a gross profile, which none of them
  follows, is. sigma_i is the profile's propagated uncertainty, s = max(1, the inliers' robust
  scale): the stated uncertainties are trusted unless the data show more scatter than they state
  (then the test widens by that factor, never narrows). The fit is made robust first
  (iteratively reweighted with Tukey's bisquare, starting from a running median of 5, as Garcia
  2010 does for smoothing splines), so that two adjacent gross profiles do not mask each other.
  At the joint's ends, where a fit can always bend to its last samples, a flagged sample is kept
  when the one-sided prediction from the inner side explains it, with an allowance that grows
  with the extrapolation distance and the joint's curvature (``_end_runs_predicted``).
- ``hampel`` / ``hampel_detrended``: the Hampel identifier of the seed (ref 81, seed 4.3.5.2:
  window 7, 3 sigma), the seed's route with the Savitzky-Golay smoothing; it measures each sample
  against its window's median (or a robust local line), so a wave whose curvature the window does
  not follow is read as outliers.

Example::

    >>> import numpy as np
    >>> from bimadapt.plan.outliers import consistency_outliers
    >>> s = np.arange(51) * 2.0
    >>> y = 0.3 * np.sin(2 * np.pi * s / 23.0) + np.random.default_rng(1).normal(0, 0.01, 51)
    >>> y[20] += 0.5
    >>> flags, _ = consistency_outliers(s, y[:, None], np.full((51, 1), 0.01))
    >>> np.flatnonzero(flags[:, 0]).tolist()
    [20]
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .smoothing import SplineFit, _sigmas, penalized_spline

MAD_TO_SIGMA = 1.4826
"""Scale of the median absolute deviation to a normal sigma."""
OUTLIER_RULES = ("consistency", "hampel", "none")
BISQUARE_C = 4.685
"""Tukey's bisquare constant (95 % efficiency at the normal)."""


@dataclass(frozen=True)
class OutlierOptions:
    """Which rule flags a profile's workpiece pose as an outlier.

    method: 'consistency' (default, ours: inconsistent with the neighbours given the stated
        uncertainties, see the module docstring), 'hampel' (the seed's Hampel identifier, with
        AggregateOptions.hampel), or 'none'.
    n_sigma: the consistency rule's threshold on the standardized leave-one-out error; default 4 (our choice:
        with 6 pose values per profile and 51 profiles, about 0.02 false flags per joint of normal
        noise).
    robust_iterations: bisquare reweightings before the test (default 3).
    position_tolerance_mm, angle_tolerance_deg: the joint's construction tolerances (half widths;
        the planner takes them from the joint, model.scene.ConstructionTolerances; default the
        samples' 3 mm and 2 deg). They give the end profiles' one-sided prediction its curvature
        allowance where the data show less (``curvature_allowance``).
    """

    method: str = "consistency"
    n_sigma: float = 4.0
    robust_iterations: int = 3
    position_tolerance_mm: float = 3.0
    angle_tolerance_deg: float = 2.0

    def __post_init__(self):
        if self.method not in OUTLIER_RULES:
            raise ValueError(f"outliers.method: expected one of {', '.join(OUTLIER_RULES)}, got {self.method!r}")
        if not self.n_sigma > 0:
            raise ValueError(f"outliers.n_sigma: expected > 0, got {self.n_sigma}")
        if self.robust_iterations < 0:
            raise ValueError(f"outliers.robust_iterations: expected >= 0, got {self.robust_iterations}")
        if not self.position_tolerance_mm > 0:
            raise ValueError(f"outliers.position_tolerance_mm: expected > 0, got {self.position_tolerance_mm}")
        if not 0 < self.angle_tolerance_deg < 90:
            raise ValueError(f"outliers.angle_tolerance_deg: expected 0..90, got {self.angle_tolerance_deg}")

    def curvatures(self) -> np.ndarray:
        """(6,) the curvature allowance of each pose series (x, z, theta of A, then of B), series
        units per mm^2 (``curvature_allowance``)."""
        pos, ang = curvature_allowance(self.position_tolerance_mm, self.angle_tolerance_deg)
        return np.array([pos, pos, ang] * 2)


def curvature_allowance(position_mm: float, angle_deg: float) -> tuple[float, float]:
    """The curvature a joint within its construction tolerances may show between profiles: that of
    the sine which just reaches both bounds (amplitude P = ``position_mm``, slope tan A, so radius
    r = P / tan A along the joint): tan(A)^2 / P (1/mm) for a position series and A / r^2
    (deg / mm^2) for an angle. The tolerances bound where the joint is and which way it runs, not
    how sharply it bends; this is the floor of the allowance, the curvature the data show near the
    joint's end is taken where it is larger (``_end_runs_predicted``)."""
    ta = np.tan(np.radians(angle_deg))
    return float(ta * ta / position_mm), float(angle_deg * (ta / position_mm) ** 2)


@dataclass(frozen=True)
class HampelOptions:
    """Hampel identifier (ref 81).

    window: samples in the central moving window (odd; 7 = 3 either side, the seed's).
    n_sigma: threshold in robust standard deviations (1.4826 MAD); 3 is the seed's.
    use_profile_sigma: the robust sigma is floored at each profile's own perception sigma (its fits'
        and its sensor pose's, PerceivedProfiles.sigmas and sensor_sigmas), so that a nearly
        noise-free series (MAD ~ 0) does not flag its rounding noise, and a series whose noise is
        locally predictable does not flag its steps: a profiler's edge jumps by a point spacing
        when the joint drifts across its laser points, and the robot's repeatability shifts whole
        profiles (seen on the realistic specimens: 18 of 100 workpiece poses flagged on 'straight'
        without the sensor pose's share, none of them a gross error). The angle's floor is at least
        the angle that moves the designed corners by their position sigma (a 0.03 deg step is
        no outlier for a workpiece whose corners lie 7.5 mm from its reference point).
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


def _runs_the_fit_follows(s, y, sd, fsd, valid, cand, n_sigma, scale, floor, order, lam, min_run=3):
    """``cand`` without its runs of >= ``min_run`` consecutive candidates that are all consistent
    with the fit they take part in (the other candidates left out): a stretch of the joint that the
    robust start left out, such as a strongly curved part of a coarsely sampled wave. A run at an
    end of the joint is not judged here: a fit can always bend to its last samples
    (``_end_runs_predicted`` judges those)."""
    out = cand.copy()
    idx = np.flatnonzero(cand)
    if not len(idx):
        return out
    runs = np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1)
    vi = np.flatnonzero(valid)
    for run in runs:
        if run[0] == vi[0] or run[-1] == vi[-1]:  # at an end: the one-sided prediction decides (_end_runs_predicted)
            continue
        if len(run) < min_run:
            continue
        use = valid & ~cand
        use[run] = True
        u, e = _loo(penalized_spline(s, y, fsd, use, order, lam, test_sigma=sd))
        if np.all((np.abs(u[run]) <= n_sigma * scale) | (np.abs(e[run]) <= n_sigma * floor)):
            out[run] = False
    return out


def _end_runs_predicted(s, y, sd, fit, valid, cand, n_sigma, scale, floor, curvature, k=4):
    """``cand`` (n,) bool where the candidates at an end of the joint are kept only if inconsistent
    with the one-sided prediction from the inner side.

    Each candidate of an end run, from the innermost out, is predicted by the weighted line through
    the ``k`` nearest accepted samples on the inner side, pred_i = sum_j a_j y_j (a_j: the line's
    weights at s_i). Its allowance is the noise's, n_sigma scale sqrt(sd_i^2 + var(pred_i)), plus
    the bound on a line's miss of a curve whose second derivative stays within kappa,
    kappa sum_j |a_j| (s_j - s_i)^2 / 2 (Taylor's remainder at each s_j), which grows with the
    extrapolation distance. kappa is the larger of the joint's allowance ``curvature`` (series
    units / mm^2, from the construction tolerances) and the largest curvature ``fit`` (the test's
    fit without the candidates, (n,) values) shows over those k samples: on a coarsely sampled wave
    the end is as curved as the data next to it say, on a smooth joint a gross end profile is far
    outside both. A kept candidate joins the inner side for the next one out."""
    out = cand.copy()
    vi = np.flatnonzero(valid)
    if not len(vi) or not cand.any():
        return out
    for end in (0, 1):
        run = []
        for i in (vi if end == 0 else vi[::-1]):
            if not cand[i]:
                break
            run.append(i)
        for i in run[::-1]:  # innermost first
            acc = np.flatnonzero(valid & ~out)
            side = acc[acc > i][:k] if end == 0 else acc[acc < i][-k:]
            if len(side) < 3:
                continue  # too few to predict from: the candidate stays
            X = np.column_stack([np.ones(len(side)), s[side] - s[i]])
            Wt = 1.0 / sd[side] ** 2
            A = np.linalg.inv(X.T @ (X * Wt[:, None]))
            a = (A @ (X * Wt[:, None]).T)[0]  # (k,) the prediction's weights on y[side]
            ss, fs = s[side], y[side]
            d2 = 2.0 * np.abs(np.diff(np.diff(fs) / np.diff(ss)) / (ss[2:] - ss[:-2]))  # f'' between them
            kappa = max(float(curvature), float(d2.max()))
            model = 0.5 * kappa * float(np.sum(np.abs(a) * (ss - s[i]) ** 2))
            miss = abs(y[i] - float(a @ y[side]))
            if miss <= n_sigma * max(scale * np.sqrt(sd[i] ** 2 + A[0, 0]), floor) + model:
                out[i] = False
    return out


def _one_sided_rescue(s, y, sd, others, cand, n_sigma, scale, floor, k=4):
    """``cand`` (n,) bool without the candidates that one side's trend explains: the weighted line
    through the ``k`` nearest other samples on the left (right) of a candidate, extrapolated to it,
    misses it by at most n_sigma times its standard deviation (the sample's and the line's, times
    the test's ``scale``; at least n_sigma ``floor``)."""
    out = cand.copy()
    idx = np.flatnonzero(others)
    for i in np.flatnonzero(cand):
        for side in (idx[idx < i][-k:], idx[idx > i][:k]):
            if len(side) < 3:
                continue
            X = np.column_stack([np.ones(len(side)), s[side] - s[i]])
            Wt = 1.0 / sd[side] ** 2
            A = np.linalg.inv(X.T @ (X * Wt[:, None]))
            pred = (A @ (X.T @ (Wt * y[side])))[0]
            if abs(y[i] - pred) <= n_sigma * max(scale * np.sqrt(sd[i] ** 2 + A[0, 0]), floor):
                out[i] = False
                break
    return out


def _loo(fit):
    """(standardized leave-one-out errors, the errors) (n,) each of a fit made with test_sigma."""
    return fit.loo_error / fit.loo_sd, fit.loo_error


def _running_median(y, use, k=5):
    """(n,) the median of the k used samples around each used one (windows shrink at the ends)."""
    idx = np.flatnonzero(use)
    out = np.full(len(y), np.nan)
    yv = y[idx]
    m, h = len(yv), k // 2
    med = np.empty(m)
    if m >= k:
        med[h:m - h] = np.median(np.lib.stride_tricks.sliding_window_view(yv, k), axis=1)
        ends = list(range(h)) + list(range(m - h, m))
    else:
        ends = range(m)
    for j in ends:
        med[j] = np.median(yv[max(0, j - h):j + h + 1])
    out[idx] = med
    return out


def _bisquare(u):
    a = np.clip(1.0 - u**2, 0.0, None)
    return a * a


def consistency_outliers(stations, series, sigma=None, valid=None, n_sigma: float = 4.0, order: int = 3,
                         robust_iterations: int = 3, lam: float | None = None,
                         floor: float = 1e-4, fit_sigma=None, absolute: float = 0.0,
                         curvature=0.0) -> tuple[np.ndarray, list[SplineFit]]:
    """The consistency rule on each column of ``series`` (module docstring).

    stations : (n,) mm, increasing; series : (n, k); sigma : (n, k) stated 1-sigma of each value (a
    column of zeros = unknown: the scale comes from the data alone); valid : (n,) bool, the samples
    that take part (default all finite). order, lam : the spline's (plan/smoothing.py). floor : the
    least residual (series units) that can be an outlier: rounding on exact data is none.
    fit_sigma : (n, k) the sigmas the spline weighs by (default ``sigma``), with ``absolute`` as in
    penalized_spline; the test always measures against ``sigma``. curvature : scalar or (k,) the
    curvature allowance of each column at the joint's ends (series units / mm^2,
    ``curvature_allowance``; 0: only what the data show).
    Returns flags (n, k) bool (False where not valid) and, per column, the SplineFit without the
    flagged samples (its values are the smoothed series, outliers replaced by the fit).
    """
    s = np.asarray(stations, dtype=np.float64)
    x = np.asarray(series, dtype=np.float64)
    if x.ndim != 2 or len(x) != len(s):
        raise ValueError(f"series: expected ({len(s)}, k), got shape {x.shape}")
    n, k = x.shape
    sg = np.zeros((n, k)) if sigma is None else np.broadcast_to(np.asarray(sigma, dtype=np.float64), (n, k))
    valid = np.all(np.isfinite(x), axis=1) if valid is None else np.asarray(valid, dtype=bool) & np.all(np.isfinite(x), axis=1)
    fs = sg if fit_sigma is None else np.broadcast_to(np.asarray(fit_sigma, dtype=np.float64), (n, k))
    kappa = np.broadcast_to(np.asarray(curvature, dtype=np.float64), (k,))
    flags = np.zeros((n, k), bool)
    fits = []
    for c in range(k):
        fsd = fs[:, c] if np.any(fs[valid, c] > 0) else None
        y = np.where(valid, x[:, c], 0.0)
        stated = bool(np.any(sg[valid, c] > 0))
        sc_col = np.where(sg[:, c] > 0, sg[:, c], 0.0)

        sd = _sigmas(sc_col if stated else None, n)
        if valid.sum() <= order + 2:  # too few to judge
            fits.append(penalized_spline(s, y, fsd, valid, order, lam, absolute))
            continue
        # robust start: residuals against a running median, bisquare weights, then reweighted fits
        # the smaller of the residuals from a running median and from the plain fit: a gross sample is
        # far from both, a strongly curved joint sampled coarsely is far from its running median only
        plain, _ = _loo(penalized_spline(s, y, fsd, valid, order, lam, test_sigma=sd))
        r0 = np.minimum(np.abs(y - _running_median(y, valid)) / sd, np.abs(plain))
        r0[~valid] = 0.0
        mad = MAD_TO_SIGMA * np.median(np.abs(r0[valid]))
        rw = _bisquare(r0 / (BISQUARE_C * mad)) if mad > 0 else np.ones(n)
        suspect = bool(np.any(valid & (rw <= 1e-6)))  # nothing far from its running median: no reweighting
        for _ in range(robust_iterations if suspect else 0):
            use = valid & (rw > 1e-6)
            fit = penalized_spline(s, y, sd / np.sqrt(np.where(use, rw, 1.0)), use, order, lam, test_sigma=sd)
            u, _ = _loo(fit)  # robust: GCV alone
            sc = MAD_TO_SIGMA * np.median(np.abs(u[use]))
            if not sc > 0:
                break
            rw = np.where(valid, _bisquare(u / (BISQUARE_C * sc)), 0.0)
        # the test against the stated uncertainties, on fits without the flagged samples
        out = valid & (rw <= 1e-6) if robust_iterations else np.zeros(n, bool)
        for _ in range(3):
            fit = penalized_spline(s, y, fsd, valid & ~out, order, lam, test_sigma=sd)  # GCV alone: the data's own shape
            u, e = _loo(fit)
            inl = valid & ~out
            scale = MAD_TO_SIGMA * np.median(np.abs(u[inl])) if inl.any() else 1.0
            scale = max(1.0, scale) if stated else max(scale, 1e-12)
            new = valid & (np.abs(u) > n_sigma * scale) & (np.abs(e) > n_sigma * floor)
            if np.array_equal(new, out):
                break
            out = new
        if out.any():  # a run of 3 or more that the fit follows once it takes part is shape
            out = _runs_the_fit_follows(s, y, sd, fsd, valid, out, n_sigma, scale, floor, order, lam)
        if out.any():  # at an end: the one-sided prediction with the curvature the joint may have
            out = _end_runs_predicted(s, y, sd, fit.values, valid, out, n_sigma, scale, floor, kappa[c])
        if out.any():  # a real bend: the flagged sample lies on one side's trend; a gross one on neither
            out = _one_sided_rescue(s, y, sd, valid & ~out, out, n_sigma, scale, floor)
        flags[:, c] = out
        fits.append(penalized_spline(s, y, fsd, valid & ~out, order, lam, absolute) if absolute or not
                    np.array_equal(fit.used, valid & ~out) else fit)
    return flags, fits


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
