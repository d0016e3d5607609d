"""Corner curves: the machinery that cuts the true workpieces with a plane.

Part of :mod:`bimadapt.sense.asbuilt` (docs/architecture.md).
"""

from __future__ import annotations

import numpy as np

from ...frames import invert, transform_points
from ...tolerance import TOL


class _AnalyticCorners:
    """Four corner curves p1..p4(u) given in closed form in a local frame, u in [u0, u1] mm.

    point(u) : (n,) -> (n, 4, 3); deriv(u) : (n,) -> (n, 4, 3) d/du.
    """

    def __init__(self, point, deriv, domain):
        self.point, self.deriv, self.domain = point, deriv, domain

    def on_planes(self, origins, normals):
        """Corners (n, 4, 3), tangents d/du (n, 4, 3) and valid (n,) where the planes cut the curves."""
        n = len(origins)
        u = np.repeat(origins[:, 0:1], 4, axis=1)  # the local x of the plane origin: a close guess
        rows = np.arange(4)
        lo, hi = self.domain
        span = hi - lo
        converged = np.zeros((n, 4), dtype=bool)
        for _ in range(60):  # Newton on f(u) = (p(u) - origin) . normal
            p = self.point(u.ravel()).reshape(n, 4, 4, 3)[:, rows, rows]
            dp = self.deriv(u.ravel()).reshape(n, 4, 4, 3)[:, rows, rows]
            f = np.einsum("nkj,nj->nk", p - origins[:, None, :], normals)
            fp = np.einsum("nkj,nj->nk", dp, normals)
            with np.errstate(invalid="ignore", divide="ignore"):
                step = np.where(converged, 0.0, f / fp)
            # a plane (nearly) parallel to a curve, or a runaway iterate, never converges
            step = np.where(np.isfinite(step) & (np.abs(u) < 1e3 * (span + np.abs(lo) + np.abs(hi))), step, 0.0)
            u = u - step
            converged |= (np.abs(step) < 1e-12 * (1.0 + np.abs(u))) & (np.abs(f) < TOL.length_mm)
            if converged.all():
                break
        p = self.point(u.ravel()).reshape(n, 4, 4, 3)[:, rows, rows]
        dp = self.deriv(u.ravel()).reshape(n, 4, 4, 3)[:, rows, rows]
        valid = np.all(converged & (u >= lo - TOL.length_mm) & (u <= hi + TOL.length_mm), axis=1)
        return p, dp, valid


class _PolylineCorners:
    """Four corner polylines, points (m, 4, 3) mm: the corner edges of a lofted mesh."""

    def __init__(self, points):
        self.points = np.asarray(points, dtype=np.float64)

    def on_planes(self, origins, normals):
        n = len(origins)
        corners = np.full((n, 4, 3), np.nan)
        tangents = np.full((n, 4, 3), np.nan)
        valid = np.ones(n, dtype=bool)
        for k in range(4):
            P = self.points[:, k, :]  # (m, 3)
            d = np.einsum("nmj,nj->nm", P[None, :, :] - origins[:, None, :], normals)
            d = np.where(np.abs(d) <= TOL.length_mm, 0.0, d)  # a vertex on the plane is on it
            d0, d1 = d[:, :-1], d[:, 1:]
            cross = d0 * d1 <= 0
            with np.errstate(invalid="ignore", divide="ignore"):
                w = np.where(d1 != d0, d0 / (d0 - d1), 0.0)
            seg = P[1:] - P[:-1]  # (m-1, 3)
            cand = P[None, :-1, :] + w[..., None] * seg[None]
            dist = np.linalg.norm(cand - origins[:, None, :], axis=-1)
            dist = np.where(cross, dist, np.inf)
            j = np.argmin(dist, axis=1)  # on a vertex: the segment before it
            ok = np.isfinite(dist[np.arange(n), j])
            corners[ok, k] = cand[np.arange(n), j][ok]
            tangents[ok, k] = seg[j][ok]
            valid &= ok
        return corners, tangents, valid


class _MovedCorners:
    """Corner curves moved rigidly by ``T`` (4, 4): the curves of ``inner`` expressed in a new frame."""

    def __init__(self, inner, T):
        self.inner, self.T, self.Ti = inner, np.asarray(T, dtype=np.float64), invert(T)

    def on_planes(self, origins, normals):
        p, dp, valid = self.inner.on_planes(transform_points(self.Ti, origins), normals @ self.Ti[:3, :3].T)
        R = self.T[:3, :3]
        return transform_points(self.T, p.reshape(-1, 3)).reshape(p.shape), dp @ R.T, valid
