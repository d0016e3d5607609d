"""The stages in order, and nothing else: decompose -> (scan) -> match -> joint -> plan.

``perceive`` is the modelling stage of seed 4.3.4 over a whole scan: for each profile, what the
robot expects to see from the recorded sensor pose (the designed scene's visible edges, ray-cast with
the profiler's line of sight), the scene -> association -> per-workpiece fit, and the perceived joint.
For a joint whose section is uniform and whose plan keeps the sensor's pose relative to the joint, the
expected view and its lookup tables are computed once and reused along the joint.

``adapt`` runs a whole joint job: load, check (sense.provenance), perceive, plan, the gate and the
verdicts (plan.gate), then the output set (execute.outputs). The names other code imports from here
(sensor_of, scan_belongs_to, refusals_of, reach_of, is_adapt_output, METHODS...) are re-exported from
their homes (docs/architecture.md).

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
from .execute.outputs import ADAPT_OUTPUTS, check_output_folder, is_adapt_output, write_outputs  # noqa: F401
from .geometry.inplane import posed_segments
from .joint.evidence import EDGE_BREAK_MM, in_front_share, joint_evidence, segments_of
from .joint.perceive import PerceivedJoint, PerceptionChecks, designed_corners_in_scan_plane, perceived_joint
from .match.methods import METHODS, UNSEEN_EDGE_PRIOR  # noqa: F401
from .match.methods import Matcher as _Matcher
from .match.methods import association_options as _association_options
from .model.scene import Joint, Scene
from .sense.provenance import STATION_MARGIN_MM, scan_belongs_to, sensor_of  # noqa: F401

_LAZY = {"refusals_of": "plan.gate", "reach_of": "plan.gate", "quality_of": "plan.gate"}
"""Names re-exported from their homes on first use (plan/ imports scipy: not for ``perceive`` alone)."""


def __getattr__(name):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f".{_LAZY[name]}", __package__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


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
    section_sigma_mm: float = 0.02
    edge_break_shares: tuple = (0.08, 0.08)
    """The part of each fill-side corner's uncertainty that the fits' covariances do not hold, the
    designed section's own model error there, systematic along the joint (joint.perceive.
    perceived_joint ``section_sigma_mm`` and ``edge_break_shares``): a floor of 0.02 mm per corner
    along the opening (waviness, a finish the design lacks) and shares of the edge break seen in
    the profile (joint.evidence.edge_breaks). Chosen on the field family's development seeds
    (sense.field.DEV_SEEDS, both conditions), where they bring covered_2sigma to 0.90-1.0."""


def _spacing(spec, scan) -> float:
    """The profiler's point spacing (mm) at the scan's median range."""
    z = np.median(scan.points[:, 1]) if scan.n_points else spec.default_standoff_mm
    return float(spec.x_spacing_at(float(z)))


def _occlusion_geometry(views, view, joint, spec):
    """(occluders, camera) of a view for the matcher (associate.prepare_scene): every object's whole
    outline in the view's scan plane, and the camera's image in it along the joint."""
    from .decompose.section import scan_plane_section
    from .decompose.visibility import camera_in_scan_plane

    outlines = scan_plane_section(views.caster.trimeshes, view.T_world_reference).polylines
    return outlines, camera_in_scan_plane(spec, view.T_world_reference, joint.direction)


TRACK_MIN_SCORE_RATIO = 0.8
"""A tracked scene fit (AssociationOptions.scene_track) scoring less per point than this fraction of
the previous profile's is searched again over the whole window."""
COVERED_SHARE = 0.5
COVERED_TOLERANCES = 3.0
"""A profile with no fit whose returns lie in front of the designed faces by more than
COVERED_TOLERANCES x the joint's position tolerance (at least 1 mm) for more than COVERED_SHARE of
them is reported as covered (joint.evidence.in_front_share)."""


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
    With ``scene_track_near`` it first searches a smaller window around it (the same optimum when
    that lies inside it, away from its border), then the small window.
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
    unexplained = np.zeros(P, dtype=np.int64)
    breaks = np.zeros((P, 2))
    seen = np.zeros((P, 2), dtype=np.int64)
    covered = np.zeros(P, dtype=bool)
    ct = getattr(joint, "construction", None)
    tol = ct.position_mm.half_width if ct is not None else float("nan")
    cover_mm = max(1.0, COVERED_TOLERANCES * tol) if np.isfinite(tol) else 1.0
    corners_ref: dict[int, np.ndarray] = {}
    ids = matcher.ids
    spacing = _spacing(spec, scan)
    track = matcher.assoc.scene_track if method == "default" else None
    tracked = last = None  # (scene pose, score per point) of the previous profile, in its view's plane
    near = matcher.assoc.scene_track_near if track is not None else None
    from .match.bnb import SubWindow, inside_window

    # the per-pose part of the expected views at once (vectorised), shared out over the profiles
    t_batch, c_batch = time.perf_counter(), time.thread_time()
    order = [i for i in range(P) if i in todo]
    views.prepare(scan.poses[order])
    t_batch, c_batch = (time.perf_counter() - t_batch) / max(1, len(order)), (time.thread_time() - c_batch) / max(1, len(order))
    for n_i, i in enumerate(order):
        t_start, c_start = time.perf_counter() - t_batch, time.thread_time() - c_batch
        view = views.view_of(n_i)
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
            corners_ref[key] = c
            prepared[key] = matcher.prepare(model, _focus_with_walls(ids, c), *_occlusion_geometry(views, view, joint, spec))
        pts = view.points_in_reference(scan.profile(i))
        t0 = time.perf_counter()
        result = None
        if tracked is not None:
            # the scene search in the near window around the previous profile's scene pose, then in
            # the small one; the whole window when that fails, its optimum lies at the local window's
            # border or scores clearly less per point
            for win in (near, track):
                if win is None:
                    continue
                part = SubWindow(win.x_mm, win.z_mm, win.theta_deg, around=tracked[0], whole=matcher.assoc.scene.window)
                result = matcher.fit(prepared[key], pts, None, part)
                sf = matcher.scene_fit
                if (sf.ok and inside_window(prepared[key].tables.scene, tracked[0], sf.pose, win)
                        and sf.score / sf.n_points >= TRACK_MIN_SCORE_RATIO * tracked[1]):
                    break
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
        unexplained[i], breaks[i], seen[i] = _evidence(model, ids, result, matcher, corners_ref[key], pts, options.checks,
                                                       spec.sigma_range_mm, spacing)
        for k, w in enumerate(ids):
            fit = view.fit_in_profile(result.get(w))
            if fit is None:
                continue
            fits[i, k] = fit.pose.as_array()
            covs[i, k] = fit.covariance
            ok[i, k] = bool(fit.ok)
            rms[i, k], inl[i, k], npt[i, k] = fit.rms_mm, fit.inliers, fit.n_points
        if not ok[i].all():
            covered[i] = in_front_share(pts, model, cover_mm) > COVERED_SHARE
        secs[i] = time.perf_counter() - t_start
        cpu[i] = time.thread_time() - c_start
        if progress:
            progress(i + 1, P)
    t0 = time.perf_counter()
    pj = perceived_joint(joint, scan.poses, fits, covs, ok, rms, inl, npt, sensor_sigma_mm=spec.sigma_range_mm,
                         method=method, seconds=secs, checks=options.checks,
                         pose_sigma_mm=options.sensor_pose_sigma_mm, pose_sigma_deg=options.sensor_pose_sigma_deg,
                         min_width_mm=options.resolvable_gap_spacings * spacing, unexplained=unexplained,
                         section_sigma_mm=options.section_sigma_mm, edge_break_mm=breaks,
                         edge_break_shares=options.edge_break_shares, corner_points=seen, covered=covered)
    # the joint model's own cost, shared out over the modelled profiles
    share = (time.perf_counter() - t0) / max(1, len(todo))
    tables = sum(int(getattr(m, "nbytes", 0)) for m in prepared.values())
    return replace(pj, seconds=pj.seconds + share, fit_seconds=fit_secs, cpu_seconds=cpu + share, table_bytes=tables,
                   views_cast=views.casts)


