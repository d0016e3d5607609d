#! python3
"""BimAdaptFillJoint: fill one joint of a BIM model from a scan (Rhino 8 command script, host-only).

Run it from the toolbar button (toolbar/BimAdaptFillJoint.macro) or ``_-ScriptEditor _Run <this file>``.
The steps are bimadapt_rhino.fill_joint.fill_joint; this file only supplies Rhino's dialogs and
document. The core's interpreter comes from BIMADAPT_PYTHON or ~/.bimadapt/rhino.json; when neither
is set the command asks for it once and remembers it.
"""

import Rhino  # type: ignore
import rhinoscriptsyntax as rs  # type: ignore

from bimadapt_rhino.fill_joint import fill_joint
from bimadapt_rhino.host.ui import RhinoUI
from bimadapt_rhino.settings import core_python, load_settings, save_settings


def _python():
    py = core_python()
    if py:
        return py
    py = rs.OpenFileName("bimadapt: the core's Python (bimadapt/.venv, python or python.exe)")
    if py:
        s = load_settings()
        s["python"] = py
        save_settings(s)
    return py


def RunCommand(is_interactive):
    py = _python()
    if not py:
        return Rhino.Commands.Result.Cancel
    result = fill_joint(RhinoUI(Rhino.RhinoDoc.ActiveDoc), python=py)
    if result is None:
        return Rhino.Commands.Result.Cancel
    print("bimadapt: joint %s, %d objects baked, results in %s" % (result.joint, result.baked, result.out_dir))
    return Rhino.Commands.Result.Success


if __name__ == "__main__":
    RunCommand(True)
