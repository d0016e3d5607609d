"""The host protocol's core side: requests in, JSON-ready answers out, never a traceback."""

import csv
import io
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from bimadapt import hostapi as H

ROOT = Path(__file__).resolve().parents[1]

MODEL = ROOT / "ifc_samples" / "specimen_butt_joint.ifc"


def req(op, **kw):
    return {"protocol": H.PROTOCOL, "version": H.VERSION, "op": op, **kw}


@pytest.fixture(scope="module")
def adapted(tmp_path_factory):
    """One short scan (a profile every 5 mm) of the left-right specimen, adapted once."""
    tmp = tmp_path_factory.mktemp("hostapi")
    sim = H.run(req("simulate", model=str(MODEL), out=str(tmp / "scan.npz"), step_mm=5.0, seed=1))
    assert sim["ok"], sim
    geo = H.run(req("adapt", model=str(MODEL), scan=sim["scan"], out_dir=str(tmp / "out")))
    assert geo["ok"], geo
    return tmp, sim, geo


def _plan_csv(path):
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def test_listing_the_joints_of_the_specimen():
    r = H.run(req("joints", model=str(MODEL)))
    assert r["ok"] and r["protocol"] == "bimadapt-host" and r["version"] == 1
    (j,) = r["joints"]
    assert j["kind"] == "butt" and j["work_type"] == "caulking" and j["length_mm"] == pytest.approx(100.0)
    assert [w["role"] for w in j["workpieces"]] == ["A", "B"]
    assert all(w["id"] and w["name"] for w in j["workpieces"])


def test_a_preview_holds_the_section_at_the_station_and_the_visible_surfaces():
    from bimadapt import load_model

    r = H.run(req("preview", model=str(MODEL), station_mm=30.0))
    assert r["ok"] and r["format"] == "bimadapt-geometry" and r["units"] == "mm"
    layers = r["layers"]
    assert set(layers) == {"Design", "Sections", "Visible"}
    assert [m["kind"] for m in layers["Design"]] == ["mesh", "mesh"]
    joint = load_model(MODEL).only_joint()
    g, o = joint.direction, joint.frame_at(30.0)[:3, 3]
    ids = {m["id"] for m in layers["Design"]}
    assert {p["strings"]["Id"] for p in layers["Sections"]} == ids
    for p in layers["Sections"]:  # every section point lies in the plane normal to g at s = 30
        assert np.allclose((np.asarray(p["points"]) - o) @ g, 0.0, atol=1e-6)
    T = np.asarray(r["sensor"]["T_world_sensor"])
    assert layers["Visible"], "the profiler sees something of the joint"
    for p in layers["Visible"]:  # in the sensor's scan plane (its x-z plane)
        assert np.allclose((np.asarray(p["points"]) - T[:3, 3]) @ T[:3, 1], 0.0, atol=1e-6)
    for m in layers["Design"]:
        v, f = np.asarray(m["vertices"]), np.asarray(m["faces"])
        assert v.shape[1] == 3 and f.shape[1] == 3 and f.max() < len(v)


def test_rejecting_a_preview_station_beyond_the_joint():
    r = H.run(req("preview", model=str(MODEL), station_mm=250.0))
    assert not r["ok"] and r["exit_code"] == 2 and "station_mm" in r["error"]


def test_simulating_writes_the_scan_and_its_truth(adapted):
    from bimadapt import read_scan

    _, sim, _ = adapted
    scan = read_scan(sim["scan"])
    assert scan.n_profiles == sim["profiles"] == 21 and scan.n_points == sim["points"]
    truth = json.loads(open(sim["truth"], encoding="utf-8").read())
    assert truth["format"] == "bimadapt-truth" and truth["joint"] == sim["joint"]
    assert sim["as_built"] == "left-right"  # the default on the specimen's own joint


def test_simulating_a_joint_that_is_no_specimen_takes_a_family_that_fits_it(tmp_path):
    """No as-built given: the tee is not the left-right specimen's joint, so the default is the
    family built from the model's own sections (defaults.AS_BUILT_CHOICES), not exit code 2."""
    model = ROOT / "ifc_samples" / "tee_square.ifc"
    sim = H.run(req("simulate", model=str(model), out=str(tmp_path / "s.npz"), step_mm=40.0, seed=1))
    assert sim["ok"], sim
    assert sim["as_built"] == "field" and sim["profiles"] > 0
    left_right = H.run(req("simulate", model=str(model), out=str(tmp_path / "t.npz"), as_built="left-right"))
    assert not left_right["ok"] and left_right["exit_code"] == 2 and "does not fit" in left_right["error"]


