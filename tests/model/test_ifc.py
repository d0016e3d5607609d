import hashlib

import ifcopenshell
import numpy as np
import pytest

from bimadapt.errors import GeometryError, MetadataError, ModelFileError, UnknownJointError
from bimadapt.model import load_model
from bimadapt.model.ifc import ids_report, read_ifc, validate_ifc_file, write_ifc
from bimadapt.model.validate import ids_file
from helpers_models import assert_same_joint, specimen_design, specimen_joint


def _write(tmp_path, name="spec", **kw):
    path = tmp_path / f"{name}.ifc"
    els, joints = specimen_design(background=kw.pop("background", False))
    write_ifc(path, name, els, joints, **kw)
    return path


def _only_joint(scene):
    assert len(scene.joints) == 1
    return next(iter(scene.joints.values()))


def test_a_written_joint_model_reads_back_the_same_metadata(tmp_path):
    scene = read_ifc(_write(tmp_path))
    joint = _only_joint(scene)
    assert_same_joint(joint, specimen_joint())
    a, b = scene.workpieces(joint)
    assert (a.name, b.name) == ("Block A", "Block B")
    np.testing.assert_allclose(a.bounds, [[0, -100, -15], [100, -2, 0]], atol=1e-6)
    np.testing.assert_allclose(b.bounds, [[0, 2, -15], [100, 100, 0]], atol=1e-6)
    assert joint.fill.task_id and joint.fill.task_name == "Fill Joint 1"


def test_a_model_in_metres_reads_back_in_millimetres(tmp_path):
    mm = read_ifc(_write(tmp_path, "mm"))
    m = read_ifc(_write(tmp_path, "m", length_unit="METRE"))
    assert m.unit_to_mm == pytest.approx(1000.0)
    assert_same_joint(_only_joint(m), _only_joint(mm))
    for a, b in zip(sorted(mm.objects.values(), key=lambda o: o.name), sorted(m.objects.values(), key=lambda o: o.name)):
        np.testing.assert_allclose(a.bounds, b.bounds, atol=1e-6)


def test_an_ifc4x3_model_reads_back(tmp_path):
    scene = read_ifc(_write(tmp_path, "x3", schema="IFC4X3"))
    assert scene.schema == "IFC4X3" or scene.schema.startswith("IFC4X3")
    assert_same_joint(_only_joint(scene), specimen_joint())


@pytest.mark.parametrize("schema", ["IFC4", "IFC4X3"])
def test_written_models_pass_express_rules_and_the_ids(tmp_path, schema):
    path = _write(tmp_path, "v" + schema, schema=schema, background=True)
    assert validate_ifc_file(path) == []
    ok, fails = ids_report(path, ids_file())
    assert ok, fails


def test_express_validation_reports_a_broken_rule(tmp_path):
    path = _write(tmp_path)
    f = ifcopenshell.open(str(path))
    task = f.by_type("IfcTask")[0]
    task.ObjectType = None  # USERDEFINED without ObjectType breaks IfcTask.CorrectPredefinedType
    f.write(str(path))
    assert validate_ifc_file(path)


def test_regenerating_a_model_is_byte_identical(tmp_path):
    a = _write(tmp_path, "same")
    first = a.read_bytes()
    a.unlink()
    assert _write(tmp_path, "same").read_bytes() == first


def test_reading_never_modifies_the_input(tmp_path):
    path = _write(tmp_path)
    before = hashlib.sha256(path.read_bytes()).hexdigest()
    load_model(path)
    assert hashlib.sha256(path.read_bytes()).hexdigest() == before


def _edit(path, fn):
    f = ifcopenshell.open(str(path))
    fn(f)
    f.write(str(path))
    return path


def _prop(f, pset, name):
    for ps in f.by_type("IfcPropertySet"):
        if ps.Name == pset:
            for p in ps.HasProperties:
                if p.Name == name:
                    return ps, p
    raise KeyError(name)


def test_rejecting_a_joint_missing_a_property(tmp_path):
    def drop(f):
        ps, p = _prop(f, "BIMADAPT_Joint", "GapWidth")
        ps.HasProperties = [q for q in ps.HasProperties if q != p]

    path = _edit(_write(tmp_path), drop)
    with pytest.raises(MetadataError, match=r"BIMADAPT_Joint\.GapWidth: missing property"):
        read_ifc(path)
    ok, fails = ids_report(path, ids_file())
    assert not ok and any("GapWidth" in x or "BIMADAPT_Joint" in x for x in fails)


