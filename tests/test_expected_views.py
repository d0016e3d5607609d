"""The expected views shared along a uniform joint (decompose.expected.ExpectedViews) against a ray cast from
each pose, on seeded random off-design paths; and the fit carried back into the profile's plane."""

import numpy as np
import pytest

from bimadapt import load_model
from bimadapt.decompose.section import _segments_distance
from bimadapt.match.types import FitResult, Pose2D
from bimadapt.decompose.expected import ExpectedView, ExpectedViews
from bimadapt.sense.field import rigid_about
from bimadapt.sense.plan import PlanOptions, collection_plan
from bimadapt.sense.profiler import preset

EDGE_TOL_MM = 0.05
"""The shared view's visible edges against the pose's own ray cast: within this, over the pieces the
own cast sees (ExpectedViews: about |offset| x depth / range at occlusions, 0.03 mm per mm at 500 mm)."""


@pytest.mark.parametrize("model", ["butt_square", "door_casing_joint"])
def test_a_shared_view_has_the_edges_of_the_pose_own_ray_cast(model, root, rng):
    scene = load_model(str(root / "ifc_samples" / f"{model}.ifc"))
    joint = scene.only_joint()
    spec = preset("gocator2350")
    plan = collection_plan(joint, spec, PlanOptions(step_mm=1.0))
    views = ExpectedViews(scene, joint, spec)
    shared = 0
    for _ in range(1):  # a random rigid path error (mm, deg rotation vector) about the middle
        err = np.concatenate([rng.uniform(-2, 2, 3), rng.uniform(-1.5, 1.5, 3)])
        W = joint.T_world_joint @ rigid_about(err, [0, 0, 0.5 * joint.length_mm]) @ np.linalg.inv(joint.T_world_joint)
        poses = np.einsum("ij,pjk->pik", W, plan.poses)
        mid = len(poses) // 2
        for T in poses[[5, 6, 7, mid, mid + 1, -8, -7]]:  # clear of the ends (a tilted plane cuts the end faces)
            before = views.casts
            fast = views.model_at(T)
            shared += views.casts == before
            own = views.cast(T)
            assert set(fast) == set(own)
            for k in own:
                d = _segments_distance(np.vstack(own[k]), [np.asarray(p) for p in fast[k]])
                assert d.max() <= EDGE_TOL_MM, (k, d.max())
                d = _segments_distance(np.vstack(fast[k]), [np.asarray(p) for p in own[k]])
                assert d.max() <= EDGE_TOL_MM, (k, d.max())
    assert shared > 0  # some poses reused a view


def test_a_fit_in_the_reference_plane_is_the_same_fit_in_the_profile_plane(rng):
    M = Pose2D(0.7, -0.4, 0.08)  # profile plane -> reference plane
    F = Pose2D(1.3, 0.2, -0.6)  # model -> data in the reference plane
    view = ExpectedView(key=None, model={}, T_world_reference=np.eye(4), to_reference=M)
    cov = np.diag([0.01, 0.02, 0.003])
    own = view.fit_in_profile(FitResult(pose=F, score=1.0, covariance=cov))
    q = rng.uniform(-50, 50, (5, 2)) + [0, 500]  # model points in the profile's plane
    data_ref = F.apply(M.apply(q))
    assert np.allclose(own.pose.apply(q), M.inverse().apply(data_ref))
    # the covariance follows the map: finite differences of the pose parameters
    def own_of(x):
        return view.fit_in_profile(FitResult(pose=Pose2D(*x), score=1.0)).pose.as_array()
    x0 = F.as_array()
    J = np.column_stack([(own_of(x0 + h) - own_of(x0 - h)) / 2e-6 for h in np.eye(3) * 1e-6])
    assert np.allclose(own.covariance, J @ cov @ J.T, atol=1e-9)
