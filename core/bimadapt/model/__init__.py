"""BIM models: the Scene, the embedded metadata schema, IFC and USD adapters, the robot cell."""

from __future__ import annotations

from pathlib import Path

from ..errors import ModelFileError
from .scene import Scene

IFC_SUFFIXES = (".ifc",)
USD_SUFFIXES = (".usd", ".usda", ".usdc", ".usdz")


def model_format(path) -> str:
    """'ifc' or 'usd' from the file's suffix and first bytes; ModelFileError otherwise."""
    p = Path(path)
    if p.is_dir():
        raise ModelFileError(f"{path}: is a folder, not a model file")
    if not p.is_file():
        raise ModelFileError(f"{path}: no such file")
    suffix = p.suffix.lower()
    with open(p, "rb") as fh:
        head = fh.read(64)
    if suffix in IFC_SUFFIXES or head.lstrip().startswith(b"ISO-10303-21"):
        return "ifc"
    if suffix in USD_SUFFIXES or head.startswith((b"#usda", b"PXR-USDC", b"PK")):
        return "usd"
    raise ModelFileError(f"{path}: not an IFC or USD model (suffix '{suffix}')")


def load_model(path, joint_ids=None) -> Scene:
    """Load an IFC or USD joint model as one in-memory Scene, lengths in mm whatever the file's unit.

    joint_ids: an IFC model reads only these joints' metadata (docs/loading.md); USD reads all.
    A long-lived core process keeps the scenes it loaded (model/cache.py, off by default)."""
    from .cache import cached_load

    if model_format(path) == "ifc":
        from .ifc import read_ifc

        return cached_load(path, joint_ids, "ifc", lambda: read_ifc(path, joint_ids=joint_ids))
    from .usd import read_usd

    return cached_load(path, None, "usd", lambda: read_usd(path))


def sensor_reach_mm(spec) -> float:
    """How far from a joint (mm) an element can matter to a profiler ``spec`` scanning it: twice its
    far range plus its camera baseline (the sensor sees the joint from within its far range and sees
    nothing beyond its far range; the camera sits a baseline off the emitter). docs/loading.md."""
    return 2.0 * float(spec.far_mm) + float(spec.baseline_mm)


def load_joint_scene(path, joint_id, spec):
    """(scene, joint) of one joint as a sensor ``spec`` sees it: only that joint's metadata read (all
    joints' when ``joint_id`` is None: the model's only joint), and only its workpieces and the
    elements within ``sensor_reach_mm(spec)`` of it tessellated (Scene.for_joint)."""
    scene = load_model(path, joint_ids=[joint_id] if joint_id else None)
    joint = scene.joint(joint_id) if joint_id else scene.only_joint()
    return scene.for_joint(joint, sensor_reach_mm(spec)), joint
