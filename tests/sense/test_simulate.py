"""Simulated profiles against hand-computed geometry of the straight specimen (seed 4.4.3)."""

import math

import numpy as np
import pytest
import trimesh

from bimadapt.decompose.raycast import RayCaster
from bimadapt.frames import frame_from_axes, geodesic_deg, invert, make_pose, rot_y, transform_points
from bimadapt.sense.profiler import GOCATOR_2350, HOKUYO_URG04LX
from bimadapt.sense.simulate import (
    IDEAL,
    MIXED,
    OUTLIER,
    REALISTIC,
    SimulationConditions,
    conditions,
    simulate_profile,
    simulate_scan,
)

NOISE_FREE = IDEAL.with_(name="noise-free", noise_scale=0.0)


def box(x0, y0, z0, x1, y1, z1):
    b = trimesh.creation.box(bounds=[[x0, y0, z0], [x1, y1, z1]])
    return np.asarray(b.vertices), np.asarray(b.faces)


def specimen(background=False, obstacle=False):
    """Blocks A (y < -2) and B (y > 2), 100 mm along x, tops at z = 0; background top at z = -51."""
    objs = {"A": box(0, -100, -15, 100, -2, 0), "B": box(0, 2, -15, 100, 100, 0)}
    if background:
        objs["bg"] = box(-10, -300, -60, 110, 300, -51)
    if obstacle:
        objs["wall"] = box(55, -300, -51, 70, 300, 10)
    return objs


def plan_pose(s, standoff=500.0):
    """Seed 4.3.3 plan pose: sensor x = +y world, y = +x world (g), z = -z world, over the gap."""
    return frame_from_axes([0, 1, 0], [1, 0, 0], [0, 0, -1], [s, 0, standoff])


def labelled(sim, i=0):
    a, b = sim.scan.offsets[i], sim.scan.offsets[i + 1]
    ids = np.array(sim.object_ids + ("",))
    return sim.scan.points[a:b], ids[sim.scan.labels[a:b]]


def test_a_noise_free_profile_of_the_straight_specimen_reproduces_its_design_section():
    sim = simulate_scan(specimen(background=True), GOCATOR_2350, plan_pose(50.0), NOISE_FREE, seed=3)
    p, lab = labelled(sim)
    dx = GOCATOR_2350.x_spacing_at(500.0)  # 0.225 mm
    top_a, top_b, bg = p[lab == "A"], p[lab == "B"], p[lab == "bg"]
    np.testing.assert_allclose(top_a[:, 1], 500.0, atol=1e-9)  # top faces; walls at grazing dropped
    np.testing.assert_allclose(top_b[:, 1], 500.0, atol=1e-9)
    assert -100.0 <= top_a[:, 0].min() <= -100.0 + dx and -2.0 - dx <= top_a[:, 0].max() <= -2.0
    assert 2.0 <= top_b[:, 0].min() <= 2.0 + dx and 100.0 - dx <= top_b[:, 0].max() <= 100.0
    assert np.diff(np.sort(top_a[:, 0])).max() <= 1.01 * dx
    np.testing.assert_allclose(bg[:, 1], 551.0, atol=1e-9)
    through = 2.0 * 551.0 / 515.0  # seen past the inner bottom corners only
    inner = bg[np.abs(bg[:, 0]) < 50]
    assert len(inner) > 0 and np.abs(inner[:, 0]).max() <= through
    assert np.abs(bg[:, 0]).min() <= through
    outer = bg[np.abs(bg[:, 0]) >= 50]
    assert np.abs(outer[:, 0]).min() >= 100.0 * 551.0 / 500.0
    assert np.abs(outer[:, 0]).max() <= 0.5 * GOCATOR_2350.width_at(551.0)


