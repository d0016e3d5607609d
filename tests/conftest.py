"""Shared test setup: helpers importable from tests/, host-only paths skipped, seeded randomness."""

import sys
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent
ROOT = TESTS.parent
sys.path.insert(0, str(TESTS))

# Host-only code (runs inside Rhino/Grasshopper) cannot be imported here; tests skip it by path.
collect_ignore_glob = ["**/rhino_host/**"]


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    """Under `pytest -n N --dist loadgroup` (make test): one worker runs a whole module, and the modules
    that share a session-scoped fixture of a conftest (tests/batch's building, tests/plugin's adapt_run)
    run on one worker, so every module- and session-scoped run is made once, as in a serial run."""
    # xdist's workers (which collect) see --dist as option.loadgroup; the controller as option.dist
    if not (getattr(config.option, "loadgroup", False) or config.getoption("dist", default="no") == "loadgroup"):
        return
    parent: dict = {}

    def find(x):
        while parent.setdefault(x, x) != x:
            x = parent[x]
        return x

    for item in items:
        module = item.nodeid.split("::")[0]
        defs = getattr(getattr(item, "_fixtureinfo", None), "name2fixturedefs", {})
        for name in getattr(item, "fixturenames", ()):
            fd = defs.get(name)
            # a conftest's (not pytest's own) session fixture that makes files: an expensive run
            if fd and fd[-1].scope == "session" and fd[-1].baseid and "tmp_path_factory" in fd[-1].argnames:
                parent[find(module)] = find("fixture " + name)
    for item in items:
        if not any(item.iter_markers("xdist_group")):
            item.add_marker(pytest.mark.xdist_group(find(item.nodeid.split("::")[0])))


@pytest.fixture
def root() -> Path:
    return ROOT


@pytest.fixture
def rng():
    import numpy as np

    return np.random.default_rng(20261213)


@pytest.fixture(autouse=True)
def _every_krl_program_is_checked(monkeypatch):
    """Every KRL program a test writes passes the structural check of tests/execute/krl_helpers.py."""
    import bimadapt.execute.krl as krl

    real = krl.write_krl

    def checked(*args, **kwargs):
        paths = real(*args, **kwargs)
        sys.path.insert(0, str(TESTS / "execute"))
        from krl_helpers import check_krl_folder

        check_krl_folder(paths)
        return paths

    monkeypatch.setattr(krl, "write_krl", checked)
