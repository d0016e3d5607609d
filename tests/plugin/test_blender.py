"""The Blender add-on inside real Blender (background mode): install, enable, adapt, check objects."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
CHECK = ROOT / "tests" / "plugin" / "blender_adapt_check.py"
BLENDER = shutil.which("blender")

pytestmark = pytest.mark.skipif(
    BLENDER is None,
    reason="Blender is not installed: `make test` installs it from Debian's packages when it runs as root "
           "(scripts/setup_blender.sh); install `blender` to run this test")


def run_check(tmp_path, *extra):
    """blender -b running the check script with a private user scripts/config folder."""
    env = dict(os.environ, BLENDER_USER_SCRIPTS=str(tmp_path / "scripts"), BLENDER_USER_CONFIG=str(tmp_path / "config"))
    env.pop("PYTHONPATH", None)
    cmd = [BLENDER, "-b", "--factory-startup", "--python-exit-code", "1", "--python", str(CHECK), "--",
           "--python", sys.executable, "--out", str(tmp_path / "work"), *extra]
    return subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600)


def test_adapting_the_specimen_in_blender_imports_meshes_curve_and_waypoint_empties(tmp_path):
    p = run_check(tmp_path, "--step", "5")
    assert p.returncode == 0 and "BLENDER CHECK OK" in p.stdout, p.stdout[-3000:] + p.stderr[-3000:]
    assert "2 design meshes, 2 as-perceived meshes, 20 waypoint empties" in p.stdout
    assert (tmp_path / "scripts" / "addons" / "bimadapt_blender" / "bimadapt_client.py").is_file()


def test_the_check_fails_with_a_non_zero_exit_when_the_add_on_reports_an_error(tmp_path):
    p = run_check(tmp_path, "--model", str(tmp_path / "missing.ifc"))
    assert p.returncode == 1, p.stdout[-3000:] + p.stderr[-3000:]
    assert "BLENDER CHECK FAILED" in p.stdout and "missing.ifc" in p.stdout