def _focus_with_walls(ids, c) -> dict:
    """The matcher's focus of designed corners c (4, 2) (p1..p4, a view's scan plane, mm) on the
    workpieces ``ids`` (A, B): A's p1 and
    B's p3, each with its designed wall, the inner leg p2 - p1 / p4 - p3 (eq 4.10) as a unit
    direction: an edge break the design lacks ends on that wall (match.brackets._wall_point)."""
    rows = []
    for top, inner in ((c[0], c[1]), (c[2], c[3])):
        leg = inner - top
        L = float(np.hypot(*leg))
        rows.append(np.concatenate([top, leg / L if L > 0 else np.zeros(2)])[None])
    return {ids[0]: rows[0], ids[1]: rows[1]}


def _evidence(model, ids, result, matcher, corners, pts, checks, sigma_mm, spacing_mm):
    """joint.evidence.joint_evidence of one profile (unexplained points, edge breaks (2,) mm, returns
    near p1 and p3 (2,)), in its view's reference plane: the workpieces posed by their fits, the other
    objects by the scene fit (zeros when a fit is missing). Off a section means beyond
    ``checks.unexplained_mm`` and as many sensor sigmas; a corner is seen with a return within an edge
    break's reach or two point spacings, whichever is larger."""
    fits = [result.get(w) for w in ids]
    if not all(f is not None and f.ok for f in fits):
        return 0, np.zeros(2), np.zeros(2, np.int64)
    segs = segments_of(model)  # per object (m, 4), the view's reference plane (cached with the view)
    sf = getattr(matcher, "scene_fit", None)
    poses = dict(zip(ids, (f.pose for f in fits)))
    if sf is not None and getattr(sf, "ok", False):
        poses.update({o: sf.pose for o in segs if o not in poses})
    posed = np.vstack([posed_segments(segs[o], p) for o, p in poses.items() if o in segs] or [np.zeros((0, 4))])
    c = np.vstack([fits[0].pose.apply(corners[0:1]), fits[1].pose.apply(corners[2:3])])
    return joint_evidence(pts, None, c, off_mm=max(checks.unexplained_mm, checks.unexplained_sigmas * sigma_mm),
                          near_mm=checks.unexplained_near_mm, break_off_mm=3.0 * sigma_mm,
                          seen_mm=max(EDGE_BREAK_MM, 2.0 * spacing_mm), segments=posed)


