import csv
import dataclasses
from pathlib import Path

import cv2
import numpy as np
import pytest

from bimadapt.frames import invert, make_pose, pose_from_xyzabc
from bimadapt.localize.errors import RigFileError
from bimadapt.localize.machine import MachinePose, forward
from bimadapt.localize.mapping import fit_mapping
from bimadapt.localize.render import Plane, render_markers
from bimadapt.localize.rig import RigCamera, RigMarker
from bimadapt.localize.simulate import Scenario, SimulationOptions
from bimadapt.localize.site import load_site
from bimadapt.localize.tags import single_tag
from bimadapt.localize.commands import calibrate_mapping, track
from bimadapt.localize.track import FrameInput, Tracker

ROOT = Path(__file__).resolve().parents[2]
SITE = ROOT / "ifc_samples" / "sites" / "trench_site.ifc"


def _kinematic_mapping(sc):
    s = np.linspace(5.0, 705.0, 40)
    T = []
    for v in s:
        st = forward(sc.machine, MachinePose(0.0, 20.0, -90.0, v))
        T.append(invert(st.T_stick["stick_marker"]) @ st.T_stick["tooth"])
    return fit_mapping(s, np.array(T))


@pytest.fixture(scope="module")
def board_scene():
    sc = Scenario(SimulationOptions(marker="board", frames=3, seed=11))
    rig = sc.rig(_kinematic_mapping(sc))
    return sc, rig, list(sc.frames())


def test_the_tooth_is_found_within_a_centimetre_and_its_uncertainty(board_scene):
    sc, rig, frames = board_scene
    tr = Tracker(rig, load_site(SITE))
    for f in frames:
        r = tr.step(FrameInput(f.frame, {"tripod": f.image}, f.stroke_mm))
        assert r.ok, r.status
        err = r.T_site_tooth[:3, 3] - f.T_site_tooth[:3, 3]
        assert np.linalg.norm(err) < 10.0
        assert np.all(np.abs(err) < 4 * np.sqrt(np.diag(r.cov_mm2)) + 1.0)
        assert r.site is not None and np.isfinite(r.site.utility_distance_mm)


def test_a_frame_without_the_stick_marker_reports_it(board_scene):
    _, rig, _ = board_scene
    blank = np.full((1024, 1280), 110, np.uint8)
    assert Tracker(rig).step(FrameInput(0, {"tripod": blank}, 300.0)).status == "no_stick_marker"


def test_an_unreadable_image_reports_its_status(board_scene, tmp_path):
    _, rig, _ = board_scene
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"garbage")
    assert Tracker(rig).step(FrameInput(0, {"tripod": bad}, 300.0)).status == "unreadable_image"


def test_a_missing_stroke_reading_reports_no_bucket_input(board_scene):
    _, rig, frames = board_scene
    assert Tracker(rig).step(FrameInput(0, {"tripod": frames[0].image}, None)).status == "no_bucket_input"


def test_a_stroke_outside_the_calibrated_sweep_is_not_mapped(board_scene):
    _, rig, frames = board_scene
    assert Tracker(rig).step(FrameInput(0, {"tripod": frames[0].image}, 900.0)).status == "input_out_of_range"


def test_tracking_with_an_uncalibrated_mapping_is_refused(board_scene):
    sc, _, _ = board_scene
    with pytest.raises(RigFileError, match="mapping is missing"):
        Tracker(sc.rig(None))


def _occluded(sc, f, keep_fraction):
    """Re-render frame f with a grey panel in front of part of the stick board."""
    T_cs = f.T_camera_markers["stick"]
    panel = make_pose(t=[0.0, 0.0, 300.0])  # in front of the face (marker z points at the viewer)
    x0, x1, y0, y1 = sc.markers["stick"].extent_mm()
    cut = x0 + (x1 - x0) * keep_fraction
    plane = Plane(np.full((8, 8), 90.0, np.float32), (cut, x1 + 50, y0 - 50, y1 + 50), T_cs @ panel)
    return render_markers(sc.camera, [(sc.markers["stick"], T_cs)], sc.model, seed=3, extra_planes=[plane]).image


def test_a_partly_occluded_board_still_gives_the_tooth(board_scene):
    sc, rig, frames = board_scene
    f = frames[0]
    r = Tracker(rig).step(FrameInput(0, {"tripod": _occluded(sc, f, 0.5)}, f.stroke_mm))
    assert r.ok
    assert np.linalg.norm(r.T_site_tooth[:3, 3] - f.T_site_tooth[:3, 3]) < 20.0


def test_a_fully_occluded_marker_reports_no_stick_marker(board_scene):
    sc, rig, frames = board_scene
    f = frames[0]
    r = Tracker(rig).step(FrameInput(0, {"tripod": _occluded(sc, f, 0.0)}, f.stroke_mm))
    assert r.status == "no_stick_marker"


