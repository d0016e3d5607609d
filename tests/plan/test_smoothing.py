"""The penalized spline whose smoothing the data choose (plan/smoothing.py), and the aggregation that
uses it: it follows a real wave, removes noise, and is never worse than the profiles it aggregates."""

import numpy as np
import pytest
from plan_helpers import DESIGN_XZ, sensor_poses, specimen_profiles

from bimadapt.plan.aggregate import AggregateOptions, aggregate
from bimadapt.plan.perceived import profiles_from_corners
from bimadapt.plan.smoothing import LAM_GRID, SmoothingOptions, divided_difference_operator, penalized_spline, smooth
from bimadapt.sense.asbuilt import specimen

WAVE_MM, WAVE_AMP = 23.0, 0.3


def _amplitude(s, y, wavelength):
    A = np.column_stack([np.sin(2 * np.pi * s / wavelength), np.cos(2 * np.pi * s / wavelength), np.ones_like(s)])
    c = np.linalg.lstsq(A, y, rcond=None)[0]
    return float(np.hypot(c[0], c[1]))


def test_the_spline_matches_a_dense_solve_and_a_brute_force_gcv(rng):
    s = np.cumsum(rng.uniform(1.5, 2.5, 40))
    y = np.sin(s / 7.0) + rng.normal(0, 0.05, 40)
    sig = rng.uniform(0.03, 0.08, 40)
    fit = penalized_spline(s, y, sig, order=3)
    h = np.median(np.diff(s))
    D = divided_difference_operator(s / h, 3)
    W = np.diag(1.0 / sig**2)
    gcv = []
    for lam in LAM_GRID:
        H = np.linalg.solve(W + lam * D.T @ D, W)
        r = y - H @ y
        gcv.append(40 * np.sum(r**2 / sig**2) / (40 - np.trace(H)) ** 2)
    lam = LAM_GRID[int(np.argmin(gcv))]
    assert fit.lam == pytest.approx(lam)
    H = np.linalg.solve(W + lam * D.T @ D, W)
    np.testing.assert_allclose(fit.values, H @ y, atol=1e-9)
    np.testing.assert_allclose(fit.leverage, np.diag(H), atol=1e-9)


def test_the_leave_one_out_predictions_and_their_sigmas_match_refits_without_each_sample(rng):
    # the outlier rule's question: how far is a sample from what its neighbours predict, given
    # their stated sigmas; also where the fit nearly interpolates (a tiny lam)
    s = np.cumsum(rng.uniform(1.5, 2.5, 30))
    y = np.sin(s / 7.0) + rng.normal(0, 0.05, 30)
    sig = rng.uniform(0.03, 0.08, 30)
    tsig = rng.uniform(0.05, 0.1, 30)
    h = np.median(np.diff(s))
    D = divided_difference_operator(s / h, 3)
    for lam in (1e-4, 3.0):
        fit = penalized_spline(s, y, sig, order=3, lam=lam, test_sigma=tsig)
        for i in (0, 7, 29):
            w = 1.0 / sig**2
            w[i] = 0.0  # sample i left out, its station kept
            H = np.linalg.solve(np.diag(w) + lam * D.T @ D, np.diag(w))
            assert fit.loo_error[i] == pytest.approx(y[i] - H[i] @ y, rel=1e-6, abs=1e-9)
            assert fit.loo_sd[i] == pytest.approx(np.sqrt(tsig[i] ** 2 + np.sum(H[i] ** 2 * tsig**2)), rel=1e-6)


def test_a_polynomial_of_degree_two_passes_unchanged():
    s = np.linspace(0, 100, 51)
    y = 0.002 * s**2 - 0.3 * s + 4.0
    np.testing.assert_allclose(penalized_spline(s, y, np.full(51, 0.02)).values, y, atol=1e-9)


def test_excluded_samples_get_the_fit_through_their_neighbours(rng):
    s = np.arange(51) * 2.0
    y = np.sin(s / 10.0)
    use = np.ones(51, bool)
    use[20] = False
    bad = y.copy()
    bad[20] += 5.0
    fit = penalized_spline(s, bad, np.full(51, 0.01), use)
    assert abs(fit.values[20] - y[20]) < 1e-3 and np.isnan(fit.leverage[20])


