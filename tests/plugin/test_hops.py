"""The Hops server over real HTTP on loopback, in the Hops JSON protocol, decoded with rhino3dm."""

import json
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest
import rhino3dm as r

SERVER = Path(__file__).resolve().parents[2] / "plugin" / "rhino" / "hops" / "server.py"
COMPONENTS = ("/bimadapt/joints", "/bimadapt/preview", "/bimadapt/simulate", "/bimadapt/adapt", "/bimadapt/export_krl")


def free_port():
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def hops(tmp_path_factory):
    """Base URL of a running server (a subprocess of the core's python), stopped after the module."""
    port = free_port()
    log = (tmp_path_factory.mktemp("hops") / "server.log").open("w")
    proc = subprocess.Popen([sys.executable, str(SERVER), "--host", "127.0.0.1", "--port", str(port)],
                            stdout=log, stderr=subprocess.STDOUT)
    url = "http://127.0.0.1:%d" % port
    deadline = time.monotonic() + 60
    while True:
        try:
            urllib.request.urlopen(url + "/", timeout=2).read()
            break
        except (urllib.error.URLError, ConnectionError):
            if proc.poll() is not None or time.monotonic() > deadline:
                proc.kill()
                log.close()
                pytest.fail("the Hops server did not start: " + Path(log.name).read_text())
            time.sleep(0.2)
    yield url
    proc.terminate()
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
    log.close()


def get(url):
    with urllib.request.urlopen(url, timeout=30) as resp:
        return resp.status, json.loads(resp.read())


def solve(url, path, **inputs):
    """POST Hops inputs (each value JSON-encoded into an item of branch {0}); returns the response."""
    values = [{"ParamName": k, "InnerTree": {"{0}": [{"type": t, "data": json.dumps(v)}]}}
              for k, (t, v) in inputs.items()]
    body = json.dumps({"pointer": None, "values": values}).encode()
    req = urllib.request.Request(url + path, data=body, headers={"Content-Type": "application/json"}, method="POST")
    with urllib.request.urlopen(req, timeout=120) as resp:
        return resp.status, json.loads(resp.read())


def outputs(answer):
    """{ParamName: [decoded item, ...]}: geometry through rhino3dm, text and numbers as they are."""
    out = {}
    for v in answer["values"]:
        items = []
        for branch in v["InnerTree"].values():
            for it in branch:
                data = json.loads(it["data"])
                if it["type"] == "Rhino.Geometry.Plane":
                    data = r.Plane.Decode(data)
                elif it["type"].startswith("Rhino.Geometry."):
                    data = r.CommonObject.Decode(data)
                items.append(data)
        out[v["ParamName"]] = items
    return out


S = "System.String"


def test_get_on_the_root_describes_every_component(hops):
    status, comps = get(hops + "/")
    assert status == 200
    assert sorted(c["Uri"] for c in comps) == sorted(COMPONENTS)
    assert {c["Category"] for c in comps} == {"bimadapt"}


def test_get_on_a_component_lists_its_inputs_and_outputs(hops):
    status, desc = get(hops + "/bimadapt/adapt")
    assert status == 200 and desc["Uri"] == "/bimadapt/adapt"
    assert [p["Name"] for p in desc["Inputs"]] == ["Model", "Joint", "Scan", "OutDir", "Cell", "Force"]
    assert [p["Name"] for p in desc["Outputs"]] == ["Design", "AsPerceived", "Toolpath", "ToolPlanes", "Speeds", "Ok",
                                                    "Verdicts", "Report", "Result", "Refused"]
    assert {p["Name"]: p["ParamType"] for p in desc["Outputs"]}["ToolPlanes"] == "Plane"
    assert all(p["Description"] for p in desc["Inputs"] + desc["Outputs"])
    assert {p["Name"]: p.get("Default") for p in desc["Inputs"]}["Cell"] == ""


def test_the_simulate_component_says_which_as_built_it_takes_by_default(hops):
    from bimadapt.defaults import DEFAULT_SENSOR, as_built_default_text

    _, desc = get(hops + "/bimadapt/simulate")
    texts = {p["Name"]: p["Description"] for p in desc["Inputs"]}
    assert as_built_default_text() in texts["AsBuilt"] and "as designed" not in texts["AsBuilt"]
    assert DEFAULT_SENSOR in texts["Sensor"]


def test_an_unknown_component_is_not_found(hops):
    with pytest.raises(urllib.error.HTTPError) as err:
        get(hops + "/bimadapt/nothing")
    assert err.value.code == 404


def test_posting_a_model_returns_its_joints(hops, specimen):
    status, ans = solve(hops, "/bimadapt/joints", Model=(S, str(specimen)))
    assert status == 200 and not ans.get("errors")
    out = outputs(ans)
    assert len(out["Joints"]) == 1 and out["Info"][0].startswith(out["Joints"][0])


