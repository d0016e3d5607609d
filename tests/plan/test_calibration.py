"""Calibration records (seed 4.3.6) built from the shipped, reconstructed CSV data set."""

import math
import subprocess
import sys

import numpy as np
import pytest

from bimadapt.plan.calibration import (
    CalibrationFileError,
    FlowrateCalibration,
    RobotSpeedCalibration,
    SpecificVolumeCalibration,
    default_calibration_dir,
    load_calibrations,
    predict_deposit,
)


@pytest.fixture(scope="module")
def cal():
    return load_calibrations()


def test_caulk_specific_volume_reproduces_631_sd_8_over_8_tubes(cal):
    sv = cal.specific_volume
    assert sv.n == 8
    assert sv.mean_mm3_g == pytest.approx(631.0, abs=0.05)
    assert sv.sd_mm3_g == pytest.approx(8.0, abs=0.05)


def test_flowrate_fit_reproduces_239_at_12_5_psi_with_278_per_psi_and_sigma_35(cal):
    fr = cal.flowrate
    assert fr.predict(12.5) == pytest.approx(239.0, abs=0.05)
    assert fr.slope == pytest.approx(278.0, abs=0.1)
    assert fr.prediction_sigma(12.5) == pytest.approx(35.0, abs=0.05)
    # the on/off regulator's +-0.1 psi stray widens it toward the seed's 40
    assert 38.0 < fr.prediction_sigma_within(12.5, 0.1) <= 40.0
    assert fr.prediction_sigma(12.5, 0.07) == pytest.approx(40.0, abs=0.1)


def test_robot_speed_is_205_mm_s_at_100_percent(cal):
    rs = cal.robot_speed
    assert rs.speed_at_100_percent_mm_s == pytest.approx(205.0, abs=0.01)
    assert rs.percent_for(41.0) == pytest.approx(20.0, abs=0.01)


def test_least_squares_line_by_hand():
    fr = FlowrateCalibration.fit([1.0, 2.0, 3.0, 4.0], [1.0, 3.0, 2.0, 4.0])
    assert fr.slope == pytest.approx(0.8) and fr.predict(2.5) == pytest.approx(2.5)
    assert fr.residual_sigma == pytest.approx(math.sqrt(1.8 / 2))
    assert fr.prediction_sigma(2.5) == pytest.approx(math.sqrt(0.9 * (1 + 0.25)))
    assert RobotSpeedCalibration.fit([10, 20], [21.0, 40.0]).speed_at_100_percent_mm_s == pytest.approx(100 * 1010 / 500)
    assert SpecificVolumeCalibration.fit([630.0, 632.0], [1.0, 1.0]).sd_mm3_g == pytest.approx(math.sqrt(2))


def test_the_generator_reproduces_the_shipped_files_byte_for_byte(tmp_path, root):
    subprocess.run([sys.executable, str(root / "scripts" / "make_calibration_data.py"), "--out", str(tmp_path)],
                   check=True, capture_output=True)
    for p in default_calibration_dir().iterdir():
        assert (tmp_path / p.name).read_bytes() == p.read_bytes(), p.name


def test_a_missing_column_names_the_file_and_the_column(tmp_path):
    f = tmp_path / "robot_speed.csv"
    f.write_text("percent,distance_mm\n10,200\n")
    with pytest.raises(CalibrationFileError, match=r"robot_speed\.csv.*duration_s"):
        RobotSpeedCalibration.from_csv(f)
    f.write_text("percent,distance_mm,duration_s\n10,200,abc\n")
    with pytest.raises(CalibrationFileError, match=r"row 2.*duration_s"):
        RobotSpeedCalibration.from_csv(f)


def test_deposit_prediction_by_hand():
    # 3 waypoints 2 mm apart at 30 mm/s and 240 mm^3/s, sigma 24 (10 %): 8 mm^2, 32 mm^3 over 4 mm
    d = predict_deposit([2.0, 2.0], [30.0, 30.0, 30.0], 240.0, 24.0, 640.0, 8.0)
    np.testing.assert_allclose(d.area_mm2, 8.0)
    np.testing.assert_allclose(d.area_sigma_mm2, 0.8)
    assert d.volume_mm3 == pytest.approx(32.0) and d.volume_sigma_mm3 == pytest.approx(3.2)
    np.testing.assert_allclose(d.waypoint_volume_mm3, [8.0, 16.0, 8.0])
    np.testing.assert_allclose(d.waypoint_volume_sigma_mm3, [0.8, 1.6, 0.8])
    assert d.duration_s == pytest.approx(4.0 / 30.0)
    assert d.mass_g == pytest.approx(0.05)
    assert d.mass_sigma_g == pytest.approx(math.hypot(3.2 / 640, 32 * 8 / 640**2))
