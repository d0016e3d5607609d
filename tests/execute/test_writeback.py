"""Write-back of the as-perceived geometry, the toolpath and the adapted task into new IFC / USD models."""

import filecmp
import hashlib
from dataclasses import replace

import numpy as np
import pytest

from bimadapt.errors import ModelFileError, OutputError
from bimadapt.execute import writeback as W
from bimadapt.frames import pose_from_xyzabc
from bimadapt.model import load_model
from bimadapt.model.ifc import ids_report, open_ifc, validate_ifc_file
from bimadapt.model.usd import validate_usd_file
from bimadapt.model.validate import ids_file
from helpers_pipeline import left_right

SPECIMEN = "ifc_samples/specimen_butt_joint.ifc"
T_SITE_ROBOT = pose_from_xyzabc(1200.0, -350.0, 40.0, 0.4, -0.8, 25.0)


def specimen(model=SPECIMEN):
    """(scene, joint, perceived, plan) of the left-right as-built scanned every 10 mm."""
    return left_right(model, condition="realistic", seed=3)


@pytest.fixture
def chdir_root(root, monkeypatch):
    monkeypatch.chdir(root)


def write(tmp_path, model=SPECIMEN, name="result.ifc", **kw):
    scene, joint, pj, fp = specimen(model)
    return W.write_ifc_result(model, tmp_path / name, scene, joint, pj, fp, T_site_robot=T_SITE_ROBOT, **kw)


@pytest.mark.parametrize("model", [SPECIMEN, "ifc_samples/specimen_butt_joint_in_metres.ifc",
                                   "ifc_samples/specimen_butt_joint_ifc4x3.ifc"])
def test_the_result_model_passes_express_rules_and_the_shipped_ids(chdir_root, tmp_path, model):
    out = write(tmp_path, model)
    assert validate_ifc_file(out) == []
    passed, failures = ids_report(out, ids_file())
    assert passed, failures


@pytest.mark.parametrize("model", [SPECIMEN, "ifc_samples/specimen_butt_joint_in_metres.ifc"])
def test_reading_the_ifc_result_back_gives_back_the_plan(chdir_root, tmp_path, model):
    out = write(tmp_path, model)
    rb = W.read_ifc_result(out)
    tp = W.toolpath_of(specimen(model)[3])
    assert tp.n >= 5
    assert np.array_equal(rb.index, tp.index) and np.array_equal(rb.segment, tp.segment)
    assert np.abs(rb.positions_mm - tp.positions_mm).max() <= 1e-6
    assert np.abs(rb.abc_deg - tp.abc_deg).max() <= 1e-6
    assert np.abs(rb.speed_mm_s - tp.speed_mm_s).max() <= 1e-6
    assert np.abs(rb.area_mm2 - tp.area_mm2).max() <= 1e-6
    assert np.abs(rb.stations_mm - tp.stations_mm).max() <= 1e-6
    assert np.abs(rb.T_site_robot - T_SITE_ROBOT).max() <= 1e-9
    d = np.abs(rb.T_world_tool - tp.T_world_tool)
    assert d[:, :3, 3].max() <= 1e-6 and d[:, :3, :3].max() <= 1e-8


def test_the_toolpath_annotation_sits_in_the_site_at_the_robot_pose(chdir_root, tmp_path):
    import ifcopenshell.util.placement as up

    f = open_ifc(write(tmp_path))
    (ann,) = [a for a in f.by_type("IfcAnnotation") if a.ObjectType == W.TOOLPATH_OBJECT_TYPE]
    assert np.allclose(up.get_local_placement(ann.ObjectPlacement), T_SITE_ROBOT, atol=1e-9)
    (rep,) = ann.Representation.Representations
    assert rep.RepresentationType == "Curve3D" and all(i.is_a("IfcIndexedPolyCurve") for i in rep.Items)
    assert ann.ContainedInStructure, "the toolpath is contained in the joint's spatial structure"


def test_writing_the_same_result_twice_gives_the_same_bytes(chdir_root, tmp_path):
    a, b = write(tmp_path, name="a.ifc"), write(tmp_path, name="b.ifc")
    assert filecmp.cmp(a, b, shallow=False)


def test_the_input_model_is_never_modified(chdir_root, tmp_path):
    before = hashlib.sha256(open(SPECIMEN, "rb").read()).hexdigest()
    write(tmp_path)
    assert hashlib.sha256(open(SPECIMEN, "rb").read()).hexdigest() == before
    scene, joint, pj, fp = specimen()
    with pytest.raises(OutputError, match="refusing to overwrite"):
        W.write_ifc_result(SPECIMEN, SPECIMEN, scene, joint, pj, fp)


