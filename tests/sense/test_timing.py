"""Pose look-up by timestamp, checked against analytically known motions."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from helpers_poses import random_pose, random_poses

from bimadapt.errors import ScanFileError
from bimadapt.frames import geodesic_deg, rot_z
from bimadapt.sense.scanfile import Scan
from bimadapt.sense.timing import interpolate_poses, se3_exp, se3_log, with_stream_poses


def screw(t, omega_deg_s=30.0, pitch_mm_s=5.0, centre=(100.0, -50.0, 0.0)):
    """(len(t), 4, 4): a frame turning about the world z axis through ``centre`` while rising."""
    T = np.repeat(np.eye(4)[None], len(t), axis=0)
    c = np.asarray(centre)
    p0 = np.array([400.0, 0.0, 200.0])
    for k, tk in enumerate(t):
        R = rot_z(omega_deg_s * tk)
        T[k, :3, :3] = R
        T[k, :3, 3] = c + R @ (p0 - c) + [0, 0, pitch_mm_s * tk]
    return T


def spin_and_slide(t, omega_deg_s=40.0, v=(120.0, -30.0, 10.0)):
    """Rotation at constant rate about the frame's own origin, origin moving at constant velocity."""
    T = np.repeat(np.eye(4)[None], len(t), axis=0)
    axis = np.array([1.0, 2.0, 2.0]) / 3.0
    T[:, :3, :3] = Rotation.from_rotvec(np.radians(omega_deg_s) * t[:, None] * axis).as_matrix()
    T[:, :3, 3] = np.array([10.0, 20.0, 30.0]) + t[:, None] * np.asarray(v)
    return T


def pose_error(A, B):
    dp = np.linalg.norm(A[:, :3, 3] - B[:, :3, 3], axis=1).max()
    rel = np.einsum("kji,kjl->kil", A[:, :3, :3], B[:, :3, :3])
    da = np.degrees(Rotation.from_matrix(rel).magnitude()).max()  # arccos-free, exact near 0
    return dp, da


STREAM_T = np.linspace(0.0, 2.0, 25)  # pose stream at 12 Hz
PROFILE_T = np.sort(np.random.default_rng(0).uniform(0.1, 1.9, 200))  # profiles at their own times


def test_se3_interpolation_reproduces_a_screw_motion_exactly():
    got = interpolate_poses(STREAM_T, screw(STREAM_T), PROFILE_T, method="se3")
    dp, da = pose_error(got, screw(PROFILE_T))
    assert dp < 1e-9 and da < 1e-9


def test_slerp_interpolation_cuts_the_chord_of_a_turntable_motion():
    got = interpolate_poses(STREAM_T, screw(STREAM_T), PROFILE_T, method="slerp")
    dp, da = pose_error(got, screw(PROFILE_T))
    assert da < 1e-9  # rotation about a fixed axis at constant rate: slerp is exact
    # a chord of a 400 mm radius arc over 2.5 deg sags by r (1 - cos(1.25 deg)) = 0.095 mm
    assert 0.05 < dp < 0.12


def test_slerp_interpolation_reproduces_a_spin_with_a_straight_slide_exactly():
    got = interpolate_poses(STREAM_T, spin_and_slide(STREAM_T), PROFILE_T, method="slerp")
    dp, da = pose_error(got, spin_and_slide(PROFILE_T))
    assert dp < 1e-9 and da < 1e-9
    se3 = interpolate_poses(STREAM_T, spin_and_slide(STREAM_T), PROFILE_T, method="se3")
    assert pose_error(se3, spin_and_slide(PROFILE_T))[0] > 1e-3  # not a screw: the geodesic bows


def test_latency_shifts_the_look_up_time():
    v = np.array([100.0, 0.0, -20.0])
    stream = np.repeat(np.eye(4)[None], len(STREAM_T), axis=0)
    stream[:, :3, 3] = STREAM_T[:, None] * v
    for method in ("slerp", "se3"):
        got = interpolate_poses(STREAM_T, stream, PROFILE_T, latency_s=0.05, method=method)
        np.testing.assert_allclose(got[:, :3, 3], (PROFILE_T + 0.05)[:, None] * v, atol=1e-9)
        got = interpolate_poses(STREAM_T, stream, PROFILE_T, latency_s=-0.08, method=method)
        np.testing.assert_allclose(got[:, :3, 3], (PROFILE_T - 0.08)[:, None] * v, atol=1e-9)


