"""The BimAdaptFillJoint dialogs inside Rhino (host-only: rhinoscriptsyntax, RhinoDoc).

Implements the ``ui`` that fill_joint.fill_joint expects with Rhino's own file, list and folder
dialogs; the report opens in the system browser.
"""

from __future__ import annotations

import webbrowser

import rhinoscriptsyntax as rs  # type: ignore

from .doc import bake_into_doc

FILTERS = {
    "model": "BIM models (*.ifc;*.usd;*.usda;*.usdc)|*.ifc;*.usd;*.usda;*.usdc||",
    "scan": "bimadapt scans (*.npz)|*.npz||",
    "cell": "Robot cells (*.toml)|*.toml||",
}


class RhinoUI:
    """fill_joint's ui inside Rhino 8."""

    def __init__(self, doc=None, triad_mm=10.0):
        self.doc, self.triad_mm = doc, triad_mm

    def ask_file(self, title, kind):
        return rs.OpenFileName(title, FILTERS[kind])

    def pick(self, title, items):
        choice = rs.ListBox(items, "Pick the joint", title)
        return None if choice is None else list(items).index(choice)

    def ask_folder(self, title):
        return rs.BrowseForFolder(message=title, title="bimadapt")

    def bake(self, objects):
        return bake_into_doc(objects, self.doc, triad_mm=self.triad_mm)

    def open_report(self, path):
        webbrowser.open("file://" + path.replace("\\", "/") if not path.startswith("file:") else path)

    def message(self, text):
        print(text)
        rs.MessageBox(text, 0, "bimadapt")
