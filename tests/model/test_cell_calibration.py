"""The [sensor.calibration] record of a cell file: read, written back, checked; used by perception."""

from __future__ import annotations

import dataclasses
import math

import pytest

from bimadapt.errors import CellFileError
from bimadapt.model.cell import SensorCalibration, default_cell, default_cell_path, dump_cell, load_cell
from bimadapt.pipeline import PerceptionOptions, options_from_cell

RECORD = """
[sensor.calibration]
method = "sphere least squares"
artefact = "sphere:d=50"
date = "2026-12-21T17:00:00+00:00"
poses = 30
points = 2400
residual_rms_mm = 0.071
condition_number = 13.3
sigma_mm = [0.15, 0.08, 0.03]
sigma_deg = [0.008, 0.015, 0.022]
fitted_diameter_mm = 50.03
"""


def _with(text: str, tmp_path):
    doc = default_cell_path().read_text(encoding="utf-8").replace("\n[dispenser]\n", text + "\n[dispenser]\n")
    p = tmp_path / "cell.toml"
    p.write_text(doc, encoding="utf-8")
    return p


def test_a_calibration_record_is_read_and_written_back(tmp_path):
    cell = load_cell(_with(RECORD, tmp_path))
    cal = cell.sensor.calibration
    assert cal.poses == 30 and cal.sigma_mm == (0.15, 0.08, 0.03) and cal.fitted_diameter_mm == 50.03
    assert cal.position_sigma_mm == pytest.approx(((0.15**2 + 0.08**2 + 0.03**2) / 3) ** 0.5)
    again = tmp_path / "again.toml"
    again.write_text(dump_cell(cell), encoding="utf-8")
    assert load_cell(again) == cell


def test_a_cell_without_a_record_has_none():
    assert default_cell().sensor.calibration is None


@pytest.mark.parametrize("edit, key", [
    ('sigma_mm = [0.15, 0.08]', "sensor.calibration.sigma_mm"),
    ('sigma_deg = [0.1, -0.1, 0.1]', "sensor.calibration.sigma_deg"),
    ('poses = 0', "sensor.calibration.poses"),
    ('colour = "red"', "sensor.calibration.colour"),
])
def test_a_bad_record_names_its_key(tmp_path, edit, key):
    k = edit.split(" = ")[0]
    lines = [ln for ln in RECORD.splitlines() if not ln.startswith(k + " ")] + [edit]
    with pytest.raises(CellFileError, match=key.replace(".", r"\.")):
        load_cell(_with("\n".join(lines), tmp_path))


def test_perception_takes_the_sensor_pose_sigma_from_the_repeatability_and_the_calibration_record():
    from bimadapt.hardware.repeatability import Repeatability

    cell = default_cell()
    rp = Repeatability(0.03, 0.01)  # the shipped cell's datasheet figures, per ISO 9283
    o0 = options_from_cell(PerceptionOptions(), cell)  # no record: the robot's repeatability alone
    assert (o0.sensor_pose_sigma_mm, o0.sensor_pose_sigma_deg) == pytest.approx((rp.sigma_mm, rp.sigma_deg))
    cal = SensorCalibration("m", "sphere:d=50", "2026-12-21", 30, 0.07, 13.0, (0.03, 0.04, 0.0), (0.01, 0.0, 0.0))
    cell = dataclasses.replace(cell, sensor=dataclasses.replace(cell.sensor, calibration=cal))
    o = options_from_cell(PerceptionOptions(), cell)
    assert o.sensor_pose_sigma_mm == pytest.approx(math.hypot(rp.sigma_mm, cal.position_sigma_mm))
    assert o.sensor_pose_sigma_deg == pytest.approx(math.hypot(rp.sigma_deg, cal.orientation_sigma_deg))
    o2 = options_from_cell(PerceptionOptions(sensor_pose_sigma_mm=0.03), cell)
    assert o2.sensor_pose_sigma_mm == pytest.approx(math.sqrt(0.03**2 + rp.sigma_mm**2 + cal.position_sigma_mm**2))
    # a robot stated twice as repeatable halves its share
    robots = tuple(dataclasses.replace(r, repeatability=Repeatability(0.015, 0.005)) if r.name == cell.sensor.robot
                   else r for r in cell.robots)
    o3 = options_from_cell(PerceptionOptions(), dataclasses.replace(cell, robots=robots))
    assert o3.sensor_pose_sigma_mm == pytest.approx(math.hypot(rp.sigma_mm / 2, cal.position_sigma_mm))


