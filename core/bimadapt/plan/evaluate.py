"""The plan against ground truth along the joint, as in seed Figs 4.32-4.34 and Tables 4.1-4.5.

Per profile: the absolute error of the planned gap centre in Y and Z of the evaluation frame (the
specimen frame of Fig 4.19: Y across the joint, Z up) and its norm; the errors of the fixed-axis
angles Rot-X, Rot-Y, Rot-Z (eqs 4.19-4.27, wrapped to +-180 deg); the orientation error as the
geodesic angle between the planned and the true gap frames; the planned against the true fill area.
``summary`` gives the means and standard deviations under the benchmark's key names.

Example::

    from bimadapt.plan.evaluate import plan_errors, plot_plan_errors
    err = plan_errors(plan.T_world_gap, truth.T_world_gap, plan.area_mm2, truth.area_mm2)
    err.summary()["plan_position_mean_mm"]
    plot_plan_errors(err, "straight_plan.png", title="straight")
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..atomic import atomic_path
from ..frames import geodesic_deg, invert
from .profile3d import euler_xyz


def _wrap(deg):
    return (np.asarray(deg) + 180.0) % 360.0 - 180.0


@dataclass(frozen=True, eq=False)
class PlanErrors:
    """Per-profile errors of N profiles (NaN where a plan or truth is missing).

    stations_mm : (N,). y_mm, z_mm : (N,) absolute centre errors along the evaluation frame's Y, Z.
    position_mm : (N,) norm of the centre error. rot_x_deg, rot_y_deg, rot_z_deg : (N,) absolute
    angle errors. orientation_deg : (N,) geodesic angle. area_plan_mm2, area_true_mm2 : (N,).
    """

    stations_mm: np.ndarray
    y_mm: np.ndarray
    z_mm: np.ndarray
    position_mm: np.ndarray
    rot_x_deg: np.ndarray
    rot_y_deg: np.ndarray
    rot_z_deg: np.ndarray
    orientation_deg: np.ndarray
    area_plan_mm2: np.ndarray
    area_true_mm2: np.ndarray

    def summary(self) -> dict:
        """Means and standard deviations (NaN-aware) under the benchmark JSON's key names; NaN where
        nothing was measured (an all-NaN array, e.g. no areas given), without numpy's empty-slice warning."""

        def m(a):
            return np.nanmean(a) if (~np.isnan(a)).any() else np.nan

        def sd(a):
            return np.nanstd(a) if (~np.isnan(a)).any() else np.nan

        return {
            "plan_position_mean_mm": float(m(self.position_mm)), "plan_position_std_mm": float(sd(self.position_mm)),
            "plan_orientation_mean_deg": float(m(self.orientation_deg)),
            "plan_orientation_std_deg": float(sd(self.orientation_deg)),
            "y_mean_mm": float(m(self.y_mm)), "y_std_mm": float(sd(self.y_mm)),
            "z_mean_mm": float(m(self.z_mm)), "z_std_mm": float(sd(self.z_mm)),
            "rot_x_mean_deg": float(m(self.rot_x_deg)), "rot_x_std_deg": float(sd(self.rot_x_deg)),
            "rot_y_mean_deg": float(m(self.rot_y_deg)), "rot_y_std_deg": float(sd(self.rot_y_deg)),
            "rot_z_mean_deg": float(m(self.rot_z_deg)), "rot_z_std_deg": float(sd(self.rot_z_deg)),
            "plan_area_mean_mm2": float(m(self.area_plan_mm2)), "plan_area_std_mm2": float(sd(self.area_plan_mm2)),
            "true_area_mean_mm2": float(m(self.area_true_mm2)),
            "area_error_mean_mm2": float(m(np.abs(self.area_plan_mm2 - self.area_true_mm2))),
        }


def plan_errors(T_plan, T_true, area_plan=None, area_true=None, stations_mm=None, T_world_eval=None) -> PlanErrors:
    """Errors of planned gap frames against true ones.

    T_plan, T_true : (N, 4, 4) gap frames, mm, world. area_plan, area_true : (N,) mm^2 (optional).
    stations_mm : (N,) for plotting (default 0..N-1). T_world_eval : (4, 4) the evaluation frame
    (default the world: the specimen frame of Fig 4.19); positions and angles are taken in it.
    """
    Tp, Tt = np.asarray(T_plan, dtype=np.float64), np.asarray(T_true, dtype=np.float64)
    if Tp.ndim != 3 or Tp.shape[1:] != (4, 4) or Tt.shape != Tp.shape:
        raise ValueError(f"T_plan, T_true: expected two (N, 4, 4) arrays, got {Tp.shape} and {Tt.shape}")
    N = len(Tp)
    E = np.eye(4) if T_world_eval is None else invert(np.asarray(T_world_eval, dtype=np.float64))
    Tp, Tt = E @ Tp, E @ Tt
    good = np.all(np.isfinite(Tp), axis=(1, 2)) & np.all(np.isfinite(Tt), axis=(1, 2))
    nan = np.full(N, np.nan)
    d = np.full((N, 3), np.nan)
    d[good] = Tp[good, :3, 3] - Tt[good, :3, 3]
    ang = np.full((N, 3), np.nan)
    ori = nan.copy()
    if good.any():
        ang[good] = np.abs(_wrap(euler_xyz(Tp[good, :3, :3]) - euler_xyz(Tt[good, :3, :3])))
        ori[good] = [geodesic_deg(a[:3, :3], b[:3, :3]) for a, b in zip(Tp[good], Tt[good])]
    ap = nan.copy() if area_plan is None else np.asarray(area_plan, dtype=np.float64)
    at = nan.copy() if area_true is None else np.asarray(area_true, dtype=np.float64)
    s = np.arange(N, dtype=np.float64) if stations_mm is None else np.asarray(stations_mm, dtype=np.float64)
    return PlanErrors(s, np.abs(d[:, 1]), np.abs(d[:, 2]), np.linalg.norm(d, axis=1), ang[:, 0], ang[:, 1], ang[:, 2],
                      ori, ap, at)


def plot_plan_errors(errors: PlanErrors, path, title: str = ""):
    """Write a PNG like seed Figs 4.32-4.34: position (Y, Z, norm), orientation (Rot-X/Y/Z,
    geodesic) and area (planned, true) along the joint."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    e = errors
    s = e.stations_mm
    fig, ax = plt.subplots(3, 1, figsize=(7, 8), sharex=True)
    for v, lab in ((e.y_mm, "|Y|"), (e.z_mm, "|Z|"), (e.position_mm, "norm")):
        ax[0].plot(s, v, label=lab)
    ax[0].set_ylabel("position error (mm)")
    for v, lab in ((e.rot_x_deg, "|Rot-X|"), (e.rot_y_deg, "|Rot-Y|"), (e.rot_z_deg, "|Rot-Z|"),
                   (e.orientation_deg, "geodesic")):
        ax[1].plot(s, v, label=lab)
    ax[1].set_ylabel("orientation error (deg)")
    ax[2].plot(s, e.area_plan_mm2, label="planned")
    ax[2].plot(s, e.area_true_mm2, "--", label="true")
    ax[2].set_ylabel("fill area (mm^2)")
    ax[2].set_xlabel("station s (mm)")
    for a in ax:
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    if title:
        ax[0].set_title(title)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
    return path
