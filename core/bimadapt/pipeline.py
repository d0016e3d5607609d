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
from dataclasses import dataclass, field

import numpy as np

from .errors import ScanFileError
from .frames import invert
from .joint.perceive import PerceivedJoint, PerceptionChecks, designed_corners_in_scan_plane, perceived_joint, station_of
from .model.scene import Joint, Scene


@dataclass(frozen=True)
class PerceptionOptions:
    """How the modelling stage runs.

    association : the matcher's options (None: the defaults, with the sensor's sigma).
    checks : thresholds of the perceived joint's flags.
    reuse_mm / reuse_deg : profiles whose sensor pose relative to the joint frame at their station
    agrees this closely share one expected view (on a uniform joint).
    """

    association: object = None
    checks: PerceptionChecks = field(default_factory=PerceptionChecks)
    reuse_mm: float = 1e-3
    reuse_deg: float = 1e-3


def sensor_of(scan, spec=None):
    """The ProfilerSpec of a scan: ``spec`` if given, else the preset named in its metadata."""
    if spec is not None:
        return spec
    from .sense.profiler import preset

    name = (scan.meta.get("sensor") or {}).get("name")
    try:
        return preset(name)
    except ValueError:
        raise ScanFileError(f"{scan.source or 'scan'}: meta.sensor.name '{name}' is not a known profiler preset; "
                            "name the sensor") from None


class ExpectedViews:
    """The expected visible edges per profile pose, cached by the pose relative to the joint."""

    def __init__(self, scene: Scene, joint: Joint, spec, options: PerceptionOptions):
        from .decompose.raycast import RayCaster
        from .decompose.section import JointDecomposition
        from .decompose.visibility import default_line_of_sight

        self.scene, self.joint, self.spec, self.options = scene, joint, spec, options
        self.caster = RayCaster(scene.objects)
        self.los = default_line_of_sight(spec)
        self.uniform = JointDecomposition(scene, joint).uniform
        self._cache: list[tuple[np.ndarray, dict]] = []

    def model_at(self, T_world_sensor) -> dict:
        """dict object id -> list of (k, 2) visible polylines, sensor (x, z) mm, at the pose."""
        from .decompose.visibility import visible_surfaces

        s = station_of(self.joint, T_world_sensor)
        rel = invert(self.joint.frame_at(s)) @ T_world_sensor
        if self.uniform:
            for key, model in self._cache:
                d_t = np.abs(key[:3, 3] - rel[:3, 3]).max()
                d_r = np.degrees(np.abs(key[:3, :3] - rel[:3, :3]).max())
                if d_t <= self.options.reuse_mm and d_r <= self.options.reuse_deg:
                    return model
        from .decompose.visibility import VisibilityOptions

        # what the profiler returns: the seen surfaces less those met beyond its grazing limit
        vis = visible_surfaces(None, T_world_sensor, self.spec, self.los, caster=self.caster,
                               options=VisibilityOptions(max_incidence_deg=self.spec.max_incidence_deg))
        model = {k: v for k, v in vis.polylines.items() if v}
        if self.uniform:
            self._cache.append((rel, model))
        return model


def _association_options(options: PerceptionOptions, spec):
    from .match.options import AssociationOptions

    if options.association is not None:
        return options.association
    base = AssociationOptions()
    return base.with_(scene=base.scene.with_(sigma_mm=spec.sigma_range_mm),
                      refine=base.refine.with_(sigma_mm=spec.sigma_range_mm, max_incidence_deg=spec.max_incidence_deg))


def perceive(scene: Scene, joint: Joint, scan, spec=None, options: PerceptionOptions = PerceptionOptions(),
             progress=None) -> PerceivedJoint:
    """Model every profile of ``scan`` against the designed ``joint`` (default matcher).

    scan : a Scan whose poses are in the robot's frame. spec : its profiler (default: from the
    scan's metadata). progress : optional callable(i, P). Returns the PerceivedJoint.
    """
    from .match.associate import model_profile, prepare_scene

    spec = sensor_of(scan, spec)
    views = ExpectedViews(scene, joint, spec, options)
    assoc = _association_options(options, spec)
    prepared: dict[int, object] = {}
    P = scan.n_profiles
    fits = np.zeros((P, 2, 3))
    covs = np.full((P, 2, 3, 3), np.nan)
    ok = np.zeros((P, 2), dtype=bool)
    rms = np.full((P, 2), np.nan)
    inl = np.zeros((P, 2), dtype=np.int64)
    npt = np.zeros((P, 2), dtype=np.int64)
    secs = np.zeros(P)
    ids = (joint.workpiece_a, joint.workpiece_b)
    for i in range(P):
        T = scan.poses[i]
        model = views.model_at(T)
        t0 = time.perf_counter()
        if not all(w in model for w in ids):
            secs[i] = time.perf_counter() - t0
            continue
        key = id(model)
        if key not in prepared:
            # the fill-side corners focus the edge evidence on the joint (a far edge that differs
            # from the design must not drag the gap)
            c = designed_corners_in_scan_plane(joint, T)
            prepared[key] = prepare_scene(model, workpieces=ids, gap_mm=joint.gap_width_mm, options=assoc,
                                          focus={ids[0]: c[0][None], ids[1]: c[2][None]})
        sm = prepared[key]
        t0 = time.perf_counter()
        result = model_profile(sm, scan.profile(i))
        secs[i] = time.perf_counter() - t0
        for k, w in enumerate(ids):
            fit = result.workpieces.get(w)
            if fit is None:
                continue
            fits[i, k] = fit.pose.as_array()
            covs[i, k] = fit.covariance
            ok[i, k] = bool(fit.ok and result.ok)
            rms[i, k], inl[i, k], npt[i, k] = fit.rms_mm, fit.inliers, fit.n_points
        if progress:
            progress(i + 1, P)
    return perceived_joint(joint, scan.poses, fits, covs, ok, rms, inl, npt, sensor_sigma_mm=spec.sigma_range_mm,
                           method="default", seconds=secs, checks=options.checks)
