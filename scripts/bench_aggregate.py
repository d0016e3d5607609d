"""Benchmark of the aggregation (plan/aggregate.py) on the field family of as-built joints
(bimadapt.sense.field): the aggregated joint that joint.csv holds against the per-profile
estimates it aggregates, for the default smoother (the weighted penalized spline, lam by GCV, with
the consistency outlier rule) and for the seed's route (Hampel identifier and a quadratic
Savitzky-Golay filter, AggregateOptions.savgol()).

Per joint (sample model x seed, Gocator 2350 at its standoff, the condition given): the gap-centre
error norm and the width error, mean absolute (mm), of the per-profile estimates (perception's), of
the default aggregation and of the savgol one, all at the SAME profiles: those perception fitted
(ok), the truth has, and both aggregations give a frame for in joint.csv. joint.csv holds the
aggregated frame and width of every profile of a planned segment, also where the waypoint is not ok
(a gap wider than the nozzle, a speed limit): so every joint counts, not only those the robot would
fill; ``n_ok`` is how many of the compared profiles are ok waypoints. ``bias_profile`` is the norm
of the per-profile error's mean (mm): what no smoothing along the joint can remove. Also the share
of profiles each route flags as outliers. Errors are in the robot's frame against the simulation's
truth. The held-out seeds are reported unless ``--dev``; nothing in the aggregation was tuned on
them.

Like with like (the realistic condition): every profile is measured from a sensor pose that is off
by the fixed hand-eye error E, common to all profiles (T_true = T_commanded J_i E,
sense/simulate.py), besides the robot's repeatability J_i, which differs from profile to profile.
No smoothing along the joint removes E's share, so the per-profile estimates and the aggregation
carry it alike. ``common_bias`` is its size at the gap centres, |b_i|, mean over the compared
profiles: b_i is where the joint moved by M_i = T_i E^-1 T_i^-1 (T_i the recorded pose) crosses
profile i's recorded scan plane, less the true centre c_i there; the
``_nb`` columns are the gap-centre errors against c_i + b_i, i.e. with that common share removed
from both (0 on the ideal condition, where E = I). The widths are not moved by a rigid error.

    .venv/bin/python scripts/bench_aggregate.py [--condition ideal|realistic] [--dev] [--models butt_square,...]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def run(model: str, seed: int, condition: str) -> dict:
    from bimadapt import load_model
    from bimadapt.pipeline import PerceptionOptions, perceive
    from bimadapt.plan.aggregate import AggregateOptions, aggregate
    from bimadapt.plan.perceived import from_perceived_joint
    from bimadapt.plan.planner import FillPlanOptions, plan_joint
    from bimadapt.sense.field import moved_scene, random_world_pose
    from bimadapt.sense.profiler import preset
    from bimadapt.sense.scenario import simulate_joint

    scene = moved_scene(load_model(str(ROOT / "ifc_samples" / f"{model}.ifc")), random_world_pose(seed))
    joint = next(iter(scene.joints.values()))
    spec = preset("gocator2350")
    r = simulate_joint(scene, joint, "field", spec, condition=condition, seed=seed)
    cond = r.sim.conditions
    opts = PerceptionOptions(sensor_pose_sigma_mm=float(np.hypot(cond.pose_sigma_mm, cond.hand_eye_mm)),
                             sensor_pose_sigma_deg=float(np.hypot(cond.pose_sigma_deg, cond.hand_eye_deg)))
    pj = perceive(scene, joint, r.sim.scan, spec=spec, options=opts)
    truth = r.truth
    pp = from_perceived_joint(pj, flag_uncertain=True)
    out = {"model": model, "seed": seed}
    c_true = truth.T_world_gap[:, :3, 3]
    plans = {}
    for key, o in (("default", AggregateOptions()), ("savgol", AggregateOptions.savgol())):
        t0 = time.process_time()
        plans[key] = plan_joint(pp, joint, options=FillPlanOptions(aggregate=o))
        out[f"cpu_ms_{key}"] = 1000.0 * (time.process_time() - t0)
        try:
            out[f"outliers_{key}"] = float(aggregate(pp, o).outliers.any(axis=1).mean())
        except ValueError:
            out[f"outliers_{key}"] = float("nan")
    # the same profiles for all three: fitted, in the truth, with an aggregated frame in joint.csv
    same = np.asarray(pj.ok, dtype=bool) & truth.valid
    for fp in plans.values():
        same &= np.all(np.isfinite(fp.T_world_gap[:, :3, 3]), axis=1) & np.isfinite(fp.width_mm)
    out["n"] = int(same.sum())
    out["n_ok"] = int((same & np.asarray(plans["default"].ok, dtype=bool)).sum())
    if not same.any():
        for k in ("pos_profile", "width_profile", "bias_profile", "pos_default", "width_default", "pos_savgol",
                  "width_savgol", "common_bias", "pos_profile_nb", "pos_default_nb", "pos_savgol_nb"):
            out[k] = float("nan")
        return out
    # the hand-eye error's share, common to every profile (module docstring)
    T = np.asarray(r.sim.scan.poses, dtype=np.float64)[same]
    Einv = np.linalg.inv(r.sim.T_hand_eye_error)
    c = c_true[same]
    c_h = np.concatenate([c, np.ones((len(c), 1))], axis=1)
    M = np.einsum("pij,jk,pkl->pil", T, Einv, np.linalg.inv(T))  # what the recorded poses make of a true point
    d = np.einsum("pij,pj->pi", M, c_h)[:, :3] - c
    # the profile sees where the moved joint crosses its recorded scan plane (normal: the sensor's y)
    g = np.einsum("pij,pj->pi", M[:, :3, :3], truth.T_world_gap[same, :3, 2])
    n_s = T[:, :3, 1]
    b = d - g * (np.einsum("pi,pi->p", n_s, d) / np.einsum("pi,pi->p", n_s, g))[:, None]
    out["common_bias"] = float(np.mean(np.linalg.norm(b, axis=1)))
    for key, fp in plans.items():
        out[f"pos_{key}"] = float(np.mean(np.linalg.norm(fp.T_world_gap[same, :3, 3] - c, axis=1)))
        out[f"pos_{key}_nb"] = float(np.mean(np.linalg.norm(fp.T_world_gap[same, :3, 3] - c - b, axis=1)))
        out[f"width_{key}"] = float(np.mean(np.abs(fp.width_mm - truth.width_mm)[same]))
    e = pj.geometry.centre[same] - c_true[same]
    out["pos_profile"] = float(np.mean(np.linalg.norm(e, axis=1)))
    out["pos_profile_nb"] = float(np.mean(np.linalg.norm(e - b, axis=1)))
    out["width_profile"] = float(np.mean(np.abs(pj.geometry.width_opening - truth.width_mm)[same]))
    # the mean error in each profile's true gap frame (lateral, normal, along): a bias along the joint
    local = np.einsum("pij,pi->pj", truth.T_world_gap[same, :3, :3], e)
    out["bias_profile"] = float(np.linalg.norm(local.mean(axis=0)))
    return out


def main():
    from bimadapt.sense.field import DEV_SEEDS, FIELD_MODELS, HELDOUT_SEEDS

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--condition", default="ideal")
    ap.add_argument("--dev", action="store_true", help="the development seeds instead of the held-out ones")
    ap.add_argument("--models", default=",".join(FIELD_MODELS))
    args = ap.parse_args()
    seeds = DEV_SEEDS if args.dev else HELDOUT_SEEDS
    cols = ("n", "n_ok", "pos_profile", "bias_profile", "pos_default", "pos_savgol", "common_bias", "pos_profile_nb",
            "pos_default_nb", "pos_savgol_nb", "width_profile", "width_default", "width_savgol", "outliers_default",
            "outliers_savgol")
    print(f"condition {args.condition}, {'development' if args.dev else 'held-out'} seeds {list(seeds)}; mm; "
          "every column at the same profiles (module docstring)")
    print(f"{'joint':28s} " + " ".join(f"{c:>15s}" for c in cols))
    rows = []
    for m in args.models.split(","):
        for sd in seeds:
            r = run(m, sd, args.condition)
            rows.append(r)
            print(f"{m + '/' + str(sd):28s} " + " ".join(f"{r[c]:15.4f}" for c in cols), flush=True)
    # over all profiles: each compared profile weighs once (a joint of 20 counts less than one of 100)
    n = np.array([r["n"] for r in rows], dtype=float)

    def pooled(c):
        v = np.array([r[c] for r in rows], dtype=float)
        k = np.isfinite(v) & (n > 0)
        return float(np.sum(v[k] * n[k]) / np.sum(n[k])) if k.any() else float("nan")

    total = {c: (float(sum(r[c] for r in rows)) if c in ("n", "n_ok") else pooled(c)) for c in cols}
    print(f"{'all profiles (n: sums)':28s} " + " ".join(f"{total[c]:15.4f}" for c in cols))
    print(f"{'mean per joint':28s} " + " ".join(f"{np.nanmean([r[c] for r in rows]):15.4f}" for c in cols))
    tol = 1e-4  # mm: a figure equal to its profiles' to 0.1 um is not worse
    worse = [f"{r['model']}/{r['seed']}" for r in rows
             if r["pos_default"] > r["pos_profile"] + tol or r["width_default"] > r["width_profile"] + tol]
    print(f"joints compared: {sum(1 for r in rows if r['n'] > 0)} of {len(rows)}")
    print("joints whose default aggregation is worse than its profiles (position or width):", worse or "none")
    worse_nb = [f"{r['model']}/{r['seed']}" for r in rows
                if r["pos_default_nb"] > r["pos_profile_nb"] + tol or r["width_default"] > r["width_profile"] + tol]
    print("the same, the common hand-eye share removed from both (_nb):", worse_nb or "none")


if __name__ == "__main__":
    main()