def test_posting_a_preview_returns_rhino3dm_meshes_and_curves(hops, specimen):
    _, ans = solve(hops, "/bimadapt/joints", Model=(S, str(specimen)))
    joint = outputs(ans)["Joints"][0]
    status, ans = solve(hops, "/bimadapt/preview", Model=(S, str(specimen)), Joint=(S, joint),
                        Station=("System.Double", 25.0))
    assert status == 200 and not ans.get("errors")
    out = outputs(ans)
    assert len(out["Design"]) == 2 and all(isinstance(m, r.Mesh) and len(m.Faces) > 0 for m in out["Design"])
    assert out["Sections"] and all(isinstance(c, r.PolylineCurve) for c in out["Sections"] + out["Visible"])


def test_the_legacy_solve_route_with_a_pointer_answers_too(hops, specimen):
    values = [{"ParamName": "Model", "InnerTree": {"{0}": [{"type": S, "data": json.dumps(str(specimen))}]}}]
    body = json.dumps({"pointer": "/bimadapt/joints", "values": values}).encode()
    req = urllib.request.Request(hops + "/solve", data=body, headers={"Content-Type": "application/json"}, method="POST")
    with urllib.request.urlopen(req, timeout=60) as resp:
        out = outputs(json.loads(resp.read()))
    assert len(out["Joints"]) == 1


def test_a_core_error_comes_back_as_one_line_in_errors_without_a_traceback(hops, tmp_path):
    status, ans = solve(hops, "/bimadapt/joints", Model=(S, str(tmp_path / "missing.ifc")))
    assert status == 200 and ans["values"] == []
    (err,) = ans["errors"]
    assert "missing.ifc" in err and "\n" not in err and "Traceback" not in err


def test_a_request_without_a_required_input_names_it(hops):
    status, ans = solve(hops, "/bimadapt/preview", Station=("System.Double", 1.0))
    assert ans["values"] == [] and "missing input Model" in ans["errors"][0]


def test_simulating_and_adapting_over_hops_returns_tool_planes_that_match_the_geometry_file(hops, adapt_run, tmp_path):
    # the same seed and spacing as the session's run: the same scan, made in another process
    status, ans = solve(hops, "/bimadapt/simulate", Model=(S, adapt_run["model"]), Joint=(S, adapt_run["joint"]),
                        Out=(S, str(tmp_path / "scan.npz")), Sensor=(S, ""), AsBuilt=(S, ""),
                        Seed=("System.Int32", 0), Step=("System.Double", 5.0))
    assert status == 200 and not ans.get("errors"), ans.get("errors")
    sim = outputs(ans)
    assert Path(sim["Scan"][0]).is_file() and sim["Profiles"] == [adapt_run["simulated"].profiles]
    status, ans = solve(hops, "/bimadapt/adapt", Model=(S, adapt_run["model"]), Joint=(S, adapt_run["joint"]),
                        Scan=(S, sim["Scan"][0]), OutDir=(S, str(tmp_path / "out")))
    assert status == 200 and not ans.get("errors"), ans.get("errors")
    out = outputs(ans)
    geo = json.loads((tmp_path / "out" / "geometry.json").read_text())
    (fr,) = [it for it in geo["layers"]["Toolpath"] if it["kind"] == "frames"]
    assert len(out["ToolPlanes"]) == len(out["Speeds"]) == len(out["Ok"]) == len(fr["frames"]) > 10
    for p, f in zip(out["ToolPlanes"], fr["frames"]):
        assert (p.Origin.X, p.Origin.Y, p.Origin.Z) == pytest.approx(tuple(f["origin"]), abs=1e-9)
        assert (p.XAxis.X, p.XAxis.Y, p.XAxis.Z) == pytest.approx(tuple(f["xaxis"]), abs=1e-9)
    assert all(isinstance(m, r.Mesh) for m in out["Design"] + out["AsPerceived"]) and len(out["AsPerceived"]) >= 2
    assert all(isinstance(c, r.PolylineCurve) for c in out["Toolpath"])
    assert out["Refused"] == [False] and Path(out["Report"][0]).is_file()
    # the same scan adapted in another process gives the same tool frames as the session's run
    (fr0,) = [it for it in adapt_run["geometry"]["layers"]["Toolpath"] if it["kind"] == "frames"]
    assert np.allclose([f["origin"] for f in fr["frames"]], [f["origin"] for f in fr0["frames"]], rtol=0, atol=1e-9)
    status, ans = solve(hops, "/bimadapt/export_krl", Result=(S, str(tmp_path / "out")),
                        TargetDir=(S, str(tmp_path / "krl")), Name=(S, ""))
    src, dat = outputs(ans)["Src"][0], outputs(ans)["Dat"][0]
    assert Path(src).is_file() and Path(dat).is_file() and Path(src).parent == tmp_path / "krl"
