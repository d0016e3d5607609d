import numpy as np
import pytest

from bimadapt.match.associate import model_profile, prepare_scene, voxel_filter
from bimadapt.match.synthetic import specimen_profile
from bimadapt.match.types import Pose2D, SearchWindow

P1, P3 = np.array([-2.0, 500.0]), np.array([2.0, 500.0])  # designed fill-side corners


def _scene(model):
    # the joint's designed corners focus the edge brackets on the gap
    return prepare_scene(model, ("A", "B"), 4.0, focus={"A": P1[None], "B": P3[None]})


def _gap_centre(res):
    fa, fb = res.workpieces["A"], res.workpieces["B"]
    c = 0.5 * (fa.pose.apply(P1[None])[0] + fb.pose.apply(P3[None])[0])
    cov = 0.25 * (fa.point_covariance(P1) + fb.point_covariance(P3))
    return c, cov


def _true_centre(p):
    return 0.5 * (p.corners_true["A"] + p.corners_true["B"])


def _belief_error(rng):
    return Pose2D(rng.uniform(-20, 20), rng.uniform(-20, 20), rng.uniform(-5, 5))


def test_the_gap_centre_is_found_to_the_point_spacing_floor(rng):
    p0 = specimen_profile(rng)
    scene = _scene(p0.model)
    errs = []
    for _ in range(40):
        p = specimen_profile(rng, _belief_error(rng))
        res = model_profile(scene, p.points)
        assert res.ok, res.message
        c, _ = _gap_centre(res)
        errs.append(np.hypot(*(c - _true_centre(p))))
    errs = np.array(errs)
    print(f"\ngap-centre error over 40 profiles: mean {errs.mean():.4f} mm, max {errs.max():.4f} mm")
    assert errs.mean() < 0.05 and errs.max() < 0.25


def test_two_sigma_coverage_of_the_lateral_gap_centre_error_is_near_95_percent(rng):
    p0 = specimen_profile(rng)
    scene = _scene(p0.model)
    inside = []
    n = 300
    for _ in range(n):
        p = specimen_profile(rng, _belief_error(rng))
        res = model_profile(scene, p.points)
        assert res.ok, res.message
        c, cov = _gap_centre(res)
        inside.append(abs(c[0] - _true_centre(p)[0]) <= 2.0 * np.sqrt(cov[0, 0]))
    rate = float(np.mean(inside))
    print(f"\n2-sigma coverage of the lateral gap-centre error: {rate:.3f} over {n} profiles")
    # 0.95 +- about 3 standard errors of a binomial proportion at n = 300
    assert 0.85 <= rate <= 0.99


def test_association_labels_each_point_with_its_object(rng):
    p = specimen_profile(rng, Pose2D(5.0, -3.0, 2.0))
    scene = _scene(p.model)
    res = model_profile(scene, p.points)
    ids = res.object_ids
    lab = res.labels
    x = p.truth["backing"].inverse().apply(p.points)[:, 0]  # in the design's frame
    # points well inside each block's top face belong to it
    inside_a = (x < -10) & (x > -90)
    inside_b = (x > 15) & (x < 90)
    assert np.all(lab[inside_a] == ids.index("A")) and np.all(lab[inside_b] == ids.index("B"))
    assert np.any(lab == ids.index("backing"))


def test_a_cable_across_the_joint_is_flagged_unexpected_and_ignored(rng):
    t = np.linspace(0, 2 * np.pi, 60)
    p0 = specimen_profile(rng)
    scene = _scene(p0.model)
    for _ in range(5):
        err = _belief_error(rng)
        cable = [err.apply(np.column_stack([25 + 3 * np.cos(t), 497 + 3 * np.sin(t)]))]
        p = specimen_profile(rng, err, extra=cable)
        res = model_profile(scene, p.points)
        assert res.ok, res.message
        assert res.unexpected >= 10
        c, _ = _gap_centre(res)
        assert np.hypot(*(c - _true_centre(p))) < 0.25


def _visible_wall(wall):
    """The wall's visible parts in the design (what the decomposition would hand over)."""
    p = specimen_profile(np.random.default_rng(0), sigma_mm=0.0, block_sigma_mm=0.0, block_sigma_deg=0.0,
                         extra=[wall])
    w = p.points[p.points[:, 1] > 560]
    left, right = w[w[:, 0] < 0], w[w[:, 0] > 0]
    return [np.array([left.min(axis=0), left.max(axis=0)]), np.array([right.min(axis=0), right.max(axis=0)])]


def test_a_background_wall_behind_the_specimen_does_not_disturb_the_fit(rng):
    p0 = specimen_profile(rng)
    wall = np.array([[-300.0, 566.0], [300.0, 566.0]])
    for expected in (False, True):
        model = dict(p0.model)
        if expected:
            model["wall"] = _visible_wall(wall)
        scene = _scene(model)
        for _ in range(5):
            err = _belief_error(rng)
            p = specimen_profile(rng, err, extra=[err.apply(wall)])
            res = model_profile(scene, p.points)
            assert res.ok, res.message
            c, _ = _gap_centre(res)
            assert np.hypot(*(c - _true_centre(p))) < 0.25


def test_a_scan_of_another_object_gives_no_fit(rng):
    p0 = specimen_profile(rng)
    scene = _scene(p0.model)
    t = np.linspace(-1.2, 1.2, 400)
    pipe = np.column_stack([60 * np.sin(t), 560 - 60 * np.cos(t)])
    res = model_profile(scene, pipe)
    assert res.status == "no fit" and res.message


