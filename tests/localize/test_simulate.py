import csv

import numpy as np

from bimadapt.localize.simulate import Scenario, SimulationOptions, simulate
from bimadapt.localize.commands import track


def test_random_poses_keep_the_working_distances_and_are_seeded():
    a = Scenario(SimulationOptions(frames=12, seed=4)).random_poses()
    b = Scenario(SimulationOptions(frames=12, seed=4)).random_poses()
    assert [p for p, _, _ in a] == [p for p, _, _ in b]
    d = np.array([x for _, x, _ in a])
    assert np.all((d >= 3700.0) & (d <= 6100.0))
    assert all(y < 70.0 for _, _, y in a)


def test_simulate_writes_a_sequence_that_track_reads(tmp_path):
    r = simulate(tmp_path, SimulationOptions(frames=2, calibration_frames=18, mapping_knots=4, seed=3, checkerboards=0))
    assert r["calibration_frames_used"] >= 16
    res = track(r["rig"], None, [r["frames"]], tmp_path / "out")
    truth = list(csv.DictReader(open(r["truth"])))
    assert len(res) == len(truth) == 2
    for x, t in zip(res, truth):
        assert x.ok
        e = x.T_site_tooth[:3, 3] - [float(t["x_mm"]), float(t["y_mm"]), float(t["z_mm"])]
        assert np.linalg.norm(e) < 30.0


def test_simulated_checkerboards_calibrate_the_firefly_camera(tmp_path):
    from bimadapt.localize.camera import FIREFLY_MV_6MM, calibrate_camera
    from bimadapt.localize.simulate import checkerboard_views

    res = calibrate_camera(checkerboard_views(FIREFLY_MV_6MM, 5, seed=1), tmp_path / "camera.json")
    assert len(res.used) == 5
    assert abs(res.camera.fx / FIREFLY_MV_6MM.fx - 1) < 0.01 and abs(res.camera.cx - FIREFLY_MV_6MM.cx) < 5
