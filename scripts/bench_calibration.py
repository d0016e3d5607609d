"""Benchmark of the hand-eye calibration (bimadapt.sense.handeye) against issue 18's targets.

Protocol: 20 seeded cells (held-out seeds 1000-1019; seeds 0-19 were used while developing), each
with a true hand-eye transform that differs from the dissertation cell's believed one by a random
error of up to 2 mm and 1 deg (magnitudes uniform, directions random); the sphere d=50 at
(1500, 0, 300) mm; 30 flange poses from the default plan (bimadapt.sense.handeye_plan); the
Gocator 2350's range noise (0.02 mm); the robot's repeatability on every recorded flange pose:
0.03 mm / 0.01 deg 1-sigma per axis ("realistic", the bench's condition), and for context 0 / 0
("ideal robot") and 0.03 mm / 0 deg ("translation jitter only"). Printed per condition: p50 and
p95 of the translation error (mm) and the rotation error (deg) of the recovered hand-eye
transform against the truth, the p95 of the error "at the work" (the largest displacement the
remaining error causes at points of the field of view, x in +-80 mm, z in 400..600 mm), the share
of seeds whose per-axis errors lie within 2 of the stated sigmas, and the CPU time per calibration.
Target (issue 18): p95 <= 0.01 mm and <= 0.005 deg in the realistic condition.

    .venv/bin/python scripts/bench_calibration.py [--seeds 20] [--artefact sphere:d=50] [--weighting gls|ols]
        [--bound] [--json out.json]

``--bound`` prints what the robot's repeatability alone allows: the Cramer-Rao bound of the plan
(bimadapt.sense.handeye.plan_bound: the linearised covariance of the best unbiased estimate from
these profiles, the sensor noise and the repeatability on every pose) for 30 poses and more, and a
bound that holds for ANY plan and artefact: even a perfect measurement of every pose's sensor pose
leaves the hand-eye error at the mean of the poses' repeatability errors, 1-sigma 0.03 mm / sqrt(n)
and 0.01 deg / sqrt(n) per axis, so the p95 of its norm is sqrt(chi2_3(0.95)) = 2.80 times that.
A condition "robot noise only" (no sensor noise) is the Monte Carlo of the same.

``--specimens`` then runs the five specimen-realistic cases of ``bimadapt bench`` twice: with the
bench's fixed hand-eye error (0.05 mm / 0.02 deg, random directions) and with that error replaced
by the residual error of a realistic calibration from above (specimen i: held-out seed 1000+i's
actual error transform, translation and rotation together, as the calibrated cell would have it),
and prints the plan's mean position and orientation error against the truth (target: <= 0.08 mm
and <= 0.8 deg on all five).
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

from bimadapt.frames import invert
from bimadapt.model.cell import default_cell
from bimadapt.sense.artefact import Sphere, parse_artefact
from bimadapt.sense.handeye import CalibrationRefused, HandEyeOptions, calibrate_hand_eye, hand_eye_error, plan_bound
from bimadapt.sense.handeye_plan import plan_poses
from bimadapt.sense.handeye_sim import DEFAULT_AT, artefact_pose, artefact_profiles, flange_poses, simulate_calibration

HELD_OUT = 1000
CONDITIONS = {"realistic": (0.03, 0.01, 1.0), "robot noise only": (0.03, 0.01, 0.0),
              "translation jitter only": (0.03, 0.0, 1.0), "ideal robot": (0.0, 0.0, 1.0)}
"""name: (repeatability mm, deg, sensor noise scale)."""
CHI3_95 = 2.7955
"""sqrt of the chi-square (3 degrees of freedom) 95 % quantile: p95 of a 3-D Gaussian's norm / sigma."""
WORK = np.array([[x, 0.0, z, 1.0] for x in (-80.0, 0.0, 80.0) for z in (400.0, 500.0, 600.0)])