def test_long_series_are_smoothed_in_blocks_without_a_seam(rng):
    s = np.arange(700) * 0.5
    true = WAVE_AMP * np.sin(2 * np.pi * s / WAVE_MM)
    y = true + rng.normal(0, 0.03, 700)
    f = penalized_spline(s, y, np.full(700, 0.03)).values
    assert np.abs(f - true).mean() < 0.5 * np.abs(y - true).mean()
    assert np.max(np.abs(np.diff(f, 3))) < 0.05  # no step where blocks meet


@pytest.mark.parametrize("sigma", [0.01, 0.03])
def test_the_spline_keeps_a_23_mm_wave_of_0_3_mm_and_removes_the_noise(rng, sigma):
    s = np.arange(0.0, 100.0 + 1e-9, 2.0)
    true = WAVE_AMP * np.sin(2 * np.pi * s / WAVE_MM)
    for _ in range(5):
        y = true + rng.normal(0, sigma, len(s))
        f = smooth(y, SmoothingOptions(), stations=s, sigma=np.full(len(s), sigma))
        assert _amplitude(s, f, WAVE_MM) >= 0.9 * WAVE_AMP
        assert np.abs(f - true).mean() < 0.95 * np.abs(y - true).mean()


def _wavy_straight_joint(rng, noise_mm, amp=WAVE_AMP, wavelength=WAVE_MM, quantize_mm=0.0):
    """The straight specimen whose joint wanders across (world y) by a sine, both edges together;
    corner noise noise_mm and, optionally, the edges quantized to a profiler's point spacing."""
    s = np.arange(0.0, 100.0 + 1e-9, 2.0)
    truth = specimen("straight", mount=None).truth_at(s)
    wave = amp * np.sin(2 * np.pi * s / wavelength)
    c = truth.corners.copy()
    c[:, :, 1] += wave[:, None]
    obs = c + rng.normal(0.0, noise_mm, c.shape) if noise_mm else c.copy()
    if quantize_mm:
        phase = rng.uniform(0, quantize_mm)
        obs[:, [0, 2], 1] = np.round((obs[:, [0, 2], 1] - phase) / quantize_mm) * quantize_mm + phase
        obs[:, [1, 3], 1] = obs[:, [0, 2], 1]
    sig = np.array([max(noise_mm, quantize_mm / np.sqrt(12)) / np.sqrt(2)] * 2 + [0.0])
    pp = profiles_from_corners(sensor_poses(s), DESIGN_XZ, obs, sigmas=sig, stations_mm=s)
    return pp, s, wave, c


def test_the_aggregation_follows_a_23_mm_lateral_wave(rng):
    pp, s, wave, c_true = _wavy_straight_joint(rng, noise_mm=0.03)
    agg = aggregate(pp)
    lateral = agg.T_world_gap[:, 1, 3]
    assert _amplitude(s, lateral, WAVE_MM) >= 0.9 * WAVE_AMP
    per_profile = np.abs(0.5 * (pp.corners_world()[:, 0, 1] + pp.corners_world()[:, 2, 1]) - wave).mean()
    assert np.abs(lateral - wave).mean() < 0.8 * per_profile
    assert not agg.outliers.any()
    # the seed's route keeps less of it
    sg = aggregate(pp, AggregateOptions.savgol())
    assert np.abs(sg.T_world_gap[:, 1, 3] - wave).mean() > np.abs(lateral - wave).mean()


@pytest.mark.parametrize("name", ["straight", "left-right", "up-down", "roll", "narrow-wide"])
def test_on_ideal_data_the_aggregation_is_never_worse_than_the_profiles(rng, name):
    pp, truth = specimen_profiles(name, noise_mm=0.02, rng=rng)
    agg = aggregate(pp)
    c = pp.corners_world()
    per_centre = np.linalg.norm(0.5 * (c[:, 0] + c[:, 2]) - truth.T_world_gap[:, :3, 3], axis=1).mean()
    per_width = np.abs(np.linalg.norm(c[:, 2] - c[:, 0], axis=1) - truth.width_mm).mean()
    assert np.linalg.norm(agg.T_world_gap[:, :3, 3] - truth.T_world_gap[:, :3, 3], axis=1).mean() <= per_centre
    assert np.abs(agg.geometry.width_opening - truth.width_mm).mean() <= per_width


