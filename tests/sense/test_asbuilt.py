"""As-built generators and their ground truth."""

import json
import math

import numpy as np
import pytest
import trimesh

from bimadapt.errors import BimAdaptError, GeometryError
from bimadapt.frames import invert, pose_from_xyzabc, transform_points
from bimadapt.sense import asbuilt as ab_mod
from bimadapt.sense.asbuilt import (
    ARBITRARY_OBJECT_POSES,
    AsBuiltSpecError,
    VirtualJointOptions,
    arbitrary_object,
    asbuilt_from_spec,
    door_frame,
    random_joint,
    specimen,
    specimen_step_mm,
    virtual_joint,
    virtual_joint_deviations,
    with_background,
    with_believed_error,
    with_cable,
    with_occluder,
)

SPECIMEN_NAMES = ["straight", "left-right", "up-down", "roll", "narrow-wide"]
MOUNT = pose_from_xyzabc(2.5, -3.0, 1.5, 0.8, -0.6, 1.2)


def closed_form(name, x):
    """Eqs 4.42-4.51 typed from the seed: (y_A, z_A, y_B, z_B) of the upper corners, B = wrkpc 1."""
    f = 2 * np.sin(np.pi * x / 50) + np.sin(2 * np.pi * x / 50)
    zero = np.zeros_like(x)
    if name == "straight":
        y1 = 2 + zero
        return -y1, zero, y1, zero
    if name == "left-right":
        y1 = 1.4481 * f + 2
        return y1 - 4, zero, y1, zero
    if name == "up-down":
        z1 = 0.7014 * f
        return -2 + zero, z1, 2 + zero, z1
    if name == "roll":
        z1 = -0.2802 * f
        return -2 + zero, -z1, 2 + zero, z1
    y1 = -0.3849 * f + 2
    return -y1, zero, y1, zero


def assert_watertight(ab):
    for oid, (v, f) in ab.meshes.items():
        m = trimesh.Trimesh(v, f, process=False)
        assert m.is_watertight and m.is_winding_consistent and m.volume > 0, oid


@pytest.mark.parametrize("name", SPECIMEN_NAMES)
def test_specimen_corners_lie_on_the_closed_form_curves_as_designed(name):
    ab = specimen(name, mount=None)
    s = np.linspace(0.0, 100.0, 37)
    tr = ab.truth_at(s)
    assert tr.valid.all()
    ya, za, yb, zb = closed_form(name, s)
    c = tr.corners
    np.testing.assert_allclose(c[:, :, 0], np.repeat(s[:, None], 4, 1), atol=1e-6)
    np.testing.assert_allclose(c[:, 0, 1], ya, atol=1e-6)
    np.testing.assert_allclose(c[:, 0, 2], za, atol=1e-6)
    np.testing.assert_allclose(c[:, 2, 1], yb, atol=1e-6)
    np.testing.assert_allclose(c[:, 2, 2], zb, atol=1e-6)
    np.testing.assert_allclose(c[:, 1], c[:, 0] - [0, 0, 15], atol=1e-9)
    np.testing.assert_allclose(c[:, 3], c[:, 2] - [0, 0, 15], atol=1e-9)


@pytest.mark.parametrize("name", SPECIMEN_NAMES)
def test_a_mounted_specimens_corners_are_the_closed_form_moved_by_the_mount(name):
    ab = specimen(name, mount=MOUNT)
    s = np.linspace(5.0, 95.0, 19)
    tr = ab.truth_at(s)
    assert tr.valid.all()
    np.testing.assert_allclose(tr.corners[..., 0], np.repeat(s[:, None], 4, 1), atol=1e-9)  # in the scan plane
    local = transform_points(invert(MOUNT), tr.corners.reshape(-1, 3)).reshape(-1, 4, 3)
    # each corner sits on its own curve (the tilted scan plane cuts p1 and p2 at different x)
    for k, (iy, iz, depth) in ((0, (0, 1, 0)), (1, (0, 1, 15)), (2, (2, 3, 0)), (3, (2, 3, 15))):
        cf = closed_form(name, local[:, k, 0])
        np.testing.assert_allclose(local[:, k, 1], cf[iy], atol=1e-6)
        np.testing.assert_allclose(local[:, k, 2], cf[iz] - depth, atol=1e-6)
    assert ab.object_poses["A"] == pytest.approx(MOUNT)


