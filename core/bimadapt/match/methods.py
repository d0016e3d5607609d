"""The modelling methods behind one interface, and the matcher's options for a sensor and a joint.

``perceive`` (bimadapt.pipeline) picks a method by name (METHODS) and asks :class:`Matcher` to
prepare an expected view once and fit each profile's points against it; :func:`association_options`
gives the default matcher's options for the profiler that took the scan (its sigma, its window from
the dissertation's experiments, match.options) and for the joint's kind.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from ..model.scene import Joint

METHODS = ("default", "seed-grcsm", "mrcsm", "cicp", "icp")
"""default: branch and bound + refinement; the others the dissertation's baselines (Matcher)."""

UNSEEN_EDGE_PRIOR = (2.0, 2.0, 1.0)
"""(mm, mm, deg): the prior that holds a tee's flange or a lap's lower plate where its own points
leave it open (AssociationOptions.degenerate_prior)."""


def field_of_view(spec) -> tuple:
    """RefineOptions.field_of_view of a ProfilerSpec: (near_mm, far_mm, a_mm, b, radial), |x| <= a + b z
    within near..far of the depth (a triangulation profiler's trapezoid) or of the range (a fan)."""
    import math

    if spec.kind == "triangulation" and spec.near_width_mm is not None and spec.far_width_mm is not None:
        b = 0.5 * (spec.far_width_mm - spec.near_width_mm) / (spec.far_mm - spec.near_mm)
        return (float(spec.near_mm), float(spec.far_mm), 0.5 * spec.near_width_mm - b * spec.near_mm, b, 0.0)
    return (float(spec.near_mm), float(spec.far_mm), 0.0, math.tan(math.radians(spec.half_angle_deg)), 1.0)


def association_options(options, spec, joint: Joint | None = None):
    """The default matcher's AssociationOptions: ``options.association`` (a PerceptionOptions) when
    set, else the defaults with the sensor's sigma and grazing limit, the window of the sensor's
    experiments (seed 3.6.2 for a scanning profiler, 4.4 for a triangulation one) and, on a tee or a
    lap, the prior for the workpiece whose near-joint edge is unseen."""
    from .options import WINDOW_HOKUYO, AssociationOptions

    if options.association is not None:
        return options.association
    base = AssociationOptions()
    window = WINDOW_HOKUYO if spec.kind == "scanning" else base.scene.window
    # a tee's flange and a lap's lower plate show no edge near the joint by design: their far edges,
    # or the scene, place them along their face (the lap's p1 then comes from the seam)
    prior = UNSEEN_EDGE_PRIOR if joint is not None and joint.kind in ("tee", "lap") else None
    return base.with_(scene=base.scene.with_(sigma_mm=spec.sigma_range_mm, window=window),
                      refine=base.refine.with_(sigma_mm=spec.sigma_range_mm, max_incidence_deg=spec.max_incidence_deg,
                                               field_of_view=field_of_view(spec)),
                      degenerate_prior=prior)


class Matcher:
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
        from . import options as O

        base = O.GRCSM_CHAPTER4 if self.spec.kind == "triangulation" else O.GRCSM_VIRTUAL_JOINT
        base = base.with_(sigma_mm=max(self.spec.sigma_range_mm, 0.0))
        return O.mrcsm(base) if self.method == "mrcsm" else base

    def prepare(self, model, focus, occluders=None, camera=None):
        """The method's prepared view of ``model``; focus, occluders, camera as in
        associate.prepare_scene (the default method's; the baselines ignore them)."""
        from .associate import prepare_scene, prepare_scene_grcsm

        self.model = model
        if self.method == "default":
            return prepare_scene(model, workpieces=self.ids, gap_mm=self.joint.gap_width_mm, options=self.assoc,
                                 focus=focus, occluders=occluders, camera=camera)
        if self.method in ("seed-grcsm", "mrcsm"):
            return prepare_scene_grcsm(model, self.ids, self.joint.gap_width_mm, self._grcsm_options())
        return model

    def fit(self, prepared, points, initial=None, window=None) -> dict:
        """{workpiece id: FitResult}. initial / window : the default method's scene search window
        around a believed scene pose (None: the design, the whole window); ``scene_fit`` keeps the
        default method's last scene FitResult."""
        from .associate import model_profile, model_profile_grcsm
        from .types import no_fit

        if self.method == "default":
            from .types import IDENTITY

            r = model_profile(prepared, points, IDENTITY if initial is None else initial, window)
            self.scene_fit = r.scene
            return r.workpieces if r.ok else {w: no_fit(self.method, len(points), r.message) for w in self.ids}
        if self.method in ("seed-grcsm", "mrcsm"):
            r = model_profile_grcsm(prepared, points)
            return r.workpieces if r.ok else {w: no_fit(self.method, len(points), r.message) for w in self.ids}
        if self.method == "cicp":  # the baselines' imports (scipy.cluster; open3d) only where asked for
            from .cicp import cicp_match
            from .options import CicpOptions

            _, comps = cicp_match(prepared, points, components=self.ids,
                                  opts=CicpOptions(sigma_mm=max(self.spec.sigma_range_mm, 0.01)))
            return comps
        from .icp import icp_match
        from .options import IcpOptions

        lines = [pl for ls in prepared.values() for pl in ls]
        combined = icp_match(lines, points, IcpOptions())
        if not combined.ok:
            return {w: combined for w in self.ids}
        near = IcpOptions(max_correspondence_mm=0.4 * self.joint.gap_width_mm)
        return {w: icp_match(prepared[w], points, near, combined.pose) for w in self.ids}
