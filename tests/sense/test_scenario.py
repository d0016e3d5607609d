import json

import numpy as np
import pytest

from bimadapt.cli import main
from bimadapt.errors import AsBuiltSpecError
from bimadapt.frames import pose_from_xyzabc
from bimadapt.model import load_model
from bimadapt.sense import asbuilt as AB
from bimadapt.sense.scanfile import read_scan, read_truth
from bimadapt.sense.scenario import place_on_joint, simulate_joint
from helpers_models import specimen_joint

ROOT = __import__("pathlib").Path(__file__).resolve().parents[2]


def test_placing_an_as_built_on_a_moved_joint_moves_its_truth_with_it():
    ab = AB.specimen("left-right", mount=None)
    T = pose_from_xyzabc(1000.0, -200.0, 300.0, 0.0, 0.0, 90.0)
    joint = specimen_joint(T_world_joint=T @ ab.T_world_joint)
    moved = place_on_joint(ab, joint)
    s = np.array([10.0, 50.0, 90.0])
    a, b = ab.truth_at(s), moved.truth_at(s)
    pa = np.einsum("ij,nkj->nki", T[:3, :3], a.corners) + T[:3, 3]
    np.testing.assert_allclose(b.corners, pa, atol=1e-9)
    np.testing.assert_allclose(b.width_mm, a.width_mm, atol=1e-9)


def test_a_simulated_scan_of_the_straight_specimen_sees_both_blocks_around_the_designed_gap():
    scene = load_model(ROOT / "ifc_samples" / "specimen_butt_joint.ifc")
    joint = next(iter(scene.joints.values()))
    run = simulate_joint(scene, joint, "straight", "gocator2350", seed=3)
    scan = run.sim.scan
    assert scan.n_profiles == 51
    # the mount error shifts the specimen along the joint too: profiles beyond its true ends are empty
    valid = run.truth.valid
    assert valid.sum() >= 45 and np.all(scan.counts[valid] > 500)
    names = set(np.asarray(run.sim.object_ids)[np.unique(scan.labels[scan.labels >= 0])])
    assert names == {joint.workpiece_a, joint.workpiece_b}
    # the true gap is where the design says, up to the specimen's seeded mount error (a few mm)
    centre = 0.5 * (run.truth.corners[valid, 0] + run.truth.corners[valid, 2])
    assert np.all(np.abs(centre[:, 1]) < 15.0)
    np.testing.assert_allclose(run.truth.width_mm[valid], 4.0, atol=0.2)


def test_the_model_background_is_built_as_designed_when_the_as_built_has_none():
    scene = load_model(ROOT / "ifc_samples" / "specimen_with_background.ifc")
    joint = next(iter(scene.joints.values()))
    run = simulate_joint(scene, joint, "straight", "gocator2350", seed=0)
    wall = [o.id for o in scene.others(joint)]
    assert wall and wall[0] in run.asbuilt.meshes and run.asbuilt.roles[wall[0]] == "background"
    labels = np.asarray(run.sim.object_ids)[run.sim.scan.labels[run.sim.scan.labels >= 0]]
    assert wall[0] in set(labels)  # seen through the gap and beside the blocks


def test_an_unknown_as_built_is_refused_by_name():
    scene = load_model(ROOT / "ifc_samples" / "specimen_butt_joint.ifc")
    joint = next(iter(scene.joints.values()))
    with pytest.raises(AsBuiltSpecError, match="unknown as-built 'wavy'"):
        simulate_joint(scene, joint, "wavy", "gocator2350")


