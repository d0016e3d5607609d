"""Load Model: Read an IFC or USD model with embedded bimadapt metadata and list its joints.

bimadapt, Rhino 8 Grasshopper (CPython script component). Logic: bimadapt_rhino.components.load_model.
"""
import Grasshopper

from bimadapt_rhino import components


class BimAdaptLoadModel(Grasshopper.Kernel.GH_ScriptInstance):
    def RunScript(self, model, python):
        # ghenv is the component's environment, provided by Grasshopper
        outputs = components.guarded(ghenv.Component, components.load_model,  # noqa: F821
                                     model, python)
        return outputs.joints, outputs.names, outputs.info
