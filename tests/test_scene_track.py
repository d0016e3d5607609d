"""The scene search tracked along a scan (AssociationOptions.scene_track): a profile's scene search
runs in a small window around the previous profile's scene pose, and in the whole window when that
fails or its optimum lies at the small window's border. On a field scan (a development seed, an
off-design path) the tracked perception gives the fits of the whole-window search."""

from pathlib import Path

import numpy as np
import pytest

from bimadapt.bench import _simulate, field_cases
from bimadapt.match.bnb import inside_window, window_offset
from bimadapt.match.lookup import build_precomputed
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


@pytest.fixture(scope="module")
def field_scan():
    root = Path(__file__).resolve().parents[1]
    case = next(c for c in field_cases(root, [DEV_SEEDS[0]]) if "/butt_square/" in c.name)
    return _simulate(case)


@pytest.mark.parametrize("track", [SearchWindow(6.0, 6.0, 3.0), SearchWindow(0.5, 0.5, 0.05)])
def test_tracked_scene_search_gives_the_whole_window_fits(field_scan, track):
    # the tiny window puts most optima at its border: those profiles fall back to the whole window
    scene, joint, spec, run = field_scan
    scan = run.sim.scan
    base = _association_options(PerceptionOptions(), spec, joint)
    profiles = range(0, min(scan.n_profiles, 12))

    def run_with(assoc):
        return perceive(scene, joint, scan, spec=spec, options=PerceptionOptions(association=assoc), profiles=profiles)

    whole = run_with(base.with_(scene_track=None))
    tracked = run_with(base.with_(scene_track=track))
    ok = whole.ok[list(profiles)]
    assert ok.sum() >= 10
    np.testing.assert_array_equal(tracked.ok[list(profiles)], ok)
    idx = np.asarray(list(profiles))[ok]
    for name, tol in (("centre", 0.02), ("width_opening", 0.02)):
        np.testing.assert_allclose(np.asarray(getattr(tracked.geometry, name))[idx],
                                   np.asarray(getattr(whole.geometry, name))[idx], atol=tol)
