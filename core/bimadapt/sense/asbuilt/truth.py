"""Truth: the joint's true corners, gap frame, width and fill area at the scan planes.

Part of :mod:`bimadapt.sense.asbuilt` (docs/architecture.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...joint.profile import profile_geometry


@dataclass(frozen=True, eq=False)
class JointTruth:
    """The true joint at stations along the designed joint, in the robot's frame, mm.

    stations_mm : (n,) float, mm along the designed joint (the scan planes of the collection plan).
    corners : (n, 4, 3) float, p1..p4 where the true workpieces cross the scan plane; NaN where
        ``valid`` is False (the plane misses a workpiece, e.g. beyond a specimen's end).
    T_world_gap : (n, 4, 4) float, the true gap frame (eqs 4.33-4.36, tangent = exact derivative of
        the section midpoint along s). width_mm : (n,) (eq 4.7). area_mm2 : (n,) flush fill area in
        the scan plane with ``depth_to_width`` (eqs 4.8-4.14). valid : (n,) bool.
    width_normal_mm, area_normal_mm2 : (n,) the same in the normal section: the plane through the
        true gap centre normal to the true path tangent g (what the tool, moving along the path,
        must fill: eq 4.41's A_fill). Equal to the scan-plane values where the joint runs as designed;
        NaN where the normal section leaves a workpiece (e.g. at an end of a yawing joint).
    """

    stations_mm: np.ndarray
    corners: np.ndarray
    T_world_gap: np.ndarray
    width_mm: np.ndarray
    area_mm2: np.ndarray
    valid: np.ndarray
    depth_to_width: float = 0.5
    width_normal_mm: np.ndarray | None = None
    area_normal_mm2: np.ndarray | None = None

    def to_json(self) -> dict:
        def rows(a):
            return [np.round(v, 9).tolist() if ok and np.all(np.isfinite(v)) else None for v, ok in zip(a, self.valid)]

        return {
            "depth_to_width": self.depth_to_width,
            "stations_mm": np.round(self.stations_mm, 9).tolist(),
            "valid": [bool(v) for v in self.valid],
            "corners": rows(self.corners),
            "T_world_gap": rows(self.T_world_gap),
            "width_mm": rows(self.width_mm),
            "area_mm2": rows(self.area_mm2),
            "width_normal_mm": rows(self.width_normal_mm),
            "area_normal_mm2": rows(self.area_normal_mm2),
        }


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _joint_truth(curves, T_world_joint, stations, depth_to_width, origins=None, normals=None) -> JointTruth:
    stations = np.asarray(stations, dtype=np.float64).reshape(-1)
    n = len(stations)
    g_design = T_world_joint[:3, 2]
    if origins is None:  # the scan planes of the collection plan: normal to the design at each station
        origins = T_world_joint[:3, 3][None, :] + stations[:, None] * g_design[None, :]
        normals = np.repeat(g_design[None, :], n, axis=0)
    corners, tangents, valid = curves.on_planes(origins, normals)
    corners = np.where(valid[:, None, None], corners, np.nan)
    frames = np.full((n, 4, 4), np.nan)
    width = np.full(n, np.nan)
    area = np.full(n, np.nan)
    width_n = np.full(n, np.nan)
    area_n = np.full(n, np.nan)
    if np.any(valid):
        c, tg, N = corners[valid], tangents[valid], normals[valid]
        dp_ds = tg / np.einsum("nkj,nj->nk", tg, N)[..., None]  # d corner / ds on the moving plane
        g = _unit(dp_ds[:, 0] + dp_ds[:, 2])  # tangent of the gap centre (p1 + p3) / 2
        t_hat = _unit(c[:, 2] - c[:, 0])  # 4.29, 4.2
        n_hat = _unit(np.cross(g, t_hat))  # 4.33
        third = np.cross(n_hat, g)  # 4.34
        F = np.zeros((len(c), 4, 4))
        F[:, :3, 0], F[:, :3, 1], F[:, :3, 2] = third, n_hat, g  # 4.35
        F[:, :3, 3] = 0.5 * (c[:, 0] + c[:, 2])  # 4.36, 4.6
        F[:, 3, 3] = 1.0
        frames[valid] = F
        geo = profile_geometry(c, sense_normal=N, depth_to_width=depth_to_width)
        width[valid] = geo.width_opening
        area[valid] = geo.area
        cn, _, ok = curves.on_planes(F[:, :3, 3], g)  # the normal section
        if np.any(ok):
            geo_n = profile_geometry(cn[ok], sense_normal=g[ok], depth_to_width=depth_to_width)
            idx = np.flatnonzero(valid)[ok]
            width_n[idx] = geo_n.width_opening
            area_n[idx] = geo_n.area
    return JointTruth(stations, corners, frames, width, area, valid, float(depth_to_width), width_n, area_n)
