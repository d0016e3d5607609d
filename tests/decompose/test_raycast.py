"""RayCaster: first hits, exact distances, against a naive reference."""

import numpy as np
import pytest
import trimesh

from bimadapt.decompose.raycast import MISS, RayCaster
from bimadapt.errors import GeometryError
from bimadapt.model.scene import Workpiece


def box(x0, y0, z0, x1, y1, z1):
    b = trimesh.creation.box(bounds=[[x0, y0, z0], [x1, y1, z1]])
    return np.asarray(b.vertices), np.asarray(b.faces)


def naive_first_hit(meshes, o, d):
    """Moller-Trumbore over every triangle of every mesh: (t, object index)."""
    best_t, best_i = np.inf, MISS
    d = d / np.linalg.norm(d)
    for i, (v, f) in enumerate(meshes):
        for a, b, c in v[f]:
            e1, e2 = b - a, c - a
            p = np.cross(d, e2)
            det = e1 @ p
            if abs(det) < 1e-12:
                continue
            s = o - a
            u = (s @ p) / det
            q = np.cross(s, e1)
            w = (d @ q) / det
            t = (e2 @ q) / det
            if u >= 0 and w >= 0 and u + w <= 1 and 0 < t < best_t:
                best_t, best_i = t, i
    return best_t, best_i


def test_a_ray_down_onto_a_box_hits_its_top_face_at_the_hand_computed_distance():
    caster = RayCaster({"A": box(0, -100, -15, 100, -2, 0)})
    hits = caster.cast([[50.0, -50.0, 500.0]], [[0.0, 0.0, -2.0]])
    assert hits.t[0] == pytest.approx(500.0, abs=1e-9)
    assert caster.ids[hits.index[0]] == "A"
    np.testing.assert_allclose(hits.normal[0], [0, 0, 1], atol=1e-12)


def test_a_ray_that_misses_everything_has_infinite_distance_and_no_object():
    caster = RayCaster({"A": box(0, 0, 0, 1, 1, 1)})
    hits = caster.cast([[5.0, 5.0, 5.0]], [[0.0, 0.0, 1.0]])
    assert np.isinf(hits.t[0]) and hits.index[0] == MISS and not hits.hit[0]
    assert np.all(hits.normal[0] == 0)


def test_the_nearer_of_two_stacked_objects_occludes_the_other():
    caster = RayCaster({"floor": box(-50, -50, -60, 50, 50, -51), "block": box(-10, -10, -15, 10, 10, 0)})
    hits = caster.cast([[0, 0, 100], [30, 0, 100]], [[0, 0, -1], [0, 0, -1]])
    assert [caster.ids[i] for i in hits.index] == ["block", "floor"]
    np.testing.assert_allclose(hits.t, [100.0, 151.0], atol=1e-9)


def test_distances_stay_exact_in_site_coordinates_far_from_the_origin():
    off = np.array([2.5e6, -1.3e6, 4.0e4])  # a site frame kilometres away
    v, f = box(0, 0, 0, 100, 98, 15)
    caster = RayCaster({"A": Workpiece("A", "A", "block", v + off, f)})
    o = off + [[50.0, 49.0, 515.0], [10.0, 3.0, 515.123456]]
    hits = caster.cast(o, [[0, 0, -1], [0, 0, -1]])
    np.testing.assert_allclose(hits.t, [500.0, 500.123456], atol=1e-7)


def test_casting_matches_a_naive_triangle_by_triangle_reference_on_random_rays(rng):
    meshes = [box(0, -100, -15, 100, -2, 0), box(0, 2, -15, 100, 100, 0), box(-50, -200, -60, 150, 200, -51)]
    caster = RayCaster({str(i): m for i, m in enumerate(meshes)})
    o = rng.uniform([-20, -120, 100], [120, 120, 600], size=(60, 3))
    target = rng.uniform([-20, -120, -60], [120, 120, 0], size=(60, 3))
    d = target - o
    hits = caster.cast(o, d)
    for k in range(len(o)):
        t, i = naive_first_hit(meshes, o[k], d[k])
        assert hits.index[k] == i
        if i != MISS:
            assert hits.t[k] == pytest.approx(t, abs=1e-9)


def test_rejecting_origins_that_are_not_n_by_3():
    caster = RayCaster({"A": box(0, 0, 0, 1, 1, 1)})
    with pytest.raises(ValueError, match="origins"):
        caster.cast([[0.0, 0.0]], [[0.0, 0.0]])
    with pytest.raises(ValueError, match="directions"):
        caster.cast([[0.0, 0.0, 5.0]], [[0.0, 0.0, 0.0]])


def test_rejecting_a_mesh_whose_faces_point_past_its_vertices():
    v, f = box(0, 0, 0, 1, 1, 1)
    with pytest.raises(GeometryError, match="wall"):
        RayCaster({"wall": (v, f + 100)})
