"""Tool frames (seed eqs 4.37-4.39) and the nozzle-contact correction (seed 4.6, Fig 4.58)."""

import math

import numpy as np
import pytest
from plan_helpers import specimen_profiles
from scipy.optimize import brentq

from bimadapt.frames import rot_x, rot_y, rot_z
from bimadapt.plan.aggregate import aggregate
from bimadapt.plan.tool import correct_nozzle_contact, nozzle_clearance, rise_deg, tool_frames, tool_to_gap

ALPHA = 20.0  # roll of the gap tangent against level workpiece tops, deg


def rolled_section(alpha_deg=ALPHA):
    """Gap-frame section of a rolled joint: level tops in the world, p1 (A) high, p3 (B) low, 4 mm
    apart across; rotated so that the gap tangent is the x axis."""
    a = math.radians(alpha_deg)
    h = 2.0 * math.tan(a)
    world = np.array([[-2, h], [-2, h - 15], [2, -h], [2, -h - 15]], float)
    c, s = math.cos(a), math.sin(a)
    R = np.array([[c, -s], [s, c]])  # rotates t = (4, -2h) onto +x
    return (world @ R.T)[None]


def test_eqs_4_37_and_4_38_build_the_tool_in_the_gap_frame():
    T = tool_to_gap([1.0, 2.0, 3.0], [10.0, 20.0, 30.0])
    np.testing.assert_allclose(T[:3, :3], rot_z(30) @ rot_y(20) @ rot_x(10))
    np.testing.assert_allclose(T[:3, 3], [1, 2, 3])
    np.testing.assert_allclose(T[3], [0, 0, 0, 1])


def test_eq_4_39_applies_the_tool_transform_to_every_gap_frame():
    Tg = np.repeat(np.eye(4)[None], 3, 0)
    Tg[:, 0, 3] = [0, 2, 4]
    Tt = tool_to_gap([0, 0, 5], [180, 0, 0])
    T = tool_frames(Tg, Tt)
    np.testing.assert_allclose(T[:, :3, 3], [[0, 0, 5], [2, 0, 5], [4, 0, 5]])
    np.testing.assert_allclose(T[1, :3, :3], rot_x(180), atol=1e-12)


def test_a_level_joint_needs_no_correction():
    sec = np.array([[[-2, 0], [-2, -15], [2, 0], [2, -15]]], float)
    c = nozzle_clearance(sec, 8.0)
    assert c.interference[0] == pytest.approx(0.0) and c.gap_a[0] == pytest.approx(0.0) and c.gap_b[0] == pytest.approx(0.0)
    np.testing.assert_allclose(rise_deg(sec), [[0.0, 0.0]], atol=1e-12)


def test_rise_of_the_tops_on_a_rolled_joint_is_obtuse_on_a_and_acute_on_b():
    np.testing.assert_allclose(rise_deg(rolled_section()), [[-ALPHA, ALPHA]], atol=1e-9)


def test_the_seed_pose_cuts_into_b_and_stands_off_a_by_a_hand_computed_amount():
    sec = rolled_section()
    a = 2.0 / math.cos(math.radians(ALPHA))  # half the opening width
    expect = (4.0 - a) * math.tan(math.radians(ALPHA))  # B's top rises over the face's last (4 - a) mm
    commanded = nozzle_clearance(sec, 8.0, 0.0, 0.0)
    assert commanded.interference[0] == pytest.approx(expect, rel=1e-9)
    resting = nozzle_clearance(sec, 8.0, 0.0)
    assert resting.interference[0] == pytest.approx(0.0, abs=1e-12)
    assert resting.gap_b[0] == pytest.approx(0.0, abs=1e-12) and resting.gap_a[0] == pytest.approx(expect, rel=1e-9)


def test_the_correction_rests_the_face_on_a_corner_and_the_nozzle_corner_on_b():
    sec = rolled_section()
    a = 2.0 / math.cos(math.radians(ALPHA))
    al = math.radians(ALPHA)

    def residual(phi):  # face through p1 (h = a sin phi); its right end on B's top
        h = a * math.sin(phi)
        end = h * np.array([-math.sin(phi), math.cos(phi)]) + 4.0 * np.array([math.cos(phi), math.sin(phi)])
        lam = (end[0] - a) / math.cos(al)
        return end[1] - lam * math.sin(al)

    phi = math.degrees(brentq(residual, 0.0, math.radians(ALPHA)))
    Tg = np.eye(4)[None]
    corners = np.column_stack([sec[0], np.zeros(4)])[None]
    nc = correct_nozzle_contact(Tg, corners, 8.0)
    assert nc.roll_deg[0] == pytest.approx(phi, abs=0.02)
    assert nc.seepage_before_mm[0] == pytest.approx((4.0 - a) * math.tan(al), rel=1e-9)
    assert nc.seepage_after_mm[0] < 0.01
    assert nc.height_mm[0] == pytest.approx(a * math.sin(math.radians(nc.roll_deg[0])), abs=1e-9)
    # the corrected frame is the gap frame rolled about g and raised along the new normal
    np.testing.assert_allclose(nc.T_world_gap[0, :3, :3], rot_z(nc.roll_deg[0]), atol=1e-12)


def test_a_gap_wider_than_the_nozzle_is_left_alone():
    sec = rolled_section()
    nc = correct_nozzle_contact(np.eye(4)[None], np.column_stack([sec[0], np.zeros(4)])[None], 3.0)
    assert not nc.covered[0] and nc.roll_deg[0] == 0.0


def test_on_the_roll_specimen_the_correction_closes_the_seepage_along_the_joint():
    pp, _ = specimen_profiles("roll")
    agg = aggregate(pp)
    nc = correct_nozzle_contact(agg.T_world_gap, agg.corners_world, 8.0)
    assert nc.seepage_before_mm.max() > 0.5
    assert nc.seepage_after_mm.max() < 0.01
    assert np.all(nc.seepage_after_mm <= nc.seepage_before_mm + 1e-12)
    pp, _ = specimen_profiles("straight")
    agg = aggregate(pp)
    nc = correct_nozzle_contact(agg.T_world_gap, agg.corners_world, 8.0)
    assert np.all(nc.roll_deg == 0.0) and np.allclose(nc.seepage_before_mm, 0.0)


def test_the_correction_s_heights_and_clearances_are_those_of_the_clearance_model_at_its_rolls():
    from bimadapt.plan.tool import _rest_height, section_corners, top_directions

    pp, _ = specimen_profiles("roll")
    agg = aggregate(pp)
    nc = correct_nozzle_contact(agg.T_world_gap, agg.corners_world, 8.0)
    sec = section_corners(agg.T_world_gap, agg.corners_world)
    phi = np.radians(nc.roll_deg)
    h = _rest_height(sec, 4.0, phi, top_directions(sec))
    np.testing.assert_array_equal(nc.height_mm, np.where(nc.covered, h, 0.0))
    np.testing.assert_array_equal(nc.seepage_after_mm, nozzle_clearance(sec, 8.0, nc.roll_deg).seepage)
    np.testing.assert_array_equal(nc.seepage_before_mm, nozzle_clearance(sec, 8.0).seepage)
    commanded = nozzle_clearance(sec, 8.0, 0.0, 0.0)
    np.testing.assert_array_equal(nc.interference_before_mm, np.maximum(commanded.interference, 0.0))
