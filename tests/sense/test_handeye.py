"""Tests of bimadapt.sense.handeye: hand-eye calibration of the profiler from scans of a sphere."""

from __future__ import annotations

import numpy as np
import pytest

from bimadapt.frames import invert
from bimadapt.model.cell import default_cell
from bimadapt.sense.artefact import ArtefactSpecError, Sphere, parse_artefact
from bimadapt.sense.handeye import (
    CalibrationRefused,
    HandEyeOptions,
    Refusal,
    calibrate_hand_eye,
    hand_eye_error,
)
from bimadapt.sense.handeye_sim import flange_poses, simulate_calibration

AT = (1500.0, 0.0, 300.0)
IDEAL_ROBOT = HandEyeOptions(pose_sigma_mm=0.0, pose_sigma_deg=0.0)


def _profiles(scan):
    return [scan.profile(i) for i in range(scan.n_profiles)]


@pytest.fixture(scope="module")
def cell():
    return default_cell()


@pytest.fixture(scope="module")
def realistic(cell):
    return simulate_calibration(cell, Sphere(50.0), AT, n_poses=30, seed=11, hand_eye_error=(1.5, 0.8))


def test_the_round_trip_with_an_ideal_robot_recovers_the_true_hand_eye(cell):
    sim = simulate_calibration(cell, Sphere(50.0), AT, n_poses=30, seed=5, hand_eye_error=(2.0, 1.0),
                               pose_sigma_mm=0.0, pose_sigma_deg=0.0)
    Tbf, T_believed = flange_poses(sim.scan)
    assert hand_eye_error(T_believed, sim.T_flange_sensor_true)[0] == pytest.approx(2.0, abs=1e-9)
    res = calibrate_hand_eye(Tbf, _profiles(sim.scan), T_believed, Sphere(50.0), IDEAL_ROBOT)
    mm, deg = hand_eye_error(res.T_flange_sensor, sim.T_flange_sensor_true)
    assert mm < 0.02 and deg < 0.003
    assert np.linalg.norm(res.centre_mm - AT) < 0.02
    assert res.condition_number < 100
    assert res.residual_rms_mm == pytest.approx(0.02, rel=0.3)  # the Gocator's range noise


def test_the_realistic_round_trip_is_within_its_stated_uncertainty(cell, realistic):
    Tbf, T_believed = flange_poses(realistic.scan)
    res = calibrate_hand_eye(Tbf, _profiles(realistic.scan), T_believed, Sphere(50.0))
    # error in the flange frame, per axis, against the 1-sigma the covariance states
    D = res.T_flange_sensor[:3, 3] - realistic.T_flange_sensor_true[:3, 3]
    assert np.all(np.abs(D) < 4.0 * res.sigma_mm)
    mm, deg = hand_eye_error(res.T_flange_sensor, realistic.T_flange_sensor_true)
    mm0, deg0 = hand_eye_error(T_believed, realistic.T_flange_sensor_true)
    assert mm < 0.3 * mm0 and deg < 0.2 * deg0
    assert res.residual_rms_mm < 1.5 * res.expected_rms_mm
    assert res.fitted_diameter_mm == pytest.approx(50.0, abs=4 * res.fitted_diameter_sigma_mm)


def test_refusing_too_few_poses(cell, realistic):
    Tbf, T_believed = flange_poses(realistic.scan)
    with pytest.raises(CalibrationRefused, match="too few poses: 5") as e:
        calibrate_hand_eye(Tbf[:5], _profiles(realistic.scan)[:5], T_believed, Sphere(50.0))
    assert e.value.reason is Refusal.TOO_FEW_POSES and e.value.exit_code == 1


def test_refusing_parallel_poses(cell):
    rng = np.random.default_rng(3)
    T0 = simulate_calibration(cell, Sphere(50.0), AT, n_poses=1, seed=0).T_base_flange[0]
    P = np.repeat(T0[None], 12, axis=0)
    P[:, :3, 3] += rng.normal(scale=15.0, size=(12, 3))
    sim = simulate_calibration(cell, Sphere(50.0), AT, seed=1, hand_eye_error=(1.0, 0.5), T_base_flange=P)
    Tbf, T_believed = flange_poses(sim.scan)
    with pytest.raises(CalibrationRefused, match="all poses are parallel") as e:
        calibrate_hand_eye(Tbf, _profiles(sim.scan), T_believed, Sphere(50.0))
    assert e.value.reason is Refusal.ILL_CONDITIONED


