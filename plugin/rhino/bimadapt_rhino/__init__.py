"""bimadapt for Rhino 8 and Grasshopper: a translator between the host and the bimadapt core.

The core (Python 3.11 with numpy, open3d, ifcopenshell) cannot run in Rhino 8's CPython 3.9, so this
package never imports it. It calls the core through the host protocol (``bimadapt_client``: a
subprocess running ``python -m bimadapt.hostapi`` in the core's own venv) and turns the geometry dicts
that come back into host geometry (``convert``), on layers (``layers``). Everything here is pure Python
3.9; ``convert`` needs RhinoCommon (inside Rhino) or rhino3dm (outside). ``host/`` holds the few files
that need Rhino itself.

Modules: convert (geometry dict -> Mesh / PolylineCurve / Plane with user strings), layers (layer names,
colours, baking into a rhino3dm File3dm), components (the logic behind each Grasshopper component),
fill_joint (the BimAdaptFillJoint command's steps, with the dialogs passed in), settings (where the
core's interpreter is).
"""

__version__ = "0.1.0"
