"""An edge break the design lacks (a round or chamfer on a fill-side corner): the workpiece's own
returns on it lie off the sharp model. Before, they ended the face's run where the break begins and
the unseen bevel's foot was pinned against them: on the field family's butt bevel (DEV seed 1001,
B's corner rounded by 0.83 mm, its bevel face unseen) B came out 1.5-3.7 mm too far from A, with a
0.05 mm width sigma. Now the face's end lies where the break's returns stop (match.refine._own_reach:
on a chamfer its foot, on a round near the wall), the sharp edge's position across the beam."""

import numpy as np

from bimadapt import bench
from bimadapt.frames import invert
from bimadapt.pipeline import PerceptionOptions, perceive
from bimadapt.sense.field import DEV_SEEDS


def test_a_rounded_corner_whose_bevel_is_unseen_is_placed_within_its_stated_uncertainty(root):
    case = next(c for c in bench.field_cases(root, [DEV_SEEDS[1]]) if c.name.split("/")[1] == "butt_bevel")
    scene, joint, spec, run = bench._simulate(case)
    assert run.asbuilt.extra["deviations"]["edges"][1][0] == "round"  # B's corner p3
    profiles = [20, 30, 70]  # where B came out 2.9-3.7 mm off
    pj = perceive(scene, joint, run.sim.scan, spec=spec, options=PerceptionOptions(), profiles=profiles)
    for i in profiles:
        assert pj.ok[i], pj.messages[i]
        T = invert(pj.poses[i])
        p3 = (T @ np.append(run.truth.corners[i, 2], 1.0))[[0, 2]]
        err = pj.corners_sensor[i, 2] - p3
        assert np.hypot(*err) < 0.9, (i, err)  # within the round's radius, not millimetres off
        e = bench._errors(pj, run.truth, joint)
        assert abs(e["width"][i]) <= 2.5 * pj.sigma_width_mm[i] + 0.05, (i, e["width"][i], pj.sigma_width_mm[i])
