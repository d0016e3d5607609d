"""The stages in order, and nothing else: decompose -> (scan) -> match -> joint -> plan.

``perceive`` is the modelling stage of seed 4.3.4 over a whole scan: for each profile, what the
robot expects to see from the recorded sensor pose (the designed scene's visible edges, ray-cast with
the profiler's line of sight), the scene -> association -> per-workpiece fit, and the perceived joint.
For a joint whose section is uniform and whose plan keeps the sensor's pose relative to the joint, the
expected view and its lookup tables are computed once and reused along the joint.

Example::

    import bimadapt
    from bimadapt.pipeline import perceive
    scene = bimadapt.load_model("ifc_samples/specimen_butt_joint.ifc")
    joint = next(iter(scene.joints.values()))
    scan = bimadapt.read_scan("left_right.npz")
    pj = perceive(scene, joint, scan)
    pj.geometry.width_opening, pj.flags
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from .errors import ScanFileError
from .decompose.expected import ExpectedView, ExpectedViews  # noqa: F401 (re-exported)
from .joint.perceive import PerceivedJoint, PerceptionChecks, designed_corners_in_scan_plane, perceived_joint
from .model.scene import Joint, Scene


@dataclass(frozen=True)
class PerceptionOptions:
    """How the modelling stage runs.

    association : the matcher's options (None: the defaults, with the sensor's sigma).
    checks : thresholds of the perceived joint's flags.
    reuse_mm / reuse_deg : the cells of the expected views' cache (ExpectedViews): on a uniform
    joint, profiles whose sensor pose relative to the joint falls in one cell share a view, their
    points mapped into its scan plane.
    sensor_pose_sigma_mm / _deg : see below.
    """

    association: object = None
    checks: PerceptionChecks = field(default_factory=PerceptionChecks)
    reuse_mm: float = 1.0
    reuse_deg: float = 0.1
    resolvable_gap_spacings: float = 2.0
    """A perceived gap narrower than this many point spacings is flagged as a mismatch."""
    sensor_pose_sigma_mm: float = 0.0
    sensor_pose_sigma_deg: float = 0.0
    """1-sigma uncertainty of each recorded sensor pose that matching cannot see (robot repeatability,
    hand-eye calibration), added to the perceived joint's uncertainty."""


def sensor_of(scan, spec=None):
    """The ProfilerSpec of a scan: ``spec`` if given (a ProfilerSpec, a preset name, a SPEC.json path
    or a dict of fields), else the one its ``meta.sensor`` describes: the profiler's full spec, or a
    preset's name (alone, or with fields that make a variant of the preset).

    Raises SensorSpecError (naming the scan) when the scan records no sensor or an unusable one.
    """
    from .errors import SensorSpecError
    from .sense.profiler import sensor_from, spec_from_dict

    if spec is not None:
        return sensor_from(spec)
    where = scan.source or "scan"
    recorded = scan.meta.get("sensor") or {}
    if not recorded:
        raise SensorSpecError(f"{where}: the scan does not record its sensor (meta.sensor is empty); "
                              "give the sensor (--sensor NAME|SPEC.json)")
    return spec_from_dict(recorded, where=f"{where}: meta.sensor")


STATION_MARGIN_MM = 50.0
"""How far beyond the designed joint's ends (mm, along the joint) a profile's scan plane may cross
the joint's axis: a scan reaching further was not taken along this joint (or its poses are not in
the model's frame), and ``adapt`` refuses it."""


