import numpy as np
import pytest

from bimadapt.frames import geodesic_deg, make_pose, rot_x, rot_y, transform_points
from bimadapt.localize.camera import FIREFLY_MV_6MM, Camera
from bimadapt.localize.errors import CameraFileError
from bimadapt.localize.pose import PoseOptions, estimate_marker_pose, point_covariance
from bimadapt.localize.render import render_markers
from bimadapt.localize.tags import TagDetection, detect_tags, single_tag, stick_board

CAM = FIREFLY_MV_6MM


def _synthetic(marker, T, sigma, rng, camera=CAM):
    dets = []
    for t in marker.tags:
        uv = camera.project(transform_points(T, t.corners()))
        dets.append(TagDetection(t.tag_id, uv + rng.normal(0, sigma, uv.shape), 100.0, 0))
    return dets


def test_a_rendered_tag_pose_is_within_its_covariance():
    m = single_tag("t", 3, 584.0)
    T = make_pose(rot_x(180.0) @ rot_y(30.0), [200.0, -100.0, 4000.0])
    shot = render_markers(CAM, [(m, T)], seed=1)
    mp = estimate_marker_pose(detect_tags(shot.image), m, CAM)
    assert mp.ok and mp.tag_ids == (3,)
    err = mp.T_camera_marker[:3, 3] - T[:3, 3]
    assert np.all(np.abs(err) < 3 * mp.sigma_mm)
    assert geodesic_deg(mp.T_camera_marker[:3, :3], T[:3, :3]) < 3 * mp.sigma_deg.max()


def test_a_board_pins_the_rotation_better_than_one_tag():
    T = make_pose(rot_x(180.0) @ rot_y(10.0), [0.0, 0.0, 5000.0])
    rng, opts = np.random.default_rng(0), PoseOptions(pixel_sigma_px=0.2)
    s_tag = estimate_marker_pose(_synthetic(single_tag("t", 3, 584.0), T, 0.2, rng), single_tag("t", 3, 584.0), CAM, opts)
    s_board = estimate_marker_pose(_synthetic(stick_board(), T, 0.2, rng), stick_board(), CAM, opts)
    assert s_board.sigma_deg.max() < 0.5 * s_tag.sigma_deg.max()


def test_the_covariance_matches_the_monte_carlo_scatter():
    m = single_tag("t", 3, 584.0)
    T = make_pose(rot_x(180.0) @ rot_y(35.0), [0.0, 0.0, 4000.0])
    rng = np.random.default_rng(1)
    opts = PoseOptions(pixel_sigma_px=0.3)
    poses = [estimate_marker_pose(_synthetic(m, T, 0.3, rng), m, CAM, opts) for _ in range(300)]
    z = np.array([p.T_camera_marker[2, 3] for p in poses])
    predicted = np.median([p.sigma_mm[2] for p in poses])
    assert 0.7 < z.std() / predicted < 1.4


def test_both_ippe_solutions_are_kept_for_a_frontal_tag():
    m = single_tag("t", 3, 584.0)
    T = make_pose(rot_x(180.0), [0.0, 0.0, 7600.0])
    mp = estimate_marker_pose(_synthetic(m, T, 0.05, np.random.default_rng(2)), m, CAM)
    assert mp.alternative is not None and mp.ambiguous


def test_a_prior_pose_resolves_the_flip_in_a_sequence():
    m = single_tag("t", 3, 584.0)
    T = make_pose(rot_x(180.0) @ rot_y(2.0), [0.0, 0.0, 7600.0])
    rng = np.random.default_rng(5)
    wins = 0
    for _ in range(40):
        d = _synthetic(m, T, 0.3, rng)
        mp = estimate_marker_pose(d, m, CAM, prior=T)
        if mp.ambiguous and mp.resolved_by == "temporal":
            assert geodesic_deg(mp.T_camera_marker[:3, :3], T[:3, :3]) <= geodesic_deg(mp.alternative[:3, :3], T[:3, :3])
            wins += 1
        elif mp.ambiguous:
            # one minimum whose mirror is nearer the prior: no solution to pick, left unresolved
            assert mp.resolved_by == "reprojection"
            assert geodesic_deg(mp.alternative[:3, :3], T[:3, :3]) < geodesic_deg(mp.T_camera_marker[:3, :3], T[:3, :3])
    assert wins > 10