def test_the_straight_specimens_gap_frames_are_the_designed_frames():
    ab = specimen("straight", mount=None)
    tr = ab.truth
    assert len(tr.stations_mm) == 51
    for s, F in zip(tr.stations_mm, tr.T_world_gap):
        expected = ab.T_world_joint.copy()
        expected[:3, 3] += s * expected[:3, 2]
        np.testing.assert_allclose(F, expected, atol=1e-12)
    np.testing.assert_allclose(tr.width_mm, 4.0)
    np.testing.assert_allclose(tr.area_mm2, 8.0)


@pytest.mark.parametrize(
    "name, axis, deg", [("left-right", "yaw", 20.0), ("up-down", "pitch", 10.0), ("roll", "roll", 20.0)]
)
def test_the_specimens_deviate_by_the_seeds_maximum_angles(name, axis, deg):
    tr = specimen(name, mount=None).truth_at(np.linspace(0.0, 100.0, 1201))
    g, n = tr.T_world_gap[:, :3, 2], tr.T_world_gap[:, :3, 1]
    if axis == "yaw":
        ang = np.degrees(np.arctan2(g[:, 1], g[:, 0]))
    elif axis == "pitch":
        ang = np.degrees(np.arctan2(g[:, 2], g[:, 0]))
    else:
        ang = np.degrees(np.arctan2(-n[:, 1], n[:, 2]))
    assert np.max(np.abs(ang)) == pytest.approx(deg, abs=0.05)


def test_the_narrow_wide_joint_spans_two_to_six_mm():
    tr = specimen("narrow-wide", mount=None).truth_at(np.linspace(0.0, 100.0, 601))
    assert tr.width_mm.min() == pytest.approx(2.0, abs=1e-3)
    assert tr.width_mm.max() == pytest.approx(6.0, abs=1e-3)
    # flush fill of a rectangular gap, R = 0.5: area = w^2 / 2
    np.testing.assert_allclose(tr.area_mm2, tr.width_mm**2 / 2, rtol=1e-12)


@pytest.mark.parametrize("name", SPECIMEN_NAMES)
def test_specimen_meshes_are_watertight_and_faithful_to_the_curves(name):
    ab = specimen(name)
    assert_watertight(ab)
    h, err = specimen_step_mm(name)
    assert h <= 0.25 and err < 1e-3
    assert ab.extra["mesh_chord_error_mm"] == err
    v = transform_points(invert(specimen(name).object_poses["B"]), ab.meshes["B"][0])
    assert v[:, 1].max() == pytest.approx(100.0) and v[:, 0].min() == pytest.approx(0.0)


def test_stations_beyond_a_mounted_specimens_end_are_not_valid():
    ab = specimen("left-right", mount=pose_from_xyzabc(3.0, 0, 0, 0, 0, 0))
    tr = ab.truth_at([0.0, 2.0, 50.0])
    assert list(tr.valid) == [False, False, True]
    assert np.all(np.isnan(tr.corners[0])) and np.isnan(tr.width_mm[0])
    js = json.loads(json.dumps(tr.to_json(), allow_nan=False))
    assert js["corners"][0] is None and js["width_mm"][2] == pytest.approx(4.0)


def test_the_default_mount_is_a_few_mm_and_about_a_degree_and_seeded():
    a, b = specimen("straight"), specimen("straight")
    assert a.params["mount"] == b.params["mount"]
    assert specimen("straight", seed=1).params["mount"] != a.params["mount"]
    x, y, z, *ang = a.extra["mount_xyzabc"]
    assert 0 < math.hypot(x, y, z) < 15 and 0 < max(abs(v) for v in ang) < 3