def scan_belongs_to(scan, joint: Joint, model_path=None) -> list[str]:
    """Check that ``scan`` was taken of ``joint``; returns the warnings (empty: none).

    Refused (ScanFileError, one line): a scan whose ``meta.joint`` records another joint; a profile
    whose scan plane crosses the joint's axis more than STATION_MARGIN_MM beyond its 0..length_mm.
    Warned: a scan that records no joint (taken to be of ``joint``), or another model file name.
    """
    where = scan.source or "scan"
    recorded, model = scan.meta.get("joint"), scan.meta.get("model")
    name = Path(str(model_path)).name if model_path else None
    if recorded is not None and str(recorded) != joint.id:
        of = f" of model {model}" if model else ""
        raise ScanFileError(f"{where}: was taken of joint {recorded}{of}, not of joint {joint.id}"
                            + (f" of model {name}" if name else ""))
    warnings = []  # named by the scan's file name: a reproducible plan.json holds no folder
    if recorded is None:
        warnings.append(f"{Path(where).name} does not record which joint it was taken of (meta.joint); "
                        f"it is taken to be of joint {joint.id}")
    elif model and name and str(model) != name:
        warnings.append(f"{Path(where).name} was recorded on model {model}, not {name} (same joint id {joint.id})")
    if scan.n_profiles:
        g, o = joint.direction, joint.T_world_joint[:3, 3]
        n, e = scan.poses[:, :3, 1], scan.poses[:, :3, 3]
        along = n @ g
        cross = np.abs(along) > 1e-6  # the scan plane crosses the axis; else the emitter's projection
        s = (e - o) @ g
        s[cross] = np.einsum("pi,pi->p", e[cross] - o, n[cross]) / along[cross]
        beyond = (s < -STATION_MARGIN_MM) | (s > joint.length_mm + STATION_MARGIN_MM)
        if beyond.any():
            i = int(np.argmax(beyond))
            raise ScanFileError(f"{where}: profile {i} lies at station {s[i]:.1f} mm ({int(beyond.sum())} of "
                                f"{scan.n_profiles} profiles beyond), outside joint {joint.id}'s 0..{joint.length_mm:g} mm "
                                f"plus the {STATION_MARGIN_MM:g} mm margin")
    return warnings


def _spacing(spec, scan) -> float:
    """The profiler's point spacing (mm) at the scan's median range."""
    z = np.median(scan.points[:, 1]) if scan.n_points else spec.default_standoff_mm
    return float(spec.x_spacing_at(float(z)))


UNSEEN_EDGE_PRIOR = (2.0, 2.0, 1.0)
"""(mm, mm, deg): the prior that holds a tee's flange or a lap's lower plate where its own points
leave it open (AssociationOptions.degenerate_prior)."""


def _association_options(options: PerceptionOptions, spec, joint: Joint | None = None):
    from .match.options import AssociationOptions

    if options.association is not None:
        return options.association
    from .match.types import SearchWindow

    base = AssociationOptions()
    # the dissertation's windows: +-102.4 mm / +-45 deg with the Gocator (4.4), +-121.5 mm with the
    # Hokuyo (3.6.2)
    window = SearchWindow(121.5, 121.5, 45.0) if spec.kind == "scanning" else base.scene.window
    # a tee's flange and a lap's lower plate show no edge near the joint by design: their far edges,
    # or the scene, place them along their face (the lap's p1 then comes from the seam)
    prior = UNSEEN_EDGE_PRIOR if joint is not None and joint.kind in ("tee", "lap") else None
    return base.with_(scene=base.scene.with_(sigma_mm=spec.sigma_range_mm, window=window),
                      refine=base.refine.with_(sigma_mm=spec.sigma_range_mm, max_incidence_deg=spec.max_incidence_deg),
                      degenerate_prior=prior)


METHODS = ("default", "seed-grcsm", "mrcsm", "cicp", "icp")

TRACK_MIN_SCORE_RATIO = 0.8
"""A tracked scene fit (AssociationOptions.scene_track) scoring less per point than this fraction of
the previous profile's is searched again over the whole window."""


