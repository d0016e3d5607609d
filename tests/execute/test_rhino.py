"""The .3dm result (rhino3dm): layers, toolpath polyline and triads, user strings, reading back."""


import numpy as np
import pytest

from bimadapt.errors import ModelFileError
from bimadapt.execute import rhino as R
from bimadapt.execute.writeback import toolpath_of
from bimadapt.frames import pose_from_xyzabc
from helpers_pipeline import left_right

SPECIMEN = "ifc_samples/specimen_butt_joint.ifc"
T_SITE_ROBOT = pose_from_xyzabc(-800.0, 2500.0, 15.0, -0.3, 0.6, -120.0)


def specimen():
    """(scene, joint, perceived, plan) of the left-right as-built scanned every 10 mm."""
    return left_right(SPECIMEN, condition="realistic", seed=5)


@pytest.fixture
def written(root, monkeypatch, tmp_path):
    monkeypatch.chdir(root)
    scene, joint, pj, fp = specimen()
    return R.write_3dm(scene, joint, pj, fp, tmp_path / "result.3dm", T_site_robot=T_SITE_ROBOT,
                       robot_sigma_mm=4.0, robot_sigma_deg=0.3)


def _objects(path):
    import rhino3dm as r

    m = r.File3dm.Read(str(path))
    names = {i: m.Layers[i].Name for i in range(len(m.Layers))}
    return m, [(names[o.Attributes.LayerIndex], o) for o in m.Objects]


def test_the_file_has_the_design_as_perceived_and_toolpath_layers(written):
    import rhino3dm as r

    m, objs = _objects(written)
    assert m.Settings.ModelUnitSystem == r.UnitSystem.Millimeters
    assert {n for n, _ in objs} == {"Design", "AsPerceived", "Toolpath"}
    scene, joint, _, fp = specimen()
    design = [o for n, o in objs if n == "Design"]
    assert sorted(o.Attributes.GetUserString("bimadapt:Id") for o in design) == sorted(scene.objects)
    perceived = [o for n, o in objs if n == "AsPerceived"]
    assert {o.Attributes.GetUserString("bimadapt:Id") for o in perceived} == {joint.workpiece_a, joint.workpiece_b}
    assert all(isinstance(o.Geometry, r.Mesh) and o.Geometry.Faces.Count > 0 for o in perceived)
    lines = [o for n, o in objs if n == "Toolpath" and o.Attributes.GetUserString("bimadapt:Axis")]
    assert len(lines) == 3 * toolpath_of(fp).n


def test_reading_the_3dm_back_gives_back_the_plan(written):
    rb = R.read_3dm_result(written)
    tp = toolpath_of(specimen()[3])
    assert tp.n >= 5
    assert np.array_equal(rb.index, tp.index) and np.array_equal(rb.segment, tp.segment)
    assert np.abs(rb.positions_mm - tp.positions_mm).max() <= 1e-6
    assert np.abs(rb.abc_deg - tp.abc_deg).max() <= 1e-6
    assert np.abs(rb.speed_mm_s - tp.speed_mm_s).max() <= 1e-6
    assert np.abs(rb.area_mm2 - tp.area_mm2).max() <= 1e-6
    assert np.abs(rb.T_site_robot - T_SITE_ROBOT).max() == 0.0


def test_the_toolpath_sits_in_the_site_frame_through_the_robot_pose(written):
    _, objs = _objects(written)
    tp = toolpath_of(specimen()[3])
    (poly,) = [o.Geometry for n, o in objs if n == "Toolpath" and not o.Attributes.GetUserString("bimadapt:Axis")]
    pts = np.array([[poly.Point(i).X, poly.Point(i).Y, poly.Point(i).Z] for i in range(poly.PointCount)])
    site = tp.positions_mm @ T_SITE_ROBOT[:3, :3].T + T_SITE_ROBOT[:3, 3]
    assert np.abs(pts - site).max() <= 1e-9


def test_the_user_strings_carry_the_ids_and_figures(written):
    scene, joint, _, fp = specimen()
    fig = R.read_3dm_result(written).figures
    assert fig["JointId"] == joint.id
    assert fig["CaulkMass"] == pytest.approx(fp.mass_g, rel=1e-12)
    assert fig["Duration"] == pytest.approx(fp.duration_s, rel=1e-12)
    assert fig["RobotPositionSigma"] == 4.0 and fig["RobotOrientationSigma"] == 0.3
    assert fig["ConstructionVerdict"] in ("WITHIN", "BEYOND") and fig["ProcessToleranceCheck"] in ("PASS", "FAIL")
    _, objs = _objects(written)
    for n, o in objs:
        if n == "Toolpath" and o.Attributes.GetUserString("bimadapt:Axis"):
            assert o.Attributes.GetUserString("bimadapt:JointId") == joint.id
            assert float(o.Attributes.GetUserString("bimadapt:Speed")) > 0


def test_the_triads_are_right_handed_and_of_the_chosen_length(written):
    _, objs = _objects(written)
    triads = {}
    for n, o in objs:
        ax = o.Attributes.GetUserString("bimadapt:Axis")
        if ax:
            g = o.Geometry
            d = np.subtract(*[(p.X, p.Y, p.Z) for p in (g.PointAtEnd, g.PointAtStart)])
            triads.setdefault(o.Attributes.GetUserString("bimadapt:WaypointIndex"), {})[ax] = d
    for axes in triads.values():
        Rm = np.column_stack([axes[a] for a in "xyz"])
        assert np.allclose(np.linalg.norm(Rm, axis=0), R.RhinoOptions().triad_mm)
        Rm /= R.RhinoOptions().triad_mm
        assert np.allclose(Rm.T @ Rm, np.eye(3), atol=1e-9) and np.linalg.det(Rm) > 0


def test_reading_a_file_without_a_toolpath_names_the_file(tmp_path):
    import rhino3dm as r

    path = tmp_path / "empty.3dm"
    r.File3dm().Write(str(path), 8)
    with pytest.raises(ModelFileError, match="empty.3dm"):
        R.read_3dm_result(path)
    with pytest.raises(ModelFileError, match="no such file"):
        R.read_3dm_result(tmp_path / "missing.3dm")


def test_rejecting_a_robot_pose_that_is_not_rigid(root, monkeypatch, tmp_path):
    monkeypatch.chdir(root)
    scene, joint, pj, fp = specimen()
    with pytest.raises(ValueError, match="T_site_robot"):
        R.write_3dm(scene, joint, pj, fp, tmp_path / "x.3dm", T_site_robot=np.diag([2.0, 1.0, 1.0, 1.0]))
    assert not (tmp_path / "x.3dm").exists()