def test_the_virtual_joint_deviations_have_the_seeds_statistics():
    o = VirtualJointOptions()
    d = [virtual_joint_deviations(seed, o) for seed in range(40)]

    def pooled(key, centre=0.0):
        return np.concatenate([np.ravel(x[key]) for x in d]) - centre

    for key, sigma, centre in [
        ("x_mm", 10.0, 0.0),
        ("z_mm", 3.0, 0.0),
        ("b_deg", 1.0, 0.0),
        ("corner_deg", 3.0, 0.0),
        ("workpiece_deg", 1.0, 0.0),
        ("thickness_mm", 0.5, 25.0),
        ("preparation_deg", 1.0, 0.0),
    ]:
        v = pooled(key, centre)
        assert abs(v.mean()) < 4 * sigma / math.sqrt(len(v)), key
        assert 0.85 * sigma < v.std() < 1.15 * sigma, key
    gap = pooled("gap_mm")
    assert gap.min() >= o.min_gap_mm and 0.85 * 25 / 3 < gap.std() < 1.15 * 25 / 3
    idx = np.stack([x["index"] for x in d])
    assert idx.shape == (40, 12) and np.all(np.diff(idx, axis=1) > 0)
    jitter = idx - 8 * np.arange(12)
    assert 0.7 < jitter.std() < 1.3


def test_the_virtual_joint_passes_through_its_transition_slices():
    ab = virtual_joint(seed=5)
    dev = virtual_joint_deviations(5)
    assert len(ab.stations_mm) == 83 and ab.length_mm == 415.0
    tr = ab.truth
    assert tr.valid.all()
    inside = (dev["index"] >= 0) & (dev["index"] < 83)
    i = dev["index"][inside]
    centre = tr.T_world_gap[i, :3, 3]
    np.testing.assert_allclose(centre[:, 0], dev["x_mm"][inside], atol=1e-9)  # lateral = world x
    np.testing.assert_allclose(centre[:, 2], 50.0 + dev["z_mm"][inside], atol=1e-9)  # vertical = world z
    np.testing.assert_allclose(centre[:, 1], 2.5 + 5.0 * i, atol=1e-9)
    np.testing.assert_allclose(tr.width_mm[i], dev["gap_mm"][inside], atol=1e-9)
    # workpiece A lies at world x > 0 (x_joint = -x world), B at x < 0
    assert ab.meshes["A"][0][:, 0].mean() > 0 > ab.meshes["B"][0][:, 0].mean()
    assert_watertight(ab)


def test_the_virtual_joint_is_reproducible_for_a_seed():
    a, b, c = virtual_joint(seed=11), virtual_joint(seed=11), virtual_joint(seed=12)
    np.testing.assert_array_equal(a.meshes["A"][0], b.meshes["A"][0])
    np.testing.assert_array_equal(a.truth.corners, b.truth.corners)
    assert not np.allclose(a.meshes["A"][0], c.meshes["A"][0])


def test_truth_between_virtual_slices_is_on_the_mesh_corner_edges():
    ab = virtual_joint(seed=2)
    tr = ab.truth_at([10.0, 12.5])  # halfway between the slices at 7.5 and 12.5, and on one
    both = ab.truth_at([7.5, 12.5]).corners
    np.testing.assert_allclose(tr.corners[0], both.mean(axis=0), atol=1e-9)
    np.testing.assert_allclose(tr.corners[1], both[1], atol=1e-12)