def plan(perceived: PerceivedJoint, joint: Joint, cell=None, calibrations=None, options=None):
    """The planning stage: the adapted plan of ``joint`` from its perceived profiles (plan/).

    Profiles that perception could not fit, or fitted but not well enough to fill on (uncertain
    beyond the process tolerances), are bridged when their neighbours allow it, else the plan is
    split or refused with the reason. The planner is the one of the joint's work type.
    options : a plan.planner.FillPlanOptions (default: the planner's, with ``cell``'s speed limits
    when a cell is given; AdaptOptions.plan after options_from_cell).
    """
    from .plan.perceived import from_perceived_joint
    from .plan.planner import plan_joint

    kwargs = {}
    if calibrations is not None:
        kwargs["calibrations"] = calibrations
    if options is None and cell is not None:
        options = _plan_options_from_cell(None, cell)
    if options is not None:
        kwargs["options"] = options
    return plan_joint(from_perceived_joint(perceived, flag_uncertain=True), joint, **kwargs)


@dataclass(frozen=True)
class AdaptOptions:
    """How ``adapt`` runs (the entry points build one; every field has its documented default).

    perception : how the modelling stage runs (PerceptionOptions).
    plan : the planner's options (plan.planner.FillPlanOptions); None: the planner's defaults. The
        cell's speed limits replace its ``limits`` (options_from_cell).
    force : write the KRL pair even when the gate refuses (never a program the robot cannot reach).
    created : the results' creation time (ISO 8601); None: now. reproducible : byte-identical
        outputs for the same inputs (see adapt); needs ``created``.
    sensor : the profiler (a ProfilerSpec, preset name, SPEC.json path or dict of fields); None:
        the scan's ``meta.sensor``.
    T_site_robot : (4, 4) the robot's pose estimate in the site model; None: identity.
    robot_sigma_mm / robot_sigma_deg : its 1-sigma; None: the joint's expected robot uncertainty.
    """

    perception: PerceptionOptions = field(default_factory=PerceptionOptions)
    plan: object = None
    force: bool = False
    created: str | None = None
    reproducible: bool = False
    sensor: object = None
    T_site_robot: object = None
    robot_sigma_mm: float | None = None
    robot_sigma_deg: float | None = None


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
    meshes: dict | None = None
    """The as-perceived workpieces written into the results (execute.writeback.perceived_meshes)."""

    @property
    def refused(self) -> bool:
        return bool(self.refusals)


