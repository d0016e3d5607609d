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


def _chamfer_on_tilted_wall(rng, tilt_deg, leg_mm=0.5, x_c=-2.0, range_mm=500.0, spacing_mm=0.225):
    """A top face at ``range_mm`` ending at the sharp corner (x_c, range_mm), its 45-deg-ish chamfer
    of ``leg_mm`` (not in the design) ending on the wall below, tilted by ``tilt_deg`` against the
    beam (a rolled or obliquely cut section; the wall faces the sensor past the Gocator's 80 deg
    incidence limit, so it returns nothing). Returns the points of a Gocator-like fan at a random
    sub-step offset (range noise 0.02 mm), the other workpiece's across a 4 mm gap, the design
    model (the top face) and the wall's unit direction."""
    from bimadapt.match.synthetic import raycast

    w = np.array([np.sin(np.radians(tilt_deg)), np.cos(np.radians(tilt_deg))])
    c = np.array([x_c, range_mm])
    foot = c + leg_mm * w
    body = np.array([[-100.0, range_mm], [x_c - leg_mm, range_mm], foot, c + 20.0 * w / w[1]])
    other = np.array([[x_c + 4.0, range_mm], [100.0, range_mm]])  # the workpiece across the gap
    step = np.degrees(spacing_mm / range_mm)
    b = (np.arange(-130, 40) + rng.uniform(0.0, 1.0)) * step
    hits = raycast(b, [body, other], max_incidence_deg=80.0)
    hits = hits[np.all(np.isfinite(hits), axis=1)]
    r = np.hypot(hits[:, 0], hits[:, 1])
    pts = hits * ((r + rng.normal(0.0, 0.02, len(r))) / r)[:, None]
    mine = hits[:, 0] < x_c + 2.0
    return pts[mine], pts[~mine], [np.array([[-100.0, range_mm], c])], w


def test_an_edge_break_on_a_tilted_wall_is_followed_to_the_wall_not_straight_down(rng):
    # field family, butt square DEV 1001: A's 0.52 mm chamfer ends on a wall tilted ~8 deg by the
    # roll and the oblique scan plane; bracketing the sharp corner straight above the chamfer's last
    # return put p1 +0.07 mm into the gap on average (the gap centre 2x the sampling floor). The
    # corner's designed wall, followed to that return's depth, removes the bias.
    from bimadapt.match.options import RefineOptions
    from bimadapt.match.refine import refine
    from bimadapt.match.types import Pose2D

    opts = RefineOptions(sigma_mm=0.02, max_incidence_deg=80.0)
    err_wall, err_plain = [], []
    for _ in range(40):
        pts, others, model, w = _chamfer_on_tilted_wall(rng, 8.0)
        corner = model[0][1]
        for focus, out in ((np.array([[*corner, *w]]), err_wall), (corner[None], err_plain)):
            fit = refine(model, pts, Pose2D(0.05, 0.0, 0.0), opts, others=others, focus=focus)
            assert fit.ok, fit.message
            out.append(fit.pose.apply(corner[None])[0, 0] - corner[0])
    floor = 0.225 / 6.0  # an ideal edge locator's mean |error| is d / 4; its bias 0
    assert np.mean(err_plain) > 0.04, np.mean(err_plain)  # the old bias: 0.5 x tan(8 deg) = 0.07 mm
    assert abs(np.mean(err_wall)) < 0.5 * floor, np.mean(err_wall)
    assert np.mean(np.abs(err_wall)) < 0.225 / 3.0, np.mean(np.abs(err_wall))
