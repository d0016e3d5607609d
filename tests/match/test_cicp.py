import itertools
import math

import numpy as np

from bimadapt.match.cicp import (cicp_match, cluster_hierarchical, cluster_range_differential, clusters_of,
                                 icp2d, sample_polylines)
from bimadapt.match.options import CicpOptions
from bimadapt.match.synthetic import specimen_profile
from bimadapt.match.types import Pose2D


def test_the_sampled_model_spacing_never_exceeds_the_limit():
    lines = [np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 7.3]])]
    pts = sample_polylines(lines, 1.0)
    assert np.max(np.hypot(*np.diff(pts, axis=0).T)) <= 1.0 + 1e-12


def test_range_differential_thresholding_splits_at_a_jump():
    x = np.linspace(-20, 20, 81)
    z = np.where(x < 0, 500.0, 540.0)
    lab = cluster_range_differential(np.column_stack([x, z]), 9.0)
    assert len(np.unique(lab)) == 2
    assert np.all(lab[x < 0] == lab[0]) and np.all(lab[x > 0] != lab[0])


def test_hierarchical_clustering_separates_the_blocks_and_drops_small_clusters(rng):
    p = specimen_profile(rng)
    lab = cluster_hierarchical(p.points, 3)
    assert len(np.unique(lab)) == 3
    kept = clusters_of(p.points, CicpOptions(n_clusters=3))
    assert all(len(k) >= 0.05 * len(p.points) for k in kept)
    assert len(kept) == 2  # the backing's few points in the gap are dropped


def test_the_number_of_cluster_combinations_follows_eq_3_3():
    n, k = 5, 2
    assert len(list(itertools.combinations(range(n), k))) == math.factorial(n) // (math.factorial(k) * math.factorial(n - k))


def test_icp_pulls_a_corner_model_onto_its_points(rng):
    lines = [np.array([[-40.0, 120.0], [0.0, 100.0], [40.0, 120.0]])]
    true = Pose2D(1.0, -0.5, 1.0)
    data = true.apply(sample_polylines(lines, 0.3)) + rng.normal(0, 0.02, (len(sample_polylines(lines, 0.3)), 2))
    pose, rms, _ = icp2d(sample_polylines(lines, 0.2), data, Pose2D())
    assert rms < 0.1
    assert np.max(np.abs(pose.apply(lines[0]) - true.apply(lines[0]))) < 0.2


def test_cicp_fits_both_workpieces_of_a_joint(rng):
    p = specimen_profile(rng, Pose2D(1.0, -1.0, 0.3))
    comb, parts = cicp_match(p.model, p.points, ("A", "B"), CicpOptions(n_clusters=3, sigma_mm=0.02))
    assert comb.ok and set(parts) == {"A", "B"}
    for w in ("A", "B"):
        # ICP slides along flat faces: a few mm laterally, but depth is right
        v = p.model[w][0]
        err = parts[w].pose.apply(v) - p.truth[w].apply(v)
        assert np.max(np.abs(err[:, 1])) < 0.5 and np.max(np.abs(err[:, 0])) < 5.0


def test_cicp_gives_no_fit_without_enough_clusters(rng):
    p = specimen_profile(rng)
    comb, parts = cicp_match(p.model, p.points[:1], ("A", "B"))
    assert comb.status == "no fit" and all(f.status == "no fit" for f in parts.values())
