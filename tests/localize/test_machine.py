import numpy as np
import pytest

from bimadapt.frames import invert
from bimadapt.localize.machine import BACKHOE_430E, MachinePose, forward, solve_linkage, stroke_range, transmission


def test_the_bucket_linkage_assembles_over_the_whole_stroke_and_turns_past_180_deg():
    lo, hi, bmin, bmax = stroke_range(BACKHOE_430E)
    assert lo == 0.0 and hi == BACKHOE_430E.linkage.stroke_mm
    assert bmax - bmin > 180.0


def test_the_linkage_closes_its_loop():
    d, lk = BACKHOE_430E, BACKHOE_430E.linkage
    s = solve_linkage(d, 300.0)
    assert np.hypot(*(s.J - np.array(lk.rocker_pivot_mm))) == pytest.approx(lk.rocker_mm)
    assert np.hypot(*(s.K - s.J)) == pytest.approx(lk.coupler_mm)
    assert np.hypot(*(s.K - np.array([d.stick_mm, 0.0]))) == pytest.approx(lk.bucket_link_mm)
    assert np.hypot(*(s.J - np.array(lk.cylinder_base_mm))) == pytest.approx(lk.closed_mm + 300.0)


def test_the_tooth_is_the_bucket_radius_from_the_bucket_pin():
    st = forward(BACKHOE_430E, MachinePose(10.0, 20.0, -90.0, 350.0))
    assert np.linalg.norm(st.T_machine["tooth"][:3, 3] - st.T_machine["bucket"][:3, 3]) == pytest.approx(1050.0)


def test_swinging_turns_the_tooth_about_the_vertical():
    a = forward(BACKHOE_430E, MachinePose(0.0, 20.0, -90.0, 350.0)).T_machine["tooth"][:3, 3]
    b = forward(BACKHOE_430E, MachinePose(90.0, 20.0, -90.0, 350.0)).T_machine["tooth"][:3, 3]
    assert b[2] == pytest.approx(a[2]) and np.hypot(*b[:2]) == pytest.approx(np.hypot(*a[:2]))
    assert b[0] == pytest.approx(0.0, abs=1e-6)


def test_markers_on_the_stick_do_not_move_with_the_bucket():
    a = forward(BACKHOE_430E, MachinePose(0.0, 20.0, -90.0, 100.0)).T_stick
    b = forward(BACKHOE_430E, MachinePose(0.0, 20.0, -90.0, 600.0)).T_stick
    assert np.allclose(a["stick_marker"], b["stick_marker"])
    assert not np.allclose(invert(a["stick_marker"]) @ a["key_marker"], invert(b["stick_marker"]) @ b["key_marker"])


def test_a_stroke_beyond_the_cylinder_is_refused():
    with pytest.raises(ValueError, match="stroke_mm"):
        forward(BACKHOE_430E, MachinePose(0.0, 20.0, -90.0, 900.0))


def test_the_key_marker_turns_less_than_the_bucket():
    t = transmission(BACKHOE_430E, 350.0)
    assert t["dbucket_drocker"] > 1.2