def test_adapting_writes_geometry_json_equal_to_the_answer(adapted):
    tmp, _, geo = adapted
    on_disk = json.loads((tmp / "out" / "geometry.json").read_text(encoding="utf-8"))
    answer = {k: v for k, v in geo.items() if k not in ("protocol", "ok", "op")}
    assert on_disk == answer
    assert on_disk["format"] == "bimadapt-geometry" and on_disk["version"] == 1
    assert set(on_disk["layers"]) == {"Design", "AsPerceived", "Toolpath"}
    assert set(on_disk["files"]) >= {"report", "krl_src", "krl_dat", "model", "3dm", "plan_json"}


def test_the_toolpath_runs_through_the_planned_tool_frames(adapted):
    _, _, geo = adapted
    rows = [r for r in _plan_csv(geo["files"]["plan_json"].replace("plan.json", "plan.csv")) if r["x_mm"]]
    polylines = [i for i in geo["layers"]["Toolpath"] if i["kind"] == "polyline"]
    (frames,) = [i for i in geo["layers"]["Toolpath"] if i["kind"] == "frames"]
    assert [p["name"] for p in polylines] == ["toolpath"]
    pts = np.vstack([p["points"] for p in polylines])
    origins = np.array([f["origin"] for f in frames["frames"]])
    assert len(origins) == len(rows) == geo["figures"]["WaypointsPlanned"]
    assert np.allclose(pts, origins)
    xyz = np.array([[float(r[c]) for c in ("x_mm", "y_mm", "z_mm")] for r in rows])
    assert np.allclose(origins, xyz, atol=1e-5)
    assert [f["index"] for f in frames["frames"]] == [int(r["waypoint"]) for r in rows]
    for f in frames["frames"]:
        R = np.column_stack([f["xaxis"], f["yaxis"], f["zaxis"]])
        assert np.allclose(R.T @ R, np.eye(3), atol=1e-9) and np.linalg.det(R) == pytest.approx(1.0)
        assert f["speed_mm_s"] > 0 and isinstance(f["ok"], bool)


def test_the_as_perceived_meshes_are_one_per_workpiece_near_the_design(adapted):
    _, _, geo = adapted
    design = {m["id"]: np.asarray(m["vertices"]) for m in geo["layers"]["Design"]}
    perceived = geo["layers"]["AsPerceived"]
    assert sorted(m["strings"]["Id"] for m in perceived) == sorted(design)
    for m in perceived:
        v, f = np.asarray(m["vertices"]), np.asarray(m["faces"])
        assert f.min() >= 0 and f.max() < len(v)
        lo, hi = design[m["strings"]["Id"]].min(axis=0), design[m["strings"]["Id"]].max(axis=0)
        # the as-built moves the blocks by a few mm at most
        assert np.all(v.min(axis=0) > lo - 15.0) and np.all(v.max(axis=0) < hi + 15.0)


def test_strings_carry_ids_and_figures_as_text(adapted):
    _, _, geo = adapted
    for layer in geo["layers"].values():
        for item in layer:
            assert all(isinstance(k, str) and isinstance(v, str) for k, v in item["strings"].items())
    tp = next(i for i in geo["layers"]["Toolpath"] if i["kind"] == "polyline")
    assert tp["strings"]["JointId"] == geo["joint"]
    assert float(tp["strings"]["Result:FillVolume"]) == geo["figures"]["FillVolume"]
    assert tp["strings"]["Refused"] == ("true" if geo["verdict"]["refused"] else "false")


def test_exporting_the_krl_copies_the_program(adapted, tmp_path):
    _, _, geo = adapted
    r = H.run(req("export_krl", out_dir=str(tmp_path.parent / "x"), target_dir=str(tmp_path)))
    assert not r["ok"] and "geometry.json" in r["error"]
    out_dir = geo["files"]["geometry"].rsplit("/", 1)[0]
    r = H.run(req("export_krl", out_dir=out_dir, target_dir=str(tmp_path / "robot")))
    assert r["ok"], r
    assert open(r["src"], "rb").read() == open(geo["files"]["krl_src"], "rb").read()
    assert len(r["files"]) == len(geo["files"]["krl"])


