"""Scene -> association -> per-workpiece fitting, one profile at a time (seed 4.3.4; the joint case of
3.5.4.2's last paragraph).

1. Register the whole expected scene (workpieces and background objects) to the profile: the exact
   branch and bound on the scene table (``bnb``), then the sub-cell refinement (``refine``).
2. Associate each point with the object whose table scores it highest at the scene pose; a point
   that no object scores above exp(-k^2 / 2) (k = ``associate_sigmas`` table sigmas) is flagged
   unexpected and left out.
3. Re-register each workpiece alone on its own points, around the scene pose, with the window
   limited to a fraction of the designed gap (so that one workpiece's model cannot take the other's
   points): the refinement from the scene pose, and when that fails or leaves the window the exact
   branch and bound in the window then the refinement (``workpiece_search='bnb'`` always searches).
   The refinement brackets the workpiece's edges against every other point of the profile, with the
   other objects' expected edges at the scene pose telling a nearer object's hit beyond empty rays
   (no occlusion) from an occluder (``brackets._occluded``).

The scene's refinement brackets the edges of its runs of returns too (a gap's two edges), and its
table scores free space negatively (``free_space``): the lateral position of a scene of flat faces
rests on its gap, which a likelihood field alone barely sees. Pass the joint's designed corners as
``focus`` so that only face ends near them are bracketed; a corner with no visible face end near it
(a tee's web, a lap's lower plate) focuses on the workpiece's nearest visible face end.

Each workpiece has 3 DOF per profile (x, z, theta), so a two-workpiece gap model has 6. Lifting to
3D: a model point p (x, z) maps to the world as T_world_sensor @ [x', 0, z', 1] with (x', z') =
fit.pose.apply(p); ``Pose2D.matrix4`` gives the (4, 4) in-plane pose in the sensor frame.

Example::

    scene = prepare_scene(model, workpieces=("A", "B"), gap_mm=4.0, focus={"A": p1[None], "B": p3[None]})
    result = model_profile(scene, points)      # points: (n, 2) mm, one profile
    result.workpieces["A"].pose, result.workpieces["A"].covariance
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..geometry.inplane import posed_segments
from .bnb import bnb_match
from ._jit import njit
from .lookup import SCORE_MAX, PrecomputedTable, SceneTables, build_precomputed, build_scene_tables
from .options import AssociationOptions
from .refine import (DEGENERATE, PreparedModel, beam_step_of, focus_array, prior_matrix, refine, refine_arrays,
                     static_params, with_camera)
from .types import IDENTITY, FitResult, Pose2D, SearchWindow, check_model, check_points, model_segments, no_fit

NOT_CONVERGED = "refinement did not converge"
"""The message of a workpiece fit whose refinement was still moving after its iterations
(AssociationOptions.refine_continuations)."""

_ZERO33 = np.zeros((3, 3))


@dataclass(frozen=True)
class SceneModel:
    """A prepared expected scene (build once per uniform section, reuse for every profile).

    model : dict object_id -> list of (k, 2) polylines, mm, sensor plane (expected visible edges);
    object_ids : tuple, the order of ``labels``; workpieces : ids refit individually;
    gap_mm : designed gap width; tables : the scene's SceneTables; workpiece_tables : id -> table.
    """

    model: dict
    object_ids: tuple
    workpieces: tuple
    gap_mm: float
    tables: SceneTables
    workpiece_tables: dict
    options: AssociationOptions
    prepared: dict = field(default_factory=dict, repr=False)
    """Per-profile constants made once: prepared models, derived options, stacked object tables."""

    @property
    def nbytes(self) -> int:
        """Memory of every lookup table of the scene (bytes)."""
        return self.tables.nbytes + int(sum(t.nbytes for t in self.workpiece_tables.values()))


@dataclass(frozen=True)
class ProfileModel:
    """The modelling result of one profile.

    scene : the scene fit; labels : (n,) int, index into ``object_ids`` per point, -1 unexpected;
    workpieces : dict id -> FitResult (pose maps the designed workpiece onto the data);
    status : 'ok' when the scene and every workpiece fit, else 'no fit' with ``message``.
    """

    scene: FitResult
    labels: np.ndarray
    object_ids: tuple
    workpieces: dict
    status: str = "ok"
    message: str = ""

    @property
    def unexpected(self) -> int:
        return int(np.sum(self.labels < 0))

    @property
    def ok(self) -> bool:
        return self.status == "ok"


def prepare_scene(model, workpieces=None, gap_mm: float | None = None,
                  options: AssociationOptions = AssociationOptions(), focus=None, occluders=None,
                  camera=None) -> SceneModel:
    """Tables of an expected scene.

    model : dict object_id -> list of (k, 2) float polylines, mm, sensor plane, at the believed pose.
    workpieces : ids to refit individually (default: every object); gap_mm : the designed gap, which
    sets the per-workpiece window (required when there are two or more workpieces).
    focus : None, or dict workpiece id -> (k, 2) points (mm, sensor plane, design), the joint's
    corners on that workpiece (p1 on A, p3 on B): the edge brackets then act only on face ends within
    ``options.focus_radius_mm`` of them (the scene's on all of them), so that a far edge that is not
    as designed cannot drag the joint's edges. None = every face end. (k, 4) rows add each corner's
    designed wall direction (refine.focus_array): an edge break's bracket follows it.
    occluders : None, or dict object id -> list of (k, 2) polylines, mm, sensor plane: each object's
    whole outline in the scan plane (decompose.section.scan_plane_section), what may occlude another
    workpiece's edges (``brackets._occluded``); a face seen at grazing incidence is not in ``model``
    yet blocks the rays behind it. None: the expected visible edges stand in for them.
    camera : None, or (2,) mm, the triangulation camera's image in the scan plane
    (decompose.visibility.camera_in_scan_plane): an edge's end is also tested for the camera's
    shadow. None: the emitter's line of sight only.
    """
    model = check_model(model)
    ids = tuple(model)
    wps = ids if workpieces is None else tuple(workpieces)
    for w in wps:
        if w not in model:
            raise ValueError(f"workpieces: {w!r} is not an object of the model ({', '.join(map(str, ids))})")
    if gap_mm is None:
        if len(wps) > 1:
            raise ValueError("gap_mm: required to limit the per-workpiece windows of a joint")
        gap_mm = float("nan")
    elif not gap_mm > 0:
        raise ValueError(f"gap_mm: must be > 0, got {gap_mm}")
    so = options.scene
    blur = max(so.sigma_mm, so.blur_min_cells * so.cell_mm)
    tables = build_scene_tables(model, so.cell_mm, blur, free_space=options.free_space)
    wcell = options.workpiece_cell_mm
    wblur = max(so.sigma_mm, so.blur_min_cells * wcell)
    wt = {w: build_precomputed(model[w], wcell, wblur, 4) for w in wps}
    gap = float(gap_mm)
    half = options.gap_fraction * gap if math.isfinite(gap) else so.window.x_mm
    prepared = {
        "scene_lines": PreparedModel([pl for lines in model.values() for pl in lines]),
        "scene_refine": options.refine.with_(sigma_mm=so.sigma_mm, max_iterations=options.scene_refine_iterations,
                                             gate_mm=max(options.refine.gate_mm, 3.0 * tables.scene.blur_mm)),
        "stack": np.stack([tables.objects[o] for o in ids]),
        "threshold": SCORE_MAX * math.exp(-0.5 * options.associate_sigmas ** 2),
        "threshold_int": math.ceil(SCORE_MAX * math.exp(-0.5 * options.associate_sigmas ** 2)),
        "wp_window": SearchWindow(half, half, options.workpiece_theta_deg),
        "wp_bnb": so.with_(cell_mm=wcell),
        "wp_refine": options.refine.with_(sigma_mm=so.sigma_mm, gate_mm=max(3.0 * wblur, 4.0 * so.sigma_mm)),
    }
    h = so.cell_mm
    prepared["scene_fp"] = static_params(prepared["scene_refine"], options.focus_radius_mm)
    prepared["scene_prior"] = prior_matrix((h, h, math.degrees(h / 100.0)))
    prepared["wp_fp"] = with_camera(static_params(prepared["wp_refine"], options.focus_radius_mm), camera)
    prepared["wp_fp_wide"] = with_camera(static_params(prepared["wp_refine"].with_(gate_mm=max(half, prepared[
        "wp_refine"].gate_mm)), options.focus_radius_mm), camera)
    prepared["camera"] = None if camera is None else np.asarray(camera, dtype=np.float64).reshape(2)
    prepared["no_focus"] = np.zeros((0, 2))
    outlines = model if occluders is None else occluders
    for w in wps:
        prepared[("lines", w)] = PreparedModel(model[w])
        # the other objects' outlines: what may occlude this workpiece's edges (brackets._occluded)
        prepared[("blockers", w)] = model_segments([np.asarray(pl, dtype=np.float64) for o in outlines if o != w
                                                    for pl in outlines[o]])
    if focus is not None:
        for w, pts_ in focus.items():
            if w not in model:
                raise ValueError(f"focus: {w!r} is not an object of the model")
            prepared[("focus", w)] = _visible_focus(focus_array(pts_), model[w], options.focus_radius_mm)
        prepared["scene_focus"] = np.vstack([prepared[("focus", w)] for w in focus])
    return SceneModel(model, ids, wps, gap, tables, wt, options, prepared)


def _visible_focus(focus: np.ndarray, lines, radius_mm: float) -> np.ndarray:
    """Focus points (k, 2) mm with, for each one farther than ``radius_mm`` from every vertex of the
    workpiece's expected visible edges ``lines``, the nearest such vertex added.

    A joint corner that is no vertex of what the sensor sees has no face end near it: a tee's web
    (its corner lies on the web's side, below the visible top face), a lap's lower plate (its corner
    lies mid-face, beside the upper plate's edge). The nearest visible face end is then the evidence
    of that workpiece's position at the joint: the web top's edge above the corner; for the lap, the
    end of the lower plate's visible face where the upper plate's edge stands on it (its own ends lie
    outside the field of view, so its position along that face is seen only there).
    """
    if len(lines) == 0 or len(focus) == 0:
        return focus
    verts = np.vstack([np.asarray(pl, dtype=np.float64).reshape(-1, 2) for pl in lines])
    d = np.hypot(focus[:, None, 0] - verts[None, :, 0], focus[:, None, 1] - verts[None, :, 1])  # (k, v)
    far = d.min(axis=1) > radius_mm
    if not far.any():
        return focus
    added = verts[np.argmin(d[far], axis=1)]
    if focus.shape[1] > 2:  # a face end with no designed wall of its own
        added = np.hstack([added, np.zeros((len(added), focus.shape[1] - 2))])
    return np.vstack([focus, added])


def voxel_filter(points: np.ndarray, voxel_mm: float) -> np.ndarray:
    """One point (the first) per voxel of ``voxel_mm``; (m, 2) mm, in the input order."""
    k = np.floor(points / voxel_mm).astype(np.int64)
    key = (k[:, 0] << 32) + (k[:, 1] & 0xFFFFFFFF)
    _, idx = np.unique(key, return_index=True)
    return points[np.sort(idx)]


def associate_points(scene: SceneModel, points: np.ndarray, pose: Pose2D, use_numba: bool = True) -> np.ndarray:
    """Labels (n,) int of points (n, 2) mm: the object (index into object_ids) whose table scores each
    point highest after mapping it into the model by the inverse of the scene ``pose``; -1 where no
    object scores above the association threshold (the first object wins a tie).
    ``use_numba=False`` runs the vectorised numpy reference (``associate_points_numpy``)."""
    pts = check_points(points)
    if not use_numba:
        return associate_points_numpy(scene, pts, pose)
    return _associate_arrays(scene, np.ascontiguousarray(pts[:, 0]), np.ascontiguousarray(pts[:, 1]), pose)


@njit
def _split_by_label(px, pz, bear, rng, lab, k):
    """One pass over a profile in bearing order: (x, z, bearings) of the points labelled k and
    (bearings, ranges) of the others, each (m,) contiguous and still in bearing order."""
    n = px.shape[0]
    m = 0
    for i in range(n):
        if lab[i] == k:
            m += 1
    mx, mz, mb = np.empty(m), np.empty(m), np.empty(m)
    ob, orr = np.empty(n - m), np.empty(n - m)
    a = 0
    b = 0
    for i in range(n):
        if lab[i] == k:
            mx[a], mz[a], mb[a] = px[i], pz[i], bear[i]
            a += 1
        else:
            ob[b], orr[b] = bear[i], rng[i]
            b += 1
    return mx, mz, mb, ob, orr


def _associate_arrays(scene: SceneModel, px, pz, pose: Pose2D) -> np.ndarray:
    g = scene.tables.scene.grid
    inv = pose.inverse()
    a = math.radians(inv.theta)
    fp = np.array([math.cos(a), math.sin(a), inv.x, inv.z, g.origin[0], g.origin[1], g.cell[0], g.cell[1]])
    return _associate_kernel(px, pz, fp, scene.prepared["stack"], int(scene.prepared["threshold_int"]))


@njit
def _associate_kernel(px, pz, fp, stack, threshold):
    """Per point: u = R p + t (the inverse scene pose fp[0:4] = cos, sin, tx, tz), its cell in the grid
    (origin fp[4:6], cell fp[6:8]) and the object of ``stack`` (k, nx, nz) scoring it highest, or -1
    when off the grid or below ``threshold``."""
    n = px.shape[0]
    k, nx, nz = stack.shape
    out = np.full(n, -1, dtype=np.int64)
    c, s, tx, tz, ox, oz, hx, hz = fp[0], fp[1], fp[2], fp[3], fp[4], fp[5], fp[6], fp[7]
    for i in range(n):
        ux = c * px[i] - s * pz[i] + tx
        uz = s * px[i] + c * pz[i] + tz
        ix = int(math.floor((ux - ox) / hx))
        iz = int(math.floor((uz - oz) / hz))
        if ix < 0 or ix >= nx or iz < 0 or iz >= nz:
            continue
        best = -1
        top = -1
        for o in range(k):
            v = int(stack[o, ix, iz])
            if v > top:
                top = v
                best = o
        if top >= threshold:
            out[i] = best
    return out


def associate_points_numpy(scene: SceneModel, points: np.ndarray, pose: Pose2D) -> np.ndarray:
    """Vectorised numpy reference of ``associate_points`` (same labels)."""
    pts = check_points(points)
    g = scene.tables.scene.grid
    u = pose.inverse().apply(pts)
    ix, iz = g.index(u)
    ok = (ix >= 0) & (ix < g.shape[0]) & (iz >= 0) & (iz < g.shape[1])
    vals = scene.prepared["stack"][:, np.where(ok, ix, 0), np.where(ok, iz, 0)]  # (objects, n)
    best = np.argmax(vals, axis=0)
    top = np.take_along_axis(vals, best[None], axis=0)[0]
    return np.where(ok & (top >= scene.prepared["threshold"]), best, -1)


def fit_scene(scene: SceneModel, points, initial: Pose2D = IDENTITY, window: SearchWindow | None = None,
              beam_step: float | None = None, _bearings=None) -> FitResult:
    """Register the whole expected scene: branch and bound on a voxel subsample, then refinement on all
    points (n, 2) mm with the edge brackets; beam_step : the profile's bearing step (rad)."""
    pts = check_points(points)
    if _bearings is None or beam_step is None:
        order = np.argsort(np.arctan2(pts[:, 0], pts[:, 1]), kind="stable")
        pts = pts[order]
        _bearings = np.arctan2(pts[:, 0], pts[:, 1])
        beam_step = beam_step_of(_bearings)
    o = scene.options
    sub = voxel_filter(pts, o.scene_voxel_mm) if o.scene_voxel_mm else pts
    coarse = bnb_match(scene.tables.scene, sub, window, o.scene, initial)
    if not coarse.ok:
        return coarse
    # all points, with the brackets at the ends of the scene's runs of returns (the gap's edges):
    # the lateral position of a scene of flat faces rests on them
    pr = scene.prepared
    empty = np.zeros(0)
    fine = refine_arrays(pr["scene_lines"], np.ascontiguousarray(pts[:, 0]), np.ascontiguousarray(pts[:, 1]), _bearings,
                         empty, empty, beam_step, coarse.pose, pr["scene_fp"], pr["scene_prior"],
                         pr.get("scene_focus", pr["no_focus"]), "scene")
    if not fine.ok:
        return no_fit("scene", len(pts), f"scene refinement: {fine.message}", initial, coarse.evaluations)
    if fine.inliers < o.scene_min_inlier_fraction * len(pts):
        return no_fit("scene", len(pts), f"the scene explains only {fine.inliers} of {len(pts)} points "
                                         f"(a different object, or not the expected scene)", initial,
                      coarse.evaluations)
    return FitResult(pose=fine.pose, score=coarse.score, covariance=fine.covariance, levels=coarse.levels,
                     evaluations=coarse.evaluations + fine.evaluations, method="scene", n_points=len(pts),
                     inliers=fine.inliers, rms_mm=fine.rms_mm)


def _moved(a: Pose2D, b: Pose2D, prep: PreparedModel) -> float:
    """How far (mm) pose b moves a prepared model against pose a, at most: its centre's shift plus
    the rotation's arc at its radius."""
    ca, cb = a.apply(prep.cm[None])[0], b.apply(prep.cm[None])[0]
    return float(math.hypot(cb[0] - ca[0], cb[1] - ca[1]) + abs(math.radians(b.theta - a.theta)) * prep.rv_max)


def fit_workpiece(scene: SceneModel, wid, points, others, around: Pose2D, beam_step: float | None = None,
                  others_sorted: bool = False, _arrays=None) -> FitResult:
    """Re-register one workpiece on its own points (n, 2) mm around the scene pose ``around``, in a
    window of ``gap_fraction`` of the designed gap; ``others`` (k, 2) mm are the profile's other points
    (``others_sorted``: already in bearing order); beam_step : the profile's bearing step (rad)."""
    o = scene.options
    if len(points) < o.min_points:
        return no_fit(str(wid), len(points), f"workpiece {wid!r}: {len(points)} points associated, fewer than "
                                             f"{o.min_points}", around)
    win = scene.prepared["wp_window"]
    half = win.x_mm
    table: PrecomputedTable = scene.workpiece_tables[wid]
    pr = scene.prepared
    # the other objects where the scene fit put them: a nearer hit of theirs beyond an edge occludes
    # it only if their geometry crosses the first empty ray in front of the edge
    blockers = posed_segments(pr[("blockers", wid)], around)
    max_it = pr["wp_refine"].max_iterations
    settle_mm = pr["wp_refine"].gate_sigmas * pr["wp_refine"].sigma_mm

    def refine_from(start: Pose2D, prior=None, focused: bool = True, wide: bool = False) -> FitResult:
        # a refinement that ran out of iterations has not converged (its steps are capped at the
        # gate, 4 sigma once it has shrunk: a start 1 mm off takes a dozen): go on from where it
        # stopped. One that comes back to within its final gate of where it went on from has
        # settled (its brackets' discrete states can alternate, a few hundredths of a mm apart);
        # one still moving after that is no fit (its covariance is at no optimum)
        fit = refine_once(start, prior, focused, wide)
        for _ in range(o.refine_continuations):
            if not (fit.ok and fit.evaluations >= max_it):
                return fit
            nxt = refine_once(fit.pose, prior, focused, wide)
            if nxt.ok and _moved(fit.pose, nxt.pose, pr[("lines", wid)]) <= settle_mm:
                return nxt
            fit = nxt
        if fit.ok and fit.evaluations >= max_it:
            return no_fit(str(wid), len(points), f"workpiece {wid!r}: {NOT_CONVERGED} in "
                                                 f"{(o.refine_continuations + 1) * max_it} iterations", around)
        return fit

    def refine_once(start: Pose2D, prior=None, focused: bool = True, wide: bool = False) -> FitResult:
        focus = pr.get(("focus", wid)) if focused else None
        if _arrays is None:
            bl = [np.vstack([s[:2], s[2:]]) for s in blockers]
            ro = pr["wp_refine"].with_(gate_mm=half) if wide else pr["wp_refine"]
            return refine(pr[("lines", wid)], points, start, ro, others=others, method=str(wid),
                          beam_step=beam_step, others_sorted=others_sorted, focus=focus,
                          focus_radius_mm=o.focus_radius_mm, blockers=bl, prior_sigma=prior, camera=pr["camera"])
        px, pz, bp, obo, oro = _arrays
        return refine_arrays(pr[("lines", wid)], px, pz, bp, obo, oro, beam_step, start,
                             pr["wp_fp_wide" if wide else "wp_fp"],
                             _ZERO33 if prior is None else prior_matrix(prior),
                             pr["no_focus"] if focus is None else focus, str(wid), blockers=blockers)

    def held_by_scene(fit: FitResult) -> FitResult:
        # a workpiece whose own points leave a direction open near the joint: first its far edges
        # (a tee's flange is placed across the joint by its end face's edges, away from the joint);
        # failing that (a flat face, a rounded or chamfered edge without a return boundary) the open
        # direction stays where the scene fit put it, with the prior's sigma in its covariance, so
        # the joint says how little it knows there
        if fit.ok or fit.message != DEGENERATE or o.degenerate_prior is None:
            return fit
        if pr.get(("focus", wid)) is not None:
            unfocused = refine_from(around, focused=False)
            if unfocused.ok:
                return unfocused
        return refine_from(around, o.degenerate_prior)

    def in_window(fit: FitResult) -> bool:
        # the correction fit o around^-1, applied to the table's pivot c: how far c moved
        dth = math.radians(fit.pose.theta - around.theta)
        cd, sd = math.cos(dth), math.sin(dth)
        tx, tz = fit.pose.x - (cd * around.x - sd * around.z), fit.pose.z - (sd * around.x + cd * around.z)
        c = table.pivot
        mx = cd * c[0] - sd * c[1] + tx - c[0]
        mz = sd * c[0] + cd * c[1] + tz - c[1]
        lim = half + 2.0 * table.cell_mm
        return abs(mx) <= lim and abs(mz) <= lim and abs(fit.pose.theta - around.theta) <= o.workpiece_theta_deg + 1.0

    score, levels, evals = float("nan"), 0, 0
    fine = None
    if o.workpiece_search == "refine-first":
        # fast path: refine from the scene pose; the window's branch and bound only when that fails
        fine = held_by_scene(refine_from(around))
        if fine.ok and len(points) - fine.inliers > min(o.refit_outliers, o.refit_outlier_share * len(points)):
            # started too far off, the refinement settles on the faces its gate reaches and never
            # sees the others (a twisted workpiece's bevel face, when the scene fit is a compromise
            # of both): again with the window's half-width for a gate, the fit explaining more kept
            wide = held_by_scene(refine_from(around, wide=True))
            if wide.ok and in_window(wide) and wide.inliers > fine.inliers:
                fine = wide
        if not (fine.ok and in_window(fine)):
            fine = None
    if fine is None:
        sub = voxel_filter(points, o.workpiece_voxel_mm) if o.workpiece_voxel_mm else points
        coarse = bnb_match(table, sub, win, pr["wp_bnb"], around)
        if not coarse.ok:
            return no_fit(str(wid), len(points), f"workpiece {wid!r}: {coarse.message}", around, coarse.evaluations)
        score, levels, evals = coarse.score, coarse.levels, coarse.evaluations
        fine = held_by_scene(refine_from(coarse.pose))
        if not fine.ok:
            return no_fit(str(wid), len(points), f"workpiece {wid!r}: {fine.message}", around, evals)
        # the refined pose must stay in the (slightly grown) window around the scene pose
        if not in_window(fine):
            return no_fit(str(wid), len(points), f"workpiece {wid!r}: the fit left its window of +-{half:.3g} mm",
                          around, evals)
    return FitResult(pose=fine.pose, score=score, covariance=fine.covariance, levels=levels,
                     evaluations=evals + fine.evaluations, method=str(wid), n_points=len(points),
                     inliers=fine.inliers, rms_mm=fine.rms_mm)


def model_profile(scene: SceneModel, points, initial: Pose2D = IDENTITY, window: SearchWindow | None = None) -> ProfileModel:
    """The whole modelling step of one profile: scene fit, association, per-workpiece fits.

    points : (n, 2) float, mm, sensor plane. initial : believed pose of the scene (identity = the
    design as decomposed). Returns a ProfileModel; an empty or degenerate profile, a scan that does
    not show the expected scene, or a workpiece without enough points gives status 'no fit'.
    """
    raw = np.asarray(points, dtype=np.float64)
    if raw.ndim != 2 or raw.shape[1] != 2:
        raise ValueError(f"points: expected an (n, 2) array of (x, z) mm, got shape {raw.shape}")
    if np.isfinite(raw).all():  # the usual case, without a per-row pass
        finite = None
        pts = raw
    else:
        finite = np.all(np.isfinite(raw), axis=1)
        pts = raw[finite]
    o = scene.options
    labels = np.full(len(raw), -1, dtype=np.int64)
    if len(pts) < o.min_points:
        nf = no_fit("scene", len(pts), f"empty or degenerate profile ({len(pts)} finite points)", initial)
        return ProfileModel(nf, labels, scene.object_ids, {}, "no fit", nf.message)
    # bearing order once: every subset below stays sorted
    bear = np.arctan2(pts[:, 0], pts[:, 1])
    order = np.argsort(bear, kind="stable")
    if not np.all(order[1:] > order[:-1]):
        pts, bear = pts[order], bear[order]
    else:
        order = None
    step = beam_step_of(bear, presorted=True)
    rng = np.hypot(pts[:, 0], pts[:, 1])
    px_all, pz_all = np.ascontiguousarray(pts[:, 0]), np.ascontiguousarray(pts[:, 1])
    sfit = fit_scene(scene, pts, initial, window, beam_step=step, _bearings=bear)
    if not sfit.ok:
        return ProfileModel(sfit, labels, scene.object_ids, {}, "no fit", sfit.message)
    lab = _associate_arrays(scene, px_all, pz_all, sfit.pose)
    fits = {}
    bad = []
    for wid in scene.workpieces:
        arrays = _split_by_label(px_all, pz_all, bear, rng, lab, scene.object_ids.index(wid))
        f = fit_workpiece(scene, wid, np.column_stack(arrays[:2]), None, sfit.pose, beam_step=step, _arrays=arrays)
        fits[wid] = f
        if not f.ok:
            bad.append(f.message)
    # labels in the caller's order (-1 for non-finite rows)
    sub = np.empty(len(pts), dtype=np.int64)
    if order is None:
        sub[:] = lab
    else:
        sub[order] = lab
    if finite is None:
        labels[:] = sub
    else:
        labels[np.flatnonzero(finite)] = sub
    return ProfileModel(sfit, labels, scene.object_ids, fits, "no fit" if bad else "ok", "; ".join(bad))


@dataclass(frozen=True)
class SeedSceneModel:
    """The seed's scene -> association -> per-component flow with GRCSM (or MRCSM) tables.

    scene_pyramid : GRCSM tables of the combined model; component_pyramids : id -> tables for the
    per-component window (``gap_fraction`` of the designed gap, the same tolerances and s);
    tables : likelihood tables (cell q, blur sigma) for the association; opts / component_opts.
    """

    model: dict
    object_ids: tuple
    workpieces: tuple
    gap_mm: float
    scene_pyramid: object
    component_pyramids: dict
    tables: SceneTables
    opts: object
    component_opts: object
    associate_sigmas: float = 3.0

    @property
    def nbytes(self) -> int:
        return (self.scene_pyramid.nbytes + sum(p.nbytes for p in self.component_pyramids.values())
                + self.tables.nbytes)


def prepare_scene_grcsm(model, workpieces, gap_mm: float, opts, gap_fraction: float = 0.4,
                        component_theta_deg: float = 1.0, associate_sigmas: float = 3.0) -> SeedSceneModel:
    """Tables of the seed-faithful flow (seed 3.5.4.2 last paragraph, 4.3.4) for GrcsmOptions ``opts``
    (use ``options.mrcsm(opts)`` for MRCSM). model, workpieces, gap_mm as in ``prepare_scene``."""
    from .grcsm import build_grcsm_tables

    model = check_model(model)
    ids = tuple(model)
    wps = tuple(workpieces)
    for w in wps:
        if w not in model:
            raise ValueError(f"workpieces: {w!r} is not an object of the model")
    if not gap_mm > 0:
        raise ValueError(f"gap_mm: must be > 0, got {gap_mm}")
    all_lines = [pl for lines in model.values() for pl in lines]
    pyr = build_grcsm_tables(all_lines, opts)
    half = gap_fraction * gap_mm
    copts = opts.with_(window=SearchWindow(half, half, component_theta_deg))
    comp = {w: build_grcsm_tables(model[w], copts) for w in wps}
    q = float(pyr.grid.cell.min())
    tables = build_scene_tables(model, q, max(opts.sigma_mm, q / 2.0))
    return SeedSceneModel(model, ids, wps, float(gap_mm), pyr, comp, tables, opts, copts, associate_sigmas)


def model_profile_grcsm(scene: SeedSceneModel, points, initial: Pose2D = IDENTITY) -> ProfileModel:
    """The seed-faithful modelling step of one profile: GRCSM of the combined scene, association by
    the tables at that pose, GRCSM of each component on its points around the scene pose in the
    gap-limited window. No refinement and no covariance (the seed gives none)."""
    from .grcsm import grcsm_match

    raw = np.asarray(points, dtype=np.float64)
    if raw.ndim != 2 or raw.shape[1] != 2:
        raise ValueError(f"points: expected an (n, 2) array of (x, z) mm, got shape {raw.shape}")
    finite = np.all(np.isfinite(raw), axis=1)
    pts = raw[finite]
    labels = np.full(len(raw), -1, dtype=np.int64)
    if len(pts) < 10:
        nf = no_fit("grcsm", len(pts), f"empty or degenerate profile ({len(pts)} finite points)", initial)
        return ProfileModel(nf, labels, scene.object_ids, {}, "no fit", nf.message)
    sfit = grcsm_match(scene.scene_pyramid, pts, scene.opts, initial)
    if not sfit.ok:
        return ProfileModel(sfit, labels, scene.object_ids, {}, "no fit", sfit.message)
    g = scene.tables.scene.grid
    u = sfit.pose.inverse().apply(pts)
    ix, iz = g.index(u)
    ok = (ix >= 0) & (ix < g.shape[0]) & (iz >= 0) & (iz < g.shape[1])
    vals = np.stack([scene.tables.objects[o][np.where(ok, ix, 0), np.where(ok, iz, 0)] for o in scene.object_ids])
    best = np.argmax(vals, axis=0)
    top = np.take_along_axis(vals, best[None], axis=0)[0]
    lab = np.where(ok & (top >= SCORE_MAX * math.exp(-0.5 * scene.associate_sigmas ** 2)), best, -1)
    fits, bad = {}, []
    for wid in scene.workpieces:
        mine = lab == scene.object_ids.index(wid)
        if mine.sum() < 10:
            f = no_fit(str(wid), int(mine.sum()), f"workpiece {wid!r}: {int(mine.sum())} points associated", sfit.pose)
        else:
            f = grcsm_match(scene.component_pyramids[wid], pts[mine], scene.component_opts, sfit.pose)
        fits[wid] = f
        if not f.ok:
            bad.append(f.message)
    labels[np.flatnonzero(finite)] = lab
    return ProfileModel(sfit, labels, scene.object_ids, fits, "no fit" if bad else "ok", "; ".join(bad))
