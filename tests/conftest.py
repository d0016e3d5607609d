"""Shared test setup: helpers importable from tests/, host-only paths skipped, seeded randomness."""

import sys
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent
ROOT = TESTS.parent
sys.path.insert(0, str(TESTS))

# Host-only code (runs inside Rhino/Grasshopper) cannot be imported here; tests skip it by path.
collect_ignore_glob = ["**/rhino_host/**"]


@pytest.fixture
def root() -> Path:
    return ROOT


@pytest.fixture
def rng():
    import numpy as np

    return np.random.default_rng(20261213)
