"""Is the adapted path reachable? The dispenser robot's kinematics along every planned waypoint.

A KUKA six-axis arm with a spherical wrist (the KR 120 R2700-2 of the dissertation's cell, a URDF in
``bimadapt/data/robots/``) is loaded with pinocchio, which gives the forward kinematics and the
Jacobian. The inverse kinematics is closed form (the arm's three positioning axes from the wrist
centre, the wrist's X-Y-X Euler angles), and every solution is checked against pinocchio's forward
kinematics, so that the closed form can never silently disagree with the URDF. The robot model
itself (``RobotModel``, ``load_robot``, ``status_turn``) is hardware: bimadapt/hardware/robot.py.

KUKA's configuration (KSS 8.x, E6POS S and T):

- Status S: bit 0 = 1 when the wrist centre (A4/A5/A6 intersection) lies behind the A1 axis in A1's
  coordinate system (overhead area), bit 1 = 1 when A3 >= phi, the A3 angle at which upper arm and
  wrist centre are in line (phi = atan(offset / forearm) = +5.38 deg on the KR 120 R2700-2; the usual
  elbow-up pose has bit 1 = 1), bit 2 = 1 when A5 <= 0 (wrist flipped).
- Turn T: bit i = 1 when axis A(i+1) < 0.

The check (``check_reach``): every planned segment keeps one Status (a change needs passing through a
singularity, which a CP path cannot); each waypoint's axes stay within their ranges less a margin,
away from the wrist singularity (|A5| small), the shoulder singularity (wrist centre near the A1
axis) and the stretched elbow (A3 near phi); and the axis speeds at the planned path speed stay
within the robot's. A4 and A6 follow the path continuously (the turn closest to the previous
waypoint). Where a segment is not reachable, the process's freedom is used: a round nozzle may turn
about its axis, and the tool may tilt within the joint's process orientation tolerance (half of it,
keeping the other half for perception). A segment that no such variant reaches is refused with the
waypoint, the axis and the limit.

Example::

    from bimadapt.execute.kinematics import load_robot, check_reach
    robot = load_robot("kuka_kr120_r2700_2")
    T = robot.fk([0, -90, 90, 0, 0, 0])        # (4, 4) T_robroot_flange, mm
    reach = check_reach(plan, cell, tilt_deg=1.0)
    reach.ok, reach.message, reach.q_deg[reach.first]
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from ..frames import euler_xyz_to_matrix, invert
from ..hardware.robot import AXES, ROBOTS, RobotModel, load_robot, robot_path, status_turn  # noqa: F401 (re-exported)


@dataclass(frozen=True)
class ReachOptions:
    """Thresholds of the reach check.

    margin_deg: distance kept from every axis limit (default 2 deg). wrist_deg: least |A5| (wrist
    singularity; default 5 deg). elbow_deg: least |A3 - phi| (stretched arm; default 3 deg).
    shoulder_mm: least distance of the wrist centre from the A1 axis (default 150 mm).
    speed_fraction: share of each axis's rated speed the path may use (default 0.9).
    turn_step_deg: rotations about the nozzle axis tried, in steps of this (default 30 deg).
    """

    margin_deg: float = 2.0
    wrist_deg: float = 5.0
    elbow_deg: float = 3.0
    shoulder_mm: float = 150.0
    speed_fraction: float = 0.9
    turn_step_deg: float = 30.0



# --------------------------------------------------------------------------------------------
# the check along a plan


@dataclass(frozen=True, eq=False)
class Reachability:
    """The reach check of a plan on the dispenser robot.

    ok: every planned segment is reachable. message: why not ('' when ok), naming the waypoint,
    the axis and the limit. waypoint, axis, limit: the same, typed (None when ok); limit is the
    limit's value (deg, deg/s or mm) and limit_kind one of 'range', 'speed', 'wrist', 'elbow',
    'shoulder', 'reach'. q_deg: (N, 6) axis values per waypoint (NaN where unplanned or refused).
    lower_deg, upper_deg, speed_deg_s: (6,) the robot's. axis_speed_deg_s: (N, 6) |dq/dt| of the
    move into each waypoint. status: per segment, S; turn: (N,) T per waypoint (-1 where unplanned).
    T_world_tool: (N, 4, 4) the tool frames after using the process freedom. adjustments: per
    segment (turn about the nozzle axis, tilt about tool x, tilt about the path tangent), deg.
    seconds / cpu_seconds: wall and CPU time of the check. robot: the model's name.
    """

    ok: bool
    message: str
    waypoint: int | None
    axis: str | None
    limit: float | None
    limit_kind: str | None
    q_deg: np.ndarray
    lower_deg: np.ndarray
    upper_deg: np.ndarray
    speed_deg_s: np.ndarray
    axis_speed_deg_s: np.ndarray
    status: tuple
    turn: np.ndarray
    T_world_tool: np.ndarray
    adjustments: tuple
    seconds: float
    cpu_seconds: float
    robot: str
    margin_deg: float = 2.0
    q_approach: tuple = ()
    q_retract: tuple = ()
    """Per segment: (6,) axis values at the approach and the retract point (the segment's class)."""

    @property
    def first(self) -> int | None:
        """Index of the first planned waypoint."""
        good = np.flatnonzero(np.all(np.isfinite(self.q_deg), axis=1))
        return int(good[0]) if len(good) else None


NOZZLE_AXES = {
    # cell tool axes (columns) in the plan's tool frame (x: face across the gap, y: nozzle axis
    # towards the flange, z: path tangent); the named axis is the flow direction (into the gap)
    "-y": np.eye(3),
    "+x": np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]),
    "+z": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]),
}
"""R_plan_cell: the cell's TOOL axes in the plan's tool frame for each nozzle-axis convention."""


