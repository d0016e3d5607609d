"""A sensing scenario: a designed joint, what is really there (an as-built), a profiler and a
condition, giving a simulated scan with its ground truth.

The as-built generators build their scenes around the designs of the dissertation's experiments;
``place_on_joint`` moves an as-built rigidly so that its designed joint frame lands on the model's
joint frame, so a generator applies to a model wherever its joint sits. Objects of the model that
the as-built does not contain (a background wall, say) are taken as built as designed.

Example::

    from bimadapt.model import load_model
    from bimadapt.sense.scenario import simulate_joint
    scene = load_model("ifc_samples/specimen_butt_joint.ifc")
    joint = next(iter(scene.joints.values()))
    run = simulate_joint(scene, joint, "left-right", "gocator2350", condition="realistic", seed=1)
    run.sim.scan.n_profiles, run.truth.width_mm[:3]
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..defaults import AS_BUILT_CHOICES
from ..errors import AsBuiltSpecError, BimAdaptError
from ..frames import invert
from ..model.scene import Joint, Scene
from . import asbuilt as AB
from .plan import CollectionPlan, PlanOptions, collection_plan
from .profiler import sensor_from
from .simulate import SimulatedScan, conditions, simulate_scan


@dataclass(frozen=True, eq=False)
class ScenarioRun:
    """A simulated scan of one joint, with the as-built it saw and the truth at every profile."""

    joint: Joint
    asbuilt: AB.AsBuilt
    plan: CollectionPlan
    sim: SimulatedScan
    truth: AB.JointTruth

    def save(self, scan_path, model: str = ""):
        """Write the scan (SCAN.npz) and its ground truth (SCAN.truth.json); returns both paths."""
        import json

        from ..atomic import write_text
        from .scanfile import truth_path, write_scan

        write_scan(self.sim.scan, scan_path)
        truth = write_text(truth_path(scan_path), json.dumps(self.truth_json(model), indent=1) + "\n")
        return Path(scan_path), truth

    def truth_json(self, model: str = "") -> dict:
        """NAME.truth.json: the as-built, the truth at the plan's stations and the simulation."""
        return {
            "format": "bimadapt-truth",
            "version": 1,
            "units": "mm",
            "frame": "robot (the world as the robot believes it)",
            "model": model,
            "joint": self.joint.id,
            "sensor": self.plan.spec.name,
            "stations_mm": self.plan.stations_mm.tolist(),
            "profiles": self.truth.to_json(),
            "asbuilt": self.asbuilt.to_json(),
            "simulation": self.sim.truth_dict(),
        }


def place_on_joint(ab: AB.AsBuilt, joint: Joint) -> AB.AsBuilt:
    """Move ``ab`` rigidly so that its designed joint frame coincides with ``joint``'s."""
    if ab.T_world_joint is None:
        raise AsBuiltSpecError(f"as-built '{ab.name}': has no joint, so it cannot be placed on joint {joint.id}")
    T = joint.T_world_joint @ invert(ab.T_world_joint)
    if np.allclose(T, np.eye(4), atol=1e-12):
        return ab
    return AB.moved(ab, T, design=True)


def _accepts(fn, name: str) -> bool:
    try:
        return name in inspect.signature(fn).parameters
    except (TypeError, ValueError):
        return False


