"""Tests of scripts/sample_profiles.py: closed, counter-clockwise, deterministic sections whose
corners lie on the workpieces and whose meshes are watertight."""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh
from matplotlib.path import Path as MplPath

from bimadapt.frames import check_pose

ROOT = Path(__file__).resolve().parents[2]


def _load():
    name = "sample_profiles"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / "sample_profiles.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


sp = _load()


@pytest.fixture(scope="module")
def samples():
    return sp.all_samples()


def _by_name(samples, name):
    return next(s for s in samples if s.name == name)


def _contains(profile, point):
    return MplPath(sp.discretise(profile.segments)).contains_point(point)


def test_every_profile_is_a_closed_chain_of_lines_and_arcs(samples):
    for s in samples:
        for p in s.profiles:
            segs = p.segments
            assert len(segs) >= 3, p.name
            for i, seg in enumerate(segs):
                assert seg[0] in ("line", "arc")
                assert len(seg) == (3 if seg[0] == "line" else 4)
                assert seg[-1] == segs[(i + 1) % len(segs)][1], f"{s.name}/{p.name} segment {i} not joined"


def test_every_profile_runs_counter_clockwise(samples):
    for s in samples:
        for p in s.profiles:
            assert sp.segments_area(p.segments) > 0, p.name
            assert sp.signed_area(sp.discretise(p.segments)) > 0, p.name


def test_coordinates_are_rounded_to_a_micrometre(samples):
    for s in samples:
        for p in s.profiles:
            for seg in p.segments:
                for pt in seg[1:]:
                    for v in pt:
                        assert v == round(v, 6) and isinstance(v, float)


def test_two_runs_give_byte_identical_descriptions(samples):
    again = sp.all_samples()
    assert [sp.to_json(s) for s in samples] == [sp.to_json(s) for s in again]


def test_written_files_are_byte_reproducible(tmp_path):
    first = {p.name: p.read_bytes() for p in sp.write_all(tmp_path / "a")}
    second = {p.name: p.read_bytes() for p in sp.write_all(tmp_path / "b")}
    assert first == second
    assert "specimen_butt_joint.profiles.json" in first


def test_corners_lie_on_their_workpieces_boundaries(samples):
    for s in samples:
        a, b = s.profile(s.workpiece_a), s.profile(s.workpiece_b)
        c = s.corners_array
        for k, prof in ((0, a), (1, a), (2, b), (3, b)):
            d = sp.distance_to_boundary(prof.segments, c[k])
            assert d < 2e-6, f"{s.name}: p{k + 1} is {d} mm off {prof.name}"


def test_fill_side_corners_span_the_gap_frame_x_axis(samples):
    for s in samples:
        p1, p2, p3, p4 = s.corners_array
        assert p1[0] < 0 < p3[0], s.name
        assert p1[1] == 0 and p3[1] == 0, s.name
        assert p1[0] == -p3[0], s.name  # origin at the gap opening centre
        assert p2[1] < 0 and p4[1] < 0, s.name  # inner corners below the opening
        assert s.gap_width_mm == pytest.approx(p3[0] - p1[0], abs=3e-6)  # each rounded to 1e-6
        assert s.gap_depth_mm == pytest.approx(-min(p2[1], p4[1]), abs=3e-6)


def test_gap_is_empty_and_fill_side_is_free_above_it(samples):
    for s in samples:
        c = s.corners_array
        below = 0.5 * (c[1] + c[3]) + (0.0, 1.0)  # 1 mm above the bottom of the gap
        above = (0.0, 0.5)
        for p in s.profiles:
            assert not _contains(p, below), f"{s.name}: {p.name} fills the gap"
            assert not _contains(p, above), f"{s.name}: {p.name} covers the fill side"


def test_gap_frames_are_right_handed_with_x_equal_n_cross_g(samples):
    for s in samples:
        T = check_pose(s.pose, s.name)
        x, y, z = T[:3, 0], T[:3, 1], T[:3, 2]
        assert np.allclose(np.cross(y, z), x, atol=1e-6), s.name


def test_specimen_areas_match_the_hand_computed_98_by_15_blocks(samples):
    s = _by_name(samples, "specimen_butt_joint")
    a, b = s.profile(s.workpiece_a), s.profile(s.workpiece_b)
    assert sp.segments_area(a.segments) == pytest.approx(98 * 15, abs=1e-9)
    assert sp.segments_area(b.segments) == pytest.approx(98 * 15, abs=1e-9)
    xa = [pt[0] for seg in a.segments for pt in seg[1:]]
    xb = [pt[0] for seg in b.segments for pt in seg[1:]]
    assert min(xb) - max(xa) == pytest.approx(4.0)  # gap width
    assert max(xb) - min(xa) == pytest.approx(200.0)  # outer width
    assert (s.gap_width_mm, s.gap_depth_mm, s.length_mm) == (4.0, 15.0, 100.0)
    assert s.corners == ((-2.0, 0.0), (-2.0, -15.0), (2.0, 0.0), (2.0, -15.0))