class _Matcher:
    """One modelling method behind one interface: prepare(model, focus) once, fit(points) per profile.

    default: branch and bound + refinement (match.associate); seed-grcsm / mrcsm: the seed-faithful
    flow with the dissertation's settings for the sensor; cicp: clustering + ICP (seed 3.5.4.1);
    icp: Open3D ICP of the combined model from the believed pose, then of each workpiece from there.
    """

    def __init__(self, method: str, joint: Joint, spec, assoc):
        if method not in METHODS:
            raise ValueError(f"method: '{method}' is not one of {', '.join(METHODS)}")
        self.method, self.joint, self.spec, self.assoc = method, joint, spec, assoc
        self.ids = (joint.workpiece_a, joint.workpiece_b)

    def _grcsm_options(self):
        from .match import options as O

        base = O.GRCSM_CHAPTER4 if self.spec.kind == "triangulation" else O.GRCSM_VIRTUAL_JOINT
        base = base.with_(sigma_mm=max(self.spec.sigma_range_mm, 0.0))
        return O.mrcsm(base) if self.method == "mrcsm" else base

    def prepare(self, model, focus):
        from .match.associate import prepare_scene, prepare_scene_grcsm

        self.model = model
        if self.method == "default":
            return prepare_scene(model, workpieces=self.ids, gap_mm=self.joint.gap_width_mm, options=self.assoc,
                                 focus=focus)
        if self.method in ("seed-grcsm", "mrcsm"):
            return prepare_scene_grcsm(model, self.ids, self.joint.gap_width_mm, self._grcsm_options())
        return model

    def fit(self, prepared, points, initial=None, window=None) -> dict:
        """{workpiece id: FitResult}. initial / window : the default method's scene search window
        around a believed scene pose (None: the design, the whole window); ``scene_fit`` keeps the
        default method's last scene FitResult."""
        from .match.associate import model_profile, model_profile_grcsm
        from .match.cicp import cicp_match
        from .match.icp import icp_match
        from .match.options import CicpOptions, IcpOptions
        from .match.types import no_fit

        if self.method == "default":
            from .match.types import IDENTITY

            r = model_profile(prepared, points, IDENTITY if initial is None else initial, window)
            self.scene_fit = r.scene
            return r.workpieces if r.ok else {w: no_fit(self.method, len(points), r.message) for w in self.ids}
        if self.method in ("seed-grcsm", "mrcsm"):
            r = model_profile_grcsm(prepared, points)
            return r.workpieces if r.ok else {w: no_fit(self.method, len(points), r.message) for w in self.ids}
        if self.method == "cicp":
            _, comps = cicp_match(prepared, points, components=self.ids,
                                  opts=CicpOptions(sigma_mm=max(self.spec.sigma_range_mm, 0.01)))
            return comps
        lines = [pl for ls in prepared.values() for pl in ls]
        combined = icp_match(lines, points, IcpOptions())
        if not combined.ok:
            return {w: combined for w in self.ids}
        near = IcpOptions(max_correspondence_mm=0.4 * self.joint.gap_width_mm)
        return {w: icp_match(prepared[w], points, near, combined.pose) for w in self.ids}


