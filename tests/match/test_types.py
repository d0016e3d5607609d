import numpy as np
import pytest

from bimadapt.match.types import Pose2D, SearchWindow, check_model, check_points, correction_to_pose, rot2


def test_a_positive_angle_turns_x_towards_z():
    assert np.allclose(rot2(90.0) @ [1.0, 0.0], [0.0, 1.0])


def test_the_4x4_pose_is_a_rotation_of_minus_theta_about_y():
    from bimadapt.frames import rot_y

    T = Pose2D(3.0, -2.0, 30.0).matrix4()
    assert np.allclose(T[:3, :3], rot_y(-30.0))
    p = np.array([5.0, 7.0])
    assert np.allclose((T @ [p[0], 0.0, p[1], 1.0])[[0, 2]], Pose2D(3.0, -2.0, 30.0).apply(p[None])[0])


def test_composing_a_pose_with_its_inverse_gives_the_identity(rng):
    for _ in range(10):
        P = Pose2D(*rng.normal(0, 10, 2), rng.normal(0, 30))
        I = P.compose(P.inverse())
        assert np.allclose(I.as_array(), 0.0, atol=1e-9)
        pts = rng.normal(0, 100, (5, 2))
        assert np.allclose(P.compose(P).apply(pts), P.apply(P.apply(pts)))


def test_a_correction_maps_the_model_onto_the_data(rng):
    c = np.array([10.0, 500.0])
    phi, tau = 2.5, np.array([1.5, -0.7])
    model_pts = rng.normal(0, 50, (8, 2)) + c
    pose = correction_to_pose(phi, tau, c)
    data = pose.apply(model_pts)
    # the correction takes the data back into the model
    back = (data - c) @ rot2(phi).T + c + tau
    assert np.allclose(back, model_pts)


def test_rejecting_a_profile_with_nan_points():
    with pytest.raises(ValueError, match="points"):
        check_points(np.array([[0.0, 1.0], [np.nan, 2.0]]))


def test_rejecting_a_profile_of_the_wrong_shape():
    with pytest.raises(ValueError, match=r"\(n, 2\)"):
        check_points(np.zeros((4, 3)))


def test_rejecting_a_model_polyline_with_one_vertex():
    with pytest.raises(ValueError, match="model"):
        check_model({"A": [np.zeros((1, 2))]})


def test_rejecting_a_negative_window():
    with pytest.raises(ValueError, match="x_mm"):
        SearchWindow(-1.0, 1.0, 1.0)


def test_batched_poses_move_points_and_covariances_as_one_at_a_time(rng):
    from bimadapt.match.types import apply_poses, point_covariance

    poses = np.column_stack([rng.normal(0, 5, 20), rng.normal(0, 5, 20), rng.normal(0, 10, 20)])
    pts = rng.normal(0, 100, (20, 2))
    A = rng.normal(0, 0.1, (20, 3, 3))
    covs = A @ np.transpose(A, (0, 2, 1))
    img, cc = apply_poses(poses, pts, covs)
    for i in range(20):
        p = Pose2D(*poses[i])
        assert np.allclose(img[i], p.apply(pts[i])[0])
        Rp = p.R @ pts[i]  # first order: d(R p + t) = (dx, dz) + dtheta (rad) * perp(R p)
        J = np.array([[1.0, 0.0, -Rp[1] * np.pi / 180.0], [0.0, 1.0, Rp[0] * np.pi / 180.0]])
        assert np.allclose(cc[i], J @ covs[i] @ J.T)
        assert np.allclose(point_covariance(p, covs[i], pts[i]), cc[i])
