"""Bake converted geometry into the active RhinoDoc (host-only: needs RhinoCommon).

The same layers, names, colours and user strings as layers.bake_into_file3dm, through RhinoCommon's
document tables. Layers are found by full path ('bimadapt::Toolpath') or created.
"""

from __future__ import annotations

import Rhino  # type: ignore
import System  # type: ignore
import System.Drawing  # type: ignore

from ..layers import ROOT, bake_items, layer_color


def _color(rgba):
    return System.Drawing.Color.FromArgb(rgba[3], rgba[0], rgba[1], rgba[2])


def _layer(doc, path, name, rgba, parent_id=None):
    i = doc.Layers.FindByFullPath(path, -1)
    if i >= 0:
        return i
    L = Rhino.DocObjects.Layer()
    L.Name, L.Color = name, _color(rgba)
    if parent_id is not None:
        L.ParentLayerId = parent_id
    return doc.Layers.Add(L)


def bake_into_doc(objects, doc=None, root=ROOT, triad_mm=10.0):
    """Add HostObjects (convert.convert) to ``doc`` (default: the active document) under ``root``;
    returns the number of objects added. One undo record for the whole bake."""
    doc = doc or Rhino.RhinoDoc.ActiveDoc
    undo = doc.BeginUndoRecord("bimadapt bake")
    try:
        parent = doc.Layers[_layer(doc, root, root, (0, 0, 0, 255))].Id if root else None
        n = 0
        for b in bake_items(objects, root, triad_mm):
            a = Rhino.DocObjects.ObjectAttributes()
            a.LayerIndex = _layer(doc, b.path, b.layer, layer_color(b.layer), parent)
            a.Name = b.name
            if b.color is not None:
                a.ColorSource = Rhino.DocObjects.ObjectColorSource.ColorFromObject
                a.ObjectColor = _color(b.color)
            for k, v in b.strings.items():
                a.SetUserString(k, v)
            if doc.Objects.Add(b.geometry, a) != System.Guid.Empty:
                n += 1
        doc.Views.Redraw()
        return n
    finally:
        doc.EndUndoRecord(undo)
