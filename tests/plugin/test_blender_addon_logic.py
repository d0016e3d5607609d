"""The Blender add-on's bpy-free logic, without Blender."""

import importlib.util
import math
import sys
import types
import zipfile
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = ROOT / "plugin" / "blender" / "bimadapt_blender"


def _load(name, path):
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


logic = _load("bimadapt_blender_logic", PACKAGE / "logic.py")


def random_frame(rng):
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    if np.linalg.det(q) < 0:
        q[:, 0] *= -1
    return {"origin": (rng.normal(size=3) * 100).tolist(), "xaxis": q[:, 0].tolist(), "yaxis": q[:, 1].tolist(),
            "zaxis": q[:, 2].tolist(), "s_mm": 12.5, "speed_mm_s": 30.0, "ok": True, "index": 7}


def test_a_frame_becomes_the_matrix_whose_columns_are_its_axes(rng):
    from bimadapt.frames import transform_points

    fr = random_frame(rng)
    M = np.array(logic.frame_matrix(fr))
    assert np.allclose(M[:3, 0], fr["xaxis"]) and np.allclose(M[:3, 2], fr["zaxis"]) and np.allclose(M[:3, 3], fr["origin"])
    # a point 10 mm along the tool's z lands where the core's frame convention puts it
    p = transform_points(M, [[0.0, 0.0, 10.0]])[0]
    assert np.allclose(p, np.asarray(fr["origin"]) + 10.0 * np.asarray(fr["zaxis"]))
    Mm = np.array(logic.frame_matrix(fr, 0.001))
    assert np.allclose(Mm[:3, 3], np.asarray(fr["origin"]) * 0.001) and np.allclose(Mm[:3, :3], M[:3, :3])


def test_rejecting_a_frame_whose_axes_are_not_a_rotation(rng):
    fr = random_frame(rng)
    bad = dict(fr, zaxis=[-v for v in fr["zaxis"]])  # left-handed
    with pytest.raises(ValueError, match="right-handed"):
        logic.frame_matrix(bad)
    with pytest.raises(ValueError, match="origin"):
        logic.frame_matrix({"origin": [0, 0, 0]})


def test_units_scale_millimetres_to_blender_units():
    assert logic.scale_of("MILLIMETERS") == 1.0 and logic.scale_of("METERS") == 0.001
    with pytest.raises(ValueError, match="units"):
        logic.scale_of("INCHES")
    assert logic.scaled([[1000.0, -2000.0, 3.0]], 0.001) == [(1.0, -2.0, 0.003)]


GEO = {"format": "bimadapt-geometry", "version": 1, "units": "mm", "joint": "J1", "layers": {
    "Design": [{"kind": "mesh", "name": "a", "id": "A", "vertices": [[0, 0, 0], [10, 0, 0], [0, 10, 0]],
                "faces": [[0, 1, 2]], "strings": {"Id": "A"}}],
    "Toolpath": [{"kind": "polyline", "name": "toolpath", "points": [[0, 0, 5], [0, 0, 50]],
                  "strings": {"JointId": "J1", "Segment": "0", "Result:FillVolume": "1.5"}},
                 {"kind": "polyline", "name": "toolpath", "points": [[0, 0, 60], [0, 0, 95]],
                  "strings": {"JointId": "J1", "Segment": "1", "Result:FillVolume": "1.5"}},
                 {"kind": "frames", "name": "tool frames", "strings": {}, "frames": []}]}}


def test_items_are_grouped_per_layer_in_file_order():
    g = logic.items_by_layer(GEO)
    assert list(g) == ["Design", "Toolpath"]
    assert [m["id"] for m in g["Design"]["meshes"]] == ["A"]
    assert [p["strings"]["Segment"] for p in g["Toolpath"]["polylines"]] == ["0", "1"]
    assert len(g["Toolpath"]["frames"]) == 1
    assert logic.items_by_layer(GEO, ["AsPerceived"]) == {"AsPerceived": {"meshes": [], "polylines": [], "frames": []}}
    with pytest.raises(ValueError, match="unknown item kind"):
        logic.items_by_layer({"layers": {"X": [{"kind": "nurbs"}]}})


def test_mesh_data_checks_that_faces_index_the_vertices():
    v, f = logic.mesh_data(GEO["layers"]["Design"][0], 0.001)
    assert v[1] == (0.01, 0.0, 0.0) and f == [(0, 1, 2)]
    with pytest.raises(ValueError, match="does not index"):
        logic.mesh_data({"name": "m", "vertices": [[0, 0, 0]], "faces": [[0, 1, 2]]}, 1.0)


def test_segment_strings_merge_into_one_curve_keeping_shared_keys():
    s = logic.merged_strings(GEO["layers"]["Toolpath"][:2])
    assert s == {"JointId": "J1", "Result:FillVolume": "1.5", "Segment0:Segment": "0", "Segment1:Segment": "1"}
    assert logic.properties(s)["bimadapt:JointId"] == "J1"


