"""Clustering and Iterative Closest Point, CICP (seed 3.5.4.1), for comparison.

1. A point-sampled model: each polyline resampled at a spacing of at most ``model_spacing_mm`` (the
   seed: at most twice the tolerance, 1 mm for +-0.5 mm).
2. Clustering: range-differential thresholding in scan (bearing) order, splitting where consecutive
   ranges differ by more than ``range_sigmas`` sigma (3 sigma), or agglomerative hierarchical
   clustering (single linkage, ``n_clusters``); clusters with fewer than 5 % of the points dropped.
3. ICP (point-to-point, 2D) of the model against clusters from the believed pose. One component: each
   cluster alone, the fit of smallest RMS error wins. A joint of k components: every k-combination of
   clusters (eq 3.3, C(n, k) = n! / (k! (n - k)!)) against the combined model, the best combined fit,
   then each component's model against its own cluster from the combined pose.

Like ICP in general it can be trapped in local minima; the seed reports gross errors on the
arbitrary object. Poses map the MODEL onto the DATA.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
from scipy.cluster.hierarchy import fcluster, linkage
from scipy.spatial import cKDTree

from .options import CicpOptions
from .types import IDENTITY, FitResult, Pose2D, check_model, check_points, no_fit


def sample_polylines(lines, spacing_mm: float) -> np.ndarray:
    """(m, 2) points along the polylines (list of (k, 2) mm), consecutive points at most spacing_mm apart."""
    if not spacing_mm > 0:
        raise ValueError("spacing_mm: must be > 0")
    out = []
    for pl in lines:
        pl = np.asarray(pl, dtype=np.float64)
        for a, b in zip(pl[:-1], pl[1:]):
            n = max(1, int(math.ceil(np.hypot(*(b - a)) / spacing_mm)))
            u = np.arange(n) / n
            out.append(a + u[:, None] * (b - a))
        out.append(pl[-1:])
    return np.vstack(out)


def cluster_range_differential(points, threshold_mm: float) -> np.ndarray:
    """Labels (n,) int: a new cluster wherever consecutive ranges (in bearing order) differ by more
    than threshold_mm. points : (n, 2) mm, sensor plane."""
    p = check_points(points)
    if len(p) == 0:
        return np.zeros(0, dtype=np.int64)
    order = np.argsort(np.arctan2(p[:, 0], p[:, 1]), kind="stable")
    r = np.hypot(p[order, 0], p[order, 1])
    breaks = np.concatenate([[0], (np.abs(np.diff(r)) > threshold_mm).astype(np.int64)])
    lab = np.empty(len(p), dtype=np.int64)
    lab[order] = np.cumsum(breaks)
    return lab


def cluster_hierarchical(points, n_clusters: int) -> np.ndarray:
    """Labels (n,) int from agglomerative single-linkage clustering into at most n_clusters."""
    p = check_points(points)
    if len(p) < 2:
        return np.zeros(len(p), dtype=np.int64)
    Z = linkage(p, method="single")
    return fcluster(Z, t=n_clusters, criterion="maxclust").astype(np.int64) - 1


def clusters_of(points, opts: CicpOptions) -> list[np.ndarray]:
    """The kept clusters: list of index arrays (>= min_cluster_fraction of the points each)."""
    p = check_points(points)
    if opts.clustering == "range":
        lab = cluster_range_differential(p, opts.range_sigmas * opts.sigma_mm)
    elif opts.clustering == "hierarchical":
        lab = cluster_hierarchical(p, opts.n_clusters)
    else:
        raise ValueError(f"clustering: 'range' or 'hierarchical', not {opts.clustering!r}")
    out = []
    for k in np.unique(lab):
        idx = np.flatnonzero(lab == k)
        if len(idx) >= opts.min_cluster_fraction * len(p):
            out.append(idx)
    return out


def icp2d(model_pts: np.ndarray, data: np.ndarray, initial: Pose2D, max_iterations: int = 50,
          converge_mm: float = 1e-4) -> tuple[Pose2D, float, int]:
    """Point-to-point ICP pulling the model (m, 2) onto data (n, 2), both mm: each data point is paired
    with its nearest posed model point; returns (pose, RMS mm, iterations)."""
    pose = initial
    rms = float("inf")
    it = 0
    for it in range(1, max_iterations + 1):
        posed = pose.apply(model_pts)
        dist, j = cKDTree(posed).query(data)
        rms = float(np.sqrt(np.mean(dist ** 2)))
        src, dst = posed[j], data
        ms, md = src.mean(axis=0), dst.mean(axis=0)
        S = (src - ms).T @ (dst - md)
        th = math.atan2(S[0, 1] - S[1, 0], S[0, 0] + S[1, 1])  # best rotation (x towards z)
        R = Pose2D(0.0, 0.0, math.degrees(th)).R
        t = md - R @ ms
        step = Pose2D(float(t[0]), float(t[1]), math.degrees(th))
        pose = step.compose(pose)
        if abs(t[0]) < converge_mm and abs(t[1]) < converge_mm and abs(th) * 1e3 < converge_mm:
            break
    dist, _ = cKDTree(pose.apply(model_pts)).query(data)
    return pose, float(np.sqrt(np.mean(dist ** 2))), it


def _fit(model_pts, data, initial, opts, method) -> FitResult:
    pose, rms, it = icp2d(model_pts, data, initial, opts.max_iterations, opts.converge_mm)
    return FitResult(pose=pose, score=-rms, levels=0, evaluations=it, method=method, n_points=len(data),
                     inliers=len(data), rms_mm=rms)


def cicp_match(model, points, components=None, opts: CicpOptions = CicpOptions(),
               initial: Pose2D = IDENTITY) -> tuple[FitResult, dict]:
    """CICP of a model (dict object_id -> list of (k, 2) polylines, mm) to one profile (n, 2) mm.

    components : the ids fitted (default: all objects); k = len(components) clusters per combination.
    Returns (combined fit, {component id: FitResult}); a profile with fewer kept clusters than
    components gives 'no fit' for all.
    """
    model = check_model(model)
    pts = check_points(points)
    comps = tuple(model) if components is None else tuple(components)
    k = len(comps)
    if len(pts) == 0:
        nf = no_fit("cicp", 0, "empty profile", initial)
        return nf, {c: nf for c in comps}
    clusters = clusters_of(pts, opts)
    if len(clusters) < k:
        nf = no_fit("cicp", len(pts), f"{len(clusters)} clusters kept, fewer than the {k} components", initial)
        return nf, {c: nf for c in comps}
    comp_pts = {c: sample_polylines(model[c], opts.model_spacing_mm) for c in comps}
    combined = np.vstack([comp_pts[c] for c in comps])
    best, best_combo = None, None
    for n_done, combo in enumerate(itertools.combinations(range(len(clusters)), k)):
        if n_done >= opts.max_combinations:
            break
        data = pts[np.concatenate([clusters[i] for i in combo])]
        f = _fit(combined, data, initial, opts, "cicp")
        if best is None or f.rms_mm < best.rms_mm:
            best, best_combo = f, combo
    if k == 1:
        return best, {comps[0]: best}
    # each chosen cluster goes to the component whose model (at the combined pose) is nearest on average
    trees = {c: cKDTree(best.pose.apply(comp_pts[c])) for c in comps}
    out = {}
    for c in comps:
        cl_mean = [float(np.mean(trees[c].query(pts[clusters[i]])[0])) for i in best_combo]
        i = best_combo[int(np.argmin(cl_mean))]
        out[c] = _fit(comp_pts[c], pts[clusters[i]], best.pose, opts, f"cicp/{c}")
    return best, out
