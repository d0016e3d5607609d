"""The gate and the verdicts on a plan: may a robot program be written, can the robot reach it, and
are the construction tolerances met.

:func:`refusals_of` is the gate: typed ``plan.refusal.Refusal``s (the gate reads their codes, never
the text); :func:`reach_of` the dispenser robot's reach check it takes; :func:`quality_of` the
construction-tolerance verdict, which never refuses (adapting to the as-built is the point).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from ..joint.perceive import PerceivedJoint
    from ..model.scene import Joint


def refusals_of(perceived: PerceivedJoint, fill_plan, joint: Joint, min_coverage: float = 0.9, reach=None) -> list:
    """Why no robot program may be written (empty: it may): a list of plan.refusal.Refusal, each with
    its RefusalCode; the gate reads the codes, never the text.

    Refused: a plan the planner refused; perception uncertainty beyond the process tolerances at a
    planned waypoint; a gap too narrow or too wide for the nozzle at any waypoint; a scan that leaves
    less than ``min_coverage`` of the joint's length planned; speeds beyond the robot's or the
    dispenser's limits, where the clamped speed would deposit a fill volume outside the process
    tolerance; a plan without a single waypoint that can be filled; a path the dispenser robot cannot
    reach (``reach``, a bimadapt.execute.kinematics.Reachability: its ok, waypoint, axis and limit).
    Construction deviations never refuse: adapting to them is the point.
    """
    from ..joint.perceive import UNCERTAIN
    from .refusal import Refusal, RefusalCode as R

    out = []
    if fill_plan.refused:
        out.append(Refusal(R.PLAN_REFUSED, f"plan refused: {fill_plan.refused}"))
    planned = np.all(np.isfinite(np.asarray(fill_plan.T_world_tool)), axis=(1, 2))
    uncertain = planned & ((perceived.flags & UNCERTAIN) > 0) if len(perceived.flags) == len(planned) else planned & False
    if uncertain.any():
        out.append(Refusal(R.PERCEPTION_UNCERTAIN, f"perception uncertainty beyond the process tolerances at "
                           f"{int(uncertain.sum())} planned waypoint(s)", np.flatnonzero(uncertain)))
    s = np.asarray(fill_plan.stations_mm)[planned]
    covered = float(s.max() - s.min()) / joint.length_mm if len(s) > 1 else 0.0
    if covered < min_coverage:
        out.append(Refusal(R.COVERAGE, f"the plan covers {100 * covered:.0f} % of the joint's {joint.length_mm:g} mm "
                           f"(need {100 * min_coverage:.0f} %): the scan does not cover the joint"))
    codes = tuple(fill_plan.reason_codes) or ((),) * fill_plan.n
    for code, what in ((R.GAP_TOO_NARROW, "narrower than the fillable width"), (R.GAP_TOO_WIDE, "wider than the nozzle")):
        at = [i for i, c in enumerate(codes) if code in c]
        if at:
            first = fill_plan.reasons[at[0]]
            out.append(Refusal(code, f"infeasible: the gap is {what} at {len(at)} of {fill_plan.n} waypoint(s) "
                               f"(first: waypoint {at[0]}, {first})", at))
    # speeds beyond the limits: a clamped speed deposits more (or less) than planned; beyond the
    # process tolerance on the fill volume the plan cannot be executed as intended
    area = np.asarray(fill_plan.section_area_mm2, dtype=np.float64)
    speed = np.asarray(fill_plan.speed_mm_s, dtype=np.float64)
    flow = np.asarray(fill_plan.flowrate_mm3_s, dtype=np.float64)
    good = planned & np.isfinite(area) & (area > 0) & np.isfinite(speed) & (speed > 0) & np.isfinite(flow)
    if good.any():
        error_pct = np.full(len(good), np.nan)
        error_pct[good] = 100.0 * (flow[good] / (speed[good] * area[good]) - 1.0)
        tol = joint.process.volume_pct
        beyond = good & ~((error_pct >= tol.lower) & (error_pct <= tol.upper))
        if beyond.any():
            worst = float(error_pct[beyond][np.argmax(np.abs(error_pct[beyond]))])
            out.append(Refusal(R.SPEED_LIMITS, f"infeasible: speeds beyond the limits at {int(beyond.sum())} waypoint(s): "
                               f"the deposit would be off by up to {worst:+.0f} % (process tolerance "
                               f"{tol.lower:g}..{tol.upper:g} %)", np.flatnonzero(beyond)))
    if not np.asarray(fill_plan.ok, dtype=bool).any():
        out.append(Refusal(R.NOTHING_TO_FILL, "no waypoint of the plan can be filled"))
    if reach is not None and not reach.ok:
        out.append(Refusal(R.UNREACHABLE, f"unreachable: {reach.message}",
                           () if reach.waypoint is None else (reach.waypoint,)))
    return out


def reach_of(fill_plan, joint: Joint, cell):
    """The reach check of ``fill_plan`` on ``cell``'s dispenser robot (None: nothing to check), with
    the tilt the process allows: half the joint's process orientation tolerance."""
    from ..errors import CellFileError
    from ..execute.kinematics import check_reach

    if cell is None or cell.dispenser is None or fill_plan.refused or not fill_plan.segments:
        return None
    b = joint.process.orientation_deg
    sides = [abs(x) for x in (b.lower, b.upper) if x and np.isfinite(x)]
    try:
        return check_reach(fill_plan, cell, tilt_deg=0.5 * min(sides) if sides else 0.0)
    except ValueError as e:
        raise CellFileError(f"{cell.source or cell.name}: {e}") from None


def quality_of(perceived: PerceivedJoint) -> dict:
    """The construction-tolerance verdict of a perceived joint (plan.json's ``quality``):
    construction_tolerances_met (None when no profile was measured), profiles_beyond_construction_tolerances,
    width_mm [min, max] of the usable profiles, max_deviation_mm, tolerances_measured."""
    from ..joint.perceive import DEVIATION

    pj = perceived
    quality = {
        "construction_tolerances_met": bool(not (pj.flags[pj.ok] & DEVIATION).any()),
        "profiles_beyond_construction_tolerances": int(np.sum((pj.flags & DEVIATION) > 0)),
        "width_mm": [float(np.nanmin(pj.geometry.width_opening)), float(np.nanmax(pj.geometry.width_opening))]
        if pj.ok.any() else None,
        "max_deviation_mm": float(np.nanmax(pj.deviation_mm[pj.ok])) if pj.ok.any() else None,
    }
    quality["tolerances_measured"] = bool(pj.ok.any())
    if not pj.ok.any():
        quality["construction_tolerances_met"] = None  # nothing measured: no verdict
    return quality
