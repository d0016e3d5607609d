"""The trust verdict and the honesty of the stated uncertainty, on seeded cases of the field
family's development set (sense.field.DEV_SEEDS; never the held-out seeds)."""

import numpy as np

from bimadapt import bench
from bimadapt.joint.perceive import NO_FIT, UNTRUSTED, UNTRUSTED_DOUBTS, Doubt
from bimadapt.match.methods import association_options
from bimadapt.pipeline import PerceptionOptions, perceive
from bimadapt.sense.field import DEV_SEEDS


def _case(root, model, seed=DEV_SEEDS[0], condition="ideal"):
    case = next(c for c in bench.field_cases(root, [seed], condition=condition, prefix="field-" + condition)
                if c.name.split("/")[1] == model)
    return bench._simulate(case)


def test_a_bevel_face_left_outside_the_gate_is_refitted_and_the_profile_perceived_directly(root):
    # butt bevel, DEV seed 1000, ideal: at profiles 22-33 B's refinement from the scene pose settled
    # 0.7 mm off on its top face, its bevel face's 21 returns outside the gate: under the 5 % share
    # of B's 443 points that asked for a wide refit, so they were UNTRUSTED (UNEXPLAINED). A count of
    # points left out (AssociationOptions.refit_outliers) asks for it: fitted right, direct
    scene, joint, spec, run = _case(root, "butt_bevel")
    profiles = [20, 25, 28]
    pj = perceive(scene, joint, run.sim.scan, spec=spec, options=PerceptionOptions(), profiles=profiles)
    e = bench._errors(pj, run.truth, joint)
    for i in profiles:
        assert abs(e["width"][i]) < 0.15 and e["position"][i] < 0.15, (i, e["width"][i], e["position"][i])
        assert pj.direct[i] and pj.doubts[i] & int(UNTRUSTED_DOUBTS) == 0, pj.messages[i]


def test_a_width_error_of_0_7_mm_is_flagged_untrusted_with_its_reason_not_delivered_silently(root):
    # the same profiles with the share alone asking for the refit and no gate jump (RefineOptions.
    # gate_jump 0: the fit of before): B 0.7 mm off
    # on its top face while its bevel face's returns, outside the refinement's gate, pull on nothing:
    # a 0.02 mm width sigma. Those returns are the evidence: UNTRUSTED, with its reason
    scene, joint, spec, run = _case(root, "butt_bevel")
    profiles = [20, 25, 28]
    assoc = association_options(PerceptionOptions(), spec, joint)
    assoc = assoc.with_(refit_outliers=10 ** 6, refine=assoc.refine.with_(gate_jump=0.0))
    pj = perceive(scene, joint, run.sim.scan, spec=spec, options=PerceptionOptions(association=assoc),
                  profiles=profiles)
    e = bench._errors(pj, run.truth, joint)
    for i in (25, 28):
        assert e["width"][i] > bench.SILENT_WIDTH_MM  # the known error is there
        assert pj.ok[i] and pj.flags[i] & UNTRUSTED and not pj.direct[i]
        assert pj.doubts[i] & Doubt.UNEXPLAINED, pj.messages[i]  # the reason, typed
        assert "points near the joint" in pj.messages[i]
    # a good profile of the same joint stays direct
    assert abs(e["width"][20]) < 0.05 and pj.direct[20] and pj.doubts[20] == 0


def test_the_stated_uncertainty_covers_the_error_of_an_ideal_lap(root):
    # lap square, DEV seed 1000, ideal: the fits' covariances alone gave 2-sigma bounds that covered
    # 16 % of the lateral and 36 % of the width errors (the section's own model error was missing)
    scene, joint, spec, run = _case(root, "lap_square")
    profiles = list(range(0, run.sim.scan.n_profiles, 4))
    pj = perceive(scene, joint, run.sim.scan, spec=spec, options=PerceptionOptions(), profiles=profiles)
    e = bench._errors(pj, run.truth, joint)
    m = np.zeros(pj.n_profiles, bool)
    m[profiles] = True
    m &= run.truth.valid & pj.ok
    assert m.sum() >= 20
    assert np.mean(np.abs(e["lateral"][m]) <= 2.0 * pj.sigma_lateral_mm[m]) >= 0.9
    assert np.mean(np.abs(e["width"][m]) <= 2.0 * pj.sigma_width_mm[m]) >= 0.9
    # and the sigma is not inflated wholesale: the width's 2-sigma stays well inside the 0.3 mm bound
    assert np.median(2.0 * pj.sigma_width_mm[m]) < 0.1
    fits_only = perceive(scene, joint, run.sim.scan, spec=spec, profiles=profiles,
                         options=PerceptionOptions(section_sigma_mm=0.0, edge_break_shares=(0.0, 0.0)))
    assert np.mean(np.abs(e["lateral"][m]) <= 2.0 * fits_only.sigma_lateral_mm[m]) < 0.5



