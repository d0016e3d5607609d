import json

import numpy as np
import pytest

from bimadapt.frames import make_pose, rot_x, rot_y
from bimadapt.localize.camera import (FIREFLY_MV_6MM, Camera, CheckerboardOptions, calibrate_camera,
                                      load_camera, save_camera)
from bimadapt.localize.errors import CalibrationError, CameraFileError, ImageError
from bimadapt.localize.render import render_checkerboard

SMALL = Camera(640, 512, 566.0, 566.0, 319.5, 255.5, name="half firefly")


def test_the_firefly_preset_has_the_6mm_lens_focal_length():
    assert FIREFLY_MV_6MM.size == (1280, 1024)
    assert FIREFLY_MV_6MM.fx == pytest.approx(1132.1, abs=0.1)


def test_projecting_the_optical_axis_lands_on_the_principal_point():
    uv = FIREFLY_MV_6MM.project([[0.0, 0.0, 5000.0]])
    assert np.allclose(uv, [[639.5, 511.5]])


def test_undistorting_inverts_the_lens_distortion():
    cam = Camera(640, 512, 566.0, 566.0, 319.5, 255.5, distortion=(-0.2, 0.05, 0.001, -0.001, 0.0))
    ideal = Camera(640, 512, 566.0, 566.0, 319.5, 255.5)
    P = np.array([[300.0, -200.0, 1000.0], [-100.0, 150.0, 800.0]])
    assert np.allclose(cam.undistort_pixels(cam.project(P)), ideal.project(P), atol=1e-3)


def test_projecting_rejects_points_of_the_wrong_shape():
    with pytest.raises(ValueError, match="points"):
        SMALL.project(np.zeros((3, 2)))


def _board_views(camera, n=8):
    opts = CheckerboardOptions(inner_corners=(9, 6), square_mm=30.0)
    rng = np.random.default_rng(3)
    imgs = []
    for k in range(n):
        R = rot_x(180.0 + rng.uniform(-30, 30)) @ rot_y(rng.uniform(-30, 30))
        centre_board = np.array([4 * 30.0, 2.5 * 30.0, 0.0])
        t = np.array([rng.uniform(-60, 60), rng.uniform(-40, 40), rng.uniform(550, 800)]) - R @ centre_board
        imgs.append(render_checkerboard(camera, make_pose(R, t), opts, seed=k))
    return imgs, opts


def test_calibrating_from_rendered_checkerboards_recovers_the_intrinsics(tmp_path):
    truth = Camera(640, 512, 566.0, 570.0, 322.0, 250.0, distortion=(-0.15, 0.05, 0.0, 0.0, 0.0))
    imgs, opts = _board_views(truth)
    res = calibrate_camera(imgs, tmp_path / "camera.json", opts)
    cam = load_camera(tmp_path / "camera.json")
    assert res.rms_px < 0.3
    assert cam.fx == pytest.approx(566.0, rel=0.01) and cam.fy == pytest.approx(570.0, rel=0.01)
    assert abs(cam.cx - 322.0) < 3 and abs(cam.cy - 250.0) < 3
    assert cam.distortion[0] == pytest.approx(-0.15, abs=0.03)


def test_saving_and_loading_a_camera_round_trips(tmp_path):
    save_camera(FIREFLY_MV_6MM, tmp_path / "c.json")
    assert load_camera(tmp_path / "c.json") == FIREFLY_MV_6MM


def test_loading_an_uncalibrated_camera_is_refused(tmp_path):
    p = tmp_path / "c.json"
    p.write_text(json.dumps({"format": "bimadapt-camera", "width": 1280, "height": 1024}))
    with pytest.raises(CameraFileError, match="not calibrated"):
        load_camera(p)
    p.write_text(json.dumps({**FIREFLY_MV_6MM.to_dict(), "calibrated": False}))
    with pytest.raises(CameraFileError, match="not calibrated"):
        load_camera(p)


def test_calibrating_from_an_unreadable_image_names_the_file(tmp_path):
    bad = tmp_path / "broken.png"
    bad.write_bytes(b"not a png")
    with pytest.raises(ImageError, match="broken.png"):
        calibrate_camera([bad], tmp_path / "c.json")
    assert not (tmp_path / "c.json").exists()


def test_calibrating_with_too_few_boards_is_refused(tmp_path):
    blank = [np.full((512, 640), 120, np.uint8)] * 5
    with pytest.raises(CalibrationError, match="found in 0 images"):
        calibrate_camera(blank, tmp_path / "c.json")
