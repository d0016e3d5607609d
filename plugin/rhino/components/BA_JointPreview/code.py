"""Joint Preview: What the robot expects to see at one joint: the workpieces' design geometry, the
joint's sections at a station and the expected visible surfaces (mm, scan frame).

bimadapt, Rhino 8 Grasshopper (CPython script component). Logic: bimadapt_rhino.components.joint_preview.
"""
import Grasshopper

from bimadapt_rhino import components


class BimAdaptJointPreview(Grasshopper.Kernel.GH_ScriptInstance):
    def RunScript(self, model, joint, station_mm, python):
        # ghenv is the component's environment, provided by Grasshopper
        outputs = components.guarded(ghenv.Component, components.joint_preview,  # noqa: F821
                                     model, joint, station_mm, python)
        return outputs.design, outputs.sections, outputs.visible