def calibration_errors(seeds, pose_sigma_mm, pose_sigma_deg, n_poses=30, noise_scale=1.0, artefact=Sphere(50.0),
                       weighting="gls"):
    cell = default_cell()
    sphere = artefact
    rows = []
    for seed in seeds:
        sim = simulate_calibration(cell, sphere, DEFAULT_AT, n_poses=n_poses, seed=seed, hand_eye_error=None,
                                   pose_sigma_mm=pose_sigma_mm, pose_sigma_deg=pose_sigma_deg, noise_scale=noise_scale)
        Tbf, T_b = flange_poses(sim.scan)
        rough = sim.scan.meta["calibration"].get("T_base_artefact")
        c0 = time.process_time()
        try:
            opts = HandEyeOptions(sensor_sigma_mm=max(0.02 * noise_scale, 1e-3), pose_sigma_mm=pose_sigma_mm,
                                  pose_sigma_deg=pose_sigma_deg, weighting=weighting)
            res = calibrate_hand_eye(Tbf, [sim.scan.profile(i) for i in range(sim.scan.n_profiles)], T_b, sphere,
                                     opts, T_base_artefact=None if rough is None else np.array(rough))
        except CalibrationRefused as e:
            rows.append({"seed": seed, "refused": str(e)})
            continue
        cpu = time.process_time() - c0
        mm, deg = hand_eye_error(res.T_flange_sensor, sim.T_flange_sensor_true)
        D = invert(sim.T_flange_sensor_true) @ res.T_flange_sensor
        work = float(np.linalg.norm((WORK @ D.T)[:, :3] - WORK[:, :3], axis=1).max())
        dt = res.T_flange_sensor[:3, 3] - sim.T_flange_sensor_true[:3, 3]
        from scipy.spatial.transform import Rotation

        dw = np.degrees(Rotation.from_matrix(res.T_flange_sensor[:3, :3] @ sim.T_flange_sensor_true[:3, :3].T).as_rotvec())
        within = bool(np.all(np.abs(dt) <= 2 * res.sigma_mm) and np.all(np.abs(dw) <= 2 * res.sigma_deg))
        e0 = hand_eye_error(T_b, sim.T_flange_sensor_true)
        rows.append({"seed": seed, "error_mm": mm, "error_deg": deg, "work_mm": work, "within_2sigma": within,
                     "initial_mm": e0[0], "initial_deg": e0[1], "sigma_mm": res.sigma_mm.tolist(),
                     "sigma_deg": res.sigma_deg.tolist(), "condition": res.condition_number,
                     "rms_mm": res.residual_rms_mm, "cpu_s": cpu, "D": D.tolist()})
    return rows


def summarise(rows):
    ok = [r for r in rows if "error_mm" in r]
    a = {k: np.array([r[k] for r in ok]) for k in ("error_mm", "error_deg", "work_mm", "cpu_s", "condition")}
    return {"n": len(rows), "refused": len(rows) - len(ok),
            "p50_mm": float(np.percentile(a["error_mm"], 50)), "p95_mm": float(np.percentile(a["error_mm"], 95)),
            "p50_deg": float(np.percentile(a["error_deg"], 50)), "p95_deg": float(np.percentile(a["error_deg"], 95)),
            "p95_work_mm": float(np.percentile(a["work_mm"], 95)),
            "within_2sigma": float(np.mean([r["within_2sigma"] for r in ok])),
            "condition_max": float(a["condition"].max()), "cpu_s_median": float(np.median(a["cpu_s"]))}


def specimens(rows):
    """Plan errors of the five specimen-realistic cases: with the bench's own fixed hand-eye error,
    and with the residual error of a calibration instead (specimen i gets held-out seed i's).

    The calibrated variant simulates with the bench's realistic condition less its hand-eye error
    (repeatability jitter kept) and records every pose as T_true_sensor @ D, D = the calibrated
    mount's error in the sensor frame, inv(T_true) @ T_estimated: what a robot with that mount
    records. The perception's pose sigma is the calibration's stated sigma with the repeatability.
    """
    import dataclasses

    from bimadapt import bench
    from bimadapt.demo import ROOT
    from bimadapt.sense import simulate as S
    from bimadapt.sense.scanfile import Scan

    name = "realistic-without-hand-eye"
    S.CONDITIONS[name] = S.REALISTIC.with_(name=name, hand_eye_mm=0.0, hand_eye_deg=0.0)
    good = [r for r in rows if "D" in r]
    out = []
    cases = [c for c in bench.cases(ROOT) if c.name.startswith("specimen-realistic/")]
    for i, case in enumerate(cases):
        rec = bench.run_case(case)
        out.append({"case": case.name, "condition": "realistic (bench: 0.05 mm / 0.02 deg)",
                    "plan_position_mean_mm": rec["plan_position_mean_mm"],
                    "plan_orientation_mean_deg": rec["plan_orientation_mean_deg"]})
        r = good[i % len(good)]
        D = np.array(r["D"])
        sim_case = dataclasses.replace(case, condition=name)
        scene, joint, spec, run = bench._simulate(sim_case)
        sc = run.sim.scan
        scan = Scan(poses=sc.poses @ D, points=sc.points, offsets=sc.offsets, meta=sc.meta, labels=sc.labels)
        cond = run.sim.conditions.with_(hand_eye_mm=float(np.sqrt(np.mean(np.square(r["sigma_mm"])))),
                                        hand_eye_deg=float(np.sqrt(np.mean(np.square(r["sigma_deg"])))))
        run = dataclasses.replace(run, sim=dataclasses.replace(run.sim, scan=scan, conditions=cond))
        rec2 = bench.run_case(sim_case, simulated=(scene, joint, spec, run))
        out.append({"case": case.name, "condition": f"calibrated (seed {r['seed']}: {r['error_mm']:.4f} mm / "
                                                     f"{r['error_deg']:.4f} deg, at the work {r['work_mm']:.4f} mm)",
                    "plan_position_mean_mm": rec2["plan_position_mean_mm"],
                    "plan_orientation_mean_deg": rec2["plan_orientation_mean_deg"]})
        for o in out[-2:]:
            print(f"  {o['case']:32s} plan position mean {o['plan_position_mean_mm']:.4f} mm, orientation mean "
                  f"{o['plan_orientation_mean_deg']:.3f} deg   {o['condition']}", flush=True)
    return out