def test_the_design_body_stays_the_default_and_the_perceived_one_is_in_its_subcontext(chdir_root, tmp_path):
    scene, joint, _, _ = specimen()
    src, out = open_ifc(SPECIMEN), open_ifc(write(tmp_path))
    for wid in (joint.workpiece_a, joint.workpiece_b):
        reps = out.by_guid(wid).Representation.Representations
        assert len(reps) == 2
        assert reps[0].ContextOfItems.TargetView != "USERDEFINED"
        assert reps[0].Items[0].get_info(recursive=True, include_identifier=False) == \
            src.by_guid(wid).Representation.Representations[0].Items[0].get_info(recursive=True, include_identifier=False)
        ctx = reps[1].ContextOfItems
        assert (ctx.is_a(), ctx.TargetView, ctx.UserDefinedTargetView, ctx.ParentContext.ContextType) == \
            ("IfcGeometricRepresentationSubContext", "USERDEFINED", W.AS_PERCEIVED, "Model")
        assert reps[1].RepresentationIdentifier == "Body"


@pytest.mark.parametrize("model", [SPECIMEN, "ifc_samples/specimen_butt_joint_in_metres.ifc"])
def test_the_as_perceived_bodies_are_closed_and_pass_through_the_perceived_corners(chdir_root, tmp_path, model):
    import trimesh

    scene, joint, pj, _ = specimen(model)
    bodies = W.read_ifc_perceived_bodies(write(tmp_path, model))
    corners_site = np.einsum("ij,pkj->pki", T_SITE_ROBOT[:3, :3], pj.corners) + T_SITE_ROBOT[:3, 3]
    fitted = np.flatnonzero(pj.ok)
    assert len(fitted) >= 5
    for k, wid in enumerate((joint.workpiece_a, joint.workpiece_b)):
        v = np.vstack([b[0] for b in bodies[wid]])
        for piece_v, piece_f in bodies[wid]:
            mesh = trimesh.Trimesh(piece_v, piece_f, process=True)
            assert mesh.is_watertight and mesh.volume > 0
        for i in fitted:
            for c in (2 * k, 2 * k + 1):  # p1, p2 of A; p3, p4 of B
                assert np.linalg.norm(v - corners_site[i, c], axis=1).min() <= 1e-6


def test_loading_the_result_model_gives_back_the_design_workpieces(chdir_root, tmp_path):
    scene = specimen()[0]
    again = load_model(write(tmp_path))
    for oid, obj in scene.objects.items():
        assert again.objects[oid].vertices.shape == obj.vertices.shape


def test_the_adapted_task_carries_the_figures(chdir_root, tmp_path):
    scene, joint, pj, fp = specimen()
    out = write(tmp_path, robot_sigma_mm=3.0, robot_sigma_deg=0.2)
    fig = W.read_ifc_result(out).figures
    assert fig["JointId"] == joint.id and fig["DesignTaskId"] == joint.fill.task_id
    assert fig["CaulkMass"] == pytest.approx(fig["PredictedVolume"] / joint.fill.specific_volume_mm3_g, rel=1e-12)
    assert fig["FillVolume"] == pytest.approx(fp.volume_mm3, rel=1e-12)
    assert fig["Duration"] == pytest.approx(fp.duration_s, rel=1e-12)
    assert fig["JointLength"] == pytest.approx(fp.length_mm, rel=1e-12)
    # the left-right specimen deviates beyond its construction tolerances; perception is precise
    assert fig["ConstructionVerdict"] == "BEYOND"
    assert fig["ProcessToleranceCheck"] == "PASS"
    assert fig["RobotPositionSigma"] == pytest.approx(3.0) and fig["RobotOrientationSigma"] == pytest.approx(0.2)
    assert np.allclose(fig["RobotPosition"], T_SITE_ROBOT[:3, 3])
    assert np.allclose(fig["RobotOrientation"], [25.0, -0.8, 0.4])
    f = open_ifc(out)
    (task,) = [t for t in f.by_type("IfcTask") if t.ObjectType == W.ADAPTED_TASK_OBJECT_TYPE]
    assert task.TaskTime.ScheduleDuration.startswith("PT")
    assert [r.RelatingObject.GlobalId for r in task.Nests] == [joint.fill.task_id]
    assert any(r.RelatingProduct.GlobalId == joint.id for r in task.HasAssignments if r.is_a("IfcRelAssignsToProduct"))


def test_the_robot_sigmas_default_to_the_joints_expected_robot_uncertainty(chdir_root):
    _, joint, pj, fp = specimen()
    fig = W.result_figures(joint, pj, fp)
    assert fig["RobotPositionSigma"] == joint.uncertainty.robot_position_mm
    assert fig["RobotOrientationSigma"] == joint.uncertainty.robot_orientation_deg


