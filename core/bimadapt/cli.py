"""The ``bimadapt`` command line. A translator over the public API: no logic lives here.

Exit codes (bimadapt.errors): 0 done; 1 ran but refused (e.g. tolerances violated, a model that fails
validation); 2 bad input (the one-line error names the file, element, property or option); 3 internal
error (one line; BIMADAPT_DEBUG=1 for the traceback); 130 interrupted (Ctrl-C); 141 stdout closed.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from . import __version__
from . import defaults as D
from .errors import (EXIT_BAD_INPUT, EXIT_BROKEN_PIPE, EXIT_INTERNAL, EXIT_INTERRUPTED, EXIT_OK, EXIT_REFUSED,
                     BimAdaptError)


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error (the option at fault) and exit 2."""

    def error(self, message):
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")


def _finite_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        v = float("nan")
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"expected a finite number, got '{text}'")
    return v


def _positive_float(text: str) -> float:
    v = _finite_float(text)
    if v <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive number, got '{text}'")
    return v


def _whole_number(text: str) -> int:
    """An option's value that is a whole number >= 0 (a seed, a worker count)."""
    try:
        v = int(text)
    except ValueError:
        v = -1
    if v < 0:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 0, got '{text}'")
    return v


def _board(text: str) -> tuple[int, int]:
    import re

    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text)
    if not m or min(int(m[1]), int(m[2])) < 2:
        raise argparse.ArgumentTypeError(f"expected inner corners COLSxROWS, each at least 2 (e.g. 9x6), got '{text}'")
    return int(m[1]), int(m[2])


def _cmd_validate(args) -> int:
    from . import validate_model

    worst = EXIT_OK
    for path in args.models:
        stages = _Stages(args, f"validate {path}")
        verdict = validate_model(path, progress=stages, scope=args.schema)
        stages.done()
        print("\n".join(verdict.lines()))
        if not verdict.passed:
            worst = EXIT_REFUSED
    return worst


def _cmd_joints(args) -> int:
    from . import load_model

    scene = load_model(args.model)  # no geometry: the joints' metadata and the elements' names only
    rows = []
    for jid, j in sorted(scene.joints.items(), key=lambda kv: kv[1].name):
        (name_a, _), (name_b, _) = scene.label(j.workpiece_a), scene.label(j.workpiece_b)
        chain = j.uncertainty.kinematic_chain_check(j.process)
        rows.append({
            "id": jid, "name": j.name, "kind": j.kind, "preparation": j.preparation,
            "gap_width_mm": j.gap_width_mm, "gap_depth_mm": j.gap_depth_mm, "length_mm": j.length_mm,
            "workpiece_a": {"id": j.workpiece_a, "name": name_a}, "workpiece_b": {"id": j.workpiece_b, "name": name_b},
            "work_type": j.fill.work_type,
            "kinematic_chain": {"position_sigma_mm": chain.position_sigma_mm,
                                "orientation_sigma_deg": chain.orientation_sigma_deg,
                                "meets_process_tolerances": chain.sufficient},
        })
    if args.json:
        # one joint a line: json's C encoder (indent= makes it pure Python, 4 s of CPU for 3,200 joints)
        body = ",\n".join("    " + json.dumps(r) for r in rows)
        print(f'{{\n  "model": {json.dumps(str(args.model))},\n  "joints": [' + (f"\n{body}\n  ]" if rows else "]") + "\n}")
        return EXIT_OK
    print(f"{args.model}: {len(rows)} joint(s)")
    for r in rows:
        print(f"  {r['id']}  {r['name']}  {r['kind']}/{r['preparation']}  gap {r['gap_width_mm']:g} x "
              f"{r['gap_depth_mm']:g} mm, {r['length_mm']:g} mm long, {r['work_type']}")
        print(f"      A: {r['workpiece_a']['name']} ({r['workpiece_a']['id']})   "
              f"B: {r['workpiece_b']['name']} ({r['workpiece_b']['id']})")
        k = r["kinematic_chain"]
        print(f"      kinematic chain alone (eq 3.2): {k['position_sigma_mm']:.1f} mm / {k['orientation_sigma_deg']:.2f} deg"
              f" 1-sigma: {'meets' if k['meets_process_tolerances'] else 'does not meet'} the process tolerances"
              + ("" if k["meets_process_tolerances"] else ", so the robot must sense the joint"))
    return EXIT_OK


def _floats(text: str, n, option: str) -> list[float]:
    """n numbers (an int, or a tuple of the counts accepted) from 'a,b,c'; BimAdaptError naming the option."""
    from . import BimAdaptError

    counts = (n,) if isinstance(n, int) else tuple(n)
    try:
        vals = [float(v) for v in text.split(",")]
    except ValueError:
        vals = []
    if len(vals) not in counts or not all(math.isfinite(v) for v in vals):
        raise BimAdaptError(f"{option}: expected {' or '.join(map(str, counts))} comma-separated finite numbers, "
                            f"got '{text}'")
    return vals


def _progress_bar(label: str):
    """A progress bar on stderr (only on a terminal), as a progress(i, n) callback."""
    if not sys.stderr.isatty():
        return None

    def show(i, n):
        k = int(30 * i / max(n, 1))
        sys.stderr.write(f"\r{label} [{'#' * k}{'.' * (30 - k)}] {i}/{n}")
        if i >= n:
            sys.stderr.write("\n")
        sys.stderr.flush()

    return show


class _Stages:
    """Progress of a long command as one line per stage on stderr, with the seconds each took: on a
    terminal, or with --progress; never on a terminal when --json asks for machine-readable output."""

    def __init__(self, args, label: str):
        self.on = bool(getattr(args, "progress", False)) or (sys.stderr.isatty() and not getattr(args, "json", False))
        self.label, self.name, self.t0 = label, None, 0.0

    def __call__(self, name: str) -> None:
        import time

        self.done()
        self.name, self.t0 = name, time.perf_counter()
        if self.on:
            sys.stderr.write(f"{self.label}: {name} ...")
            sys.stderr.flush()

    def done(self) -> None:
        import time

        if self.on and self.name is not None:
            sys.stderr.write(f" {time.perf_counter() - self.t0:.1f} s\n")
            sys.stderr.flush()
        self.name = None


