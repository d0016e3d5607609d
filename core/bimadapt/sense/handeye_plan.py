"""Which flange poses to scan a calibration sphere from, checked for observability and reach.

A pose set determines all six hand-eye parameters only when the views differ in orientation: the
sensor looks at the sphere from directions on a cone of tilts around the vertical (15-60 deg) and
around it in azimuth (golden-angle steps), is rolled about its beam (-90..+90 deg), cuts the sphere
at different chord heights (the scan plane offset from the centre by up to 0.6 R) and at different
places along the laser line (+-0.4 of the field-of-view width) and depths (+-30 % of the standoff).
Pure translations leave the hand-eye translation and the sphere centre inseparable; that is what
the condition number (bimadapt.sense.handeye) catches.

Reach: the poses are given in the robot's $WORLD (the program runs with $BASE=$NULLFRAME; $WORLD =
$ROBROOT on a floor-mounted robot). A flange position is reachable when its distance from the root is at most the robot's published reach
and its distance from axis 1 at least ``MIN_RADIUS_MM`` (the inner singularity). That is an
envelope, not a kinematic model: check the program in T1 first.

The program (KRL, KSS 8.x): a PTP to each pose in the base the cell names, the sensor's tool, and a
WAIT for the scan (the profiler triggers on the robot's standstill or an operator).

Example::

    from bimadapt.sense.handeye_plan import plan_poses
    plan = plan_poses((1500, 0, 400), Sphere(50), GOCATOR_2350, cell.sensor.T_flange_sensor, 30)
    plan.T_base_flange      # (30, 4, 4)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..frames import frame_from_axes, invert, pose_to_xyzabc
from .artefact import Sphere
from .profiler import ProfilerSpec

PUBLISHED_REACH_MM = {
    "KR120 R2700": 2701.0,   # KR 120 R2700-2 data sheet
    "KR120 R2500": 2496.0,
    "KR120 R3100": 3100.0,
    "KR120": 2701.0,         # variant not stated (the dissertation's cell): the R2700-2 assumed
}
ROLL = 90.0
CHORD = 0.6
ALONG = 0.4
"""Sphere offsets along the laser line: up to this fraction of the field-of-view width."""
DEPTH = 0.3
"""Standoffs vary by up to this fraction of the profiler's standoff."""
MIN_RADIUS_MM = 500.0
"""Nearest flange distance from axis 1 accepted (the wrist over the robot's foot is singular)."""


def published_reach_mm(model: str) -> float:
    """The published reach (mm) of a robot model string such as 'KUKA KR120 R2700-2'."""
    key = " ".join(model.upper().replace("KUKA", "").replace("KR 120", "KR120").split())
    for name in sorted(PUBLISHED_REACH_MM, key=len, reverse=True):
        if key.startswith(name):
            return PUBLISHED_REACH_MM[name]
    raise ValueError(f"robot model '{model}': no published reach known (known: {', '.join(sorted(PUBLISHED_REACH_MM))})")


def reachable(T_base_flange, reach_mm: float) -> np.ndarray:
    """(P,) bool: flange positions inside the envelope (MIN_RADIUS_MM .. reach_mm from the root)."""
    p = np.asarray(T_base_flange, float)[:, :3, 3]
    return (np.linalg.norm(p, axis=1) <= reach_mm) & (np.hypot(p[:, 0], p[:, 1]) >= MIN_RADIUS_MM)


@dataclass(frozen=True, eq=False)
class CalibrationPlan:
    """T_base_flange : (P, 4, 4) mm, the flange poses. T_base_sensor : (P, 4, 4) the sensor poses
    they give with the believed hand-eye. centre_mm : (3,) where the sphere is expected."""

    T_base_flange: np.ndarray
    T_base_sensor: np.ndarray
    centre_mm: np.ndarray


