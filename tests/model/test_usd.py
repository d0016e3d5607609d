import numpy as np
import pytest

from bimadapt.errors import GeometryError, MetadataError, ModelFileError
from bimadapt.model import load_model
from bimadapt.model.ifc import read_ifc, write_ifc
from bimadapt.model.usd import read_usd, validate_usd_file, write_usd
from helpers_models import assert_same_joint, specimen_design, specimen_joint


@pytest.fixture(scope="module")
def ifc_scene(tmp_path_factory):
    path = tmp_path_factory.mktemp("usd") / "spec.ifc"
    els, joints = specimen_design(background=True)
    write_ifc(path, "spec", els, joints)
    return read_ifc(path)


def _only(scene):
    assert len(scene.joints) == 1
    return next(iter(scene.joints.values()))


def test_a_written_usd_stage_reads_back_the_same_joint_and_geometry(tmp_path, ifc_scene):
    path = tmp_path / "spec.usda"
    write_usd(path, ifc_scene)
    scene = load_model(path)
    joint = _only(scene)
    assert joint.id == "/World/Joints/Joint_1"
    assert_same_joint(joint, specimen_joint())
    a, b = scene.workpieces(joint)
    assert a.id.endswith("Block_A/Body") and b.id.endswith("Block_B/Body")
    src = {o.name: o for o in ifc_scene.objects.values()}
    for obj in scene.objects.values():
        ref = src[obj.name.replace("_", " ")]
        np.testing.assert_allclose(obj.bounds, ref.bounds, atol=1e-4)  # points are float32
        assert len(obj.faces) == len(ref.faces)


def test_a_stage_in_metres_reads_back_in_millimetres(tmp_path, ifc_scene):
    path = tmp_path / "m.usda"
    write_usd(path, ifc_scene, meters_per_unit=1.0)
    scene = read_usd(path)
    assert scene.unit_to_mm == pytest.approx(1000.0)
    assert_same_joint(_only(scene), specimen_joint())


def test_written_stages_pass_usd_validation(tmp_path, ifc_scene):
    path = tmp_path / "v.usda"
    write_usd(path, ifc_scene)
    assert validate_usd_file(path) == []


def _edit(path, fn):
    from pxr import Usd

    stage = Usd.Stage.Open(str(path))
    fn(stage)
    stage.GetRootLayer().Save()
    return path


def test_rejecting_a_joint_prim_without_an_api_schema(tmp_path, ifc_scene):
    path = tmp_path / "noapi.usda"
    write_usd(path, ifc_scene)
    _edit(path, lambda s: s.GetPrimAtPath("/World/Joints/Joint_1").RemoveAPI("BimAdaptFillTaskAPI"))
    with pytest.raises(MetadataError, match="BimAdaptFillTaskAPI not applied"):
        read_usd(path)


def test_rejecting_a_missing_required_attribute(tmp_path, ifc_scene):
    path = tmp_path / "noattr.usda"
    write_usd(path, ifc_scene)
    _edit(path, lambda s: s.GetPrimAtPath("/World/Joints/Joint_1").RemoveProperty("bimadapt:joint:gapWidth"))
    with pytest.raises(MetadataError, match="bimadapt:joint:gapWidth: missing attribute"):
        read_usd(path)


def test_rejecting_an_ill_typed_attribute(tmp_path, ifc_scene):
    # Another tool, unaware of the schema, authored the depth as a string.
    path = tmp_path / "type.usda"
    write_usd(path, ifc_scene)
    text = path.read_text()
    assert "uniform double bimadapt:joint:gapDepth = 15" in text
    path.write_text(text.replace("uniform double bimadapt:joint:gapDepth = 15", 'uniform string bimadapt:joint:gapDepth = "15"'))
    with pytest.raises(MetadataError, match="gapDepth: expected double, got string"):
        read_usd(path)


def test_rejecting_a_workpiece_relationship_to_nothing(tmp_path, ifc_scene):
    path = tmp_path / "rel.usda"
    write_usd(path, ifc_scene)
    _edit(path, lambda s: s.GetPrimAtPath("/World/Joints/Joint_1")
          .GetRelationship("bimadapt:joint:workpieceB").SetTargets(["/World/Nowhere"]))
    with pytest.raises(GeometryError, match="workpieceB /World/Nowhere is not a mesh"):
        read_usd(path)


def test_rejecting_a_broken_usda(tmp_path):
    p = tmp_path / "broken.usda"
    p.write_text("#usda 1.0\ndef Xform \"World\" {\n  def Mesh")
    with pytest.raises(ModelFileError, match="broken.usda: broken USD"):
        read_usd(p)


def test_rejecting_a_file_that_is_neither_ifc_nor_usd(tmp_path):
    p = tmp_path / "model.obj"
    p.write_text("v 0 0 0\n")
    with pytest.raises(ModelFileError, match="model.obj: not an IFC or USD model"):
        load_model(p)
