import numpy as np
from bimadapt.match.synthetic import small_problem

from bimadapt.match.brute import brute_scores
from bimadapt.match.lookup import SCORE_MAX, build_precomputed, lookup
from bimadapt.match.types import SearchWindow


def test_every_brute_force_score_is_the_table_sum_of_its_pose(rng):
    lines, _, pts = small_problem(rng)
    tab = build_precomputed(lines, 1.0, 1.0)
    scores, angles, A, B = brute_scores(tab, pts, SearchWindow(3, 2, 2))
    assert scores.shape == (len(angles), 2 * A + 1, 2 * B + 1)
    c = tab.pivot
    for _ in range(20):
        j, a, b = rng.integers(len(angles)), rng.integers(2 * A + 1), rng.integers(2 * B + 1)
        phi = np.radians(angles[j])
        R = np.array([[np.cos(phi), -np.sin(phi)], [np.sin(phi), np.cos(phi)]])
        u = (pts - c) @ R.T + c
        ix, iz = tab.grid.index(u)
        ix, iz = ix + (a - A), iz + (b - B)
        ok = (ix >= 0) & (ix < tab.values.shape[0]) & (iz >= 0) & (iz < tab.values.shape[1])
        assert scores[j, a, b] == int(tab.values[ix[ok], iz[ok]].astype(np.int64).sum())


def test_the_unshifted_pose_scores_the_plain_lookup(rng):
    lines, _, pts = small_problem(rng)
    tab = build_precomputed(lines, 1.0, 1.0)
    scores, angles, A, B = brute_scores(tab, pts, SearchWindow(2, 2, 0))
    assert len(angles) == 1
    assert scores[0, A, B] == int(lookup(tab.values, tab.grid, pts).astype(np.int64).sum())
    assert scores.max() <= len(pts) * SCORE_MAX
