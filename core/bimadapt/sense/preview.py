"""A quick look at a scan: world points in 3D coloured by profile, and one profile in 2D.

Rendered headless with matplotlib's Agg canvas (no pyplot, no display) and written atomically,
so it runs on a robot's controller PC as well as in CI.

Example::

    from bimadapt.sense.preview import show_scan
    show_scan(scan, "scan.png")                # the middle profile on the right
    show_scan(scan, "scan.png", profile=10)
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..atomic import write_with
from .scanfile import Scan, _check_out_dir


@dataclass(frozen=True)
class PreviewOptions:
    """Picture settings.

    max_points_3d: at most this many world points drawn in 3D (an even subsample beyond it).
    size_in: figure (width, height) in inches; dpi: resolution; cmap: colour map of profile index.
    """

    max_points_3d: int = 200_000
    size_in: tuple[float, float] = (12.0, 5.5)
    dpi: int = 100
    cmap: str = "viridis"


def _default_profile(scan: Scan) -> int:
    """The middle profile, or the non-empty profile nearest to it."""
    mid = scan.n_profiles // 2
    full = np.flatnonzero(scan.counts > 0)
    if len(full) == 0:
        return mid
    return int(full[np.argmin(np.abs(full - mid))])


def show_scan(scan: Scan, out_png, profile: int | None = None, options: PreviewOptions = PreviewOptions()) -> Path:
    """Write a PNG of ``scan`` to ``out_png``: 3D world points (mm) and profile ``profile`` (x, z).

    profile: the profile drawn in 2D; None = the middle (non-empty) profile.
    Returns the written path.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    if not isinstance(scan, Scan):
        raise ValueError(f"scan: expected a Scan, got {type(scan).__name__}")
    if scan.n_profiles == 0:
        raise ValueError("scan: has no profiles to show")
    out = _check_out_dir(Path(out_png))
    i = _default_profile(scan) if profile is None else int(profile)
    if not 0 <= i < scan.n_profiles:
        raise ValueError(f"profile: {profile} out of range for a scan of {scan.n_profiles} profiles")

    fig = Figure(figsize=options.size_in, dpi=options.dpi)
    FigureCanvasAgg(fig)
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    ax2 = fig.add_subplot(1, 2, 2)

    pick = np.arange(scan.n_points)
    if scan.n_points > options.max_points_3d:
        pick = np.linspace(0, scan.n_points - 1, options.max_points_3d).astype(np.int64)
    T = scan.poses[scan.profile_index()[pick]]
    p = scan.points[pick]
    w = p[:, :1] * T[:, :3, 0] + p[:, 1:2] * T[:, :3, 2] + T[:, :3, 3]
    if len(w):
        sc = ax3.scatter(w[:, 0], w[:, 1], w[:, 2], c=scan.profile_index()[pick], cmap=options.cmap, s=1, vmin=0,
                         vmax=max(scan.n_profiles - 1, 1))
        fig.colorbar(sc, ax=ax3, shrink=0.6, pad=0.12, label="profile")
        # true proportions, but a flat surface keeps a visible thickness
        span = np.ptp(w, axis=0)
        ax3.set_box_aspect(np.maximum(span, max(span.max(), 1.0) * 0.1))
    ax3.set_xlabel("x (mm)")
    ax3.set_ylabel("y (mm)")
    ax3.set_zlabel("z (mm)")
    ax3.set_title(f"{scan.n_profiles} profiles, {scan.n_points} points (world)")

    prof = scan.profile(i)
    if len(prof):
        ax2.plot(prof[:, 0], prof[:, 1], ".", ms=2)
        ax2.set_aspect("equal", adjustable="datalim")
        ax2.invert_yaxis()  # +z points away from the sensor: draw the sensor on top
    else:
        ax2.text(0.5, 0.5, "empty profile", transform=ax2.transAxes, ha="center", va="center")
    ax2.set_xlabel("x (mm, along the laser line)")
    ax2.set_ylabel("z (mm, range from the emitter)")
    ax2.set_title(f"profile {i}: {len(prof)} points (sensor plane)")
    ax2.grid(True, lw=0.3)
    fig.tight_layout()
    write_with(out, lambda f: fig.savefig(f, format="png"))
    return out