def test_the_random_joint_is_an_irregular_four_mm_gap():
    ab = random_joint(seed=3, mount=None)
    tr = ab.truth
    assert len(tr.stations_mm) == 66 and tr.valid.all()
    assert 3.0 < np.mean(tr.width_mm) < 5.0
    # irregular edges: the gap centre wanders laterally, its edges are rough at the mm scale
    edge = tr.corners[:, 0, 1]
    assert np.std(np.diff(edge)) > 0.1
    assert_watertight(ab)
    again = random_joint(seed=3, mount=None)
    np.testing.assert_array_equal(again.meshes["B"][0], ab.meshes["B"][0])


def moulding(width=70.0, thick=18.0):
    """A casing-like closed section in the joint frame: its edge at x = 2 (p3 top, p4 below), a
    rounded outer edge and a bead, as a moulding has."""
    pts = [[2.0, 0.0], [2.0, -thick]]
    pts += [[2.0 + width, -thick], [2.0 + width, -6.0]]
    for a in np.linspace(0, 90, 10)[1:-1]:  # rounded outer edge, R 6
        r = math.radians(a)
        pts.append([2.0 + width - 6.0 + 6.0 * math.cos(r), -6.0 + 6.0 * math.sin(r)])
    pts += [[2.0 + width - 6.0, 0.0], [30.0, 0.0], [28.0, 1.5], [24.0, 1.5], [22.0, 0.0]]
    return np.array(pts)


def jamb():
    return np.array([[-2.0, 0.0], [-60.0, 0.0], [-60.0, -20.0], [-2.0, -20.0]])


def door_args(**kw):
    T = pose_from_xyzabc(100.0, 50.0, 900.0, 0.0, 90.0, 0.0)
    corners = np.array([[-2.0, 0.0], [-2.0, -20.0], [2.0, 0.0], [2.0, -18.0]])
    return dict(sections={"jamb": jamb(), "casing": moulding()}, T_world_joint=T, design_corners=corners, a_id="jamb", b_id="casing") | kw


def test_the_door_frame_lofts_the_designed_sections_with_a_deviated_gap():
    ab = door_frame(**door_args(mount=None, b_shift_mm=(1.0, -1.5), b_lift_mm=(0.0, 0.0), b_bow_mm=0.0))
    assert_watertight(ab)
    tr = ab.truth_at([0.0, 225.0, 450.0])
    np.testing.assert_allclose(tr.width_mm, [5.0, 3.75, 2.5], atol=1e-9)
    T = ab.T_world_joint
    local = transform_points(invert(T), tr.corners[0])
    np.testing.assert_allclose(local[:, :2], [[-2, 0], [-2, -20], [3, 0], [3, -18]], atol=1e-9)
    assert len(ab.stations_mm) == 103


def test_a_door_frame_corner_off_the_section_boundary_is_refused():
    args = door_args()
    args["design_corners"] = args["design_corners"] + [[0, 0], [0, 0], [0.5, 0.5], [0, 0]]
    with pytest.raises(GeometryError, match="section 'casing' p3.*not on the section's boundary"):
        door_frame(**args)


def test_a_door_frame_corner_on_a_face_becomes_a_vertex_as_a_tee_joint_needs():
    args = door_args(mount=None, b_shift_mm=(0.0, 0.0), b_lift_mm=(0.0, 0.0), b_bow_mm=0.0)
    args["design_corners"] = args["design_corners"] + [[0, 0], [0, 5.0], [0, 0], [0, 0]]  # p2 mid-face of the jamb
    ab = door_frame(**args)
    assert_watertight(ab)
    local = transform_points(invert(ab.T_world_joint), ab.truth_at([100.0]).corners[0])
    np.testing.assert_allclose(local[1, :2], [-2.0, -15.0], atol=1e-9)
    assert len(ab.params["sections"]["jamb"]) == len(jamb()) + 1


