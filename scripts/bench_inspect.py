"""Post-fill inspection in simulation (plan/inspect.py): the seed's rod validation and caulk fills.

Rod (seed 4.4 validation): a square rod of 4.05 mm side laid in a joint 4.10 mm wide, its top 2 mm
below the surface (so resting on a bottom 6.05 mm down), scanned with the Gocator 2350 at the
seed's 51 stations before and after it is laid in; its cross-sectional area is estimated per profile
from the two scans and compared with 4.05^2 = 16.4025 mm^2. The seed measured a mean error of
0.26 mm^2 (1.6 %). Printed next to it: the floor the scan sets, (a) the invisible side slits
(0.05 mm x 4.05 mm, counted as filled) and (b) the point spacing's scatter for an estimator that
had to find the rod's edges in the scan, height x spacing / sqrt(6).

Caulk: the specimen design gap (4 x 15 mm) with a backer 2 mm down, filled flush, under-filled
(75 %) and over-filled (130 %, a bead spreading 1 mm onto the tops); the deposited area per profile
and the volume error against the plan.

    .venv/bin/python scripts/bench_inspect.py [--seed 1] [--condition ideal|realistic]
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from bimadapt.frames import frame_from_axes
from bimadapt.model.scene import Bound, Dispenser, FillSpec, ProcessTolerances
from bimadapt.plan.inspect import InspectOptions, caulk_section, deposited_area, inspect_fill, to_section
from bimadapt.plan.perceived import profiles_from_corners
from bimadapt.plan.planner import JointFillingPlanner
from bimadapt.sense.asbuilt import loft
from bimadapt.sense.profiler import GOCATOR_2350
from bimadapt.sense.simulate import conditions, simulate_scan

STANDOFF = 500.0
X0, X1 = -5.0, 105.0


def prism(section_yz):
    """Mesh of a section (k, 2) (y, z) extruded along world x from X0 to X1."""
    sec = np.asarray(section_yz, float)
    rings = [np.column_stack([np.full(len(sec), x), sec]) for x in (X0, X1)]
    return loft(np.stack(rings))


def box_yz(y0, y1, z0, z1):
    return prism([[y0, z0], [y1, z0], [y1, z1], [y0, z1]])


def sensor_poses(stations):
    return np.array([frame_from_axes([0, 1, 0], [1, 0, 0], [0, 0, -1], [s, 0, STANDOFF]) for s in stations])


def rod_validation(stations, cond, seed):
    half_gap, rod, top = 2.05, 4.05, 2.0
    bottom = top + rod
    walls = {"A": box_yz(-60, -half_gap, -20, 0), "B": box_yz(half_gap, 60, -20, 0),
             "base": box_yz(-half_gap, half_gap, -20, -bottom)}
    poses = sensor_poses(stations)
    before = simulate_scan(walls, GOCATOR_2350, poses, cond, seed=seed).scan
    after = simulate_scan({**walls, "rod": box_yz(-rod / 2, rod / 2, -bottom, -top)}, GOCATOR_2350, poses, cond,
                          seed=seed + 1).scan
    T_gap = np.array([frame_from_axes([0, 1, 0], [0, 0, 1], [1, 0, 0], [s, 0, 0]) for s in stations])
    est = np.array([deposited_area(to_section(before.profile(i), before.poses[i], T_gap[i]),
                                   to_section(after.profile(i), after.poses[i], T_gap[i]), -half_gap, half_gap, 1.0,
                                   InspectOptions().wall_guard_mm, InspectOptions().reference_mm)
                    for i in range(len(stations))])
    err = est - rod * rod
    spacing = GOCATOR_2350.x_spacing_at(STANDOFF)
    print(f"rod 4.05 mm in a 4.10 mm gap ({cond.name}, {len(stations)} profiles, spacing {spacing:.3f} mm):")
    print(f"  estimated area mean {np.mean(est):.4f} mm^2 (true {rod * rod:.4f}); error mean {np.mean(err):+.4f}, "
          f"mean |error| {np.mean(np.abs(err)):.4f} mm^2 ({100 * np.mean(np.abs(err)) / rod**2:.2f} %), sd {np.std(err):.4f}")
    print(f"  floor: invisible side slits {(2 * half_gap - rod) * rod:.4f} mm^2; edge-finding by spacing "
          f"{rod * spacing / math.sqrt(6):.4f} mm^2 per profile; seed: 0.26 mm^2 (1.6 %); target <= 0.2 mm^2")


def caulk_fills(stations, cond, seed):
    w, depth, backer = 4.0, 15.0, 2.0
    walls = {"A": box_yz(-60, -w / 2, -depth, 0), "B": box_yz(w / 2, 60, -depth, 0),
             "backer": box_yz(-w / 2, w / 2, -depth, -backer)}
    poses = sensor_poses(stations)
    corners = np.array([[[s, -w / 2, 0], [s, -w / 2, -depth], [s, w / 2, 0], [s, w / 2, -depth]] for s in stations])
    design = np.array([[-2.0, STANDOFF], [-2.0, STANDOFF + 15.0], [2.0, STANDOFF], [2.0, STANDOFF + 15.0]])
    pp = profiles_from_corners(poses, design, corners, stations_mm=stations)
    fill = FillSpec("caulking", "flush", 0.5, "caulk", 631.0, Dispenser(239.0, 8.0, 4.5), np.eye(4), 2.0)
    plan = JointFillingPlanner().plan(pp, fill, ProcessTolerances(Bound(-0.5, 0.5), Bound(-2, 2), Bound(-10, 10)))
    before = simulate_scan(walls, GOCATOR_2350, poses, cond, seed=seed).scan
    for label, factor in (("flush", 1.0), ("under-fill 75 %", 0.75), ("over-fill 130 %", 1.3)):
        sec = caulk_section(w, factor * w * backer, backer, spread_mm=1.0)
        after = simulate_scan({**walls, "caulk": prism(sec)}, GOCATOR_2350, poses, cond, seed=seed + 2).scan
        ins = inspect_fill(before, after, plan)
        true = factor * w * backer
        print(f"caulk {label:16s}: area mean {np.nanmean(ins.area_mm2):.4f} mm^2 (true {true:.4f}, planned "
              f"{np.nanmean(ins.planned_area_mm2):.4f}); |area - true| mean {np.nanmean(np.abs(ins.area_mm2 - true)):.4f}; "
              f"volume error vs plan {ins.volume_error_pct:+.2f} % (true {100 * (factor - 1):+.1f} %)")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--condition", default="ideal")
    args = ap.parse_args(argv)
    stations = np.arange(0.0, 100.0 + 1e-9, 2.0)
    cond = conditions(args.condition)
    rod_validation(stations, cond, args.seed)
    caulk_fills(stations, cond, args.seed)


if __name__ == "__main__":
    main()
