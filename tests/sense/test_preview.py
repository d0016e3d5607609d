"""The scan preview picture."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib import image

from bimadapt.sense.preview import PreviewOptions, show_scan
from bimadapt.sense.scanfile import Scan


def line_scan(P=8, empty=()):
    poses = np.repeat(np.eye(4)[None], P, axis=0)
    poses[:, 1, 3] = np.arange(P) * 2.0
    x = np.linspace(-30, 30, 61)
    profiles = [np.zeros((0, 2)) if i in empty else np.column_stack([x, 500 + 15 * (np.abs(x) < 2)]) for i in range(P)]
    return Scan.from_profiles(poses, profiles)


def test_showing_a_scan_writes_a_valid_png(tmp_path):
    out = show_scan(line_scan(), tmp_path / "scan.png", options=PreviewOptions(size_in=(8, 4), dpi=50))
    img = image.imread(out)
    assert img.shape == (200, 400, 4)
    assert img[..., :3].std() > 0.05  # something was drawn
    assert sorted(p.name for p in tmp_path.iterdir()) == ["scan.png"]


def test_showing_an_empty_profile_and_a_scan_without_points(tmp_path):
    scan = line_scan(empty=(4,))
    img = image.imread(show_scan(scan, tmp_path / "a.png", profile=4, options=PreviewOptions(size_in=(6, 3), dpi=40)))
    assert img.shape[:2] == (120, 240)
    blank = Scan(np.repeat(np.eye(4)[None], 2, axis=0), np.zeros((0, 2)), np.zeros(3, np.int64))
    assert image.imread(show_scan(blank, tmp_path / "b.png", options=PreviewOptions(size_in=(6, 3), dpi=40))).ndim == 3


def test_subsampling_many_points_still_draws_them(tmp_path):
    img = image.imread(show_scan(line_scan(P=40), tmp_path / "s.png", options=PreviewOptions(max_points_3d=100, size_in=(6, 3), dpi=40)))
    assert img.shape[:2] == (120, 240)


def test_rejecting_a_profile_out_of_range_and_a_missing_folder(tmp_path):
    with pytest.raises(ValueError, match="profile"):
        show_scan(line_scan(), tmp_path / "x.png", profile=8)
    from bimadapt.errors import OutputError

    with pytest.raises(OutputError, match="does not exist"):
        show_scan(line_scan(), tmp_path / "nofolder" / "x.png")
    assert not list(tmp_path.iterdir())
