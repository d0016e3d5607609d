"""The data collection plan of seed 4.3.3 on the specimen and the virtual joint."""

from __future__ import annotations

import numpy as np
import pytest

from helpers_poses import random_pose

from bimadapt.frames import frame_from_axes, invert, is_rigid, transform_points
from bimadapt.model.scene import (
    Bound,
    ConstructionTolerances,
    Dispenser,
    FillSpec,
    Joint,
    ProcessTolerances,
)
from bimadapt.sense.plan import CollectionPlan, PlanOptions, collection_plan, stations
from bimadapt.sense.profiler import GOCATOR_2350, HOKUYO_URG04LX


def make_joint(T_world_joint, length_mm, width_mm, depth_mm, step_mm=2.0):
    w = 0.5 * width_mm
    fill = FillSpec("caulking", "flush", 0.5, "silicone", 1000.0, Dispenser(100.0, 6.0, 7.0), np.eye(4), step_mm)
    b = Bound(-1.0, 1.0)
    return Joint(
        id="J1", name="joint", kind="butt", preparation="square", workpiece_a="A", workpiece_b="B",
        gap_width_mm=width_mm, gap_depth_mm=depth_mm,
        corners=np.array([[-w, 0.0], [-w, -depth_mm], [w, 0.0], [w, -depth_mm]]),
        length_mm=length_mm, T_world_joint=T_world_joint, fill=fill,
        process=ProcessTolerances(b, b, b), construction=ConstructionTolerances(b, b, b),
    )


def specimen_joint():
    """Seed 4.4.3: along world +x, x_joint = +y, y_joint = +z (fill side up), gap 4 x 15 mm."""
    return make_joint(frame_from_axes([0, 1, 0], [0, 0, 1], [1, 0, 0], [0, 0, 0]), 100.0, 4.0, 15.0)


def virtual_joint():
    """Seed 3.6.2.1: along world +y, fill side +z, top faces at z = 50, x_joint = -x world."""
    return make_joint(frame_from_axes([-1, 0, 0], [0, 0, 1], [0, 1, 0], [0, 0, 50]), 415.0, 25.0, 25.0, step_mm=5.0)


def test_the_specimen_plan_has_a_pose_every_2_mm_along_the_joint():
    plan = collection_plan(specimen_joint(), GOCATOR_2350)
    assert plan.n_poses == 51 and plan.step_mm == 2.0 and plan.spec_name == "gocator2350"
    expected = np.arange(51) * 2.0
    expected[[0, -1]] = [0.05, 99.95]  # kept off the end faces (PlanOptions.end_margin_mm)
    np.testing.assert_allclose(plan.stations_mm, expected, atol=1e-12)
    assert all(is_rigid(T) for T in plan.poses)
    np.testing.assert_allclose(plan.poses[:, :3, 3], np.column_stack([plan.stations_mm, np.zeros(51), np.full(51, 500.0)]))


def test_the_sensor_looks_down_on_the_fill_side_with_the_laser_line_across_the_gap():
    T = collection_plan(specimen_joint(), GOCATOR_2350).poses[10]
    np.testing.assert_allclose(T[:3, 0], [0, 1, 0], atol=1e-15)  # +x = x_joint = world +y
    np.testing.assert_allclose(T[:3, 1], [1, 0, 0], atol=1e-15)  # +y = g
    np.testing.assert_allclose(T[:3, 2], [0, 0, -1], atol=1e-15)  # +z = -y_joint, looking down


def test_the_designed_corners_sit_in_the_middle_of_the_sensing_window():
    joint = specimen_joint()
    plan = collection_plan(joint, GOCATOR_2350)
    for i, s in enumerate(plan.stations_mm):
        local = transform_points(invert(plan.poses[i]), joint.corners_world(s))
        np.testing.assert_allclose(local[:, 1], 0.0, atol=1e-12)  # in the scan plane
        np.testing.assert_allclose(local[:, [0, 2]], [[-2, 500], [-2, 515], [2, 500], [2, 515]], atol=1e-12)
        assert GOCATOR_2350.in_view(local[:, 0], local[:, 2]).all()
    centre = 0.5 * (GOCATOR_2350.near_mm + GOCATOR_2350.far_mm)
    assert plan.standoff_mm == centre