@pytest.mark.parametrize("listed", ["secret.txt", "../outside.src", "ABS"])
def test_export_copies_only_the_programs_of_its_own_output_folder(adapted, tmp_path, listed):
    import json
    import shutil

    _, _, geo = adapted
    out = tmp_path / "out"
    shutil.copytree(Path(geo["files"]["geometry"]).parent, out)
    outside = tmp_path / "outside.src"
    outside.write_text("not a program of this folder")
    (out / "secret.txt").write_text("secret")
    g = json.loads((out / "geometry.json").read_text())
    g["files"]["krl"] = [str(outside) if listed == "ABS" else listed] + [str(out / Path(p).name) for p in g["files"]["krl"]]
    (out / "geometry.json").write_text(json.dumps(g))
    r = H.run(req("export_krl", out_dir=str(out), target_dir=str(tmp_path / "robot")))
    assert not r["ok"] and r["exit_code"] == 2 and "is not a program file of this output folder" in r["error"]
    assert not (tmp_path / "robot").exists() or not any((tmp_path / "robot").iterdir())


def test_exporting_the_krl_under_another_name_rewrites_the_same_path(adapted, tmp_path):
    _, _, geo = adapted
    out_dir = geo["files"]["geometry"].rsplit("/", 1)[0]
    r = H.run(req("export_krl", out_dir=out_dir, target_dir=str(tmp_path), name="FILL1"))
    assert r["ok"], r
    assert r["src"].endswith("FILL1.src") and "DEF FILL1" in open(r["src"], encoding="ascii").read()
    old = geo["files"]["krl"][2]  # the first part's .src
    new = next(p for p in r["files"] if p.endswith("FILL1_S1P1.src"))
    stem = geo["files"]["krl_src"].rsplit("/", 1)[1][:-4]
    assert open(new, encoding="ascii").read() == open(old, encoding="ascii").read().replace(stem, "FILL1")


def test_exporting_under_another_name_reads_the_saved_plan_and_perceives_nothing(adapted, tmp_path, monkeypatch):
    import bimadapt.pipeline as PL
    import bimadapt.sense.scanfile as SF
    from bimadapt.plan.store import load_plan

    def refuse(*a, **k):
        raise AssertionError("export_krl must not read the scan or perceive again")

    for mod, name in ((PL, "perceive"), (PL, "plan"), (SF, "read_any_scan"), (SF, "read_scan")):
        monkeypatch.setattr(mod, name, refuse)
    _, _, geo = adapted
    out_dir = Path(geo["files"]["geometry"]).parent
    assert load_plan(out_dir / "plan.npz").n == len(_plan_csv(geo["files"]["joint_csv"]))
    r = H.run(req("export_krl", out_dir=str(out_dir), target_dir=str(tmp_path), name="FILL2"))
    assert r["ok"], r
    assert "DEF FILL2" in open(r["src"], encoding="ascii").read()
    saved = out_dir / "plan.npz"
    saved.rename(tmp_path / "away.npz")  # an output folder without its saved plan
    try:
        r = H.run(req("export_krl", out_dir=str(out_dir), target_dir=str(tmp_path / "k"), name="FILL3"))
    finally:
        (tmp_path / "away.npz").rename(saved)
    assert not r["ok"] and r["exit_code"] == 2 and "plan.npz: no saved plan" in r["error"]


def test_a_refused_plan_has_no_program_to_export(tmp_path):
    # a profile every 10 mm leaves the planned path short of 90 % of the joint: refused
    sim = H.run(req("simulate", model=str(MODEL), out=str(tmp_path / "s.npz"), step_mm=10.0, seed=1))
    geo = H.run(req("adapt", model=str(MODEL), scan=sim["scan"], out_dir=str(tmp_path / "out")))
    assert geo["ok"] and geo["verdict"]["refused"] and geo["verdict"]["refusals"]
    assert geo["files"]["krl_src"] is None and geo["files"]["krl_dat"] is None
    r = H.run(req("export_krl", out_dir=str(tmp_path / "out"), target_dir=str(tmp_path / "k")))
    assert not r["ok"] and r["exit_code"] == 2 and "refused" in r["error"]


