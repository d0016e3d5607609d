"""BCF issues for joints beyond the construction tolerances or refused (execute/bcf.py, issue 16)."""

import zipfile
from pathlib import Path

import numpy as np
import pytest

from bimadapt.execute.bcf import camera_distance_mm, joint_camera, joint_issue, merge_bcf, needs_issue, read_bcf, write_bcf
from bimadapt.model.ifc import read_ifc

ROOT = Path(__file__).resolve().parents[2]
SAMPLE = ROOT / "ifc_samples" / "specimen_with_background.ifc"
CREATED = "2026-01-01T00:00:00+00:00"
BEYOND = {"construction_tolerances_met": False, "profiles_beyond_construction_tolerances": 12,
          "width_mm": [3.1, 6.4], "max_deviation_mm": 4.2}
MET = {"construction_tolerances_met": True, "profiles_beyond_construction_tolerances": 0,
       "width_mm": [3.9, 4.1], "max_deviation_mm": 0.3}


@pytest.fixture(scope="module")
def scene_joint():
    scene = read_ifc(SAMPLE)
    joint = scene.only_joint()
    return scene.for_joint(joint, 1550.0), joint


def _issue(scene_joint, refusals=(), quality=BEYOND, model="specimen.ifc"):
    scene, joint = scene_joint
    return joint_issue(scene, joint, refusals=list(refusals), quality=quality, created=CREATED, model_name=model)


def test_nothing_to_report_gives_no_issue(scene_joint):
    assert not needs_issue([], MET) and _issue(scene_joint, quality=MET) is None
    assert needs_issue(["gap too narrow"], MET) and needs_issue([], BEYOND)


def test_a_joint_beyond_its_tolerances_opens_with_the_bcf_reader_as_one_topic_looking_at_it(scene_joint, tmp_path):
    from bcf.v2.bcfxml import BcfXml

    scene, joint = scene_joint
    issue = _issue(scene_joint, refusals=["the plan covers 40 % of the joint"])
    path = write_bcf(tmp_path / "issues.bcfzip", [issue], project="specimen.ifc")
    with BcfXml.load(path) as doc:
        assert doc.version.version_id == "2.1" and doc.project.name == "specimen.ifc"
        (handler,) = doc.topics.values()
        t = handler.topic
        assert t.title == f"Joint {joint.name}: refused" and t.topic_type == "Error"
        assert "40 %" in t.description and "gap width 3.1..6.4 mm" in t.description
        assert set(t.labels) == {"refused", "beyond construction tolerances"}
        (vi,) = handler.viewpoints.values()
        cam = vi.visualization_info.perspective_camera
        sel = [c.ifc_guid for c in vi.visualization_info.components.selection.component]
        assert sel == [joint.id, joint.workpiece_a, joint.workpiece_b]
        assert vi.snapshot.startswith(b"\x89PNG\r\n\x1a\n")
    # the camera (metres) stands back from the joint's middle and looks at it
    p = np.array([cam.camera_view_point.x, cam.camera_view_point.y, cam.camera_view_point.z]) * 1000.0
    d = np.array([cam.camera_direction.x, cam.camera_direction.y, cam.camera_direction.z])
    mid = joint.frame_at(0.5 * joint.length_mm)[:3, 3]
    dist = camera_distance_mm(joint)
    assert np.linalg.norm(p - mid) == pytest.approx(dist, abs=1e-3) and dist == 300.0  # a 100 mm specimen: the closest
    np.testing.assert_allclose(d, (mid - p) / dist, atol=1e-6)
    assert (p - mid) @ joint.T_world_joint[:3, 1] > 0  # from the fill side


def test_the_snapshot_shows_the_workpieces_and_the_joint_line(scene_joint):
    import matplotlib.image as mpimg
    import io

    png = _issue(scene_joint).snapshot_png
    img = mpimg.imread(io.BytesIO(png))
    assert img.shape[:2] == (480, 640)
    rgb = img[..., :3]
    red = (rgb[..., 0] > 0.8) & (rgb[..., 1] < 0.2) & (rgb[..., 2] < 0.2)
    shaded = (np.abs(rgb - 1.0).sum(axis=-1) > 0.1) & ~red
    assert red.sum() > 100 and shaded.mean() > 0.05  # the joint line and the workpieces, not a blank image


