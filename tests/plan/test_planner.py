"""The planning interface and the joint-filling planner: FillPlan, bridging, splitting, refusal."""

import numpy as np
import pytest
from plan_helpers import PROCESS, fill_spec, position_errors, specimen_profiles

from bimadapt.errors import MetadataError
from bimadapt.plan.calibration import load_calibrations
from bimadapt.plan.perceived import PerceivedProfiles, profiles_from_corners
from bimadapt.plan.planner import FillPlanOptions, JointFillingPlanner, Planner, planner_for
from bimadapt.plan.speed import SpeedLimits


def flagged(pp, idx):
    ok = pp.ok.copy()
    ok[idx] = False
    poses = pp.poses.copy()
    poses[idx] = np.nan
    return PerceivedProfiles(pp.T_world_sensor, pp.design_corners, poses, ok=ok, sigmas=pp.sigmas,
                             stations_mm=pp.stations_mm)


def test_the_straight_specimen_plan_by_hand():
    pp, truth = specimen_profiles("straight")
    plan = JointFillingPlanner().plan(pp, fill_spec(239.0), PROCESS)
    assert plan.ok.all() and plan.segments == ((0, 51),) and not plan.is_refused
    np.testing.assert_allclose(plan.speed_mm_s, 239.0 / 8.0)
    np.testing.assert_allclose(plan.width_mm, 4.0)
    np.testing.assert_allclose(plan.area_mm2, 8.0)
    np.testing.assert_allclose(plan.T_world_gap, truth.T_world_gap, atol=1e-9)
    np.testing.assert_allclose(plan.T_world_tool, plan.T_world_gap, atol=1e-12)
    assert plan.length_mm == pytest.approx(100.0)
    assert plan.volume_mm3 == pytest.approx(800.0)
    assert plan.duration_s == pytest.approx(100.0 / (239.0 / 8.0))
    assert plan.mass_g == pytest.approx(800.0 / 631.0)
    rows = plan.table_rows()
    assert len(rows) == 51 and rows[3]["s_mm"] == 6.0 and rows[3]["ok"] == 1
    assert (rows[0]["gx"], rows[0]["nz"]) == pytest.approx((1.0, 1.0))


def test_calibrations_give_speed_percentages_and_the_volume_uncertainty():
    pp, _ = specimen_profiles("straight")
    cal = load_calibrations()
    plan = JointFillingPlanner(calibrations=cal).plan(pp, fill_spec(239.0), PROCESS)
    np.testing.assert_allclose(plan.speed_percent, 100 * (239.0 / 8.0) / cal.robot_speed.speed_at_100_percent_mm_s)
    rel = cal.flowrate_sigma_mm3_s / cal.flowrate_mm3_s
    assert plan.volume_sigma_mm3 == pytest.approx(rel * plan.predicted_volume_mm3)
    np.testing.assert_allclose(plan.deposited_area_sigma_mm2, rel * 8.0)
    assert np.sum(plan.deposited_volume_mm3) == pytest.approx(plan.predicted_volume_mm3)
    np.testing.assert_allclose(plan.deposited_volume_mm3[1:-1], 16.0)


def test_a_single_flagged_profile_is_bridged_when_its_neighbours_agree():
    pp, truth = specimen_profiles("up-down")
    plan = JointFillingPlanner().plan(flagged(pp, [20]), fill_spec(), PROCESS)
    assert plan.ok.all() and plan.segments == ((0, 51),)
    assert plan.reasons[20].startswith("bridged")
    assert position_errors(plan.T_world_gap[20:21], truth.T_world_gap[20:21])[0] < 0.05


def test_a_long_flagged_run_splits_the_joint():
    pp, _ = specimen_profiles("up-down")
    plan = JointFillingPlanner().plan(flagged(pp, range(20, 25)), fill_spec(), PROCESS)
    assert plan.segments == ((0, 20), (25, 51))
    assert not plan.ok[20:25].any() and "split" in plan.reasons[22]
    assert np.isnan(plan.T_world_tool[22]).all() and np.isfinite(plan.T_world_tool[19]).all()
    assert plan.length_mm == pytest.approx(38.0 + 50.0, abs=0.5)


def test_a_flagged_profile_at_a_step_in_the_joint_is_not_bridged():
    pp, truth = specimen_profiles("straight")
    c = truth.corners.copy()
    c[26:, :, 1] += 2.0  # the joint jumps 2 mm sideways after profile 25
    stepped = profiles_from_corners(pp.T_world_sensor, pp.design_corners, c, stations_mm=pp.stations_mm)
    plan = JointFillingPlanner().plan(flagged(stepped, [25]), fill_spec(), PROCESS)
    assert plan.segments == ((0, 25), (26, 51))
    assert "disagree" in plan.reasons[25]