def _plan_options_from_cell(options, cell):
    """FillPlanOptions ``options`` (None: the defaults) with the cell's speed limits."""
    from .plan.planner import FillPlanOptions
    from .plan.speed import SpeedLimits

    return replace(options if options is not None else FillPlanOptions(), limits=SpeedLimits.from_cell(cell))


def cell_pose_sigmas(cell) -> tuple[float, float]:
    """(mm, deg) the per-axis 1-sigma a cell states for each recorded sensor pose, in quadrature:
    its sensor robot's ISO 9283 repeatability as a per-axis sigma (hardware.repeatability.
    of_sensor_robot: the cell file's figures, else its DEFAULT +-0.03 mm / +-0.01 deg = 0.0083 mm /
    0.0033 deg) and its calibrated hand-eye uncertainty (cell.sensor.calibration, per-axis RMS
    1-sigma; nothing without a record: an uncalibrated mount's error is unknown)."""
    import math

    from .hardware.repeatability import of_sensor_robot

    rp = of_sensor_robot(cell)
    mm, deg = rp.sigma_mm, rp.sigma_deg
    cal = getattr(cell.sensor, "calibration", None)
    if cal is not None:
        mm, deg = math.hypot(mm, cal.position_sigma_mm), math.hypot(deg, cal.orientation_sigma_deg)
    return mm, deg


def options_from_cell(options, cell):
    """The cell merged into ``options``.

    A PerceptionOptions: with the cell's pose sigmas (cell_pose_sigmas: the sensor robot's
    repeatability and the hand-eye calibration's uncertainty) added in quadrature to
    sensor_pose_sigma_mm / _deg. An AdaptOptions: its perception so merged, and its plan options
    with the cell's speed limits (robot and dispenser, plan.speed.SpeedLimits.from_cell). None:
    ``options`` unchanged.
    """
    import math

    if isinstance(options, AdaptOptions):
        return replace(options, perception=options_from_cell(options.perception, cell),
                       plan=options.plan if cell is None else _plan_options_from_cell(options.plan, cell))
    if cell is None:
        return options
    mm, deg = cell_pose_sigmas(cell)
    return replace(options, sensor_pose_sigma_mm=math.hypot(options.sensor_pose_sigma_mm, mm),
                   sensor_pose_sigma_deg=math.hypot(options.sensor_pose_sigma_deg, deg))


