"""The saved plan (plan.store): what is read back is the plan that was saved, field by field, and the
same plan gives the same bytes."""

import dataclasses

import numpy as np
import pytest
from plan_helpers import PROCESS, fill_spec, specimen_profiles

from bimadapt.errors import OutputError
from bimadapt.plan.perceived import PerceivedProfiles
from bimadapt.plan.planner import FillPlan, FillPlanOptions, JointFillingPlanner
from bimadapt.plan.store import load_plan, save_plan


def _split_plan():
    """A plan with NaN frames, reasons and reason codes: a long flagged run splits it, and the
    narrow-wide specimen's gap is narrower than the fillable width at one end."""
    pp, _ = specimen_profiles("narrow-wide")
    ok = pp.ok.copy()
    ok[20:25] = False
    poses = pp.poses.copy()
    poses[20:25] = np.nan
    flagged = PerceivedProfiles(pp.T_world_sensor, pp.design_corners, poses, ok=ok, sigmas=pp.sigmas,
                                stations_mm=pp.stations_mm)
    return JointFillingPlanner(FillPlanOptions(min_gap_width_mm=3.0)).plan(flagged, fill_spec(), PROCESS)


def _assert_same(a: FillPlan, b: FillPlan):
    for f in dataclasses.fields(FillPlan):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            assert isinstance(y, np.ndarray) and x.dtype == y.dtype, f.name
            np.testing.assert_array_equal(x, y, err_msg=f.name)  # NaN == NaN here
        else:
            assert x == y and type(x) is type(y), f.name


def test_a_saved_plan_reads_back_field_by_field(tmp_path):
    fp = _split_plan()
    assert len(fp.segments) >= 2 and any(fp.reason_codes) and np.isnan(fp.T_world_tool).any()
    _assert_same(load_plan(save_plan(fp, tmp_path / "plan.npz")), fp)
    loaded = np.load(tmp_path / "plan.npz", allow_pickle=False)  # numpy reads it, no pickle
    np.testing.assert_array_equal(loaded["T_world_tool"], fp.T_world_tool)


def test_the_same_plan_gives_the_same_bytes(tmp_path):
    fp = _split_plan()
    a = save_plan(fp, tmp_path / "a.npz").read_bytes()
    assert save_plan(fp, tmp_path / "b.npz").read_bytes() == a
    moved = dataclasses.replace(fp, T_world_tool=fp.T_world_tool + 1e-9)
    assert save_plan(moved, tmp_path / "c.npz").read_bytes() != a


def test_a_missing_or_foreign_file_is_an_output_error_naming_it(tmp_path):
    with pytest.raises(OutputError, match="no saved plan"):
        load_plan(tmp_path / "plan.npz")
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(OutputError, match="other.npz: not a readable saved plan"):
        load_plan(tmp_path / "other.npz")