def test_a_stamp_on_a_stream_sample_returns_that_pose_bit_for_bit():
    stream = random_poses(np.random.default_rng(1), len(STREAM_T), 100.0)
    for method in ("slerp", "se3"):
        got = interpolate_poses(STREAM_T, stream, STREAM_T, method=method)
        assert np.array_equal(got, stream)


def test_rejecting_profile_stamps_outside_the_pose_stream_names_the_profile():
    stream = screw(STREAM_T)
    stamps = np.array([0.5, 1.0, 2.5, 3.0])
    with pytest.raises(ScanFileError, match=r"profile 2: stamp 2.5 s .*outside the pose stream \[0.0, 2.0\].*2 of 4"):
        interpolate_poses(STREAM_T, stream, stamps)
    with pytest.raises(ScanFileError, match="profile 0"):
        interpolate_poses(STREAM_T, stream, np.array([0.0, 1.0]), latency_s=-0.001)


def test_rejecting_a_pose_stream_that_does_not_advance_in_time():
    t = STREAM_T.copy()
    t[5] = t[4]
    with pytest.raises(ValueError, match="stream_stamps: not strictly increasing at sample 5"):
        interpolate_poses(t, screw(STREAM_T), PROFILE_T)
    with pytest.raises(ValueError, match="stream_poses"):
        interpolate_poses(STREAM_T, screw(STREAM_T)[:-1], PROFILE_T)
    bad = screw(STREAM_T)
    bad[3, :3, :3] *= 2
    with pytest.raises(ValueError, match="sample 3 is not a rigid"):
        interpolate_poses(STREAM_T, bad, PROFILE_T)
    with pytest.raises(ValueError, match="method"):
        interpolate_poses(STREAM_T, screw(STREAM_T), PROFILE_T, method="linear")


def test_se3_log_and_exp_are_inverse_for_large_and_tiny_rotations():
    rng = np.random.default_rng(2)
    T = random_poses(rng, 200, 500.0)
    T = T[Rotation.from_matrix(T[:, :3, :3]).magnitude() < np.pi - 1e-3]
    back = se3_exp(se3_log(T))
    np.testing.assert_allclose(back, T, atol=1e-9)
    small = np.repeat(np.eye(4)[None], 4, axis=0)
    for k, ang in enumerate((0.0, 1e-9, 1e-5, 2e-3)):
        small[k, :3, :3] = Rotation.from_rotvec([ang, -ang, 0.5 * ang]).as_matrix()
        small[k, :3, 3] = [300.0, -20.0, 5.0]
    np.testing.assert_allclose(se3_exp(se3_log(small)), small, atol=1e-12)


def test_replacing_the_poses_of_a_scan_from_a_pose_stream():
    rng = np.random.default_rng(3)
    P = 5
    scan = Scan(random_poses(rng, P), rng.uniform(0, 1, (P * 3, 2)), np.arange(0, 3 * P + 1, 3), stamps=np.linspace(0.2, 1.2, P))
    out = with_stream_poses(scan, STREAM_T, screw(STREAM_T), latency_s=0.01, method="se3")
    np.testing.assert_allclose(out.poses, screw(scan.stamps + 0.01), atol=1e-9)
    assert out.meta["timing"] == {"latency_s": 0.01, "method": "se3"} and np.array_equal(out.points, scan.points)
    nostamps = Scan(scan.poses, scan.points, scan.offsets)
    with pytest.raises(ScanFileError, match="no profile stamps"):
        with_stream_poses(nostamps, STREAM_T, screw(STREAM_T))


def test_interpolating_a_random_stream_stays_between_its_neighbours():
    rng = np.random.default_rng(4)
    base = random_pose(rng)
    stream = np.repeat(base[None], len(STREAM_T), axis=0)
    for k in range(len(STREAM_T)):
        stream[k] = stream[k] @ random_pose(rng, 1.0) if k else stream[k]
    for method in ("slerp", "se3"):
        got = interpolate_poses(STREAM_T, stream, PROFILE_T, method=method)
        k = np.searchsorted(STREAM_T, PROFILE_T) - 1
        for q, i in enumerate(k):
            a = geodesic_deg(stream[i, :3, :3], stream[i + 1, :3, :3])
            assert geodesic_deg(stream[i, :3, :3], got[q, :3, :3]) <= a + 1e-9
            assert geodesic_deg(stream[i + 1, :3, :3], got[q, :3, :3]) <= a + 1e-9
