"""The committed samples are what scripts/make_samples.py generates, and every one validates."""

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "scripts"))

IFC = sorted((ROOT / "ifc_samples").glob("*.ifc"))
USD = sorted((ROOT / "usd_scenes").glob("*.usda"))


@pytest.fixture(scope="module")
def regenerated(tmp_path_factory):
    import make_samples

    out = tmp_path_factory.mktemp("regen")
    make_samples.generate(out)
    return out


def test_there_are_samples_in_both_formats():
    assert len(IFC) >= 12 and len(USD) >= 11


def test_regenerating_the_samples_is_byte_identical(regenerated):
    for path in IFC + USD:
        twin = regenerated / path.parent.name / path.name
        assert twin.is_file(), f"{path.name} is no longer generated"
        assert twin.read_bytes() == path.read_bytes(), f"{path.name} differs from its regeneration"
    generated = {p.name for p in (regenerated / "ifc_samples").glob("*.ifc")} | {
        p.name for p in (regenerated / "usd_scenes").glob("*.usda")}
    assert generated == {p.name for p in IFC + USD}, "a generated sample is not committed"


@pytest.mark.parametrize("path", IFC, ids=lambda p: p.name)
def test_every_ifc_sample_passes_express_rules_and_the_ids(path):
    from bimadapt.model.ifc import ids_report, validate_ifc_file
    from bimadapt.model.validate import ids_file

    assert validate_ifc_file(path) == []
    ok, fails = ids_report(path, ids_file())
    assert ok, fails


@pytest.mark.parametrize("path", USD, ids=lambda p: p.name)
def test_every_usd_scene_passes_usd_validation(path):
    from bimadapt.model.usd import validate_usd_file

    assert validate_usd_file(path) == []


@pytest.mark.parametrize("path", IFC + USD, ids=lambda p: p.name)
def test_every_sample_loads_with_one_joint_in_millimetres(path):
    from bimadapt.model import load_model

    scene = load_model(path)
    assert len(scene.joints) == 1
    joint = next(iter(scene.joints.values()))
    a, b = scene.workpieces(joint)
    assert len(a.faces) and len(b.faces)
    # the designed corners lie on (or within 0.01 mm of) the workpieces' surfaces
    import numpy as np
    import open3d as o3d

    pts = joint.corners_world(0.5 * joint.length_mm)
    for obj, corners in ((a, pts[:2]), (b, pts[2:])):
        rc = o3d.t.geometry.RaycastingScene()
        rc.add_triangles(o3d.core.Tensor(obj.vertices.astype(np.float32)), o3d.core.Tensor(obj.faces.astype(np.uint32)))
        dist = rc.compute_distance(o3d.core.Tensor(corners.astype(np.float32))).numpy()
        assert dist.max() < 0.01, (path.name, obj.name, dist)


def test_the_metre_sample_reads_like_the_millimetre_one():
    from bimadapt.model import load_model

    mm = load_model(ROOT / "ifc_samples" / "specimen_butt_joint.ifc")
    m = load_model(ROOT / "ifc_samples" / "specimen_butt_joint_in_metres.ifc")
    jm, jmm = next(iter(m.joints.values())), next(iter(mm.joints.values()))
    assert m.unit_to_mm == 1000.0 and mm.unit_to_mm == 1.0
    assert jm.gap_width_mm == pytest.approx(jmm.gap_width_mm) and jm.length_mm == pytest.approx(jmm.length_mm)
