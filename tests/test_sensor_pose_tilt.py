"""A constant rotation of the recorded sensor pose about the laser line (a hand-eye residual) on the
straight specimen: the recorded scan plane is tilted about its x axis, so near the joint's ends it
leaves the workpieces.

Before the shared views cast from the joint's middle (pipeline.ExpectedViews), the first profile's
view was cast at its own (tilted) pose, 0.05 mm from the joint's start: the tilted plane misses the
workpieces' end there (0.44 mm along the joint across the 500 mm range), the cast was empty, and
every later profile with the same pose relative to the joint reused that empty view: 0 of 51
profiles fitted. Measured on the straight specimen, realistic, 0.05 deg: 0/51 before, 50/51 after.
"""

import numpy as np
import pytest

from bimadapt import load_model
from bimadapt.pipeline import ExpectedViews, PerceptionOptions
from bimadapt.sense.plan import PlanOptions, collection_plan
from bimadapt.sense.profiler import preset
from bimadapt.sense.simulate import _rotvec_to_matrix

TILT_DEG = 0.05
"""A hand-eye residual a calibration with the robot's 0.01 deg repeatability leaves (docs/robot-cell.md)."""


@pytest.mark.parametrize("axis", [0, 2])  # about the laser line (x), about the beam (z)
def test_a_tilted_recorded_pose_at_the_joint_start_still_sees_both_workpieces(root, axis):
    scene = load_model(str(root / "ifc_samples" / "specimen_butt_joint.ifc"))
    joint = scene.only_joint()
    spec = preset("gocator2350")
    plan = collection_plan(joint, spec, PlanOptions())
    w = np.zeros(3)
    w[axis] = np.radians(TILT_DEG)
    D = np.eye(4)
    D[:3, :3] = _rotvec_to_matrix(w[None])[0]
    options = PerceptionOptions()
    views = ExpectedViews(scene, joint, spec, options.reuse_mm, options.reuse_deg)
    ids = {joint.workpiece_a, joint.workpiece_b}
    P = len(plan.poses)
    for i in (0, 1, P // 2, P - 1):  # the first pose first: it is the one a per-pose cache keeps
        model = views.model_at(plan.poses[i] @ D)
        assert ids <= set(model), (i, sorted(model))
        # the view is the straight joint's: both top faces at the standoff, the gap between them
        for k in ids:
            pts = np.vstack(model[k])
            assert np.all(np.abs(pts[:, 1] - np.median(pts[:, 1])) < 1.0), (i, k)
    assert views.casts == 1  # one pose relative to the joint: one view, shared
