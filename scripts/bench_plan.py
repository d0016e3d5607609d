"""Benchmark of the work-planning stage (plan/) alone, on the five specimens of seed 4.4.3.

Input: the exact corners of each specimen at the seed's 51 stations (2 mm), plus seeded Gaussian
corner noise of sigma in {0, 0.02, 0.05} mm (a stand-in for perception error, which this stage
does not model), fitted into the per-profile pose contract (plan.perceived). Printed per specimen
and noise: the mean norm position error and mean geodesic orientation error of the per-profile
gap frames (eqs 4.17-4.18, the "per-profile floor") and of the planned aggregated frames (eqs
4.33-4.36) against the true gap frames; the mean planned area error; and the median planning time
per profile (perceived profiles -> FillPlan, everything included).

    .venv/bin/python scripts/bench_plan.py [--repeat 20] [--window 9]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from bimadapt.frames import frame_from_axes, geodesic_deg
from bimadapt.model.scene import Bound, Dispenser, FillSpec, ProcessTolerances
from bimadapt.plan.aggregate import AggregateOptions, SmoothingOptions
from bimadapt.plan.calibration import load_calibrations
from bimadapt.plan.perceived import profiles_from_corners
from bimadapt.plan.planner import FillPlanOptions, JointFillingPlanner
from bimadapt.sense.asbuilt import SPECIMENS, specimen

STANDOFF = 500.0
DESIGN = np.array([[-2.0, STANDOFF], [-2.0, STANDOFF + 15.0], [2.0, STANDOFF], [2.0, STANDOFF + 15.0]])
FILL = FillSpec("caulking", "flush", 0.5, "DAP Alex", 631.0, Dispenser(239.0, 8.0, 4.5), np.eye(4), 2.0)
PROCESS = ProcessTolerances(Bound(-0.5, 0.5), Bound(-2.0, 2.0), Bound(-10.0, 10.0))


def errors(T, T_true):
    ok = np.all(np.isfinite(T), axis=(1, 2))
    pos = np.linalg.norm(T[ok, :3, 3] - T_true[ok, :3, 3], axis=1)
    ori = np.array([geodesic_deg(a[:3, :3], b[:3, :3]) for a, b in zip(T[ok], T_true[ok])])
    return pos.mean(), ori.mean()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=20, help="timing repetitions per case")
    ap.add_argument("--window", type=int, default=9, help="Savitzky-Golay window")
    args = ap.parse_args(argv)
    s = np.arange(0.0, 100.0 + 1e-9, 2.0)
    poses = np.array([frame_from_axes([0, 1, 0], [1, 0, 0], [0, 0, -1], [x, 0, STANDOFF]) for x in s])
    planner = JointFillingPlanner(FillPlanOptions(aggregate=AggregateOptions(smoothing=SmoothingOptions("savgol", args.window))),
                                  calibrations=load_calibrations())
    rng = np.random.default_rng(20261213)
    print(f"{'specimen':12s} {'noise':>6s} | {'per-profile pos':>15s} {'ori':>6s} | {'plan pos mm':>11s} {'ori deg':>7s} "
          f"{'area err':>8s} | {'ms/profile':>10s}")
    times = []
    for name in SPECIMENS:
        truth = specimen(name, mount=None).truth_at(s)
        for noise in (0.0, 0.02, 0.05):
            c = truth.corners + rng.normal(0.0, noise, truth.corners.shape)
            pp = profiles_from_corners(poses, DESIGN, c, sigmas=[noise, noise, 0.0], stations_mm=s)
            plan = planner.plan(pp, FILL, PROCESS)
            t = []
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                planner.plan(pp, FILL, PROCESS)
                t.append(time.perf_counter() - t0)
            ms = 1e3 * float(np.median(t)) / pp.n
            times.append(ms)
            from bimadapt.joint.profile import profile_geometry
            from bimadapt.plan.profile3d import profile_gap_poses

            g = profile_geometry(pp.corners_world(), sense_normal=pp.sense_normals)
            ind = profile_gap_poses(g, pp.sense_normals)
            pi, oi = errors(ind, truth.T_world_gap)
            pa, oa = errors(plan.T_world_gap, truth.T_world_gap)
            area = float(np.nanmean(np.abs(plan.area_mm2 - truth.area_mm2)))
            print(f"{name:12s} {noise:6.2f} | {pi:15.4f} {oi:6.3f} | {pa:11.4f} {oa:7.3f} {area:8.4f} | {ms:10.3f}")
    print(f"median planning time over all cases: {np.median(times):.3f} ms per profile")


if __name__ == "__main__":
    main()