def _cmd_demo(args) -> int:
    from . import run_demo

    summary = run_demo(out_dir=Path(args.out), model=args.model, joint_id=args.joint, as_built=args.as_built,
                       progress=_progress_bar("modelling"))
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print("\n".join(summary["lines"]))
    return EXIT_OK


def _read_any_scan(path, sensor=None):
    from .sense.scanfile import read_any_scan

    return read_any_scan(path, sensor=sensor)


def _cmd_scan_show(args) -> int:
    from . import show_scan
    from .atomic import check_output_path

    check_output_path(args.out, [args.scan], (".png",), "-o")
    scan = _read_any_scan(args.scan)
    if scan.n_profiles == 0:
        from .errors import ScanFileError

        raise ScanFileError(f"{args.scan}: holds no profile: nothing to show")
    out = show_scan(scan, args.out, profile=args.profile)
    print(f"{args.scan}: {scan.n_profiles} profiles, {scan.n_points} points "
          f"({scan.dropped_points} non-finite dropped, {scan.empty_profiles} empty) -> {out}")
    return EXIT_OK


def _cmd_scan_convert(args) -> int:
    from dataclasses import replace

    from . import write_point_cloud, write_profiles_csv, write_scan
    from .atomic import check_output_path
    from .sense.scanfile import sensor_meta

    check_output_path(args.output, [args.input], (), "OUT")
    sensor = sensor_meta(_sensor(args.sensor)) if args.sensor else None
    scan = _read_any_scan(args.input, sensor=sensor)
    suffix = Path(args.output).suffix.lower()
    if sensor is not None:
        scan = replace(scan, meta={**scan.meta, "sensor": sensor})
    if suffix == ".npz" and not scan.meta.get("sensor"):
        from .errors import SensorSpecError

        raise SensorSpecError(f"{args.input}: records no sensor, and an .npz scan must: give the profiler that took "
                              "it with --sensor NAME|SPEC.json")
    if suffix == ".npz":
        write_scan(scan, args.output)
    elif suffix == ".csv":
        write_profiles_csv(scan, args.output)
    elif suffix in (".ply", ".pcd"):
        write_point_cloud(scan, args.output)
    else:
        from . import OutputError

        raise OutputError(f"{args.output}: unknown scan format '{suffix}' (use .npz, .csv, .ply or .pcd)")
    print(f"{args.input} -> {args.output}: {scan.n_profiles} profiles, {scan.n_points} points")
    return EXIT_OK


def _cmd_scan_import(args) -> int:
    from . import PlanOptions, SliceOptions, collection_plan, load_model, read_point_cloud, write_scan
    from .atomic import check_output_path

    check_output_path(args.output, [args.cloud, args.model], (".npz",), "-o")
    scene = load_model(args.model)
    joint = scene.joint(args.joint)
    plan = collection_plan(joint, _sensor(args.sensor), PlanOptions(step_mm=args.step, step_name="--step"))
    scan = read_point_cloud(args.cloud, plan, SliceOptions(slab_mm=args.slab, field_of_view=args.fov), model=args.model)
    write_scan(scan, args.output)
    print(f"{args.cloud} -> {args.output}: {scan.n_profiles} profiles along joint {joint.id}, "
          f"{scan.n_points} points ({scan.empty_profiles} empty profiles)")
    return EXIT_OK


def _cmd_simulate(args) -> int:
    from . import PlanOptions, simulate_joint
    from .model import load_joint_scene

    _check_scan_output(args.output, args.model, args.as_built)
    stages = _Stages(args, "simulate")
    spec = _sensor(args.sensor)
    stages(f"loading {args.model}")
    scene, joint = load_joint_scene(args.model, args.joint, spec)  # the joint's scene only, as adapt loads it
    stages(f"simulating {args.as_built} ({spec.name}, {args.condition}) along {joint.length_mm:g} mm")
    run = simulate_joint(scene, joint, args.as_built, spec, condition=args.condition,
                         seed=args.seed, plan_options=PlanOptions(step_mm=args.step, step_name="--step"))
    stages(f"writing {args.output}")
    _, truth = run.save(args.output, str(args.model))
    stages.done()
    scan = run.sim.scan
    print(f"{args.output}: {scan.n_profiles} profiles, {scan.n_points} points of joint {joint.id} "
          f"({args.as_built}, {spec.name}, {args.condition}, seed {args.seed}); truth in {truth}")
    return EXIT_OK


def _check_scan_output(out, model, as_built) -> None:
    """A simulated scan's outputs (SCAN.npz and SCAN.truth.json) must be .npz and replace no input."""
    from .atomic import check_output_path
    from .sense.scanfile import truth_path

    inputs = [model] + ([as_built] if Path(str(as_built)).suffix.lower() == ".json" else [])
    check_output_path(out, inputs, (".npz",), "-o")
    check_output_path(truth_path(out), inputs, (), "-o (its truth file)")


def _cmd_cell(args) -> int:
    from . import cell_summary, load_cell

    print(cell_summary(load_cell(args.cell)))
    return EXIT_OK


CELL_VERBS = ("calibrate-sensor", "plan-calibration", "simulate-calibration", "register-bases", "calibrate-tcp")