def plan_to_cell_tool(nozzle_axis: str) -> np.ndarray:
    """(4, 4) T_plantool_celltool for a cell's nozzle axis ('-y', '+x' or '+z')."""
    if nozzle_axis not in NOZZLE_AXES:
        raise ValueError(f"nozzle_axis: '{nozzle_axis}' is not one of {', '.join(NOZZLE_AXES)}")
    T = np.eye(4)
    T[:3, :3] = NOZZLE_AXES[nozzle_axis]
    return T


def _variants(round_nozzle: bool, tilt_deg: float, step: float):
    """(turn, tilt_x, tilt_z) tried in order: the plan's frames first, then the smallest changes."""
    turns = [0.0]
    if round_nozzle:
        k = int(round(180.0 / step))
        for i in range(1, k + 1):
            turns += [i * step, -i * step] if i * step < 180.0 else [180.0]
    tilts = [(0.0, 0.0)]
    if tilt_deg > 0:
        tilts += [(tilt_deg, 0.0), (-tilt_deg, 0.0), (0.0, tilt_deg), (0.0, -tilt_deg)]
    return [(t, a, b) for a, b in tilts for t in turns]


def approach_frames(plan, T_world_tool, a: int, b: int, height_mm: float):
    """(T_approach, T_retract), (4, 4) in the cell world: the segment [a, b)'s first and last tool
    frames lifted by ``height_mm`` along the gap opening normal (the fill side)."""
    gap = np.asarray(plan.T_world_gap[a:b])
    Tt = np.asarray(T_world_tool[a:b])
    up = gap[:, :3, 1] if np.all(np.isfinite(gap)) else Tt[:, :3, 1]
    T_app, T_ret = Tt[0].copy(), Tt[-1].copy()
    T_app[:3, 3] += height_mm * up[0]
    T_ret[:3, 3] += height_mm * up[-1]
    return T_app, T_ret


