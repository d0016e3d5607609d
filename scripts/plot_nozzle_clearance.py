"""Plot the nozzle-to-surface clearance along the roll specimen, before and after the correction.

Seed 4.6 / Fig 4.58: the roll specimen left a ridge of caulk because the nozzle, rolled to the gap
tangent, could not reach both workpiece corners. This plans the roll specimen of seed 4.4.3 (eqs
4.48-4.49, exact corners at the seed's 51 stations) with the seed's 8 mm nozzle, and plots per
station the seepage opening between the nozzle face and the workpiece tops at the seed's pose
(face along t, resting) and after the nozzle-contact correction, with the correction's roll.

    .venv/bin/python scripts/plot_nozzle_clearance.py [--out nozzle_clearance_roll.png] [--nozzle 8]
"""

from __future__ import annotations

import argparse

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from bimadapt.atomic import atomic_path  # noqa: E402
from bimadapt.frames import frame_from_axes  # noqa: E402
from bimadapt.plan.aggregate import aggregate  # noqa: E402
from bimadapt.plan.perceived import profiles_from_corners  # noqa: E402
from bimadapt.plan.tool import correct_nozzle_contact  # noqa: E402
from bimadapt.sense.asbuilt import specimen  # noqa: E402

STANDOFF = 500.0
DESIGN = np.array([[-2.0, STANDOFF], [-2.0, STANDOFF + 15.0], [2.0, STANDOFF], [2.0, STANDOFF + 15.0]])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="nozzle_clearance_roll.png")
    ap.add_argument("--nozzle", type=float, default=8.0, help="nozzle outer width, mm (seed: 8)")
    args = ap.parse_args(argv)
    s = np.arange(0.0, 100.0 + 1e-9, 2.0)
    truth = specimen("roll", mount=None).truth_at(s)
    poses = np.array([frame_from_axes([0, 1, 0], [1, 0, 0], [0, 0, -1], [x, 0, STANDOFF]) for x in s])
    agg = aggregate(profiles_from_corners(poses, DESIGN, truth.corners, stations_mm=s))
    nc = correct_nozzle_contact(agg.T_world_gap, agg.corners_world, args.nozzle)
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7, 5.5), sharex=True)
    ax1.plot(s, nc.seepage_before_mm, "o-", ms=3, label="seed: face along the gap tangent")
    ax1.plot(s, nc.seepage_after_mm, "s-", ms=3, label="with the nozzle-contact correction")
    ax1.set_ylabel("seepage opening (mm)")
    ax1.set_title(f"Roll specimen, {args.nozzle:g} mm nozzle: nozzle-to-surface clearance")
    ax1.legend()
    ax1.grid(alpha=0.3)
    ax2.plot(s, nc.roll_deg, "-", label="roll correction")
    ax2.plot(s, nc.rise_deg[:, 0], ":", label="rise of A's top over the tangent")
    ax2.plot(s, nc.rise_deg[:, 1], "--", label="rise of B's top over the tangent")
    ax2.set_xlabel("station s (mm)")
    ax2.set_ylabel("deg")
    ax2.legend(fontsize=8)
    ax2.grid(alpha=0.3)
    fig.tight_layout()
    with atomic_path(args.out) as tmp:
        fig.savefig(tmp, dpi=120)
    print(f"{args.out}: seepage max before {nc.seepage_before_mm.max():.3f} mm, mean {nc.seepage_before_mm.mean():.3f} mm; "
          f"after max {nc.seepage_after_mm.max():.4f} mm; roll correction up to {np.abs(nc.roll_deg).max():.2f} deg")


if __name__ == "__main__":
    main()