def perceive(scene: Scene, joint: Joint, scan, spec=None, options: PerceptionOptions = PerceptionOptions(),
             progress=None, method: str = "default", profiles=None) -> PerceivedJoint:
    """Model every profile of ``scan`` against the designed ``joint``.

    scan : a Scan whose poses are in the robot's frame. spec : its profiler (default: from the
    scan's metadata). method : one of METHODS (the default matcher unless comparing). profiles :
    optional indices to model (the others come back as 'no fit'; for slow baselines).
    progress : optional callable(i, P). Returns the PerceivedJoint.

    The default method tracks the scene along the scan (AssociationOptions.scene_track): once two
    consecutive profiles agree on the scene pose, the next profile's scene search scores only the
    whole search's poses within the small window around it (bnb.SubWindow: the same optimum when it
    lies there), and searches the whole window when that fails, its optimum lies at the small
    window's border or it scores less than TRACK_MIN_SCORE_RATIO of the previous profile per point.
    """
    spec = sensor_of(scan, spec)
    views = ExpectedViews(scene, joint, spec, options.reuse_mm, options.reuse_deg)
    matcher = _Matcher(method, joint, spec, _association_options(options, spec, joint))
    prepared: dict[int, object] = {}
    P = scan.n_profiles
    todo = set(range(P)) if profiles is None else {int(i) for i in profiles}
    fits = np.zeros((P, 2, 3))
    covs = np.full((P, 2, 3, 3), np.nan)
    ok = np.zeros((P, 2), dtype=bool)
    rms = np.full((P, 2), np.nan)
    inl = np.zeros((P, 2), dtype=np.int64)
    npt = np.zeros((P, 2), dtype=np.int64)
    secs = np.full(P, np.nan)
    fit_secs = np.full(P, np.nan)
    cpu = np.full(P, np.nan)
    ids = matcher.ids
    track = matcher.assoc.scene_track if method == "default" else None
    tracked = last = None  # (scene pose, score per point) of the previous profile, in its view's plane
    from .match.bnb import SubWindow, inside_window

    for i in range(P):
        if i not in todo:
            continue
        t_start, c_start = time.perf_counter(), time.thread_time()
        T = scan.poses[i]
        view = views.view_at(T)
        model = view.model
        if not all(w in model for w in ids):
            secs[i] = time.perf_counter() - t_start
            cpu[i] = time.thread_time() - c_start
            continue
        key = id(model)
        if key not in prepared:
            # the fill-side corners focus the edge evidence on the joint (a far edge that differs
            # from the design must not drag the gap)
            c = designed_corners_in_scan_plane(joint, view.T_world_reference)
            prepared[key] = matcher.prepare(model, {ids[0]: c[0][None], ids[1]: c[2][None]})
        pts = view.points_in_reference(scan.profile(i))
        t0 = time.perf_counter()
        result = None
        if tracked is not None:
            # the scene search around the previous profile's scene pose; the whole window when that
            # fails, its optimum lies at the local window's border or scores clearly less per point
            part = SubWindow(track.x_mm, track.z_mm, track.theta_deg, around=tracked[0],
                             whole=matcher.assoc.scene.window)
            result = matcher.fit(prepared[key], pts, None, part)
            sf = matcher.scene_fit
            if not (sf.ok and inside_window(prepared[key].tables.scene, tracked[0], sf.pose, track)
                    and sf.score / sf.n_points >= TRACK_MIN_SCORE_RATIO * tracked[1]):
                result = None
        if result is None:
            result = matcher.fit(prepared[key], pts)
        if track is not None:
            # tracked from a scene pose only once two consecutive profiles agree on it (a lone
            # false match of the whole window is not followed)
            sf = matcher.scene_fit
            here = (sf.pose, sf.score / max(1, sf.n_points)) if sf.ok else None
            agree = here is not None and last is not None and inside_window(prepared[key].tables.scene, last[0],
                                                                               sf.pose, track)
            tracked, last = (here if agree else None), here
        fit_secs[i] = time.perf_counter() - t0
        for k, w in enumerate(ids):
            fit = view.fit_in_profile(result.get(w))
            if fit is None:
                continue
            fits[i, k] = fit.pose.as_array()
            covs[i, k] = fit.covariance
            ok[i, k] = bool(fit.ok)
            rms[i, k], inl[i, k], npt[i, k] = fit.rms_mm, fit.inliers, fit.n_points
        secs[i] = time.perf_counter() - t_start
        cpu[i] = time.thread_time() - c_start
        if progress:
            progress(i + 1, P)
    t0 = time.perf_counter()
    pj = perceived_joint(joint, scan.poses, fits, covs, ok, rms, inl, npt, sensor_sigma_mm=spec.sigma_range_mm,
                         method=method, seconds=secs, checks=options.checks,
                         pose_sigma_mm=options.sensor_pose_sigma_mm, pose_sigma_deg=options.sensor_pose_sigma_deg,
                         min_width_mm=options.resolvable_gap_spacings * _spacing(spec, scan))
    # the joint model's own cost, shared out over the modelled profiles
    share = (time.perf_counter() - t0) / max(1, len(todo))
    tables = sum(int(getattr(m, "nbytes", 0)) for m in prepared.values())
    return replace(pj, seconds=pj.seconds + share, fit_seconds=fit_secs, cpu_seconds=cpu + share, table_bytes=tables,
                   views_cast=views.casts)


