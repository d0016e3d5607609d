"""The steps of the BimAdaptFillJoint command, with the dialogs passed in.

The command (commands/BimAdaptFillJoint.py) asks for the model (IFC or USD), lets the user pick the
joint from a list, asks for the scan and the robot cell (cancel: the shipped cell), runs the core's
adapt, bakes the Design, AsPerceived and Toolpath layers into the document, opens the report and, when
the plan was not refused, offers to save the KRL program. Here those steps run against a ``ui``
object; inside Rhino it is host/ui.RhinoUI (rhinoscriptsyntax dialogs, RhinoDoc baking), in tests a
scripted one. The ui provides:

- ``ask_file(title, kind) -> str | None`` with kind "model", "scan" or "cell";
- ``pick(title, items) -> int | None``: the index of the chosen text line;
- ``ask_folder(title) -> str | None``;
- ``bake(objects) -> int``: add HostObjects to the document, return how many objects were added;
- ``open_report(path)``; ``message(text)``.

Every core error stops the command with its one-line message (``ui.message``), never a traceback.

Example::

    from bimadapt_rhino.fill_joint import fill_joint
    result = fill_joint(ui, python="/path/to/bimadapt/.venv/bin/python")
"""

from __future__ import annotations

import os
import re
import tempfile

from .components import client, joint_lines
from .settings import core_python

BAKED_LAYERS = ("Design", "AsPerceived", "Toolpath")


class FillJointResult:
    """What the command did: ``joint`` id, ``out_dir`` (adapt results), ``baked`` (objects added),
    ``report`` path, ``refused`` (bool), ``krl`` ({"src", "dat"} or None)."""

    def __init__(self, joint, out_dir, baked, report, refused, krl):
        self.joint, self.out_dir, self.baked, self.report, self.refused, self.krl = joint, out_dir, baked, report, refused, krl


def default_out_dir(model, joint):
    """A new folder for one adapt run: a temporary directory named after the model and the joint."""
    stem = os.path.splitext(os.path.basename(model))[0]
    safe = re.sub(r"[^A-Za-z0-9_-]+", "_", joint)[:40]
    return tempfile.mkdtemp(prefix="bimadapt-%s-%s-" % (stem, safe))


def fill_joint(ui, python=None, out_dir=None):
    """Run the command's steps (module docstring) with ``ui``; returns a FillJointResult, or None when
    the user cancelled or the core reported an error (shown with ui.message)."""
    c = client()
    py = core_python(python)
    try:
        model = ui.ask_file("bimadapt: the IFC or USD model", "model")
        if not model:
            return None
        joints = c.joints(model, python=py)["joints"]
        if not joints:
            ui.message("%s: the model holds no bimadapt joint" % model)
            return None
        k = ui.pick("bimadapt: the joint to fill", joint_lines(joints))
        if k is None:
            return None
        joint = joints[k]["id"]
        scan = ui.ask_file("bimadapt: the scan (.npz) of joint %s" % joints[k].get("name"), "scan")
        if not scan:
            return None
        cell = ui.ask_file("bimadapt: the robot cell (.toml); cancel for the shipped cell", "cell") or None
        out = out_dir or default_out_dir(model, joint)
        g = c.adapt(model, joint, scan, out, cell=cell, python=py)
        from .convert import convert

        baked = ui.bake(convert(g, layers=BAKED_LAYERS))
        files = g.get("files") or {}
        if files.get("report"):
            ui.open_report(files["report"])
        verdict = g.get("verdict") or {}
        refused = bool(verdict.get("refused"))
        krl = None
        if refused:
            ui.message("bimadapt refused the plan, no KRL written:\n" + "\n".join(verdict.get("refusals") or []))
        else:
            target = ui.ask_folder("bimadapt: save the KRL program to (cancel to skip)")
            if target:
                krl = c.export_krl(out, target, python=py)
                ui.message("KRL written: %s, %s" % (krl["src"], krl["dat"]))
        return FillJointResult(joint, out, baked, files.get("report"), refused, krl)
    except (c.BimAdaptClientError, ValueError, OSError) as exc:
        ui.message("bimadapt: %s" % exc)
        return None