def test_the_simulate_command_writes_a_scan_and_its_truth(tmp_path, capsys):
    out = tmp_path / "lr.npz"
    model = ROOT / "ifc_samples" / "specimen_butt_joint.ifc"
    assert main(["simulate", str(model), "--as-built", "left-right", "--condition", "realistic", "--seed", "2",
                 "-o", str(out)]) == 0
    scan = read_scan(out)
    truth = read_truth(out)
    assert scan.n_profiles == 51 and len(truth["profiles"]["width_mm"]) == 51
    assert truth["simulation"]["conditions"]["name"] == "realistic"
    assert main(["scan", "show", str(out), "-o", str(tmp_path / "lr.png")]) == 0
    assert (tmp_path / "lr.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_simulate_command_rejects_an_unknown_sensor_with_exit_2(tmp_path, capsys):
    model = ROOT / "ifc_samples" / "specimen_butt_joint.ifc"
    assert main(["simulate", str(model), "--as-built", "straight", "--sensor", "kinect", "-o", str(tmp_path / "x.npz")]) == 2
    assert "unknown sensor 'kinect'" in capsys.readouterr().err
    assert not (tmp_path / "x.npz").exists()


@pytest.mark.parametrize("model, as_built", [("lap_square", "straight"), ("butt_square", "straight"),
                                             ("butt_square", "random-joint"), ("tee_square", "left-right")])
def test_simulating_an_as_built_family_that_does_not_fit_the_joint_is_exit_2_naming_both(tmp_path, capsys, model,
                                                                                         as_built):
    out = tmp_path / "scan.npz"
    path = ROOT / "ifc_samples" / f"{model}.ifc"
    assert main(["simulate", str(path), "--as-built", as_built, "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    joint = load_model(path).only_joint()
    assert len(err.splitlines()) == 1 and f"as-built '{as_built}'" in err and joint.id in err, err
    assert f"{joint.kind}/{joint.preparation}" in err and "families that fit: door-frame, field" in err, err
    assert not any(tmp_path.iterdir())


def test_whether_a_family_fits_is_decided_by_the_joints_kind_and_section_not_its_name():
    from bimadapt.sense.scenario import as_built_for

    # the foam board made 20 mm thick has butt_square's section: it fits that butt joint ...
    foam = {"generator": "random-joint", "params": {"thickness_mm": 20.0, "seed": 2}}
    butt = load_model(ROOT / "ifc_samples" / "butt_square.ifc")
    ab = as_built_for(butt, butt.only_joint(), foam)
    assert set(ab.meshes) >= {butt.only_joint().workpiece_a, butt.only_joint().workpiece_b}
    # ... not the tee with the same designed corners (a tee's workpiece B stands across A) ...
    tee = load_model(ROOT / "ifc_samples" / "tee_square.ifc")
    np.testing.assert_allclose(tee.only_joint().corners, butt.only_joint().corners)
    with pytest.raises(AsBuiltSpecError, match=r"does not fit joint \S+ \(tee/square"):
        as_built_for(tee, tee.only_joint(), foam)
    # ... and the specimens fit the specimen's joint, listed for it, 25 mm deep foam does not
    spec = load_model(ROOT / "ifc_samples" / "specimen_butt_joint.ifc")
    with pytest.raises(AsBuiltSpecError, match="families that fit: straight, left-right, up-down, roll, narrow-wide, "
                                               "door-frame, field"):
        as_built_for(spec, spec.only_joint(), "random-joint")


def test_the_default_as_built_is_the_first_choice_that_fits_the_joint():
    from bimadapt.defaults import AS_BUILT_CHOICES
    from bimadapt.sense.scenario import default_as_built, fits_joint

    spec = load_model(ROOT / "ifc_samples" / "specimen_butt_joint.ifc").only_joint()
    assert default_as_built(spec) == AS_BUILT_CHOICES[0] == "left-right"
    for name in ("tee_square.ifc", "lap_bevel.ifc", "butt_square.ifc"):
        joint = load_model(ROOT / "ifc_samples" / name).only_joint()
        assert not fits_joint(AB.generate("left-right"), joint)
        assert default_as_built(joint) == AS_BUILT_CHOICES[-1] == "field", name


def test_the_simulate_commands_help_names_every_as_built_family(capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "1000")  # argparse breaks lines at hyphens
    with pytest.raises(SystemExit):
        main(["simulate", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert all(name in text for name in AB.GENERATORS), [n for n in AB.GENERATORS if n not in text]