def test_the_same_seed_gives_the_same_scan_and_another_seed_another():
    poses = [plan_pose(s) for s in (10.0, 20.0, 30.0)]
    caster = RayCaster(specimen())
    one = simulate_scan(None, GOCATOR_2350, poses, REALISTIC, seed=7, caster=caster)
    two = simulate_scan(specimen(), GOCATOR_2350, poses, REALISTIC, seed=7)
    other = simulate_scan(None, GOCATOR_2350, poses, REALISTIC, seed=8, caster=caster)
    assert np.array_equal(one.scan.points, two.scan.points)
    assert np.array_equal(one.scan.labels, two.scan.labels)
    assert np.array_equal(one.true_poses, two.true_poses)
    assert not np.array_equal(one.scan.points, other.scan.points)


def test_range_noise_has_the_profilers_sigma_along_the_beam():
    spec = HOKUYO_URG04LX  # sigma 3 mm, a wide flat floor 1000 mm below
    sim = simulate_scan({"floor": box(-2000, -2000, -10, 2000, 2000, 0)}, spec, plan_pose(0.0, 1000.0), IDEAL, seed=1)
    p = sim.scan.points
    r = np.hypot(p[:, 0], p[:, 1])
    r_true = 1000.0 / np.cos(np.arctan2(p[:, 0], p[:, 1]))
    n = len(p)
    assert n == 2 * math.floor(30.0 / spec.bearing_step_deg) + 1
    assert np.std(r - r_true) == pytest.approx(3.0, rel=0.25)


def test_the_realistic_condition_measures_from_the_jittered_pose_and_records_the_commanded_one():
    poses = np.array([plan_pose(s) for s in np.arange(0.0, 100.0, 2.0)])
    sim = simulate_scan(specimen(), GOCATOR_2350, poses, REALISTIC.with_(noise_scale=0.0), seed=11)
    assert np.array_equal(sim.scan.poses, poses)
    E = sim.T_hand_eye_error
    assert np.linalg.norm(E[:3, 3]) == pytest.approx(0.05, abs=1e-12)
    assert geodesic_deg(np.eye(3), E[:3, :3]) == pytest.approx(0.02, abs=1e-9)
    J = np.einsum("pij,jk->pik", np.linalg.inv(poses) @ sim.true_poses, invert(E))
    assert np.std(J[:, :3, 3]) == pytest.approx(REALISTIC.pose_sigma_mm, rel=0.35)  # 0.0083 mm per axis
    # measured from the true pose: its points are on the top faces (z = 0) there, not at the commanded one
    i = 25
    prof = sim.scan.profile(i)
    pts = np.column_stack([prof[:, 0], np.zeros(len(prof)), prof[:, 1]])
    np.testing.assert_allclose(transform_points(sim.true_poses[i], pts)[:, 2], 0.0, atol=1e-9)
    assert np.abs(transform_points(poses[i], pts)[:, 2]).max() > 1e-3


def test_returns_at_grazing_incidence_are_dropped():
    spec = HOKUYO_URG04LX.with_(half_angle_deg=2.0, sigma_range_mm=0.0, max_incidence_deg=80.0)
    # a plate whose normal makes 84 deg with the central beam (incidence 82..86 deg over the fan)
    plate = trimesh.creation.box(extents=[4000, 4000, 1])
    plate.apply_transform(make_pose(rot_y(84.0), [0, 0, 0]))
    objs = {"plate": (np.asarray(plate.vertices), np.asarray(plate.faces))}
    T = frame_from_axes([1, 0, 0], [0, -1, 0], [0, 0, -1], [0, 0, 1000])
    assert simulate_scan(objs, spec, T, IDEAL, seed=0).scan.n_points == 0
    kept = simulate_scan(objs, spec.with_(max_incidence_deg=87.0), T, IDEAL, seed=0)
    assert kept.scan.n_points == 2 * math.floor(2.0 / spec.bearing_step_deg) + 1


def test_the_triangulation_camera_hides_what_the_laser_reaches():
    objs = specimen(background=True, obstacle=True)
    with_camera = simulate_scan(objs, GOCATOR_2350, plan_pose(50.0), NOISE_FREE, seed=0)
    beam_only = simulate_scan(objs, GOCATOR_2350.with_(baseline_mm=0.0), plan_pose(50.0), NOISE_FREE, seed=0)
    assert "bg" in set(labelled(beam_only)[1])
    assert "bg" not in set(labelled(with_camera)[1])
    assert np.sum(labelled(with_camera)[1] == "A") == np.sum(labelled(beam_only)[1] == "A")


