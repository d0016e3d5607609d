"""The plan as CSV and as COMPAS frames: one row / one frame per waypoint, read back by csv and compas."""

import csv
import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from krl_helpers import base_targets, specimen_plan, synthetic_plan  # noqa: E402

from bimadapt.execute.export import PLAN_CSV_COLUMNS, write_compas_frames, write_plan_csv  # noqa: E402
from bimadapt.frames import euler_xyz_to_matrix, geodesic_deg  # noqa: E402
from bimadapt.model.cell import default_cell  # noqa: E402


def test_the_plan_csv_has_one_row_per_waypoint_with_the_tool_frame(tmp_path):
    plan = specimen_plan()
    path = write_plan_csv(plan, tmp_path / "plan.csv")
    rows = list(csv.DictReader(path.open(newline="")))
    assert tuple(rows[0]) == PLAN_CSV_COLUMNS and len(rows) == plan.n
    for i, r in enumerate(rows):
        assert int(r["waypoint"]) == i and float(r["s_mm"]) == pytest.approx(plan.stations_mm[i], abs=1e-6)
        assert int(r["ok"]) == int(plan.ok[i]) and r["reason"] == plan.reasons[i]
        if not np.all(np.isfinite(plan.T_world_tool[i])):
            assert r["x_mm"] == "" and r["speed_mm_s"] == "" and r["segment"] == "0"
            continue
        T = plan.T_world_tool[i]
        assert np.allclose([float(r[k]) for k in ("x_mm", "y_mm", "z_mm")], T[:3, 3], atol=1e-6)
        R = euler_xyz_to_matrix(float(r["c_deg"]), float(r["b_deg"]), float(r["a_deg"]))
        assert geodesic_deg(R, T[:3, :3]) < 1e-4
        assert float(r["speed_mm_s"]) == pytest.approx(plan.speed_mm_s[i], abs=1e-6)
        assert int(r["segment"]) == 1


def test_the_plan_csv_in_the_robot_base_matches_the_krl_targets(tmp_path):
    plan, cell = synthetic_plan(), default_cell()
    rows = list(csv.DictReader(write_plan_csv(plan, tmp_path / "p.csv", cell=cell).open(newline="")))
    want = base_targets(plan, cell)
    for i in (0, 4, 7):
        assert np.allclose([float(rows[i][k]) for k in ("x_mm", "y_mm", "z_mm")], want[i, :3, 3], atol=1e-6)
    assert [int(r["segment"]) for r in rows] == [1] * 5 + [0] + [2] * 6


def test_compas_loads_the_frames_back_with_their_speeds(tmp_path):
    import compas
    from compas.geometry import Frame

    plan = specimen_plan()
    path = write_compas_frames(plan, tmp_path / "frames.json")
    data = compas.json_load(str(path))
    planned = [i for i in range(plan.n) if np.all(np.isfinite(plan.T_world_tool[i]))]
    assert isinstance(data, list) and [d["waypoint"] for d in data] == planned
    for d in data:
        i = d["waypoint"]
        f = d["frame"]
        assert isinstance(f, Frame)
        T = plan.T_world_tool[i]
        assert np.allclose(list(f.point), T[:3, 3], atol=1e-9)
        assert np.allclose(list(f.xaxis), T[:3, 0], atol=1e-9)
        assert np.allclose(list(f.yaxis), T[:3, 1], atol=1e-9)
        assert np.allclose(list(f.zaxis), T[:3, 2], atol=1e-9)
        assert d["speed_mm_s"] == plan.speed_mm_s[i] and d["ok"] == bool(plan.ok[i])
        assert not math.isnan(d["flowrate_mm3_s"])


def test_exports_are_byte_reproducible(tmp_path):
    plan = synthetic_plan()
    a = write_compas_frames(plan, tmp_path / "a.json").read_bytes()
    b = write_compas_frames(plan, tmp_path / "b.json").read_bytes()
    assert a == b and b"guid" not in a
    assert write_plan_csv(plan, tmp_path / "a.csv").read_bytes() == write_plan_csv(plan, tmp_path / "b.csv").read_bytes()


def test_rejecting_something_that_is_not_a_plan(tmp_path):
    with pytest.raises(ValueError, match="plan"):
        write_plan_csv({"T_world_tool": np.eye(4)}, tmp_path / "x.csv")
    with pytest.raises(ValueError, match="plan"):
        write_compas_frames([], tmp_path / "x.json")
    assert not (tmp_path / "x.csv").exists()