def test_an_unresolved_flip_widens_the_covariance():
    m = single_tag("t", 3, 584.0)
    T = make_pose(rot_x(180.0) @ rot_y(2.0), [0.0, 0.0, 7600.0])
    rng = np.random.default_rng(5)
    for _ in range(40):
        d = _synthetic(m, T, 0.3, rng)
        a, b = estimate_marker_pose(d, m, CAM), estimate_marker_pose(d, m, CAM, prior=T)
        if a.ambiguous and a.resolved_by == "reprojection":
            assert a.sigma_deg.max() >= b.sigma_deg.max() - 1e-9
            return
    pytest.fail("no ambiguous frame drawn")


def test_a_marker_out_of_view_reports_not_detected():
    mp = estimate_marker_pose([], single_tag("t", 3, 584.0), CAM)
    assert mp.status == "not_detected" and not mp.ok and mp.T_camera_marker is None


def test_an_uncalibrated_camera_is_refused():
    cam = Camera(1280, 1024, 1000.0, 1000.0, 640.0, 512.0, calibrated=False)
    with pytest.raises(CameraFileError, match="not calibrated"):
        estimate_marker_pose([], single_tag("t", 3, 584.0), cam)


def test_a_tag_of_another_marker_is_ignored():
    m = single_tag("t", 3, 584.0)
    other = single_tag("o", 4, 584.0)
    d = _synthetic(other, make_pose(rot_x(180.0), [0.0, 0.0, 4000.0]), 0.1, np.random.default_rng(0))
    assert estimate_marker_pose(d, m, CAM).status == "not_detected"


def test_a_point_far_from_the_marker_is_less_certain_than_its_centre():
    m = single_tag("t", 3, 584.0)
    mp = estimate_marker_pose(_synthetic(m, make_pose(rot_x(180.0) @ rot_y(20.0), [0.0, 0.0, 5000.0]), 0.2, np.random.default_rng(0)), m, CAM)
    assert np.trace(point_covariance(mp, [0.0, -1500.0, 0.0])) > np.trace(point_covariance(mp, [0.0, 0.0, 0.0]))


def test_the_marker_pose_command_writes_a_row_per_image_and_marker(tmp_path):
    import csv

    import cv2

    from bimadapt.localize.camera import save_camera
    from bimadapt.localize.commands import marker_pose

    m = single_tag("stick", 3, 584.0)
    T = make_pose(rot_x(180.0) @ rot_y(30.0), [0.0, 0.0, 4000.0])
    cv2.imwrite(str(tmp_path / "a.png"), render_markers(CAM, [(m, T)], seed=0).image)
    (tmp_path / "b.png").write_bytes(b"broken")
    save_camera(CAM, tmp_path / "camera.json")
    marker_pose(tmp_path / "camera.json", ["stick:id=3,size=584", "other:id=9,size=584"],
                [tmp_path / "a.png", tmp_path / "b.png"], tmp_path / "poses.csv")
    rows = list(csv.DictReader(open(tmp_path / "poses.csv")))
    assert [(r["marker"], r["status"]) for r in rows] == [("stick", "ok"), ("other", "not_detected"),
                                                          ("stick", "unreadable_image"), ("other", "unreadable_image")]
    assert abs(float(rows[0]["z_mm"]) - 4000.0) < 3 * float(rows[0]["sz_mm"]) + 1.0


def _near_ambiguity(distance_mm, off_deg, lateral_mm=1500.0):
    """A 584 mm tag on a plumb face whose normal is off_deg from the line of sight."""
    los = np.degrees(np.arctan2(lateral_mm, distance_mm))
    return make_pose(rot_x(180.0) @ rot_y(-(los - off_deg)), [lateral_mm, 0.0, distance_mm])