def _cmd_cell_tcp(args) -> int:
    from . import BimAdaptError
    from .sense.tcp import calibrate_tcp_cell

    if args.sigma is not None and not (math.isfinite(args.sigma) and args.sigma > 0):
        raise BimAdaptError(f"--sigma: expected a touch 1-sigma > 0 mm, got {args.sigma}")
    cell, res = calibrate_tcp_cell(args.cell, args.poses, args.output, robot=args.robot, touch_sigma_mm=args.sigma)
    r = next(x for x in cell.robots if x.tool_calibration is not None)
    t = r.tool.frame or r.tool.value
    print(f"{args.output}: TCP of {r.name} from {res.n_poses} touches: X {t.x:.4f}, Y {t.y:.4f}, Z {t.z:.4f} mm "
          f"(A, B, C kept); 1-sigma {', '.join(f'{v:.4f}' for v in res.sigma_mm)} mm; residual RMS "
          f"{res.residual_rms_mm:.4f} mm")
    if r.tool.is_number:
        print(f"  enter it as TOOL_DATA[{r.tool.number}] on the controller")
    return EXIT_OK


def _cmd_cell_register(args) -> int:
    from .sense.base_registration import register_cell

    cell, reg = register_cell(args.cell, args.centres, args.output, robot_a=args.robot_a, robot_b=args.robot_b,
                              sigma_mm=args.sigma)
    print(f"{args.output}: T_a_b from {reg.n} placements, residual RMS {reg.residual_rms_mm:.4f} mm; 1-sigma "
          f"{', '.join(f'{v:.4f}' for v in reg.sigma_mm)} mm, {', '.join(f'{v:.5f}' for v in reg.sigma_deg)} deg")
    return EXIT_OK


def _cmd_cell_calibrate(args) -> int:
    from .sense.handeye import calibrate_cell

    at = _floats(args.at, (3, 4), "--at") if args.at else None
    cell, res = calibrate_cell(args.cell, args.scans, args.output, artefact=args.artefact, at=at)
    m = cell.sensor.mount
    print(f"{args.output}: hand-eye from {res.n_poses} poses ({res.n_points} points): mount "
          f"{{X {m.x:.4f}, Y {m.y:.4f}, Z {m.z:.4f}, A {m.a:.5f}, B {m.b:.5f}, C {m.c:.5f}}}")
    print(f"  1-sigma {', '.join(f'{v:.4f}' for v in res.sigma_mm)} mm, {', '.join(f'{v:.5f}' for v in res.sigma_deg)} deg; "
          f"residual RMS {res.residual_rms_mm:.4f} mm (expected {res.expected_rms_mm:.4f}); condition number "
          f"{res.condition_number:.3g}; fitted size {res.fitted_diameter_mm:.3f} mm ({cell.sensor.calibration.artefact})")
    return EXIT_OK


def _cmd_cell_plan(args) -> int:
    from .sense.handeye_plan import write_calibration_plan

    at = _floats(args.at, (3, 4), "--at")
    out = write_calibration_plan(args.cell, args.artefact, at, args.output, n=args.n, plan=args.plan)
    print(f"{args.output}: {out['poses']} flange poses ({out['seen']} see the artefact), all within the "
          f"{out['reach_mm']:g} mm reach; condition number {out['condition_number']:.3g}; "
          + ", ".join(Path(f).name for f in out["files"]))
    rp = out["repeatability"]
    print(f"  best 1-sigma this plan allows (sensor noise; repeatability ISO 9283 {rp.position_mm:g} mm / "
          f"{rp.orientation_deg:g} deg, 1-sigma {rp.sigma_mm:.4f} mm / {rp.sigma_deg:.4f} deg per axis): "
          f"{', '.join(f'{v:.4f}' for v in out['sigma_mm'])} mm, {', '.join(f'{v:.4f}' for v in out['sigma_deg'])} deg")
    return EXIT_OK


def _cmd_cell_simulate(args) -> int:
    from .sense.handeye import hand_eye_error
    from .sense.handeye_sim import write_simulated_calibration

    err = _floats(args.hand_eye_error, 2, "--hand-eye-error") if args.hand_eye_error else None
    at = _floats(args.at, (3, 4), "--at") if args.at else None
    sim, files = write_simulated_calibration(args.cell, args.artefact, args.output, at=at, n_poses=args.poses,
                                             seed=args.seed, hand_eye_error=err, realistic=not args.ideal,
                                             plan=args.plan)
    mm, deg = hand_eye_error(sim.T_flange_sensor_believed, sim.T_flange_sensor_true)
    print(f"{files[0]}: {sim.scan.n_profiles} profiles, {sim.scan.n_points} points of {sim.artefact.spec}; "
          f"true hand-eye off the cell's by {mm:.3f} mm / {deg:.3f} deg; truth in {files[1]}")
    return EXIT_OK