def test_flagged_profiles_at_the_ends_are_trimmed():
    pp, _ = specimen_profiles("straight")
    plan = JointFillingPlanner().plan(flagged(pp, [0, 1, 50]), fill_spec(), PROCESS)
    assert plan.segments == ((2, 50),)
    assert "end of the joint" in plan.reasons[0] and not plan.ok[[0, 1, 50]].any()


def test_refusing_a_joint_with_nothing_left_to_plan():
    pp, _ = specimen_profiles("straight")
    plan = JointFillingPlanner().plan(flagged(pp, list(range(0, 20)) + list(range(23, 51))), fill_spec(), PROCESS)
    assert plan.is_refused and plan.segments == ()
    assert "no segment can be planned" in plan.refused and not plan.ok.any()


def test_gaps_wider_than_the_nozzle_are_flagged():
    pp, _ = specimen_profiles("narrow-wide")
    plan = JointFillingPlanner().plan(pp, fill_spec(nozzle_mm=5.0), PROCESS)
    wide = plan.width_mm > 5.0
    assert wide.any() and not plan.ok[wide].any() and plan.ok[~wide].all()
    assert "wider than the nozzle" in plan.reasons[int(np.flatnonzero(wide)[0])]


def test_narrow_gaps_hit_the_speed_limit_and_are_flagged():
    pp, _ = specimen_profiles("narrow-wide")
    plan = JointFillingPlanner(FillPlanOptions(limits=SpeedLimits(max_speed_mm_s=60.0))).plan(pp, fill_spec(), PROCESS)
    fast = plan.section_area_mm2 < 239.0 / 60.0
    assert fast.any() and not plan.ok[fast].any()
    np.testing.assert_allclose(plan.speed_mm_s[fast], 60.0)


def test_the_roll_specimen_plan_rolls_the_tool_and_closes_the_seepage():
    pp, _ = specimen_profiles("roll")
    plan = JointFillingPlanner().plan(pp, fill_spec(), PROCESS)
    assert np.abs(plan.roll_correction_deg).max() > 3.0
    assert plan.seepage_before_mm.max() > 0.5 and plan.seepage_after_mm.max() < 0.01
    off = JointFillingPlanner(FillPlanOptions(nozzle_contact=False)).plan(pp, fill_spec(), PROCESS)
    np.testing.assert_allclose(off.T_world_tool, off.T_world_gap)


def test_the_planning_interface_picks_the_planner_by_work_type():
    assert isinstance(planner_for("caulking"), Planner)
    with pytest.raises(MetadataError, match="welding"):
        planner_for("welding")


def test_writing_the_joint_table(tmp_path):
    import csv

    from bimadapt.plan.planner import JOINT_TABLE_COLUMNS, write_joint_table

    pp, _ = specimen_profiles("straight")
    plan = JointFillingPlanner().plan(flagged(pp, range(20, 25)), fill_spec(), PROCESS)
    path = write_joint_table(plan, tmp_path / "joint.csv")
    rows = list(csv.DictReader(path.open()))
    assert tuple(rows[0]) == JOINT_TABLE_COLUMNS and len(rows) == 51
    assert float(rows[1]["s_mm"]) == 2.0 and rows[1]["ok"] == "1" and float(rows[1]["area_mm2"]) == pytest.approx(8.0)
    assert rows[22]["ok"] == "0" and rows[22]["x_mm"] == "" and "split" in rows[22]["reason"]
    assert [p.name for p in tmp_path.iterdir()] == ["joint.csv"]


def test_the_fixed_speed_mode_varies_the_flowrate_with_the_width():
    pp, _ = specimen_profiles("narrow-wide")
    plan = JointFillingPlanner(FillPlanOptions(mode="fixed_speed", speed_mm_s=30.0)).plan(pp, fill_spec(), PROCESS)
    np.testing.assert_allclose(plan.speed_mm_s, 30.0)
    np.testing.assert_allclose(plan.flowrate_mm3_s, 30.0 * plan.section_area_mm2)
    assert plan.ok.all()
    assert plan.predicted_volume_mm3 == pytest.approx(plan.volume_mm3, rel=1e-3)


def test_the_orientation_speed_limit_flags_fast_turns():
    pp, _ = specimen_profiles("left-right")
    lim = SpeedLimits(max_orientation_deg_s=20.0)
    plan = JointFillingPlanner(FillPlanOptions(limits=lim)).plan(pp, fill_spec(), PROCESS)
    slow = [i for i, r in enumerate(plan.reasons) if "orientation speed" in r]
    assert slow and not plan.ok[slow].any()
    turn = np.array([np.degrees(np.arccos(np.clip((np.trace(a[:3, :3].T @ b[:3, :3]) - 1) / 2, -1, 1)))
                     for a, b in zip(plan.T_world_tool[:-1], plan.T_world_tool[1:])])
    steps = np.linalg.norm(np.diff(plan.T_world_gap[:, :3, 3], axis=0), axis=1)
    dt = steps / np.maximum(plan.speed_mm_s[:-1], plan.speed_mm_s[1:])
    assert np.all(turn / dt <= 20.0 * (1 + 1e-9))
