"""The outlier rule (plan/outliers.py): gross profiles are flagged, real shape is not."""

import numpy as np
import pytest
from plan_helpers import DESIGN_XZ, sensor_poses

from bimadapt.plan.aggregate import AggregateOptions, aggregate
from bimadapt.plan.outliers import OutlierOptions, consistency_outliers
from bimadapt.plan.perceived import PerceivedProfiles, profiles_from_corners
from bimadapt.sense.asbuilt import specimen


def _joint(rng, lateral, noise_mm=0.02):
    """The straight specimen moved across (world y) by ``lateral`` (P,) mm, corner noise noise_mm,
    with the stated sigmas that noise gives each workpiece's reference point."""
    s = np.arange(0.0, 100.0 + 1e-9, 2.0)
    c = specimen("straight", mount=None).truth_at(s).corners.copy()
    c[:, :, 1] += lateral(s)[:, None]
    obs = c + rng.normal(0.0, noise_mm, c.shape)
    sig = [noise_mm / np.sqrt(2), noise_mm / np.sqrt(2), 0.0]
    return profiles_from_corners(sensor_poses(s), DESIGN_XZ, obs, sigmas=sig, stations_mm=s)


def _with(pp, poses):
    return PerceivedProfiles(pp.T_world_sensor, pp.design_corners, poses, sigmas=pp.sigmas, stations_mm=pp.stations_mm)


SHAPES = {
    "20 mm wave of 1 mm": lambda s: 1.0 * np.sin(2 * np.pi * s / 20.0),
    "23 mm wave of 0.3 mm": lambda s: 0.3 * np.sin(2 * np.pi * s / 23.0),
    "bend of 10 deg": lambda s: np.tan(np.radians(10.0)) * np.maximum(s - 50.0, 0.0),
}


@pytest.mark.parametrize("shape", sorted(SHAPES))
def test_real_shape_is_not_an_outlier(rng, shape):
    for _ in range(3):
        pp = _joint(rng, SHAPES[shape])
        assert not aggregate(pp).outliers.any(), shape


def test_the_hampel_identifier_reads_a_short_real_wave_as_outliers(rng):
    # the defect the consistency rule removes: the seed's rule flags real shape
    flagged = sum(int(aggregate(_joint(rng, SHAPES["20 mm wave of 1 mm"]), AggregateOptions.savgol()).outliers.any())
                  for _ in range(3))
    assert flagged >= 1


@pytest.mark.parametrize("shape", ["23 mm wave of 0.3 mm", "bend of 10 deg"])
def test_injected_gross_profiles_are_flagged_on_a_shaped_joint(rng, shape):
    pp = _joint(rng, SHAPES[shape])
    poses = pp.poses.copy()
    poses[12, 0, 0] += 1.0  # workpiece A 1 mm off across the joint
    poses[30, 1, 1] += 0.8  # workpiece B 0.8 mm off in depth
    poses[31, 1, 1] += 0.8  # and its neighbour too: two adjacent gross profiles
    poses[44, 1, 2] += 4.0  # workpiece B turned by 4 deg (its corners move 0.5 mm)
    out = aggregate(_with(pp, poses)).outliers
    assert out[12, 0] and out[30, 1] and out[31, 1] and out[44, 1]
    assert out.sum() == 4


def test_a_gross_profile_is_replaced_by_the_fit_through_its_neighbours(rng):
    pp = _joint(rng, SHAPES["23 mm wave of 0.3 mm"], noise_mm=0.01)
    truth = _joint(np.random.default_rng(1), SHAPES["23 mm wave of 0.3 mm"], noise_mm=0.0)
    poses = pp.poses.copy()
    poses[20, 1, 0] += 6.0
    agg = aggregate(_with(pp, poses))
    assert agg.outliers[20, 1] and agg.filled[20]
    assert np.abs(agg.corners_world[20, 2] - truth.corners_world()[20, 2]).max() < 0.05


def test_stated_sigmas_too_small_widen_the_test_by_the_scatter_the_data_show(rng):
    s = np.arange(51) * 2.0
    y = rng.normal(0.0, 0.05, 51)  # 5 x the stated 0.01
    flags, _ = consistency_outliers(s, y[:, None], np.full((51, 1), 0.01))
    assert not flags.any()
    y[25] += 0.6  # 12 sigma of the real scatter
    flags, _ = consistency_outliers(s, y[:, None], np.full((51, 1), 0.01))
    assert np.flatnonzero(flags[:, 0]).tolist() == [25]


def test_about_no_false_flags_on_pure_noise(rng):
    s = np.arange(2000) * 0.5
    y = rng.normal(0.0, 0.03, 2000)
    flags, _ = consistency_outliers(s, y[:, None], np.full((2000, 1), 0.03))
    assert flags.mean() < 0.002


