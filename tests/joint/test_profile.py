"""Per-profile joint geometry (seed eqs 4.1-4.14) on hand-computed profiles."""

import math

import numpy as np
import pytest
from helpers_poses import random_pose

from bimadapt.errors import MetadataError
from bimadapt.joint.profile import FillProfile, profile_geometry

RECT = np.array([[-2.0, 0.0], [-2.0, -15.0], [2.0, 0.0], [2.0, -15.0]])  # the designed specimen gap
TRAP = np.array([[-2.0, 0.0], [-3.0, -10.0], [2.0, 0.0], [3.0, -10.0]])  # widening downwards


def rot2(deg):
    a = math.radians(deg)
    return np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])


def test_a_rectangular_gap_gives_every_quantity_of_eqs_4_1_to_4_14():
    g = profile_geometry(RECT)
    np.testing.assert_allclose(g.t, [4.0, 0.0])  # 4.1
    np.testing.assert_allclose(g.t_hat, [1.0, 0.0])  # 4.3
    np.testing.assert_allclose(g.n_hat, [0.0, 1.0])  # 4.4
    np.testing.assert_allclose(g.centre, [0.0, 0.0])  # 4.6
    assert g.width_opening == pytest.approx(4.0)  # 4.7
    assert g.w_fill_upper == pytest.approx(4.0)  # 4.8
    assert g.d_fill == pytest.approx(2.0)  # 4.9, R = 0.5
    np.testing.assert_allclose(g.v_leg_l, [0.0, -15.0])  # 4.10
    np.testing.assert_allclose(g.v_leg_r, [0.0, -15.0])
    np.testing.assert_allclose(g.v_leg_l_depth, [0.0, -2.0], atol=1e-12)  # 4.11
    np.testing.assert_allclose(g.v_fill_lower, [4.0, 0.0], atol=1e-12)  # 4.12
    assert g.w_fill_lower == pytest.approx(4.0)  # 4.13
    assert g.area == pytest.approx(8.0)  # 4.14
    np.testing.assert_allclose(g.lower_l, [-2.0, -2.0], atol=1e-12)
    np.testing.assert_allclose(g.lower_r, [2.0, -2.0], atol=1e-12)


def test_a_trapezoidal_gap_scales_the_legs_to_the_fill_depth():
    g = profile_geometry(TRAP)
    # leg direction (-1, -10)/sqrt(101); eq 4.11 scales it to a vertical drop of d = 2
    np.testing.assert_allclose(g.v_leg_l_depth, [-0.2, -2.0], atol=1e-12)
    np.testing.assert_allclose(g.v_leg_r_depth, [0.2, -2.0], atol=1e-12)
    np.testing.assert_allclose(g.v_fill_lower, [4.4, 0.0], atol=1e-12)
    assert g.w_fill_lower == pytest.approx(4.4)
    assert g.area == pytest.approx(2.0 * (4.0 + 4.4) / 2.0)