def test_a_scan_that_misses_the_joint_gives_no_fit(rng):
    p = specimen_profile(rng)
    scene = _scene(p.model)
    far_left = p.points[p.points[:, 0] < -40]
    res = model_profile(scene, far_left)
    assert res.status == "no fit"
    assert "B" in res.message


def test_empty_and_degenerate_profiles_are_skipped_with_no_fit(rng):
    p = specimen_profile(rng)
    scene = _scene(p.model)
    for pts in (np.zeros((0, 2)), np.full((30, 2), np.nan), np.array([[0.0, 500.0]] * 3)):
        res = model_profile(scene, pts)
        assert res.status == "no fit"


def test_rejecting_a_joint_without_a_designed_gap(rng):
    p = specimen_profile(rng)
    with pytest.raises(ValueError, match="gap_mm"):
        prepare_scene(p.model, ("A", "B"))
    with pytest.raises(ValueError, match="workpieces"):
        prepare_scene(p.model, ("A", "C"), 4.0)


def test_the_voxel_filter_keeps_one_point_per_voxel(rng):
    pts = rng.uniform(0, 10, (500, 2))
    sub = voxel_filter(pts, 1.0)
    keys = {tuple(k) for k in np.floor(sub).astype(int)}
    assert len(keys) == len(sub) == len({tuple(k) for k in np.floor(pts).astype(int)})


def test_focus_on_the_joint_keeps_a_block_of_another_width_from_dragging_the_gap(rng):
    # the as-built block A is 3 mm narrower than designed at its far edge, and a wall behind shows it
    p0 = specimen_profile(rng)
    scene = _scene(p0.model)
    wall = np.array([[-300.0, 560.0], [300.0, 560.0]])
    for _ in range(5):
        p = specimen_profile(rng, Pose2D(1.0, 0.0, 0.2), extra=[wall])
        cut = p.points[:, 0] > p.truth["A"].apply(np.array([[-99.0, 500.0]]))[0, 0]
        pts = p.points[cut | (p.points[:, 1] > 550)]
        res = model_profile(scene, pts)
        assert res.ok, res.message
        c, _ = _gap_centre(res)
        assert np.hypot(*(c - _true_centre(p))) < 0.25


def test_the_refine_first_fast_path_agrees_with_the_window_branch_and_bound(rng):
    from bimadapt.match.options import AssociationOptions

    p0 = specimen_profile(rng)
    focus = {"A": P1[None], "B": P3[None]}
    fast = prepare_scene(p0.model, ("A", "B"), 4.0, AssociationOptions(workpiece_search="refine-first"), focus=focus)
    full = prepare_scene(p0.model, ("A", "B"), 4.0, AssociationOptions(workpiece_search="bnb"), focus=focus)
    for _ in range(20):
        p = specimen_profile(rng, _belief_error(rng))
        a, b = model_profile(fast, p.points), model_profile(full, p.points)
        assert a.ok and b.ok
        ca, _ = _gap_centre(a)
        cb, _ = _gap_centre(b)
        assert np.hypot(*(ca - cb)) < 0.02
        assert b.workpieces["A"].evaluations > a.workpieces["A"].evaluations  # the search ran only in "bnb"


def test_a_workpiece_start_outside_its_window_falls_back_to_the_search(rng):
    from bimadapt.match.associate import fit_workpiece

    p = specimen_profile(rng, Pose2D(2.0, 1.0, 0.5))
    scene = _scene(p.model)
    res = model_profile(scene, p.points)
    j = res.object_ids.index("A")
    mine = res.labels == j
    # start 1.2 mm off: within the window, the branch and bound brings it back
    off = Pose2D(1.2, 0.0, 0.0).compose(res.scene.pose)
    fit = fit_workpiece(scene, "A", p.points[mine], p.points[~mine], off)
    assert fit.ok
    assert np.hypot(*(fit.pose.apply(P1[None])[0] - res.workpieces["A"].pose.apply(P1[None])[0])) < 0.1


def test_the_seed_flow_registers_scene_and_components_with_grcsm(rng):
    from bimadapt.match.associate import model_profile_grcsm, prepare_scene_grcsm
    from bimadapt.match.options import GRCSM_CHAPTER4

    p0 = specimen_profile(rng)
    scene = prepare_scene_grcsm(p0.model, ("A", "B"), 4.0, GRCSM_CHAPTER4.with_(window=SearchWindow(6.0, 6.0, 3.0)))
    p = specimen_profile(rng, Pose2D(1.5, -1.0, 0.5))
    res = model_profile_grcsm(scene, p.points)
    assert res.ok, res.message
    assert res.workpieces["A"].levels >= 1 and np.all(np.isnan(res.workpieces["A"].covariance))
    c, _ = _gap_centre(res)
    # the seed's accuracy is its finest cell (about 0.1 mm here), far from the refined default
    assert np.hypot(*(c - _true_centre(p))) < 1.0


def test_the_compiled_association_equals_the_numpy_reference(rng):
    from bimadapt.match.associate import associate_points

    p0 = specimen_profile(rng)
    scene = _scene(p0.model)
    for _ in range(5):
        p = specimen_profile(rng, _belief_error(rng), extra=[np.array([[-30.0, 490.0], [-10.0, 492.0]])])
        pose = Pose2D(rng.uniform(-20, 20), rng.uniform(-20, 20), rng.uniform(-5, 5))
        pts = np.vstack([p.points, rng.uniform([-150, 400], [150, 600], (50, 2))])  # some off the tables
        a = associate_points(scene, pts, pose)
        b = associate_points(scene, pts, pose, use_numba=False)
        assert np.array_equal(a, b)
        assert (a >= 0).any() and (a < 0).any()