def test_a_cabin_camera_finds_the_site_through_a_sentinel_marker(board_scene):
    sc, rig, frames = board_scene
    f = frames[1]
    sentinel = single_tag("sentinel", 40, 584.0)
    # sentinel 1.5 m beyond the board, facing the camera like the stick marker
    T_cam_stick = f.T_camera_markers["stick"]
    T_cam_sent = make_pose(T_cam_stick[:3, :3], T_cam_stick[:3, 3] + np.array([1500.0, -600.0, 1500.0]))
    T_site_sent = sc.T_site_camera @ T_cam_sent
    img = render_markers(sc.camera, [(sc.markers["stick"], T_cam_stick), (sentinel, T_cam_sent)], sc.model, seed=5).image
    T_cluster_cam = pose_from_xyzabc(100.0, 0.0, 50.0, 0.0, 0.0, 5.0)
    cluster = dataclasses.replace(rig, cameras=(RigCamera("tripod", sc.camera, None, T_cluster_cam),),
                                  markers=rig.markers + (RigMarker(sentinel, "sentinel", T_site_sent),))
    r = Tracker(cluster).step(FrameInput(0, {"tripod": img}, f.stroke_mm))
    assert r.ok
    assert np.linalg.norm(r.T_site_tooth[:3, 3] - f.T_site_tooth[:3, 3]) < 40.0


def test_track_writes_one_csv_row_per_frame_and_a_plot(board_scene, tmp_path):
    _, rig, frames = board_scene
    rows = []
    for f in frames[:2]:
        cv2.imwrite(str(tmp_path / f"f{f.frame}.png"), f.image)
        rows.append(f"{f.frame},tripod,f{f.frame}.png,{f.stroke_mm}")
    (tmp_path / "frames.csv").write_text("frame,camera,image,stroke_mm\n" + "\n".join(rows) + "\n2,tripod,missing.png,300\n")
    res = track(rig, SITE, [tmp_path / "frames.csv"], tmp_path / "out")
    out = list(csv.DictReader(open(tmp_path / "out" / "track.csv")))
    assert [r["status"] for r in out] == ["ok", "ok", "unreadable_image"]
    assert out[0]["cut_fill"] in ("cut", "fill") and out[0]["warning"] in ("0", "1")
    assert (tmp_path / "out" / "track.png").stat().st_size > 1000
    assert len(res) == 3


def test_calibrating_the_mapping_from_a_rendered_sweep(tmp_path):
    sc = Scenario(SimulationOptions(marker="tag", calibration_frames=20, seed=2))
    rig = sc.rig()
    from bimadapt.localize.rig import save_rig
    from bimadapt.localize.simulate import _write_frames

    _write_frames(sc.calibration_frames(), tmp_path / "cal", "cal", tmp_path / "cal.csv", None)
    save_rig(rig, tmp_path / "rig.json")
    m, rot, n = calibrate_mapping(tmp_path / "rig.json", [tmp_path / "cal.csv"], tmp_path / "mapping.json", knots=4)
    assert n >= 16 and rot is None
    truth = _kinematic_mapping(sc)
    for s in (100.0, 350.0, 600.0):
        assert np.linalg.norm(m.T_at(s)[:3, 3] - truth.T_at(s)[:3, 3]) < 6.0


def test_frames_come_from_a_video_for_a_one_camera_rig(board_scene, tmp_path):
    from bimadapt.localize.errors import ImageError
    from bimadapt.localize.commands import read_frames

    _, rig, frames = board_scene
    path = tmp_path / "clip.avi"
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10, (1280, 1024), False)
    for f in frames[:2]:
        vw.write(f.image)
    vw.release()
    got = list(read_frames(rig, [path]))
    assert [g.frame for g in got] == [0, 1] and got[0].images["tripod"].shape == (1024, 1280)
    (tmp_path / "bad.avi").write_bytes(b"nope")
    with pytest.raises(ImageError, match="bad.avi"):
        list(read_frames(rig, [tmp_path / "bad.avi"]))


def test_the_camera_survey_uncertainty_widens_the_tooth_covariance(board_scene):
    _, rig, frames = board_scene
    f = frames[0]
    surveyed = dataclasses.replace(rig, cameras=(dataclasses.replace(rig.cameras[0], survey_sigma_mm=10.0, survey_sigma_deg=0.1, focal_sigma_pct=0.2),))
    a = Tracker(rig).step(FrameInput(0, {"tripod": f.image}, f.stroke_mm))
    b = Tracker(surveyed).step(FrameInput(0, {"tripod": f.image}, f.stroke_mm))
    assert np.all(np.sqrt(np.diag(b.cov_mm2)) >= 10.0)
    assert np.trace(b.cov_mm2) > np.trace(a.cov_mm2) + 3 * 100.0
    assert np.allclose(a.T_site_tooth, b.T_site_tooth)


@pytest.mark.parametrize("source", ["rotary_marker", "key_marker"])
def test_a_marker_bucket_input_calibrates_and_tracks(source):
    from bimadapt.localize.track import mapping_from_frames

    sc = Scenario(SimulationOptions(marker="tag", source=source, frames=2, calibration_frames=18, seed=4))
    cal = [FrameInput(f.frame, {"tripod": f.image}, None) for f in sc.calibration_frames()]
    m, rot, n = mapping_from_frames(sc.rig(), cal)
    assert rot is not None and n >= 16 and m.input_name.endswith("_deg")
    tr = Tracker(sc.rig(m, rot))
    for f in sc.frames():
        r = tr.step(FrameInput(f.frame, {"tripod": f.image}, None))
        assert r.ok, r.status
        assert np.linalg.norm(r.T_site_tooth[:3, 3] - f.T_site_tooth[:3, 3]) < 15.0
