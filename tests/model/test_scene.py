import math

import numpy as np
import pytest

from bimadapt.model.scene import Bound, ProcessTolerances, Uncertainties
from helpers_models import specimen_joint

PROCESS = ProcessTolerances(Bound(-1.0, 1.0), Bound(-5.0, 5.0), Bound(-10.0, 10.0))


def test_the_kinematic_chain_alone_cannot_meet_caulking_tolerances():
    check = Uncertainties().kinematic_chain_check(PROCESS)
    # hand-computed eq 3.2: sqrt(20^2 + 10^2 + 2^2 + 2 * (500 * pi/180)^2) mm
    expected = math.sqrt(400 + 100 + 4 + 2 * (500 * math.pi / 180) ** 2)
    assert check.position_sigma_mm == pytest.approx(expected)
    assert check.orientation_sigma_deg == pytest.approx(math.sqrt(2))
    assert not check.sufficient


def test_a_manufacturing_grade_chain_meets_them():
    tight = Uncertainties(0.05, 0.005, 0.1, 0.005, 0.05)
    assert tight.kinematic_chain_check(PROCESS).sufficient


def test_designed_corners_and_frames_follow_the_joint():
    j = specimen_joint()
    np.testing.assert_allclose(j.direction, [1, 0, 0])
    np.testing.assert_allclose(j.corners_world(25.0), [[25, -2, 0], [25, -2, -15], [25, 2, 0], [25, 2, -15]])
    g = j.direction
    p1, _, p3, _ = j.corners_world(0.0)
    assert np.cross(g, p3 - p1) @ j.T_world_joint[:3, 1] > 0  # towards the fill side


def test_a_bound_contains_its_limits():
    b = Bound(-1.0, 2.0)
    assert b.contains(-1.0) and b.contains(2.0) and not b.contains(2.1)
    assert b.half_width == 1.0
