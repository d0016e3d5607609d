import numpy as np

from bimadapt.match.icp import icp_match
from bimadapt.match.options import IcpOptions
from bimadapt.match.synthetic import sample_lines
from bimadapt.match.types import Pose2D


def test_open3d_icp_recovers_a_small_offset(rng):
    lines = [np.array([[-40.0, 520.0], [0.0, 500.0], [40.0, 520.0]])]
    true = Pose2D(1.0, -0.8, 0.5)
    base = sample_lines(lines, 0.3)
    data = true.apply(base) + rng.normal(0, 0.02, base.shape)
    fit = icp_match(lines, data, IcpOptions(model_spacing_mm=0.2, max_correspondence_mm=5.0))
    assert fit.ok
    assert np.max(np.abs(fit.pose.apply(lines[0]) - true.apply(lines[0]))) < 0.2  # point-to-point slides a little


def test_open3d_icp_without_overlap_gives_no_fit():
    lines = [np.array([[-40.0, 520.0], [40.0, 520.0]])]
    data = np.column_stack([np.linspace(0, 10, 50), np.full(50, 900.0)])
    fit = icp_match(lines, data, IcpOptions(max_correspondence_mm=5.0))
    assert fit.status == "no fit"