def test_the_arbitrary_object_sits_at_its_four_poses_in_front_of_the_board():
    for i, (x, z, theta) in enumerate(ARBITRARY_OBJECT_POSES):
        ab = arbitrary_object(i)
        p = ab.object_in_sensor_plane("object")
        assert (p["x_mm"], p["z_mm"], p["theta_deg"]) == pytest.approx((x, z, theta))
        assert p["out_of_plane_deg"] == pytest.approx(0.0, abs=1e-9)
        assert_watertight(ab)
        pts = transform_points(invert(ab.T_world_sensor), ab.meshes["object"][0])
        assert np.all(np.abs(np.degrees(np.arctan2(pts[:, 0], pts[:, 2]))) < 45.0)
        board = transform_points(invert(ab.T_world_sensor), ab.meshes["background"][0])
        assert pts[:, 2].max() < board[:, 2].min() == pytest.approx(1100.0)
        # the scan plane (sensor y = 0) cuts the object at mid-thickness
        assert pts[:, 1].min() == pytest.approx(-12.5) and pts[:, 1].max() == pytest.approx(12.5)
    assert not ab.has_joint


def test_the_arbitrary_object_profile_is_about_300_by_200_mm():
    prof = ab_mod.arbitrary_object_profile()
    ext = prof.max(axis=0) - prof.min(axis=0)
    assert 280 < ext[0] < 360 and ext[1] == pytest.approx(200.0)


def test_a_background_board_stands_51_mm_behind_the_workpieces():
    ab = with_background(specimen("up-down", mount=None))
    assert ab.roles["background"] == "background"
    assert_watertight(ab)
    board_top = ab.meshes["background"][0][:, 2].max()
    lowest = min(ab.meshes[k][0][:, 2].min() for k in ("A", "B"))
    assert lowest - board_top == pytest.approx(51.0)


def test_a_cable_rests_across_the_joint_on_the_higher_corner():
    base = specimen("roll", mount=None)
    ab = with_cable(base, station_mm=20.0)
    assert ab.roles["cable"] == "unexpected"
    assert_watertight(ab)
    tr = base.truth_at([20.0])
    top = max(tr.corners[0, 0, 2], tr.corners[0, 2, 2])
    assert ab.meshes["cable"][0][:, 2].min() == pytest.approx(top, abs=1e-6)
    np.testing.assert_array_equal(ab.truth.corners, base.truth.corners)  # the truth is unchanged


def test_an_occluder_floats_over_part_of_the_joint():
    ab = with_occluder(virtual_joint(seed=1), from_mm=100.0, to_mm=160.0, height_mm=80.0)
    v = ab.meshes["occluder"][0]
    assert v[:, 1].min() == pytest.approx(100.0) and v[:, 1].max() == pytest.approx(160.0)
    assert v[:, 2].min() == pytest.approx(130.0)
    assert_watertight(ab)


def test_a_believed_pose_error_moves_meshes_and_truth_together():
    base = specimen("left-right", mount=None)
    T = pose_from_xyzabc(12.0, -15.0, 4.0, 0.5, -0.4, 0.7)
    ab = with_believed_error(base, T)
    np.testing.assert_allclose(ab.meshes["A"][0], transform_points(T, base.meshes["A"][0]))
    s = np.linspace(20.0, 80.0, 7)
    tr = ab.truth_at(s)
    np.testing.assert_allclose(tr.corners[..., 0], np.repeat(s[:, None], 4, 1), atol=1e-9)  # still on the scan planes
    local = transform_points(invert(T), tr.corners.reshape(-1, 3)).reshape(-1, 4, 3)
    ya, _, yb, _ = closed_form("left-right", local[:, 2, 0])
    np.testing.assert_allclose(local[:, 2, 1], yb, atol=1e-6)
    ya, _, _, _ = closed_form("left-right", local[:, 0, 0])
    np.testing.assert_allclose(local[:, 0, 1], ya, atol=1e-6)
    np.testing.assert_array_equal(ab.T_world_joint, base.T_world_joint)  # the design stays put


