"""The 3D transformation of a profile's gap opening (seed eqs 4.15-4.28)."""

import numpy as np
import pytest

from bimadapt.frames import euler_xyz_to_matrix
from bimadapt.joint.profile import profile_geometry
from bimadapt.plan.profile3d import euler_xyz, gap_pose, pose_vector, profile_gap_poses, rotation_2d, rotation_3d


def test_eq_4_16_lifts_the_sensor_plane_tangent_and_normal_into_3d():
    c, s = np.cos(np.radians(30)), np.sin(np.radians(30))
    R = rotation_2d([c, s], [-s, c])
    np.testing.assert_allclose(R, [[c, -s, 0], [s, c, 0], [0, 0, 1]])
    assert np.linalg.det(R) == pytest.approx(1.0)


def test_eq_4_17_stacks_tangent_normal_and_sensing_plane_normal_as_columns():
    R = rotation_3d([0, 1, 0], [0, 0, 1], [1, 0, 0])
    np.testing.assert_array_equal(R, [[0, 0, 1], [1, 0, 0], [0, 1, 0]])
    np.testing.assert_allclose(R @ R.T, np.eye(3))


def test_eq_4_18_places_the_rotation_at_the_gap_centre():
    T = gap_pose(np.eye(3), [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(T, [[1, 0, 0, 1], [0, 1, 0, 2], [0, 0, 1, 3], [0, 0, 0, 1]])
    assert gap_pose(np.repeat(np.eye(3)[None], 5, 0), np.zeros((5, 3))).shape == (5, 4, 4)


@pytest.mark.parametrize("angles", [(10.0, 20.0, 30.0), (-170.0, 45.0, 120.0), (5.0, -80.0, -60.0)])
def test_eqs_4_19_to_4_21_recover_regular_fixed_axis_angles(angles):
    np.testing.assert_allclose(euler_xyz(euler_xyz_to_matrix(*angles)), angles, atol=1e-9)


@pytest.mark.parametrize("rx", [-150.0, -30.0, 0.0, 25.0, 170.0])
def test_eqs_4_22_to_4_24_at_rot_y_plus_90(rx):
    R = euler_xyz_to_matrix(rx, 90.0, 0.0)
    np.testing.assert_allclose(euler_xyz(R), [rx, 90.0, 0.0], atol=1e-9)


@pytest.mark.parametrize("rx", [-150.0, -30.0, 25.0, 170.0])
def test_the_corrected_eq_4_25_at_rot_y_minus_90_and_the_seed_sign_error(rx):
    R = euler_xyz_to_matrix(rx, -90.0, 0.0)
    np.testing.assert_allclose(euler_xyz(R), [rx, -90.0, 0.0], atol=1e-9)
    seed_rx = np.degrees(np.arctan2(R[0, 1], R[1, 1]))  # eq 4.25 as printed
    assert seed_rx == pytest.approx(-rx)


def test_singular_angles_rebuild_the_same_matrix_even_with_a_yaw():
    for ry in (90.0, -90.0):
        R = euler_xyz_to_matrix(40.0, ry, 25.0)
        np.testing.assert_allclose(euler_xyz_to_matrix(*euler_xyz(R)), R, atol=1e-9)


def test_eq_4_28_pose_vector_of_the_designed_specimen_gap():
    T = gap_pose(rotation_3d([0, 1, 0], [0, 0, 1], [1, 0, 0]), [10.0, 0.0, 0.0])
    np.testing.assert_allclose(pose_vector(T), [10, 0, 0, 90, 0, 90], atol=1e-12)
    assert pose_vector(np.repeat(T[None], 3, 0)).shape == (3, 6)


def test_profile_gap_poses_of_3d_corners_are_right_handed_gap_frames():
    # specimen design at s = 4: p1 at y = -2, p3 at y = +2, corners 15 mm deep, scan plane normal +x
    c = np.array([[[4, -2, 0], [4, -2, -15], [4, 2, 0], [4, 2, -15]]], float)
    T = profile_gap_poses(profile_geometry(c, sense_normal=[1, 0, 0]), [1, 0, 0])
    np.testing.assert_allclose(T[0], [[0, 0, 1, 4], [1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 0, 1]], atol=1e-12)


def test_rejecting_vectors_of_the_wrong_shape():
    with pytest.raises(ValueError, match="t_hat"):
        rotation_3d([1, 0], [0, 1, 0], [0, 0, 1])
    with pytest.raises(ValueError, match="R"):
        euler_xyz(np.eye(4))