def test_a_waypoint_empty_is_named_and_tagged_by_its_index(rng):
    fr = random_frame(rng)
    assert logic.waypoint_name(fr) == "W_0007"
    props = logic.frame_properties(dict(fr, speed_mm_s=None, ok=False), "J1")
    assert props == {"bimadapt:JointId": "J1", "bimadapt:WaypointIndex": "7", "bimadapt:Station": "12.5",
                     "bimadapt:Speed": "", "bimadapt:Ok": "false"}


def test_bounds_span_every_point_of_the_layers():
    lo, hi = logic.bounds(GEO, scale=0.001)
    assert np.allclose(lo, (0, 0, 0)) and np.allclose(hi, (0.01, 0.01, 0.095))
    with pytest.raises(ValueError):
        logic.bounds(GEO, ["Sections"])


def test_the_model_defaults_to_the_ifc_file_bonsai_has_loaded(monkeypatch):
    assert logic.bonsai_ifc_path() == ""  # Bonsai is not installed here
    store = types.SimpleNamespace(path="/site/model.ifc")
    for name in ("bonsai", "bonsai.bim"):
        monkeypatch.setitem(sys.modules, name, types.ModuleType(name))
    fake = types.ModuleType("bonsai.bim.ifc")
    fake.IfcStore = store
    monkeypatch.setitem(sys.modules, "bonsai.bim.ifc", fake)
    assert logic.bonsai_ifc_path() == "/site/model.ifc"
    assert logic.resolve_model("", logic.bonsai_ifc_path()) == "/site/model.ifc"
    assert logic.resolve_model("/mine.ifc", "/site/model.ifc") == "/mine.ifc"
    store.path = ""
    assert logic.bonsai_ifc_path() == ""
    with pytest.raises(logic.AddonError, match="model"):
        logic.resolve_model("  ", "")


def test_joint_enum_items_come_from_the_joints_answer():
    resp = {"joints": [{"id": "J1", "name": "left joint", "kind": "butt", "work_type": "caulking", "length_mm": 100.0,
                        "workpieces": [{"id": "A", "name": "block a"}, {"id": "B", "name": "block b"}]}]}
    assert logic.joint_enum_items(resp) == [("J1", "left joint (butt)", "J1, caulking, 100 mm: block a + block b")]
    assert logic.joint_enum_items({"joints": []}) == []


def test_the_default_output_folder_sits_beside_the_blend_file():
    assert logic.default_out_dir("/p/site.blend", "1pb/e$4", "/tmp") == "/p/bimadapt_1pb_e_4"
    assert logic.default_out_dir("", "J1", "/tmp") == "/tmp/bimadapt_J1"


def test_the_client_is_found_in_the_repo_bundled_or_by_environment(tmp_path, monkeypatch):
    monkeypatch.delitem(sys.modules, "bimadapt_client", raising=False)
    c = logic.client_candidates(str(PACKAGE), {})
    assert Path(c[-1]) == ROOT / "plugin" / "client" / "bimadapt_client.py"
    assert logic.client_candidates(str(PACKAGE), {"BIMADAPT_CLIENT": "/x"})[0] == "/x/bimadapt_client.py"
    mod = logic.load_client(str(PACKAGE), {})
    assert mod.PROTOCOL == "bimadapt-host" and Path(mod.__file__) == Path(c[-1])
    monkeypatch.delitem(sys.modules, "bimadapt_client")
    monkeypatch.setattr(sys, "path", [p for p in sys.path if "plugin/client" not in p])
    with pytest.raises(logic.AddonError, match="BIMADAPT_CLIENT"):
        logic.load_client(str(tmp_path / "a" / "b"), {})


def test_the_add_on_zip_bundles_the_client_and_declares_blender_3_4():
    make_zip = _load("make_zip", ROOT / "plugin" / "blender" / "make_zip.py")
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        z = make_zip.build(str(Path(d) / "addon.zip"))
        names = zipfile.ZipFile(z).namelist()
        again = make_zip.build(str(Path(d) / "again.zip"))
        assert Path(z).read_bytes() == Path(again).read_bytes()  # reproducible
    assert set(names) >= {"bimadapt_blender/__init__.py", "bimadapt_blender/logic.py",
                          "bimadapt_blender/bimadapt_client.py"}
    import ast

    tree = ast.parse((PACKAGE / "__init__.py").read_text(encoding="utf-8"))
    info = next(ast.literal_eval(n.value) for n in tree.body if isinstance(n, ast.Assign)
                and getattr(n.targets[0], "id", "") == "bl_info")
    assert info["blender"] <= (3, 4, 0) and info["name"] == "bimadapt"
    assert math.isclose(logic.UNITS["METERS"], 1e-3)


def test_the_add_on_parses_as_python_3_10_of_blender_3_4_builds():
    import ast

    for f in ("__init__.py", "logic.py"):
        ast.parse((PACKAGE / f).read_text(encoding="utf-8"), feature_version=(3, 10))
    ast.parse((ROOT / "plugin" / "blender" / "make_zip.py").read_text(encoding="utf-8"), feature_version=(3, 10))
