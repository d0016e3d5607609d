"""Small joint models built from data (no build123d), for model I/O tests."""

import numpy as np
import pytest

from bimadapt.frames import frame_from_axes
from bimadapt.model.ifc import ElementDesign, JointDesign
from bimadapt.model.scene import (
    Bound,
    ConstructionTolerances,
    Dispenser,
    FillSpec,
    Joint,
    ProcessTolerances,
    Uncertainties,
)
from bimadapt.frames import pose_from_xyzabc

# Specimen convention: joint along world +x, A at y < 0, B at y > 0, tops at z = 0.
T_SPECIMEN = frame_from_axes([0, 1, 0], [0, 0, 1], [1, 0, 0], [0, 0, 0])


def rect(x0, y0, x1, y1):
    p = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
    return tuple(("line", p[i], p[(i + 1) % 4]) for i in range(4))


def specimen_joint(**over) -> Joint:
    fill = FillSpec(
        work_type="caulking", profile="flush", depth_to_width=0.5, material="acrylic latex caulk",
        specific_volume_mm3_g=631.0, dispenser=Dispenser(239.0, 8.0, 4.5),
        T_gap_tool=pose_from_xyzabc(0.0, 1.5, 0.0, 10.0, -20.0, 30.0), sensor_step_mm=2.0,
    )
    kw = dict(
        id="", name="Joint 1", kind="butt", preparation="square", workpiece_a="A", workpiece_b="B",
        gap_width_mm=4.0, gap_depth_mm=15.0,
        corners=np.array([[-2.0, 0.0], [-2.0, -15.0], [2.0, 0.0], [2.0, -15.0]]),
        length_mm=100.0, T_world_joint=T_SPECIMEN, fill=fill,
        process=ProcessTolerances(Bound(-1.0, 1.0), Bound(-5.0, 5.0), Bound(-10.0, 10.0)),
        construction=ConstructionTolerances(Bound(3.0, 5.0), Bound(-3.0, 3.0), Bound(-2.0, 2.0)),
        uncertainty=Uncertainties(15.0, 0.8, 7.0, 0.6, 1.5),
    )
    kw.update(over)
    return Joint(**kw)


def specimen_design(joint=None, background=False):
    """(elements, joints) of the specimen: two 98 x 15 mm blocks, 100 mm long, a 4 mm gap."""
    joint = joint or specimen_joint()
    els = [
        ElementDesign("A", "Block A", "IfcBuildingElementProxy", T_SPECIMEN, rect(-100, -15, -2, 0), 100.0),
        ElementDesign("B", "Block B", "IfcBuildingElementProxy", T_SPECIMEN, rect(2, -15, 100, 0), 100.0),
    ]
    if background:
        els.append(ElementDesign("W", "Background wall", "IfcWall", T_SPECIMEN, rect(-150, -86, 150, -66), 100.0))
    return els, [JointDesign("J1", joint, "A", "B")]


def assert_same_joint(a, b):
    assert (a.kind, a.preparation, a.fill_side) == (b.kind, b.preparation, b.fill_side)
    for name in ("gap_width_mm", "gap_depth_mm", "length_mm"):
        assert getattr(a, name) == pytest.approx(getattr(b, name), abs=1e-9)
    np.testing.assert_allclose(a.corners, b.corners, atol=1e-9)
    np.testing.assert_allclose(a.T_world_joint, b.T_world_joint, atol=1e-9)
    np.testing.assert_allclose(a.fill.T_gap_tool, b.fill.T_gap_tool, atol=1e-9)
    assert a.process == b.process and a.construction == b.construction
    for f in ("robot_position_mm", "robot_orientation_deg", "placement_position_mm", "placement_orientation_deg", "geometry_mm"):
        assert getattr(a.uncertainty, f) == pytest.approx(getattr(b.uncertainty, f), abs=1e-9)
    assert a.fill.dispenser == b.fill.dispenser
    for f in ("work_type", "profile", "depth_to_width", "material", "specific_volume_mm3_g", "sensor_step_mm"):
        assert getattr(a.fill, f) == pytest.approx(getattr(b.fill, f)) if isinstance(getattr(a.fill, f), float) else getattr(a.fill, f) == getattr(b.fill, f)
