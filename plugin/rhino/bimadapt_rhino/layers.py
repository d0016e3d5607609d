"""Layers and baking: where converted geometry goes in a Rhino model.

Everything lands under one parent layer, ``bimadapt``, with a sublayer per kind of result:
``bimadapt::Design`` (workpiece meshes), ``AsPerceived`` (as-perceived meshes), ``Toolpath`` (the
toolpath polyline and, per waypoint, a small axis triad of the tool frame: x red, y green, z blue,
as in the core's result.3dm), ``Sections`` and ``Visible`` (previews). Names and colours are those of
bimadapt.execute.rhino.LAYERS (the tests check they agree). Each object gets its name and the item's
user strings ``bimadapt:<key>`` as attribute user text.

``bake_items`` decides what to add (host-neutral); ``bake_into_file3dm`` adds it to a rhino3dm File3dm
(outside Rhino, and for tests); host/doc.py does the same into a RhinoDoc.

Example::

    from bimadapt_rhino.convert import convert
    from bimadapt_rhino.layers import bake_into_file3dm
    model = bake_into_file3dm(convert(geometry))
    model.Write("/tmp/joint.3dm", 8)
"""

from __future__ import annotations

ROOT = "bimadapt"
SEPARATOR = "::"
LAYERS = {
    "Design": (160, 160, 160, 255),
    "AsPerceived": (230, 140, 30, 255),
    "Toolpath": (30, 90, 220, 255),
    "Sections": (200, 40, 160, 255),
    "Visible": (20, 160, 90, 255),
}
"""Layer name -> RGBA. The first three equal bimadapt.execute.rhino.LAYERS."""
OTHER_COLOR = (90, 90, 90, 255)
AXIS_COLORS = {"x": (220, 0, 0, 255), "y": (0, 170, 0, 255), "z": (0, 0, 220, 255)}


class BakeItem:
    """One object to add: ``geometry`` on layer ``path`` (full path, e.g. 'bimadapt::Toolpath'), named
    ``name``, attribute user strings ``strings`` (with the prefix), ``color`` RGBA or None (by layer)."""

    __slots__ = ("path", "layer", "name", "geometry", "strings", "color")

    def __init__(self, path, layer, name, geometry, strings, color=None):
        self.path, self.layer, self.name, self.geometry, self.strings, self.color = path, layer, name, geometry, strings, color


def layer_path(layer, root=ROOT):
    """Full layer path of a result layer: 'bimadapt::Design'."""
    return root + SEPARATOR + layer if root else layer


def layer_color(layer):
    """RGBA of a result layer (a neutral grey for a layer this plugin does not know)."""
    return LAYERS.get(layer, OTHER_COLOR)


def bake_items(objects, root=ROOT, triad_mm=10.0):
    """BakeItems of converted HostObjects: meshes and polylines as they are, each tool-frame plane as
    three LineCurves of ``triad_mm`` (mm, > 0) along its x, y and z axes, coloured red, green, blue."""
    from .convert import PREFIX, rg

    if not triad_mm > 0:
        raise ValueError("triad_mm: expected a positive length in mm, got %r" % (triad_mm,))
    out = []
    for o in objects:
        path = layer_path(o.layer, root)
        strings = {PREFIX + k: v for k, v in o.strings.items()}
        if o.kind != "plane":
            out.append(BakeItem(path, o.layer, o.name, o.geometry, strings))
            continue
        p = o.geometry
        for axis, v in (("x", p.XAxis), ("y", p.YAxis), ("z", p.ZAxis)):
            end = rg.Point3d(p.Origin.X + triad_mm * v.X, p.Origin.Y + triad_mm * v.Y, p.Origin.Z + triad_mm * v.Z)
            s = dict(strings)
            s[PREFIX + "Axis"] = axis
            out.append(BakeItem(path, o.layer, "%s %s" % (o.name, axis), rg.LineCurve(p.Origin, end), s,
                                AXIS_COLORS[axis]))
    return out


def bake_into_file3dm(objects, model=None, root=ROOT, triad_mm=10.0):
    """Add converted HostObjects to a rhino3dm File3dm (a new one in mm if ``model`` is None), creating
    the parent layer and the result sublayers as needed; returns the model."""
    import rhino3dm as r

    if model is None:
        model = r.File3dm()
        model.Settings.ModelUnitSystem = r.UnitSystem.Millimeters
    index = {model.Layers[i].FullPath: i for i in range(len(model.Layers))}

    def ensure(path, name, color, parent=None):
        if path not in index:
            L = r.Layer()
            L.Name, L.Color = name, color
            if parent is not None:
                L.ParentLayerId = model.Layers[parent].Id
            index[path] = model.Layers.Add(L)
        return index[path]

    parent = ensure(root, root, (0, 0, 0, 255)) if root else None
    for b in bake_items(objects, root, triad_mm):
        li = ensure(b.path, b.layer, layer_color(b.layer), parent)
        a = r.ObjectAttributes()
        a.LayerIndex, a.Name = li, b.name
        if b.color is not None:
            a.ColorSource = r.ObjectColorSource.ColorFromObject
            a.ObjectColor = b.color
        for k, v in b.strings.items():
            a.SetUserString(k, v)
        model.Objects.Add(b.geometry, a)
    return model
