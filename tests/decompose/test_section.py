"""Designed sections: boxes and extrusions cut at stations, compared with hand-computed polygons."""

import numpy as np
import pytest
import trimesh

from bimadapt.decompose.section import (
    JointDecomposition,
    chain_segments,
    joint_section,
    scan_plane_section,
    section_distance,
    section_in_plane,
)
from bimadapt.frames import frame_from_axes, make_pose, rot_x, rot_z
from bimadapt.model.scene import Workpiece
from helpers_models import specimen_joint


def block(id, bounds):
    b = trimesh.creation.box(bounds=bounds)
    return Workpiece(id, id, "block", np.asarray(b.vertices), np.asarray(b.faces))


def specimen(length=100.0):
    """Seed 4.4.3 specimen: A at y in [-100, -2], B at [2, 100], x in [0, length], z in [-15, 0]."""
    return {
        "A": block("A", [[0, -100, -15], [length, -2, 0]]),
        "B": block("B", [[0, 2, -15], [length, 100, 0]]),
    }


def extrude(outline, faces, height):
    """A prism of a hand-triangulated outline (k, 2) along local +z (no triangulation engine)."""
    return trimesh.creation.extrude_triangulation(np.asarray(outline, float), np.asarray(faces), height)


def ring(*pts):
    return np.array(pts + (pts[0],), dtype=float)


def test_a_box_cut_through_its_middle_gives_its_rectangle_counter_clockwise():
    sec = section_in_plane({"box": block("box", [[-5, -10, -15], [5, 10, 15]])}, np.eye(4))
    assert sec.closed["box"] == [True]
    np.testing.assert_allclose(sec.polylines["box"][0], ring((-5, -10), (5, -10), (5, 10), (-5, 10)), atol=1e-12)


def test_the_specimen_section_at_a_station_is_the_two_designed_rectangles_in_the_gap_frame():
    joint = specimen_joint()
    sec = joint_section(specimen(), joint, 37.5)
    assert sec.station_mm == 37.5
    np.testing.assert_allclose(sec.polylines["A"][0], ring((-100, -15), (-2, -15), (-2, 0), (-100, 0)), atol=1e-12)
    np.testing.assert_allclose(sec.polylines["B"][0], ring((2, -15), (100, -15), (100, 0), (2, 0)), atol=1e-12)
    # back to world: the section plane is x = 37.5
    np.testing.assert_allclose(sec.to_world([[-2.0, 0.0]]), [[37.5, -2.0, 0.0]], atol=1e-12)


def test_an_l_shaped_extrusion_placed_along_a_rotated_joint_gives_its_l_at_every_station():
    L = [(0, 0), (30, 0), (30, 5), (8, 5), (8, 20), (0, 20)]
    mesh = extrude(L, [(0, 1, 2), (0, 2, 3), (0, 3, 4), (0, 4, 5)], 200.0)
    T = make_pose(rot_z(30.0) @ rot_x(-20.0), [120.0, -40.0, 800.0])
    mesh.apply_transform(T)
    wp = Workpiece("L", "L", "casing", np.asarray(mesh.vertices), np.asarray(mesh.faces))
    joint = specimen_joint(T_world_joint=T, length_mm=200.0)
    sec = joint_section({"L": wp}, joint, 123.4)
    expected = ring((0, 0), (30, 0), (30, 5), (8, 5), (8, 20), (0, 20))
    assert len(sec.polylines["L"]) == 1 and sec.closed["L"] == [True]
    np.testing.assert_allclose(sec.polylines["L"][0], expected, atol=1e-9)


def test_a_diagonal_plane_through_a_cube_gives_a_root_two_wide_rectangle():
    cube = block("c", [[-1, -1, -1], [1, 1, 1]])
    s = np.sqrt(0.5)
    T = frame_from_axes([s, s, 0], [0, 0, 1], [s, -s, 0], [0, 0, 0])  # plane x = y
    sec = section_in_plane({"c": cube}, T)
    r = np.sqrt(2.0)
    np.testing.assert_allclose(sec.polylines["c"][0], ring((-r, -1), (r, -1), (r, 1), (-r, 1)), atol=1e-12)


def test_a_scan_plane_section_is_in_sensor_x_z():
    # sensor 500 mm above the gap centre at s = 50, looking down (-z world), laser line along +y world
    T = frame_from_axes([0, 1, 0], [1, 0, 0], [0, 0, -1], [50, 0, 500])
    sec = scan_plane_section(specimen(), T)
    assert sec.axes == (0, 2)
    np.testing.assert_allclose(sec.polylines["A"][0], ring((-100, 500), (-2, 500), (-2, 515), (-100, 515)), atol=1e-12)


def test_a_plane_that_misses_an_object_gives_it_no_polylines():
    sec = section_in_plane({"A": block("A", [[0, 0, 0], [1, 1, 1]])}, make_pose(t=[0, 0, 5]))
    assert sec.polylines["A"] == [] and sec.closed["A"] == []