def plan_poses(centre, sphere: Sphere, spec: ProfilerSpec, T_flange_sensor, n: int = 30,
               max_tilt_deg: float = 60.0) -> CalibrationPlan:
    """``n`` flange poses that view the artefact (a Sphere, StepBlock or PlateWithHole) at ``centre``
    (3,) mm (or its pose (4, 4): its origin) in varied orientations, tilted from the vertical."""
    if n < 1:
        raise ValueError(f"n: need at least one pose, got {n}")
    c = np.asarray(centre, float)
    c = (c[:3, 3] if c.shape == (4, 4) else c).reshape(3)
    s0 = spec.default_standoff_mm
    golden = math.pi * (3.0 - math.sqrt(5.0))
    Ts = []
    for k in range(n):
        f = (k + 0.5) / n
        tilt = math.radians(15.0 + (max_tilt_deg - 15.0) * ((k * 7) % n) / max(n - 1, 1))
        az = k * golden
        roll = math.radians(-ROLL + 2.0 * ROLL * ((k * 11) % n) / max(n - 1, 1))
        d = -np.array([math.sin(tilt) * math.cos(az), math.sin(tilt) * math.sin(az), math.cos(tilt)])
        ref = np.array([0.0, 0.0, 1.0]) if abs(d[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
        x0 = np.cross(ref, d)
        x0 /= np.linalg.norm(x0)
        y0 = np.cross(d, x0)
        x = math.cos(roll) * x0 + math.sin(roll) * y0
        y = np.cross(d, x)
        depth = s0 * (1.0 + DEPTH * math.sin(2.0 * math.pi * f * 3.0))
        chord = CHORD * sphere.scale_mm * math.sin(2.0 * math.pi * f * 5.0 + 0.3)
        along = ALONG * spec.width_at(depth) * math.sin(2.0 * math.pi * f * 2.0 + 1.0)
        origin = c - depth * d - chord * y - along * x
        Ts.append(frame_from_axes(x, y, d, origin))
    T_bs = np.stack(Ts)
    return CalibrationPlan(T_bs @ invert(T_flange_sensor), T_bs, c)


def plan_rows(T_base_flange) -> list[dict]:
    """CSV rows: pose, x_mm, y_mm, z_mm, a_deg, b_deg, c_deg (KUKA A about Z, B about Y, C about X)."""
    rows = []
    for i, T in enumerate(np.asarray(T_base_flange, float)):
        x, y, z, rx, ry, rz = pose_to_xyzabc(T)
        rows.append({"pose": i + 1, "x_mm": x, "y_mm": y, "z_mm": z, "a_deg": rz, "b_deg": ry, "c_deg": rx})
    return rows


def krl_program(T_base_flange, name: str = "HANDEYE_CAL", base=None, tool_comment: str = "",
                wait_s: float = 1.0) -> tuple[str, str]:
    """The (src, dat) texts (LF; CRLF on writing) of a program that visits each flange pose with a
    PTP ($TOOL = $NULLFRAME: the poses are the flange's) and waits ``wait_s`` for the scan.

    base : a controller base number (BASE_DATA[n]) or None for $NULLFRAME (the robot's root).
    """
    from ..execute.krl import MAX_NAME, _comment, _dat, _frame, _src

    if not name or len(name) > MAX_NAME or not name.replace("_", "").isalnum() or name[0].isdigit():
        raise ValueError(f"name: '{name}' is not a KRL name of at most {MAX_NAME} characters")
    T = np.asarray(T_base_flange, float)
    head = [_comment(f"; hand-eye calibration: {len(T)} flange poses, a scan of the sphere at each"),
            _comment("; generated by bimadapt cell plan-calibration; run in T1 first")]
    if tool_comment:
        head.append(_comment(f"; {tool_comment}"))
    body = [";FOLD INI", "  ;FOLD BASISTECH INI", "    GLOBAL INTERRUPT DECL 3 WHEN $STOPMESS==TRUE DO IR_STOPM ( )",
            "    INTERRUPT ON 3", "    BAS (#INITMOV,0 )", "  ;ENDFOLD (BASISTECH INI)", ";ENDFOLD (INI)",
            "$BASE=" + (f"BASE_DATA[{int(base)}]" if base is not None else "$NULLFRAME"),
            "$TOOL=$NULLFRAME", "$IPO_MODE=#BASE"]
    body += [f"$VEL_AXIS[{i}]=20" for i in range(1, 7)]
    dat = []
    for i, Ti in enumerate(T):
        p = f"XCAL{i + 1}"
        dat.append(f"DECL FRAME {p}={_frame(Ti, 3)}")
        body += [f"PTP {p}", f"WAIT SEC {wait_s:g}", f"; scan {i + 1} of {len(T)} at standstill"]
    return _src(name, head, body), _dat(name, head, dat)


def write_calibration_plan(cell_path, artefact, at, out_dir, n: int = 30, name: str = "HANDEYE_CAL") -> dict:
    """`bimadapt cell plan-calibration`: DIR/calibration_poses.csv and the KRL pair DIR/NAME.src/.dat.

    at : the artefact's place (bimadapt.sense.handeye_sim.artefact_pose: x, y, z mm [, a deg]).

    The poses are checked for reach (the sensor robot's published reach) and observability (the
    condition number of the calibration on noise-free simulated profiles; bimadapt.sense.handeye).
    Returns {"poses", "reachable", "condition_number", "files"}; an unreachable or unobservable plan
    raises CalibrationRefused (exit 1) and writes nothing.
    """
    import csv
    import io
    from pathlib import Path

    from ..atomic import write_bytes, write_text
    from ..model.cell import load_cell
    from .artefact import parse_artefact
    from .handeye import CalibrationRefused, HandEyeOptions, Refusal, condition_number, plan_bound
    from .handeye_sim import artefact_pose, artefact_profiles

    cell = load_cell(cell_path)
    sphere = parse_artefact(artefact)
    spec = cell.sensor.spec
    T_fs = cell.sensor.T_flange_sensor
    T_art = artefact_pose(at)
    plan = plan_poses(T_art, sphere, spec, T_fs, n)
    robot = cell.sensor_robot
    try:
        reach = published_reach_mm(robot.model)
    except ValueError as e:
        from ..errors import CellFileError

        raise CellFileError(f"{cell_path}: robots.{robot.name}.model: {e}") from None
    ok = reachable(plan.T_base_flange, reach)
    if not ok.all():
        bad = ", ".join(str(i + 1) for i in np.flatnonzero(~ok)[:5])
        raise CalibrationRefused(Refusal.TOO_FEW_POSES,
                                 f"--at {tuple(float(v) for v in plan.centre_mm)}: pose(s) {bad} outside the reach of "
                                 f"{robot.model} ({reach:g} mm, at least {MIN_RADIUS_MM:g} mm from axis 1); "
                                 "place the sphere nearer the robot")
    profiles = artefact_profiles(sphere, T_art, plan.T_base_sensor, spec)
    seen = sum(len(p) >= HandEyeOptions().min_points for p in profiles)
    cond = condition_number(plan.T_base_flange, profiles, T_fs, sphere, T_art)
    limit = HandEyeOptions().max_condition
    if seen < HandEyeOptions().min_poses or not cond <= limit:
        raise CalibrationRefused(Refusal.ILL_CONDITIONED,
                                 f"planned poses: {seen} see the sphere, condition number {cond:.3g} (limit {limit:g})")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    buf = io.StringIO()
    rows = plan_rows(plan.T_base_flange)
    w = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: (f"{v:.4f}" if isinstance(v, float) else v) for k, v in r.items()})
    files = [write_text(out / "calibration_poses.csv", buf.getvalue())]
    # $BASE=$NULLFRAME: the poses are in the robot's $WORLD (= $ROBROOT on a floor-mounted robot),
    # where the reach check holds; the hand-eye transform does not depend on the base chosen
    src, dat = krl_program(plan.T_base_flange, name, base=None,
                           tool_comment=f"sphere {sphere.spec} at {tuple(round(float(v), 1) for v in plan.centre_mm)} "
                                        f"mm; condition number {cond:.3g}")
    for suffix, text in ((".src", src), (".dat", dat)):
        files.append(write_bytes(out / f"{name}{suffix}", text.replace("\n", "\r\n").encode("ascii")))
    # what the plan allows with the profiler's noise and the default repeatability (Cramer-Rao)
    C = plan_bound(plan.T_base_flange, profiles, T_fs, sphere, T_art, HandEyeOptions(sensor_sigma_mm=spec.sigma_range_mm))
    sig = np.sqrt(np.diag(C))
    return {"poses": len(rows), "seen": seen, "reach_mm": reach, "condition_number": cond, "files": files,
            "sigma_mm": sig[:3], "sigma_deg": sig[3:6]}
