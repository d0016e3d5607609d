"""The matchers on the product's own simulated scans and decomposition (sense/simulate.py,
decompose/visibility.py) of the seed's specimens (section 4.4.3), in the robot's frame."""

import numpy as np
import pytest

simulate = pytest.importorskip("bimadapt.sense.scenario")
visibility = pytest.importorskip("bimadapt.decompose.visibility")

from bimadapt.frames import invert, transform_points  # noqa: E402
from bimadapt.match.associate import model_profile, prepare_scene  # noqa: E402
from bimadapt.model import load_model  # noqa: E402
from bimadapt.sense.profiler import GOCATOR_2350  # noqa: E402


def _in_sensor(T_world_sensor, T_world_joint, s_mm, xy):
    Tj = T_world_joint.copy()
    Tj[:3, 3] += Tj[:3, 2] * s_mm
    w = transform_points(Tj, np.array([[xy[0], xy[1], 0.0]]))
    return transform_points(invert(T_world_sensor), w)[0][[0, 2]]


@pytest.mark.parametrize("specimen", ["straight", "left-right"])
def test_the_specimen_gap_centre_is_found_on_every_simulated_profile(root, specimen):
    scene = load_model(str(root / "ifc_samples" / "specimen_butt_joint.ifc"))
    joint = next(iter(scene.joints.values()))
    run = simulate.simulate_joint(scene, joint, specimen, "gocator2350", "ideal", seed=1)
    T0 = run.plan.poses[0]
    vis = visibility.visible_surfaces(scene, T0, GOCATOR_2350,
                                      options=visibility.VisibilityOptions(max_incidence_deg=GOCATOR_2350.max_incidence_deg))
    model = {k: v for k, v in vis.polylines.items() if v}
    a, b = joint.workpiece_a, joint.workpiece_b
    p1 = _in_sensor(T0, joint.T_world_joint, run.plan.stations_mm[0], joint.corners[0])
    p3 = _in_sensor(T0, joint.T_world_joint, run.plan.stations_mm[0], joint.corners[2])
    sm = prepare_scene(model, (a, b), joint.gap_width_mm, focus={a: p1[None], b: p3[None]})
    errs = []
    for i in range(run.sim.scan.n_profiles):
        if not run.truth.valid[i]:
            continue
        T = run.plan.poses[i]
        res = model_profile(sm, run.sim.scan.profile(i))
        assert res.ok, f"profile {i}: {res.message}"
        d1 = _in_sensor(T, joint.T_world_joint, run.plan.stations_mm[i], joint.corners[0])
        d3 = _in_sensor(T, joint.T_world_joint, run.plan.stations_mm[i], joint.corners[2])
        c = 0.5 * (res.workpieces[a].pose.apply(d1[None])[0] + res.workpieces[b].pose.apply(d3[None])[0])
        tc = transform_points(invert(T), run.truth.corners[i])[:, [0, 2]]
        errs.append(np.hypot(*(c - 0.5 * (tc[0] + tc[2]))))
    errs = np.array(errs)
    print(f"\n{specimen}: {len(errs)} profiles, gap-centre error mean {errs.mean():.4f} mm, max {errs.max():.4f} mm")
    assert errs.mean() <= 0.05 and errs.max() <= 0.25