def as_built_for(scene: Scene, joint: Joint, as_built, seed: int = 0) -> AB.AsBuilt:
    """The as-built named ``as_built`` (a generator name, or a SPEC.json path / dict; None:
    default_as_built) for ``joint``."""
    if as_built is None:
        as_built = default_as_built(joint)
    if isinstance(as_built, (dict, Path)) or (isinstance(as_built, str) and as_built.lower().endswith(".json")):
        spec = as_built
        if not isinstance(spec, dict):
            spec = AB.read_spec(spec)
        fn = AB.GENERATORS.get(spec.get("generator"))
        if fn is not None and _accepts(fn, "a_id"):
            # the as-built's workpieces carry the model's ids unless the spec names them
            params = {"a_id": joint.workpiece_a, "b_id": joint.workpiece_b, **(spec.get("params") or {})}
            if spec.get("generator") in MODEL_SECTION_FAMILIES and "sections" not in params:
                params = {**_door_params(scene, joint), "kind": joint.kind, **params}
            spec = {**spec, "params": params}
        ab = AB.asbuilt_from_spec(spec)
    else:
        if as_built not in AB.GENERATORS:
            raise AsBuiltSpecError(f"unknown as-built '{as_built}' (known: {', '.join(sorted(AB.GENERATORS))}, or a SPEC.json)")
        fn = AB.GENERATORS[as_built]
        params = {}
        if _accepts(fn, "seed"):
            params["seed"] = seed
        if _accepts(fn, "a_id"):
            params.update(a_id=joint.workpiece_a, b_id=joint.workpiece_b)
        if as_built in MODEL_SECTION_FAMILIES:
            params.update(_door_params(scene, joint))
            params["kind"] = joint.kind
        ab = AB.generate(as_built, **params)
    if ab.T_world_joint is not None:
        check_fits_joint(ab, joint)
        ab = place_on_joint(ab, joint)
    return _with_design_extras(ab, scene, joint)


MODEL_SECTION_FAMILIES = ("door-frame", "field")
"""As-built families built from the model's own sections: they fit every joint with closed sections."""
FAMILY_KINDS = {**{name: "butt" for name in AB.SPECIMENS}, "random-joint": "butt", "virtual-joint": "butt"}
"""The joint kind of the families that build their own workpieces (two blocks butting: seed 4.4.1-4.4.3, 3.6.2.1)."""
SECTION_FIT_MM = 1.0
"""A family with its own workpieces fits a joint when each of its designed corners p1..p4 lies within
this distance (mm, in the joint's section plane) of the joint's designed corner: then its blocks are
that joint's workpieces as built. Further off, it simulates another joint (a 15 mm deep specimen on
a 20 mm deep model joint), and adapt would find no fit or a part of it."""


def _section_text(kind: str, corners) -> str:
    c = np.asarray(corners, dtype=np.float64)
    width = float(np.linalg.norm(c[2] - c[0]))
    depth = float(max(c[0, 1] - c[1, 1], c[2, 1] - c[3, 1]))
    return f"{kind} {width:.4g} x {depth:.4g} mm"


def fits_joint(ab: AB.AsBuilt, joint: Joint) -> bool:
    """Whether the as-built ``ab`` (its design, before placing) is an as-built of ``joint``: a family
    built from the model's sections always is; one with its own workpieces when its joint kind
    (FAMILY_KINDS) is the joint's and its designed section matches the joint's within SECTION_FIT_MM."""
    if ab.generator in MODEL_SECTION_FAMILIES or ab.design_corners is None:
        return True
    kind = FAMILY_KINDS.get(ab.generator)
    if kind is not None and kind != joint.kind:
        return False
    d = np.linalg.norm(np.asarray(ab.design_corners, dtype=np.float64) - np.asarray(joint.corners, dtype=np.float64), axis=1)
    return bool(np.all(d <= SECTION_FIT_MM))


def check_fits_joint(ab: AB.AsBuilt, joint: Joint) -> None:
    """AsBuiltSpecError (one line: the family, its section, the joint's and the families that fit)
    unless ``ab`` fits ``joint`` (:func:`fits_joint`)."""
    if fits_joint(ab, joint):
        return
    fitting = [name for name in AB.GENERATORS if name in MODEL_SECTION_FAMILIES or _default_fits(name, joint)]
    own = _section_text(FAMILY_KINDS.get(ab.generator, "joint"), ab.design_corners)
    family = ab.generator if ab.name == ab.generator else f"{ab.name}, family {ab.generator}"
    raise AsBuiltSpecError(
        f"as-built '{family}' ({own}) does not fit joint {joint.id} "
        f"({_section_text(f'{joint.kind}/{joint.preparation}', joint.corners)}): it would simulate other "
        f"workpieces than the joint's (families that fit: {', '.join(fitting)}, or a SPEC.json with matching params)")


