"""Tee and lap joints are perceived (issue 4): the door-frame as-built of the shipped samples, the
whole perception stage, errors against the scenario's truth."""

import numpy as np
import pytest

from bimadapt import load_model
from bimadapt.bench import _errors
from bimadapt.pipeline import perceive
from bimadapt.sense.scenario import simulate_joint


def _perceived(root, name):
    scene = load_model(root / "ifc_samples" / f"{name}.ifc")
    joint = scene.only_joint()
    run = simulate_joint(scene, joint, "door-frame", "gocator2350", condition="realistic", seed=1)
    pj = perceive(scene, joint, run.sim.scan)
    used = run.truth.valid & pj.ok
    return joint, run, pj, used, _errors(pj, run.truth, joint)


@pytest.mark.parametrize("name", ["tee_square", "tee_flare"])
def test_a_tee_joint_is_perceived_to_a_fraction_of_a_millimetre(root, name):
    joint, run, pj, used, e = _perceived(root, name)
    assert used.sum() >= 0.9 * run.truth.valid.sum(), [m for m in pj.messages if m][:3]
    # the web's top edge and the plate's edge both bracketed: sub-millimetre, like a butt joint
    assert np.mean(e["position"][used]) < 0.3 and np.max(e["position"][used]) < 0.6
    assert np.max(np.abs(e["width"][used])) < 0.5


def test_a_lap_joint_is_perceived_within_the_upper_plates_deviation(root):
    joint, run, pj, used, e = _perceived(root, "lap_square")
    assert used.sum() >= 0.9 * run.truth.valid.sum(), [m for m in pj.messages if m][:3]
    # the lower plate's position along its face is seen only where the upper plate's edge stands on
    # it, so p1 follows that edge; the truth keeps p1 on the lower plate: the error is bounded by the
    # upper plate's deviated shift (plus the bow), never a gross error
    p = run.asbuilt.params
    shift = max(abs(p["b_shift_mm"][0]), abs(p["b_shift_mm"][1])) + p["b_bow_mm"]
    assert np.max(e["position"][used]) < shift
    assert np.mean(e["position"][used]) < 0.5
    assert np.max(np.abs(e["width"][used])) < shift
