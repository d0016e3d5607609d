"""The aggregated profile level (seed 4.3.5.2, eqs 4.29-4.36): outliers, smoothing, spline, frames."""

import numpy as np
import pytest
from plan_helpers import position_errors, specimen_profiles

from bimadapt.frames import geodesic_deg
from bimadapt.plan.aggregate import (
    AggregateOptions,
    HampelOptions,
    SmoothingOptions,
    aggregate,
    aggregated_frames,
    gradients,
    hampel,
    smooth,
)
from bimadapt.plan.perceived import PerceivedProfiles


def naive_hampel(x, window, n_sigma):
    out = np.zeros(len(x), bool)
    h = window // 2
    for i in range(len(x)):
        w = x[max(0, i - h):i + h + 1]
        med = np.median(w)
        out[i] = abs(x[i] - med) > n_sigma * 1.4826 * np.median(np.abs(w - med))
    return out


def test_eqs_4_30_to_4_32_central_inside_one_sided_at_the_ends():
    p = np.array([[0, 0, 0], [1, 0, 0], [3, 1, 0], [6, 1, 2]], float)
    np.testing.assert_allclose(gradients(p), [[1, 0, 0], [1.5, 0.5, 0], [2.5, 0.5, 1], [3, 0, 2]])


def test_eqs_4_33_to_4_36_frame_of_a_hand_computed_case():
    # path along +x, tangent t tilted out of the plane normal to g: n = g x t is normalised
    T = aggregated_frames([[1.0, 2.0, 3.0]], [[2.0, 0.0, 0.0]], [[0.1, 1.0, 0.0]])[0]
    np.testing.assert_allclose(T[:3, 2], [1, 0, 0])  # g
    np.testing.assert_allclose(T[:3, 1], [0, 0, 1])  # n = g x t
    np.testing.assert_allclose(T[:3, 0], [0, 1, 0])  # third = n x g
    np.testing.assert_allclose(T[:3, 3], [1, 2, 3])
    np.testing.assert_allclose(T[3], [0, 0, 0, 1])


def test_hampel_removes_an_injected_outlier(rng):
    x = np.sin(np.linspace(0, 3, 51)) + rng.normal(0, 0.01, 51)
    x[17] += 0.5
    flags = hampel(x, 7, 3.0, sigma_floor=0.01)
    assert flags[17] and flags.sum() == 1


def test_hampel_fast_path_matches_the_naive_reference(rng):
    x = rng.normal(size=80)
    x[[3, 40, 77]] += 6.0
    np.testing.assert_array_equal(hampel(x, 7, 3.0), naive_hampel(x, 7, 3.0))
    np.testing.assert_array_equal(hampel(x, 5, 2.0), naive_hampel(x, 5, 2.0))


def test_the_detrended_hampel_leaves_a_steep_smooth_joint_alone_and_finds_outliers_at_its_ends():
    s = np.arange(51) * 2.0
    x = 0.7 * s / 2.0 + 0.002 * (s - 50.0) ** 2  # ~0.7 mm per profile and curving
    from bimadapt.plan.aggregate import hampel_detrended

    assert not hampel_detrended(s, x, 7, 3.0, sigma_floor=0.01).any()
    y = x.copy()
    y[[0, 25, 50]] += 1.0  # outliers at both ends and inside
    assert np.flatnonzero(hampel_detrended(s, y, 7, 3.0, sigma_floor=0.01)).tolist() == [0, 25, 50]


def test_the_detrended_hampel_flags_about_one_percent_of_pure_noise(rng):
    from bimadapt.plan.aggregate import hampel_detrended

    x = rng.normal(size=5000)
    assert hampel_detrended(np.arange(5000.0), x, 7, 3.0).mean() < 0.02


def test_hampel_window_statistics_skip_invalid_samples():
    x = np.zeros(21)
    x[10] = 100.0  # invalid and huge: it must neither be flagged nor spoil its neighbours
    valid = np.ones(21, bool)
    valid[10] = False
    x[12] = 1.0
    flags = hampel(x, 7, 3.0, sigma_floor=0.1, valid=valid)
    assert not flags[10] and flags[12] and flags.sum() == 1


def test_moving_averages_by_hand():
    x = np.array([0.0, 3.0, 6.0, 3.0, 0.0])
    np.testing.assert_allclose(smooth(x, SmoothingOptions("moving", 3)), [0, 1.5, 3, 4, 3])
    np.testing.assert_allclose(smooth(x, SmoothingOptions("central", 3)), [0, 3, 4, 3, 0])


def test_savitzky_golay_quadratic_keeps_a_parabola_exactly():
    s = np.linspace(-5, 5, 21)
    x = 0.3 * s**2 - s + 2
    np.testing.assert_allclose(smooth(x, SmoothingOptions("savgol", 9, 2)), x, atol=1e-12)
    assert not np.allclose(smooth(x, SmoothingOptions("central", 9)), x)


def test_rejecting_an_even_window_for_the_central_filters():
    with pytest.raises(ValueError, match="odd"):
        SmoothingOptions("savgol", 8)
    with pytest.raises(ValueError, match="odd"):
        HampelOptions(window=6)


def test_noise_free_straight_joint_aggregates_to_the_design():
    pp, truth = specimen_profiles("straight")
    agg = aggregate(pp)
    np.testing.assert_allclose(agg.T_world_gap, truth.T_world_gap, atol=1e-9)
    np.testing.assert_allclose(agg.geometry.area, 8.0)
    assert not agg.outliers.any() and not agg.filled.any()


