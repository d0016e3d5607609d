"""RayCaster: first hits, exact distances, against a naive reference."""

from pathlib import Path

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


# --- against Open3D's RaycastingScene (the engine before embreex; installed for ICP and PLY/PCD) ---

REAL_MODELS = ["specimen_butt_joint.ifc", "tee_bevel.ifc", "lap_flare.ifc", "door_casing_joint.ifc",
               "specimen_with_background.ifc"]


def open3d_first_hits(caster, o, d):
    """(hit, object index, triangle, t float32) of the same rays cast by Open3D over the caster's
    meshes, shifted by the same centre and given in the same float32."""
    o3d = pytest.importorskip("open3d")
    scene = o3d.t.geometry.RaycastingScene()
    for v, f in caster.meshes.values():
        scene.add_triangles(o3d.core.Tensor((v - caster.centre).astype(np.float32)),
                            o3d.core.Tensor(f.astype(np.uint32)))
    d = d / np.linalg.norm(d, axis=1)[:, None]
    ans = scene.cast_rays(o3d.core.Tensor(np.hstack([o - caster.centre, d]).astype(np.float32)))
    gid = ans["geometry_ids"].numpy().astype(np.int64)
    hit = gid != o3d.t.geometry.RaycastingScene.INVALID_ID
    prim = ans["primitive_ids"].numpy().astype(np.int64)
    return hit, np.where(hit, gid, MISS), np.where(hit, prim, -1), ans["t_hit"].numpy().astype(np.float64)


def plane_distance(caster, index, triangle, o, d):
    """Exact (float64) distance along unit d from o to the plane of each (object, triangle)."""
    g = caster._tri_offset[index] + triangle
    n = caster._tri_n[g]
    return np.einsum("ij,ij->i", n, caster._tri_v0[g] - o) / np.einsum("ij,ij->i", n, d)


@pytest.fixture(scope="module")
def real_casters():
    from bimadapt.model import load_model

    root = Path(__file__).resolve().parents[2] / "ifc_samples"
    return {m: RayCaster(load_model(root / m).objects) for m in REAL_MODELS}


@pytest.mark.parametrize("model", REAL_MODELS)
def test_seeded_random_rays_over_real_models_hit_what_open3d_hits(model, real_casters, rng):
    caster = real_casters[model]
    allv = np.vstack([v for v, _ in caster.meshes.values()])
    lo, hi = allv.min(axis=0), allv.max(axis=0)
    ext = hi - lo
    o = rng.uniform(lo - ext, hi + ext, size=(4000, 3))
    # towards points inside the scene's box (mostly hits), and in any direction (many misses)
    d = np.vstack([rng.uniform(lo, hi, size=(3000, 3)) - o[:3000], rng.normal(size=(1000, 3))])
    hits = caster.cast(o, d)
    hit, index, tri, t32 = open3d_first_hits(caster, o, d)
    assert 0 < hit.sum() < len(o)
    np.testing.assert_array_equal(hits.hit, hit)
    np.testing.assert_array_equal(hits.index, index)  # the same object, by id
    np.testing.assert_array_equal(hits.triangle, tri)
    assert [caster.ids[i] for i in hits.index[hit]] == [caster.ids[i] for i in index[hit]]
    # t is exact here (float64 against the triangle's plane); Open3D's is float32 of the shifted ray
    np.testing.assert_allclose(hits.t[hit], t32[hit], rtol=1e-5, atol=1e-3)
    assert np.all(np.isinf(hits.t[~hit]))


@pytest.mark.parametrize("model", REAL_MODELS)
def test_rays_grazing_vertices_and_edges_hit_what_open3d_hits_at_the_same_distance(model, real_casters, rng):
    caster = real_casters[model]
    allv = np.vstack([v for v, _ in caster.meshes.values()])
    lo, hi = allv.min(axis=0), allv.max(axis=0)
    ext = hi - lo
    edges = np.vstack([0.5 * (v[f[:, 0]] + v[f[:, 1]]) for v, f in caster.meshes.values()])
    targets = np.vstack([allv, edges])[rng.integers(0, len(allv) + len(edges), 1500)]
    o = rng.uniform(lo - ext, hi + ext, size=(1500, 3))
    d = targets - o
    hits = caster.cast(o, d)
    hit, index, tri, _ = open3d_first_hits(caster, o, d)
    np.testing.assert_array_equal(hits.hit, hit)
    # where two triangles (of one object or of two touching ones) meet at the hit, either is first:
    # the engines may pick different ones, at the same distance
    other = hit & ((hits.triangle != tri) | (hits.index != index))
    assert other.sum() < 0.3 * hit.sum()
    dn = d[other] / np.linalg.norm(d[other], axis=1)[:, None]
    theirs = plane_distance(caster, index[other], tri[other], o[other], dn)
    np.testing.assert_allclose(hits.t[other], theirs, atol=1e-4)


def test_a_ray_from_inside_a_box_hits_the_back_of_its_far_face():
    caster = RayCaster({"A": box(0, 0, 0, 100, 100, 10)})
    hits = caster.cast([[50.0, 50.0, 5.0]], [[0.0, 0.0, 1.0]])
    assert hits.index[0] == 0 and hits.t[0] == pytest.approx(5.0, abs=1e-9)
    np.testing.assert_allclose(hits.normal[0], [0, 0, 1], atol=1e-12)  # outward: seen from behind


def test_geometry_ids_follow_the_mapping_order_for_many_objects(rng):
    # 12 boxes in a row along x; a ray down onto each names its own box
    caster = RayCaster({f"b{k:02d}": box(10 * k, 0, 0, 10 * k + 8, 8, 8) for k in range(12)})
    x = 10 * np.arange(12) + 4.0
    o = np.column_stack([x, np.full(12, 4.0), np.full(12, 100.0)])
    hits = caster.cast(o[::-1], np.tile([0.0, 0.0, -1.0], (12, 1)))
    assert [caster.ids[i] for i in hits.index] == [f"b{k:02d}" for k in range(11, -1, -1)]


def test_threads_casting_at_once_on_one_caster_get_the_serial_answers(rng):
    from concurrent.futures import ThreadPoolExecutor

    meshes = {str(i): box(10 * i, -50, -15, 10 * i + 8, 50, 0) for i in range(6)}
    o = rng.uniform([-10, -60, 50], [70, 60, 200], size=(8, 2000, 3))
    d = rng.uniform([-10, -60, -15], [70, 60, 0], size=(8, 2000, 3)) - o
    serial = [RayCaster(meshes).cast(o[k], d[k]) for k in range(8)]
    caster = RayCaster(meshes)
    with ThreadPoolExecutor(4) as pool:
        par = list(pool.map(lambda k: caster.cast(o[k], d[k]), range(8)))
    for a, b in zip(serial, par):
        np.testing.assert_array_equal(a.index, b.index)
        np.testing.assert_array_equal(a.triangle, b.triangle)
        np.testing.assert_array_equal(a.t, b.t)