def plan(perceived: PerceivedJoint, joint: Joint, cell=None, calibrations=None):
    """The planning stage: the adapted plan of ``joint`` from its perceived profiles (plan/).

    Profiles that perception could not fit, or fitted but not well enough to fill on (uncertain
    beyond the process tolerances), are bridged when their neighbours allow it, else the plan is
    split or refused with the reason. The planner is the one of the joint's work type.
    """
    from .plan.perceived import from_perceived_joint
    from .plan.planner import plan_joint

    kwargs = {}
    if calibrations is not None:
        kwargs["calibrations"] = calibrations
    if cell is not None:
        from .plan.planner import FillPlanOptions
        from .plan.speed import SpeedLimits

        kwargs["options"] = FillPlanOptions(limits=SpeedLimits.from_cell(cell))
    return plan_joint(from_perceived_joint(perceived, flag_uncertain=True), joint, **kwargs)


@dataclass(frozen=True, eq=False)
class AdaptResult:
    """What ``adapt`` did: the perceived joint, the plan, the verdicts, the files written, and the
    model's scene and joint it worked on."""

    perceived: PerceivedJoint
    plan: object
    refusals: tuple
    quality: dict
    files: dict
    seconds: dict
    scene: Scene | None = None
    joint: Joint | None = None
    warnings: tuple = ()
    """One line each: what the user should know though it refused nothing (a scan without record)."""

    @property
    def refused(self) -> bool:
        return bool(self.refusals)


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
    from .joint.perceive import UNCERTAIN
    from .plan.refusal import Refusal, RefusalCode as R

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


def options_from_cell(options: PerceptionOptions, cell) -> PerceptionOptions:
    """``options`` with the cell's hand-eye calibration uncertainty (cell.sensor.calibration, per-axis
    RMS 1-sigma) added in quadrature to sensor_pose_sigma_mm / _deg; unchanged without a record."""
    import dataclasses
    import math

    cal = getattr(cell.sensor, "calibration", None) if cell is not None else None
    if cal is None:
        return options
    return dataclasses.replace(
        options, sensor_pose_sigma_mm=math.hypot(options.sensor_pose_sigma_mm, cal.position_sigma_mm),
        sensor_pose_sigma_deg=math.hypot(options.sensor_pose_sigma_deg, cal.orientation_sigma_deg))


def reach_of(fill_plan, joint: Joint, cell):
    """The reach check of ``fill_plan`` on ``cell``'s dispenser robot (None: nothing to check), with
    the tilt the process allows: half the joint's process orientation tolerance."""
    from .errors import CellFileError
    from .execute.kinematics import check_reach

    if cell is None or cell.dispenser is None or fill_plan.refused or not fill_plan.segments:
        return None
    b = joint.process.orientation_deg
    sides = [abs(x) for x in (b.lower, b.upper) if x and np.isfinite(x)]
    try:
        return check_reach(fill_plan, cell, tilt_deg=0.5 * min(sides) if sides else 0.0)
    except ValueError as e:
        raise CellFileError(f"{cell.source or cell.name}: {e}") from None


def adapt(model_path, joint_id, scan_path, out_dir, cell_path=None, force: bool = False, created: str | None = None,
          options: PerceptionOptions = PerceptionOptions(), progress=None, T_site_robot=None,
          robot_sigma_mm: float | None = None, robot_sigma_deg: float | None = None,
          reproducible: bool = False, sensor=None) -> AdaptResult:
    """Model, joint and scan -> perceived joint, adapted plan, and into ``out_dir``: joint.csv,
    plan.json, plan.csv, plan_frames.json (COMPAS), the result model (the input's format), result.3dm,
    report.html and, unless refused (or ``force``), the KRL pair.

    T_site_robot : (4, 4) the robot's pose estimate in the site model (default identity: the scan's
    frame is the site's); it and its 1-sigma (default: the joint's expected robot uncertainty) are
    recorded with the results written into the models.

    scan_path : a .npz scan, or a profile CSV pair (which records no sensor: give ``sensor``).
    sensor : the profiler (a ProfilerSpec, preset name, SPEC.json path or dict of fields); default
    the scan's ``meta.sensor``; when given it is used instead.
    The scan must belong to the joint (scan_belongs_to): refused before anything is written, and
    its warnings are in AdaptResult.warnings, plan.json's ``warnings`` and the report.

    reproducible : the same inputs give byte-identical files (for the batch, bimadapt.batch): no
    wall-clock value in them (plan.json without timings_s, report.html without its timings row,
    result.3dm with ``created`` as its revision time), the model and scan named by file name, not
    path. Needs ``created``. The timings are still returned in AdaptResult.seconds.

    The joint is checked as ``validate`` checks it (model.validate.check_joint_in_scene) before
    anything runs. ``out_dir`` is locked for the run (a second writer gets OutputError) and its
    whole output set is written into a staging folder beside it that replaces it only when
    complete: an error or Ctrl-C leaves the earlier run untouched, a refused run leaves no earlier
    program behind. Files there that adapt does not own (``is_adapt_output``) are kept.
    """
    from pathlib import Path

    from .atomic import folder_lock

    if reproducible and not created:
        raise ValueError("created: reproducible outputs need a fixed created time")

    out = Path(out_dir)
    check_output_folder(out, model_path, scan_path, cell_path)
    with folder_lock(out):
        return _adapt_locked(model_path, joint_id, scan_path, out, cell_path, force, created, options, progress,
                             T_site_robot, robot_sigma_mm, robot_sigma_deg, reproducible, sensor)


