"""``bimadapt bench``: the accuracy and speed benchmark of the modelling stage, on seeded data that
follows the dissertation's protocols (seed 3.6 and 4.4).

Cases (one record per case and method; all errors in the robot's frame, against the simulation's
ground truth):
- virtual-joint: the randomized virtual joint of 3.6.2.1, Hokuyo, 83 slices 250 mm below the sensor;
- physical-joint-replica: the same kind of joint (89 slices, 9 transition slices, 3.6.2.3) with a
  background board 51 mm behind it, where the seed's GRCSM failed (Table 3.5, max 72 mm);
- specimen/NAME and specimen-realistic/NAME: the five specimens of 4.4.3, Gocator at 500 mm,
  51 profiles, "ideal" and "realistic" conditions;
- specimen-background/NAME and specimen-cable/NAME: with a background 51 mm behind, and with a cable
  lying across the joint (not in the BIM).

Record keys are documented in README.md ("Benchmark"). The floor of the gap-centre error is that
of an ideal edge locator given the point spacing d: each edge found to +-d/2 (uniform), the centre
(the mean of two edges) to a triangular error of mean |e| = d/6.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from .frames import invert
from .match.methods import METHODS

from .sense.field import FIELD_MODELS, HELDOUT_SEEDS

SPECIMENS = ("straight", "left-right", "up-down", "roll", "narrow-wide")
MODEL_JOINTS = ("butt_square", "tee_square", "lap_square", "tee_flare", "lap_bevel", "door_casing_joint")
"""Sample models whose joints the bench perceives with the door-frame as-built (case family model/)."""
SILENT_POSITION_MM, SILENT_WIDTH_MM = 0.25, 0.3
"""A profile delivered as usable and not flagged uncertain, whose gap-centre error exceeds 0.25 mm or
whose width error exceeds 0.3 mm, is a silent error (issue 13's bound)."""
SLOW = {"seed-grcsm": 10, "mrcsm": 10, "cicp": 10, "icp": 15}
"""Baselines too slow for every profile run on a seeded subsample of this many profiles per case."""


@dataclass(frozen=True)
class Case:
    name: str
    condition: str
    model: str
    as_built: object
    sensor: str
    seed: int = 0
    plan: dict = field(default_factory=dict)
    extra_design_background: bool = False
    modifiers: tuple = ()
    world_pose_seed: int | None = None
    """The field family: the design (and so the as-built) moved to a seeded random world pose."""


def cases(root: Path, quick: bool = False) -> list[Case]:
    """The benchmark's cases, seeded. ``quick`` keeps one specimen per family."""
    spec_model = str(root / "ifc_samples" / "specimen_butt_joint.ifc")
    virt_model = str(root / "ifc_samples" / "virtual_butt_joint.ifc")
    hokuyo_plan = {"step_mm": 5.0, "standoff_mm": 250.0, "centred": True}
    out = [
        Case("virtual-joint", "ideal", virt_model, {"generator": "virtual-joint", "params": {"seed": 7}}, "hokuyo-urg04lx",
             seed=7, plan=hokuyo_plan),
        Case("physical-joint-replica", "ideal", virt_model,
             {"generator": "virtual-joint", "params": {"seed": 11, "options": {"n_slices": 89, "n_transitions": 9}},
              "modifiers": [{"type": "background", "distance_mm": 51.0}]},
             "hokuyo-urg04lx", seed=11, plan=hokuyo_plan, extra_design_background=True),
    ]
    names = SPECIMENS[:2] if quick else SPECIMENS
    for i, n in enumerate(names):
        out.append(Case(f"specimen/{n}", "ideal", spec_model, n, "gocator2350", seed=100 + i))
    for i, n in enumerate(names):
        out.append(Case(f"specimen-realistic/{n}", "realistic", spec_model, n, "gocator2350", seed=200 + i))
    for i, n in enumerate(names[:1] if quick else names):
        out.append(Case(f"specimen-background/{n}", "ideal", spec_model,
                        {"generator": n, "params": {"seed": 300 + i}, "modifiers": [{"type": "background", "distance_mm": 51.0}]},
                        "gocator2350", seed=300 + i, extra_design_background=True))
        out.append(Case(f"specimen-cable/{n}", "ideal", spec_model,
                        {"generator": n, "params": {"seed": 400 + i}, "modifiers": [{"type": "cable"}]},
                        "gocator2350", seed=400 + i))
    # the joint kinds of seed Table 3.1 beyond the butt specimens, as the models' own sections deviated
    # (the door-frame as-built), realistic condition: tee and lap corners lie on hidden faces
    models = MODEL_JOINTS[:2] if quick else MODEL_JOINTS
    for i, m in enumerate(models):
        out.append(Case(f"model/{m}", "realistic", str(root / "ifc_samples" / f"{m}.ifc"), "door-frame", "gocator2350",
                        seed=500 + i))
    seeds = HELDOUT_SEEDS[:1] if quick else HELDOUT_SEEDS
    out += field_cases(root, seeds)
    out += field_cases(root, seeds, condition="ideal", prefix="field-ideal")  # the aggregation's target
    return out


def field_cases(root: Path, seeds, condition: str = "realistic", prefix: str = "field") -> list[Case]:
    """The field family (bimadapt.sense.field) on each of its sample models, one case per seed:
    ``field/<model>/<seed>``, Gocator 2350 at 500 mm, at a random world pose. The bench runs the
    held-out seeds only (sense.field.HELDOUT_SEEDS); development runs pass DEV_SEEDS."""
    return [Case(f"{prefix}/{m}/{sd}", condition, str(root / "ifc_samples" / f"{m}.ifc"), "field", "gocator2350",
                 seed=int(sd), world_pose_seed=int(sd)) for m in FIELD_MODELS for sd in seeds]


def _design_scene(case: Case, scene, run_asbuilt):
    """The design as the robot knows it: the model, plus the background board when the BIM has it."""
    if not case.extra_design_background:
        return scene
    from .model.scene import Workpiece

    objs = dict(scene.objects)
    for k, role in run_asbuilt.roles.items():
        if role == "background" and k not in objs:
            v, f = run_asbuilt.meshes[k]
            objs[k] = Workpiece(id=k, name=k, type="background", vertices=v, faces=f)
    return replace(scene, objects=objs)


def floor_position_mm(spec, range_mm: float) -> float:
    """Expected |error| of an ideal gap-centre locator given the point spacing at ``range_mm``."""
    return spec.x_spacing_at(range_mm) / 6.0


def _errors(pj, truth, joint, poses=None):
    """Per-profile errors of a PerceivedJoint against a JointTruth, in each profile's scan plane:
    that of the recorded pose (``pj.poses``), or of ``poses`` (P, 4, 4), e.g. the true sensor poses
    of a simulation with the truth cut on their planes: the perception's own error."""
    P = pj.n_profiles
    T = pj.poses if poses is None else np.asarray(poses, dtype=np.float64)
    tc = truth.corners
    loc = np.einsum("pij,pkj->pki", np.stack([invert(t) for t in T]),
                    np.concatenate([tc, np.ones((P, 4, 1))], axis=2))[..., [0, 2]]
    c_true = 0.5 * (loc[:, 0] + loc[:, 2])
    c_perc = 0.5 * (pj.corners_sensor[:, 0] + pj.corners_sensor[:, 2])
    t_true = loc[:, 2] - loc[:, 0]
    that = t_true / np.linalg.norm(t_true, axis=1, keepdims=True)
    nhat = np.column_stack([-that[:, 1], that[:, 0]])
    d = c_perc - c_true
    lateral = np.einsum("pi,pi->p", d, that)
    depth = np.einsum("pi,pi->p", d, nhat)
    t_perc = pj.corners_sensor[:, 2] - pj.corners_sensor[:, 0]
    ang = np.degrees(np.arctan2(t_true[:, 0] * t_perc[:, 1] - t_true[:, 1] * t_perc[:, 0], np.einsum("pi,pi->p", t_true, t_perc)))
    return {
        "position": np.linalg.norm(d, axis=1), "lateral": lateral, "depth": depth, "centre": c_true,
        "width": pj.geometry.width_opening - truth.width_mm, "area": pj.geometry.area - truth.area_mm2,
        "angle": ang,
    }


def _stats(x):
    x = np.asarray(x, dtype=np.float64)
    x = x[np.isfinite(x)]
    if not len(x):
        return float("nan"), float("nan"), float("nan")
    return float(np.mean(np.abs(x))), float(np.std(np.abs(x))), float(np.max(np.abs(x)))


def _simulate(case: Case):
    from . import load_model
    from .sense.plan import PlanOptions
    from .sense.profiler import preset
    from .sense.scenario import simulate_joint

    scene = load_model(case.model)
    if case.world_pose_seed is not None:
        from .sense.field import moved_scene, random_world_pose

        scene = moved_scene(scene, random_world_pose(case.world_pose_seed))
    joint = next(iter(scene.joints.values()))
    spec = preset(case.sensor)
    if case.sensor.startswith("hokuyo"):
        spec = spec.with_(half_angle_deg=30.0)
    run = simulate_joint(scene, joint, case.as_built, spec, condition=case.condition, seed=case.seed,
                         plan_options=PlanOptions(**case.plan))
    return scene, joint, spec, run


def run_case(case: Case, method: str = "default", simulated=None, plots=None, cell=None) -> dict:
    """The record of one case. cell : a bimadapt.model.cell.Cell whose stated pose sigmas (its
    robot's repeatability, its hand-eye calibration's uncertainty: pipeline.options_from_cell) the
    perception takes instead of the simulation's own error model (the default)."""
    from .pipeline import PerceptionOptions, options_from_cell, perceive

    scene, joint, spec, run = simulated or _simulate(case)
    design = _design_scene(case, scene, run.asbuilt)
    truth = run.truth
    subset = None
    if method in SLOW:
        rng = np.random.default_rng(case.seed)
        cand = np.flatnonzero(truth.valid)
        subset = np.sort(rng.choice(cand, size=min(SLOW[method], len(cand)), replace=False))
    # what the robot knows of its own sensor poses: its repeatability and hand-eye calibration, as
    # per-axis 1-sigmas (the simulation draws the hand-eye error with a fixed magnitude about a
    # random axis: per axis, its RMS is the magnitude / sqrt(3))
    cond = run.sim.conditions
    opts = PerceptionOptions(sensor_pose_sigma_mm=float(np.hypot(cond.pose_sigma_mm, cond.hand_eye_mm / np.sqrt(3.0))),
                             sensor_pose_sigma_deg=float(np.hypot(cond.pose_sigma_deg, cond.hand_eye_deg / np.sqrt(3.0))))
    if cell is not None:
        opts = options_from_cell(PerceptionOptions(), cell)
    t0 = time.perf_counter()
    pj = perceive(design, joint, run.sim.scan, spec=spec, options=opts, method=method, profiles=subset)
    wall = time.perf_counter() - t0
    valid = truth.valid.copy()
    if subset is not None:
        keep = np.zeros_like(valid)
        keep[subset] = True
        valid &= keep
    from .joint.perceive import NO_FIT

    # the profiles each method delivers as usable, gross errors included (the seed's tables include
    # them): the default method's own verdict (no fit, gross mismatch) is part of the method; the
    # baselines have none in the seed, so every profile they fit counts
    fitted = valid & (pj.ok if method == "default" else (pj.flags & NO_FIT) == 0)
    e = _errors(pj, truth, joint)
    gross_limit = 0.5 * joint.gap_width_mm
    gross = int(np.sum(fitted & (e["position"] > gross_limit)))
    good = fitted & (e["position"] <= gross_limit)
    sig = pj.sigma_lateral_mm
    cov_ok = good & np.isfinite(sig)
    covered = float(np.mean(np.abs(e["lateral"][cov_ok]) <= 2.0 * sig[cov_ok])) if cov_ok.any() else float("nan")
    ms = 1000.0 * pj.seconds[valid] if valid.any() else np.array([np.nan])
    fit_s = pj.fit_seconds if pj.fit_seconds is not None else pj.seconds
    ms_fit = 1000.0 * fit_s[valid & np.isfinite(fit_s)] if (valid & np.isfinite(fit_s)).any() else np.array([np.nan])
    # no silent error: a profile the method delivers as usable and not flagged uncertain must be right
    from .joint.perceive import UNCERTAIN, UNTRUSTED

    trusted = fitted & ((pj.flags & (UNCERTAIN | UNTRUSTED)) == 0)
    with np.errstate(invalid="ignore"):
        silent = trusted & ((e["position"] > SILENT_POSITION_MM) | (np.abs(e["width"]) > SILENT_WIDTH_MM))
    # the perception's own error: against the truth cut on the scan planes the sensor really had
    # (the recorded poses carry the robot's repeatability and hand-eye error, which no perception of
    # the profile can observe); the pose part is how far that moves the true gap centre in the plane
    ep = _errors(pj, run.asbuilt.truth_on_poses(run.sim.true_poses, depth_to_width=joint.fill.depth_to_width),
                 joint, poses=run.sim.true_poses)
    pose_part = np.linalg.norm(e["centre"] - ep["centre"], axis=1)
    with np.errstate(invalid="ignore"):
        trusted_p_ok = ~((ep["position"] > SILENT_POSITION_MM) | (np.abs(e["width"]) > SILENT_WIDTH_MM))
        silent_p = trusted & ~trusted_p_ok
    sw = pj.sigma_width_mm
    cov_w = good & np.isfinite(sw) & np.isfinite(e["width"])
    covered_w = float(np.mean(np.abs(e["width"][cov_w]) <= 2.0 * sw[cov_w])) if cov_w.any() else float("nan")
    standoff = run.plan.standoff_mm
    pos = _stats(e["position"][fitted])
    rec = {
        "case": case.name, "method": method, "condition": case.condition, "sensor": spec.name, "seed": case.seed,
        "profiles": int(pj.n_profiles), "profiles_valid": int(valid.sum()), "profiles_fitted": int(fitted.sum()),
        "no_fit": int(np.sum(valid & ~fitted)), "subsampled": subset is not None,
        "ms_per_profile_median": float(np.median(ms)), "ms_per_profile_p95": float(np.percentile(ms, 95)),
        "ms_per_profile_mean": float(np.mean(ms)), "ms_per_profile_fit_median": float(np.median(ms_fit)),
        "ms_per_profile_cpu_median": float(np.nanmedian(1000.0 * pj.cpu_seconds[valid]))
        if pj.cpu_seconds is not None and valid.any() else float("nan"),
        "views_cast": int(pj.views_cast),
        "profiles_direct": int(np.sum(trusted)), "direct_share": float(np.sum(trusted) / max(1, valid.sum())),
        "silent_errors": int(np.sum(silent)), "silent_errors_perception": int(np.sum(silent_p)),
        "profiles_untrusted": int(np.sum(fitted & ((pj.flags & UNTRUSTED) > 0))),
        "untrusted_beyond_bounds": int(np.sum(fitted & ((pj.flags & UNTRUSTED) > 0) & ~trusted_p_ok)),
        "seconds_total": wall,
        "sensor_pose_sigma_mm": opts.sensor_pose_sigma_mm, "sensor_pose_sigma_deg": opts.sensor_pose_sigma_deg,
        "sigma_lateral_median_mm": float(np.median(sig[cov_ok])) if cov_ok.any() else float("nan"),
        "position_mean_mm": pos[0], "position_std_mm": pos[1], "position_max_mm": pos[2],
        "lateral_mean_mm": _stats(e["lateral"][fitted])[0], "lateral_max_mm": _stats(e["lateral"][fitted])[2],
        "depth_mean_mm": _stats(e["depth"][fitted])[0], "depth_max_mm": _stats(e["depth"][fitted])[2],
        "width_mean_mm": _stats(e["width"][fitted])[0], "area_mean_mm2": _stats(e["area"][fitted])[0],
        "angle_mean_deg": _stats(e["angle"][fitted])[0],
        "gross_errors": gross, "covered_2sigma": covered, "covered_2sigma_width": covered_w,
        "floor_position_mm": floor_position_mm(spec, standoff),
        "position_mean_perception_mm": _stats(ep["position"][fitted])[0],
        "lateral_mean_perception_mm": _stats(ep["lateral"][fitted])[0],
        "position_mean_pose_mm": _stats(pose_part[fitted])[0],
    }
    floor = rec["floor_position_mm"]
    rec["floor_ratio"] = rec["position_mean_mm"] / floor if floor > 0 else float("nan")
    rec["floor_ratio_perception"] = rec["position_mean_perception_mm"] / floor if floor > 0 else float("nan")
    rec["table_mb"] = pj.table_bytes / 2 ** 20
    if method == "default" and case.name.startswith(("specimen/", "specimen-realistic/")):
        rec.update(_plan_record(pj, joint, truth, case, plots))
    return rec


def _plan_record(pj, joint, truth, case: Case, plots) -> dict:
    """Seed Tables 4.1-4.5: the plan's gap frames and fill area against the truth along the joint."""
    from .pipeline import plan as plan_stage
    from .plan.evaluate import plan_errors, plot_plan_errors

    times, cpu = [], []
    for _ in range(3):  # planning is deterministic: the median of three runs, the machine being shared
        t0, c0 = time.perf_counter(), time.process_time()
        fp = plan_stage(pj, joint)
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    per_profile_plan = float(np.median(times)) / max(1, pj.n_profiles)
    planned = np.asarray(fp.ok, dtype=bool) & truth.valid
    T_plan = np.where(planned[:, None, None], fp.T_world_gap, np.nan)
    area_true = truth.area_normal_mm2 if truth.area_normal_mm2 is not None else truth.area_mm2
    err = plan_errors(T_plan, truth.T_world_gap, np.where(planned, fp.section_area_mm2, np.nan), area_true,
                      stations_mm=truth.stations_mm)
    out = err.summary()
    out["plan_area_mean_mm2"] = float(np.nanmean(np.abs(err.area_plan_mm2 - err.area_true_mm2)))
    out["plan_waypoints"] = int(planned.sum())
    out["plan_refused"] = fp.refused
    total = 1000.0 * (pj.seconds + per_profile_plan)
    out["ms_per_profile_total_median"] = float(np.nanmedian(total[truth.valid]))
    out["ms_per_profile_plan"] = 1000.0 * per_profile_plan
    out["ms_per_profile_plan_cpu"] = 1000.0 * float(np.median(cpu)) / max(1, pj.n_profiles)
    out.update(_smoother_comparison(pj, joint, truth, fp))
    if plots:
        Path(plots).mkdir(parents=True, exist_ok=True)
        plot_plan_errors(err, Path(plots) / (case.name.replace("/", "_") + ".png"), title=f"{case.name} ({case.condition})")
    return out


def _smoother_comparison(pj, joint, truth, fp) -> dict:
    """The aggregated joint of the default smoother and of the seed's Savitzky-Golay route (seed
    4.3.5.2), and the per-profile estimates they aggregate: gap-centre error norm and width error
    (mm) and orientation error (deg). The plans count their planned profiles (joint.csv's ok rows);
    the per-profile figures count the profiles perception delivered among the default plan's."""
    from .plan.aggregate import AggregateOptions
    from .plan.evaluate import plan_errors
    from .plan.perceived import from_perceived_joint
    from .plan.planner import FillPlanOptions, plan_joint

    sg = plan_joint(from_perceived_joint(pj, flag_uncertain=True), joint,
                    options=FillPlanOptions(aggregate=AggregateOptions.savgol()))
    out = {}
    for key, plan in (("", fp), ("_savgol", sg)):
        good = np.asarray(plan.ok, dtype=bool) & truth.valid
        out[f"plan_width_mean_mm{key}"] = float(np.mean(np.abs(plan.width_mm - truth.width_mm)[good])) if good.any() else float("nan")
        if key:
            e = plan_errors(np.where(good[:, None, None], plan.T_world_gap, np.nan), truth.T_world_gap).summary()
            out["plan_position_mean_mm_savgol"] = e["plan_position_mean_mm"]
            out["plan_orientation_mean_deg_savgol"] = e["plan_orientation_mean_deg"]
    own = np.asarray(fp.ok, dtype=bool) & truth.valid & pj.ok
    d = pj.geometry.centre[own] - truth.T_world_gap[own, :3, 3]
    out["plan_position_mean_mm_profile"] = float(np.mean(np.linalg.norm(d, axis=1))) if own.any() else float("nan")
    out["plan_width_mean_mm_profile"] = float(np.mean(np.abs(pj.geometry.width_opening - truth.width_mm)[own])) if own.any() else float("nan")
    return out


ARBITRARY_BELIEF = ((40.0, -30.0, 8.0), (-60.0, 25.0, -12.0), (25.0, 50.0, 15.0), (-35.0, -45.0, -6.0))
"""The robot's erroneous belief of the object's pose at each of the four poses (x, z mm, theta deg in
the scan plane): inside the seed's +-364.5 mm / +-45 deg windows (3.6.1.1)."""


def run_arbitrary_object(method: str = "default") -> dict:
    """Case (a), seed 3.6.1 / Table 3.3: the arbitrary object at four poses, Hokuyo (+-45 deg), one
    scan each, the model fed an erroneous pose; errors of the object's pose in the scan plane."""
    from .decompose.raycast import RayCaster
    from .decompose.visibility import VisibilityOptions, default_line_of_sight, visible_surfaces
    from .frames import make_pose, rot_y, transform_points
    from .match import options as O
    from .match.associate import model_profile, prepare_scene
    from .match.cicp import cicp_match
    from .match.icp import icp_match
    from .match.types import Pose2D
    from .sense import asbuilt as AB
    from .sense.profiler import preset
    from .sense.simulate import IDEAL, simulate_scan

    spec = preset("hokuyo-urg04lx").with_(half_angle_deg=45.0)
    errs, angs, ms, fails = [], [], [], 0
    for k in range(4):
        ab = AB.arbitrary_object(pose=k)
        T = ab.T_world_sensor
        sim = simulate_scan(ab.meshes, spec, T[None], conditions=IDEAL, seed=500 + k)
        pts = sim.scan.profile(0)
        # the design: the object where the robot believes it is, the board and table as built
        bx, bz, bt = ARBITRARY_BELIEF[k]
        T_err = T @ make_pose(rot_y(-bt), [bx, 0.0, bz]) @ np.linalg.inv(T)
        v, f = ab.meshes["object"]
        design = {"object": (transform_points(T_err, v), f), **{o: ab.meshes[o] for o in ab.meshes if o != "object"}}
        vis = visible_surfaces(None, T, spec, default_line_of_sight(spec), caster=RayCaster(design),
                               options=VisibilityOptions(max_incidence_deg=spec.max_incidence_deg))
        model = {o: p for o, p in vis.polylines.items() if p}
        t0 = time.perf_counter()
        if method == "default":
            # the object is a minority of the scan (the board behind fills the rest)
            assoc = O.AssociationOptions().with_(scene=O.BNB_ARBITRARY_OBJECT, scene_min_inlier_fraction=0.15,
                                                 refine=O.RefineOptions(sigma_mm=spec.sigma_range_mm))
            # one object that moved against its static surroundings: register it alone (the board's
            # points are then unexpected); its scene fit is the object's fit
            sm = prepare_scene({"object": model["object"]}, workpieces=("object",), options=assoc)
            res = model_profile(sm, pts)
            fit = res.scene if res.scene.ok else None
        elif method in ("seed-grcsm", "mrcsm"):
            from .match.associate import model_profile_grcsm, prepare_scene_grcsm

            opts = O.GRCSM_ARBITRARY_OBJECT if method == "seed-grcsm" else O.mrcsm(O.GRCSM_ARBITRARY_OBJECT)
            res = model_profile_grcsm(prepare_scene_grcsm(model, ("object",), 100.0, opts), pts)
            fit = res.scene if res.ok else None
        elif method == "cicp":
            _, comps = cicp_match(model, pts, components=("object",), opts=O.CicpOptions(n_clusters=3))
            fit = comps["object"]
        else:
            fit = icp_match([p for ls in model.values() for p in ls], pts, O.IcpOptions())
        ms.append(1000.0 * (time.perf_counter() - t0))
        if fit is None or not fit.ok:
            fails += 1
            continue
        # true pose of the object in the scan plane vs the believed one moved by the fit
        x, z, th = ab.params["pose"]
        true = Pose2D(x, z, th)
        belief = Pose2D(bx, bz, bt).compose(true)  # the design was moved by the belief error about the sensor
        got = fit.pose.compose(belief)
        errs.append(np.hypot(got.x - true.x, got.z - true.z))
        angs.append(abs((got.theta - true.theta + 180.0) % 360.0 - 180.0))
    errs, angs = np.array(errs), np.array(angs)
    gross = int(np.sum((errs > 10.0) | (angs > 5.0))) + fails
    return {
        "case": "arbitrary-object", "method": method, "condition": "ideal", "sensor": spec.name,
        "profiles": 4, "profiles_fitted": int(len(errs)), "no_fit": fails, "found": int(np.sum((errs <= 10.0) & (angs <= 5.0))),
        "ms_per_profile_median": float(np.median(ms)), "ms_per_profile_p95": float(np.percentile(ms, 95)),
        "position_mean_mm": float(errs.mean()) if len(errs) else float("nan"),
        "position_std_mm": float(errs.std()) if len(errs) else float("nan"),
        "position_max_mm": float(errs.max()) if len(errs) else float("nan"),
        "angle_mean_deg": float(angs.mean()) if len(angs) else float("nan"),
        "angle_max_deg": float(angs.max()) if len(angs) else float("nan"),
        "lateral_mean_mm": float("nan"), "lateral_max_mm": float("nan"), "depth_mean_mm": float("nan"),
        "depth_max_mm": float("nan"), "width_mean_mm": float("nan"), "area_mean_mm2": float("nan"),
        "gross_errors": gross, "covered_2sigma": float("nan"), "floor_position_mm": float("nan"),
        "subsampled": False,
    }


def run_bench(root: Path, quick: bool = False, methods=None, progress=None, only=None, plots=None) -> dict:
    """Every case with every method. ``quick``: fewer specimens, and MRCSM (seconds per profile on a
    Gocator profile, as the seed found) left out."""
    if methods is None:
        methods = tuple(m for m in METHODS if not (quick and m == "mrcsm"))
    unknown = sorted(set(methods) - set(METHODS))
    if unknown:
        from .errors import BimAdaptError

        raise BimAdaptError(f"bench: unknown method(s) {', '.join(unknown)} (known: {', '.join(METHODS)})")
    results = []
    if not only or any("arbitrary-object".startswith(o) for o in only):
        for m in methods:
            results.append(run_arbitrary_object(m))
            if progress:
                progress(len(results), len(methods), results[-1])
    todo = [c for c in cases(root, quick) if not only or any(c.name.startswith(o) for o in only)]
    n = sum(len(_methods_of(c, methods)) for c in todo)
    k = 0
    for c in todo:
        sim = _simulate(c)
        for m in _methods_of(c, methods):
            results.append(run_case(c, m, simulated=sim, plots=plots))
            k += 1
            if progress:
                progress(k, n, results[-1])
    report = {"results": results, "quick": quick, "methods": list(methods)}
    family = field_summary(results)
    if family:
        report["field_family"] = family
    if not quick and (not only or any("scale".startswith(o) or o.startswith("scale") for o in only)):
        report["scale"] = run_scale(root)
    return report


def _methods_of(case: Case, methods) -> tuple:
    """The field family runs the default method only (its targets are the product's)."""
    return tuple(m for m in methods if m == "default") if case.world_pose_seed is not None else tuple(methods)


def field_summary(results) -> dict:
    """The held-out field family by joint kind (field/<model>/<seed> records of the default method,
    pooled over seeds): profiles, the share perceived directly (fitted, not flagged: neither no fit,
    mismatch nor uncertain), silent errors, the mean gap-centre error against 1.3 x the sampling
    floor, covered_2sigma (profile-weighted), gross errors, and the whole and fit-only ms per profile."""
    out = {}
    for prefix, cond in (("field/", "realistic"), ("field-ideal/", "ideal")):
        fam = _family(results, prefix)
        if fam:
            out[cond] = fam
    return out


def _family(results, prefix: str) -> dict:
    out = {}
    rows = [r for r in results if r["case"].startswith(prefix) and r["method"] == "default"]
    for kind in sorted({r["case"].split("/")[1] for r in rows}):
        rs = [r for r in rows if r["case"].split("/")[1] == kind]
        valid = sum(r["profiles_valid"] for r in rs)
        fitted = sum(r["profiles_fitted"] for r in rs)
        w = np.array([r["profiles_fitted"] for r in rs], dtype=float)

        def wmean(key):
            v = np.array([r[key] for r in rs], dtype=float)
            ok = np.isfinite(v) & (w > 0)
            return float(np.sum(v[ok] * w[ok]) / np.sum(w[ok])) if ok.any() else float("nan")

        floor = float(np.mean([r["floor_position_mm"] for r in rs]))
        pos = wmean("position_mean_mm")
        pos_p = wmean("position_mean_perception_mm")
        out[kind] = {
            "cases": len(rs), "seeds": [r["seed"] for r in rs], "profiles_valid": valid, "profiles_fitted": fitted,
            "direct_share": sum(r["profiles_direct"] for r in rs) / max(1, valid),
            "silent_errors": sum(r["silent_errors"] for r in rs),
            "silent_errors_perception": sum(r["silent_errors_perception"] for r in rs),
            "profiles_untrusted": sum(r["profiles_untrusted"] for r in rs),
            "untrusted_beyond_bounds": sum(r["untrusted_beyond_bounds"] for r in rs),
            "gross_errors": sum(r["gross_errors"] for r in rs),
            "position_mean_mm": pos, "width_mean_mm": wmean("width_mean_mm"), "floor_position_mm": floor,
            "floor_ratio": pos / floor if floor > 0 else float("nan"),
            "position_mean_perception_mm": pos_p, "position_mean_pose_mm": wmean("position_mean_pose_mm"),
            "floor_ratio_perception": pos_p / floor if floor > 0 else float("nan"),
            "covered_2sigma": wmean("covered_2sigma"), "covered_2sigma_width": wmean("covered_2sigma_width"),
            "ms_per_profile_median": float(np.median([r["ms_per_profile_median"] for r in rs])),
            "ms_per_profile_fit_median": float(np.median([r["ms_per_profile_fit_median"] for r in rs])),
        }
    return out


def run_scale(root: Path, length_mm: float = 2000.0, step_mm: float = 0.5, seed: int = HELDOUT_SEEDS[0]) -> dict:
    """The scale figure: a ``length_mm`` joint (the butt_square sample stretched along its joint) of
    the field family, scanned every ``step_mm`` (4,000 profiles for 2 m at 0.5 mm), realistic,
    Gocator 2350; perceived whole. Returns the wall and CPU time of the perception, per profile, and
    the peak memory: tracemalloc's peak of the perception (Python and numpy allocations) and the
    process's peak resident set (resource.getrusage, the simulation included)."""
    import resource
    import tracemalloc

    from . import load_model
    from .pipeline import perceive
    from .sense.field import stretched_scene
    from .sense.plan import PlanOptions
    from .sense.profiler import preset
    from .sense.scenario import simulate_joint

    scene = stretched_scene(load_model(str(root / "ifc_samples" / "butt_square.ifc")), length_mm)
    joint = scene.only_joint()
    spec = preset("gocator2350")
    t0 = time.perf_counter()
    run = simulate_joint(scene, joint, "field", spec, condition="realistic", seed=seed,
                         plan_options=PlanOptions(step_mm=step_mm))
    t_sim = time.perf_counter() - t0
    perceive(scene, joint, run.sim.scan, spec=spec, profiles=range(3))  # compile the kernels first
    t0, c0 = time.perf_counter(), time.process_time()
    pj = perceive(scene, joint, run.sim.scan, spec=spec)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    tracemalloc.start()
    perceive(scene, joint, run.sim.scan, spec=spec, profiles=range(min(400, pj.n_profiles)))
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    P = pj.n_profiles
    return {"case": f"scale/{length_mm:g}mm-{step_mm:g}mm", "profiles": P, "points": int(run.sim.scan.n_points),
            "simulate_s": t_sim, "perceive_s": wall, "perceive_cpu_s": cpu,
            "ms_per_profile_mean": 1000.0 * wall / P, "ms_per_profile_cpu_mean": 1000.0 * cpu / P,
            "ms_per_profile_median": float(np.median(1000.0 * pj.seconds)),
            "ms_per_profile_fit_median": float(np.nanmedian(1000.0 * pj.fit_seconds)),
            "views_cast": int(pj.views_cast), "profiles_ok": int(pj.ok.sum()),
            "perceive_peak_traced_mb_400_profiles": peak / 2 ** 20,
            "process_peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0}


def plan_lines(report: dict) -> list[str]:
    """The Tables 4.1-4.5 summary of the specimen records."""
    rows = [r for r in report["results"] if "plan_position_mean_mm" in r]
    if not rows:
        return []
    out = [f"{'case':34s} {'pos mean':>9s} {'pos sd':>7s} {'ori mean':>9s} {'ori sd':>7s} {'Y mean':>7s} {'Z mean':>7s} "
           f"{'RotX':>6s} {'RotY':>6s} {'RotZ':>6s} {'area':>6s} {'ms tot':>7s} {'ms plan':>7s} {'cpu':>6s}"]
    for r in rows:
        out.append(f"{r['case']:34s} {r['plan_position_mean_mm']:9.4f} {r['plan_position_std_mm']:7.4f} "
                   f"{r['plan_orientation_mean_deg']:9.3f} {r['plan_orientation_std_deg']:7.3f} {r['y_mean_mm']:7.4f} "
                   f"{r['z_mean_mm']:7.4f} {r['rot_x_mean_deg']:6.3f} {r['rot_y_mean_deg']:6.3f} {r['rot_z_mean_deg']:6.3f} "
                   f"{r['plan_area_mean_mm2']:6.3f} {r['ms_per_profile_total_median']:7.2f} "
                   f"{r.get('ms_per_profile_plan', float('nan')):7.3f} {r.get('ms_per_profile_plan_cpu', float('nan')):6.3f}")
    return out


def summary_lines(report: dict) -> list[str]:
    head = f"{'case':34s} {'method':8s} {'prof':>4s} {'fit':>4s} {'ms med':>7s} {'pos mean':>9s} {'pos max':>8s} " \
           f"{'lat mean':>9s} {'width':>7s} {'area':>7s} {'gross':>5s} {'cov2s':>6s} {'floor':>6s}"
    out = [head]
    for r in report["results"]:
        out.append(f"{r['case']:34s} {r['method']:8s} {r['profiles']:4d} {r['profiles_fitted']:4d} "
                   f"{r['ms_per_profile_median']:7.2f} {r['position_mean_mm']:9.4f} {r['position_max_mm']:8.3f} "
                   f"{r['lateral_mean_mm']:9.4f} {r['width_mean_mm']:7.3f} {r['area_mean_mm2']:7.3f} "
                   f"{r['gross_errors']:5d} {r['covered_2sigma']:6.2f} {r['floor_position_mm']:6.3f}")
    return out


def write_json(report: dict, path) -> None:
    from .atomic import write_text

    write_text(path, json.dumps(report, indent=1, allow_nan=True) + "\n")