def test_specimen_sits_in_the_fig_4_19_world_frame(samples):
    s = _by_name(samples, "specimen_butt_joint")
    T = s.pose
    # joint along world +x, x_joint = +y world, y_joint = +z world, origin at (0, 0, 0)
    assert np.allclose(T, [[0, 0, 1, 0], [1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 0, 1]])
    p1_world = T @ np.array([*s.corners[0], 50.0, 1.0])
    assert np.allclose(p1_world[:3], [50.0, -2.0, 0.0])  # workpiece A on the y < 0 side


def test_virtual_joint_puts_workpiece_a_at_positive_world_x(samples):
    s = _by_name(samples, "virtual_butt_joint")
    T = s.pose
    assert np.allclose(T[:3, 3], [0, 0, 50])
    assert np.allclose(T[:3, 2], [0, 1, 0]) and np.allclose(T[:3, 0], [-1, 0, 0])
    a = s.profile(s.workpiece_a)
    centre = sp.discretise(a.segments).mean(axis=0)
    world = T @ np.array([centre[0], centre[1], 0.0, 1.0])
    assert world[0] > 0
    assert (s.gap_width_mm, s.gap_depth_mm, s.length_mm) == (25.0, 25.0, 415.0)
    assert sp.segments_area(a.segments) == pytest.approx(200 * 25)


def test_lap_gap_frame_is_tilted_but_the_plates_stay_level_in_the_world(samples):
    s = _by_name(samples, "lap_square")
    T = s.pose
    world = [T @ np.array([*c, 0.0, 1.0]) for c in s.corners]
    assert np.allclose(world[0][:3], [0.0, -20.0, 0.0], atol=1e-5)  # p1 on the lower plate's face
    assert np.allclose(world[2][:3], [0.0, 0.0, 20.0], atol=1e-5)  # p3 the upper plate's end corner
    assert np.allclose(world[1], world[3])  # p2 = p4 = the root
    assert np.allclose(T[:3, 1], [0.0, -np.sqrt(0.5), np.sqrt(0.5)])  # opening normal bisects the corner
    lower = s.profile("lower_plate")
    pts = sp.discretise(lower.segments)
    z_world = (T[:3, :2] @ pts.T + T[:3, 3:4])[2]
    assert np.allclose([z_world.min(), z_world.max()], [-20.0, 0.0], atol=1e-5)


def test_door_casing_is_a_moulding_of_arcs_and_many_segments(samples):
    s = _by_name(samples, "door_casing_joint")
    casing = s.profile("door_casing")
    kinds = [seg[0] for seg in casing.segments]
    assert kinds.count("arc") >= 4 and len(kinds) >= 12
    poly = sp.discretise(casing.segments)
    width, height = np.ptp(poly, axis=0)
    assert width == pytest.approx(70.0) and height == pytest.approx(19.0)
    assert s.gap_width_mm == 4.0 and s.length_mm == 450.0
    jamb = sp.discretise(s.profile("door_jamb").segments)
    assert np.ptp(jamb[:, 1]) == pytest.approx(19.0)


def test_at_least_six_table_3_1_joint_types_with_their_preparations(samples):
    types = {(s.kind, s.preparation) for s in samples if s.name.split("_")[0] in ("butt", "tee", "lap")}
    assert len(types) >= 6
    assert {k for k, _ in types} == {"butt", "tee", "lap"}
    assert {p for _, p in types} == {"square", "bevel", "flare"}


def test_background_board_is_51_mm_behind_the_blocks(samples):
    s = _by_name(samples, "specimen_with_background")
    board = [p for p in s.profiles if p.role == "background"]
    assert len(board) == 1
    top_of_board = sp.discretise(board[0].segments)[:, 1].max()
    bottom_of_blocks = min(sp.discretise(s.profile(n).segments)[:, 1].min() for n in (s.workpiece_a, s.workpiece_b))
    assert bottom_of_blocks - top_of_board == pytest.approx(51.0)
    assert board[0].z_offset_mm < 0 < board[0].z_offset_mm + board[0].length_mm - s.length_mm


def test_metres_variant_flags_the_unit_and_keeps_mm_profiles(samples):
    mm, m = _by_name(samples, "specimen_butt_joint"), _by_name(samples, "specimen_butt_joint_in_metres")
    assert m.file_unit == "m" and mm.file_unit == "mm"
    assert m.profiles == mm.profiles and m.corners == mm.corners
    assert m.file_stem != mm.file_stem


def test_sample_file_names_are_unique(samples):
    stems = [s.file_stem for s in samples]
    assert len(stems) == len(set(stems))