ADAPT_OUTPUTS = ("joint.csv", "plan.json", "plan.csv", "plan_frames.json", "result.3dm", "report.html",
                 "issues.bcfzip")  # execute.bcf.BCF_NAME
ADAPT_OUTPUT_SUFFIXES = (".src", ".dat", "_sps.txt", ".result.ifc", ".result.usda")  # lower case


def is_adapt_output(name: str) -> bool:
    """True for a file name that ``adapt`` writes (this run's or an earlier one's): adapt owns these
    names in its output folder and replaces them all together; other files there are kept."""
    return name in ADAPT_OUTPUTS or name.lower().endswith(ADAPT_OUTPUT_SUFFIXES)


def check_output_folder(out, *inputs) -> None:
    """OutputError when ``out`` is a file, or when an input would be one of adapt's outputs in it."""
    from pathlib import Path

    from .errors import OutputError

    out = Path(out)
    if out.exists() and not out.is_dir():
        raise OutputError(f"--out {out}: is a file, not a folder")
    for p in inputs:
        if p is None:
            continue
        p = Path(p)
        if p.resolve().parent == out.resolve() and is_adapt_output(p.name):
            raise OutputError(f"--out {out}: would replace the input {p} (adapt writes {p.name} there); "
                              "choose another folder")


def _adapt_locked(model_path, joint_id, scan_path, out, cell_path, force, created, options, progress, T_site_robot,
                  robot_sigma_mm, robot_sigma_deg, reproducible, sensor) -> AdaptResult:
    """``adapt`` with the output folder locked: load, check, perceive, plan, then write the whole set
    into a staging folder that replaces ``out`` when complete (atomic.staged_folder)."""
    import datetime
    from pathlib import Path

    from . import __version__
    from .atomic import staged_folder
    from .model import load_model, sensor_reach_mm
    from .model.cell import default_cell, load_cell
    from .model.validate import check_joint_in_scene
    from .sense.profiler import sensor_from
    from .sense.scanfile import read_any_scan, sensor_meta

    t = {}
    t0 = time.perf_counter()
    scene = load_model(model_path, joint_ids=[joint_id] if joint_id else None)
    joint = scene.joint(joint_id) if joint_id else scene.only_joint()
    spec = None if sensor is None else sensor_from(sensor)
    if spec is None and str(scan_path).lower().endswith(".csv"):
        from .errors import SensorSpecError

        raise SensorSpecError(f"{scan_path}: a profile CSV does not record its sensor; give the sensor "
                              "(--sensor NAME|SPEC.json)")
    scan = read_any_scan(scan_path, sensor=None if spec is None else sensor_meta(spec))
    if scan.n_profiles == 0:
        raise ScanFileError(f"{scan_path}: holds no profile: nothing to adapt to")
    spec = sensor_of(scan, spec)
    warnings = tuple(scan_belongs_to(scan, joint, model_path))
    # what the profiler can see while it sees the joint: within its far range of a sensor that is
    # itself within its far range of the joint (plus the camera's baseline); nothing else is tessellated
    scene = scene.for_joint(joint, reach_mm=sensor_reach_mm(spec))
    check_joint_in_scene(scene, joint)  # validate's checks, on what the joint's scene holds
    cell = load_cell(cell_path) if cell_path else default_cell()
    options = options_from_cell(options, cell)
    t["load_s"] = time.perf_counter() - t0
    from .match._jit import compilations

    t0, compiled = time.perf_counter(), compilations()
    pj = perceive(scene, joint, scan, spec=spec, options=options, progress=progress)
    t["perceive_s"] = time.perf_counter() - t0
    compiled = compilations() - compiled
    t0 = time.perf_counter()
    fp = plan(pj, joint, cell=cell)
    t["plan_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    reach = reach_of(fp, joint, cell)
    t["reach_s"] = time.perf_counter() - t0
    if reach is not None and reach.ok and any(adj != (0, 0, 0) for adj in reach.adjustments):
        fp = replace(fp, T_world_tool=reach.T_world_tool)  # the turned / tilted tool frames, everywhere
    refusals = refusals_of(pj, fp, joint, reach=reach)
    from .joint.perceive import DEVIATION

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
    model_name = Path(model_path).name if reproducible else str(model_path)
    created = created or datetime.datetime.now(datetime.timezone.utc).replace(microsecond=0).isoformat()
    with staged_folder(out, owned=is_adapt_output) as stage:
        files = _write_outputs(stage, model_path, model_name, scan_path, scene, joint, scan, cell, pj, fp, refusals,
                               quality, force, created, reproducible, t, T_site_robot, robot_sigma_mm, robot_sigma_deg,
                               __version__, spec, warnings, reach, compiled, cell_path)
    files = {k: [out / Path(p).name for p in v] if isinstance(v, list) else out / Path(v).name for k, v in files.items()}
    return AdaptResult(pj, fp, tuple(refusals), quality, files, t, scene, joint, warnings)


def _write_outputs(out, model_path, model_name, scan_path, scene, joint, scan, cell, pj, fp, refusals, quality, force,
                   created, reproducible, t, T_site_robot, robot_sigma_mm, robot_sigma_deg, version, spec, warnings,
                   reach, compiled=0, cell_path=None) -> dict:
    """Write adapt's whole output set into the (staging) folder ``out``; returns {key: path(s)}."""
    import json
    from pathlib import Path

    from .atomic import write_text
    from .execute.export import write_compas_frames, write_plan_csv
    from .execute.krl import write_krl
    from .plan.planner import write_joint_table

    ok = np.asarray(fp.ok, dtype=bool)
    codes = tuple(fp.reason_codes) or ((),) * fp.n
    files = {"joint.csv": write_joint_table(fp, out / "joint.csv"),
             "plan.csv": write_plan_csv(fp, out / "plan.csv"),
             "plan_frames.json": write_compas_frames(fp, out / "plan_frames.json")}
    if not refusals or force:
        # never a program the robot cannot reach, even when forced
        if not fp.refused and (reach is None or reach.ok):
            verdicts = []
            if quality["construction_tolerances_met"] is False:
                verdicts.append(f"construction tolerances NOT met at {quality['profiles_beyond_construction_tolerances']} "
                                f"profile(s) (max deviation {quality['max_deviation_mm'] or 0:.2f} mm)")
            verdicts += [f"FORCED past a refusal: {r}" for r in refusals]
            if reach is not None:
                verdicts += [f"segment {i + 1}: tool turned {a:g} deg about the nozzle axis, tilted {x:g} / {z:g} deg "
                             "to reach it" for i, (a, x, z) in enumerate(reach.adjustments) if (a, x, z) != (0, 0, 0)]
            files["krl"] = write_krl(fp, cell, out, model=model_name, created=created, reach=reach,
                                     verdicts=verdicts)
    # the results written back into a new model (never the input), matching its format, and .3dm
    from .execute.rhino import write_3dm
    from .execute.writeback import write_ifc_result, write_usd_result
    from .model import model_format

    stem = Path(model_path).stem
    robot = dict(T_site_robot=T_site_robot, robot_sigma_mm=robot_sigma_mm, robot_sigma_deg=robot_sigma_deg)
    if model_format(model_path) == "ifc":
        files["model"] = write_ifc_result(model_path, out / f"{stem}.result.ifc", scene, joint, pj, fp, **robot)
    else:
        files["model"] = write_usd_result(model_path, out / f"{stem}.result.usda", scene, joint, pj, fp, **robot)
    files["result.3dm"] = write_3dm(scene, joint, pj, fp, out / "result.3dm", **robot,
                                    **({"created": created} if reproducible else {}))
    # a BCF issue (docs/writeback.md) when the joint was refused or its as-built is beyond the construction tolerances
    from .execute.bcf import BCF_NAME, joint_issue, write_bcf

    path = np.array([[r["x_mm"], r["y_mm"], r["z_mm"]] for r in fp.table_rows() if r["ok"]], dtype=np.float64).reshape(-1, 3)
    if T_site_robot is not None and len(path):
        path = path @ np.asarray(T_site_robot, dtype=np.float64)[:3, :3].T + np.asarray(T_site_robot, dtype=np.float64)[:3, 3]
    issue = joint_issue(scene, joint, refusals=refusals, quality=quality, created=created,
                        model_name=Path(model_path).name, perceived_path_mm=path)
    if issue is not None:
        files["bcf"] = write_bcf(out / BCF_NAME, [issue], project=Path(model_path).name)
    from .report import write_report

    files["report.html"], files["plan.json"] = out / "report.html", out / "plan.json"  # written next
    name = (lambda p: Path(p).name) if reproducible else str
    write_report(out / "report.html", model=model_name, joint=joint, scan=scan, perceived=pj, fill_plan=fp,
                 refusals=refusals, quality=quality, timings=None if reproducible else t, warnings=warnings,
                 reach=reach, forced=bool(force and refusals), scene=scene, scan_file=name(scan_path),
                 cell_file=name(cell_path) if cell_path else None,
                 outputs=[Path(p).name for v in files.values() for p in (v if isinstance(v, list) else [v])],
                 compiled=0 if reproducible else compiled)
    summary = {
        "format": "bimadapt-plan", "version": 1, "bimadapt": version, "created": created,
        "model": model_name, "joint": joint.id, "scan": Path(scan_path).name if reproducible else str(scan_path),
        "work_type": joint.fill.work_type,
        "profiles": pj.n_profiles, "profiles_usable": int(pj.ok.sum()), "waypoints_planned": int(ok.sum()),
        "length_mm": fp.length_mm, "volume_mm3": fp.volume_mm3, "mass_g": fp.mass_g, "duration_s": fp.duration_s,
        "sensor": spec.name, "warnings": list(warnings),
        "refused": bool(refusals), "refusals": [str(r) for r in refusals],
        "refusal_codes": [r.code.value for r in refusals], "forced": bool(force and refusals),
        "quality": quality, **({} if reproducible else {"timings_s": t}),
        "waypoints": [{"s_mm": r["s_mm"], "x_mm": r["x_mm"], "y_mm": r["y_mm"], "z_mm": r["z_mm"],
                       "speed_mm_s": r["speed_mm_s"], "area_mm2": r["area_mm2"], "ok": r["ok"], "reason": r["reason"],
                       "reason_codes": [c.value for c in codes[r["profile"]]]}
                      for r in fp.table_rows()],
    }
    files["plan.json"] = write_text(out / "plan.json", json.dumps(_finite(summary), indent=1, allow_nan=False) + "\n")
    return files


def _finite(v):
    """JSON-ready: NaN and inf become null, numpy scalars plain numbers, paths strings."""
    import math

    if isinstance(v, dict):
        return {k: _finite(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_finite(x) for x in v]
    if isinstance(v, (float, np.floating)):
        return float(v) if math.isfinite(v) else None
    if isinstance(v, np.integer):
        return int(v)
    return v