def test_the_default_believed_error_is_two_cm_and_one_degree():
    T = with_believed_error(specimen("straight", mount=None), seed=4).modifiers[-1]["T_believed_true"]
    T = np.array(T)
    assert np.linalg.norm(T[:3, 3]) == pytest.approx(20.0, abs=1e-6)
    assert math.degrees(math.acos((np.trace(T[:3, :3]) - 1) / 2)) == pytest.approx(1.0, abs=1e-4)


def test_the_truth_is_json_and_saves_beside_the_meshes(tmp_path):
    ab = with_cable(with_background(random_joint(seed=1)))
    text = json.dumps(ab.to_json(), allow_nan=False)
    back = json.loads(text)
    assert back["format"] == "bimadapt-truth" and len(back["joint"]["stations_mm"]) == 66
    assert set(back["objects"]) == {"A", "B", "background", "cable"}
    tpath, mpath = ab.save(tmp_path, "foam")
    assert tpath.name == "foam.truth.json" and json.loads(tpath.read_text())["name"] == "random-joint"
    with np.load(mpath) as z:
        np.testing.assert_array_equal(z["faces/A"], ab.meshes["A"][1])
    assert json.loads(json.dumps(arbitrary_object(2).to_json()))["object_in_sensor_plane"]["object"]["theta_deg"] == pytest.approx(-50.0)


def test_an_as_built_from_a_spec_dict_and_file(tmp_path):
    spec = {
        "generator": "narrow-wide",
        "name": "nw-cable",
        "params": {"mount": [1, 2, 0, 0, 0, 0.5]},
        "modifiers": [{"type": "background", "distance_mm": 40}, {"type": "cable", "station_mm": 30}, {"type": "believed-error", "seed": 2}],
    }
    ab = asbuilt_from_spec(spec)
    assert ab.name == "nw-cable" and set(ab.meshes) == {"A", "B", "background", "cable"}
    assert [m["type"] for m in ab.modifiers] == ["background", "cable", "believed-error"]
    path = tmp_path / "SPEC.json"
    path.write_text(json.dumps({"generator": "virtual-joint", "params": {"seed": 4, "options": {"n_slices": 40}}}))
    v = asbuilt_from_spec(path)
    assert len(v.stations_mm) == 40


@pytest.mark.parametrize(
    "spec, match",
    [
        ({"generator": "zigzag"}, "generator: 'zigzag'"),
        ({"generator": "roll", "params": {"tilt": 3}}, "unknown parameter.*tilt"),
        ({"generator": "roll", "modifiers": [{"type": "glue"}]}, r"modifiers\[0\]"),
        ({"generator": "roll", "params": {"mount": [1, 2]}}, "mount"),
        ({"generator": "roll", "colour": "red"}, "colour"),
    ],
)
def test_rejecting_a_bad_spec_names_the_offending_key(spec, match):
    with pytest.raises(AsBuiltSpecError, match=match):
        asbuilt_from_spec(spec)


def test_rejecting_a_spec_file_that_is_not_json(tmp_path):
    p = tmp_path / "bad.json"
    p.write_text("{not json")
    with pytest.raises(BimAdaptError, match="bad.json"):
        asbuilt_from_spec(p)
    with pytest.raises(BimAdaptError, match="no such file"):
        asbuilt_from_spec(tmp_path / "missing.json")


def test_refusing_a_virtual_joint_whose_boards_would_interpenetrate():
    o = VirtualJointOptions(gap_mm=0.5, sigma_gap_mm=0.0, min_gap_mm=0.1, sigma_preparation_deg=30.0)
    with pytest.raises(GeometryError, match="interpenetrate"):
        virtual_joint(seed=0, options=o)


