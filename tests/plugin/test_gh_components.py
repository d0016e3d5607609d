"""Grasshopper components: metadata documents every parameter that code.py uses; code.py runs.

code.py is run with a stand-in for the two names Grasshopper provides (the Grasshopper.Kernel module
and ``ghenv``); everything behind it is real: bimadapt_rhino, the client, the core in its subprocess.
"""

import ast
import inspect
import json
import py_compile
import sys
import types
from pathlib import Path

import pytest

from bimadapt_rhino import components as C

COMPONENTS = Path(__file__).resolve().parents[2] / "plugin" / "rhino" / "components"
FOLDERS = sorted(p for p in COMPONENTS.iterdir() if p.is_dir() and not p.name.startswith("__"))
REQUIRED = ("Load Model", "Joint Preview", "Simulate Scan", "Adapt", "Export KRL")


def metadata(folder):
    return json.loads((folder / "metadata.json").read_text(encoding="utf-8"))


def run_script(folder):
    """RunScript's parameter names (without self), the components function it calls, and the output
    attribute names it returns, read from code.py's syntax tree."""
    tree = ast.parse((folder / "code.py").read_text(encoding="utf-8"))
    (cls,) = [n for n in tree.body if isinstance(n, ast.ClassDef)]
    (fn,) = [n for n in cls.body if isinstance(n, ast.FunctionDef) and n.name == "RunScript"]
    params = [a.arg for a in fn.args.args][1:]
    call = fn.body[0].value
    target = call.args[1].attr
    ret = fn.body[-1].value
    outs = [e.attr for e in (ret.elts if isinstance(ret, ast.Tuple) else [ret])]
    return params, target, outs


def test_the_required_components_exist_one_folder_each():
    names = [metadata(f)["name"] for f in FOLDERS]
    assert set(REQUIRED) <= set(names)
    for f in FOLDERS:
        assert (f / "code.py").is_file() and (f / "metadata.json").is_file()


@pytest.mark.parametrize("folder", FOLDERS, ids=lambda f: f.name)
def test_metadata_documents_every_input_and_output_of_code_py(folder):
    meta = metadata(folder)
    for key in ("name", "nickname", "category", "subcategory", "description", "exposure"):
        assert meta.get(key) not in (None, ""), key
    assert meta["category"] == "bimadapt"
    gh = meta["ghpython"]
    assert gh["isAdvancedMode"] is True
    ins, outs = gh["inputParameters"], gh["outputParameters"]
    for p in ins:
        assert p["name"].isidentifier() and len(p["description"]) > 10 and p["typeHintID"] in ("str", "float", "int", "bool")
    for p in outs:
        assert p["name"].isidentifier() and len(p["description"]) > 10
    params, target, returned = run_script(folder)
    assert params == [p["name"] for p in ins]
    assert returned == [p["name"] for p in outs]
    # the logic function takes exactly these inputs, in this order
    assert list(inspect.signature(getattr(C, target)).parameters) == params


@pytest.mark.parametrize("folder", FOLDERS, ids=lambda f: f.name)
def test_each_code_py_compiles(folder, tmp_path):
    py_compile.compile(str(folder / "code.py"), cfile=str(tmp_path / "code.pyc"), doraise=True)


class FakeComponent:
    def __init__(self):
        self.messages = []

    def AddRuntimeMessage(self, level, text):
        self.messages.append((level, text))


@pytest.fixture
def grasshopper(monkeypatch):
    """The Grasshopper names code.py uses: Kernel.GH_ScriptInstance and GH_RuntimeMessageLevel."""
    gh = types.ModuleType("Grasshopper")
    gh.Kernel = types.SimpleNamespace(GH_ScriptInstance=object,
                                      GH_RuntimeMessageLevel=types.SimpleNamespace(Error="Error", Warning="Warning",
                                                                                   Remark="Remark"))
    monkeypatch.setitem(sys.modules, "Grasshopper", gh)

    def load(name):
        folder = COMPONENTS / name
        component = FakeComponent()
        ns = {"__name__": "gh_component", "ghenv": types.SimpleNamespace(Component=component)}
        exec(compile((folder / "code.py").read_text(encoding="utf-8"), str(folder / "code.py"), "exec"), ns)
        (cls,) = [v for v in ns.values() if isinstance(v, type) and hasattr(v, "RunScript")]
        return cls(), component

    return load


def test_load_model_lists_the_joints_of_the_specimen(grasshopper, specimen, core_python):
    comp, host = grasshopper("BA_LoadModel")
    joints, names, info = comp.RunScript(str(specimen), core_python)
    assert host.messages == [] and len(joints) == 1 and len(names) == 1
    assert info[0].startswith(joints[0] + " | ") and "100.0 mm" in info[0]


def test_a_missing_model_is_the_components_error_message_not_a_crash(grasshopper, tmp_path, core_python):
    comp, host = grasshopper("BA_LoadModel")
    missing = tmp_path / "nowhere.ifc"
    assert comp.RunScript(str(missing), core_python) == (None, None, None)
    ((level, text),) = host.messages
    assert level == "Error" and "nowhere.ifc" in text and "\n" not in text and "Traceback" not in text


def test_an_unconnected_input_is_named_in_the_error(grasshopper, core_python):
    comp, host = grasshopper("BA_JointPreview")
    assert comp.RunScript(None, None, None, core_python) == (None, None, None)
    assert host.messages == [("Error", "model: connect the path of an IFC or USD model")]


