"""Benchmark of the hand-eye calibration (bimadapt.sense.handeye) against issue 18's targets.

Protocol: 20 seeded cells (held-out seeds 3000-3019; seeds 0-19 and the former held-out 1000-1019
were used while developing), each
with a true hand-eye transform that differs from the dissertation cell's believed one by a random
error of up to 2 mm and 1 deg (magnitudes uniform, directions random); the artefact (default the
plate d=30, t=10 of the CLI) at (1500, 0, 300) mm; 30 flange poses from the default plan (bimadapt.sense.handeye_plan); the
Gocator 2350's range noise (0.02 mm); the robot's repeatability on every recorded flange pose:
0.03 mm / 0.01 deg ("realistic", the issue's condition), and for context 0 / 0 ("ideal robot") and
0.03 mm / 0 deg ("translation jitter only"). ``--reading iso`` (the default) reads these figures as
a datasheet's ISO 9283 pose repeatability (RP_l, RP_a,b,c), i.e. a 1-sigma per axis of 0.0083 mm /
0.0033 deg (bimadapt.hardware.repeatability); ``--reading sigma`` as a 1-sigma per axis (the
reading of the first measurements). Printed per condition: p50 and
p95 of the translation error (mm) and the rotation error (deg) of the recovered hand-eye
transform against the truth, the p95 of the error "at the work" (the largest displacement the
remaining error causes at points of the field of view, x in +-80 mm, z in 400..600 mm), the share
of seeds whose per-axis errors lie within 2 of the stated sigmas, and the CPU time per calibration.
Target (issue 18): p95 <= 0.01 mm and <= 0.005 deg in the realistic condition.

    .venv/bin/python scripts/bench_calibration.py [--seeds 20] [--dev|--consulted] [--artefact sphere:d=50] [--weighting gls|ols]
        [--reading iso|sigma] [--plan spread|optimal] [--criterion target|translation] [--sensor-noise beam|normal]
        [--max-points 200] [--candidates 600] [--bound [--bound-poses 30,60,100]] [--json out.json]

``--dev`` runs the development seeds 0.. instead (tune on those; report the held-out ones).

``--plan optimal`` scans from the information-optimal plan (bimadapt.sense.handeye_plan.optimal_plan:
greedy target-weighted A-optimal selection from 600 (``--candidates``) candidate views, made once at the
believed mount, the same for every seed; the default); ``spread`` the fixed spread of plan_poses.

``--bound`` prints what the robot's repeatability alone allows: the Cramer-Rao bound of the plan
(bimadapt.sense.handeye.plan_bound: the linearised covariance of the best unbiased estimate from
these profiles, the sensor noise and the repeatability on every pose) for 30 poses and more, and a
bound that holds for ANY plan and artefact: even a perfect measurement of every pose's sensor pose
leaves the hand-eye error at the mean of the poses' repeatability errors mapped through the mount:
a flange error (jt, jr) moves the sensor by v = jt + jr x t0 (t0 the mount's offset, 125 mm) and
w = jr, so the bound is cov(v) = (sigma_t^2 I + sigma_r^2 [t0]x [t0]x^T) / n, cov(w) = sigma_r^2 I / n
(its p95 by a seeded Monte Carlo of the norm).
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
import dataclasses
import json
import os
import time

import numpy as np

from bimadapt.defaults import CALIBRATION_ARTEFACT
from bimadapt.frames import invert
from bimadapt.hardware.repeatability import Repeatability
from bimadapt.model.cell import default_cell
from bimadapt.sense.artefact import Sphere, parse_artefact
from bimadapt.sense.handeye import (
    CalibrationRefused,
    HandEyeOptions,
    calibrate_hand_eye,
    condition_number,
    hand_eye_error,
    plan_bound,
)
from bimadapt.sense.handeye_plan import optimal_plan, plan_poses
from bimadapt.sense.handeye_sim import DEFAULT_AT, artefact_pose, artefact_profiles, flange_poses, simulate_calibration

HELD_OUT = 3000
CONSULTED = 1000
DEV = 0
"""Development seeds (``--dev``: DEV.. DEV + seeds - 1): tune on these, report HELD_OUT. Seeds
1000.. (``--consulted``) were the held-out set of sessions 4-6; several settings were compared on
them, so they count as development seeds now."""
CONDITIONS = {"realistic": (0.03, 0.01, 1.0), "robot noise only": (0.03, 0.01, 0.0),
              "translation jitter only": (0.03, 0.0, 1.0), "ideal robot": (0.0, 0.0, 1.0)}
"""name: (repeatability mm, deg, sensor noise scale)."""
WORK = np.array([[x, 0.0, z, 1.0] for x in (-80.0, 0.0, 80.0) for z in (400.0, 500.0, 600.0)])


def sigmas(mm, deg, reading):
    """Per-axis 1-sigma (mm, deg) of repeatability figures under a reading ('iso' or 'sigma')."""
    if reading == "sigma":
        return mm, deg
    rp = Repeatability(mm, deg)
    return rp.sigma_mm, rp.sigma_deg


def plan_flange_poses(artefact, n_poses, plan="spread", options=None, candidates=600, criterion="target"):
    """(P, 4, 4) the commanded flange poses of a plan at the default place, for the default cell."""
    cell = default_cell()
    Ta = artefact_pose(DEFAULT_AT)
    if plan == "optimal":
        return optimal_plan(Ta, artefact, cell, n_poses, candidates=candidates, options=options,
                            criterion=criterion).plan.T_base_flange
    return plan_poses(Ta, artefact, cell.sensor.spec, cell.sensor.T_flange_sensor, n_poses).T_base_flange


def calibration_errors(seeds, pose_sigma_mm, pose_sigma_deg, n_poses=30, noise_scale=1.0, artefact=Sphere(50.0),
                       weighting="gls", T_base_flange=None, max_points=HandEyeOptions.max_points, sensor_noise="normal"):
    cell = default_cell()
    sphere = artefact
    rows = []
    for seed in seeds:
        sim = simulate_calibration(cell, sphere, DEFAULT_AT, n_poses=n_poses, seed=seed, hand_eye_error=None,
                                   pose_sigma_mm=pose_sigma_mm, pose_sigma_deg=pose_sigma_deg, noise_scale=noise_scale,
                                   T_base_flange=T_base_flange)
        Tbf, T_b = flange_poses(sim.scan)
        rough = sim.scan.meta["calibration"].get("T_base_artefact")
        c0 = time.process_time()
        try:
            opts = HandEyeOptions(sensor_sigma_mm=max(0.02 * noise_scale, 1e-3), pose_sigma_mm=pose_sigma_mm,
                                  pose_sigma_deg=pose_sigma_deg, weighting=weighting, max_points=max_points,
                                  sensor_noise=sensor_noise)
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
        z = np.concatenate([dt / res.sigma_mm, dw / res.sigma_deg])  # per-axis error in stated sigmas
        within = bool(np.all(np.abs(z) <= 2))
        e0 = hand_eye_error(T_b, sim.T_flange_sensor_true)
        rows.append({"seed": seed, "error_mm": mm, "error_deg": deg, "work_mm": work, "within_2sigma": within, "z": z.tolist(),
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
            "z_rms": np.sqrt(np.mean(np.square([r["z"] for r in ok]), axis=0)).tolist(),
            "within_2sigma_per_axis": np.mean(np.abs([r["z"] for r in ok]) <= 2, axis=0).tolist(),
            "condition_max": float(a["condition"].max()), "cpu_s_median": float(np.median(a["cpu_s"]))}


def specimens(rows, pose_sigma=None):
    """Plan errors of the five specimen-realistic cases: with the bench's own fixed hand-eye error,
    and with the residual error of a calibration instead (specimen i gets held-out seed i's).

    The calibrated variant simulates with the bench's realistic condition less its hand-eye error
    (repeatability jitter kept) and records every pose as T_true_sensor @ D, D = the calibrated
    mount's error in the sensor frame, inv(T_true) @ T_estimated: what a robot with that mount
    records. The perception's pose sigma is the calibration's stated sigma with the repeatability.
    pose_sigma : (mm, deg) the scans' repeatability jitter per axis in the calibrated variant (the
    reading's; None: the bench's realistic 0.03 mm / 0.01 deg).
    """
    import dataclasses

    from bimadapt import bench
    from bimadapt.demo import ROOT
    from bimadapt.sense import simulate as S
    from bimadapt.sense.scanfile import Scan

    name = "realistic-without-hand-eye"
    jitter = {} if pose_sigma is None else {"pose_sigma_mm": pose_sigma[0], "pose_sigma_deg": pose_sigma[1]}
    S.CONDITIONS[name] = S.REALISTIC.with_(name=name, hand_eye_mm=0.0, hand_eye_deg=0.0, **jitter)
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


def base_registration_errors(seeds, placements=4, centre_sigma_mm=0.02):
    """Base-to-base registration (bimadapt.sense.base_registration.register_bases) over seeded
    cells: robot b's base 2.4 m across from a's, turned ~180 deg about z (+-5 deg and +-50 mm drawn
    per seed); the sphere at ``placements`` places drawn in a 600 x 600 x 300 mm box between them,
    its centre measured by each robot with Gaussian noise ``centre_sigma_mm`` per axis. Returns the
    p50 / p95 of the translation (mm, at b's origin) and rotation (deg) error, the p95 of the largest
    error at the box's corners ("at the work") and the share within 2 stated sigmas."""
    from bimadapt.frames import pose_from_xyzabc, transform_points
    from bimadapt.sense.base_registration import register_bases

    mm, deg, within, work = [], [], [], []
    for seed in seeds:
        rng = np.random.default_rng(seed)
        T = pose_from_xyzabc(*(np.array([2400.0, 0, 0]) + rng.normal(scale=50.0, size=3)),
                             *rng.normal(scale=[1.0, 1.0, 5.0]) + (0.0, 0.0, 180.0))
        a = np.array([1200.0, 0.0, 300.0]) + rng.uniform(-1, 1, (placements, 3)) * (300.0, 300.0, 150.0)
        b = transform_points(invert(T), a)
        reg = register_bases(a + rng.normal(scale=centre_sigma_mm, size=a.shape),
                             b + rng.normal(scale=centre_sigma_mm, size=b.shape), sigma_mm=centre_sigma_mm)
        e_mm, e_deg = hand_eye_error(reg.T_a_b, T)
        # at the work: the largest displacement of the box's corners mapped from b into a
        box = np.array([[1200.0 + x, y, 300.0 + z] for x in (-300, 300) for y in (-300, 300) for z in (-150, 150)])
        bw = transform_points(invert(T), box)
        work.append(float(np.linalg.norm(transform_points(reg.T_a_b, bw) - box, axis=1).max()))
        mm.append(e_mm)
        deg.append(e_deg)
        dt = reg.T_a_b[:3, 3] - T[:3, 3]
        within.append(bool(np.all(np.abs(dt) <= 2 * reg.sigma_mm)))
    return {"placements": placements, "centre_sigma_mm": centre_sigma_mm,
            "p50_mm": float(np.percentile(mm, 50)), "p95_mm": float(np.percentile(mm, 95)),
            "p50_deg": float(np.percentile(deg, 50)), "p95_deg": float(np.percentile(deg, 95)),
            "p95_work_mm": float(np.percentile(work, 95)), "within_2sigma_translation": float(np.mean(within))}


def perfect_view_bound(n, sigma_mm, sigma_deg, t0, rng):
    """p95 (mm, deg) of the hand-eye error when every pose's sensor pose were seen exactly (module
    docstring): no plan or artefact does better."""
    K = np.array([[0, -t0[2], t0[1]], [t0[2], 0, -t0[0]], [-t0[1], t0[0], 0]])
    sr = np.radians(sigma_deg)
    Cv = (sigma_mm**2 * np.eye(3) + sr**2 * K @ K.T) / n
    v = rng.multivariate_normal(np.zeros(3), Cv, 20000)
    w = rng.normal(scale=sigma_deg / np.sqrt(n), size=(20000, 3))
    return float(np.percentile(np.linalg.norm(v, axis=1), 95)), float(np.percentile(np.linalg.norm(w, axis=1), 95))


def bounds(artefact, reading="iso", plan="spread", poses=(30, 60, 100), max_points=HandEyeOptions.max_points, rng=None, criterion="target",
           candidates=600, sensor_noise="normal"):
    """The plan's Cramer-Rao bound (realistic noise, and robot noise alone) and the plan-free bound."""
    rng = np.random.default_rng(0) if rng is None else rng
    cell = default_cell()
    T_b = cell.sensor.T_flange_sensor
    Ta = artefact_pose(DEFAULT_AT)
    mm, deg = sigmas(0.03, 0.01, reading)
    base = HandEyeOptions(sensor_sigma_mm=cell.sensor.spec.sigma_range_mm, pose_sigma_mm=mm, pose_sigma_deg=deg,
                          max_points=max_points, sensor_noise=sensor_noise)
    out = []
    for n in poses:
        for label, opts in (("realistic", base), ("robot noise only", dataclasses.replace(base, sensor_sigma_mm=1e-6))):
            if plan == "optimal":
                op = optimal_plan(Ta, artefact, cell, n, candidates=candidates, options=opts, criterion=criterion)
                Tbf, Tbs, cond_extra = op.plan.T_base_flange, op.plan.T_base_sensor, f" ({op.seen} usable candidates)"
            else:
                pl = plan_poses(Ta, artefact, cell.sensor.spec, T_b, n)
                Tbf, Tbs, cond_extra = pl.T_base_flange, pl.T_base_sensor, ""
            profiles = artefact_profiles(artefact, Ta, Tbs, cell.sensor.spec)
            C = plan_bound(Tbf, profiles, T_b, artefact, Ta, opts)
            cond = condition_number(Tbf, profiles, T_b, artefact, Ta)
            p95 = [float(np.percentile(np.linalg.norm(rng.multivariate_normal(np.zeros(3), C[a:a + 3, a:a + 3], 20000),
                                                      axis=1), 95)) for a in (0, 3)]
            pv = perfect_view_bound(n, mm, deg, T_b[:3, 3], rng)
            out.append({"poses": n, "noise": label, "plan": plan, "sigma_mm": np.sqrt(np.diag(C)[:3]).tolist(),
                        "sigma_deg": np.sqrt(np.diag(C)[3:6]).tolist(), "p95_mm": p95[0], "p95_deg": p95[1],
                        "condition": cond, "any_plan_p95_mm": pv[0], "any_plan_p95_deg": pv[1]})
            o = out[-1]
            print(f"  {n:3d} poses, {label:16s}: plan's bound sigma {np.round(o['sigma_mm'], 4)} mm "
                  f"{np.round(o['sigma_deg'], 4)} deg, p95 {o['p95_mm']:.4f} mm / {o['p95_deg']:.4f} deg, condition "
                  f"{cond:.1f}{cond_extra}; any plan >= {pv[0]:.4f} mm / {pv[1]:.4f} deg", flush=True)
    return {"plans": out, "per_axis_sigma": [mm, deg]}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--dev", action="store_true", help="the development seeds (0..) instead of the held-out 3000..")
    ap.add_argument("--consulted", action="store_true", help="seeds 1000.., the former held-out set")
    ap.add_argument("--json", default=None)
    ap.add_argument("--specimens", action="store_true", help="also the five specimen-realistic plans")
    ap.add_argument("--realistic-only", action="store_true", help="skip the context conditions")
    ap.add_argument("--artefact", default=CALIBRATION_ARTEFACT,
                    help=f"sphere:d=50, step:h=20 or plate:d=30,t=10 (default {CALIBRATION_ARTEFACT}, as the CLI's)")
    ap.add_argument("--weighting", default="gls", choices=("gls", "ols"))
    ap.add_argument("--bound", action="store_true", help="print the Cramer-Rao bounds first")
    ap.add_argument("--poses", type=int, default=30, help="flange poses per calibration (target: <= 30)")
    ap.add_argument("--reading", default="iso", choices=("iso", "sigma"),
                    help="0.03 mm / 0.01 deg as ISO 9283 repeatability (default) or as a 1-sigma per axis")
    ap.add_argument("--plan", default="optimal", choices=("spread", "optimal"), help="default optimal, as the CLI's")
    ap.add_argument("--max-points", type=int, default=HandEyeOptions.max_points, help="points kept per profile (HandEyeOptions.max_points)")
    ap.add_argument("--candidates", type=int, default=600, help="candidate views of the optimal plan")
    ap.add_argument("--criterion", default="target", choices=("target", "translation"),
                    help="the optimal plan's criterion (bimadapt.sense.handeye_plan.CRITERIA)")
    ap.add_argument("--bases", action="store_true", help="also the base-to-base registration (sense.base_registration)")
    ap.add_argument("--bases-only", action="store_true", help="with --bases: only that")
    ap.add_argument("--sensor-noise", default="normal", choices=("beam", "normal"),
                    help="the estimator's range-noise model (HandEyeOptions.sensor_noise)")
    ap.add_argument("--bound-poses", default="30,60,100", help="pose counts of --bound")
    args = ap.parse_args(argv)
    artefact = parse_artefact(args.artefact)
    mm0, deg0 = sigmas(0.03, 0.01, args.reading)
    print(f"load average {os.getloadavg()[0]:.1f} (times are CPU seconds of this process); {artefact.spec}, "
          f"{args.weighting}, {args.plan} plan, repeatability 0.03 mm / 0.01 deg read as "
          f"{'ISO 9283' if args.reading == 'iso' else '1-sigma per axis'}: 1-sigma {mm0:.4f} mm / {deg0:.4f} deg per axis")
    first = DEV if args.dev else CONSULTED if args.consulted else HELD_OUT
    seeds = range(first, first + args.seeds)
    print(f"seeds {first}..{first + args.seeds - 1} ({'held-out' if first == HELD_OUT else 'development'})")
    report = {"reading": args.reading, "plan": args.plan, "criterion": args.criterion, "sensor_noise": args.sensor_noise, "per_axis_sigma": [mm0, deg0],
              "seeds": [first, first + args.seeds - 1]}
    if args.bases:
        for k, sig in ((3, 0.02), (4, 0.02), (6, 0.02), (4, 0.05)):
            b = base_registration_errors(seeds, k, sig)
            report.setdefault("bases", []).append(b)
            print(f"base registration, {k} placements, centres 1-sigma {sig} mm per axis: p50 {b['p50_mm']:.4f} mm / "
                  f"{b['p50_deg']:.5f} deg, p95 {b['p95_mm']:.4f} mm / {b['p95_deg']:.5f} deg (at b's origin), at the work p95 "
                  f"{b['p95_work_mm']:.4f} mm, translation within "
                  f"2 stated sigma {100 * b['within_2sigma_translation']:.0f} %", flush=True)
        if args.bases_only:
            return
    if args.bound:
        print("bounds (the plan at the nominal truth):")
        report["bounds"] = bounds(artefact, args.reading, args.plan, tuple(int(v) for v in args.bound_poses.split(",")),
                                  max_points=args.max_points, criterion=args.criterion, candidates=args.candidates,
                                  sensor_noise=args.sensor_noise)
    Tbf = None
    if args.plan == "optimal":
        c0 = time.process_time()
        Tbf = plan_flange_poses(artefact, args.poses, "optimal",
                                HandEyeOptions(pose_sigma_mm=mm0, pose_sigma_deg=deg0, max_points=args.max_points,
                                               sensor_noise=args.sensor_noise),
                                args.candidates, args.criterion)
        print(f"optimal plan of {args.poses} poses: {time.process_time() - c0:.1f} s CPU")
    for cname, (mm, deg, noise) in CONDITIONS.items():
        if args.realistic_only and cname != "realistic":
            continue
        mm, deg = sigmas(mm, deg, args.reading)
        rows = calibration_errors(seeds, mm, deg, n_poses=args.poses, noise_scale=noise, artefact=artefact,
                                  weighting=args.weighting, T_base_flange=Tbf, max_points=args.max_points,
                                  sensor_noise=args.sensor_noise)
        s = summarise(rows)
        report[cname] = {"summary": s, "rows": rows}
        print(f"{cname:24s} n={s['n']} refused={s['refused']}  p50 {s['p50_mm']:.4f} mm / {s['p50_deg']:.5f} deg  "
              f"p95 {s['p95_mm']:.4f} mm / {s['p95_deg']:.5f} deg  at the work p95 {s['p95_work_mm']:.4f} mm  "
              f"within 2 sigma {100 * s['within_2sigma']:.0f} %  cond <= {s['condition_max']:.1f}  "
              f"cpu {s['cpu_s_median']:.2f} s", flush=True)
        print(f"{'':24s} per axis (x, y, z mm; x, y, z deg): RMS error / stated sigma "
              f"{', '.join(f'{v:.2f}' for v in s['z_rms'])}; within 2 sigma "
              f"{', '.join(f'{100 * v:.0f}' for v in s['within_2sigma_per_axis'])} % (a true sigma: 1.0 and 95 %; "
              "all six at once 76 % if independent)", flush=True)
    r = report["realistic"]["summary"]
    met = r["p95_mm"] <= 0.01 and r["p95_deg"] <= 0.005
    print(f"target p95 <= 0.01 mm and <= 0.005 deg (realistic, {args.poses} poses): {'met' if met else 'NOT met'}")
    if args.specimens:
        print("specimens: the bench's hand-eye error vs a calibration's residual error (realistic calibration)")
        report["specimens"] = specimens(report["realistic"]["rows"], (mm0, deg0))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(report, f, indent=1, default=float)


if __name__ == "__main__":
    main()
