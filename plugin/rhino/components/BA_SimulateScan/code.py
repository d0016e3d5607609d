"""Simulate Scan: Simulate a laser-profiler scan of the joint (seeded), written as a bimadapt scan .npz
with its ground truth.

bimadapt, Rhino 8 Grasshopper (CPython script component). Logic: bimadapt_rhino.components.simulate_scan.
"""
import Grasshopper

from bimadapt_rhino import components


class BimAdaptSimulateScan(Grasshopper.Kernel.GH_ScriptInstance):
    def RunScript(self, model, joint, out, sensor, as_built, seed, step_mm, run, python):
        # ghenv is the component's environment, provided by Grasshopper
        outputs = components.guarded(ghenv.Component, components.simulate_scan,  # noqa: F821
                                     model, joint, out, sensor, as_built, seed, step_mm, run, python)
        return outputs.scan, outputs.truth, outputs.profiles