def test_an_unknown_joint_is_reported_by_the_core(grasshopper, specimen, core_python):
    comp, host = grasshopper("BA_JointPreview")
    comp.RunScript(str(specimen), "no-such-joint", None, core_python)
    ((level, text),) = host.messages
    assert level == "Error" and "no-such-joint" in text


def test_joint_preview_gives_design_meshes_sections_and_visible_surfaces(grasshopper, specimen, adapt_run, core_python):
    import rhino3dm as r

    comp, host = grasshopper("BA_JointPreview")
    joint = adapt_run["joint"]
    design, sections, visible = comp.RunScript(str(specimen), joint, 50.0, core_python)
    assert host.messages == []
    assert len(design) == 2 and all(isinstance(m, r.Mesh) and len(m.Faces) > 0 for m in design)
    assert sections and all(isinstance(c, r.PolylineCurve) for c in sections + visible)
    # the sections lie in the plane of the station: every point at the same distance along the joint
    xs = {round(c.Point(i).X, 6) for c in sections for i in range(c.PointCount)}
    ys = {round(c.Point(i).Y, 6) for c in sections for i in range(c.PointCount)}
    assert len(xs) == 1 or len(ys) == 1


def test_guarded_turns_a_refusal_into_a_warning_and_lets_a_bug_through():
    host = FakeComponent()
    out = C.guarded(host, lambda: C.Outputs(report="r.html", warning="refused, no KRL written: gap too narrow"))
    assert out.report == "r.html" and out.verdicts is None
    assert host.messages == [("Warning", "refused, no KRL written: gap too narrow")]

    def bug():
        raise KeyError("layers")

    with pytest.raises(KeyError):
        C.guarded(host, bug)


def test_components_with_side_effects_wait_for_run(grasshopper, specimen, tmp_path, core_python):
    comp, host = grasshopper("BA_Adapt")
    out = comp.RunScript(str(specimen), "J", str(tmp_path / "scan.npz"), str(tmp_path / "out"), None, False, False,
                         core_python)
    assert out == (None,) * 8 and host.messages == [("Remark", "Adapt: set run to True to start")]
    assert not (tmp_path / "out").exists()


def test_adapt_outputs_as_perceived_geometry_tool_planes_speeds_verdicts_and_report(adapt_run):
    import rhino3dm as r

    out = adapt_run["outputs"]
    assert len(out.design) == 2 and len(out.as_perceived) >= 2
    assert isinstance(out.toolpath, r.PolylineCurve)
    assert len(out.tool_planes) == len(out.speeds) > 10
    assert all(isinstance(p, r.Plane) for p in out.tool_planes)
    assert out.verdicts[0] in ("PLANNED", "PARTIAL") and not out.refused
    assert Path(out.report).is_file() and out.result == adapt_run["out_dir"]
    assert adapt_run["simulated"].profiles > 10


def test_a_refused_plan_still_gives_geometry_and_a_warning_but_no_krl(grasshopper, adapt_run, tmp_path, core_python):
    import bimadapt

    # the shipped cell, but a robot too slow for the planned speeds: the deposit would be off
    shipped = Path(bimadapt.__file__).parent / "data" / "cells" / "dissertation_kr120.toml"
    text = shipped.read_text(encoding="utf-8")
    assert "path_speed_limit_mm_s = 205.0" in text
    cell = tmp_path / "slow.toml"
    cell.write_text(text.replace("path_speed_limit_mm_s = 205.0", "path_speed_limit_mm_s = 5.0"), encoding="utf-8")
    comp, host = grasshopper("BA_Adapt")
    design, perceived, toolpath, planes, speeds, verdicts, report, result = comp.RunScript(
        adapt_run["model"], adapt_run["joint"], adapt_run["scan"], str(tmp_path / "out"), str(cell), False, True,
        core_python)
    ((level, text),) = host.messages
    assert level == "Warning" and text.startswith("refused, no KRL written: ") and "speeds beyond the limits" in text
    assert verdicts[0].startswith("REFUSED: ") and len(design) == 2 and planes and Path(report).is_file()
    assert not list((tmp_path / "out").glob("*.src"))
    comp, host = grasshopper("BA_ExportKRL")
    assert comp.RunScript(result, str(tmp_path / "krl"), None, True, core_python) == (None, None)
    assert host.messages[0][0] == "Error"


def test_export_krl_writes_the_program_of_an_adapt_result(grasshopper, adapt_run, tmp_path, core_python):
    comp, host = grasshopper("BA_ExportKRL")
    src, dat = comp.RunScript(adapt_run["out_dir"], str(tmp_path / "krl"), None, True, core_python)
    assert host.messages == []
    assert src.endswith(".src") and dat.endswith(".dat")
    text = Path(src).read_text(encoding="utf-8", errors="replace")
    assert "DEF " in text.upper() and Path(dat).stat().st_size > 0


def test_host_only_files_compile_without_rhino(host_only, tmp_path):
    is_host, files = host_only
    host = [p for h, p in files() if h]
    assert any(p.name == "BimAdaptFillJoint.py" for p in host) and any(p.name == "doc.py" for p in host)
    for p in host:
        py_compile.compile(str(p), cfile=str(tmp_path / (p.stem + ".pyc")), doraise=True)


def test_every_module_that_is_not_host_only_imports_here(host_only):
    import importlib

    is_host, files = host_only
    root = COMPONENTS.parent
    for h, p in files("bimadapt_rhino/**/*.py"):
        if h:
            continue
        name = ".".join(p.relative_to(root).with_suffix("").parts).replace(".__init__", "")
        importlib.import_module(name)
