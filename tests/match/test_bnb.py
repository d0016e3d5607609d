import numpy as np
import pytest
from bimadapt.match.synthetic import small_problem

from bimadapt.match.bnb import bnb_match
from bimadapt.match.brute import brute_match
from bimadapt.match.lookup import build_precomputed
from bimadapt.match.options import BnbOptions
from bimadapt.match.types import Pose2D, SearchWindow


def _case(rng):
    lines, true, pts = small_problem(rng)
    tab = build_precomputed(lines, 1.0, 1.0)
    w = SearchWindow(rng.uniform(3, 9), rng.uniform(3, 9), rng.uniform(2, 8))
    return tab, pts, w, BnbOptions(cell_mm=1.0, sigma_mm=1.0, window=w, min_score_fraction=0.0), true


def test_branch_and_bound_finds_exactly_the_brute_force_optimum(rng):
    for _ in range(25):
        tab, pts, w, o, _ = _case(rng)
        fast = bnb_match(tab, pts, w, o)
        ref = brute_match(tab, pts, w, o)
        assert fast.score == ref.score  # integer table sums: exact
        assert fast.pose == ref.pose  # ties broken alike: the first in (rotation, a, b) order
        assert fast.evaluations < ref.evaluations


def test_branch_and_bound_matches_brute_force_on_ties():
    # a straight line: every translation along it scores the same
    lines = [np.array([[-30.0, 100.0], [30.0, 100.0]])]
    pts = np.column_stack([np.linspace(-10, 10, 21), np.full(21, 100.2)])
    tab = build_precomputed(lines, 1.0, 1.0)
    w = SearchWindow(4, 4, 3)
    o = BnbOptions(cell_mm=1.0, sigma_mm=1.0, window=w, min_score_fraction=0.0)
    fast, ref = bnb_match(tab, pts, w, o), brute_match(tab, pts, w, o)
    assert fast.score == ref.score and fast.pose == ref.pose


def test_the_python_kernel_equals_the_compiled_one(rng):
    for _ in range(3):
        tab, pts, w, o, _ = _case(rng)
        a = bnb_match(tab, pts, w, o, use_numba=True)
        b = bnb_match(tab, pts, w, o, use_numba=False)
        assert a.pose == b.pose and a.score == b.score and a.evaluations == b.evaluations


def test_the_optimum_lies_within_a_few_cells_of_the_truth(rng):
    for _ in range(10):
        tab, pts, w, o, true = _case(rng)
        w = SearchWindow(8, 8, 8)
        fit = bnb_match(tab, pts, w, o.with_(window=w))
        c = tab.pivot
        err = fit.pose.apply(c[None])[0] - true.apply(c[None])[0]
        assert np.hypot(*err) < 3.0 and abs(fit.theta - true.theta) < 2.0


def test_an_initial_pose_moves_the_window(rng):
    lines, true, pts = small_problem(rng, spread=1.0)
    shift = Pose2D(30.0, -20.0, 0.0)
    tab = build_precomputed(lines, 1.0, 1.0)
    w = SearchWindow(3, 3, 3)
    o = BnbOptions(cell_mm=1.0, sigma_mm=1.0, window=w)
    fit = bnb_match(tab, shift.apply(pts), w, o, initial=shift)
    assert fit.ok
    assert np.hypot(*(fit.pose.t - shift.compose(true).t)) < 3.0


def test_a_profile_of_another_object_gives_no_fit(rng):
    lines, _, _ = small_problem(rng)
    tab = build_precomputed(lines, 1.0, 1.0)
    circle = 40 * np.column_stack([np.cos(np.linspace(0, 6, 80)), np.sin(np.linspace(0, 6, 80))]) + [0, 300]
    fit = bnb_match(tab, circle, SearchWindow(10, 10, 10), BnbOptions(cell_mm=1.0, sigma_mm=1.0))
    assert fit.status == "no fit" and "scores" in fit.message


def test_an_empty_profile_gives_no_fit(rng):
    lines, _, _ = small_problem(rng)
    tab = build_precomputed(lines, 1.0, 1.0)
    assert bnb_match(tab, np.zeros((0, 2)), SearchWindow(1, 1, 1)).status == "no fit"


def test_rejecting_points_with_nan(rng):
    lines, _, pts = small_problem(rng)
    tab = build_precomputed(lines, 1.0, 1.0)
    pts[3, 0] = np.nan
    with pytest.raises(ValueError, match="points"):
        bnb_match(tab, pts, SearchWindow(1, 1, 1))


def _free_space_case(rng):
    """Two faces with a gap, a free-space scene table, and points that include an unmodelled object a
    few mm in front of the faces (off the table's front edge at some poses)."""
    from bimadapt.match.lookup import build_scene_tables

    model = {"A": [np.array([[-40.0, 100.0], [-2.0, 100.0]])], "B": [np.array([[2.0, 100.0], [40.0, 100.0]])]}
    tables = build_scene_tables(model, 1.0, 1.0, free_space=0.5)
    true = Pose2D(rng.uniform(-8, 8), rng.uniform(-2, 2), rng.uniform(-2, 2))
    xs = np.concatenate([np.arange(-45.0, -2.0, 0.7), np.arange(2.3, 45.0, 0.7)])
    faces = true.apply(np.column_stack([xs, np.full(len(xs), 100.0)]))
    c0 = rng.uniform(-30, 30)
    cable = np.column_stack([np.linspace(c0 - 8, c0 + 8, 25), 100.0 - rng.uniform(4.0, 9.0, 25)])
    pts = np.vstack([faces, cable]) + rng.normal(0, 0.1, (len(faces) + 25, 2))
    w = SearchWindow(rng.uniform(10, 25), rng.uniform(10, 25), rng.uniform(3, 6))
    return tables.scene, pts, w, BnbOptions(cell_mm=1.0, sigma_mm=1.0, window=w, min_score_fraction=0.0)


def test_branch_and_bound_is_exact_on_a_free_space_table_where_points_leave_the_grid(rng):
    # a free-space table holds negative values up to its edge: a bound whose window reaches past
    # the edge must count the leaves off the table (score 0), or it prunes the optimum
    for _ in range(20):
        tab, pts, w, o = _free_space_case(rng)
        fast = bnb_match(tab, pts, w, o)
        ref = brute_match(tab, pts, w, o)
        assert fast.score == ref.score
        assert fast.pose == ref.pose


def test_the_python_kernel_equals_the_compiled_one_on_a_free_space_table(rng):
    tab, pts, w, o = _free_space_case(rng)
    a = bnb_match(tab, pts, w, o, use_numba=True)
    b = bnb_match(tab, pts, w, o, use_numba=False)
    assert a.pose == b.pose and a.score == b.score and a.evaluations == b.evaluations