def _cell_parser(verb: str) -> argparse.ArgumentParser:
    c = argparse.ArgumentParser(prog=f"bimadapt cell {verb}")
    c.add_argument("--cell", required=True, metavar="CELL.toml")
    if verb == "calibrate-sensor":
        c.description = ("hand-eye calibration of the profiler from scans of a sphere, a step block or a plate "
                         "with a hole; writes a NEW cell file")
        c.add_argument("scans", nargs="+", metavar="SCAN")
        c.add_argument("--artefact", default=None, metavar="sphere:d=MM|step:h=MM|plate:d=MM,t=MM", help="default: named in the scans")
        c.add_argument("--at", default=None, metavar="X,Y,Z[,A]",
                       help="a step block's or plate's rough place (mm, its turn A about the vertical in deg); "
                            "default: meta.calibration.T_base_artefact of the scan")
        c.add_argument("-o", "--output", required=True, metavar="NEW_CELL.toml")
        c.set_defaults(func=_cmd_cell_calibrate)
    elif verb == "register-bases":
        c.description = "register one robot's base in another's from sphere centres measured by both"
        c.add_argument("--centres", required=True, metavar="CENTRES.csv",
                       help="one row per placement: a_x_mm,a_y_mm,a_z_mm,b_x_mm,b_y_mm,b_z_mm")
        c.add_argument("--robot-a", default=None, help="default: the sensor's robot")
        c.add_argument("--robot-b", default=None, help="default: the dispenser's robot")
        c.add_argument("--sigma", type=float, default=0.01, help="1-sigma of one measured centre per axis, mm")
        c.add_argument("-o", "--output", required=True, metavar="NEW_CELL.toml")
        c.set_defaults(func=_cmd_cell_register)
    elif verb == "calibrate-tcp":
        c.description = ("the nozzle's TCP by the four-point method from touch-up flange poses; writes a NEW cell "
                         "file")
        c.add_argument("--poses", required=True, metavar="TOUCHES.csv",
                       help="one touch per row: x_mm,y_mm,z_mm,a_deg,b_deg,c_deg (the flange, $TOOL=$NULLFRAME)")
        c.add_argument("--robot", default=None, help="default: the dispenser's robot")
        c.add_argument("--sigma", type=float, default=None,
                       help="1-sigma of a touch, mm (default: estimated from the residuals)")
        c.add_argument("-o", "--output", required=True, metavar="NEW_CELL.toml")
        c.set_defaults(func=_cmd_cell_tcp)
    elif verb == "plan-calibration":
        c.description = "flange poses to scan a calibration artefact from: a CSV and a KRL program"
        c.add_argument("--artefact", default=D.CALIBRATION_ARTEFACT, metavar="sphere:d=MM|step:h=MM|plate:d=MM,t=MM",
                       help=f"default {D.CALIBRATION_ARTEFACT}")
        c.add_argument("--at", required=True, metavar="X,Y,Z[,A]",
                       help="the sphere's centre (a step block's or plate's origin, A its turn about the vertical, "
                            "deg) in the robot's $WORLD, mm")
        c.add_argument("-n", type=int, default=30, help="number of poses (default 30)")
        c.add_argument("--plan", default="optimal", choices=("optimal", "spread"),
                       help="optimal: chosen for information from reachable candidate views (default); spread: a "
                            "fixed spread of views")
        c.add_argument("-o", "--output", required=True, metavar="DIR")
        c.set_defaults(func=_cmd_cell_plan)
    else:
        c.description = "simulated calibration scans of an artefact from a cell whose true hand-eye differs"
        c.add_argument("--artefact", default=D.CALIBRATION_ARTEFACT, metavar="sphere:d=MM|step:h=MM|plate:d=MM,t=MM",
                       help=f"default {D.CALIBRATION_ARTEFACT}")
        c.add_argument("--at", default=None, metavar="X,Y,Z[,A]", help="artefact's place, mm (default 1500,0,300)")
        c.add_argument("--poses", type=int, default=30)
        c.add_argument("--seed", type=int, default=0)
        c.add_argument("--hand-eye-error", default=None, metavar="MM,DEG",
                       help="true hand-eye error magnitudes (default: drawn up to 2 mm, 1 deg)")
        c.add_argument("--ideal", action="store_true", help="no robot repeatability jitter (default: the sensor robot's ISO 9283 repeatability)")
        c.add_argument("--plan", default="optimal", choices=("optimal", "spread"),
                       help="the poses: as plan-calibration makes them (default) or a fixed spread")
        c.add_argument("-o", "--output", required=True, metavar="DIR")
        c.set_defaults(func=_cmd_cell_simulate)
    return c


def _cmd_adapt(args) -> int:
    from . import adapt
    from .pipeline import AdaptOptions

    T = sigma = None
    if args.robot_pose:
        from .frames import pose_from_xyzabc

        x, y, z, a, b, c = _floats(args.robot_pose, 6, "--robot-pose")
        if max(abs(x), abs(y), abs(z)) > 1e9:
            raise BimAdaptError(f"--robot-pose: a position beyond 1e9 mm, got '{args.robot_pose}'")
        T = pose_from_xyzabc(x, y, z, c, b, a)  # KUKA A, B, C = about Z, Y, X
    if args.robot_sigma:
        sigma = _floats(args.robot_sigma, 2, "--robot-sigma")
        if min(sigma) < 0:
            raise BimAdaptError(f"--robot-sigma: expected two numbers >= 0 (mm, deg), got '{args.robot_sigma}'")
    options = AdaptOptions(force=args.force, T_site_robot=T, robot_sigma_mm=sigma[0] if sigma else None,
                           robot_sigma_deg=sigma[1] if sigma else None,
                           sensor=_sensor(args.sensor) if args.sensor else None)
    res = adapt(args.model, args.joint, args.scan, args.out, cell_path=args.cell, options=options,
                progress=None if args.json else _progress_bar("modelling"))
    for w in res.warnings:
        print(f"bimadapt: warning: {w}", file=sys.stderr)
    fp, pj = res.plan, res.perceived
    summary = {
        "joint": pj.joint_id, "profiles": pj.n_profiles, "usable": int(pj.ok.sum()),
        "waypoints": int(sum(bool(k) for k in fp.ok)), "length_mm": fp.length_mm, "volume_mm3": fp.volume_mm3,
        "duration_s": fp.duration_s, "refused": res.refused, "refusals": list(res.refusals), "quality": res.quality,
        "warnings": list(res.warnings), "forced": bool(res.refused and res.files.get("krl")),
        "files": {k: [str(x) for x in v] if isinstance(v, list) else str(v) for k, v in res.files.items()},
    }
    if args.json:
        from .jsonio import json_ready

        print(json.dumps(json_ready(summary), indent=2))
    else:
        print(f"joint {pj.joint_id}: {summary['usable']}/{pj.n_profiles} profiles usable, {summary['waypoints']} waypoints, "
              f"{fp.length_mm:.1f} mm, {fp.volume_mm3:.0f} mm3 of filler, {fp.duration_s:.1f} s")
        q = res.quality
        met = q["construction_tolerances_met"]
        print("quality: construction tolerances " + ("not measured (no usable profile)" if met is None else
              f"{'met' if met else 'NOT met'} ({q['profiles_beyond_construction_tolerances']} profile(s) beyond)"))
        for r in res.refusals:
            print(f"refused [{r.code.value}]: {r}")
        if summary["forced"]:
            print(f"FORCED (--force): the robot program was written past {len(res.refusals)} refusal(s)")
        elif res.refused and args.force:
            print("not forced: no robot program even with --force (the plan or the robot's reach forbids one)")
        names = [p.name for v in res.files.values() for p in (v if isinstance(v, list) else [v])]
        print(f"wrote {args.out}: " + ", ".join(sorted(names)))
    if res.refused and not summary["forced"]:  # forced, yet no program: still refused
        return EXIT_REFUSED
    return EXIT_OK