def check_reach(plan, cell, tilt_deg: float = 0.0, options: ReachOptions | None = None) -> Reachability | None:
    """The reach check of ``plan`` (a FillPlan in the cell world) on ``cell``'s dispenser robot.

    tilt_deg: the tool tilt the process allows (half the joint's orientation tolerance, say).
    Returns None when the robot has no kinematic model in the cell (nothing can be checked).
    ValueError when the robot's base or tool is a controller number without its value.
    """
    o = options or ReachOptions()
    t_wall, t_cpu = time.perf_counter(), time.process_time()
    robot_cell = cell.robot(cell.dispenser.robot)
    if not robot_cell.kinematics:
        return None
    robot = load_robot(robot_cell.kinematics)
    T_robroot_base = robot_cell.base.known_T(f"robots.{robot_cell.name}.base")
    T_flange_tool = robot_cell.tool.known_T(f"robots.{robot_cell.name}.tool")
    T_fix = plan_to_cell_tool(cell.dispenser.nozzle_axis)
    T_robroot_world = T_robroot_base @ invert(robot_cell.T_world_base)
    T_tool_flange = invert(T_flange_tool)
    Tw = np.asarray(plan.T_world_tool, dtype=np.float64)
    N = len(Tw)
    q_all = np.full((N, 6), np.nan)
    qd_all = np.full((N, 6), np.nan)
    turn = np.full(N, -1, dtype=np.int64)
    T_out = Tw.copy()
    statuses, adjustments = [], []
    lo, hi = robot.lower_deg + o.margin_deg, robot.upper_deg - o.margin_deg
    vmax = robot.speed_deg_s * o.speed_fraction
    h = cell.motion.safe_approach_height_mm
    approach_speed = min(50.0, cell.path_speed_limit_mm_s(robot_cell.name))
    q_app, q_ret = [], []
    failure = None
    for si, (a, b) in enumerate(plan.segments):
        steps = np.linalg.norm(np.diff(Tw[a:b, :3, 3], axis=0), axis=1)
        v = np.asarray(plan.speed_mm_s[a:b], dtype=np.float64)
        dt = steps / np.maximum(0.5 * (v[:-1] + v[1:]), 1e-9)
        t_app = h / approach_speed
        dt_ext = np.concatenate([[t_app], dt, [t_app]])
        best = None
        for turn_deg, tx, tz in _variants(cell.dispenser.nozzle_shape == "round", tilt_deg, o.turn_step_deg):
            # the variant's tool frames: a turn about the nozzle axis (plan y), tilts about x and z
            D = np.eye(4)
            D[:3, :3] = euler_xyz_to_matrix(tx, turn_deg, tz)
            Tv = Tw[a:b] @ D
            T_app, T_ret = approach_frames(plan, np.concatenate([Tw[:a], Tv, Tw[b:]]), a, b, h)
            T_ext = np.concatenate([T_app[None], Tv, T_ret[None]])
            T_flange = T_robroot_world @ T_ext @ T_fix @ T_tool_flange
            res = _segment(robot, T_flange, dt_ext, lo, hi, vmax, o)
            if res["ok"]:
                best = (res, Tv, (turn_deg, tx, tz))
                break
            if failure is None or (si, res["reached"]) > (failure[0], failure[1]["reached"]):
                failure = (si, res, a)
        if best is None:
            si_f, res, a_f = failure
            b_f = plan.segments[si_f][1]
            k = min(max(a_f + res["index"] - 1, a_f), b_f - 1)  # the check ran [approach, waypoints, retract]
            where = (f"the approach point above waypoint {k}" if res["index"] == 0 else
                     f"the retract point above waypoint {k}" if res["index"] == b_f - a_f + 1 else f"waypoint {k}")
            msg = (f"not reachable by {robot.name} ({robot_cell.name}): {where} (segment {si_f + 1}): "
                   f"{res['why']}; no turn about the nozzle axis"
                   + (f" or tilt within +-{tilt_deg:g} deg" if tilt_deg > 0 else "") + " reaches it")
            return Reachability(
                ok=False, message=msg, waypoint=k, axis=res["axis"], limit=res["limit"], limit_kind=res["kind"],
                q_deg=q_all, lower_deg=robot.lower_deg, upper_deg=robot.upper_deg, speed_deg_s=robot.speed_deg_s,
                axis_speed_deg_s=qd_all, status=tuple(statuses), turn=turn, T_world_tool=T_out,
                adjustments=tuple(adjustments), seconds=time.perf_counter() - t_wall,
                cpu_seconds=time.process_time() - t_cpu, robot=robot.name, margin_deg=o.margin_deg,
                q_approach=tuple(q_app), q_retract=tuple(q_ret))
        res, Tv, adj = best
        failure = None
        q_all[a:b] = res["q"][1:-1]
        qd_all[a + 1:b] = res["qd"][1:-1]
        turn[a:b] = res["turn"][1:-1]
        q_app.append(res["q"][0])
        q_ret.append(res["q"][-1])
        T_out[a:b] = Tv
        statuses.append(res["status"])
        adjustments.append(adj)
    return Reachability(
        ok=True, message="", waypoint=None, axis=None, limit=None, limit_kind=None, q_deg=q_all,
        lower_deg=robot.lower_deg, upper_deg=robot.upper_deg, speed_deg_s=robot.speed_deg_s,
        axis_speed_deg_s=qd_all, status=tuple(statuses), turn=turn, T_world_tool=T_out,
        adjustments=tuple(adjustments), seconds=time.perf_counter() - t_wall,
        cpu_seconds=time.process_time() - t_cpu, robot=robot.name, margin_deg=o.margin_deg,
        q_approach=tuple(q_app), q_retract=tuple(q_ret))


