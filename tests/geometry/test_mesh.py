"""bimadapt.geometry.mesh on seeded random polygons, against the shoelace area and brute-force checks."""

import math
from collections import Counter

import numpy as np
import pytest

from bimadapt.errors import GeometryError
from bimadapt.geometry.mesh import loft, signed_area, signed_volume, triangulate_polygon

SEEDS = range(40)


def star_polygon(rng, k):
    """A simple (star-shaped about the origin), often non-convex, counter-clockwise ring (k, 2) mm."""
    ang = np.sort(rng.uniform(0.0, 2.0 * math.pi, k))
    ang += np.linspace(0.0, 0.5 / k, k)  # no two vertices on one ray
    r = rng.uniform(5.0, 60.0, k)
    return np.column_stack([r * np.cos(ang), r * np.sin(ang)]) + rng.uniform(-100, 100, 2)


def shoelace(p):
    return 0.5 * sum(p[i, 0] * p[(i + 1) % len(p), 1] - p[(i + 1) % len(p), 0] * p[i, 1] for i in range(len(p)))


def tri_areas(p, t):
    a = p[t]
    return 0.5 * ((a[:, 1, 0] - a[:, 0, 0]) * (a[:, 2, 1] - a[:, 0, 1]) - (a[:, 1, 1] - a[:, 0, 1]) * (a[:, 2, 0] - a[:, 0, 0]))


@pytest.mark.parametrize("seed", SEEDS)
def test_ear_clipping_covers_a_random_polygon_exactly(seed):
    rng = np.random.default_rng(seed)
    ring = star_polygon(rng, int(rng.integers(3, 25)))
    assert signed_area(ring) == pytest.approx(shoelace(ring), rel=1e-12)
    for r in (ring, ring[::-1], np.roll(ring, int(rng.integers(len(ring))), axis=0)):
        tri = triangulate_polygon(r)
        assert tri.shape == (len(r) - 2, 3)
        assert sorted(set(tri.ravel())) == list(range(len(r)))  # the ring's own vertices, every one
        areas = tri_areas(r, tri)
        assert (areas > 0).all()  # counter-clockwise in the plane, whichever way the ring runs
        assert areas.sum() == pytest.approx(abs(shoelace(r)), rel=1e-9)


def test_the_l_section_of_the_write_back():
    ring = np.array([[0, 0], [40, 0], [40, 10], [12, 10], [12, 30], [0, 30]], float)
    tri = triangulate_polygon(ring)
    assert tri_areas(ring, tri).sum() == pytest.approx(40 * 10 + 12 * 20)


@pytest.mark.parametrize("ring", [
    [[0, 0], [1, 0], [2, 0], [3, 0]],            # collinear
    [[0, 0], [2, 2], [2, 0], [0, 2]],            # a bow tie: no net area
    [[0, 0], [1, 1e-12], [2, 0]],                # a sliver below the length tolerance
])
def test_a_degenerate_ring_is_a_geometry_error_never_a_fan(ring):
    with pytest.raises(GeometryError, match="section polygon"):
        triangulate_polygon(np.array(ring, float))


def test_a_ring_of_the_wrong_shape_is_refused():
    with pytest.raises(ValueError, match="poly"):
        triangulate_polygon(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="poly"):
        triangulate_polygon(np.zeros((5, 3)))


def edges_are_manifold(f):
    directed = Counter((int(a), int(b)) for t in f for a, b in ((t[0], t[1]), (t[1], t[2]), (t[2], t[0])))
    return all(n == 1 and directed.get((b, a)) == 1 for (a, b), n in directed.items())


@pytest.mark.parametrize("seed", SEEDS[:15])
def test_a_lofted_prism_is_watertight_and_holds_area_times_length(seed):
    rng = np.random.default_rng(seed)
    ring = star_polygon(rng, int(rng.integers(3, 16)))
    if rng.random() < 0.5:
        ring = ring[::-1]
    zs = np.sort(rng.uniform(-50, 50, int(rng.integers(2, 6))))
    secs = np.stack([np.column_stack([ring, np.full(len(ring), z)]) for z in zs])
    a = rng.normal(size=3)
    a /= np.linalg.norm(a)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    th = rng.uniform(0, math.pi)
    R = np.eye(3) + math.sin(th) * K + (1 - math.cos(th)) * K @ K
    v, f = loft(secs @ R.T + rng.uniform(-500, 500, 3))
    assert v.shape == (len(zs) * len(ring), 3) and f.shape == (2 * len(ring) * (len(zs) - 1) + 2 * (len(ring) - 2), 3)
    assert edges_are_manifold(f)
    assert signed_volume(v, f) == pytest.approx(abs(shoelace(ring)) * (zs[-1] - zs[0]), rel=1e-9)
    assert signed_volume(v, f[:, ::-1]) == pytest.approx(-signed_volume(v, f))


def test_quads_together_is_the_same_mesh_in_another_face_order():
    rng = np.random.default_rng(7)
    ring = star_polygon(rng, 9)
    secs = np.stack([np.column_stack([ring, np.full(len(ring), z)]) for z in (0.0, 10.0, 25.0)])
    v, f = loft(secs)
    v2, f2 = loft(secs, quads_together=True)
    assert np.array_equal(v, v2) and not np.array_equal(f, f2)
    assert sorted(map(tuple, f.tolist())) == sorted(map(tuple, f2.tolist()))
    k = len(ring)
    assert set(f2[0]) | set(f2[1]) == {0, 1, k, k + 1}  # one quad's two triangles first