def default_as_built(joint: Joint) -> str:
    """The as-built family a simulation of ``joint`` takes when none is given: the first of
    defaults.AS_BUILT_CHOICES that fits it (the left-right specimen on the specimen's joint, else
    the field family, which is built from the model's sections and fits every joint)."""
    for name in AS_BUILT_CHOICES[:-1]:
        if _default_fits(name, joint):
            return name
    return AS_BUILT_CHOICES[-1]


def _default_fits(name: str, joint: Joint) -> bool:
    """Whether family ``name`` with its default parameters fits ``joint`` (families with a joint only)."""
    try:
        ab = AB.generate(name)
    except BimAdaptError:  # needs parameters (a SPEC.json)
        return False
    return ab.T_world_joint is not None and fits_joint(ab, joint)


def _door_params(scene: Scene, joint: Joint) -> dict:
    from ..decompose.section import JointDecomposition

    sec = JointDecomposition(scene, joint).section_at(0.5 * joint.length_mm)
    sections = {}
    for role, oid in (("a", joint.workpiece_a), ("b", joint.workpiece_b)):
        closed = [p for p, c in zip(sec.polylines[oid], sec.closed[oid]) if c]
        if not closed:
            raise BimAdaptError(f"{scene.source}: workpiece {oid} has no closed section to build a door frame from")
        sections[oid] = max(closed, key=len)
    return {"sections": sections, "T_world_joint": joint.T_world_joint, "design_corners": joint.corners,
            "length_mm": joint.length_mm}


def _with_design_extras(ab: AB.AsBuilt, scene: Scene, joint: Joint) -> AB.AsBuilt:
    """Add the model's objects that the as-built lacks, as designed (a wall behind the joint)."""
    if any(r == "background" for r in ab.roles.values()):
        return ab
    extra = {o.id: (o.vertices, o.faces) for o in scene.others(joint) if o.id not in ab.meshes}
    if not extra:
        return ab
    return replace(ab, meshes={**ab.meshes, **extra}, roles={**ab.roles, **{k: "background" for k in extra}})


def simulate_joint(scene: Scene, joint: Joint, as_built, sensor, condition: str = "ideal", seed: int = 0,
                   plan_options: PlanOptions = PlanOptions()) -> ScenarioRun:
    """Simulate the data collection plan of ``joint`` over the as-built ``as_built``.

    sensor : a ProfilerSpec, a preset name, a SPEC.json path or a dict of its fields
    (profiler.sensor_from); condition : 'ideal' | 'realistic'; one seed drives the as-built's random
    draws and the simulation's. The scan's meta records the sensor's full spec, the model's file
    name and the joint id.
    """
    from .scanfile import joint_record

    spec = sensor_from(sensor)
    cond = conditions(condition)
    ab = as_built_for(scene, joint, as_built, seed=seed)
    plan = collection_plan(joint, spec, plan_options)
    off_path = "path_error" in ab.extra  # the field family: a recorded path off the design (sense.field)
    if off_path:
        from .field import path_off_design

        plan = path_off_design(plan, ab)
    sim = simulate_scan(ab.meshes, spec, plan.poses, conditions=cond, seed=seed,
                        record=joint_record(scene.source, joint.id))
    if ab.extra.get("scan_artifacts") and cond.name != "ideal":
        from .field import with_scan_artifacts

        sim = with_scan_artifacts(sim, ab.extra["scan_artifacts"], seed)
    truth = None
    if ab.has_joint:
        truth = (ab.truth_on_poses(plan.poses, depth_to_width=joint.fill.depth_to_width) if off_path
                 else ab.truth_at(plan.stations_mm, depth_to_width=joint.fill.depth_to_width))
    return ScenarioRun(joint=joint, asbuilt=ab, plan=plan, sim=sim, truth=truth)
