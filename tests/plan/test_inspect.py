"""Post-fill inspection: the deposited cross-section from scans before and after filling."""

import numpy as np
import pytest
from plan_helpers import PROCESS, fill_spec, sensor_poses

from bimadapt.frames import frame_from_axes
from bimadapt.plan.inspect import InspectOptions, caulk_section, deposited_area, inspect_fill, to_section
from bimadapt.plan.perceived import profiles_from_corners
from bimadapt.plan.planner import JointFillingPlanner
from bimadapt.sense.asbuilt import loft
from bimadapt.sense.profiler import GOCATOR_2350
from bimadapt.sense.simulate import IDEAL, REALISTIC, simulate_scan


def surface(xs, ys):
    return np.column_stack([xs, ys])


def polygon_area(p):
    x, y = p[:, 0], p[:, 1]
    return 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)


def test_a_level_fill_in_a_square_gap_by_hand():
    x = np.arange(-5.0, 5.01, 0.25)
    before = surface(x, np.where(np.abs(x) < 2, -6.0, 0.0))
    after = surface(x, np.where(np.abs(x) < 2, -2.0, 0.0))
    assert deposited_area(before, after, -2.0, 2.0, 1.0) == pytest.approx(16.0)


def test_walls_are_not_leaned_over_the_point_spacing():
    # points 0.4 mm apart that miss the walls at +-2.05: interpolating across them would lose area
    x = np.arange(-5.0, 5.01, 0.4)
    before = surface(x, np.where(np.abs(x) < 2.05, -6.0, 0.0))
    after = surface(x, np.where(np.abs(x) < 2.05, -2.0, 0.0))
    assert deposited_area(before, after, -2.05, 2.05, 1.0) == pytest.approx(4.1 * 4.0)
    naive = np.trapezoid(after[:, 1] - before[:, 1], x)
    assert abs(naive - 16.4) > 0.3


def test_an_over_fill_bead_on_the_tops_counts_and_levelling_removes_a_height_offset():
    sec = caulk_section(4.0, 11.0, 2.0, spread_mm=1.0)
    assert polygon_area(sec) == pytest.approx(11.0)
    x = np.linspace(-10, 10, 201)
    bead = np.interp(x, sec[4:-2, 0][::-1], sec[4:-2, 1][::-1], left=0.0, right=0.0)
    before = surface(x, np.where(np.abs(x) < 2, -2.0, 0.0))
    after = surface(x, np.where(np.abs(x) < 2, np.maximum(bead, 0.0), bead))
    assert deposited_area(before, after, -2.0, 2.0, 3.0) == pytest.approx(11.0, abs=0.05)
    shifted = after + [0.0, 0.07]
    assert deposited_area(before, shifted, -2.0, 2.0, 3.0, reference_mm=5.0) == pytest.approx(11.0, abs=0.05)


def test_under_and_flush_fill_sections_hold_their_area():
    for a in (3.0, 8.0):
        sec = caulk_section(4.0, a, 2.0)
        assert polygon_area(sec) == pytest.approx(a)
    assert caulk_section(4.0, 6.0, 2.0)[2, 1] == pytest.approx(-0.5)  # 75 %: 0.5 mm below the opening


def test_section_coordinates_of_a_sensor_profile():
    T_s = sensor_poses([4.0])[0]
    T_g = frame_from_axes([0, 1, 0], [0, 0, 1], [1, 0, 0], [4.0, 0, 0])
    np.testing.assert_allclose(to_section([[1.0, 500.0], [-2.0, 515.0]], T_s, T_g), [[1.0, 0.0], [-2.0, -15.0]], atol=1e-12)


def box(y0, y1, z0, z1, x0=-5.0, x1=25.0):
    r = np.array([[y0, z0], [y1, z0], [y1, z1], [y0, z1]])
    return loft(np.stack([np.column_stack([np.full(4, x), r]) for x in (x0, x1)]))


@pytest.mark.parametrize("cond", [IDEAL, REALISTIC])
def test_a_simulated_under_fill_is_measured_against_the_plan(cond):
    s = np.arange(0.0, 20.0 + 1e-9, 2.0)
    poses = sensor_poses(s)
    walls = {"A": box(-40, -2, -15, 0), "B": box(2, 40, -15, 0), "backer": box(-2, 2, -15, -2)}
    sec = caulk_section(4.0, 6.0, 2.0)
    ring = np.stack([np.column_stack([np.full(len(sec), x), sec]) for x in (-5.0, 25.0)])
    before = simulate_scan(walls, GOCATOR_2350, poses, cond, seed=3).scan
    after = simulate_scan({**walls, "caulk": loft(ring)}, GOCATOR_2350, poses, cond, seed=4).scan
    corners = np.array([[[x, -2, 0], [x, -2, -15], [x, 2, 0], [x, 2, -15]] for x in s])
    design = np.array([[-2.0, 500.0], [-2.0, 515.0], [2.0, 500.0], [2.0, 515.0]])
    plan = JointFillingPlanner().plan(profiles_from_corners(poses, design, corners, stations_mm=s), fill_spec(), PROCESS)
    ins = inspect_fill(before, after, plan, InspectOptions())
    assert np.nanmean(np.abs(ins.area_mm2 - 6.0)) < 0.15
    np.testing.assert_allclose(ins.planned_area_mm2, 8.0)
    assert ins.volume_error_pct == pytest.approx(-25.0, abs=2.0)
