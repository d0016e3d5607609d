"""Plugin tests: the Rhino/Grasshopper side outside Rhino, with rhino3dm and the real core.

Host-only files (they import RhinoCommon, rhinoscriptsyntax or Grasshopper) are listed in HOST_ONLY by
path: tests never import them, only compile them. Everything else under plugin/rhino is imported and
run here: plugin/rhino and plugin/client go on sys.path as they would in Rhino (the wheel's layout).
One simulate + adapt run of the shipped specimen is shared by the whole session.
"""

from __future__ import annotations

import fnmatch
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
RHINO = ROOT / "plugin" / "rhino"
CLIENT_DIR = ROOT / "plugin" / "client"
SPECIMEN = ROOT / "ifc_samples" / "specimen_butt_joint.ifc"

HOST_ONLY = ("bimadapt_rhino/host/*", "commands/*", "toolbar/*")
"""Paths under plugin/rhino that need a running Rhino; never imported by tests."""

for p in (str(RHINO), str(CLIENT_DIR)):
    if p not in sys.path:
        sys.path.insert(0, p)


def is_host_only(path: Path) -> bool:
    """True for a file under plugin/rhino that only runs inside Rhino."""
    rel = Path(path).resolve().relative_to(RHINO).as_posix()
    return any(fnmatch.fnmatch(rel, g) for g in HOST_ONLY)


def plugin_files(pattern: str = "**/*.py"):
    """(host_only, path) of every file under plugin/rhino matching ``pattern``, sorted."""
    return [(is_host_only(p), p) for p in sorted(RHINO.glob(pattern)) if "__pycache__" not in p.parts]


@pytest.fixture(scope="session")
def host_only():
    """is_host_only(path) and plugin_files(pattern), for tests that walk plugin/rhino."""
    return is_host_only, plugin_files


@pytest.fixture(scope="session")
def core_python() -> str:
    """The core's interpreter: the venv running these tests."""
    return sys.executable


@pytest.fixture(scope="session")
def specimen() -> Path:
    return SPECIMEN


class ScriptedUI:
    """fill_joint's ui with scripted answers: files {kind: path}, pick (index), folder; records calls."""

    def __init__(self, files, pick=0, folder=None):
        self.files, self.pick_index, self.folder = files, pick, folder
        self.messages, self.reports, self.baked = [], [], []

    def ask_file(self, title, kind):
        return self.files.get(kind)

    def pick(self, title, items):
        self.items = list(items)
        return self.pick_index

    def ask_folder(self, title):
        return self.folder

    def bake(self, objects):
        from bimadapt_rhino.layers import bake_into_file3dm

        self.baked.extend(objects)
        self.model = bake_into_file3dm(objects)
        return len(self.model.Objects)

    def open_report(self, path):
        self.reports.append(path)

    def message(self, text):
        self.messages.append(text)


@pytest.fixture
def scripted_ui():
    return ScriptedUI


@pytest.fixture(scope="session")
def adapt_run(tmp_path_factory, core_python):
    """The shipped specimen simulated (seed 0, a profile every 5 mm) and adapted once, through the Grasshopper components'
    logic and the real client: {"model", "joint", "scan", "out_dir", "outputs" (Adapt's), "geometry"}."""
    from bimadapt_rhino import components as C

    tmp = tmp_path_factory.mktemp("adapt")
    joint = C.load_model(str(SPECIMEN), python=core_python).joints[0]
    sim = C.simulate_scan(str(SPECIMEN), joint, str(tmp / "scan.npz"), None, None, 0, 5.0, True, core_python)
    out = C.adapt(str(SPECIMEN), joint, sim.scan, str(tmp / "out"), None, False, True, core_python)
    return {"model": str(SPECIMEN), "joint": joint, "scan": sim.scan, "simulated": sim, "out_dir": str(tmp / "out"),
            "outputs": out, "geometry": out.geometry}
