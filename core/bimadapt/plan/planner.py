"""Work planning: from the perceived joint to the plan the robot executes (seed 4.3.5).

A ``Planner`` takes the per-profile perception results of one joint (PerceivedProfiles), the joint's
embedded work plan (bimadapt.model.scene.FillSpec) and its process tolerances, and returns a
``FillPlan``: per waypoint the station, gap frame, tool frame, width, fill area, speed and flowrate,
an ok flag with its reason, and the joint's totals. Each work type has its own formulas behind the
same interface: ``JointFillingPlanner`` (caulking, the seed's) is the first; welding or grouting
planners would implement ``Planner`` with their own bead/volume models (``PLANNERS``).

Profiles that perception flagged are bridged only when their neighbours allow it within the
process tolerances: a run of at most ``max_bridge_profiles`` flagged profiles, with good profiles
on both sides whose extrapolations into the run agree to within the position and orientation
tolerances. Otherwise the joint is split there into separately planned segments; a segment with
too few profiles is dropped, and with no segment left the plan is refused, with the reason.

Example::

    from bimadapt.plan.planner import JointFillingPlanner
    plan = JointFillingPlanner().plan(profiles, joint.fill, joint.process)
    plan.T_world_tool.shape, plan.speed_mm_s, plan.ok, plan.reasons
    plan.volume_mm3, plan.duration_s
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

from ..atomic import atomic_path
from ..errors import MetadataError
from ..joint.profile import FillProfile
from ..model.scene import FillSpec, ProcessTolerances
from .aggregate import AggregateOptions, aggregate, orientation_steps_deg
from .calibration import Calibrations, predict_deposit, segment_times
from .perceived import PerceivedProfiles, subset
from .refusal import RefusalCode
from .speed import SpeedLimits, plan_speed
from .tool import correct_nozzle_contact, tool_frames


@dataclass(frozen=True)
class BridgeOptions:
    """When a run of flagged profiles may be bridged by interpolation.

    max_bridge_profiles: longest run bridged (default 3, i.e. 6 mm at the seed's 2 mm step).
    min_segment_profiles: a segment of fewer usable profiles is not planned (default 4: the fewest
        for a not-a-knot cubic).
    position_tol_mm, orientation_tol_deg: agreement required between the two sides' extrapolations;
        None = the joint's process tolerances (their tightest half-widths).
    """

    max_bridge_profiles: int = 3
    min_segment_profiles: int = 4
    position_tol_mm: float | None = None
    orientation_tol_deg: float | None = None


@dataclass(frozen=True)
class FillPlanOptions:
    """Options of the joint-filling planner.

    aggregate: outlier removal, smoothing, tangent (aggregate.py); default the consistency outlier
        rule and the weighted penalized spline whose smoothing GCV chooses (plan/smoothing.py);
        ``FillPlanOptions(aggregate=AggregateOptions.savgol())`` is the seed's route (seed 4.3.5.2:
        Hampel identifier, ref 81, and a quadratic Savitzky-Golay filter, ref 82). bridge: see
        BridgeOptions.
    mode: 'fixed_flowrate' (the seed's, v = V_dot / A) or 'fixed_speed' (V_dot = v A) with
        ``speed_mm_s``. limits: speed, orientation and flowrate limits; None = SpeedLimits() (use
        SpeedLimits.from_cell for a robot cell).
    nozzle_contact: apply the nozzle-contact correction of seed 4.6 (roll and height).
    section_area: True (default) sets the speed from the fill area normal to the path,
        A_section = A_scan |g . n_scan|, so that an oblique joint (the left-right specimen's 20 deg
        yaw) still gets the planned volume; False uses the scan-plane area of eq 4.14 as the seed does.
    min_gap_width_mm: narrower gaps are flagged as not fillable (default 1 mm, our choice: the
        filler does not enter). max_gap_width_mm: wider gaps are flagged; None = the nozzle's outer
        width (the nozzle must span the gap to strike the fill flush).
    """

    aggregate: AggregateOptions = field(default_factory=AggregateOptions)
    bridge: BridgeOptions = field(default_factory=BridgeOptions)
    mode: str = "fixed_flowrate"
    speed_mm_s: float | None = None
    limits: SpeedLimits | None = None
    nozzle_contact: bool = True
    section_area: bool = True
    min_gap_width_mm: float = 1.0
    max_gap_width_mm: float | None = None


@dataclass(frozen=True, eq=False)
class FillPlan:
    """The adapted plan of one joint; N waypoints, one per profile (unplanned ones have NaN frames).

    stations_mm : (N,) station s along the joint. T_world_gap : (N, 4, 4) aggregated gap frames
    (eqs 4.33-4.36). T_world_tool : (N, 4, 4) tool frames (4.39, after the nozzle-contact correction).
    width_mm : (N,) gap opening width (4.7). area_mm2 : (N,) planned fill area (4.14) in the scan
    plane. section_area_mm2 : (N,) the same fill normal to the path (what the speed deposits).
    speed_mm_s : (N,) path speed. flowrate_mm3_s : (N,) flowrate. speed_percent : (N,) the speed as a
    robot percentage (NaN without a calibration). deposited_area_mm2, deposited_area_sigma_mm2 : (N,)
    predicted deposit; deposited_volume_mm3, deposited_volume_sigma_mm3 : (N,) the predicted volume
    over each waypoint's share of the path (calibration.predict_deposit). roll_correction_deg : (N,) nozzle-contact roll; seepage_before_mm,
    seepage_after_mm : (N,) seepage openings. ok : (N,) bool; reasons : (N,) str ('' where ok).
    reason_codes : (N,) tuples of plan.refusal.RefusalCode, what makes each waypoint not ok (typed; the
    gate reads these, never the text of ``reasons``).
    segments : ((start, stop), ...) waypoint index ranges planned as one continuous path.
    Totals: length_mm (path), volume_mm3 (planned, integral of the area), predicted volume_sigma_mm3,
    mass_g, mass_sigma_g, duration_s. refused: '' or why nothing can be planned. notes: remarks.
    bridged : (N,) bool, flagged profiles interpolated from their neighbours; replaced : (N,) bool,
    profiles whose pose the outlier removal replaced (None when not known).
    """

    joint_id: str
    work_type: str
    stations_mm: np.ndarray
    T_world_gap: np.ndarray
    T_world_tool: np.ndarray
    width_mm: np.ndarray
    area_mm2: np.ndarray
    section_area_mm2: np.ndarray
    speed_mm_s: np.ndarray
    flowrate_mm3_s: np.ndarray
    speed_percent: np.ndarray
    deposited_area_mm2: np.ndarray
    deposited_area_sigma_mm2: np.ndarray
    deposited_volume_mm3: np.ndarray
    deposited_volume_sigma_mm3: np.ndarray
    roll_correction_deg: np.ndarray
    seepage_before_mm: np.ndarray
    seepage_after_mm: np.ndarray
    ok: np.ndarray
    reasons: tuple[str, ...]
    segments: tuple[tuple[int, int], ...]
    length_mm: float
    volume_mm3: float
    predicted_volume_mm3: float
    volume_sigma_mm3: float
    mass_g: float
    mass_sigma_g: float
    duration_s: float
    refused: str = ""
    notes: tuple[str, ...] = ()
    reason_codes: tuple[tuple[RefusalCode, ...], ...] = ()
    bridged: np.ndarray | None = None
    replaced: np.ndarray | None = None

    @property
    def n(self) -> int:
        return len(self.stations_mm)

    @property
    def is_refused(self) -> bool:
        return bool(self.refused)

    def table_rows(self) -> list[dict]:
        """The joint table (docs/architecture.md, joint.csv): one dict per profile with profile, s_mm, x/y/z_mm,
        gx/gy/gz, nx/ny/nz, width_mm, area_mm2, speed_mm_s, ok (1/0), reason."""
        rows = []
        for i in range(self.n):
            T = self.T_world_gap[i]
            rows.append({
                "profile": i, "s_mm": float(self.stations_mm[i]),
                "x_mm": float(T[0, 3]), "y_mm": float(T[1, 3]), "z_mm": float(T[2, 3]),
                "gx": float(T[0, 2]), "gy": float(T[1, 2]), "gz": float(T[2, 2]),
                "nx": float(T[0, 1]), "ny": float(T[1, 1]), "nz": float(T[2, 1]),
                "width_mm": float(self.width_mm[i]), "area_mm2": float(self.area_mm2[i]),
                "speed_mm_s": float(self.speed_mm_s[i]), "ok": int(bool(self.ok[i])), "reason": self.reasons[i],
            })
        return rows


@runtime_checkable
class Planner(Protocol):
    """A work-planning formulation: perceived joint + embedded work plan -> FillPlan."""

    work_type: str

    def plan(self, profiles: PerceivedProfiles, fill: FillSpec, process: ProcessTolerances | None = None,
             construction=None) -> FillPlan:
        ...


# ---------------------------------------------------------------------------------------------
# Bridging


def _centres_and_tangents(profiles: PerceivedProfiles):
    c = profiles.corners_world(np.nan_to_num(profiles.poses))
    return 0.5 * (c[:, 0] + c[:, 2]), c[:, 2] - c[:, 0]


def _extrapolate(s, values, idx, at):
    """Linear extrapolation of values[idx] (1 or 2 samples) to stations ``at``."""
    if len(idx) == 1:
        return np.repeat(values[idx[0]][None], len(at), axis=0)
    i0, i1 = idx
    w = (at - s[i0]) / (s[i1] - s[i0])
    return values[i0][None] + w[:, None] * (values[i1] - values[i0])[None]


def _angle_deg(a, b):
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    return np.degrees(np.arccos(np.clip(np.sum(a * b, -1), -1.0, 1.0)))


def bridge_decisions(profiles: PerceivedProfiles, options: BridgeOptions, position_tol_mm: float,
                     orientation_tol_deg: float) -> tuple[np.ndarray, list[str]]:
    """Which flagged profiles are bridged, and why the others are not.

    Returns bridged : (P,) bool (True for a flagged profile that may be interpolated) and
    reasons : (P,) str for every flagged profile.
    """
    ok, s = profiles.ok, profiles.stations_mm
    P = profiles.n
    bridged = np.zeros(P, bool)
    reasons = [profiles.reasons[i] if not ok[i] else "" for i in range(P)]
    centres, tangents = _centres_and_tangents(profiles)
    i = 0
    while i < P:
        if ok[i]:
            i += 1
            continue
        j = i
        while j + 1 < P and not ok[j + 1]:
            j += 1
        run = np.arange(i, j + 1)
        left = [k for k in range(i - 1, -1, -1) if ok[k]][:2][::-1]
        right = [k for k in range(j + 1, P) if ok[k]][:2]
        why = ""
        if not left or not right:
            why = "at the end of the joint: not bridged (no good profile beyond it)"
        elif len(run) > options.max_bridge_profiles:
            why = f"run of {len(run)} flagged profiles exceeds the bridge limit of {options.max_bridge_profiles}: joint split"
        else:
            at = s[run]
            dp = np.linalg.norm(_extrapolate(s, centres, left, at) - _extrapolate(s, centres, right, at), axis=1)
            da = _angle_deg(_extrapolate(s, tangents, left, at), _extrapolate(s, tangents, right, at))
            if np.max(dp) > position_tol_mm:
                why = f"neighbours disagree by {np.max(dp):.3f} mm > {position_tol_mm:g} mm across the run: joint split"
            elif np.max(da) > orientation_tol_deg:
                why = f"neighbours disagree by {np.max(da):.2f} deg > {orientation_tol_deg:g} deg across the run: joint split"
        for k in run:
            if why:
                reasons[k] = f"{reasons[k]}; {why}" if reasons[k] else why
            else:
                bridged[k] = True
        i = j + 1
    return bridged, reasons


# ---------------------------------------------------------------------------------------------
# The joint-filling planner


def _nan_plan_arrays(P):
    nan = np.full(P, np.nan)
    return dict(
        T_world_gap=np.full((P, 4, 4), np.nan), T_world_tool=np.full((P, 4, 4), np.nan),
        width_mm=nan.copy(), area_mm2=nan.copy(), section_area_mm2=nan.copy(), speed_mm_s=nan.copy(), flowrate_mm3_s=nan.copy(),
        speed_percent=nan.copy(), deposited_area_mm2=nan.copy(), deposited_area_sigma_mm2=nan.copy(),
        deposited_volume_mm3=nan.copy(), deposited_volume_sigma_mm3=nan.copy(),
        roll_correction_deg=np.zeros(P), seepage_before_mm=nan.copy(), seepage_after_mm=nan.copy(),
    )


class JointFillingPlanner:
    """Caulking (seed 4.3.5): flush fill of a square butt joint at a fixed flowrate (or fixed speed).

    calibrations: optional Calibrations (calibration.py) for speed percentages and the flowrate's
    uncertainty; without them the percentages are NaN and the prediction has no sigma.
    """

    work_type = "caulking"

    def __init__(self, options: FillPlanOptions | None = None, calibrations: Calibrations | None = None):
        self.options = options or FillPlanOptions()
        self.calibrations = calibrations

    def plan(self, profiles: PerceivedProfiles, fill: FillSpec, process: ProcessTolerances | None = None,
             construction=None) -> FillPlan:
        """The FillPlan of ``profiles`` with the work plan ``fill`` and the tolerances ``process``;
        ``construction`` (model.scene.ConstructionTolerances, optional) sets the outlier rule's
        curvature allowance (plan/outliers.py OutlierOptions)."""
        if not isinstance(profiles, PerceivedProfiles):
            raise ValueError("profiles: expected a PerceivedProfiles")
        o = self.options
        P = profiles.n
        fill_profile = FillProfile(fill.profile, fill.depth_to_width)
        agg_opts = replace(o.aggregate, fill=fill_profile)
        if construction is not None and construction.position_mm.half_width > 0 and construction.angle_deg.half_width > 0:
            agg_opts = replace(agg_opts, outliers=replace(agg_opts.outliers, position_tolerance_mm=construction.position_mm.half_width,
                                                          angle_tolerance_deg=construction.angle_deg.half_width))
        pos_tol = o.bridge.position_tol_mm
        ori_tol = o.bridge.orientation_tol_deg
        if pos_tol is None:
            pos_tol = process.position_mm.half_width if process is not None else math.inf
        if ori_tol is None:
            ori_tol = process.orientation_deg.half_width if process is not None else math.inf
        bridged, reasons = bridge_decisions(profiles, o.bridge, pos_tol, ori_tol)
        segments = _segments(profiles.ok, profiles.ok | bridged, o.bridge.min_segment_profiles, reasons)
        arrays = _nan_plan_arrays(P)
        ok = np.zeros(P, bool)
        codes: list[tuple[RefusalCode, ...]] = [()] * P
        replaced = np.zeros(P, bool)
        notes: list[str] = []
        totals = np.zeros(5)  # length, planned volume, predicted volume, its sigma, duration
        for a, b in segments:
            seg = self._plan_segment(subset(profiles, slice(a, b)), fill, agg_opts, bridged[a:b], reasons[a:b])
            for k, v in seg["arrays"].items():
                arrays[k][a:b] = v
            ok[a:b] = seg["ok"]
            replaced[a:b] = seg["replaced"]
            reasons[a:b] = seg["reasons"]
            codes[a:b] = seg["codes"]
            notes.extend(seg["notes"])
            totals += seg["totals"]  # one run, one flowrate error: the sigmas add linearly
        length, volume, pred, pred_sigma, dur = (float(v) for v in totals)
        cal = self.calibrations
        sv_sigma = cal.specific_volume.sd_mm3_g if cal is not None else 0.0
        refused = ""
        if not segments:
            first = next((r for r in reasons if r), "no usable profile")
            refused = f"no segment can be planned: {first}"
        sv = float(fill.specific_volume_mm3_g)
        mass = pred / sv if sv > 0 else math.nan
        mass_sigma = math.hypot(pred_sigma / sv, pred * sv_sigma / sv**2) if sv > 0 else math.nan
        ok &= np.isfinite(arrays["speed_mm_s"])
        reasons = tuple(r if (r or ok[i]) else "not planned" for i, r in enumerate(reasons))
        return FillPlan(
            joint_id=profiles.joint_id, work_type=self.work_type, stations_mm=profiles.stations_mm.copy(),
            ok=ok, reasons=reasons, segments=tuple(segments), length_mm=length, volume_mm3=volume,
            predicted_volume_mm3=pred, volume_sigma_mm3=pred_sigma, mass_g=mass, mass_sigma_g=mass_sigma,
            duration_s=dur, refused=refused, notes=tuple(dict.fromkeys(notes)), reason_codes=tuple(codes),
            bridged=bridged.copy(), replaced=replaced, **arrays,
        )

    def _plan_segment(self, sub: PerceivedProfiles, fill: FillSpec, agg_opts: AggregateOptions, bridged, prior):
        """Plan one continuous segment: aggregate, check widths, correct the nozzle contact, set the
        speed and predict the deposit. Returns a dict of per-waypoint arrays, ok, reasons, notes, totals."""
        o = self.options
        n = sub.n
        agg = aggregate(sub, agg_opts)
        Tg, geo = agg.T_world_gap, agg.geometry
        ok = np.ones(n, bool)
        why: list[list[str]] = [[] for _ in range(n)]  # remarks first, then what makes a waypoint not ok
        codes: list[list[RefusalCode]] = [[] for _ in range(n)]
        for k in range(n):
            if bridged[k]:
                why[k].append(f"bridged ({prior[k]})")
            if agg.outliers[k].any():
                why[k].append("outlier pose replaced")
        w = geo.width_opening
        max_width = o.max_gap_width_mm if o.max_gap_width_mm is not None else fill.dispenser.nozzle_outer_width_mm
        for k in range(n):
            if w[k] < o.min_gap_width_mm:
                ok[k] = False
                codes[k].append(RefusalCode.GAP_TOO_NARROW)
                why[k].append(f"gap {w[k]:.2f} mm narrower than the fillable {o.min_gap_width_mm:g} mm")
            elif w[k] > max_width:
                ok[k] = False
                codes[k].append(RefusalCode.GAP_TOO_WIDE)
                why[k].append(f"gap {w[k]:.2f} mm wider than the nozzle ({max_width:g} mm)")
        out = {"seepage_before_mm": np.full(n, np.nan), "seepage_after_mm": np.full(n, np.nan)}
        if o.nozzle_contact:
            nc = correct_nozzle_contact(Tg, agg.corners_world, fill.dispenser.nozzle_outer_width_mm)
            T_contact, roll = nc.T_world_gap, nc.roll_deg
            out["seepage_before_mm"], out["seepage_after_mm"] = nc.seepage_before_mm, nc.seepage_after_mm
        else:
            T_contact, roll = Tg, np.zeros(n)
        T_tool = tool_frames(T_contact, fill.T_gap_tool)  # 4.39
        steps = np.linalg.norm(np.diff(Tg[:, :3, 3], axis=0), axis=1)
        cos = np.abs(np.einsum("ij,ij->i", Tg[:, :3, 2], sub.sense_normals)) if o.section_area else np.ones(n)
        area_sec = geo.area * cos
        flow = float(fill.dispenser.flowrate_mm3_s)
        sp = plan_speed(area_sec, flowrate_mm3_s=flow, speed_mm_s=o.speed_mm_s, limits=o.limits or SpeedLimits(),
                        mode=o.mode, step_mm=steps, turn_deg=orientation_steps_deg(T_tool))
        cal = self.calibrations
        rel_sigma = cal.flowrate_sigma_mm3_s / cal.flowrate_mm3_s if cal is not None else 0.0
        dep = predict_deposit(steps, sp.speed_mm_s, sp.flowrate_mm3_s, rel_sigma * float(np.mean(sp.flowrate_mm3_s)),
                              fill.specific_volume_mm3_g, cal.specific_volume.sd_mm3_g if cal is not None else 0.0)
        for k in range(n):
            if not sp.ok[k]:
                ok[k] = False
                codes[k].append(RefusalCode.SPEED_LIMITS)
                why[k].append(sp.reasons[k])
        out.update(
            T_world_gap=Tg, T_world_tool=T_tool, width_mm=w, area_mm2=geo.area, section_area_mm2=area_sec,
            speed_mm_s=sp.speed_mm_s, flowrate_mm3_s=sp.flowrate_mm3_s, deposited_area_mm2=dep.area_mm2,
            deposited_area_sigma_mm2=dep.area_sigma_mm2, deposited_volume_mm3=dep.waypoint_volume_mm3,
            deposited_volume_sigma_mm3=dep.waypoint_volume_sigma_mm3, roll_correction_deg=roll,
            speed_percent=cal.robot_speed.percent_for(sp.speed_mm_s) if cal is not None else np.full(n, np.nan),
        )
        totals = np.array([agg.path_length_mm(), float(np.sum(steps * 0.5 * (area_sec[:-1] + area_sec[1:]))),
                           dep.volume_mm3, dep.volume_sigma_mm3, float(np.sum(segment_times(steps, sp.speed_mm_s)))])
        return {"arrays": out, "ok": ok, "reasons": ["; ".join(r) for r in why], "codes": [tuple(c) for c in codes],
                "notes": agg.notes, "totals": totals, "replaced": agg.outliers.any(axis=1)}


def _segments(ok, usable, min_profiles, reasons) -> list[tuple[int, int]]:
    """Index ranges of consecutive usable profiles holding at least ``min_profiles`` good ones; the
    shorter runs get their reason appended to ``reasons`` (a list, changed in place)."""
    segments = []
    P = len(ok)
    i = 0
    while i < P:
        if not usable[i]:
            i += 1
            continue
        j = i
        while j + 1 < P and usable[j + 1]:
            j += 1
        n_good = int(ok[i:j + 1].sum())
        if n_good < min_profiles:
            why = f"segment of {n_good} usable profiles is shorter than {min_profiles}: not planned"
            for k in range(i, j + 1):
                reasons[k] = f"{reasons[k]}; {why}" if reasons[k] else why
        else:
            segments.append((i, j + 1))
        i = j + 1
    return segments


JOINT_TABLE_COLUMNS = ("profile", "s_mm", "x_mm", "y_mm", "z_mm", "gx", "gy", "gz", "nx", "ny", "nz", "width_mm",
                       "area_mm2", "speed_mm_s", "ok", "reason")
"""The joint table's columns (docs/architecture.md contract, joint.csv)."""


def write_joint_table(plan: FillPlan, path) -> Path:
    """Write the joint table (joint.csv) of ``plan`` to ``path`` through a temporary file and a rename.
    Numbers with 6 decimals; empty cells for unplanned waypoints' NaN values."""
    path = Path(path)
    with atomic_path(path) as tmp:
        with open(tmp, "w", newline="", encoding="utf-8") as f:
            w = csv.writer(f)
            w.writerow(JOINT_TABLE_COLUMNS)
            for r in plan.table_rows():
                w.writerow(["" if isinstance(v, float) and not math.isfinite(v) else
                            (f"{v:.6f}" if isinstance(v, float) else v) for v in (r[c] for c in JOINT_TABLE_COLUMNS)])
    return path


PLANNERS: dict[str, type] = {"caulking": JointFillingPlanner}
"""Planner class per work type (bimadapt.model.schema.WORK_TYPES)."""


def planner_for(work_type: str, **kwargs) -> Planner:
    """The planner of ``work_type`` (FillSpec.work_type); MetadataError when none is implemented."""
    try:
        cls = PLANNERS[work_type]
    except KeyError:
        raise MetadataError(
            f"work type '{work_type}' has no planner yet (implemented: {', '.join(sorted(PLANNERS))})") from None
    return cls(**kwargs)


def plan_joint(profiles: PerceivedProfiles, joint, **kwargs) -> FillPlan:
    """Plan ``joint`` (bimadapt.model.scene.Joint) from ``profiles`` with the planner of its work type."""
    return planner_for(joint.fill.work_type, **kwargs).plan(profiles, joint.fill, joint.process, joint.construction)


def geodesic_errors_deg(T_a, T_b) -> np.ndarray:
    """(N,) geodesic angles (deg) between the rotations of two (N, 4, 4) pose arrays."""
    Ra, Rb = np.asarray(T_a, dtype=np.float64)[:, :3, :3], np.asarray(T_b, dtype=np.float64)[:, :3, :3]
    c = (np.einsum("nij,nij->n", Ra, Rb) - 1.0) / 2.0
    return np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))
