"""Export KRL: Write the adapted plan of an Adapt result as a KUKA KRL program (.src and .dat).

bimadapt, Rhino 8 Grasshopper (CPython script component). Logic: bimadapt_rhino.components.export_krl.
"""
import Grasshopper

from bimadapt_rhino import components


class BimAdaptExportKRL(Grasshopper.Kernel.GH_ScriptInstance):
    def RunScript(self, result, target_dir, name, run, python):
        # ghenv is the component's environment, provided by Grasshopper
        outputs = components.guarded(ghenv.Component, components.export_krl,  # noqa: F821
                                     result, target_dir, name, run, python)
        return outputs.src, outputs.dat
