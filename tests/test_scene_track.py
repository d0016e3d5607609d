"""The scene search tracked along a scan (AssociationOptions.scene_track): a profile's scene search
runs in a small window around the previous profile's scene pose, and in the whole window when that
fails or its optimum lies at the small window's border. On a field scan (a development seed, an
off-design path) the tracked perception gives the fits of the whole-window search."""

from pathlib import Path

import numpy as np
import pytest

from bimadapt.bench import _simulate, field_cases
from bimadapt.match.bnb import SubWindow, bnb_match, correction_of, inside_window, window_offset
from bimadapt.match.brute import brute_scores
from bimadapt.match.options import BnbOptions
from bimadapt.match.synthetic import small_problem
from bimadapt.match.lookup import SCORE_MAX, build_precomputed
from bimadapt.match.types import Pose2D, SearchWindow, correction_to_pose
from bimadapt.pipeline import PerceptionOptions, _association_options, perceive
from bimadapt.sense.field import DEV_SEEDS


def test_window_offset_inverts_the_correction_and_inside_window_keeps_a_margin(rng):
    table = build_precomputed([np.array([[-20.0, 500.0], [20.0, 500.0], [20.0, 520.0]])], 1.0, 1.0, 2)
    win = SearchWindow(6.0, 6.0, 3.0)
    for _ in range(20):
        initial = Pose2D(*rng.uniform(-5, 5, 2), float(rng.uniform(-10, 10)))
        tau, phi = rng.uniform(-8, 8, 2), float(rng.uniform(-4, 4))
        pose = initial.compose(correction_to_pose(phi, tau, table.pivot))
        np.testing.assert_allclose(window_offset(table, initial, pose), [*tau, phi], atol=1e-9)
        inside = bool(np.all(np.abs(tau) <= 4.0) and abs(phi) <= 3.0 - np.degrees(2.0 / 100.0))
        assert inside_window(table, initial, pose, win) == inside


def test_a_sub_window_search_is_the_exhaustive_search_over_its_leaves(rng):
    # seeded problems: the part's optimum is the brute-force best of the whole search's leaves in
    # the part (first in (rotation, a, b) order on ties), the whole search's when it lies there
    for _ in range(8):
        lines, _, pts = small_problem(rng)
        tab = build_precomputed(lines, 1.0, 1.0)
        whole = SearchWindow(8.0, 8.0, 6.0)
        o = BnbOptions(cell_mm=1.0, sigma_mm=1.0, window=whole, min_score_fraction=0.0)
        scores, angles, A, B = brute_scores(tab, pts, whole)
        around = Pose2D(*rng.uniform(-4, 4, 2), float(rng.uniform(-3, 3)))
        part = SubWindow(3.0, 2.0, 2.0, around=around, whole=whole)
        fit = bnb_match(tab, pts, part, o)
        tx, tz, phi = window_offset(tab, Pose2D(0.0, 0.0, 0.0), around)
        step = angles[1] - angles[0]
        jc = int(np.clip(round((phi - angles[0]) / step), 0, len(angles) - 1))
        dj = int(np.ceil(2.0 / step - 1e-9))
        js = slice(max(jc - dj, 0), min(jc + dj, len(angles) - 1) + 1)
        ac, bc = int(round(tx)), int(round(tz))
        aa = slice(max(ac - 3, -A) + A, min(ac + 3, A) + A + 1)
        bb = slice(max(bc - 2, -B) + B, min(bc + 2, B) + B + 1)
        sub = np.full_like(scores, np.iinfo(np.int64).min)
        sub[js, aa, bb] = scores[js, aa, bb]
        j, a, b = np.unravel_index(int(np.argmax(sub)), sub.shape)
        assert fit.pose == correction_of(tab, angles, int(j), int(a) - A, int(b) - B)
        assert round(fit.score * SCORE_MAX) == sub[j, a, b]
        best = np.unravel_index(int(np.argmax(scores)), scores.shape)
        if sub[best] == scores[best]:  # the whole search's optimum lies in the part: the same pose
            assert fit.pose == bnb_match(tab, pts, whole, o).pose


@pytest.fixture(scope="module")
def field_scan():
    root = Path(__file__).resolve().parents[1]
    case = next(c for c in field_cases(root, [DEV_SEEDS[0]]) if "/butt_square/" in c.name)
    return _simulate(case)


@pytest.mark.parametrize("track", [SearchWindow(6.0, 6.0, 3.0), SearchWindow(0.5, 0.5, 0.05)])
def test_tracked_scene_search_gives_the_whole_window_fits(field_scan, track, monkeypatch):
    # the tiny window puts most optima at its border: those profiles fall back to the whole window
    scene, joint, spec, run = field_scan
    scan = run.sim.scan
    base = _association_options(PerceptionOptions(), spec, joint)
    profiles = range(0, min(scan.n_profiles, 12))

    def run_with(assoc):
        return perceive(scene, joint, scan, spec=spec, options=PerceptionOptions(association=assoc), profiles=profiles)

    import bimadapt.match.associate as associate

    searches = []
    search = associate.bnb_match

    def counted(table, points, window=None, *a, **k):
        searches.append(type(window).__name__)
        return search(table, points, window, *a, **k)

    monkeypatch.setattr(associate, "bnb_match", counted)
    whole = run_with(base.with_(scene_track=None))
    assert "SubWindow" not in searches
    searches.clear()
    tracked = run_with(base.with_(scene_track=track))
    if track.x_mm > 1.0:
        assert searches.count("SubWindow") >= len(profiles) // 2  # tracked once two profiles agree
    ok = whole.ok[list(profiles)]
    assert ok.sum() >= 10
    np.testing.assert_array_equal(tracked.ok[list(profiles)], ok)
    idx = np.asarray(list(profiles))[ok]
    for name, tol in (("centre", 0.02), ("width_opening", 0.02)):
        np.testing.assert_allclose(np.asarray(getattr(tracked.geometry, name))[idx],
                                   np.asarray(getattr(whole.geometry, name))[idx], atol=tol)
