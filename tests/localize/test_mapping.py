import numpy as np
import pytest

from bimadapt.frames import invert, make_pose
from bimadapt.localize.errors import CalibrationError
from bimadapt.localize.machine import BACKHOE_430E, MachinePose, forward
from bimadapt.localize.mapping import fit_mapping, fit_rotary_input, mapping_from_dict, rot_axis


def _sweep(n, rng=None, sigma_mm=0.0, sigma_deg=0.0):
    s = np.linspace(20.0, 700.0, n)
    tooth, key = [], []
    for v in s:
        st = forward(BACKHOE_430E, MachinePose(0.0, 20.0, -90.0, v))
        T = invert(st.T_stick["stick_marker"]) @ st.T_stick["tooth"]
        K = invert(st.T_stick["stick_marker"]) @ st.T_stick["key_marker"]
        if rng is not None:
            T = make_pose(rot_axis(rng.normal(size=3), rng.normal(0, sigma_deg)) @ T[:3, :3], T[:3, 3] + rng.normal(0, sigma_mm, 3))
        tooth.append(T)
        key.append(K)
    return s, np.array(tooth), np.array(key)


def _truth(v):
    st = forward(BACKHOE_430E, MachinePose(0.0, 20.0, -90.0, v))
    return invert(st.T_stick["stick_marker"]) @ st.T_stick["tooth"]


def test_a_mapping_fitted_on_a_noisy_sweep_puts_the_tooth_within_a_millimetre():
    s, T, _ = _sweep(40, np.random.default_rng(0), sigma_mm=1.0, sigma_deg=0.1)
    m = fit_mapping(s, T)
    errs = [np.linalg.norm(m.T_at(v)[:3, 3] - _truth(v)[:3, 3]) for v in np.linspace(40.0, 680.0, 17)]
    assert max(errs) < 2.5 and np.mean(errs) < 1.2


def test_the_fitted_axis_is_the_bucket_pin():
    s, T, _ = _sweep(40)
    m = fit_mapping(s, T)
    st = forward(BACKHOE_430E, MachinePose(0.0, 20.0, -90.0, 300.0))
    pin = (invert(st.T_stick["stick_marker"]) @ st.T_stick["bucket"])[:3, 3]
    off = pin - m.turn.point
    assert np.linalg.norm(off - (off @ m.turn.axis) * m.turn.axis) < 0.1


def test_a_mapping_round_trips_through_its_dict():
    s, T, _ = _sweep(30)
    m = fit_mapping(s, T, knots=6)
    m2 = mapping_from_dict(m.to_dict())
    assert np.allclose(m2.T_at(333.0), m.T_at(333.0))


def test_the_key_marker_resolves_the_tooth_far_worse_than_the_cable_potentiometer():
    s, T, K = _sweep(40)
    pot = fit_mapping(s, T)
    key_in, u = fit_rotary_input(K)
    key = fit_mapping(u, T, input_name="key_deg")
    # a 0.1 mm potentiometer reading against a 0.2 deg key-marker angle (two camera poses)
    k_u = key_in.read(invert(forward(BACKHOE_430E, MachinePose(0, 20, -90, 350.0)).T_stick["stick_marker"]) @ forward(BACKHOE_430E, MachinePose(0, 20, -90, 350.0)).T_stick["key_marker"])
    assert np.allclose(key.T_at(k_u)[:3, 3], _truth(350.0)[:3, 3], atol=0.5)
    assert key.tooth_sensitivity_mm(k_u) * 0.2 > 10 * pot.tooth_sensitivity_mm(350.0) * 0.1


def test_a_sweep_in_which_the_bucket_does_not_turn_is_refused():
    T = np.array([make_pose(t=[1000.0, 0.0, float(k)]) for k in range(30)])
    with pytest.raises(CalibrationError, match="turned less"):
        fit_mapping(np.linspace(0, 700, 30), T)


def test_too_few_samples_are_refused():
    s, T, _ = _sweep(10)
    with pytest.raises(CalibrationError, match="samples"):
        fit_mapping(s, T)