def _cmd_bench(args) -> int:
    from .bench import plan_lines, run_bench, summary_lines, write_json
    from .demo import ROOT

    on = _Stages(args, "bench").on

    def progress(k, n, rec):
        if on:
            print(f"[{k}/{n}] {rec['case']} {rec['method']}: {rec['profiles_fitted']}/{rec['profiles']} fitted, "
                  f"position mean {rec['position_mean_mm']:.4f} mm", file=sys.stderr)

    methods = tuple(m.strip() for m in args.methods.split(",")) if args.methods else None
    report = run_bench(ROOT, quick=args.quick, progress=progress, methods=methods, only=args.case, plots=args.plots)
    print("\n".join(summary_lines(report)))
    lines = plan_lines(report)
    if lines:
        print("\nplans against the truth (seed Tables 4.1-4.5):")
        print("\n".join(lines))
    if args.json:
        write_json(report, args.json)
    return EXIT_OK


def _cmd_localize(args) -> int:
    from . import localize as L

    c = args.loc_command
    if c == "calibrate-camera":
        cols, rows = args.board
        res = L.calibrate_camera(args.images, args.output, L.CheckerboardOptions(inner_corners=(cols, rows),
                                 square_mm=args.square_mm), name=args.name)
        print(f"{args.output}: camera calibrated from {len(res.used)} of {len(args.images)} image(s), "
              f"RMS reprojection error {res.rms_px:.3f} px")
    elif c == "marker-pose":
        rows = L.marker_pose(args.camera, args.marker, args.images, args.output, sequence=not args.stills)
        print(f"{args.output}: {len(rows)} pose row(s)")
    elif c == "print-marker":
        from .localize.printing import write_marker_sheet

        marker = L.stick_board() if args.marker == "stick_board" else L.parse_marker_spec(args.marker)
        write_marker_sheet(marker, args.output, dpi=args.dpi)
        print(f"{args.output}: printable sheet of {marker.name} (print at 100 %)")
    elif c == "calibrate-mapping":
        L.calibrate_mapping(args.rig, args.frames, args.output, sensors=args.sensors, knots=args.knots)
        print(f"{args.output}: mapping calibrated")
    elif c == "track":
        results = L.track(args.rig, args.site, args.inputs, args.output, sensors=args.sensors,
                          options=L.TrackOptions(stills=args.stills))
        good = sum(1 for r in results if getattr(r, "status", "") == "ok")
        print(f"{args.output}: {len(results)} frame(s), {good} with a tooth pose; track.csv and track.png written")
    else:
        out = L.simulate(args.output, L.SimulationOptions(marker=args.marker, source=args.source, frames=args.frames,
                         calibration_frames=args.calibration_frames, checkerboards=args.checkerboards,
                         image_model=args.image_model, seed=args.seed))
        print(f"{args.output}: simulated; " + ", ".join(f"{k}: {v}" for k, v in sorted(out.items())))
    return EXIT_OK


def _sensor(value):
    """The --sensor NAME|SPEC.json option's ProfilerSpec (SensorSpecError, exit 2, when unusable)."""
    from .sense.profiler import sensor_from

    return sensor_from(value, where="--sensor")


def _cmd_joints_discover(args) -> int:
    from .model.discover import discover_joints, summary_lines, write_discovered

    from .atomic import check_output_path

    review = args.review or str(Path(args.output).with_suffix(".csv"))
    from dataclasses import replace

    from .model.discover import DiscoverOptions

    check_output_path(args.output, [args.model], (), "-o")
    check_output_path(review, [args.model, args.output], (), "--review")
    options = replace(DiscoverOptions(), bevel_max_deg=max(args.bevel, DiscoverOptions().angle_tol_deg))
    dropped = []
    stages = _Stages(args, "joints discover")
    stages(f"finding facing faces {args.gap[0]:g}..{args.gap[1]:g} mm apart in {args.model}")
    proposals = discover_joints(args.model, gap_mm=args.gap, options=options, review=dropped)
    stages(f"writing {len(proposals)} proposed joint(s) to {args.output} and {review}")
    write_discovered(args.model, proposals, args.output, review, dropped=dropped)
    stages.done()
    print("\n".join(summary_lines(args.model, proposals, args.output, review)
                    + [f"  {len(dropped)} candidate(s) dropped, each with its reason in the review list"]))
    return EXIT_OK


def _discover_parser() -> argparse.ArgumentParser:
    from .model.discover import parse_gap_range

    d = _Parser(prog="bimadapt joints discover", formatter_class=_Help,
                description="propose joints (pairs of facing faces across a gap, parallel or bevelled) in a model "
                            "that carries none; writes a new model and a review list (docs/discovery.md)")
    d.add_argument("model", metavar="MODEL")
    d.add_argument("--gap", type=parse_gap_range, default=(2.0, 25.0), metavar="MIN..MAX",
                   help="gap range in mm, both ends inclusive (default 2..25)")
    d.add_argument("--bevel", type=float, default=8.0, metavar="DEG",
                   help="faces up to this far out of parallel make a bevel joint (default 8; 0: parallel gaps only)")
    d.add_argument("-o", "--output", required=True, metavar="OUT.ifc")
    d.add_argument("--review", default=None, metavar="OUT.csv",
                   help="review list, CSV or .json (default: OUT.csv beside OUT.ifc)")
    d.add_argument("--progress", action="store_true", help=_PROGRESS)
    d.set_defaults(func=_cmd_joints_discover)
    return d


