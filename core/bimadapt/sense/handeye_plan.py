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
from .artefact import Sphere, artefact_pose, artefact_profiles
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


TARGET = (0.01, 0.005)
"""Issue 18's target (mm, deg): the weights of the optimal plan's criterion."""
CRITERIA = {"target": (1.0 / TARGET[0] ** 2, 1.0 / TARGET[1] ** 2), "translation": (1.0, 0.0)}
"""optimal_plan's criteria: weights (per mm^2 of the translation's variances, per deg^2 of the
rotation's) of the A-optimal sum. "target": both against issue 18's TARGET; "translation": the
translation block alone (the trace of its covariance, the mean squared translation error)."""


def candidate_sensor_poses(centre, artefact, spec: ProfilerSpec, n: int = 600, seed: int = 0,
                           max_tilt_deg: float = 70.0, chord: float = 0.85) -> np.ndarray:
    """(n, 4, 4) sensor poses viewing the artefact at ``centre`` ((3,) or its pose (4, 4)), drawn
    from ``numpy.random.default_rng(seed)``: the beam tilted from the vertical uniformly over the
    cap up to ``max_tilt_deg``, any azimuth, any roll about the beam, the scan plane offset from the
    artefact's origin by up to ``chord`` x its scale, the origin up to ALONG of the field of view's
    width along the line and the standoff within +-DEPTH."""
    c = np.asarray(centre, float)
    c = (c[:3, 3] if c.shape == (4, 4) else c).reshape(3)
    rng = np.random.default_rng(seed)
    s0 = spec.default_standoff_mm
    cos_t = rng.uniform(math.cos(math.radians(max_tilt_deg)), 1.0, n)
    az, roll = rng.uniform(0.0, 2 * math.pi, n), rng.uniform(-math.pi, math.pi, n)
    off, along, depth = rng.uniform(-1, 1, n), rng.uniform(-1, 1, n), rng.uniform(-1, 1, n)
    Ts = []
    for k in range(n):
        st = math.sqrt(1.0 - cos_t[k] ** 2)
        d = -np.array([st * math.cos(az[k]), st * math.sin(az[k]), cos_t[k]])
        ref = np.array([0.0, 0.0, 1.0]) if abs(d[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
        x0 = np.cross(ref, d)
        x0 /= np.linalg.norm(x0)
        y0 = np.cross(d, x0)
        x = math.cos(roll[k]) * x0 + math.sin(roll[k]) * y0
        y = np.cross(d, x)
        z = s0 * (1.0 + DEPTH * depth[k])
        origin = c - z * d - chord * artefact.scale_mm * off[k] * y - ALONG * spec.width_at(z) * along[k] * x
        Ts.append(frame_from_axes(x, y, d, origin))
    return np.stack(Ts)


def ik_reachable(T_robroot_flange, kinematics: str) -> np.ndarray:
    """(P,) bool: flange poses (P, 4, 4) in the robot's root that one inverse-kinematics solution
    of the robot model ``kinematics`` (bimadapt.hardware.robot) reaches within the reach check's
    margins (bimadapt.execute.kinematics: axis ranges less 2 deg, |A5| >= 5 deg, the arm not
    stretched, the wrist centre >= 150 mm from A1); standstill poses, so no speed check."""
    from ..execute.kinematics import ReachOptions, _first_failure
    from ..hardware.robot import load_robot

    robot = load_robot(kinematics)
    o = ReachOptions()
    lo, hi = robot.lower_deg + o.margin_deg, robot.upper_deg - o.margin_deg
    T = np.asarray(T_robroot_flange, float).reshape(-1, 4, 4)
    sols = robot.ik(T)
    w = robot.wrist_centre(T)
    rho = np.hypot(w[:, 0], w[:, 1])
    ok = np.zeros(len(T), bool)
    for i in range(len(T)):
        for q in sols[i]:
            if np.isfinite(q).all() and _first_failure(robot, q[None], rho[i:i + 1], np.ones(0), lo, hi,
                                                       robot.speed_deg_s, o) is None:
                ok[i] = True
                break
    return ok


def cell_reachable(T_base_flange, cell) -> np.ndarray:
    """(P,) bool: flange poses in the sensor robot's $WORLD that it reaches: by its kinematic
    model (ik_reachable) when the cell file names one, else the published-reach envelope."""
    robot = cell.sensor_robot
    if robot.kinematics:
        return ik_reachable(T_base_flange, robot.kinematics)
    return reachable(T_base_flange, published_reach_mm(robot.model))


@dataclass(frozen=True, eq=False)
class OptimalPlan:
    """An information-optimal calibration plan. plan : the CalibrationPlan. covariance : (6+k,
    6+k) its Cramer-Rao bound (mm, deg) at the believed mount. candidates / reachable / seen : the
    counts of the candidate set. criterion : sum of the hand-eye variances over TARGET^2."""

    plan: CalibrationPlan
    covariance: np.ndarray
    candidates: int
    reachable: int
    seen: int
    criterion: float


def optimal_plan(centre, artefact, cell, n: int = 30, candidates: int = 600, seed: int = 0, options=None,
                 exchange_rounds: int = 2, max_tilt_deg: float = 70.0, criterion: str = "target") -> OptimalPlan:
    """``n`` flange poses chosen for information: from ``candidates`` random views
    (candidate_sensor_poses) the reachable ones (cell_reachable) whose noise-free profile at the
    believed mount has at least 2 x min_points points, greedily the pose that most lowers the
    target-weighted A-optimal criterion sum_j C_jj / TARGET_j^2 over the hand-eye's six parameters
    (C the Cramer-Rao bound of the set, the artefact's pose marginalised: pose_information, the
    information of the GLS estimate), then ``exchange_rounds`` passes of exchanging each chosen pose
    for the best other candidate (Fedorov's exchange) while it lowers the criterion. No pose twice.

    options : HandEyeOptions of the noise (default: HandEyeOptions.for_cell(cell)). criterion : a
    key of CRITERIA, the weights of the sum ("target": sum_j C_jj / TARGET_j^2 as above;
    "translation": the trace of the translation block). Raises ValueError when fewer than ``n``
    candidates are usable.
    """
    from .handeye import HandEyeOptions, pose_information

    o = options or HandEyeOptions.for_cell(cell)
    spec = cell.sensor.spec
    T_fs = cell.sensor.T_flange_sensor
    T_art = artefact_pose(centre)
    T_bs = candidate_sensor_poses(T_art, artefact, spec, candidates, seed, max_tilt_deg)
    T_bf = T_bs @ invert(T_fs)
    ok = cell_reachable(T_bf, cell)
    n_reach = int(ok.sum())
    T_bs, T_bf = T_bs[ok], T_bf[ok]
    profiles = artefact_profiles(artefact, T_art, T_bs, spec)
    dense = np.array([len(p) >= 2 * o.min_points for p in profiles], bool)
    F, seen = pose_information(T_bf, profiles, T_fs, artefact, T_art, o)
    use = np.flatnonzero(dense & seen)
    if len(use) < n:
        raise ValueError(f"optimal_plan: {len(use)} usable candidate poses (of {candidates}; {n_reach} reachable) "
                         f"for {n} poses: place the artefact nearer the robot")
    F = F[use]
    w = np.zeros(F.shape[1])
    if criterion not in CRITERIA:
        raise ValueError(f"criterion: '{criterion}' is not one of {', '.join(CRITERIA)}")
    w[:3], w[3:6] = CRITERIA[criterion]
    ridge = 1e-9 * np.trace(F.sum(axis=0)) / F.shape[1] * np.eye(F.shape[1])

    def crit(Fs):
        C = np.linalg.inv(Fs + ridge)
        return np.einsum("...jj,j->...", C, w)

    chosen: list[int] = []
    total = np.zeros_like(F[0])
    for _ in range(n):
        c = crit(total + F)
        c[chosen] = np.inf
        j = int(np.argmin(c))
        chosen.append(j)
        total = total + F[j]
    best = float(crit(total))
    for _ in range(exchange_rounds):
        improved = False
        for slot in range(n):
            rest = total - F[chosen[slot]]
            c = crit(rest + F)
            c[chosen] = np.inf
            j = int(np.argmin(c))
            if c[j] < best * (1 - 1e-9):
                chosen[slot], total, best, improved = j, rest + F[j], float(c[j]), True
        if not improved:
            break
    idx = use[np.array(chosen)]
    C = np.linalg.inv(total)
    plan = CalibrationPlan(T_bf[idx], T_bs[idx], T_art[:3, 3].copy())
    return OptimalPlan(plan, C, candidates, n_reach, int(len(use)), best)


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


def write_calibration_plan(cell_path, artefact, at, out_dir, n: int = 30, name: str = "HANDEYE_CAL",
                           plan: str = "optimal") -> dict:
    """`bimadapt cell plan-calibration`: DIR/calibration_poses.csv and the KRL pair DIR/NAME.src/.dat.

    at : the artefact's place (bimadapt.sense.artefact.artefact_pose: x, y, z mm [, a deg]).
    plan : "optimal" (optimal_plan: chosen for information from reachable candidates) or "spread"
        (plan_poses: the fixed spread of views).

    The poses are checked for reach (cell_reachable: the sensor robot's kinematic model, else its
    published reach) and observability (the condition number of the calibration on noise-free
    simulated profiles; bimadapt.sense.handeye).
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

    cell = load_cell(cell_path)
    sphere = parse_artefact(artefact)
    spec = cell.sensor.spec
    T_fs = cell.sensor.T_flange_sensor
    T_art = artefact_pose(at)
    if plan not in ("optimal", "spread"):
        raise ValueError(f"plan: '{plan}' is not optimal or spread")
    robot = cell.sensor_robot
    try:
        reach = published_reach_mm(robot.model)
    except ValueError as e:
        from ..errors import CellFileError

        raise CellFileError(f"{cell_path}: robots.{robot.name}.model: {e}") from None
    where = f"--at {tuple(float(v) for v in T_art[:3, 3])}"
    by = (f"the kinematic model {robot.kinematics}" if robot.kinematics else
          f"{reach:g} mm, at least {MIN_RADIUS_MM:g} mm from axis 1")
    if plan == "optimal":
        try:
            plan = optimal_plan(T_art, sphere, cell, n).plan
        except ValueError as e:
            raise CalibrationRefused(Refusal.TOO_FEW_POSES, f"{where}: {str(e).partition(': ')[2]} ({robot.model}: "
                                                            f"{by})") from None
    else:
        plan = plan_poses(T_art, sphere, spec, T_fs, n)
    ok = cell_reachable(plan.T_base_flange, cell)
    if not ok.all():
        bad = ", ".join(str(i + 1) for i in np.flatnonzero(~ok)[:5])
        raise CalibrationRefused(Refusal.TOO_FEW_POSES,
                                 f"{where}: pose(s) {bad} outside the reach of {robot.model} ({by}); "
                                 "place the artefact nearer the robot")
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
    # what the plan allows with the profiler's noise and the sensor robot's repeatability (Cramer-Rao)
    from ..hardware.repeatability import of_sensor_robot

    C = plan_bound(plan.T_base_flange, profiles, T_fs, sphere, T_art, HandEyeOptions.for_cell(cell))
    sig = np.sqrt(np.diag(C))
    return {"poses": len(rows), "seen": seen, "reach_mm": reach, "condition_number": cond, "files": files,
            "sigma_mm": sig[:3], "sigma_deg": sig[3:6], "repeatability": of_sensor_robot(cell)}