def test_a_tag_almost_along_the_line_of_sight_never_gives_a_confident_wrong_pose():
    # the reported geometry: 7.6 m, 1.5 m to the side, the tag 8.8 deg off the line of sight, corner
    # errors of 0.2 px (the best fit's RMS near 0.15 px), as the options state them; and the
    # fronto-parallel worst case
    from bimadapt.localize.pose import rotation_sigmas

    m = single_tag("t", 3, 584.0)
    rng = np.random.default_rng(19)
    opts = PoseOptions(pixel_sigma_px=0.2, corner_sigma_px=0.2)
    wrong = 0
    for off in (0.0, 8.8):
        T = _near_ambiguity(7600.0, off)
        for _ in range(60):
            mp = estimate_marker_pose(_synthetic(m, T, 0.2, rng), m, CAM, opts)
            if geodesic_deg(mp.T_camera_marker[:3, :3], T[:3, :3]) > 5.0:
                wrong += 1
                assert mp.ambiguous or rotation_sigmas(mp, T[:3, :3]) <= 3.0
    assert wrong > 5  # the geometry does produce wrong poses: the check above is exercised


def test_an_ambiguous_pose_states_a_covariance_that_covers_its_rival():
    from bimadapt.localize.pose import rotation_sigmas

    m = single_tag("t", 3, 584.0)
    rng = np.random.default_rng(7)
    T = _near_ambiguity(7600.0, 0.0)
    seen = 0
    for _ in range(30):
        mp = estimate_marker_pose(_synthetic(m, T, 0.2, rng), m, CAM)
        if mp.ambiguous and mp.resolved_by == "reprojection":
            seen += 1
            assert rotation_sigmas(mp, mp.alternative[:3, :3]) <= 3.0 + 1e-6
    assert seen > 0


def test_a_tag_well_off_the_line_of_sight_stays_unique_and_tight():
    m = single_tag("t", 3, 584.0)
    T = _near_ambiguity(4600.0, 30.0)
    mp = estimate_marker_pose(_synthetic(m, T, 0.05, np.random.default_rng(3)), m, CAM)
    assert not mp.ambiguous and mp.resolved_by == "unique" and mp.sigma_deg.max() < 0.5


def test_the_mirrored_pose_reflects_the_normal_about_the_line_of_sight():
    from bimadapt.localize.pose import mirrored_pose

    T = _near_ambiguity(7600.0, 8.8)
    M = mirrored_pose(T)
    v = T[:3, 3] / np.linalg.norm(T[:3, 3])
    assert np.allclose(M[:3, 3], T[:3, 3])
    assert abs(np.degrees(np.arccos(M[:3, 2] @ -v)) - np.degrees(np.arccos(T[:3, 2] @ -v))) < 1e-9
    assert abs(geodesic_deg(M[:3, :3], T[:3, :3]) - 2 * 8.8) < 1e-6
    assert np.allclose(mirrored_pose(M), T, atol=1e-9)


def test_two_markers_of_one_name_are_refused(tmp_path):
    from bimadapt.localize.errors import MarkerSpecError
    from bimadapt.localize.commands import marker_pose

    with pytest.raises(MarkerSpecError, match="'stick'"):
        marker_pose(CAM, ["stick:id=3,size=584", "stick:id=4,size=584"], [], tmp_path / "p.csv")


def test_unrelated_stills_are_not_resolved_by_the_previous_image(tmp_path):
    import cv2

    from bimadapt.localize.commands import marker_pose

    m = single_tag("t", 3, 584.0)
    T = make_pose(rot_x(180.0) @ rot_y(1.0), [0.0, 0.0, 7600.0])
    paths = []
    for k in range(4):
        p = tmp_path / f"{k}.png"
        cv2.imwrite(str(p), render_markers(CAM, [(m, T)], seed=k).image)
        paths.append(p)
    seq = marker_pose(CAM, [m], paths, tmp_path / "seq.csv")
    stills = marker_pose(CAM, [m], paths, tmp_path / "stills.csv", sequence=False)
    assert all(r["resolved_by"] != "temporal" for r in stills)
    assert any(r["resolved_by"] == "temporal" for r in seq[1:]) or all(not r["ambiguous"] for r in seq)