def test_quantized_edges_aggregate_no_worse_than_their_profiles(rng):
    # a profiler's edges sit on its laser points (0.19 mm apart): an error correlated along the joint
    for _ in range(3):
        pp, s, wave, c_true = _wavy_straight_joint(rng, noise_mm=0.0, quantize_mm=0.19)
        agg = aggregate(pp)
        c = pp.corners_world()
        true_c = 0.5 * (c_true[:, 0] + c_true[:, 2])
        per = np.linalg.norm(0.5 * (c[:, 0] + c[:, 2]) - true_c, axis=1).mean()
        assert np.linalg.norm(agg.T_world_gap[:, :3, 3] - true_c, axis=1).mean() <= per
        w_true = np.linalg.norm(c_true[:, 2] - c_true[:, 0], axis=1)
        assert np.abs(agg.geometry.width_opening - w_true).mean() <= np.abs(np.linalg.norm(c[:, 2] - c[:, 0], axis=1) - w_true).mean()


def test_the_aggregation_follows_a_real_roll_of_the_workpieces(rng):
    # each workpiece rolls by 1.5 deg on a 120 mm wave about its reference point (the field
    # family's roll): its angle is known to 0.01 deg, its position to 0.065 mm (a profiler's edge
    # quantization). The angle floor of the outlier test (0.7 deg: the angle that moves its corners
    # 7.5 mm away by that position sigma) must not become the smoother's noise bound, which smooths
    # the roll away and moves the corners by up to 0.08 mm
    from bimadapt.plan.perceived import PerceivedProfiles

    s = np.arange(0.0, 240.0 + 1e-9, 2.0)
    P = len(s)
    roll = 1.5 * np.sin(2 * np.pi * s / 120.0)
    true = np.zeros((P, 2, 3))
    true[:, :, 2] = roll[:, None]
    noisy = true.copy()
    noisy[:, :, :2] += rng.normal(0.0, 0.065, (P, 2, 2))
    noisy[:, :, 2] += rng.normal(0.0, 0.01, (P, 2))
    sig = np.array([0.065, 0.065, 0.01])
    pp = PerceivedProfiles(sensor_poses(s), DESIGN_XZ, noisy, sigmas=sig, stations_mm=s)
    agg = aggregate(pp)
    assert np.abs(agg.poses[:, :, 2] - roll[:, None]).max() < 0.05
    c_true = pp.corners_world(true)
    for k in (0, 2):  # the fill-side corners p1, p3
        per = np.linalg.norm(pp.corners_world()[:, k] - c_true[:, k], axis=1).mean()
        assert np.linalg.norm(agg.corners_world[:, k] - c_true[:, k], axis=1).mean() < 0.6 * per


def test_a_sensor_pose_error_common_to_both_workpieces_stays_out_of_the_width(rng):
    # the realistic condition: each profile's sensor pose moves both workpieces together by
    # 0.05 mm, their own fits scatter by 0.02 mm; the opening widens on a 60 mm wave of 0.1 mm.
    # Smoothing each workpiece apart gives A and B different lams (A carries a 23 mm wave, B not),
    # so part of the common error stays in the width; the mean and the difference do not mix it
    from bimadapt.plan.perceived import PerceivedProfiles

    s = np.arange(0.0, 200.0 + 1e-9, 2.0)
    P = len(s)
    true = np.zeros((P, 2, 3))
    true[:, :, 0] = 0.3 * np.sin(2 * np.pi * s / WAVE_MM)[:, None]
    true[:, 1, 0] += 0.1 * np.sin(2 * np.pi * s / 60.0)
    c_true = PerceivedProfiles(sensor_poses(s), DESIGN_XZ, true, stations_mm=s).corners_world()
    w_true = np.linalg.norm(c_true[:, 2] - c_true[:, 0], axis=1)
    errs = {True: [], False: []}
    for _ in range(3):
        noisy = true.copy()
        noisy[:, :, :2] += rng.normal(0.0, 0.02, (P, 2, 2)) + rng.normal(0.0, 0.05, (P, 1, 2))
        pp = PerceivedProfiles(sensor_poses(s), DESIGN_XZ, noisy, sigmas=np.array([0.02, 0.02, 0.0]),
                               stations_mm=s, sensor_sigmas=np.array([0.05, 0.05]))
        per = np.abs(np.linalg.norm(pp.corners_world()[:, 2] - pp.corners_world()[:, 0], axis=1) - w_true).mean()
        for md in (True, False):
            agg = aggregate(pp, AggregateOptions(smoothing=SmoothingOptions(mean_difference=md)))
            errs[md].append(np.abs(agg.geometry.width_opening - w_true).mean())
        assert errs[True][-1] <= per
    assert np.mean(errs[True]) < np.mean(errs[False])