def _iso_time(text):
    import datetime

    try:
        datetime.datetime.fromisoformat(text.replace("Z", "+00:00"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an ISO 8601 time such as 2026-12-14T08:00:00+00:00, got '{text}'") from None
    return text


def _cmd_batch(args) -> int:
    from .batch import BatchOptions, run_batch

    s = run_batch(args.models, args.scans, args.out, cell_path=args.cell, workers=args.workers,
                  scheduler=args.scheduler, progress=not args.json,
                  options=BatchOptions(force=args.force, created=args.created))
    if args.json:
        print(json.dumps({"counts": s.counts, "ran": s.ran, "reused": s.reused, "wall_s": s.wall_s,
                          "engine": s.engine, "summary": [str(s.csv_path), str(s.json_path)]}, indent=2))
    else:
        print("\n".join(s.lines()))
        for r in s.rows:
            if r["status"] == "failed":
                print(f"failed: {r['folder']}: {r['error']}")
    return s.exit_code


def _cmd_host(args) -> int:
    from .hostapi import SERVE_FLAG, main as host_main

    if args.serve:
        if args.request is not None:
            print("bimadapt host: error: --serve reads its requests from stdin: give no REQUEST.json", file=sys.stderr)
            return EXIT_BAD_INPUT
        return host_main([SERVE_FLAG])
    if args.request is None:
        print("bimadapt host: error: give REQUEST.json (or - for stdin), or --serve", file=sys.stderr)
        return EXIT_BAD_INPUT
    return host_main([args.request] + ([args.response] if args.response else []))


_PROGRESS = "show progress on stderr (the default on a terminal, unless --json)"


class _Help(argparse.HelpFormatter):
    """Help that shows each option's default, unless it is None, False or already in the text."""

    def _get_help_string(self, action):
        h = action.help or ""
        d = action.default
        if "default" in h or d is None or d is False or d is argparse.SUPPRESS or not action.option_strings:
            return h
        shown = f"{d[0]:g}..{d[1]:g}" if isinstance(d, tuple) and len(d) == 2 else d
        return f"{h} (default: {shown})" if h else f"(default: {shown})"


def _with_help(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """``parser`` and all its subcommands' parsers with the _Help formatter."""
    parser.formatter_class = _Help
    for a in parser._actions:
        if isinstance(a, argparse._SubParsersAction):
            for sp in a.choices.values():
                _with_help(sp)
    return parser


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="bimadapt", description="BIM-driven adaptive joint work for construction robots.")
    p.add_argument("--version", action="version", version=f"bimadapt {__version__}")
    sub = p.add_subparsers(dest="command", required=True)

    v = sub.add_parser("validate", help="validate models (express rules, IDS, USD validation, bimadapt metadata)")
    v.add_argument("models", nargs="+", metavar="MODEL")
    v.add_argument("--progress", action="store_true", help=_PROGRESS)
    from .model.validate import FULL_CHECK_MAX_BYTES, SCOPES

    v.add_argument("--schema", choices=SCOPES, default="auto",
                   help="IFC: full = the whole file (express rules, IDS) and the joints; joints = the joint contract "
                        "only (every joint's relations, psets, task, workpieces); auto (default) = full up to "
                        f"{FULL_CHECK_MAX_BYTES / 1e6:g} MB, else joints (docs/loading.md)")
    v.set_defaults(func=_cmd_validate)

    j = sub.add_parser("joints", help="list a model's joints with ids, kinds and workpieces; "
                                      "`joints discover MODEL --gap 2..25 -o OUT.ifc` proposes joints",
                       description="List a model's joints with their ids, kinds and workpieces.",
                       epilog="To propose joints in a model that has none: bimadapt joints discover MODEL "
                              "[--gap 2..25] -o OUT.ifc [--review OUT.csv] (see bimadapt joints discover --help).")
    j.add_argument("model", metavar="MODEL")
    j.add_argument("--json", action="store_true", help="machine-readable output")
    j.set_defaults(func=_cmd_joints)

    si = sub.add_parser("simulate", help="simulate a scan of a joint over an as-built, with ground truth")
    si.add_argument("model", metavar="MODEL")
    si.add_argument("--joint", default=None, help="joint id (default: the model's only joint)")
    si.add_argument("--as-built", required=True, metavar="NAME|SPEC.json",
                    help="straight, left-right, up-down, roll, narrow-wide, virtual-joint, random-joint, door-frame, "
                         "arbitrary-object, field, or a SPEC.json")
    si.add_argument("--sensor", default=D.DEFAULT_SENSOR, metavar="NAME|SPEC.json",
                    help="gocator2350 | hokuyo-urg04lx | a SPEC.json of ProfilerSpec fields (docs/scan-format.md)")
    si.add_argument("--condition", default=D.CLI_SIMULATE_CONDITION, choices=D.CONDITIONS, help="ideal | realistic")
    si.add_argument("--seed", type=_whole_number, default=0, help="the one random seed")
    si.add_argument("--step", type=_positive_float, default=None, help="profile spacing, mm (default: the joint's metadata)")
    si.add_argument("-o", "--output", required=True, metavar="SCAN.npz")
    si.add_argument("--progress", action="store_true", help=_PROGRESS)
    si.set_defaults(func=_cmd_simulate)

    ce = sub.add_parser("cell", help="check a robot cell file and summarise it; `cell calibrate-sensor|"
                                     "plan-calibration|simulate-calibration|register-bases|calibrate-tcp` calibrate the cell",
                        description="check a robot cell file and summarise it. Calibration: bimadapt cell "
                                    "plan-calibration|simulate-calibration|calibrate-sensor|register-bases|calibrate-tcp --help")
    ce.add_argument("cell", metavar="CELL.toml")
    ce.set_defaults(func=_cmd_cell)

    ad = sub.add_parser("adapt", help="model + scan -> perceived joint, adapted plan, KRL and tables")
    ad.add_argument("model", metavar="MODEL")
    ad.add_argument("--joint", default=None, help="joint id (default: the model's only joint)")
    ad.add_argument("--scan", required=True, metavar="SCAN.npz|SCAN.csv")
    ad.add_argument("--sensor", default=None, metavar="NAME|SPEC.json",
                    help="the profiler that took the scan (default: the scan's meta.sensor; needed for a .csv scan)")
    ad.add_argument("--cell", default=None, metavar="CELL.toml", help="robot cell (default: the dissertation's)")
    ad.add_argument("--out", required=True, metavar="DIR")
    ad.add_argument("--force", action="store_true", help="write the KRL even when the checks refuse it")
    ad.add_argument("--robot-pose", default=None, metavar="X,Y,Z,A,B,C",
                    help="the robot's pose estimate in the site model (mm, KUKA A/B/C deg); default: the scan's frame")
    ad.add_argument("--robot-sigma", default=None, metavar="MM,DEG", help="its 1-sigma uncertainty")
    ad.add_argument("--json", action="store_true", help="machine-readable summary")
    ad.set_defaults(func=_cmd_adapt)

    be = sub.add_parser("bench", help="accuracy and speed benchmark of the modelling stage (seeded cases)")
    be.add_argument("--quick", action="store_true", help="a short run: fewer specimens")
    be.add_argument("--json", default=None, metavar="PATH", help="write the records as JSON")
    be.add_argument("--plots", default=None, metavar="DIR", help="write the per-specimen plan plots (Figs 4.32-4.34) here")
    be.add_argument("--methods", default=None, help="comma-separated subset of default,seed-grcsm,mrcsm,cicp,icp")
    be.add_argument("--case", action="append", default=None, help="run only cases whose name starts with this (repeatable)")
    be.add_argument("--progress", action="store_true", help="one line per record on stderr (the default on a terminal)")
    be.set_defaults(func=_cmd_bench)

    lo = sub.add_parser("localize", help="camera-marker localization of a construction machine (chapter 2)")
    los = lo.add_subparsers(dest="loc_command", required=True)
    cc = los.add_parser("calibrate-camera", help="intrinsics from checkerboard images")
    cc.add_argument("images", nargs="+", metavar="IMAGE")
    cc.add_argument("--board", default=(9, 6), type=_board, help="inner corners, COLSxROWS (default 9x6)")
    cc.add_argument("--square-mm", type=_positive_float, default=30.0, help="checkerboard square size, mm")
    cc.add_argument("--name", default="")
    cc.add_argument("-o", "--output", required=True, metavar="camera.json")
    mp = los.add_parser("marker-pose", help="marker poses with uncertainty, per image, as CSV")
    mp.add_argument("--camera", required=True, metavar="camera.json")
    mp.add_argument("--marker", action="append", required=True, metavar="SPEC",
                    help="NAME:id=3,size=584 (one tag) or NAME:ids=10-17,columns=4,size=230,gap=70 (a board)")
    mp.add_argument("images", nargs="+", metavar="IMAGE")
    mp.add_argument("--stills", action="store_true",
                    help="the images are unrelated stills: no flip is resolved by the previous image's pose")
    mp.add_argument("-o", "--output", required=True, metavar="poses.csv")
    pm = los.add_parser("print-marker", help="a printable sheet (PDF at 1:1, or PNG) of a marker with its frame drawn")
    pm.add_argument("--marker", required=True, metavar="SPEC",
                    help="NAME:id=3,size=584, NAME:ids=10-17,columns=4,size=230,gap=70, or stick_board")
    pm.add_argument("--dpi", type=int, default=300, help="PNG resolution (default 300)")
    pm.add_argument("-o", "--output", required=True, metavar="SHEET.pdf")
    cm = los.add_parser("calibrate-mapping", help="fit the bucket's generalized mapping from a sweep")
    cm.add_argument("--rig", required=True, metavar="rig.json")
    cm.add_argument("frames", nargs="+", metavar="FRAMES")
    cm.add_argument("--sensors", default=None, metavar="sensors.csv")
    cm.add_argument("--knots", type=int, default=None)
    cm.add_argument("-o", "--output", required=True, metavar="mapping.json")
    tr = los.add_parser("track", help="tooth pose, grade deviation and utility warnings per frame")
    tr.add_argument("--rig", required=True, metavar="rig.json")
    tr.add_argument("--site", default=None, metavar="site.ifc")
    tr.add_argument("inputs", nargs="+", metavar="IMAGES_OR_VIDEO")
    tr.add_argument("--sensors", default=None, metavar="sensors.csv")
    tr.add_argument("--stills", action="store_true",
                    help="the frames are unrelated stills: no flip is resolved by the previous frame's pose")
    tr.add_argument("-o", "--output", required=True, metavar="OUT")
    ls = los.add_parser("simulate", help="rendered image sequences with ground truth")
    ls.add_argument("-o", "--output", required=True, metavar="OUT")
    ls.add_argument("--frames", type=int, default=20, help="tracking frames")
    ls.add_argument("--calibration-frames", type=int, default=60, help="frames of the mapping calibration sweep")
    ls.add_argument("--checkerboards", type=int, default=8, help="checkerboard images for the camera calibration")
    ls.add_argument("--marker", default="tag", choices=("tag", "board"), help="the marker on the machine")
    ls.add_argument("--source", default="cable_potentiometer", choices=("cable_potentiometer", "key_marker", "rotary_marker"),
                    help="the bucket angle's sensor")
    ls.add_argument("--image-model", default="default", choices=("default", "low_light", "motion_blur"),
                    help="the rendered images' degradation")
    ls.add_argument("--seed", type=int, default=0, help="the one random seed")
    for p_ in (cc, mp, pm, cm, tr, ls):
        p_.set_defaults(func=_cmd_localize)

    sc = sub.add_parser("scan", help="look at, convert and import scans")
    scs = sc.add_subparsers(dest="scan_command", required=True)
    sh = scs.add_parser("show", help="PNG of a scan: 3D points coloured by profile, one profile in 2D")
    sh.add_argument("scan", metavar="SCAN", help=".npz or profile .csv")
    sh.add_argument("-o", "--out", required=True, metavar="PNG")
    sh.add_argument("--profile", type=int, default=None, help="the profile drawn in 2D (default: the middle one)")
    sh.set_defaults(func=_cmd_scan_show)
    cv = scs.add_parser("convert", help="between .npz, profile .csv, and (export) .ply/.pcd")
    cv.add_argument("input", metavar="IN")
    cv.add_argument("output", metavar="OUT")
    cv.add_argument("--sensor", default=None, metavar="NAME|SPEC.json",
                    help="the profiler that took the scan, written into meta.sensor (needed from a .csv to an .npz)")
    cv.set_defaults(func=_cmd_scan_convert)
    im = scs.add_parser("import", help="a PLY/PCD cloud in world coordinates, sliced by a joint's collection plan")
    im.add_argument("cloud", metavar="CLOUD")
    im.add_argument("--model", required=True)
    im.add_argument("--joint", required=True)
    im.add_argument("--sensor", default=D.DEFAULT_SENSOR, metavar="NAME|SPEC.json")
    im.add_argument("--step", type=_positive_float, default=None, help="profile spacing, mm (default: the joint's metadata)")
    im.add_argument("--slab", type=_positive_float, default=None, help="slab thickness around each scan plane, mm (default: the step)")
    im.add_argument("--fov", action="store_true", help="keep only points inside the sensor's field of view")
    im.add_argument("-o", "--output", required=True, metavar="SCAN.npz")
    im.set_defaults(func=_cmd_scan_import)

    ba = sub.add_parser("batch", help="adapt every joint with a scan of many models, on Dask (a local cluster by default)")
    ba.add_argument("models", nargs="+", metavar="MODEL")
    ba.add_argument("--scans", required=True, metavar="DIR", help="scans: DIR/<model>/<joint>.npz, else DIR/<joint>.npz")
    ba.add_argument("--cell", default=None, metavar="CELL.toml", help="robot cell (default: the dissertation's)")
    ba.add_argument("--out", required=True, metavar="DIR", help="DIR/<model>/<joint>/ per job, DIR/batch_summary.csv/.json")
    ba.add_argument("--workers", type=_whole_number, default=None, metavar="N",
                    help="local worker processes (default: one per CPU); 0 = serially, without Dask")
    ba.add_argument("--scheduler", default=None, metavar="ADDRESS", help="an existing Dask scheduler, e.g. tcp://host:8786")
    ba.add_argument("--force", action="store_true", help="write the KRL even when the checks refuse it")
    ba.add_argument("--created", type=_iso_time, default=None, metavar="ISO8601",
                    help="the created time written into every output (default: when each job's inputs last changed)")
    ba.add_argument("--json", action="store_true", help="machine-readable summary")
    ba.set_defaults(func=_cmd_batch)

    h = sub.add_parser("host", help="answer one host-protocol request (the CAD plugins' client; docs/host-protocol.md)")
    h.add_argument("request", nargs="?", default=None, metavar="REQUEST.json", help="the request, or - for stdin")
    h.add_argument("response", nargs="?", default=None, metavar="RESPONSE.json",
                   help="where to write the response (default or -: stdout)")
    h.add_argument("--serve", action="store_true",
                   help="answer requests until stdin ends, one JSON line each way (the long-lived core)")
    h.set_defaults(func=_cmd_host)

    d = sub.add_parser("demo", help="the main job on the shipped sample")
    d.add_argument("--out", default="out/demo", help="output folder (default out/demo)")
    d.add_argument("--model", default=None, help="model (default: the shipped specimen)")
    d.add_argument("--joint", default=None, help="joint id (default: the model's first joint)")
    d.add_argument("--as-built", default=None,
                   help=f"the simulated as-built (default: {D.as_built_default_text()}; left-right on the shipped specimen)")
    d.add_argument("--json", action="store_true", help="machine-readable summary")
    d.set_defaults(func=_cmd_demo)
    return _with_help(p)


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def main(argv=None) -> int:
    """Run one command; every failure ends in one line on stderr and an exit code of bimadapt.errors."""
    import os

    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:2] == ["joints", "discover"]:
        args = _discover_parser().parse_args(argv[2:])
    elif argv[:1] == ["cell"] and len(argv) > 1 and argv[1] in CELL_VERBS:
        args = _cell_parser(argv[1]).parse_args(argv[2:])
    else:
        args = build_parser().parse_args(argv)
    try:
        code = args.func(args)
        sys.stdout.flush()
        return code
    except BimAdaptError as exc:
        print(f"bimadapt: error: {_one_line(exc)}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("bimadapt: interrupted; no output was changed", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        # the reader went away (| head): nothing more to say, and no traceback at exit either
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), sys.stdout.fileno())
        return EXIT_BROKEN_PIPE
    except Exception as exc:  # a bug: one line, exit 3 (never 1, which reads as "refused")
        if os.environ.get("BIMADAPT_DEBUG"):
            raise
        where = ""
        tb = exc.__traceback__
        while tb is not None:
            where = f" at {Path(tb.tb_frame.f_code.co_filename).name}:{tb.tb_lineno}"
            tb = tb.tb_next
        print(f"bimadapt: internal error: {type(exc).__name__}: {_one_line(exc)[:300]}{where} "
              "(please report it; BIMADAPT_DEBUG=1 shows the traceback)", file=sys.stderr)
        return EXIT_INTERNAL


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