def adapt(model_path, joint_id, scan_path, out_dir, cell_path=None, options=None, progress=None,
          **fields) -> AdaptResult:
    """Model, joint and scan -> perceived joint, adapted plan, and into ``out_dir``: joint.csv,
    plan.json, plan.csv, plan_frames.json (COMPAS), plan.npz (the plan, plan.store), the result
    model (the input's format), result.3dm, report.html and, unless refused (or ``force``), the KRL
    pair.

    options : an AdaptOptions (None: the defaults); a PerceptionOptions is taken as its perception.
    ``fields`` : AdaptOptions fields given by name (``force=True``), replacing those of ``options``.
    The cell's calibration and limits are merged into it (options_from_cell) once the cell is loaded.

    T_site_robot (an option): the robot's pose estimate in the site model (default identity: the
    scan's frame is the site's); it and its 1-sigma (default: the joint's expected robot
    uncertainty) are recorded with the results written into the models.

    scan_path : a .npz scan, or a profile CSV pair (which records no sensor: give ``sensor``).
    sensor (an option) : the profiler; default the scan's ``meta.sensor``; when given it is used instead.
    The scan must belong to the joint (sense.provenance.scan_belongs_to): refused before anything is
    written, and its warnings are in AdaptResult.warnings, plan.json's ``warnings`` and the report.

    reproducible (an option) : the same inputs give byte-identical files (for the batch,
    bimadapt.batch): no wall-clock value in them (plan.json without timings_s, report.html without
    its timings row, result.3dm with ``created`` as its revision time), the model and scan named by
    file name, not path. Needs ``created``. The timings are still returned in AdaptResult.seconds.

    The joint is checked as ``validate`` checks it (model.validate.check_joint_in_scene) before
    anything runs. ``out_dir`` is locked for the run (a second writer gets OutputError) and its
    whole output set is written into a staging folder beside it that replaces it only when
    complete: an error or Ctrl-C leaves the earlier run untouched, a refused run leaves no earlier
    program behind. Files there that adapt does not own (``is_adapt_output``) are kept.

    BLAS runs on one thread for the job (threadpoolctl): its dense problems are small (a joint's
    profiles, 61 x 61 for 120 mm), where BLAS threads cost more than they give (an eigh of the
    smoothing took 48 ms CPU on two threads against 0.4 ms on one, measured on a loaded 2-core
    machine); the results are the same bytes (the batch's workers have always run on one).
    """
    from threadpoolctl import threadpool_limits

    from .atomic import folder_lock

    if options is None:
        options = AdaptOptions()
    elif isinstance(options, PerceptionOptions):
        options = AdaptOptions(perception=options)
    if fields:
        unknown = sorted(set(fields) - set(AdaptOptions.__dataclass_fields__))
        if unknown:
            raise TypeError(f"adapt() got unexpected keyword argument(s) {', '.join(unknown)}")
        options = replace(options, **fields)
    if options.reproducible and not options.created:
        raise ValueError("created: reproducible outputs need a fixed created time")

    out = Path(out_dir)
    check_output_folder(out, model_path, scan_path, cell_path)
    with folder_lock(out), threadpool_limits(1, user_api="blas"):
        return _adapt_locked(model_path, joint_id, scan_path, out, cell_path, options, progress)


def _adapt_locked(model_path, joint_id, scan_path, out, cell_path, options: AdaptOptions, progress) -> AdaptResult:
    """``adapt`` with the output folder locked: load, check, perceive, plan, then write the whole set
    into a staging folder that replaces ``out`` when complete (atomic.staged_folder)."""
    import datetime

    from . import __version__
    from .atomic import staged_folder
    from .model import load_model, sensor_reach_mm
    from .model.cell import default_cell, load_cell
    from .model.validate import check_joint_in_scene
    from .plan.gate import quality_of, reach_of, refusals_of
    from .sense.profiler import sensor_from
    from .sense.scanfile import read_any_scan, sensor_meta

    t = {}
    t0 = time.perf_counter()
    scene = load_model(model_path, joint_ids=[joint_id] if joint_id else None)
    joint = scene.joint(joint_id) if joint_id else scene.only_joint()
    spec = None if options.sensor is None else sensor_from(options.sensor)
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
    pj = perceive(scene, joint, scan, spec=spec, options=options.perception, progress=progress)
    t["perceive_s"] = time.perf_counter() - t0
    compiled = compilations() - compiled
    t0 = time.perf_counter()
    fp = plan(pj, joint, options=options.plan)
    t["plan_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    reach = reach_of(fp, joint, cell)
    t["reach_s"] = time.perf_counter() - t0
    if reach is not None and reach.ok and any(adj != (0, 0, 0) for adj in reach.adjustments):
        fp = replace(fp, T_world_tool=reach.T_world_tool)  # the turned / tilted tool frames, everywhere
    refusals = refusals_of(pj, fp, joint, reach=reach)
    quality = quality_of(pj)
    model_name = Path(model_path).name if options.reproducible else str(model_path)
    created = options.created or datetime.datetime.now(datetime.timezone.utc).replace(microsecond=0).isoformat()
    with staged_folder(out, owned=is_adapt_output) as stage:
        files, meshes = write_outputs(stage, model_path, model_name, scan_path, scene, joint, scan, cell, pj, fp, refusals,
                              quality, options.force, created, options.reproducible, t, options.T_site_robot,
                              options.robot_sigma_mm, options.robot_sigma_deg, __version__, spec, warnings, reach,
                              compiled, cell_path)
    files = {k: [out / Path(p).name for p in v] if isinstance(v, list) else out / Path(v).name for k, v in files.items()}
    return AdaptResult(pj, fp, tuple(refusals), quality, files, t, scene, joint, warnings, meshes)