@pytest.mark.parametrize("diameter", [49.5, 50.5, 52.0])
def test_refusing_a_wrong_artefact_size(realistic, diameter):
    Tbf, T_believed = flange_poses(realistic.scan)
    with pytest.raises(CalibrationRefused) as e:
        calibrate_hand_eye(Tbf, _profiles(realistic.scan), T_believed, Sphere(diameter))
    assert e.value.reason in (Refusal.WRONG_SIZE, Refusal.RESIDUALS)
    assert "diameter" in str(e.value)


def test_the_robust_loss_keeps_a_few_stray_points_from_moving_the_result(cell, realistic):
    Tbf, T_believed = flange_poses(realistic.scan)
    profs = [p.copy() for p in _profiles(realistic.scan)]
    base = calibrate_hand_eye(Tbf, profs, T_believed, Sphere(50.0))
    rng = np.random.default_rng(0)
    for p in profs[::3]:
        k = rng.choice(len(p), 3, replace=False)
        p[k, 1] += rng.uniform(2.0, 5.0, 3)  # a few points 2-5 mm off the sphere
    # the stray points raise the RMS itself (0.17 mm against 0.033 expected): the residual check is let
    # through, what is checked is that they do not move the estimate
    res = calibrate_hand_eye(Tbf, profs, T_believed, Sphere(50.0), HandEyeOptions(residual_factor=10.0))
    assert hand_eye_error(res.T_flange_sensor, base.T_flange_sensor)[0] < 0.5 * base.position_sigma_mm


def test_a_scan_records_the_believed_hand_eye_so_flange_poses_come_back_exactly(realistic):
    Tbf, T_believed = flange_poses(realistic.scan)
    assert np.allclose(Tbf, realistic.T_base_flange, atol=1e-9)
    assert np.allclose(realistic.scan.poses, realistic.T_base_flange @ T_believed, atol=1e-9)
    assert np.allclose(T_believed @ invert(T_believed), np.eye(4))


def test_artefact_specs():
    assert parse_artefact("sphere:d=50").radius_mm == 25.0
    assert parse_artefact(" Sphere:d=25.4").spec == "sphere:d=25.4"
    for bad in ("cube:a=3", "sphere", "sphere:d=-1", "sphere:r=2", "sphere:d=x"):
        with pytest.raises(ArtefactSpecError, match="--artefact"):
            parse_artefact(bad)


@pytest.mark.parametrize("spec", ["step:h=20", "plate:d=30,t=10"])
def test_the_step_block_and_the_plate_round_trip_recovers_the_true_hand_eye(cell, spec):
    art = parse_artefact(spec)
    sim = simulate_calibration(cell, art, AT, n_poses=16, seed=7, hand_eye_error=(2.0, 1.0),
                               pose_sigma_mm=0.0, pose_sigma_deg=0.0)
    Tbf, T_believed = flange_poses(sim.scan)
    rough = np.array(sim.scan.meta["calibration"]["T_base_artefact"])
    assert np.linalg.norm(rough[:3, 3] - sim.T_base_artefact[:3, 3]) > 0.5  # the artefact's pose is found too
    opts = HandEyeOptions(pose_sigma_mm=0.0, pose_sigma_deg=0.0, max_points=40)
    res = calibrate_hand_eye(Tbf, _profiles(sim.scan), T_believed, art, opts, T_base_artefact=rough)
    mm, deg = hand_eye_error(res.T_flange_sensor, sim.T_flange_sensor_true)
    assert mm < 0.03 and deg < 0.005
    assert res.condition_number < 100
    assert abs(res.fitted_diameter_mm - art.size_mm) < 0.02
    # a wrong size (the step 1 mm higher, the hole 1 mm wider) is refused, never returned
    wrong = parse_artefact(spec.replace("h=20", "h=21").replace("d=30", "d=31"))
    with pytest.raises(CalibrationRefused) as e:
        calibrate_hand_eye(Tbf, _profiles(sim.scan), T_believed, wrong, opts, T_base_artefact=rough)
    assert e.value.reason in (Refusal.WRONG_SIZE, Refusal.RESIDUALS)


def test_more_artefact_specs():
    assert parse_artefact("step:h=20").spec == "step:h=20"
    assert parse_artefact("plate:t=10,d=30").spec == "plate:d=30,t=10"
    for bad in ("step:d=3", "step", "plate:d=30", "plate:d=30,t=0", "step:h=1e9"):
        with pytest.raises(ArtefactSpecError, match="--artefact"):
            parse_artefact(bad)


