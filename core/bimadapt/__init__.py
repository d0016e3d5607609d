"""bimadapt: BIM-driven adaptive joint work for construction robots.

The public API; the CLI and the CAD plugins call only what is named here. Names load lazily, so
``import bimadapt`` stays cheap for a plugin that needs one function.

Example::

    import bimadapt
    scene = bimadapt.load_model("ifc_samples/specimen_butt_joint.ifc")
    joint = next(iter(scene.joints.values()))
    section = bimadapt.JointDecomposition(scene, joint).section_at(50.0)
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

_API = {
    # errors
    "BimAdaptError": "errors", "ModelFileError": "errors", "MetadataError": "errors", "UnknownJointError": "errors",
    "GeometryError": "errors", "CellFileError": "errors", "ScanFileError": "errors", "OutputError": "errors",
    "AsBuiltSpecError": "errors",
    # models
    "load_model": "model", "Scene": "model.scene", "Workpiece": "model.scene", "Joint": "model.scene",
    "FillSpec": "model.scene", "ProcessTolerances": "model.scene", "ConstructionTolerances": "model.scene",
    "Uncertainties": "model.scene", "Bound": "model.scene",
    "validate_model": "model.validate", "read_ifc": "model.ifc", "write_ifc": "model.ifc",
    "read_usd": "model.usd", "write_usd": "model.usd",
    "load_cell": "model.cell", "default_cell": "model.cell", "Cell": "model.cell",
    # decomposition
    "JointDecomposition": "decompose.section", "joint_section": "decompose.section",
    "scan_plane_section": "decompose.section", "visible_surfaces": "decompose.visibility",
    "EmitterLineOfSight": "decompose.visibility", "TriangulationLineOfSight": "decompose.visibility",
    "RayCaster": "decompose.raycast",
    # sensing
    "ProfilerSpec": "sense.profiler", "profiler_preset": ("sense.profiler", "preset"),
    "collection_plan": "sense.plan", "PlanOptions": "sense.plan",
    "Scan": "sense.scanfile", "read_scan": "sense.scanfile", "write_scan": "sense.scanfile",
    "read_truth": "sense.scanfile", "simulate_scan": "sense.simulate", "simulate_joint": "sense.scenario",
    "as_built": ("sense.asbuilt", "build"), "show_scan": "sense.preview",
    "read_profiles_csv": "sense.scanfile", "write_profiles_csv": "sense.scanfile",
    "read_point_cloud": "sense.scanfile", "write_point_cloud": "sense.scanfile", "SliceOptions": "sense.scanfile",
    "truth_path": "sense.scanfile", "cell_summary": ("model.cell", "summary"),
    "write_ifc_result": "execute.writeback", "write_usd_result": "execute.writeback",
    "read_ifc_result": "execute.writeback", "read_usd_result": "execute.writeback",
    "write_3dm": "execute.rhino", "read_3dm_result": "execute.rhino",
    "write_krl": "execute.krl", "write_plan_csv": "execute.export", "write_compas_frames": "execute.export",
    "run_demo": "demo", "adapt": "pipeline", "perceive": "pipeline", "plan": "pipeline", "write_text": ("atomic", "write_text"),
    # the perceived joint
    "profile_geometry": "joint.profile",
}

__all__ = sorted(_API) + ["__version__"]


def __getattr__(name):
    target = _API.get(name)
    if target is None:
        raise AttributeError(f"module 'bimadapt' has no attribute '{name}'")
    module, attr = target if isinstance(target, tuple) else (target, name)
    value = getattr(importlib.import_module(f"{__name__}.{module}"), attr)
    globals()[name] = value
    return value


def __dir__():
    return __all__