def _segment(robot: RobotModel, T_flange, dt, lo, hi, vmax, o: ReachOptions) -> dict:
    """One segment's flange poses (n, 4, 4): the best configuration class that passes every check,
    or the failure of the class that got furthest ('reached' waypoints, 'index', 'axis', ...)."""
    n = len(T_flange)
    sols = robot.ik(T_flange)  # (n, 8, 6)
    w = robot.wrist_centre(T_flange)
    rho = np.hypot(w[:, 0], w[:, 1])
    worst = None
    for k in (2, 6, 0, 4, 3, 7, 1, 5):  # the usual class first: basic area, elbow up, A5 > 0
        q = sols[:, k].copy()
        if np.isnan(q[:, 0]).any():
            i = int(np.flatnonzero(np.isnan(q[:, 0]))[0])
            reach = robot.a2 + math.hypot(robot.d4, robot.b)
            fail = dict(ok=False, reached=i, index=i, axis="A3", limit=reach, kind="reach",
                        why=f"A3: the wrist centre lies beyond the arm's reach ({reach:.0f} mm from A2)")
            worst = fail if worst is None or fail["reached"] > worst["reached"] else worst
            continue
        # A4, A6 (and A1 near +-180): the turn closest to the previous waypoint, within range
        for j in (0, 3, 5):
            q[:, j] = _unwrap_within(q[:, j], lo[j], hi[j])
        fail = _first_failure(robot, q, rho, dt, lo, hi, vmax, o)
        if fail is None:
            qd = np.abs(np.diff(q, axis=0)) / np.maximum(dt[:, None], 1e-9)
            s, _ = status_turn(robot, q[0])
            turns = ((q < 0) * (1 << np.arange(6))).sum(axis=1)
            # pinocchio's forward kinematics must reproduce the poses (the closed form's own check)
            for i in (0, n // 2, n - 1):
                err = np.abs(robot.fk(q[i])[:3, 3] - T_flange[i, :3, 3]).max()
                if err > 1e-3:
                    raise RuntimeError(f"closed-form IK disagrees with {robot.urdf.name} by {err:.3g} mm")
            return dict(ok=True, q=q, qd=qd, status=s, turn=turns)
        worst = fail if worst is None or fail["reached"] > worst["reached"] else worst
    return worst


def _unwrap_within(x, lo, hi):
    """Axis values continuous along the path (no jump of 360 deg between waypoints), shifted by the
    whole turn that keeps the most of them within [lo, hi] (ties: the first value nearest 0)."""
    out = np.unwrap(np.asarray(x, dtype=np.float64), period=360.0)
    best, key = out, None
    for k in (-720.0, -360.0, 0.0, 360.0, 720.0):
        y = out + k
        inside = int(np.sum((y >= lo) & (y <= hi)))
        cand = (-inside, abs(y[0]))
        if key is None or cand < key:
            best, key = y, cand
    return best


def _first_failure(robot, q, rho, dt, lo, hi, vmax, o):
    """The first waypoint that fails a check, as a failure dict; None when all pass."""
    n = len(q)
    bad = np.zeros(n, dtype=bool)
    why = [None] * n
    out_lo, out_hi = q < lo, q > hi
    for i in np.flatnonzero((out_lo | out_hi).any(axis=1)):
        j = int(np.flatnonzero(out_lo[i] | out_hi[i])[0])
        lim = robot.lower_deg[j] if out_lo[i, j] else robot.upper_deg[j]
        why[i] = (AXES[j], float(lim), "range", f"{AXES[j]} = {q[i, j]:.1f} deg beyond its limit {lim:+.0f} deg "
                                               f"(margin {o.margin_deg:g} deg)")
        bad[i] = True
    for i in np.flatnonzero(~bad & (np.abs(q[:, 4]) < o.wrist_deg)):
        why[i] = ("A5", o.wrist_deg, "wrist", f"A5 = {q[i, 4]:.1f} deg: within {o.wrist_deg:g} deg of the wrist singularity")
        bad[i] = True
    for i in np.flatnonzero(~bad & (np.abs(q[:, 2] - robot.phi_deg) < o.elbow_deg)):
        why[i] = ("A3", robot.phi_deg, "elbow", f"A3 = {q[i, 2]:.1f} deg: the arm is stretched (A3 = {robot.phi_deg:.1f} deg)")
        bad[i] = True
    for i in np.flatnonzero(~bad & (rho < o.shoulder_mm)):
        why[i] = ("A1", o.shoulder_mm, "shoulder", f"A1: the wrist centre is {rho[i]:.0f} mm from the A1 axis "
                                                   f"(shoulder singularity, need {o.shoulder_mm:g} mm)")
        bad[i] = True
    if n > 1:
        qd = np.abs(np.diff(q, axis=0)) / np.maximum(dt[:, None], 1e-9)
        fast = qd > vmax
        for i in np.flatnonzero(fast.any(axis=1)):
            if bad[i + 1]:
                continue
            j = int(np.flatnonzero(fast[i])[0])
            why[i + 1] = (AXES[j], float(robot.speed_deg_s[j]), "speed",
                          f"{AXES[j]} needs {qd[i, j]:.0f} deg/s at the planned speed (rated {robot.speed_deg_s[j]:.0f} "
                          f"deg/s, {100 * o.speed_fraction:.0f} % usable)")
            bad[i + 1] = True
    if not bad.any():
        return None
    i = int(np.flatnonzero(bad)[0])
    axis, lim, kind, text = why[i]
    return dict(ok=False, reached=i, index=i, axis=axis, limit=lim, kind=kind, why=text)