def test_the_rule_can_be_switched_off():
    with pytest.raises(ValueError, match="outliers.method"):
        OutlierOptions("sometimes")
    rng = np.random.default_rng(3)
    pp = _joint(rng, SHAPES["23 mm wave of 0.3 mm"])
    poses = pp.poses.copy()
    poses[12, 0, 0] += 1.0
    assert not aggregate(_with(pp, poses), AggregateOptions(outliers=OutlierOptions("none"))).outliers.any()


@pytest.mark.parametrize("step", [5.0, 10.0])
def test_the_curved_ends_of_a_coarsely_sampled_wave_are_not_outliers(rng, step):
    # the left-right specimen (a 4 mm wave of 50 and 100 mm) every 5 or 10 mm: its ends are shape
    from plan_helpers import specimen_profiles

    pp, truth = specimen_profiles("left-right", step=step, noise_mm=0.02, rng=rng)
    agg = aggregate(pp)
    assert not agg.outliers.any()
    c = pp.corners_world()
    per = np.linalg.norm(0.5 * (c[:, 0] + c[:, 2]) - truth.T_world_gap[:, :3, 3], axis=1).mean()
    assert np.linalg.norm(agg.T_world_gap[:, :3, 3] - truth.T_world_gap[:, :3, 3], axis=1).mean() <= per


def test_a_gross_profile_at_the_end_of_a_short_segment_of_quantized_poses_is_flagged():
    # butt_square / dev seed 1004 (ideal), as it was: a 15-profile segment whose lateral poses step
    # by the profiler's 0.23 mm point spacing and whose first profile is 10 mm off; GCV's fit
    # interpolates them all, so only the leave-one-out prediction shows it
    s = 170.0 + 2.0 * np.arange(15)
    y = 0.23 * np.floor((s - 170.0) * 0.04 / 0.23 + 0.5) + 0.75
    y[0] -= 9.5
    flags, fits = consistency_outliers(s, y[:, None], np.full((15, 1), 0.065))
    assert np.flatnonzero(flags[:, 0]).tolist() == [0]
    assert abs(fits[0].values[0] - 0.75) < 0.2


def test_the_curved_end_of_a_rough_joint_is_shape_but_a_jump_at_the_end_of_a_smooth_one_is_not(rng):
    s = np.arange(0.0, 100.0 + 1e-9, 10.0)  # a 50 mm wave of 4 mm every 10 mm: every sample is a turn
    wave = 4.0 * np.sin(2 * np.pi * s / 50.0 + 0.7) + rng.normal(0.0, 0.02, len(s))
    flags, _ = consistency_outliers(s, wave[:, None], np.full((len(s), 1), 0.02))
    assert not flags.any()
    smooth = 0.01 * s + rng.normal(0.0, 0.02, len(s))
    smooth[-1] += 1.0  # 50 sigma off the joint's trend, which its other samples follow to 1 sigma
    flags, _ = consistency_outliers(s, smooth[:, None], np.full((len(s), 1), 0.02))
    assert np.flatnonzero(flags[:, 0]).tolist() == [len(s) - 1]


def test_the_end_allowance_grows_with_the_joints_curvature_allowance(rng):
    # a last profile 0.3 mm (60 sigma) off a straight joint's trend: shape where the tolerances
    # allow a joint to bend that sharply (a short wave of 0.5 mm at 30 deg), an outlier where
    # they allow 50 mm at 0.5 deg
    s = np.arange(0.0, 40.0 + 1e-9, 2.0)
    y = 0.02 * s + rng.normal(0.0, 0.005, len(s))
    y[-1] += 0.3
    sig = np.full((len(s), 1), 0.005)
    loose = OutlierOptions(position_tolerance_mm=0.5, angle_tolerance_deg=30.0).curvatures()[0]
    tight = OutlierOptions(position_tolerance_mm=50.0, angle_tolerance_deg=0.5).curvatures()[0]
    assert not consistency_outliers(s, y[:, None], sig, curvature=loose)[0].any()
    assert consistency_outliers(s, y[:, None], sig, curvature=tight)[0][-1, 0]


def test_stated_sigmas_far_too_small_on_a_series_the_fit_interpolates_flag_nothing(rng):
    # the realistic left-right specimen's depth poses: stated 0.002 mm, scattered by ~0.03 mm
    s = np.arange(0.0, 100.0 + 1e-9, 5.0)
    y = 0.5 * np.sin(s / 15.0) + rng.normal(0.0, 0.03, len(s))
    sig = np.full((len(s), 1), 0.002)
    assert not consistency_outliers(s, y[:, None], sig)[0].any()
    y[8] += 0.6  # 20 times the real scatter
    assert np.flatnonzero(consistency_outliers(s, y[:, None], sig)[0][:, 0]).tolist() == [8]