def test_the_bcf_is_byte_reproducible_and_merges(scene_joint, tmp_path):
    a = write_bcf(tmp_path / "a.bcfzip", [_issue(scene_joint)])
    b = write_bcf(tmp_path / "b.bcfzip", [_issue(scene_joint)])
    assert a.read_bytes() == b.read_bytes()
    other = _issue(scene_joint, refusals=["gap too narrow"], model="other.ifc")
    c = write_bcf(tmp_path / "c.bcfzip", [other])
    merged = merge_bcf([a, c, tmp_path / "missing.bcfzip"], tmp_path / "all.bcfzip")
    got = read_bcf(merged)
    assert sorted(i.title for i in got) == sorted([_issue(scene_joint).title, other.title])
    assert all(i.snapshot_png.startswith(b"\x89PNG") and i.components for i in got)
    assert merge_bcf([tmp_path / "missing.bcfzip"], tmp_path / "none.bcfzip") is None
    assert not (tmp_path / "none.bcfzip").exists()


def test_the_camera_looks_from_the_fill_side_with_a_world_up_unless_it_looks_down(scene_joint):
    from dataclasses import replace

    from bimadapt.frames import frame_from_axes

    _, joint = scene_joint  # the specimen is filled from above: the view looks down, up along the joint
    pos, d, up = joint_camera(joint)
    np.testing.assert_allclose(d, [0, 0, -1], atol=1e-9)
    np.testing.assert_allclose(up, joint.direction, atol=1e-9)
    wall = replace(joint, T_world_joint=frame_from_axes([0, 0, 1], [0, -1, 0], [-1, 0, 0], [0, 0, 0]))  # fill side -y
    pos, d, up = joint_camera(wall, 1000.0)
    assert abs(d @ up) < 1e-9 and up[2] > 0 and pos[1] < -900 and pos[2] > 0  # in front, a little above


XSD = ROOT / "tests" / "data" / "bcf21"  # buildingSMART's BCF 2.1 XSDs, vendored unmodified (README.md there)


def test_every_part_of_the_bcf_validates_against_the_bcf_2_1_schemas(scene_joint, tmp_path):
    import xmlschema

    path = write_bcf(tmp_path / "issues.bcfzip", [_issue(scene_joint, refusals=["gap too narrow"])])
    schemas = {s: xmlschema.XMLSchema(str(XSD / f"{s}.xsd")) for s in ("markup", "visinfo", "project", "version")}
    kinds = {".bcf": "markup", ".bcfv": "visinfo", ".bcfp": "project", ".version": "version"}
    seen = set()
    with zipfile.ZipFile(path) as z:
        for name in z.namelist():
            kind = next((k for s, k in kinds.items() if name.endswith(s)), None)
            if kind:
                schemas[kind].validate(z.read(name).decode("utf-8"))
                seen.add(kind)
    assert seen == set(schemas)
    # the check can fail: a topic without its mandatory Guid is refused by the schema
    with zipfile.ZipFile(path) as z:
        markup = next(z.read(n).decode("utf-8") for n in z.namelist() if n.endswith(".bcf"))
    broken = markup.replace(' Guid="', ' Id="', 1)
    assert broken != markup and not schemas["markup"].is_valid(broken)


def test_adapt_writes_a_bcf_issue_for_a_refused_joint_and_the_batch_merges_them(tmp_path):
    from bimadapt.batch.summary import write_batch_bcf
    from bimadapt.model import load_model
    from bimadapt.pipeline import adapt
    from bimadapt.sense.plan import PlanOptions
    from bimadapt.sense.scanfile import write_scan
    from bimadapt.sense.scenario import simulate_joint

    model = ROOT / "ifc_samples" / "specimen_butt_joint.ifc"
    scene = load_model(model)
    joint = scene.only_joint()
    run = simulate_joint(scene, joint, "left-right", "gocator2350", condition="realistic", seed=3,
                         plan_options=PlanOptions(step_mm=12.5))  # too few profiles: refused, no program
    write_scan(run.sim.scan, tmp_path / "scan.npz")
    res = adapt(model, None, tmp_path / "scan.npz", tmp_path / "job", created=CREATED, reproducible=True)
    assert res.refused and "krl" not in res.files
    (issue,) = read_bcf(res.files["bcf"])
    assert issue.title == f"Joint {joint.name}: refused" and issue.components[0] == joint.id
    assert issue.snapshot_png.startswith(b"\x89PNG")
    # the batch: one BCF for the run, from every job folder that has one
    rows = [{"folder": "job", "status": "refused"}, {"folder": "none", "status": "ok"}, {"folder": None, "status": "failed"}]
    merged = write_batch_bcf(tmp_path, rows)
    assert [i.title for i in read_bcf(merged)] == [issue.title]
    assert write_batch_bcf(tmp_path, rows[1:]) is None and not merged.exists()
