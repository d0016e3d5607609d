import numpy as np
import pytest

from bimadapt.match.lookup import (SCORE_MAX, build_precomputed, build_scene_tables, build_seed_pyramid, grcsm_levels,
                                   lookup, sliding_max_pyramid)
from bimadapt.match.synthetic import specimen_design
from bimadapt.match.types import SearchWindow


def test_sliding_max_grids_equal_a_naive_window_maximum(rng):
    T = rng.integers(0, 1000, (23, 17)).astype(np.uint16)
    grids = sliding_max_pyramid(T, 4)
    for k, M in enumerate(grids):
        w = 1 << k
        for i in range(T.shape[0]):
            for j in range(T.shape[1]):
                assert M[i, j] == T[i:i + w, j:j + w].max()


def test_a_point_on_the_model_scores_full_and_far_points_score_nothing():
    tab = build_precomputed([np.array([[0.0, 0.0], [10.0, 0.0]])], cell_mm=0.5, blur_mm=0.5)
    on = lookup(tab.values, tab.grid, np.array([[5.1, 0.1]]))
    off = lookup(tab.values, tab.grid, np.array([[5.0, 4.0], [100.0, 0.0]]))
    assert on[0] > 0.85 * SCORE_MAX  # the cell centre lies within half a cell of the line
    assert np.all(off == 0)


def test_the_seed_example_has_five_levels():
    # seed 3.5.4.2: windows +-200 mm, +-45 deg, tolerances +-1, s = 3 -> L_x = 5, L_theta = 4, L = 5
    assert grcsm_levels(200, 1, 3) == 5
    assert grcsm_levels(45, 1, 3) == 4


def test_the_joint_settings_give_a_1_mm_cell_of_243_cells():
    # seed 3.6.2.1: s = 3, +-0.5 mm, +-0.3 deg, windows +-121.5 mm, +-45 deg -> L = 5, c = 243, q = 1 mm
    line = [np.array([[-100.0, 50.0], [100.0, 50.0]])]
    pyr = build_seed_pyramid(line, SearchWindow(121.5, 121.5, 45.0), (0.5, 0.5, 0.3), 3, 3.0)
    assert (pyr.L, pyr.c) == (5, 243)
    assert np.allclose(pyr.grid.cell, 1.0)
    assert np.isclose(pyr.q_theta_deg, 90.0 / 243)
    block = 3 ** 4
    assert pyr.tables[0].shape[0] % block == 0 and pyr.tables[0].shape[1] % block == 0


def test_seed_levels_max_pool_non_overlapping_blocks():
    line = [np.array([[-30.0, 10.0], [20.0, 40.0]])]
    pyr = build_seed_pyramid(line, SearchWindow(13.5, 13.5, 13.5), (0.5, 0.5, 0.5), 3, 0.5)
    for v in range(2, pyr.L + 1):
        fine, coarse = pyr.tables[v - 2], pyr.tables[v - 1]
        for i in range(coarse.shape[0]):
            for j in range(coarse.shape[1]):
                assert coarse[i, j] == fine[3 * i:3 * i + 3, 3 * j:3 * j + 3].max()


def test_the_lookup_tables_of_a_gocator_scene_fit_in_64_mb():
    from bimadapt.match.associate import prepare_scene
    from bimadapt.match.bnb import _levels_needed

    _, visible = specimen_design()
    scene = prepare_scene(visible, ("A", "B"), 4.0)
    # the search's cached copies at the depth the chapter-4 window needs
    K, need = _levels_needed(102, 102, 130.0, 45.0, scene.tables.scene.cell_mm)
    scene.tables.scene.flat_grids(need)
    assert scene.nbytes <= 64 * 2 ** 20
    print(f"\nGocator scene lookup tables: {scene.nbytes / 2 ** 20:.2f} MB")


def test_the_scene_table_is_the_maximum_of_its_objects():
    _, visible = specimen_design()
    st = build_scene_tables(visible, 1.0, 1.0)
    stacked = np.max(np.stack(list(st.objects.values())), axis=0)
    assert np.array_equal(stacked, st.scene.values)


def test_rejecting_a_model_without_segments():
    with pytest.raises(ValueError, match="segment"):
        build_precomputed([np.array([[1.0, 1.0], [1.0, 1.0]])], 1.0, 1.0)


def test_the_scene_table_penalises_points_inside_an_open_gap():
    model = {"A": [np.array([[-50.0, 500.0], [-3.0, 500.0]])], "B": [np.array([[3.0, 500.0], [50.0, 500.0]])]}
    st = build_scene_tables(model, 0.5, 0.5, free_space=0.5)
    gap, face, beyond = lookup(st.scene.values, st.scene.grid, np.array([[0.0, 500.0], [-20.0, 500.0], [49.0, 497.0]]))
    assert gap < 0 < face
    assert beyond < 0  # in front of a face: the beam would have hit nothing there
    outside = lookup(st.scene.values, st.scene.grid, np.array([[60.0, 500.0]]))
    assert outside[0] >= 0  # beyond the model's outermost bearing: not known to be free