def bounds(artefact, poses=(30, 60, 100, 200), rng=np.random.default_rng(0)):
    """The plan's Cramer-Rao bound (realistic noise, and robot noise alone) and the plan-free bound."""
    cell = default_cell()
    T_b = cell.sensor.T_flange_sensor
    Ta = artefact_pose(DEFAULT_AT)
    out = []
    for n in poses:
        plan = plan_poses(Ta, artefact, cell.sensor.spec, T_b, n)
        profiles = artefact_profiles(artefact, Ta, plan.T_base_sensor, cell.sensor.spec)
        for label, opts in (("realistic", HandEyeOptions()), ("robot noise only", HandEyeOptions(sensor_sigma_mm=1e-6))):
            C = plan_bound(plan.T_base_flange, profiles, T_b, artefact, Ta, opts)
            p95 = [float(np.percentile(np.linalg.norm(rng.multivariate_normal(np.zeros(3), C[a:a + 3, a:a + 3], 20000),
                                                      axis=1), 95)) for a in (0, 3)]
            out.append({"poses": n, "noise": label, "sigma_mm": np.sqrt(np.diag(C)[:3]).tolist(),
                        "sigma_deg": np.sqrt(np.diag(C)[3:6]).tolist(), "p95_mm": p95[0], "p95_deg": p95[1],
                        "any_plan_p95_mm": CHI3_95 * 0.03 / np.sqrt(n), "any_plan_p95_deg": CHI3_95 * 0.01 / np.sqrt(n)})
            o = out[-1]
            print(f"  {n:3d} poses, {label:16s}: plan's bound sigma {np.round(o['sigma_mm'], 4)} mm "
                  f"{np.round(o['sigma_deg'], 4)} deg, p95 {o['p95_mm']:.4f} mm / {o['p95_deg']:.4f} deg; "
                  f"any plan >= {o['any_plan_p95_mm']:.4f} mm / {o['any_plan_p95_deg']:.4f} deg", flush=True)
    n_mm = int(np.ceil((CHI3_95 * 0.03 / 0.01) ** 2))
    n_deg = int(np.ceil((CHI3_95 * 0.01 / 0.005) ** 2))
    print(f"  any plan and artefact: p95 <= 0.01 mm needs >= {n_mm} poses, <= 0.005 deg >= {n_deg} poses "
          "(0.03 mm / 0.01 deg repeatability; a perfect view of every pose)")
    return {"plans": out, "poses_needed_mm": n_mm, "poses_needed_deg": n_deg}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--json", default=None)
    ap.add_argument("--specimens", action="store_true", help="also the five specimen-realistic plans")
    ap.add_argument("--realistic-only", action="store_true", help="skip the context conditions")
    ap.add_argument("--artefact", default="sphere:d=50", help="sphere:d=50, step:h=20 or plate:d=30,t=10")
    ap.add_argument("--weighting", default="gls", choices=("gls", "ols"))
    ap.add_argument("--bound", action="store_true", help="print the Cramer-Rao bounds first")
    ap.add_argument("--poses", type=int, default=30, help="flange poses per calibration (target: <= 30)")
    args = ap.parse_args(argv)
    artefact = parse_artefact(args.artefact)
    print(f"load average {os.getloadavg()[0]:.1f} (times are CPU seconds of this process); {artefact.spec}, "
          f"{args.weighting}")
    seeds = range(HELD_OUT, HELD_OUT + args.seeds)
    report = {}
    if args.bound:
        print("bounds (the bench's plan at the nominal truth):")
        report["bounds"] = bounds(artefact)
    for cname, (mm, deg, noise) in CONDITIONS.items():
        if args.realistic_only and cname != "realistic":
            continue
        rows = calibration_errors(seeds, mm, deg, n_poses=args.poses, noise_scale=noise, artefact=artefact,
                                  weighting=args.weighting)
        s = summarise(rows)
        report[cname] = {"summary": s, "rows": rows}
        print(f"{cname:24s} n={s['n']} refused={s['refused']}  p50 {s['p50_mm']:.4f} mm / {s['p50_deg']:.5f} deg  "
              f"p95 {s['p95_mm']:.4f} mm / {s['p95_deg']:.5f} deg  at the work p95 {s['p95_work_mm']:.4f} mm  "
              f"within 2 sigma {100 * s['within_2sigma']:.0f} %  cond <= {s['condition_max']:.1f}  "
              f"cpu {s['cpu_s_median']:.2f} s", flush=True)
    r = report["realistic"]["summary"]
    met = r["p95_mm"] <= 0.01 and r["p95_deg"] <= 0.005
    print(f"target p95 <= 0.01 mm and <= 0.005 deg (realistic, {args.poses} poses): {'met' if met else 'NOT met'}")
    if args.specimens:
        print("specimens: the bench's hand-eye error vs a calibration's residual error (realistic calibration)")
        report["specimens"] = specimens(report["realistic"]["rows"])
    if args.json:
        with open(args.json, "w") as f:
            json.dump(report, f, indent=1, default=float)


if __name__ == "__main__":
    main()
