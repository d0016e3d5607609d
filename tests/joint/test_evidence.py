"""joint.evidence: the points near the joint that the posed sections leave unexplained, and the
reach of an edge break's returns."""

import numpy as np

from bimadapt.joint.evidence import distance_to_segments, edge_breaks, unexplained_near_joint

# workpiece A of a square butt joint seen from 500 mm: its top face ends at p1 = (-2, 500), its wall
# runs down from there
A = [np.array([[-40.0, 500.0], [-2.0, 500.0], [-2.0, 515.0]])]
P1 = np.array([[-2.0, 500.0]])


def _face(x0, x1, z=500.0, n=20):
    return np.column_stack([np.linspace(x0, x1, n), np.full(n, z)])


def test_the_distance_to_segments_is_the_nearest_segment_s():
    d = distance_to_segments([[0.0, 1.0], [5.0, 0.0], [-3.0, 0.0]], [[0.0, 0.0, 4.0, 0.0]])
    np.testing.assert_allclose(d, [1.0, 1.0, 3.0])


def test_points_on_the_posed_section_are_explained():
    assert unexplained_near_joint(_face(-11.5, -2.2), [A], P1) == 0


def test_a_face_lying_off_its_posed_section_near_the_joint_is_counted():
    # the face's returns 0.5 mm above where the fit put it: within 10 mm of p1, beyond the edge break
    n = unexplained_near_joint(_face(-11.5, -2.2) + [0.0, -0.5], [A], P1)
    assert n == int(np.sum(np.abs(_face(-11.5, -2.2)[:, 0] + 2.0) > 1.0))  # all but those within 1 mm of p1
    assert n > 5


def test_an_edge_break_s_own_returns_and_far_points_are_not_evidence():
    round_ = np.array([[-2.3, 500.05], [-2.15, 500.15], [-2.05, 500.4]])  # on a 0.5 mm round at p1
    far = _face(-40.0, -15.0) + [0.0, -0.5]  # off the model but far from the joint
    assert unexplained_near_joint(np.vstack([round_, far]), [A], P1) == 0


def test_the_edge_break_reach_is_that_of_its_farthest_off_model_return():
    # returns on a 0.5 mm round at p1 (centre (-2.5, 500.5)); those within 0.06 mm of the sharp
    # model (near the round's tangent points) are the face's own
    a = np.radians([80.0, 60.0, 45.0, 30.0, 10.0])
    round_ = np.column_stack([-2.5 + 0.5 * np.cos(a), 500.5 - 0.5 * np.sin(a)])
    off = np.minimum(np.abs(round_[:, 1] - 500.0), np.abs(round_[:, 0] + 2.0)) > 0.06
    b = edge_breaks(np.vstack([_face(-11.5, -2.6), round_]), [A], P1)
    np.testing.assert_allclose(b, [np.max(np.linalg.norm(round_[off] - P1, axis=1))], rtol=1e-9)
    assert 0.2 < b[0] < 0.5
    assert edge_breaks(_face(-11.5, -2.2), [A], P1)[0] == 0.0  # a sharp edge: no break


def test_the_compiled_evidence_is_the_numpy_reference_s_on_seeded_profiles():
    from bimadapt.joint.evidence import joint_evidence

    rng = np.random.default_rng(7)
    for _ in range(40):
        segs = rng.uniform(-8.0, 8.0, (int(rng.integers(0, 12)), 4)) + [0.0, 500.0, 0.0, 500.0]
        pts = rng.uniform(-12.0, 12.0, (int(rng.integers(1, 200)), 2)) + [0.0, 500.0]
        corners = rng.uniform(-3.0, 3.0, (2, 2)) + [0.0, 500.0]
        kw = dict(off_mm=float(rng.uniform(0.05, 0.5)), near_mm=float(rng.uniform(2.0, 10.0)),
                  break_off_mm=0.06, break_mm=1.0, seen_mm=float(rng.uniform(0.5, 2.0)), segments=segs)
        a = joint_evidence(pts, None, corners, **kw)
        b = joint_evidence(pts, None, corners, use_numba=False, **kw)
        assert a[0] == b[0]
        np.testing.assert_array_equal(a[1], b[1])
        np.testing.assert_array_equal(a[2], b[2])


def test_returns_in_front_of_the_designed_faces_are_counted_only_beyond_the_margin():
    from bimadapt.joint.evidence import in_front_share

    model = {"A": [np.array([[-50.0, 500.0], [-2.0, 500.0], [-2.0, 520.0]])],
             "B": [np.array([[2.0, 520.0], [2.0, 500.0], [50.0, 500.0]])]}
    x = np.r_[np.linspace(-45, -3, 43), np.linspace(3, 45, 43)]  # over the faces, not the gap
    board = np.column_stack([x, np.full_like(x, 460.0)])  # a board 40 mm in front of the faces
    faces = np.column_stack([x, np.full_like(x, 500.3)])  # the faces, 0.3 mm off
    beyond = np.column_stack([x + 200.0, np.full_like(x, 460.0)])  # above no designed face
    assert in_front_share(board, model, 3.0) == 1.0
    assert in_front_share(faces, model, 3.0) == 0.0
    assert in_front_share(board, model, 45.0) == 0.0
    assert in_front_share(beyond, model, 3.0) == 0.0
    assert abs(in_front_share(np.vstack([board, faces]), model, 3.0) - 0.5) < 1e-12
    gap = np.array([[0.0, 460.0], [1.0, 460.0]])  # over the open gap: no designed face below
    assert in_front_share(gap, model, 3.0) == 0.0
