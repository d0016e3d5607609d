"""Shared test setup: helpers importable from tests/, host-only paths skipped, seeded randomness."""

import os
import sys
import tempfile
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent
ROOT = TESTS.parent
sys.path.insert(0, str(TESTS))

# The cache folder of derived data (bimadapt.disk_cache) is a temporary one for the whole session, set
# before any test runs so that subprocesses (the CLI, the host, Dask workers) inherit it: tests never
# write into the user's ~/.cache or $XDG_CACHE_HOME. A test that needs its own sets it again.
_CACHE = tempfile.TemporaryDirectory(prefix="bimadapt-test-cache-")
os.environ["BIMADAPT_CACHE_DIR"] = _CACHE.name

# Host-only code (runs inside Rhino/Grasshopper) cannot be imported here; tests skip it by path.
collect_ignore_glob = ["**/rhino_host/**"]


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
