"""Small joint models built from data (no build123d), for model I/O tests."""

import numpy as np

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
