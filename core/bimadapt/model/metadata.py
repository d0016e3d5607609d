"""The embedded metadata <-> Joint: one mapping for IFC and USD alike.

A reader gives two getters, ``joint_value(pset, name)`` for the joint's property sets and
``task_value(pset, name)`` for the fill task's, each returning the value in mm / degrees (or the
schema default) and raising MetadataError naming the file, element and property; this module turns
them into a Joint and checks what the types alone cannot express. ``joint_property_values`` is the
inverse, for the writers.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import MetadataError
from ..frames import euler_xyz_to_matrix, is_rigid, make_pose, matrix_to_euler_xyz
from . import schema as S
from .scene import ConstructionTolerances, Dispenser, FillSpec, Joint, ProcessTolerances, Uncertainties

J, P, C, U, F = (S.PREFIX + n for n in ("Joint", "ProcessTolerances", "ConstructionTolerances", "Uncertainty", "FillTask"))


def joint_from_metadata(joint_value, task_value, *, id: str, name: str, workpiece_a: str, workpiece_b: str,
                        T_world_joint, task_id: str, task_name: str, where: str) -> Joint:
    """A checked Joint from the embedded values (see the module docstring); ``where`` prefixes errors."""
    corners = np.array([joint_value(J, f"CornerP{i}") for i in range(1, 5)], dtype=np.float64)
    fill_side = joint_value(J, "FillSide")
    corners, T = orient_to_fill_side(corners, np.asarray(T_world_joint, dtype=np.float64), fill_side)
    fill = FillSpec(
        work_type=task_value(F, "WorkType"),
        profile=task_value(F, "FillProfile"),
        depth_to_width=task_value(F, "DepthToWidthRatio"),
        material=task_value(F, "FillerMaterial"),
        specific_volume_mm3_g=task_value(F, "SpecificVolume"),
        dispenser=Dispenser(
            flowrate_mm3_s=task_value(F, "FlowRate"),
            nozzle_outer_width_mm=task_value(F, "NozzleOuterWidth"),
            orifice_area_mm2=task_value(F, "NozzleOrificeArea"),
        ),
        T_gap_tool=make_pose(euler_xyz_to_matrix(*task_value(F, "ToolToGapRotation")), task_value(F, "ToolToGapTranslation")),
        sensor_step_mm=task_value(F, "SensorStep"),
        task_id=task_id,
        task_name=task_name,
    )
    g = joint_value
    joint = Joint(
        id=id, name=name, kind=g(J, "JointKind"), preparation=g(J, "EdgePreparation"),
        workpiece_a=workpiece_a, workpiece_b=workpiece_b,
        gap_width_mm=g(J, "GapWidth"), gap_depth_mm=g(J, "GapDepth"),
        corners=corners, length_mm=g(J, "JointLength"), T_world_joint=T, fill=fill,
        process=ProcessTolerances(g(P, "Position"), g(P, "Orientation"), g(P, "FillVolume")),
        construction=ConstructionTolerances(g(C, "GapWidth"), g(C, "Position"), g(C, "Angle")),
        uncertainty=Uncertainties(
            robot_position_mm=g(U, "RobotPosition"), robot_orientation_deg=g(U, "RobotOrientation"),
            placement_position_mm=g(U, "PlacementPosition"), placement_orientation_deg=g(U, "PlacementOrientation"),
            geometry_mm=g(U, "WorkpieceGeometry"),
        ),
        fill_side=fill_side,
    )
    check_joint(joint, where)
    return joint


def orient_to_fill_side(corners, T, fill_side):
    """Turn a '-Y' joint frame 180 deg about its z so that y points to the fill side.

    The corners' (x, y) flip sign with the frame, and A/B keep their corners: g x (p3 - p1) then
    points to +y in the new frame exactly when it pointed to -y in the old one.
    """
    if fill_side == "+Y":
        return corners, T
    flip = make_pose(np.diag([-1.0, -1.0, 1.0]))
    return -corners, T @ flip


MAX_LENGTH_MM = 1e6
"""Largest length (and coordinate, and any other number) a joint's metadata may hold, 1 km in mm:
beyond it a value is an authoring error, and arithmetic on it overflows."""


def _positive(joint: Joint) -> list[tuple[str, float]]:
    """(pset.property, value) of the values that must be positive and finite."""
    f, d = joint.fill, joint.fill.dispenser
    return [(f"{J}.GapWidth", joint.gap_width_mm), (f"{J}.GapDepth", joint.gap_depth_mm),
            (f"{J}.JointLength", joint.length_mm), (f"{F}.SpecificVolume", f.specific_volume_mm3_g),
            (f"{F}.FlowRate", d.flowrate_mm3_s), (f"{F}.NozzleOuterWidth", d.nozzle_outer_width_mm),
            (f"{F}.NozzleOrificeArea", d.orifice_area_mm2), (f"{F}.DepthToWidthRatio", f.depth_to_width)]


def check_joint(joint: Joint, where: str) -> None:
    """Semantic checks that the types alone cannot express; raise MetadataError naming ``where``."""
    if joint.workpiece_a == joint.workpiece_b:
        raise MetadataError(f"{where}: workpiece A and workpiece B are the same element ({joint.workpiece_a})")
    # run on every joint a model is read with (thousands in a building): scalars with math, not numpy
    for name, v in _positive(joint):
        if not (math.isfinite(v) and v > 0):
            raise MetadataError(f"{where}: {name} must be a positive number (got {v:g})")
    lengths = [(f"{J}.GapWidth", joint.gap_width_mm), (f"{J}.GapDepth", joint.gap_depth_mm),
               (f"{J}.JointLength", joint.length_mm), (f"{F}.NozzleOuterWidth", joint.fill.dispenser.nozzle_outer_width_mm)]
    corner_max = np.abs(np.asarray(joint.corners, dtype=np.float64)).max(axis=1).tolist()  # NaN kept
    lengths += [(f"{J}.CornerP{i + 1}", v) for i, v in enumerate(corner_max)]
    lengths.append(("placement", float(np.max(np.abs(joint.T_world_joint[:3, 3])))))
    for name, v in lengths:
        if not math.isfinite(v) or abs(v) > MAX_LENGTH_MM:
            raise MetadataError(f"{where}: {name}: {v:g} mm is beyond the largest accepted length ({MAX_LENGTH_MM:g} mm)")
    for pset, props in joint_property_values(joint).items():
        for name, v in props.items():
            if type(v) is float and abs(v) <= MAX_LENGTH_MM or isinstance(v, str) or v is None:
                continue  # the common cases, without building a list
            nums = [v.lower, v.upper] if hasattr(v, "lower") else list(v) if isinstance(v, tuple) else [v]
            for x in nums:
                if isinstance(x, (int, float)) and not isinstance(x, bool) and not abs(x) <= MAX_LENGTH_MM:
                    raise MetadataError(f"{where}: {pset}.{name}: {x:g} is beyond the largest accepted value "
                                        f"(+-{MAX_LENGTH_MM:g})")
    step = joint.fill.sensor_step_mm
    if step is not None and not (math.isfinite(step) and step > 0):
        raise MetadataError(f"{where}: {F}.SensorStep must be a positive number (got {step:g})")
    if not is_rigid(joint.T_world_joint, 1e-5):
        raise MetadataError(f"{where}: placement is not a rigid frame")
    (p1, p2, p3, p4) = np.asarray(joint.corners, dtype=np.float64).tolist()
    t = [p3[0] - p1[0], p3[1] - p1[1]]
    if math.hypot(*t) <= 0:
        raise MetadataError(f"{where}: {J}.CornerP1 and CornerP3 coincide")
    # g = +z in the joint frame: g x t = (-t_y, t_x); it must point to +y (the fill side).
    if t[0] <= 0:
        raise MetadataError(
            f"{where}: {J}.CornerP1/CornerP3: g x (p3 - p1) must point to the fill side (+y): p3 must lie at larger x than p1"
        )
    if p2[1] >= p1[1] or p4[1] >= p3[1]:
        raise MetadataError(f"{where}: {J}.CornerP2/CornerP4 must lie below p1/p3 (away from the fill side)")
    if joint.length_mm <= 0:
        raise MetadataError(f"{where}: {J}.JointLength must be positive")


def joint_property_values(joint: Joint) -> dict:
    """{pset: {property: value}} of a Joint, in mm/deg, the inverse of reading (fill side '+Y')."""
    fill, un = joint.fill, joint.uncertainty
    return {
        J: {"JointKind": joint.kind, "EdgePreparation": joint.preparation, "GapWidth": joint.gap_width_mm,
            "GapDepth": joint.gap_depth_mm, "JointLength": joint.length_mm, "FillSide": "+Y",
            **{f"CornerP{i + 1}": tuple(joint.corners[i]) for i in range(4)}},
        P: {"Position": joint.process.position_mm, "Orientation": joint.process.orientation_deg,
            "FillVolume": joint.process.volume_pct},
        C: {"GapWidth": joint.construction.gap_width_mm, "Position": joint.construction.position_mm,
            "Angle": joint.construction.angle_deg},
        U: {"RobotPosition": un.robot_position_mm, "RobotOrientation": un.robot_orientation_deg,
            "PlacementPosition": un.placement_position_mm, "PlacementOrientation": un.placement_orientation_deg,
            "WorkpieceGeometry": un.geometry_mm},
        F: {"WorkType": fill.work_type, "FillProfile": fill.profile, "DepthToWidthRatio": fill.depth_to_width,
            "FillerMaterial": fill.material, "SpecificVolume": fill.specific_volume_mm3_g,
            "FlowRate": fill.dispenser.flowrate_mm3_s, "NozzleOuterWidth": fill.dispenser.nozzle_outer_width_mm,
            "NozzleOrificeArea": fill.dispenser.orifice_area_mm2,
            "ToolToGapTranslation": tuple(float(v) for v in fill.T_gap_tool[:3, 3]),
            "ToolToGapRotation": matrix_to_euler_xyz(fill.T_gap_tool[:3, :3]),
            "SensorStep": fill.sensor_step_mm},
    }
