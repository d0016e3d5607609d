"""bimadapt.geometry.inplane: in-plane poses against their homogeneous matrices and finite differences."""

import numpy as np
import pytest

from bimadapt.geometry.inplane import Pose2D, apply_poses, fit_rigid_2d, rot2, rot2_batch, rot2_batch_rad


def random_pose(rng):
    return Pose2D(*rng.uniform(-50, 50, 2), rng.uniform(-180, 180))


@pytest.mark.parametrize("seed", range(10))
def test_apply_compose_inverse_agree_with_the_matrices(seed):
    rng = np.random.default_rng(seed)
    a, b = random_pose(rng), random_pose(rng)
    p = rng.uniform(-100, 100, (7, 2))
    h = np.column_stack([p, np.ones(7)])
    np.testing.assert_allclose(a.apply(p), (h @ a.matrix3().T)[:, :2], atol=1e-9)
    np.testing.assert_allclose(a.compose(b).matrix3(), a.matrix3() @ b.matrix3(), atol=1e-9)
    np.testing.assert_allclose(a.inverse().apply(a.apply(p)), p, atol=1e-9)
    # the sensor-frame matrix moves [x, 0, z] like the in-plane pose moves (x, z)
    q = np.column_stack([p[:, 0], np.zeros(7), p[:, 1], np.ones(7)]) @ a.matrix4().T
    np.testing.assert_allclose(q[:, [0, 2]], a.apply(p), atol=1e-9)
    assert np.allclose(q[:, 1], 0)


def test_batched_rotations_and_images_match_the_single_pose():
    rng = np.random.default_rng(3)
    poses = [random_pose(rng) for _ in range(6)]
    th = np.array([p.theta for p in poses])
    np.testing.assert_allclose(rot2_batch(th), np.stack([rot2(t) for t in th]), atol=1e-15)
    np.testing.assert_array_equal(rot2_batch_rad(np.radians(th)), rot2_batch(th))
    pts = rng.uniform(-80, 80, (6, 2))
    img, cov = apply_poses(np.stack([p.as_array() for p in poses]), pts)
    assert cov is None
    np.testing.assert_allclose(img, np.vstack([p.apply(q) for p, q in zip(poses, pts)]), atol=1e-9)


def test_the_image_covariance_is_the_first_order_propagation():
    rng = np.random.default_rng(5)
    f, p = np.array([3.0, -2.0, 25.0]), np.array([40.0, 12.0])
    A = rng.normal(size=(3, 3))
    C = A @ A.T
    _, got = apply_poses(f, p, C)
    J = np.empty((2, 3))
    for j in range(3):  # central differences of the image in x, z and theta (deg)
        d = np.zeros(3)
        d[j] = 1e-6
        J[:, j] = (apply_poses(f + d, p)[0] - apply_poses(f - d, p)[0]) / 2e-6
    np.testing.assert_allclose(got, J @ C @ J.T, rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("seed", range(5))
def test_the_rigid_fit_recovers_a_pose(seed):
    rng = np.random.default_rng(seed)
    truth = random_pose(rng)
    src = rng.uniform(-30, 30, (int(rng.integers(2, 9)), 2))
    got = fit_rigid_2d(src, truth.apply(src))
    np.testing.assert_allclose(got[:2], [truth.x, truth.z], atol=1e-9)
    assert (got[2] - truth.theta + 180) % 360 - 180 == pytest.approx(0, abs=1e-9)


def test_posed_segments_move_both_ends_by_the_pose(rng):
    from bimadapt.geometry.inplane import posed_segments

    segs = rng.normal(size=(7, 4)) * 50
    pose = Pose2D(3.0, -2.0, 25.0)
    out = posed_segments(segs, pose)
    np.testing.assert_array_equal(out[:, :2], pose.apply(segs[:, :2]))
    np.testing.assert_array_equal(out[:, 2:], pose.apply(segs[:, 2:]))
    assert out.flags.c_contiguous and posed_segments(np.zeros((0, 4)), pose).shape == (0, 4)