def test_the_virtual_joint_in_83_centred_slices_at_5_mm():
    plan = collection_plan(virtual_joint(), GOCATOR_2350, PlanOptions(centred=True))
    assert plan.n_poses == 83 and plan.step_mm == 5.0
    np.testing.assert_allclose(plan.stations_mm[[0, -1]], [2.5, 412.5])
    np.testing.assert_allclose(plan.poses[0, :3, 3], [0, 2.5, 550])
    np.testing.assert_allclose(plan.poses[0, :3, 0], [-1, 0, 0], atol=1e-15)
    origins, normals = plan.planes()
    np.testing.assert_allclose(normals, np.tile([0, 1, 0], (83, 1)), atol=1e-15)
    assert collection_plan(virtual_joint(), GOCATOR_2350).n_poses == 84  # 0..415 inclusive


def test_options_override_the_embedded_step_and_the_standoff():
    plan = collection_plan(specimen_joint(), HOKUYO_URG04LX, PlanOptions(step_mm=10.0, standoff_mm=300.0))
    assert plan.n_poses == 11 and plan.standoff_mm == 300.0
    np.testing.assert_allclose(plan.poses[-1, :3, 3], [99.95, 0, 300])
    plan = collection_plan(specimen_joint(), HOKUYO_URG04LX)
    assert plan.standoff_mm == HOKUYO_URG04LX.default_standoff_mm


def test_a_robot_localisation_error_moves_the_real_sensor_but_not_the_recorded_plan():
    E = random_pose(np.random.default_rng(0), 20.0)
    ok = collection_plan(specimen_joint(), GOCATOR_2350)
    off = collection_plan(specimen_joint(), GOCATOR_2350, T_world_believed=E)
    np.testing.assert_array_equal(off.poses, ok.poses)
    np.testing.assert_allclose(off.poses_true, E @ ok.poses, atol=1e-12)
    np.testing.assert_array_equal(ok.poses_true, ok.poses)
    origins, _ = off.planes(true=True)
    np.testing.assert_allclose(origins, off.poses_true[:, :3, 3])


def test_stations_along_a_joint():
    np.testing.assert_allclose(stations(10.0, 2.5), [0, 2.5, 5, 7.5, 10])
    np.testing.assert_allclose(stations(10.0, 3.0), [0, 3, 6, 9])
    np.testing.assert_allclose(stations(10.0, 2.5, centred=True), [1.25, 3.75, 6.25, 8.75])
    np.testing.assert_allclose(stations(0.3 * 3, 0.3), [0, 0.3, 0.6, 0.9])  # 0.9 / 0.3 rounds below 3


def test_rejecting_bad_plan_inputs_names_the_argument():
    with pytest.raises(ValueError, match="step_mm"):
        collection_plan(specimen_joint(), GOCATOR_2350, PlanOptions(step_mm=0.0))
    with pytest.raises(ValueError, match="standoff_mm"):
        collection_plan(specimen_joint(), GOCATOR_2350, PlanOptions(standoff_mm=-5.0))
    with pytest.raises(ValueError, match="T_world_believed"):
        collection_plan(specimen_joint(), GOCATOR_2350, T_world_believed=np.eye(3))
    with pytest.raises(ValueError, match="joint"):
        collection_plan("J1", GOCATOR_2350)
    with pytest.raises(ValueError, match="spec"):
        collection_plan(specimen_joint(), "gocator2350")
    assert isinstance(collection_plan(specimen_joint(), GOCATOR_2350), CollectionPlan)