@pytest.mark.parametrize("method", ["savgol", "central", "moving"])
def test_smoothing_brings_noisy_corners_below_the_per_profile_error(rng, method):
    pp, truth = specimen_profiles("straight", noise_mm=0.05, rng=rng)
    raw = aggregate(pp, AggregateOptions(hampel=HampelOptions(enabled=False), smoothing=SmoothingOptions("none")))
    sm = aggregate(pp, AggregateOptions(smoothing=SmoothingOptions(method, 9)))
    e_raw = position_errors(raw.T_world_gap, truth.T_world_gap).mean()
    e_sm = position_errors(sm.T_world_gap, truth.T_world_gap).mean()
    c_raw = np.abs(raw.corners_world - truth.corners).mean()
    c_sm = np.abs(sm.corners_world - truth.corners).mean()
    assert e_sm < 0.7 * e_raw and c_sm < 0.7 * c_raw


@pytest.mark.parametrize("name", ["left-right", "up-down", "roll", "narrow-wide"])
def test_the_default_smoothing_beats_the_per_profile_corners_on_every_wavy_specimen(rng, name):
    pp, truth = specimen_profiles(name, noise_mm=0.05, rng=rng)
    agg = aggregate(pp)
    assert np.abs(agg.corners_world - truth.corners).mean() < 0.7 * np.abs(pp.corners_world() - truth.corners).mean()


def test_savgol_follows_the_left_right_wave_better_than_the_central_average(rng):
    pp, truth = specimen_profiles("left-right", noise_mm=0.02, rng=rng)
    err = {}
    for m in ("savgol", "central"):
        agg = aggregate(pp, AggregateOptions(smoothing=SmoothingOptions(m, 9)))
        err[m] = position_errors(agg.T_world_gap, truth.T_world_gap).mean()
    assert err["savgol"] < err["central"]


def test_an_injected_pose_outlier_is_replaced_before_smoothing(rng):
    pp, truth = specimen_profiles("left-right", noise_mm=0.01, rng=rng)
    poses = pp.poses.copy()
    poses[20, 1, 0] += 8.0  # workpiece B shifted 8 mm sideways in profile 20 (on the wave's flank)
    bad = PerceivedProfiles(pp.T_world_sensor, pp.design_corners, poses, sigmas=pp.sigmas, stations_mm=pp.stations_mm)
    agg = aggregate(bad)
    assert agg.outliers[20, 1] and not agg.outliers[20, 0]
    assert np.abs(agg.corners_world[20, 2] - truth.corners[20, 2]).max() < 0.1


def test_frames_are_orthonormal_and_c1_in_orientation_on_a_noisy_sinusoidal_joint(rng):
    pp, _ = specimen_profiles("left-right", noise_mm=0.02, rng=rng)
    agg = aggregate(pp)
    R = agg.T_world_gap[:, :3, :3]
    np.testing.assert_allclose(np.einsum("nji,njk->nik", R, R), np.broadcast_to(np.eye(3), R.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    # C1: the angular rate is continuous across every knot (one-sided rates from either side agree)
    eps = 1e-4
    knots = agg.stations_mm[1:-1]

    def rate(s0, s1):
        a, b = agg.frames_at([s0, s1])
        return geodesic_deg(a[:3, :3], b[:3, :3]) / (s1 - s0)

    left = np.array([rate(k - 2 * eps, k - eps) for k in knots])
    right = np.array([rate(k + eps, k + 2 * eps) for k in knots])
    assert np.max(np.abs(left - right)) < 1e-3 * max(1.0, np.max(np.abs(left)))
    # and the frames at the stations are the spline frames there
    np.testing.assert_allclose(agg.frames_at(agg.stations_mm), agg.T_world_gap, atol=1e-12)


def test_the_seed_gradients_agree_with_the_spline_derivative_to_second_order():
    pp, truth = specimen_profiles("up-down")
    e = {}
    for tangent in ("spline", "differences"):
        agg = aggregate(pp, AggregateOptions(smoothing=SmoothingOptions("none"), tangent=tangent))
        e[tangent] = np.mean([geodesic_deg(a[:3, :3], b[:3, :3]) for a, b in zip(agg.T_world_gap, truth.T_world_gap)])
    assert e["spline"] < 0.01 and e["differences"] < 0.5


def test_flagged_profiles_are_filled_from_their_neighbours():
    pp, truth = specimen_profiles("up-down")
    ok = np.ones(pp.n, bool)
    ok[10] = False
    poses = pp.poses.copy()
    poses[10] = np.nan
    agg = aggregate(PerceivedProfiles(pp.T_world_sensor, pp.design_corners, poses, ok=ok, stations_mm=pp.stations_mm))
    assert agg.filled[10] and np.isfinite(agg.T_world_gap).all()
    assert position_errors(agg.T_world_gap[10:11], truth.T_world_gap[10:11])[0] < 0.05


def test_rejecting_a_joint_with_fewer_than_two_usable_profiles():
    pp, _ = specimen_profiles("straight")
    ok = np.zeros(pp.n, bool)
    ok[3] = True
    with pytest.raises(ValueError, match="at least 2"):
        aggregate(PerceivedProfiles(pp.T_world_sensor, pp.design_corners, pp.poses, ok=ok))
