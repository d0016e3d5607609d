import numpy as np

from bimadapt.match.synthetic import raycast, specimen_profile
from bimadapt.match.types import Pose2D


def test_a_ray_hits_the_nearest_surface():
    polys = [np.array([[-10.0, 100.0], [10.0, 100.0]]), np.array([[-10.0, 50.0], [10.0, 50.0]])]
    hit = raycast([0.0], polys)
    assert np.allclose(hit[0], [0.0, 50.0])


def test_grazing_faces_return_nothing():
    wall = [np.array([[1.0, 10.0], [1.0, 500.0]])]
    assert np.all(np.isnan(raycast([0.1], wall, max_incidence_deg=80.0)))


def test_the_specimen_profile_is_gocator_like(rng):
    p = specimen_profile(rng, Pose2D(0, 0, 0))
    assert 900 <= len(p.points) <= 1100
    top = p.points[np.abs(p.points[:, 1] - 500) < 1]
    assert np.isclose(np.median(np.diff(np.sort(top[:, 0]))), 0.22, atol=0.01)
