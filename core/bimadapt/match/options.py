"""Options of the matchers: frozen dataclasses with documented defaults, and the dissertation's
settings per experiment as named presets (seed sections 3.6.1.1, 3.6.2.1, 3.6.2.3, 4.4).

Tolerances and windows are half-widths (mm, deg). The seed's eq 3.4 ratio r = w / t is the same for
half- or full widths; its example (windows 0..100 mm, test points 16.7, 50, 83.3) places the
immediate window of the coarsest level across the full window 2 w.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

from .types import SearchWindow

# The dissertation's search windows (half-widths around the believed pose).
WINDOW_HOKUYO = SearchWindow(121.5, 121.5, 45.0)
"""Seed 3.6.2: +-121.5 mm and +-45 deg, the joint experiments with the Hokuyo."""
WINDOW_GOCATOR = SearchWindow(102.4, 102.4, 45.0)
"""Seed 4.4: +-102.4 mm and +-45 deg, the specimens with the Gocator."""
WINDOW_ARBITRARY_OBJECT = SearchWindow(364.5, 364.5, 45.0)
"""Seed 3.6.1.1: +-364.5 mm and +-45 deg, the arbitrary object."""


@dataclass(frozen=True)
class GrcsmOptions:
    """Seed-faithful GRCSM (seed 3.5.4.2).

    tests_per_level : s, test points per DOF and level (eq 3.5).
    tol_x_mm, tol_z_mm, tol_theta_deg : t, loosest allowable fit tolerance per DOF (eq 3.4).
    window : w, search half-widths around the believed pose.
    sigma_mm : radial Gaussian blur of the rasterised model (the sensor's sigma).
    max_levels : None = L of eq 3.5; 2 = MRCSM (the same search restricted to two levels, each
        level's cell then the one of eq 3.7 with c = s^2).
    max_entries : safety cap on scored poses; the search returns 'no fit' beyond it.
    """

    tests_per_level: int = 3
    tol_x_mm: float = 0.5
    tol_z_mm: float = 0.5
    tol_theta_deg: float = 0.3
    window: SearchWindow = WINDOW_HOKUYO
    sigma_mm: float = 3.0
    max_levels: int | None = None
    max_entries: int = 5_000_000

    def with_(self, **kw) -> "GrcsmOptions":
        return replace(self, **kw)


@dataclass(frozen=True)
class BnbOptions:
    """Admissible branch and bound over precomputation grids (the default matcher).

    cell_mm : table cell and translation step (mm).
    blur_min_cells : the table's Gaussian sigma is max(sensor sigma, blur_min_cells * cell_mm), so
        that a point within a cell of the model scores.
    angle_step_deg : None = from the scan's extent, the step that moves the farthest point from the
        pivot by at most one cell (Cartographer); else a fixed step.
    max_nodes : safety cap on evaluated nodes; 'no fit' beyond it.
    min_score_fraction : a best score below this fraction of the points gives 'no fit'.
    """

    cell_mm: float = 1.0
    blur_min_cells: float = 1.0
    window: SearchWindow = WINDOW_GOCATOR
    sigma_mm: float = 0.02
    angle_step_deg: float | None = None
    max_nodes: int = 20_000_000
    min_score_fraction: float = 0.2

    def with_(self, **kw) -> "BnbOptions":
        return replace(self, **kw)


@dataclass(frozen=True)
class RefineOptions:
    """Sub-cell Gauss-Newton / Levenberg-Marquardt on point-to-model distances.

    gate_mm : initial inlier gate (a point farther from the model is ignored); shrinks by
        ``gate_shrink`` per iteration down to ``gate_sigmas`` * sigma (never below 3 x the RMS of
        the points within it); an iteration whose step is below ``gate_jump`` of the gate (the fit
        has settled at that gate) drops it to that floor at once (0: halve it every time).
    max_iterations, step_tol : stop when the update is below step_tol (mm and deg alike).
    lambda0 : initial LM damping relative to the Hessian's diagonal.
    silhouettes : add the edge brackets (the object's boundary vertices lie between its last return and
        the next ray, variance (range x bearing step)^2 / 12; see ``refine``).
    hole_steps : a next foreign hit more than this many beam steps beyond the last return (1.5 when
        the face end is also the object's outer vertex) means the rays between returned nothing;
        only the return boundary is then bracketed.
    max_incidence_deg : points paired with model edges that the beam meets more obliquely than this
        are left out (the profiler returns nothing there; ProfilerSpec.max_incidence_deg); None = off.
    occlusion_mm : a bracket whose next point lies this much (or the gate) in front of the
        silhouette vertex is an occlusion by another object and is left out.
    sigma_mm : sensor sigma, the floor of the residual scale used in the covariance.
    min_inliers : fewer inliers gives 'no fit'.
    edge_behind_sigmas : a run's last return that lies more than this many sigmas behind its face
        may be a return of a surface beyond the edge that the model lacks (a wall below it that the
        as-built turns into view) passing for the face within the gate: its bracket then reaches
        inside the last return by the bearing span such a return can take, gate_sigmas * sigma *
        sin(incidence) across the beam (one-sided, 16 % of plain face ends at 1 sigma; negligible
        for a 0.02 mm triangulation profiler, about a beam step for a 3 mm scanner off its axis).
    field_of_view : None, or (near_mm, far_mm, a_mm, b, radial): the profiler's field of view in its
        scan plane, |x| <= a + b z for a depth z (radial 0; a trapezoid) or range r (radial 1; a
        fan, a = 0, b = tan(half angle)) within near..far (``methods.field_of_view``). A run of
        returns that stops with no return beyond it, where the rays beyond still lay inside the
        field of view, ends where those rays returned nothing: its return boundary is bracketed (a
        tee's flange seen to its far edge, with nothing behind it). None: every end with nothing
        beyond it is taken for the profile's end, which says nothing of the object.
    camera_margin_mm : with a camera image (associate.prepare_scene's ``camera``), an end is the
        object's own edge only if the camera's sight line to the first empty ray past it clears the
        other objects by this much (brackets._occluded): the plane cannot see where an occluder
        stands off it, along the camera's line of sight.
    """

    gate_mm: float = 2.0
    gate_shrink: float = 0.5
    gate_sigmas: float = 4.0
    gate_jump: float = 0.05
    max_iterations: int = 12
    step_tol: float = 1e-5
    lambda0: float = 1e-6
    silhouettes: bool = True
    hole_steps: float = 3.0
    occlusion_mm: float = 2.0
    max_incidence_deg: float | None = 80.0
    sigma_mm: float = 0.02
    min_inliers: int = 5
    edge_behind_sigmas: float = 1.0
    field_of_view: tuple | None = None
    camera_margin_mm: float = 3.0

    def with_(self, **kw) -> "RefineOptions":
        return replace(self, **kw)


@dataclass(frozen=True)
class CicpOptions:
    """CICP (seed 3.5.4.1).

    clustering : 'hierarchical' (agglomerative, single linkage, ``n_clusters`` clusters; what the
        seed's experiments used) or 'range' (range-differential thresholding at ``range_sigmas`` *
        sigma in bearing order; on a Gocator's 0.02 mm sigma this splits every tilted face).
    min_cluster_fraction : clusters with fewer than this fraction of the points are dropped (5 %).
    model_spacing_mm : spacing of the point-sampled model, at most 2 x the tolerance (1 mm for +-0.5).
    max_iterations, converge_mm : ICP stopping. max_combinations : cap on the k-combinations tried.
    """

    clustering: str = "hierarchical"
    sigma_mm: float = 3.0
    range_sigmas: float = 3.0
    n_clusters: int = 5
    min_cluster_fraction: float = 0.05
    model_spacing_mm: float = 1.0
    max_iterations: int = 50
    converge_mm: float = 1e-4
    max_combinations: int = 200

    def with_(self, **kw) -> "CicpOptions":
        return replace(self, **kw)


@dataclass(frozen=True)
class IcpOptions:
    """Open3D point-to-point ICP from the believed pose (baseline).

    max_correspondence_mm : Open3D's max correspondence distance; model_spacing_mm : model sampling.
    """

    max_correspondence_mm: float = 10.0
    model_spacing_mm: float = 1.0
    max_iterations: int = 50

    def with_(self, **kw) -> "IcpOptions":
        return replace(self, **kw)


@dataclass(frozen=True)
class AssociationOptions:
    """Scene -> association -> per-workpiece fitting (seed 4.3.4, 3.5.4.2 last paragraph).

    scene : the scene matcher; refine : the sub-cell refinement of every fit.
    scene_voxel_mm : the scene search scores one point per voxel of this size (None = all points);
        refinement always uses all points.
    associate_sigmas : a point is explained by an object when its table value is at least
        exp(-k^2 / 2) with k = associate_sigmas (the table's own sigma); otherwise unexpected.
    gap_fraction : the per-workpiece window is this fraction of the designed gap (x, z), and
        ``workpiece_theta_deg`` in rotation.
    workpiece_cell_mm : cell of the per-workpiece tables; workpiece_voxel_mm : the per-workpiece
        search scores one point per voxel of this size (None = all); the refinement uses all.
    min_points : a workpiece with fewer associated points gets 'no fit'.
    scene_min_inlier_fraction : a scene fit explaining fewer of the points is 'no fit'.
    workpiece_search : 'bnb' (branch and bound in the window, then refinement) or 'refine-first'
        (refinement from the scene pose, the window's branch and bound only when that fails or
        leaves the window).
    scene_refine_iterations : the scene's refinement only has to bring the association within the
        workpiece windows: a few iterations do.
    focus_radius_mm : with ``prepare_scene(focus=...)``, edge brackets act on face ends this close to
        the joint's corners only.
    free_space : penalty (fraction of a perfect point) of a point where the expected scene says the
        beam passes without a return (in front of its faces, inside a gap); 0 = none. The scene's
        lateral position rests on its gaps, which only this negative evidence sees.
    """

    scene: BnbOptions = field(default_factory=BnbOptions)
    refine: RefineOptions = field(default_factory=RefineOptions)
    scene_voxel_mm: float | None = 2.0
    associate_sigmas: float = 3.0
    gap_fraction: float = 0.4
    workpiece_theta_deg: float = 1.0
    workpiece_cell_mm: float = 0.25
    workpiece_voxel_mm: float | None = 2.0
    min_points: int = 10
    scene_min_inlier_fraction: float = 0.3
    free_space: float = 0.5
    focus_radius_mm: float = 10.0
    scene_refine_iterations: int = 4
    workpiece_search: str = "refine-first"
    refit_outlier_share: float = 0.05
    refit_outliers: int = 5
    """With 'refine-first': a refined fit that leaves more than this share of the workpiece's points,
    or more than ``refit_outliers`` of them, outside its gate is refined again from the scene pose
    with the window's half-width for its first gate, and the fit explaining more points is kept (a
    count as well as a share: a long face's points outnumber a bevel face's left out 20 to 1)."""
    refine_continuations: int = 3
    """A workpiece refinement that runs out of iterations (``refine.max_iterations``) goes on from
    where it stopped up to this many times; one still moving then is 'no fit'."""
    degenerate_prior: tuple | None = None
    """None: a workpiece fit whose points leave a direction undetermined is a 'no fit'. Else (mm, mm,
    deg): first its far edges place it (focus off), failing that a prior of these 1-sigma at the
    scene pose holds the open direction, its sigma in the covariance. For joints whose design leaves
    a workpiece's near-joint edge unseen: a tee's flange, a lap's lower plate (pipeline sets it)."""
    scene_track: SearchWindow | None = field(default_factory=lambda: SearchWindow(6.0, 6.0, 3.0))
    """Along a scan (pipeline.perceive): the scene search of a profile scores only the poses of the
    whole search within this window of the previous profile's scene pose (neighbouring profiles see
    nearly the same scene; bnb.SubWindow), and all of ``scene.window`` when that fails or its
    optimum lies at the window's border. None: the whole window for every profile."""
    scene_track_near: SearchWindow | None = field(default_factory=lambda: SearchWindow(3.0, 3.0, 2.0))
    """With ``scene_track``: the window searched first around the previous profile's scene pose (its
    optimum kept when it lies inside, away from its border: the small window's then), a tenth of
    its poses; None: the small window only."""

    def with_(self, **kw) -> "AssociationOptions":
        return replace(self, **kw)


# The dissertation's settings per experiment.
GRCSM_ARBITRARY_OBJECT = GrcsmOptions(tests_per_level=4, tol_x_mm=0.5, tol_z_mm=0.5, tol_theta_deg=0.1,
                                      window=WINDOW_ARBITRARY_OBJECT, sigma_mm=3.0)
"""Seed 3.6.1.1: s = 4, tolerances +-0.5 mm and +-0.1 deg, windows +-364.5 mm and +-45 deg, sigma 3 mm."""
GRCSM_VIRTUAL_JOINT = GrcsmOptions(tests_per_level=3, tol_x_mm=0.5, tol_z_mm=0.5, tol_theta_deg=0.3,
                                   window=WINDOW_HOKUYO, sigma_mm=3.0)
"""Seed 3.6.2.1: s = 3, tolerances +-0.5 mm and +-0.3 deg, windows +-121.5 mm and +-45 deg."""
GRCSM_PHYSICAL_JOINT = GRCSM_VIRTUAL_JOINT.with_(window=SearchWindow(120.0, 120.0, 45.0))
"""Seed 3.6.2.3: as the virtual joint with windows +-120 mm."""
GRCSM_CHAPTER4 = GrcsmOptions(tests_per_level=3, tol_x_mm=0.5, tol_z_mm=0.5, tol_theta_deg=0.3,
                              window=WINDOW_GOCATOR, sigma_mm=0.02)
"""Seed 4.4: windows +-102.4 mm and +-45 deg (the text gives no tolerances for chapter 4; those of the
joint experiments are used), Gocator sigma 0.02 mm."""


def mrcsm(opts: GrcsmOptions) -> GrcsmOptions:
    """MRCSM: the same search restricted to two levels (seed 3.6.1.1)."""
    return opts.with_(max_levels=2)


BNB_CHAPTER4 = BnbOptions()
"""Default matcher for the Gocator specimens: 1 mm cells, windows +-102.4 mm and +-45 deg."""
BNB_HOKUYO = BnbOptions(cell_mm=2.0, sigma_mm=3.0, window=WINDOW_HOKUYO)
"""Default matcher for the Hokuyo joint experiments (sigma 3 mm)."""
BNB_ARBITRARY_OBJECT = BnbOptions(cell_mm=2.0, sigma_mm=3.0, window=WINDOW_ARBITRARY_OBJECT)
"""Default matcher for the arbitrary object's windows."""

PRESETS = {
    "grcsm-arbitrary-object": GRCSM_ARBITRARY_OBJECT,
    "grcsm-virtual-joint": GRCSM_VIRTUAL_JOINT,
    "grcsm-physical-joint": GRCSM_PHYSICAL_JOINT,
    "grcsm-chapter4": GRCSM_CHAPTER4,
    "bnb-chapter4": BNB_CHAPTER4,
    "bnb-hokuyo": BNB_HOKUYO,
    "bnb-arbitrary-object": BNB_ARBITRARY_OBJECT,
}