@pytest.mark.parametrize("request_, words", [
    ({"op": "joints", "model": "x"}, "protocol"),
    ({"protocol": "bimadapt-host", "version": 2, "op": "joints", "model": "x"}, "version"),
    (req("fill"), "unknown op"),
    (req("joints"), "missing argument 'model'"),
    (req("joints", model=3), "argument 'model'"),
    (req("joints", model="x", colour="red"), "colour"),
    (req("adapt", model=str(MODEL), scan="/nonexistent/scan.npz", out_dir="/tmp/never"), "/nonexistent/scan.npz"),
    (req("joints", model="/nonexistent/model.ifc"), "/nonexistent/model.ifc"),
    (req("preview", model=str(MODEL), joint="NOPE"), "NOPE"),
    (req("simulate", model=str(MODEL), out="/tmp/never.npz", sensor="kinect"), "kinect"),
    (req("simulate", model=str(MODEL), out="/tmp/never.npz", sensor={"name": "gocator2350", "rate_hz": -1}), "'rate_hz'"),
    (req("adapt", model=str(MODEL), scan="/tmp/never.npz", out_dir="/tmp/never", sensor=3), "argument 'sensor'"),
])
def test_rejecting_a_bad_request_with_one_line_naming_the_culprit(request_, words):
    r = H.run(request_)
    assert r["ok"] is False and r["exit_code"] == 2 and r["protocol"] == "bimadapt-host"
    assert words in r["error"] and "\n" not in r["error"] and "Traceback" not in r["error"]


def test_an_internal_error_is_answered_not_raised(monkeypatch):
    def broken(model):
        raise RuntimeError("boom\nsecond line")

    monkeypatch.setitem(H.OPS, "joints", (broken, H.OPS["joints"][1]))
    r = H.run(req("joints", model="x"))
    assert r == {"protocol": "bimadapt-host", "version": 1, "ok": False,
                 "error": "internal error: RuntimeError: boom second line", "exit_code": 3}


def test_the_module_reads_and_writes_files(tmp_path):
    (tmp_path / "req.json").write_text(json.dumps(req("joints", model=str(MODEL))), encoding="utf-8")
    assert H.main([str(tmp_path / "req.json"), str(tmp_path / "resp.json")]) == 0
    r = json.loads((tmp_path / "resp.json").read_text(encoding="utf-8"))
    assert r["ok"] and r["joints"][0]["kind"] == "butt"
    (tmp_path / "bad.json").write_text("{not json", encoding="utf-8")
    assert H.main([str(tmp_path / "bad.json"), str(tmp_path / "resp2.json")]) == 2
    r = json.loads((tmp_path / "resp2.json").read_text(encoding="utf-8"))
    assert not r["ok"] and "not a JSON request" in r["error"]


def test_the_module_speaks_over_stdin_and_stdout():
    import subprocess

    p = subprocess.run([sys.executable, "-m", "bimadapt.hostapi", "-", "-"], capture_output=True, text=True,
                       input=json.dumps(req("joints", model="/nonexistent/m.ifc")), timeout=120)
    assert p.returncode == 2
    r = json.loads(p.stdout)
    assert r["ok"] is False and "/nonexistent/m.ifc" in r["error"] and "Traceback" not in p.stderr
    assert json.load(io.StringIO(p.stdout)) == r


def test_a_sensor_given_as_an_object_of_its_fields_is_simulated_and_adapted(tmp_path):
    from bimadapt.sense.profiler import spec_from_dict
    from bimadapt.sense.scanfile import read_scan

    lab = {"name": "lab-profiler-350", "kind": "triangulation", "near_mm": 200.0, "far_mm": 500.0,
           "near_width_mm": 110.0, "far_width_mm": 260.0, "x_spacing_near_mm": 0.08, "x_spacing_far_mm": 0.2,
           "sigma_range_mm": 0.04, "rate_hz": 2000.0, "baseline_mm": 110.0}
    sim = H.run(req("simulate", model=str(MODEL), out=str(tmp_path / "s.npz"), step_mm=10.0, seed=1, sensor=lab))
    assert sim["ok"], sim
    assert spec_from_dict(read_scan(sim["scan"]).meta["sensor"]) == spec_from_dict(lab)
    geo = H.run(req("adapt", model=str(MODEL), scan=sim["scan"], out_dir=str(tmp_path / "out"), sensor=lab))
    assert geo["ok"], geo
    assert spec_from_dict(geo["inputs"]["sensor"]) == spec_from_dict(lab)
    assert json.loads((tmp_path / "out" / "plan.json").read_text())["sensor"] == "lab-profiler-350"