def test_the_cramer_rao_bound_is_what_generalised_least_squares_reports(cell, realistic):
    from bimadapt.sense.handeye import plan_bound
    from bimadapt.sense.handeye_plan import plan_poses
    from bimadapt.sense.handeye_sim import sphere_profiles

    Tbf, T_believed = flange_poses(realistic.scan)
    gls = calibrate_hand_eye(Tbf, _profiles(realistic.scan), T_believed, Sphere(50.0))
    ols = calibrate_hand_eye(Tbf, _profiles(realistic.scan), T_believed, Sphere(50.0), HandEyeOptions(weighting="ols"))
    # the bound at the truth with noise-free profiles ~ the GLS covariance at its solution; OLS states more
    plan = plan_poses(AT, Sphere(50.0), cell.sensor.spec, T_believed, 30)
    T_true_bs = plan.T_base_flange @ realistic.T_flange_sensor_true
    C = plan_bound(plan.T_base_flange, sphere_profiles(Sphere(50.0), AT, T_true_bs, cell.sensor.spec),
                   realistic.T_flange_sensor_true, Sphere(50.0), np.array(AT))
    assert np.sqrt(np.diag(C)[:3]) == pytest.approx(gls.sigma_mm, rel=0.25)
    assert np.all(ols.sigma_mm >= 0.95 * gls.sigma_mm) and ols.position_sigma_mm > 1.1 * gls.position_sigma_mm


def test_points_at_an_artefact_s_edges_are_left_out_of_the_final_fit(cell):
    """A pose error moves a point near a step's or a hole's edge across it, where its distance is
    not linear in the error: those points made the step block's stated sigma optimistic (RMS error
    2.1-2.7 x the stated sigma per axis with the robot's noise alone, 1.0-1.2 x without them)."""
    from bimadapt.sense.artefact import PlateWithHole, StepBlock
    from bimadapt.sense.handeye import pose_information
    from bimadapt.sense.handeye_plan import plan_poses
    from bimadapt.sense.handeye_sim import artefact_pose, artefact_profiles

    q = np.array([[0.0, -0.3, 0.0], [5.0, 0.0, 19.5], [0.0, -40.0, 0.0], [0.0, 30.0, 20.0]])
    assert np.allclose(StepBlock(20.0).edge_distance(q), [0.3, 0.5, 40.0, 30.0])
    qp = np.array([[15.0, 0.0, -0.2], [0.0, 14.0, -10.0], [40.0, 0.0, 0.0]])
    assert np.allclose(PlateWithHole(30.0, 10.0).edge_distance(qp), [0.2, 1.0, 25.0])
    assert np.isinf(Sphere(50.0).edge_distance(q)).all()
    art, Ta = StepBlock(20.0), artefact_pose(AT)
    pl = plan_poses(Ta, art, cell.sensor.spec, cell.sensor.T_flange_sensor, 10)
    prof = artefact_profiles(art, Ta, pl.T_base_sensor, cell.sensor.spec)
    F1, _ = pose_information(pl.T_base_flange, prof, cell.sensor.T_flange_sensor, art, Ta)
    F0, _ = pose_information(pl.T_base_flange, prof, cell.sensor.T_flange_sensor, art, Ta,
                             HandEyeOptions(edge_margin_mm=0.0))
    assert np.trace(F1.sum(axis=0)) < np.trace(F0.sum(axis=0))


def test_per_point_sensor_noise_enters_the_information_as_the_dense_inverse_does():
    from bimadapt.sense.handeye import _pose_blocks, _pose_fisher

    rng = np.random.default_rng(3)
    n, k = 40, 9
    J, g_t, g_w = rng.normal(size=(n, k)), rng.normal(size=(n, 3)), rng.normal(size=(n, 3)) * 50.0
    pose_of = np.repeat([0, 1], n // 2)
    s = rng.uniform(0.005, 0.02, n)  # the range noise seen along each point's normal
    dense = [J[sel].T @ np.linalg.solve(S, J[sel]) for sel, S in _pose_blocks(J, g_t, g_w, pose_of, s, 0.008, 6e-5)]
    fast = _pose_fisher(J, g_t, g_w, pose_of, s, 0.008, 6e-5)
    for a, b in zip(dense, fast):
        np.testing.assert_allclose(b, a, rtol=1e-8)

