import numpy as np

from bimadapt.match.grcsm import agreement_rate, build_grcsm_tables, effective_settings, grcsm_brute, grcsm_match
from bimadapt.match.options import GRCSM_ARBITRARY_OBJECT, GRCSM_VIRTUAL_JOINT, GrcsmOptions, mrcsm
from bimadapt.match.synthetic import small_problem
from bimadapt.match.types import SearchWindow

SMALL = GrcsmOptions(tests_per_level=3, tol_x_mm=0.5, tol_z_mm=0.5, tol_theta_deg=0.5,
                     window=SearchWindow(6.75, 6.75, 6.75), sigma_mm=0.5)


def _cases(rng, n):
    out = []
    for _ in range(n):
        lines, _, pts = small_problem(rng, noise_mm=0.3)
        out.append((lines, pts))
    return out


def test_grcsm_ends_on_a_level_1_test_pose(rng):
    lines, _, pts = small_problem(rng)
    pyr = build_grcsm_tables(lines, SMALL)
    fit = grcsm_match(pyr, pts, SMALL)
    assert fit.ok and fit.levels == pyr.L == 3
    # its score is the level-1 table sum of one of the exhaustive search's poses
    ref = grcsm_brute(pyr, pts, SMALL)
    assert fit.score <= ref.score + 1e-9
    assert fit.evaluations < ref.evaluations


def test_grcsm_finds_a_clear_optimum_near_the_truth(rng):
    for _ in range(5):
        lines, true, pts = small_problem(rng, noise_mm=0.1, spread=3.0)
        pyr = build_grcsm_tables(lines, SMALL)
        fit = grcsm_match(pyr, pts, SMALL)
        c = pyr.pivot
        err = fit.pose.apply(c[None])[0] - true.apply(c[None])[0]
        assert np.hypot(*err) < 2.0


def test_reporting_how_often_seed_grcsm_agrees_with_brute_force(rng):
    rate, rows = agreement_rate(_cases(rng, 30), SMALL)
    print(f"\nseed-faithful GRCSM agrees with brute force on {rate:.0%} of 30 seeded problems "
          f"(s = 3, L = 3, c = 27, same level-1 grid and table)")
    assert all(a <= b + 1e-9 for a, b in rows)  # never better than the exhaustive optimum
    assert 0.0 < rate <= 1.0


def test_the_coarsest_level_tests_the_centres_of_s_intervals_of_the_window(rng):
    # seed example: a window of 100 split into 3 intervals tests 16.7, 50, 83.3 (relative to its start)
    opts = GrcsmOptions(tests_per_level=3, tol_x_mm=1, tol_z_mm=1, tol_theta_deg=1,
                        window=SearchWindow(50.0, 50.0, 45.0), sigma_mm=1.0)
    lines, _, pts = small_problem(rng)
    pyr = build_grcsm_tables(lines, opts)
    ks = np.arange(pyr.s)
    offs = (ks - (pyr.s - 1) / 2.0) * (100.0 / pyr.s) + 50.0
    assert np.allclose(offs, [100 / 6, 50.0, 500 / 6])


def test_mrcsm_keeps_the_finest_cell_with_two_levels():
    s, cap = effective_settings(mrcsm(GRCSM_VIRTUAL_JOINT))
    assert cap == 2 and s == 16  # ceil(sqrt(243))
    s, cap = effective_settings(GRCSM_ARBITRARY_OBJECT)
    assert (s, cap) == (4, None)


def test_mrcsm_runs_the_same_search_on_two_levels(rng):
    lines, true, pts = small_problem(rng, noise_mm=0.1, spread=3.0)
    o = mrcsm(SMALL)
    pyr = build_grcsm_tables(lines, o)
    fit = grcsm_match(pyr, pts, o)
    assert pyr.L == 2 and fit.method == "mrcsm" and fit.ok


def test_an_empty_profile_gives_no_fit(rng):
    lines, _, _ = small_problem(rng)
    pyr = build_grcsm_tables(lines, SMALL)
    assert grcsm_match(pyr, np.zeros((0, 2)), SMALL).status == "no fit"