def test_chaining_shuffled_reversed_segments_of_a_square_and_an_open_path(rng):
    sq = [((0, 0), (1, 0)), ((1, 0), (1, 1)), ((1, 1), (0, 1)), ((0, 1), (0, 0))]
    path = [((5, 0), (6, 0)), ((6, 0), (7, 1))]
    segs = np.array(sq + path, dtype=float)
    segs[[1, 4]] = segs[[1, 4], ::-1]  # flip some
    segs = segs[rng.permutation(len(segs))]
    segs += rng.uniform(-1e-5, 1e-5, size=segs.shape)  # ends meet within TOL.merge_mm only
    pl, closed = chain_segments(segs)
    assert sorted(closed) == [False, True]
    loop = pl[closed.index(True)]
    opened = pl[closed.index(False)]
    assert len(loop) == 5 and np.allclose(loop[0], loop[-1])
    np.testing.assert_allclose(opened, [(5, 0), (6, 0), (7, 1)], atol=1e-4)


def test_a_uniform_joint_is_sectioned_once_and_reused_at_every_station():
    joint = specimen_joint()
    dec = JointDecomposition(specimen(), joint)
    assert dec.uniform and dec.deviation_mm <= 1e-9
    a, b = dec.section_at(12.0), dec.section_at(88.0)
    assert a.polylines["A"][0] is b.polylines["A"][0]  # cached, not recomputed
    assert (a.station_mm, b.station_mm) == (12.0, 88.0)
    np.testing.assert_allclose(b.T_world_plane[:3, 3], [88.0, 0, 0])
    fresh = joint_section(specimen(), joint, 88.0)
    assert section_distance(b, fresh) <= 1e-9
    with pytest.raises(ValueError):
        b.polylines["A"][0][0, 0] = 1.0  # shared arrays are read-only


def test_a_tapered_joint_is_not_uniform_and_each_station_gets_its_own_section():
    # B's gap face runs from y = 2 at x = 0 to y = 4 at x = 100: the gap widens by 2 mm
    b = extrude([(0, 2), (100, 4), (100, 100), (0, 100)], [(0, 1, 2), (0, 2, 3)], 15.0)
    b.apply_translation([0, 0, -15])
    objs = {"A": specimen()["A"], "B": Workpiece("B", "B", "block", np.asarray(b.vertices), np.asarray(b.faces))}
    dec = JointDecomposition(objs, specimen_joint())
    assert not dec.uniform
    sec = dec.section_at(50.0)
    xs = sec.polylines["B"][0][:, 0]
    assert xs.min() == pytest.approx(3.0, abs=1e-9)  # y = 2 + 2 * 50 / 100 at the station


def test_sections_with_a_different_outline_count_are_infinitely_apart():
    joint = specimen_joint()
    one = joint_section(specimen(), joint, 50.0)
    other = joint_section({"A": specimen()["A"], "B": block("B", [[60, 2, -15], [100, 100, 0]])}, joint, 50.0)
    assert section_distance(one, other) == float("inf")


def test_the_virtual_joint_of_the_seed_puts_workpiece_a_at_negative_joint_x_on_the_world_plus_x_side():
    # seed 3.6.2.1: joint along world +y, 25 mm gap, 25 mm thick, 200 mm wide workpieces, tops at z = 50
    T = frame_from_axes([-1, 0, 0], [0, 0, 1], [0, 1, 0], [0, 0, 50])  # x_joint = n x g = -x world
    objs = {
        "A": block("A", [[12.5, 0, 25], [212.5, 415, 50]]),
        "B": block("B", [[-212.5, 0, 25], [-12.5, 415, 50]]),
    }
    dec = JointDecomposition(objs, specimen_joint(T_world_joint=T, length_mm=415.0, gap_width_mm=25.0))
    assert dec.uniform
    sec = dec.section_at(207.5)
    np.testing.assert_allclose(sec.polylines["A"][0], ring((-212.5, -25), (-12.5, -25), (-12.5, 0), (-212.5, 0)), atol=1e-12)
    np.testing.assert_allclose(sec.polylines["B"][0], ring((12.5, -25), (212.5, -25), (212.5, 0), (12.5, 0)), atol=1e-12)


def test_a_repeated_cut_is_answered_from_the_memo_and_a_changed_mesh_is_cut_anew(monkeypatch):
    import bimadapt.decompose.section as S

    monkeypatch.setattr(S, "_CUTS", type(S._CUTS)())
    calls = []
    real = S.chain_segments
    monkeypatch.setattr(S, "chain_segments", lambda *a, **k: calls.append(1) or real(*a, **k))
    objs = specimen()
    T = frame_from_axes([0, 1, 0], [1, 0, 0], [0, 0, -1], [50.0, 0.0, 0.0])  # a scan plane across the joint
    first = section_in_plane(objs, T, axes=(0, 2))
    assert len(calls) == 2  # A and B
    again = section_in_plane(objs, T, axes=(0, 2))
    assert len(calls) == 2  # both from the memo, the same polylines
    for k in objs:
        assert [p.tolist() for p in again.polylines[k]] == [p.tolist() for p in first.polylines[k]]
        assert again.closed[k] == first.closed[k]
        assert all(not p.flags.writeable for p in again.polylines[k])
    # the same object with its vertices moved: keyed by content, so cut again (never stale)
    objs["A"].vertices[:, 2] -= 5.0
    moved = section_in_plane(objs, T, axes=(0, 2))
    assert len(calls) == 3
    assert moved.polylines["A"][0][:, 1].min() == pytest.approx(first.polylines["A"][0][:, 1].min() + 5.0)  # z down
    # another plane, other axes, no simplification: other keys
    section_in_plane(objs, T @ make_pose(t=[0.0, 1.0, 0.0]), axes=(0, 2))
    section_in_plane(objs, T, axes=(0, 2), simplify=False)
    assert len(calls) == 3 + 2 + 2
