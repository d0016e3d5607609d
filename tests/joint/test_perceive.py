import math

import numpy as np
import pytest

from bimadapt.joint.perceive import DEVIATION, MISMATCH, NO_FIT, UNCERTAIN, designed_corners_in_scan_plane, perceived_joint, station_of
from bimadapt.sense.plan import collection_plan
from bimadapt.sense.profiler import GOCATOR_2350
from helpers_models import specimen_joint


@pytest.fixture
def plan():
    return collection_plan(specimen_joint(), GOCATOR_2350)


def _run(plan, fits, cov=None, ok=None, **kw):
    P = plan.n_poses
    fits = np.broadcast_to(np.asarray(fits, float), (P, 2, 3))
    cov = np.broadcast_to(np.diag([1e-4, 1e-4, 1e-4]), (P, 2, 3, 3)) if cov is None else cov
    ok = np.ones((P, 2), bool) if ok is None else ok
    return perceived_joint(specimen_joint(), plan.poses, fits, cov, ok, **kw)


def test_designed_corners_appear_in_the_scan_plane_at_the_standoff(plan):
    c = designed_corners_in_scan_plane(specimen_joint(), plan.poses[10])
    np.testing.assert_allclose(c, [[-2, 500], [-2, 515], [2, 500], [2, 515]], atol=1e-9)
    assert station_of(specimen_joint(), plan.poses[10]) == pytest.approx(20.0)


def test_identity_fits_give_back_the_designed_joint(plan):
    # theta's sigma 0.001 deg (0.01 deg moves a corner 500 mm away by 0.09 mm: a width 2-sigma of
    # 0.25 mm, beyond the 0.2 mm a 4 mm joint at +-10 % volume trusts, joint.perceive.trust_bounds)
    P = plan.n_poses
    pj = _run(plan, np.zeros((2, 3)), cov=np.broadcast_to(np.diag([1e-4, 1e-4, 1e-6]), (P, 2, 3, 3)))
    np.testing.assert_allclose(pj.geometry.width_opening, 4.0, atol=1e-12)
    np.testing.assert_allclose(pj.geometry.area, 4.0 * 2.0, atol=1e-9)  # flush, depth 0.5 x 4 mm, vertical legs
    np.testing.assert_allclose(pj.geometry.centre[:, 1:], 0.0, atol=1e-9)
    assert np.all(pj.flags == 0) and np.all(pj.ok)


def test_a_fit_moving_b_outwards_widens_the_gap_by_as_much(plan):
    pj = _run(plan, [[0, 0, 0], [0.7, 0, 0]])  # B moved 0.7 mm along the laser line, away from A
    np.testing.assert_allclose(pj.geometry.width_opening, 4.7, atol=1e-12)
    np.testing.assert_allclose(pj.geometry.centre[:, 1], 0.35, atol=1e-12)  # sensor x = world y here
    np.testing.assert_allclose(pj.deviation_mm, 0.35, atol=1e-12)


def test_a_rotated_workpiece_moves_its_corner_by_the_rotation_about_the_sensor(plan):
    th = 0.01  # deg, about the emitter: p1 at (-2, 500) moves by R(th) p - p
    pj = _run(plan, [[0, 0, th], [0, 0, 0]])
    p = np.array([-2.0, 500.0])
    a = math.radians(th)
    expected = np.array([math.cos(a) * p[0] - math.sin(a) * p[1], math.sin(a) * p[0] + math.cos(a) * p[1]])
    np.testing.assert_allclose(pj.corners_sensor[0, 0], expected, atol=1e-12)


def test_the_gap_centre_uncertainty_is_half_the_corner_uncertainty(plan):
    cov = np.zeros((plan.n_poses, 2, 3, 3))
    cov[:, :, 0, 0] = 0.04 ** 2  # sigma x 0.04 mm on each workpiece, no rotation uncertainty
    pj = _run(plan, np.zeros((2, 3)), cov=cov)
    # centre = (p1 + p3) / 2 with independent sigmas 0.04: sigma = 0.04 / sqrt(2)
    np.testing.assert_allclose(pj.sigma_lateral_mm, 0.04 / math.sqrt(2), rtol=1e-12)
    np.testing.assert_allclose(pj.sigma_width_mm, 0.04 * math.sqrt(2), rtol=1e-12)


def test_flags_no_fit_and_uncertainty_beyond_the_process_tolerances(plan):
    ok = np.ones((plan.n_poses, 2), bool)
    ok[3, 1] = False
    cov = np.broadcast_to(np.diag([1e-4, 1e-4, 1e-6]), (plan.n_poses, 2, 3, 3)).copy()
    cov[5, :, 0, 0] = 1.0  # sigma 1 mm laterally: 2 sigma = 1.4 mm > +-1 mm
    pj = _run(plan, np.zeros((2, 3)), cov=cov, ok=ok)
    assert pj.flags[3] & NO_FIT and not pj.ok[3]
    assert pj.flags[5] & UNCERTAIN and pj.ok[5]  # usable evidence, but not enough to fill on
    assert "beyond" in pj.messages[5]


def test_an_as_built_beyond_the_construction_tolerances_is_a_verdict_not_a_failure(plan):
    pj = _run(plan, [[0, 0, 0], [2.0, 0, 0]])  # 6 mm wide: beyond the 3..5 mm accepted range
    assert np.all(pj.flags & DEVIATION) and np.all(pj.ok)


def test_a_closed_gap_is_a_gross_mismatch(plan):
    pj = _run(plan, [[0, 0, 0], [-5.0, 0, 0]])  # B pushed past A
    assert np.all(pj.flags & MISMATCH) and not pj.ok.any()


def test_the_designed_corners_of_many_scan_planes_at_once_equal_one_at_a_time(plan):
    from bimadapt.joint.perceive import designed_corners_in_scan_planes

    j = specimen_joint()
    many = designed_corners_in_scan_planes(j, plan.poses)
    one = np.array([designed_corners_in_scan_plane(j, T) for T in plan.poses])
    assert many.shape == (len(plan.poses), 4, 2)
    assert np.allclose(many, one, atol=1e-9)


def test_a_lap_p1_is_on_the_lower_face_at_the_designed_distance_from_the_upper_plates_edge():
    from bimadapt.joint.perceive import lap_seam_corners

    # designed: A's face along +x, p1 20 mm left of the root; A's fit left its along-face position
    # open (p1, p2 anywhere on the face), B's fit put its edge p4 at x = 2.5
    designed = np.array([[[-20.0, 0.0], [0.0, 0.0], [0.0, 20.0], [0.0, 0.0]]])
    moved = np.array([[[-31.0, 0.1], [-11.0, 0.1], [2.5, 20.0], [2.5, 0.4]]])
    cov = np.zeros((1, 4, 2, 2))
    cov[0, 0] = [[4.0, 0.0], [0.0, 0.01]]  # A: unknown along its face, 0.1 mm along its normal
    cov[0, 1] = cov[0, 0]
    cov[0, 3] = [[0.0025, 0.0], [0.0, 0.0009]]  # B's edge: 0.05 mm along x
    cs, cc = lap_seam_corners(moved, cov, designed)
    assert np.allclose(cs[0, 1], [2.5, 0.1])  # B's edge projected on A's face
    assert np.allclose(cs[0, 0], [-17.5, 0.1])  # the designed 20 mm along the face
    assert np.allclose(cc[0, 0], [[0.0025, 0.0], [0.0, 0.01]])  # along the face from B, normal from A
    assert np.allclose(cs[0, 2:], moved[0, 2:])