def test_building_by_name_or_spec_as_the_cli_does(tmp_path):
    ab = ab_mod.build("roll", seed=3, mount=None)
    assert ab.generator == "roll" and ab.params["seed"] == 3
    assert ab_mod.build("virtual-joint", seed=None).params["seed"] == 0  # None = the default
    path = tmp_path / "s.json"
    path.write_text(json.dumps({"generator": "arbitrary-object", "params": {"pose": 3}}))
    assert ab_mod.build(str(path)).params["pose"] == list(ARBITRARY_OBJECT_POSES[3])
    with pytest.raises(AsBuiltSpecError, match="needs parameter.*sections"):
        ab_mod.build("door-frame")
    with pytest.raises(AsBuiltSpecError, match="unknown as-built generator"):
        ab_mod.build("zigzag")


@pytest.mark.parametrize(
    "make",
    [
        lambda: with_believed_error(with_cable(specimen("left-right")), seed=1),
        lambda: with_occluder(with_background(random_joint(seed=2))),
        lambda: virtual_joint(seed=3, options=VirtualJointOptions(n_slices=20)),
        lambda: door_frame(**door_args()),
        lambda: arbitrary_object(1),
    ],
)
def test_the_truth_files_parameters_rebuild_the_same_as_built(make):
    ab = make()
    js = json.loads(json.dumps(ab.to_json(), allow_nan=False))
    again = asbuilt_from_spec({"generator": js["generator"], "params": js["params"], "modifiers": js["modifiers"]})
    assert set(again.meshes) == set(ab.meshes)
    for k in ab.meshes:
        np.testing.assert_allclose(again.meshes[k][0], ab.meshes[k][0], atol=1e-6)
        np.testing.assert_array_equal(again.meshes[k][1], ab.meshes[k][1])
    if ab.has_joint:
        np.testing.assert_allclose(again.truth.corners, ab.truth.corners, atol=1e-6)


def test_a_scan_plane_along_the_specimen_finds_no_corners_rather_than_failing():
    ab = specimen("left-right", mount=pose_from_xyzabc(0, 0, 0, 0, 0, 90.0))  # turned across the design
    tr = ab.truth_at([10.0, 50.0])
    assert not tr.valid.any()


def test_loft_refuses_sections_of_the_wrong_shape():
    with pytest.raises(ValueError, match="sections"):
        ab_mod.loft(np.zeros((1, 4, 3)))
    with pytest.raises(ValueError, match="sections"):
        ab_mod.loft(np.zeros((3, 4, 2)))


def test_a_yawed_straight_gap_is_wider_in_the_scan_plane_than_in_its_normal_section():
    yaw = 10.0
    ab = specimen("straight", mount=pose_from_xyzabc(0, 0, 0, 0, 0, yaw))
    tr = ab.truth_at([30.0, 60.0])
    c = math.cos(math.radians(yaw))
    np.testing.assert_allclose(tr.width_mm, 4.0 / c, rtol=1e-12)  # the scan plane cuts it obliquely
    np.testing.assert_allclose(tr.area_mm2, 8.0 / c**2, rtol=1e-12)
    np.testing.assert_allclose(tr.width_normal_mm, 4.0, rtol=1e-12)  # across the true path
    np.testing.assert_allclose(tr.area_normal_mm2, 8.0, rtol=1e-12)


def test_the_normal_section_of_the_left_right_joint_narrows_with_its_yaw():
    tr = specimen("left-right", mount=None).truth_at([5.0, 50.0, 95.0, 0.0])
    w = math.pi / 50
    slope = 1.4481 * 2 * w * (math.cos(5 * w) + math.cos(10 * w))  # dy/dx of eq 4.44 at x = 5 (and 95)
    c = math.cos(math.atan(slope))
    np.testing.assert_allclose(tr.width_mm, 4.0, rtol=1e-12)
    np.testing.assert_allclose(tr.width_normal_mm[[0, 2]], 4.0 * c, rtol=1e-3)
    assert tr.width_normal_mm[1] == pytest.approx(4.0, rel=1e-9)  # x = 50: no yaw, an inflection
    assert np.isnan(tr.width_normal_mm[3])  # at the very end the tilted normal section leaves a block