def test_a_refused_plan_writes_the_task_without_a_toolpath(chdir_root, tmp_path):
    from bimadapt.joint.perceive import NO_FIT
    from bimadapt.pipeline import plan

    scene, joint, pj, _ = specimen()
    blind = replace(pj, flags=np.full(pj.n_profiles, NO_FIT))
    fp = plan(blind, joint)
    assert fp.is_refused
    out = W.write_ifc_result(SPECIMEN, tmp_path / "refused.ifc", scene, joint, blind, fp)
    assert validate_ifc_file(out) == []
    f = open_ifc(out)
    assert not [a for a in f.by_type("IfcAnnotation") if a.ObjectType == W.TOOLPATH_OBJECT_TYPE]
    (task,) = [t for t in f.by_type("IfcTask") if t.ObjectType == W.ADAPTED_TASK_OBJECT_TYPE]
    assert W._pset_values(task, W.RESULT_PSET, W.RESULT_FIELDS, 1.0, 1.0)["PlanStatus"] == "REFUSED"
    with pytest.raises(ModelFileError, match="expected one"):
        W.read_ifc_result(out)


def test_rejecting_a_robot_pose_that_is_not_a_pose(chdir_root, tmp_path):
    scene, joint, pj, fp = specimen()
    with pytest.raises(ValueError, match="T_site_robot"):
        W.write_ifc_result(SPECIMEN, tmp_path / "x.ifc", scene, joint, pj, fp, T_site_robot=np.eye(3))
    with pytest.raises(ValueError, match="robot_sigma_mm"):
        W.write_ifc_result(SPECIMEN, tmp_path / "x.ifc", scene, joint, pj, fp, robot_sigma_mm=-1.0)
    assert not (tmp_path / "x.ifc").exists()


def test_rejecting_a_plan_of_another_length_than_the_perceived_joint(chdir_root, tmp_path):
    scene, joint, pj, fp = specimen()
    short = replace(fp, stations_mm=fp.stations_mm[:-1])
    with pytest.raises(ValueError, match="perceived, plan"):
        W.write_ifc_result(SPECIMEN, tmp_path / "x.ifc", scene, joint, pj, short)


@pytest.mark.parametrize("model", [SPECIMEN, "usd_scenes/specimen_butt_joint.usda"])
def test_the_usd_result_validates_and_reads_back_the_plan(chdir_root, tmp_path, model):
    _, _, pj, fp = specimen()
    scene = load_model(model)
    joint = next(iter(scene.joints.values()))
    out = W.write_usd_result(model, tmp_path / "result.usda", scene, joint, pj, fp, T_site_robot=T_SITE_ROBOT)
    assert validate_usd_file(out) == []
    rb = W.read_usd_result(out)
    tp = W.toolpath_of(fp)
    assert np.array_equal(rb.index, tp.index)
    assert np.abs(rb.positions_mm - tp.positions_mm).max() <= 1e-6
    assert np.abs(rb.abc_deg - tp.abc_deg).max() <= 1e-6
    assert np.abs(rb.speed_mm_s - tp.speed_mm_s).max() <= 1e-6
    assert np.abs(rb.T_site_robot - T_SITE_ROBOT).max() <= 1e-9
    assert rb.figures["JointId"] == joint.id
    # the as-perceived meshes are guides: loading the result gives back the design scene
    again = load_model(out)
    assert sorted(o.vertices.shape for o in again.objects.values()) == sorted(o.vertices.shape for o in scene.objects.values())
    assert len(again.joints) == 1
    if scene.format == "usd":  # an IFC joint becomes a prim: its id is then the prim path
        assert list(again.joints) == list(scene.joints)


def test_the_usd_result_holds_guide_meshes_curves_with_primvars_and_frames(chdir_root, tmp_path):
    from pxr import Usd, UsdGeom

    scene, joint, pj, fp = specimen()
    out = W.write_usd_result(SPECIMEN, tmp_path / "r.usda", scene, joint, pj, fp)
    stage = Usd.Stage.Open(str(out))
    meshes = [p for p in stage.Traverse() if p.IsA(UsdGeom.Mesh) and "AsPerceived" in str(p.GetPath())]
    assert len(meshes) >= 2 and all(UsdGeom.Imageable(p).ComputePurpose() == UsdGeom.Tokens.guide for p in meshes)
    (curve,) = [p for p in stage.Traverse() if p.IsA(UsdGeom.BasisCurves)]
    pv = UsdGeom.PrimvarsAPI(curve)
    for name in ("bimadapt:speed", "bimadapt:area", "bimadapt:orientation"):
        assert pv.GetPrimvar(name).GetInterpolation() == UsdGeom.Tokens.vertex
    frames = [p for p in stage.Traverse() if p.GetParent().GetName() == "Frames"]
    assert len(frames) == W.toolpath_of(fp).n and all(p.IsA(UsdGeom.Xform) for p in frames)


def test_writing_the_same_usd_result_twice_gives_the_same_bytes(chdir_root, tmp_path):
    scene, joint, pj, fp = specimen()
    a = W.write_usd_result(SPECIMEN, tmp_path / "a.usda", scene, joint, pj, fp)
    b = W.write_usd_result(SPECIMEN, tmp_path / "b.usda", scene, joint, pj, fp)
    assert filecmp.cmp(a, b, shallow=False)


def test_the_writeback_document_is_generated_from_the_names(root):
    assert (root / "docs" / "writeback.md").read_text(encoding="utf-8") == W.writeback_markdown()
