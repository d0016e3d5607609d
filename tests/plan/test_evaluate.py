"""The plan against ground truth (seed Figs 4.32-4.34, Tables 4.1-4.5)."""

import numpy as np
import pytest
from plan_helpers import PROCESS, fill_spec, specimen_profiles

from bimadapt.frames import euler_xyz_to_matrix, make_pose
from bimadapt.plan.evaluate import plan_errors, plot_plan_errors
from bimadapt.plan.planner import JointFillingPlanner


def test_errors_of_a_hand_made_offset_and_rotation():
    T_true = np.repeat(np.eye(4)[None], 2, 0)
    T_plan = T_true.copy()
    T_plan[0] = make_pose(euler_xyz_to_matrix(0.0, 0.0, 3.0), [0.0, 0.3, -0.4])
    T_plan[1, :3, 3] = np.nan
    e = plan_errors(T_plan, T_true, [8.5, 8.0], [8.0, 8.0])
    assert e.y_mm[0] == pytest.approx(0.3) and e.z_mm[0] == pytest.approx(0.4) and e.position_mm[0] == pytest.approx(0.5)
    assert e.rot_z_deg[0] == pytest.approx(3.0) and e.rot_x_deg[0] == pytest.approx(0.0, abs=1e-12)
    assert e.orientation_deg[0] == pytest.approx(3.0)
    assert np.isnan(e.position_mm[1])
    s = e.summary()
    assert s["plan_position_mean_mm"] == pytest.approx(0.5) and s["plan_area_mean_mm2"] == pytest.approx(8.25)
    assert s["area_error_mean_mm2"] == pytest.approx(0.25)


def test_angle_errors_wrap_around_180_degrees():
    a = make_pose(euler_xyz_to_matrix(179.0, 0.0, 0.0))[None]
    b = make_pose(euler_xyz_to_matrix(-179.0, 0.0, 0.0))[None]
    assert plan_errors(a, b).rot_x_deg[0] == pytest.approx(2.0)


def test_a_specimen_plan_evaluates_and_plots(tmp_path):
    pp, truth = specimen_profiles("up-down")
    plan = JointFillingPlanner().plan(pp, fill_spec(), PROCESS)
    e = plan_errors(plan.T_world_gap, truth.T_world_gap, plan.area_mm2, truth.area_mm2, plan.stations_mm)
    s = e.summary()
    assert s["plan_position_mean_mm"] < 0.03 and s["plan_orientation_mean_deg"] < 0.5
    out = plot_plan_errors(e, tmp_path / "up-down.png", title="up-down")
    assert out.read_bytes()[:4] == b"\x89PNG"
