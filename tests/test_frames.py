"""frames: the rotation vector's matrix and the small pose built from it, against Rodrigues' formula."""

import numpy as np

from bimadapt.frames import invert, is_rigid, rotvec_matrix, small_pose


def _rodrigues(w):
    th = np.linalg.norm(w)
    if th == 0:
        return np.eye(3)
    k = w / th
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(th) * K + (1 - np.cos(th)) * K @ K


def test_a_rotation_vectors_matrix_is_rodrigues_formula_batched_or_not(rng):
    w = rng.normal(size=(50, 3)) * rng.uniform(0, 3, size=(50, 1))
    w[0] = 0.0
    R = rotvec_matrix(w)
    assert R.shape == (50, 3, 3)
    np.testing.assert_allclose(R, np.stack([_rodrigues(v) for v in w]), atol=1e-12)
    np.testing.assert_allclose(rotvec_matrix(w[3]), R[3], atol=0)
    np.testing.assert_allclose(rotvec_matrix([0, 0, np.pi / 2]) @ [1, 0, 0], [0, 1, 0], atol=1e-15)


def test_a_small_pose_rotates_then_translates(rng):
    w, t = rng.normal(size=3) * 0.01, rng.normal(size=3)
    T = small_pose(w, t)
    assert is_rigid(T)
    np.testing.assert_allclose(T[:3, :3], _rodrigues(w), atol=1e-14)
    np.testing.assert_allclose(T[:3, 3], t, atol=0)
    np.testing.assert_allclose(invert(T) @ T, np.eye(4), atol=1e-14)