def test_a_tilted_gap_rotates_the_frame_but_keeps_width_and_area():
    R, c = rot2(30.0), np.array([5.0, -7.0])
    g = profile_geometry(TRAP @ R.T + c)
    np.testing.assert_allclose(g.t_hat, R @ [1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(g.n_hat, R @ [0.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(g.centre, c, atol=1e-12)
    assert g.width_opening == pytest.approx(4.0)
    assert g.area == pytest.approx(8.4)


def test_a_stepped_gap_measures_the_slanted_opening():
    # p3 one unit higher than p1: opening width sqrt(17), normal tilted back by atan(1/4)
    c = np.array([[-2.0, 0.0], [-2.0, -15.0], [2.0, 1.0], [2.0, -14.0]])
    g = profile_geometry(c)
    w = math.sqrt(17.0)
    assert g.width_opening == pytest.approx(w)
    np.testing.assert_allclose(g.n_hat, [-1.0 / w, 4.0 / w])
    # vertical legs: cos(leg, n) = -4/w, so each depth leg is d / (4/w) long
    d = 0.5 * w
    np.testing.assert_allclose(g.v_leg_l_depth, [0.0, -d * w / 4.0])
    assert g.w_fill_lower == pytest.approx(w)  # the legs are parallel: a parallelogram
    assert g.area == pytest.approx(d * w)


def test_3d_corners_with_the_sensing_normal_match_the_2d_result(rng):
    T = random_pose(rng, 500.0)
    c2 = TRAP @ rot2(-12.0).T
    c3 = np.column_stack([c2, np.zeros(4)]) @ T[:3, :3].T + T[:3, 3]
    g2 = profile_geometry(c2)
    g3 = profile_geometry(c3, sense_normal=T[:3, 2])  # eq 4.5 with the plane's normal (its z)
    R2 = T[:3, :2]
    np.testing.assert_allclose(g3.n_hat, R2 @ g2.n_hat, atol=1e-12)
    np.testing.assert_allclose(g3.v_fill_lower, R2 @ g2.v_fill_lower, atol=1e-9)
    np.testing.assert_allclose(g3.centre, R2 @ g2.centre + T[:3, 3], atol=1e-9)
    assert g3.area == pytest.approx(float(g2.area), abs=1e-9)


def test_the_specimen_frame_normal_points_to_the_fill_side():
    s = 37.0
    c = np.array([[s, -2.0, 0.0], [s, -2.0, -15.0], [s, 2.0, 0.0], [s, 2.0, -15.0]])
    g = profile_geometry(c, sense_normal=[1.0, 0.0, 0.0])
    np.testing.assert_allclose(g.n_hat, [0.0, 0.0, 1.0])
    assert g.area == pytest.approx(8.0)


def test_a_batch_of_profiles_equals_profiles_one_at_a_time(rng):
    batch = np.stack([RECT @ rot2(a).T + rng.normal(0, 0.3, (4, 2)) for a in rng.uniform(-40, 40, 25)])
    g = profile_geometry(batch, depth_to_width=0.7)
    assert g.area.shape == (25,) and g.n_hat.shape == (25, 2)
    for i in range(25):
        one = profile_geometry(batch[i], depth_to_width=0.7)
        assert g.area[i] == pytest.approx(float(one.area), rel=1e-14)
        np.testing.assert_allclose(g.lower_r[i], one.lower_r, rtol=1e-14)


def test_the_depth_to_width_ratio_sets_the_fill_depth():
    g = profile_geometry(RECT, profile=FillProfile(depth_to_width=1.0))
    assert g.d_fill == pytest.approx(4.0) and g.area == pytest.approx(16.0)


def test_a_recessed_fill_is_the_flush_trapezoid_lowered_by_the_recess():
    g = profile_geometry(TRAP, profile=FillProfile("recessed", recess_mm=1.0))
    np.testing.assert_allclose(g.upper_l, [-2.1, -1.0], atol=1e-12)
    assert g.w_fill_upper == pytest.approx(4.2)
    assert g.d_fill == pytest.approx(2.1)
    assert g.w_fill_lower == pytest.approx(4.2 + 2 * 0.21)
    assert g.area == pytest.approx(2.1 * (4.2 + 4.62) / 2.0)


def test_concave_and_convex_fills_take_off_and_add_the_arc_segment():
    sag = 0.1 * 4.0
    radius = (4.0 + sag**2) / (2 * sag)
    x = np.linspace(-2.0, 2.0, 200001)
    y = np.sqrt(radius**2 - x**2) - (radius - sag)
    segment = float(np.sum((y[1:] + y[:-1]) * np.diff(x)) / 2.0)  # trapezoid-rule integral of the arc
    concave = profile_geometry(RECT, profile=FillProfile("concave")).area
    convex = profile_geometry(RECT, profile=FillProfile("convex")).area
    assert concave == pytest.approx(8.0 - segment, abs=1e-8)
    assert convex == pytest.approx(8.0 + segment, abs=1e-8)


def test_rejecting_an_unknown_fill_profile():
    with pytest.raises(MetadataError, match="fill profile 'beaded'"):
        FillProfile("beaded")


def test_rejecting_a_profile_with_nan_points():
    bad = RECT.copy()
    bad[2, 0] = np.nan
    with pytest.raises(ValueError, match="corners"):
        profile_geometry(bad)


@pytest.mark.parametrize("shape", [(3, 2), (4, 4), (2, 4, 1), (4,)])
def test_rejecting_corners_of_the_wrong_shape(shape):
    with pytest.raises(ValueError, match="corners"):
        profile_geometry(np.zeros(shape))


def test_3d_corners_need_the_sensing_normal_and_2d_corners_refuse_it():
    with pytest.raises(ValueError, match="sense_normal"):
        profile_geometry(np.zeros((4, 3)) + np.arange(4)[:, None])
    with pytest.raises(ValueError, match="sense_normal"):
        profile_geometry(RECT, sense_normal=[0, 0, 1])


def test_a_closed_gap_gives_nan_rather_than_a_fill():
    closed = np.array([[0.0, 0.0], [0.0, -15.0], [0.0, 0.0], [0.0, -15.0]])
    g = profile_geometry(np.stack([closed, RECT]))
    assert np.isnan(g.area[0]) and g.area[1] == pytest.approx(8.0)