def test_a_tool_calibration_record_is_read_written_back_and_checked(tmp_path):
    from bimadapt.model.cell import ToolCalibration, write_cell

    cell = default_cell()
    rec = ToolCalibration(method="four-point", date="2026-12-21T19:00:00+00:00", poses=6, residual_rms_mm=0.04,
                          sigma_mm=(0.02, 0.03, 0.01))
    robots = tuple(dataclasses.replace(r, tool_calibration=rec) if r.name == "dispenser_arm" else r for r in cell.robots)
    p = write_cell(dataclasses.replace(cell, robots=robots), tmp_path / "tcp.toml")
    back = load_cell(p)
    assert back.robot("dispenser_arm").tool_calibration == rec
    assert back.robot("sensor_arm").tool_calibration is None
    bad = p.read_text(encoding="utf-8").replace("sigma_mm = [0.02, 0.03, 0.01]", "sigma_mm = [0.02, -1.0, 0.01]")
    (tmp_path / "bad.toml").write_text(bad, encoding="utf-8")
    with pytest.raises(CellFileError, match="robots.dispenser_arm.tool_calibration.sigma_mm"):
        load_cell(tmp_path / "bad.toml")


def test_adapts_options_take_the_cells_calibration_and_speed_limits():
    from bimadapt.pipeline import AdaptOptions
    from bimadapt.plan.planner import FillPlanOptions
    from bimadapt.plan.speed import SpeedLimits

    cal = SensorCalibration("m", "sphere:d=50", "2026-12-21", 30, 0.07, 13.0, (0.03, 0.04, 0.0), (0.01, 0.0, 0.0))
    cell = default_cell()
    cell = dataclasses.replace(cell, sensor=dataclasses.replace(cell.sensor, calibration=cal))
    merged = options_from_cell(AdaptOptions(force=True, plan=FillPlanOptions(min_gap_width_mm=1.5)), cell)
    assert merged.perception == options_from_cell(PerceptionOptions(), cell) != PerceptionOptions()
    assert merged.plan.limits == SpeedLimits.from_cell(cell) != FillPlanOptions().limits
    assert merged.plan.min_gap_width_mm == 1.5 and merged.force  # what was asked is kept
    assert options_from_cell(AdaptOptions(), None) == AdaptOptions()


def test_a_cell_with_a_larger_calibrated_uncertainty_gives_larger_per_profile_sigmas_in_the_bench():
    from bimadapt.bench import Case, run_case
    from bimadapt.demo import ROOT

    case = Case("specimen/left-right", "ideal", str(ROOT / "ifc_samples" / "specimen_butt_joint.ifc"), "left-right",
                "gocator2350", seed=5, plan={"step_mm": 20.0})

    def cell_with(mm, deg):
        cal = SensorCalibration("m", "sphere:d=50", "2026-12-21", 30, 0.01, 13.0, (mm,) * 3, (deg,) * 3)
        c = default_cell()
        return dataclasses.replace(c, sensor=dataclasses.replace(c.sensor, calibration=cal))

    small, large = run_case(case, cell=cell_with(0.002, 0.001)), run_case(case, cell=cell_with(0.1, 0.05))
    assert small["sensor_pose_sigma_mm"] == pytest.approx(options_from_cell(PerceptionOptions(), cell_with(0.002, 0.001))
                                                          .sensor_pose_sigma_mm)
    assert large["sensor_pose_sigma_mm"] > 5 * small["sensor_pose_sigma_mm"]
    assert large["sensor_pose_sigma_deg"] > 5 * small["sensor_pose_sigma_deg"]
    assert large["sigma_lateral_median_mm"] > small["sigma_lateral_median_mm"] + 0.05