def test_nothing_is_measured_beyond_the_far_range():
    sim = simulate_scan(specimen(), GOCATOR_2350, plan_pose(50.0, standoff=720.0), NOISE_FREE, seed=0)
    assert sim.scan.n_points == 0


def test_mixed_pixels_fall_between_the_two_surfaces_of_a_depth_edge_and_carry_no_label():
    cond = NOISE_FREE.with_(mixed_pixel_fraction=1.0)
    sim = simulate_scan(specimen(background=True), GOCATOR_2350, plan_pose(50.0), cond, seed=5)
    p = sim.scan.points
    r = np.hypot(p[:, 0], p[:, 1])
    (i,) = np.nonzero(sim.kinds == MIXED)
    assert len(i) >= 2
    assert np.all(sim.scan.labels[i] == -1)
    lo, hi = np.minimum(r[i - 1], r[i + 1]), np.maximum(r[i - 1], r[i + 1])
    assert np.all((r[i] > lo) & (r[i] < hi) & (hi - lo > 40.0))  # a top face and the background
    near_edge = np.min(np.abs(np.abs(p[i, 0])[:, None] - [2.0, 100.0]), axis=1) < 10.0
    assert np.all(near_edge)
    assert not np.any(simulate_scan(specimen(background=True), GOCATOR_2350, plan_pose(50.0), NOISE_FREE, seed=5).kinds == MIXED)


def test_outliers_replace_the_asked_fraction_of_points():
    cond = NOISE_FREE.with_(outlier_fraction=0.2)
    sim = simulate_scan(specimen(), GOCATOR_2350, plan_pose(50.0), cond, seed=9)
    frac = np.mean(sim.kinds == OUTLIER)
    assert frac == pytest.approx(0.2, abs=0.04)
    assert np.all(sim.scan.labels[sim.kinds == OUTLIER] == -1)


def test_a_single_profile_returns_points_and_labels():
    pts, lab = simulate_profile(specimen(), GOCATOR_2350, plan_pose(40.0), NOISE_FREE, seed=0)
    assert pts.shape == (len(lab), 2) and set(lab.tolist()) == {0, 1}


def test_the_named_conditions_and_rejecting_bad_ones():
    assert conditions("realistic") is REALISTIC and conditions("ideal") is IDEAL
    with pytest.raises(ValueError, match="known"):
        conditions("perfect")
    with pytest.raises(ValueError, match="outlier_fraction"):
        SimulationConditions(outlier_fraction=1.5)


def test_the_realistic_jitter_is_the_shipped_cell_s_iso_9283_repeatability_per_axis():
    from bimadapt.hardware.repeatability import of_sensor_robot
    from bimadapt.model.cell import default_cell

    rp = of_sensor_robot(default_cell())  # the cell file's datasheet figures, +-0.03 mm / +-0.01 deg
    assert (rp.position_mm, rp.orientation_deg) == (0.03, 0.01)
    assert REALISTIC.pose_sigma_mm == pytest.approx(rp.sigma_mm) and REALISTIC.pose_sigma_mm == pytest.approx(0.0083, abs=1e-4)
    assert REALISTIC.pose_sigma_deg == pytest.approx(rp.sigma_deg) and REALISTIC.pose_sigma_deg == pytest.approx(0.01 / 3)


def test_rejecting_poses_that_are_not_p_by_4_by_4():
    with pytest.raises(ValueError, match="poses"):
        simulate_scan(specimen(), GOCATOR_2350, np.eye(3), IDEAL)


def test_a_hokuyo_profile_with_misses_on_its_central_bearing_warns_of_nothing():
    import warnings

    # the central bearing (sin 0 = 0) misses everything: its range is infinite, never inf * 0
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        sim = simulate_scan(specimen(), HOKUYO_URG04LX, plan_pose(50.0, standoff=6000.0), NOISE_FREE, seed=0)
    assert sim.scan.n_points == 0
