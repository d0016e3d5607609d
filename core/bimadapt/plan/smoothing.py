"""Smoothing of a series along the joint: a weighted penalized spline whose smoothing the data choose
(ours, the default), and the seed's moving-window filters (seed 4.3.5.2, ref 82).

The penalized spline (Whittaker-Henderson graduation on the stations, Green & Silverman 1994
ch. 2-3; the discrete analogue of a smoothing spline): the smoothed values f at the n stations
minimise

    sum_i w_i (y_i - f_i)^2 + lam sum_j q_j (m! f[s_j, ..., s_j+m])^2 ,   w_i = 1 / sigma_i^2,

with f[...] the m-th divided difference (the m-th derivative's estimate, exact on non-uniform
stations), q_j its quadrature weight and m = ``order`` (3: polynomials of degree <= 2 pass
unchanged, so a curving joint keeps its curvature at the ends, where a cubic smoothing spline's
natural end conditions would flatten it). Each profile weighs by its own propagated uncertainty
(PerceivedProfiles.sigmas); ``lam`` is chosen by generalized cross-validation (Craven & Wahba 1979,
GCV(lam) = n WRSS / (n - tr H)^2) over a log grid, in the Demmler-Reinsch basis, where one
eigendecomposition gives every lam's fit, hat-matrix diagonal and GCV at once. GCV needs only the
weights' ratios: it estimates the noise's scale itself, so stated sigmas that are all too small or
too large by one factor change nothing; a shape the data carry (a real wave) is kept because
smoothing it away would cost more residual than the effective parameters it saves.

The fit's hat-matrix diagonal h_i gives each sample's studentized residual
(y_i - f_i) / (sigma_i s sqrt(1 - h_i)), which is also its leave-one-out prediction error over the
prediction's standard deviation (the smoother's Bayesian reading, Wahba 1983): the outlier rule of
plan/outliers.py tests it.

Long series are smoothed in overlapping blocks (``BLOCK`` samples, each with its own lam: the
roughness and the noise are local properties), blended linearly across the overlaps.

Example::

    >>> import numpy as np
    >>> from bimadapt.plan.smoothing import penalized_spline
    >>> s = np.arange(51) * 2.0
    >>> y = 0.3 * np.sin(2 * np.pi * s / 23.0)
    >>> fit = penalized_spline(s, y + np.random.default_rng(0).normal(0, 0.02, 51), np.full(51, 0.02))
    >>> bool(np.abs(fit.values - y).mean() < 0.02)
    True
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from math import factorial

import numpy as np

from ..tolerance import TOL

SMOOTHERS = ("spline", "savgol", "central", "moving", "none")
LAM_GRID = 10.0 ** np.arange(-6.0, 12.01, 0.1)
"""The GCV search grid of lam, in units of the median station step (dimensionless)."""
BLOCK, OVERLAP = 240, 48
"""Series longer than BLOCK samples are smoothed in blocks of BLOCK overlapping by OVERLAP."""


@dataclass(frozen=True)
class SmoothingOptions:
    """Smoothing of each workpiece's pose series along the joint.

    method: 'spline' (default, ours): the weighted penalized spline, lam by GCV (module docstring);
        'savgol' (Savitzky-Golay, ref 82: the seed's choice, quadratic, seed 4.3.5.2); 'central'
        (central moving average, no phase shift); 'moving' (trailing moving average, causal: usable
        in real time but lags by (window - 1) / 2 samples); or 'none'.
    window: samples per window of the moving filters (odd for 'savgol' and 'central'); default 9
        (16 mm at the seed's 2 mm step: our choice for the specimens' 50 mm wave).
    polyorder: Savitzky-Golay polynomial degree; 2 (quadratic) is the seed's.
    order: the spline's penalty order m (derivative penalised); 3 (default) or 2 (a cubic smoothing
        spline's roughness).
    lam: the spline's smoothing parameter (dimensionless, stations in median steps); None (default)
        = chosen by GCV.
    absolute: the spline never follows the data closer than this share of the profiles' own
        stated noise (their fits' sigmas, without the sensor pose's, which is partly a bias common
        to all profiles): lam is raised above GCV's choice to that discrepancy bound
        (``penalized_spline``); default 1.0 (the stated noise itself); 0 = GCV alone. On the ideal
        specimens GCV alone reads the edge quantization as shape (README, Benchmark:
        plan_width_mean_mm). Where the stated sigmas are too large (the door casing's lateral ones,
        ~2-3x), the bound oversmooths: on the field family's development seeds (ideal, 30 joints)
        0.5 leaves 3 joints worse than their profiles where 1.0 leaves 7 (position 0.0616 against
        0.0624 mm, width 0.1111 against 0.1107 mm).
    mean_difference: the spline smooths the two workpieces' mean pose and their difference (B - A)
        instead of each workpiece's (default True). A sensor pose error moves both workpieces of a
        profile together: it is in the mean, not in the difference (the opening), so each gets
        its own lam from its own noise; smoothing A and B apart with different lams leaves a share
        of that common noise in the width (field family, development seeds, realistic: pooled
        width error 0.0537 -> 0.0484 mm, the worst joint 0.027 mm worse than its profiles ->
        0.0014). A profile with either pose flagged is left out of both. ``absolute`` then bounds
        the difference (the opening: its error is the edges' quantization, which GCV alone takes
        for shape: on the ideal specimens the aggregated width error is 0.008-0.041 mm with it, up to
        0.097 without) and
        ``absolute_mean`` the mean, default 0.5: the mean carries the joint's real wander and dip,
        which a bound at a stated noise that is too large smooths away (with 1.0 the door
        casings' aggregated centres were up to 0.003 mm worse than their profiles on the field
        family's development seeds); GCV alone (0) let the noise of the left-right specimen's
        last profiles at 5 mm steps (realistic, seed 4) turn the gap frames past the orientation
        speed limit.
    """

    method: str = "spline"
    window: int = 9
    polyorder: int = 2
    order: int = 3
    lam: float | None = None
    absolute: float = 1.0
    mean_difference: bool = True
    absolute_mean: float = 0.5

    def __post_init__(self):
        if self.method not in SMOOTHERS:
            raise ValueError(f"smoothing.method: expected one of {', '.join(SMOOTHERS)}, got {self.method!r}")
        if self.window < 1:
            raise ValueError(f"smoothing.window: expected >= 1, got {self.window}")
        if self.method in ("savgol", "central") and self.window % 2 == 0:
            raise ValueError(f"smoothing.window: '{self.method}' needs an odd window, got {self.window}")
        if self.polyorder < 0:
            raise ValueError(f"smoothing.polyorder: expected >= 0, got {self.polyorder}")
        if self.order not in (1, 2, 3, 4):
            raise ValueError(f"smoothing.order: expected 1..4, got {self.order}")
        if not 0.0 <= self.absolute <= 1.0:
            raise ValueError(f"smoothing.absolute: expected 0..1, got {self.absolute}")
        if not 0.0 <= self.absolute_mean <= 1.0:
            raise ValueError(f"smoothing.absolute_mean: expected 0..1, got {self.absolute_mean}")
        if self.lam is not None and not self.lam >= 0:
            raise ValueError(f"smoothing.lam: expected >= 0 or None, got {self.lam}")


# ---------------------------------------------------------------------------------------------
# The penalized spline


@dataclass(frozen=True, eq=False)
class SplineFit:
    """A penalized-spline fit of one series at n stations.

    values : (n,) smoothed values at every station (the excluded ones interpolated by the fit).
    leverage : (n,) hat-matrix diagonal h_i of the used samples (NaN for the excluded).
    used : (n,) bool, the samples that took part. lam : chosen smoothing parameter (per block, the
    median). scale : GCV's noise scale s (sigma_i s is sample i's noise; 1 when the stated sigmas
    are right). edf : effective degrees of freedom, tr H.
    loo_error, loo_sd : (n,) with ``test_sigma`` given to penalized_spline (else None): each used
    sample's leave-one-out prediction error y_i - f_(-i)(s_i) = (y_i - f_i) / (1 - h_i) and its
    standard deviation under those sigmas, sqrt(sigma_i^2 + sum_(j != i) (H_ij / (1 - h_i))^2
    sigma_j^2) (the prediction from the neighbours, H_ij / (1 - h_i) its weights, carries their
    noise); for the others y_i - f(s_i) and sqrt(sigma_i^2 + var f(s_i)) (the neighbours' var f
    interpolated). Unlike r_i / (sigma_i sqrt(1 - h_i)), this stays a prediction error where the
    smoother nearly interpolates (h_i -> 1).
    """

    values: np.ndarray
    leverage: np.ndarray
    used: np.ndarray
    lam: float
    scale: float
    edf: float
    loo_error: np.ndarray | None = None
    loo_sd: np.ndarray | None = None

    def studentized(self, y, sigma) -> np.ndarray:
        """(n,) (y - f) / (sigma sqrt(1 - h)) for the used samples, (y - f) / (sigma sqrt(1 + h~)) for
        the others (a prediction: h~ the neighbours' leverage, interpolated); in units of sigma."""
        y, sg = np.asarray(y, dtype=np.float64), np.asarray(sigma, dtype=np.float64)
        r = y - self.values
        h = self.leverage.copy()
        u = self.used
        if (~u).any() and u.sum() >= 2:
            idx = np.arange(len(h))
            h[~u] = -np.interp(idx[~u], idx[u], h[u])  # 1 + h~ for a prediction
        return r / (sg * np.sqrt(np.clip(1.0 - h, 1e-12, None)))


def divided_difference_operator(stations, order: int) -> np.ndarray:
    """(n - m, n) the scaled m-th divided differences m! f[s_j..s_j+m] (the m-th derivative) of values
    at ``stations`` (n,) increasing, each row times sqrt of its quadrature weight (s_j+m - s_j) / m."""
    s = np.asarray(stations, dtype=np.float64)
    n = len(s)
    D = np.eye(n)
    for k in range(1, order + 1):
        D = (D[1:] - D[:-1]) / (s[k:] - s[:-k])[:, None]
    q = (s[order:] - s[:-order]) / order
    return factorial(order) * D * np.sqrt(q)[:, None]


def _gcv_fit(s, y, w, order, lam, absolute=0.0, tsig=None):
    """The penalized spline of y (m,) at stations s (m,) (median step 1) with weights w (m,) > 0;
    ``absolute`` > 0: the residuals' scale is at least that share of the weights' noise (the
    discrepancy bound). tsig : (m,) sigmas of the leave-one-out predictions (SplineFit.loo_sd).
    Returns (f, h, lam, scale, edf, loo) with loo None or (error, var, var f) each (m,)."""
    m = len(s)
    sw = np.sqrt(w)
    D = divided_difference_operator(s, order)
    B = (D / sw[None, :]).T @ (D / sw[None, :])  # W^-1/2 D^T D W^-1/2
    mu, U = np.linalg.eigh(B)
    mu = np.clip(mu, 0.0, None)
    mu[:order] = 0.0  # the null space: polynomials of degree < order
    z = U.T @ (sw * y)
    if lam is None:
        L = LAM_GRID[:, None] * mu[None, :]  # (g, m)
        keep = 1.0 / (1.0 + L)
        wrss = np.sum((L * keep * z[None, :]) ** 2, axis=1)
        edf = keep.sum(axis=1)
        gcv = m * wrss / np.maximum(m - edf, 1e-9) ** 2
        best = gcv.min()
        tie = gcv <= best * (1.0 + 1e-9) + 1e-300
        j = int(np.flatnonzero(tie)[-1])  # ties (exact data): the smoothest
        if absolute:  # GCV read correlated error as shape: smooth until the residuals reach the stated noise
            enough = np.flatnonzero(wrss >= absolute**2 * np.maximum(m - edf, 0.0))
            enough = enough[enough >= j]
            j = int(enough[0]) if len(enough) else j
        lam = float(LAM_GRID[j])
    keep = 1.0 / (1.0 + lam * mu)
    f = (U @ (keep * z)) / sw
    h = np.einsum("ij,j->i", U**2, keep)
    edf = float(keep.sum())
    wrss = float(np.sum(w * (y - f) ** 2))
    scale = float(np.sqrt(wrss / max(m - edf, 1e-9))) if m > edf + 1e-6 else 0.0
    loo = None
    if tsig is not None:
        # G = I - H = W^-1/2 U diag(lam mu / (1 + lam mu)) U^T W^1/2, formed directly: it stays exact
        # where H nearly interpolates (1 - h_i and the off-diagonal H_ij = -G_ij are then tiny)
        G = ((U * (lam * mu * keep)) @ U.T) * (sw[None, :] / sw[:, None])
        gd = np.clip(np.diagonal(G).copy(), 1e-300, None)
        v = tsig**2
        off = (G**2) @ v - gd**2 * v  # sum_(j != i) G_ij^2 sigma_j^2
        err = (G @ y) / gd
        var = v + off / gd**2
        var_f = (1.0 - gd) ** 2 * v + off  # var f_i = sum_j H_ij^2 sigma_j^2
        loo = (err, var, var_f)
    return f, h, lam, scale, edf, loo


def penalized_spline(stations, y, sigma=None, use=None, order: int = 3, lam: float | None = None,
                     absolute: float = 0.0, test_sigma=None) -> SplineFit:
    """The weighted penalized spline of one series, lam by GCV (module docstring).

    stations : (n,) mm, increasing; y : (n,) values; sigma : (n,) 1-sigma of each value (its weight is
    1 / sigma^2; None or all 0 = equal weights; a 0 among others is floored at 1e-3 of their median);
    use : (n,) bool, the samples that take part (default all; the others get the fit's value).
    order : penalty order m; lam : None = GCV. absolute > 0: the sigmas are the samples' own noise
    (not only its ratios): lam is raised above GCV's choice where that fits the data closer than
    ``absolute`` times what they state (a discrepancy bound, after Morozov 1966): GCV takes an error
    that is correlated along the joint (a profiler's edge quantization as the joint drifts across
    its laser points) for shape. test_sigma : (n,) the sigmas under which SplineFit.loo_error /
    loo_sd (the leave-one-out predictions) are stated (plan/outliers.py); None: not computed.
    Returns a SplineFit.
    """
    s = np.asarray(stations, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    n = len(s)
    if y.shape != (n,):
        raise ValueError(f"y: expected ({n},), got shape {y.shape}")
    use = np.ones(n, bool) if use is None else np.asarray(use, dtype=bool).copy()
    use &= np.isfinite(y)
    sg = _sigmas(sigma, n)
    stated = sigma is not None and bool(np.any(np.asarray(sigma, dtype=np.float64) > 0))
    w = 1.0 / sg**2
    idx = np.flatnonzero(use)
    h_all = np.full(n, np.nan)
    tsg = None if test_sigma is None else _sigmas(test_sigma, n)
    if len(idx) <= order + 1:  # too few to tell noise from shape: the data as they are
        values = y.copy()
        if 0 < len(idx) < n:
            values[~use] = _interp_cubic(s[idx], y[idx], s[~use]) if len(idx) >= 2 else y[idx[0]]
        h_all[idx] = 1.0
        loo = (None, None) if tsg is None else (np.zeros(n), np.full(n, np.inf))  # nothing to predict from
        return SplineFit(values, h_all, use, 0.0, 0.0, float(len(idx)), *loo)
    step = max(float(np.median(np.diff(s[idx]))), TOL.length_mm)
    u = s / step
    fv = np.zeros(len(idx))
    hv = np.zeros(len(idx))
    wsum = np.zeros(len(idx))
    lv = np.zeros((3, len(idx)))  # leave-one-out error, its variance, var f
    lams, scales, edf = [], [], 0.0
    for a, b in _blocks(len(idx)):
        k = idx[a:b]
        f, h, lm, sc, e, loo = _gcv_fit(u[k], y[k], w[k], order, lam, absolute if stated else 0.0,
                                        None if tsg is None else tsg[k])
        t = _blend(b - a, a > 0, b < len(idx))
        fv[a:b] += t * f
        hv[a:b] += t * h
        if loo is not None:
            lv[:, a:b] += t * np.asarray(loo)
        wsum[a:b] += t
        lams.append(lm)
        scales.append(sc)
        edf += e * (b - a) / len(idx)
    fv /= wsum
    hv /= wsum
    lv /= wsum
    values = np.empty(n)
    values[idx] = fv
    h_all[idx] = hv
    if len(idx) < n:
        values[~use] = _interp_cubic(s[idx], fv, s[~use])
    loo_error = loo_sd = None
    if tsg is not None:
        loo_error, loo_var = np.empty(n), np.empty(n)
        loo_error[idx], loo_var[idx] = lv[0], lv[1]
        if len(idx) < n:  # a prediction: the fit's value there, with its neighbours' var f
            loo_error[~use] = y[~use] - values[~use]
            loo_var[~use] = tsg[~use] ** 2 + np.interp(s[~use], s[idx], lv[2])
        loo_sd = np.sqrt(loo_var)
    return SplineFit(values, h_all, use, float(np.median(lams)), float(np.median(scales)), float(edf),
                     loo_error, loo_sd)


def _sigmas(sigma, n):
    if sigma is None:
        return np.ones(n)
    sg = np.broadcast_to(np.asarray(sigma, dtype=np.float64), (n,)).copy()
    sg[~np.isfinite(sg)] = 0.0
    pos = sg[sg > 0]
    if not len(pos):
        return np.ones(n)
    return np.maximum(sg, 1e-3 * float(np.median(pos)))


def _blocks(m):
    if m <= BLOCK:
        return [(0, m)]
    out, a = [], 0
    while True:
        b = min(a + BLOCK, m)
        out.append((max(0, b - BLOCK), b))
        if b == m:
            return out
        a = b - OVERLAP


def _blend(m, ramp_in, ramp_out):
    """(m,) blending weights of a block: linear ramps over the overlaps where a neighbour exists."""
    t = np.ones(m)
    r = (np.arange(OVERLAP) + 0.5) / OVERLAP
    if ramp_in and m > OVERLAP:
        t[:OVERLAP] = r
    if ramp_out and m > OVERLAP:
        t[-OVERLAP:] = np.minimum(t[-OVERLAP:], r[::-1])
    return t


def _interp_cubic(s, f, at):
    """Values at ``at`` of the not-a-knot cubic through (s, f), linear beyond its ends (and with
    fewer than 4 points)."""
    from scipy.interpolate import CubicSpline

    inside = (at >= s[0]) & (at <= s[-1])
    out = np.empty(len(at))
    if len(s) >= 4:
        out[inside] = CubicSpline(s, f, bc_type="not-a-knot")(at[inside])
    else:
        out[inside] = np.interp(at[inside], s, f)
    for side, (i0, i1) in (("lo", (0, 1)), ("hi", (-2, -1))):
        m = ~inside & ((at < s[0]) if side == "lo" else (at > s[-1]))
        if m.any():
            slope = (f[i1] - f[i0]) / (s[i1] - s[i0]) if len(s) >= 2 else 0.0
            out[m] = f[i0 if side == "lo" else i1] + slope * (at[m] - s[i0 if side == "lo" else i1])
    return out


# ---------------------------------------------------------------------------------------------
# The seed's moving-window filters


def smooth(series, options: SmoothingOptions | None = None, stations=None, sigma=None) -> np.ndarray:
    """Smooth each column of ``series`` (n,) or (n, k) along its first axis.

    'spline': the penalized spline of each column at ``stations`` (n,) mm (default 0..n-1) with
    weights from ``sigma`` (n,) or (n, k) (default equal). Windows shrink at the ends ('moving':
    trailing window over the samples so far; 'central': symmetric window that shrinks to fit);
    'savgol' fits the end windows' polynomial (scipy's mode 'interp') and falls back to the largest
    odd window that fits a short series.
    """
    o = options or SmoothingOptions()
    x = np.asarray(series, dtype=np.float64)
    one = x.ndim == 1
    x = x[:, None] if one else x
    n = len(x)
    if o.method == "none" or (o.method != "spline" and o.window == 1) or n < 2:
        out = x.copy()
    elif o.method == "spline":
        s = np.arange(n, dtype=np.float64) if stations is None else np.asarray(stations, dtype=np.float64)
        sg = None if sigma is None else np.broadcast_to(np.asarray(sigma, dtype=np.float64).reshape(n, -1), x.shape)
        out = np.column_stack([penalized_spline(s, x[:, c], None if sg is None else sg[:, c], order=o.order,
                                                lam=o.lam, absolute=o.absolute).values for c in range(x.shape[1])])
    elif o.method == "savgol":
        w = min(o.window, n if n % 2 else n - 1)
        out = _savgol_matrix(n, w, o.polyorder) @ x if w > o.polyorder else x.copy()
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


@lru_cache(maxsize=128)
def _savgol_matrix(n: int, window: int, polyorder: int) -> np.ndarray:
    """(n, n) the linear operator of scipy's savgol_filter (mode 'interp') on n samples."""
    from scipy.signal import savgol_filter  # the savgol route only: scipy.signal costs 0.7 s to import

    S = savgol_filter(np.eye(n), window, polyorder, axis=0, mode="interp")
    S.flags.writeable = False
    return S
