"""Adapt: Register the designed workpieces to the scan and adapt the fill plan: as-perceived geometry,
tool planes, speeds, verdicts and the HTML report.

bimadapt, Rhino 8 Grasshopper (CPython script component). Logic: bimadapt_rhino.components.adapt.
"""
import Grasshopper

from bimadapt_rhino import components


class BimAdaptAdapt(Grasshopper.Kernel.GH_ScriptInstance):
    def RunScript(self, model, joint, scan, out_dir, cell, force, run, python):
        # ghenv is the component's environment, provided by Grasshopper
        outputs = components.guarded(ghenv.Component, components.adapt,  # noqa: F821
                                     model, joint, scan, out_dir, cell, force, run, python)
        return (outputs.design,
                outputs.as_perceived,
                outputs.toolpath,
                outputs.tool_planes,
                outputs.speeds,
                outputs.verdicts,
                outputs.report,
                outputs.result)