def test_meshes_are_watertight_with_volume_equal_to_area_times_length(samples):
    for s in samples:
        for p in s.profiles:
            v, f = sp.extrude(p)
            mesh = trimesh.Trimesh(v, f, process=False)
            assert mesh.is_watertight and mesh.is_winding_consistent, p.name
            poly_area = sp.signed_area(sp.discretise(p.segments))
            assert mesh.volume == pytest.approx(poly_area * p.length_mm, rel=1e-9), p.name
            # the chords cut at most chord_mm x perimeter off the exact area
            perimeter = float(np.sum(np.linalg.norm(np.diff(v[: len(v) // 2, :2], axis=0, append=v[:1, :2]), axis=1)))
            assert 0 <= sp.segments_area(p.segments) - poly_area <= sp.CHORD_MM * perimeter, p.name
            assert v[:, 2].min() == p.z_offset_mm and v[:, 2].max() == p.z_offset_mm + p.length_mm


def test_arc_discretisation_keeps_the_chord_error_within_a_hundredth_mm(samples):
    for s in samples:
        for p in s.profiles:
            for seg in p.segments:
                if seg[0] != "arc":
                    continue
                centre, r, _, _ = sp.arc_circle(*seg[1:])
                pts = sp.discretise((seg, ("line", seg[3], seg[1])))
                pts = np.vstack([pts, seg[3]])
                mids = 0.5 * (pts[:-1] + pts[1:])
                sagitta = r - np.linalg.norm(mids - centre, axis=1)
                assert sagitta.max() <= sp.CHORD_MM + 1e-9
                assert np.allclose(np.linalg.norm(pts - centre, axis=1), r, atol=1e-5)


def test_meshes_are_deterministic(samples):
    door = _by_name(samples, "door_casing_joint")
    again = _by_name(sp.all_samples(), "door_casing_joint")
    m1, m2 = door.meshes(), again.meshes()
    assert list(m1) == ["door_jamb", "door_casing"]
    for name in m1:
        assert np.array_equal(m1[name][0], m2[name][0]) and np.array_equal(m1[name][1], m2[name][1])


def test_exact_area_of_a_half_disc_counts_the_arc_segment():
    half_disc = (("line", (-1.0, 0.0), (1.0, 0.0)), ("arc", (1.0, 0.0), (0.0, 1.0), (-1.0, 0.0)))
    assert sp.segments_area(half_disc) == pytest.approx(math.pi / 2)
    # a half-disc notch (r = 0.5) cut into a 2 x 2 square: a concave arc removes area
    notch = (("line", (-1.0, 0.0), (1.0, 0.0)), ("line", (1.0, 0.0), (1.0, 2.0)),
             ("line", (1.0, 2.0), (-1.0, 2.0)), ("line", (-1.0, 2.0), (-1.0, 1.0)),
             ("arc", (-1.0, 1.0), (-0.5, 0.5), (-1.0, 0.0)))
    assert sp.segments_area(notch) == pytest.approx(4.0 - math.pi / 8)


def test_distance_to_an_arc_uses_the_arc_not_its_full_circle():
    arc = (("arc", (1.0, 0.0), (0.0, 1.0), (-1.0, 0.0)),)
    assert sp.distance_to_boundary(arc, (0.0, 2.0)) == pytest.approx(1.0)
    assert sp.distance_to_boundary(arc, (0.0, -1.0)) == pytest.approx(math.sqrt(2.0))


def test_ear_clipping_covers_a_comb_shaped_polygon_exactly():
    comb = np.array([(0, 0), (10, 0), (10, 5), (8, 5), (8, 1), (6, 1), (6, 5), (4, 5), (4, 1), (2, 1), (2, 5), (0, 5)], float)
    tris = sp.triangulate_polygon(comb)
    assert tris.shape == (len(comb) - 2, 3)
    areas = [sp.signed_area(comb[t]) for t in tris]
    assert min(areas) > 0
    assert sum(areas) == pytest.approx(sp.signed_area(comb))


def test_rejecting_a_clockwise_polygon():
    with pytest.raises(ValueError, match="counter-clockwise"):
        sp.triangulate_polygon([(0, 0), (0, 1), (1, 1), (1, 0)])


def test_rejecting_a_polygon_of_the_wrong_shape():
    with pytest.raises(ValueError, match="polygon"):
        sp.triangulate_polygon(np.zeros((5, 3)))


def test_exact_areas_agree_with_build123d_faces_rebuilt_from_the_segments(samples):
    from build123d import BuildLine, BuildSketch, Line, ThreePointArc, make_face

    for s in samples:
        for p in s.profiles:
            with BuildSketch() as sk:
                with BuildLine():
                    for seg in p.segments:
                        Line(seg[1], seg[2]) if seg[0] == "line" else ThreePointArc(seg[1], seg[2], seg[3])
                make_face()
            assert sk.sketch.area == pytest.approx(sp.segments_area(p.segments), rel=1e-9, abs=1e-6), p.name


def test_objects_of_a_sample_touch_at_most_but_never_overlap(samples):
    shapely = pytest.importorskip("shapely")
    for s in samples:
        polys = [shapely.Polygon(sp.discretise(p.segments)) for p in s.profiles]
        assert all(p.is_valid for p in polys), s.name
        for i in range(len(polys)):
            for j in range(i + 1, len(polys)):
                # rounding to 1e-6 mm in a tilted frame leaves slivers ~1e-7 mm wide along shared faces
                assert polys[i].intersection(polys[j]).area < 1e-3, f"{s.name}: objects {i} and {j} overlap"
