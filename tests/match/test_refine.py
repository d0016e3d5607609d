import numpy as np

from bimadapt.match.options import RefineOptions
from bimadapt.match.refine import normal_equations, normal_equations_numpy, refine
from bimadapt.match.synthetic import sample_lines, small_problem
from bimadapt.match.types import Pose2D, model_segments


def test_compiled_normal_equations_equal_the_numpy_reference(rng):
    for _ in range(5):
        lines, true, pts = small_problem(rng)
        segs = model_segments([true.apply(l) for l in lines])
        for inc in (None, 80.0):
            a = normal_equations(pts, segs, [1.0, 100.0], 0.5, inc)
            b = normal_equations_numpy(pts, segs, [1.0, 100.0], 0.5, inc)
            assert np.allclose(a[0], b[0]) and np.allclose(a[1], b[1]) and np.isclose(a[2], b[2])
            assert a[3] == b[3] and np.array_equal(a[4], b[4])


def test_refinement_recovers_the_pose_below_the_cell(rng):
    for _ in range(10):
        lines, true, pts = small_problem(rng, noise_mm=0.02)
        start = true.compose(Pose2D(rng.normal(0, 0.4), rng.normal(0, 0.4), rng.normal(0, 0.4)))
        fit = refine(lines, pts, start, RefineOptions(sigma_mm=0.02, silhouettes=False, max_incidence_deg=None))
        assert fit.ok
        v = lines[0]
        assert np.max(np.abs(fit.pose.apply(v) - true.apply(v))) < 0.03  # mm, noise 0.02 mm, 1 mm cells


def test_the_python_refinement_equals_the_compiled_one(rng):
    lines, true, pts = small_problem(rng, noise_mm=0.05)
    start = true.compose(Pose2D(0.3, -0.2, 0.3))
    a = refine(lines, pts, start, RefineOptions(sigma_mm=0.05), use_numba=True)
    b = refine(lines, pts, start, RefineOptions(sigma_mm=0.05), use_numba=False)
    assert np.allclose(a.pose.as_array(), b.pose.as_array(), atol=1e-9)
    assert np.allclose(a.covariance, b.covariance, rtol=1e-6)


def test_the_covariance_of_a_line_fit_matches_its_scatter(rng):
    # a V-shaped model: well determined; the stated sigma must match the spread of repeated fits
    lines = [np.array([[-40.0, 120.0], [0.0, 100.0], [40.0, 120.0]])]
    true = Pose2D(0.0, 0.0, 0.0)
    est, sd = [], []
    base = sample_lines(lines, 0.5)
    for _ in range(150):
        pts = base + rng.normal(0, 0.05, base.shape)
        fit = refine(lines, pts, true.compose(Pose2D(0.2, 0.2, 0.1)), RefineOptions(sigma_mm=0.05, silhouettes=False))
        est.append(fit.pose.as_array())
        sd.append(np.sqrt(np.diag(fit.covariance)))
    est, sd = np.array(est), np.array(sd)
    ratio = est.std(axis=0) / sd.mean(axis=0)
    assert np.all((ratio > 0.8) & (ratio < 1.25)), ratio


def test_a_flat_face_alone_gives_no_fit_not_a_silent_answer():
    lines = [np.array([[-40.0, 100.0], [40.0, 100.0]])]
    pts = np.column_stack([np.linspace(-30, 30, 100), np.full(100, 100.0)])
    fit = refine(lines, pts, Pose2D(), RefineOptions(silhouettes=False))
    assert fit.status == "no fit" and "degenerate" in fit.message


def test_a_prior_keeps_undetermined_directions_at_the_start():
    lines = [np.array([[-40.0, 100.0], [40.0, 100.0]])]
    pts = np.column_stack([np.linspace(-30, 30, 100), np.full(100, 100.3)])
    fit = refine(lines, pts, Pose2D(0.5, 0.0, 0.0), RefineOptions(silhouettes=False), prior_sigma=(1.0, 1.0, 0.5))
    assert fit.ok and abs(fit.x - 0.5) < 1e-6 and abs(fit.z - 0.3) < 0.01
    assert np.sqrt(fit.covariance[0, 0]) > 0.5  # x known only from the prior


def test_too_few_points_give_no_fit():
    fit = refine([np.array([[0.0, 0.0], [1.0, 0.0]])], np.zeros((2, 2)), Pose2D())
    assert fit.status == "no fit"
