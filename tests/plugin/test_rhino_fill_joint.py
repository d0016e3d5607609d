"""The BimAdaptFillJoint command's steps with scripted dialogs, the real client and the real core."""

from pathlib import Path

import rhino3dm as r

from bimadapt_rhino.fill_joint import BAKED_LAYERS, fill_joint


def test_filling_a_joint_bakes_three_layers_opens_the_report_and_saves_the_krl(scripted_ui, adapt_run, tmp_path,
                                                                                core_python):
    ui = scripted_ui({"model": adapt_run["model"], "scan": adapt_run["scan"]}, pick=0, folder=str(tmp_path / "krl"))
    res = fill_joint(ui, python=core_python, out_dir=str(tmp_path / "out"))
    assert res is not None and res.joint == adapt_run["joint"] and not res.refused
    assert ui.items[0].startswith(adapt_run["joint"])
    assert {o.layer for o in ui.baked} == set(BAKED_LAYERS)
    assert res.baked == len(ui.model.Objects) > 0
    paths = {ui.model.Layers[o.Attributes.LayerIndex].FullPath for o in ui.model.Objects}
    assert paths == {"bimadapt::" + n for n in BAKED_LAYERS}
    assert ui.reports == [res.report] and Path(res.report).is_file()
    assert Path(res.krl["src"]).parent == tmp_path / "krl" and Path(res.krl["dat"]).is_file()
    assert any(isinstance(o.Geometry, r.Mesh) for o in ui.model.Objects)


def test_cancelling_the_model_dialog_does_nothing(scripted_ui, core_python):
    ui = scripted_ui({})
    assert fill_joint(ui, python=core_python) is None and ui.messages == [] and ui.baked == []


def test_a_missing_model_ends_the_command_with_the_cores_one_line_message(scripted_ui, tmp_path, core_python):
    ui = scripted_ui({"model": str(tmp_path / "gone.ifc"), "scan": str(tmp_path / "scan.npz")})
    assert fill_joint(ui, python=core_python, out_dir=str(tmp_path / "out")) is None
    (msg,) = ui.messages
    assert msg.startswith("bimadapt: ") and "gone.ifc" in msg and "\n" not in msg and "Traceback" not in msg
    assert ui.baked == [] and not (tmp_path / "out").exists()