def test_a_refinement_crawling_at_its_capped_step_goes_on_until_it_converges(root):
    # tee square, DEV seed 1010, ideal, profile 5: the plate's refinement moves 0.08 mm per
    # iteration (its step capped at the shrunk gate) and stopped at max_iterations 0.55 mm short,
    # reported ok: a 0.65 mm width error delivered directly. It now goes on from where it stopped
    scene, joint, spec, run = _case(root, "tee_square", seed=1010)
    pj = perceive(scene, joint, run.sim.scan, spec=spec, options=PerceptionOptions(), profiles=[3, 5])
    e = bench._errors(pj, run.truth, joint)
    for i in (3, 5):
        assert pj.direct[i] and abs(e["width"][i]) < 0.2, (i, e["width"][i], pj.messages[i])


def test_a_refinement_that_does_not_converge_is_no_fit_never_ok(root):
    # the same profile with 3 iterations and no continuation: a refinement still moving when its
    # iterations run out is not a fit, on every path (before, it was ok and direct, 0.65 mm off)
    scene, joint, spec, run = _case(root, "tee_square", seed=1010)
    assoc = association_options(PerceptionOptions(), spec, joint)
    assoc = assoc.with_(refine_continuations=0, refine=assoc.refine.with_(max_iterations=3))
    pj = perceive(scene, joint, run.sim.scan, spec=spec, options=PerceptionOptions(association=assoc), profiles=[5])
    assert not pj.ok[5] and not pj.direct[5] and pj.flags[5] & NO_FIT


def test_the_trust_bounds_come_from_the_joints_process_tolerances(root):
    from dataclasses import replace

    from bimadapt import load_model
    from bimadapt.joint.perceive import DEFAULT_TRUST_POSITION_MM, DEFAULT_TRUST_WIDTH_MM, PerceptionChecks, trust_bounds
    from bimadapt.model.scene import Bound

    joint = next(iter(load_model(root / "ifc_samples" / "tee_square.ifc").joints.values()))
    # a 4 mm gap at +-1 mm and +-15 %: half the position tolerance; the width that moves a fill
    # whose depth follows its width by 15 % of its area: 15 % / 2 x 4 mm
    assert trust_bounds(joint) == (0.5, 0.3)
    assert trust_bounds(joint, PerceptionChecks(trust_position_mm=0.1)) == (0.1, 0.3)
    wide = replace(joint.process, position_mm=Bound(-2.0, 2.0), volume_pct=Bound(-10.0, 10.0))
    assert trust_bounds(replace(joint, process=wide)) == (1.0, 0.2)
    none = replace(joint.process, position_mm=Bound(-np.inf, np.inf), volume_pct=Bound(-np.inf, np.inf))
    assert trust_bounds(replace(joint, process=none)) == (DEFAULT_TRUST_POSITION_MM, DEFAULT_TRUST_WIDTH_MM)


def test_a_coarse_scanner_is_trusted_to_what_its_joint_needs_not_to_a_gocators_bounds(root):
    # the seed's virtual joint (Hokuyo URG-04LX, 25 mm gap, +-2 mm, +-15 %): its fits' 2-sigma is
    # 0.6-1 mm at the gap centre and 1.3-2 mm in width, so issue 13's Gocator bounds (0.25 / 0.3 mm)
    # made every profile UNTRUSTED (0 % direct); the joint's own bounds are 1 mm / 1.875 mm
    from bimadapt.joint.perceive import PerceptionChecks, trust_bounds

    case = next(c for c in bench.cases(root) if c.name == "virtual-joint")
    scene, joint, spec, run = bench._simulate(case)
    assert trust_bounds(joint) == (1.0, 1.875)
    profiles = list(range(2, run.sim.scan.n_profiles, 8))
    pj = perceive(scene, joint, run.sim.scan, spec=spec, options=PerceptionOptions(), profiles=profiles)
    m = np.zeros(pj.n_profiles, bool)
    m[profiles] = True
    m &= run.truth.valid & pj.ok
    assert m.sum() >= 8 and pj.direct[m].mean() >= 0.5  # 69 % of all 81 profiles
    e = bench._errors(pj, run.truth, joint)
    d = m & pj.direct
    assert np.all(e["position"][d] < 2.0) and np.all(np.abs(e["width"][d]) < 2.0 * 1.875)
    gocator = perceive(scene, joint, run.sim.scan, spec=spec, profiles=profiles,
                       options=PerceptionOptions(checks=PerceptionChecks(trust_position_mm=0.25, trust_width_mm=0.3)))
    assert not gocator.direct[m].any() and np.all(gocator.doubts[m] & (Doubt.POSITION | Doubt.WIDTH))