def test_rejecting_an_ill_typed_property(tmp_path):
    def retype(f):
        _, p = _prop(f, "BIMADAPT_Joint", "GapDepth")
        p.NominalValue = f.createIfcLabel("fifteen")

    path = _edit(_write(tmp_path), retype)
    with pytest.raises(MetadataError, match=r"GapDepth: expected IfcPositiveLengthMeasure, got IfcLabel"):
        read_ifc(path)


def test_rejecting_a_value_outside_its_enumeration(tmp_path):
    def bad(f):
        _, p = _prop(f, "BIMADAPT_Joint", "JointKind")
        p.NominalValue = f.createIfcLabel("scarf")

    with pytest.raises(MetadataError, match="'scarf' is not one of butt, tee, lap"):
        read_ifc(_edit(_write(tmp_path), bad))


def test_rejecting_a_joint_without_workpieces(tmp_path):
    def unlink(f):
        for r in f.by_type("IfcRelConnectsWithRealizingElements"):
            f.remove(r)

    with pytest.raises(MetadataError, match="IfcRelConnectsWithRealizingElements"):
        read_ifc(_edit(_write(tmp_path), unlink))


def test_rejecting_a_workpiece_without_geometry(tmp_path):
    def strip(f):
        for e in f.by_type("IfcBuildingElementProxy"):
            if e.Name == "Block B":
                e.Representation = None

    with pytest.raises(GeometryError, match="workpiece B .*Block B.* has no Body geometry"):
        read_ifc(_edit(_write(tmp_path), strip))


def test_rejecting_a_joint_without_its_fill_task(tmp_path):
    def untask(f):
        for r in f.by_type("IfcRelAssignsToProduct"):
            f.remove(r)

    with pytest.raises(MetadataError, match="no IfcTask with BIMADAPT_FillTask"):
        read_ifc(_edit(_write(tmp_path), untask))


def test_rejecting_corners_labelled_against_the_fill_side(tmp_path):
    def swap(f):
        _, p1 = _prop(f, "BIMADAPT_Joint", "CornerP1")
        _, p3 = _prop(f, "BIMADAPT_Joint", "CornerP3")
        p1.ListValues, p3.ListValues = p3.ListValues, p1.ListValues

    with pytest.raises(MetadataError, match="must point to the fill side"):
        read_ifc(_edit(_write(tmp_path), swap))


def test_a_fill_side_of_minus_y_turns_the_joint_frame(tmp_path):
    def flip(f):
        ps, p = _prop(f, "BIMADAPT_Joint", "FillSide")
        p.NominalValue = f.createIfcLabel("-Y")
        for n in ("CornerP1", "CornerP2", "CornerP3", "CornerP4"):
            _, c = _prop(f, "BIMADAPT_Joint", n)
            c.ListValues = [f.createIfcLengthMeasure(-v.wrappedValue) for v in c.ListValues]

    j = _only_joint(read_ifc(_edit(_write(tmp_path), flip)))
    ref = specimen_joint()
    # The fill is now on the stored frame's -y: bimadapt turns the frame 180 deg about z so that its
    # y points to the fill, and the corners (stored negated) come back as designed.
    np.testing.assert_allclose(j.T_world_joint[:3, :2], -ref.T_world_joint[:3, :2], atol=1e-9)
    np.testing.assert_allclose(j.T_world_joint[:3, 2:], ref.T_world_joint[:3, 2:], atol=1e-9)
    np.testing.assert_allclose(j.corners, ref.corners, atol=1e-9)
    assert j.fill_side == "-Y"


def test_rejecting_a_file_that_is_not_ifc(tmp_path):
    p = tmp_path / "notes.ifc"
    p.write_text("hello")
    with pytest.raises(ModelFileError, match="notes.ifc: not an IFC file"):
        read_ifc(p)


def test_rejecting_a_broken_ifc(tmp_path):
    good = _write(tmp_path).read_bytes()
    p = tmp_path / "broken.ifc"
    p.write_bytes(good[: len(good) // 2])
    with pytest.raises(ModelFileError, match="broken.ifc"):
        load_model(p)


def test_asking_for_an_unknown_joint_lists_the_known_ones(tmp_path):
    scene = read_ifc(_write(tmp_path))
    with pytest.raises(UnknownJointError, match="unknown joint 'nope' \\(joints: "):
        scene.joint("nope")
